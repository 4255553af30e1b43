"""Constrained closed-loop simulation as one CasADi function (exact plant, first version).

The true plant is the controller's own dual model (no mismatch, no disturbance),
with the timing of :mod:`workbench.simulate`: at sample ``k`` measure
``y(k) = H X(k)``; solve the MPC problem at ``p = [X(k); u(k-1); Y_sp(k)]`` with
``Y_sp(k)`` the current setpoint repeated over the horizon (as in
:func:`workbench.simulate.simulate`); apply ``u(k) = u(k-1) + du(k)``; then
``X(k+1) = Phi X(k) + theta du(k)``.

:func:`compile_loop` wraps one step (solver call included) in a CasADi
``Function`` and unrolls it with ``mapaccum`` over the steps;
:func:`closed_loop` runs either that function (``method="compiled"``) or a
per-step Python loop calling the same solver object (``method="python"``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.errors import WorkbenchError
from workbench.problems.common import STATUSES, ParametricProblem
from workbench.simulate import sequence

__all__ = ["ConstrainedResult", "closed_loop", "compile_loop", "step_function"]


@dataclass(frozen=True)
class ConstrainedResult:
    """Closed-loop trajectories, one row per sample ``k = 0 .. steps-1``.

    Attributes
    ----------
    t : ndarray (steps,)
    y, ysp : ndarray (steps, ny)
    u, du : ndarray (steps, nu)
    X : ndarray (steps, nx)
        State at ``k`` (before the move).
    status : ndarray of str (steps,)
        Per-step status (:data:`~workbench.problems.common.STATUSES`).
    margins : ndarray (steps, rows)
        ``G dU - b`` for the hard rows of eq. 7.2 (``inf``: absent bound).
    row_labels : list of str
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    du: np.ndarray
    ysp: np.ndarray
    X: np.ndarray
    status: np.ndarray
    margins: np.ndarray
    row_labels: list

    def active(self, tol: float = 1e-7) -> np.ndarray:
        """Boolean ``(steps, rows)``: row active (margin <= tol) at each step."""
        return self.margins <= tol

    def active_sets(self, tol: float = 1e-7) -> list[tuple[int, ...]]:
        """Active row indices per step."""
        return [tuple(np.flatnonzero(r).tolist()) for r in self.active(tol)]


def _rep(problem: ParametricProblem) -> np.ndarray:
    """``nP x ny`` map repeating each output's setpoint over its horizon."""
    return np.repeat(np.eye(problem.ny), problem.spec.P, axis=0)


def step_function(problem: ParametricProblem) -> ca.Function:
    """One closed-loop step ``(z, ysp) -> (z_next, out)``, ``z = [X; u(k-1)]``.

    ``out = [X(k); y(k); u(k); du(k); status_code; margins]``.
    """
    m = problem.model
    nx, nu = problem.nx, problem.nu
    z = ca.MX.sym("z", nx + nu)
    ysp = ca.MX.sym("ysp", problem.ny)
    X, up = z[:nx], z[nx:]
    p = ca.vertcat(X, up, ca.mtimes(ca.DM(_rep(problem)), ysp))
    x, code = problem.solve_sym(p)
    dU = x[:problem.nM]
    du = ca.mtimes(ca.DM(problem.C), dU)
    u = up + du
    Xn = ca.mtimes(ca.DM(m.Phi), X) + ca.mtimes(ca.DM(m.theta), du)
    y = ca.mtimes(ca.DM(m.H), X)
    margins = ca.mtimes(ca.DM(problem.G), dU) - problem.b_sym(p)
    out = ca.vertcat(X, y, u, du, code, margins)
    return ca.Function("mpc_step", [z, ysp], [ca.vertcat(Xn, u), out], ["z", "ysp"],
                       ["z_next", "out"])


def compile_loop(problem: ParametricProblem, steps: int) -> ca.Function:
    """``mapaccum`` of :func:`step_function` over ``steps`` (cached on the problem)."""
    cache = problem.__dict__.setdefault("_loops", {})
    if steps not in cache:
        cache[steps] = step_function(problem).mapaccum("mpc_loop", steps)
    return cache[steps]


def _unpack(problem, out: np.ndarray, ysp: np.ndarray, steps: int) -> ConstrainedResult:
    nx, ny, nu = problem.nx, problem.ny, problem.nu
    i = 0
    parts = []
    for w in (nx, ny, nu, nu, 1):
        parts.append(out[i:i + w].T)
        i += w
    Xs, y, u, du, code = parts
    margins = out[i:].T
    Ts = problem.model.Ts if problem.model.Ts else 1.0
    status = np.array([STATUSES[int(c)] for c in np.rint(code[:, 0])])
    return ConstrainedResult(
        t=np.arange(steps) * Ts, y=y, u=u, du=du, ysp=ysp, X=Xs, status=status,
        margins=margins, row_labels=list(problem.row_labels),
    )


def closed_loop(
    problem: ParametricProblem,
    steps: int,
    *,
    setpoint=1.0,
    method: str = "compiled",
    x0=None,
    u0=None,
    stepper=None,
) -> ConstrainedResult:
    """Simulate the constrained MPC loop against the exact model.

    Parameters
    ----------
    problem : MPCQP or MPCLP
    steps : int
    setpoint : scalar, list per step or array (steps, ny)
        See :func:`workbench.simulate.sequence`.
    method : {"compiled", "python"}
        One CasADi ``mapaccum`` function, or a per-step Python loop over the
        same solver object.
    x0, u0 : array_like, optional
        Initial state ``X(0)`` and past input ``u(-1)`` (default zero: at rest).
    stepper : object with ``solve_p(p) -> StepSolution``, optional
        Per-step solver for ``method="python"`` (default ``problem`` itself;
        e.g. a :class:`~workbench.problems.crosscheck.CvxProblem`).
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise WorkbenchError(f"steps: expected a positive integer, got {steps!r}")
    if method not in ("compiled", "python"):
        raise WorkbenchError(f"method: expected 'compiled' or 'python', got {method!r}")
    nx, nu, ny = problem.nx, problem.nu, problem.ny
    ysp = sequence(setpoint, steps, ny, "setpoint")
    X = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float).ravel()
    up = np.zeros(nu) if u0 is None else np.asarray(u0, dtype=float).ravel()
    if X.size != nx:
        raise WorkbenchError(f"x0: expected {nx} states, got {X.size}")
    if up.size != nu:
        raise WorkbenchError(f"u0: expected {nu} inputs, got {up.size}")
    if method == "compiled":
        loop = compile_loop(problem, int(steps))
        _, out = loop(np.concatenate([X, up]), ysp.T)
        return _unpack(problem, np.array(out, dtype=float), ysp, steps)
    m = problem.model
    rep = _rep(problem)
    stepper = problem if stepper is None else stepper
    cols = []
    for k in range(steps):
        p = np.concatenate([X, up, rep @ ysp[k]])
        sol = stepper.solve_p(p)
        u = up + sol.du
        cols.append(np.concatenate([X, m.H @ X, u, sol.du, [STATUSES.index(sol.status)],
                                    sol.margins]))
        X = m.Phi @ X + m.theta @ sol.du
        up = u
    return _unpack(problem, np.array(cols).T, ysp, steps)
