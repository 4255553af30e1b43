"""Closed-loop simulation of unconstrained dual-model MPC (thesis eqs. 4.3, 4.6).

The true plant may differ from the controller's model: a different plant
altogether (e.g. the exact ZOH plant behind a truncated model), a relative gain
error ``Delta k`` and an extra dead time of ``Delta d`` samples.  The plant is
simulated exactly from its own step coefficients, from rest::

    y(k) = (1 + Delta k) sum_{j>=1} S^true_{j - Delta d} du(k - j) + w(k)

with ``w`` an unmeasured output disturbance.  Timing per sample ``k``: measure
``y(k)``; update the state estimate; ``du(k) = -K X(k) + R Y_sp(k)``; hold
``u(k) = u(k-1) + du(k)`` until ``k + 1``.

Observers: ``"dmc"`` (output-bias correction of every prediction, which equals
the observer gain ``L = [1 .. 1]`` because ``Phi 1 = 1`` for every incremental
dual model), ``"none"`` (open-loop model, no feedback), or a gain matrix ``L``
(``nx x ny``) for ``X(k) = X(k|k-1) + L (y(k) - H X(k|k-1))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.base.signals import sequence
from workbench.design.unconstrained import UnconstrainedMPC, undelayed_design
from workbench.model.plants import Plant, as_plant

__all__ = [
    "SimulationResult",
    "simulate",
]


@dataclass(frozen=True)
class SimulationResult:
    """Closed-loop trajectories, one row per sample ``k = 0 .. steps-1``.

    Attributes
    ----------
    t : ndarray, shape (steps,)
        Time ``k * Ts`` (or ``k`` when the model has no ``Ts``).
    y, ysp, w : ndarray, shape (steps, ny)
        Measured output, setpoint, output disturbance.
    u, du : ndarray, shape (steps, nu)
        Input held over ``[k, k+1)`` and its move.
    X : ndarray, shape (steps, nx)
        State estimate used at ``k``.
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    du: np.ndarray
    ysp: np.ndarray
    w: np.ndarray
    X: np.ndarray

    @property
    def iae(self) -> np.ndarray:
        """Integral (sum) of absolute error per output, ``sum_k |ysp(k) - y(k)|``."""
        return np.sum(np.abs(self.ysp - self.y), axis=0)


def _true_step(ctrl: UnconstrainedMPC, plant: Plant | None, steps: int) -> np.ndarray:
    model = ctrl.model
    if plant is None:
        S = model.step(steps)
        # the model's coefficients start at S_{d+1}: prepend the known dead time
        out = np.zeros((steps, model.ny, model.nu))
        for j, dj in enumerate(model.d):
            out[dj:, j, :] = S[: steps - dj, j, :]
        return out
    plant = as_plant(plant)
    if (plant.ny, plant.nu) != (model.ny, model.nu):
        raise WorkbenchError(
            f"plant: has {plant.ny}x{plant.nu} channels, the model {model.ny}x{model.nu}"
        )
    S = np.asarray(plant.step(steps, model.Ts), dtype=float)
    return S.reshape(steps, model.ny, model.nu)


def simulate(
    ctrl: UnconstrainedMPC,
    steps: int,
    *,
    plant: Plant | None = None,
    setpoint=1.0,
    disturbance=0.0,
    gain: float = 0.0,
    delay: int = 0,
    observer="dmc",
) -> SimulationResult:
    """Simulate the unconstrained MPC loop against a (possibly mismatched) plant.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Design from :func:`workbench.design.unconstrained`.
    steps : int
        Number of samples.
    plant : Plant, optional
        True plant (default: the controller's own model, i.e. no structural
        mismatch).
    setpoint, disturbance : scalar, list per step or array (steps, ny)
        Setpoint (a step at ``k = 0`` for a scalar) and unmeasured additive
        output disturbance.
    gain : float
        Relative gain mismatch ``Delta k``: the plant gain is ``(1 + gain)``
        times nominal.
    delay : int
        Extra plant dead time ``Delta d`` in samples.
    observer : {"dmc", "none"} or ndarray
        State-estimate update (module docstring).
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise WorkbenchError(f"steps: expected a positive integer, got {steps!r}")
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
        raise WorkbenchError(f"delay: expected a whole number of samples >= 0, got {delay!r}")
    if not np.isfinite(gain):
        raise WorkbenchError(f"gain: expected a finite relative gain error, got {gain!r}")
    model = ctrl.model
    ny, nu, nx = model.ny, model.nu, model.nx
    ysp = sequence(setpoint, steps, ny, "setpoint")
    w = sequence(disturbance, steps, ny, "disturbance")
    S = _true_step(ctrl, plant, steps) * (1.0 + gain)
    if delay:
        S = np.concatenate([np.zeros((delay, ny, nu)), S])[:steps]
    if isinstance(observer, str):
        if observer not in ("dmc", "none"):
            raise WorkbenchError(
                f"observer: expected 'dmc', 'none' or a gain matrix, got {observer!r}"
            )
        L = None
    else:
        L = np.asarray(observer, dtype=float)
        if any(model.d):  # a gain on the shift states of deadtime.undelayed(model)

            nx0 = nx + sum(model.d)
            if L.size != nx0 * ny:
                raise WorkbenchError(
                    f"observer: with the dead-time shift d = {list(model.d)} a gain matrix acts "
                    f"on the {nx0} states of deadtime.undelayed(model) (the estimation.observers "
                    f"gains are sized so); got {L.size} gains")
            ctrl = undelayed_design(ctrl)
            model, nx = ctrl.model, nx0
        L = L.reshape(nx, ny)
    ones = np.zeros((nx, ny))
    for j, blk in enumerate(model.blocks):
        ones[blk, j] = 1.0
    Xm = np.zeros(nx)  # open-loop model predictions (dmc / none)
    Xhat = np.zeros(nx)
    hist = [np.zeros(ny)] * (max(model.d) + 1)  # first elements of past open-loop states
    y = np.zeros((steps, ny))
    u = np.zeros((steps, nu))
    du = np.zeros((steps, nu))
    Xs = np.zeros((steps, nx))
    u_prev = np.zeros(nu)
    du_prev = np.zeros(nu)
    Ysp_rows = np.repeat(np.arange(ny), ctrl.P)
    for k in range(steps):
        # plant output from all past moves (exact convolution with the true step data)
        if k:
            y[k] = np.einsum("jab,jb->a", S[:k][::-1], du[:k]) + w[k]
        else:
            y[k] = w[k]
        # state estimate
        if L is None:
            Xm = model.Phi @ Xm + model.theta @ du_prev if k else Xm
            hist = hist[1:] + [model.H @ Xm]
            if observer == "dmc":
                yhat = np.array([hist[-1 - model.d[j]][j] for j in range(ny)])
                Xhat = Xm + ones @ (y[k] - yhat)
            else:
                Xhat = Xm
        else:
            prior = model.Phi @ Xhat + model.theta @ du_prev if k else Xhat
            Xhat = prior + L @ (y[k] - model.H @ prior)
        Xs[k] = Xhat
        du[k] = ctrl.move(Xhat, ysp[k][Ysp_rows], ysp[k])
        u[k] = u_prev + du[k]
        u_prev, du_prev = u[k], du[k]
    Ts = model.Ts if model.Ts else 1.0
    return SimulationResult(t=np.arange(steps) * Ts, y=y, u=u, du=du, ysp=ysp, w=w, X=Xs)
