"""Stability of MPC with active hard constraints (thesis sec. 7.3, eqs. 7.1-7.9).

With a set of constraints active, the QP of eq. 7.2 becomes the equality-constrained
least-squares problem

    min ||sqrt(Gamma_y) (e - A dU)||^2 + dU^T Lam dU   s.t.  G_a dU = b_a,
    e = Y_sp - Phi_p X(k),   b_a = b0 + B_x X(k) + B_u u(k-1)

whose solution follows from the KKT system

    [ A^T Gamma_y A + Lam   G_a^T ] [ dU ]   [ A^T Gamma_y e ]
    [ G_a                   0     ] [ mu ] = [ b_a           ]

(:func:`kkt_law`).  The thesis solves it by a range / null-space split of
``G_a^T = Q R`` (eqs. 7.4-7.9, :func:`range_null_law`): ``dU = Q1 dU1 + Q2 dU2``,
``dU1 = R1^-T b_a`` (7.6), ``dU2 = (A Q2)^* (e - A Q1 dU1)`` (7.8).  Both are
affine in ``(X, u(k-1), Y_sp)``: ``dU = -F_x X - F_u u(k-1) + F_r Y_sp + f_0``.

Constraints on the absolute input make ``b`` depend on ``u(k-1)``, so the closed
loop is analysed on the augmented state ``z = [X; u(k-1)]``:

    z(k+1) = [[Phi, 0], [0, I]] z + [theta; I] C^T dU.

The augmented open-loop pair always has an uncontrollable mode at ``z = 1``: the
invariant ``w1^T X - g u(k-1)`` (steady-state output minus gain times input) is
conserved under every feedback.  The verdict is therefore taken on the part
reachable from rest (the controllable subspace of the augmented pair, an
invariant subspace of every closed loop); the full augmented spectrum (adding the
fixed uncontrollable modes) and the naive ``eigvals`` are reported beside it, and
so is the thesis's own reading, the ``X``-only loop ``Phi - theta K_x`` with
``u(k-1)`` treated as an exogenous signal.

A sign flip of a row does not change ``G_a dU = b_a`` as a linear feedback, so the
feedback matrix of a one-sided active set depends only on its two-sided
"equations": :func:`enumerate_active_sets` analyses each full-row-rank subset of
equations (at most ``M`` rows) once and weighs it by its ``2^s`` sign choices for
the one-sided counts.

Whether a one-sided set can actually occur is decided by one LP per set
(:func:`critical_region`, :func:`realizable_sets`): the largest ball (Chebyshev
radius, in parameters normalised by the bounds: :func:`parameter_units`) inside
``{active multipliers >= 0, inactive slacks >= 0}`` over the parameters
``(X, u(k-1), Y_sp)`` restricted to a stated space (X free; X controllable;
``[X; u(k-1)]`` reachable from rest) and a box stated in the user's units.  A
region on which dependent rows are all tight (LICQ fails) is found once per LICQ
basis of its rows and grouped by :func:`degenerate_regions`.  Every rank, singularity
and realizability decision is relative (unit-norm rows, an equilibrated KKT matrix,
balanced inputs, normalised parameters), so none depends on the units of the plant
or of the bounds (issue 19).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg

from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import OMIT_NONE, PRIVATE
from workbench.base.spectra import (
    DEFAULT_TOL,
    MARGINAL_TOL,
    controllable_basis,
    dominant_pole,
    multiset_minus,
    sort_poles,
    verdict,
)
from workbench.base.tol import BIG, CONSTRAINT_RANK_RTOL
from workbench.design.matrices import first_move_selector
from workbench.design.mpc import UnconstrainedMPC, input_scales
from workbench.model.poles import channel_balance, closed_loop_poles
from workbench.problems.common import ParametricProblem

__all__ = [
    "ConstraintRows",
    "constraint_set",
    "ConstraintSet",
    "ConstrainedLaw",
    "ConstrainedLoop",
    "Enumeration",
    "constraint_rows",
    "kkt_law",
    "range_null_law",
    "closed_loop",
    "enumerate_active_sets",
    "full_rank_subsets",
    "n_subsets_at_most",
    "Region",
    "DegenerateRegion",
    "REGION_BOX",
    "REGION_RTOL",
    "ROW_RTOL",
    "LP_FEAS_TOL",
    "critical_region",
    "degenerate_regions",
    "normalised_basis",
    "parameter_units",
    "realizable_sets",
    "one_sided_sets",
    "SPACES",
    "KKT_RCOND",
    "independence_tol",
    "ENUM_COST_LIMIT",
    "REGION_SETPOINT",
    "REGION_SPACE",
    "ConstrainedAnalysis",
    "DegenerateSet",
    "Realizability",
    "WorstSet",
    "WorstStructure",
    "constrained_analysis",
    "row_labels",
    "worst_verdict",
]


def serial_map(fn: Callable, items) -> list:
    """``[fn(x) for x in items]``: the default ``map`` of the batched analyses (a parallel
    one comes in from the caller, e.g. :func:`workbench.app.parallel.map_tasks`)."""
    return [fn(x) for x in items]


# ----------------------------------------------------------------------------- constraints
@dataclass(frozen=True, eq=False)
class ConstraintSet:
    """One-sided constraint rows ``G dU <= b0 + B_x X + B_u u(k-1)`` (eq. 7.2).

    Rows come in pairs per two-sided "equation" ``e``: row ``2e`` is the lower
    bound (``-D_e dU <= -l + ...``), row ``2e + 1`` the upper bound.

    Attributes
    ----------
    G : ndarray, shape (m, nM)
    b0 : ndarray, shape (m,)
    Bx : ndarray, shape (m, nx)
    Bu : ndarray, shape (m, nu)
    D : ndarray, shape (m // 2, nM)
        Direction of each two-sided equation (``G[2e + 1] = D[e] = -G[2e]``).
    labels : tuple of str
        One per equation: ``"du1(k+0)"``, ``"u1(k+1)"``, ``"y1(k+3)"`` ...
    kinds : tuple of str
        One per equation: ``"du"``, ``"u"`` or ``"y"``.
    """

    G: np.ndarray
    b0: np.ndarray
    Bx: np.ndarray
    Bu: np.ndarray
    D: np.ndarray
    labels: tuple[str, ...]
    kinds: tuple[str, ...]

    @property
    def n_equations(self) -> int:
        return self.D.shape[0]

    @property
    def n_rows(self) -> int:
        return self.G.shape[0]

    def rows(self, equations: Sequence[int], sides: Sequence[str] | str = "hi") -> list[int]:
        """One-sided row indices for equations and sides (``"lo"`` / ``"hi"``)."""
        if isinstance(sides, str):
            sides = [sides] * len(equations)
        out = []
        for e, s in zip(equations, sides, strict=True):
            if s not in ("lo", "hi"):
                raise WorkbenchError(f"sides: expected 'lo' or 'hi', got {s!r}")
            out.append(2 * int(e) + (1 if s == "hi" else 0))
        return out


def _bounds(value, name: str):
    if value is None:
        return None
    lo, hi = (float(v) for v in value)
    if not lo < hi:
        raise WorkbenchError(f"{name}: expected (low, high) with low < high, got {value!r}")
    return lo, hi


def constraint_rows(ctrl: UnconstrainedMPC, du=None, u=None, y=None) -> ConstraintSet:
    """Constraint rows of eq. 7.2 for bounds on moves, absolute inputs and predictions.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Supplies ``A``, ``Phi_p``, ``M``, ``P``.
    du, u, y : (low, high) or None
        Bounds on every move ``du(k+j)``, every input ``u(k+j) = u(k-1) + sum du``
        (``j < M``) and every prediction ``y(k+i|k) = Phi_p X + A dU`` (``i <= P``).
        Equations are ordered du (per input, per move), u, y (per output, per step).
    """
    model = ctrl.model
    nM = ctrl.A.shape[1]
    nx, nu = model.nx, model.nu
    D, rhs_x, rhs_u, lo_hi, labels, kinds = [], [], [], [], [], []
    bd, bu, by = _bounds(du, "du"), _bounds(u, "u"), _bounds(y, "y")
    c0 = 0
    col = []
    for lidx, Ml in enumerate(ctrl.M):
        col.append((lidx, c0, Ml))
        c0 += Ml
    if bd is not None:
        for lidx, c0, Ml in col:
            for j in range(Ml):
                d = np.zeros(nM)
                d[c0 + j] = 1.0
                D.append(d)
                rhs_x.append(np.zeros(nx))
                rhs_u.append(np.zeros(nu))
                lo_hi.append(bd)
                labels.append(f"du{lidx + 1}(k+{j})")
                kinds.append("du")
    if bu is not None:
        for lidx, c0, Ml in col:
            for j in range(Ml):
                d = np.zeros(nM)
                d[c0:c0 + j + 1] = 1.0
                D.append(d)
                rhs_x.append(np.zeros(nx))
                e = np.zeros(nu)
                e[lidx] = -1.0  # D dU <= h - u(k-1)
                rhs_u.append(e)
                lo_hi.append(bu)
                labels.append(f"u{lidx + 1}(k+{j})")
                kinds.append("u")
    if by is not None:
        r = 0
        for jdx, Pj in enumerate(ctrl.P):
            for i in range(Pj):
                D.append(ctrl.A[r].copy())
                rhs_x.append(-ctrl.Phi_p[r])  # A_i dU <= h - Phi_p,i X
                rhs_u.append(np.zeros(nu))
                lo_hi.append(by)
                labels.append(f"y{jdx + 1}(k+{i + 1})")
                kinds.append("y")
                r += 1
    if not D:
        raise WorkbenchError("constraint_rows: give at least one of du, u, y")
    D = np.array(D)
    ne = D.shape[0]
    G = np.zeros((2 * ne, nM))
    b0 = np.zeros(2 * ne)
    Bx = np.zeros((2 * ne, nx))
    Bu = np.zeros((2 * ne, nu))
    for e in range(ne):
        lo, hi = lo_hi[e]
        G[2 * e], G[2 * e + 1] = -D[e], D[e]
        b0[2 * e], b0[2 * e + 1] = -lo, hi
        Bx[2 * e], Bx[2 * e + 1] = -rhs_x[e], rhs_x[e]
        Bu[2 * e], Bu[2 * e + 1] = -rhs_u[e], rhs_u[e]
    return ConstraintSet(G, b0, Bx, Bu, D, tuple(labels), tuple(kinds))


# ----------------------------------------------------------------------------- laws
@dataclass(frozen=True, eq=False)
class ConstrainedLaw:
    """``dU = -F_x X - F_u u(k-1) + F_r Y_sp + f_0`` for one active set.

    ``K_x = C^T F_x`` is the thesis's ``K^c_MPC``; ``K_u = C^T F_u``.
    Multipliers (KKT only): ``mu = -L_x X - L_u u(k-1) + L_r Y_sp + l_0``.
    """

    active: tuple[int, ...]
    Fx: np.ndarray
    Fu: np.ndarray
    Fr: np.ndarray
    f0: np.ndarray
    C: np.ndarray
    Lx: np.ndarray | None = None
    Lu: np.ndarray | None = None
    Lr: np.ndarray | None = None
    l0: np.ndarray | None = None

    @property
    def Kx(self) -> np.ndarray:
        return self.C @ self.Fx

    @property
    def Ku(self) -> np.ndarray:
        return self.C @ self.Fu

    def moves(self, X, u_prev, Ysp) -> np.ndarray:
        """The whole move vector ``dU`` for a given state, past input and setpoint."""
        return (-self.Fx @ np.asarray(X, float) - self.Fu @ np.atleast_1d(u_prev)
                + self.Fr @ np.asarray(Ysp, float) + self.f0)


def _weights(ctrl: UnconstrainedMPC):
    if ctrl.gamma_s > 0:
        raise WorkbenchError("ctrl: constrained analysis does not support gamma_s > 0 yet")
    return np.sqrt(ctrl.gamma_y), ctrl.lam


def _active(cons: ConstraintSet, active) -> tuple[int, ...]:
    act = tuple(int(i) for i in active)
    if any(i < 0 or i >= cons.n_rows for i in act):
        raise WorkbenchError(f"active: row indices must be in 0..{cons.n_rows - 1}, got {act}")
    if len(set(act)) != len(act):
        raise WorkbenchError(f"active: repeated rows {act}")
    return act


KKT_RCOND = 1e-12
"""A KKT matrix with ``sigma_min <= KKT_RCOND * sigma_max`` is treated as singular."""


def independence_tol(cons: ConstraintSet, rtol: float = CONSTRAINT_RANK_RTOL) -> float:
    """Singular-value threshold for the independence of unit-norm rows
    (:data:`~workbench.base.tol.CONSTRAINT_RANK_RTOL`)."""
    return float(rtol)


def unit_rows(M: np.ndarray) -> np.ndarray:
    """Rows (last axis) scaled to unit 2-norm; zero rows stay zero."""
    n = np.linalg.norm(M, axis=-1, keepdims=True)
    return M / np.where(n > 0, n, 1.0)


@dataclass(frozen=True, eq=False)
class _LawStack:
    """``N`` KKT laws of equal active-set size ``m`` (arrays with a leading ``N`` axis)."""

    acts: np.ndarray      # (N, m) row indices
    Fx: np.ndarray        # (N, nM, nx)
    Fu: np.ndarray        # (N, nM, nu)
    Fr: np.ndarray        # (N, nM, nP)
    f0: np.ndarray        # (N, nM)
    Lx: np.ndarray        # (N, m, nx)
    Lu: np.ndarray        # (N, m, nu)
    Lr: np.ndarray        # (N, m, nP)
    l0: np.ndarray        # (N, m)
    singular: np.ndarray  # (N,) KKT matrix exactly singular (min-norm solution used)


def kkt_stack(ctrl: UnconstrainedMPC, cons: ConstraintSet, acts: np.ndarray,
               tol: float | None = None) -> _LawStack:
    """KKT system of the module docstring for ``N`` active sets of one size at once.

    ``acts`` is an ``(N, m)`` integer array.  Raises :class:`WorkbenchError`
    naming the first set whose rows are dependent (:func:`independence_tol`).
    """
    sg, lam = _weights(ctrl)
    A, Pp = ctrl.A, ctrl.Phi_p
    nP, nM = A.shape
    nx, nu = ctrl.model.nx, ctrl.model.nu
    acts = np.asarray(acts, dtype=int).reshape(len(acts), -1)
    N, m = acts.shape
    Aw = sg[:, None] * A
    # per-move column scale (design.unconstrained.input_scales of the stacked weighted
    # matrix): the KKT system is solved for y = col * dU, so neither the independence
    # test nor the singularity test nor the solve depends on any input's units (issue 19)
    col = ctrl.col_scale if getattr(ctrl, "col_scale", None) is not None else \
        input_scales(np.vstack([Aw, np.diag(np.sqrt(lam))]), ctrl.M)
    Ga = cons.G[acts] / col[None, None, :]                 # (N, m, nM), in y
    if m:
        sv = np.linalg.svd(unit_rows(Ga), compute_uv=False)[:, -1]
        bad = np.flatnonzero(sv <= (independence_tol(cons) if tol is None else tol))
        if bad.size:
            act = tuple(int(i) for i in acts[bad[0]])
            raise WorkbenchError(f"active: rows {act} are linearly dependent (rank < {m})")
    Hm = (Aw.T @ Aw + np.diag(lam)) / col[:, None] / col[None, :]
    # equilibrated KKT matrix [[H / s^2, Gn^T], [Gn, 0]] (H, G_a in y; s^2 = ||H||_2, Gn:
    # unit-norm rows of G_a): the singularity test and the solve do not depend on the
    # plant's gain (H ~ gain^2) or on each bound's units (issue 19); x = y / s,
    # mu = s * nu / ||G_i||
    s2 = float(np.linalg.norm(Hm, 2)) or 1.0
    sc = math.sqrt(s2)
    gn = np.linalg.norm(Ga, axis=2) if m else np.zeros((N, 0))
    gn = np.where(gn > 0, gn, 1.0)
    K = np.zeros((N, nM + m, nM + m))
    K[:, :nM, :nM] = Hm / s2
    K[:, :nM, nM:] = np.swapaxes(Ga / gn[:, :, None], 1, 2)
    K[:, nM:, :nM] = Ga / gn[:, :, None]
    AtW = A.T * (sg**2)[None, :]
    # right-hand sides as columns: X (nx), u_prev (nu), Ysp (nP), constant (1)
    top = np.hstack([-AtW @ Pp, np.zeros((nM, nu)), AtW, np.zeros((nM, 1))]) / col[:, None]
    rhs = np.zeros((N, nM + m, nx + nu + nP + 1))
    rhs[:, :nM] = top
    rhs[:, nM:, :nx] = cons.Bx[acts]
    rhs[:, nM:, nx:nx + nu] = cons.Bu[acts]
    rhs[:, nM:, -1] = cons.b0[acts]
    rhs[:, :nM] /= sc
    rhs[:, nM:] *= sc / gn[:, :, None]
    # the KKT matrix is singular when the Hessian is singular on the null space of G_a
    # (lam = 0 with a rank-deficient A): the move is then not unique -- flag the set and
    # use the minimum-norm solution (pinv at the same relative cut-off)
    sv = np.linalg.svd(K, compute_uv=False)
    singular = sv[:, -1] <= KKT_RCOND * sv[:, 0]
    sol = np.empty_like(rhs)
    if np.any(~singular):
        sol[~singular] = np.linalg.solve(K[~singular], rhs[~singular])
    for i in np.flatnonzero(singular):
        sol[i] = np.linalg.pinv(K[i], rcond=KKT_RCOND) @ rhs[i]
    sol[:, :nM] /= sc * col[None, :, None]          # dU = y / col
    sol[:, nM:] *= sc / gn[:, :, None]
    i1, i2, i3 = nx, nx + nu, nx + nu + nP
    return _LawStack(
        acts=acts, Fx=-sol[:, :nM, :i1], Fu=-sol[:, :nM, i1:i2], Fr=sol[:, :nM, i2:i3],
        f0=sol[:, :nM, -1], Lx=-sol[:, nM:, :i1], Lu=-sol[:, nM:, i1:i2],
        Lr=sol[:, nM:, i2:i3], l0=sol[:, nM:, -1], singular=singular,
    )


def kkt_law(ctrl: UnconstrainedMPC, cons: ConstraintSet, active: Sequence[int]) -> ConstrainedLaw:
    """Constrained law of one active set from the KKT system (module docstring).

    Raises :class:`WorkbenchError` when ``G_a`` has no full row rank (then the
    KKT matrix is singular and the set cannot be active as a set of independent
    constraints; tolerance :func:`independence_tol`).
    """
    act = _active(cons, active)
    st = kkt_stack(ctrl, cons, np.array([act], dtype=int).reshape(1, len(act)))
    if st.singular[0]:
        raise WorkbenchError(f"active: the KKT system of rows {act} is singular (the Hessian "
                             "is singular on the null space of G_a, e.g. lam = 0 with a "
                             "rank-deficient A): the constrained move is not unique")
    C = first_move_selector(ctrl.M, ctrl.model.nu)
    return ConstrainedLaw(
        active=act, Fx=st.Fx[0], Fu=st.Fu[0], Fr=st.Fr[0], f0=st.f0[0], C=C,
        Lx=st.Lx[0], Lu=st.Lu[0], Lr=st.Lr[0], l0=st.l0[0],
    )


def range_null_law(
    ctrl: UnconstrainedMPC,
    cons: ConstraintSet,
    active: Sequence[int],
    *,
    Ga: np.ndarray | None = None,
    r1: str = "inverse_transpose",
    range_sign: float = 1.0,
) -> ConstrainedLaw:
    """Range / null-space construction of eqs. 7.4-7.9.

    ``G_a^T = [Q1 Q2] [R1; 0]`` (numpy QR, no column pivoting, so the permutation
    ``P`` of eq. 7.5 is the identity), ``dU1 = R1^-T b_a`` (7.6),
    ``dU2 = (W Q2)^+ (w - W Q1 dU1)`` with ``W`` the weighted stacked matrix
    (``= A`` for ``lam = 0``, ``Gamma_y = I``: eq. 7.8) and ``dU`` of eq. 7.9.

    Parameters
    ----------
    Ga : ndarray, optional
        Use these rows instead of ``cons.G[active]`` (e.g. rows rounded as
        printed); ``b_a`` is still taken from ``cons``.
    r1 : {"inverse_transpose", "inverse"}
        ``R1^-T`` as eq. 7.6 states, or ``R1^-1`` as the sec. 7.3.1 example uses.
    range_sign : float
        ``+1``: the range part enters ``K^c`` as eq. 7.9 implies; ``-1``: with the
        minus sign of the example's step-5 formula.
    """
    act = _active(cons, active)
    sg, lam = _weights(ctrl)
    A, Pp = ctrl.A, ctrl.Phi_p
    nP, nM = A.shape
    nu = ctrl.model.nu
    C = first_move_selector(ctrl.M, nu)
    Ga = cons.G[list(act)] if Ga is None else np.atleast_2d(np.asarray(Ga, float))
    m = Ga.shape[0]
    if m == 0:
        Q1, Q2, R1 = np.zeros((nM, 0)), np.eye(nM), np.zeros((0, 0))
    else:
        Q, R = np.linalg.qr(Ga.T, mode="complete")
        Q1, Q2, R1 = Q[:, :m], Q[:, m:], R[:m, :m]
    if m and np.min(np.abs(np.diag(R1))) <= 1e-12 * max(np.abs(R1).max(), np.finfo(float).tiny):
        raise WorkbenchError(f"active: rows {act} are linearly dependent (R1 singular)")
    if r1 == "inverse_transpose":
        R1i = scipy.linalg.solve_triangular(R1, np.eye(m), trans="T") if m else R1
    elif r1 == "inverse":
        R1i = scipy.linalg.solve_triangular(R1, np.eye(m)) if m else R1
    else:
        raise WorkbenchError(f"r1: expected 'inverse_transpose' or 'inverse', got {r1!r}")
    # b_a = b0 + Bx X + Bu u  ->  dU1 = R1i b_a
    ba = [cons.Bx[list(act)], cons.Bu[list(act)], cons.b0[list(act)]]
    U1x, U1u, U1c = (R1i @ t for t in ba)
    W = sg[:, None] * A
    Wfull = np.vstack([W, np.diag(np.sqrt(lam))]) if np.any(lam > 0) else W
    WQ2p = np.linalg.pinv(Wfull @ Q2) if Q2.shape[1] else np.zeros((0, Wfull.shape[0]))
    # weighted residual target: w = [sg * (Ysp - Pp X); 0]
    T = Q2 @ WQ2p[:, :nP] * sg[None, :]          # dU from e = Ysp - Pp X
    Nmat = np.eye(nM) - Q2 @ WQ2p @ Wfull         # [I - Q2 (A Q2)^* A]
    Fx = T @ Pp - range_sign * (Nmat @ Q1 @ U1x)
    Fu = -range_sign * (Nmat @ Q1 @ U1u)
    f0 = range_sign * (Nmat @ Q1 @ U1c)
    return ConstrainedLaw(active=act, Fx=Fx, Fu=Fu, Fr=T, f0=f0, C=C)


# ----------------------------------------------------------------------------- loops
@dataclass(frozen=True, eq=False)
class ConstrainedLoop:
    """Closed loop of one constrained law on ``z = [X; u(k-1)]``.

    Attributes
    ----------
    Acl : ndarray, shape (nx + nu, nx + nu)
    reachable : ndarray of complex
        Exact poles of the part reachable from rest (the verdict is taken on these).
    fixed : ndarray of complex
        Uncontrollable modes of the augmented pair (include the invariant at 1).
    naive : ndarray of complex
        ``eigvals(Acl)``.
    x_only : ndarray of complex
        Exact poles of ``Phi - theta K_x`` (``u(k-1)`` exogenous: the thesis's loop).
    x_only_naive : ndarray of complex
    """

    Acl: np.ndarray
    reachable: np.ndarray
    fixed: np.ndarray
    naive: np.ndarray
    x_only: np.ndarray
    x_only_naive: np.ndarray
    marginal_tol: float = MARGINAL_TOL

    @property
    def rho(self) -> float:
        return _rho(self.reachable)

    @property
    def rho_full(self) -> float:
        return max(_rho(self.reachable), _rho(self.fixed))

    @property
    def rho_naive(self) -> float:
        return _rho(self.naive)

    @property
    def rho_x_only(self) -> float:
        return _rho(self.x_only)

    @property
    def rho_x_only_naive(self) -> float:
        return _rho(self.x_only_naive)

    @property
    def verdict(self) -> str:
        return verdict(self.rho, self.marginal_tol)

    @property
    def verdict_x_only(self) -> str:
        return verdict(self.rho_x_only, self.marginal_tol)

    @property
    def dominant(self) -> complex:
        return dominant_pole(self.reachable)

    @property
    def dominant_x_only(self) -> complex:
        return dominant_pole(self.x_only)


def _rho(p) -> float:
    return float(np.max(np.abs(p))) if np.size(p) else 0.0


@dataclass(frozen=True, eq=False)
class AugmentedStructure:
    """Augmented open-loop pair and its (feedback-invariant) Kalman split.

    The split is computed on the pair in balanced coordinates ``z' = t * z``
    (``t = 1 / d`` on ``X`` and ``1 / e`` on ``u(k-1)``, ``(d, e)`` the channel balance of
    :func:`~workbench.model.poles.channel_balance`) with input ``du_l / e_l``: there
    ``(Phi_a', B_a') = ([[D^-1 Phi D, 0], [0, I]], [D^-1 theta E; I])`` does not change
    when any output or input is written in other units, so neither does the Krylov rank
    decision (issue 19; for one input and one output this is the scaling by
    ``||theta||_2`` of before, up to a common factor).  ``Qa`` is orthonormal in ``z'``,
    ``Qx`` in ``X' = X / d``; closed loops are taken there by :func:`_balance` before
    their restriction's eigenvalues are computed.
    """

    Phi_a: np.ndarray
    B_a: np.ndarray
    Qa: np.ndarray
    fixed: np.ndarray
    Qx: np.ndarray
    fixed_x: np.ndarray
    t: np.ndarray

    @property
    def tx(self) -> np.ndarray:
        """The balancing ``t`` of the ``X`` part (``1 / d``)."""
        return self.t[:self.Qx.shape[0]]


def _balance(Acl: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``diag(t) Acl diag(t)^-1`` (works on a stack of matrices)."""
    return Acl * t[:, None] / t[None, :]


def _balanced_pair(ctrl: UnconstrainedMPC) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                     np.ndarray]:
    """``(Phi_b, theta_b, d, e)``: ``D^-1 Phi D``, ``D^-1 theta E`` (:func:`channel_balance`)."""
    model = ctrl.model
    d, e = channel_balance(model, ctrl.K)
    return (_balance(model.Phi, 1.0 / d), model.theta * e[None, :] / d[:, None], d, e)


def augmented_structure(ctrl: UnconstrainedMPC, tol: float) -> AugmentedStructure:
    model = ctrl.model
    nx, nu = model.nx, model.nu
    Phi_a = np.block([[model.Phi, np.zeros((nx, nu))], [np.zeros((nu, nx)), np.eye(nu)]])
    B_a = np.vstack([model.theta, np.eye(nu)])
    Phi_b, theta_b, d, e = _balanced_pair(ctrl)
    t = np.concatenate([1.0 / d, 1.0 / e])
    Phi_ab = np.block([[Phi_b, np.zeros((nx, nu))], [np.zeros((nu, nx)), np.eye(nu)]])
    open_poles = np.concatenate([model.open_loop_poles(), np.ones(nu)])
    Qa = controllable_basis(Phi_ab, np.vstack([theta_b, np.eye(nu)]), tol)
    fixed = multiset_minus(open_poles, np.linalg.eigvals(Qa.T @ Phi_ab @ Qa)) if Qa.shape[1] else \
        open_poles
    Qx = controllable_basis(Phi_b, theta_b, tol)
    fixed_x = multiset_minus(model.open_loop_poles(), np.linalg.eigvals(Qx.T @ Phi_b @ Qx))
    return AugmentedStructure(Phi_a, B_a, Qa, sort_poles(fixed), Qx, sort_poles(fixed_x), t)


def _augmented(ctrl, st: AugmentedStructure, Kx, Ku) -> np.ndarray:
    return st.Phi_a - st.B_a @ np.hstack([Kx, Ku])


def closed_loop(
    ctrl: UnconstrainedMPC,
    law: ConstrainedLaw | np.ndarray,
    *,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
    _st: AugmentedStructure | None = None,
) -> ConstrainedLoop:
    """Exact closed loop of a constrained law (or of a bare gain ``K_x``, ``K_u = 0``)."""
    st = _st or augmented_structure(ctrl, tol)
    model = ctrl.model
    if isinstance(law, ConstrainedLaw):
        Kx, Ku = law.Kx, law.Ku
    else:
        Kx = np.atleast_2d(np.asarray(law, float))
        Ku = np.zeros((model.nu, model.nu))
    if Kx.shape != (model.nu, model.nx):
        raise WorkbenchError(f"K: expected shape {(model.nu, model.nx)}, got {Kx.shape}")
    Acl = _augmented(ctrl, st, Kx, Ku)
    reach = np.linalg.eigvals(st.Qa.T @ _balance(Acl, st.t) @ st.Qa)
    Ax = model.Phi - model.theta @ Kx
    xo = np.concatenate([np.linalg.eigvals(st.Qx.T @ _balance(Ax, st.tx) @ st.Qx), st.fixed_x])
    return ConstrainedLoop(
        Acl=Acl, reachable=sort_poles(reach), fixed=st.fixed,
        naive=sort_poles(np.linalg.eigvals(Acl)), x_only=sort_poles(xo),
        x_only_naive=sort_poles(np.linalg.eigvals(Ax)), marginal_tol=marginal_tol,
    )


# ----------------------------------------------------------------------------- enumeration
@dataclass(frozen=True, eq=False)
class Enumeration:
    """Counts of active sets under each reading, and their stability.

    Attributes
    ----------
    n_equations, n_rows, max_rows : int
        Two-sided equations, one-sided rows (``2 n_equations``), ``M`` (``sum(M)``).
    subsets_two_sided : int
        ``2^n_equations - 1`` (the thesis's count: each equation active or not).
    subsets_one_sided : int
        ``3^n_equations - 1``: each equation inactive, at its low or its high bound.
    subsets_one_sided_raw : int
        ``2^n_rows - 1``: every subset of the one-sided rows.
    full_rank_two_sided, full_rank_one_sided : int
        Subsets of at most ``max_rows`` linearly independent rows (the empty set
        excluded); one-sided = sum over two-sided subsets of ``2^size``.
    equations : list of tuple of int
        The full-rank two-sided subsets, in enumeration order.
    rho, rho_x_only : ndarray
        Exact spectral radius (reachable augmented loop; thesis's X-only loop).
    verdicts, verdicts_x_only : list of str
    stable, marginal, unstable : int
        Counts over two-sided full-rank subsets (augmented, reachable part).
    stable_one_sided, marginal_one_sided, unstable_one_sided : int
        The same weighted by ``2^size``.
    """

    n_equations: int
    n_rows: int
    max_rows: int
    subsets_two_sided: int
    subsets_one_sided: int
    subsets_one_sided_raw: int
    full_rank_two_sided: int
    full_rank_one_sided: int
    equations: list
    rho: np.ndarray
    rho_x_only: np.ndarray
    verdicts: list
    verdicts_x_only: list
    n_singular: int = 0
    """Structures whose KKT matrix is exactly singular (non-unique move; analysed with
    the minimum-norm law)."""

    def _count(self, what: str, one_sided: bool = False, x_only: bool = False) -> int:
        v = self.verdicts_x_only if x_only else self.verdicts
        return int(sum((2 ** len(e) if one_sided else 1)
                       for e, s in zip(self.equations, v, strict=True) if s == what))

    @property
    def stable(self) -> int:
        return self._count("stable")

    @property
    def marginal(self) -> int:
        return self._count("marginal")

    @property
    def unstable(self) -> int:
        return self._count("unstable")

    def counts(self, one_sided: bool = False, x_only: bool = False) -> dict[str, int]:
        return {s: self._count(s, one_sided, x_only) for s in ("stable", "marginal", "unstable")}


def full_rank_subsets(D: np.ndarray, max_rows: int, tol: float | None = None) -> list:
    """All subsets (size 1..max_rows) of the rows of ``D`` with full row rank (vectorised).

    A subset is full rank when the smallest singular value of its rows, each scaled to
    unit 2-norm, exceeds ``tol`` (default :data:`CONSTRAINT_RANK_RTOL`).
    """
    D = unit_rows(np.asarray(D, float))
    tol = CONSTRAINT_RANK_RTOL if tol is None else float(tol)
    out = []
    for s in range(1, min(max_rows, D.shape[0], D.shape[1]) + 1):
        combos = np.array(list(itertools.combinations(range(D.shape[0]), s)), dtype=int)
        if not combos.size:
            continue
        smin = np.linalg.svd(D[combos], compute_uv=False)[:, -1]
        out.extend(tuple(int(i) for i in c) for c in combos[smin > tol])
    return out


def by_size(sets: Sequence[Sequence[int]]) -> dict[int, list[int]]:
    """Positions of ``sets`` grouped by set size (for the batched KKT solves)."""
    groups: dict[int, list[int]] = {}
    for k, a in enumerate(sets):
        groups.setdefault(len(a), []).append(k)
    return groups


def chunk_rho(chunk, ctrl, cons, st, marginal_tol):
    """Exact spectral radii ``(rho, rho_x_only)`` of the "hi" law of every equation subset."""
    C = first_move_selector(ctrl.M, ctrl.model.nu)
    model = ctrl.model
    out = [None] * len(chunk)
    for m, idx in by_size(chunk).items():
        acts = np.array([[2 * e + 1 for e in chunk[k]] for k in idx],
                        dtype=int).reshape(len(idx), m)
        laws = kkt_stack(ctrl, cons, acts)
        Kx, Ku = C @ laws.Fx, C @ laws.Fu
        Acl = st.Phi_a - st.B_a @ np.concatenate([Kx, Ku], axis=2)
        r = np.abs(np.linalg.eigvals(st.Qa.T @ _balance(Acl, st.t) @ st.Qa)).max(axis=1)
        Ax = model.Phi - model.theta @ Kx
        rx = np.abs(np.linalg.eigvals(st.Qx.T @ _balance(Ax, st.tx) @ st.Qx)).max(axis=1)
        rx = np.maximum(rx, _rho(st.fixed_x))
        for j, k in enumerate(idx):
            out[k] = (float(r[j]), float(rx[j]), bool(laws.singular[j]))
    return out


def enumerate_active_sets(
    ctrl: UnconstrainedMPC,
    cons: ConstraintSet,
    *,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
    rank_tol: float | None = None,
    map: Callable | None = None,  # noqa: A002 -- the builtin's role: map(fn, items)
    chunk: int = 4096,
) -> Enumeration:
    """Enumerate the active sets of ``cons`` and classify every feasible structure.

    Subsets of more than ``sum(M)`` rows are pruned before any algebra (they
    cannot be independent); the rest are rank-tested in one batched SVD per
    size (``rank_tol``, default :func:`independence_tol`), their KKT laws solved and
    their closed loops' exact spectra computed in batched numpy calls; chunks
    of ``chunk`` subsets go through ``map(fn, chunks) -> list`` (default: in this
    process; e.g. ``functools.partial(workbench.app.parallel.map_tasks, executor="process")``).

    Examples
    --------
    Two bounded moves of a first-order lag (four rows): every one-sided active set is
    independent, and every law is stable or marginal (the held input's integrator):

    >>> import workbench as wb
    >>> m = wb.DualModel.from_plant(wb.tf([1.0], [1.0, 1.0], Ts=0.3), n=8, slow="exact")
    >>> ctrl = wb.unconstrained(m, P=8, M=2, lam=0.1)
    >>> spec = wb.MPCSpec(P=8, M=2, lam=0.1, du_min=-0.5, du_max=0.5)
    >>> rows = wb.constraint_set(wb.MPCQP(m, spec.resolve(m)))
    >>> en = wb.enumerate_active_sets(ctrl, rows.cons)
    >>> en.subsets_one_sided, en.full_rank_one_sided, sorted(set(en.verdicts))
    (8, 8, ['marginal', 'stable'])
    """
    ne = cons.n_equations
    _rank_tol = rank_tol  # the argument (None: CONSTRAINT_RANK_RTOL on unit-norm rows)
    max_rows = ctrl.A.shape[1]
    eqs = full_rank_subsets(cons.D, max_rows, _rank_tol)
    st = augmented_structure(ctrl, tol)
    chunks = [eqs[i:i + chunk] for i in range(0, len(eqs), chunk)]
    fn = partial(chunk_rho, ctrl=ctrl, cons=cons, st=st, marginal_tol=marginal_tol)
    parts = (map or serial_map)(fn, chunks)
    flat = [x for p in parts for x in p]
    rho = np.array([x[0] for x in flat])
    rhox = np.array([x[1] for x in flat])
    return Enumeration(
        n_equations=ne, n_rows=cons.n_rows, max_rows=max_rows,
        subsets_two_sided=2**ne - 1, subsets_one_sided=3**ne - 1,
        subsets_one_sided_raw=2**cons.n_rows - 1,
        full_rank_two_sided=len(eqs),
        full_rank_one_sided=int(sum(2 ** len(e) for e in eqs)),
        equations=eqs, rho=rho, rho_x_only=rhox,
        verdicts=[verdict(float(r), marginal_tol) for r in rho],
        verdicts_x_only=[verdict(float(r), marginal_tol) for r in rhox],
        n_singular=int(sum(x[2] for x in flat)),
    )


def n_subsets_at_most(n: int, k: int) -> int:
    """``sum_{s=1..k} C(n, s)`` (subsets of size 1..k)."""
    return sum(math.comb(n, s) for s in range(1, k + 1))


# ----------------------------------------------------------------------------- critical regions
SPACES = ("free", "controllable", "reachable")

REGION_BOX = 1e3
"""Default half-width of the parameter box, in parameter units (:func:`parameter_units`):
``|X_i|, |Y_sp,i| <= REGION_BOX * (unit of that output)``, ``|u_l(k-1)| <= REGION_BOX *
(unit of that input)``.  It scales with the user's units (issue 19)."""

REGION_RTOL = 1e-10
"""A critical region is full-dimensional (the set is realizable) when its Chebyshev ball
has radius ``> REGION_RTOL`` in normalised parameters (every coordinate of
``p = [X; u(k-1); Y_sp]`` divided by its unit, :func:`parameter_units`), i.e. relative to
the size of the bounds.  Each row's ball constraint uses the row's own norm, so the
decision does not depend on how a row or a multiplier is scaled.  On sec. 7.3.1 the
radii of lower-dimensional regions are rounding (``|r| <= 4e-13``) and the smallest
genuine region has ``r = 2.5e-9``: the threshold sits between, three decades above the
noise."""

ROW_RTOL = 1e-9
"""A row of a region polytope (a multiplier or an inactive slack, affine in the parameters)
is *constant* when the 2-norm of its parameter coefficients is at most ``ROW_RTOL`` times
the magnitude of the terms it is formed from (:func:`region_rows`); a constant row is
*identically zero* when its constant is within the same bound.  An identically zero slack
is a row that is tight wherever the set is active (the set's face implies it: LICQ fails
on the closure, e.g. ``u(k+2) - u(k) = du(k+1) + du(k+2)``); it is no constraint on the
region and is reported as ``Region.tight``.  A constant row below ``-ROW_RTOL`` times its
magnitude makes the region empty."""

LP_FEAS_TOL = 1e-7
"""Largest residual (normalised rows, relative to ``1 + max |rhs|``) of a returned LP
point that is accepted as solved; above it the LP counts as failed (status ``"failed"``)."""


@dataclass(frozen=True)
class Region:
    """Outcome of the critical-region LP of one one-sided active set.

    The region is ``{p in the space and the box: every active multiplier >= 0, every
    inactive slack >= 0}``; ``radius`` is its Chebyshev radius in normalised parameters
    (:data:`REGION_RTOL`), negative when the region is empty (then ``-radius`` is the
    largest violation forced on some row at the best point), ``-inf`` when the LP failed
    or a constant row is negative.  The set is realizable -- its critical region is
    full-dimensional -- when ``radius > REGION_RTOL``.  ``point`` is the ball's centre
    ``(X, u(k-1), Y_sp)`` in the user's units.

    ``tight`` lists inactive rows whose slack is identically zero on the set's face
    (:data:`ROW_RTOL`): the optimal active set there is ``closure = active + tight``,
    whose rows are dependent (LICQ fails), and the set is one LICQ basis ("piece") of that
    degenerate region (:func:`degenerate_regions`).  ``status`` is ``"solved"``,
    ``"empty"`` (a constant row is negative) or ``"failed"`` (the LP returned no valid
    point).
    """

    active: tuple[int, ...]
    realizable: bool
    radius: float
    point: tuple | None
    tight: tuple[int, ...] = ()
    status: str = "solved"

    @property
    def degenerate(self) -> bool:
        return bool(self.tight)

    @property
    def closure(self) -> tuple[int, ...]:
        return tuple(sorted(self.active + self.tight))


_LABEL_KIND = {"du": "du", "u": "u", "y": "y"}


def _channel(label: str) -> tuple[str, int]:
    """``("du", 0)`` from ``"du1(k+0)"`` (kind and zero-based channel)."""
    head = label.split("(", 1)[0]
    kind = head.rstrip("0123456789")
    num = head[len(kind):]
    if kind not in _LABEL_KIND or not num:
        raise WorkbenchError(f"cons.labels: cannot read the channel of {label!r}")
    return kind, int(num) - 1


def parameter_units(ctrl: UnconstrainedMPC, cons: ConstraintSet,
                    absent: np.ndarray | None = None) -> np.ndarray:
    """Unit of every coordinate of ``p = [X; u(k-1); Y_sp]``, in the user's units.

    The unit of output ``j`` is the largest finite ``|bound|`` of its y rows, the unit of
    input ``l`` the largest finite ``|bound|`` of its u rows (else of its du rows).  A
    channel without such a bound takes its unit through the plant's gain: ``y_j = max_l
    u_l * max |S_jl|`` or ``u_l = max_j y_j / max |S_jl|`` (``S_jl``: that channel's block
    of the dynamic matrix ``A``); 1 if neither exists.  ``X`` of output ``j``'s block and
    ``Y_sp`` of output ``j`` take output ``j``'s unit.  Rescaling an output (its bounds,
    setpoints and the plant's gain) or an input by any factor rescales its unit by the
    same factor, so the normalised parameter space is the same.
    """
    model = ctrl.model
    ny, nu = model.ny, model.nu
    fin = np.isfinite(cons.b0) if absent is None else ~np.asarray(absent, bool)
    yu, uu, du = np.zeros(ny), np.zeros(nu), np.zeros(nu)
    for e, lab in enumerate(cons.labels):
        kind, ch = _channel(lab)
        vals = [abs(float(cons.b0[r])) for r in (2 * e, 2 * e + 1) if fin[r]]
        mag = max(vals, default=0.0)
        tgt = {"y": yu, "u": uu, "du": du}[kind]
        tgt[ch] = max(tgt[ch], mag)
    uu = np.where(uu > 0, uu, du)
    rows = np.cumsum([0, *ctrl.P])
    cols = np.cumsum([0, *ctrl.M])
    S = np.array([[np.abs(ctrl.A[rows[j]:rows[j + 1], cols[lx]:cols[lx + 1]]).max(initial=0.0)
                   for lx in range(nu)] for j in range(ny)])
    for j in range(ny):
        if yu[j] <= 0:
            yu[j] = max((uu[lx] * S[j, lx] for lx in range(nu) if uu[lx] > 0), default=0.0)
    for lx in range(nu):
        if uu[lx] <= 0:
            uu[lx] = max((yu[j] / S[j, lx] for j in range(ny) if yu[j] > 0 and S[j, lx] > 0),
                         default=0.0)
    yu = np.where(yu > 0, yu, 1.0)
    uu = np.where(uu > 0, uu, 1.0)
    ux = np.ones(model.nx)
    for j, blk in enumerate(model.blocks):
        ux[blk] = yu[j]
    ur = np.concatenate([np.full(Pj, yu[j]) for j, Pj in enumerate(ctrl.P)])
    return np.concatenate([ux, uu, ur])


def _parameter_basis(ctrl: UnconstrainedMPC, space: str, setpoint: str, tol: float):
    """Columns map a free vector ``a`` to ``p = [X; u(k-1); Y_sp]`` (span of the space)."""
    model = ctrl.model
    nx, nu, nP = model.nx, model.nu, ctrl.A.shape[0]
    if space == "free":
        Bz = np.eye(nx + nu)
    elif space == "controllable":
        Phi_b, theta_b, d, _ = _balanced_pair(ctrl)
        Qx = controllable_basis(Phi_b, theta_b, tol)
        Bz = scipy.linalg.block_diag(d[:, None] * Qx, np.eye(nu))   # X = D X'

    elif space == "reachable":
        st = augmented_structure(ctrl, tol)
        Bz = st.Qa / st.t[:, None]        # back from the balanced coordinates z' = t * z
    else:
        raise WorkbenchError(f"space: expected one of {', '.join(SPACES)}, got {space!r}")
    if setpoint == "free":
        Br = np.eye(nP)
    elif setpoint == "constant":
        Br = np.zeros((nP, model.ny))
        r = 0
        for j, Pj in enumerate(ctrl.P):
            Br[r:r + Pj, j] = 1.0
            r += Pj
    else:
        raise WorkbenchError(f"setpoint: expected 'constant' or 'free', got {setpoint!r}")
    return scipy.linalg.block_diag(Bz, Br)


def normalised_basis(ctrl: UnconstrainedMPC, cons: ConstraintSet, space: str = "free",
                     setpoint: str = "constant", *, absent: np.ndarray | None = None,
                     krylov_tol: float = DEFAULT_TOL) -> tuple[np.ndarray, np.ndarray]:
    """``(P, units)``: ``p = P a`` with ``a`` orthonormal coordinates of the normalised space.

    ``units`` is :func:`parameter_units`; ``P = diag(units) Q`` with ``Q`` an orthonormal
    basis of the space in normalised parameters ``p / units``, so a ball in ``a`` is a
    ball in normalised parameters.
    """
    units = parameter_units(ctrl, cons, absent)
    B = _parameter_basis(ctrl, space, setpoint, krylov_tol)
    Q = np.linalg.qr(B / units[:, None])[0]
    return units[:, None] * Q, units


def region_rows(ctrl, cons, acts: np.ndarray, P: np.ndarray, keep: np.ndarray):
    """Region rows ``R a + r0 >= 0`` of ``N`` one-sided sets of one size, with magnitudes.

    Rows are the active multipliers (``mu = -L_x X - L_u u + L_r Y_sp + l_0``) then the
    inactive slacks (``b0 + B_x X + B_u u - G dU``) of the rows in ``keep`` (absent bounds
    are not rows).  ``ref`` is, per row, the magnitude of the terms it is formed from
    (:data:`ROW_RTOL`): for a slack ``||B_i P|| + |b0_i| + ||G_i|| (||D_p P||_F +
    ||f_0||)``; for a multiplier the largest ``||G_k|| ||[M_k P, l_k]||`` of the set
    divided by ``||G_j||`` (every multiplier balances the same cost gradient).
    Returns ``(R, r0, ref, inact)``.
    """
    laws = kkt_stack(ctrl, cons, acts)
    N, m = acts.shape
    nx, nu = ctrl.model.nx, ctrl.model.nu
    Dp = np.concatenate([-laws.Fx, -laws.Fu, laws.Fr], axis=2) @ P        # dU = Dp a + f0
    Mp = np.concatenate([-laws.Lx, -laws.Lu, laws.Lr], axis=2) @ P
    mask = np.broadcast_to(np.asarray(keep, bool), (N, cons.n_rows)).copy()
    np.put_along_axis(mask, acts, False, axis=1)
    inact = np.nonzero(mask)[1].reshape(N, -1)
    b0 = np.where(np.asarray(keep, bool), cons.b0, 0.0)
    Bfix = np.hstack([cons.Bx, cons.Bu, np.zeros((cons.n_rows, P.shape[0] - nx - nu))]) @ P
    Gi = cons.G[inact]                                                 # (N, r, nM)
    Sp = Bfix[inact] - Gi @ Dp
    s0 = b0[inact] - np.einsum("nrm,nm->nr", Gi, laws.f0)
    gn = np.linalg.norm(cons.G, axis=1)
    dmag = np.sqrt(np.sum(Dp**2, axis=(1, 2)) + np.sum(laws.f0**2, axis=1))  # (N,)
    ref_s = (np.linalg.norm(Bfix[inact], axis=2) + np.abs(b0[inact])
             + gn[inact] * dmag[:, None])
    ga = gn[acts]                                                      # (N, m)
    force = ga * np.sqrt(np.sum(Mp**2, axis=2) + laws.l0**2)
    ref_m = force.max(axis=1, initial=0.0)[:, None] / np.where(ga > 0, ga, 1.0)
    R = np.concatenate([Mp, Sp], axis=1)
    return R, np.concatenate([laws.l0, s0], axis=1), np.concatenate([ref_m, ref_s], axis=1), \
        inact


def chebyshev_lp_solver(rows: int, na: int):
    """CasADi ``conic`` HiGHS LP object for ``max r  s.t.  -R a + r <= r0`` (cached).

    HiGHS's presolve is off: on these small dense LPs it costs more than it saves (sec.
    7.3.1: 2932 LPs in 1.5 s of CPU instead of 3.7 s, the same radii)."""
    key = (rows, na)
    if key not in _LP_CACHE:
        _LP_CACHE[key] = ca.conic("critical_region", "highs",
                                  {"a": ca.Sparsity.dense(rows, na + 1)},
                                  {"highs": {"output_flag": False, "presolve": "off"},
                                   "error_on_fail": False})
    return _LP_CACHE[key]


_LP_CACHE: dict = {}


def _chebyshev_rows(R, r0, ref, Qn, box):
    """Chebyshev LP data from region rows: ``(A, rhs, empty, tight_mask)``.

    Each kept row ``R_i a + r0_i >= 0`` becomes ``-R_i a / ||R_i|| + r <= r0_i / ||R_i||``;
    a constant row (:data:`ROW_RTOL`) becomes the void ``r <= box`` and is flagged tight
    when identically zero, or makes the set empty when negative.  The box rows
    ``|Qn_j a| <= box`` (``Qn = P / units``: normalised parameters) close the polytope.
    """
    N, rows, na = R.shape
    rn = np.linalg.norm(R, axis=2)
    const = rn <= ROW_RTOL * ref
    zero = const & (np.abs(r0) <= ROW_RTOL * ref)
    empty = np.any(const & (r0 < -ROW_RTOL * ref), axis=1)
    scale = np.where(const, 1.0, rn)
    Rh = np.where(const[:, :, None], 0.0, R / scale[:, :, None])
    rh = np.where(const, box, r0 / scale)
    Bx, bb = box_rows(Qn, box)
    A = np.concatenate([-Rh, np.broadcast_to(Bx, (N, *Bx.shape))], axis=1)
    A = np.concatenate([A, np.ones((N, A.shape[1], 1))], axis=2)
    rhs = np.concatenate([rh, np.broadcast_to(bb, (N, Bx.shape[0]))], axis=1)
    return A, rhs, empty, zero


def box_rows(Qn: np.ndarray, box: float) -> tuple[np.ndarray, np.ndarray]:
    """The box ``|Qn_j a| <= box`` as unit-norm rows ``B a <= bb`` (duplicates merged)."""
    qn = np.linalg.norm(Qn, axis=1)
    nz = qn > 0
    Q = np.unique(np.column_stack([Qn[nz] / qn[nz, None], box / qn[nz]]), axis=0)
    return np.vstack([Q[:, :-1], -Q[:, :-1]]), np.r_[Q[:, -1], Q[:, -1]]


def solve_chebyshev(A: np.ndarray, rhs: np.ndarray, box: float, cap: float | None = None):
    """Solve ``N`` Chebyshev LPs (``max r  s.t. A [a; r] <= rhs``) in one mapped call.

    ``|a_i| <= cap`` (default ``box * sqrt(na)``, implied by the box rows) and ``r <= box``
    keep every LP bounded; ``r`` is free below, so every LP is feasible and any
    non-optimal return is a solver failure, detected from the residuals of the returned
    point (:data:`LP_FEAS_TOL`).  Returns ``(r, a)`` with ``r = -inf`` on failure.
    """
    N, rows, nv = A.shape
    na = nv - 1
    if N == 0:
        return np.zeros(0), np.zeros((0, na))
    g = np.r_[np.zeros(na), -1.0]
    cap = box * math.sqrt(max(na, 1)) if cap is None else float(cap)
    lbx, ubx = np.r_[np.full(na, -cap), -BIG], np.r_[np.full(na, cap), box]
    F = chebyshev_lp_solver(rows, na).map(N)
    sol = F(g=np.tile(g[:, None], (1, N)), a=np.hstack(list(A)), lba=-np.inf,
            uba=rhs.T, lbx=np.tile(lbx[:, None], (1, N)), ubx=np.tile(ubx[:, None], (1, N)))
    x = np.array(sol["x"], dtype=float).T                              # (N, na + 1)
    a, r = x[:, :na], x[:, na]
    ok = np.all(np.isfinite(x), axis=1)
    res = np.einsum("nri,ni->nr", A, np.where(np.isfinite(x), x, 0.0)) - rhs
    scale = np.abs(np.where(np.isfinite(rhs), rhs, 0.0)).max(axis=1)   # void rows: +inf
    ok &= res.max(axis=1) <= LP_FEAS_TOL * (1 + scale)
    ok &= np.all(np.abs(a) <= cap * (1 + 1e-9), axis=1)
    return np.where(ok, r, -np.inf), a


def critical_region(
    ctrl: UnconstrainedMPC,
    cons: ConstraintSet,
    active: Sequence[int],
    **kw,
) -> Region:
    """Decide by one LP whether an active set is the optimal one on a full-dimensional region.

    See :func:`realizable_sets` (the same LP for one set).
    """
    return realizable_sets(ctrl, cons, [active], **kw)[0]


def chunk_regions(chunk, ctrl, cons, P, units, keep, box, rtol):
    nx, nu = ctrl.model.nx, ctrl.model.nu
    out = [None] * len(chunk)
    for m, idx in by_size(chunk).items():
        acts = np.array([chunk[k] for k in idx], dtype=int).reshape(len(idx), m)
        R, r0, ref, inact = region_rows(ctrl, cons, acts, P, keep)
        A, rhs, empty, zero = _chebyshev_rows(R, r0, ref, P / units[:, None], box)
        r, a = solve_chebyshev(A, rhs, box)
        for j, k in enumerate(idx):
            tight = tuple(int(i) for i in inact[j][zero[j, m:]])
            if empty[j] or not np.isfinite(r[j]):
                out[k] = Region(chunk[k], False, -np.inf, None, tight,
                                "empty" if empty[j] else "failed")
                continue
            p = P @ a[j]
            out[k] = Region(chunk[k], bool(r[j] > rtol), float(r[j]),
                            (p[:nx], p[nx:nx + nu], p[nx + nu:]), tight)
    return out


def realizable_sets(
    ctrl: UnconstrainedMPC,
    cons: ConstraintSet,
    actives: Sequence[Sequence[int]],
    *,
    space: str = "free",
    setpoint: str = "constant",
    box: float = REGION_BOX,
    rtol: float = REGION_RTOL,
    absent: Sequence[bool] | None = None,
    krylov_tol: float = DEFAULT_TOL,
    map: Callable | None = None,  # noqa: A002 -- the builtin's role: map(fn, items)
    chunk: int = 4096,
) -> list[Region]:
    """Critical region of every one-sided active set: one Chebyshev-ball LP per set.

    For each set the LP maximises the radius ``r`` of a ball, in normalised parameters
    (:func:`normalised_basis`), inside ``{every active multiplier >= 0, every inactive
    slack >= 0, p in the box}`` over ``p = [X; u(k-1); Y_sp]`` restricted to a space.  A
    set is realizable -- its critical region is full-dimensional -- when ``r > rtol``
    (:data:`REGION_RTOL`).  Weak inequalities and row-normalised ball constraints make
    degenerate regions count: a region on which dependent rows are all tight (LICQ fails)
    is found as one region per LICQ basis of its rows (each with its own, consistent
    multipliers), flagged by ``Region.tight`` (:func:`degenerate_regions` groups them).
    The KKT laws are solved in batches per set size and the LPs in one mapped CasADi
    ``conic`` (HiGHS) call per batch; chunks go through
    :func:`workbench.app.parallel.map_tasks`.

    Parameters
    ----------
    space : {"free", "controllable", "reachable"}
        ``X`` and ``u(k-1)`` free; ``X`` in the controllable subspace of
        ``(Phi, theta)``; ``[X; u(k-1)]`` reachable from rest (controllable
        subspace of the augmented pair, which obeys the steady-state invariant).
    setpoint : {"constant", "free"}
        ``Y_sp`` one constant per output over the horizon, or any trajectory.
    box : float
        Half-width of the box on every parameter in its unit (:data:`REGION_BOX`).
    absent : sequence of bool, optional
        One-sided rows whose bound is infinite: never active, no constraint on a region.
    """
    for name, v in (("box", box), ("rtol", rtol)):
        if not np.isfinite(v) or v <= 0:
            raise WorkbenchError(f"{name}: expected a finite positive number, got {v!r}")
    keep = np.ones(cons.n_rows, bool) if absent is None else ~np.asarray(absent, bool)
    if keep.shape != (cons.n_rows,):
        raise WorkbenchError(f"absent: expected {cons.n_rows} flags, got {keep.shape}")
    P, units = normalised_basis(ctrl, cons, space, setpoint, absent=~keep,
                                krylov_tol=krylov_tol)
    acts = [_active(cons, a) for a in actives]
    for a in acts:
        if not all(keep[r] for r in a):
            raise WorkbenchError(f"actives: set {a} holds a row whose bound is absent")
    chunks = [acts[i:i + chunk] for i in range(0, len(acts), chunk)]
    fn = partial(chunk_regions, ctrl=ctrl, cons=cons, P=P, units=units, keep=keep,
                 box=float(box), rtol=float(rtol))
    return [r for part in (map or serial_map)(fn, chunks) for r in part]


@dataclass(frozen=True)
class DegenerateRegion:
    """A full-dimensional critical region whose tight rows are linearly dependent.

    ``rows`` (the closure) are tight everywhere on it; ``rank`` is their rank (below
    ``len(rows)``: LICQ fails).  ``pieces`` are the realizable LICQ bases -- full-rank
    subsets of ``rows`` -- whose regions (one consistent multiplier choice each) tile it;
    they share one face ``{rows tight}`` and so one law (the minimum-norm KKT solution of
    the closure), whose verdict the caller takes from any piece.  ``radius`` is the largest
    piece's Chebyshev radius (a lower bound of the region's).
    """

    rows: tuple[int, ...]
    rank: int
    pieces: tuple[tuple[int, ...], ...]
    radius: float


def degenerate_regions(cons: ConstraintSet, regions: Sequence[Region]) -> list[DegenerateRegion]:
    """Group the realizable degenerate pieces of :func:`realizable_sets` by their closure."""
    groups: dict[tuple[int, ...], list[Region]] = {}
    for reg in regions:
        if reg.realizable and reg.degenerate:
            groups.setdefault(reg.closure, []).append(reg)
    out = []
    for rows, regs in groups.items():
        Gr = unit_rows(cons.G[list(rows)])
        sv = np.linalg.svd(Gr, compute_uv=False)
        out.append(DegenerateRegion(rows, int(np.sum(sv > CONSTRAINT_RANK_RTOL)),
                                    tuple(r.active for r in regs),
                                    max(r.radius for r in regs)))
    return out


def one_sided_sets(en: Enumeration) -> list[tuple[tuple[int, ...], int]]:
    """Every sign choice of every full-rank equation subset: ``(rows, index into en)``."""
    out = []
    for k, eqs in enumerate(en.equations):
        for sides in itertools.product((0, 1), repeat=len(eqs)):
            out.append((tuple(2 * e + s for e, s in zip(eqs, sides, strict=True)), k))
    return out


# --------------------------------------------------------------------------- a problem's rows
@dataclass(frozen=True, eq=False)
class ConstraintRows:
    """The hard rows of a problem in the layout of :func:`constraint_rows`.

    Attributes
    ----------
    cons : ConstraintSet
        Equations with at least one finite bound, in the order of
        :func:`constraint_rows` (du per input and
        move, u, y per output and step).
    absent : ndarray of bool, shape (2 * equations,)
        One-sided rows whose bound is infinite (never active).
    problem_row : ndarray of int, shape (2 * equations,)
        Index of each row in the problem's ``G dU >= b`` (``problem.row_labels``).
    """

    cons: ConstraintSet
    absent: np.ndarray
    problem_row: np.ndarray

    def from_problem_rows(self, rows: Sequence[int]) -> tuple[int, ...] | None:
        """Map problem row indices to rows of ``cons`` (``None`` if one is not kept)."""
        inv = {int(p): i for i, p in enumerate(self.problem_row)}
        try:
            return tuple(sorted(inv[int(r)] for r in rows))
        except KeyError:
            return None


def constraint_set(problem: ParametricProblem) -> ConstraintRows | None:
    """The hard rows of eq. 7.2 of a problem as a :class:`ConstraintSet`.

    ``problem.G dU >= problem.b(p)`` holds the blocks ``[I; -I; L; -L; A; -A]``
    (lower, upper bounds of du, u, y).  Each two-sided equation ``e`` with a finite
    bound becomes the pair of rows ``-D dU <= -lo + ..`` (row ``2e``) and
    ``D dU <= hi + ..`` (row ``2e + 1``), i.e. every row is the problem's row
    negated.  Per-step and per-channel bounds are carried over exactly; for scalar
    pairs the result equals :func:`constraint_rows`.

    Returns
    -------
    ConstraintRows or None
        ``None`` when no bound is finite.

    Examples
    --------
    >>> import workbench as wb
    >>> m = wb.DualModel.from_plant(wb.tf([1.0], [1.0, 1.0], Ts=0.3), n=8, slow="exact")
    >>> spec = wb.MPCSpec(P=8, M=2, lam=0.1, du_min=-0.5, du_max=0.5)
    >>> rows = wb.constraint_set(wb.MPCQP(m, spec.resolve(m)))
    >>> rows.cons.labels, rows.cons.n_rows, bool(rows.absent.any())
    (('du1(k+0)', 'du1(k+1)'), 4, False)
    >>> wb.constraint_set(wb.MPCQP(m, wb.MPCSpec(P=8, M=2, lam=0.1).resolve(m))) is None
    True
    """
    nM, nP, nx, nu = problem.nM, problem.nP, problem.nx, problem.nu
    rs = problem.spec
    G, Bp, b0 = problem.G, problem.Bp, problem.b0
    Ms, Ps = rs.M, rs.P
    du_lab = [f"du{l + 1}(k+{j})" for l, Ml in enumerate(Ms) for j in range(Ml)]
    u_lab = [f"u{l + 1}(k+{j})" for l, Ml in enumerate(Ms) for j in range(Ml)]
    y_lab = [f"y{i + 1}(k+{j + 1})" for i, Pi in enumerate(Ps) for j in range(Pi)]
    # (kind, first lower-bound row, first upper-bound row, size, labels)
    blocks = [("du", 0, nM, nM, du_lab), ("u", 2 * nM, 3 * nM, nM, u_lab),
              ("y", 4 * nM, 4 * nM + nP, nP, y_lab)]
    rows_G, rows_b, rows_x, rows_u, labels, kinds, absent, prow = ([] for _ in range(8))
    for kind, lo0, hi0, size, labs in blocks:
        for i in range(size):
            lo_r, hi_r = lo0 + i, hi0 + i
            if not (np.isfinite(b0[lo_r]) or np.isfinite(b0[hi_r])):
                continue
            for r in (lo_r, hi_r):
                rows_G.append(-G[r])
                rows_b.append(-b0[r])
                rows_x.append(-Bp[r, :nx])
                rows_u.append(-Bp[r, nx:nx + nu])
                absent.append(not np.isfinite(b0[r]))
                prow.append(r)
            labels.append(labs[i])
            kinds.append(kind)
    if not labels:
        return None
    Gc = np.array(rows_G)
    cons = ConstraintSet(
        G=Gc, b0=np.array(rows_b), Bx=np.array(rows_x), Bu=np.array(rows_u),
        D=Gc[1::2].copy(), labels=tuple(labels), kinds=tuple(kinds),
    )
    return ConstraintRows(cons=cons, absent=np.array(absent, dtype=bool),
                          problem_row=np.array(prow, dtype=int))


# ----------------------------------------------------------------------------- sec. 7.3 summary
ENUM_COST_LIMIT = 3e9
"""Limit on the estimated cost of the enumeration of sec. 7.3, ``candidates * (nx + nu)^3``
with ``candidates = sum_{s <= sum(M)} C(equations, s)`` (one small eigenproblem per
structure).  Measured here: 1.9e9 took about 1 s (P = 20, M = 4, n = 20); Wood & Berry
with M = 2 per input and 40 output bounds is about 6e10 and is skipped."""

REGION_SPACE = "controllable"
"""Parameter space of the realizability LPs: ``X`` in the controllable subspace of
``(Phi, theta)``, ``u(k-1)`` free (covers the DMC bias-corrected states of a disturbed
or mismatched loop; "reachable from rest" is the stricter nominal reading)."""

REGION_SETPOINT = "constant"
"""Setpoint over the horizon in the realizability LPs: one constant per output."""

_LOOP = ("z = [X; u(k-1)], exact poles of the part reachable from rest "
         "(sec. 7.3; the invariant mode at z = 1 excluded)")
_LAW = "KKT system of the equality-constrained least-squares problem (eqs. 7.4-7.9)"


def row_labels(cons: ConstraintSet, rows: Sequence[int]) -> list[str]:
    """``"<equation label> low|high"`` of each one-sided row (row ``2e``: low, ``2e+1``:
    high)."""
    return [f"{cons.labels[r // 2]} {'high' if r % 2 else 'low'}" for r in rows]


def worst_verdict(counts: Mapping[str, int]) -> str:
    """``unstable`` if any, else ``marginal`` if any, else ``stable``."""
    if counts.get("unstable"):
        return "unstable"
    if counts.get("marginal"):
        return "marginal"
    return "stable"


@dataclass(frozen=True)
class WorstSet:
    """The active set (or region) whose law has the largest spectral radius.

    Attributes
    ----------
    rows : list of str
        Its active rows (:func:`row_labels`; empty: the unconstrained one).
    rho : float
        Spectral radius of its closed loop.
    verdict : str
    """

    rows: list[str]
    rho: float
    verdict: str


@dataclass(frozen=True)
class WorstStructure:
    """The two-sided active structure of the enumeration with the largest spectral radius.

    Attributes
    ----------
    equations : list of str
        Its constraint equations (labels).
    rho : float
    verdict : str
    """

    equations: list[str]
    rho: float
    verdict: str


@dataclass(frozen=True)
class DegenerateSet:
    """A degenerate realizable region (dependent tight rows, several LICQ bases).

    Attributes
    ----------
    rows : list of str
        Its tight rows.
    rank : int
    pieces : int
        LICQ bases (one-sided active sets) of the region.
    rho : float
        The largest spectral radius over the pieces' laws.
    rho_spread : float
        Largest minus smallest of those.
    verdict : str
        The worst piece's verdict.
    radius : float
        Chebyshev radius (normalised parameters).
    """

    rows: list[str]
    rank: int
    pieces: int
    rho: float
    rho_spread: float
    verdict: str
    radius: float


@dataclass(frozen=True, kw_only=True)
class Realizability:
    """Which one-sided active sets can occur: one critical-region LP each
    (:func:`realizable_sets`, within :func:`constrained_analysis`).

    Attributes
    ----------
    space, setpoint : str
        Parameter space and setpoint of the LPs (:data:`SPACES`).
    box : float
        The parameter box, in units of :attr:`units`.
    units : dict
        ``{"y": [...], "u": [...]}``: the unit of each output / input channel.
    parameter_box : str
        What the box bounds.
    one_sided_sets : int
        Full-rank one-sided sets of the enumeration.
    with_absent_bound : int
        Those with a row whose bound is infinite (they cannot be active).
    lp_budget : int
        LPs allowed (counted work, never time).
    status : {"done", "partial"}
        ``partial`` when the budget was reached or an LP failed (then ``reason``).
    checked, realizable : int
        Sets checked / found realizable.
    counts : dict
        Realizable sets by verdict.
    regions : int
        Realizable regions (a degenerate one once).
    degenerate : list of DegenerateSet
    failed : int
        LPs that failed.
    runtime_s : float
        Wall seconds of the LPs (a timing, not a result).
    criterion : str
    reason : str, optional
        Why ``partial``.
    worst : WorstSet, optional
        The worst realizable set (None when none is).
    sets : set of tuple, not in the JSON
        The realizable one-sided sets (row tuples).
    degenerate_verdicts : dict, not in the JSON
        Sorted tight rows of each degenerate region -> its verdict.
    """

    space: str
    setpoint: str
    box: float
    units: dict[str, list[float]]
    parameter_box: str
    one_sided_sets: int
    with_absent_bound: int
    lp_budget: int
    status: str
    checked: int
    realizable: int
    counts: dict[str, int]
    regions: int
    degenerate: list[DegenerateSet]
    failed: int
    runtime_s: float
    criterion: str
    reason: str | None = field(default=None, metadata=OMIT_NONE)
    worst: WorstSet | None = field(default=None, metadata=OMIT_NONE)
    sets: frozenset = field(default=frozenset(), metadata=PRIVATE)
    degenerate_verdicts: dict = field(default_factory=dict, metadata=PRIVATE)


@dataclass(frozen=True, kw_only=True)
class ConstrainedAnalysis:
    """Active-set stability of the MPC-QP (sec. 7.3): :func:`constrained_analysis`.

    Fields after ``law`` are present (not None) only as far as the analysis got: a
    ``"skipped"`` one has ``reason`` and ``verdict = None``.

    Attributes
    ----------
    unconstrained_rho : float
        Spectral radius of the unconstrained loop (eq. 4.6).
    unconstrained_verdict : str
    loop, law : str
        What is classified and how each law is derived.
    equations, rows, max_rows : int, optional
        Two-sided constraint equations, their one-sided rows, ``sum(M)``.
    equation_labels : list of str, optional
    candidate_subsets : int, optional
        Subsets of at most ``sum(M)`` equations.
    status : {"done", "skipped"}
    reason : str, optional
        Why skipped.
    subsets_two_sided, subsets_one_sided, full_rank_two_sided, full_rank_one_sided : int
        :class:`Enumeration` counts (``done`` only).
    counts, counts_one_sided, counts_x_only : dict, optional
        Structures by verdict: two-sided, one-sided, and on ``X`` alone.
    worst : WorstStructure, optional
    max_rho : float, optional
        ``worst.rho``.
    enumeration_runtime_s : float, optional
        Wall seconds up to the end of the enumeration (a timing).
    realizable : Realizability, optional
    verdict : str or None
        The worst verdict over the realizable sets (None: not decided).
    runtime_s : float
        Wall seconds (a timing).
    enumeration : Enumeration, not in the JSON
    """

    unconstrained_rho: float
    unconstrained_verdict: str
    loop: str = _LOOP
    law: str = _LAW
    equations: int | None = field(default=None, metadata=OMIT_NONE)
    rows: int | None = field(default=None, metadata=OMIT_NONE)
    max_rows: int | None = field(default=None, metadata=OMIT_NONE)
    equation_labels: list[str] | None = field(default=None, metadata=OMIT_NONE)
    candidate_subsets: int | None = field(default=None, metadata=OMIT_NONE)
    status: str
    reason: str | None = field(default=None, metadata=OMIT_NONE)
    subsets_two_sided: int | None = field(default=None, metadata=OMIT_NONE)
    subsets_one_sided: int | None = field(default=None, metadata=OMIT_NONE)
    full_rank_two_sided: int | None = field(default=None, metadata=OMIT_NONE)
    full_rank_one_sided: int | None = field(default=None, metadata=OMIT_NONE)
    counts: dict[str, int] | None = field(default=None, metadata=OMIT_NONE)
    counts_one_sided: dict[str, int] | None = field(default=None, metadata=OMIT_NONE)
    counts_x_only: dict[str, int] | None = field(default=None, metadata=OMIT_NONE)
    worst: WorstStructure | None = field(default=None, metadata=OMIT_NONE)
    max_rho: float | None = field(default=None, metadata=OMIT_NONE)
    enumeration_runtime_s: float | None = field(default=None, metadata=OMIT_NONE)
    realizable: Realizability | None = field(default=None, metadata=OMIT_NONE)
    verdict: str | None
    runtime_s: float
    enumeration: Enumeration | None = field(default=None, metadata=PRIVATE)


def constrained_analysis(
    ctrl: UnconstrainedMPC,
    problem: ParametricProblem,
    *,
    lp_budget: int,
    space: str = REGION_SPACE,
    setpoint: str = REGION_SETPOINT,
    box: float = REGION_BOX,
    enum_cost_limit: float = ENUM_COST_LIMIT,
    rows: ConstraintRows | None = None,
) -> ConstrainedAnalysis:
    """Active-set stability of the MPC-QP (sec. 7.3): enumeration and realizability.

    Every subset of at most ``sum(M)`` linearly independent two-sided constraint
    equations gives, when active, an affine law (the KKT system of the
    equality-constrained least-squares problem, eqs. 7.4-7.9) whose closed loop on
    ``[X; u(k-1)]`` is classified by its exact spectral radius
    (:func:`enumerate_active_sets`).  Whether a one-sided set can occur at all is decided
    by one critical-region LP per set (:func:`realizable_sets`) in the parameter space
    ``space`` (default: X controllable, u(k-1) free), constant setpoint, box ``box``.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        The ``[controller]`` design on the same model (supplies ``A``, ``Phi_p``
        and the weights; must equal the problem's ``A`` and ``Phi_p``).
    problem : MPCQP
        Supplies the hard rows (:func:`constraint_set`).
    lp_budget : int
        Number of critical-region LPs solved (the app passes
        :data:`workbench.analysis.regions.LP_BUDGET`): ``"partial"`` beyond.
    enum_cost_limit : float
        Estimated enumeration cost beyond which it is skipped (:data:`ENUM_COST_LIMIT`).
    rows : ConstraintRows, optional
        ``constraint_set(problem)`` when the caller has it.

    Returns
    -------
    ConstrainedAnalysis
    """
    t0 = time.perf_counter()
    pr = closed_loop_poles(ctrl.model, ctrl.K)
    out: dict[str, Any] = {"unconstrained_rho": pr.spectral_radius,
                           "unconstrained_verdict": pr.verdict}

    def skipped(reason: str) -> ConstrainedAnalysis:
        return ConstrainedAnalysis(**out, status="skipped", reason=reason, verdict=None,
                                   runtime_s=time.perf_counter() - t0)

    if ctrl.gamma_s > 0:
        return skipped("the active-set laws are derived without the steady-state weight "
                       "(gamma_s > 0 is not supported by the analysis)")
    # relative to the matrices' size (issue 19: a gain in other units scales A)
    a_tol = 1e-12 * max(float(np.max(np.abs(ctrl.A), initial=0.0)), np.finfo(float).tiny)
    p_tol = 1e-12 * max(float(np.max(np.abs(ctrl.Phi_p), initial=0.0)), np.finfo(float).tiny)
    if not (np.allclose(ctrl.A, problem.A, rtol=0, atol=a_tol)
            and np.allclose(ctrl.Phi_p, problem.Phi_p, rtol=0, atol=p_tol)):
        raise WorkbenchError("ctrl: dynamic matrix / free response differ from the problem's")
    rows = constraint_set(problem) if rows is None else rows
    if rows is None:
        return skipped("no finite bound in [constraints]")
    cons = rows.cons
    ne, nM = cons.n_equations, problem.nM
    out.update(equations=ne, rows=cons.n_rows, max_rows=nM,
               equation_labels=list(cons.labels))
    candidates = n_subsets_at_most(ne, min(nM, ne))
    cost = float(candidates) * float(problem.nx + problem.nu) ** 3
    out["candidate_subsets"] = candidates
    if cost > enum_cost_limit:
        return skipped(f"{candidates} candidate active structures (subsets of <= sum(M) = {nM} "
                       f"of {ne} constraint equations) on {problem.nx + problem.nu} states: "
                       f"estimated cost {cost:.2g} exceeds {enum_cost_limit:.2g}; the "
                       "enumeration is exponential in M (typical for MIMO designs)")
    with np.errstate(all="ignore"):
        en = enumerate_active_sets(ctrl, cons)
    out.update(
        subsets_two_sided=en.subsets_two_sided, subsets_one_sided=en.subsets_one_sided,
        full_rank_two_sided=en.full_rank_two_sided, full_rank_one_sided=en.full_rank_one_sided,
        counts=en.counts(), counts_one_sided=en.counts(one_sided=True),
        counts_x_only=en.counts(x_only=True),
    )
    if len(en.rho):
        k = int(np.argmax(en.rho))
        out["worst"] = WorstStructure(equations=[cons.labels[e] for e in en.equations[k]],
                                      rho=float(en.rho[k]), verdict=en.verdicts[k])
        out["max_rho"] = float(en.rho[k])
    out["enumeration_runtime_s"] = time.perf_counter() - t0
    real = _realizability(ctrl, rows, en, space=space, setpoint=setpoint, box=box,
                          lp_budget=lp_budget)
    if real.status == "done":
        v = worst_verdict(real.counts)
    elif real.status == "partial" and real.counts["unstable"]:
        v = "unstable"  # decided: an unstable realizable set was found
    else:
        v = None
    return ConstrainedAnalysis(**out, status="done", realizable=real, verdict=v,
                               runtime_s=time.perf_counter() - t0, enumeration=en)


def _realizability(ctrl: UnconstrainedMPC, rows: ConstraintRows, en: Enumeration, *,
                   space: str, setpoint: str, box: float, lp_budget: int) -> Realizability:
    cons = rows.cons
    if not (isinstance(lp_budget, int | np.integer) and lp_budget >= 0):
        raise WorkbenchError(f"lp_budget: expected a non-negative integer, got {lp_budget!r}")
    sets = one_sided_sets(en)
    possible = [(a, k) for a, k in sets if not any(rows.absent[r] for r in a)]
    units = parameter_units(ctrl, cons, rows.absent)
    nx, nu = ctrl.model.nx, ctrl.model.nu
    head: dict[str, Any] = {
        "space": space, "setpoint": setpoint, "box": box,
        "units": {"y": [float(units[blk.start]) for blk in ctrl.model.blocks],
                  "u": [float(v) for v in units[nx:nx + nu]]},
        "parameter_box": f"|X_i|, |Y_sp,i| <= {box:g} x (unit of its output), |u_l(k-1)| <= "
                         f"{box:g} x (unit of its input); unit = largest |bound| of the "
                         "channel (through the plant's gain where a channel has none)",
        "one_sided_sets": len(sets), "with_absent_bound": len(sets) - len(possible),
        "lp_budget": int(lp_budget),
    }
    t0 = time.perf_counter()
    todo = possible[:lp_budget]
    with np.errstate(all="ignore"):
        regions = realizable_sets(ctrl, cons, [a for a, _ in todo], space=space,
                                  setpoint=setpoint, box=box, absent=rows.absent)
    status = "done" if len(todo) == len(possible) else "partial"
    n_failed = sum(r.status == "failed" for r in regions)
    if n_failed:
        status = "partial"
    counts = {"stable": 0, "marginal": 0, "unstable": 0}
    realizable = []
    worst = None
    for reg, (a, k) in zip(regions, todo, strict=True):
        if not reg.realizable:
            continue
        realizable.append(a)
        v = en.verdicts[k]
        counts[v] += 1
        if worst is None or en.rho[k] > worst[1]:
            worst = (a, float(en.rho[k]), v)
    index = {a: k for a, k in todo}
    degenerate = []
    deg_regions = degenerate_regions(cons, regions)
    for d in deg_regions:
        rho = [float(en.rho[index[p]]) for p in d.pieces]
        degenerate.append(DegenerateSet(
            rows=row_labels(cons, d.rows), rank=d.rank, pieces=len(d.pieces), rho=max(rho),
            rho_spread=max(rho) - min(rho),
            verdict=en.verdicts[index[d.pieces[int(np.argmax(rho))]]], radius=d.radius))
    n_deg_pieces = sum(d.pieces for d in degenerate)
    runtime = time.perf_counter() - t0
    reason = None
    if len(todo) < len(possible):
        reason = (f"LP budget of {lp_budget} critical-region LPs reached: "
                  f"{len(regions)} of {len(possible)} one-sided sets checked")
    elif n_failed:
        reason = f"{n_failed} critical-region LPs failed (no valid point returned)"
    return Realizability(
        **head, status=status, checked=len(regions), realizable=len(realizable),
        counts=counts, regions=len(realizable) - n_deg_pieces + len(degenerate),
        degenerate=degenerate, failed=n_failed, runtime_s=runtime,
        criterion=f"full-dimensional critical region: Chebyshev radius > {REGION_RTOL:g} "
                  "in normalised parameters (weak inequalities; a region whose tight rows "
                  "are dependent counts once per LICQ basis, grouped under 'degenerate')",
        reason=reason,
        worst=(None if worst is None else
               WorstSet(rows=row_labels(cons, worst[0]), rho=worst[1], verdict=worst[2])),
        sets=frozenset(realizable),
        degenerate_verdicts={tuple(sorted(d.rows)): deg.verdict
                             for d, deg in zip(deg_regions, degenerate, strict=True)})
