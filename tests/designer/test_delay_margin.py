import math

import numpy as np
import pytest

from designer import graphs
from designer.characteristic import (characteristic_roots, crossings, delay_margin, spectral_abscissa,
                                   stability_intervals)


def test_scalar_delayed_integrator():
    # x' = -x(t - tau): margin pi / 2, crossing frequency 1
    a0, a1 = np.zeros((1, 1)), -np.ones((1, 1))
    assert delay_margin(a0, a1).tau == pytest.approx(math.pi / 2, rel=1e-12)
    (c,) = crossings(a0, a1)
    assert c.omega == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("topology,n", [("ring", 5), ("path", 6), ("complete", 4), ("star", 7)])
def test_scalar_consensus_margin_is_pi_over_2_lambda_max(topology, n):
    # x' = -L x(t - tau): every nonzero mode x' = -lambda x(t - tau) has margin pi / (2 lambda)
    spec = graphs.spectrum(graphs.laplacian(topology, n), topology)
    margin = min(delay_margin(np.zeros((1, 1)), -lam * np.ones((1, 1))).tau for lam in spec.nonzero)
    assert margin == pytest.approx(math.pi / (2 * spec.lambda_max), rel=1e-12)


def test_gkc_book_example():
    # Gu, Kharitonov & Chen: analytic delay limit 6.17258 (docs/readings.md#c5-sign)
    a0, a1 = np.array([[-2.0, 0.0], [0.0, -0.9]]), np.array([[-1.0, 0.0], [-1.0, -1.0]])
    assert delay_margin(a0, a1).tau == pytest.approx(6.17258, abs=5e-6)


def test_unstable_without_delay_and_delay_independent():
    assert delay_margin(np.array([[1.0]]), np.array([[-0.5]])).tau == 0.0
    # |a1| < -a0: stable for every delay (no root ever reaches the axis)
    assert delay_margin(np.array([[-2.0]]), np.array([[1.0]])).tau == math.inf
    assert delay_margin(np.array([[-1.0]]), np.zeros((1, 1))).tau == math.inf


def _margin_by_sign_change(a0, a1, hi, steps=400):
    """Independent estimate: first grid delay with a positive spectral abscissa, then bisection."""
    grid = np.linspace(hi / steps, hi, steps)
    for lo_t, hi_t in zip(np.r_[0.0, grid[:-1]], grid):
        if spectral_abscissa(a0, a1, hi_t) > 0:
            lo, up = lo_t, hi_t
            for _ in range(50):
                mid = 0.5 * (lo + up)
                lo, up = (mid, up) if spectral_abscissa(a0, a1, mid) < 0 else (lo, mid)
            return 0.5 * (lo + up)
    return math.inf


def _stable_pair(rng, n=3):
    a0 = rng.normal(size=(n, n)) - 3.0 * np.eye(n)
    a1 = rng.normal(size=(n, n)) * 3.0
    while np.max(np.linalg.eigvals(a0 + a1).real) >= 0:
        a1 *= 0.5
    return a0, a1


@pytest.mark.parametrize("seed", range(10))
def test_frequency_crossing_agrees_with_spectral_discretisation(seed):
    # Each seed draws pairs until one crosses (finite margin): every seed checks a crossing. The
    # pairs stable for every delay on the way are checked to be stable at a spread of delays.
    rng = np.random.default_rng(seed)
    for _ in range(100):
        a0, a1 = _stable_pair(rng)
        tau = delay_margin(a0, a1).tau
        if not math.isinf(tau):
            break
        assert all(spectral_abscissa(a0, a1, t) < 0 for t in (0.3, 1.0, 3.0, 10.0))
    assert not math.isinf(tau), "no crossing pair in 100 draws"
    assert _margin_by_sign_change(a0, a1, hi=1.5 * tau, steps=60) == pytest.approx(tau, rel=1e-7)
    # at the margin the rightmost root sits on the imaginary axis
    assert abs(spectral_abscissa(a0, a1, tau)) < 1e-8


def test_roots_satisfy_the_characteristic_equation():
    a0 = np.array([[0.0, 1.0], [-3.0, -4.0]])
    a1 = np.array([[0.0, 0.0], [-7.0, -9.0]])
    tau = 0.15
    for s in characteristic_roots(a0, a1, tau, count=4):
        det = np.linalg.det(s * np.eye(2) - a0 - a1 * np.exp(-s * tau))
        assert abs(det) < 1e-8 * max(1.0, abs(s) ** 2)


def test_stability_intervals_of_a_delay_stabilised_oscillator():
    # x'' = -k1 x + k2 x(t - tau): unstable at tau = 0 (pure oscillator plus feedback), stable on a
    # window of delays (the mechanism of chapter 5); the window edges are crossings.
    a0 = np.array([[0.0, 1.0], [-2.0, 0.0]])
    a1 = np.array([[0.0, 0.0], [1.0, 0.0]])
    intervals = stability_intervals(a0, a1, 5.0)
    assert intervals, "some delay window must stabilise"
    # at tau = 0 the loop is a pure oscillator (roots +-j); every small delay adds damping
    assert abs(spectral_abscissa(a0, a1, 0.0)) < 1e-12
    assert intervals[0].lo == 0.0 and spectral_abscissa(a0, a1, 1e-3) < 0
    for iv in intervals:
        assert spectral_abscissa(a0, a1, 0.5 * (iv.lo + iv.hi)) < 0
        if iv.hi < 5.0:  # just past the window's end the loop is unstable
            assert spectral_abscissa(a0, a1, iv.hi * (1 + 1e-3)) > 0
    gaps = [(x.hi, y.lo) for x, y in zip(intervals[:-1], intervals[1:])]
    for lo, hi in gaps:
        assert spectral_abscissa(a0, a1, 0.5 * (lo + hi)) > 0
