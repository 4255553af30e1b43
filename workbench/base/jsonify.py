"""Numbers in JSON and in human-readable text (DESIGN.md, "Numbers in JSON").

Two directions are covered:

* :func:`to_json` turns results (Python and numpy scalars, complex numbers, arrays,
  dataclasses, mappings, sequences) into plain structures that ``json.dumps(...,
  allow_nan=False)`` always accepts: real numbers stay JSON numbers at full
  precision, complex numbers become ``{"re": x, "im": y}``, arrays become nested
  lists, and the non-finite floats become the strings ``"inf"``, ``"-inf"`` and
  ``"nan"``.  :func:`from_json` reads those conventions back.
* :func:`format_number` and :func:`format_value` render values for people (HTML,
  Markdown, terminal): about six significant digits, complex as ``0.928+0.0973j``.

No rounding happens in :func:`to_json`; rounding is only for display.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import numbers
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = [
    "OMIT_NONE",
    "PRIVATE",
    "as_dict",
    "json_fields",
    "to_json",
    "from_json",
    "dumps",
    "format_number",
    "format_value",
]


OMIT_NONE = {"omit_none": True}
"""Field metadata of a result dataclass: the field is left out of its dict / JSON when it is
``None`` (``dataclasses.field(default=None, metadata=OMIT_NONE)``), so that an optional key
(a ``reason`` only where a value is undefined) appears only when it has a value."""

PRIVATE = {"private": True}
"""Field metadata of a result dataclass: an object kept for the caller (an exploration, a
certificate) that is never part of its dict / JSON."""


def json_fields(obj: Any) -> list[tuple[str, Any]]:
    """The ``(name, value)`` pairs of a dataclass instance as its dict / JSON shows them.

    The one rule for result dataclasses (:func:`as_dict` and :func:`to_json` both use it):
    every field in declaration order, except a :data:`PRIVATE` field and a field whose
    metadata is :data:`OMIT_NONE` and whose value is ``None``.
    """
    return [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj)
            if not f.metadata.get("private")
            and not (f.metadata.get("omit_none") and getattr(obj, f.name) is None)]


def as_dict(obj: Any) -> Any:
    """A result dataclass as plain dicts (by :func:`json_fields`), recursively.

    Nested dataclasses become dicts, tuples become lists and mappings / lists are walked;
    every other value (floats, numpy arrays, complex numbers) is kept as it is -- unlike
    :func:`to_json`, nothing is converted for JSON.  The app uses it where a document built
    from a library result is read before it is written.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {k: as_dict(v) for k, v in json_fields(obj)}
    if isinstance(obj, Mapping):
        return {k: as_dict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [as_dict(v) for v in obj]
    return obj


def _float_to_json(x: float) -> float | str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return float(x)


def to_json(obj: Any) -> Any:
    """Convert ``obj`` into structures made only of dict, list, str, int, float, bool, None.

    Parameters
    ----------
    obj : Any
        ``None``, bool, str, int, float, complex, numpy scalars and arrays,
        dataclass instances, enums, paths, mappings (keys become strings) and
        sequences / sets, nested arbitrarily.

    Returns
    -------
    Any
        A structure for which ``json.dumps(result, allow_nan=False)`` succeeds.
        Real numbers are kept at full precision; complex numbers become
        ``{"re": x, "im": y}``; infinities become ``"inf"`` / ``"-inf"``; NaN
        becomes ``"nan"``; arrays become nested lists.

    Raises
    ------
    TypeError
        For objects of any other type (the message names the type).
    """
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, numbers.Integral):
        return int(obj)
    if isinstance(obj, numbers.Real):
        return _float_to_json(float(obj))
    if isinstance(obj, numbers.Complex):
        z = complex(obj)
        return {"re": _float_to_json(z.real), "im": _float_to_json(z.imag)}
    if isinstance(obj, np.ndarray):
        return [to_json(x) for x in obj.tolist()] if obj.ndim else to_json(obj.item())
    if isinstance(obj, np.generic):
        return to_json(obj.item())
    if isinstance(obj, enum.Enum):
        return to_json(obj.value)
    if isinstance(obj, PurePath):
        return obj.as_posix()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {k: to_json(v) for k, v in json_fields(obj)}
    if isinstance(obj, Mapping):
        return {k if isinstance(k, str) else str(to_json(k)): to_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset | range):
        items = sorted(obj, key=repr) if isinstance(obj, set | frozenset) else obj
        return [to_json(x) for x in items]
    raise TypeError(f"to_json: cannot convert an object of type {type(obj).__name__} to JSON")


def from_json(obj: Any) -> Any:
    """Invert the number conventions of :func:`to_json`.

    ``{"re": x, "im": y}`` becomes ``complex(x, y)``, the strings ``"inf"``,
    ``"-inf"`` and ``"nan"`` become floats; everything else is returned as is
    (recursively through lists and dicts).  Arrays stay nested lists.

    Parameters
    ----------
    obj : Any
        A structure as produced by ``json.loads``.

    Returns
    -------
    Any
        The same structure with complex numbers and non-finite floats restored.
    """
    if isinstance(obj, str):
        if obj in ("inf", "-inf", "nan"):
            return float(obj)
        return obj
    if isinstance(obj, list):
        return [from_json(x) for x in obj]
    if isinstance(obj, dict):
        if set(obj) == {"re", "im"}:
            re, im = from_json(obj["re"]), from_json(obj["im"])
            if isinstance(re, int | float) and isinstance(im, int | float):
                return complex(re, im)
        return {k: from_json(v) for k, v in obj.items()}
    return obj


def dumps(obj: Any, indent: int | None = 2) -> str:
    """``json.dumps(to_json(obj), allow_nan=False)`` with UTF-8 text kept readable.

    Parameters
    ----------
    obj : Any
        Anything :func:`to_json` accepts.
    indent : int or None
        Passed to :func:`json.dumps`.

    Returns
    -------
    str
        One valid JSON document (no trailing newline).
    """
    return json.dumps(to_json(obj), indent=indent, allow_nan=False, ensure_ascii=False)


def _fmt_real(x: float, digits: int) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def format_number(x: Any, digits: int = 6) -> str:
    """Format one number for people: ``digits`` significant digits, complex as ``a+bj``.

    Parameters
    ----------
    x : Any
        int, float, complex, numpy scalar, or ``{"re": .., "im": ..}``.  ``None``
        gives ``""``; other objects are passed to :func:`format_value`.
    digits : int
        Significant digits of real numbers (and of each complex component).

    Returns
    -------
    str
        E.g. ``41.9712``, ``7.4412e+14``, ``0.928+0.0973j``, ``inf``.
    """
    if x is None:
        return ""
    if isinstance(x, bool | np.bool_):
        return str(bool(x))
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, numbers.Integral):
        return str(int(x))
    if isinstance(x, numbers.Real):
        return _fmt_real(float(x), digits)
    if isinstance(x, numbers.Complex):
        z = complex(x)
        re = _fmt_real(z.real, digits)
        im = _fmt_real(abs(z.imag), digits) if not math.isnan(z.imag) else "nan"
        sign = "-" if (z.imag < 0 or math.copysign(1.0, z.imag) < 0) else "+"
        return f"{re}{sign}{im}j"
    if isinstance(x, dict) and set(x) == {"re", "im"}:
        return format_number(from_json(x), digits)
    return format_value(x, digits)


def format_value(value: Any, digits: int = 6, max_items: int = 8) -> str:
    """Format any result value (numbers, vectors, strings, mappings) on one line.

    Parameters
    ----------
    value : Any
        A number (see :func:`format_number`), a string, a sequence / array
        (shown as ``[a, b, ...]``, truncated after ``max_items`` entries with the
        total count), or a mapping (``k=v, ...``).
    digits : int
        Significant digits of numbers.
    max_items : int
        Longest sequence shown in full.

    Returns
    -------
    str
        A single-line string.
    """
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, dict) and set(value) == {"re", "im"}:
        return format_number(value, digits)
    if isinstance(value, numbers.Number | np.generic):
        return format_number(value, digits)
    if isinstance(value, Mapping):
        return ", ".join(f"{k}={format_value(v, digits, max_items)}" for k, v in value.items())
    if isinstance(value, list | tuple):
        shown = [format_value(v, digits, max_items) for v in value[:max_items]]
        if len(value) > max_items:
            shown.append(f"... ({len(value)} values)")
        return "[" + ", ".join(shown) + "]"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return format_value(to_json(value), digits, max_items)
    return str(value)
