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
input (:func:`workbench.loop.plant.true_plant`) and a per-sample relative gain
error multiplies the input, ``x_p(k+1) = A_p x_p(k) + B_p ((1 + Delta k_k) u(k))``
(:class:`workbench.loop.plant.Mismatch`), so a gain change at ``k`` acts on the whole
input from then on (a step ``Delta k: 0 -> 2`` at rest triples the steady state
output).  One sample::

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
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.design.controller import Move, mtimes, vcat
from workbench.design.fractional import FractionalMPC

__all__ = ["D_FLOOR", "TunedAlpha", "alpha_residual", "gain_step"]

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


def gain_step(steps: int, at: int, before: float = 0.0, after: float = 2.0) -> np.ndarray:
    """Relative gain error ``Delta k`` per sample (``0`` nominal): ``before`` for ``k < at``,
    ``after`` from ``k = at`` on (the default, ``0 -> 2``, triples the gain); for
    ``Mismatch(gain=...)``."""
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise WorkbenchError(f"steps: expected a positive integer, got {steps!r}")
    if isinstance(at, bool) or not isinstance(at, (int, np.integer)) or at < 0:
        raise WorkbenchError(f"at: expected a sample index >= 0, got {at!r}")
    g = np.full(int(steps), float(before))
    g[int(at):] = float(after)
    return g


@dataclass(frozen=True, eq=False)
class TunedAlpha:
    """The alpha-controller tuned every sample by eq. 8.8 (or at a fixed alpha).

    A controller of :mod:`workbench.design.controller`::

        d_k    = innovation (the DMC residual y(k) - H X_m(k) with observer "dmc" or "none",
                 the one-step prediction error with a gain matrix);  |d| or its window mean
        alpha  = eq. 8.8 on it (0 when <= d_floor), or the fixed ``alpha``
        du(k)  = du^0 + alpha (du^1 - du^0),   du^i = -K^i X(k) + R^i Y_sp(k)

    Attributes
    ----------
    fr : FractionalMPC
        SISO, no dead-time shift; ``ctrl0`` the slow (robust) bound, ``ctrl1`` the fast.
    eta : float
        Sensitivity of eq. 8.8 (finite, ``>= 0``).
    window : int
        Samples in the residual's moving mean (``1``: ``|d_k|`` itself); the
        ``window - 1`` past values are the controller's memory.
    d_floor : float
        Residuals (window means) ``<= d_floor`` count as 0 (module docstring).
    alpha : float or None
        Fixed alpha instead of eq. 8.8 (``0``, ``1``: the bounding designs); the
        move is then ``du^0 + alpha (du^1 - du^0)`` (not ``fr.at(alpha)``, whose
        interpolated gains round differently).

    Records per step: ``du0``, ``du1``, ``residual`` (``d_k``), ``d_used`` (what
    eq. 8.8 saw) and ``alpha``.

    Examples
    --------
    ``M = 1 + alpha`` on ``2 / (5 s + 1)`` (``Ts = 1``): ``alpha = 0`` is the one-move
    design, ``alpha = 1`` the two-move one, deadbeat on this plant.  The plant gain
    doubles at ``k = 10`` (``Delta k: 0 -> 1``), where the deadbeat loop has its pole at
    ``z = -Delta k = -1`` (its exact gain margin, :func:`workbench.gain_margins`, is
    ``Delta k < 1``) and oscillates for ever; eq. 8.8 keeps alpha at 1 while the
    model is exact and lowers it on the residual, and beats both bounds:

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], Ts=1.0), n=4, slow="exact")
    >>> fr = wb.fractional(model, P=8, m=1)
    >>> mm = wb.Mismatch(gain=wb.gain_step(40, at=10, after=1.0))
    >>> laws = {"slow": wb.TunedAlpha(fr, alpha=0.0), "fast": wb.TunedAlpha(fr, alpha=1.0),
    ...         "tuned": wb.TunedAlpha(fr, eta=0.2)}
    >>> runs = {name: wb.simulate(law, None, 40, mismatch=mm) for name, law in laws.items()}
    >>> {name: round(float(r.iae[0]), 3) for name, r in runs.items()}
    {'slow': 4.997, 'fast': 3.935, 'tuned': 1.711}
    >>> float(runs["tuned"].alpha[:10].min()), round(float(runs["tuned"].alpha.min()), 3)
    (1.0, 0.544)
    >>> round(float(runs["fast"].y[-1, 0]), 4), round(float(runs["tuned"].y[-1, 0]), 4)
    (1.1, 1.0005)
    """

    fr: FractionalMPC
    eta: float = 0.2
    window: int = 1
    d_floor: float = D_FLOOR
    alpha: float | None = None

    records = (("du0", 1), ("du1", 1), ("residual", 1), ("d_used", 1), ("alpha", 1))
    symbol = ca.SX

    def __post_init__(self) -> None:
        fr = self.fr
        if not isinstance(fr, FractionalMPC):
            raise WorkbenchError(f"fr: expected a FractionalMPC, got {type(fr).__name__}")
        m = fr.model
        if (m.ny, m.nu) != (1, 1):
            raise WorkbenchError("fr: dynamic tuning (eq. 8.8) is implemented for SISO designs")
        if any(m.d):
            raise WorkbenchError("fr: the model must have no dead-time shift (d = 0)")
        w = self.window
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or w < 1:
            raise WorkbenchError(f"window: expected a whole number of samples >= 1, got {w!r}")
        object.__setattr__(self, "window", int(w))
        object.__setattr__(self, "eta", _eta(self.eta))
        f = self.d_floor
        if isinstance(f, bool) or not isinstance(f, (int, float)) \
                or not (np.isfinite(f) and f >= 0):
            raise WorkbenchError(f"d_floor: expected a finite residual floor >= 0, got {f!r}")
        a = self.alpha
        if a is not None:
            if isinstance(a, bool) or not isinstance(a, (int, float, np.integer, np.floating)) \
                    or not np.isfinite(a):
                raise WorkbenchError(f"alpha: expected a finite number or None, got {a!r}")
            object.__setattr__(self, "alpha", float(a))
        object.__setattr__(self, "_R", (fr.R(0.0), fr.R(1.0)))

    @property
    def model(self):
        return self.fr.model

    @property
    def P(self) -> tuple[int, ...]:
        return self.fr.P

    @property
    def memory_size(self) -> int:
        return self.window - 1

    def move(self, X, u_prev=None, Ysp=None, *, dD=None, innovation=None, memory=None,
             lib=np) -> Move:
        """One sample of the tuned law (class docstring); ``innovation`` is needed."""
        if innovation is None:
            raise WorkbenchError("innovation: the tuned alpha-controller needs the model "
                                 "residual y(k) - H X_m(k)")
        fr, window = self.fr, self.window
        if lib is np:
            atan, fabs = np.arctan, np.abs

            def ifelse(c, a, b):
                return a if c else b
            buf = np.zeros(0) if memory is None else np.asarray(memory, dtype=float)
        else:
            atan, fabs, ifelse = ca.atan, ca.fabs, ca.if_else
            buf = memory
        d = innovation[0]
        ad = fabs(d)
        if window > 1:
            dbar = (ad + (np.sum(buf) if lib is np else ca.sum1(buf))) / window
        else:
            dbar = ad
        dbar = ifelse(dbar > self.d_floor, dbar, 0.0)
        if self.alpha is None:
            alpha = 1.0 - (2.0 / np.pi) * atan(dbar ** self.eta)
        else:
            alpha = self.alpha
        R0, R1 = self._R
        du0 = -mtimes(lib, fr.ctrl0.K, X)[0] + mtimes(lib, R0, Ysp)[0]
        du1 = -mtimes(lib, fr.ctrl1.K, X)[0] + mtimes(lib, R1, Ysp)[0]
        du = du0 + alpha * (du1 - du0)
        mem = None
        if window > 1:
            mem = np.concatenate([np.atleast_1d(ad), buf[:-1]]) if lib is np \
                else ca.vertcat(ad, buf[:-1])
        return Move(vcat(lib, [du]), mem, vcat(lib, [du0, du1, d, dbar, alpha]))
