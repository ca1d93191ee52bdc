"""The MCAP layout: a killed writer's file is recovered up to its last complete chunk."""

import json

import numpy as np
from mcap.reader import make_reader

from agents.recording import CHUNK_SIZE, McapRecorder, last_tick, read_run


def _write(path, ticks: int) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    xs = []
    with McapRecorder(path, "live", "r", [0]) as rec:
        for k in range(ticks):
            x = rng.standard_normal(4)
            xs.append(x)
            rec.tick(0, k, k * 0.005, x, x[:2], x, [{"sender": 1, "seq": k, "sample_time": k * 0.005, "age": 0.14,
                                                   "target": 0.14, "value": x.tolist()}])
    return xs


def test_finished_file_reads_whole(tmp_path):
    xs = _write(tmp_path / "a.mcap", 500)
    rec = read_run(tmp_path / "a.mcap")
    assert not rec.recovered and len(rec.t[0]) == 500
    np.testing.assert_array_equal(rec.x[0], np.array(xs))


def test_truncated_file_is_recovered_up_to_the_cut(tmp_path):
    xs = _write(tmp_path / "a.mcap", 3000)
    data = (tmp_path / "a.mcap").read_bytes()
    with open(tmp_path / "a.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = [(c.chunk_start_offset + c.chunk_length, (c.message_end_time - c.message_start_time) // 5_000_000 + 1)
              for c in summary.chunk_indexes]
    assert sum(n for _, n in chunks) == 3000 and all(c.uncompressed_size <= 2 * CHUNK_SIZE
                                                     for c in summary.chunk_indexes)
    for frac in (0.3, 0.77):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])  # as a SIGKILL mid-chunk leaves it
        rec = read_run(cut)
        got = len(rec.t[0])
        assert rec.recovered and rec.metadata["kind"] == "live"
        # exactly the messages of the chunks that end before the cut (from the full file's index)
        assert got == sum(n for end, n in chunks if end <= len(data) * frac)
        assert 0 < got < 3000  # and what the cut hit is gone
        np.testing.assert_array_equal(rec.x[0], np.array(xs[:got]))  # a prefix, bit for bit
        np.testing.assert_array_equal(rec.t[0], np.arange(got) * 0.005)


def test_a_sample_received_just_before_t0_is_recorded_and_the_wire_log_finishes(tmp_path):
    from agents.recorder import _handle
    from agents.recording import EVENTS_TOPIC, McapFile, read_messages, wire_topic
    from zennet import codec, keys

    topics = {wire_topic(0): "zennet.WireSample", EVENTS_TOPIC: "zennet.Event"}
    wire = McapFile(tmp_path / "wire.mcap", "wire", "r1", [0], topics)
    stats = {"wire_samples": 0, "before_start": 0, "rejected": 0, "events": 0}
    for received, sent in ((-2e-5, -3e-5), (0.01, 0.0099)):  # the first: the recorder's clock a hair behind
        data = codec.encode(codec.Sample("r1", 0, int(received > 0), max(received, 0.0), 0, (1.0,), sent))
        _handle(("y", keys.output("r1", 0), data, received), "r1", wire, 10.0, stats)
    wire.close()
    _, messages, recovered = read_messages(tmp_path / "wire.mcap")
    assert not recovered and stats["wire_samples"] == 2
    assert [m["receive"] for _, _, m in messages] == [-2e-5, 0.01]  # the real receive times are kept


_WRITER = """
import json, sys
from agents.recording import McapRecorder
from zennet.session import StopRequest
stop = StopRequest().install()
rec = McapRecorder(sys.argv[1], "live", "r1", [0])
k = 0
print("ready", flush=True)
while not stop.is_set():
    used = [{"sender": j, "seq": k, "sample_time": 0.005 * k, "age": 0.1, "target": 0.1, "value": [0.1 * k] * 4,
             "stale": False, "for": j} for j in range(4)]
    rec.tick(0, k, 0.005 * k, [1.0] * 4, [0.5], [0.0] * 4, used)
    k += 1
rec.close()
json.dump({"ticks": k}, open(sys.argv[1] + ".json", "w"))
"""


def test_sigterm_in_the_middle_of_writing_ends_between_two_ticks_with_a_finished_file(tmp_path):
    """The agents' loop pattern: SIGTERM at a random moment of a writing loop. With a StopRequest the
    loop ends between two ticks and the file is finished and indexed. With SystemExit raised inside
    a write (and the file closed in a ``finally``), files could end with an index that missed a
    chunk."""
    import random
    import signal
    import subprocess
    import sys
    import time

    from tests.agents.test_launch import ROOT

    rng = random.Random(3)
    for n in range(8):
        path = tmp_path / f"w{n}.mcap"
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(path)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.2, 0.6))  # many 64 KiB chunks: the signal lands anywhere in the writer
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
        ticks = json.loads(path.with_name(path.name + ".json").read_text())["ticks"]
        rec = read_run(path)
        assert not rec.recovered and len(rec.t[0]) == ticks > 100


def test_a_finished_file_with_a_damaged_chunk_gives_each_message_once_up_to_the_damage(tmp_path):
    """The indexed read gives messages until it meets the damaged chunk; the record-by-record
    reader then takes over and gives only what the indexed read had not given yet."""
    from agents.recording import MessageScan

    xs = _write(tmp_path / "a.mcap", 3000)
    data = bytearray((tmp_path / "a.mcap").read_bytes())
    with open(tmp_path / "a.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    bad = chunks[len(chunks) // 2]
    before = sum((c.message_end_time - c.message_start_time) // 5_000_000 + 1 for c in chunks
                 if c.chunk_start_offset < bad.chunk_start_offset)
    mid = bad.chunk_start_offset + bad.chunk_length // 2
    data[mid:mid + 64] = bytes(64)  # zeros in the middle of its compressed records
    (tmp_path / "b.mcap").write_bytes(bytes(data))
    scan = MessageScan(tmp_path / "b.mcap")
    ticks = [doc["tick"] for _, schema, _, doc in scan if schema == "zennet.AgentTick"]
    assert scan.recovered and scan.metadata["kind"] == "live"
    assert ticks == list(range(before))  # in order, none twice, all of them up to the damage
    rec = read_run(tmp_path / "b.mcap")
    np.testing.assert_array_equal(rec.x[0], np.array(xs[:before]))


def test_last_tick_is_the_full_readers_last_tick_of_the_newest_segment_with_one(tmp_path):
    """What a restarted agent resumes from, against read_run of the same bytes: a finished file,
    files cut by a kill at two places, a newer segment cut before its first chunk, no file."""
    xs = _write(tmp_path / "agent-0.mcap", 3000)
    data = (tmp_path / "agent-0.mcap").read_bytes()
    assert last_tick(tmp_path, 0)["tick"] == 2999 and last_tick(tmp_path, 0)["x"] == xs[-1].tolist()
    for frac in (0.3, 0.77):
        (tmp_path / "agent-0.mcap").write_bytes(data[: int(len(data) * frac)])
        full = read_run(tmp_path / "agent-0.mcap")
        got = last_tick(tmp_path, 0)
        assert full.recovered and got["tick"] == len(full.t[0]) - 1 < 2999
        assert got["x"] == full.x[0][-1].tolist() and got["t"] == full.t[0][-1]
    _write(tmp_path / "agent-0.r1.mcap", 50)  # its process was killed before a chunk was written
    (tmp_path / "agent-0.r1.mcap").write_bytes((tmp_path / "agent-0.r1.mcap").read_bytes()[:600])
    assert last_tick(tmp_path, 0)["tick"] == got["tick"]  # the segment before it
    assert last_tick(tmp_path, 1) is None


def test_the_scan_gives_the_libraries_log_time_order_also_when_chunks_overlap(tmp_path):
    """Messages written out of time order (the wire log's receive times from several threads, and
    worse: chunks whose time ranges overlap, ties included) come out as mcap's own log-time-ordered
    read gives them."""
    from agents.recording import EVENTS_TOPIC, McapFile, MessageScan, wire_topic

    rng = np.random.default_rng(5)
    topics = {wire_topic(0): "zennet.WireSample", EVENTS_TOPIC: "zennet.Event"}
    times = np.concatenate([np.arange(2000) * 1e-3 + rng.uniform(-0.05, 0.05, 2000),  # jittered, overlapping
                            rng.integers(0, 40, 300) * 0.05])  # late stragglers, many at equal times
    with McapFile(tmp_path / "w.mcap", "wire", "r", [0], topics, chunk_size=4096) as f:
        for k, t in enumerate(times):
            f.write(EVENTS_TOPIC, {"t": float(t), "kind": "alive", "agent": k, "detail": ""}, float(t), sequence=k)
    with open(tmp_path / "w.mcap", "rb") as fh:
        reader = make_reader(fh)
        assert len(reader.get_summary().chunk_indexes) > 20
        expected = [(m.log_time, json.loads(m.data)["agent"]) for _, _, m in reader.iter_messages(log_time_order=True)]
    scan = MessageScan(tmp_path / "w.mcap")
    got = [(log_time, doc["agent"]) for log_time, _, _, doc in scan]
    assert not scan.recovered and got == expected and len(got) == len(times)
    assert got != sorted(got, key=lambda m: m[1])  # the file really was out of order
