"""The public designer API as a notebook user calls it: array-likes in, frozen results out."""

import doctest
import importlib
import math
from types import SimpleNamespace

import numpy as np
import pytest

import designer
from designer import (delay_bound, delay_lqr, delay_margin, delayed_output_feedback, distributed_lqr, graphs,
                      models, network_delay_bounds, simulate, spectral_abscissa)
from designer.errors import InputError, ZennetError

GKC_A0 = [[-2.0, 0.0], [0.0, -0.9]]
GKC_A1 = [[-1.0, 0.0], [-1.0, -1.0]]


def test_every_name_in_all_is_exported():
    for name in designer.__all__:
        assert getattr(designer, name) is not None
    assert callable(designer.delay_margin) and callable(designer.simulate)  # functions, not modules


@pytest.fixture(scope="module")
def ring():
    a, b = models.double_integrator_2d()
    return a, b, graphs.laplacian("ring", 5)


@pytest.fixture(scope="module")
def ring_design(ring):
    a, b, lap = ring
    return distributed_lqr(a, b, lap, 10.0, 25.0, 1.0)


def test_the_thesis_ring_gives_phi_0_6736_and_its_margin(ring_design):
    d = ring_design
    np.testing.assert_allclose(np.diag(d.Phi), 0.6736, atol=5e-5)  # section 3.6
    assert d.cost_bound == pytest.approx(772.21, abs=0.01)
    assert d.exact.tau == pytest.approx(0.2040, abs=1e-4)
    doc = d.to_dict()
    assert doc["method"] == "lqr_two_step" and doc["delay_bounds"]["exact"] == pytest.approx(d.exact.tau)


def test_a_plant_object_is_taken_in_place_of_its_matrices(ring, ring_design):
    a, b, lap = ring
    d = distributed_lqr(SimpleNamespace(A=a, B=b), lap, Q1=10.0, Q2=25.0, R=1.0)
    np.testing.assert_allclose(d.Phi, ring_design.Phi, atol=1e-9)
    np.testing.assert_allclose(d.K, ring_design.K, atol=1e-12)


def test_gkc_margin_and_the_discretized_bound_of_the_book():
    m = delay_margin(GKC_A0, GKC_A1)
    assert m.tau == pytest.approx(6.17258, abs=5e-6) and m.kind == "crossing"
    assert float(m) == m.tau
    # at the margin the crossing root is j omega: the characteristic matrix is singular there
    t = np.array([[1j * m.omega, 0], [0, 1j * m.omega]]) - np.array(GKC_A0) - np.array(GKC_A1) * np.exp(-1j * m.omega * m.tau)
    assert abs(np.linalg.det(t)) < 1e-9
    assert delay_bound(GKC_A0, GKC_A1, "discretized", n_parts=1).tau == pytest.approx(6.0593, abs=1e-4)


def test_a_root_that_touches_the_axis_and_goes_back_is_the_margin():
    # s^2 + 2 s + 2 + (sqrt(2) s + sqrt(3)) e^{-s tau}: |P(j w)|^2 - |Q(j w)|^2 = (w^2 - 1)^2 >= 0, so a
    # root reaches the axis at w = 1 without crossing: stable on both sides of the touching delay
    a0 = np.array([[0.0, 1.0], [-2.0, -2.0]])
    a1 = np.array([[0.0, 0.0], [-math.sqrt(3), -math.sqrt(2)]])
    p, q = 1 + 2j, math.sqrt(3) + 1j * math.sqrt(2)  # P(j), Q(j)
    touch = (-np.angle(-p / q)) % (2 * math.pi)  # e^{-j tau} = -P(j) / Q(j)
    m = delay_margin(a0, a1)
    assert m.kind == "touch" and m.tau == pytest.approx(touch, rel=1e-12) and m.omega == pytest.approx(1.0)
    assert abs(spectral_abscissa(a0, a1, touch)) < 1e-9  # on the axis there
    assert spectral_abscissa(a0, a1, 0.97 * touch) < 0 and spectral_abscissa(a0, a1, 1.03 * touch) < 0
    assert m.touches[0] == pytest.approx(touch) and m.touches[1] == pytest.approx(touch + 2 * math.pi)


def test_unstable_at_every_delay_is_told_apart_from_a_stable_window():
    never = delay_margin([[1.0]], [[-0.5]])  # x' = x - 0.5 x(t - tau): unstable at every delay
    assert never.tau == 0.0 and never.intervals == () and not never.stable_window
    assert spectral_abscissa([[1.0]], [[-0.5]], 0.7) > 0
    window = delay_margin([[0.0, 1.0], [-2.0, 0.0]], [[0.0, 0.0], [1.0, 0.0]])  # chapter 5's mechanism
    assert window.tau == 0.0 and window.stable_window
    lo, hi = window.intervals[0].lo, window.intervals[0].hi
    assert spectral_abscissa([[0.0, 1.0], [-2.0, 0.0]], [[0.0, 0.0], [1.0, 0.0]], 0.5 * (lo + hi)) < 0


def test_network_bounds_lie_below_the_exact_margin(ring_design):
    nb = network_delay_bounds(ring_design, ("implicit", "exact"), tol=1e-3)
    assert 0.14 < nb.bounds["implicit"].tau < nb.exact.tau
    assert nb.taus()["implicit"] == nb.bounds["implicit"].tau and nb.taus()["descriptor"] is None


def test_delay_lqr_and_output_feedback_take_array_likes_and_objects(ring):
    a, b, lap = ring
    h = np.hstack([np.eye(2), np.eye(2)]).tolist()
    d4 = delay_lqr(SimpleNamespace(A=a, B=b), lap, 10.0, 1.0, h, method="delay_dependent_varying", tau_max=0.1)
    assert d4.exact.tau > 0.1 and d4.to_dict()["theorem"] == "Theorem 4.3.3"
    a5, b5 = models.double_integrator_2d_xv()
    c5 = np.eye(4)[[0, 2]]
    sq = [[3, 3], [-3, 3], [-3, -3], [3, -3]]
    kw = dict(beta=0.1, formation=sq, case="A", alpha=1.0, k1=(10, 30), k2=(5, 20), tau=(0.1, 0.5),
              max_evaluations=40)
    d5 = delayed_output_feedback(SimpleNamespace(A=a5, B=b5, C=c5), graphs.laplacian("ring", 4), **kw)
    again = delayed_output_feedback(a5, b5, c5, graphs.laplacian("ring", 4), **kw)
    assert (d5.k1, d5.k2, d5.tau) == (again.k1, again.k2, again.tau)
    traj = simulate(d5, d5.spec.formation, 2.0)  # starts in the formation, which is its equilibrium
    np.testing.assert_allclose(traj.x[-1], d5.spec.formation, atol=1e-9)


def test_simulate_runs_the_design_law(ring_design):
    rng = np.random.default_rng(3)
    x0 = np.zeros((5, 4))
    x0[:, :2] = rng.uniform(-5, 5, (5, 2))
    traj = simulate(ring_design, x0, 1.0, tau=0.1)
    k = 500  # t = 0.5 s: the recorded input is (3.58) on the delayed states, written out here
    xd = traj.x[k - 100]  # t - tau on the 1 ms grid
    lap = ring_design.laplacian
    u = np.stack([-ring_design.K @ traj.x[k, i]
                  - ring_design.Phi @ ring_design.K @ sum(xd[i] - xd[j] for j in range(5) if lap[i, j] < 0)
                  for i in range(5)])
    np.testing.assert_allclose(traj.u[k], u, atol=1e-10)
    with pytest.raises(ZennetError, match="tau"):
        simulate(ring_design, x0, 1.0)


@pytest.mark.parametrize("call,field", [
    (lambda: distributed_lqr([[0, 1], [0, 0]], [[0], [1]], [[1, -1], [-1, 1]], 1.0, 1.0, -1.0), "R"),
    (lambda: distributed_lqr([[0, 1, 0]], [[0], [1]], [[1, -1], [-1, 1]], 1.0, 1.0, 1.0), "A"),
    (lambda: distributed_lqr([[0, 1], [0, 0]], [[0], [1]], [[1, 0], [-1, 1]], 1.0, 1.0, 1.0), "Laplacian"),
    (lambda: distributed_lqr([[0, 1], [0, 0]], [[0], [1]], [[1, -1], [-1, 1]], 1.0, 1.0), "R"),
    (lambda: delay_bound(GKC_A0, GKC_A1, "gu"), "method"),
    (lambda: delay_margin([[1.0, 0.0]], [[1.0]]), "A0"),
])
def test_bad_input_is_one_error_naming_the_argument(call, field):
    with pytest.raises(InputError) as info:
        call()
    assert field in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("module", ["designer.characteristic", "designer.delay_bounds", "designer.distributed_lqr",
                                    "designer.delay_lqr", "designer.output_feedback", "designer.simulator",
                                    "designer.laws", "designer.sampled_data"])
def test_docstring_examples_run(module):
    mod = importlib.import_module(module)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0 and result.attempted > 0
