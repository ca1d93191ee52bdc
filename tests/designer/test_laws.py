"""The one control-law step against the thesis's laws, written out here term by term."""

import numpy as np

from designer.chapter5 import OutputPlant
from designer.laws import LinearDelayLaw

RNG = np.random.default_rng(7)


def test_step_is_3_58_for_chapter_3():
    # (3.58): u_i = -K x_i(t) - Phi K sum_j (x_i(t - tau) - x_j(t - tau))
    k, phi = RNG.normal(size=(2, 4)), RNG.normal(size=(2, 2))
    x, xi_d, xj_d = RNG.normal(size=4), RNG.normal(size=4), RNG.normal(size=(3, 4))
    z = sum(xi_d - xj for xj in xj_d)
    law = LinearDelayLaw(F0=k, F1=np.zeros_like(k), G=phi @ k)
    expected = -k @ x - phi @ k @ sum(xi_d - xj for xj in xj_d)
    np.testing.assert_allclose(law.input(x, z), expected, rtol=1e-13, atol=1e-13)


def test_step_is_4_5_for_chapter_4_also_on_outputs():
    # (4.5): u_i = -K x_i(t) - H z_i(t - tau); with y = C x = x the output form is the same law
    k, h = RNG.normal(size=(2, 4)), RNG.normal(size=(2, 4))
    x, z = RNG.normal(size=4), RNG.normal(size=4)
    law = LinearDelayLaw(F0=k, F1=np.zeros_like(k), G=h)
    np.testing.assert_allclose(law.input(x, z), -k @ x - h @ z, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(law.on_outputs(np.eye(4)).input(x, z), -k @ x - h @ z, rtol=1e-12, atol=1e-12)


def test_step_is_5_9_for_chapter_5_on_positions():
    # (5.9): u_i = -K1 y_i(t) + K2 y_i(t - tau) + K2 (beta z_i(t - tau) + d_i), y = C x (positions)
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    b = np.zeros((4, 2))
    b[1, 0] = b[3, 1] = 1.0
    c = np.eye(4)[[0, 2]]
    k1, k2, beta = 7.9936, 4.8889, 0.1
    d = RNG.normal(size=(4, 2))
    plant = OutputPlant(a, b, c)
    law = plant.law(k1, k2, beta, d).on_outputs(c)  # as a live agent computes it, on outputs
    x, y_own_d, z_y = RNG.normal(size=4), RNG.normal(size=2), RNG.normal(size=2)
    expected = -k1 * (c @ x) + k2 * y_own_d + k2 * (beta * z_y + d[2])
    np.testing.assert_allclose(law.input(x, z_y, y_own_d, law.offset(2)), expected, rtol=1e-12, atol=1e-12)
    # the same law on states, as the reference simulator runs it
    state = plant.law(k1, k2, beta, d)
    xd = RNG.normal(size=4)
    zx = RNG.normal(size=4)
    np.testing.assert_allclose(state.input(x, zx, xd, state.offset(1)),
                               -k1 * (c @ x) + k2 * (c @ xd) + k2 * (beta * (c @ zx) + d[1]), rtol=1e-12, atol=1e-12)


def test_a_law_that_needs_more_than_the_output_is_refused():
    law = LinearDelayLaw(F0=np.ones((1, 2)), F1=np.zeros((1, 2)), G=np.array([[0.0, 1.0]]))
    try:
        law.on_outputs(np.array([[1.0, 0.0]]))  # G reads the second state, the output is the first
    except ValueError as exc:
        assert "output" in str(exc)
    else:
        raise AssertionError("a law on unpublished states was accepted")
