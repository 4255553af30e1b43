"""Chapter 6 claims (robust stability by matrix perturbation, secs. 6.3.1-6.3.2).

``thm6.1``, ``thm6.2``, ``cor6.1`` and ``cor6.2`` are sufficient conditions for
the stability of the perturbed loop ``A_c + Delta A_c`` of eq. 6.1
(:func:`workbench.analysis.robustness.nominal_loop`: the state / estimation-error
loop of the dual-model MPC with a filter-form observer).  A sufficient
condition *holds* when no perturbation that satisfies it destabilises the loop.
Each claim therefore

1. computes the bound (``RB = min_w ..`` over ``w`` in ``[0, pi]``: a 129-point
   grid (65 for the random systems), then a vectorised zoom on the three smallest
   local minima; a grid that misses a narrow dip overstates the bound, which only
   makes the test harder, and an apparent violation is re-checked on an 8193-point
   grid before it counts);
2. scales perturbation *directions* -- worst-case ones built from the singular
   vectors at ``w = 0``, ``pi`` and the minimising ``w*``, random ones, and the
   plant mismatches of Table 6.1 (slow parameters ``dphi``, fast ``dtheta``, gain
   ``dk``, delay ``Delta d``) -- to ``0.5, 0.9, 0.99, 0.999`` times the bound and
   checks the loop's exact spectral radius there;
3. finds the actual destabilising size along each direction (first crossing of
   the unit circle) and reports ``ratio = actual / bound`` (how conservative the
   bound is; 1 means tight).

Exact radii.  Every direction is a low-rank ``Delta A_c = U V``; the loop along
it, ``A_c + s U V``, is an affine family whose fixed poles are the exact nominal
poles outside the part of ``A_c`` controllable from ``U`` and observable from
``V`` (:func:`workbench.base.affine.affine_split`; nominal poles from
:func:`workbench.model.poles.closed_loop_poles` and the exact observer poles),
and whose moving poles are the eigenvalues of a compressed matrix -- no
eigensolve of the full, nilpotent-laden loop.

First crossings.  Rank one (``U = u``, ``V = v^T``): by the matrix determinant
lemma ``det(A_c + s u v^T - e^(jw) I) = det(A_c - e^(jw) I) (1 + s g(w))`` with
``g(w) = v^T (A_c - e^(jw) I)^-1 u``, so the crossings are ``s = -1 / g(w)`` at
``w = 0``, ``pi`` and at the roots of ``Im g`` (a 1025-point sweep, 513 for the
random systems; Hessenberg solves vectorised over ``w``, roots refined by Brent's
method; ``g`` is evaluated on the minimal part of ``(A_c, u, v^T)``, which has the
same transfer function; a case that would contradict a theorem is re-swept with
16385 points).  This is
eq. 6.8 evaluated directly, independently of any eigenvalue computation.  Higher
rank: the Stein quadratic eigenproblem of
:func:`workbench.analysis.margins.unit_circle_crossings` when the moving part has
at most 10 states, else a geometric scan (ratio 1.25) of the exact radius with
bisection.

Cases.  Sec. 6.3.4's process 1/(s+1), Ts = 0.3 (exact dual model n = P = 8, DMC
observer) with P = 8, M = 1, lam = 0 and 1, the deadbeat P = 8, M = 2, lam = 0 and
the Fig. 6.11 design P = 9, M = 2, lam = 2; every system of
:func:`studies.claims.framework.thesis_systems` with (P, M, lam) = (10, 1, 0.1) and,
for the systems with at most 12 states, (10, 2, 1); and ``n_random`` seeded random systems
(:func:`~studies.claims.framework.random_system`, slow order 1-3, n <= 10,
stable for even and unstable for odd index) with a drawn design (M in 1..3,
P in M..12, lam in {0, 0.01, 0.1, 1}; up to three draws until the nominal loop is
stable).  Observer: DMC ``[1 .. 1]`` for stable plants (the thesis's), deadbeat
otherwise (the DMC observer's error poles are the open-loop poles, Lemma 5.1, so
an unstable plant never gives a stable nominal ``A_c`` with it).

Readings and corrections (REPRODUCTION.md, "Chapter 6")
------------------------------------------------------
* Theorem 6.1 is printed without condition 1 (nominal stability), which its proof
  uses (the homotopy starts inside the circle); sec. 6.3.1 calls it the usual
  assumption.  Without it the statement is false: an unstable nominal loop whose
  homotopy never meets the circle stays unstable.
* Corollary 6.1 is printed with ``Delta A_c = E B`` and ``||B M||``; with Table
  6.1's own factors the loop error is ``B E`` (B on the left;
  :mod:`workbench.analysis.robustness`), so the quantity is ``||M B||``.
* Corollary 6.2 is printed ``mu < 1 / ||Pi B M||``.  What follows from ``|E| <= mu
  Pi`` (elementwise) and ``Delta A_c = B E`` is ``rho(M B E) <= mu rho(|M B| Pi)``,
  i.e. ``mu < 1 / rho(|M(w) B(w)| Pi)`` (Perron-Frobenius;
  :func:`workbench.analysis.robustness.corollary_6_2_bound`).  Structures tried:
  gain (``E = dk I``, ``Pi = I``, ``B = B_k``), relative step-coefficient errors
  ``|dS_i| <= mu |S_i|`` and relative slow-parameter errors ``|dr_j| <= mu |r_j|``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.optimize

from studies.cases import FIRST_ORDER_TS03
from studies.claims.framework import (
    Case,
    ClaimResult,
    claim,
    fmt,
    model_doc,
    public,
    random_system,
    rebuild_model,
    split_claim,
    thesis_systems,
)
from workbench import design
from workbench.analysis import robustness as rb
from workbench.analysis.loops import max_delay, mismatch_loop
from workbench.analysis.margins import gain_margins, unit_circle_crossings
from workbench.base.affine import AffineLoop, affine_split
from workbench.base.errors import WorkbenchError
from workbench.base.spectra import DEFAULT_TOL, MARGINAL_TOL, sort_poles
from workbench.model.dualmodel import DualModel

__all__ = [
    "BELOW",
    "GRID",
    "FINE_GRID",
    "SWEEP",
    "QEP_MAX",
    "thesis_cases",
    "recheck_thm6_1",
    "recheck_thm6_2",
    "recheck_cor6_1",
    "recheck_cor6_2",
]

BELOW: tuple[float, ...] = (0.5, 0.9, 0.99, 0.999)
"""Fractions of a bound at which every direction must give a stable loop."""

GRID = 129
"""Frequency points on ``[0, pi]`` for the bounds of the thesis cases (then zoomed)."""

GRID_RANDOM = 65
"""The same for the random systems (a coarser grid can only overstate a bound)."""

FINE_GRID = 8193
"""Frequency points of the re-check of an apparent violation."""

SWEEP = 1025
"""Frequency points of the rank-one determinant sweep (first crossings), thesis cases."""

SWEEP_RANDOM = 513
"""The same for the random systems.  A sweep can only miss a crossing (two roots of
``Im g`` closer than the spacing), which overstates a conservativeness ratio; the
stability checks below the bounds are exact radii, and a homotopy that would contradict
Theorem 6.1 is re-swept with :data:`FINE_SWEEP` points."""

FINE_SWEEP = 16385
"""Sweep points of the re-check of a case that would contradict Theorem 6.1."""

QEP_MAX = 10
"""Largest moving part solved by the Stein quadratic eigenproblem (else scan)."""

ROOT_XTOL = 1e-14
ROOT_RTOL = 1e-13
"""Absolute and relative ``w`` tolerances of the roots of ``Im g`` in a determinant sweep
(``scipy.optimize.brentq``): a crossing ``s = -1/Re g`` moves by about
``|d(1/Re g)/dw| * ROOT_XTOL``, rounding level on the designs checked."""

GROW = 1.25
"""Ratio of the geometric scan of the exact radius (higher-rank directions)."""

SCAN_MAX = 1e4
"""The scan stops at this multiple of the bound (crossing reported as beyond)."""

RANDOM_N_MAX = 10
RANDOM_ORDERS: tuple[int, ...] = (1, 2, 3)
RANDOM_LAMS: tuple[float, ...] = (0.0, 0.01, 0.1, 1.0)
RANDOM_P_MAX = 12
THESIS_DESIGNS: tuple[tuple[int, int, float], ...] = ((10, 1, 0.1), (10, 2, 1.0))
SEC634_DESIGNS: tuple[tuple[int, int, float], ...] = ((8, 1, 0.0), (8, 1, 1.0), (8, 2, 0.0),
                                                      (9, 2, 2.0))

_STRICT = 1.0  # a loop is stable when its exact spectral radius is < 1


# =======================================================================================
# cases
# =======================================================================================


def _observer_for(category: str) -> str:
    return "dmc" if category == "stable" else "deadbeat"


@functools.lru_cache(maxsize=1)
def _thesis_cases() -> tuple[Case, ...]:
    ch6 = FIRST_ORDER_TS03
    out = [Case("sec6.3.4", "sec. 6.3.4 (Figs. 6.1-6.6, 6.9-6.11)", DualModel.exact(ch6, 8),
                {"process": "1/(s+1)", "Ts": 0.3, "note": "exact dual model, n = P = 8"},
                "stable", designs=tuple((P, M, lam, "dmc") for P, M, lam in SEC634_DESIGNS))]
    for s in thesis_systems():
        obs = _observer_for(s.category)
        keep = THESIS_DESIGNS if s.model.nx <= 12 else THESIS_DESIGNS[:1]
        designs = [(P, M, lam, obs) for P, M, lam in keep]
        if s.category == "unstable":
            designs.append((10, 1, 0.1, "dmc"))   # nominal unstable: Theorem 6.1 as printed
        out.append(Case(s.name, s.source, s.model, dict(s.plant), s.category,
                        designs=tuple(designs)))
    return tuple(out)


def thesis_cases() -> list[dict[str, Any]]:
    """The chapter 6 thesis cases (name, source, plant, category, designs), for the record."""
    return [{"system": c.name, "source": c.source, "plant": c.plant, "category": c.category,
             "designs": [{"P": P, "M": M, "lam": lam, "observer": o} for P, M, lam, o in c.designs]}
            for c in _thesis_cases()]


def _points(case: Case) -> int:
    return GRID if case.thesis else GRID_RANDOM


def _n_thesis() -> int:
    return len(_thesis_cases())


def _random_case(rng: np.random.Generator, index: int) -> Case:
    s = random_system(rng, index, orders=RANDOM_ORDERS, n_max=RANDOM_N_MAX)
    obs = _observer_for(s.category)
    designs = []
    for _ in range(3):
        M = int(rng.integers(1, 4))
        P = int(rng.integers(M, RANDOM_P_MAX + 1))
        lam = float(RANDOM_LAMS[int(rng.integers(len(RANDOM_LAMS)))])
        designs.append((P, M, lam, obs))
    if s.category == "unstable":
        designs.append((designs[0][0], designs[0][1], designs[0][2], "dmc"))
    return Case(s.name, s.source, s.model, dict(s.plant), s.category, designs=tuple(designs),
                thesis=False)


def _case(kind: str, index: int, rng: np.random.Generator) -> Case:
    return _thesis_cases()[index] if kind == "thesis" else _random_case(rng, index)


# =======================================================================================
# the loop, directions and exact radii
# =======================================================================================


@dataclass(frozen=True, eq=False)
class _Loop:
    """A nominal design with everything the claims reuse."""

    ctrl: Any
    loop: rb.NominalLoop
    exact: np.ndarray
    observer: str
    sweep: int = SWEEP

    @functools.cached_property
    def res(self) -> _Resolvent:
        """Resolvent of ``A_c`` on the unit circle."""
        return _Resolvent(self.loop.A)

    @property
    def A(self) -> np.ndarray:
        return self.loop.A

    @functools.cached_property
    def A_norm(self) -> float:
        """``||A_c||_2`` (every direction's split needs it)."""
        return float(np.linalg.norm(self.loop.A, 2))

    @property
    def N(self) -> int:
        return self.loop.A.shape[0]

    @property
    def stack(self) -> np.ndarray:
        """``[I; I - L H]`` (``2 nx x nx``): ``Delta A_c = stack [dPhi - dtheta K, dtheta K]``."""
        m = self.loop.model
        return np.vstack([np.eye(m.nx), np.eye(m.nx) - self.loop.L @ m.H])

    @property
    def KK(self) -> np.ndarray:
        """``[-K, K]`` (``nu x 2 nx``)."""
        return np.hstack([-self.loop.K, self.loop.K])

    def slow_rows(self) -> tuple[int, np.ndarray]:
        """Index of the last row of ``Phi`` and the positions of its slow coefficients."""
        m = self.loop.model
        last = m.prediction_rows(0).stop - 1
        nr = m.r[0].size
        return last, np.arange(m.nx - nr, m.nx)


def _make_loop(model: DualModel, P: int, M: int, lam: float, observer: str,
               sweep: int = SWEEP) -> _Loop:
    ctrl = design.unconstrained(model, P, M, lam)
    loop = rb.nominal_loop(ctrl, observer)
    exact = np.concatenate([loop.controller_poles.exact, loop.observer_poles])
    return _Loop(ctrl=ctrl, loop=loop, exact=exact, observer=observer, sweep=sweep)


_THESIS_LOOPS: dict[tuple, tuple[Case, _Loop]] = {}
"""Nominal loops of the thesis cases, shared by the four chapter 6 claims in one process."""


def _case_loop(case: Case, P: int, M: int, lam: float, observer: str) -> _Loop:
    """:func:`_make_loop` of a design of ``case``; a thesis case's loop is built once per
    process (the thesis cases are the same objects for every claim; a loop's cached parts
    -- resolvent, families -- depend only on its values)."""
    if not case.thesis:
        return _make_loop(case.model, P, M, lam, observer, SWEEP_RANDOM)
    key = (case.name, P, M, lam, observer)
    hit = _THESIS_LOOPS.get(key)
    if hit is None or hit[0] is not case:
        hit = _THESIS_LOOPS[key] = (case, _make_loop(case.model, P, M, lam, observer, SWEEP))
    return hit[1]


def _family(lp: _Loop, U: np.ndarray, V: np.ndarray) -> AffineLoop:
    """``A_c + s U V`` as an affine family with exact fixed poles.

    Remembered on ``lp`` by the value of ``(U, V)`` (their dtype, shape and bytes): a
    direction often recurs within a design (the gain direction of the gain margins and of
    its probe, a probe re-examined after a violation), and the same inputs give the same
    family."""
    key = (U.dtype.str, U.shape, U.tobytes(), V.dtype.str, V.shape, V.tobytes())
    memo = lp.__dict__.setdefault("_families", {})
    fam = memo.get(key)
    if fam is None:
        fam = memo[key] = _new_family(lp, U, V)
    return fam


def _new_family(lp: _Loop, U: np.ndarray, V: np.ndarray) -> AffineLoop:
    T, fixed = affine_split(lp.A, lp.exact, U, V, DEFAULT_TOL, A_norm=lp.A_norm)
    A1 = U @ V
    return AffineLoop(A0=lp.A, A1=A1, fixed=sort_poles(fixed), T=T, B0=T.T @ lp.A @ T,
                      B1=T.T @ A1 @ T, U1=T.T @ U, V1=V @ T, route="ch6-direction",
                      Ts=lp.loop.model.Ts, tol=DEFAULT_TOL, marginal_tol=MARGINAL_TOL)


def _shifted(A: np.ndarray, w: np.ndarray, transpose: bool = False) -> np.ndarray:
    """The stack ``A - e^(jw) I`` (or its transposes) over ``w``, shape ``(W, N, N)``."""
    w = np.atleast_1d(np.asarray(w, dtype=float))
    N = A.shape[0]
    Z = np.empty((w.size, N, N), dtype=complex)
    Z[:] = A.T if transpose else A
    d = np.arange(N)
    Z[:, d, d] -= np.exp(1j * w)[:, None]
    return Z


def _hess_solve(H: np.ndarray, B: np.ndarray, z: np.ndarray, chunk: int = 2_000_000
                ) -> np.ndarray:
    """``(H - z I)^-1 B`` for every ``z``: ``H`` upper Hessenberg, Gaussian elimination with
    partial pivoting between the two candidate rows, vectorised over ``z`` (``O(N^2 k)`` per
    ``z`` instead of ``O(N^3)``).  ``B`` is ``(N, k)``; the result ``(Z, N, k)``.

    The work arrays keep ``z`` on the last (contiguous) axis, so every row operation of the
    elimination is one contiguous sweep over the frequencies; the row swaps are selects
    (``np.where``).  Only the two rows of an elimination step are live: row ``j + 1`` is
    formed from ``H`` when step ``j`` needs it (columns ``j..N-1``) and the finished pivot
    rows are kept for the back substitution, so the ``N x N`` stack of ``H - z I`` is never
    filled.
    """
    N, k = B.shape
    out = np.empty((z.size, N, k), dtype=complex)
    step = max(1, chunk // (N * N))
    for lo in range(0, z.size, step):
        zc = z[lo:lo + step]
        W = zc.size
        cur = np.empty((N, W), dtype=complex)   # row 0 of H - z I, columns 0..N-1
        cur[:] = H[0, :, None]
        cur[0] -= zc
        Y = np.empty((N, k, W), dtype=complex)
        Y[:] = B[:, :, None]
        U: list[np.ndarray] = []   # U[j]: pivot row j, columns j..N-1
        for j in range(N - 1):
            a = cur
            b = np.empty((N - j, W), dtype=complex)   # row j + 1, columns j..N-1
            b[:] = H[j + 1, j:, None]
            b[1] -= zc
            sw = np.abs(b[0]) > np.abs(a[0])
            if sw.any():
                a, b = np.where(sw, b, a), np.where(sw, a, b)
                ya, yb = Y[j], Y[j + 1]
                ya2, yb2 = np.where(sw, yb, ya), np.where(sw, ya, yb)
                Y[j], Y[j + 1] = ya2, yb2
            m = b[0] / a[0]
            b -= m * a
            Y[j + 1] -= m * Y[j]
            U.append(a)
            cur = b[1:]
        U.append(cur)
        for j in range(N - 1, -1, -1):
            if j < N - 1:
                Y[j] -= np.einsum("iw,ikw->kw", U[j][1:], Y[j + 1:])
            Y[j] /= U[j][0]
        out[lo:lo + step] = np.moveaxis(Y, -1, 0)
    return out


class _Resolvent:
    """``(A - e^(jw) I)^-1 X`` and ``(A - e^(jw) I)^-T X`` over frequency arrays.

    Few right-hand sides on many frequencies go through the Hessenberg form
    ``A = Q H Q^T`` (:func:`_hess_solve`); the rest through LAPACK's batched solve.
    """

    def __init__(self, A: np.ndarray) -> None:
        self.A = np.asarray(A, dtype=float)
        self.H, self.Q = scipy.linalg.hessenberg(self.A, calc_q=True)
        self.Hr = self.H.T[::-1, ::-1].copy()   # upper Hessenberg: P H^T P, P the reversal

    _MEMO = 4
    """Grid solves remembered (by the bytes of ``w`` and ``X``): bounds that sweep the same
    right-hand side on the same grid (Cor. 6.2's corrected and Cor. 6.1 forms) solve once."""

    _MEMO_MIN = GRID_RANDOM
    """Only grids of at least this many points are remembered (the :data:`GRID` and
    :data:`GRID_RANDOM` grids recur; the zoom passes of :func:`_minimize`, ``starts x sub``
    points, never do)."""

    def solve(self, w: np.ndarray, X: np.ndarray, transpose: bool = False) -> np.ndarray:
        w = np.atleast_1d(np.asarray(w, dtype=float))
        X = np.asarray(X).reshape(self.A.shape[0], -1)
        if w.size < self._MEMO_MIN:   # zoom passes: never repeated
            return self._solve(w, X, transpose)
        key = (w.tobytes(), X.dtype.str, X.shape, X.tobytes(), bool(transpose))
        memo = self.__dict__.setdefault("_memo", {})
        if key in memo:
            return memo[key]
        out = self._solve(w, X, transpose)
        out.setflags(write=False)
        if len(memo) >= self._MEMO:
            memo.pop(next(iter(memo)))
        memo[key] = out
        return out

    def _solve(self, w: np.ndarray, X: np.ndarray, transpose: bool) -> np.ndarray:
        if X.shape[1] > 4 or w.size < 128:   # LAPACK is faster for few frequencies
            return np.linalg.solve(_shifted(self.A, w, transpose),
                                   np.broadcast_to(X.astype(complex), (w.size,) + X.shape))
        c = self.Q.T @ X
        z = np.exp(1j * w)
        if transpose:   # (A - zI)^-T = Q P (Hr - zI)^-1 P Q^T
            Y = _hess_solve(self.Hr, c[::-1].astype(complex), z)[:, ::-1]
        else:
            Y = _hess_solve(self.H, c.astype(complex), z)
        return np.einsum("ij,wjk->wik", self.Q, Y)

    def gain(self, w: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``v^T (A - e^(jw) I)^-1 u`` over ``w``: ``(Q^T v)^T (H - zI)^-1 (Q^T u)`` on the
        Hessenberg form (the solution vector is never mapped back by ``Q``)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        u = np.asarray(u, dtype=float).ravel()
        v = np.asarray(v, dtype=float).ravel()
        if w.size < 128:
            return self._solve(w, u[:, None], False)[..., 0] @ v
        Y = _hess_solve(self.H, (self.Q.T @ u)[:, None].astype(complex), np.exp(1j * w))
        return Y[..., 0] @ (self.Q.T @ v)


def _minimize(f: Callable[[np.ndarray], np.ndarray], points: int = GRID,
              starts: int = 3, passes: int = 4, sub: int = 9) -> tuple[float, float]:
    """``(min, w_min)`` of ``f`` over ``[0, pi]``: grid, then zoom on the smallest local minima."""
    w = np.linspace(0.0, np.pi, points)
    v = np.asarray(f(w), dtype=float)
    # local minima (ends against their one neighbour), the smallest first (stable: by index)
    left = np.concatenate([[True], v[1:] <= v[:-1]])
    right = np.concatenate([v[:-1] <= v[1:], [True]])
    loc = np.flatnonzero(left & right)
    loc = loc[np.argsort(v[loc], kind="stable")][:starts]
    best_v, best_w = float(v[loc[0]]), float(w[loc[0]])
    step0 = np.pi / (points - 1)
    # the zooms of the starts are independent: one call of f per pass for all starts (f is
    # pointwise in w), then the best is taken in the order start by start, pass by pass
    lo = np.maximum(w[loc] - step0, 0.0)
    hi = np.minimum(w[loc] + step0, np.pi)
    rows = np.arange(loc.size)
    trace_v, trace_w = [], []
    for _ in range(passes):
        grids = np.linspace(lo, hi, sub, axis=1)          # row k: linspace(lo[k], hi[k], sub)
        vals = np.asarray(f(grids.ravel()), dtype=float).reshape(loc.size, sub)
        j = np.argmin(vals, axis=1)
        wj = grids[rows, j]
        trace_v.append(vals[rows, j])
        trace_w.append(wj)
        st = (hi - lo) / (sub - 1)
        lo, hi = np.maximum(wj - st, 0.0), np.minimum(wj + st, np.pi)
    tv = np.array(trace_v).T.tolist()   # start by start, pass by pass
    tw = np.array(trace_w).T.tolist()
    for rv, rw in zip(tv, tw, strict=True):
        for vj, wj in zip(rv, rw, strict=True):
            if vj < best_v:
                best_v, best_w = vj, wj
    return best_v, best_w


def _rho(fam: AffineLoop, s: float) -> float:
    return fam.spectral_radius(float(s))


def _unit(U: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale a rank-r direction to ``||U V||_2 = 1``."""
    n = float(np.linalg.norm(U @ V, 2))
    if not n > 0:
        raise WorkbenchError("direction: zero perturbation")
    return U / n, V


def _zgesv(Z: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """``Z^-1 b`` by LAPACK ``zgesv`` (LU with partial pivoting) and its ``info``."""
    _, _, x, info = scipy.linalg.lapack.zgesv(Z, b, overwrite_a=True, overwrite_b=False)
    return x, int(info)


def _sweep_crossings(A: np.ndarray | _Resolvent, u: np.ndarray, v: np.ndarray,
                     points: int = SWEEP) -> list[tuple[float, float]]:
    """All real ``s`` with ``det(A + s u v^T - e^(jw) I) = 0``, ``w`` in ``[0, pi]``.

    Matrix determinant lemma: ``s = -1 / g(w)``, ``g(w) = v^T (A - e^(jw) I)^-1 u``
    real, i.e. ``w = 0``, ``pi`` or a root of ``Im g`` (sign changes on the sweep
    grid, refined by Brent's method).  ``A`` has no eigenvalue on the circle.

    Returns
    -------
    list of (s, w)
    """
    u = np.asarray(u, dtype=float).ravel()
    v = np.asarray(v, dtype=float).ravel()
    if isinstance(A, _Resolvent):
        return _sweep_crossings_of(A, u, v, points)
    A = np.asarray(A, dtype=float)
    key = (A.shape, A.tobytes(), u.tobytes(), v.tobytes(), int(points))
    hit = _SWEEPS.get(key)
    if hit is None:
        if len(_SWEEPS) >= _SWEEPS_MAX:
            _SWEEPS.clear()
        hit = _SWEEPS[key] = tuple(_sweep_crossings_of(_Resolvent(A), u, v, points))
    return list(hit)


_SWEEPS: dict[tuple, tuple[tuple[float, float], ...]] = {}
"""Crossings of :func:`_sweep_crossings` by the value of ``(A, u, v, points)``: the same
rank-one family recurs (a probe direction that is also a gain-margin direction, the
minimal part of a family reached from two loops), and the same inputs give the same
sweep."""

_SWEEPS_MAX = 512
"""Sweeps remembered per process (the memo is emptied when full)."""


def _sweep_crossings_of(res: _Resolvent, u: np.ndarray, v: np.ndarray, points: int
                        ) -> list[tuple[float, float]]:
    """:func:`_sweep_crossings` on the resolvent ``res`` (flat float ``u``, ``v``)."""
    A = res.A
    uc = u.astype(complex)
    Ac = A.astype(complex)
    AcF = np.asfortranarray(Ac)   # zgesv's own order: no copy per call
    n1 = A.shape[0] + 1

    def g1(t: float) -> complex:
        # A - e^(jt) I formed in place on the diagonal (the same numbers as A - z eye),
        # solved by LAPACK's zgesv directly (what numpy.linalg.solve calls, without its
        # per-call checks: Brent's method calls this ~7 times per root)
        Z = AcF.copy(order="F")
        Z.reshape(-1, order="F")[::n1] -= np.exp(1j * t)
        x, info = _zgesv(Z, uc)
        if info != 0:
            raise np.linalg.LinAlgError(f"A - e^(jw) I singular at w = {t!r} (zgesv info {info})")
        return complex(v @ x)

    w = np.linspace(0.0, np.pi, points)
    g = res.gain(w, u, v)
    out: list[tuple[float, float]] = []
    for wi, gi in ((0.0, g[0]), (np.pi, g[-1])):
        if abs(gi.real) > 0:
            out.append((-1.0 / gi.real, wi))
    im = g.imag
    scale = float(np.max(np.abs(g))) if g.size else 0.0
    # grid points where Im g is exactly 0 (interior), then the brackets of its sign changes
    for i in np.flatnonzero(im[1:-1] == 0.0) + 1:
        if abs(g[i].real) > 0:
            out.append((-1.0 / g[i].real, float(w[i])))
    for i in np.flatnonzero(im[:-1] * im[1:] < 0):
        root = scipy.optimize.brentq(lambda t: g1(t).imag, w[i], w[i + 1], xtol=ROOT_XTOL,
                                     rtol=ROOT_RTOL, maxiter=200)
        gr = g1(root)
        if abs(gr.real) > 1e-300 and abs(gr.imag) <= 1e-6 * max(scale, abs(gr)):
            out.append((-1.0 / gr.real, float(root)))
    return sorted(out)


def _scan(fam: AffineLoop, start: float, rtol: float = 1e-9) -> float:
    """First ``s >= start`` with rho >= 1 (geometric scan + bisection); inf if none."""
    prev = start
    if _rho(fam, start) >= _STRICT:
        return start
    x = start
    while x < SCAN_MAX * start:
        x *= GROW
        if _rho(fam, x) >= _STRICT:
            lo, hi = prev, x
            while hi - lo > rtol * hi:
                mid = 0.5 * (lo + hi)
                if _rho(fam, mid) >= _STRICT:
                    hi = mid
                else:
                    lo = mid
            return hi
        prev = x
    return math.inf


def _fam_crossings(fam: AffineLoop, points: int = SWEEP) -> list[tuple[float, float]]:
    """Rank-one sweep on the minimal part of the family (same transfer function ``g``)."""
    if fam.co_dim == 0:
        return []
    return _sweep_crossings(fam.B0, fam.U1[:, 0], fam.V1[0], points=points)


def _first_crossing(lp: _Loop, fam: AffineLoop, U: np.ndarray, V: np.ndarray,
                    bound: float) -> tuple[float, str]:
    """Smallest ``s > 0`` with a pole of ``A_c + s U V`` on the circle, and the method."""
    if U.shape[1] == 1:
        pos = [s for s, _ in _fam_crossings(fam, lp.sweep) if s > 0]
        return (min(pos) if pos else math.inf), "determinant sweep (rank 1)"
    if fam.co_dim <= QEP_MAX:
        cr, method = unit_circle_crossings(fam)
        pos = [c.gain for c in cr if c.gain > 0]
        return (min(pos) if pos else math.inf), method
    return _scan(fam, bound), "scan+bisection of the exact radius"


def _probe(lp: _Loop, name: str, U: np.ndarray, V: np.ndarray, bound: float,
           crossing: float | None = None, method: str | None = None) -> dict[str, Any]:
    """Exact radii at ``BELOW * bound`` and the first crossing of one direction."""
    fam = _family(lp, U, V)
    rhos = [float(x) for x in fam.spectral_radii([f * bound for f in BELOW])]
    if crossing is None:
        crossing, method = _first_crossing(lp, fam, U, V, bound)
    return {
        "direction": name, "rank": int(U.shape[1]), "co_dim": int(fam.co_dim),
        "rho_below": rhos, "max_rho_below": max(rhos), "stable_below": max(rhos) < _STRICT,
        "crossing": float(crossing), "ratio": float(crossing / bound) if bound > 0 else math.inf,
        "method": method, "_U": U, "_V": V,
    }


def _design_doc(case: Case, P: int, M: int, lam: float, observer: str) -> dict[str, Any]:
    return {"system": case.name, "source": case.source, "category": case.category,
            "plant": case.plant, "model": model_doc(case.model), "P": P, "M": M, "lam": lam,
            "observer": observer}


def _rand_dir(rng: np.random.Generator, N: int, r: int) -> tuple[np.ndarray, np.ndarray]:
    return _unit(rng.normal(size=(N, r)), rng.normal(size=(r, N)))


def _slow_dphi(lp: _Loop, rng: np.random.Generator) -> np.ndarray:
    """Random change of the slow coefficients (last row of Phi), unit norm."""
    _, cols = lp.slow_rows()
    d = np.zeros(lp.loop.model.nx)
    d[cols] = rng.normal(size=cols.size)
    return d / np.linalg.norm(d)


def _rel_dtheta(lp: _Loop, rng: np.random.Generator) -> np.ndarray:
    """Random relative step-coefficient errors ``dS_i = e_i |S_i|``, unit norm."""
    S = lp.loop.model.theta[:, 0]
    d = rng.normal(size=S.size) * np.abs(S)
    return d / np.linalg.norm(d)


def _dphi_factors(lp: _Loop, dphi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Delta A_c`` of a last-row change ``dphi`` (any scale): ``stack e_last [dphi, 0]``."""
    last, _ = lp.slow_rows()
    U = lp.stack[:, [last]]
    V = np.concatenate([dphi, np.zeros(lp.loop.model.nx)])[None]
    return U, V


def _dtheta_factors(lp: _Loop, dtheta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Delta A_c`` of a fast-dynamics change ``dtheta``: ``stack dtheta [-K, K]``."""
    return lp.stack @ dtheta[:, None], lp.KK


def _worst_real(A: np.ndarray, w: float, left: np.ndarray | None = None
                ) -> tuple[float, np.ndarray, np.ndarray]:
    """Smallest singular triple of ``A - e^(jw) I`` (``left``: of ``(A - e^(jw) I)^-1 left``).

    Returns ``(sigma, u, v)`` such that ``-sigma u v^H`` (no ``left``) or ``-v u^H /
    sigma_max`` (with ``left``) puts a pole at ``e^(jw)``.
    """
    N = A.shape[0]
    real = w == 0.0 or w == np.pi
    z = (1.0 if w == 0.0 else -1.0) if real else np.exp(1j * w)
    Z = A - z * np.eye(N)
    if left is None:
        Uu, s, Vh = np.linalg.svd(Z)
        return float(s[-1]), Uu[:, -1], Vh[-1].conj()
    MB = np.linalg.solve(Z, left if real else left.astype(complex))
    Uu, s, Vh = np.linalg.svd(MB)
    return float(s[0]), Uu[:, 0], Vh[0].conj()


def _realify(x: np.ndarray) -> np.ndarray:
    """A vector of a real singular triple (``w = 0, pi``): already real, as float."""
    return np.real(x).astype(float)


def _fn(claim_id: str) -> str:
    return claim_id.replace(".", "_")




def _ratio_stats(ratios: Sequence[float]) -> dict[str, Any]:
    fin = sorted(r for r in ratios if math.isfinite(r))
    if not ratios:
        return {"count": 0}
    return {"count": len(ratios), "finite": len(fin), "beyond_scan": len(ratios) - len(fin),
            "min": fin[0] if fin else None, "median": fin[len(fin) // 2] if fin else None,
            "max": fin[-1] if fin else None}


# =======================================================================================
# Theorem 6.2: ||dA_c|| ||M(w)|| < 1
# =======================================================================================


def _rb_unstructured(A: np.ndarray, points: int = GRID) -> tuple[float, float]:
    def f(w):
        return np.linalg.svd(_shifted(A, w), compute_uv=False)[..., -1]

    return _minimize(f, points)


def _thm6_2_design(case: Case, P: int, M: int, lam: float, observer: str,
                   rng: np.random.Generator) -> dict[str, Any]:
    doc = _design_doc(case, P, M, lam, observer)
    lp = _case_loop(case, P, M, lam, observer)
    doc["nominal_rho"] = lp.loop.spectral_radius
    if lp.loop.verdict != "stable":
        return {**doc, "skipped": f"nominal loop {lp.loop.verdict}"}
    bound, wstar = _rb_unstructured(lp.A, _points(case))
    doc.update(bound=bound, w_star=wstar)
    dirs: list[tuple[str, np.ndarray, np.ndarray]] = []
    for w in (0.0, np.pi):
        _, u, v = _worst_real(lp.A, w)
        dirs.append((f"worst(w={w:.4g})", -_realify(u)[:, None], _realify(v)[None]))
    if 1e-6 < wstar < np.pi - 1e-6:
        _, u, v = _worst_real(lp.A, wstar)
        U = -np.column_stack([u.real, u.imag])
        V = np.vstack([v.real, v.imag])
        dirs.append(("worst(w*) real part", *_unit(U, V)))
    dirs.append(("random rank 1", *_rand_dir(rng, lp.N, 1)))
    dirs.append(("random rank 1", *_rand_dir(rng, lp.N, 1)))
    dirs.append(("random rank 2", *_rand_dir(rng, lp.N, 2)))
    dirs.append(("plant dphi (slow)", *_unit(*_dphi_factors(lp, _slow_dphi(lp, rng)))))
    dirs.append(("plant dtheta (fast)", *_unit(*_dtheta_factors(lp, _rel_dtheta(lp, rng)))))
    doc["_lp"] = lp
    doc["probes"] = [_probe(lp, name, *_unit(U, V), bound) for name, U, V in dirs]
    return doc


def _recheck_bound(doc: dict[str, Any], compute: Callable[[_Loop], float]) -> None:
    """Re-check apparent violations on the fine grid (a grid minimum can miss a narrow dip)."""
    bad = [p for p in doc.get("probes", []) if not p["stable_below"]]
    if not bad:
        return
    lp = doc["_lp"]
    fine = compute(lp)
    doc["bound_fine_grid"] = fine
    if fine < doc["bound"]:
        for p in bad:
            fam = _family(lp, p["_U"], p["_V"])
            p["rho_below_fine"] = [_rho(fam, f * fine) for f in BELOW]
            if max(p["rho_below_fine"]) < _STRICT:
                p["stable_below"] = True
                p["grid_artefact"] = True


def _violation_cx(claim_id: str, doc: Mapping[str, Any], p: Mapping[str, Any],
                  quantity: str) -> dict[str, Any]:
    i = int(np.argmax(p["rho_below"]))
    return {
        "claim": claim_id, **{k: doc[k] for k in ("system", "source", "category", "plant",
                                                   "model", "P", "M", "lam", "observer")},
        "bounded_quantity": quantity, "bound": doc["bound"], "direction": p["direction"],
        "U": p["_U"], "V": p["_V"], "size": BELOW[i] * doc["bound"],
        "size_over_bound": BELOW[i], "rho": p["rho_below"][i], "nominal_rho": doc["nominal_rho"],
        "note": "Delta A_c = size * U V (rank of U); the size is below the bound",
        "rerun": f"from studies.claims.ch6 import recheck_{_fn(claim_id)}; "
                 f"recheck_{_fn(claim_id)}(counterexample)",
    }


def _sweep_designs(kind: str, index: int, rng: np.random.Generator, design, inspect
                   ) -> dict[str, Any]:
    """The unit skeleton of thm6.2 / cor6.1 / cor6.2: every design of one system.

    ``design(case, P, M, lam, obs, rng)`` builds a design record; for a design with
    probes, ``inspect(d, found)`` looks at them and fills ``found`` (``violation``,
    ``printed``: the first counterexample of each kind).  DMC observers are skipped
    on plants that are not stable, and a random system stops at its first design
    with probes (one stable design per random system).
    """
    case = _case(kind, index, rng)
    rows, found = [], {"violation": None, "printed": None}
    for P, M, lam, obs in case.designs:
        if obs == "dmc" and case.category != "stable":
            continue
        d = design(case, P, M, lam, obs, rng)
        if "probes" in d:
            inspect(d, found)
            d["probes"] = [public(p) for p in d["probes"]]
        rows.append(public(d))
        if kind == "random" and "probes" in d:
            break
    return {"system": case.name, "category": case.category, "designs": rows, **found}


def _unit_thm6_2(kind: str, index: int, rng: np.random.Generator) -> dict[str, Any]:
    def inspect(d, found):
        _recheck_bound(d, lambda lp: _rb_unstructured(lp.A, FINE_GRID)[0])
        for p in d["probes"]:
            if not p["stable_below"] and found["violation"] is None:
                found["violation"] = _violation_cx("thm6.2", d, p, "||Delta A_c||_2")

    out = _sweep_designs(kind, index, rng, _thm6_2_design, inspect)
    del out["printed"]
    return out


def _designs(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    return [d for r in records for d in r["designs"]]


def _probes(designs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    return [p for d in designs for p in d.get("probes", [])]


@split_claim(
    "thm6.2",
    source="sec. 6.3.2 (OCR lines ~2786-2806), Theorem 6.2 and its proof",
    statement="The perturbed system X(k+1) = (A_c + Delta A_c) X(k) is asymptotically stable "
              "if 1. the nominal system is asymptotically stable and 2. ||Delta A_c(w)|| "
              "||M(w)|| < 1 for w >= 0, where M(w) = (A_c - e^{jw} I)^-1.",
    thesis=_n_thesis, unit=_unit_thm6_2, chunk=10,
)
def _combine_thm6_2(thesis: Sequence[Any], rand: Sequence[Any], n_random: int) -> ClaimResult:
    dt, dr = _designs(thesis), _designs(rand)
    pt, pr = _probes(dt), _probes(dr)
    viol = [r["violation"] for r in [*thesis, *rand] if r["violation"] is not None]
    worst = [p for p in pt + pr if p["direction"].startswith("worst(w=")]
    tight = [p for p in worst if abs(p["ratio"] - 1.0) <= 1e-6]
    by_dir: dict[str, list[float]] = {}
    for p in pt + pr:
        by_dir.setdefault(p["direction"], []).append(p["ratio"])
    own = next(d for d in dt if d["system"] == "sec6.3.4" and (d["P"], d["M"], d["lam"])
               == (8, 1, 0.0))
    evidence: dict[str, Any] = {
        "method": _method(),
        "bound": "RB = min_w sigma_min(A_c - e^{jw} I) = 1 / max_w ||M(w)||_2 (the unstructured "
                 "bound of Table 6.2); condition 2 is ||Delta A_c||_2 < RB",
        "directions": "worst-case real rank one -sigma u v^T from the smallest singular triple "
                      "of A_c - I and A_c + I (a pole exactly at +1 / -1 at size sigma), the "
                      "real part of the complex worst case at w*, random rank 1 and 2, and the "
                      "plant mismatches dphi (slow coefficients) and dtheta (relative step "
                      "errors) through eq. 6.1; each scaled to ||Delta A_c||_2 = size",
        "sizes_below_bound": list(BELOW),
        "designs": {"thesis": len(dt), "thesis_stable": sum(1 for d in dt if "probes" in d),
                    "random": len(dr), "random_stable": sum(1 for d in dr if "probes" in d),
                    "random_systems": len(rand)},
        "probes": len(pt) + len(pr),
        "violations": len(viol),
        "conservativeness_actual_over_bound": {k: _ratio_stats(v) for k, v in by_dir.items()},
        "tight_worst_case_probes": f"{len(tight)}/{len(worst)}",
        "sec6.3.4_P8_M1_lam0": {k: own.get(k) for k in ("bound", "w_star", "nominal_rho",
                                                         "probes")},
        "thesis_designs": dt,
        "random_worst_ratio": min((p["ratio"] for p in pr), default=None),
    }
    if viol:
        evidence["counterexample"] = viol[0]
        cx = viol[0]
        return ClaimResult("fails", f"{cx['system']} P = {cx['P']}, M = {cx['M']}: "
                           f"||Delta A_c|| = {fmt(cx['size_over_bound'])} RB gives rho "
                           f"{fmt(cx['rho'])}", evidence)
    fin = [p["ratio"] for p in pt + pr if math.isfinite(p["ratio"])]
    return ClaimResult(
        "holds",
        f"no perturbation below RB destabilised ({len(pt) + len(pr)} directions x "
        f"{len(BELOW)} sizes up to 0.999 RB on {evidence['designs']['thesis_stable']} thesis "
        f"and {evidence['designs']['random_stable']} random designs); the real worst case at "
        f"w = 0 / pi is tight in {len(tight)}/{len(worst)} probes; actual/RB from "
        f"{fmt(min(fin))} to {fmt(max(fin))} (median {fmt(sorted(fin)[len(fin) // 2])})",
        evidence)


def _method() -> dict[str, Any]:
    return {
        "loop": "eq. 6.1 loop [X; Xbar] of workbench.analysis.robustness.nominal_loop (DMC "
                "observer for stable plants, deadbeat otherwise)",
        "exact_radius": "affine family A_c + s U V: fixed poles exact (closed_loop_poles and the "
                        "exact observer poles, outside the Kalman part seen by U, V), moving "
                        "poles eig of the compression (workbench.base.affine.affine_split)",
        "first_crossing": "rank 1: determinant-lemma sweep s = -1/g(w), g = v^T (A_c - e^{jw} "
                          f"I)^-1 u, {SWEEP} points + Brent; higher rank: Stein QEP "
                          f"(co_dim <= {QEP_MAX}) else geometric scan x{GROW} + bisection",
        "bounds": f"{GRID}-point grid on [0, pi] + zoom on the 4 smallest local minima; an "
                  f"apparent violation is re-checked with {FINE_GRID} points",
        "stable": "exact spectral radius < 1",
    }


# =======================================================================================
# Theorem 6.1: homotopy invertibility
# =======================================================================================

FACTORS_61: tuple[float, ...] = (0.5, 0.99, 1.01, 2.0, 5.0)
"""Homotopy sizes tried, as multiples of the first crossing along the direction."""


def _thm6_1_design(case: Case, P: int, M: int, lam: float, observer: str,
                   rng: np.random.Generator) -> dict[str, Any]:
    doc = _design_doc(case, P, M, lam, observer)
    lp = _case_loop(case, P, M, lam, observer)
    doc["nominal_rho"] = lp.loop.spectral_radius
    doc["nominal_verdict"] = lp.loop.verdict
    if lp.loop.verdict == "marginal":
        return {**doc, "skipped": "nominal loop marginal (a pole on the circle: eq. 6.8 fails "
                                  "at s = 0)"}
    th = lp.loop.model.theta[:, 0]
    dirs = [
        ("plant dphi (slow)", *_unit(*_dphi_factors(lp, _slow_dphi(lp, rng)))),
        ("plant dtheta (fast)", *_unit(*_dtheta_factors(lp, _rel_dtheta(lp, rng)))),
        ("plant gain dk (dtheta = dk theta)", *_unit(*_dtheta_factors(lp, th))),
        ("random rank 1", *_rand_dir(rng, lp.N, 1)),
    ]
    cases = []
    for name, U, V in dirs:
        fam = _family(lp, U, V)
        pos = sorted(s for s, _ in _fam_crossings(fam, lp.sweep) if s > 0)
        first = pos[0] if pos else math.inf
        agree = None
        if math.isfinite(first):
            poles = fam.poles(first)
            agree = float(np.min(np.abs(np.abs(poles) - 1.0)))
        sizes = [f * first for f in FACTORS_61] if math.isfinite(first) else [1.0, 10.0, 100.0]
        refined = False
        for s in sizes:
            inside = [c for c in pos if c <= s]
            rho = _rho(fam, s)
            if (not inside and rho >= _STRICT and not refined and fam.co_dim
                    and lp.loop.verdict == "stable"):
                # would contradict eq. 6.8 => stability: make sure no crossing fell between
                # sweep points
                pos = sorted(c for c, _ in _sweep_crossings(
                    fam.B0, fam.U1[:, 0], fam.V1[0], points=FINE_SWEEP) if c > 0)
                refined = True
                inside = [c for c in pos if c <= s]
            cases.append({
                "direction": name, "size": s, "first_crossing": first,
                "crossings_in_homotopy": len(inside), "condition": not inside,
                "rho_end": rho, "stable_end": rho < _STRICT,
                "crossing_pole_distance_to_circle": agree, "_U": U, "_V": V,
            })
    doc["cases"] = cases
    return doc


def _cx_61(doc: Mapping[str, Any], c: Mapping[str, Any], kind: str) -> dict[str, Any]:
    return {
        "claim": "thm6.1", "kind": kind,
        **{k: doc[k] for k in ("system", "source", "category", "plant", "model", "P", "M", "lam",
                               "observer", "nominal_rho", "nominal_verdict")},
        "direction": c["direction"], "U": c["_U"], "V": c["_V"], "size": c["size"],
        "homotopy": "A_c(e) = A_c + e * size * U V, e in [0, 1]",
        "crossings_in_homotopy": c["crossings_in_homotopy"], "rho_end": c["rho_end"],
        "rerun": "from studies.claims.ch6 import recheck_thm6_1; "
                 "recheck_thm6_1(counterexample)",
    }


def _unit_thm6_1(kind: str, index: int, rng: np.random.Generator) -> dict[str, Any]:
    case = _case(kind, index, rng)
    rows, viol, printed = [], None, None
    stable_done = False
    for P, M, lam, obs in case.designs:
        probe = obs == "dmc" and case.category != "stable"
        if kind == "random" and stable_done and not probe:
            continue
        d = _thm6_1_design(case, P, M, lam, obs, rng)
        for c in d.get("cases", []):
            if d["nominal_verdict"] == "stable":
                if c["condition"] and not c["stable_end"] and viol is None:
                    viol = _cx_61(d, c, "violation")
            elif c["condition"] and not c["stable_end"] and printed is None:
                cand = _cx_61(d, c, "printed form (no nominal stability)")
                # thesis cases: confirmed by a fine re-sweep; random ones are kept unconfirmed
                # (the combine step prefers a confirmed one)
                cand["fine_sweep_confirmed"] = bool(
                    case.thesis and recheck_thm6_1(cand, points=FINE_SWEEP)["condition"])
                if cand["fine_sweep_confirmed"] or not case.thesis:
                    printed = cand
        if d.get("nominal_verdict") == "stable" and "cases" in d:
            stable_done = True
        d["cases"] = [public(c) for c in d.get("cases", [])]
        rows.append(public(d))
    return {"system": case.name, "category": case.category, "designs": rows, "violation": viol,
            "printed": printed}


@split_claim(
    "thm6.1",
    source="sec. 6.3.2 (OCR lines ~2766-2782), Theorem 6.1 (eq. 6.8) and its proof",
    statement="The perturbed system in (6.7) is asymptotically stable if (A_c(eps) - e^{jw} I) "
              "is invertible for all w >= 0 and eps in [0, 1], i.e. det(A_c(eps) - e^{jw} I) "
              "!= 0, where A_c(eps) is a continuous matrix function of eps with A_c(0) = A_c, "
              "A_c(1) = A_c + Delta A_c.",
    thesis=_n_thesis, unit=_unit_thm6_1, chunk=10,
)
def _combine_thm6_1(thesis: Sequence[Any], rand: Sequence[Any], n_random: int) -> ClaimResult:
    recs = [*thesis, *rand]
    ds = _designs(recs)
    cases_s = [c for d in ds if d.get("nominal_verdict") == "stable" for c in d["cases"]]
    cases_u = [c for d in ds if d.get("nominal_verdict") == "unstable" for c in d["cases"]]
    cond = [c for c in cases_s if c["condition"]]
    reenter = [c for c in cases_s if not c["condition"] and c["stable_end"]]
    viol = [r["violation"] for r in recs if r["violation"] is not None]
    printed = sorted((r["printed"] for r in recs if r["printed"] is not None),
                     key=lambda c: not c["fine_sweep_confirmed"])   # confirmed first (stable)
    agree = [c["crossing_pole_distance_to_circle"] for c in cases_s + cases_u
             if c["crossing_pole_distance_to_circle"] is not None]
    evidence: dict[str, Any] = {
        "method": {**_method(), "homotopy": "straight line A_c + e * size * U V, e in [0, 1], "
                   "for rank-one plant-mismatch directions (dphi slow, dtheta fast, gain) and "
                   "a random one; the condition (eq. 6.8 on the whole homotopy) is evaluated "
                   "by the determinant sweep (no eigenvalues), the conclusion by the exact "
                   "radius at e = 1; sizes " + ", ".join(f"{f:g}" for f in FACTORS_61)
                   + " x the first crossing"},
        "nominally_stable": {"cases": len(cases_s), "condition_true": len(cond),
                             "condition_true_but_unstable": len(viol),
                             "condition_false_yet_stable_end": len(reenter)},
        "nominally_unstable": {"cases": len(cases_u),
                               "condition_true_and_unstable": sum(
                                   1 for c in cases_u if c["condition"] and not c["stable_end"])},
        "sweep_vs_exact_poles": {"max_distance_to_circle_at_first_crossing": max(agree,
                                                                                 default=None),
                                 "cases": len(agree)},
        "thesis_designs": [d for d in _designs(thesis)],
        "random_systems": len(rand),
    }
    if viol:
        evidence["counterexample"] = viol[0]
        return ClaimResult("fails", f"condition (6.8) holds along the homotopy but the loop is "
                           f"unstable: {viol[0]['system']}", evidence)
    crossed = [c for c in cases_s if not c["condition"]]
    tail = (f"{len(cond)} nominally stable homotopies satisfy (6.8) and all end stable; of the "
            f"{len(crossed)} that meet the circle {len(reenter)} end stable again (sufficient, "
            f"not necessary)")
    if printed:
        cx = printed[0]
        evidence["printed_form_counterexample"] = cx
        evidence["correction"] = (
            "Add condition 1 of Theorem 6.2: the nominal A_c is asymptotically stable (the "
            "proof starts the homotopy inside the unit circle; sec. 6.3.1 calls it the usual "
            "assumption). Without it (6.8) can hold along the whole homotopy of an unstable "
            "A_c, whose perturbation then stays unstable (printed_form_counterexample). For "
            "real matrices w in [0, pi] suffices.")
        return ClaimResult(
            "holds-with-correction",
            f"with a stable nominal loop: {tail}; as printed (no nominal stability) false, "
            f"e.g. {cx['system']} with the DMC observer (nominal rho "
            f"{fmt(cx['nominal_rho'])}): (6.8) holds, end rho {fmt(cx['rho_end'])}", evidence)
    return ClaimResult("holds", tail, evidence)


def recheck_thm6_1(counterexample: Mapping[str, Any], points: int = SWEEP) -> dict[str, Any]:
    """Re-run a ``thm6.1`` counterexample (violation or printed form) from its JSON.

    Rebuilds the model (``DualModel.from_step(theta, n, r)``), the design and the
    nominal loop, sweeps the determinant of the homotopy ``A_c + e size U V``
    (``points`` frequencies) and recomputes the exact radii at ``e = 0`` and ``e = 1``.

    Returns
    -------
    dict
        ``nominal_rho``, ``rho_end``, ``crossings_in_homotopy``, ``condition`` (no
        crossing for ``e`` in ``[0, 1]``) and ``violated`` (condition true, end not
        stable).
    """
    lp, U, V, size = _recheck_setup(counterexample)
    fam = _family(lp, U, V)
    pos = [] if not fam.co_dim else [
        s for s, _ in _sweep_crossings(fam.B0, fam.U1[:, 0], fam.V1[0], points=points)
        if 0 < s <= size]
    rho = _rho(fam, size)
    return {"nominal_rho": lp.loop.spectral_radius, "rho_end": rho,
            "crossings_in_homotopy": len(pos), "condition": not pos,
            "violated": (not pos) and rho >= _STRICT}


def _recheck_setup(cx: Mapping[str, Any]) -> tuple[_Loop, np.ndarray, np.ndarray, float]:
    if not isinstance(cx, Mapping):
        raise WorkbenchError(f"counterexample: expected a mapping, got {type(cx).__name__}")
    for key in ("model", "P", "M", "lam", "observer", "U", "V", "size"):
        if key not in cx:
            raise WorkbenchError(f"counterexample: missing key {key!r}")
    model = rebuild_model(cx["model"])
    lp = _make_loop(model, int(cx["P"]), int(cx["M"]), float(cx["lam"]), str(cx["observer"]))
    U = np.atleast_2d(np.asarray(cx["U"], dtype=float))
    V = np.atleast_2d(np.asarray(cx["V"], dtype=float))
    if U.shape[0] != lp.N:
        U = U.T
    return lp, U, V, float(cx["size"])


def _recheck_generic(cx: Mapping[str, Any]) -> dict[str, Any]:
    lp, U, V, size = _recheck_setup(cx)
    rho = _rho(_family(lp, U, V), size)
    bound = float(cx["bound"])
    return {"nominal_rho": lp.loop.spectral_radius, "size": size, "bound": bound,
            "size_below_bound": size < bound, "rho": rho,
            "violated": size < bound and rho >= _STRICT}


def recheck_thm6_2(counterexample: Mapping[str, Any]) -> dict[str, Any]:
    """Re-run a ``thm6.2`` counterexample: exact radius of ``A_c + size U V`` and the bound.

    Returns
    -------
    dict
        ``nominal_rho``, ``size``, ``bound`` (as stored), ``rho``, ``violated``
        (size below the bound, loop not stable) and ``bound_recomputed``.
    """
    out = _recheck_generic(counterexample)
    lp, *_ = _recheck_setup(counterexample)
    out["bound_recomputed"] = _rb_unstructured(lp.A, FINE_GRID)[0]
    return out


# =======================================================================================
# Corollary 6.1: Delta A_c = B E, ||E|| ||M B|| < 1
# =======================================================================================


def _nMB(lp: _Loop, B: np.ndarray, printed: bool) -> Callable[[np.ndarray], np.ndarray]:
    """``w -> ||M(w) B||`` (corrected) or ``||B M(w)||`` (printed) over a frequency array."""
    res = lp.res
    C = rb._twin_half(B)
    if C is not None and printed:
        # B M = C [I, I] M = C X^T with X = M^T [I; I]; ||C Y|| = ||R Y||, C = Q R
        J = np.vstack([np.eye(C.shape[1])] * 2)
        R = np.linalg.qr(C, mode="r")

    def f(w):
        if C is not None and printed:
            X = res.solve(w, J, transpose=True)
            return rb._sigma_max(R[None] @ np.swapaxes(X, -1, -2))
        if C is not None:   # B = [C, C]: ||M B|| = sqrt(2) ||M C||
            return rb._sigma_max(res.solve(w, C)) * math.sqrt(2.0)
        # B M = (M^T B^T)^T: the transposed resolvent, same singular values
        X = res.solve(w, B.T, transpose=True) if printed else res.solve(w, B)
        return rb._sigma_max(X)

    return f


def _cor6_1_bounds(lp: _Loop, points: int = GRID) -> dict[str, tuple[float, float]]:
    B = lp.loop.B
    out = {}
    for key, printed in (("general", False), ("general_printed", True)):
        f = _nMB(lp, B, printed)
        v, w = _minimize(lambda ws, f=f: 1.0 / f(ws), points)
        out[key] = (v, w)
    nK = lp.loop.norm_K
    out["theta"] = (out["general"][0] / nK, out["general"][1]) if nK > 0 else (math.inf, 0.0)
    out["delay"] = out["theta"]
    A = lp.A
    v, w = _minimize(lambda ws: np.linalg.svd(_shifted(A, ws), compute_uv=False)[..., -1]
                     / np.sqrt(2.0), points)
    out["phi"] = (v, w)
    th = lp.loop.model.theta
    b = lp.stack @ th
    c = lp.KK
    nc = float(np.linalg.norm(c))

    def fg(ws):
        Mb = lp.res.solve(ws, b)[..., 0]
        return 1.0 / (np.linalg.norm(Mb, axis=-1) * nc)

    out["gain"] = _minimize(fg, points)
    return out


def _gain_margins(lp: _Loop, cross_check: bool) -> tuple[float, float, dict[str, Any]]:
    """Exact gain margins ``(up, down)`` of the eq. 6.1 loop from the determinant sweep.

    ``dtheta = dk theta`` is the rank-one direction ``stack theta [-K, K]``; with
    ``cross_check`` the library's Stein-QEP margins (:func:`gain_margins`) are compared.
    """
    U, V = _dtheta_factors(lp, lp.loop.model.theta[:, 0])
    cr = [s for s, _ in _fam_crossings(_family(lp, U, V), lp.sweep)]
    up = min((s for s in cr if s > 0), default=math.inf)
    dn = max((s for s in cr if s < 0), default=-math.inf)
    doc: dict[str, Any] = {"up": up, "down": dn}
    if cross_check:
        gm = gain_margins(lp.ctrl, lp.observer)
        doc["library_up"], doc["library_down"] = gm.gain_margin_up, gm.gain_margin_down
        doc["max_deviation"] = max(
            abs(a - b) / max(1.0, abs(b)) if math.isfinite(a) and math.isfinite(b) else
            (0.0 if a == b else math.inf)
            for a, b in ((up, gm.gain_margin_up), (dn, gm.gain_margin_down)))
    return up, dn, doc


def _cor6_1_design(case: Case, P: int, M: int, lam: float, observer: str,
                   rng: np.random.Generator) -> dict[str, Any]:
    doc = _design_doc(case, P, M, lam, observer)
    lp = _case_loop(case, P, M, lam, observer)
    doc["nominal_rho"] = lp.loop.spectral_radius
    if lp.loop.verdict != "stable":
        return {**doc, "skipped": f"nominal loop {lp.loop.verdict}"}
    bd = _cor6_1_bounds(lp, _points(case))
    doc["bounds"] = {k: {"min": v[0], "w": v[1]} for k, v in bd.items()}
    if case.thesis:   # cross-check against the library's bounds (thesis cases only)
        lib = rb.robustness_bounds(lp.loop, ("general", "phi", "theta", "gain"),
                                   rb.frequency_grid(GRID))
        doc["library_bounds"] = {k: c.min for k, c in lib.items()}
    B = lp.loop.B
    m = lp.loop.model
    # factorisation check against the independently assembled perturbed loop
    dphi = _slow_dphi(lp, rng) * 1e-3
    dth = _rel_dtheta(lp, rng) * 1e-3
    em = rb.error_matrices(lp.loop, "general", delta_phi=dphi, delta_theta=dth)
    dA = rb.perturbed_loop(lp.loop, delta_phi=dphi, delta_theta=dth) - lp.A
    nA = float(np.linalg.norm(dA, 2))
    doc["factorisation"] = {
        "||B E - dA_c|| / ||dA_c||": float(np.linalg.norm(em.B @ em.E - dA, 2)) / nA,
        "||E B - dA_c|| / ||dA_c||": float(np.linalg.norm(em.E @ em.B - dA, 2)) / nA,
    }
    probes = []
    RBg, RBp = bd["general"][0], bd["general_printed"][0]
    for w in (0.0, np.pi):
        sig, u, v = _worst_real(lp.A, w, left=B)
        u, v = _realify(u), _realify(v)
        U, V = -(B @ v)[:, None], u[None]          # E = -v u^T (||E|| = 1), dA = B E
        p = _probe(lp, f"worst E (w={w:.4g})", U, V, RBg, crossing=1.0 / sig,
                   method="exact: pole at e^{jw} when ||E|| = 1/||M(w) B||")
        p["kind"] = "general"
        probes.append(p)
    wstar = bd["general"][1]
    if 1e-6 < wstar < np.pi - 1e-6:
        _, u, v = _worst_real(lp.A, wstar, left=B)
        El, Er = np.column_stack([v.real, v.imag]), np.vstack([u.real, u.imag])
        nE = float(np.linalg.norm(El @ Er, 2))
        p = _probe(lp, "worst E (w*) real part", -(B @ El) / nE, Er, RBg)
        p["kind"] = "general"
        probes.append(p)
    # Table 6.1 structured errors, each scaled in its own bounded quantity
    last, _ = lp.slow_rows()
    e_l = np.zeros(m.nx)
    e_l[last] = 1.0
    dph, dth = _slow_dphi(lp, rng), _rel_dtheta(lp, rng)
    Eg = rb.error_matrices(lp.loop, "general", delta_phi=dph, delta_theta=dth)
    Ug = lp.stack @ np.column_stack([e_l, dth])
    Vg = np.vstack([np.concatenate([dph, np.zeros(m.nx)]), lp.KK])
    p = _probe(lp, "Table 6.1 general (dphi, dtheta)", Ug / Eg.E_norm, Vg, RBg)
    p["kind"] = "general"
    probes.append(p)
    U, V = _dtheta_factors(lp, _rel_dtheta(lp, rng))
    p = _probe(lp, "Table 6.1 theta (||dtheta|| = size)", U, V, bd["theta"][0])
    p["kind"] = "theta"
    probes.append(p)
    U, V = _dphi_factors(lp, _slow_dphi(lp, rng))
    p = _probe(lp, "Table 6.1 phi (||dphi|| = size)", U, V, bd["phi"][0])
    p["kind"] = "phi"
    probes.append(p)
    up, dn, gdoc = _gain_margins(lp, case.thesis)
    doc["gain_margins"] = gdoc
    Ub, Vb = _dtheta_factors(lp, m.theta[:, 0])
    for sign, margin in ((1.0, up), (-1.0, -dn)):
        p = _probe(lp, f"Table 6.1 gain (dk = {'+' if sign > 0 else '-'}size)", Ub, sign * Vb,
                   bd["gain"][0], crossing=margin, method="exact gain margin (determinant "
                   "sweep; Stein QEP cross-check on thesis cases)")
        p["kind"] = "gain"
        probes.append(p)
    doc["delay"] = []
    for dd in range(1, min(max_delay(m, 6), 6) + 1):
        q = float(np.linalg.norm(rb.delay_error(m, dd)))
        row: dict[str, Any] = {"delta_d": dd, "||Phi_s C_d||": q, "in_scope": q < bd["delay"][0]}
        if row["in_scope"]:   # the exact loop is needed only where the bound applies
            ml = mismatch_loop(lp.ctrl, observer, delay=dd)
            row.update(rho=ml.spectral_radius, stable=ml.spectral_radius < _STRICT)
        doc["delay"].append(row)
    for p in probes:
        p["printed_bound"] = RBp if p["kind"] == "general" else None
        p["printed_violated"] = bool(p["kind"] == "general" and p["crossing"] < RBp * (1 - 1e-9))
    doc["_lp"] = lp
    doc["bound"] = RBg
    doc["probes"] = probes
    return doc


def _past_crossing(fam: AffineLoop, crossing: float, bound: float) -> tuple[float, float]:
    """A size between the first crossing and a (printed) bound above it, most unstable first."""
    best = None
    for f in (0.5, 0.1, 0.001):
        size = crossing + f * (bound - crossing)
        rho = _rho(fam, size)
        if best is None or rho > best[1]:
            best = (size, rho)
    return best


def _printed_cx_61(doc: Mapping[str, Any], p: Mapping[str, Any]) -> dict[str, Any]:
    lp = doc["_lp"]
    RBp = p["printed_bound"]
    size, rho = _past_crossing(_family(lp, p["_U"], p["_V"]), p["crossing"], RBp)
    return {
        "claim": "cor6.1", "kind": "printed form ||E|| ||B M|| < 1",
        **{k: doc[k] for k in ("system", "source", "category", "plant", "model", "P", "M", "lam",
                               "observer", "nominal_rho")},
        "direction": p["direction"], "U": p["_U"], "V": p["_V"], "size": size,
        "bound": RBp, "bound_corrected": doc["bound"], "rho": rho,
        "note": "Delta A_c = size * U V = B E with ||E||_2 = size < 1 / max_w ||B M(w)||",
        "rerun": "from studies.claims.ch6 import recheck_cor6_1; "
                 "recheck_cor6_1(counterexample)",
    }


def _unit_cor6_1(kind: str, index: int, rng: np.random.Generator) -> dict[str, Any]:
    def inspect(d, found):
        lp = d["_lp"]
        for p in d["probes"]:
            if not p["stable_below"]:
                fam = _family(lp, p["_U"], p["_V"])
                fine = _cor6_1_bounds(lp, FINE_GRID)[p["kind"]][0]
                p["bound_fine_grid"] = fine
                base = {"general": d["bound"]}.get(p["kind"], d["bounds"][p["kind"]]["min"])
                if fine < base and max(_rho(fam, f * fine) for f in BELOW) < _STRICT:
                    p["stable_below"] = True
                    p["grid_artefact"] = True
                elif found["violation"] is None:
                    found["violation"] = _violation_cx("cor6.1", dict(d, bound=base), p,
                                                       p["kind"])
            if p["printed_violated"] and found["printed"] is None:
                found["printed"] = _printed_cx_61(d, p)
        for dl in d["delay"]:
            if dl["in_scope"] and not dl["stable"] and found["violation"] is None:
                found["violation"] = {"claim": "cor6.1", "kind": "delay", **{k: d[k] for k in (
                    "system", "model", "P", "M", "lam", "observer")}, **dl,
                    "bound": d["bounds"]["delay"]["min"]}

    return _sweep_designs(kind, index, rng, _cor6_1_design, inspect)


@split_claim(
    "cor6.1",
    source="sec. 6.3.2 (OCR lines ~2806-2818), Corollary 6.1; Tables 6.1, 6.2 (~2858-2920)",
    statement="The perturbed system with Delta A_c(w) = E(w) B(w) is asymptotically stable if "
              "1. the nominal system is asymptotically stable and 2. ||E(w)|| ||B(w) M(w)|| < 1 "
              "for w >= 0, where M(w) = (A_c - e^{jw} I)^-1.",
    thesis=_n_thesis, unit=_unit_cor6_1, chunk=10,
)
def _combine_cor6_1(thesis: Sequence[Any], rand: Sequence[Any], n_random: int) -> ClaimResult:
    recs = [*thesis, *rand]
    ds = _designs(recs)
    ps = _probes(ds)
    viol = [r["violation"] for r in recs if r["violation"] is not None]
    printed = [r["printed"] for r in recs if r["printed"] is not None]
    fac = [d["factorisation"] for d in ds if "factorisation" in d]
    res_be = max((f["||B E - dA_c|| / ||dA_c||"] for f in fac), default=None)
    res_eb = min((f["||E B - dA_c|| / ||dA_c||"] for f in fac), default=None)
    by_kind: dict[str, list[float]] = {}
    for p in ps:
        by_kind.setdefault(p["direction"], []).append(p["ratio"])
    pr_ratio = [d["bounds"]["general_printed"]["min"] / d["bounds"]["general"]["min"]
                for d in ds if "bounds" in d]
    lib_dev = max((abs(d["library_bounds"][k] - d["bounds"][k]["min"])
                   / d["bounds"][k]["min"] for d in ds if "library_bounds" in d
                   for k in ("general", "phi", "theta", "gain")), default=None)
    delay_rows = [dl for d in ds for dl in d.get("delay", [])]
    own = next(d for d in ds if d["system"] == "sec6.3.4" and (d["P"], d["M"], d["lam"])
               == (8, 1, 0.0))
    gain_own = [p for p in own["probes"] if p["kind"] == "gain"]
    evidence: dict[str, Any] = {
        "method": _method(),
        "reading": "Delta A_c = B E with Table 6.1's B = [[I, I], [I - LH, I - LH]] on the left "
                   "(E = diag(dPhi - dtheta K, dtheta K)); the condition is ||E|| ||M(w) B(w)|| "
                   "< 1; the bounded quantity of the other rows of Table 6.2 is ||dtheta|| "
                   "(theta, delay: RB / ||K_mpc||), ||dphi|| (phi: 1/(sqrt 2 ||M||), from "
                   "Theorem 6.2) and |dk| (gain: 1/||M B_k||)",
        "factorisation_check": {
            "max ||B E - dA_c|| / ||dA_c||": res_be,
            "min ||E B - dA_c|| / ||dA_c||": res_eb,
            "note": "dA_c from workbench.analysis.robustness.perturbed_loop (plant, observer and "
                    "controller assembled independently of eq. 6.1) minus A_c, for dphi, dtheta "
                    "of norm 1e-3 (so ~1e-10 is the rounding of that difference); E, B of "
                    "Table 6.1"},
        "printed_bound_over_corrected": _ratio_stats(pr_ratio),
        "library_bound_max_relative_deviation": lib_dev,
        "probes": len(ps), "violations": len(viol),
        "printed_form_violations": sum(1 for p in ps if p["printed_violated"]),
        "conservativeness_actual_over_bound": {k: _ratio_stats(v) for k, v in by_kind.items()},
        "delay": {"cases": len(delay_rows),
                  "in_scope": sum(1 for dl in delay_rows if dl["in_scope"]),
                  "note": "||Phi_s C_d|| = ||dtheta|| of a dead time Delta d; in scope when below "
                          "the delay bound"},
        "sec6.3.4_P8_M1_lam0": {"bounds": own["bounds"], "gain_probes": gain_own,
                                "thesis": "gain RB ~0.026 vs true allowable gain mismatch up to "
                                          "5.0 (sec. 6.4.1, item 3)"},
        "designs": {"thesis": len(_designs(thesis)), "random": len(_designs(rand)),
                    "random_systems": len(rand)},
        "thesis_designs": _designs(thesis),
    }
    if viol:
        evidence["counterexample"] = viol[0]
        return ClaimResult("fails", f"{viol[0]['system']}: a perturbation below the corrected "
                           f"bound destabilises ({viol[0].get('direction', 'delay')})", evidence)
    evidence["printed_corollary"] = (
        "True as printed: for Delta A_c = E B, det(A_c + s E B - e^{jw} I) = det(A_c - e^{jw} I) "
        "det(I + s M E B) and det(I + s M E B) = det(I + s B M E) (Sylvester), with "
        "||s B M E|| <= ||E|| ||B M|| < 1 for s in [0, 1]: no pole reaches the circle on the "
        "way from the stable nominal loop. Its mirror for the loop error of Table 6.1 "
        "(Delta A_c = B E, condition ||E|| ||M B|| < 1, det(I + M B E) = det(I + E M B)) is "
        "the statement checked numerically here (checked_form)")
    evidence["checked_form"] = (
        "Delta A_c = B E with Table 6.1's B on the left (factorisation_check: E B is not the "
        "loop error) and ||E|| ||M(w) B(w)|| < 1, as Table 6.2's column ||M(w) B(w)|| has it: "
        f"no perturbation below the bound destabilised ({len(ps)} directions x {len(BELOW)} "
        "sizes)")
    evidence["sec6_3_3_use"] = {
        "claim": "cor6.1.sec6_3_3",
        "what": "sec. 6.3.3 uses RB = 1 / ||B(w) M(w)|| (the printed corollary's factor order) "
                "for the loop error Delta A_c = B E of Table 6.1; that needs ||M(w) B(w)||",
        "probes_destabilised_below_1/||B M||": evidence["printed_form_violations"],
        "example": printed[0] if printed else None,
    }
    fin = [p["ratio"] for p in ps if math.isfinite(p["ratio"])]
    g = [p["ratio"] for p in ps if p["kind"] == "gain" and math.isfinite(p["ratio"])]
    return ClaimResult(
        "holds",
        f"as printed (Delta A_c = E B, ||E|| ||B M|| < 1) true by det(I + M E B) = det(I + B M "
        f"E); its mirror for Table 6.1's loop error B E with ||M B||: no perturbation below the "
        f"bound destabilised ({len(ps)} directions x {len(BELOW)} sizes; E B misses dA_c by >= "
        f"{fmt(res_eb)}, relative); actual/bound {fmt(min(fin))}..{fmt(max(fin))} (gain: "
        f"{fmt(min(g))}..{fmt(max(g))}); sec. 6.3.3 applies ||B M|| to B E: "
        f"{evidence['printed_form_violations']} destabilising probes below it (claim "
        "cor6.1.sec6_3_3)", evidence)


@claim(
    "cor6.1.sec6_3_3",
    source="sec. 6.3.3 (OCR lines ~2846-2856: RB = 1 / ||B(w) (A_c - e^{jw} I)||), "
           "Table 6.1 (B, E), Table 6.2",
    statement="Sec. 6.3.3 applies Corollary 6.1 to the loop error of eq. 6.1 with Table "
              "6.1's factors (Delta A_c = B E, the known B on the left): the loop stays "
              "stable while ||E(w)|| < RB = 1 / ||B(w) M(w)||.",
)
def _cor6_1_sec6_3_3(rng: np.random.Generator, n_random: int) -> ClaimResult:
    """The sec. 6.3.4 designs (exact model, DMC observer): probes below 1/||B M||."""
    case = _thesis_cases()[0]
    rows, cx, viol = [], None, None
    for P, M, lam, obs in case.designs:
        d = _cor6_1_design(case, P, M, lam, obs, rng)
        if "probes" not in d:
            rows.append({"P": P, "M": M, "lam": lam, "skipped": d.get("skipped")})
            continue
        gen = [p for p in d["probes"] if p["kind"] == "general"]
        for p in gen:
            if p["printed_violated"] and cx is None:
                cx = _printed_cx_61(d, p)
            if not p["stable_below"] and viol is None:
                viol = _violation_cx("cor6.1", d, p, "general")
        rows.append({"P": P, "M": M, "lam": lam, "nominal_rho": d["nominal_rho"],
                     "1/||B M|| (printed use)": d["bounds"]["general_printed"]["min"],
                     "1/||M B|| (corrected)": d["bounds"]["general"]["min"],
                     "directions": len(gen),
                     "destabilised_below_printed": sum(p["printed_violated"] for p in gen),
                     "stable_below_corrected": sum(p["stable_below"] for p in gen)})
    evidence: dict[str, Any] = {
        "method": _method(), "designs": rows, "system": case.name,
        "note": "worst-case directions E = -v u^T from the singular vectors of M(w) B at "
                "w = 0, pi and the minimising w*, and Table 6.1's general (dphi, dtheta) "
                "error; Delta A_c = B E; the printed-use bound 1/max_w ||B M(w)|| and the "
                "corrected 1/max_w ||M(w) B|| (all designs and random systems: claim cor6.1)",
    }
    if viol is not None:
        evidence["counterexample"] = viol
        return ClaimResult("fails", f"{viol['system']}: a B E below 1/||M B|| destabilises",
                           evidence)
    if cx is None:
        return ClaimResult("holds", f"no B E below 1/||B M|| destabilised on the "
                           f"{len(rows)} sec. 6.3.4 designs", evidence)
    evidence["printed_use_counterexample"] = cx
    evidence["correction"] = (
        "For Delta A_c = B E (Table 6.1) the bound is RB = 1 / ||M(w) B(w)|| (det(I + M B E) "
        "!= 0), as Table 6.2's column ||M(w) B(w)|| has it; the printed 1 / ||B(w) M(w)|| "
        "belongs to errors of the form E B (Corollary 6.1 as printed).")
    bad = sum(r.get("destabilised_below_printed", 0) for r in rows)
    return ClaimResult(
        "holds-with-correction",
        f"as used (B E with 1/||B M||) false: {cx['system']} P/M/lam {cx['P']}/{cx['M']}/"
        f"{fmt(cx['lam'])}: ||E|| = {fmt(cx['size'])} < 1/||B M|| = {fmt(cx['bound'])} "
        f"gives rho {fmt(cx['rho'])} ({bad} such directions on {len(rows)} designs); with "
        f"1/||M B|| (= {fmt(cx['bound_corrected'])} there) every direction stays stable below "
        "the bound", evidence)


def recheck_cor6_1(counterexample: Mapping[str, Any]) -> dict[str, Any]:
    """Re-run a ``cor6.1`` counterexample (corrected violation or printed form) from JSON.

    Returns
    -------
    dict
        ``nominal_rho``, ``size``, ``bound`` (the stored bound the size is below),
        ``rho`` and ``violated`` (size below that bound, loop not stable); for the
        printed form also ``printed_bound_recomputed`` (``1 / max_w ||B M(w)||``).
    """
    out = _recheck_generic(counterexample)
    if str(counterexample.get("kind", "")).startswith("printed"):
        lp, *_ = _recheck_setup(counterexample)
        out["printed_bound_recomputed"] = _cor6_1_bounds(lp, FINE_GRID)["general_printed"][0]
    return out


# =======================================================================================
# Corollary 6.2: |E| <= mu Pi elementwise
# =======================================================================================


def _structures(lp: _Loop) -> dict[str, dict[str, np.ndarray]]:
    """``Pi = Pa Pb`` (non-negative factors) and ``B`` of the structures tried."""
    m = lp.loop.model
    nx = m.nx
    th = m.theta[:, 0]
    K = lp.loop.K[0]
    z = np.zeros(nx)
    out = {}
    # gain: E = dk I, Pi = I, B = B_k = (stack theta) [-K, K]: |M B_k| Pi = |M b| |c| (rank 1)
    out["gain"] = {"B": lp.loop.gain_factor, "b": lp.stack @ th[:, None], "c": lp.KK}
    # relative step errors |dS_i| <= mu |S_i|: |E| <= mu blockdiag(|S||K|, |S||K|)
    a, bb = np.abs(th), np.abs(K)
    Pa = np.column_stack([np.concatenate([a, z]), np.concatenate([z, a])])
    Pb = np.vstack([np.concatenate([bb, z]), np.concatenate([z, bb])])
    out["theta_rel"] = {"B": lp.loop.B, "Pa": Pa, "Pb": Pb}
    # relative slow-parameter errors |dr_j| <= mu |r_j|: E = [[dPhi, 0], [dPhi, 0]], B = I
    last, cols = lp.slow_rows()
    row = np.zeros(nx)
    row[cols] = np.abs(m.r[0][::-1])
    e2 = np.zeros(2 * nx)
    e2[last] = e2[nx + last] = 1.0
    out["phi_rel"] = {"B": np.eye(2 * nx), "Pa": e2[:, None],
                      "Pb": np.concatenate([row, z])[None]}
    return out


def _cor6_2_bounds(lp: _Loop, st: Mapping[str, np.ndarray], points: int = GRID
                   ) -> dict[str, tuple[float, float]]:
    """``mu`` bounds: corrected ``1/rho(|M B| Pi)``, printed ``1/||Pi B M||``, Cor. 6.1's."""
    res = lp.res
    if "b" in st:   # gain: Pi = I, B = b c
        b, c = st["b"], st["c"]
        nb = np.abs(c).ravel()

        def corr(ws):
            Mb = np.abs(res.solve(ws, b)[..., 0])
            return 1.0 / (Mb @ nb)

        def prin(ws):   # ||B_k M|| = ||b|| ||c M||, c M = (M^T c^T)^T
            cM = res.solve(ws, c.T, transpose=True)
            return 1.0 / (np.linalg.norm(b) * np.linalg.norm(cM[..., 0], axis=-1))

        def c61(ws):
            Mb = res.solve(ws, b)[..., 0]
            return 1.0 / (np.linalg.norm(Mb, axis=-1) * np.linalg.norm(c))
    else:
        B, Pa, Pb = st["B"], st["Pa"], st["Pb"]
        try:   # ||Pa X||_2 = ||L^T X||_2 with Pa^T Pa = L L^T
            sq = np.linalg.cholesky(Pa.T @ Pa).T
        except np.linalg.LinAlgError:
            sq = None
        nPi = float(np.linalg.norm(Pa @ Pb, 2))

        nzc = np.flatnonzero(np.any(Pa != 0, axis=1))   # |M B| Pa needs these columns only
        Bc = B[:, nzc] if np.array_equal(B, np.eye(B.shape[0])) else None

        def corr(ws):
            if Bc is not None:                      # B = I: M B Pa = M[:, nzc] Pa[nzc]
                R = Pb[None] @ np.abs(res.solve(ws, Bc)) @ Pa[nzc][None]
            else:
                R = Pb[None] @ np.abs(res.solve(ws, B)) @ Pa[None]
            # rho(|M B| Pa Pb) = rho(Pb |M B| Pa)
            return 1.0 / np.max(np.abs(np.linalg.eigvals(R)), axis=-1)

        def prin(ws):   # ||Pa Pb B M|| = ||(Pa^T Pa)^(1/2) (Pb B M)||, Pb B M = (M^T (Pb B)^T)^T
            X = np.transpose(res.solve(ws, (Pb @ B).T, transpose=True), (0, 2, 1))
            Y = (sq[None] @ X) if sq is not None else (Pa[None] @ X)
            return 1.0 / rb._sigma_max(Y)

        C = rb._twin_half(B)
        eye = np.array_equal(B, np.eye(B.shape[0]))

        def c61(ws):
            if eye:   # ||M|| = 1 / sigma_min(A_c - zI)
                return np.linalg.svd(_shifted(lp.A, ws), compute_uv=False)[..., -1] / nPi
            MB = res.solve(ws, B)   # the grid solve of corr (remembered)
            if C is not None:       # B = [C, C]: ||M B|| = sqrt(2) ||M C||
                return 1.0 / (rb._sigma_max(MB[..., : C.shape[1]]) * math.sqrt(2.0) * nPi)
            return 1.0 / (rb._sigma_max(MB) * nPi)
    return {"corrected": _minimize(corr, points), "printed": _minimize(prin, points),
            "cor6.1": _minimize(c61, points)}


def _cor6_2_design(case: Case, P: int, M: int, lam: float, observer: str,
                   rng: np.random.Generator) -> dict[str, Any]:
    doc = _design_doc(case, P, M, lam, observer)
    lp = _case_loop(case, P, M, lam, observer)
    doc["nominal_rho"] = lp.loop.spectral_radius
    if lp.loop.verdict != "stable":
        return {**doc, "skipped": f"nominal loop {lp.loop.verdict}"}
    m = lp.loop.model
    th = m.theta[:, 0]
    sts = _structures(lp)
    doc["structures"] = {}
    probes = []
    for name, st in sts.items():
        bd = _cor6_2_bounds(lp, st, _points(case))
        mu_c, mu_p = bd["corrected"][0], bd["printed"][0]
        doc["structures"][name] = {k: {"min": v[0], "w": v[1]} for k, v in bd.items()}
        dirs: list[tuple[str, np.ndarray, np.ndarray, float | None]] = []
        if name == "gain":
            up, dn, _ = _gain_margins(lp, False)
            U, V = _dtheta_factors(lp, th)
            dirs += [("dk = +mu", U, V, up), ("dk = -mu", U, -V, -dn)]
        elif name == "theta_rel":
            signs = {"sign(S) (a gain change)": np.sign(th) + (th == 0),
                     "alternating": (-1.0) ** np.arange(th.size),
                     "random signs": rng.choice([-1.0, 1.0], size=th.size)}
            for label, sg in signs.items():
                U, V = _dtheta_factors(lp, sg * np.abs(th))
                dirs.append((f"dS_i = mu {label} |S_i|", U, V, None))
            B, Pa, Pb = st["B"], st["Pa"], st["Pb"]
            for w in (0.0, np.pi):
                _, u, v = _worst_real(lp.A, w, left=B)
                su, sv = np.sign(_realify(u)), np.sign(_realify(v))
                # E = -diag(sv) Pa Pb diag(su): |E| = Pi, aligned with the worst case at w
                dirs.append((f"box E = -Pi o sign(v u^T) (w={w:.4g})",
                             -(B @ (sv[:, None] * Pa)), Pb * su[None], None))
        else:
            r = m.r[0]
            _, cols = lp.slow_rows()
            rr = np.abs(r[::-1])
            for label, sg in (("sign(r)", np.sign(r[::-1]) + (r[::-1] == 0)),
                              ("all +", np.ones(cols.size)),
                              ("random signs", rng.choice([-1.0, 1.0], size=cols.size))):
                d = np.zeros(m.nx)
                d[cols] = sg * rr
                U, V = _dphi_factors(lp, d)
                dirs.append((f"dr_j = mu {label} |r_j|", U, V, None))
            Pa, Pb = st["Pa"], st["Pb"]
            for w in (0.0, np.pi):
                _, u, v = _worst_real(lp.A, w, left=np.eye(lp.N))
                su, sv = np.sign(_realify(u)), np.sign(_realify(v))
                dirs.append((f"box E = -Pi o sign(v u^T) (w={w:.4g})",
                             -(sv[:, None] * Pa), Pb * su[None], None))
        for label, U, V, cr in dirs:
            p = _probe(lp, f"{name}: {label}", U, V, mu_c, crossing=cr,
                       method="exact gain margin (Stein QEP)" if cr is not None else None)
            p["structure"] = name
            p["printed_bound"] = mu_p
            p["printed_violated"] = bool(p["crossing"] < mu_p * (1 - 1e-9))
            probes.append(p)
    doc["_lp"] = lp
    doc["probes"] = probes
    return doc


def _unit_cor6_2(kind: str, index: int, rng: np.random.Generator) -> dict[str, Any]:
    def inspect(d, found):
        lp = d["_lp"]
        for p in d["probes"]:
            st = d["structures"][p["structure"]]
            if not p["stable_below"]:
                fine = _cor6_2_bounds(lp, _structures(lp)[p["structure"]],
                                      FINE_GRID)["corrected"][0]
                p["bound_fine_grid"] = fine
                fam = _family(lp, p["_U"], p["_V"])
                if fine < st["corrected"]["min"] and max(
                        _rho(fam, f * fine) for f in BELOW) < _STRICT:
                    p["stable_below"] = True
                    p["grid_artefact"] = True
                elif found["violation"] is None:
                    found["violation"] = _violation_cx(
                        "cor6.2", dict(d, bound=st["corrected"]["min"]), p,
                        f"mu ({p['structure']})")
            if p["printed_violated"] and found["printed"] is None:
                size, rho_p = _past_crossing(_family(lp, p["_U"], p["_V"]), p["crossing"],
                                             p["printed_bound"])
                found["printed"] = {
                    "claim": "cor6.2", "kind": "printed form mu < 1/||Pi B M||",
                    **{k: d[k] for k in ("system", "source", "category", "plant", "model",
                                         "P", "M", "lam", "observer", "nominal_rho")},
                    "structure": p["structure"], "direction": p["direction"],
                    "U": p["_U"], "V": p["_V"], "size": size, "bound": p["printed_bound"],
                    "bound_corrected": st["corrected"]["min"],
                    "rho": rho_p,
                    "note": "Delta A_c = size * U V = B E with |E| = size * Pi and size < "
                            "1 / max_w ||Pi B M(w)||",
                    "rerun": "from studies.claims.ch6 import recheck_cor6_2; "
                             "recheck_cor6_2(counterexample)",
                }

    return _sweep_designs(kind, index, rng, _cor6_2_design, inspect)


@split_claim(
    "cor6.2",
    source="sec. 6.3.2 (OCR lines ~2828-2838), Corollary 6.2 and remark 4",
    statement="The perturbed system with |E(w)| <= mu(w) Pi(w) is asymptotically stable if "
              "1. the nominal system is asymptotically stable and 2. mu(w) < 1 / ||Pi(w) B(w) "
              "M(w)|| for w >= 0, where Pi is the matrix of the absolute uncertainty bound of "
              "each element of E and mu a scalar; it gives less conservative results than "
              "Corollary 6.1.",
    thesis=_n_thesis, unit=_unit_cor6_2, chunk=10,
)
def _combine_cor6_2(thesis: Sequence[Any], rand: Sequence[Any], n_random: int) -> ClaimResult:
    recs = [*thesis, *rand]
    ds = _designs(recs)
    ps = _probes(ds)
    viol = [r["violation"] for r in recs if r["violation"] is not None]
    printed = [r["printed"] for r in recs if r["printed"] is not None]
    stats: dict[str, Any] = {}
    for name in ("gain", "theta_rel", "phi_rel"):
        rows = [d["structures"][name] for d in ds if "structures" in d]
        sp = [p for p in ps if p["structure"] == name]
        stats[name] = {
            "designs": len(rows),
            "corrected_over_cor6.1": _ratio_stats([r["corrected"]["min"] / r["cor6.1"]["min"]
                                                   for r in rows]),
            "printed_over_corrected": _ratio_stats([r["printed"]["min"] / r["corrected"]["min"]
                                                    for r in rows]),
            "actual_over_corrected": _ratio_stats([p["ratio"] for p in sp]),
            "printed_violations": sum(1 for p in sp if p["printed_violated"]),
            "probes": len(sp),
        }
    less = sum(1 for d in ds if "structures" in d for r in d["structures"].values()
               if r["corrected"]["min"] >= r["cor6.1"]["min"] * (1 - 1e-9))
    total = sum(len(d["structures"]) for d in ds if "structures" in d)
    evidence: dict[str, Any] = {
        "method": _method(),
        "reading": "|E| <= mu Pi elementwise with Delta A_c = B E (Table 6.1's order) gives "
                   "rho(M B E) <= rho(|M B| |E|) <= mu rho(|M B| Pi) (Perron-Frobenius), so "
                   "the loop is stable if mu < 1 / max_w rho(|M(w) B(w)| Pi) (corrected); the "
                   "printed 1 / ||Pi B M|| is evaluated beside it",
        "structures": {
            "gain": "E = dk I, Pi = I, B = B_k (eq. 6.5); exact crossing = the gain margin",
            "theta_rel": "|dS_i| <= mu |S_i| (relative step errors): Pi = blockdiag(|S||K|, "
                         "|S||K|), B of Table 6.1; directions: physical sign patterns and "
                         "'box' errors E = -Pi o sign(v u^T) aligned with the worst case of "
                         "M(w) B at w = 0, pi (|E| = Pi, not a plant change but allowed by the "
                         "corollary)",
            "phi_rel": "|dr_j| <= mu |r_j| (relative slow-parameter errors): E = [[dPhi, 0], "
                       "[dPhi, 0]], B = I, Pi with |r_j| in the last row of both blocks",
        },
        "stats": stats,
        "less_conservative_than_cor6.1": f"{less}/{total}",
        "probes": len(ps), "violations": len(viol),
        "designs": {"thesis": len(_designs(thesis)), "random": len(_designs(rand)),
                    "random_systems": len(rand)},
        "thesis_designs": _designs(thesis),
    }
    if viol:
        evidence["counterexample"] = viol[0]
        return ClaimResult("fails", f"{viol[0]['system']}: an error with |E| below the "
                           f"corrected bound destabilises ({viol[0]['direction']})", evidence)
    npv = sum(s["printed_violations"] for s in stats.values())
    evidence["correction"] = (
        "From |E| <= mu Pi and Delta A_c = B E (B on the left, Table 6.1) it follows that the "
        "loop is stable if mu(w) < 1 / rho(|M(w) B(w)| Pi(w)) for all w (spectral radius of a "
        "non-negative matrix, Perron-Frobenius monotonicity); the printed 1 / ||Pi B M|| has "
        "the factors of Table 6.1 in the wrong order and is not implied by the elementwise "
        "bound" + (" -- it admits destabilising errors (printed_form_counterexample)."
                   if printed else "."))
    if printed:
        evidence["printed_form_counterexample"] = printed[0]
    g = stats["gain"]["actual_over_corrected"]
    return ClaimResult(
        "holds-with-correction",
        f"with mu < 1/rho(|M B| Pi): no error below the bound destabilised ({len(ps)} "
        f"directions x {len(BELOW)} sizes, structures gain / relative dS / relative dr); "
        f"printed 1/||Pi B M|| admits a destabilising error in {npv} probes; not below Cor. 6.1 "
        f"in {less}/{total} structure bounds; gain: actual/bound {fmt(g['min'])}.."
        f"{fmt(g['max'])}", evidence)


def recheck_cor6_2(counterexample: Mapping[str, Any]) -> dict[str, Any]:
    """Re-run a ``cor6.2`` counterexample (corrected violation or printed form) from JSON.

    Returns
    -------
    dict
        ``nominal_rho``, ``size``, ``bound`` (stored), ``rho`` and ``violated``.
    """
    return _recheck_generic(counterexample)
