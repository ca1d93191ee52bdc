"""Trends of memory series (seconds, KiB): the soak's and the peers' slopes with their errors."""

from __future__ import annotations


def slope_fit(points: list[tuple[float, float]], skip_s: float = 60.0) -> tuple[float, float] | None:
    """Least-squares slope of (seconds, value) in value per minute, after the first ``skip_s``
    seconds (the warm-up: imports, the first connections), and its standard error
    s / sqrt(sum (t - mean t)^2), s^2 = sum of squared residuals / (n - 2); None with fewer than
    4 points."""
    import numpy as np

    pts = [(t, v) for t, v in points if v is not None]
    if not pts:
        return None
    arr = np.array([p for p in pts if p[0] >= pts[0][0] + skip_s], dtype=float)
    if len(arr) < 4:
        return None
    t, v = arr[:, 0] / 60.0, arr[:, 1]
    slope, intercept = np.polyfit(t, v, 1)
    resid = v - (slope * t + intercept)
    spread = float(np.sum((t - t.mean()) ** 2))
    stderr = float(np.sqrt(np.sum(resid ** 2) / (len(t) - 2) / spread)) if spread > 0 else float("inf")
    return float(slope), stderr


def slope_per_minute(points: list[tuple[float, float]], skip_s: float = 60.0) -> float | None:
    """The slope of :func:`slope_fit` alone."""
    fit = slope_fit(points, skip_s)
    return None if fit is None else fit[0]
