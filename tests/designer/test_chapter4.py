import math

import numpy as np
import pytest

from designer import chapter4 as c4
from designer import graphs
from designer.delay_lqr import Chapter4Spec, design_chapter4
from tests.thesis import DENSE_LAPLACIAN, double_integrator_2d

A, B = double_integrator_2d()
Q, R = 10 * np.eye(4), np.eye(2)
H1 = np.kron([[1.0, 1.0]], np.eye(2))  # (4.98)
SPECTRA = {
    "ring": graphs.spectrum(graphs.laplacian("ring", 5), "ring").values,
    "path": graphs.spectrum(graphs.laplacian("path", 5), "path").values,
    "dense": graphs.spectrum(DENSE_LAPLACIAN).values,
}


def gains(k: np.ndarray) -> tuple[float, float]:
    """(position gain, velocity gain); both axes must agree (identical decoupled problems), up to
    the solver's stopping point, which depends on the CPU: at h = 2 (4.112) up to 5.8e-4 apart."""
    np.testing.assert_allclose(k, np.kron([[k[0, 0], k[0, 2]]], np.eye(2)), atol=1e-3)
    return k[0, 0], k[0, 2]


@pytest.mark.parametrize("topo,h,printed", [
    ("ring", 1.0, (2.3931, 2.8428)),  # (4.101)
    ("path", 1.0, (2.3927, 2.8428)),  # (4.106): ring and path share lambda_max; ours are equal
    ("dense", 0.5, (4.6002, 4.6729)),  # (4.114)
])
def test_theorem_4_3_2(topo, h, printed):
    g = c4.delay_dependent_fixed(A, B, h * H1, Q, R, SPECTRA[topo], 5, tau=0.1, alpha0=3, alpha1=3)
    np.testing.assert_allclose(gains(g.K), printed, atol=6e-4)


@pytest.mark.parametrize("topo,h,printed", [
    ("ring", 1.0, (2.9779, 4.4182)),  # (4.103)
    ("path", 1.0, (2.9789, 4.4182)),  # (4.107): ours 2.9780, the same optimum as the ring's
    ("dense", 1.0, (2.7884, 4.6103)),  # (4.110)
    ("ring", 2.0, (3.6071, 5.9759)),  # (4.112)
    ("path", 2.0, (3.6071, 5.9759)),  # (4.112)
])
def test_theorem_4_3_3(topo, h, printed):
    g = c4.delay_dependent_varying(A, B, h * H1, Q, R, SPECTRA[topo], 5, tau_max=0.1)
    np.testing.assert_allclose(gains(g.K), printed, atol=1.2e-3)


@pytest.mark.parametrize("fn,topo,h", [
    ("fixed", "dense", 1.0), ("fixed", "ring", 2.0), ("fixed", "path", 2.0), ("fixed", "dense", 2.0),
    ("varying", "dense", 2.0),
])
def test_stated_infeasible_cases(fn, topo, h):
    with pytest.raises(c4.Chapter4Infeasible) as err:
        if fn == "fixed":
            c4.delay_dependent_fixed(A, B, h * H1, Q, R, SPECTRA[topo], 5, tau=0.1)
        else:
            c4.delay_dependent_varying(A, B, h * H1, Q, R, SPECTRA[topo], 5, tau_max=0.1)
    assert "lower H" in str(err.value) and "\n" not in str(err.value)


def test_lower_integer_alpha_infeasible_along_the_diagonal_only():
    for a in (1.0, 2.0):
        with pytest.raises(c4.Chapter4Infeasible):
            c4.delay_dependent_fixed(A, B, H1, Q, R, SPECTRA["ring"], 5, tau=0.1, alpha0=a, alpha1=a,
                                     thorough=False)
    # docs/readings.md#c4-fixed: off the diagonal a lower integer pair can be feasible
    feasible = []
    for a0 in (1.0, 2.0, 3.0):
        for a1 in (1.0, 2.0, 3.0):
            try:
                c4.delay_dependent_fixed(A, B, H1, Q, R, SPECTRA["ring"], 5, tau=0.1, alpha0=a0, alpha1=a1,
                                         thorough=False)
                feasible.append((a0, a1))
            except c4.Chapter4Infeasible:
                pass
    assert (3.0, 3.0) in feasible and any(min(p) < 3 for p in feasible)


def test_search_alpha_is_no_worse_than_the_default():
    base = c4.delay_dependent_fixed(A, B, H1, Q, R, SPECTRA["ring"], 5, tau=0.1)
    best = c4.search_alphas(A, B, H1, Q, R, SPECTRA["ring"], 5, tau=0.1)
    assert best.cost_bound <= base.cost_bound * (1 + 1e-9)


def test_search_alpha_finds_a_local_minimum_from_a_grid_without_the_default():
    # The grid holds neither (3, 3) nor the optimum: only the Nelder-Mead stage can beat the default,
    # and the point it returns must be no worse than its neighbours, each solved on its own.
    def bound(a0: float, a1: float) -> float:
        try:
            return c4.delay_dependent_fixed(A, B, H1, Q, R, SPECTRA["ring"], 5, 0.1, a0, a1).cost_bound
        except c4.Chapter4Infeasible:
            return math.inf

    best = c4.search_alphas(A, B, H1, Q, R, SPECTRA["ring"], 5, tau=0.1, grid=(0.5, 20.0))
    grid_best = min(bound(a0, a1) for a0 in (0.5, 20.0) for a1 in (0.5, 20.0))
    assert math.isfinite(grid_best) and best.cost_bound < grid_best * (1 - 1e-3)
    assert best.cost_bound <= bound(3.0, 3.0) * (1 + 1e-6)
    for f0, f1 in ((1.25, 1.0), (0.8, 1.0), (1.0, 1.25), (1.0, 0.8)):
        assert best.cost_bound <= bound(best.alpha0 * f0, best.alpha1 * f1) * (1 + 1e-4), (f0, f1)


def test_theorem_4_3_1_properties():
    ring = SPECTRA["ring"]
    ours = c4.delay_independent(A, B, H1, Q, R, ring, 5, tau=0.1)
    printed = c4.delay_independent(A, B, H1, Q, R, ring, 5, tau=0.1,
                                   fixed_k=np.kron([[11.5156, 13.7394]], np.eye(2)))  # (4.100)
    assert ours.cost_bound <= printed.cost_bound + 1e-6  # not worse than at the printed gains
    doc = design_chapter4(Chapter4Spec("delay_independent", A, B, H1, Q, R, graphs.laplacian("ring", 5),
                                       topology="ring")).to_dict()
    assert doc["stable_for_all_delays"] and doc["delay_bounds"]["exact"] == "inf"


@pytest.mark.parametrize("method,tau", [("delay_dependent_fixed", 0.1), ("delay_dependent_varying", 0.1)])
def test_certified_delays_are_below_the_exact_margin(method, tau):
    doc = design_chapter4(Chapter4Spec(method, A, B, H1, Q, R, graphs.laplacian("ring", 5), topology="ring",
                                       tau=tau, tau_max=tau)).to_dict()
    exact = doc["delay_bounds"]["exact"]
    assert not math.isinf(exact) and exact > tau
    if method == "delay_dependent_fixed":
        # the thesis: "do not attain a rendezvous and diverge once tau exceeds 0.6 s" (Fig. 4.9)
        assert 0.6 < exact < 0.7
