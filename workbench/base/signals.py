"""Signals: setpoint / disturbance sequences over a horizon.

Moved from :mod:`workbench.simulation.loop` (issue 15, step 0).
"""

from __future__ import annotations

import numpy as np

from workbench.base.errors import WorkbenchError

__all__ = [
    "sequence",
]


def sequence(value, steps: int, width: int, name: str) -> np.ndarray:
    """A per-step signal of shape ``(steps, width)``.

    ``value`` may be a scalar (a step at ``k = 0``), a list per step (held at its
    last value when shorter than ``steps``), or an array ``(steps, width)``.

    Examples
    --------
    >>> sequence(1.0, 3, 1, "setpoint").ravel()            # a step at k = 0
    array([1., 1., 1.])
    >>> sequence([1.0, 2.0], 3, 1, "setpoint").ravel()     # held at its last value
    array([1., 2., 2.])
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        out = np.full((steps, width), float(arr))
    elif arr.ndim == 1 and width > 1 and arr.size == width:
        out = np.tile(arr, (steps, 1))
    elif arr.ndim == 1:
        if arr.size == 0:
            raise WorkbenchError(f"{name}: expected a scalar or a non-empty list")
        seq = np.concatenate([arr, np.full(max(0, steps - arr.size), arr[-1])])[:steps]
        out = np.tile(seq[:, None], (1, width))
    elif arr.ndim == 2 and arr.shape[1] == width:
        if arr.shape[0] == 0:
            raise WorkbenchError(f"{name}: expected at least one row")
        pad = np.repeat(arr[-1:], max(0, steps - arr.shape[0]), axis=0)
        out = np.vstack([arr, pad])[:steps]
    else:
        raise WorkbenchError(
            f"{name}: expected a scalar, a list per step or shape (steps, {width})"
        )
    if not np.all(np.isfinite(out)):
        raise WorkbenchError(f"{name}: values must be finite")
    return out
