import numpy as np
import pytest

from designer import costs, graphs
from tests.thesis import DENSE_LAPLACIAN, thesis_spec


def test_section_3_6_3_costs(thesis_design):
    spec, d = thesis_design
    assert round(d.cost_centralized, 2) == pytest.approx(751.20, abs=0.011)  # printed 751.19 (truncated)
    assert round(d.cost_closed_loop, 1) == 759.2  # Table 3.2: 759.1 (truncated), Table 3.4: 759.2
    # Printed 751.66; every reading gives 751.63 (docs/readings.md#c3-costs), so ours is pinned.
    assert round(d.cost_borrelli_keviczky, 2) == 751.63


def test_3_128_reduced_gain():
    spec = thesis_spec()
    _, k2 = costs.borrelli_keviczky_gains(spec.A, spec.B, spec.Q1, spec.Q2, spec.R, max_degree=2)
    np.testing.assert_allclose(k2, np.kron([[-2.0191, -2.0434]], np.eye(2)), atol=5e-5)


@pytest.mark.parametrize("lap", [graphs.laplacian("ring", 5), DENSE_LAPLACIAN, graphs.laplacian("path", 4)])
def test_modal_traces_equal_network_traces(lap):
    spec = thesis_spec(laplacian=lap)
    sp = graphs.spectrum(lap)
    a, b, q1, q2, r = spec.A, spec.B, spec.Q1, spec.Q2, spec.R
    k = np.kron([[3.1623, 4.0404]], np.eye(2))
    phi = 0.6 * np.eye(2)
    args = (sp.values, sp.multiplicities)
    assert costs.closed_loop_trace(a, b, k, phi, q1, q2, r, *args) == pytest.approx(
        costs.network_closed_loop_trace(a, b, k, phi, q1, q2, r, lap), rel=1e-10)
    assert costs.centralized_trace(a, b, q1, q2, r, *args) == pytest.approx(
        costs.network_centralized_trace(a, b, q1, q2, r, lap), rel=1e-10)
    dmax = graphs.max_degree(lap)
    assert costs.borrelli_keviczky_trace(a, b, q1, q2, r, dmax, *args) == pytest.approx(
        costs.network_borrelli_keviczky_trace(a, b, q1, q2, r, lap, dmax), rel=1e-10)
