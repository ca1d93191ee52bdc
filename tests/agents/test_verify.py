"""When verification may excuse a used sample that no log holds: only one sent as its process was killed.

The case: agent 2 (200 Hz) is SIGKILLed right after publishing seq 511; agent 1
gets it, the recorder and agent 3 do not, and agent 2's own file loses its last chunk (ticks up to
475 on record). Agent 1 then holds seq 511 for the rest of the run.
"""

import numpy as np

from agents.verify import died_unrecorded


def _log(ticks, recovered=True):
    return {"tick": np.asarray(ticks, int), "recovered": recovered}


def test_the_last_sample_of_a_killed_process_is_excused():
    own, wire, lost = _log(range(476)), list(range(511)), [2.568]
    assert died_unrecorded(own, wire, lost, 511, 2.555)
    assert died_unrecorded(own, wire, lost, 512, 2.560)  # two sends in the death window


def test_a_sample_inside_a_living_process_is_not_excused():
    own, lost = _log(range(476)), [2.568]
    wire = [q for q in range(511) if q != 300]
    assert not died_unrecorded(own, wire, lost, 300, 1.5)  # later samples are on the wire: it lived on
    assert not died_unrecorded(_log(range(476), recovered=False), list(range(511)), lost, 511, 2.555)
    assert not died_unrecorded(own, list(range(511)), [], 511, 2.555)  # its liveliness never went
    assert not died_unrecorded(own, list(range(511)), [2.5], 511, 2.555)  # sent after it was lost


def test_a_restart_bounds_the_death_window():
    # process 1 up to tick 511 (own file to 475), process 2 from tick 700 on
    own = _log([*range(476), *range(700, 800)])
    wire = [*range(511), *range(700, 800)]
    lost = [2.568, 9.0]  # lost at the kill, and again at the end
    assert died_unrecorded(own, wire, lost, 511, 2.555)
    assert not died_unrecorded(own, wire, lost, 750, 3.75)  # the restarted process is alive
    assert not died_unrecorded(own, [*range(511), 600, *range(700, 800)], lost, 511, 2.555)  # 600 on record


def test_the_wire_log_is_read_compact_with_the_last_record_of_a_seq_and_bad_payloads_marked(tmp_path):
    from agents.recording import EVENTS_TOPIC, McapFile, wire_topic
    from agents.verify import wire_log
    from zennet import codec

    topics = {wire_topic(0): "zennet.WireSample", wire_topic(1): "zennet.WireSample", EVENTS_TOPIC: "zennet.Event"}
    wire = McapFile(tmp_path / "wire.mcap", "wire", "r1", [0, 1], topics)
    rng = np.random.default_rng(3)
    sent = {}  # (sender, seq) -> the (t, y, latency) of its last record
    for k, (sender, seq) in enumerate([(0, 5), (1, 0), (0, 3), (0, 4), (1, 1), (0, 3)]):  # (0, 3) twice
        t, y, stamp, receive = 0.01 * seq, tuple(rng.normal(size=2)), 0.01 * k, 0.01 * k + 0.002 * (k + 1)
        data = codec.encode(codec.Sample("r1", sender, seq, t, seq, y, stamp)).decode()
        wire.write(wire_topic(sender), {"key": "k", "sender": sender, "seq": seq, "t": t, "stamp": stamp,
                                        "receive": receive, "payload": data}, receive)
        sent[(sender, seq)] = (t, y, 1e3 * (receive - stamp))
    wire.write(wire_topic(1), {"key": "k", "sender": 1, "seq": 2, "t": 0.02, "stamp": 0.1, "receive": 0.1,
                               "payload": "not a sample"}, 0.1)
    wire.write(EVENTS_TOPIC, {"kind": "lost", "agent": 0, "t": 0.05}, 0.11)
    wire.close()
    log = wire_log(tmp_path)
    assert log.samples == 6 and log.events == [{"kind": "lost", "agent": 0, "t": 0.05}] and not log.recovered
    assert list(log.seqs[0]) == [3, 4, 5] and list(log.seqs[1]) == [0, 1, 2]
    for (sender, seq), (t, y, _lat) in sent.items():
        row = log.find(sender, seq)
        assert log.ok[sender][row] and log.t[sender][row] == t and tuple(log.y[sender][row]) == y  # bit for bit
    assert log.find(0, 6) is None and log.find(2, 0) is None
    assert not log.ok[1][log.find(1, 2)]  # a payload that does not decode: on record, and marked
    assert sorted(log.latency_ms) == sorted([v[2] for v in sent.values()] + [0.0])
