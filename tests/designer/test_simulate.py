import math

import numpy as np
import pytest

from designer.delay_bounds import network_spectral_abscissa
from designer.metrics import decay_rate
from designer.modal import ModalSystem
from designer.laws import LinearDelayLaw
from designer.errors import SimulationError
from designer.simulator import DelayInput, simulate_law as simulate
from tests.thesis import thesis_spec


def scalar_law(gain: float) -> LinearDelayLaw:
    return LinearDelayLaw(F0=np.zeros((1, 1)), F1=gain * np.ones((1, 1)), G=np.zeros((1, 1)))


def method_of_steps(t: float) -> float:
    """x' = -x(t - 1), x = 1 on [-1, 0], solved by the method of steps on [0, 3]."""
    if t <= 1:
        return 1 - t
    if t <= 2:
        return 1 - t + (t - 1) ** 2 / 2
    return 1 - t + (t - 1) ** 2 / 2 - (t - 2) ** 3 / 6


@pytest.mark.parametrize("dt", [1e-3, 1e-2, 0.04])
def test_scalar_dde_matches_the_method_of_steps(dt):
    traj = simulate(np.zeros((1, 1)), np.ones((1, 1)), scalar_law(-1.0), np.zeros((1, 1)),
                    np.ones((1, 1)), 3.0, dt, DelayInput.fixed(1.0))
    exact = np.array([method_of_steps(t) for t in traj.t])
    assert np.max(np.abs(traj.x[:, 0, 0] - exact)) < 1e-8


def thesis_loop(tau, duration, dt=1e-3, relative=True, seed=1):
    from designer.distributed_lqr import design_chapter3

    spec = thesis_spec(analysis_methods=())
    d = _design(spec, design_chapter3)
    law = LinearDelayLaw(F0=d.K, F1=np.zeros_like(d.K), G=(d.Phi @ d.K) if relative else np.zeros_like(d.K))
    rng = np.random.default_rng(seed)
    x0 = np.zeros((5, 4))
    x0[:, :2] = rng.uniform(-5, 5, (5, 2))
    traj = simulate(spec.A, spec.B, law, spec.laplacian, x0, duration, dt, DelayInput.fixed(tau))
    return spec, d, traj


_CACHE = {}


def _design(spec, fn):
    if "d" not in _CACHE:
        _CACHE["d"] = fn(spec)
    return _CACHE["d"]


def test_halving_dt_changes_the_trajectory_below_1e_6():
    _, _, coarse = thesis_loop(0.14, 3.0, dt=2e-3)
    _, _, fine = thesis_loop(0.14, 3.0, dt=1e-3)
    diff = np.max(np.abs(fine.x[::2] - coarse.x))
    assert diff / np.max(np.abs(coarse.x)) < 1e-6


def test_fitted_decay_rate_matches_the_spectral_abscissa():
    # At tau = 0.19 s the dominant root (-0.214 +- 9.85j, mode lambda = 3.618) is well apart from
    # the next (-0.83); at 0.14 s two real roots -0.828 and -0.875 would need minutes to separate.
    spec, d, traj = thesis_loop(0.19, 30.0)
    system = ModalSystem(F=spec.A - spec.B @ d.K, G=spec.B @ d.Phi @ d.K, spectrum=d.spectrum)
    sigma = network_spectral_abscissa(system, 0.19)
    assert decay_rate(traj.t, traj.x) == pytest.approx(-sigma, rel=0.02)


def test_stable_below_and_unstable_above_the_exact_margin(thesis_design):
    spec, full = thesis_design
    margin = full.exact.tau
    _, _, below = thesis_loop(0.95 * margin, 30.0)
    _, _, above = thesis_loop(1.05 * margin, 30.0)
    assert decay_rate(below.t, below.x) > 0
    assert decay_rate(above.t, above.x) < 0
    # the thesis's excess delay (Fig. 3.18): no rendezvous at 0.22 s
    _, _, excess = thesis_loop(0.22, 15.0)
    assert np.max(np.abs(excess.x[-1, :, :2])) > np.max(np.abs(excess.x[0, :, :2]))


def test_per_link_path_equals_shared_path_for_equal_delays():
    spec, d, shared = thesis_loop(0.14, 1.0)
    lap = spec.laplacian
    links = tuple((i, j) for i in range(5) for j in range(5) if lap[i, j] < 0)
    per_link = DelayInput(0.14, 0.14, links=links, per_link=lambda t: np.full(len(links), 0.14),
                          own=lambda t: np.full(5, 0.14))
    law = LinearDelayLaw(F0=d.K, F1=np.zeros_like(d.K), G=d.Phi @ d.K)
    traj = simulate(spec.A, spec.B, law, lap, shared.x[0], 1.0, 1e-3, per_link)
    np.testing.assert_allclose(traj.x, shared.x, atol=1e-12)
    np.testing.assert_allclose(traj.z, shared.z, atol=1e-12)


@pytest.mark.parametrize("tau", [0.1437, lambda t: 0.1237 + 0.03 * math.cos(5 * t)], ids=["fixed", "varying"])
def test_the_batched_shared_delay_path_equals_the_step_by_step_per_link_path(tau):
    """A shared delay of at least a step takes the batched path, per-link delays the step-by-step
    one: the same delays on every link and an own delayed term (F1) must give the same run, for a
    delay off the grid, fixed or varying (the batch then reads its first point's derivative)."""
    spec, d, _ = thesis_loop(0.14, 0.01)
    lap = spec.laplacian
    schedule = tau if callable(tau) else (lambda t: tau)
    low, high = (0.0937, 0.1537) if callable(tau) else (tau, tau)
    links = tuple((i, j) for i in range(5) for j in range(5) if lap[i, j] < 0)
    per_link = DelayInput(low, high, links=links, per_link=lambda t: np.full(len(links), schedule(t)),
                          own=lambda t: np.full(5, schedule(t)))
    law = LinearDelayLaw(F0=d.K, F1=0.3 * d.K, G=d.Phi @ d.K)
    x0 = np.random.default_rng(3).uniform(-5, 5, (5, 4))
    batched = simulate(spec.A, spec.B, law, lap, x0, 2.0, 1e-3, DelayInput(low, high, shared=schedule))
    stepwise = simulate(spec.A, spec.B, law, lap, x0, 2.0, 1e-3, per_link)
    for key in ("x", "u", "z"):
        np.testing.assert_allclose(getattr(batched, key), getattr(stepwise, key), rtol=0, atol=1e-12, err_msg=key)


def test_time_varying_delay_uses_the_schedule():
    tau = lambda t: 0.1 + 0.05 * np.cos(t)  # noqa: E731  (Fig. 3.14)
    spec, d, _ = thesis_loop(0.14, 0.01)
    law = LinearDelayLaw(F0=d.K, F1=np.zeros_like(d.K), G=d.Phi @ d.K)
    x0 = np.ones((5, 4))
    traj = simulate(spec.A, spec.B, law, spec.laplacian, x0, 5.0, 1e-3, DelayInput(0.05, 0.15, shared=tau))
    np.testing.assert_allclose(traj.tau, tau(traj.t), atol=1e-15)
    assert np.all(np.isfinite(traj.x))


def clock_integral(t: float, tau) -> float:
    """int_0^t max(s - tau(s), 0) ds for tau(s) = 0.1 + 0.05 cos s, in closed form: the delayed
    clock is 0 (the initial history) until s* = tau(s*), then s - tau(s)."""
    from scipy.optimize import brentq

    start = brentq(lambda s: s - tau(s), 0.0, 1.0)
    antiderivative = lambda s: s * s / 2 - 0.1 * s - 0.05 * np.sin(s)  # noqa: E731
    return antiderivative(t) - antiderivative(start)


def test_time_varying_delay_reads_the_state_at_t_minus_tau_of_t():
    # x1 is a clock (x1 = t, through x2 = 1), and x3' = x1(t - tau(t)): x3(t) is the integral of the
    # delayed clock, known in closed form. Ignoring the schedule's variation (tau = 0.1) moves x3(5)
    # by 0.05 sin 5 = -0.048, a delay off by one step (1 ms) by 5e-3, no delay by 0.5.
    tau = lambda t: 0.1 + 0.05 * np.cos(t)  # noqa: E731
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    law = LinearDelayLaw(F0=np.zeros((1, 3)), F1=np.array([[1.0, 0.0, 0.0]]), G=np.zeros((1, 3)))
    traj = simulate(A, B, law, np.zeros((1, 1)), np.array([[0.0, 1.0, 0.0]]), 5.0, 1e-3,
                    DelayInput(0.05, 0.15, shared=tau))
    for k in (1000, 3000, 5000):
        t = traj.t[k]
        assert traj.x[k, 0, 2] == pytest.approx(clock_integral(t, tau), abs=5e-4), t


def below_step_exact(t: float, tau: float) -> float:
    """x' = -x(t - tau), x = 1 on [-tau, 0]: the method of steps in closed form,
    x(t) = sum_{k=0}^{floor(t/tau)+1} (-1)^k (t - (k - 1) tau)^k / k!."""
    total, term_index = 0.0, int(t // tau) + 1
    for k in range(term_index + 1):
        base = t - (k - 1) * tau
        if base <= 0:
            break
        total += (-1) ** k * np.exp(k * np.log(base) - math.lgamma(k + 1))
    return total


def test_delay_below_the_step_is_extrapolated_accurately():
    # x' = -x(t - tau) with tau = dt / 2, against the exact solution: a delay ignored (tau = 0) or
    # off by a whole step would move x(2) by 1e-3 relative; the method achieves about 1e-7.
    dt, tau = 1e-3, 5e-4
    assert below_step_exact(3.0, 1.0) == pytest.approx(method_of_steps(3.0), abs=1e-12)
    traj = simulate(np.zeros((1, 1)), np.ones((1, 1)), scalar_law(-1.0), np.zeros((1, 1)), np.ones((1, 1)),
                    2.0, dt, DelayInput.fixed(tau))
    from designer.characteristic import characteristic_roots

    s = characteristic_roots(np.zeros((1, 1)), -np.ones((1, 1)), tau, count=1)[0].real
    assert traj.x[-1, 0, 0] == pytest.approx(np.exp(2 * s), rel=2e-3)
    exact = below_step_exact(2.0, tau)
    assert abs(exact - np.exp(-2.0)) / exact > 5e-4  # the delay is visible at this tolerance
    assert traj.x[-1, 0, 0] == pytest.approx(exact, rel=1e-6)


def test_rejections():
    with pytest.raises(SimulationError, match=">= 0"):
        simulate(np.zeros((1, 1)), np.ones((1, 1)), scalar_law(-1.0), np.zeros((1, 1)), np.ones((1, 1)),
                 1.0, 0.01, DelayInput(-0.1, 0.1, shared=lambda t: 0.0))
    with pytest.raises(SimulationError, match="whole number"):
        simulate(np.zeros((1, 1)), np.ones((1, 1)), scalar_law(-1.0), np.zeros((1, 1)), np.ones((1, 1)),
                 1.0005, 0.001 * 1.3, DelayInput.fixed(0.5))
