"""Compact JSON to and from bytes, fast on the hot paths, with the standard library's meaning.

Every message of a run is JSON: the output samples on the wire (:mod:`zennet.codec`), every tick
in the MCAP files, the live view's telemetry. The standard library spends most of a tick
record's encoding (about 40 floats) in ``float.__repr__``; orjson writes the same bytes more than
ten times faster. So orjson does the work, and the standard library is the fallback wherever the
two would differ:

- :func:`dumps` gives what ``json.dumps(doc, separators=(",", ":"))`` gives, up to the spelling of
  floats (both write the shortest text that reads back to the same double: ``1e-05`` / ``1e-5``)
  and of non-ASCII text (escaped / UTF-8). orjson writes NaN and infinities as ``null``, which
  would lose them, so an output with a ``null`` in it and a non-finite float in its document is made
  again by the standard library (a real ``None`` comes out the same either way); so is anything orjson refuses (integers beyond
  64 bits, numpy scalars, non-string keys). ``allow_nan=False`` raises ValueError on a NaN or
  an infinity, as the standard library does.
- :func:`loads` reads with orjson and, for anything orjson rejects, with ``json.loads``: the same
  documents are accepted as before (``NaN`` literals, ``1e400``, UTF-16 bytes) and the same
  exceptions are raised for the rest (``json.JSONDecodeError``, ``UnicodeDecodeError``,
  ``RecursionError``). One difference: an integer outside [-2^63, 2^64) is read as the nearest
  float, not as a Python int (as JavaScript reads it). So a wire sample whose sender, seq or
  tick is that large is now rejected as "schema" (not an integer) where it used to be accepted.
"""

from __future__ import annotations

import json
import math

import orjson


def dumps(doc, allow_nan: bool = True, finite: bool = False) -> bytes:
    """``json.dumps(doc, separators=(",", ":"), allow_nan=allow_nan).encode()``, through orjson.
    ``finite``: the caller knows that every float in ``doc`` is finite, so a null in the output
    is a None and the search for a NaN is skipped."""
    try:
        out = orjson.dumps(doc)
    except TypeError:
        out = None  # something orjson does not take: the standard library decides
    if out is None or (not finite and b"null" in out and _non_finite(doc)):
        return json.dumps(doc, separators=(",", ":"), allow_nan=allow_nan).encode()
    return out


def _non_finite(doc) -> bool:
    """Whether a float NaN or infinity is anywhere in ``doc`` (orjson would write it as null; a
    ``None`` is null either way, so a record with nulls but finite floats stays orjson's)."""
    stack = [doc]
    while stack:
        item = stack.pop()
        kind = type(item)
        if kind in _SCALARS:
            continue
        if isinstance(item, float):
            if not math.isfinite(item):
                return True
        elif isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, (list, tuple)):
            try:  # a list of numbers (a state vector) in one call: finite sum, finite terms
                if math.isfinite(math.fsum(item)):
                    continue
            except (TypeError, ValueError, OverflowError):  # not numbers, inf - inf, overflow
                pass
            stack.extend(item)
    return False


_SCALARS = frozenset((int, bool, str, type(None)))


def loads(data: bytes | str):
    """``json.loads(data)``, through orjson."""
    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:
        return json.loads(data)
