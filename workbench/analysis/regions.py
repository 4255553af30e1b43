"""Critical regions of the MPC-QP explored as a graph (thesis sec. 7.3, eqs. 7.2-7.9).

:func:`~workbench.analysis.constrained.enumerate_active_sets` tests every full-rank subset
of at most ``sum(M)`` constraint rows, so its cost grows as ``C(rows, M)``.  Here only the
regions that exist are ever solved.  The exploration starts from the unconstrained region
(the empty active set: the region of the parameter point at rest) and crosses every facet
of every region found:

1. a region ``CR_A = {a in the box: mu_A(a) >= 0, slack_i(a) >= 0 (i not in A)}`` (rows of
   :func:`~workbench.analysis.constrained.realizable_sets`, in the orthonormal coordinates
   ``a`` of the normalised parameter space, ``p = P a``) has one row per active multiplier
   and per inactive slack;
2. a row is a *facet* when the largest ball inside the region restricted to the row's
   hyperplane has radius ``> REGION_RTOL`` (one Chebyshev LP per row, in the hyperplane:
   every other row's ball constraint uses its norm projected on the hyperplane;
   ``facets="lp"``).  By default every non-constant row is crossed instead (a superset of
   the facets; the candidates of a non-facet row are decided by their own region LP, which
   costs fewer LPs than one facet LP per row of every region);
3. at the facet's Chebyshev centre the tight rows are ``T = A + (rows tight on the facet:
   the facet row if it is a slack, rows constant and zero on its hyperplane, and the rows
   tight on all of ``CR_A`` when it is a degenerate piece)``.  The optimal move is
   continuous in the parameters, so the active set of every region across the facet is a
   subset of ``T``: every full-rank subset of ``T`` not tested yet is a candidate, decided
   by the same Chebyshev LP as the enumeration's (degenerate regions -- dependent tight
   rows -- are found as one piece per LICQ basis, exactly as there).

The exploration ends when no facet has an untested candidate.  The parameter space is
``theta = [X; u(k-1); Y_sp]`` restricted to a stated space (default ``"reachable"``: the
part of ``[X; u(k-1)]`` reachable from rest) and setpoint reading, inside the box of
:data:`~workbench.analysis.constrained.REGION_BOX` parameter units.  The region set equals
the enumeration's connected to the unconstrained region (on a convex feasible parameter
set, that is all of it).

The LPs are CasADi ``conic`` HiGHS calls mapped over batches (the enumeration's
:func:`~workbench.analysis.constrained.solve_chebyshev`); batches go through a ``map``
argument (``functools.partial(workbench.app.parallel.map_tasks, executor="process")``) with
the same result as the serial run: the order of the work is fixed by the sets, not by the
executor.
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import itertools
import pickle
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from workbench.analysis import constrained as cs
from workbench.analysis.certificate import Certification, loop_certificate
from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import OMIT_NONE, PRIVATE
from workbench.base.spectra import DEFAULT_TOL, MARGINAL_TOL, verdict
from workbench.base.tol import CONSTRAINT_RANK_RTOL
from workbench.design.mpc import UnconstrainedMPC

__all__ = [
    "DegenerateSummary",
    "Exploration",
    "ExplorationSummary",
    "ExploredRegion",
    "MAX_TIGHT",
    "SkippedSummary",
    "explore",
    "problem_summary",
    "summarise",
]

MAX_TIGHT = 24
"""Largest tight set at a facet whose full-rank subsets are tried (``2^24`` candidates
would be beyond any budget); a facet with more tight rows is reported as unresolved."""


@dataclass(frozen=True)
class ExploredRegion:
    """One realizable one-sided active set found by the exploration.

    ``region`` is the enumeration's :class:`~workbench.analysis.constrained.Region` (radius,
    centre, tight rows); ``rho`` the exact spectral radius of the part of the closed loop
    reachable from rest, ``verdict`` its reading (:data:`~workbench.model.poles.
    MARGINAL_TOL`), ``singular`` whether the KKT matrix was singular (minimum-norm law).
    """

    region: cs.Region
    rho: float
    verdict: str
    singular: bool = False

    @property
    def active(self) -> tuple[int, ...]:
        return self.region.active

    @property
    def radius(self) -> float:
        return self.region.radius


@dataclass(frozen=True, eq=False)
class Exploration:
    """Outcome of :func:`explore`.

    Attributes
    ----------
    regions : list of ExploredRegion
        Realizable sets in discovery order (the unconstrained region first).
    status : str
        ``"done"``: no facet leads to an untested set; ``"partial"``: some facet could not
        be resolved (``unresolved``) or an LP failed (``failed``).
    tested : int
        Candidate sets decided by a region LP (the empty set included).
    facet_lps : int
        Facet LPs solved.
    facets : int
        Facets found (rows whose hyperplane meets the region in a full-dimensional face).
    unresolved : list of (active set, row, reason)
    failed : list of active sets whose region or facet LP returned no valid point.
    batches : int
        Frontier batches processed (at most ``4 chunk`` sets each, in discovery order).
    P, units : ndarray
        The parameter basis ``p = P a`` and units (:func:`~workbench.analysis.constrained.
        normalised_basis`).
    """

    regions: list
    status: str
    tested: int
    facet_lps: int
    facets: int
    unresolved: list
    failed: list
    space: str
    setpoint: str
    box: float
    rtol: float
    P: np.ndarray
    units: np.ndarray
    keep: np.ndarray
    batches: int = 0
    _index: dict = field(default_factory=dict, repr=False)

    def active_sets(self) -> set[tuple[int, ...]]:
        """The realizable sets as sorted row tuples."""
        return {tuple(sorted(r.active)) for r in self.regions}

    def counts(self) -> dict[str, int]:
        """Realizable sets by verdict of their closed loop."""
        out = {"stable": 0, "marginal": 0, "unstable": 0}
        for r in self.regions:
            out[r.verdict] += 1
        return out

    def degenerate(self, cons: cs.ConstraintSet) -> list[cs.DegenerateRegion]:
        return cs.degenerate_regions(cons, [r.region for r in self.regions])


def _facet_tight_sets(chunk, ctrl, cons, P, units, keep, box, rtol, facet_lp=True):
    """For each set of ``chunk`` (realizable): ``(facet LPs, facets, [(row, T)], failed)``.

    ``row`` is ``("mu", i)`` or ``("slack", i)`` for constraint row ``i``; ``T`` the sorted
    tight rows at the facet's Chebyshev centre (module docstring, step 3).
    """
    Qn = P / units[:, None]
    Bx, bb = cs.box_rows(Qn, box)
    out = [None] * len(chunk)
    for m, idx in cs.by_size(chunk).items():
        acts = np.array([chunk[k] for k in idx], dtype=int).reshape(len(idx), m)
        R, r0, ref, inact = cs.region_rows(ctrl, cons, acts, P, keep)
        N, nr, na = R.shape
        rn = np.linalg.norm(R, axis=2)
        const = rn <= cs.ROW_RTOL * ref
        zero = const & (np.abs(r0) <= cs.ROW_RTOL * ref)
        ids = np.concatenate([acts, inact], axis=1)                 # constraint row of each
        # one facet LP per non-constant row: rows of [a; r] <= rhs
        jobs = [(j, i) for j in range(N) for i in range(nr) if not const[j, i]]
        nb = Bx.shape[0]
        nq = len(jobs) if facet_lp else 0
        A = np.zeros((nq, nr + nb + 2, na + 1))
        rhs = np.zeros((nq, nr + nb + 2))
        # every row k on the hyperplane of every row i (vectorised over the pairs):
        # along = R_k . n_i, projected norm, value at the foot point -c_i n_i
        jj = np.array([j for j, _ in jobs], dtype=int)
        ii = np.array([i for _, i in jobs], dtype=int)
        nvec = R[jj, ii] / rn[jj, ii][:, None]                     # (Q, na)
        cvec = r0[jj, ii] / rn[jj, ii]                             # hyperplane n . a = -c
        along = np.einsum("qka,qa->qk", R[jj], nvec)               # (Q, nr)
        pn_all = np.linalg.norm(R[jj] - along[:, :, None] * nvec[:, None, :], axis=2)
        val_all = r0[jj] - along * cvec[:, None]
        refq = ref[jj]
        flat_all = (pn_all <= cs.ROW_RTOL * refq) | const[jj]
        flat_all[np.arange(len(jobs)), ii] = True
        on_plane = flat_all & (np.abs(val_all) <= cs.ROW_RTOL * refq)
        on_plane[np.arange(len(jobs)), ii] = True
        empty = np.any(flat_all & ~on_plane & (val_all < -cs.ROW_RTOL * refq), axis=1)
        for q, (j, _i) in enumerate(jobs if facet_lp else ()):
            n_i, c_i, Rk = nvec[q], cvec[q], R[j]
            flat, pn = flat_all[q], pn_all[q]
            sc = np.where(flat, 1.0, pn)
            A[q, :nr, :na] = np.where(flat[:, None], 0.0, -Rk / sc[:, None])
            A[q, :nr, na] = 1.0
            rhs[q, :nr] = np.where(flat, box, r0[j] / sc)
            bproj = Bx - (Bx @ n_i)[:, None] * n_i[None, :]
            bpn = np.linalg.norm(bproj, axis=1)
            bflat = bpn <= cs.ROW_RTOL
            A[q, nr:nr + nb, :na] = Bx
            A[q, nr:nr + nb, na] = np.where(bflat, 0.0, bpn)
            rhs[q, nr:nr + nb] = bb
            A[q, nr + nb, :na], rhs[q, nr + nb] = n_i, -c_i
            A[q, nr + nb + 1, :na], rhs[q, nr + nb + 1] = -n_i, c_i
        if facet_lp:
            r, _ = cs.solve_chebyshev(A, rhs, box)
        else:                               # every row is crossed (a superset of the facets)
            r = np.full(len(jobs), float(box))
        per = {j: [] for j in range(N)}
        bad = set()
        for q, (j, i) in enumerate(jobs):
            if empty[q]:
                continue
            if not np.isfinite(r[q]):
                bad.add(j)
                continue
            if r[q] <= rtol:
                continue
            T = set(int(v) for v in acts[j]) | set(int(v) for v in ids[j][zero[j]])
            T |= {int(ids[j, k]) for k in np.flatnonzero(on_plane[q]) if k >= m}
            kind = "mu" if i < m else "slack"
            per[j].append(((kind, int(ids[j, i])), tuple(sorted(T))))
        counts = {j: 0 for j in range(N)}
        if facet_lp:
            for j, _ in jobs:
                counts[j] += 1
        for j, k in enumerate(idx):
            out[k] = (counts[j], len(per[j]), per[j], j in bad)
    return out


def _candidates(T: tuple[int, ...], Gu: np.ndarray, max_rows: int, seen: set) -> list:
    """Full-rank subsets of ``T`` not in ``seen`` (size ``<= max_rows``; unit-norm rows
    ``Gu``, :data:`~workbench.base.tol.CONSTRAINT_RANK_RTOL`).  Every subset looked at is
    added to ``seen``, so each is rank-tested once."""
    out = []
    for s in range(1, min(len(T), max_rows) + 1):
        new = [c for c in itertools.combinations(T, s) if c not in seen]
        if not new:
            continue
        seen.update(new)
        smin = np.linalg.svd(Gu[np.array(new, dtype=int)], compute_uv=False)[:, -1]
        out.extend(c for c, v in zip(new, smin, strict=True) if v > CONSTRAINT_RANK_RTOL)
    return out


def _chunks(seq: list, size: int) -> list[list]:
    return [seq[i:i + size] for i in range(0, len(seq), size)]


def explore(
    ctrl: UnconstrainedMPC,
    cons: cs.ConstraintSet,
    *,
    space: str = "reachable",
    setpoint: str = "constant",
    box: float = cs.REGION_BOX,
    rtol: float = cs.REGION_RTOL,
    absent: Sequence[bool] | None = None,
    krylov_tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
    map: Callable | None = None,   # noqa: A002 -- the builtin's role: map(fn, items)
    chunk: int = 64,
    max_regions: int | None = None,
    max_tested: int | None = None,
    facets: str = "rows",
) -> Exploration:
    """Explore the critical regions of the MPC-QP from the unconstrained region.

    See the module docstring.  ``map(fn, items) -> list`` runs the batches (default: in
    this process); any executor gives the same :class:`Exploration`.  ``max_regions`` (a
    work budget, counted in regions) and ``max_tested`` (counted in region LPs) stop the
    exploration with status ``"partial"``.

    ``facets="lp"`` decides by one facet LP per row which rows are facets and crosses only
    those (module docstring, step 2); the default ``"rows"`` crosses every non-constant row
    (a superset of the facets, with the tight set on its hyperplane found the same way):
    the candidates of a non-facet row are decided by their own region LP, so the region set
    is the same and, on sec. 7.3.1, about ten times fewer LPs are solved (every candidate is
    tested once, while every row of every region would need its facet LP).

    Raises :class:`WorkbenchError` when the unconstrained region is not full-dimensional
    (the bounds exclude the point at rest).

    Examples
    --------
    >>> import workbench as wb
    >>> m = wb.DualModel.from_plant(wb.tf([1.0], [1.0, 1.0], Ts=0.3), n=8, slow="exact")
    >>> ctrl = wb.unconstrained(m, P=8, M=2, lam=0.1)
    >>> spec = wb.MPCSpec(P=8, M=2, lam=0.1, du_min=-0.5, du_max=0.5)
    >>> rows = wb.constraint_set(wb.MPCQP(m, spec.resolve(m)))
    >>> ex = wb.explore(ctrl, rows.cons, absent=rows.absent)
    >>> ex.status, len(ex.regions), ex.counts()
    ('done', 9, {'stable': 3, 'marginal': 6, 'unstable': 0})
    """
    for name, v in (("box", box), ("rtol", rtol)):
        if not np.isfinite(v) or v <= 0:
            raise WorkbenchError(f"{name}: expected a finite positive number, got {v!r}")
    for name, v in (("max_regions", max_regions), ("max_tested", max_tested)):
        if v is not None:
            checks.integer(v, name, 1)
    keep = np.ones(cons.n_rows, bool) if absent is None else ~np.asarray(absent, bool)
    if keep.shape != (cons.n_rows,):
        raise WorkbenchError(f"absent: expected {cons.n_rows} flags, got {keep.shape}")
    P, units = cs.normalised_basis(ctrl, cons, space, setpoint, absent=~keep,
                                   krylov_tol=krylov_tol)
    run = map or cs.serial_map
    kw = dict(ctrl=ctrl, cons=cons, P=P, units=units, keep=keep, box=float(box),
              rtol=float(rtol))
    f_reg = partial(cs.chunk_regions, **kw)
    if facets not in ("rows", "lp"):
        raise WorkbenchError(f"facets: expected 'rows' or 'lp', got {facets!r}")
    f_fac = partial(_facet_tight_sets, **kw, facet_lp=facets == "lp")
    st = cs.augmented_structure(ctrl, krylov_tol)
    f_rho = partial(cs.chunk_rho, ctrl=ctrl, cons=cons, st=st, marginal_tol=marginal_tol)
    max_rows = ctrl.A.shape[1]
    Gu = cs.unit_rows(cons.G)
    looked: set[tuple[int, ...]] = {()}   # subsets rank-tested (full-rank ones: LP-tested)

    def decide(sets):
        regs = [r for part in run(f_reg, _chunks(sets, chunk)) for r in part]
        real = [r for r in regs if r.realizable]
        eqs = [tuple(i // 2 for i in r.active) for r in real]
        rhos = [x for part in run(f_rho, _chunks(eqs, chunk)) for x in part]
        return regs, [ExploredRegion(r, x[0], verdict(x[0], marginal_tol), x[2])
                      for r, x in zip(real, rhos, strict=True)]

    regs0, found0 = decide([()])
    if not found0:
        raise WorkbenchError(
            f"cons: the unconstrained region is not full-dimensional (radius "
            f"{regs0[0].radius:.3g}, status {regs0[0].status}): the bounds exclude the "
            "point at rest, so there is no start for the exploration")
    found = list(found0)
    failed = [r.active for r in regs0 if r.status == "failed"]
    frontier = [r.active for r in found0]
    n_lps = n_facets = batches = 0
    n_tested = 1
    unresolved: list = []
    batch = 4 * chunk
    while frontier:
        batches += 1
        if max_regions is not None and len(found) >= max_regions:
            unresolved.extend((a, None, f"region budget of {max_regions} reached")
                              for a in frontier)
            break
        frontier, rest = frontier[:batch], frontier[batch:]
        facs = [x for part in run(f_fac, _chunks(frontier, chunk)) for x in part]
        cand: list[tuple[int, ...]] = []
        seen_T: set = set()
        for a, (nl, nf, per, bad) in zip(frontier, facs, strict=True):
            n_lps += nl
            n_facets += nf
            if bad:
                failed.append(a)
            for row, T in per:
                if T in seen_T:
                    continue
                seen_T.add(T)
                if len(T) > MAX_TIGHT:
                    unresolved.append((a, row, f"{len(T)} tight rows at the facet"))
                    continue
                cand.extend(_candidates(T, Gu, max_rows, looked))
        if max_tested is not None and n_tested + len(cand) > max_tested:
            left = cand[max_tested - n_tested:]
            cand = cand[:max_tested - n_tested]
            unresolved.append((None, None, f"LP budget of {max_tested} region LPs reached "
                                           f"({len(left)} candidate sets of this batch and "
                                           "the unexplored frontier left)"))
            rest = []
        regs, new = decide(cand)
        n_tested += len(cand)
        failed.extend(r.active for r in regs if r.status == "failed")
        found.extend(new)
        frontier = rest + [r.active for r in new]
        if max_tested is not None and n_tested >= max_tested:
            break
    status = "done" if not unresolved and not failed else "partial"
    return Exploration(regions=found, status=status, tested=n_tested, facet_lps=n_lps,
                       facets=n_facets, unresolved=unresolved, failed=failed, space=space,
                       setpoint=setpoint, box=float(box), rtol=float(rtol), P=P, units=units,
                       keep=keep, batches=batches)


LP_BUDGET = 6000
"""Work budget of :func:`problem_summary`, counted in region LPs (candidate sets decided),
not seconds: an exploration that reaches it stops with status ``"partial"`` and says how
many regions were explored and how many sets were tested.  Sec. 7.3.1 needs 2573, Wood &
Berry with du and u bounds 529."""


NOT_CERTIFIED = "not certified: per-region verdicts only (necessary, not sufficient)"
"""What per-region Schur verdicts prove about the switched (piecewise-affine) loop: nothing
beyond necessity (issue 16 item 4); a certificate's own verdict replaces it."""


def switched_loop(certificate: dict | None) -> str:
    """The statement on the switched loop of an exploration summary with the
    ``certificate`` (:attr:`ExplorationSummary.certificate`): the certificate's verdict when
    one was searched (:mod:`workbench.analysis.certificate`), else :data:`NOT_CERTIFIED`."""
    return certificate["verdict"] if certificate else NOT_CERTIFIED


@dataclass(frozen=True)
class DegenerateSummary:
    """A degenerate critical region (several LICQ bases, one region) in a summary.

    Attributes
    ----------
    rows : list of str
        The region's tight rows (``"<label> low|high"``).
    rank : int
        Rank of those rows.
    pieces : int
        LICQ bases (active sets) of the region.
    rho : float
        The largest spectral radius over the pieces' laws.
    verdict : str
        That piece's verdict.
    radius : float
        The region's Chebyshev radius (normalised parameters).
    """

    rows: list[str]
    rank: int
    pieces: int
    rho: float
    verdict: str
    radius: float


@dataclass(frozen=True)
class ExplorationSummary:
    """Summary of an exploration (:func:`summarise`, :func:`problem_summary`).

    Attributes
    ----------
    status : {"done", "partial"}
        :attr:`Exploration.status`.
    space, setpoint : str
        The parameter space and setpoint of the exploration.
    box : float
        Its box (normalised parameters).
    sets : int
        Active sets found (a degenerate region once per LICQ basis).
    regions : int
        Critical regions found (a degenerate region once).
    counts : dict
        Active sets by verdict (``stable`` / ``marginal`` / ``unstable``).
    degenerate : list of DegenerateSummary
    worst : workbench.analysis.constrained.WorstSet
    tested : int
        Region LPs solved (candidate sets decided).
    batches : int
        Batched LP calls.
    rows_crossed : int
        Rows crossed (:attr:`Exploration.facets`).
    failed, unresolved : int
        LPs that failed / candidates left undecided.
    criterion : str
        What counts as a region.
    reason : str, optional
        :func:`problem_summary`, status ``"partial"``: what stopped the exploration.
    lp_budget : int, optional
        :func:`problem_summary`: the LP budget it ran under.
    certificate : Certification, optional
        :func:`problem_summary` with ``certify_at``: the outcome of
        :func:`workbench.analysis.certificate.loop_certificate` (its private
        ``certificate`` field holds the accepted certificate).
    runtime_s : float, optional
        :func:`problem_summary`: wall seconds (a timing, not a result).
    exploration : Exploration, optional
        :func:`problem_summary`: the exploration itself (not in the JSON).
    cons : ConstraintSet, optional
        :func:`problem_summary`: its constraint rows (not in the JSON).
    """

    status: str
    space: str
    setpoint: str
    box: float
    sets: int
    regions: int
    counts: dict[str, int]
    degenerate: list[DegenerateSummary]
    worst: cs.WorstSet
    tested: int
    batches: int
    rows_crossed: int
    failed: int
    unresolved: int
    criterion: str
    reason: str | None = field(default=None, metadata=OMIT_NONE)
    lp_budget: int | None = field(default=None, metadata=OMIT_NONE)
    certificate: Certification | None = field(default=None, metadata=OMIT_NONE)
    runtime_s: float | None = field(default=None, metadata=OMIT_NONE)
    exploration: Exploration | None = field(default=None, metadata=PRIVATE)
    cons: cs.ConstraintSet | None = field(default=None, metadata=PRIVATE)


@dataclass(frozen=True)
class SkippedSummary:
    """:func:`problem_summary` when nothing was explored.

    Attributes
    ----------
    reason : str
        Why (no finite bound, ``gamma_s > 0``, the unconstrained region not
        full-dimensional).
    status : str
        ``"skipped"``.
    """

    reason: str
    status: str = "skipped"


def summarise(ex: Exploration, cons: cs.ConstraintSet) -> ExplorationSummary:
    """Summary of an exploration: counts by verdict, degenerate regions, worst."""
    deg = ex.degenerate(cons)
    by_set = {tuple(sorted(r.active)): r for r in ex.regions}
    degenerate = []
    for d in deg:
        rho = [by_set[tuple(sorted(p))].rho for p in d.pieces]
        worst_piece = by_set[tuple(sorted(d.pieces[int(np.argmax(rho))]))]
        degenerate.append(DegenerateSummary(rows=cs.row_labels(cons, d.rows), rank=d.rank,
                                            pieces=len(d.pieces), rho=max(rho),
                                            verdict=worst_piece.verdict, radius=d.radius))
    worst = max(ex.regions, key=lambda r: r.rho)
    n_pieces = sum(len(d.pieces) for d in deg)
    return ExplorationSummary(
        status=ex.status, space=ex.space, setpoint=ex.setpoint, box=ex.box,
        sets=len(ex.regions), regions=len(ex.regions) - n_pieces + len(deg),
        counts=ex.counts(), degenerate=degenerate,
        worst=cs.WorstSet(rows=cs.row_labels(cons, worst.active), rho=worst.rho,
                          verdict=worst.verdict),
        tested=ex.tested, batches=ex.batches, rows_crossed=ex.facets,
        failed=len(ex.failed), unresolved=len(ex.unresolved),
        criterion=f"full-dimensional critical region: Chebyshev radius > {ex.rtol:g} in "
                  "normalised parameters; regions reached from the unconstrained one by "
                  "crossing region rows (graph exploration); a degenerate region counts "
                  "once per LICQ basis in 'sets', once in 'regions'",
    )


#: How many :func:`problem_summary` results a process keeps (most recently used first out
#: last).  A summary is a pure function of its inputs, so a repeated call -- ``workbench
#: review`` then ``compare`` of one PLANT.toml in one process, a report's review and
#: compare pages, a compare that differs only in its loop (mismatch, plugin, LP weights)
#: -- returns a copy of the kept one instead of exploring and certifying again.
MEMO_SIZE = 8

_MEMO: OrderedDict[bytes, ExplorationSummary] = OrderedDict()

#: Modules whose constants (upper-case module globals) the summary depends on; their
#: values are part of the memo key, so a changed budget or cap is never served stale.
_MEMO_MODULES = ("workbench.analysis.regions", "workbench.analysis.constrained",
                 "workbench.analysis.certificate", "workbench.analysis.explicit")


def _memo_key(ctrl, rows, space, setpoint, box, max_tested, certify_at) -> bytes | None:
    """SHA-256 of the pickled inputs (the design, the constraint rows, the arguments and
    the constants of :data:`_MEMO_MODULES`): equal only when every input is byte-equal;
    ``None`` (no memo) when something does not pickle."""
    consts = [(name, sorted((k, v) for k, v in vars(importlib.import_module(name)).items()
                            if k.isupper() and not k.startswith("_")
                            and isinstance(v, int | float | str | tuple | frozenset | dict)))
              for name in _MEMO_MODULES]
    at = None if certify_at is None else [float(v) for v in np.ravel(certify_at)]
    try:
        blob = pickle.dumps((ctrl, rows.cons, rows.absent, space, setpoint, float(box),
                             int(max_tested), at, consts), protocol=5)
    except Exception:   # noqa: BLE001 -- an unpicklable input is simply not memoised
        return None
    return hashlib.sha256(blob).digest()


def _remember(key: bytes, out: ExplorationSummary) -> None:
    try:
        kept = copy.deepcopy(out)
    except Exception:   # noqa: BLE001 -- a result that does not copy is not memoised
        return
    _MEMO[key] = kept
    while len(_MEMO) > MEMO_SIZE:
        _MEMO.popitem(last=False)


def clear_memo() -> None:
    """Forget every kept :func:`problem_summary` result (tests of determinism call it)."""
    _MEMO.clear()


def problem_summary(ctrl: UnconstrainedMPC, problem, *, space: str = "reachable",
                    setpoint: str = "constant", box: float = cs.REGION_BOX,
                    max_tested: int | None = None, map: Callable | None = None,  # noqa: A002
                    certify_at: Sequence[float] | None = None
                    ) -> ExplorationSummary | SkippedSummary:
    """:func:`explore` on the hard rows of a problem (:func:`.constrained.constraint_set`).

    Returns :func:`summarise`'s :class:`ExplorationSummary` with ``status`` ``"done"`` /
    ``"partial"`` (budget :data:`LP_BUDGET`, failed LPs; then ``reason``), ``lp_budget``,
    ``runtime_s`` and the :class:`Exploration` and its rows as ``exploration`` / ``cons``
    (not in the JSON); or a :class:`SkippedSummary` with ``reason``.  With ``certify_at``
    (a setpoint, one value per output) the switched loop at that setpoint is certified
    (:func:`workbench.analysis.certificate.loop_certificate`) under ``certificate``.
    A repeated call on byte-equal inputs returns a copy of the kept result
    (:data:`MEMO_SIZE`; :func:`clear_memo`).
    """
    t0 = time.perf_counter()
    max_tested = LP_BUDGET if max_tested is None else max_tested
    if ctrl.gamma_s > 0:
        return SkippedSummary("the active-set laws are derived without the steady-state "
                              "weight (gamma_s > 0 is not supported)")
    rows = cs.constraint_set(problem)
    if rows is None:
        return SkippedSummary("no finite bound in [constraints]")
    key = _memo_key(ctrl, rows, space, setpoint, box, max_tested, certify_at)
    if key is not None and key in _MEMO:
        _MEMO.move_to_end(key)
        return copy.deepcopy(_MEMO[key])
    try:
        with np.errstate(all="ignore"):
            ex = explore(ctrl, rows.cons, space=space, setpoint=setpoint, box=box,
                         absent=rows.absent, max_tested=max_tested, map=map)
    except WorkbenchError as exc:
        return SkippedSummary(str(exc))
    reason = certificate = None
    if ex.status == "partial":
        reasons = sorted({u[2] for u in ex.unresolved})
        if ex.failed:
            reasons.append(f"{len(ex.failed)} LPs failed (no valid point returned)")
        reason = (f"{len(ex.regions)} regions explored ({ex.tested} sets tested) before: "
                  + "; ".join(reasons))
    if certify_at is not None:
        with np.errstate(all="ignore"):
            certificate = loop_certificate(ctrl, rows.cons, ex, certify_at)
    out = replace(summarise(ex, rows.cons), reason=reason, lp_budget=int(max_tested),
                  certificate=certificate, runtime_s=time.perf_counter() - t0,
                  exploration=ex, cons=rows.cons)
    if key is not None:
        _remember(key, out)
    return out
