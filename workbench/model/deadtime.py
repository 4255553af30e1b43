"""A known dead time as shift states: the ``d > 0`` dual model as a ``d = 0`` one (eq. 2.15).

With a known dead time ``d`` (thesis eq. 2.15) the states of an output block start
at ``Ym(k+d|k)``; the first ``d`` step (impulse) coefficients are zero by the
definition of the dead time.  Prepending the ``d`` predictions
``Ym(k|k) .. Ym(k+d-1|k)`` gives an equivalent model of order ``n + d`` whose
states start at ``Ym(k|k)`` (eq. 2.13)::

    X0(k) = [Ym(k|k), .., Ym(k+d-1|k), X(k)]
    Phi0  = [[S_d, e_d e_1^T], [0, Phi]]      (S_d the d x d upper shift)
    theta0 = [0_d; theta],   H0 = e_1^T

(per output block).  The extra states are pure shifts: ``Ym(k+i|k) = Ym(k+i|k-1)``
for ``i < d`` because no input since ``k - d`` reaches ``y`` before ``k + d``.  The
controller does not look at them (``K0 = [0, K]``), and the DMC output-bias
update of :func:`workbench.simulation.loop.simulate` -- which for ``d > 0`` compares
``y(k)`` with the ``d``-sample-old prediction ``H X(k-d)`` -- is the ``L = 1``
update of the ``d = 0`` model, because ``H0 X0(k|k-1) = Ym(k|k-1) = H X(k-d)``
in open loop.  So :func:`undelayed_design` is the *same* loop on states that
start at ``Ym(k|k)``, and every ``d = 0`` analysis (the eq. 6.1 loop, its exact
poles, the gain and delay margins, the ch. 5 observers) applies to it.

:func:`undelayed_design` is in :mod:`workbench.design.mpc` (it builds a
controller).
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
