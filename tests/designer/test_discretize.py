import numpy as np
import pytest

from designer.discretize import ZohPlant, zoh
from designer.models import double_integrator_2d


def test_double_integrator_zoh_is_exact():
    a, b = double_integrator_2d()
    phi, gamma = zoh(a, b, 0.1)
    np.testing.assert_allclose(phi, np.eye(4) + 0.1 * a, atol=1e-15)
    np.testing.assert_allclose(gamma, np.vstack([0.005 * np.eye(2), 0.1 * np.eye(2)]), atol=1e-15)


def test_zoh_matches_a_fine_integration():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 2))
    x0, u = rng.normal(size=3), rng.normal(size=2)
    plant = ZohPlant(a, b)
    x = x0.copy()
    for _ in range(1000):  # Euler with a tiny step
        x = x + 1e-5 * (a @ x + b @ u)
    assert plant.step(x0, u, 0.01) == pytest.approx(x, rel=1e-4, abs=1e-6)


def test_an_oscillator_and_a_lag_match_their_closed_forms():
    # A non-nilpotent A: a truncated series would be off by about (w dt)^3 / 6 = 0.036 here.
    w, dt = 2.0, 0.3
    phi, gamma = zoh(np.array([[0.0, w], [-w, 0.0]]), np.array([[0.0], [1.0]]), dt)
    c, s = np.cos(w * dt), np.sin(w * dt)
    np.testing.assert_allclose(phi, [[c, s], [-s, c]], atol=1e-14)
    np.testing.assert_allclose(gamma, [[(1 - c) / w], [s / w]], atol=1e-14)
    k = 3.0
    phi, gamma = zoh(np.array([[-k]]), np.array([[2.0]]), dt)
    assert phi[0, 0] == pytest.approx(np.exp(-k * dt), abs=1e-15)
    assert gamma[0, 0] == pytest.approx(2.0 * (1 - np.exp(-k * dt)) / k, abs=1e-15)


def test_a_plant_stepped_with_changing_steps_uses_each_step_exactly():
    a, b = np.array([[0.0, 2.0], [-2.0, -0.1]]), np.array([[0.0], [1.0]])
    plant, x, u = ZohPlant(a, b), np.array([1.0, -0.5]), np.array([0.3])
    for dt in (0.01, 0.01, 0.013, 0.01, 0.2):  # the last step is reused; any other is not
        phi, gamma = zoh(a, b, dt)
        np.testing.assert_allclose(plant.step(x, u, dt), phi @ x + gamma @ u, atol=1e-15)
