import numpy as np
import pytest

from zennet import delay_models as dm


def test_fixed_and_sinusoid():
    assert dm.FixedDelay(0.14)(3.0) == 0.14
    s = dm.SinusoidDelay(0.1, 0.05, 1.0)
    t = np.linspace(0, 20, 2001)
    np.testing.assert_allclose(s(t), 0.1 + 0.05 * np.cos(t))
    assert s.tau_min == pytest.approx(0.05) and s.tau_max == pytest.approx(0.15)


def test_uniform_is_seeded_bounded_and_rate_limited():
    a = dm.UniformDelay(0.05, 0.15, 0.05, seed=1, horizon=100)
    b = dm.UniformDelay(0.05, 0.15, 0.05, seed=1, horizon=100)
    c = dm.UniformDelay(0.05, 0.15, 0.05, seed=2, horizon=100)
    t = np.linspace(0, 100, 100001)
    np.testing.assert_array_equal(a(t), b(t))
    assert not np.array_equal(a(t), c(t))
    v = a(t)
    assert v.min() >= 0.05 and v.max() <= 0.15
    assert np.max(np.abs(np.diff(v) / np.diff(t))) <= 0.5 + 1e-9  # dtau/dt < 1: samples stay in order
    assert np.all(np.diff(t - v) > 0)
    # the walk covers the range
    assert v.min() < 0.06 and v.max() > 0.14


def test_trace_interpolates_and_validates():
    tr = dm.TraceDelay((0.0, 1.0, 2.0), (0.1, 0.2, 0.15))
    assert tr(0.5) == pytest.approx(0.15)
    assert tr(5.0) == pytest.approx(0.15)
    with pytest.raises(dm.DelayModelError, match="faster than time"):
        dm.TraceDelay((0.0, 0.1), (0.1, 0.3))
    with pytest.raises(dm.DelayModelError, match="increasing"):
        dm.TraceDelay((0.0, 0.0), (0.1, 0.1))


@pytest.mark.parametrize("kwargs,match", [
    (dict(mean=0.1, amplitude=0.2, omega=1.0), "negative"),
    (dict(mean=1.0, amplitude=0.5, omega=3.0), "faster than time"),
])
def test_sinusoid_rejections(kwargs, match):
    with pytest.raises(dm.DelayModelError, match=match):
        dm.SinusoidDelay(**kwargs)


def test_per_link_realisations_are_independent():
    base = dm.UniformDelay(0.05, 0.15, 0.05, seed=3, horizon=10)
    models = dm.per_link_models(base, [(0, 1), (1, 0)], seed=3)
    t = np.linspace(0, 10, 101)
    assert not np.array_equal(models[(0, 1)](t), models[(1, 0)](t))
