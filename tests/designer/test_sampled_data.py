"""The sampled-data loop of the live agents: its exact margin against brute-force simulations."""

import math

import numpy as np
import pytest
import scipy.linalg as sla

from designer import distributed_lqr, graphs, models
from designer.laws import LinearDelayLaw
from designer.sampled_data import LiftedLoop, read_offsets, sampled_data_margin, simulate_ticks

RATE = 200.0
T = 1.0 / RATE


@pytest.fixture(scope="module")
def ring():
    a, b = models.double_integrator_2d()
    return distributed_lqr(a, b, graphs.laplacian("ring", 5), 10.0, 25.0, 1.0)


def brute_force_growth(d, ticks_delay: int, steps: int = 30000) -> float:
    """x[k+1] = Phi x[k] + Gamma u[k], u = -K x[k] - Phi K L x[k - d], written out here: the ratio of the
    disagreement's norm at the end to that at the middle (below 1: it decays)."""
    e = sla.expm(np.block([[d.A, d.B], [np.zeros((2, 6))]]) * T)
    phi, gam = e[:4, :4], e[:4, 4:]
    lap, k, g = d.laplacian, d.K, d.Phi @ d.K
    x = np.zeros((5, 4))
    x[:, :2] = np.random.default_rng(1).uniform(-5, 5, (5, 2))
    hist = [x.copy()] * (ticks_delay + 1)
    norms = []
    for _ in range(steps):
        u = -x @ k.T - (lap @ hist[-1 - ticks_delay]) @ g.T
        x = x @ phi.T + u @ gam.T
        hist = (hist + [x.copy()])[-(ticks_delay + 1):]
        norms.append(np.linalg.norm(x - x.mean(axis=0)))
    return norms[-1] / norms[steps // 2]


def test_the_hold_margin_is_where_the_brute_force_loop_turns_unstable(ring):
    m = sampled_data_margin(ring, RATE)
    d_star = round(m.tau / T)  # stable reading d* ticks back, unstable at d* + 1
    assert m.tau == pytest.approx(d_star * T, abs=1e-9)
    assert brute_force_growth(ring, d_star) < 0.1
    assert brute_force_growth(ring, d_star + 1) > 2.0
    # within a few control periods of the continuous loop's margin, and below it
    assert ring.exact.tau - 3 * T < m.tau < ring.exact.tau


def test_the_modal_and_the_network_lifted_systems_agree(ring):
    loop = LiftedLoop(ring.A, ring.B, ring.law, ring.laplacian, RATE)
    for tau in (0.05, 0.14, 0.1975):
        assert loop._modal_radius(read_offsets(tau, T, 0, 0, False, False)) == pytest.approx(
            loop._network_radius(tau), rel=1e-9)


def test_linear_interpolation_moves_the_margin_between_the_hold_steps(ring):
    hold = sampled_data_margin(ring, RATE).tau
    lin = sampled_data_margin(ring, RATE, interpolation="linear")
    assert hold < lin.tau < ring.exact.tau
    loop = LiftedLoop(ring.A, ring.B, ring.law, ring.laplacian, RATE, "linear")
    assert loop.radius(lin.tau - 1e-6) < 1 < loop.radius(lin.tau + 1e-6)


def test_simulate_ticks_is_the_lifted_recursion(ring):
    """The tick-by-tick run and the lifted matrix agree on the decay rate they imply."""
    x0 = np.zeros((5, 4))
    x0[:, :2] = np.random.default_rng(2).uniform(-5, 5, (5, 2))
    tau = 0.14
    traj = simulate_ticks(ring.A, ring.B, np.eye(4), ring.law, ring.laplacian, x0, RATE, 40.0,
                          lambda i, j, t: tau)
    dev = np.linalg.norm((traj.x - traj.x.mean(axis=1, keepdims=True)).reshape(len(traj.t), -1), axis=1)
    k1, k2 = int(20 * RATE), int(40 * RATE)
    fitted = -math.log(dev[k2] / dev[k1]) / (k2 - k1) / T
    predicted = LiftedLoop(ring.A, ring.B, ring.law, ring.laplacian, RATE).rate(tau)
    assert fitted == pytest.approx(predicted, rel=0.05)


def test_a_window_of_stability_has_two_edges():
    # x'' = 0.1 x' - 2 x + x(t - tau): unstable without delay, stable on the window (0.100, 1.718) s of
    # the continuous loop (delay_margin); sampled at 50 Hz the window keeps both edges, each within a
    # few periods
    law = LinearDelayLaw(F0=[[2.0, -0.1]], F1=[[1.0, 0.0]], G=[[0.0, 0.0]])
    a, b = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    design = type("D", (), {"A": a, "B": b, "law": law, "laplacian": graphs.laplacian("path", 2)})()
    m = sampled_data_margin(design, 50.0, tau_max=2.5)
    assert m.tau == 0.0 and len(m.intervals) == 1  # unstable at the smallest delays, stable on one window
    lo, hi = m.intervals[0]
    period = 1 / 50.0
    assert abs(lo - 0.10017) < 3 * period and abs(hi - 1.71786) < 3 * period  # near the continuous window
    loop = LiftedLoop(a, b, law, design.laplacian, 50.0)
    assert loop.radius(0.5 * (lo + hi)) < 1 < loop.radius(hi + 0.01) and loop.radius(lo - 0.01) > 1
