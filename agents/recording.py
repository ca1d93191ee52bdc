"""The one MCAP layout of zennet runs, live or simulated, and its writer and reader.

Layout version 1 (JSON messages described by JSON Schema, readable by Foxglove and by ``mcap``):

- metadata record ``zennet.run``: ``layout_version``, ``kind`` ("simulated" | "live"), ``run_id``,
  ``agents`` (JSON list of the agent ids in this file), ``scenario`` (TOML text), ``design`` (JSON
  text), ``versions`` (JSON), ``clock`` (what log times mean);
- per agent i, topic ``/agent/<i>/tick`` (schema ``zennet.AgentTick``), one message per tick:
  tick index, time t on the run clock, state x, input u, relative information z, ``used``: for
  each neighbour j the sample used (sender, seq - null for the offline simulator, which
  interpolates - sample_time, age = t - sample_time, target = the scheduled delay), and for live
  runs ``timing`` (deadline, wake, late).

Log and publish times are the run clock in nanoseconds (t = 0 at the start barrier). Chunks are
small (64 KiB) and schemas are registered before the first message, so a killed writer loses at
most the last chunk.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

LAYOUT_VERSION = 1
PROFILE = "zennet"
CHUNK_SIZE = 64 * 1024

_VECTOR = {"type": "array", "items": {"type": "number"}}
_SAMPLE = {
    "type": "object",
    "properties": {"sender": {"type": "integer"}, "seq": {"type": ["integer", "null"]},
                   "sample_time": {"type": "number"}, "age": {"type": "number"},
                   "target": {"type": "number"}},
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
                "deadline": {"type": "number"}, "wake": {"type": "number"}, "late": {"type": "boolean"}}},
        },
        "required": ["v", "agent", "tick", "t", "x", "u", "z", "used"],
    },
}


def tick_topic(agent: int) -> str:
    return f"/agent/{agent}/tick"


class McapRecorder:
    """Writes the layout above; use as a context manager so the file is always finished."""

    def __init__(self, path: str | Path, kind: str, run_id: str, agents: Iterable[int],
                 scenario: str = "", design: dict | None = None, versions: dict | None = None,
                 clock: str = "simulation time, seconds from t = 0") -> None:
        self.path = Path(path)
        self._stream = open(self.path, "wb")
        self._writer = Writer(self._stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=f"zennet layout {LAYOUT_VERSION}")
        self.agents = list(agents)
        self._writer.add_metadata("zennet.run", {
            "layout_version": str(LAYOUT_VERSION), "kind": kind, "run_id": run_id,
            "agents": json.dumps(self.agents), "scenario": scenario,
            "design": json.dumps(design or {}), "versions": json.dumps(versions or {}), "clock": clock})
        schema_id = self._writer.register_schema("zennet.AgentTick", "jsonschema",
                                                 json.dumps(SCHEMAS["zennet.AgentTick"]).encode())
        self._channel = {i: self._writer.register_channel(tick_topic(i), "json", schema_id) for i in self.agents}
        self._closed = False

    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def tick(self, agent: int, tick: int, t: float, x, u, z, used: list[dict],
             timing: dict | None = None) -> None:
        """One control tick of one agent (x, u, z as sequences of floats)."""
        doc = {"v": LAYOUT_VERSION, "agent": agent, "tick": tick, "t": t, "x": _floats(x), "u": _floats(u),
               "z": _floats(z), "used": used}
        if timing is not None:
            doc["timing"] = timing
        ns = int(round(t * 1e9))
        self._writer.add_message(self._channel[agent], log_time=ns, publish_time=ns, sequence=tick,
                                 data=json.dumps(doc, separators=(",", ":")).encode())

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._stream.close()


@dataclass(frozen=True)
class RunRecord:
    """What a layout-1 file holds, per agent: arrays t, x, u, z and the list of samples used per tick."""

    metadata: dict[str, str]
    t: dict[int, np.ndarray]
    x: dict[int, np.ndarray]
    u: dict[int, np.ndarray]
    z: dict[int, np.ndarray]
    used: dict[int, list[dict]]


def _floats(v) -> list[float]:
    return v.tolist() if isinstance(v, np.ndarray) else [float(e) for e in v]


def read_run(path: str | Path) -> RunRecord:
    """Read a layout-1 MCAP file (every agent in it)."""
    ticks: dict[int, list[dict]] = {}
    meta: dict[str, str] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for rec in reader.iter_metadata():
            if rec.name == "zennet.run":
                meta = dict(rec.metadata)
        for schema, _channel, message in reader.iter_messages(log_time_order=True):
            if schema is not None and schema.name == "zennet.AgentTick":
                doc = json.loads(message.data)
                ticks.setdefault(doc["agent"], []).append(doc)
    arrays = {key: {i: np.array([d[key] for d in rows]) for i, rows in ticks.items()}
              for key in ("t", "x", "u", "z")}
    used = {i: [d["used"] for d in rows] for i, rows in ticks.items()}
    return RunRecord(meta, arrays["t"], arrays["x"], arrays["u"], arrays["z"], used)
