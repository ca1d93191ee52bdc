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
