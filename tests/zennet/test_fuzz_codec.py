"""Hostile input to the codec and the receiver: no crash, and every rejection is counted."""

import json

from hypothesis import given, settings, strategies as st

from zennet import keys
from zennet.codec import CodecError, Sample, decode, encode
from zennet.delay_line import DelayLine
from zennet.delay_models import FixedDelay
from zennet.receiver import Receiver

RUN = "fz"
GOOD = Sample(RUN, 1, 5, 0.025, 5, (1.0, 2.0), 0.025)

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70), st.booleans(),
                    st.text(max_size=3), st.none())
fields = st.fixed_dictionaries({}, optional={
    "v": st.one_of(st.just(1), numbers), "run": st.one_of(st.just(RUN), st.text(max_size=5), numbers),
    "sender": st.one_of(st.just(1), numbers), "seq": st.one_of(st.integers(0, 10**6), numbers),
    "t": numbers, "tick": numbers, "sent": numbers,
    "y": st.one_of(st.lists(numbers, max_size=6), numbers, st.lists(st.floats(), min_size=2000, max_size=2000)),
    "extra": numbers})


class FakeSample:
    def __init__(self, key: str, data: bytes) -> None:
        self.key_expr = key
        self.payload = type("P", (), {"to_bytes": lambda _self: data})()


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=4096))
def test_random_bytes_only_ever_raise_codec_errors(data):
    try:
        decode(data, run=RUN, dim=2)
    except CodecError as exc:
        assert exc.kind in ("malformed", "oversized", "schema", "run", "nonfinite")


@settings(max_examples=400, deadline=None)
@given(fields)
def test_structured_junk_is_rejected_by_kind_or_is_a_valid_sample(doc):
    data = json.dumps(doc, allow_nan=True).encode()
    try:
        s = decode(data, run=RUN, dim=2)
    except CodecError:
        return
    assert decode(encode(s), run=RUN, dim=2) == s  # what passes is a well-formed sample


@settings(max_examples=200, deadline=None)
@given(st.integers(1, len(encode(GOOD)) - 1))
def test_truncated_messages_are_malformed(cut):
    try:
        decode(encode(GOOD)[:cut], run=RUN, dim=2)
        raise AssertionError("a truncated message was accepted")
    except CodecError as exc:
        assert exc.kind == "malformed"


@settings(max_examples=100, deadline=None)
@given(st.lists(st.one_of(st.binary(max_size=300), fields.map(lambda d: json.dumps(d, allow_nan=True).encode()),
                          st.builds(lambda seq, t: encode(Sample(RUN, 1, seq, t, seq, (1.0, 2.0), t)),
                                    st.integers(0, 100), st.floats(-1e9, 1e9))),
                max_size=60),
       st.lists(st.sampled_from([keys.output(RUN, 1), keys.output(RUN, 2), "zennet/other/agent/1/y"]), min_size=60,
                max_size=60))
def test_receiver_counts_every_message_it_does_not_store(messages, keylist):
    line = DelayLine(FixedDelay(0.1), capacity=16)
    rx = Receiver(RUN, {1: line}, lambda: 1.0, dim=2)
    for data, key in zip(messages, keylist):
        rx(FakeSample(key, data))
    c = line.counters
    stored = c["received"]
    assert stored + c["out_of_order"] + c["future"] + sum(rx.drops.values()) == len(messages)
    assert len(line._samples) <= 16  # bounded memory, whatever arrives
