import numpy as np
import pytest

from designer import graphs
from designer.metrics import decay_rate, lqr_cost, settling_time, summary


def test_lqr_cost_of_a_known_exponential():
    # x_i(t) = e^{-t} e1 for two agents, u = 0: J = 2 * q * int_0^T e^{-2t} dt (L (x) Q2 vanishes)
    t = np.linspace(0, 5, 5001)
    x = np.zeros((t.size, 2, 2))
    x[:, :, 0] = np.exp(-t)[:, None]
    u = np.zeros((t.size, 2, 1))
    lap = graphs.laplacian("path", 2)
    j = lqr_cost(t, x, u, 3 * np.eye(2), 7 * np.eye(2), np.eye(1), lap)
    assert j == pytest.approx(2 * 3 * (1 - np.exp(-10)) / 2, rel=1e-6)


def test_decay_rate_of_oscillating_and_real_exponentials():
    t = np.linspace(0, 20, 20001)
    x = np.stack([np.exp(-0.7 * t) * np.cos(3 * t), np.exp(-0.7 * t) * np.sin(3 * t + 0.4)], axis=1)
    assert decay_rate(t, x[:, None, :]) == pytest.approx(0.7, rel=5e-3)
    assert decay_rate(t, np.exp(-1.3 * t)[:, None, None]) == pytest.approx(1.3, rel=1e-6)
    assert decay_rate(t, np.exp(0.2 * t)[:, None, None]) == pytest.approx(-0.2, rel=1e-6)


def test_settling_time_and_summary():
    t = np.linspace(0, 10, 10001)
    dev = np.exp(-t)
    assert settling_time(t, dev) == pytest.approx(np.log(100), abs=2e-3)
    assert settling_time(t, np.ones_like(t) * 2) is None
    x = np.zeros((t.size, 2, 2))
    x[:, 0, 0] = np.exp(-t)
    s = summary(t, x, np.zeros((t.size, 2, 1)), np.eye(2), np.zeros((2, 2)), np.eye(1),
                graphs.laplacian("path", 2), [0, 1])
    assert s["converged"] and s["settling_time"] == pytest.approx(np.log(100), abs=2e-3)
