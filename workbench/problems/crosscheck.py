"""Independent cross-check: the same parametric problems through cvxpy + Clarabel.

:class:`CvxProblem` takes the *numeric* affine data of a
:class:`~workbench.problems.common.ParametricProblem` (``H``, ``f(p)``, solver
rows, simple bounds) and builds a DPP-compliant cvxpy problem with one parameter
``p``, compiled once and re-solved per call.  The status follows the same
residual rules as the CasADi path; cvxpy's own status is ``solver_status``.
cvxpy is imported on first use (it costs about a second of imports to every command that
loads :mod:`workbench.problems` without cross-checking).
"""

from __future__ import annotations

import numpy as np

from workbench.base.errors import SolverError, WorkbenchError
from workbench.design.controller import Move
from workbench.problems.common import STATUSES, ParametricProblem, StepSolution

__all__ = ["CvxProblem", "map_cvxpy_status"]


def map_cvxpy_status(status: str | None) -> str:
    """cvxpy status -> ``"optimal" | "infeasible" | "failed"``."""
    import cvxpy as cp

    if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return "optimal"
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return "infeasible"
    return "failed"


class CvxProblem:
    """cvxpy + Clarabel twin of a CasADi MPC-QP / MPC-LP."""

    def __init__(self, problem: ParametricProblem, solver: str = "CLARABEL", **solver_opts) -> None:
        import cvxpy as cp

        self.problem = pb = problem
        self.solver = solver
        self.solver_opts = solver_opts or (
            {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
            if solver == "CLARABEL" else {}
        )
        self.p = cp.Parameter(pb.npar)
        self.x = x = cp.Variable(pb.nz)
        f = pb.Fp @ self.p + pb.f0
        obj = f @ x
        if pb.kind == "qp":
            obj = 0.5 * cp.quad_form(x, cp.psd_wrap(pb.H)) + obj
        cons = []
        if pb.Ag.shape[0]:
            r = pb.Ag @ x + pb.Cp @ self.p + pb.c0
            lo_i = np.flatnonzero(np.isfinite(pb.lo))
            hi_i = np.flatnonzero(np.isfinite(pb.hi))
            if lo_i.size:
                cons.append(r[lo_i] >= pb.lo[lo_i])
            if hi_i.size:
                cons.append(r[hi_i] <= pb.hi[hi_i])
        lb_i = np.flatnonzero(np.isfinite(pb.lbx))
        ub_i = np.flatnonzero(np.isfinite(pb.ubx))
        if lb_i.size:
            cons.append(x[lb_i] >= pb.lbx[lb_i])
        if ub_i.size:
            cons.append(x[ub_i] <= pb.ubx[ub_i])
        self.cvx = cp.Problem(cp.Minimize(obj), cons)
        if not self.cvx.is_dcp(dpp=True):  # pragma: no cover - construction guarantees DPP
            raise SolverError("crosscheck: the cvxpy problem is not DPP", status="failed")

    # the controller protocol: numpy only (cvxpy has no CasADi form)
    memory_size = 0
    symbol = None
    statuses = STATUSES

    @property
    def model(self):
        return self.problem.model

    @property
    def P(self) -> tuple[int, ...]:
        return self.problem.P

    @property
    def records(self) -> tuple[tuple[str, int], ...]:
        return self.problem.records

    def move(self, X, u_prev, Ysp, *, dD=None, innovation=None, memory=None, lib=np) -> Move:
        """As :meth:`ParametricProblem.move`, solved by cvxpy (``lib=numpy`` only)."""
        if lib is not np:
            raise WorkbenchError("method: the cvxpy cross-check runs per step only "
                                 "(method='python')")
        sol = self.solve_p(self.problem.params(X, u_prev, Ysp, dD))
        return Move(self.problem.C @ sol.dU, None,
                    np.concatenate([[STATUSES.index(sol.status)], sol.margins]))

    def solve(self, X, u_prev, Ysp) -> StepSolution:
        return self.solve_p(self.problem.params(X, u_prev, Ysp))

    def solve_p(self, p: np.ndarray) -> StepSolution:
        import cvxpy as cp

        pb = self.problem
        self.p.value = np.asarray(p, dtype=float)
        try:
            self.cvx.solve(solver=self.solver, **self.solver_opts)
            raw = str(self.cvx.status)
        except cp.error.SolverError as exc:
            raw = f"solver error: {exc}"
        x = self.x.value
        if x is None or raw.startswith("solver error"):
            x = np.full(pb.nz, np.nan)
        x = np.asarray(x, dtype=float).ravel()
        lba, uba = pb._row_bounds(p)
        status = pb._classify(x, lba, uba)
        if map_cvxpy_status(raw) == "infeasible":
            status = "infeasible"
        if status in ("infeasible", "failed"):
            x = np.zeros(pb.nz)
        dU = x[:pb.nM]
        with np.errstate(invalid="ignore"):
            margins = pb.G @ dU - pb.b(p)
        return StepSolution(
            x=x, dU=dU, du=pb.C @ dU, slack=x[pb.nM:pb.nM + pb.ns].copy(), status=status,
            solver_status=map_cvxpy_status(raw), raw_status=raw, margins=margins,
            objective=float(pb.objective_fun(x, p)),
        )
