"""Shared machinery of the parametric MPC-QP / MPC-LP (thesis sec. 7.2).

A problem is generated *symbolically* in CasADi (SX) once per (model, spec):

* parameters ``p = [X(k); u(k-1); Y_sp(k); dD(k)]`` (``nx + nu + sum(P) + nd * max(P)``);
  ``dD(k) = [dd(k); .. ; dd(k + max(P) - 1)]`` is the measured-disturbance move
  profile (eq. 5.2, ``Y_p = Phi_p X + A dU + B dD``), present only when the
  model carries a measured-disturbance input ``Gamma`` (eq. 5.1,
  :func:`workbench.estimation.feedforward.with_disturbances`);
* decision ``x = [dU(k); aux]`` where ``aux`` holds the output-constraint slacks
  (soft constraints) and, for the LP, the 1-norm error bounds ``e``;
* objective ``1/2 x^T H x + f(p)^T x + J0(p)`` and solver rows
  ``lo <= Ag x + c(p) <= hi`` plus simple bounds ``lbx <= x <= ubx``.

``H``, ``Ag`` are constant and ``f``, ``c`` affine in ``p``; the affine maps are
extracted from the symbolic expressions (jacobians) and kept as numpy arrays.
Separately, the hard constraint set of eq. 7.2 over ``dU`` alone,
``G dU >= b(p)``, is kept in the thesis's fixed row layout
``[I; -I; L; -L; A; -A]`` (``b`` has ``-inf`` entries for absent bounds) for the
active-set analyses; its margins ``G dU - b`` are reported at every step.

Eq. 7.2 as printed has ``-H_y - Phi_p X(k)`` in the last block of ``b``; the
correct entry (from ``-A dU >= -H_y + Phi_p X``) is ``-H_y + Phi_p X(k)``.

Status of one solve (never an exception, never NaN in the returned move):
``"optimal"``; ``"softened"`` (optimal, some output slack > 0); ``"infeasible"``
(the returned point violates the hard rows: the move falls back to ``dU = 0``,
i.e. the input is held); ``"failed"`` (non-finite solver output, same fallback).
The status is decided from the residuals of the returned point, the same way in
numpy and inside CasADi graphs, so that compiled and Python loops agree; the
back-end's own return status is kept as ``solver_status``.

Scale (issue 19): the back-end never sees the user's units.  Every decision
variable is divided by the scale of its channel (a move ``du_j`` by the input
scale ``s_u[j]``, a slack or LP error bound of output ``i`` by ``s_y[i]``,
:func:`channel_scales`), every solver row by its largest coefficient after that
(row equilibration), and the objective by its largest curvature / weight.  The
normalised problem is the same for the same loop written in any units (to
rounding), so the back-end's own absolute tolerances, the plugin choice and
the residual-based status are unit-free; the solution is mapped back before it
is returned.  The status tests residuals *relative* to ``|a_i| |z| + |b_i| + 1``
in the normalised space (:data:`FEAS_RTOL`; the ``1`` is the row's own scale).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.base.errors import SolverError, WorkbenchError
from workbench.base.quiet import c_stdout_silenced
from workbench.base.tol import BIG
from workbench.design.controller import Move
from workbench.design.matrices import Phi_p, dynamic_matrix, first_move_selector
from workbench.model.dualmodel import DualModel
from workbench.problems.spec import MPCSpec, ResolvedSpec

__all__ = ["STATUSES", "StepSolution", "ParametricProblem", "channel_scales",
           "map_solver_status"]

STATUSES = ("optimal", "softened", "infeasible", "failed")
FEAS_TOL = 1e-6
"""Absolute residual tolerance kept for :mod:`workbench.problems.usl` (its own
normalised tests); the solve status uses :data:`FEAS_RTOL`."""

FEAS_RTOL = 1e-6
"""A returned point is ``"infeasible"`` when a hard row (or simple bound) of the
*normalised* problem is violated by more than ``FEAS_RTOL * (|a_i| |z| + |b_i| + 1)``:
relative to the row's terms and its bound, with ``1`` the row's own scale after
equilibration (so a bound at 0 is judged against the channel's scale, not against 0)."""

SLACK_TOL = FEAS_RTOL / 10
"""An output slack above ``SLACK_TOL * s_y[i]`` (relative to its output's scale,
:func:`channel_scales`) makes the step ``"softened"``."""

_PLUGIN_OPTS = {
    "qpoases": {"printLevel": "none", "error_on_fail": False},
    "daqp": {"error_on_fail": False},
    "highs": {"highs": {"output_flag": False}, "error_on_fail": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10,
                      "max_iter": 100000, "polish": True}, "error_on_fail": False},
    "qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False},
}


def map_solver_status(stats: dict) -> str:
    """Map a CasADi conic ``stats()`` dict to ``"optimal" | "infeasible" | "failed"``."""
    raw = str(stats.get("return_status", ""))
    if stats.get("success", False):
        return "optimal"
    if "infeas" in raw.lower() or raw.strip() in ("-1", "-2"):  # daqp: -1/-2 infeasible
        return "infeasible"
    return "failed"


@dataclass(frozen=True)
class StepSolution:
    """One solve of the parametric problem.

    Attributes
    ----------
    x : ndarray
        Full decision vector as used (after the fallback), ``[dU; aux]``.
    dU : ndarray, shape (sum(M),)
    du : ndarray, shape (nu,)
        First moves ``C^T dU`` (eq. 4.3).
    slack : ndarray
        Output-constraint slacks (empty for hard constraints).
    status : str
        One of :data:`STATUSES` (residual based).
    solver_status : str
        :func:`map_solver_status` of the back-end's stats.
    raw_status : str
        The back-end's ``return_status``.
    margins : ndarray
        ``G dU - b`` for the hard rows of eq. 7.2 (``inf`` for absent bounds).
    objective : float
    """

    x: np.ndarray
    dU: np.ndarray
    du: np.ndarray
    slack: np.ndarray
    status: str
    solver_status: str
    raw_status: str
    margins: np.ndarray
    objective: float

    def active(self, tol: float = 1e-7) -> np.ndarray:
        """Indices of the hard rows of eq. 7.2 that are active (margin <= tol)."""
        return np.flatnonzero(self.margins <= tol)


def _block_lower(Ms) -> np.ndarray:
    """``L`` of sec. 7.2 (unit lower triangle per input) and ``E`` (u(k-1) spreading)."""
    nM = sum(Ms)
    L = np.zeros((nM, nM))
    E = np.zeros((nM, len(Ms)))
    c0 = 0
    for l, Ml in enumerate(Ms):
        L[c0:c0 + Ml, c0:c0 + Ml] = np.tril(np.ones((Ml, Ml)))
        E[c0:c0 + Ml, l] = 1.0
        c0 += Ml
    return L, E


def _disturbance_matrix(model: DualModel, Ps) -> np.ndarray:
    """``B`` of eq. 5.2: dynamic matrix of the measured disturbances (``nP x nd max(P)``).

    Built by the one dynamic-matrix builder from the model's disturbance Markov
    parameters ``H Phi^(i-1) Gamma`` (:meth:`DualModel.markov` with ``theta``
    replaced by ``Gamma``).
    """
    if model.Gamma is None:
        return np.zeros((sum(Ps), 0))
    nd = model.Gamma.shape[1]
    S = dataclasses.replace(model, theta=model.Gamma).markov(max(Ps))
    return dynamic_matrix(S, Ps, [max(Ps)] * nd)


def _finite_max(*arrays) -> float:
    """Largest finite nonzero ``|value|`` of the arrays, ``nan`` when there is none."""
    vals = np.abs(np.concatenate([np.ravel(a) for a in arrays]))
    vals = vals[np.isfinite(vals) & (vals > 0)]
    return float(vals.max()) if vals.size else float("nan")


def channel_scales(rs: ResolvedSpec, A: np.ndarray, nu: int, ny: int
                   ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Per-input and per-output scales ``(s_u, s_y, sources)`` of the normalised problem.

    * ``s_u[j]``: the largest finite ``|du|`` bound of input ``j`` (the decision
      variable of eq. 7.2 is ``dU``), else its largest ``|u|`` bound;
    * ``s_y[i]``: the largest finite ``|y|`` bound of output ``i``;
    * a channel without bounds is scaled through the dynamic matrix ``A`` (eq. 4.1,
      ``a_ij`` = largest ``|A|`` entry of the block output ``i`` / input ``j``):
      ``s_u[j] = min_i s_y[i] / a_ij``, then ``s_y[i] = max_j a_ij s_u[j]``;
    * an input no bound reaches: one over the largest entry of its columns of
      ``Gamma_y^1/2 A`` (covariant with its units for the same loop, issue 19); an
      output: ``max_j a_ij s_u[j]``;
    * only an input whose columns of ``A`` are all zero keeps 1 (stated in ``sources``;
      then that channel is in the user's units).

    Every scale is covariant with the user's units when the channel (or one it
    drives) has a bound, which is the case the scale matters for.
    """
    Ms, Ps = rs.M, rs.P
    mo = np.concatenate([[0], np.cumsum(Ms)]).astype(int)
    po = np.concatenate([[0], np.cumsum(Ps)]).astype(int)
    a = np.zeros((ny, nu))
    for i in range(ny):
        for j in range(nu):
            blk = A[po[i]:po[i + 1], mo[j]:mo[j + 1]]
            a[i, j] = float(np.max(np.abs(blk))) if blk.size else 0.0
    s_u = np.array([
        _finite_max(rs.du_min[mo[j]:mo[j + 1]], rs.du_max[mo[j]:mo[j + 1]])
        for j in range(nu)])
    src = ["du bound" if np.isfinite(v) else "" for v in s_u]
    for j in range(nu):
        if not np.isfinite(s_u[j]):
            s_u[j] = _finite_max(rs.u_min[mo[j]:mo[j + 1]], rs.u_max[mo[j]:mo[j + 1]])
            src[j] = "u bound" if np.isfinite(s_u[j]) else ""
    s_y = np.array([
        _finite_max(rs.y_min[po[i]:po[i + 1]], rs.y_max[po[i]:po[i + 1]]) for i in range(ny)])
    srcy = ["y bound" if np.isfinite(v) else "" for v in s_y]
    for j in range(nu):
        if not np.isfinite(s_u[j]):
            cand = [s_y[i] / a[i, j] for i in range(ny) if np.isfinite(s_y[i]) and a[i, j] > 0]
            if cand:
                s_u[j], src[j] = min(cand), "y bound through A"
    for i in range(ny):
        if not np.isfinite(s_y[i]):
            cand = [a[i, j] * s_u[j] for j in range(nu) if np.isfinite(s_u[j]) and a[i, j] > 0]
            if cand:
                s_y[i], srcy[i] = max(cand), "input scale through A"
    gy = np.sqrt(np.broadcast_to(np.asarray(rs.gamma_y, dtype=float), (int(po[-1]),)))
    for j in range(nu):
        if not np.isfinite(s_u[j]):
            # no bound reaches input j: one over its largest weighted step coefficient
            # (Gamma_y^1/2 A; covariant with the input's units when gamma_y carries the
            # output units, i.e. for the same loop)
            wa = np.abs(gy[:, None] * A[:, mo[j]:mo[j + 1]])
            amax = float(np.max(wa)) if wa.size else 0.0
            s_u[j], src[j] = ((1.0 / amax, "weighted A") if amax > 0 and np.isfinite(amax)
                              else (1.0, "none (user units)"))
    for i in range(ny):
        if not np.isfinite(s_y[i]):
            cand = [a[i, j] * s_u[j] for j in range(nu) if a[i, j] > 0]
            s_y[i], srcy[i] = (max(cand), "input scale through A") if cand else \
                (1.0, "none (user units)")
    sources = [f"u[{j}]: {s}" for j, s in enumerate(src)] + \
        [f"y[{i}]: {s}" for i, s in enumerate(srcy)]
    return s_u, s_y, sources


def _const(expr) -> np.ndarray:
    return np.array(ca.evalf(expr), dtype=float)


class ParametricProblem:
    """Base of :class:`~workbench.problems.qp.MPCQP` and :class:`~workbench.problems.lp.MPCLP`.

    Attributes (after construction)
    -------------------------------
    model, spec (:class:`ResolvedSpec`), plugin : str
    A, Phi_p, C, L, E : ndarray
        Dynamic matrix (eq. 4.1), free-response selector, first-move selector,
        unit lower triangle and ``u(k-1)`` spreading (``U = L dU + E u(k-1)``).
    Bd : ndarray, shape (nP, nd * max(P))
        Dynamic feedforward matrix of the measured disturbances (eq. 5.2; empty
        without ``Gamma``), from the model's disturbance Markov parameters.
    nx, nu, ny, nM, nP, nd, nD, npar, nz, ns : int
    H, Fp, f0 : ndarray
        ``f(p) = Fp p + f0``.
    Ag, Cp, c0, lo, hi, lbx, ubx : ndarray
        Solver rows ``lo <= Ag x + Cp p + c0 <= hi``.
    G, Bp, b0 : ndarray
        Hard rows of eq. 7.2 over ``dU``: ``G dU >= Bp p + b0``.
    row_labels : list of str
        Labels of the rows of ``G``.
    solver : casadi.Function
        The conic solver object (built once).
    dense : casadi.Function
        ``p -> (H, f, G, b)``.
    """

    kind = "base"
    default_plugin = "daqp"

    def __init__(self, model: DualModel, spec: MPCSpec | ResolvedSpec, plugin: str | None = None,
                 options: dict | None = None) -> None:
        rs = spec.resolve(model) if isinstance(spec, MPCSpec) else spec
        self.model = model
        self.spec = rs
        self._plugin_arg = plugin
        Ps, Ms = rs.P, rs.M
        self.nx, self.nu, self.ny = model.nx, model.nu, model.ny
        self.nM, self.nP = rs.nM, rs.nP
        self.nd = 0 if model.Gamma is None else model.Gamma.shape[1]
        self.nD = self.nd * max(Ps)
        self.npar = self.nx + self.nu + self.nP + self.nD
        self.A = dynamic_matrix(model.step(max(Ps)), Ps, Ms)
        self.Bd = _disturbance_matrix(model, Ps)
        self.Phi_p = Phi_p(model, Ps)
        self.C = first_move_selector(Ms, self.nu)
        self.L, self.E = _block_lower(Ms)
        self._build_symbolic()
        self._build_thesis_rows()
        self._build_scaling()
        self._build_solver(options)

    # ----------------------------------------------------------- hooks
    def _aux(self) -> tuple[ca.SX, np.ndarray, np.ndarray]:
        """Extra decision variables with their simple bounds (besides slacks)."""
        return ca.SX(0, 1), np.zeros(0), np.zeros(0)

    def _objective(self, dU, aux, Yp, X, Ysp):  # pragma: no cover - abstract
        raise NotImplementedError

    def _extra_rows(self, dU, aux, Yp, Ysp) -> list:
        return []

    def _aux_scale(self, y_pred_scale: np.ndarray) -> np.ndarray:
        """Scales of the extra decision variables (given the scale of each prediction)."""
        return np.zeros(0)

    # ------------------------------------------------------- symbolic
    def _build_symbolic(self) -> None:
        rs = self.spec
        X = ca.SX.sym("X", self.nx)
        up = ca.SX.sym("u_prev", self.nu)
        Ysp = ca.SX.sym("Ysp", self.nP)
        dD = ca.SX.sym("dD", self.nD)
        p = ca.vertcat(X, up, Ysp, dD)
        dU = ca.SX.sym("dU", self.nM)
        self.ns = self.nP if rs.soft else 0
        s = ca.SX.sym("s", self.ns)
        aux, aux_lb, aux_ub = self._aux()
        x = ca.vertcat(dU, s, aux)
        self.nz = x.numel()
        Yp = ca.mtimes(ca.DM(self.Phi_p), X) + ca.mtimes(ca.DM(self.A), dU)
        if self.nD:
            Yp = Yp + ca.mtimes(ca.DM(self.Bd), dD)
        U = ca.mtimes(ca.DM(self.L), dU) + ca.mtimes(ca.DM(self.E), up)
        rows: list = []  # (expr, lo, hi)
        keep = np.isfinite(rs.u_min) | np.isfinite(rs.u_max)
        for i in np.flatnonzero(keep):
            rows.append((U[int(i)], rs.u_min[i], rs.u_max[i]))
        if self.ns:
            for i in range(self.nP):
                if np.isfinite(rs.y_min[i]):
                    rows.append((Yp[i] + s[i], rs.y_min[i], np.inf))
                if np.isfinite(rs.y_max[i]):
                    rows.append((Yp[i] - s[i], -np.inf, rs.y_max[i]))
        else:
            keep = np.isfinite(rs.y_min) | np.isfinite(rs.y_max)
            for i in np.flatnonzero(keep):
                rows.append((Yp[int(i)], rs.y_min[i], rs.y_max[i]))
        rows += self._extra_rows(dU, aux, Yp, Ysp)
        J = self._objective(dU, aux, Yp, X, Ysp)
        if self.ns:
            J = J + rs.soft_y * ca.sum1(s) + rs.soft_y_sq * ca.sumsqr(s)
        c = ca.vertcat(*[r[0] for r in rows]) if rows else ca.SX(0, 1)
        self.lo = np.array([r[1] for r in rows], dtype=float)
        self.hi = np.array([r[2] for r in rows], dtype=float)
        self.lbx = np.concatenate([rs.du_min, np.zeros(self.ns), aux_lb])
        self.ubx = np.concatenate([rs.du_max, np.full(self.ns, np.inf), aux_ub])
        zero_x = ca.DM.zeros(self.nz)
        zero_p = ca.DM.zeros(self.npar)
        Ag = ca.jacobian(c, x)
        if ca.depends_on(Ag, ca.vertcat(x, p)):
            raise WorkbenchError("spec: constraint rows are not affine in the decision variable")
        self.Ag = _const(Ag).reshape(len(rows), self.nz)
        c_at0 = ca.substitute(c, x, zero_x)
        self.Cp = _const(ca.jacobian(c_at0, p)).reshape(len(rows), self.npar)
        self.c0 = _const(ca.substitute(c_at0, p, zero_p)).ravel()
        Hs, g = ca.hessian(J, x)
        if ca.depends_on(Hs, ca.vertcat(x, p)):
            raise WorkbenchError("spec: the objective is not quadratic in the decision variable")
        self.H = _const(Hs).reshape(self.nz, self.nz)
        f_at0 = ca.substitute(g, x, zero_x)
        self.Fp = _const(ca.jacobian(f_at0, p)).reshape(self.nz, self.npar)
        self.f0 = _const(ca.substitute(f_at0, p, zero_p)).ravel()
        self.objective_fun = ca.Function("J", [x, p], [J], ["x", "p"], ["J"])
        self._x_sym, self._p_sym = x, p

    def _build_thesis_rows(self) -> None:
        rs = self.spec
        nM, nx, nu, nP = self.nM, self.nx, self.nu, self.nP
        I = np.eye(nM)
        self.G = np.vstack([I, -I, self.L, -self.L, self.A, -self.A])
        Bp = np.zeros((self.G.shape[0], self.npar))
        Bp[2 * nM:3 * nM, nx:nx + nu] = -self.E
        Bp[3 * nM:4 * nM, nx:nx + nu] = self.E
        Bp[4 * nM:4 * nM + nP, :nx] = -self.Phi_p
        Bp[4 * nM + nP:, :nx] = self.Phi_p
        if self.nD:
            o = nx + nu + nP
            Bp[4 * nM:4 * nM + nP, o:] = -self.Bd
            Bp[4 * nM + nP:, o:] = self.Bd
        self.Bp = Bp
        self.b0 = np.concatenate([rs.du_min, -rs.du_max, rs.u_min, -rs.u_max, rs.y_min, -rs.y_max])
        self.row_labels = (
            [f"du[{i}]>=min" for i in range(nM)] + [f"du[{i}]<=max" for i in range(nM)]
            + [f"u[{i}]>=min" for i in range(nM)] + [f"u[{i}]<=max" for i in range(nM)]
            + [f"y[{i}]>=min" for i in range(nP)] + [f"y[{i}]<=max" for i in range(nP)]
        )
        p = ca.MX.sym("p", self.npar)
        self.dense = ca.Function(
            "dense", [p],
            [ca.DM(self.H), self.f_sym(p), ca.DM(self.G), self.b_sym(p)],
            ["p"], ["H", "f", "G", "b"],
        )

    def _build_scaling(self) -> None:
        """The normalised problem the back-end solves (module docstring, issue 19).

        ``x = D z``; rows ``R (lo - c(p)) <= (R Ag D) z <= R (hi - c(p))``; objective
        ``(1/2 z^T D H D z + (D f)^T z) / cJ``.  ``D``: channel scales
        (:func:`channel_scales`); ``R``: one over the largest ``|coefficient|`` of each
        row of ``Ag D``; ``cJ``: the largest of ``diag(D H D)`` (an LP, ``H = 0``: of
        ``|D f0|``, its weights).
        """
        s_u, s_y, sources = channel_scales(self.spec, self.A, self.nu, self.ny)
        du_scale = np.repeat(s_u, self.spec.M)
        y_pred = np.repeat(s_y, self.spec.P)
        aux = self._aux_scale(y_pred)
        self.scale_u, self.scale_y, self.scale_sources = s_u, s_y, sources
        self.D = np.concatenate([du_scale, y_pred[:self.ns], aux])
        AD = self.Ag * self.D[None, :]
        rmax = np.max(np.abs(AD), axis=1) if AD.size else np.zeros(AD.shape[0])
        self.R = np.where(rmax > 0, 1.0 / np.where(rmax > 0, rmax, 1.0), 1.0)
        self.As = self.R[:, None] * AD
        HD = self.D[:, None] * self.H * self.D[None, :]
        cand = np.abs(np.diag(HD))
        if not np.any(cand > 0):                 # an LP: scale by its largest weight
            cand = np.abs(self.D * self.f0)
        cand = cand[np.isfinite(cand) & (cand > 0)]
        self.cJ = float(cand.max()) if cand.size else 1.0
        self.Hs = HD / self.cJ
        self.lbx_s, self.ubx_s = self.lbx / self.D, self.ubx / self.D
        # scale of each hard row of eq. 7.2 ([I; -I; L; -L; A; -A] over dU): its channel's
        self.row_scale = np.concatenate([du_scale, du_scale, du_scale, du_scale,
                                         y_pred, y_pred])
        self._lo_fin = np.isfinite(self.lo)
        self._hi_fin = np.isfinite(self.hi)

    def _choose_plugin(self) -> tuple[str, str]:
        return self.default_plugin, "default"

    def _build_solver(self, options: dict | None) -> None:
        if self._plugin_arg:
            self.plugin, self.plugin_reason = self._plugin_arg, "chosen in the input"
        else:
            self.plugin, self.plugin_reason = self._choose_plugin()
        nrow = self.Ag.shape[0]
        struct = {"a": ca.Sparsity.dense(nrow, self.nz)}
        if self.kind == "qp":
            struct["h"] = ca.Sparsity.dense(self.nz, self.nz)
        opts = dict(_PLUGIN_OPTS.get(self.plugin, {"error_on_fail": False}))
        opts.update(options or {})
        try:
            with c_stdout_silenced():   # qpOASES prints its licence banner when built
                self.solver = ca.conic(f"mpc_{self.kind}", self.plugin, struct, opts)
        except RuntimeError as exc:
            raise SolverError(
                f"plugin: CasADi conic plugin {self.plugin!r} is not available "
                f"({str(exc).splitlines()[-1][:160]})", status="unavailable",
            ) from exc
        self._Hdm, self._Adm = ca.DM(self.Hs), ca.DM(self.As)

    # ------------------------------------------------------ evaluators
    def params(self, X, u_prev, Ysp, dD=None) -> np.ndarray:
        """Stack ``p = [X; u(k-1); Y_sp; dD]``.

        ``Ysp``: ``sum(P)`` values or one per output; ``dD``: the measured
        disturbance moves, ``nd * max(P)`` values (disturbance-major) or ``nd``
        values for ``dd(k)`` alone (no preview); default zero.
        """
        X = np.asarray(X, dtype=float).ravel()
        up = np.asarray(u_prev, dtype=float).ravel()
        Y = np.asarray(Ysp, dtype=float).ravel()
        if Y.size == self.ny and Y.size != self.nP:
            Y = np.repeat(Y, self.spec.P)
        if X.size != self.nx or up.size != self.nu or Y.size != self.nP:
            raise WorkbenchError(
                f"p: expected X ({self.nx}), u_prev ({self.nu}) and Ysp ({self.nP} or "
                f"{self.ny}), got {X.size}, {up.size}, {Y.size}"
            )
        D = np.zeros(self.nD) if dD is None else np.asarray(dD, dtype=float).ravel()
        if self.nd and D.size == self.nd and self.nD != self.nd:
            D = np.concatenate([np.r_[D[i], np.zeros(max(self.spec.P) - 1)]
                                for i in range(self.nd)])
        if D.size != self.nD:
            raise WorkbenchError(
                f"dD: expected {self.nD} measured-disturbance moves (the model has "
                f"{self.nd} measured disturbances), got {D.size}")
        return np.concatenate([X, up, Y, D])

    def f(self, p) -> np.ndarray:
        return self.Fp @ p + self.f0

    def b(self, p) -> np.ndarray:
        """``b(p)`` of eq. 7.2 (``-inf`` for absent bounds)."""
        with np.errstate(invalid="ignore"):
            return self.Bp @ p + self.b0

    def f_sym(self, p):
        return ca.mtimes(ca.DM(self.Fp), p) + ca.DM(self.f0)

    def b_sym(self, p):
        return ca.mtimes(ca.DM(self.Bp), p) + ca.DM(self.b0)

    def _row_bounds(self, p):
        cp = self.Cp @ p + self.c0
        return self.lo - cp, self.hi - cp

    # ----------------------------------------------------------- solve
    def _classify(self, x, lba, uba) -> str:
        """Status of the point ``x`` (user units) for row bounds ``lba, uba`` (user units)."""
        if not np.all(np.abs(x) < BIG):
            return "failed"
        return self._classify_scaled(np.asarray(x, dtype=float) / self.D,
                                     self.R * lba, self.R * uba)

    def _classify_scaled(self, z, lba, uba) -> str:
        """:meth:`_classify` in the normalised space (:data:`FEAS_RTOL`, :data:`SLACK_TOL`)."""
        if not np.all(np.isfinite(z)):
            return "failed"
        r = self.As @ z
        rs = np.abs(self.As) @ np.abs(z) + 1.0
        bl = np.where(self._lo_fin, np.abs(np.where(self._lo_fin, lba, 0.0)), 0.0)
        bu = np.where(self._hi_fin, np.abs(np.where(self._hi_fin, uba, 0.0)), 0.0)
        with np.errstate(invalid="ignore"):
            v_rows = np.maximum(np.maximum(lba - r, r - uba), 0.0) / (rs + np.maximum(bl, bu))
        xs = np.abs(z) + 1.0
        fl = np.where(np.isfinite(self.lbx_s), np.abs(np.where(np.isfinite(self.lbx_s),
                                                                self.lbx_s, 0.0)), 0.0)
        fu = np.where(np.isfinite(self.ubx_s), np.abs(np.where(np.isfinite(self.ubx_s),
                                                                self.ubx_s, 0.0)), 0.0)
        v_x = (np.maximum(np.maximum(self.lbx_s - z, z - self.ubx_s), 0.0)
               / (xs + np.maximum(fl, fu)))
        viol = max(np.max(v_rows, initial=0.0), np.max(v_x, initial=0.0))
        if viol > FEAS_RTOL:
            return "infeasible"
        if self.ns and np.max(z[self.nM:self.nM + self.ns]) > SLACK_TOL:
            return "softened"
        return "optimal"

    # ------------------------------------------- the controller protocol
    memory_size = 0
    symbol = ca.MX          # move calls the conic solver object
    statuses = STATUSES
    vector_records = ("margins",)

    @property
    def P(self) -> tuple[int, ...]:
        """Prediction horizon per output (the layout of ``Y_sp``)."""
        return tuple(self.spec.P)

    @property
    def records(self) -> tuple[tuple[str, int], ...]:
        """Per-step records of :meth:`move`: the status code (:data:`STATUSES`) and the
        predicted margins ``G dU - b`` of the hard rows of eq. 7.2."""
        return (("status", 1), ("margins", self.G.shape[0]))

    def move(self, X, u_prev, Ysp, *, dD=None, innovation=None, memory=None, lib=np):
        """The first move of the MPC problem at ``p = [X; u(k-1); Y_sp; dD]`` (controller
        protocol, :mod:`workbench.design.controller`); ``extra = [status code; margins]``.

        numpy: :meth:`solve_p`; CasADi (MX): :meth:`solve_sym` inside the graph.
        """
        if lib is np:
            return self.move_p(self.params(X, u_prev, Ysp, dD))
        p = ca.vertcat(X, u_prev, Ysp, dD)
        x, code = self.solve_sym(p)
        dU = x[:self.nM]
        return Move(ca.mtimes(ca.DM(self.C), dU), None,
                    ca.vertcat(code, ca.mtimes(ca.DM(self.G), dU) - self.b_sym(p)))

    def move_p(self, p: np.ndarray) -> Move:
        """:meth:`move` at a stacked parameter vector (numpy)."""
        sol = self.solve_p(p)
        return Move(self.C @ sol.dU, None,
                    np.concatenate([[STATUSES.index(sol.status)], sol.margins]))

    def solve(self, X, u_prev, Ysp) -> StepSolution:
        """Solve at one parameter point with the CasADi solver object."""
        p = self.params(X, u_prev, Ysp)
        return self.solve_p(p)

    def solve_p(self, p: np.ndarray) -> StepSolution:
        lba, uba = self._row_bounds(p)
        lba_s, uba_s = self.R * lba, self.R * uba
        kw = dict(g=self.D * self.f(p) / self.cJ, a=self._Adm, lba=lba_s, uba=uba_s,
                  lbx=self.lbx_s, ubx=self.ubx_s)
        if self.kind == "qp":
            kw["h"] = self._Hdm
        try:
            sol = self.solver(**kw)
            stats = self.solver.stats()
            z = np.array(sol["x"], dtype=float).ravel()
        except RuntimeError as exc:       # a plugin that throws despite error_on_fail=False
            stats = {"success": False, "return_status": f"exception: {str(exc)[-120:]}"}
            z = np.full(self.nz, np.nan)
        status = "failed" if not np.all(np.abs(z) < BIG) else \
            self._classify_scaled(z, lba_s, uba_s)
        x = self.D * z
        if status in ("infeasible", "failed"):
            x = np.zeros(self.nz)
        dU = x[:self.nM]
        with np.errstate(invalid="ignore"):
            margins = self.G @ dU - self.b(p)
        J = float(self.objective_fun(x, p))
        return StepSolution(
            x=x, dU=dU, du=self.C @ dU, slack=x[self.nM:self.nM + self.ns].copy(), status=status,
            solver_status=map_solver_status(stats), raw_status=str(stats.get("return_status")),
            margins=margins, objective=J,
        )

    # ------------------------------------------------------- in graphs
    def solve_sym(self, p: ca.MX) -> tuple[ca.MX, ca.MX]:
        """Symbolic solve for CasADi graphs: ``(x, status_code)``.

        ``status_code`` indexes :data:`STATUSES`; for codes 2 and 3 ``x`` is zero.
        """
        cp = ca.mtimes(ca.DM(self.Cp), p) + ca.DM(self.c0)
        R = ca.DM(self.R)
        lba = R * (ca.DM(self.lo) - cp)
        uba = R * (ca.DM(self.hi) - cp)
        kw = dict(g=ca.DM(self.D) * self.f_sym(p) / self.cJ, a=self._Adm, lba=lba, uba=uba,
                  lbx=ca.DM(self.lbx_s), ubx=ca.DM(self.ubx_s))
        if self.kind == "qp":
            kw["h"] = self._Hdm
        z = self.solver(**kw)["x"]
        finite = ca.sum1(ca.fabs(z) < BIG) >= self.nz
        xs = ca.fabs(z) + 1.0
        bx = np.maximum(np.where(np.isfinite(self.lbx_s), np.abs(self.lbx_s), 0.0),
                        np.where(np.isfinite(self.ubx_s), np.abs(self.ubx_s), 0.0))
        sx = xs + ca.DM(bx)
        parts = [ca.fmax(ca.DM(self.lbx_s) - z, 0) / sx, ca.fmax(z - ca.DM(self.ubx_s), 0) / sx]
        if self.Ag.shape[0]:
            r = ca.mtimes(self._Adm, z)
            rs = ca.mtimes(ca.DM(np.abs(self.As)), ca.fabs(z)) + 1.0
            lo_f = ca.DM(np.where(self._lo_fin, self.lo, 0.0))
            hi_f = ca.DM(np.where(self._hi_fin, self.hi, 0.0))
            bl = ca.fabs(R * (lo_f - cp)) * ca.DM(self._lo_fin.astype(float))
            bu = ca.fabs(R * (hi_f - cp)) * ca.DM(self._hi_fin.astype(float))
            scale = rs + ca.fmax(bl, bu)
            parts += [ca.fmax(lba - r, 0) / scale, ca.fmax(r - uba, 0) / scale]
        viol = ca.mmax(ca.vertcat(*parts))
        feasible = viol <= FEAS_RTOL
        if self.ns:
            soft = ca.mmax(z[self.nM:self.nM + self.ns]) > SLACK_TOL
        else:
            soft = ca.MX(0)
        ok = ca.logic_and(finite, feasible)
        code = ca.if_else(finite, ca.if_else(feasible, ca.if_else(soft, 1, 0), 2), 3)
        x_used = ca.if_else(ok, ca.DM(self.D) * z, ca.DM.zeros(self.nz))
        return x_used, code
