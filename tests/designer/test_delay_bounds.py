import numpy as np
import pytest

from designer import graphs
from designer.delay_bounds import NetworkDelayTest, exact_margin, lmi_delay_bound
from designer.distributed_lqr import design_chapter3
from designer.lmi import Verdict
from designer.modal import ModalSystem, unique_blocks
from tests.thesis import DENSE_LAPLACIAN, thesis_spec


def test_table_3_3(thesis_design):
    spec, d = thesis_design
    b = d.delay_bounds()
    assert round(b["implicit"], 3) == 0.145  # Proposition 3.4.1
    assert 0.20 <= b["discretized_np1"] < 0.21  # Proposition 3.4.2, n_p = 1: printed 0.20
    # Proposition 6 does not reproduce the printed 0.20 under any reading (docs/readings.md#c3-prop6): a
    # time-varying-delay certificate is more conservative. Ours is pinned: about half.
    assert b["descriptor"] == pytest.approx(0.1015, abs=3e-4)
    exact = b["exact"]
    for key in ("implicit", "discretized_np1", "discretized_np2", "descriptor"):
        assert b[key] <= exact, key
    assert b["discretized_np1"] <= b["discretized_np2"]  # more partitions, less conservatism
    # the thesis's "no rendezvous at 0.22 s" is beyond the exact margin, 0.14 s within it
    assert 0.14 < exact < 0.22


@pytest.mark.parametrize("q2,printed", [(50.0, 0.10), (75.0, 0.08)])
def test_table_3_4_delay(q2, printed):
    spec = thesis_spec(Q2=q2 * np.eye(4), analysis_methods=("discretized", "exact"), n_parts=(1,))
    b = design_chapter3(spec).delay_bounds()
    assert b["discretized_np1"] <= b["exact"]
    if q2 == 75.0:
        assert int(b["discretized_np1"] * 100) / 100 == printed  # truncated to two decimals
    else:
        # docs/readings.md#c3-table34: the printed 0.10 s is below what Prop. 5 gives (ours: 0.114)
        assert b["discretized_np1"] > printed + 0.01


@pytest.mark.parametrize("lap,topo,phi,cost,tau", [
    (DENSE_LAPLACIAN, "edges", 0.6136, 985.8, 0.15),
    (graphs.laplacian("path", 5), "path", 0.6591, 642.7, 0.20),
])
def test_table_3_5(lap, topo, phi, cost, tau):
    spec = thesis_spec(laplacian=lap, topology=topo, analysis_methods=("discretized", "exact"), n_parts=(1,))
    d = design_chapter3(spec)
    np.testing.assert_allclose(np.diag(d.Phi), [phi, phi], atol=1e-4)
    assert round(d.cost_closed_loop, 1) == cost
    b = d.delay_bounds()
    assert int(b["discretized_np1"] * 100) / 100 == tau
    assert b["discretized_np1"] <= b["exact"]


def test_axes_decouple_into_blocks(thesis_design):
    _, d = thesis_design
    system = ModalSystem(F=np.eye(4), G=d.Phi, spectrum=d.spectrum)
    f = thesis_spec().A - thesis_spec().B @ d.K
    blocks = unique_blocks(f, thesis_spec().B @ d.Phi @ d.K)
    assert sorted(map(list, blocks)) in ([[0, 2], [1, 3]], [[0, 2]])
    assert system.spectrum.nonzero


def test_exact_margin_modal_equals_network(thesis_design):
    spec, d = thesis_design
    system = ModalSystem(F=spec.A - spec.B @ d.K, G=spec.B @ d.Phi @ d.K, spectrum=d.spectrum)
    from designer.characteristic import delay_margin
    a0, a1 = system.network(spec.laplacian)
    assert delay_margin(a0, a1).tau == pytest.approx(exact_margin(system).tau, rel=1e-8)


def test_vertex_certificate_is_sound_and_no_better(thesis_design):
    spec, d = thesis_design
    system = ModalSystem(F=spec.A - spec.B @ d.K, G=spec.B @ d.Phi @ d.K, spectrum=d.spectrum)
    exact = exact_margin(system).tau
    vert = lmi_delay_bound(NetworkDelayTest(system, "implicit", certificate="vertices"), exact, 1e-4)
    assert vert.tau <= d.bounds["implicit"].tau + 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("method,n_parts", [("implicit", 1), ("discretized", 1), ("descriptor", 1)])
def test_modal_and_network_formulations_agree(thesis_design, method, n_parts):
    """The thesis's Nn x Nn LMI and our per-mode LMIs give the same verdict on both sides of the
    modal bound (the network solves take seconds to a minute each, so two delays are tested)."""
    spec, d = thesis_design
    system = ModalSystem(F=spec.A - spec.B @ d.K, G=spec.B @ d.Phi @ d.K, spectrum=d.spectrum)
    key = "discretized_np1" if method == "discretized" else method
    tau = d.bounds[key].tau
    net = NetworkDelayTest(system, method, n_parts, "network", spec.laplacian)
    modal = NetworkDelayTest(system, method, n_parts, "modal")
    below, above = 0.98 * tau, 1.02 * tau
    assert modal(below)[0].verdict is Verdict.FEASIBLE
    assert net(below)[0].verdict is Verdict.FEASIBLE
    assert modal(above)[0].verdict is not Verdict.FEASIBLE
    assert net(above)[0].verdict is not Verdict.FEASIBLE
