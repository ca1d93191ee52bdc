"""The soak's memory verdict on series whose slopes are known."""

import numpy as np

from agents.bench_soak import FLAT_KIB_PER_MIN, is_flat, late_fits


def _series(rss, seconds=600.0, every=5.0):
    t = np.arange(0.0, seconds + every / 2, every)
    return [(float(a), float(rss(a))) for a in t]


def test_late_slopes_see_a_ramp_a_plateau_and_ignore_short_lived_processes():
    rng = np.random.default_rng(3)
    samples = {
        "flat@1": _series(lambda t: 140_000 + rng.normal(0, 40)),
        "ramp@2": _series(lambda t: 140_000 + 100.0 * t / 60),  # +100 KiB/min throughout
        "levels_off@3": _series(lambda t: 140_000 + 300.0 * min(t, 240.0) / 60),  # grows 4 min, then flat
        "killed@4": _series(lambda t: 140_000 + 500.0 * t / 60, seconds=200.0),  # lived a third of the run
    }
    fits = late_fits(samples, 600.0)
    late = {k: slope for k, (slope, _) in fits.items()}
    assert set(late) == {"flat@1", "ramp@2", "levels_off@3"}
    assert abs(late["flat@1"]) < 5 and abs(late["levels_off@3"]) < 1e-6
    assert abs(late["ramp@2"] - 100.0) < 1e-6
    assert not is_flat(late)
    del late["ramp@2"]
    assert is_flat(late) and not is_flat({}) and not is_flat({"x": FLAT_KIB_PER_MIN + 1})
    assert fits["ramp@2"][1] < 1e-6 and 0 < fits["flat@1"][1] < 5  # no scatter / 40 KiB of it
