"""Reading a recorded JSON document gives what the stdlib's ``json`` gives (reader.decode_json reads
with orjson and falls back to the stdlib): the same values, floats bit for bit, and the same
refusals of what is not JSON, since replay compares recomputed floats with recorded ones exactly."""

from __future__ import annotations

import json
import math
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from leader_elect.record.reader import decode_json


def _exactly(value: Any) -> Any:
    """A value with every float as its bits, so that == tells 0.0 from -0.0 and compares NaN."""
    if isinstance(value, float):
        return ("float", struct.pack("<d", value))
    if isinstance(value, list):
        return [_exactly(item) for item in value]
    if isinstance(value, dict):
        return {key: _exactly(item) for key, item in value.items()}
    return (type(value).__name__, value)


_scalars = st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats(allow_nan=True) | st.text(max_size=12)
_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=5)
                       | st.dictionaries(st.text(max_size=6), inner, max_size=5), max_leaves=30)


@settings(max_examples=400, deadline=None)
@given(_values)
def test_a_document_reads_as_the_stdlib_reads_it(value: Any) -> None:
    document = json.dumps(value).encode()  # allow_nan: what an old writer could have written
    assert _exactly(decode_json(document)) == _exactly(json.loads(document))


@settings(max_examples=2000, deadline=None)
@given(st.integers(0, 2**64 - 1), st.sampled_from(["{!r}", "{:.17g}", "{:.15e}", "{:.3g}"]))
def test_a_number_reads_as_the_nearest_double_as_the_stdlib_reads_it(bits: int, form: str) -> None:
    number = struct.unpack("<d", struct.pack("<Q", bits))[0]
    text = form.format(number) if math.isfinite(number) else "1e400"
    document = f'{{"x":{text},"neighbours":[["tcp://a:1",{text}]]}}'.encode()
    assert _exactly(decode_json(document)) == _exactly(json.loads(document))


@pytest.mark.parametrize("document", [b'{"a":1,"a":2}', b"[NaN,Infinity,-Infinity]", b'["\\ud800"]',
                                      b"[18446744073709551616,-9223372036854775809]", b"[1e400,-1e400,1e-400]"])
def test_what_orjson_refuses_or_reads_differently_reads_as_before(document: bytes) -> None:
    assert _exactly(decode_json(document)) == _exactly(json.loads(document))


@pytest.mark.parametrize("document", [b"", b"[1,", b'{"a":}', b"\xff", b"[1] x"])
def test_what_is_not_json_is_refused_as_before(document: bytes) -> None:
    with pytest.raises(ValueError):
        json.loads(document)
    with pytest.raises(ValueError):
        decode_json(document)
