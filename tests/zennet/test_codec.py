import json

import pytest

from zennet import codec
from zennet.codec import CodecError, Sample, decode, encode

S = Sample("r1", 3, 17, 0.085, 17, (1.0, -2.5, 1e-300, 0.1 + 0.2), 0.0851)


def test_round_trip_is_exact():
    assert decode(encode(S), run="r1", dim=4) == S


@pytest.mark.parametrize("data,kind", [
    (b"\xff\xfe garbage", "malformed"),
    (b"[1, 2, 3]", "malformed"),
    (b"{", "malformed"),
    (b"x" * (codec.MAX_BYTES + 1), "oversized"),
    (encode(S).replace(b'"v":1', b'"v":2'), "schema"),
    (encode(S)[:-1] + b',"extra":1}', "schema"),
    (encode(S).replace(b'"seq":17', b'"seq":-1'), "schema"),
    (encode(S).replace(b'"seq":17', b'"seq":true'), "schema"),
    (encode(S).replace(b'"y":[', b'"y":["a",'), "schema"),
    (encode(S).replace(b'"y":[1.0', b'"y":[NaN'), "nonfinite"),
    (encode(S).replace(b'"t":0.085', b'"t":Infinity'), "nonfinite"),
])
def test_rejections_say_why(data, kind):
    with pytest.raises(CodecError) as err:
        decode(data, run="r1", dim=4)
    assert err.value.kind == kind


def test_wrong_run_and_dimension():
    with pytest.raises(CodecError) as err:
        decode(encode(S), run="other")
    assert err.value.kind == "run"
    with pytest.raises(CodecError, match="entries"):
        decode(encode(S), dim=2)


def test_schema_describes_every_field():
    doc = json.loads(encode(S))
    assert set(doc) == set(codec.SCHEMA["properties"]) == set(codec.SCHEMA["required"])
