"""zennet.jsonbytes against the standard library it stands in for: the same documents written and
read, the same rejections."""

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zennet import jsonbytes

NAN = "<nan>"


def _canon(v):
    """A comparable form: NaN equal to itself, -0.0 apart from 0.0, ints apart from floats."""
    if isinstance(v, float):
        return NAN if math.isnan(v) else ("f", v, math.copysign(1.0, v))
    if isinstance(v, dict):
        return {k: _canon(e) for k, e in v.items()}
    if isinstance(v, list):
        return [_canon(e) for e in v]
    return v


scalars = (st.none() | st.booleans() | st.integers(min_value=-(2 ** 70), max_value=2 ** 70)
           | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8))
documents = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                         | st.dictionaries(st.text(max_size=4), inner, max_size=4), max_leaves=20)


@settings(max_examples=400, deadline=None)
@given(documents)
def test_dumps_writes_what_the_standard_library_writes(doc):
    stdlib = json.dumps(doc, separators=(",", ":"))
    out = jsonbytes.dumps(doc)
    assert isinstance(out, bytes)
    assert _canon(json.loads(out)) == _canon(json.loads(stdlib))  # read back: the same document
    try:
        json.dumps(doc, allow_nan=False)
    except ValueError:
        with pytest.raises(ValueError):
            jsonbytes.dumps(doc, allow_nan=False)
    else:
        assert _canon(json.loads(jsonbytes.dumps(doc, allow_nan=False))) == _canon(json.loads(stdlib))


def test_nonfinite_floats_are_kept_not_written_as_null():
    out = jsonbytes.dumps({"x": [math.nan, math.inf, -math.inf, 1.5], "seq": None})
    assert out == b'{"x":[NaN,Infinity,-Infinity,1.5],"seq":null}'
    assert jsonbytes.dumps({"t": 0.25, "y": [1.0, -2.0]}) == b'{"t":0.25,"y":[1.0,-2.0]}'  # the fast path


def test_finite_skips_only_the_search_for_nan():
    doc = {"t": 0.25, "seq": None, "used": [{"sender": 1, "seq": None, "age": 0.14}], "x": [1.0, -2.5e-300]}
    assert jsonbytes.dumps(doc, finite=True) == jsonbytes.dumps(doc) == json.dumps(doc, separators=(",", ":")).encode()


def _wide_ints_as_floats(v):
    """The one difference, documented: an integer beyond 64 bits may be read as the nearest float
    (applied to both sides: a document orjson rejects is read by the standard library, exactly)."""
    if isinstance(v, int) and not isinstance(v, bool) and not -2 ** 63 <= v < 2 ** 64:
        return float(v)
    if isinstance(v, dict):
        return {k: _wide_ints_as_floats(e) for k, e in v.items()}
    if isinstance(v, list):
        return [_wide_ints_as_floats(e) for e in v]
    return v


def _stdlib_outcome(data):
    try:
        return "ok", _canon(_wide_ints_as_floats(json.loads(data)))
    except Exception as exc:  # noqa: BLE001 - the class of the rejection is what is compared
        return "error", type(exc)


def _outcome(data):
    try:
        return "ok", _canon(_wide_ints_as_floats(jsonbytes.loads(data)))
    except Exception as exc:  # noqa: BLE001
        return "error", type(exc)


texts = documents.map(lambda d: json.dumps(d).encode())
mutated = st.tuples(texts, st.integers(0, 64), st.binary(max_size=4)).map(
    lambda p: p[0][:p[1]] + p[2] + p[0][p[1]:])


@settings(max_examples=400, deadline=None)
@given(texts | mutated | st.binary(max_size=64))
def test_loads_accepts_and_rejects_what_the_standard_library_does(data):
    assert _outcome(data) == _stdlib_outcome(data)


@pytest.mark.parametrize("data", [b"NaN", b"[Infinity]", b"1e400", b"18446744073709551615", b"18446744073709551616",
                                  b"-9223372036854775809", b'"\\ud800"',
                                  '{"a":1}'.encode("utf-16"), b"[" * 5000 + b"]" * 5000, b'{"a":1,"a":2}'])
def test_loads_edge_cases_as_the_standard_library(data):
    assert _outcome(data) == _stdlib_outcome(data)
