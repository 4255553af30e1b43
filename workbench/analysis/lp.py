"""MPC with a linear objective (MPC-LP): stability of its vertices (thesis sec. 7.4).

Vertices and their feedback (eqs. 7.10-7.13)
--------------------------------------------
With the linear index ``J = |Y_sp - Phi_p X - A dU|`` there is no unconstrained
solution: a well-posed LP is solved at a vertex of the feasible region, where
``nM = sum(M)`` linearly independent constraints are active and decide every
move, ``dU = G_a^-1 b_a``.  For a vertex of output constraints (eq. 7.11,
``G_a dU + Phi_p,a X = B_y,a``)

    dU = G_a^-1 B_y,a - G_a^-1 Phi_p,a X                                   (7.13)
    X(k+1) = (Phi - theta K^LP) X(k) + theta C^T G_a^-1 B_y,a,
    K^LP = C^T G_a^-1 Phi_p,a.

``G_a`` and ``Phi_p,a`` are ``nM`` rows of the (stacked, SISO or MIMO) dynamic
matrix ``A`` and of ``Phi_p``; a row's lower or upper bound gives the same
feedback (only the constant changes), so each *selection* of ``nM`` prediction
rows stands for its ``2^nM`` sign choices.  This is :func:`kkt_law` of
:mod:`workbench.analysis.constrained` for a square active set (empty null
space), and :func:`lp_gain` is checked against it in the tests.  The weights
``Gamma_y``, ``lam`` do not enter ``K^LP`` at all.

:func:`selections` enumerates every full-rank selection: ``kind="output"``
(``nM`` of the ``sum(P)`` prediction rows; the loop is ``Phi - theta K^LP`` on
``X``) or ``kind="all"`` (any square full-rank mix of ``du``, ``u`` and ``y``
equations, one side per equation; absolute-input rows make ``dU`` depend on
``u(k-1)``, so the loop is taken on ``[X; u(k-1)]`` with
:func:`workbench.analysis.constrained.closed_loop`).

Exact spectral radii
--------------------
For ``kind="output"`` the gains of all selections come from one batched solve of
eq. 7.13 and the radii from the decomposition of
:func:`workbench.model.poles.closed_loop_poles`, batched: the same Krylov
basis ``Q_c`` of the controllable subspace of ``(Phi, theta)``
(:func:`~workbench.base.spectra.controllable_basis`, same tolerance), the
eigenvalues of the small ``Q_c^T (Phi - theta K) Q_c`` per selection, and the
structural uncontrollable poles of ``Phi`` (which no feedback moves) taken from
``closed_loop_poles`` itself.  The worst and the first selection are re-run
through ``closed_loop_poles`` and the largest difference is kept
(:attr:`LPSelections.check_deviation`; it reaches ``~sqrt(eps)`` only where the
restriction has a nilpotent block, i.e. both values are rounding noise about 0).
The naive radius, ``eigvals`` of the full ``Phi - theta K``, is kept beside the
exact one and never used for a verdict.

Rank tolerance
--------------
A selection is a vertex only when ``G_a`` is non-singular.  That is decided on
the *row-normalised* ``G_a`` (each row divided by its 2-norm: scaling a
constraint does not move the vertex, and du rows of 1 mix with y rows of step
coefficients) by its singular values: full rank when
``sigma_min > SELECTION_RANK_RTOL * sigma_max`` with ``SELECTION_RANK_RTOL = 1e-8``
(:mod:`workbench.base.tol`) -- not numpy's
default ``max(m, n) * eps``.  The gain ``G_a^-1 Phi_p,a`` loses about
``log10 cond(G_a)`` digits, so past ``cond = 1e8`` fewer than eight digits of it
are right and a pole verdict within ``MARGINAL_TOL = 1e-8`` of the unit circle
could not be trusted; exactly singular selections (a zero row from dead time,
equal rows of a settled response) sit at rounding level (~1e-16) and are
rejected under any sensible tolerance.  How many selections the test rejected
and the smallest ratio it kept are reported.  Before the row normalisation each
move's column is divided by its input's scale (the design's ``col_scale``,
:func:`~workbench.design.mpc.input_scales`), so that inputs written in
other units do not change the decision (issue 19); for one input this is one
common factor and changes nothing.

Eq. 7.15 and its lemma
----------------------
With ``P A = [G_a; G_b]`` and ``P_a = (G_a^T G_a)^-1`` the thesis relates the
unconstrained ``K_mpc`` (``lam = 0``, ``Gamma_y = I``) to ``K^LP``:

    K_mpc = K^LP - C^T P_a G_b^T [I + G_b P_a G_b^T]^-1 [-Phi_p,b + G_b G_a^-1 Phi_p,a]   (7.15)

which is right as printed (derivation in :func:`eq7_15_residual`).  The lemma
used on the way is printed ``P_a+b = P_a - P_a G_b [I + G_b^T P_a G_b]^-1 G_b^T P_a``:
``P_a`` is ``nM x nM`` and ``G_b`` is ``(sum(P) - nM) x nM``, so ``P_a G_b`` is
not even defined unless ``sum(P) = 2 nM``; the matrix inversion lemma with
``A = P_a^-1, B = G_b^T, C = I, D = G_b`` gives
``P_a+b = P_a - P_a G_b^T [I + G_b P_a G_b^T]^-1 G_b P_a`` (the placements of
eq. 7.15).  For ``lam > 0`` (or weights ``Gamma_y``) eq. 7.15 holds with the
weighted rows ``sqrt(gamma_i) A_i`` and with the ``nM`` rows ``sqrt(lam_j) e_j^T``
appended to ``G_b`` (and zero rows to ``Phi_p,b``): the move penalty is a block of
extra, never-active "constraints" on the inactive side.  :func:`eq7_15_residual`
evaluates both sides also in 40-digit ``mpmath`` arithmetic on the same data, which
tells an identity (residual ~1e-40) from double-precision rounding (eq. 7.15
cancels terms of size ``|K^LP|`` and squares ``cond(G_a)`` in ``P_a``).
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.analysis import constrained as cs
from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import OMIT_NONE, PRIVATE
from workbench.base.spectra import (
    DEFAULT_TOL,
    MARGINAL_TOL,
    controllable_basis,
    sort_poles,
    verdict,
)
from workbench.base.tol import SELECTION_RANK_RTOL, TIE_RTOL
from workbench.design.matrices import first_move_selector
from workbench.design.mpc import UnconstrainedMPC
from workbench.model.poles import channel_balance, closed_loop_poles

__all__ = [
    "LP_COST_LIMIT",
    "lp_analysis",
    "LPAnalysis",
    "LPSkipped",
    "RANK_RTOL",
    "MAX_SELECTIONS",
    "EXACT_DPS",
    "EXACT_TOL",
    "KINDS",
    "LPSelections",
    "Eq715Check",
    "output_labels",
    "first_move_rows",
    "model_zeros",
    "lp_gain",
    "lp_gains",
    "selection_ratio",
    "selections",
    "eq7_15_residual",
]

RANK_RTOL = SELECTION_RANK_RTOL
"""Re-export of :data:`workbench.base.tol.SELECTION_RANK_RTOL` for studies/claims/ch7.py
(use the tol name; this one goes when that caller is swapped)."""

MAX_SELECTIONS = 500_000
"""Default cap on the number of candidate selections :func:`selections` enumerates."""

KINDS = ("output", "all")
"""Selection kinds of :func:`selections`."""

_CHUNK = 20_000


# ----------------------------------------------------------------------------- helpers
def _ctrl(ctrl: Any) -> UnconstrainedMPC:
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(
            f"ctrl: expected an UnconstrainedMPC (workbench.design.mpc), got "
            f"{type(ctrl).__name__}"
        )
    return ctrl


def _rtol(rank_rtol: float) -> float:
    try:
        v = float(rank_rtol)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"rank_rtol: expected a number in (0, 1), got {rank_rtol!r}") from exc
    if not (0.0 < v < 1.0):
        raise WorkbenchError(f"rank_rtol: expected a number in (0, 1), got {rank_rtol!r}")
    return v


def output_labels(ctrl: UnconstrainedMPC) -> tuple[str, ...]:
    """Labels of the stacked prediction rows: ``"y1(k+1)" .. "y1(k+P1)", "y2(k+1)" ..``.

    The same labels :func:`workbench.analysis.constrained.constraint_rows` gives its
    output equations (row ``i`` of ``A`` and ``Phi_p``).
    """
    ctrl = _ctrl(ctrl)
    return tuple(f"y{j + 1}(k+{i + 1})" for j, Pj in enumerate(ctrl.P) for i in range(Pj))


def _rows(ctrl: UnconstrainedMPC, rows: Any, name: str = "rows") -> tuple[int, ...]:
    """Validate a selection of prediction rows (indices or labels) of an LP vertex."""
    nP, nM = ctrl.A.shape
    labels = output_labels(ctrl)
    if isinstance(rows, (str, bytes)) or not isinstance(rows, Sequence | np.ndarray):
        raise WorkbenchError(
            f"{name}: expected a sequence of {nM} prediction-row indices (0..{nP - 1}) or "
            f"labels like 'y1(k+1)', got {rows!r}"
        )
    out = []
    for r in list(rows):
        if isinstance(r, str):
            if r not in labels:
                raise WorkbenchError(
                    f"{name}: unknown prediction row label {r!r}; expected one of "
                    f"{labels[0]} .. {labels[-1]}"
                )
            out.append(labels.index(r))
        elif isinstance(r, bool) or not isinstance(r, int | np.integer):
            raise WorkbenchError(f"{name}: expected integer row indices or labels, got {r!r}")
        elif not 0 <= int(r) < nP:
            raise WorkbenchError(f"{name}: row index {int(r)} out of range 0..{nP - 1}")
        else:
            out.append(int(r))
    if len(set(out)) != len(out):
        raise WorkbenchError(f"{name}: repeated prediction rows {tuple(out)}")
    if len(out) != nM:
        raise WorkbenchError(
            f"{name}: an LP vertex is square: expected nM = sum(M) = {nM} distinct prediction "
            f"rows, got {len(out)}"
        )
    return tuple(out)


def _ratio(G: np.ndarray) -> np.ndarray:
    """``sigma_min / sigma_max`` of the row-normalised square matrices ``G`` (batched)."""
    G = np.asarray(G, float)
    nrm = np.linalg.norm(G, axis=-1, keepdims=True)
    Gn = np.divide(G, nrm, out=np.zeros_like(G), where=nrm > 0)
    s = np.linalg.svd(Gn, compute_uv=False)
    smax = s[..., 0]
    return np.divide(s[..., -1], smax, out=np.zeros_like(smax), where=smax > 0)


def _col(ctrl: UnconstrainedMPC) -> np.ndarray:
    """Per-move column scale of the design (:func:`~workbench.design.mpc.input_scales`):
    rank tests run on ``G_a / col`` so that no input's units change them (issue 19)."""
    col = getattr(ctrl, "col_scale", None)
    return np.ones(ctrl.A.shape[1]) if col is None else np.asarray(col, dtype=float)


def selection_ratio(ctrl: UnconstrainedMPC, rows: Sequence[int | str]) -> float:
    """``sigma_min / sigma_max`` of the row-normalised ``G_a`` of a selection (rank test)."""
    ctrl = _ctrl(ctrl)
    sel = _rows(ctrl, rows)
    return float(_ratio(ctrl.A[list(sel)] / _col(ctrl)))


def _gains(ctrl: UnconstrainedMPC, combos: np.ndarray) -> np.ndarray:
    """Batched eq. 7.13: ``K^LP = C^T G_a^-1 Phi_p,a`` for index arrays ``combos (N, nM)``."""
    C = first_move_selector(ctrl.M, ctrl.model.nu)
    Ga = ctrl.A[combos]                       # (N, nM, nM)
    Pa = ctrl.Phi_p[combos]                   # (N, nM, nx)
    return C @ np.linalg.solve(Ga, Pa)        # (N, nu, nx)


def lp_gain(
    ctrl: UnconstrainedMPC, rows: Sequence[int | str], *, rank_rtol: float = SELECTION_RANK_RTOL
) -> np.ndarray:
    """State feedback of an output-constrained MPC-LP vertex, ``K^LP = C^T G_a^-1 Phi_p,a`` (7.13).

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Supplies the dynamic matrix ``A`` (``sum(P) x sum(M)``), ``Phi_p``
        (``sum(P) x nx``) and the horizons; its weights do not enter ``K^LP``.
    rows : sequence of int or str
        The ``nM = sum(M)`` active prediction rows: indices into the stacked
        predictions (``0`` is ``y1(k+1)``; MIMO rows are stacked per output) or
        their labels (:func:`output_labels`).  Upper and lower bounds of a row give
        the same ``K^LP``.
    rank_rtol : float
        Rank test of the module docstring: the selection must satisfy
        ``sigma_min > rank_rtol * sigma_max`` for its row-normalised ``G_a``.

    Returns
    -------
    ndarray, shape (nu, nx)
        ``K^LP``; the closed loop is ``X(k+1) = (Phi - theta K^LP) X(k) + const``.

    Raises
    ------
    WorkbenchError
        ``ctrl`` is not a design; ``rows`` is not ``nM`` distinct valid rows, or
        selects a singular ``G_a`` (the message gives the ratio and tolerance).
    """
    ctrl = _ctrl(ctrl)
    tol = _rtol(rank_rtol)
    sel = _rows(ctrl, rows)
    ratio = float(_ratio(ctrl.A[list(sel)] / _col(ctrl)))
    if not ratio > tol:
        labels = output_labels(ctrl)
        raise WorkbenchError(
            f"rows: prediction rows {tuple(labels[i] for i in sel)} give a singular G_a "
            f"(sigma_min/sigma_max of the row-normalised G_a = {ratio:.3g} <= rank_rtol = "
            f"{tol:g}); not an LP vertex"
        )
    return _gains(ctrl, np.array([sel]))[0]


def lp_gains(ctrl: UnconstrainedMPC, combos: Sequence[Sequence[int]]) -> np.ndarray:
    """:func:`lp_gain` for many selections at once, without the rank test (shape ``(N, nu, nx)``).

    Parameters
    ----------
    combos : sequence of sequences of int
        Each ``nM`` prediction-row indices; the caller has checked the rank.
    """
    ctrl = _ctrl(ctrl)
    arr = np.asarray(combos, dtype=int)
    nP, nM = ctrl.A.shape
    if arr.ndim != 2 or arr.shape[1] != nM or (arr.size and (arr.min() < 0 or arr.max() >= nP)):
        raise WorkbenchError(
            f"combos: expected an (N, {nM}) array of prediction-row indices in 0..{nP - 1}, "
            f"got shape {arr.shape}"
        )
    if not arr.size:
        return np.zeros((0, ctrl.model.nu, ctrl.model.nx))
    return _gains(ctrl, arr)


def _rho(p: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.max(np.abs(p), axis=axis) if p.shape[axis] else np.zeros(p.shape[:axis])


def _batch_radii(model, K: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact and naive spectral radii of ``Phi - theta K_i`` (module docstring)."""
    # the channel-balanced pair (poles.channel_balance): a similarity, unit-free split
    d, e = channel_balance(model)
    Phi = model.Phi * (d[None, :] / d[:, None])
    th = model.theta * (e[None, :] / d[:, None])
    Q = controllable_basis(Phi, th, tol)
    unc = closed_loop_poles(model, np.zeros((model.nu, model.nx)), tol=tol).uncontrollable
    r_unc = float(np.max(np.abs(unc))) if unc.size else 0.0
    exact = np.empty(K.shape[0])
    naive = np.empty(K.shape[0])
    Ac, Bc = Q.T @ Phi @ Q, Q.T @ th
    for s in range(0, K.shape[0], _CHUNK):
        Kc = K[s:s + _CHUNK] * (d[None, None, :] / e[None, :, None])   # E^-1 K D
        if Q.shape[1]:
            Mc = Ac[None] - Bc[None] @ (Kc @ Q)
            exact[s:s + _CHUNK] = np.maximum(_rho(np.linalg.eigvals(Mc)), r_unc)
        else:
            exact[s:s + _CHUNK] = r_unc
        naive[s:s + _CHUNK] = _rho(np.linalg.eigvals(Phi[None] - th[None] @ Kc))
    return exact, naive


def _combos(n: int, k: int, cap: int, what: str) -> np.ndarray:
    total = math.comb(n, k)
    if total > cap:
        raise WorkbenchError(
            f"max_selections: C({n}, {k}) = {total} candidate {what} selections exceed "
            f"max_selections = {cap}; raise it or shorten the horizons"
        )
    if total == 0:
        return np.zeros((0, k), dtype=int)
    return np.fromiter(itertools.chain.from_iterable(itertools.combinations(range(n), k)),
                       dtype=int, count=total * k).reshape(total, k)


def first_move_rows(ctrl: UnconstrainedMPC) -> list[int]:
    """Prediction rows of ``A`` that involve the first moves ``du_l(k)`` only.

    In a SISO design that is the first non-zero prediction row (``y(k+1)``
    without dead time: ``[S_1, 0, .., 0]``).  A selection containing it fixes
    ``du(k) = (b - Phi_p,i X)/S_i`` by that row alone, whatever the other rows:
    ``K^LP = Phi_p,i / S_i``, one-step output deadbeat control, whose closed-loop
    poles include the zeros of the model (:func:`model_zeros`).
    """
    ctrl = _ctrl(ctrl)
    C = first_move_selector(ctrl.M, ctrl.model.nu)
    first = C.any(axis=0)
    nz = np.abs(ctrl.A) > 0
    return [i for i in range(ctrl.A.shape[0]) if nz[i, first].any() and not nz[i, ~first].any()]


def model_zeros(model) -> np.ndarray:
    """Zeros of a SISO incremental dual model's transfer function (by decreasing modulus).

    The model's step coefficients obey ``S_i = sum_j r_j S_(i-j)`` beyond
    ``i = n + 1`` (eq. 2.13), so ``B(q^-1) = (1 - r_1 q^-1 - ..) S(q^-1)``, ``S(q^-1) =
    S_1 q^-1 + S_2 q^-2 + ..``, is a polynomial of degree ``<= n + 1`` and
    ``y / u = B / A2`` (``A2 Delta = 1 - r_1 q^-1 - ..``).  Returns the roots of
    ``B`` after trimming leading and trailing coefficients below ``1e-10`` times
    the largest (the rounding tail of an exact model).
    """
    if getattr(model, "ny", None) != 1 or getattr(model, "nu", None) != 1:
        raise WorkbenchError("model: model_zeros needs a SISO DualModel")
    if model.form != "incremental":
        raise WorkbenchError("model: model_zeros needs the incremental form (eq. 2.13)")
    n = model.n[0]
    S = model.step(n + 2).ravel()
    a = np.concatenate([[1.0], -np.asarray(model.r[0], float)])
    b = np.convolve(a, np.concatenate([[0.0], S]))[: n + 2]
    keep = np.flatnonzero(np.abs(b) > 1e-10 * np.abs(b).max())
    if keep.size < 2:
        return np.zeros(0, dtype=complex)
    return sort_poles(np.roots(b[keep[0]: keep[-1] + 1]))


# ----------------------------------------------------------------------------- selections
@dataclass(frozen=True, eq=False)
class LPSelections:
    """Every full-rank MPC-LP vertex structure of a design, with exact stability.

    Attributes
    ----------
    kind : str
        ``"output"`` or ``"all"``.
    labels : tuple of str
        Candidate rows (``"output"``: prediction rows) or equations (``"all"``:
        ``du``, ``u``, ``y`` equations of the :class:`ConstraintSet`).
    kinds : tuple of str
        ``"du"``, ``"u"`` or ``"y"`` per candidate.
    combos : ndarray of int, shape (N, nM)
        The full-rank selections (indices into ``labels``), in lexicographic order.
    rho : ndarray, shape (N,)
        Exact spectral radius (``"output"``: ``Phi - theta K^LP``; ``"all"``: the part of
        the ``[X; u(k-1)]`` loop reachable from rest, as
        :class:`~workbench.analysis.constrained.ConstrainedLoop`).
    rho_naive : ndarray, shape (N,)
        ``eigvals`` of the full closed-loop matrix (``"all"``: of ``Phi - theta K_x``).
    rho_x_only : ndarray, shape (N,)
        Exact radius of the thesis's ``X``-only loop ``Phi - theta K_x`` (for
        ``"output"`` the same as ``rho``).
    verdicts : tuple of str
        ``stable`` / ``marginal`` / ``unstable`` of ``rho``.
    ratio : ndarray, shape (N,)
        ``sigma_min / sigma_max`` of each row-normalised ``G_a``.
    candidates : int
        ``C(len(labels), nM)`` selections tried.
    rejected : int
        Candidates rejected as singular (``ratio <= rank_rtol``).
    unconstrained_rho : float
        Exact spectral radius of the unconstrained MPC-QP loop ``Phi - theta K_mpc``.
    unconstrained_verdict : str
    nM : int
    rank_rtol, tol, marginal_tol : float
        Rank tolerance, Krylov tolerance, marginal band.
    check_deviation : float
        Largest ``|rho - closed_loop_poles(...).spectral_radius|`` over the re-run
        selections (worst and first; ``"output"`` only, else 0).
    """

    kind: str
    labels: tuple[str, ...]
    kinds: tuple[str, ...]
    combos: np.ndarray
    rho: np.ndarray
    rho_naive: np.ndarray
    rho_x_only: np.ndarray
    verdicts: tuple[str, ...]
    ratio: np.ndarray
    candidates: int
    rejected: int
    unconstrained_rho: float
    unconstrained_verdict: str
    nM: int
    rank_rtol: float
    tol: float
    marginal_tol: float
    check_deviation: float

    def __len__(self) -> int:
        return int(self.combos.shape[0])

    def count(self, what: str) -> int:
        """Number of selections with verdict ``what``."""
        return sum(1 for v in self.verdicts if v == what)

    @property
    def worst_index(self) -> int | None:
        """Index of the selection of largest ``rho`` (first in order among ties within
        :data:`~workbench.base.tol.TIE_RTOL`)."""
        if not len(self):
            return None
        top = float(np.max(self.rho))
        return int(np.flatnonzero(self.rho >= top - TIE_RTOL * max(1.0, top))[0])

    def selection_labels(self, i: int) -> list[str]:
        """Labels of selection ``i``."""
        return [self.labels[j] for j in self.combos[i]]

    def composition(self, i: int) -> str:
        """``"output"``, ``"input"`` (du / u rows only) or ``"mixed"`` for selection ``i``."""
        ks = {self.kinds[j] for j in self.combos[i]}
        if ks == {"y"}:
            return "output"
        return "input" if "y" not in ks else "mixed"

    def summary(self) -> dict[str, Any]:
        """The contract read by ``workbench compare`` / ``review`` (``analyses.lp``).

        Keys: ``selections``, ``stable``, ``marginal``, ``unstable``, ``max_rho``
        (``nan`` when there is no full-rank selection), ``worst`` (labels of the
        worst selection, ``[]`` if none), ``unconstrained_rho``, ``kind``.
        """
        w = self.worst_index
        return {
            "selections": len(self),
            "stable": self.count("stable"),
            "marginal": self.count("marginal"),
            "unstable": self.count("unstable"),
            "max_rho": float(self.rho[w]) if w is not None else float("nan"),
            "worst": self.selection_labels(w) if w is not None else [],
            "unconstrained_rho": float(self.unconstrained_rho),
            "kind": self.kind,
        }

    def details(self) -> dict[str, Any]:
        """Provenance beside :meth:`summary`: rank test, rejections, composition counts."""
        comp: dict[str, dict[str, int]] = {}
        for i, v in enumerate(self.verdicts):
            c = comp.setdefault(self.composition(i),
                                {"stable": 0, "marginal": 0, "unstable": 0})
            c[v] += 1
        w = self.worst_index
        return {
            "candidates": self.candidates,
            "rejected_singular": self.rejected,
            "rank_rtol": self.rank_rtol,
            "min_kept_ratio": float(np.min(self.ratio)) if len(self) else None,
            "krylov_tol": self.tol,
            "marginal_tol": self.marginal_tol,
            "unconstrained_verdict": self.unconstrained_verdict,
            "max_rho_naive": float(np.max(self.rho_naive)) if len(self) else None,
            "worst_rho_naive": float(self.rho_naive[w]) if w is not None else None,
            "by_composition": comp,
            "one_sided_vertices_per_selection": 2 ** self.nM,
            "check_deviation": self.check_deviation,
        }

    def rows(self) -> list[list[Any]]:
        """Table rows ``[labels joined, rho, rho_naive, verdict]`` for every selection."""
        return [[" + ".join(self.selection_labels(i)), float(self.rho[i]),
                 float(self.rho_naive[i]), self.verdicts[i]] for i in range(len(self))]


def _output_candidates(ctrl: UnconstrainedMPC, cons: cs.ConstraintSet | None):
    labels = output_labels(ctrl)
    if cons is None:
        return labels
    if not isinstance(cons, cs.ConstraintSet):
        raise WorkbenchError(f"cons: expected a ConstraintSet, got {type(cons).__name__}")
    ye = [e for e, k in enumerate(cons.kinds) if k == "y"]
    if len(ye) != ctrl.A.shape[0] or not np.allclose(cons.D[ye], ctrl.A, rtol=1e-12, atol=0):
        raise WorkbenchError(
            f"cons: expected output (y) rows on every prediction of ctrl ({ctrl.A.shape[0]} "
            f"rows equal to its dynamic matrix), got {len(ye)} y rows"
        )
    return tuple(cons.labels[e] for e in ye)


def selections(
    ctrl: UnconstrainedMPC,
    cons: cs.ConstraintSet | None = None,
    kind: str = "output",
    *,
    rank_rtol: float = SELECTION_RANK_RTOL,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
    max_selections: int = MAX_SELECTIONS,
) -> LPSelections:
    """Every full-rank MPC-LP vertex structure with its exact spectral radius (sec. 7.4).

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        The design (``A``, ``Phi_p``, horizons; its ``K`` gives ``unconstrained_rho``).
    cons : ConstraintSet, optional
        ``kind="output"``: only its labels are used (its ``y`` rows must be the rows
        of ``ctrl.A``); ``kind="all"``: the ``du`` / ``u`` / ``y`` equations to mix.
        Bounds do not change any feedback matrix, so when ``cons`` is ``None`` for
        ``kind="all"`` the rows of
        ``constraint_rows(ctrl, du=(-1, 1), u=(-1, 1), y=(-1, 1))`` are used.
    kind : {"output", "all"}
        ``"output"``: every selection of ``nM`` of the ``sum(P)`` prediction rows
        (eq. 7.13, loop on ``X``); ``"all"``: every square full-rank mix of
        equations, one side per equation, law by
        :func:`~workbench.analysis.constrained.kkt_law` and loop on ``[X; u(k-1)]``
        by :func:`~workbench.analysis.constrained.closed_loop`.
    rank_rtol : float
        Rank test (module docstring).
    tol : float
        Krylov tolerance of the exact poles.
    marginal_tol : float
        Half-width of the marginal band around ``|z| = 1``.
    max_selections : int
        Refuse to enumerate more candidates than this.

    Returns
    -------
    LPSelections
        ``.summary()`` is the ``analyses.lp`` contract.
    """
    ctrl = _ctrl(ctrl)
    if kind not in KINDS:
        raise WorkbenchError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    rt = _rtol(rank_rtol)
    max_selections = checks.integer(max_selections, "max_selections", 1)
    model = ctrl.model
    nM = ctrl.A.shape[1]
    pr_qp = closed_loop_poles(model, ctrl.K, tol=tol, marginal_tol=marginal_tol)
    if kind == "output":
        labels = _output_candidates(ctrl, cons)
        kinds = ("y",) * len(labels)
        combos = _combos(len(labels), nM, int(max_selections), "output")
        ratio = np.concatenate([_ratio(ctrl.A[combos[s:s + _CHUNK]] / _col(ctrl))
                                for s in range(0, max(len(combos), 1), _CHUNK)]) \
            if len(combos) else np.zeros(0)
        keep = ratio > rt
        good, ratio_k = combos[keep], ratio[keep]
        K = lp_gains(ctrl, good)
        rho, naive = _batch_radii(model, K, tol)
        rho_x = rho
        dev = 0.0
        if len(good):
            top = float(np.max(rho))
            w = int(np.flatnonzero(rho >= top - TIE_RTOL * max(1.0, top))[0])
            for i in {0, w}:
                pr = closed_loop_poles(model, K[i], tol=tol, marginal_tol=marginal_tol)
                dev = max(dev, abs(pr.spectral_radius - float(rho[i])))
    else:
        if cons is None:
            cons = cs.constraint_rows(ctrl, du=(-1.0, 1.0), u=(-1.0, 1.0), y=(-1.0, 1.0))
        elif not isinstance(cons, cs.ConstraintSet):
            raise WorkbenchError(f"cons: expected a ConstraintSet, got {type(cons).__name__}")
        if cons.D.shape[1] != nM:
            raise WorkbenchError(
                f"cons: its rows have {cons.D.shape[1]} columns, ctrl has nM = {nM} moves")
        labels, kinds = tuple(cons.labels), tuple(cons.kinds)
        combos = _combos(cons.n_equations, nM, int(max_selections), "equation")
        ratio = _ratio(cons.D[combos] / _col(ctrl)) if len(combos) else np.zeros(0)
        keep = ratio > rt
        good, ratio_k = combos[keep], ratio[keep]
        # the feedback-invariant Kalman split of the augmented pair, shared by every loop
        share = {"_st": cs.augmented_structure(ctrl, tol)}
        rho_l, naive_l, rx_l, kept = [], [], [], []
        for k, c in enumerate(good):
            try:
                law = cs.kkt_law(ctrl, cons, cons.rows(c, "hi"))
            except WorkbenchError:  # dependent under kkt_law's own (looser) rank test
                continue
            loop = cs.closed_loop(ctrl, law, tol=tol, marginal_tol=marginal_tol, **share)
            kept.append(k)
            rho_l.append(loop.rho)
            naive_l.append(loop.rho_x_only_naive)
            rx_l.append(loop.rho_x_only)
        if len(kept) != len(good):
            idx = np.flatnonzero(keep)
            keep[np.setdiff1d(idx, idx[kept])] = False
            good, ratio_k = good[kept], ratio_k[kept]
        rho, naive, rho_x = (np.array(v, dtype=float) for v in (rho_l, naive_l, rx_l))
        dev = 0.0
    return LPSelections(
        kind=kind, labels=labels, kinds=kinds, combos=good, rho=rho, rho_naive=naive,
        rho_x_only=rho_x, verdicts=tuple(verdict(float(r), marginal_tol) for r in rho),
        ratio=ratio_k, candidates=int(len(combos)), rejected=int(np.sum(~keep)),
        unconstrained_rho=pr_qp.spectral_radius, unconstrained_verdict=pr_qp.verdict, nM=nM,
        rank_rtol=rt, tol=float(tol), marginal_tol=float(marginal_tol),
        check_deviation=float(dev),
    )


# ----------------------------------------------------------------------------- eq. 7.15
EXACT_DPS = 40
"""Decimal digits of the ``mpmath`` arithmetic in which eq. 7.15 is checked as an identity."""

EXACT_TOL = 1e-25
"""Relative residual in :data:`EXACT_DPS`-digit arithmetic below which eq. 7.15 is an identity."""


@dataclass(frozen=True, eq=False)
class Eq715Check:
    """Eq. 7.15 and its lemma checked on one output selection.

    Every residual is ``max |difference| / max |reference|``.  The ``exact_*``
    residuals evaluate both sides in :data:`EXACT_DPS`-digit ``mpmath`` arithmetic
    on the same (double precision) data, so they separate an identity (residual
    ~``10^-EXACT_DPS``) from rounding: in double precision the right-hand side of
    eq. 7.15 cancels terms of size ``|K^LP|`` and contains
    ``P_a = (G_a^T G_a)^-1``, so its float residual grows like
    ``eps cond(G_a)^2 |K^LP| / |K_mpc|`` and is reported, not judged.

    Attributes
    ----------
    rows : tuple of int
        The active prediction rows ``a`` (the rest are ``b``).
    K_mpc : ndarray, shape (nu, nx)
        ``ctrl.K`` (the design's own weights and ``lam``).
    K_lp : ndarray
        ``K^LP`` of eq. 7.13.
    K_printed : ndarray
        Right-hand side of eq. 7.15 as printed (unweighted rows, no ``lam``), floats.
    K_general : ndarray
        The same with ``sqrt(gamma_i)``-weighted rows and ``sqrt(lam_j) e_j^T`` rows
        appended to ``G_b`` (zero rows to ``Phi_p,b``), floats.
    residual : float
        ``K_printed`` against ``ctrl.K`` (double precision).
    residual_general : float
        ``K_general`` against ``ctrl.K`` (double precision).
    residual_normal_equations : float
        The step before eq. 7.15, ``C^T P_a+b (G_a^T Phi_p,a + G_b^T Phi_p,b)``
        (general form) against ``ctrl.K`` (double precision).
    exact_residual : float or None
        Eq. 7.15 as printed against ``K_mpc`` of the design's weights, both in
        :data:`EXACT_DPS` digits: ~``1e-40`` when ``lam = 0`` and ``Gamma_y = I``,
        order one otherwise; ``None`` when run with ``exact=False``.
    exact_residual_general : float or None
        The general form against the same ``K_mpc`` (an identity for every ``lam``,
        ``Gamma_y``).
    lemma_printed_conformable : bool
        Whether ``P_a - P_a G_b [I + G_b^T P_a G_b]^-1 G_b^T P_a`` is defined at all
        (only when ``G_b`` is square, ``sum(P) = 2 nM``).
    lemma_printed_residual : float or None
        Its distance from ``P_a+b = (A^T A)^-1`` (unweighted, ``lam = 0``) when defined.
    lemma_corrected_residual : float
        ``P_a - P_a G_b^T [I + G_b P_a G_b^T]^-1 G_b P_a`` against ``P_a+b``
        (general form, double precision).
    lam_max : float
        Largest move weight of ``ctrl``.
    weighted : bool
        Whether ``Gamma_y`` differs from ``I``.
    cond : float
        2-norm condition number of ``G_a``.
    """

    rows: tuple[int, ...]
    K_mpc: np.ndarray
    K_lp: np.ndarray
    K_printed: np.ndarray
    K_general: np.ndarray
    residual: float
    residual_general: float
    residual_normal_equations: float
    exact_residual: float | None
    exact_residual_general: float | None
    lemma_printed_conformable: bool
    lemma_printed_residual: float | None
    lemma_corrected_residual: float
    lam_max: float
    weighted: bool
    cond: float

    @property
    def holds_printed(self) -> bool | None:
        """Eq. 7.15 as printed is an identity for this design (:data:`EXACT_TOL`).

        ``None`` when the exact check was not run (``exact=False``).
        """
        return None if self.exact_residual is None else self.exact_residual < EXACT_TOL

    @property
    def holds(self) -> bool | None:
        """The general (weighted, ``lam`` rows) form is an identity (:data:`EXACT_TOL`)."""
        return (None if self.exact_residual_general is None
                else self.exact_residual_general < EXACT_TOL)

    def summary(self) -> dict[str, Any]:
        """The scalar results as a dict (for reports)."""
        return {
            "rows": list(self.rows),
            "residual_printed": self.residual,
            "residual_general": self.residual_general,
            "residual_normal_equations": self.residual_normal_equations,
            "exact_residual_printed": self.exact_residual,
            "exact_residual_general": self.exact_residual_general,
            "exact_digits": EXACT_DPS,
            "holds_printed": self.holds_printed,
            "holds_general": self.holds,
            "lemma_printed_conformable": self.lemma_printed_conformable,
            "lemma_printed_residual": self.lemma_printed_residual,
            "lemma_corrected_residual": self.lemma_corrected_residual,
            "lam_max": self.lam_max,
            "weighted": self.weighted,
            "cond_Ga": self.cond,
        }


def _rel(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(a - ref)) / max(float(np.max(np.abs(ref))), 1e-300))


def _eq715_rhs(C, Ga, Pa, Gb, Pb) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 7.15's right-hand side, ``P_a`` and the corrected lemma's ``P_a+b`` (floats)."""
    Pa_m = np.linalg.inv(Ga.T @ Ga)
    L = np.linalg.solve(Ga, Pa)
    S = np.eye(Gb.shape[0]) + Gb @ Pa_m @ Gb.T
    corr = Pa_m @ Gb.T @ np.linalg.solve(S, -Pb + Gb @ L)
    lemma = Pa_m - Pa_m @ Gb.T @ np.linalg.solve(S, Gb @ Pa_m)
    return C @ L - C @ corr, Pa_m, lemma


@functools.lru_cache(maxsize=1)
def _mp_context() -> Any:
    """A private ``mpmath`` context at :data:`EXACT_DPS` digits (the global one is untouched)."""
    import mpmath

    ctx = mpmath.MPContext()
    ctx.dps = EXACT_DPS
    return ctx


def _exact_eq715(ctrl: UnconstrainedMPC, sel: list[int], rest: list[int]) -> tuple[float, float]:
    """Eq. 7.15 (printed; general) against ``K_mpc`` in ``EXACT_DPS``-digit arithmetic."""
    ctx = _mp_context()
    nP, nM = ctrl.A.shape
    nu = ctrl.model.nu
    cols = np.flatnonzero(first_move_selector(ctrl.M, nu).any(axis=0))   # first-move columns

    def mat(a) -> Any:
        return ctx.matrix(np.asarray(a, float).tolist())

    def pick(Mx, idx) -> Any:
        return ctx.matrix([[Mx[i, j] for j in range(Mx.cols)] for i in idx]) if idx else \
            ctx.matrix(0, Mx.cols)

    def first_rows(Mx) -> Any:
        return pick(Mx, [int(c) for c in cols])

    w = [ctx.sqrt(ctx.mpf(float(g))) for g in np.asarray(ctrl.gamma_y, float)]
    lam = [ctx.mpf(float(v)) for v in np.asarray(ctrl.lam, float)]
    A, Pp = mat(ctrl.A), mat(ctrl.Phi_p)
    nx = Pp.cols
    Aw = ctx.matrix(nP, nM)
    Pw = ctx.matrix(nP, nx)
    for i in range(nP):
        for j in range(nM):
            Aw[i, j] = w[i] * A[i, j]
        for j in range(nx):
            Pw[i, j] = w[i] * Pp[i, j]
    H = Aw.T * Aw
    for j in range(nM):
        H[j, j] += lam[j]
    K_mpc = first_rows(ctx.inverse(H) * (Aw.T * Pw))

    def rhs(Ga, Pa, Gb, Pb) -> Any:
        L = ctx.inverse(Ga) * Pa
        Pam = ctx.inverse(Ga.T * Ga)
        V = first_rows(Pam * Gb.T)                     # nu x q
        R = Gb * L - Pb                                 # q x nx
        if Gb.rows == 0:
            return first_rows(L)
        S = ctx.eye(Gb.rows) + Gb * Pam * Gb.T
        Y = ctx.matrix(V.rows, Gb.rows)
        for i in range(V.rows):
            y = ctx.lu_solve(S, V[i, :].T)             # S symmetric: y^T = v^T S^-1
            for j in range(Gb.rows):
                Y[i, j] = y[j]
        return first_rows(L) - Y * R

    def err(K) -> float:
        d = max((abs(K[i, j] - K_mpc[i, j]) for i in range(K.rows) for j in range(K.cols)),
                default=ctx.mpf(0))
        ref = max((abs(K_mpc[i, j]) for i in range(K.rows) for j in range(K.cols)),
                  default=ctx.mpf(0))
        return float(d / ref) if ref else float(d)

    printed = rhs(pick(A, sel), pick(Pp, sel), pick(A, rest), pick(Pp, rest))
    Gb = ctx.matrix(len(rest) + nM, nM)
    Pb = ctx.matrix(len(rest) + nM, nx)
    for k, i in enumerate(rest):
        for j in range(nM):
            Gb[k, j] = Aw[i, j]
        for j in range(nx):
            Pb[k, j] = Pw[i, j]
    for j in range(nM):
        Gb[len(rest) + j, j] = ctx.sqrt(lam[j])
    general = rhs(pick(Aw, sel), pick(Pw, sel), Gb, Pb)
    return err(printed), err(general)


def eq7_15_residual(ctrl: UnconstrainedMPC, rows: Sequence[int | str], *,
                    rank_rtol: float = SELECTION_RANK_RTOL, exact: bool = True) -> Eq715Check:
    """Check eq. 7.15 (``K_mpc = K^LP - correction``) and its lemma on one selection.

    Derivation.  With ``L = G_a^-1 Phi_p,a``, ``P_a G_a^T Phi_p,a = L`` (``G_a``
    square) and ``S = I + G_b P_a G_b^T``, the corrected lemma gives

        P_a+b (G_a^T Phi_p,a + G_b^T Phi_p,b)
          = L - P_a G_b^T S^-1 G_b L + P_a G_b^T [I - S^-1 (S - I)] Phi_p,b
          = L - P_a G_b^T S^-1 [-Phi_p,b + G_b L],

    and ``C^T`` of it is eq. 7.15 exactly as printed.  Only the lemma's printed
    form (``G_b`` and ``G_b^T`` swapped) is wrong; it is not even conformable unless
    ``G_b`` is square.  For ``lam > 0`` the printed eq. 7.15 (no ``lam``) does not
    give ``ctrl.K``; appending the rows ``sqrt(lam_j) e_j^T`` to ``G_b`` (zeros to
    ``Phi_p,b``), and weighting every row by ``sqrt(gamma_i)``, restores it
    (:attr:`Eq715Check.exact_residual_general`); ``K^LP`` itself is unchanged by
    weights.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Any design with ``gamma_s = 0`` (``lam`` and ``Gamma_y`` allowed).
    rows : sequence of int or str
        The ``nM`` active prediction rows (as :func:`lp_gain`).
    rank_rtol : float
        Rank test of :func:`lp_gain`.
    exact : bool
        Also evaluate both sides in :data:`EXACT_DPS`-digit arithmetic (a few ms
        for ``sum(P) ~ 10``; the double-precision residuals are always computed).

    Returns
    -------
    Eq715Check
    """
    ctrl = _ctrl(ctrl)
    if ctrl.gamma_s > 0:
        raise WorkbenchError("ctrl: eq. 7.15 is derived for gamma_s = 0; got a design with "
                             f"gamma_s = {ctrl.gamma_s:g}")
    K_lp = lp_gain(ctrl, rows, rank_rtol=rank_rtol)
    sel = list(_rows(ctrl, rows))
    nP, nM = ctrl.A.shape
    rest = [i for i in range(nP) if i not in sel]
    A, Pp = ctrl.A, ctrl.Phi_p
    C = first_move_selector(ctrl.M, ctrl.model.nu)
    K = np.asarray(ctrl.K, float)
    # printed: unweighted rows, no lam
    K_pr, _, _ = _eq715_rhs(C, A[sel], Pp[sel], A[rest], Pp[rest])
    # general: weighted rows, lam rows on the inactive side
    w = np.sqrt(np.asarray(ctrl.gamma_y, float))
    lam = np.asarray(ctrl.lam, float)
    Ga, Pa = w[sel, None] * A[sel], w[sel, None] * Pp[sel]
    Gb = np.vstack([w[rest, None] * A[rest], np.diag(np.sqrt(lam))])
    Pb = np.vstack([w[rest, None] * Pp[rest], np.zeros((nM, Pp.shape[1]))])
    K_gen, _, lemma = _eq715_rhs(C, Ga, Pa, Gb, Pb)
    P_ab = np.linalg.inv(Ga.T @ Ga + Gb.T @ Gb)
    K_ne = C @ P_ab @ (Ga.T @ Pa + Gb.T @ Pb)
    ex_pr, ex_gen = _exact_eq715(ctrl, sel, rest) if exact else (None, None)
    # the lemma as printed, in its own (unweighted, lam = 0) setting
    conformable = len(rest) == nM
    printed_res = None
    if conformable:
        G0a, G0b = A[sel], A[rest]
        P0a = np.linalg.inv(G0a.T @ G0a)
        printed = P0a - P0a @ G0b @ np.linalg.solve(np.eye(nM) + G0b.T @ P0a @ G0b,
                                                    G0b.T @ P0a)
        printed_res = _rel(printed, np.linalg.inv(A.T @ A))
    return Eq715Check(
        rows=tuple(sel), K_mpc=K, K_lp=K_lp, K_printed=K_pr, K_general=K_gen,
        residual=_rel(K_pr, K), residual_general=_rel(K_gen, K),
        residual_normal_equations=_rel(K_ne, K),
        exact_residual=ex_pr, exact_residual_general=ex_gen,
        lemma_printed_conformable=conformable, lemma_printed_residual=printed_res,
        lemma_corrected_residual=_rel(lemma, P_ab),
        lam_max=float(np.max(lam)) if lam.size else 0.0,
        weighted=bool(np.any(np.abs(np.asarray(ctrl.gamma_y) - 1.0) > 0)),
        cond=float(np.linalg.cond(A[sel])),
    )


# ------------------------------------------------------------ sec. 7.4 summary (compare, review)
LP_COST_LIMIT = 1e9
"""Limit on the estimated cost of the MPC-LP selections, ``C(sum(P), sum(M)) * nx^3``.
Measured here: Wood & Berry (P = 20 per output, M = 2 per input, nx = 62) is 2.2e10
and took 53 s; 1e9 is a few seconds at that rate."""


@dataclass(frozen=True, kw_only=True)
class LPAnalysis:
    """The vertex selections of the MPC-LP (sec. 7.4, eq. 7.13): :func:`lp_analysis` done.

    Attributes
    ----------
    status : str
        ``"done"``.
    selections, stable, marginal, unstable : int
        Full-rank selections and their counts by verdict (:meth:`LPSelections.summary`).
    max_rho : float or None
        Largest spectral radius over the selections (None: no full-rank selection).
    worst : list of str
        Labels of the worst selection (``[]`` if none).
    unconstrained_rho : float
    kind : str
        ``"output"``.
    verdict : str or None
        The worst verdict over the selections (None: no selection).
    details : dict
        :meth:`LPSelections.details` (provenance).
    runtime_s : float
        Wall seconds (a timing).
    enumeration : LPSelections, not in the JSON
    """

    status: str = "done"
    selections: int
    stable: int
    marginal: int
    unstable: int
    max_rho: float | None
    worst: list[str]
    unconstrained_rho: float
    kind: str
    verdict: str | None
    details: dict
    runtime_s: float
    enumeration: LPSelections | None = field(default=None, metadata=PRIVATE)


@dataclass(frozen=True, kw_only=True)
class LPSkipped:
    """:func:`lp_analysis` not done: too large (``candidates`` given) or no selection.

    Attributes
    ----------
    status : str
        ``"skipped"``.
    kind : str
        ``"output"``.
    verdict : None
    candidates : int, optional
        ``C(sum(P), sum(M))`` when skipped for its estimated cost.
    reason : str
    runtime_s : float
        Wall seconds (a timing).
    """

    status: str = "skipped"
    kind: str = "output"
    verdict: None = None
    candidates: int | None = field(default=None, metadata=OMIT_NONE)
    reason: str
    runtime_s: float


def lp_analysis(ctrl: UnconstrainedMPC, *,
                cost_limit: float = LP_COST_LIMIT) -> LPAnalysis | LPSkipped:
    """Stability of the MPC-LP's vertex selections (sec. 7.4, eq. 7.13).

    Calls :func:`selections` with ``kind="output"``: every
    full-rank selection of ``sum(M)`` prediction rows (the vertex rows of the LP,
    whether they come from an output bound or from the 1-norm objective's
    ``|y_sp - y| = e`` rows, so the ``[constraints]`` do not restrict them; bounds
    never change a feedback matrix).

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        The design (``A``, ``Phi_p``, ``K``).
    cost_limit : float
        Estimated cost beyond which the enumeration is skipped (:data:`LP_COST_LIMIT`).

    Returns
    -------
    LPAnalysis or LPSkipped
        :class:`LPAnalysis`: ``selections(...).summary()`` (``selections``, ``stable``,
        ``marginal``, ``unstable``, ``max_rho``, ``worst``, ``unconstrained_rho``,
        ``kind``; a ``max_rho`` of ``nan`` -- no full-rank selection -- becomes ``None``),
        with ``status = "done"``, ``verdict``, ``details`` and ``runtime_s``;
        :class:`LPSkipped` (``status = "skipped"`` with ``reason``) otherwise.
    """

    t0 = time.perf_counter()
    nP, nM = ctrl.A.shape
    candidates = math.comb(nP, nM)
    cost = float(candidates) * float(ctrl.model.nx) ** 3
    if cost > cost_limit:
        return LPSkipped(candidates=candidates,
                         reason=f"C({nP}, {nM}) = {candidates} candidate vertex selections "
                                f"on {ctrl.model.nx} states: estimated cost {cost:.2g} "
                                f"exceeds {cost_limit:.2g}",
                         runtime_s=time.perf_counter() - t0)
    try:
        with np.errstate(all="ignore"):
            sel = selections(ctrl, None, kind="output")
    except WorkbenchError as exc:
        return LPSkipped(reason=str(exc), runtime_s=time.perf_counter() - t0)
    summ = sel.summary()
    if not math.isfinite(summ["max_rho"]):
        summ["max_rho"] = None
    verdict = (cs.worst_verdict({k: summ[k] for k in ("stable", "marginal", "unstable")})
               if summ["selections"] else None)
    return LPAnalysis(**summ, verdict=verdict, details=sel.details(),
                      runtime_s=time.perf_counter() - t0, enumeration=sel)
