"""The one MCAP layout of zennet runs, live or simulated, and its writer and reader.

Layout version 1 (JSON messages described by JSON Schema, readable by Foxglove and by ``mcap``):

- metadata record ``zennet.run``: ``layout_version``, ``kind`` ("simulated" | "live"), ``run_id``,
  ``agents`` (JSON list of the agent ids in this file), ``scenario`` (TOML text), ``design`` (JSON
  text), ``versions`` (JSON), ``clock`` (what log times mean);
- per agent i, topic ``/agent/<i>/tick`` (schema ``zennet.AgentTick``), one message per tick:
  tick index, time t on the run clock, state x, input u, relative information z, ``used``: for
  each neighbour j the sample used (sender, seq - null for the offline simulator, which
  interpolates - sample_time, age = t - sample_time, target = the scheduled delay; a live read
  that interpolated, ``interpolation = "linear"``, also ``later_seq`` and ``later_time``, the
  later sample, and has age = target), and for live
  runs ``timing`` (deadline, wake, late, and the agent's late and lost samples so far).
- ``wire.mcap`` (the recorder's view of a live run): topic ``/wire/agent/<j>/y`` (schema
  ``zennet.WireSample``), every output sample as received, with its payload (the exact bytes sent,
  as text), the sender's stamp (publish time) and the receive time on the recorder's run clock;
  topic ``/events`` (schema ``zennet.Event``): agents appearing and disappearing (liveliness).

Log and publish times are the run clock in nanoseconds (t = 0 at the start barrier). Chunks are
small (64 KiB) and schemas are registered before the first message, so a killed writer loses at
most the last chunk. An agent's writer holds a few KiB of messages and encodes them at once, in a
chunk made smaller by as much, so what it can lose stays one chunk's worth.
"""

from __future__ import annotations

import heapq
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from agents.mcap_index import pack_chunk_indexes
from zennet import jsonbytes

LAYOUT_VERSION = 1
PROFILE = "zennet"
CHUNK_SIZE = 64 * 1024
#: wire.mcap takes every sample of the run (1000 a second for 10 agents at 100 Hz): with 64 KiB
#: chunks its chunk index alone grew the recorder by ~56 KiB/min (soak); 512 KiB chunks cut that
#: 8-fold. A killed recorder loses at most its last chunk, about 1.5 s of wire samples at that rate
#: (the agents' own files are the run's record; the report counts what the wire log misses).
WIRE_CHUNK_SIZE = 512 * 1024
#: a live agent writes its ticks in batches of about this many bytes, in chunks this much smaller:
#: a killed agent still loses at most CHUNK_SIZE of ticks
AGENT_HOLD_BYTES = 8 * 1024

_VECTOR = {"type": "array", "items": {"type": "number"}}
_SAMPLE = {
    "type": "object",
    "properties": {"sender": {"type": "integer"}, "seq": {"type": ["integer", "null"]},
                   "sample_time": {"type": "number"}, "age": {"type": "number"},
                   "target": {"type": "number"},
                   "later_seq": {"type": "integer"}, "later_time": {"type": "number"}},
    "required": ["sender", "seq", "sample_time", "age", "target"],
}
SCHEMAS = {
    "zennet.AgentTick": {
        "title": "zennet.AgentTick", "type": "object",
        "properties": {
            "v": {"const": LAYOUT_VERSION}, "agent": {"type": "integer"}, "tick": {"type": "integer"},
            "t": {"type": "number"}, "x": _VECTOR, "u": _VECTOR, "z": _VECTOR,
            "used": {"type": "array", "items": _SAMPLE},
            "timing": {"type": "object", "properties": {
                "deadline": {"type": "number"}, "wake": {"type": "number"}, "late": {"type": "boolean"},
                "late_samples": {"type": "integer"}, "lost_samples": {"type": "integer"}}},
        },
        "required": ["v", "agent", "tick", "t", "x", "u", "z", "used"],
    },
}


WIRE_SAMPLE = {
    "title": "zennet.WireSample", "type": "object",
    "properties": {"key": {"type": "string"}, "sender": {"type": "integer"}, "seq": {"type": "integer"},
                   "t": {"type": "number"}, "stamp": {"type": "number"}, "receive": {"type": "number"},
                   "payload": {"type": "string"}},
    "required": ["key", "sender", "seq", "t", "stamp", "receive", "payload"],
}
EVENT = {
    "title": "zennet.Event", "type": "object",
    "properties": {"t": {"type": "number"}, "kind": {"type": "string"}, "agent": {"type": ["integer", "null"]},
                   "detail": {"type": "string"}},
    "required": ["t", "kind"],
}
SCHEMAS["zennet.WireSample"] = WIRE_SAMPLE
SCHEMAS["zennet.Event"] = EVENT


def tick_topic(agent: int) -> str:
    return f"/agent/{agent}/tick"


def wire_topic(sender: int) -> str:
    """The wire view of sender's output samples as the recorder received them."""
    return f"/wire/agent/{sender}/y"


EVENTS_TOPIC = "/events"


class McapFile:
    """One layout-1 file: the ``zennet.run`` metadata first, then JSON messages on registered
    topics. Schemas and channels are registered up front, chunks are small (a killed writer loses
    at most the last one); use as a context manager so the file is always finished. With
    ``hold_bytes`` messages are written in batches of about that many bytes, so a killed writer
    loses the open chunk and the batch: ``chunk_size + hold_bytes`` at most. ``finite``: the
    writer's caller has checked that every float of every message is finite (see
    :func:`zennet.jsonbytes.dumps`)."""

    def __init__(self, path: str | Path, kind: str, run_id: str, agents: Iterable[int],
                 topics: dict[str, str], scenario: str = "", design: dict | None = None,
                 versions: dict | None = None, clock: str = "simulation time, seconds from t = 0",
                 chunk_size: int = CHUNK_SIZE, hold_bytes: int = 0, finite: bool = False) -> None:
        self.path = Path(path)
        self._finite = finite
        self._held: list[tuple] = []  # messages not yet handed to the writer (``hold_bytes``)
        self._hold_bytes, self._batch = hold_bytes, 1
        self._stream = open(self.path, "wb")
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self.chunk_index = pack_chunk_indexes(self._writer)  # ~80 bytes per chunk, not ~0.5 KiB
        self._writer.start(profile=PROFILE, library=f"zennet layout {LAYOUT_VERSION}")
        self.agents = list(agents)
        self._writer.add_metadata("zennet.run", {
            "layout_version": str(LAYOUT_VERSION), "kind": kind, "run_id": run_id,
            "agents": json.dumps(self.agents), "scenario": scenario,
            "design": json.dumps(design or {}), "versions": json.dumps(versions or _versions()), "clock": clock})
        schema_ids = {name: self._writer.register_schema(name, "jsonschema", json.dumps(SCHEMAS[name]).encode())
                      for name in sorted(set(topics.values()))}
        self._channel = {topic: self._writer.register_channel(topic, "json", schema_ids[schema])
                         for topic, schema in topics.items()}
        self._closed = False

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def write(self, topic: str, doc: dict | Callable[[], dict], t: float, sequence: int = 0,
              publish_t: float | None = None) -> None:
        """One JSON message; log time t (run clock, s), publish time ``publish_t`` (default t).
        ``doc`` may be a function that makes the message, called when its batch is written.
        MCAP times are unsigned: a time before t0 (a sample the recorder receives a few µs before
        its own clock reaches t0, within the clock estimate's error) is logged at 0; the message
        keeps the real value. (A negative time would fail inside the write and leave the chunk,
        and with it the whole file, unfinishable.)"""
        ns = max(0, int(round(t * 1e9)))
        pub = ns if publish_t is None else max(0, int(round(publish_t * 1e9)))
        self._held.append((self._channel[topic], ns, pub, sequence, doc))
        if len(self._held) >= self._batch:
            self.flush()

    def flush(self) -> None:
        """Encode and hand the held messages to the writer, in one go: a live agent's tick costs
        several times more in a cold cache, a few ms after the last, than in a loop. The next batch
        holds about ``hold_bytes`` of messages the size of these (doc must not change until then)."""
        held, self._held = self._held, []
        size = 0
        for channel, ns, pub, sequence, doc in held:
            data = jsonbytes.dumps(doc() if callable(doc) else doc, finite=self._finite)
            size += len(data)
            self._writer.add_message(channel, log_time=ns, publish_time=pub, sequence=sequence, data=data)
        if self._hold_bytes and held:
            self._batch = max(1, self._hold_bytes * len(held) // max(size, 1))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self.flush()
            finally:
                self._writer.finish()
                self._stream.close()


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("zennet", "numpy", "scipy", "cvxpy", "clarabel", "eclipse-zenoh", "mcap", "rerun-sdk"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


class McapRecorder(McapFile):
    """The agents' ticks (one topic per agent); ``zennet simulate`` and live agents both use it."""

    def __init__(self, path: str | Path, kind: str, run_id: str, agents: Iterable[int],
                 scenario: str = "", design: dict | None = None, versions: dict | None = None,
                 clock: str = "simulation time, seconds from t = 0", hold_bytes: int = 0,
                 finite: bool = False) -> None:
        agents = list(agents)
        super().__init__(path, kind, run_id, agents, {tick_topic(i): "zennet.AgentTick" for i in agents},
                         scenario, design, versions, clock, chunk_size=CHUNK_SIZE - hold_bytes,
                         hold_bytes=hold_bytes, finite=finite)

    def tick(self, agent: int, tick: int, t: float, x, u, z, used: list[dict],
             timing: dict | None = None) -> None:
        """One control tick of one agent (x, u, z as sequences of floats)."""
        self.write(tick_topic(agent), tick_doc(agent, tick, t, x, u, z, used, timing), t, sequence=tick)


def tick_doc(agent: int, tick: int, t: float, x, u, z, used: list[dict], timing: dict | None = None) -> dict:
    """The ``zennet.AgentTick`` message of one tick (x, u, z as sequences of floats)."""
    doc = {"v": LAYOUT_VERSION, "agent": agent, "tick": tick, "t": t, "x": _floats(x), "u": _floats(u),
           "z": _floats(z), "used": used}
    if timing is not None:
        doc["timing"] = timing
    return doc


@dataclass(frozen=True)
class RunRecord:
    """What a layout-1 file holds, per agent: arrays t, x, u, z and the list of samples used per tick.
    ``recovered`` is True when the file was cut short (a killed writer) and read up to its last
    complete chunk."""

    metadata: dict[str, str]
    t: dict[int, np.ndarray]
    x: dict[int, np.ndarray]
    u: dict[int, np.ndarray]
    z: dict[int, np.ndarray]
    used: dict[int, list[dict]]
    timing: dict[int, list[dict | None]]
    recovered: bool = False
    tick: dict[int, np.ndarray] | None = None  # tick indices (a rejoined agent's start after a gap)


def _floats(v) -> list[float]:
    return v.tolist() if isinstance(v, np.ndarray) else [float(e) for e in v]


class MessageScan:
    """A layout-1 file's messages one at a time in log-time order, as (log time, schema name,
    topic, message), without holding the file's messages in memory.

    A finished file is read through its index, chunk by chunk. A file without a valid end (the
    writer was killed), or one whose indexed read fails part way, is read record by record with
    the mcap library's stream reader up to the last complete record, and its messages are sorted
    (the ones already given are not given again); ``recovered`` is then True. ``metadata`` is the
    ``zennet.run`` record, once iteration has begun."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.metadata: dict[str, str] = {}
        self.recovered = False

    def __iter__(self) -> Iterator[tuple[int, str, str, dict]]:
        given = 0
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f)
                for rec in reader.iter_metadata():
                    if rec.name == "zennet.run":
                        self.metadata = dict(rec.metadata)
                summary = reader.get_summary()
                if summary is not None and summary.chunk_indexes:
                    messages = _indexed_in_log_time_order(f, summary)
                else:  # a finished file without an index (not one of ours): the library's own read
                    messages = ((m.log_time, s.name, c.topic, m.data) for s, c, m in reader.iter_messages()
                                if s is not None and s.name in SCHEMAS)
                for log_time, name, topic, data in messages:
                    item = (log_time, name, topic, jsonbytes.loads(data))
                    given += 1
                    yield item
            return
        except Exception:  # noqa: BLE001 - any damage: fall back to the record-by-record reader
            pass
        self.recovered = True
        yield from self._stream_records()[given:]

    def _stream_records(self) -> list[tuple[int, str, str, dict]]:
        from mcap.records import Channel, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader

        out: list[tuple[int, str, str, dict]] = []
        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str]] = {}
        with open(self.path, "rb") as f:
            try:
                for rec in StreamReader(f, emit_chunks=False).records:
                    if isinstance(rec, Metadata) and rec.name == "zennet.run":
                        self.metadata = dict(rec.metadata)
                    elif isinstance(rec, Schema):
                        schemas[rec.id] = rec.name
                    elif isinstance(rec, Channel):
                        channels[rec.id] = (schemas.get(rec.schema_id, ""), rec.topic)
                    elif isinstance(rec, Message) and rec.channel_id in channels:
                        name, topic = channels[rec.channel_id]
                        if name in SCHEMAS:
                            try:
                                out.append((rec.log_time, name, topic, jsonbytes.loads(rec.data)))
                            except ValueError:
                                break
            except Exception:  # noqa: BLE001 - the cut: keep every complete record before it
                pass
        out.sort(key=lambda m: m[0])  # stable: ties in file order, as the indexed read gives them
        return out


def _indexed_in_log_time_order(f, summary) -> Iterator[tuple[int, str, str, bytes]]:
    """A finished file's layout-1 messages (log time, schema name, topic, raw data) in log-time
    order, ties in file order, as ``iter_messages(log_time_order=True)`` gives them, but chunk by
    chunk with a heap of plain tuples: a message is given once no chunk still ahead (by the chunk
    index's start times) can hold an earlier one. Only the chunks whose times overlap are held. The
    library's own ordering compares every message in Python (``_Orderable.__lt__``), which took
    most of a soak's verification; our writers write in time order, so little is ever held."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    ahead = [float("inf")] * len(chunks)  # the earliest start time among the chunks after each one
    for k in range(len(chunks) - 2, -1, -1):
        ahead[k] = min(ahead[k + 1], chunks[k + 1].message_start_time)
    kinds = {cid: (summary.schemas[ch.schema_id].name, ch.topic) for cid, ch in summary.channels.items()
             if ch.schema_id in summary.schemas and summary.schemas[ch.schema_id].name in SCHEMAS}
    heap: list[tuple[int, int, str, str, bytes]] = []
    n = 0
    for k, index in enumerate(chunks):
        f.seek(index.chunk_start_offset + 1 + 8)  # past the record's opcode and length
        for record in breakup_chunk(Chunk.read(ReadDataStream(f))):
            if isinstance(record, Message) and record.channel_id in kinds:
                heapq.heappush(heap, (record.log_time, n, *kinds[record.channel_id], record.data))
                n += 1
        while heap and heap[0][0] <= ahead[k]:  # a tie with a later chunk: this one is first in the file
            log_time, _, name, topic, data = heapq.heappop(heap)
            yield log_time, name, topic, data


def read_messages(path: str | Path) -> tuple[dict[str, str], list[tuple[str, str, dict]], bool]:
    """(the ``zennet.run`` metadata, [(schema name, topic, message)] in log-time order, recovered):
    a :class:`MessageScan`, held in a list."""
    scan = MessageScan(path)
    messages = [m[1:] for m in scan]
    return scan.metadata, messages, scan.recovered


def read_run(path: str | Path) -> RunRecord:
    """Read a layout-1 MCAP file (every agent in it), recovering a truncated one."""
    meta, messages, recovered = read_messages(path)
    ticks: dict[int, list[dict]] = {}
    for schema, _topic, doc in messages:
        if schema == "zennet.AgentTick":
            ticks.setdefault(doc["agent"], []).append(doc)
    arrays = {key: {i: np.array([d[key] for d in rows]) for i, rows in ticks.items()}
              for key in ("t", "x", "u", "z")}
    used = {i: [d["used"] for d in rows] for i, rows in ticks.items()}
    timing = {i: [d.get("timing") for d in rows] for i, rows in ticks.items()}
    tick = {i: np.array([d["tick"] for d in rows], int) for i, rows in ticks.items()}
    return RunRecord(meta, arrays["t"], arrays["x"], arrays["u"], arrays["z"], used, timing, recovered, tick)


def segment_name(agent: int, segment: int, ext: str) -> str:
    """agent-<i>.<ext> for an agent's first process, agent-<i>.r<S>.<ext> after S restarts."""
    return f"agent-{agent}.{ext}" if segment == 0 else f"agent-{agent}.r{segment}.{ext}"


def segment_paths(rundir: Path, agent: int, ext: str) -> list[Path]:
    """The files of one agent's processes, in order."""
    out, s = [], 0
    while True:
        path = Path(rundir) / segment_name(agent, s, ext)
        if path.exists():
            out.append(path)
        elif s > 0:
            return out
        s += 1


def live_agents(rundir: Path) -> list[int]:
    """The agent ids with at least one MCAP file in a live run directory."""
    import re

    ids = {int(m.group(1)) for p in Path(rundir).glob("agent-*.mcap") if (m := re.match(r"agent-(\d+)\.", p.name))}
    return sorted(ids)


def last_tick(rundir: Path, agent: int) -> dict | None:
    """The last tick an agent's processes recorded (a complete chunk's), from its newest segment
    file that holds one; None without any. What a restarted agent resumes from: only the chunks'
    records are walked (not decompressed) and only the last ones opened, where :func:`read_agent`
    decodes every tick of every segment."""
    for path in reversed(segment_paths(rundir, agent, "mcap")):
        doc = _last_tick_in(path, tick_topic(agent))
        if doc is not None:
            return doc
    return None


def _last_tick_in(path: Path, topic: str) -> dict | None:
    """The last message on ``topic`` in the file's complete chunks (a killed writer's file too:
    the walk stops at the cut), decoded; None if there is none."""
    import itertools
    from collections import deque

    from mcap.records import Channel, Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    def records(chunk) -> list:
        try:
            return breakup_chunk(chunk)
        except Exception:  # noqa: BLE001 - a damaged chunk: as if it held nothing
            return []

    first = None  # the channel is registered in the first chunk (or before it)
    last: deque = deque(maxlen=8)  # the newest chunks; one without a tick (events only) is passed over
    ids: set[int] = set()
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, emit_chunks=True).records:
                if isinstance(rec, Chunk):
                    if first is None:
                        first = rec
                    else:
                        last.append(rec)
                elif isinstance(rec, Channel) and rec.topic == topic:
                    ids.add(rec.id)
        except Exception:  # noqa: BLE001 - the cut: every complete chunk before it counts
            pass
    if first is None:
        return None
    head = records(first)
    ids |= {r.id for r in head if isinstance(r, Channel) and r.topic == topic}
    for recs in itertools.chain((records(c) for c in reversed(last)), [head]):
        ticks = [r for r in recs if isinstance(r, Message) and r.channel_id in ids]
        if ticks:
            return jsonbytes.loads(max(ticks, key=lambda m: m.log_time).data)
    return None


def read_agent(rundir: Path, agent: int) -> tuple[RunRecord, int] | None:
    """One agent's ticks over all its processes (a restarted agent's segments concatenated, gaps
    included), and how many segment files held a complete tick; None without any file."""
    paths = segment_paths(rundir, agent, "mcap")
    if not paths:
        return None
    parts = [r for r in (read_run(p) for p in paths) if agent in r.t and len(r.t[agent])]
    if not parts:
        return RunRecord(read_run(paths[0]).metadata, {}, {}, {}, {}, {}, {}, True, {}), 0
    cat = {key: {agent: np.concatenate([getattr(r, key)[agent] for r in parts])} for key in ("t", "x", "u", "z", "tick")}
    return RunRecord(parts[0].metadata, cat["t"], cat["x"], cat["u"], cat["z"],
                     {agent: [u for r in parts for u in r.used[agent]]},
                     {agent: [m for r in parts for m in r.timing[agent]]},
                     any(r.recovered for r in parts) or len(parts) < len(paths), cat["tick"]), len(parts)
