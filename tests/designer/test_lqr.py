import numpy as np
import pytest

from designer import lqr
from tests.thesis import double_integrator_2d


def thesis_lqr():
    a, b = double_integrator_2d()
    return a, b, lqr.node_lqr(a, b, 10 * np.eye(4), np.eye(2))


def test_section_3_6_step_1():
    a, b, res = thesis_lqr()
    # (3.122), (3.123), (3.124) to their printed digits
    np.testing.assert_allclose(res.K, np.kron([[3.1623, 4.0404]], np.eye(2)), atol=5e-5)
    np.testing.assert_allclose(res.P, np.kron([[12.7767, 3.1623], [3.1623, 4.0404]], np.eye(2)), atol=1.5e-4)
    np.testing.assert_allclose(res.T_hat, np.kron([[1, 0], [0.7827, 1]], np.eye(2)), atol=5e-5)
    assert round(res.cost, 2) == 33.63  # node cost = Trace(P) (docs/readings.md#c3-node-cost)
    # Riccati residual (3.15) and K = R^-1 B' P (3.14)
    resid = res.P @ a + a.T @ res.P + 10 * np.eye(4) - res.P @ b @ b.T @ res.P
    assert np.abs(resid).max() < 1e-9
    np.testing.assert_allclose(res.K, b.T @ res.P, atol=1e-12)


def test_hat_coordinates_3_125_3_126():
    a, b, res = thesis_lqr()
    a_hat, b_hat, k_hat = lqr.in_hat_coordinates(res, a, b)
    np.testing.assert_allclose(a_hat, np.kron([[-0.7827, 1], [-0.6126, 0.7827]], np.eye(2)), atol=5e-5)
    np.testing.assert_allclose(b_hat, b)  # B is invariant under T-hat
    np.testing.assert_allclose(k_hat, np.kron([[0, 4.0404]], np.eye(2)), atol=5e-5)
    # (3.18): P-hat is block diagonal
    t_inv = np.linalg.inv(res.T)
    p_hat = t_inv.T @ res.P @ t_inv
    assert np.abs(p_hat[:2, 2:]).max() < 1e-12


def test_general_position_b_is_brought_to_regular_form():
    a, b, ref = thesis_lqr()
    rng = np.random.default_rng(3)
    s, _ = np.linalg.qr(rng.normal(size=(4, 4)))  # random orthogonal change of state coordinates
    a2, b2, q2 = s @ a @ s.T, s @ b, s @ (10 * np.eye(4)) @ s.T
    assert not lqr.is_regular_form(b2)
    res = lqr.node_lqr(a2, b2, q2, np.eye(2))
    t_r = res.T_r
    np.testing.assert_allclose(t_r @ t_r.T, np.eye(4), atol=1e-12)
    assert np.abs((t_r @ b2)[:2]).max() < 1e-12
    np.testing.assert_allclose(res.K, ref.K @ s.T, atol=1e-9)  # same controller, other coordinates
    a_hat, b_hat, k_hat = lqr.in_hat_coordinates(res, a2, b2)
    assert np.abs(k_hat[:, :2]).max() < 1e-9  # (3.19)
    assert np.abs(b_hat[:2]).max() < 1e-12


def test_model_errors():
    a, b = double_integrator_2d()
    with pytest.raises(lqr.ModelError, match="rank"):
        lqr.regular_form_transform(np.hstack([b[:, :1], b[:, :1]]))
    assert not lqr.controllable(a, b[:, :1])
    with pytest.raises(lqr.ModelError, match="detectable"):
        lqr.node_lqr(a, b, np.zeros((4, 4)), np.eye(2))
