import numpy as np
import pytest

from zennet.clock import RunClock, estimate_offset
from zennet.codec import Sample
from zennet.delay_line import DelayLine
from zennet.delay_models import FixedDelay, SinusoidDelay

PERIOD = 0.005


def sample(k: int, value: float | None = None) -> Sample:
    t = k * PERIOD
    return Sample("r", 1, k, t, k, (t if value is None else value,), t)


def test_hold_uses_the_latest_sample_due_and_reports_its_age():
    line = DelayLine(FixedDelay(0.1), stale_after=1.0)
    for k in range(100):
        line.push(sample(k), recv_time=k * PERIOD + 0.002)  # 2 ms latency, below the target
    used = line.value_at(0.4)
    assert used.sample.t == pytest.approx(0.3)
    assert used.age == pytest.approx(0.1)
    used = line.value_at(0.4012)
    assert used.sample.t == pytest.approx(0.3) and used.age == pytest.approx(0.1012)
    assert line.counters["late"] == 0


def test_never_used_before_its_target_delay():
    line = DelayLine(FixedDelay(0.1), stale_after=1.0)
    for k in range(100):
        line.push(sample(k), recv_time=k * PERIOD)
        for dt in (0.0, 0.0013, 0.0031):
            used = line.value_at(k * PERIOD + dt)
            if used.sample is not None:
                assert used.age >= 0.1 - 1e-12


def test_linear_interpolation_realises_the_target_exactly():
    line = DelayLine(SinusoidDelay(0.1, 0.05, 1.0), interpolate=True, stale_after=1.0)
    for k in range(400):
        line.push(sample(k), recv_time=k * PERIOD)
    for t in np.linspace(0.5, 1.9, 50):
        used = line.value_at(float(t))
        tau = 0.1 + 0.05 * np.cos(t)
        assert used.age == pytest.approx(tau)
        assert used.value[0] == pytest.approx(t - tau, abs=1e-12)  # y(t) = t interpolates exactly


def test_late_samples_are_counted():
    line = DelayLine(FixedDelay(0.02), stale_after=1.0)
    for k in range(10):
        line.push(sample(k), recv_time=k * PERIOD + 0.03)  # latency 30 ms > target 20 ms
    assert line.counters["late"] == 10


def test_a_sample_stored_after_the_read_that_needed_it_is_late():
    """The receiver stamps a sample, then waits for the lock while the tick reads: its latency looks
    in time, but the read at t - tau used an older sample. It counts as late."""
    for interpolate in (False, True):
        line = DelayLine(FixedDelay(0.02), interpolate=interpolate, stale_after=1.0)
        for k in range(5):
            line.push(sample(k), recv_time=k * PERIOD + 0.001)
        got = line.value_at(5 * PERIOD + 0.02)  # needs sample 5 (hold) or sample 6 (linear)
        assert got.age > 0.02 and line.counters["late"] == 0
        line.push(sample(5), recv_time=5 * PERIOD + 0.019)  # stamped in time, stored too late
        assert line.counters["late"] == 1
        line.push(sample(6), recv_time=6 * PERIOD + 0.001)  # ahead of every read: in time
        assert line.counters["late"] == 1


def test_out_of_order_duplicates_and_loss():
    line = DelayLine(FixedDelay(0.05), stale_after=1.0, loss=0.2, seed=7)
    kept = sum(line.push(sample(k), k * PERIOD) for k in range(1000))
    assert line.counters["lost"] + kept == 1000 and 150 < line.counters["lost"] < 250
    again = DelayLine(FixedDelay(0.05), stale_after=1.0, loss=0.2, seed=7)
    assert sum(again.push(sample(k), k * PERIOD) for k in range(1000)) == kept  # seeded
    plain = DelayLine(FixedDelay(0.05), stale_after=1.0)
    plain.push(sample(5), 0.0)
    assert not plain.push(sample(5), 0.0) and not plain.push(sample(3), 0.0)
    assert plain.counters["out_of_order"] == 2


def test_stale_neighbour_hold_or_drop():
    for policy in ("hold", "drop"):
        line = DelayLine(FixedDelay(0.01), stale_after=0.05, stale_policy=policy)
        for k in range(10):
            line.push(sample(k), k * PERIOD)
        fresh = line.value_at(0.05)
        assert not fresh.stale and fresh.value is not None
        silent = line.value_at(0.2)
        assert silent.stale and line.counters["stale"] == 1
        assert (silent.value is None) == (policy == "drop")


def test_clock_offset_estimate_takes_the_fastest_exchange():
    true_offset = 12.5
    exchanges = []
    for up, down in ((0.004, 0.001), (0.0005, 0.0005), (0.002, 0.009)):
        t1 = 100.0
        t2 = t1 + up + true_offset
        t3 = t1 + up + down
        exchanges.append((t1, t2, t3))
    est = estimate_offset(exchanges)
    assert est.offset == pytest.approx(true_offset, abs=est.error_bound)
    assert est.error_bound == pytest.approx(0.0005)
    clock = RunClock(t0=100.0, offset=0.0)
    assert clock.to_local(clock.now()) == pytest.approx(clock.now() + 100.0, abs=1e-3)


def test_offset_over_a_zenoh_queryable():
    import time

    from zennet.clock import measure_offset, serve_clock
    from zennet.session import free_port, loopback, open_session

    a_port = free_port()
    reference = RunClock(t0=time.monotonic() - 50.0)  # the launcher's run clock reads 50 s
    local = RunClock(t0=time.monotonic())  # an agent whose own clock reads 0
    with open_session(loopback(a_port)) as a, open_session(loopback(0, a_port)) as b:
        q = serve_clock(a, "c", reference)
        time.sleep(0.5)
        est = measure_offset(b, "c", local)
        q.undeclare()
    assert est.offset == pytest.approx(50.0, abs=max(est.error_bound, 1e-3))
    assert est.error_bound < 0.01
