"""The wire format of output samples: versioned JSON described by a JSON Schema.

JSON with a JSON Schema is the encoding of the MCAP run files too (agents/recording.py), so one
sample reads the same on the wire, in ``wire.mcap`` and in Foxglove; float64 values survive the
round trip exactly (the shortest text that reads back to the same double, :mod:`zennet.jsonbytes`),
and a sample of a 4-vector is about 200 bytes, small beside 200 Hz.

Every sample carries: schema version, run id, sender id, sequence number, sample time t_k on the
run's shared clock, tick index, the payload vector and the sender's send time. :func:`decode`
rejects anything else with a :class:`CodecError` whose ``kind`` says why (malformed, oversized,
schema, run, nonfinite) so that receivers can count drops by cause and never crash.
"""

from __future__ import annotations

import json
import math
from typing import NamedTuple

from zennet import jsonbytes

VERSION = 1
MAX_BYTES = 64 * 1024
MAX_PAYLOAD = 1024

SCHEMA = {
    "title": "zennet.Sample",
    "type": "object",
    "properties": {
        "v": {"const": VERSION},
        "run": {"type": "string"},
        "sender": {"type": "integer", "minimum": 0},
        "seq": {"type": "integer", "minimum": 0},
        "t": {"type": "number"},
        "tick": {"type": "integer", "minimum": 0},
        "y": {"type": "array", "items": {"type": "number"}, "maxItems": MAX_PAYLOAD},
        "sent": {"type": "number"},
    },
    "required": ["v", "run", "sender", "seq", "t", "tick", "y", "sent"],
    "additionalProperties": False,
}
KEYS = frozenset(SCHEMA["properties"])


class CodecError(ValueError):
    """A rejected message; ``kind`` is one of malformed, oversized, schema, run, nonfinite."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(f"{kind}: {message}")
        self.kind = kind


class Sample(NamedTuple):
    """One output sample (a named tuple: made on every tick of every agent, it is the cheapest
    immutable record Python has)."""

    run: str
    sender: int
    seq: int
    t: float  # sample time on the run clock (s)
    tick: int
    y: tuple[float, ...]
    sent: float  # sender's send time on the run clock (s)


def encode(s: Sample) -> bytes:
    doc = {"v": VERSION, "run": s.run, "sender": s.sender, "seq": s.seq, "t": s.t, "tick": s.tick,
           "y": list(s.y), "sent": s.sent}
    return jsonbytes.dumps(doc, allow_nan=False)


def _int(doc: dict, key: str) -> int:
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise CodecError("schema", f"{key} must be a non-negative integer")
    return v


def _num(doc: dict, key: str) -> float:
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CodecError("schema", f"{key} must be a number")
    if not math.isfinite(v):
        raise CodecError("nonfinite", f"{key} is not finite")
    return float(v)


def decode(data: bytes, run: str | None = None, dim: int | None = None) -> Sample:
    """Parse and validate one sample; ``run`` and ``dim`` (payload length) are checked when given."""
    if len(data) > MAX_BYTES:
        raise CodecError("oversized", f"{len(data)} bytes > {MAX_BYTES}")
    try:
        doc = jsonbytes.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise CodecError("malformed", f"not JSON ({type(exc).__name__})") from exc
    if not isinstance(doc, dict):
        raise CodecError("malformed", "not a JSON object")
    if doc.get("v") != VERSION:
        raise CodecError("schema", f"version {doc.get('v')!r}, expected {VERSION}")
    if doc.keys() != KEYS:
        raise CodecError("schema", f"keys {sorted(set(doc) ^ KEYS)} differ from the schema")
    if not isinstance(doc["run"], str):
        raise CodecError("schema", "run must be a string")
    if run is not None and doc["run"] != run:
        raise CodecError("run", f"sample of run {doc['run']!r}, this is {run!r}")
    y = doc["y"]
    if not isinstance(y, list) or len(y) > MAX_PAYLOAD:
        raise CodecError("schema", "y must be a list of at most MAX_PAYLOAD numbers")
    if dim is not None and len(y) != dim:
        raise CodecError("schema", f"payload has {len(y)} entries, expected {dim}")
    return Sample(doc["run"], _int(doc, "sender"), _int(doc, "seq"), _num(doc, "t"), _int(doc, "tick"),
                  _payload(y), _num(doc, "sent"))


def _payload(y: list) -> tuple[float, ...]:
    """The payload as floats. Fast path: all floats with a finite sum (so each is finite); else
    entry by entry, which also says which rule an entry breaks."""
    if all(type(v) is float for v in y) and math.isfinite(sum(y)):
        return tuple(y)
    values = []
    for v in y:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise CodecError("schema", "y entries must be numbers")
        if not math.isfinite(v):
            raise CodecError("nonfinite", "payload entry is not finite")
        values.append(float(v))
    return tuple(values)
