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
"""

from __future__ import annotations

import dataclasses

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.design.unconstrained import UnconstrainedMPC
from workbench.model.deadtime import state_map, undelayed

__all__ = [
    "undelayed_design",
]


def undelayed_design(ctrl: UnconstrainedMPC) -> UnconstrainedMPC:
    """The same controller on :func:`undelayed` states: ``K0 = [0, K]`` (module docstring)."""
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    model = ctrl.model
    if not any(model.d):
        return ctrl
    model0 = undelayed(model)
    where = state_map(model)
    K0 = np.zeros((ctrl.K.shape[0], model0.nx))
    K0[:, where] = ctrl.K
    Phi_p0 = np.zeros((ctrl.Phi_p.shape[0], model0.nx))
    Phi_p0[:, where] = ctrl.Phi_p
    return dataclasses.replace(ctrl, model=model0, K=K0, Phi_p=Phi_p0)
