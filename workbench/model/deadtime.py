"""Dead time of a dual model: the state map between delayed and undelayed models.

Moved from :mod:`workbench.analysis.deadtime` (issue 15, step 0).
"""

from __future__ import annotations

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.model.dualmodel import DualModel

__all__ = [
    "undelayed",
    "state_map",
]


def state_map(model: DualModel) -> np.ndarray:
    """Index in ``undelayed(model)`` of each state of ``model`` (length ``model.nx``)."""
    if not isinstance(model, DualModel):
        raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
    idx, off = [], 0
    for j, blk in enumerate(model.blocks):
        off += model.d[j]
        idx.extend(range(blk.start + off, blk.stop + off))
    return np.asarray(idx, dtype=int)


def undelayed(model: DualModel) -> DualModel:
    """The equivalent ``d = 0`` dual model of order ``n + d`` (module docstring).

    Returns ``model`` itself when every ``d`` is 0.

    Raises
    ------
    WorkbenchError
        For a model with a measured-disturbance input (its own dead time is not
        part of the model's ``d``).
    """
    if not isinstance(model, DualModel):
        raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
    if not any(model.d):
        return model
    if model.Gamma is not None:
        raise WorkbenchError("model: a dead-time shift with a measured-disturbance input "
                             "(Gamma) has no d = 0 form here")
    nx0 = model.nx + sum(model.d)
    where = state_map(model)
    Phi0 = np.zeros((nx0, nx0))
    theta0 = np.zeros((nx0, model.nu))
    H0 = np.zeros((model.ny, nx0))
    Phi0[np.ix_(where, where)] = model.Phi
    theta0[where] = model.theta
    blocks, start = [], 0
    for j, blk in enumerate(model.blocks):
        d = model.d[j]
        size = blk.stop - blk.start + d
        for i in range(d):  # Ym(k+i|k) = Ym(k+i|k-1) = X0(k-1)[i + 1]
            Phi0[start + i, start + i + 1] = 1.0
        H0[j, start] = 1.0
        blocks.append(slice(start, start + size))
        start += size
    return DualModel(
        Phi=Phi0, theta=theta0, H=H0, form=model.form,
        n=tuple(n + d for n, d in zip(model.n, model.d, strict=True)), r=model.r,
        d=tuple(0 for _ in model.d), steady_state=model.steady_state, S_ss=model.S_ss,
        Ts=model.Ts, Gamma=None, _blocks=tuple(blocks),
    )
