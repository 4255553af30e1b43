"""Fractional-horizon MPC with hard constraints: the USL algorithm (thesis sec. 8.4).

Two unconstrained designs, a slow one (``alpha = 0``) and a fast one
(``alpha = 1``), give at every sample the unconstrained move vectors ``dU^0``
and ``dU^1`` (Step 2); the *unconstrained stable line* is
``dU^alpha = dU^0 + alpha (dU^1 - dU^0)`` (Step 3).  Step 4 takes the largest
``alpha`` in ``[0, 1]`` for which every predicted hard constraint of sec. 7.2 --
``du`` over the control horizon, ``u = L dU + u(k-1)`` over the control
horizon, ``y = Phi_p X + A dU`` over the prediction horizon -- holds along the
line; Step 5 applies the first move of ``dU^alpha``.

Step 4 is a vectorised ratio test.  With the constraint rows ``G dU >= b(p)``
of :class:`~workbench.problems.common.ParametricProblem` (finite rows only;
``p = [X; u(k-1); Y_sp]``), ``g0 = G dU^0 - b`` and ``gd = G (dU^1 - dU^0)``::

    line  = min over rows with gd < -GD_TOL of  g0 / (-gd)      (BIG if none)
    alpha = clip(safety * line, 0, 1)           when min(g0) >= -tol
    alpha = 0                                   otherwise (Assumption 2 fails)

``safety`` in ``(0, 1]`` takes "alpha smaller than the value that satisfies the
constraints" (Step 4's note).  Rows with ``|gd| <= GD_TOL`` cannot move by more
than ``GD_TOL`` over ``[0, 1]`` and are treated as constant.  Per-step status
(:data:`USL_STATUSES`):

* ``"fast"`` -- no constraint limits the line on ``[0, 1]``: ``alpha = 1``;
* ``"limited"`` -- ``alpha < 1`` set by the first constraint the line meets
  (point P of Fig. 8.3);
* ``"assumption2-failed"`` -- the slow controller's own prediction already
  violates a constraint (``min(g0) < -tol``), but some ``alpha`` in ``(0, 1]``
  would satisfy all of them; fall back to ``alpha = 0`` (REPRODUCTION.md);
* ``"no-feasible-alpha"`` -- no point of the segment satisfies all the
  predicted constraints; ``alpha = 0``.

:class:`USLController` is a controller of :mod:`workbench.design.controller`: its
``move`` runs Steps 2-4 on numpy or CasADi (SX, no solver call) operands, so
:func:`workbench.simulation.simulate` runs the USL loop as one CasADi ``mapaccum``
function on the same plants, estimator and state layout as the constrained QP
loop (``method="python"``: the numpy twin, one step at a time).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.base.tol import BIG
from workbench.design.controller import Move
from workbench.design.fractional import FractionalMPC
from workbench.design.mpc import UnconstrainedMPC
from workbench.problems.common import FEAS_TOL
from workbench.problems.qp import MPCQP
from workbench.problems.spec import MPCSpec

__all__ = [
    "GD_TOL",
    "USL_STATUSES",
    "USLController",
    "USLStep",
    "usl",
]

USL_STATUSES = ("fast", "limited", "assumption2-failed", "no-feasible-alpha")
GD_TOL = 1e-12
"""Rows whose change ``|G (dU^1 - dU^0)|`` is at most this are constant along the line."""


def _bound(value, name: str):
    """``None``, a scalar ``c`` (``|.| <= c``) or a pair ``(lo, hi)`` -> ``(lo, hi)``."""
    if value is None:
        return None, None
    try:
        arr = None if isinstance(value, str) else np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.size not in (1, 2) or np.any(np.isnan(arr)):
        raise WorkbenchError(f"{name}: expected None, a bound c (|{name}| <= c) or a pair "
                             f"(lo, hi), got {value!r}")
    if arr.size == 1:
        if arr[0] < 0:
            raise WorkbenchError(f"{name}: a symmetric bound must be >= 0, got {value!r}")
        return -float(arr[0]), float(arr[0])
    return float(arr[0]), float(arr[1])


@dataclass(frozen=True)
class USLStep:
    """One USL decision (numpy), see :meth:`USLController.step`.

    Attributes
    ----------
    dU0, dU1 : ndarray (sum(M),)
        Unconstrained move vectors of the slow and fast designs (padded layout).
    dU : ndarray (sum(M),)
        ``dU^alpha``.
    du : ndarray (nu,)
        Applied first move.
    alpha : float
    line : float
        Unclipped ratio-test value (``BIG`` = no constraint meets the line).
    status : str
        One of :data:`USL_STATUSES`.
    margins0, margins : ndarray (rows,)
        ``G dU - b`` at ``alpha = 0`` and at the applied ``alpha`` (finite rows).
    """

    dU0: np.ndarray
    dU1: np.ndarray
    dU: np.ndarray
    du: np.ndarray
    alpha: float
    line: float
    status: str
    margins0: np.ndarray
    margins: np.ndarray


@dataclass(frozen=True, eq=False)
class USLController:
    """The USL algorithm's data: the two designs and the constraint rows (sec. 8.4).

    Attributes
    ----------
    fr : FractionalMPC
        ``ctrl0`` slow, ``ctrl1`` fast (Step 1).
    problem : MPCQP
        The constrained QP in the padded layout (``P``, ``M`` the longer of the
        two designs, weights of the longer-``M`` design): provides the rows
        ``G dU >= Bp p + b0`` of sec. 7.2, the plant realisation and the state
        layout, and is the fixed-structure QP to compare with.
    rows : ndarray of int
        Indices of the finite rows of ``problem.G`` used by the ratio test.
    row_labels : list of str
    safety : float
        Factor ``(0, 1]`` on the ratio-test value (Step 4's note).
    tol : float
        Feasibility tolerance on ``g0`` (absolute).
    """

    fr: FractionalMPC
    problem: MPCQP
    rows: np.ndarray
    row_labels: list
    safety: float
    tol: float

    @property
    def G(self) -> np.ndarray:
        return self.problem.G[self.rows]

    @property
    def Bp(self) -> np.ndarray:
        return self.problem.Bp[self.rows]

    @property
    def b0(self) -> np.ndarray:
        return self.problem.b0[self.rows]

    def params(self, X, u_prev, Ysp) -> np.ndarray:
        """``p = [X; u(k-1); Y_sp]`` (see :meth:`ParametricProblem.params`)."""
        return self.problem.params(X, u_prev, Ysp)

    # ------------------------------------------------ the controller protocol
    memory_size = 0
    symbol = ca.SX
    statuses = USL_STATUSES
    vector_records = ("du0", "du1", "margins")     # per input / per row, also when 1 wide

    @property
    def model(self):
        return self.fr.model

    @property
    def P(self) -> tuple[int, ...]:
        return tuple(self.problem.spec.P)

    @property
    def records(self) -> tuple[tuple[str, int], ...]:
        """``du0``, ``du1`` (first moves of the two designs), ``alpha``, ``line``,
        ``status`` (code of :data:`USL_STATUSES`), ``margins0_min`` (smallest margin at
        ``alpha = 0``) and ``margins`` (``G dU^alpha - b``, the finite rows)."""
        nu = self.problem.nu
        return (("du0", nu), ("du1", nu), ("alpha", 1), ("line", 1), ("status", 1),
                ("margins0_min", 1), ("margins", self.rows.size))

    def move(self, X, u_prev, Ysp, *, dD=None, innovation=None, memory=None, lib=np) -> Move:
        """Steps 2-4 at ``p = [X; u(k-1); Y_sp; dD]`` on numpy or CasADi (SX) operands."""
        problem = self.problem
        if lib is np:
            st = self.step_p(problem.params(X, u_prev, Ysp, dD))
            g0min = np.min(st.margins0) if st.margins0.size else BIG
            return Move(problem.C @ st.dU, None, np.concatenate(
                [problem.C @ st.dU0, problem.C @ st.dU1,
                 [st.alpha, st.line, USL_STATUSES.index(st.status), g0min], st.margins]))
        p = ca.vertcat(X, u_prev, Ysp, dD)
        dU0, dU1 = self._moves(p, _mt)
        b = _mt(self.Bp, p) + ca.DM(self.b0)
        g0 = _mt(self.G, dU0) - b
        gd = _mt(self.G, dU1 - dU0)
        alpha, line, code = _ratio(g0, gd, self.safety, self.tol, ca)
        dU = dU0 + alpha * (dU1 - dU0)
        g0min = ca.mmin(g0) if g0.numel() else ca.SX(BIG)
        C = problem.C
        return Move(_mt(C, dU), None, ca.vertcat(_mt(C, dU0), _mt(C, dU1), alpha, line, code,
                                                 g0min, _mt(self.G, dU) - b))

    def _moves(self, p, mtimes):
        nx = self.problem.nx
        X = p[:nx]
        Ysp = p[nx + self.problem.nu:nx + self.problem.nu + self.problem.nP]
        E = Ysp - mtimes(self.fr.Phi_p, X)
        return mtimes(self.fr.A_star(0.0), E), mtimes(self.fr.A_star(1.0), E)

    def step(self, X, u_prev, Ysp) -> USLStep:
        """Steps 2-4 at one state (numpy): the two moves, alpha, the applied move."""
        return self.step_p(self.params(X, u_prev, Ysp))

    def step_p(self, p: np.ndarray) -> USLStep:
        """:meth:`step` at a stacked parameter vector ``p = [X; u(k-1); Y_sp]``."""
        dU0, dU1 = self._moves(p, np.dot)
        b = self.Bp @ p + self.b0
        g0 = self.G @ dU0 - b
        gd = self.G @ (dU1 - dU0)
        alpha, line, code = _ratio(g0, gd, self.safety, self.tol, np)
        dU = dU0 + alpha * (dU1 - dU0)
        return USLStep(dU0=dU0, dU1=dU1, dU=dU, du=self.problem.C @ dU, alpha=float(alpha),
                       line=float(line), status=USL_STATUSES[int(code)], margins0=g0,
                       margins=self.G @ dU - b)


class _NP:
    """numpy versions of the CasADi primitives used by :func:`_ratio`."""

    @staticmethod
    def mmin(x):
        return np.min(x) if np.size(x) else BIG

    @staticmethod
    def mmax(x):
        return np.max(x) if np.size(x) else -BIG

    fmin = staticmethod(np.minimum)
    fmax = staticmethod(np.maximum)

    @staticmethod
    def if_else(c, a, b):
        return np.where(c, a, b)


def _ratio(g0, gd, safety: float, tol: float, lib):
    """Vectorised ratio test of Step 4 (module docstring): ``(alpha, line, code)``.

    ``lib`` is ``numpy`` (array inputs) or ``casadi`` (SX inputs); the same
    arithmetic runs in both so the compiled and the Python loops agree.
    """
    ops = _NP if lib is np else ca
    if lib is np:
        dec = (gd < -GD_TOL).astype(float)
        inc = (gd > GD_TOL).astype(float)
        flat = 1.0 - dec - inc
    else:
        dec = ca.if_else(gd < -GD_TOL, 1.0, 0.0)
        inc = ca.if_else(gd > GD_TOL, 1.0, 0.0)
        flat = 1.0 - dec - inc
    neg = -gd
    # upper limits from rows that tighten along the line, lower limits from rows that relax
    up = dec * (g0 / ops.fmax(neg, GD_TOL)) + (1.0 - dec) * BIG
    lo = inc * (-g0 / ops.fmax(gd, GD_TOL)) + (1.0 - inc) * (-BIG)
    line = ops.mmin(up) if not _empty(g0) else BIG
    ok0 = ops.mmin(g0) >= -tol if not _empty(g0) else True
    alpha_line = ops.fmin(ops.fmax(safety * line, 0.0), 1.0)
    lo_all = ops.fmax(ops.mmax(lo), 0.0) if not _empty(g0) else 0.0
    hi_all = ops.fmin(line, 1.0)
    flat_ok = ops.mmin(flat * g0 + (1.0 - flat) * BIG) >= -tol if not _empty(g0) else True
    if lib is np:
        exists = bool(lo_all <= hi_all + 1e-15 and flat_ok)
        if ok0:
            return alpha_line, line, (0 if line >= 1.0 else 1)
        return 0.0, line, (2 if exists else 3)
    exists = ca.logic_and(lo_all <= hi_all + 1e-15, flat_ok)
    alpha = ca.if_else(ok0, alpha_line, 0.0)
    code = ca.if_else(ok0, ca.if_else(line >= 1.0, 0, 1), ca.if_else(exists, 2, 3))
    return alpha, line, code


def _empty(x) -> bool:
    return (x.numel() if hasattr(x, "numel") else np.size(x)) == 0


def usl(
    slow: UnconstrainedMPC | FractionalMPC,
    fast: UnconstrainedMPC | None = None,
    *,
    du=None,
    u=None,
    y=None,
    safety: float = 1.0,
    tol: float = FEAS_TOL,
) -> USLController:
    """Build the USL controller of sec. 8.4 (Step 1 and the constraint rows).

    Parameters
    ----------
    slow : UnconstrainedMPC or FractionalMPC
        The slow design (``alpha = 0``), or a :class:`FractionalMPC` whose
        ``ctrl0`` / ``ctrl1`` are the slow / fast designs.
    fast : UnconstrainedMPC, optional
        The fast design (``alpha = 1``), when ``slow`` is a design.
    du, u, y : None, float or (lo, hi)
        Hard bounds on the moves, the inputs and the predicted outputs
        (``c`` means ``-c <= . <= c``), applied over the control horizon (du, u)
        and the prediction horizon (y) of the padded layout.
    safety : float
        Factor in ``(0, 1]`` on the ratio-test value.
    tol : float
        Absolute feasibility tolerance on the predicted constraints.

    Examples
    --------
    Between a cautious (``lam = 1``) and a deadbeat (``lam = 0``) design for
    ``2 e^-s / (5 s + 1)`` (``Ts = 1``), with ``|du| <= 1``.  From rest the fast
    first move (``2.76``) would break the bound: alpha stops where the line meets it,
    ``(1 - du^0) / (du^1 - du^0)``:

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0),
    ...                                 n=6, slow="exact")
    >>> slow = wb.unconstrained(model, P=8, M=2, lam=1.0)
    >>> fast = wb.unconstrained(model, P=8, M=2, lam=0.0)
    >>> ctl = wb.usl(slow, fast, du=1.0)
    >>> st = ctl.step(np.zeros(model.nx), 0.0, 1.0)
    >>> st.status, round(st.alpha, 4), np.round(st.du, 6)
    ('limited', 0.1652, array([1.]))
    >>> du0, du1 = st.dU0[0], st.dU1[0]
    >>> round(float((1.0 - du0) / (du1 - du0)), 4)
    0.1652

    In closed loop alpha returns to 1 once the bound no longer binds:

    >>> res = wb.simulate(ctl, None, 30)
    >>> res.status[:4].tolist(), np.round(res.alpha[:4], 4), round(float(np.abs(res.du).max()), 6)
    (['limited', 'limited', 'fast', 'fast'], array([0.1652, 0.6312, 1.    , 1.    ]), 1.0)
    """
    if isinstance(slow, FractionalMPC):
        if fast is not None:
            raise WorkbenchError("fast: give either a FractionalMPC or two designs, not both")
        fr = slow
    else:
        if not isinstance(slow, UnconstrainedMPC):
            raise WorkbenchError(f"slow: expected an UnconstrainedMPC or a FractionalMPC, got "
                                 f"{type(slow).__name__}")
        if not isinstance(fast, UnconstrainedMPC):
            raise WorkbenchError(f"fast: expected an UnconstrainedMPC, got {type(fast).__name__}")
        fr = FractionalMPC(slow, fast, label="USL (slow, fast)")
    for c in (fr.ctrl0, fr.ctrl1):
        if c.gamma_s > 0:
            raise WorkbenchError("slow: the USL needs full move vectors (gamma_s = 0)")
    if fr.model.Gamma is not None:
        raise WorkbenchError("slow: the USL loop has no measured-disturbance feedforward; use a "
                             "model without Gamma")
    if isinstance(safety, bool) or not isinstance(safety, (int, float)) or not 0 < safety <= 1:
        raise WorkbenchError(f"safety: expected a factor in (0, 1], got {safety!r}")
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not tol >= 0:
        raise WorkbenchError(f"tol: expected a tolerance >= 0, got {tol!r}")
    lo_du, hi_du = _bound(du, "du")
    lo_u, hi_u = _bound(u, "u")
    lo_y, hi_y = _bound(y, "y")
    big = fr.ctrl1 if sum(fr.ctrl1.M) >= sum(fr.ctrl0.M) else fr.ctrl0
    lam = np.zeros(sum(fr.M))
    lam[fr._rows(big)] = big.lam
    spec = MPCSpec(P=list(fr.P), M=list(fr.M), lam=lam, du_min=lo_du, du_max=hi_du,
                   u_min=lo_u, u_max=hi_u, y_min=lo_y, y_max=hi_y)
    problem = MPCQP(fr.model, spec)
    rows = np.flatnonzero(np.isfinite(problem.b0))
    labels = [problem.row_labels[i] for i in rows]
    return USLController(fr=fr, problem=problem, rows=rows, row_labels=labels,
                         safety=float(safety), tol=float(tol))


def _mt(A, x):
    return ca.mtimes(ca.DM(A), x)
