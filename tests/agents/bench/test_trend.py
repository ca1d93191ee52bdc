"""agents.bench.trend: the slopes of memory series, against closed forms and scipy's linregress."""

import numpy as np
import pytest

from agents.bench import trend


def test_slope_per_minute_skips_the_warm_up_and_fits_a_line():
    pts = [(t, 100.0 + (500.0 if t < 60 else 2.0 * t)) for t in range(0, 300, 5)]  # 120 KiB/min after 60 s
    assert trend.slope_per_minute(pts) == pytest.approx(120.0)
    assert trend.slope_per_minute(pts[:14]) is None  # under 4 points after the first minute
    assert trend.slope_per_minute([(0.0, None), (70.0, None)]) is None


def test_slope_fit_gives_the_standard_error_of_the_slope():
    from scipy.stats import linregress

    rng = np.random.default_rng(11)
    pts = [(float(t), 100_000.0 + 0.5 * t + rng.normal(0, 150)) for t in range(0, 600, 5)]
    slope, stderr = trend.slope_fit(pts, skip_s=300.0)
    later = np.array([p for p in pts if p[0] >= 300.0])
    ref = linregress(later[:, 0] / 60.0, later[:, 1])  # an independent fit of the same window
    assert slope == pytest.approx(ref.slope) and stderr == pytest.approx(ref.stderr)
    assert abs(slope - 30.0) < 4 * stderr  # the true slope, 0.5 KiB/s, within the error it states
