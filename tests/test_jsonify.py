"""Tests of workbench.base.jsonify: numbers in JSON (DESIGN.md) and human formatting."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from workbench.base.jsonify import dumps, format_number, format_value, from_json, to_json


def _roundtrip(obj):
    text = json.dumps(to_json(obj), allow_nan=False)
    return from_json(json.loads(text))


@pytest.mark.parametrize(
    ("obj", "expected"),
    [
        (1.5, 1.5),
        (3, 3),
        (True, True),
        (None, None),
        ("x", "x"),
        (0.928 + 0.0973j, {"re": 0.928, "im": 0.0973}),
        (math.inf, "inf"),
        (-math.inf, "-inf"),
        (math.nan, "nan"),
        (complex(math.inf, -1.0), {"re": "inf", "im": -1.0}),
        (np.float64(0.1), 0.1),
        (np.float32(0.5), 0.5),
        (np.int64(7), 7),
        (np.bool_(True), True),
        (np.complex128(1 - 2j), {"re": 1.0, "im": -2.0}),
        (np.array([1.0, np.inf]), [1.0, "inf"]),
        (np.array([[1, 2], [3, 4]]), [[1, 2], [3, 4]]),
        (np.array([1 + 1j, 2]), [{"re": 1.0, "im": 1.0}, {"re": 2.0, "im": 0.0}]),
        (np.array(2.5), 2.5),
        ((1, 2.0), [1, 2.0]),
        ({1: np.float64(2.0), "a": [np.nan]}, {"1": 2.0, "a": ["nan"]}),
        (Path("figures/fig4_1.png"), "figures/fig4_1.png"),
    ],
)
def test_to_json(obj, expected):
    out = to_json(obj)
    assert out == expected
    json.dumps(out, allow_nan=False)


def test_types_are_plain_python():
    out = to_json({"a": np.float64(1.0), "b": np.int32(2), "c": np.array([np.float32(1.0)])})
    assert type(out["a"]) is float and type(out["b"]) is int and type(out["c"][0]) is float


def test_full_precision_kept():
    x = 0.1 + 0.2
    assert to_json(x) == x
    assert json.loads(dumps({"x": x}))["x"] == x


def test_dataclass():
    @dataclasses.dataclass
    class Pole:
        value: complex
        tags: tuple

    assert to_json(Pole(0.5 + 0.1j, ("a",))) == {"value": {"re": 0.5, "im": 0.1}, "tags": ["a"]}


def test_unknown_type_raises():
    with pytest.raises(TypeError, match="object"):
        to_json(object())


def test_roundtrip_special_values():
    obj = {"z": 0.928 + 0.0973j, "inf": math.inf, "ninf": -math.inf,
           "arr": np.array([[1.0, 2.0], [3.0, np.inf]]), "c": np.array([1j, -1j])}
    back = _roundtrip(obj)
    assert back["z"] == 0.928 + 0.0973j
    assert back["inf"] == math.inf and back["ninf"] == -math.inf
    assert back["arr"] == [[1.0, 2.0], [3.0, math.inf]]
    assert back["c"] == [1j, -1j]
    assert math.isnan(_roundtrip(math.nan))


def test_dumps_is_valid_json():
    text = dumps({"a": [math.nan, math.inf, 1 + 2j]})
    assert json.loads(text) == {"a": ["nan", "inf", {"re": 1.0, "im": 2.0}]}


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_property_any_float_roundtrips(x):
    back = _roundtrip(x)
    assert (math.isnan(x) and math.isnan(back)) or back == x


@given(st.complex_numbers(allow_nan=False, allow_infinity=True))
def test_property_any_complex_roundtrips(z):
    assert _roundtrip(z) == z


@pytest.mark.parametrize(
    ("x", "text"),
    [
        (41.97123456789, "41.9712"),
        (0.928 + 0.0973j, "0.928+0.0973j"),
        (-0.2428 - 0.0073j, "-0.2428-0.0073j"),
        (7.4412e14, "7.4412e+14"),
        (3, "3"),
        (0.0, "0"),
        (math.inf, "inf"),
        (-math.inf, "-inf"),
        (math.nan, "nan"),
        (np.float64(1.0), "1"),
        ({"re": 1.0, "im": -0.5}, "1-0.5j"),
        (None, ""),
    ],
)
def test_format_number(x, text):
    assert format_number(x) == text


def test_format_value():
    assert format_value([1.0, 2.5]) == "[1, 2.5]"
    assert format_value(np.arange(20.0)).endswith("... (20 values)]")
    assert format_value({"P": 20, "M": 2}) == "P=20, M=2"
    assert format_value("text") == "text"
