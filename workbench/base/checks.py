"""Argument checks shared by the library: each error names the argument and what was
expected (``"{name}: expected ..."``), and each check returns the value converted to
the plain type the caller computes with.

Moved from :mod:`workbench.design.fractional` (issue 15, step 0); :func:`integer`,
:func:`real`, :func:`matrix` and :func:`choice` replace the inline ``isinstance(x, bool)``
guards and the local ``_int`` / ``_check_N`` helpers (issue 15, item 5).

Examples
--------
>>> from workbench.base import checks
>>> checks.integer(3, "n", minimum=1)
3
>>> checks.integer(True, "n")
Traceback (most recent call last):
...
workbench.base.errors.WorkbenchError: n: expected an integer >= 0, got True
>>> checks.real(0.5, "alpha", lo=0.0, hi=1.0)
0.5
>>> checks.choice("ee", "method", ("ee", "oe"))
'ee'
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from workbench.base.errors import WorkbenchError

__all__ = ["real_array", "real_number", "integer", "real", "matrix", "choice"]


def real_array(value, name: str, ndim_max: int = 2) -> np.ndarray:
    """``value`` as a non-empty, finite float array of at most ``ndim_max`` dimensions."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"{name}: expected a real array, got {value!r}") from exc
    if arr.ndim == 0 or arr.ndim > ndim_max or arr.size == 0:
        raise WorkbenchError(f"{name}: expected a non-empty array with at most {ndim_max} "
                             f"dimensions, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise WorkbenchError(f"{name}: entries must be finite")
    return arr


def real_number(value, name: str) -> float:
    """``value`` as a finite ``float`` (a ``bool`` is not a number here)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise WorkbenchError(f"{name}: expected a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise WorkbenchError(f"{name}: expected a finite number, got {value!r}")
    return v


def integer(value, name: str, minimum: int | None = 0, maximum: int | None = None) -> int:
    """``value`` as an ``int`` in ``minimum .. maximum`` (inclusive; ``None``: unbounded).

    Python and numpy integers are accepted; ``bool``, floats (even ``2.0``) and strings
    are not.  The message is ``"{name}: expected an integer >= {minimum}, got ..."`` (or
    ``"... in {minimum}..{maximum}"`` when both bounds are given).
    """
    ok = not isinstance(value, bool) and isinstance(value, (int, np.integer))
    if ok:
        v = int(value)
        ok = (minimum is None or v >= minimum) and (maximum is None or v <= maximum)
    if not ok:
        if minimum is not None and maximum is not None:
            what = f"an integer in {minimum}..{maximum}"
        elif minimum is not None:
            what = f"an integer >= {minimum}"
        elif maximum is not None:
            what = f"an integer <= {maximum}"
        else:
            what = "an integer"
        raise WorkbenchError(f"{name}: expected {what}, got {value!r}")
    return v


def real(value, name: str, *, lo: float | None = None, hi: float | None = None,
         open_lo: bool = False, open_hi: bool = False) -> float:
    """``value`` as a finite ``float`` in ``[lo, hi]`` (``open_lo``/``open_hi``: excluded).

    ``None`` bounds are unbounded.  The message is ``"{name}: expected a real number
    in [lo, hi], got ..."`` (brackets as the interval is closed or open).
    """
    if lo is None and hi is None:
        return real_number(value, name)
    left = "(" if open_lo or lo is None else "["
    right = ")" if open_hi or hi is None else "]"
    what = (f"a real number in {left}{'-inf' if lo is None else f'{lo:g}'}, "
            f"{'inf' if hi is None else f'{hi:g}'}{right}")
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    if ok:
        v = float(value)
        ok = math.isfinite(v)
        if ok and lo is not None:
            ok = v > lo if open_lo else v >= lo
        if ok and hi is not None:
            ok = v < hi if open_hi else v <= hi
    if not ok:
        raise WorkbenchError(f"{name}: expected {what}, got {value!r}")
    return v


def matrix(value, name: str, shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    """``value`` as a finite 2-D float array; a scalar is a ``1 x 1``, a vector one row.

    ``shape`` (``None`` entries free) is the expected shape; the message names it.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"{name}: expected a real matrix, got {value!r}") from exc
    if arr.ndim < 2:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.size == 0:
        raise WorkbenchError(f"{name}: expected a non-empty matrix, got shape {arr.shape}")
    if shape is not None and any(want is not None and got != want
                                 for got, want in zip(arr.shape, shape, strict=True)):
        want = " x ".join("*" if s is None else str(s) for s in shape)
        raise WorkbenchError(f"{name}: expected a {want} matrix, got shape "
                             f"{arr.shape[0]} x {arr.shape[1]}")
    if not np.all(np.isfinite(arr)):
        raise WorkbenchError(f"{name}: entries must be finite")
    return arr


def choice(value: Any, name: str, options: Sequence[Any]) -> Any:
    """``value`` if it is one of ``options``; the message lists them."""
    try:
        ok = value in options
    except TypeError:  # unhashable value against a set
        ok = False
    if not ok:
        listed = ", ".join(repr(o) for o in options)
        raise WorkbenchError(f"{name}: expected one of {listed}, got {value!r}")
    return value
