"""Dynamic tuning of the alpha-controller from the model residual (thesis sec. 8.5.1).

The fractional horizon is set every sample from the residual between the
measured and the model output, ``d_k = y_k - y_k^m``::

    alpha_k = 1 - (2 / pi) arctan(|d_k|^eta)                       (8.8)

so that ``alpha = 1`` (the fast bound) for ``d = 0`` and ``alpha -> 0`` (the
slow, robust bound) for ``|d| -> inf``; ``eta`` sets the sensitivity (small
``eta``: alpha drops at once for a small residual; large ``eta``: a dead zone
for ``|d| < 1``).  At ``eta = 0`` eq. 8.8 is ``1/2`` everywhere (``|d|^0 = 1``,
also at ``d = 0``), so the boundary condition ``alpha(0) = 1`` needs
``eta > 0``; ``eta = inf`` is the step ``1`` / ``1/2`` / ``0`` for
``|d| <`` / ``=`` / ``> 1``.

The feedback is not stated in the thesis; the loop here is DMC-style
(REPRODUCTION.md): the open-loop model ``X_m(k) = Phi X_m(k-1) + theta du(k-1)``
gives ``y_k^m = H X_m(k)``, the residual ``d_k`` is the DMC output bias, and the
controller state is ``X(k) = X_m(k) + 1 d_k``.  Optionally the residual fed to
eq. 8.8 is the mean of ``|d|`` over the last ``window`` samples (the "weighted
sum of the residuals over some user-specified period", with equal weights;
samples before ``k = 0`` count as 0).  The true plant is realised on the absolute
input (:func:`workbench.model.realize.realization`) and its gain multiplies the
input, ``x_p(k+1) = A_p x_p(k) + g_k B_p u(k)``, so a gain change at ``k`` acts on
the whole input from then on (a step ``1 -> 3`` at rest triples the steady
state output).  One sample::

    y(k)   = C_p x_p(k) + w(k);   d_k = y(k) - H X_m(k);   X(k) = X_m(k) + 1 d_k
    alpha  = eq. 8.8 on d_k (or its window mean), or a fixed alpha
    du(k)  = du^0 + alpha (du^1 - du^0),   du^i = -K^i X(k) + R^i Y_sp(k)
    u(k)   = u(k-1) + du(k);   x_p(k+1) = A_p x_p + g_k B_p u(k)
    X_m(k+1) = Phi X_m(k) + theta du(k)

The loop is one CasADi ``mapaccum`` function (SX); ``method="python"`` is the
numpy twin.

Rounding floor.  For ``eta < 1`` eq. 8.8 has an infinite slope at ``d = 0``:
with ``eta = 0.2`` a residual of ``1e-13`` -- the rounding noise of an exact
model run open loop for a hundred samples -- gives ``|d|^eta = 0.0025`` and
``alpha = 0.998``, and two evaluations of the same loop that round differently
disagree in alpha by ``1e-3``.  The residual is therefore taken as 0 when it is
at most ``d_floor`` (default :data:`D_FLOOR` = ``1e-9``, output units; just
above it eq. 8.8 gives ``alpha = 0.99`` for ``eta = 0.2``); ``d_floor = 0`` is
eq. 8.8 on the raw residual.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.base.signals import sequence
from workbench.design.fractional import FractionalMPC
from workbench.model.plants import as_plant
from workbench.model.realize import realization

__all__ = ["D_FLOOR", "TuningResult", "alpha_residual", "gain_step", "tuned_loop"]

D_FLOOR = 1e-9
"""Default rounding floor on the residual (output units): ``|d| <= D_FLOOR`` counts as 0."""


def alpha_residual(d, eta: float) -> np.ndarray:
    """Eq. 8.8: ``alpha = 1 - (2/pi) arctan(|d|^eta)`` (elementwise).

    Parameters
    ----------
    d : array_like
        Residual(s) ``y_k - y_k^m`` (output units).
    eta : float
        Sensitivity, ``0 <= eta <= inf`` (module docstring for the ends).

    Returns
    -------
    ndarray
        ``alpha`` in ``[0, 1]``, the shape of ``d``.
    """
    eta = _eta(eta, allow_inf=True)
    a = np.abs(np.asarray(d, dtype=float))
    if np.any(np.isnan(a)):
        raise WorkbenchError("d: residuals must not be NaN")
    if math.isinf(eta):
        return np.where(a < 1.0, 1.0, np.where(a > 1.0, 0.0, 0.5))
    with np.errstate(over="ignore"):
        return 1.0 - (2.0 / np.pi) * np.arctan(a ** eta)


def _eta(eta, allow_inf: bool = False) -> float:
    if isinstance(eta, bool) or not isinstance(eta, (int, float, np.integer, np.floating)):
        raise WorkbenchError(f"eta: expected a number >= 0, got {eta!r}")
    v = float(eta)
    if math.isnan(v) or v < 0 or (math.isinf(v) and not allow_inf):
        raise WorkbenchError(f"eta: expected {'0 <= eta <= inf' if allow_inf else 'a finite'} "
                             f"eta >= 0, got {eta!r}")
    return v


def gain_step(steps: int, at: int, before: float = 1.0, after: float = 3.0) -> np.ndarray:
    """Plant gain per sample: ``before`` for ``k < at``, ``after`` from ``k = at`` on."""
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise WorkbenchError(f"steps: expected a positive integer, got {steps!r}")
    if isinstance(at, bool) or not isinstance(at, (int, np.integer)) or at < 0:
        raise WorkbenchError(f"at: expected a sample index >= 0, got {at!r}")
    g = np.full(int(steps), float(before))
    g[int(at):] = float(after)
    return g


@dataclass(frozen=True)
class TuningResult:
    """Dynamic-tuning closed loop, one row per sample.

    Attributes
    ----------
    t : ndarray (steps,)
    y, ym, ysp, w : ndarray (steps,)
        Measured output, model output ``y^m = H X_m``, setpoint, output disturbance.
    u, du, du0, du1 : ndarray (steps,)
        Applied input and move; first moves of the two bounding designs.
    residual : ndarray (steps,)
        ``d_k = y_k - y_k^m``.
    d_used : ndarray (steps,)
        What eq. 8.8 saw: ``|d_k|`` or its window mean.
    alpha : ndarray (steps,)
    gain : ndarray (steps,)
        Plant gain ``g_k``.
    eta : float or None
        ``None`` for a fixed alpha.
    window : int
    method : str
    solve_time_s : float
    """

    t: np.ndarray
    y: np.ndarray
    ym: np.ndarray
    ysp: np.ndarray
    w: np.ndarray
    u: np.ndarray
    du: np.ndarray
    du0: np.ndarray
    du1: np.ndarray
    residual: np.ndarray
    d_used: np.ndarray
    alpha: np.ndarray
    gain: np.ndarray
    eta: float | None
    window: int
    method: str
    solve_time_s: float

    @property
    def ise(self) -> float:
        """``sum_k (ysp - y)^2``."""
        return float(np.sum((self.ysp - self.y) ** 2))


def _plant(fr: FractionalMPC, plant):

    m = fr.model
    if plant is None:
        raise WorkbenchError("plant: the dynamic-tuning loop needs the true plant (a Plant)")
    p = as_plant(plant)
    if (p.ny, p.nu) != (1, 1):
        raise WorkbenchError(f"plant: expected a SISO plant, got {p.ny}x{p.nu}")
    if not m.Ts:
        raise WorkbenchError("plant: the model has no sampling interval Ts to realise it at")
    return realization(p, m.Ts)


def _step_equations(fr, Ap, Bp, Cp, window, d_floor, z, ext, lib):
    """One sample on numpy or CasADi operands: ``(z_next, out)`` (module docstring)."""
    m = fr.model
    nx, npl = m.nx, Ap.shape[0]
    nP = sum(fr.P)
    if lib is np:
        def mt(A, x):
            return A @ x
        cat = np.concatenate
        atan, fabs = np.arctan, np.abs

        def ifelse(c, a, b):
            return a if c else b
    else:
        def mt(A, x):
            return ca.mtimes(ca.DM(A), x)
        cat = ca.vertcat
        atan, fabs = ca.atan, ca.fabs
        ifelse = ca.if_else
    xp = z[:npl]
    Xm = z[npl:npl + nx]
    up = z[npl + nx:npl + nx + 1]
    buf = z[npl + nx + 1:]
    Ysp = ext[:nP]
    w, g, eta, a_fix, fixed = ext[nP], ext[nP + 1], ext[nP + 2], ext[nP + 3], ext[nP + 4]
    y = mt(Cp, xp)[0] + w
    ym = mt(m.H, Xm)[0]
    d = y - ym
    ad = fabs(d)
    if window > 1:
        dbar = (ad + (np.sum(buf) if lib is np else ca.sum1(buf))) / window
    else:
        dbar = ad
    dbar = ifelse(dbar > d_floor, dbar, 0.0)
    a_tuned = 1.0 - (2.0 / np.pi) * atan(dbar ** eta)
    alpha = ifelse(fixed > 0.5, a_fix, a_tuned)
    ones = np.ones(nx)
    X = Xm + (ones * d if lib is np else ca.DM(ones) * d)
    du0 = -mt(fr.ctrl0.K, X)[0] + mt(fr.R(0.0), Ysp)[0]
    du1 = -mt(fr.ctrl1.K, X)[0] + mt(fr.R(1.0), Ysp)[0]
    du = du0 + alpha * (du1 - du0)
    u = up[0] + du
    xp_next = mt(Ap, xp) + (Bp[:, 0] * (g * u) if lib is np else ca.DM(Bp[:, 0]) * (g * u))
    Xm_next = mt(m.Phi, Xm) + (m.theta[:, 0] * du if lib is np else ca.DM(m.theta[:, 0]) * du)
    if window > 1:
        buf_next = cat([np.atleast_1d(ad), buf[:-1]]) if lib is np else ca.vertcat(ad, buf[:-1])
    else:
        buf_next = buf
    if lib is np:
        z_next = np.concatenate([xp_next, Xm_next, [u], buf_next])
        out = np.array([y, ym, u, du, du0, du1, d, dbar, alpha])
    else:
        z_next = ca.vertcat(xp_next, Xm_next, u, buf_next)
        out = ca.vertcat(y, ym, u, du, du0, du1, d, dbar, alpha)
    return z_next, out


def tuned_loop(
    fr: FractionalMPC,
    plant,
    steps: int,
    *,
    eta: float = 0.2,
    setpoint=1.0,
    gain=1.0,
    window: int = 1,
    alpha: float | None = None,
    disturbance=0.0,
    d_floor: float = D_FLOOR,
    method: str = "compiled",
) -> TuningResult:
    """Closed loop of the dynamically tuned alpha-controller (eq. 8.8, sec. 8.5.1).

    Parameters
    ----------
    fr : FractionalMPC
        SISO; ``ctrl0`` the slow (robust) bound, ``ctrl1`` the fast one; model
        without dead-time shift.
    plant : Plant
        True plant at gain 1 (realised on the absolute input).
    steps : int
    eta : float
        Sensitivity of eq. 8.8 (finite, ``>= 0``).
    setpoint, disturbance : scalar or list per step
        Setpoint (a step at ``k = 0`` for a scalar) and unmeasured output disturbance.
    gain : float or array_like (steps,)
        Plant gain ``g_k`` per sample (see :func:`gain_step`), ``1`` nominal.
    window : int
        Samples in the residual's moving mean (``1``: ``|d_k|`` itself).
    alpha : float, optional
        Fixed alpha instead of eq. 8.8 (``0``, ``1``: the bounding designs).
    d_floor : float
        Residuals (window means) ``<= d_floor`` are taken as 0 before eq. 8.8
        (module docstring, "Rounding floor"); ``0`` applies eq. 8.8 to the raw value.
    method : {"compiled", "python"}
        One CasADi ``mapaccum`` function, or the numpy per-step twin.
    """
    if not isinstance(fr, FractionalMPC):
        raise WorkbenchError(f"fr: expected a FractionalMPC, got {type(fr).__name__}")
    m = fr.model
    if (m.ny, m.nu) != (1, 1):
        raise WorkbenchError("fr: dynamic tuning (eq. 8.8) is implemented for SISO designs")
    if any(m.d):
        raise WorkbenchError("fr: the model must have no dead-time shift (d = 0)")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise WorkbenchError(f"steps: expected a positive integer, got {steps!r}")
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise WorkbenchError(f"window: expected a whole number of samples >= 1, got {window!r}")
    if method not in ("compiled", "python"):
        raise WorkbenchError(f"method: expected 'compiled' or 'python', got {method!r}")
    eta_v = _eta(eta)
    if isinstance(d_floor, bool) or not isinstance(d_floor, (int, float)) \
            or not (np.isfinite(d_floor) and d_floor >= 0):
        raise WorkbenchError(f"d_floor: expected a finite residual floor >= 0, got {d_floor!r}")
    if alpha is not None:
        if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.integer,
                                                             np.floating)) \
                or not np.isfinite(alpha):
            raise WorkbenchError(f"alpha: expected a finite number or None, got {alpha!r}")
    steps, window = int(steps), int(window)
    Ap, Bp, Cp = _plant(fr, plant)
    ysp = sequence(setpoint, steps, 1, "setpoint")[:, 0]
    w = sequence(disturbance, steps, 1, "disturbance")[:, 0]
    g = sequence(gain, steps, 1, "gain")[:, 0]
    nP = sum(fr.P)
    ext = np.column_stack([
        np.repeat(ysp[:, None], nP, axis=1), w, g, np.full(steps, eta_v),
        np.full(steps, 0.0 if alpha is None else float(alpha)),
        np.full(steps, 0.0 if alpha is None else 1.0),
    ])
    nz = Ap.shape[0] + m.nx + 1 + (window - 1)
    z0 = np.zeros(nz)
    t0 = time.perf_counter()
    if method == "compiled":
        zs = ca.SX.sym("z", nz)
        es = ca.SX.sym("ext", ext.shape[1])
        zn, out = _step_equations(fr, Ap, Bp, Cp, window, d_floor, zs, es, ca)
        f = ca.Function("tuned_step", [zs, es], [zn, out]).mapaccum("tuned_loop", steps)
        _, res = f(z0, ext.T)
        res = np.array(res, dtype=float)
    else:
        cols, z = [], z0
        for k in range(steps):
            z, o = _step_equations(fr, Ap, Bp, Cp, window, d_floor, z, ext[k], np)
            cols.append(o)
        res = np.array(cols).T
    wall = time.perf_counter() - t0
    y, ym, u, du, du0, du1, d, dbar, a = res
    Ts = m.Ts if m.Ts else 1.0
    return TuningResult(
        t=np.arange(steps) * Ts, y=y, ym=ym, ysp=ysp, w=w, u=u, du=du, du0=du0, du1=du1,
        residual=d, d_used=dbar, alpha=a, gain=g, eta=None if alpha is not None else eta_v,
        window=window, method=method, solve_time_s=wall,
    )
