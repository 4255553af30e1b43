"""Constraint softening with variable output weights (thesis sec. 7.5, eqs. 7.16-7.19).

Sec. 7.5.3 replaces hard output constraints by a state-dependent output weight:

    J = sum_j (gamma_j + psi_j) [y_sp(t+j) - y(t+j)]^2 (+ lam sum du^2)        (7.16)
    psi_j = F{y_b - y_m(t+j)}                                                  (7.18)

with ``y_m`` the model's free-response predictions.  For frozen weights the law
is the unconstrained state feedback of eq. 7.19,

    K_mpc(psi) = C^T [A^T (Gamma + Psi) A + lam I]^-1 A^T (Gamma + Psi) Phi_p,

computed here by the library's one unconstrained-gain routine
(:func:`workbench.design.mpc` with per-prediction weights
``gamma_y = gamma + psi``: a QR of the stacked weighted matrix, never the normal
equations written above).

The limit ``psi_j -> inf`` (remark 2 of sec. 7.5.4)
---------------------------------------------------
As ``psi_j -> inf`` on a set ``J`` of predictions (all of them at the same rate)
the minimiser of eq. 7.16 tends to the *hierarchical* least-squares solution:
first ``min ||e_J - A_J dU||`` over the rows in ``J``, then, among its minimisers,
the rest of eq. 7.16.  :func:`gain` computes this limit exactly (no large number
is plugged in): a column-pivoted QR of ``A_J^T`` splits the moves into the row
space of ``A_J`` and its null space, the first problem is solved on the row
space, the second (QR of the weighted remaining rows and ``sqrt(lam) I``
restricted to the null space) on the null space.  The difference
``K(psi) - K(inf)`` is ``O(1/psi)``.

Reading of remark 2 implemented here: eq. 7.16 penalises the *setpoint* error,
so the limit makes prediction ``j`` an equality ``y(k+j|k) = y_sp(k+j)`` (when
``A_J`` has full row rank, i.e. ``|J| <= M`` independent rows), not
``y(k+j|k) = y_b``.  Both readings have the same state feedback ``K`` (the
right-hand side of the equality depends on ``X`` through ``-Phi_p,j X`` either
way) and differ only in the setpoint / constant terms, so the stability results
below hold for both; :func:`workbench.analysis.constrained.kkt_law` with the
bound as an active constraint gives the other reading's law.  When ``A_J`` has
more rows than rank (``|J| > M``), the equalities cannot all hold: the limit is
the least-squares fit of the predictions in ``J`` (flag ``equality = False``).

Sufficient condition (sec. 7.5.4)
---------------------------------
The thesis: stability of ``Phi - theta K_mpc(psi = inf)`` for every single
``psi_j`` and every combination is sufficient for the variable-weight
controller, because "there would not be any stability problem for the
controller with low gain".  :func:`sufficient_condition` evaluates the exact
spectral radius (:func:`workbench.model.poles.closed_loop_poles`) for every
non-empty set ``J`` (``2^P - 1`` sets; the other predictions keep ``psi = 0``
unless told), and :func:`finite_sweep` tests the finite-psi claim: it searches
a grid of finite ``psi_j`` for an unstable frozen loop while both endpoints
``psi_j = 0`` and ``psi_j = inf`` are stable.  Note that even a positive result
concerns frozen gains only: with ``psi`` a function of the state the loop is
nonlinear (the thesis says so at the end of sec. 7.5.3).

Closed loop with state-dependent weights
----------------------------------------
:func:`simulate_softened` runs the nominal loop (the plant is the controller's
own dual model, optionally with an unmeasured output step) with
``psi(k) = F(distance of Phi_p X(k) to the bounds)`` (:class:`PsiSpec`) as one
CasADi function: one step (free response, weights, QR least-squares solve of
eq. 7.16, state update) unrolled by ``Function.mapaccum`` -- no Python call per
step.  The per-step solve is a modified Gram-Schmidt QR of the augmented matrix
``[W | w]`` (Bjorck's backward-stable least-squares variant) followed by a back
substitution.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.optimize

from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.base.signals import sequence
from workbench.base.spectra import DEFAULT_TOL, MARGINAL_TOL
from workbench.base.tol import PIVOT_RANK_RTOL
from workbench.design.matrices import first_move_selector
from workbench.design.mpc import UnconstrainedMPC, broadcast, unconstrained
from workbench.model.poles import closed_loop_poles

__all__ = [
    "RANK_TOL",
    "DEFAULT_GRID",
    "SoftenedGain",
    "NormCurve",
    "SetStability",
    "FiniteSweep",
    "SufficientCondition",
    "PsiSpec",
    "SoftenedRun",
    "gain",
    "gain_norm_curve",
    "finite_sweep",
    "sufficient_condition",
    "psi_function",
    "compile_softened",
    "simulate_softened",
]

RANK_TOL = PIVOT_RANK_RTOL
"""Re-export of :data:`workbench.base.tol.PIVOT_RANK_RTOL` for studies/ch7_softening.py
(use the tol name; this one goes when that caller is swapped)."""

DEFAULT_GRID = np.logspace(-3, 7, 81)
"""Default finite-psi grid (log-spaced, 8 points per decade)."""


# ----------------------------------------------------------------------------- input checks
def _check_ctrl(ctrl) -> UnconstrainedMPC:
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(
            f"ctrl: expected an UnconstrainedMPC (design.unconstrained), got {type(ctrl).__name__}"
        )
    if ctrl.gamma_s > 0:
        raise WorkbenchError("ctrl: softening (eq. 7.16) is implemented for gamma_s = 0 only")
    return ctrl


def _psi_vector(ctrl: UnconstrainedMPC, psi, name: str = "psi") -> np.ndarray:
    """Per-prediction psi (scalar, per output or per prediction); ``inf`` allowed."""
    nP = ctrl.A.shape[0]
    arr = broadcast(psi, nP, ctrl.P, name)
    if np.any(np.isnan(arr)) or np.any(arr < 0) or np.any(arr == -np.inf):
        raise WorkbenchError(f"{name}: weights must be >= 0 (inf allowed), got {psi!r}")
    return arr


def _predictions(ctrl: UnconstrainedMPC, j, name: str = "j") -> list[int]:
    """1-based prediction indices (positions in the stacked prediction vector)."""
    nP = ctrl.A.shape[0]
    if j is None:
        return list(range(1, nP + 1))
    vals = [j] if isinstance(j, int | np.integer) else list(j)
    out = []
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 1 <= v <= nP:
            raise WorkbenchError(f"{name}: expected prediction indices 1..{nP}, got {j!r}")
        out.append(int(v))
    if not out:
        raise WorkbenchError(f"{name}: expected at least one prediction index")
    return out


def _grid(psi_grid, name: str = "psi_grid") -> np.ndarray:
    try:
        g = np.atleast_1d(np.asarray(psi_grid, dtype=float)).ravel()
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"{name}: expected a list of numbers, got {psi_grid!r}") from exc
    if g.size == 0 or not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise WorkbenchError(f"{name}: expected finite values > 0, got {psi_grid!r}")
    if np.any(np.diff(g) <= 0):
        raise WorkbenchError(f"{name}: values must be strictly increasing")
    return g


# ----------------------------------------------------------------------------- gain (7.19)
@dataclass(frozen=True, eq=False)
class SoftenedGain:
    """The frozen-weight law of eq. 7.19 (or its ``psi -> inf`` limit).

    ``dU = T (Y_sp - Phi_p X)``, ``du(k) = -K X + R Y_sp``.

    Attributes
    ----------
    psi : ndarray, shape (nP,)
        Variable weights per prediction (``inf`` marks the limit).
    T : ndarray, shape (nM, nP)
        Whole move vector as a map of the prediction error ``e = Y_sp - Phi_p X``.
    K : ndarray, shape (nu, nx)
        ``K_mpc = C^T T Phi_p``.
    R : ndarray, shape (nu, nP)
        Setpoint gain ``C^T T``.
    infinite : tuple of int
        0-based predictions with ``psi = inf`` (the set ``J``).
    rank : int
        Rank of ``A_J`` (0 when ``J`` is empty).
    equality : bool
        ``rank == |J|``: every ``y(k+j|k) = y_sp`` (``j`` in ``J``) holds exactly; ``False``
        for over-determined sets, where the limit is the least-squares fit on ``J``.
    pivot_ratio : float
        Smallest kept pivot of the QR factors of the limit over the largest one (the
        distance of the rank decision from :data:`~workbench.base.tol.PIVOT_RANK_RTOL`;
        ``1.0`` when unused).
    Phi_p : ndarray, shape (nP, nx)
        Free-response selector of the design (``y_m = Phi_p X``).
    """

    psi: np.ndarray
    T: np.ndarray
    K: np.ndarray
    R: np.ndarray
    infinite: tuple[int, ...]
    rank: int
    equality: bool
    pivot_ratio: float
    Phi_p: np.ndarray

    @property
    def norm(self) -> float:
        """``||K_mpc||_2`` (spectral norm; the Euclidean norm of the row for SISO)."""
        return float(np.linalg.norm(self.K, 2))

    def moves(self, X, Ysp) -> np.ndarray:
        """The whole move vector ``dU`` for a state ``X`` and setpoint trajectory ``Y_sp``."""
        return self.T @ (np.asarray(Ysp, float) - self.Phi_p @ np.asarray(X, float))


def _qr_pinv(W: np.ndarray, rank_tol: float) -> tuple[np.ndarray, float]:
    """``W^+`` of a full-column-rank ``W`` by a thin QR (no normal equations)."""
    if W.shape[1] == 0:
        return np.zeros((0, W.shape[0])), 1.0
    Q, R = np.linalg.qr(W, mode="reduced")
    d = np.abs(np.diag(R))
    ratio = float(d.min() / d.max()) if d.max() > 0 else 0.0
    if d.size < W.shape[1] or ratio <= rank_tol:
        raise WorkbenchError(
            "psi: the psi -> inf limit is not unique -- the remaining (finite-weight) problem is "
            f"rank deficient (pivot ratio {ratio:.2e} <= {rank_tol:.1e}); give lam > 0 or "
            "positive weights on the other predictions"
        )
    return scipy.linalg.solve_triangular(R, Q.T), ratio


def _limit_T(ctrl: UnconstrainedMPC, psi: np.ndarray, J: np.ndarray, rank_tol: float):
    """Exact ``psi_J -> inf`` limit of the move map (hierarchical least squares)."""
    A = ctrl.A
    nP, nM = A.shape
    I = np.setdiff1d(np.arange(nP), J)
    AJ = A[J]
    # Row space / null space of A_J: A_J^T Pi = Q R (column pivoting).
    Q, R, _ = scipy.linalg.qr(AJ.T, mode="full", pivoting=True)
    d = np.abs(np.diag(R))
    if d.size == 0 or d[0] == 0.0:
        raise WorkbenchError(f"psi: the rows {tuple(int(j) + 1 for j in J)} of A are all zero")
    r = int(np.count_nonzero(d > rank_tol * d[0]))
    ratio1 = float(d[r - 1] / d[0])
    Q1, Q2 = Q[:, :r], Q[:, r:]
    # Upper level: y = (A_J Q1)^+ e_J  (A_J Q1 has full column rank r).
    By, ratio2 = _qr_pinv(AJ @ Q1, rank_tol)
    Ymap = np.zeros((r, nP))
    Ymap[:, J] = By
    T = Q1 @ Ymap
    ratio3 = 1.0
    if Q2.shape[1]:
        # Lower level, on the null space: min ||sqrt(w_I)(e_I - A_I (Q1 y + Q2 z))||^2
        #                                     + ||sqrt(lam) (Q1 y + Q2 z)||^2.
        w = ctrl.gamma_y[I] + psi[I]
        sw = np.sqrt(w)
        sl = np.sqrt(ctrl.lam)
        EI = np.eye(nP)[I]
        W2 = np.vstack([sw[:, None] * (A[I] @ Q2), sl[:, None] * Q2])
        rhs = np.vstack([sw[:, None] * (EI - A[I] @ T), -sl[:, None] * T])
        W2inv, ratio3 = _qr_pinv(W2, rank_tol)
        T = T + Q2 @ (W2inv @ rhs)
    return T, r, min(ratio1, ratio2, ratio3)


def gain(ctrl: UnconstrainedMPC, psi, *, rank_tol: float = PIVOT_RANK_RTOL) -> SoftenedGain:
    """``K_mpc`` of eq. 7.19 for per-prediction variable weights ``psi`` in ``[0, inf]``.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        The base design (``gamma_y`` = the standard weights ``gamma_j``, ``lam``, ``P``,
        ``M``); ``gamma_s`` must be 0.
    psi : float or sequence
        ``psi_j`` per prediction (scalar, one per output or one per prediction, in the
        order of the stacked prediction vector).  ``inf`` entries are taken in the exact
        limit (all infinite entries growing at the same rate, see the module docstring).
    rank_tol : float
        Relative pivot tolerance of the limit's QR factors
        (:data:`~workbench.base.tol.PIVOT_RANK_RTOL`).

    Returns
    -------
    SoftenedGain
        For finite ``psi``: the design of :func:`workbench.design.mpc` with
        ``gamma_y = gamma + psi`` (same ``solve`` / ``rcond``).  Otherwise the exact limit.

    Raises
    ------
    WorkbenchError
        Bad ``ctrl``/``psi``, or a limit that is not unique (rank-deficient remaining
        problem, e.g. ``lam = 0`` with zero weights elsewhere).
    """
    ctrl = _check_ctrl(ctrl)
    if not (np.isfinite(rank_tol) and 0 < rank_tol < 1):
        raise WorkbenchError(f"rank_tol: expected a number in (0, 1), got {rank_tol!r}")
    p = _psi_vector(ctrl, psi)
    J = np.flatnonzero(np.isinf(p))
    C = first_move_selector(ctrl.M, ctrl.model.nu)
    if J.size == 0:
        d = unconstrained(ctrl.model, list(ctrl.P), list(ctrl.M), ctrl.lam,
                          gamma_y=ctrl.gamma_y + p, solve=ctrl.solve, rcond=ctrl.rcond)
        T, rank, eq, ratio = d.A_star, 0, True, 1.0
        K, R = d.K, d.R
    else:
        T, rank, ratio = _limit_T(ctrl, p, J, rank_tol)
        eq = rank == J.size
        K, R = C @ T @ ctrl.Phi_p, C @ T
    return SoftenedGain(psi=p, T=T, K=K, R=R, infinite=tuple(int(j) for j in J), rank=rank,
                        equality=bool(eq), pivot_ratio=float(ratio), Phi_p=ctrl.Phi_p)


def _single(ctrl: UnconstrainedMPC, j: int, value: float, psi_rest) -> np.ndarray:
    p = _psi_vector(ctrl, psi_rest, "psi_rest").copy()
    p[j - 1] = value
    return p


# ----------------------------------------------------------------------------- Fig. 7.3
@dataclass(frozen=True)
class NormCurve:
    """``||K_mpc(psi_j)||_2`` against ``psi_j`` per prediction (Fig. 7.3).

    Attributes
    ----------
    predictions : tuple of int
        1-based prediction indices ``j``.
    psi : ndarray, shape (ngrid,)
    norms : ndarray, shape (len(predictions), ngrid)
    limit : ndarray, shape (len(predictions),)
        ``||K_mpc||_2`` for ``psi_j = inf``.
    base : float
        ``||K_mpc||_2`` at ``psi = psi_rest`` everywhere (``psi_j = 0``).
    """

    predictions: tuple[int, ...]
    psi: np.ndarray
    norms: np.ndarray
    limit: np.ndarray
    base: float

    def monotone(self, rtol: float = 1e-9) -> np.ndarray:
        """Per prediction: the norm never decreases along the grid (from ``base``, to
        ``limit``) by more than ``rtol`` relative."""
        full = np.column_stack([np.full(len(self.predictions), self.base), self.norms,
                                self.limit])
        drops = np.diff(full, axis=1) < -rtol * np.abs(full[:, :-1])
        return ~np.any(drops, axis=1)

    def largest_drop(self) -> np.ndarray:
        """Per prediction: the largest relative decrease between neighbouring points."""
        full = np.column_stack([np.full(len(self.predictions), self.base), self.norms,
                                self.limit])
        rel = -np.diff(full, axis=1) / np.abs(full[:, :-1])
        return np.maximum(rel.max(axis=1), 0.0)


def gain_norm_curve(
    ctrl: UnconstrainedMPC,
    psi_grid=DEFAULT_GRID,
    j: int | Sequence[int] | None = None,
    *,
    psi_rest: float | Sequence[float] = 0.0,
) -> NormCurve:
    """``||K_mpc||_2`` of eq. 7.19 as ``psi_j`` grows, one prediction at a time (Fig. 7.3).

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Base design (standard weights ``gamma``).
    psi_grid : sequence of float
        Strictly increasing finite ``psi_j > 0``.
    j : int or sequence of int, optional
        1-based predictions (default: all).
    psi_rest : float or sequence
        ``psi`` of the other predictions (default 0).

    Returns
    -------
    NormCurve
    """
    ctrl = _check_ctrl(ctrl)
    g = _grid(psi_grid)
    js = _predictions(ctrl, j)
    base_psi = _psi_vector(ctrl, psi_rest, "psi_rest")
    if np.any(np.isinf(base_psi)):
        raise WorkbenchError("psi_rest: must be finite")
    norms = np.array([[gain(ctrl, _single(ctrl, jj, v, psi_rest)).norm for v in g] for jj in js])
    limit = np.array([gain(ctrl, _single(ctrl, jj, np.inf, psi_rest)).norm for jj in js])
    return NormCurve(tuple(js), g, norms, limit, gain(ctrl, base_psi).norm)


# ----------------------------------------------------------------------------- sec. 7.5.4
@dataclass(frozen=True)
class SetStability:
    """Frozen loop ``Phi - theta K_mpc(psi_J = inf)`` for one set ``J``.

    Attributes
    ----------
    predictions : tuple of int
        1-based predictions in ``J``.
    rho : float
        Exact spectral radius.
    verdict : str
    norm : float
        ``||K_mpc||_2``.
    equality : bool
        See :class:`SoftenedGain`.
    pivot_ratio : float
        See :class:`SoftenedGain` (how far the limit is from degenerate).
    """

    predictions: tuple[int, ...]
    rho: float
    verdict: str
    norm: float
    equality: bool
    pivot_ratio: float


@dataclass(frozen=True)
class FiniteSweep:
    """Finite-psi test of the claim "stable at psi = inf => stable for every finite psi".

    Each tested set ``J`` of predictions gets ``psi_j = t`` for ``j`` in ``J`` (the others
    keep ``psi_rest``), ``t`` on a finite grid; its endpoints are ``t = 0`` and the
    ``t = inf`` limit of :func:`gain`.

    Attributes
    ----------
    sets : tuple of tuple of int
        1-based predictions of each tested set (singles ``(j,)`` by default).
    psi : ndarray, shape (ngrid,)
        The grid of ``t``.
    rho : ndarray, shape (len(sets), ngrid)
        Exact spectral radius at every finite grid value.
    rho0, rho_inf : ndarray, shape (len(sets),)
        Endpoints ``t = 0`` (i.e. ``psi_rest``) and ``t = inf``.
    counterexamples : list of dict
        Per set whose two endpoints are stable but some finite grid value is not:
        ``{"set", "psi", "rho", "rho0", "rho_inf", "unstable_grid", "n_unstable"}`` with
        ``psi`` / ``rho`` at the largest unstable ``rho`` (refined between the neighbouring
        grid points when asked), ``unstable_grid`` the first and last unstable grid values
        and ``n_unstable`` their count.
    tested : int
        Sets with both endpoints stable (the claim's hypothesis holds).
    """

    sets: tuple[tuple[int, ...], ...]
    psi: np.ndarray
    rho: np.ndarray
    rho0: np.ndarray
    rho_inf: np.ndarray
    counterexamples: list
    tested: int
    marginal_tol: float = MARGINAL_TOL

    @property
    def claim(self) -> str:
        """``"fails"`` (a counterexample), ``"holds-on-grid"`` or ``"vacuous"`` (no
        set has both endpoints stable)."""
        if self.counterexamples:
            return "fails"
        return "holds-on-grid" if self.tested else "vacuous"

    @property
    def rho_monotone(self) -> np.ndarray:
        """Per set: rho is non-decreasing from ``t = 0`` to ``t = inf`` on the grid
        (the thesis's picture: psi = inf is the worst case)."""
        full = np.column_stack([self.rho0, self.rho, self.rho_inf])
        return ~np.any(np.diff(full, axis=1) < -1e-9, axis=1)

    @property
    def inf_is_worst(self) -> np.ndarray:
        """Per set: ``rho(inf) >= max rho`` over the finite grid and ``t = 0``."""
        return self.rho_inf >= np.maximum(self.rho.max(axis=1), self.rho0) - 1e-12


def _rho(ctrl, K, tol, marginal_tol) -> tuple[float, str]:
    pr = closed_loop_poles(ctrl.model, K, tol=tol, marginal_tol=marginal_tol)
    return pr.spectral_radius, pr.verdict


def _sets(ctrl: UnconstrainedMPC, j, sets) -> list[tuple[int, ...]]:
    if sets is None:
        return [(jj,) for jj in _predictions(ctrl, j)]
    try:
        out = [tuple(_predictions(ctrl, list(S), "sets")) for S in sets]
    except TypeError as exc:
        raise WorkbenchError(f"sets: expected a list of sets of predictions, got {sets!r}") from exc
    if not out or any(len(set(S)) != len(S) for S in out):
        raise WorkbenchError(f"sets: expected non-empty sets without repeats, got {sets!r}")
    return out


def finite_sweep(
    ctrl: UnconstrainedMPC,
    psi_grid=DEFAULT_GRID,
    j: int | Sequence[int] | None = None,
    *,
    sets: Sequence[Sequence[int]] | None = None,
    psi_rest: float | Sequence[float] = 0.0,
    refine: bool = True,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> FiniteSweep:
    """Search finite ``psi`` for an unstable frozen loop with stable endpoints (sec. 7.5.4).

    Parameters
    ----------
    ctrl : UnconstrainedMPC
    psi_grid : sequence of float
        Finite values of ``psi_j`` to test (strictly increasing, > 0).
    j : int or sequence of int, optional
        1-based predictions tested one at a time (default all).
    sets : sequence of sequences of int, optional
        Instead of ``j``: sets of 1-based predictions whose ``psi`` grow together.
    psi_rest : float or sequence
        ``psi`` of the other predictions (finite).
    refine : bool
        Maximise ``rho`` of each counterexample over ``log10 psi`` between the grid
        neighbours of its worst grid point (bounded scalar search, ``xatol = 1e-6``).
    tol, marginal_tol : float
        Krylov and marginal tolerances of :func:`closed_loop_poles`.

    Returns
    -------
    FiniteSweep
    """
    ctrl = _check_ctrl(ctrl)
    g = _grid(psi_grid)
    Js = _sets(ctrl, j, sets)
    base = _psi_vector(ctrl, psi_rest, "psi_rest")
    if np.any(np.isinf(base)):
        raise WorkbenchError("psi_rest: must be finite")
    rho = np.zeros((len(Js), g.size))
    rinf = np.zeros(len(Js))
    r0, v0 = _rho(ctrl, gain(ctrl, base).K, tol, marginal_tol)
    cex, tested = [], 0

    def at(J, value):
        p = base.copy()
        p[[i - 1 for i in J]] = value
        return _rho(ctrl, gain(ctrl, p).K, tol, marginal_tol)

    for a, J in enumerate(Js):
        rinf[a], vinf = at(J, np.inf)
        verd = []
        for b, v in enumerate(g):
            rho[a, b], vb = at(J, v)
            verd.append(vb)
        if v0 == "stable" and vinf == "stable":
            tested += 1
            bad = [b for b, vb in enumerate(verd) if vb != "stable"]
            if bad:
                b = max(bad, key=lambda i: rho[a, i])
                item = {"set": J, "psi": float(g[b]), "rho": float(rho[a, b]),
                        "rho0": float(r0), "rho_inf": float(rinf[a]),
                        "unstable_grid": (float(g[bad[0]]), float(g[bad[-1]])),
                        "n_unstable": len(bad)}
                if refine:
                    lo, hi = np.log10(g[max(b - 1, 0)]), np.log10(g[min(b + 1, g.size - 1)])
                    res = scipy.optimize.minimize_scalar(
                        lambda s, J=J: -at(J, 10.0**s)[0], bounds=(lo, hi), method="bounded",
                        options={"xatol": 1e-6})
                    if -res.fun > item["rho"]:
                        item["psi"], item["rho"] = float(10.0**res.x), float(-res.fun)
                cex.append(item)
    return FiniteSweep(tuple(Js), g, rho, np.full(len(Js), r0), rinf, cex, tested, marginal_tol)


@dataclass(frozen=True)
class SufficientCondition:
    """The sufficient condition of sec. 7.5.4 evaluated set by set.

    Attributes
    ----------
    single : tuple of SetStability
        ``J = {j}`` for every prediction (the thesis's SISO reading: one active output
        constraint at a time).
    sets : tuple of SetStability
        Every non-empty ``J`` (``2^nP - 1``), by size then lexicographically.
    unconstrained_rho : float
        Exact spectral radius at ``psi = psi_rest`` (no limit).
    sweep : FiniteSweep or None
        The finite-psi test (:func:`finite_sweep`), when a grid was given.
    """

    single: tuple[SetStability, ...]
    sets: tuple[SetStability, ...]
    unconstrained_rho: float
    sweep: FiniteSweep | None

    @staticmethod
    def _counts(rows) -> dict[str, int]:
        out = dict.fromkeys(("stable", "marginal", "unstable"), 0)
        for r in rows:
            out[r.verdict] += 1
        return out

    @property
    def counts_single(self) -> dict[str, int]:
        """Verdict counts over the single predictions."""
        return self._counts(self.single)

    @property
    def counts_all(self) -> dict[str, int]:
        """Verdict counts over every combination."""
        return self._counts(self.sets)

    @property
    def satisfied_single(self) -> bool:
        """All single-prediction limits are stable."""
        return all(r.verdict == "stable" for r in self.single)

    @property
    def satisfied(self) -> bool:
        """All limits (singles and combinations) are stable: the condition holds."""
        return all(r.verdict == "stable" for r in self.sets)


def sufficient_condition(
    ctrl: UnconstrainedMPC,
    *,
    combinations: bool = True,
    psi_rest: float | Sequence[float] = 0.0,
    psi_grid=DEFAULT_GRID,
    max_sets: int = 2**16,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> SufficientCondition:
    """Exact stability of ``Phi - theta K_mpc(psi = inf)`` on every set of predictions.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
    combinations : bool
        Also every combination ``J`` (``2^nP - 1`` sets); otherwise singles only.
    psi_rest : float or sequence
        Finite ``psi`` of the predictions outside ``J`` (default 0: the standard weights).
    psi_grid : sequence of float or None
        Grid of :func:`finite_sweep` (per prediction); ``None`` skips the sweep.
    max_sets : int
        Refuse more than this many combinations (``2^nP - 1`` grows fast).
    tol, marginal_tol : float
        Tolerances of :func:`closed_loop_poles`.

    Returns
    -------
    SufficientCondition
    """
    ctrl = _check_ctrl(ctrl)
    nP = ctrl.A.shape[0]
    base = _psi_vector(ctrl, psi_rest, "psi_rest")
    if np.any(np.isinf(base)):
        raise WorkbenchError("psi_rest: must be finite")
    max_sets = checks.integer(max_sets, "max_sets", 1)
    if combinations and 2**nP - 1 > max_sets:
        raise WorkbenchError(
            f"max_sets: {2**nP - 1} combinations of {nP} predictions exceed max_sets = {max_sets}"
        )
    cache: dict[tuple[int, ...], SetStability] = {}

    def one(J: tuple[int, ...]) -> SetStability:
        if J not in cache:
            p = base.copy()
            p[list(J)] = np.inf
            g = gain(ctrl, p)
            r, v = _rho(ctrl, g.K, tol, marginal_tol)
            cache[J] = SetStability(tuple(i + 1 for i in J), r, v, g.norm, g.equality,
                                    g.pivot_ratio)
        return cache[J]

    single = tuple(one((i,)) for i in range(nP))
    if combinations:
        sets = tuple(one(J) for s in range(1, nP + 1)
                     for J in itertools.combinations(range(nP), s))
    else:
        sets = single
    r0, _ = _rho(ctrl, gain(ctrl, base).K, tol, marginal_tol)
    sweep = None
    if psi_grid is not None:
        sweep = finite_sweep(ctrl, psi_grid, psi_rest=psi_rest, tol=tol,
                             marginal_tol=marginal_tol)
    return SufficientCondition(single, sets, r0, sweep)


# ----------------------------------------------------------------------------- eq. 7.18
@dataclass(frozen=True)
class PsiSpec:
    """The weighting function ``F`` of eq. 7.18 and the output bounds it refers to.

    ``psi_j = F(d_j) = c * max(0, 1 / max(d_j, eps) - 1 / d0)`` with ``d_j`` the distance of
    the free-response prediction ``y_m(k+j|k)`` to the nearer bound,
    ``d_j = min(y_hi - y_m, y_m - y_lo)`` (negative beyond a bound).  ``F`` is continuous,
    zero for ``d >= d0`` (far from the bounds), grows like ``c / d`` near them and is
    clipped at ``psi_max = c (1/eps - 1/d0)`` at / beyond a bound (the thesis's
    ``psi -> inf`` when the constraint is active, made finite for simulation).

    Attributes
    ----------
    y_hi, y_lo : float, sequence or None
        Output bounds ``y_b`` (scalar, per output or per prediction); at least one.
    c : float
        Scale (> 0), in weight times output units.
    d0 : float
        Activation distance (> eps; ``inf``: ``F = c / d`` everywhere).
    eps : float
        Distance floor (> 0), in output units.
    """

    y_hi: float | Sequence[float] | None = None
    y_lo: float | Sequence[float] | None = None
    c: float = 1.0
    d0: float = math.inf
    eps: float = 1e-3

    def __post_init__(self) -> None:
        if self.y_hi is None and self.y_lo is None:
            raise WorkbenchError("y_hi, y_lo: give at least one output bound")
        for name in ("c", "eps"):
            v = getattr(self, name)
            checks.real(v, name, lo=0.0, open_lo=True)
        if isinstance(self.d0, bool) or not isinstance(self.d0, int | float) or not (
                self.d0 > self.eps):
            raise WorkbenchError(f"d0: expected a number > eps = {self.eps}, got {self.d0!r}")

    @property
    def psi_max(self) -> float:
        """Largest weight, reached at distance ``<= eps``."""
        return self.c * (1.0 / self.eps - 1.0 / self.d0)

    def F(self, d, fmax=np.fmax):
        """``F(d)`` elementwise (``fmax``: ``numpy.fmax`` or ``casadi.fmax``)."""
        return self.c * fmax(0.0, 1.0 / fmax(d, self.eps) - 1.0 / self.d0)

    def bounds(self, ctrl: UnconstrainedMPC) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Per-prediction ``(y_hi, y_lo)`` (``None`` for an absent side)."""
        nP = ctrl.A.shape[0]
        hi = None if self.y_hi is None else broadcast(self.y_hi, nP, ctrl.P, "y_hi")
        lo = None if self.y_lo is None else broadcast(self.y_lo, nP, ctrl.P, "y_lo")
        for name, b in (("y_hi", hi), ("y_lo", lo)):
            if b is not None and not np.all(np.isfinite(b)):
                raise WorkbenchError(f"{name}: bounds must be finite")
        if hi is not None and lo is not None and np.any(lo >= hi):
            raise WorkbenchError("y_lo, y_hi: expected y_lo < y_hi at every prediction")
        return hi, lo

    def distance(self, ctrl: UnconstrainedMPC, ym, fmin=np.fmin):
        """``d_j`` of :class:`PsiSpec` for free-response predictions ``ym``."""
        hi, lo = self.bounds(ctrl)
        d = None
        if hi is not None:
            d = hi - ym
        if lo is not None:
            d = ym - lo if d is None else fmin(d, ym - lo)
        return d


def psi_function(ctrl: UnconstrainedMPC, X, spec: PsiSpec) -> np.ndarray:
    """Variable weights of eq. 7.18, ``psi_j = F{y_b - y_m(k+j|k)}``.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Supplies ``Phi_p`` (the free response ``y_m = Phi_p X``, eq. 4.1).
    X : array_like, shape (nx,)
        Dual-model state at ``k``.
    spec : PsiSpec
        ``F`` and the bounds.

    Returns
    -------
    ndarray, shape (nP,)
        ``psi_j`` in ``[0, spec.psi_max]``.
    """
    ctrl = _check_ctrl(ctrl)
    if not isinstance(spec, PsiSpec):
        raise WorkbenchError(f"spec: expected a PsiSpec, got {type(spec).__name__}")
    X = np.asarray(X, dtype=float).ravel()
    if X.shape != (ctrl.model.nx,) or not np.all(np.isfinite(X)):
        raise WorkbenchError(f"X: expected {ctrl.model.nx} finite values, got shape {X.shape}")
    return spec.F(spec.distance(ctrl, ctrl.Phi_p @ X))


# ----------------------------------------------------------------------------- simulation
@dataclass(frozen=True)
class SoftenedRun:
    """Nominal closed loop with state-dependent weights, one row per sample ``k``.

    Attributes
    ----------
    t : ndarray (steps,)
    y, ysp, d : ndarray (steps, ny)
        Output ``H X(k)``, setpoint, unmeasured output step.
    v : ndarray (steps, nu)
        Unmeasured load (input) step.
    u, du : ndarray (steps, nu)
    psi : ndarray (steps, nP)
        Weights used at ``k`` (eq. 7.18).
    ym : ndarray (steps, nP)
        Free-response predictions ``Phi_p X(k)`` the weights were computed from.
    X : ndarray (steps, nx)
        State at ``k`` (after the disturbance step, before the move).
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    du: np.ndarray
    psi: np.ndarray
    ym: np.ndarray
    X: np.ndarray
    ysp: np.ndarray
    d: np.ndarray
    v: np.ndarray


def _disturbance_map(ctrl: UnconstrainedMPC) -> np.ndarray:
    """``E`` (nx x ny): an output step ``d_j`` shifts every state of output ``j``'s block."""
    m = ctrl.model
    E = np.zeros((m.nx, m.ny))
    for j, b in enumerate(m.blocks):
        E[b, j] = 1.0
    return E


def _ls_qr(W, w):
    """``argmin ||W x - w||`` in CasADi: MGS QR of ``[W | w]`` (Bjorck), back substitution."""
    n = W.shape[1]
    _, Ra = ca.qr(ca.horzcat(W, w))
    R, z = Ra[:n, :n], Ra[:n, n]
    x = [None] * n
    for i in range(n - 1, -1, -1):
        s = z[i]
        for k in range(i + 1, n):
            s = s - R[i, k] * x[k]
        x[i] = s / R[i, i]
    return ca.vertcat(*x)


def compile_softened(ctrl: UnconstrainedMPC, spec: PsiSpec | None, steps: int) -> ca.Function:
    """The softened closed loop as one CasADi function (``mapaccum`` over ``steps``).

    One step maps ``(z, p) -> (z_next, out)`` with ``z = [X; u(k-1)]``,
    ``p = [y_sp(k); Delta d(k); Delta v(k)]`` and ``out = [y; u; du; psi; y_m; X]``:
    ``X <- X + E Delta d``; ``y_m = Phi_p X``; ``psi = F(d(y_m))`` (eq. 7.18);
    ``dU = argmin ||sqrt(gamma + psi) (Y_sp - y_m - A dU)||^2 + ||sqrt(lam) dU||^2``
    (eq. 7.16, QR solve); ``X(k+1) = Phi X + theta (du(k) + Delta v(k))``.

    ``spec = None``: no softening (``psi = 0``, the unconstrained loop).

    Returns
    -------
    casadi.Function
        ``F(z0, [p_0 .. p_{steps-1}]) -> (z_1 .. z_steps, out_0 .. out_{steps-1})``.
    """
    ctrl = _check_ctrl(ctrl)
    if spec is not None and not isinstance(spec, PsiSpec):
        raise WorkbenchError(f"spec: expected a PsiSpec or None, got {type(spec).__name__}")
    steps = checks.integer(steps, "steps", 1)
    m = ctrl.model
    nx, nu, ny = m.nx, m.nu, m.ny
    A = ctrl.A
    nP, nM = A.shape
    Rep = np.zeros((nP, ny))
    r = 0
    for j, Pj in enumerate(ctrl.P):
        Rep[r:r + Pj, j] = 1.0
        r += Pj
    C = first_move_selector(ctrl.M, nu)
    E = _disturbance_map(ctrl)
    lam_rows = np.flatnonzero(ctrl.lam > 0)
    if spec is not None:
        spec.bounds(ctrl)  # validate against the horizons now

    z = ca.SX.sym("z", nx + nu)
    p = ca.SX.sym("p", 2 * ny + nu)
    X = z[:nx] + ca.mtimes(ca.DM(E), p[ny:2 * ny])
    dv = p[2 * ny:]
    u_prev = z[nx:]
    ym = ca.mtimes(ca.DM(ctrl.Phi_p), X)
    if spec is None:
        psi = ca.SX.zeros(nP)
    else:
        psi = spec.F(spec.distance(ctrl, ym, fmin=ca.fmin), fmax=ca.fmax)
    sw = ca.sqrt(ca.DM(ctrl.gamma_y) + psi)
    e = ca.mtimes(ca.DM(Rep), p[:ny]) - ym
    W = ca.mtimes(ca.diag(sw), ca.DM(A))
    w = sw * e
    if lam_rows.size:
        L = np.zeros((lam_rows.size, nM))
        L[np.arange(lam_rows.size), lam_rows] = np.sqrt(ctrl.lam[lam_rows])
        W = ca.vertcat(W, ca.DM(L))
        w = ca.vertcat(w, ca.DM.zeros(lam_rows.size))
    dU = _ls_qr(W, w)
    du = ca.mtimes(ca.DM(C), dU)
    u = u_prev + du
    y = ca.mtimes(ca.DM(m.H), X)
    X_next = ca.mtimes(ca.DM(m.Phi), X) + ca.mtimes(ca.DM(m.theta), du + dv)
    out = ca.vertcat(y, u, du, psi, ym, X)
    step = ca.Function("softened_step", [z, p], [ca.vertcat(X_next, u), out])
    return step.mapaccum("softened_loop", int(steps))


def simulate_softened(
    ctrl: UnconstrainedMPC,
    spec: PsiSpec | None,
    steps: int,
    *,
    setpoint=1.0,
    disturbance=0.0,
    load=0.0,
    X0=None,
    u0=0.0,
) -> SoftenedRun:
    """Nominal closed loop of eqs. 7.16 / 7.18 with state-dependent weights (one CasADi call).

    Timing per sample ``k``: the unmeasured output step ``d(k)`` enters
    (``X <- X + E (d(k) - d(k-1))``, ``d(-1) = 0``); ``y(k) = H X``; ``psi(k)`` from the
    free response ``Phi_p X`` (eq. 7.18); the move of eq. 7.16 with weights
    ``gamma + psi(k)``; ``u(k) = u(k-1) + du(k)``;
    ``X(k+1) = Phi X + theta (du(k) + v(k) - v(k-1))`` with ``v`` an unmeasured load on
    the input (``v(-1) = 0``; the state, i.e. the free response, is known exactly).

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Base design (its ``gamma_y`` and ``lam``).
    spec : PsiSpec or None
        ``F`` and the bounds; ``None``: ``psi = 0`` (the unconstrained loop, for reference).
    steps : int
        Number of samples.
    setpoint, disturbance : float, list per step or array (steps, ny)
        ``y_sp(k)`` (held over the horizon) and the output step ``d(k)``.
    load : float, list per step or array (steps, nu)
        Unmeasured input (load) step ``v(k)``.
    X0 : array_like, optional
        Initial state (default rest, zeros).
    u0 : float or sequence
        ``u(-1)`` per input.

    Returns
    -------
    SoftenedRun
    """
    ctrl = _check_ctrl(ctrl)
    fn = compile_softened(ctrl, spec, steps)
    m = ctrl.model
    nx, nu, ny = m.nx, m.nu, m.ny
    nP = ctrl.A.shape[0]
    ysp = sequence(setpoint, steps, ny, "setpoint")
    d = sequence(disturbance, steps, ny, "disturbance")
    v = sequence(load, steps, nu, "load")
    dd = np.diff(np.vstack([np.zeros((1, ny)), d]), axis=0)
    dv = np.diff(np.vstack([np.zeros((1, nu)), v]), axis=0)
    x0 = np.zeros(nx) if X0 is None else np.asarray(X0, dtype=float).ravel()
    if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
        raise WorkbenchError(f"X0: expected {nx} finite values, got shape {x0.shape}")
    u_init = np.atleast_1d(np.asarray(u0, dtype=float)).ravel()
    if u_init.size == 1:
        u_init = np.full(nu, u_init[0])
    if u_init.shape != (nu,) or not np.all(np.isfinite(u_init)):
        raise WorkbenchError(f"u0: expected {nu} finite values, got {u0!r}")
    _, out = fn(np.concatenate([x0, u_init]), np.hstack([ysp, dd, dv]).T)
    out = np.array(out).T
    cuts = np.cumsum([ny, nu, nu, nP, nP])
    y, u, du, psi, ym, X = np.split(out, cuts, axis=1)
    Ts = m.Ts if m.Ts is not None else 1.0
    return SoftenedRun(t=np.arange(steps) * Ts, y=y, u=u, du=du, psi=psi, ym=ym, X=X,
                       ysp=ysp, d=d, v=v)
