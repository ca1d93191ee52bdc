"""Hostile sample streams into a delay line: bounded memory, no crash, every rejection counted."""

import math

from hypothesis import given, settings, strategies as st

from zennet.codec import Sample
import zennet.delay_line as delay_line
from zennet.delay_line import MAX_FUTURE, DelayLine
from zennet.delay_models import FixedDelay

times = st.one_of(st.floats(-1e12, 1e12), st.floats(0, 10), st.sampled_from([0.0, 1e15, -1e15]))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2**40), times, st.floats(0, 10)), max_size=200),
       st.lists(st.floats(-1e6, 1e6), max_size=20), st.booleans())
def test_any_stream_keeps_the_line_bounded_and_counted(stream, reads, interpolate):
    line = DelayLine(FixedDelay(0.1), interpolate=interpolate, capacity=32)
    accepted = 0
    for seq, t, recv in stream:
        accepted += line.push(Sample("r", 1, seq, t, seq, (t,), t), recv)
    c = line.counters
    assert c["received"] == accepted
    assert c["received"] + c["out_of_order"] + c["future"] + c["lost"] == len(stream)
    assert len(line) <= 32
    times_kept = line._times[line._start:]
    assert times_kept == sorted(times_kept) and len(set(times_kept)) == len(times_kept)
    for r in reads:
        got = line.value_at(r, prune=False)
        if got.value is not None:
            assert got.age is not None and got.age >= got.target - 1e-9
            assert all(math.isfinite(v) for v in got.value)


def test_a_sample_from_far_in_the_future_cannot_block_the_link():
    line = DelayLine(FixedDelay(0.1))
    assert not line.push(Sample("r", 1, 1, 1e9, 1, (0.0,), 0.0), recv_time=1.0)  # hostile timestamp
    assert line.counters["future"] == 1
    assert line.push(Sample("r", 1, 2, 1.0, 2, (1.0,), 1.0), recv_time=1.001)  # the link goes on
    assert line.push(Sample("r", 1, 3, 1.0 + MAX_FUTURE / 2, 3, (1.0,), 1.0), recv_time=1.002)
    assert line.counters["ahead"] == 1  # accepted, but a clock running ahead is visible


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.001, 0.05), min_size=1, max_size=300), st.lists(st.floats(0, 0.3), max_size=300),
       st.integers(2, 16), st.booleans())
def test_reads_match_a_brute_force_line_through_capacity_and_compaction(gaps, read_gaps, capacity, prune):
    """Every read equals the one a plain list of the last ``capacity`` samples gives, while the
    line prunes, drops past capacity and compacts its lists (COMPACT_AT made small)."""
    old = delay_line.COMPACT_AT
    delay_line.COMPACT_AT = 3
    try:
        line = DelayLine(FixedDelay(0.1), interpolate=False, capacity=capacity)
        kept: list[Sample] = []  # the reference: every sample received, the last `capacity` usable
        t, theta_read = 0.0, 0.0
        reads = iter(read_gaps)
        for seq, gap in enumerate(gaps):
            t += gap
            s = Sample("r", 1, seq, t, seq, (float(seq),), t)
            assert line.push(s, recv_time=t)
            kept.append(s)
            theta_read += next(reads, 0.0)
            now = theta_read + 0.1
            usable = kept[-capacity:]
            due = [x for x in usable if x.t <= theta_read + delay_line.TIME_EPS]
            got = line.value_at(now, prune=prune)
            if got.value is None:
                assert not due or (prune and due[-1].t < line._times[line._start])
            elif prune or due:
                assert due and got.sample == due[-1] and got.value == (float(due[-1].seq),)
            assert len(line) <= capacity
            assert len(line._times) <= 2 * capacity + 2 * delay_line.COMPACT_AT + 2
    finally:
        delay_line.COMPACT_AT = old
