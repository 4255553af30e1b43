"""Argument checks shared by the library: each error names the argument and what was
expected (``"{name}: expected ..."``).

Moved from :mod:`workbench.design.fractional` (issue 15, step 0).
"""

from __future__ import annotations

import math

import numpy as np

from workbench.base.errors import WorkbenchError


def real_array(value, name: str, ndim_max: int = 2) -> np.ndarray:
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
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise WorkbenchError(f"{name}: expected a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise WorkbenchError(f"{name}: expected a finite number, got {value!r}")
    return v
