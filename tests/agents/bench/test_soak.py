"""The soak's memory verdict on series whose slopes are known."""

import numpy as np

from agents.bench.soak import FLAT_KIB_PER_MIN, MIN_WINDOW_S, WARM_UP_S, is_flat, late_fits


def _series(rss, seconds=600.0, every=1.0, start=0.0):
    t = np.arange(start, seconds + every / 2, every)
    return [(float(a), float(rss(a - start))) for a in t]


def test_slopes_after_the_warm_up_see_a_ramp_a_plateau_and_ignore_young_processes():
    rng = np.random.default_rng(3)
    young = WARM_UP_S + MIN_WINDOW_S - 30.0  # 30 s short of a judged window
    samples = {
        "flat@1": _series(lambda t: 140_000 + rng.normal(0, 40)),
        "ramp@2": _series(lambda t: 140_000 + 100.0 * t / 60),  # +100 KiB/min throughout: a leak
        # +100 KiB/min for 5 minutes, then flat: a warm-up, however steep, is not a leak
        "warms_up@3": _series(lambda t: 140_000 + 100.0 * min(t, 300.0) / 60),
        "killed@4": _series(lambda t: 140_000 + 500.0 * t / 60, seconds=young),
        "restarted@5": _series(lambda t: 140_000 + 500.0 * t / 60, start=600.0 - young),
    }
    fits = late_fits(samples)
    late = {k: slope for k, (slope, _) in fits.items()}
    assert set(late) == {"flat@1", "ramp@2", "warms_up@3"}
    assert abs(late["flat@1"]) < 5 and abs(late["warms_up@3"]) < 1e-6
    assert abs(late["ramp@2"] - 100.0) < 1e-6
    assert is_flat(late) is False
    del late["ramp@2"]
    assert is_flat(late) is True and is_flat({"x": FLAT_KIB_PER_MIN + 1}) is False
    assert is_flat({}) is None  # nothing to judge is no verdict, neither way
    assert fits["ramp@2"][1] < 1e-6 and 0 < fits["flat@1"][1] < 5  # no scatter / 40 KiB of it


def test_a_leak_at_twice_the_threshold_is_caught_through_the_soaks_scatter():
    """With the scatter of a live agent's RSS (standard deviation 195 KiB, the largest seen,
    independent from sample to sample), the shortest judged window gives a standard error of
    about 17 KiB/min: a process that grows at twice the threshold is judged not flat in every
    one of 200 seeded draws, and one that is flat is judged flat in every draw. (At 1.5 times the
    threshold, 2 standard errors above it, some draws miss: the power the window has.)"""
    rng = np.random.default_rng(11)
    span = WARM_UP_S + MIN_WINDOW_S
    for _ in range(200):
        leak = _series(lambda t: 100_000 + 2.0 * FLAT_KIB_PER_MIN * t / 60 + rng.normal(0, 195), seconds=span)
        flat = _series(lambda t: 100_000 + rng.normal(0, 195), seconds=span)
        late = {k: v[0] for k, v in late_fits({"leak": leak, "flat": flat}).items()}
        assert is_flat({"leak": late["leak"]}) is False
        assert is_flat({"flat": late["flat"]}) is True
