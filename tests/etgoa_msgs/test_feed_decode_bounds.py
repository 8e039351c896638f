"""feed_schema.decode: hostile JSON is bounded once for every reader (numbers, size, depth)."""
import json

from etgoa_msgs import feed_schema as fs


def test_overflowing_and_non_finite_numbers_become_null():
    big = "9" * 401
    msg = fs.decode(f'{{"confidence": {big}, "time": -{big}, "x": 1e999, "y": NaN, "z": -Infinity, '
                    f'"step": 123456789012345678, "ok": 0.5}}')
    assert msg == {"confidence": None, "time": None, "x": None, "y": None, "z": None,
                   "step": 123456789012345678, "ok": 0.5}
    assert fs.summary({"chosen": "A1", "goals": [{"name": "A1", "confidence": 10 ** 400}]}, None)["confidence"] is None


def test_oversized_deep_and_non_object_payloads_are_refused():
    assert fs.decode(json.dumps({"pad": "x" * fs.MAX_PAYLOAD})) is None
    assert fs.decode("[" * 100_000 + "]" * 100_000) is None  # RecursionError inside the parser
    assert fs.decode('{"a":' * 5000 + "1" + "}" * 5000) is None
    assert fs.decode(b"\xff\xfe{") is None
    assert fs.decode("[1, 2]") is None
    assert fs.decode('{"time": 1.5}') == {"time": 1.5}
