"""A Lyapunov certificate for the switched (piecewise-affine) constrained loop (sec. 7.3).

For a fixed setpoint the constrained MPC loop is piecewise affine on the critical regions:
``x(k+1) = A_i x(k) + c_i`` for ``x`` in ``X_i = {E_i x <= f_i}`` (coordinates shifted so
that the equilibrium is ``x = 0``).  Every ``A_i`` Schur stable is necessary, not
sufficient: switching between stable laws can diverge.

Conditioning (:func:`condition`, LPs only; every step keeps each region's set or enlarges
it by at most :data:`ROW_ATOL`, which only makes the certificate ask more):

1. the box ``|x|_inf <= box`` is added to every region, so every region is bounded (the
   S-procedure needs bounded regions: a mode with a pole at 1, a move held at its bound
   ramping the input, decreases a quadratic only because its region is bounded);
2. every region's bounding box (2n LPs); the coordinates are scaled, ``x = s * y``, so that
   the union of the regions fills ``|y|_inf <= 1`` (``s_k``: the largest ``|x_k|`` of any
   region), and every row is made unit-norm;
3. redundant rows are removed: the region's own bounding box is added as rows (implied),
   rows implied by it are dropped, then every row is tested by one LP against the others,
   the rows found redundant are re-tested against the kept ones, and the reduction is
   used only when the kept rows are proved bounded (their LP bounding box lies strictly
   inside the LP box); else the region keeps all its rows;
4. ``r_i``: a lower bound of ``|y|_inf`` on each region (one LP; ``0`` when it holds the
   equilibrium), and the transitions ``i -> j`` (a point of ``X_i`` mapped into ``X_j``):
   candidate pairs from interval images of the bounding boxes, then one feasibility LP
   each (regions relaxed by :data:`ROW_ATOL`), with ``r_ij`` on ``X_i`` cut by the preimage
   of ``X_j``.

Then two SDPs in cvxpy, solved by Clarabel (``[y; 1]``; ``Ebar = [-E, f; 0, 1]`` is
``>= 0`` on a region, the last row ``1 >= 0`` giving the linear terms; multipliers ``U >=
0`` elementwise, symmetric, zero diagonal: the S-procedure).  Each maximises the decrease
margin ``gamma <= 1`` with every Lyapunov matrix ``<= P_MAX I`` (the normalisation):

* ``"cqlf"``, a common quadratic ``V = y' P y``, ``P >= I``: a mode whose region holds the
  equilibrium (``c_i = 0``) asks ``A_i' P A_i - P <= -gamma I``; any other asks
  ``Abar_i' Pbar Abar_i - Pbar + Ebar_i' U_i Ebar_i <= -gamma diag(I, r_i^2)``, so that
  ``V(y+) - V(y) <= -gamma |y|^2`` on ``X_i`` (there ``|y|^2 >= r_i^2``; the ``r_i^2``
  entry makes the block strict in the constant direction too);
* ``"pwq"``, piecewise quadratic ``V_i = [y; 1]' Pbar_i [y; 1]`` (``Pbar_i = diag(P_i, 0)``
  on the equilibrium's modes): ``V_i >= |y|^2`` on ``X_i`` (S-procedure) and, for every
  transition, ``V_j(y+) - V_i(y) <= -gamma |y|^2`` on ``X_i`` cut by the preimage of
  ``X_j`` (S-procedure on both, ``diag(I, r_ij^2)`` as above).  In discrete time the
  decrease along every transition is all that is needed: no continuity across facets is
  imposed (a point on a shared facet satisfies the conditions of both regions).

Why that proves convergence: along a trajectory that stays in the union of the regions
(inside the box), ``V`` decreases by at least ``CHECK_MARGIN * gamma |y(k)|^2`` per step
and is bounded below (bounded regions), so ``sum |y(k)|^2`` is finite and ``y(k) -> 0``.

The solver's answer is never taken on trust: :func:`check` recomputes every LMI block at
the returned matrices (multipliers clipped to ``>= 0`` with zero diagonal) in double
precision and accepts only if every decrease block with ``CHECK_MARGIN`` of ``gamma`` is
negative definite (largest eigenvalue ``<= -ROUND_RTOL`` times the size of the block's
terms), and every positivity block within :data:`POS_ATOL`.

Size is bounded by a work cap counted in LMI blocks times the state dimension
(:data:`WORK_CAP`), never time.  Verdicts (:data:`VERDICTS`) say exactly what is proved.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from workbench.analysis import constrained as cs
from workbench.analysis.explicit import ExplicitMPC
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import OMIT_NONE, PRIVATE
from workbench.base.tol import LINEAR_MODE_RTOL

__all__ = ["PWASystem", "Conditioned", "Certificate", "Certification", "certify",
           "check", "condition", "loop_certificate",
           "find_divergence", "mpc_pwa", "VERDICTS", "P_MAX", "CHECK_MARGIN",
           "POS_ATOL", "ROUND_RTOL", "ROW_ATOL", "GROWTH", "WORK_CAP",
           "CONDITION_CAP"]

P_MAX = 1e3
"""Normalisation of the SDPs: ``V >= |y|^2`` and every Lyapunov matrix ``<= P_MAX I`` in
the scaled coordinates; the margin ``gamma`` of the decrease, ``V(y+) - V(y) <= -gamma
|y|^2``, is maximised under it (``gamma <= 1``) and reported."""

CHECK_MARGIN = 0.5
"""The independent check accepts a decrease block when it holds with this fraction of the
requested margin (the solver's tolerance, 1e-8, is far below the rest)."""

ROUND_RTOL = 1e-12
"""A checked block must have its largest eigenvalue ``<= -ROUND_RTOL * (1 + |terms|)``
(``|terms|``: the largest absolute entry of the matrices it is formed from): rounding of
forming the block in double precision cannot turn a negative answer positive."""

ROW_ATOL = 1e-9
"""Tolerance of the conditioning LPs in the scaled, unit-row coordinates: a row is dropped
as redundant when the others bound it to within ``ROW_ATOL``, and a transition exists when
the regions relaxed by ``ROW_ATOL`` meet (both only enlarge what is certified)."""

POS_ATOL = 1e-9
"""The positivity blocks are accepted when ``V_i([y; 1]) >= CHECK_MARGIN |y|^2 -
POS_ATOL max(1, |Pbar|_max) (1 + |y|^2)`` on ``X_i``: bounded below on the bounded
regions is all the argument needs (module docstring)."""

GROWTH = 1e3
"""A simulated switching trajectory diverges when its norm grows by this factor while it
stays in the box."""

CONDITION_CAP = 2000
"""Largest PWA system conditioned (redundant rows removed, distances bounded by LPs),
counted as regions x state dimension.  Above it nothing is attempted and the outcome says
so (``size``).  For scale (CPU seconds, reference machine, not a rule): Wood & Berry with
du and u bounds, 529 regions x 8 = 4232, took 49 s of conditioning LPs, then 227 s in
Clarabel for a common quadratic answer that the independent check rejected."""

WORK_CAP = 1_000_000
"""Largest SDP attempted, counted by :func:`work`: ``(n + 1)^4`` per LMI block (regions,
transitions and the state dimension ``n`` only, never the units).  Above it the attempt is
not made and the outcome says so (``size``).  Counted in work, never time.  Measured (CPU
seconds, reference machine, not a rule): a first-order plant with a 3-sample dead time,
37 blocks of dimension 3, work 3.0e3, under 1 s; sec. 7.3.1 (6 blocks of dimension 5)
work 3.8e3, 0.2 s; a 2 x 2 plant with n = 10, P = 8, M = 1 (26 blocks of dimension 7)
work 6.2e4, about 1 s; noisy step data with n = 20 (10 blocks of dimension 22, 46-48
S-procedure rows each) work 2.3e6, more than 86 s in cvxpy + Clarabel."""

VERDICTS = ("certified: every trajectory that stays in the explored box converges",
            "not certified: per-region verdicts only (necessary, not sufficient)",
            "diverging switching trajectory found by simulation")

_PAD = 1e-6          # slack of the scaled bounding boxes (relative; only enlarges regions)
_VB = 2.0            # variable bounds of the scaled LPs (every region lies in |y| <= 1)


@dataclass(frozen=True, eq=False)
class PWASystem:
    """``x+ = A[i] x + c[i]`` on ``{E[i] x <= f[i]}``; equilibrium at ``x = 0``; ``box``:
    ``|x|_inf <= box`` bounds every region (added as rows by :func:`condition`)."""

    A: list
    c: list
    E: list
    f: list
    box: float = np.inf

    def __post_init__(self):
        n = len(self.A)
        if not (len(self.c) == len(self.E) == len(self.f) == n) or n == 0:
            raise WorkbenchError("PWASystem: expected one A, c, E, f per mode (at least one)")

    @property
    def n(self) -> int:
        return int(np.asarray(self.A[0]).shape[0])

    def linear(self, i: int) -> bool:
        return bool(np.abs(self.c[i]).max(initial=0.0)
                    <= LINEAR_MODE_RTOL * (1 + np.abs(self.f[i]).max(initial=0.0)))

    def mode(self, x: np.ndarray, tol: float = 1e-12) -> int:
        for i, (E, f) in enumerate(zip(self.E, self.f, strict=True)):
            if np.all(np.asarray(E) @ x <= f + tol * (1 + np.abs(f))):
                return i
        return -1


@dataclass(frozen=True, eq=False)
class Conditioned:
    """Outcome of :func:`condition`: the scaled, bounded, irredundant system
    (``x = scale * y``), per-mode distance bounds ``r``, transitions ``(i, j, r_ij)``
    (``None`` until :func:`with_transitions`), modes dropped as empty, rows before and
    after, LPs solved, which modes are linear, the scaled bounding boxes."""

    sys: PWASystem
    scale: np.ndarray
    r: np.ndarray
    transitions: list
    empty: list
    rows_in: int
    rows_out: int
    lps: int
    linear: list
    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True, eq=False)
class Certificate:
    kind: str                       # "cqlf" or "pwq"
    P: list                         # Pbar_i ((n+1) x (n+1)), one (cqlf) or one per mode
    U: dict                         # multipliers of the S-procedure per block
    cond: Conditioned | None = None
    margin: float = 0.0             # the solver's gamma (decrease <= -gamma |y|^2)
    blocks: dict = field(default_factory=dict)   # block -> largest eigenvalue (check)


@dataclass(frozen=True, kw_only=True)
class Certification:
    """The outcome of :func:`certify` (and of :func:`loop_certificate`).

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS`.
    kind : {"cqlf", "pwq", "none"}
    reason : str
        What was proved, or why nothing was.
    margin : float or None
        The accepted certificate's decrease margin (None: none accepted).
    check : dict or None
        The independent check's outcome of the accepted or last answer (``accepted``,
        ``max_eig_decrease``, ``max_eig_positivity``, ``blocks``); None when no SDP answer
        was checked.
    check_margin, work_cap : optional
        :data:`CHECK_MARGIN` and the work cap the search ran under (absent when
        :func:`loop_certificate` attempted nothing).
    attempts : dict, optional
        Per kind (``cqlf``, ``pwq``): status, work, size, check, margin, CPU seconds.
    conditioning : dict, optional
        Rows in / out, LPs, transitions, CPU seconds of :func:`condition`.
    cpu_s : float, optional
        CPU seconds of the search (a timing).
    trajectory : list, optional
        A diverging switching trajectory (verdict ``VERDICTS[2]``).
    setpoint, regions, n, equilibrium_region : optional
        :func:`loop_certificate`: the setpoint, the switched loop's modes, its state
        dimension, the region of its equilibrium.
    certificate : Certificate or None, not in the JSON
        The accepted certificate.
    """

    # the order of the former dict on its accepted and size-skipped paths
    margin: float | None = None
    check_margin: float | None = field(default=None, metadata=OMIT_NONE)
    work_cap: int | None = field(default=None, metadata=OMIT_NONE)
    attempts: dict | None = field(default=None, metadata=OMIT_NONE)
    conditioning: dict | None = field(default=None, metadata=OMIT_NONE)
    verdict: str
    kind: str
    check: dict | None = None
    reason: str
    cpu_s: float | None = field(default=None, metadata=OMIT_NONE)
    trajectory: list | None = field(default=None, metadata=OMIT_NONE)
    setpoint: list | None = field(default=None, metadata=OMIT_NONE)
    regions: int | None = field(default=None, metadata=OMIT_NONE)
    n: int | None = field(default=None, metadata=OMIT_NONE)
    equilibrium_region: int | None = field(default=None, metadata=OMIT_NONE)
    certificate: Certificate | None = field(default=None, metadata=PRIVATE)


# ---------------------------------------------------------------------- LPs (batched)
def _lps(c: np.ndarray, A: np.ndarray, ub: np.ndarray, bound: float):
    """``N`` LPs ``min c_k' x  s.t.  A_k x <= ub_k, |x| <= bound`` in one mapped CasADi
    HiGHS call (:func:`workbench.analysis.constrained.chebyshev_lp_solver`).  Rows are padded with
    void ones.  Returns ``(x, value, ok)``; ``ok`` from the residuals of the returned
    point (:data:`~workbench.analysis.constrained.LP_FEAS_TOL`)."""

    N, rows, nv = A.shape
    if N == 0:
        return np.zeros((0, nv)), np.zeros(0), np.zeros(0, bool)
    rp = max(8, -(-rows // 8) * 8)
    Ap = np.zeros((N, rp, nv))
    Ap[:, :rows] = A
    up = np.full((N, rp), np.inf)
    up[:, :rows] = ub
    F = cs.chebyshev_lp_solver(rp, nv - 1).map(N)
    sol = F(g=c.T, a=np.hstack(list(Ap)), lba=-np.inf, uba=up.T,
            lbx=np.full((nv, N), -bound), ubx=np.full((nv, N), bound))
    x = np.array(sol["x"], dtype=float).T
    ok = np.all(np.isfinite(x), axis=1)
    xs = np.where(np.isfinite(x), x, 0.0)
    res = np.einsum("nri,ni->nr", A, xs) - ub
    fin = np.isfinite(ub)
    res = np.where(fin, res, -np.inf)
    ok &= res.max(axis=1, initial=-np.inf) <= cs.LP_FEAS_TOL * (
        1 + np.abs(np.where(fin, ub, 0.0)).max(axis=1, initial=0.0))
    ok &= np.all(np.abs(xs) <= bound * (1 + 1e-9), axis=1)
    return xs, np.einsum("ni,ni->n", c, xs), ok


def _group(items, key):
    out: dict = {}
    for k, it in enumerate(items):
        out.setdefault(key(it), []).append(k)
    return out


def _bboxes(E: list, f: list, bound: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Bounding box of every region (``2n`` LPs each); ``ok[i]`` False when an LP failed
    (the region is empty or unbounded within ``bound``)."""
    m, n = len(E), E[0].shape[1]
    lo, hi, ok = np.zeros((m, n)), np.zeros((m, n)), np.ones(m, bool)
    nl = 0
    for idx in _group(E, lambda e: e.shape[0]).values():
        Ab = np.repeat(np.array([E[i] for i in idx]), 2 * n, axis=0)
        ub = np.repeat(np.array([f[i] for i in idx]), 2 * n, axis=0)
        c = np.tile(np.vstack([np.eye(n), -np.eye(n)]), (len(idx), 1))
        x, v, good = _lps(c, Ab, ub, bound)
        nl += len(v)
        v, good = v.reshape(len(idx), 2 * n), good.reshape(len(idx), 2 * n)
        for k, i in enumerate(idx):
            lo[i], hi[i] = v[k, :n], -v[k, n:]
            ok[i] = bool(good[k].all()) and np.all(np.abs(hi[i]) < bound * (1 - 1e-9)) \
                and np.all(np.abs(lo[i]) < bound * (1 - 1e-9))
    return lo, hi, ok, nl


def _unit(E: np.ndarray, f: np.ndarray):
    nrm = np.linalg.norm(E, axis=1)
    keep = nrm > 0
    if np.any(f[~keep] < -ROW_ATOL):
        return None
    return E[keep] / nrm[keep, None], f[keep] / nrm[keep]


def _reduce(E: list, f: list, lo: np.ndarray, hi: np.ndarray) -> tuple[list, list, int]:
    """Irredundant descriptions (module docstring, step 3), every region in ``|y| <= 1``."""
    m, n = len(E), lo.shape[1]
    outE, outf = [None] * m, [None] * m
    nl = 0
    cand: list = []
    for i in range(m):
        wid = np.maximum(hi[i] - lo[i], 0.0)
        lo_i, hi_i = lo[i] - _PAD * (1 + wid), hi[i] + _PAD * (1 + wid)
        B = np.vstack([np.eye(n), -np.eye(n)])
        bb = np.r_[hi_i, -lo_i]
        Ei, fi = E[i], f[i]
        # rows implied by the (implied) bounding box
        top = np.maximum(Ei * lo_i, Ei * hi_i).sum(axis=1)
        keep = top > fi + ROW_ATOL
        D, d = np.vstack([Ei[keep], B]), np.r_[fi[keep], bb]
        # exact duplicates (after unit normalisation)
        _, u = np.unique(np.round(np.column_stack([D, d]), 12), axis=0, return_index=True)
        u = np.sort(u)
        cand.append((D[u], d[u]))
    # pass 1: every row against all others
    jobs = [(i, k) for i in range(m) for k in range(cand[i][0].shape[0])]
    red = [np.zeros(cand[i][0].shape[0], bool) for i in range(m)]
    for idx in _group(jobs, lambda j: cand[j[0]][0].shape[0]).values():
        A = np.array([cand[jobs[q][0]][0] for q in idx])
        ub = np.array([cand[jobs[q][0]][1] for q in idx])
        c = np.zeros((len(idx), n))
        for t, q in enumerate(idx):
            i, k = jobs[q]
            c[t] = -cand[i][0][k]
            ub[t, k] = np.inf
        _, v, ok = _lps(c, A, ub, _VB)
        nl += len(idx)
        for t, q in enumerate(idx):
            i, k = jobs[q]
            red[i][k] = bool(ok[t] and -v[t] <= cand[i][1][k] + ROW_ATOL)
    # pass 2: the rows found redundant against the kept rows, and the kept rows bounded
    jobs2, kept = [], []
    for i in range(m):
        D, d = cand[i]
        kept.append((D[~red[i]], d[~red[i]]))
        jobs2 += [(i, ("row", k)) for k in np.flatnonzero(red[i])]
        jobs2 += [(i, ("box", k)) for k in range(2 * n)]
    back = [set() for _ in range(m)]
    bounded = np.ones(m, bool)
    B = np.vstack([np.eye(n), -np.eye(n)])
    for idx in _group(jobs2, lambda j: kept[j[0]][0].shape[0]).values():
        A = np.array([kept[jobs2[q][0]][0] for q in idx])
        ub = np.array([kept[jobs2[q][0]][1] for q in idx])
        c = np.zeros((len(idx), n))
        for t, q in enumerate(idx):
            i, (what, k) = jobs2[q]
            c[t] = -(cand[i][0][k] if what == "row" else B[k])
        _, v, ok = _lps(c, A, ub, _VB)
        nl += len(idx)
        for t, q in enumerate(idx):
            i, (what, k) = jobs2[q]
            if what == "row":
                if not (ok[t] and -v[t] <= cand[i][1][k] + ROW_ATOL):
                    back[i].add(k)
            elif not (ok[t] and -v[t] < _VB * (1 - 1e-6)):
                bounded[i] = False
    for i in range(m):
        D, d = cand[i]
        if not bounded[i]:
            outE[i], outf[i] = D, d
            continue
        sel = ~red[i]
        sel[list(back[i])] = True
        outE[i], outf[i] = D[sel], d[sel]
    return outE, outf, nl


def _distance_lps(sets: list) -> tuple[np.ndarray, np.ndarray, int]:
    """For each ``(G, h)``: ``(feasible, r)`` with ``r`` a lower bound of ``|y|_inf`` on
    ``{G y <= h + ROW_ATOL}``.  Feasibility from ``min s  s.t.  G y <= h + s`` (always
    feasible: a solver failure counts as feasible with ``r = 0``, the conservative side)."""
    N = len(sets)
    feas, r = np.ones(N, bool), np.zeros(N)
    nl = 0
    for rows, idx in _group(sets, lambda s: s[0].shape[0]).items():
        n = sets[idx[0]][0].shape[1]
        G = np.array([sets[q][0] for q in idx])
        h = np.array([sets[q][1] for q in idx]) + ROW_ATOL
        A = np.concatenate([G, -np.ones((len(idx), rows, 1))], axis=2)
        c = np.zeros((len(idx), n + 1))
        c[:, n] = 1.0
        _, v, ok = _lps(c, A, h, _VB + 1.0)
        nl += len(idx)
        f_ok = ~ok | (v <= 0.0)
        for t, q in enumerate(idx):
            feas[q] = bool(f_ok[t])
        live = [q for t, q in enumerate(idx) if f_ok[t]]
        if not live:
            continue
        # min t  s.t.  G y <= h, |y_k| <= t
        G2 = np.array([sets[q][0] for q in live])
        h2 = np.array([sets[q][1] for q in live]) + ROW_ATOL
        I = np.eye(n)
        Bk = np.vstack([np.hstack([I, -np.ones((n, 1))]), np.hstack([-I, -np.ones((n, 1))])])
        A2 = np.concatenate([np.concatenate([G2, np.zeros((len(live), rows, 1))], axis=2),
                             np.repeat(Bk[None], len(live), axis=0)], axis=1)
        u2 = np.concatenate([h2, np.zeros((len(live), 2 * n))], axis=1)
        c2 = np.zeros((len(live), n + 1))
        c2[:, n] = 1.0
        _, v2, ok2 = _lps(c2, A2, u2, _VB + 1.0)
        nl += len(live)
        for t, q in enumerate(live):
            # an LP's optimum is exact to its tolerance: shave it (a lower bound)
            r[q] = max(0.0, v2[t] - 1e-7) if ok2[t] else 0.0
    return feas, r, nl


def condition(sys: PWASystem) -> Conditioned:
    """Bounded, scaled, irredundant regions; distance bounds; transitions (module
    docstring).  Raises :class:`WorkbenchError` when ``sys.box`` is not finite."""
    if not np.isfinite(sys.box) or sys.box <= 0:
        raise WorkbenchError("box: expected a finite positive bound on |x|: the S-procedure "
                             "needs bounded regions")
    n = sys.n
    I = np.eye(n)
    E0, f0, rows_in = [], [], 0
    for E, f in zip(sys.E, sys.f, strict=True):
        E, f = np.asarray(E, float).reshape(-1, n), np.asarray(f, float).ravel()
        rows_in += E.shape[0]
        E0.append(np.vstack([E, I, -I]))
        f0.append(np.r_[f, np.full(2 * n, float(sys.box))])
    lo, hi, ok, nl = _bboxes(E0, f0, 2.0 * sys.box)
    empty = [i for i in range(len(E0)) if not ok[i]]
    live = [i for i in range(len(E0)) if ok[i]]
    if not live:
        raise WorkbenchError("PWASystem: every region is empty")
    s = np.maximum(np.abs(lo[live]).max(axis=0), np.abs(hi[live]).max(axis=0))
    s = np.where(s > 0, s, 1.0)
    A, c, E, f, lin = [], [], [], [], []
    for i in live:
        Ai = np.asarray(sys.A[i], float)
        A.append(Ai * s[None, :] / s[:, None])
        c.append(np.asarray(sys.c[i], float).ravel() / s)
        u = _unit(E0[i] * s[None, :], f0[i])
        if u is None:
            raise WorkbenchError(f"PWASystem: region {i}: a zero row with a negative bound")
        E.append(u[0])
        f.append(u[1])
        lin.append(sys.linear(i))
    lo_s, hi_s = lo[live] / s, hi[live] / s
    E, f, nl2 = _reduce(E, f, lo_s, hi_s)
    nl += nl2
    m = len(live)
    feas, r, nl3 = _distance_lps([(E[i], f[i]) for i in range(m)])
    nl += nl3
    r = np.where(lin, 0.0, r)
    out = PWASystem(A=A, c=c, E=E, f=f, box=1.0)
    return Conditioned(out, s, r, None, [int(i) for i in empty], rows_in,
                       sum(e.shape[0] for e in E), nl, lin, lo_s, hi_s)


def candidate_pairs(cd: Conditioned) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` whose interval image of ``X_i``'s bounding box meets ``X_j``'s box
    (a superset of the transitions, no LP)."""
    A, c = cd.sys.A, cd.sys.c
    lo, hi = cd.lo, cd.hi
    cen, rad = (lo + hi) / 2, (hi - lo) / 2
    pairs = []
    for i in range(len(A)):
        ci = A[i] @ cen[i] + c[i]
        ri = np.abs(A[i]) @ rad[i]
        ov = np.all((ci - ri <= hi + 1e-6) & (ci + ri >= lo - 1e-6), axis=1)
        pairs += [(i, int(j)) for j in np.flatnonzero(ov)]
    return pairs


def with_transitions(cd: Conditioned, pairs: list | None = None) -> Conditioned:
    """``cd`` with its transitions ``(i, j, r_ij)``: one feasibility LP per candidate pair
    (regions relaxed by :data:`ROW_ATOL`) and ``r_ij`` on ``X_i`` cut by the preimage of
    ``X_j`` (module docstring, step 4)."""
    from dataclasses import replace

    pairs = candidate_pairs(cd) if pairs is None else pairs
    A, c, E, f = cd.sys.A, cd.sys.c, cd.sys.E, cd.sys.f
    sets = [(np.vstack([E[i], E[j] @ A[i]]), np.r_[f[i], f[j] - E[j] @ c[i]])
            for i, j in pairs]
    tf, tr, nl = _distance_lps(sets)
    trans = [(i, j, 0.0 if cd.linear[i] else float(tr[k]))
             for k, (i, j) in enumerate(pairs) if tf[k]]
    return replace(cd, transitions=trans, lps=cd.lps + nl)


# ---------------------------------------------------------------------- LMI blocks
def _bar(A, c):
    n = A.shape[0]
    out = np.zeros((n + 1, n + 1))
    out[:n, :n], out[:n, n], out[n, n] = A, c, 1.0
    return out


def _ebar(E, f):
    """``[-E, f]`` and the row ``[0, 1]`` (``1 >= 0``: products with it are the linear
    terms of the S-procedure), so ``Ebar [y; 1] >= 0`` on the region."""
    E = np.asarray(E, float)
    out = np.hstack([-E, np.asarray(f, float)[:, None]])
    one = np.zeros((1, E.shape[1] + 1))
    one[0, -1] = 1.0
    return np.vstack([out, one])


def _dmarg(n: int, rho: float) -> np.ndarray:
    D = np.eye(n + 1)
    D[n, n] = rho
    return D


def _embed(X, n: int):
    """``diag(X, 0)`` as an (n+1) x (n+1) matrix (numpy or cvxpy)."""
    if isinstance(X, np.ndarray):
        out = np.zeros((n + 1, n + 1))
        out[:n, :n] = X
        return out
    import cvxpy as cp
    return cp.bmat([[X, np.zeros((n, 1))], [np.zeros((1, n)), np.zeros((1, 1))]])


def _blocks(cd: Conditioned, kind: str, P: list, U: dict, margin: float) -> dict:
    """Every LMI block ``name -> (matrix, terms)`` at given matrices (numpy or cvxpy).

    ``P`` holds, per Lyapunov piece, the ``n x n`` matrix of a linear piece or the full
    ``(n+1) x (n+1)`` one; ``margin`` is put into the decrease blocks (``0`` to get the
    bare quadratic forms)."""
    sys = cd.sys
    n = sys.n
    lin = cd.linear
    out = {}

    def full(i):
        return _embed(P[i], n) if lin[i] else P[i]

    if kind == "cqlf":
        Px = P[0]
        for i in range(len(sys.A)):
            Ai, ci = sys.A[i], sys.c[i]
            if lin[i]:
                out[("dec", i)] = Ai.T @ Px @ Ai - Px + margin * np.eye(n)
            else:
                Ab, Eb = _bar(Ai, ci), _ebar(sys.E[i], sys.f[i])
                Pb = _embed(Px, n)
                out[("dec", i)] = (Ab.T @ Pb @ Ab - Pb + Eb.T @ U[("dec", i)] @ Eb
                                   + margin * _dmarg(n, cd.r[i] ** 2))
        out[("pos", 0)] = np.eye(n) - Px
        return out
    for i in range(len(sys.A)):
        if lin[i]:
            out[("pos", i)] = np.eye(n) - P[i]
        else:
            Eb = _ebar(sys.E[i], sys.f[i])
            out[("pos", i)] = _embed(np.eye(n), n) - P[i] + Eb.T @ U[("pos", i)] @ Eb
    for i, j, rij in cd.transitions:
        Ai, ci = sys.A[i], sys.c[i]
        if lin[i] and lin[j]:
            out[("dec", i, j)] = Ai.T @ P[j] @ Ai - P[i] + margin * np.eye(n)
            continue
        Ab = _bar(Ai, ci)
        Eb = np.vstack([_ebar(sys.E[i], sys.f[i])[:-1], _ebar(sys.E[j], sys.f[j]) @ Ab])
        out[("dec", i, j)] = (Ab.T @ full(j) @ Ab - full(i) + Eb.T @ U[("dec", i, j)] @ Eb
                              + margin * _dmarg(n, rij ** 2))
    return out


def work(cd: Conditioned, kind: str, pairs: list | None = None) -> int:
    """SDP size in the units of :data:`WORK_CAP`: ``(n + 1)^4`` per LMI block (a block of
    dimension ``n + 1`` whose entries are linear in a Lyapunov matrix of ``(n + 1)^2``
    unknowns; twice that for a transition, which involves two), summed over the blocks.
    Counted from the number of regions, transitions and the state dimension only, so the
    decision does not depend on the units (the rows left after the redundancy LPs do).
    ``pairs``: the transitions of the piecewise search (default: ``cd``'s; a candidate
    list bounds them before any LP)."""
    b = (cd.sys.n + 1) ** 4
    m = len(cd.sys.A)
    if kind == "cqlf":
        return int((m + 1) * b)
    t = len(cd.transitions) if pairs is None else len(pairs)
    return int((m + 2 * t) * b)


def _solve(cd: Conditioned, kind: str):
    import cvxpy as cp

    sys = cd.sys
    n, m = sys.n, len(sys.A)
    lin = cd.linear
    cons, U = [], {}

    def mult(rows):
        V = cp.Variable((rows, rows), symmetric=True)
        cons.extend([V >= 0, cp.diag(V) == 0])
        return V

    if kind == "cqlf":
        P = [cp.Variable((n, n), symmetric=True)]
        for i in range(m):
            if not lin[i]:
                U[("dec", i)] = mult(len(sys.f[i]) + 1)
        cons.append(P[0] << P_MAX * np.eye(n))
    else:
        P = [cp.Variable((n, n) if lin[i] else (n + 1, n + 1), symmetric=True)
             for i in range(m)]
        for i in range(m):
            if not lin[i]:
                U[("pos", i)] = mult(len(sys.f[i]) + 1)
        for i, j, _ in cd.transitions:
            if not (lin[i] and lin[j]):
                U[("dec", i, j)] = mult(len(sys.f[i]) + len(sys.f[j]) + 1)
        cons += [p << P_MAX * np.eye(p.shape[0]) for p in P]
    gamma = cp.Variable()
    cons.append(gamma <= 1.0)
    obj = gamma
    blocks = _blocks(cd, kind, P, U, gamma)
    cons += [(B + B.T) / 2 << 0 for B in blocks.values()]
    prob = cp.Problem(cp.Maximize(obj), cons)
    size = {"variables": int(sum(v.size for v in prob.variables())),
            "lmi_blocks": len(blocks), "multipliers": len(U)}
    try:
        with warnings.catch_warnings():       # an inaccurate answer is reported (status)
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return None, f"solver error: {exc}", size
    if prob.status not in ("optimal", "optimal_inaccurate"):
        return None, f"SDP {prob.status}", size
    return Certificate(kind, [np.array(p.value) for p in P],
                       {key: np.array(v.value) for key, v in U.items()}, cd,
                       float(gamma.value)), prob.status, size


def check(cert: Certificate) -> tuple[bool, dict]:
    """Independent check of a certificate: eigenvalues of every LMI block at its matrices.

    Multipliers are clipped to ``>= 0`` with zero diagonal and every matrix symmetrised
    before the blocks are formed (numpy, double precision); a decrease block is formed with
    ``CHECK_MARGIN`` times the solver's margin and accepted when its largest eigenvalue is
    ``<= -ROUND_RTOL (1 + |terms|)``; a positivity block (``CHECK_MARGIN |y|^2`` asked)
    within :data:`POS_ATOL`.  Returns ``(accepted, {block: largest eigenvalue})``."""
    cd = cert.cond
    P = [(np.asarray(p, float) + np.asarray(p, float).T) / 2 for p in cert.P]
    U = {}
    for key, v in cert.U.items():
        w = np.maximum((v + v.T) / 2, 0.0)
        np.fill_diagonal(w, 0.0)
        U[key] = w
    n = cd.sys.n
    scale = max(1.0, max(float(np.abs(p).max()) for p in P))
    uscale = max([1.0] + [float(np.abs(u).max(initial=0.0)) for u in U.values()])
    terms = scale * max(1.0, max(float(np.abs(a).max()) ** 2 for a in cd.sys.A)) + uscale
    lam, ok = {}, True
    if not (np.isfinite(cert.margin) and cert.margin > 0):
        return False, {}
    for name, B in _blocks(cd, cert.kind, P, U, CHECK_MARGIN * cert.margin).items():
        S = (B + B.T) / 2
        if name[0] == "pos":
            S = S.copy()
            S[:n, :n] -= (1.0 - CHECK_MARGIN) * np.eye(n)    # asked I, accept CHECK_MARGIN
            thr = POS_ATOL * scale
        else:
            thr = -ROUND_RTOL * (1.0 + terms)
        lam[name] = float(np.linalg.eigvalsh(S)[-1])
        ok &= lam[name] <= thr
    return bool(ok), lam


def find_divergence(sys: PWASystem, *, starts: int = 200, steps: int = 200,
                    seed: int = 0) -> np.ndarray | None:
    """A simulated switching trajectory whose norm grows by :data:`GROWTH` inside the box.

    Starts: seeded random directions at ``1e-4`` of the box (or of 1 when it is infinite),
    so that a trajectory can grow by ``GROWTH`` and stay inside.  Returns the trajectory
    (``(steps + 1, n)``) or ``None``."""
    rng = np.random.default_rng(seed)
    r0 = 1e-4 * (sys.box if np.isfinite(sys.box) else 1.0)
    for _ in range(starts):
        x = rng.standard_normal(sys.n)
        x *= r0 / np.linalg.norm(x)
        traj = [x]
        for _ in range(steps):
            i = sys.mode(x)
            if i < 0:
                break
            x = np.asarray(sys.A[i], float) @ x + np.asarray(sys.c[i], float)
            traj.append(x)
            if np.abs(x).max() > sys.box:
                break
            if np.linalg.norm(x) >= GROWTH * np.linalg.norm(traj[0]):
                return np.array(traj)
    return None


def certify(sys: PWASystem, *, work_cap: int = WORK_CAP) -> Certification:
    """Common quadratic, then piecewise quadratic; a divergence search when neither holds.

    Returns a :class:`Certification`: ``verdict`` (one of :data:`VERDICTS`), ``kind``
    (``"cqlf"``, ``"pwq"`` or ``"none"``), ``reason`` (what was proved or why nothing was),
    ``margin``, ``check`` (the independent check's outcome of the accepted or last answer:
    ``accepted``, ``max_eig`` of the decrease blocks, threshold), ``attempts`` (per kind:
    status, size, check, CPU seconds), ``conditioning`` (rows, LPs, transitions) and
    ``trajectory`` when a diverging one was found.  The accepted :class:`Certificate` is
    its (private) ``certificate``.
    """
    t0 = time.process_time()
    out: dict = {"margin": None, "check": None, "check_margin": CHECK_MARGIN,
                 "work_cap": int(work_cap), "attempts": {}}
    if len(sys.A) * sys.n > CONDITION_CAP:
        w = len(sys.A) * sys.n
        out["attempts"] = {k: {"status": "skipped", "work": w} for k in ("cqlf", "pwq")}
        out.update(verdict=VERDICTS[1], kind="none", check=None,
                   reason=f"not attempted (size: {len(sys.A)} regions x state dimension "
                          f"{sys.n} = {w} > CONDITION_CAP {CONDITION_CAP})")
        return Certification(**out)
    try:
        cd = condition(sys)
    except WorkbenchError as exc:
        out.update(verdict=VERDICTS[1], kind="none", reason=f"not conditioned: {exc}")
        return Certification(**out)
    out["conditioning"] = {
        "modes": len(cd.sys.A), "n": cd.sys.n, "empty_modes": len(cd.empty),
        "rows_in": cd.rows_in, "rows_out": cd.rows_out, "transitions": None,
        "lps": cd.lps, "cpu_s": time.process_time() - t0}
    last_check = None
    reasons = []
    for kind in ("cqlf", "pwq"):
        if kind == "pwq":
            pairs = candidate_pairs(cd)
            w = work(cd, kind, pairs)
            if w <= work_cap:             # the LPs only when the bound fits the cap
                t1 = time.process_time()
                cd = with_transitions(cd, pairs)
                w = work(cd, kind)
                out["conditioning"].update(transitions=len(cd.transitions), lps=cd.lps,
                                           cpu_s=out["conditioning"]["cpu_s"]
                                           + time.process_time() - t1)
            nt = len(pairs) if cd.transitions is None else len(cd.transitions)
            what = (f"{len(cd.sys.A)} regions + {nt} "
                    f"{'candidate ' if cd.transitions is None else ''}transitions")
        else:
            w = work(cd, kind)
            what = f"{len(cd.sys.A)} regions"
        att = {"work": w}
        out["attempts"][kind] = att
        if w > work_cap:
            att["status"] = "skipped"
            reasons.append(f"{kind}: not attempted (size: {what}, state dimension "
                           f"{cd.sys.n}: SDP work {w} > work cap {work_cap})")
            continue
        t1 = time.process_time()
        cert, status, size = _solve(cd, kind)
        att.update(status=status, size=size)
        if cert is None:
            att["cpu_s"] = time.process_time() - t1
            reasons.append(f"{kind}: {status}")
            continue
        ok, lam = check(cert)
        dec = [v for k, v in lam.items() if k[0] == "dec"]
        pos = [v for k, v in lam.items() if k[0] == "pos"]
        last_check = {"accepted": ok, "max_eig_decrease": max(dec, default=None),
                      "max_eig_positivity": max(pos, default=None), "blocks": len(lam)}
        att.update(check=ok, margin=cert.margin, max_eig_decrease=last_check["max_eig_decrease"],
                   cpu_s=time.process_time() - t1)
        if ok:
            out.update(verdict=VERDICTS[0], kind=kind, check=last_check, margin=cert.margin,
                       reason=f"{kind} found by Clarabel and accepted by the independent "
                              f"eigenvalue check ({len(lam)} blocks)",
                       cpu_s=time.process_time() - t0, certificate=cert)
            return Certification(**out)
        if not cert.margin > 0:
            # the S-procedure is sufficient, not necessary: a margin <= 0 says no
            # certificate of this form was found, not that none exists
            reasons.append(f"{kind}: none found (the SDP's largest decrease margin is "
                           f"{cert.margin:.3g} <= 0, {status}; the S-procedure is "
                           f"sufficient, not necessary)")
        else:
            reasons.append(f"{kind}: the solver's answer ({status}, margin "
                           f"{cert.margin:.3g}) is rejected by the independent check "
                           f"(largest decrease-block eigenvalue "
                           f"{last_check['max_eig_decrease']:.3g})")
    traj = find_divergence(sys)
    out["check"] = last_check
    out["cpu_s"] = time.process_time() - t0
    if traj is not None:
        out.update(verdict=VERDICTS[2], kind="none", trajectory=traj.tolist(),
                   reason="; ".join(reasons + ["a simulated trajectory grows by "
                                               f"{GROWTH:g} inside the box"]))
        return Certification(**out)
    out.update(verdict=VERDICTS[1], kind="none", reason="; ".join(reasons))
    return Certification(**out)


def _chebyshev_radii(slices: list, box: float, n_par: int) -> np.ndarray:
    """Chebyshev radius of every slice ``{w : E w <= f}`` of :func:`mpc_pwa` (``nan``
    when its LP has no optimum, i.e. the slice is empty).

    ``max r  s.t.  E w + |E_j|_2 r <= f,  r <= box`` for all slices at once by
    :func:`workbench.analysis.constrained.solve_chebyshev` (one mapped CasADi HiGHS call;
    rows padded with void ones).  Its bound ``|w|_inf <= sqrt(n_par) box`` adds no
    constraint at an optimum ``r >= 0``: the slices lie in the exploration's box,
    ``|w|_2 <= sqrt(n_par) box`` (see :func:`mpc_pwa`); a slice without interior has
    ``r < 0`` or no point, either way ``<= REGION_RTOL``.  A slice whose batched answer
    fails the residual check is solved alone by ``scipy.optimize.linprog`` (HiGHS), the
    LP without the bound."""
    N = len(slices)
    if N == 0:
        return np.zeros(0)
    nw = slices[0][0].shape[1]
    rows = max(E.shape[0] for E, _ in slices)
    A = np.zeros((N, rows, nw + 1))
    ub = np.full((N, rows), np.inf)
    for k, (E, f) in enumerate(slices):
        m = E.shape[0]
        A[k, :m, :nw], A[k, :m, nw], ub[k, :m] = E, np.linalg.norm(E, axis=1), f
    radius, _ = cs.solve_chebyshev(A, ub, box, cap=np.sqrt(n_par) * box * (1 + 1e-9))
    for k in np.flatnonzero(~np.isfinite(radius)):
        from scipy.optimize import linprog

        E, f = slices[k]
        res = linprog(np.r_[np.zeros(nw), -1.0],
                      A_ub=np.column_stack([E, np.linalg.norm(E, axis=1)]), b_ub=f,
                      bounds=[(None, None)] * nw + [(None, box)], method="highs")
        radius[k] = -res.fun if res.status == 0 else np.nan
    return radius


def mpc_pwa(ctrl, emp, setpoint) -> tuple[PWASystem, dict]:
    """The constrained MPC loop for a fixed setpoint as a :class:`PWASystem`.

    State: the coordinates ``w`` of ``z = [X; u(k-1)]`` in the space of the explicit law
    (``z = P_z w``; the reachable space is invariant under every closed loop), shifted by
    the equilibrium ``w*`` of the region that contains it.  Mode ``i``: ``z+ = (Phi_a +
    B_a C D_z,i) z + B_a C (D_r,i Y_sp + d_i)`` on the slice of region ``i`` at the
    setpoint (its rows include the exploration's box); regions whose slice has no interior
    point (Chebyshev LP, :func:`_chebyshev_radii`, radius ``<= REGION_RTOL``) are left out.  ``box``
    of the system: a bound on ``|w - w*|_inf`` implied by the exploration's box (so that
    it adds no constraint).
    ``emp`` is an :class:`~workbench.analysis.explicit.ExplicitMPC`.
    """
    model = ctrl.model
    nz = model.nx + model.nu
    st = cs.augmented_structure(ctrl, 1e-10)
    P = emp.basis
    colz = np.abs(P[:nz]).max(axis=0) > 0
    if np.any(np.abs(P[nz:, colz]) > 0) or np.any(np.abs(P[:nz, ~colz]) > 0):
        raise WorkbenchError("emp: the parameter basis does not split into state and setpoint")
    r = np.atleast_1d(np.asarray(setpoint, float))
    if r.size != model.ny:
        raise WorkbenchError(f"setpoint: expected {model.ny} values, got {r.size}")
    Ysp = np.concatenate([np.full(Pj, r[j]) for j, Pj in enumerate(ctrl.P)])
    Pr = P[nz:, ~colz]
    s, *_ = np.linalg.lstsq(Pr, Ysp, rcond=None)
    if np.abs(Pr @ s - Ysp).max() > 1e-9 * (1 + np.abs(Ysp).max()):
        raise WorkbenchError("setpoint: not in the parameter space of the law")
    Pz = P[:nz, colz]
    Pzi = np.linalg.pinv(Pz)
    ends = np.r_[emp.starts[1:], emp.E.shape[0]]
    slices = []
    for a0, a1 in zip(emp.starts, ends, strict=True):
        E, f = emp.E[a0:a1], emp.f[a0:a1]
        slices.append((E[:, colz], f - E[:, ~colz] @ s))
    radius = _chebyshev_radii(slices, float(emp.meta["box"]), P.shape[0])
    modes = []
    for i, (Ew, fw) in enumerate(slices):
        if not radius[i] > cs.REGION_RTOL:
            continue
        D, d = emp.D[i], emp.d[i]
        Acl = st.Phi_a + st.B_a @ emp.C @ D[:, :nz]       # dU = D p + d, du = C dU
        b = st.B_a @ emp.C @ (D[:, nz:] @ Ysp + d)
        modes.append((i, Pzi @ Acl @ Pz, Pzi @ b, Ew, fw))
    eq = None
    for i, Aw, bw, Ew, fw in modes:
        try:
            w = np.linalg.solve(np.eye(Aw.shape[0]) - Aw, bw)
        except np.linalg.LinAlgError:
            continue
        if np.all(Ew @ w <= fw + 1e-9 * (1 + np.abs(fw))):
            eq = (i, w)
            break
    if eq is None:
        raise WorkbenchError("setpoint: no region holds an equilibrium of its own law")
    w0 = eq[1]
    E = [m[3] for m in modes]
    f = [m[4] - m[3] @ w0 for m in modes]
    # |w - w*|_inf <= |a|_2 + |w*|_inf <= sqrt(len(p)) box + |w*|_inf: the exploration's
    # box rows |p_j / unit_j| <= box bound every slice (a = Q^T (p / units), Q orthonormal)
    box = (np.sqrt(P.shape[0]) * float(emp.meta["box"]) + np.abs(w0).max()) * (1 + 1e-9)
    sysm = PWASystem(A=[m[1] for m in modes],
                     c=[m[1] @ w0 + m[2] - w0 for m in modes], E=E, f=f, box=float(box))
    return sysm, {"regions": [m[0] for m in modes], "equilibrium_region": eq[0],
                  "equilibrium": (Pz @ w0).tolist()}


def loop_certificate(ctrl, cons, ex, setpoint, *, work_cap: int = WORK_CAP) -> Certification:
    """:func:`certify` on the constrained MPC loop of an exploration at a fixed setpoint.

    ``ex`` is a :class:`~workbench.analysis.regions.Exploration` (status ``"done"``: every
    region of the box was reached; else nothing is certified).  Returns the
    :class:`Certification` of :func:`certify` with ``setpoint``, ``regions`` (modes of the
    switched loop), ``n`` (its state dimension) and ``equilibrium_region``; the accepted
    :class:`Certificate` is its (private) ``certificate``."""

    r = [float(v) for v in np.atleast_1d(np.asarray(setpoint, float))]
    if ex.status != "done":
        return Certification(verdict=VERDICTS[1], kind="none", setpoint=r,
                             reason="not attempted: the exploration is partial (not every "
                                    "region of the box was reached)")
    emp = ExplicitMPC.from_exploration(ctrl, cons, ex, labels=False)
    try:
        sysm, info = mpc_pwa(ctrl, emp, r)
    except WorkbenchError as exc:
        return Certification(verdict=VERDICTS[1], kind="none", setpoint=r,
                             reason=f"not attempted: {exc}")
    return replace(certify(sysm, work_cap=work_cap), setpoint=r, regions=len(sysm.A),
                   n=sysm.n, equilibrium_region=int(info["equilibrium_region"]))
