import numpy as np
import pytest

from designer import graphs, lqr
from designer.characteristic import is_hurwitz
from designer.distributed_gain import theorem_3_3_1
from tests.thesis import thesis_spec


def solve(spec, vertices=False):
    res = lqr.node_lqr(spec.A, spec.B, spec.Q1, spec.R)
    a_hat, b_hat, k_hat, q1_hat, q2_hat = lqr.in_hat_coordinates(res, spec.A, spec.B, spec.Q1, spec.Q2)
    sp = graphs.spectrum(spec.laplacian, spec.topology)
    gain = theorem_3_3_1(a_hat, b_hat, k_hat, q1_hat, q2_hat, spec.R, sp.values, sp.multiplicities,
                         vertices=vertices, n_agents=spec.n_agents,
                         max_degree=graphs.max_degree(spec.laplacian))
    return res, sp, gain


def test_theorem_3_3_1_reproduces_3_127_and_772_21():
    _, _, gain = solve(thesis_spec())
    np.testing.assert_allclose(gain.Phi, 0.6736 * np.eye(2), atol=1e-4)
    assert round(gain.cost_bound, 2) == 772.21


@pytest.mark.parametrize("q2,phi,atol", [(50.0, 1.0805, 2e-3), (75.0, 1.4126, 2e-2)])
def test_table_3_4_phi(q2, phi, atol):
    _, _, gain = solve(thesis_spec(Q2=q2 * np.eye(4)))
    # The optimum is flat in Phi, so the printed fourth digit is a solver stopping point, and where
    # Clarabel stops depends on the CPU (the two axes are identical problems): at Q2 = 50 I the axes
    # come out between 1.0799 and 1.0814, at Q2 = 75 I (status optimal_inaccurate) between 1.3981
    # and 1.4282.
    np.testing.assert_allclose(np.diag(gain.Phi), [phi, phi], atol=atol)


def test_bound_is_an_upper_bound_on_the_cost_and_stabilises(thesis_design):
    spec, design = thesis_design
    assert design.closed_loop_stable
    # (3.50) bounds J for initial states with identity covariance, i.e. Trace(Ps) (3.132)
    assert design.cost_closed_loop <= design.cost_bound
    assert design.cost_centralized <= design.cost_closed_loop


def test_vertex_variant_certifies_every_lambda_and_costs_more():
    spec = thesis_spec()
    res, sp, modal = solve(spec)
    _, _, vert = solve(spec, vertices=True)
    f, g = spec.A - spec.B @ res.K, spec.B @ vert.Phi @ res.K
    for lam in np.linspace(0.0, 2 * graphs.max_degree(spec.laplacian), 41):
        assert is_hurwitz(f - lam * g)
    assert vert.cost_bound >= modal.cost_bound - 1e-6  # one common W is more conservative


def test_invariant_under_an_orthogonal_change_of_coordinates():
    spec = thesis_spec()
    _, _, ref = solve(spec)
    s, _ = np.linalg.qr(np.random.default_rng(7).normal(size=(4, 4)))
    moved = thesis_spec(A=s @ spec.A @ s.T, B=s @ spec.B, Q1=s @ spec.Q1 @ s.T, Q2=s @ spec.Q2 @ s.T)
    _, _, gain = solve(moved)
    # Same problem in other coordinates; Clarabel's accuracy on this flat optimum is ~1e-5 relative
    # (seen: 772.2100 here, 772.2082 rotated), so the comparison allows that.
    np.testing.assert_allclose(gain.Phi, ref.Phi, atol=5e-4)
    assert gain.cost_bound == pytest.approx(ref.cost_bound, rel=2e-5)
