"""Thesis claims (lemmas, theorems, key equations) checked numerically (REPRODUCTION.md, "Claims").

The framework
-------------
A *claim* is a statement the thesis makes, with a check that tries it on the
thesis's own systems and on seeded random ones and returns a verdict with its
evidence.  Later chapters only *add* claims::

    from studies.claims.framework import ClaimResult, claim

    @claim("theorem6.1", source="sec. 6.x, Theorem 6.1",
           statement="The closed loop stays stable if ||Delta A_c|| < RB.")
    def _theorem6_1(rng, n_random):
        ...                                  # try thesis systems, then n_random seeded ones
        return ClaimResult(verdict="fails", summary="one line for the table",
                           evidence={"counterexample": {...}, ...})

The decorated function is registered under its id when its module is imported;
modules holding claims are listed in :data:`CLAIM_MODULES` (add yours there).
:func:`run_claims` runs them and stamps ``id``, ``statement`` and ``source`` on
every result.  Rules the framework enforces (a check that breaks them counts as
a check that raised):

* ``verdict`` is one of :data:`VERDICTS`; ``summary`` is one non-empty line;
* ``evidence`` is a mapping that :func:`workbench.base.jsonify.to_json` turns into a
  document ``json.dumps(..., allow_nan=False)`` accepts;
* ``fails`` carries ``evidence["counterexample"]`` (enough to re-run it) and
  ``holds-with-correction`` carries ``evidence["correction"]`` (the corrected
  statement);
* ``vacuous`` (true, but the bound or condition is never informative on the cases
  the claim is about) carries ``evidence["vacuity"] = {"cases": n, "informative": 0,
  "what": ...}``; a ``holds`` whose vacuity record shows no informative case is
  rejected (it must say ``vacuous``), and so is a ``holds`` or ``vacuous`` that
  carries a counterexample.  The meaning of each verdict is
  :data:`~workbench.app.report.records.VERDICT_MEANINGS`.

Each claim gets its own generator, ``numpy.random.default_rng([seed,
crc32(id)])`` (:func:`claim_rng`), so adding a claim never changes the random
systems another claim draws, and a seed reproduces every verdict.  The
evidence records ``seed`` and ``n_random``: ``workbench verify --seed S
--random N`` re-runs it.

Parallel runs and split claims
------------------------------
:func:`run_claims` fans the work out through :func:`workbench.app.parallel.map_tasks`
(``executor="serial" | "process" | "dask"``).  A plain claim is one task.  A claim
registered with :func:`split_claim` declares its work as independent *units* --
``thesis`` units (the thesis's own cases) and one unit per random system -- and
a ``combine`` step that turns the unit records into the :class:`ClaimResult`;
its random units are sent in chunks of ``chunk`` systems.  Unit ``(kind,
index)`` gets its own generator, ``default_rng(SeedSequence([seed, crc32(id)],
spawn_key=(k, index)))`` with ``k = 0`` for thesis units and ``1`` for random
ones (:func:`unit_rng`; the children of :func:`claim_rng`'s seed sequence), so
a unit's record depends only on ``(seed, id, kind, index)``: not on the chunking,
the executor or the number of workers.  :func:`run_claim` runs the same units
serially through the same task function, so ``run_claim``, ``run_claims(...,
executor="serial")`` and ``executor="process"`` return identical results
(tracebacks of a raising unit included).  Every task runs with single-threaded
OpenBLAS (restored afterwards): the claims work on many small matrices, where BLAS
threads only add contention.

Chapter 5 claims (observer of the dual model, sec. 5.4.3-5.5.2)
-----------------------------------------------------------------
``eq5.20``, ``lemma5.1``, ``lemma5.2`` and ``lemma5.2.dmc_deadbeat``.  They are
about the estimation-error matrix ``F = (I - K H) Phi`` of the filter-form
observer (eq. 5.18) of an incremental SISO dual model (eq. 2.13, ``n + 1``
prediction states, ``d = 0``, no steady-state state).  Controller settings
(``P``, ``M``, ``lam``) do not enter ``F``, so they are not varied.

Exact spectra (:func:`observer_spectrum`).  ``F`` carries the dual model's
nilpotent shift structure: with ``k_1 = 1`` the first state decouples and the
deadbeat ``F`` is otherwise one nilpotent Jordan block of size ``n``, where
``numpy.linalg.eigvals`` reports spurious moduli of ``eps^(1/n)`` ~ 0.1-0.3.
Since ``H Phi = e_2^T``, ``F = Phi - K e_2^T`` and the matrix determinant
lemma gives the characteristic polynomial from the structure, without an
eigensolve (eq. 5.20 generalised to any ``k_1``)::

    det(lam I - F) = lam^(n+1) + sum_{i=1..n} c_i lam^(n+1-i) - (1 - k_1) r_(n+1)
    c_i = k_(i+1) - r_i - sum_{j=1..i-1} r_j k_(i+1-j)            (r_j = 0 for j > n_r)

The exact poles are those of :func:`workbench.estimation.observers.observer_poles`,
which evaluates this polynomial, treats a coefficient below ``tol`` times the
sum of the moduli of its terms as a structural zero, factors the trailing zeros
out as eigenvalues at the origin and solves the remaining low-degree
polynomial.  Claim ``eq5.20`` checks the identity (and that library function)
in exact rational arithmetic.  As cross-check, the ``Phi``-invariant subspace
generated by ``K`` (the observable subspace of the dual pair ``(Phi^T, K^T)``;
Krylov basis of :func:`workbench.base.spectra.controllable_basis`) is
``F``-invariant and ``F`` acts as ``Phi`` on the quotient, so ``eig(F)`` = eig
of the small restriction + the structural open-loop poles of ``Phi`` outside
it.  The naive ``eigvals`` radius is kept beside both.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import functools
import importlib
import json
import math
import re
import traceback
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property
from typing import Any

import numpy as np

from studies.cases import FIRST_ORDER_TS03, TABLE_4_1_PROCESS, THIRD_ORDER
from workbench.app.parallel import check_executor, map_tasks
from workbench.app.progress import Progress
from workbench.app.report.records import VERDICTS
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import format_value, to_json
from workbench.base.spectra import krylov_basis, multiset_minus, sort_poles
from workbench.estimation import observers
from workbench.estimation.observers import deadbeat, dmc, error_dynamics
from workbench.model import plants
from workbench.model.dualmodel import DualModel

__all__ = [
    "VERDICTS",
    "DEFAULT_SEED",
    "DEFAULT_RANDOM",
    "REPORT_SEED",
    "REPORT_RANDOM",
    "CLAIM_MODULES",
    "Claim",
    "ClaimResult",
    "claim",
    "split_claim",
    "Split",
    "register",
    "registered",
    "select_claims",
    "claim_rng",
    "unit_rng",
    "count_tasks",
    "model_doc",
    "rebuild_model",
    "run_claim",
    "run_claims",
    "ObserverSpectrum",
    "observer_spectrum",
    "observer_spectra",
    "recheck_mix",
    "Case",
    "thesis_systems",
    "random_system",
    "BETA_GRID",
    "SPECTRUM_TOL",
    "COMPARE_TOL",
    "fmt",
    "public",
]

# VERDICTS (re-exported): workbench.app.report.records.VERDICTS, meanings in VERDICT_MEANINGS

DEFAULT_SEED = 1997
"""Default seed of ``workbench verify`` and of the report."""

DEFAULT_RANDOM = 40
"""Default number of random systems per claim of ``workbench verify``."""

REPORT_SEED = DEFAULT_SEED
"""Seed of the claims in ``workbench report`` (fixed: the report is deterministic)."""

REPORT_RANDOM = 10
"""Random systems per claim in ``workbench report`` (modest: the report stays fast)."""

CLAIM_MODULES: tuple[str, ...] = (
    "studies.claims.framework",
    "studies.claims.ch6",
    "studies.claims.ch7",
    "studies.claims.ch8",
)
"""Modules whose import registers claims (a later chapter appends its module here)."""

_ID_RE = re.compile(r"^[a-z][a-z0-9_]*[0-9](\.[a-z0-9_]+)*$")


# ========================================================================================
# framework
# ========================================================================================


@dataclass(frozen=True)
class ClaimResult:
    """Outcome of one claim check.

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS`.
    summary : str
        One line for tables (``workbench verify``, the report).
    evidence : dict
        JSON-able: the systems tried, the worst case, the method and tolerances;
        ``counterexample`` for ``fails``, ``correction`` for
        ``holds-with-correction``.  :func:`run_claim` adds ``seed`` and ``n_random``.
    id, statement, source : str
        Stamped by :func:`run_claim` from the registered :class:`Claim`.
    error : str or None
        Traceback text when the check raised (or broke the rules); the verdict is
        then ``inconclusive``.
    """

    verdict: str
    summary: str
    evidence: Mapping[str, Any] = field(default_factory=dict)
    id: str = ""
    statement: str = ""
    source: str = ""
    error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``results.json`` entry: ``id, statement, source, verdict, summary, evidence``.

        ``error`` is added only when the check raised.
        """
        out: dict[str, Any] = {
            "id": self.id,
            "statement": self.statement,
            "source": self.source,
            "verdict": self.verdict,
            "summary": self.summary,
            "evidence": to_json(dict(self.evidence)),
        }
        if self.error is not None:
            out["error"] = self.error
        return out


@dataclass(frozen=True)
class Claim:
    """A registered thesis claim.

    Attributes
    ----------
    id : str
        Lower case, e.g. ``"lemma5.1"``, ``"eq5.20"``, ``"lemma5.2.dmc_deadbeat"``.
    statement : str
        The thesis's words, short.
    source : str
        Where it is printed (section / page / equation).
    check : callable
        ``check(rng: numpy.random.Generator, n_random: int) -> ClaimResult``.
    split : Split or None
        How the check splits into independent units (:func:`split_claim`); ``None``
        for a claim that runs as one task.
    """

    id: str
    statement: str
    source: str
    check: Callable[[np.random.Generator, int], ClaimResult]
    split: Split | None = None


@dataclass(frozen=True)
class Split:
    """A claim's work as independent units plus a combining step (:func:`split_claim`).

    Attributes
    ----------
    thesis : int or callable
        Number of thesis units (or a function returning it, evaluated when the
        claim runs, so that importing the module stays cheap).
    unit : callable
        ``unit(kind, index, rng) -> record``: ``kind`` is ``"thesis"`` or
        ``"random"``, ``rng`` the unit's own generator (:func:`unit_rng`).  The
        record must be picklable (plain data: it may come back from a worker
        process) and deterministic given its arguments.
    combine : callable
        ``combine(thesis_records, random_records, n_random) -> ClaimResult``,
        records in index order.
    chunk : int
        Random units per task of :func:`run_claims`.
    """

    thesis: int | Callable[[], int]
    unit: Callable[[str, int, np.random.Generator], Any]
    combine: Callable[[Sequence[Any], Sequence[Any], int], ClaimResult]
    chunk: int = 10

    def thesis_units(self) -> int:
        """Number of thesis units."""
        n = self.thesis() if callable(self.thesis) else self.thesis
        return _check_int(n, "thesis units", 0)


_REGISTRY: dict[str, Claim] = {}


def register(c: Claim) -> Claim:
    """Add a claim to the registry (ids are unique).

    Raises
    ------
    WorkbenchError
        Malformed id, empty statement / source, or an id registered twice.
    """
    if not isinstance(c.id, str) or not _ID_RE.match(c.id):
        raise WorkbenchError(
            f"claim id: expected lower case like 'lemma5.1' or 'eq5.20', got {c.id!r}"
        )
    if not str(c.statement).strip() or not str(c.source).strip():
        raise WorkbenchError(f"claim {c.id}: statement and source must be non-empty")
    if c.id in _REGISTRY and _REGISTRY[c.id] is not c:
        raise WorkbenchError(f"claim id {c.id!r} is registered twice")
    if not callable(c.check):
        raise WorkbenchError(f"claim {c.id}: check must be callable")
    _REGISTRY[c.id] = c
    return c


def claim(id: str, *, statement: str, source: str):
    """Decorator registering ``check(rng, n_random) -> ClaimResult`` as claim ``id``.

    Returns the function unchanged (its :class:`Claim` is in the registry).
    """

    def deco(fn):
        register(Claim(id=id, statement=" ".join(statement.split()), source=source, check=fn))
        return fn

    return deco


_UNIT_KINDS = {"thesis": 0, "random": 1}


def split_claim(id: str, *, statement: str, source: str, thesis: int | Callable[[], int],
                unit: Callable[[str, int, np.random.Generator], Any], chunk: int = 10):
    """Decorator registering a claim whose work splits into units (module docstring).

    Decorates ``combine(thesis_records, random_records, n_random) -> ClaimResult``
    and returns it unchanged.  The registered ``check(rng, n_random)`` evaluates
    every unit serially (unit generators from ``rng``'s seed sequence, see
    :func:`unit_rng`) and combines; :func:`run_claim` / :func:`run_claims` run the
    units as tasks.

    Parameters
    ----------
    id, statement, source : str
        As for :func:`claim`.
    thesis : int or callable
        Number of thesis units (see :class:`Split`).
    unit : callable
        ``unit(kind, index, rng) -> record`` (see :class:`Split`).
    chunk : int
        Random units per task, ``>= 1``.
    """
    chunk = _check_int(chunk, "chunk", 1)

    def deco(combine):
        sp = Split(thesis=thesis, unit=unit, combine=combine, chunk=chunk)

        def check(rng: np.random.Generator, n_random: int) -> ClaimResult:
            ss = rng.bit_generator.seed_seq
            th = [unit("thesis", j, _child_rng(ss, "thesis", j)) for j in range(sp.thesis_units())]
            rd = [unit("random", i, _child_rng(ss, "random", i)) for i in range(n_random)]
            return combine(th, rd, n_random)

        check.__doc__ = combine.__doc__
        register(Claim(id=id, statement=" ".join(statement.split()), source=source,
                       check=check, split=sp))
        return combine

    return deco


def _chapter_key(cid: str) -> tuple:
    m = re.search(r"\d+", cid)
    chapter = int(m.group()) if m else 10**6
    natural = tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", cid))
    return (chapter, natural)


def registered() -> list[Claim]:
    """Every registered claim (importing :data:`CLAIM_MODULES`), by chapter then id."""
    for mod in CLAIM_MODULES:
        importlib.import_module(mod)
    return sorted(_REGISTRY.values(), key=lambda c: _chapter_key(c.id))


def select_claims(ids: Iterable[str] | None = None) -> list[Claim]:
    """Claims by id or shell-style pattern (``"lemma5.*"``); ``None`` selects all.

    Raises
    ------
    WorkbenchError
        An id or pattern that matches no claim (the message lists the known ids).
    """
    claims = registered()
    if ids is None:
        return claims
    if isinstance(ids, str):
        ids = [ids]
    known = [c.id for c in claims]
    wanted: set[str] = set()
    for cid in ids:
        hits = fnmatch.filter(known, cid) if any(ch in cid for ch in "*?[") else (
            [cid] if cid in known else [])
        if not hits:
            raise WorkbenchError(
                f"unknown claim id {cid!r}; known ids: {', '.join(known) or 'none'}"
            )
        wanted.update(hits)
    return [c for c in claims if c.id in wanted]


def model_doc(model: DualModel) -> dict[str, Any]:
    """A SISO dual model as plain data for a counterexample (:func:`rebuild_model`)."""
    return {"n": model.n[0], "nx": model.nx, "r": model.r[0], "theta": model.theta.ravel(),
            "Ts": model.Ts, "note": "rebuild: DualModel.from_step(theta, n, r)"}


def rebuild_model(doc: Mapping[str, Any]) -> DualModel:
    """The dual model of :func:`model_doc` (e.g. read back from ``results.json``)."""
    try:
        return DualModel.from_step(np.asarray(doc["theta"], dtype=float), int(doc["n"]),
                                   np.asarray(doc["r"], dtype=float), Ts=doc.get("Ts"))
    except (KeyError, TypeError, ValueError) as exc:
        raise WorkbenchError("counterexample.model: expected 'n', 'r' and 'theta'") from exc


def claim_rng(seed: int, claim_id: str) -> np.random.Generator:
    """The generator claim ``claim_id`` gets for ``seed``: ``default_rng([seed, crc32(id)])``."""
    return np.random.default_rng([int(seed), zlib.crc32(claim_id.encode("utf-8"))])


def _child_rng(ss: np.random.SeedSequence, kind: str, index: int) -> np.random.Generator:
    key = (*tuple(ss.spawn_key), _UNIT_KINDS[kind], int(index))
    return np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=key,
                                                        pool_size=ss.pool_size))


def unit_rng(seed: int, claim_id: str, kind: str, index: int) -> np.random.Generator:
    """The generator of unit ``(kind, index)`` of a split claim (module docstring).

    ``default_rng(SeedSequence([seed, crc32(id)], spawn_key=(k, index)))`` with
    ``k = 0`` for ``kind="thesis"`` and ``1`` for ``"random"``: a child of the
    seed sequence of :func:`claim_rng`, independent of every other unit.
    """
    if kind not in _UNIT_KINDS:
        raise WorkbenchError(f"kind: expected 'thesis' or 'random', got {kind!r}")
    return _child_rng(claim_rng(seed, claim_id).bit_generator.seed_seq, kind, index)


def _check_int(value, name: str, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
        raise WorkbenchError(f"{name}: expected an integer >= {lo}, got {value!r}")
    return int(value)


def _validate(res: Any) -> ClaimResult:
    if not isinstance(res, ClaimResult):
        raise TypeError(f"check returned {type(res).__name__}, expected ClaimResult")
    if res.verdict not in VERDICTS:
        raise ValueError(f"verdict {res.verdict!r} is not one of {', '.join(VERDICTS)}")
    if not isinstance(res.summary, str) or not res.summary.strip() or "\n" in res.summary:
        raise ValueError("summary must be one non-empty line")
    if not isinstance(res.evidence, Mapping):
        raise TypeError("evidence must be a mapping")
    if res.verdict == "fails" and "counterexample" not in res.evidence:
        raise ValueError("a 'fails' verdict needs evidence['counterexample']")
    if res.verdict == "holds-with-correction" and "correction" not in res.evidence:
        raise ValueError("a 'holds-with-correction' verdict needs evidence['correction']")
    if res.verdict in ("holds", "vacuous") and "counterexample" in res.evidence:
        raise ValueError(f"a '{res.verdict}' verdict cannot carry evidence['counterexample']")
    vac = res.evidence.get("vacuity")
    if res.verdict == "vacuous" or vac is not None:
        if (not isinstance(vac, Mapping) or not isinstance(vac.get("cases"), int)
                or not isinstance(vac.get("informative"), int)):
            raise ValueError("evidence['vacuity'] must be a mapping with integer 'cases' and "
                             "'informative'")
        if res.verdict == "vacuous" and (vac["informative"] != 0 or vac["cases"] < 1):
            raise ValueError(f"a 'vacuous' verdict needs informative == 0 on >= 1 case; got "
                             f"{vac['informative']} of {vac['cases']}")
        if res.verdict == "holds" and vac["informative"] == 0:
            raise ValueError("a 'holds' verdict whose evidence['vacuity'] shows no informative "
                             "case must be 'vacuous'")
    evidence = to_json(dict(res.evidence))
    json.dumps(evidence, allow_nan=False)
    return dataclasses.replace(res, evidence=evidence)


def _exc_line(exc: BaseException) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def _raised(c: Claim, line: str, tb: str, seed: int, n_random: int,
            unit: tuple[str, int] | None = None) -> ClaimResult:
    """The ``inconclusive`` result of a check (or unit) that raised."""
    evidence: dict[str, Any] = {"seed": seed, "n_random": n_random, "error": line}
    if unit is not None:
        evidence["unit"] = {"kind": unit[0], "index": unit[1]}
    return ClaimResult(verdict="inconclusive", summary=f"check raised: {line}",
                       evidence=evidence, error=tb, id=c.id, statement=c.statement,
                       source=c.source)


def _finish(c: Claim, res: Any, seed: int, n_random: int) -> ClaimResult:
    """Validate a check's result and stamp id, statement, source, seed and n_random."""
    try:
        res = _validate(res)
    except Exception as exc:
        return _raised(c, _exc_line(exc), traceback.format_exc(), seed, n_random)
    evidence = dict(res.evidence)
    evidence["seed"] = seed
    evidence["n_random"] = n_random
    return dataclasses.replace(res, evidence=evidence, id=c.id, statement=c.statement,
                               source=c.source)


# a task of run_claims: ("claim", id, n_random, seed) or ("units", id, seed, ((kind, i), ..))
_Task = tuple


def _plan(c: Claim, n_random: int, seed: int) -> list[_Task] | ClaimResult:
    """Tasks of one claim: one ``"claim"`` task, or the unit tasks of a split claim.

    A split claim whose unit count cannot be had gives its ``inconclusive`` result.
    """
    if c.split is None:
        return [("claim", c.id, n_random, seed)]
    try:
        n_th = c.split.thesis_units()
    except Exception as exc:
        return _raised(c, _exc_line(exc), traceback.format_exc(), seed, n_random)
    tasks: list[_Task] = [("units", c.id, seed, (("thesis", j),)) for j in range(n_th)]
    step = c.split.chunk
    for lo in range(0, n_random, step):
        keys = tuple(("random", i) for i in range(lo, min(lo + step, n_random)))
        tasks.append(("units", c.id, seed, keys))
    return tasks


@functools.lru_cache(maxsize=1)
def _openblas_controls() -> tuple[tuple[Callable[[], int], Callable[[int], None]], ...]:
    """``(get, set)`` thread-count functions of every OpenBLAS loaded in this process.

    Found through ``/proc/self/maps`` (numpy and scipy wheels each bundle one);
    empty where that is not available (no Linux, another BLAS).
    """
    import ctypes

    import scipy.linalg  # noqa: F401  (load scipy's own OpenBLAS before looking)

    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            paths = sorted({line.split()[-1] for line in fh
                            if "openblas" in line.lower() and ".so" in line})
    except OSError:
        return ()
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in ("64_", ""):
                try:
                    get = getattr(lib, f"{prefix}_get_num_threads{suffix}")
                    put = getattr(lib, f"{prefix}_set_num_threads{suffix}")
                except AttributeError:
                    continue
                get.restype, put.restype = ctypes.c_int, None
                put.argtypes = [ctypes.c_int]
                out.append((get, put))
                break
            else:
                continue
            break
    return tuple(out)


class _SingleThreadBLAS:
    """Run a task with single-threaded OpenBLAS (restored afterwards).

    The claims work on many small matrices, where BLAS threads only add contention
    (several times slower on a loaded two-core machine); one thread everywhere also
    keeps the floating-point results independent of the executor.
    """

    def __enter__(self) -> _SingleThreadBLAS:
        self._saved = []
        for get, put in _openblas_controls():
            try:
                self._saved.append((put, int(get())))
                put(1)
            except Exception:   # a foreign BLAS build: leave it alone
                continue
        return self

    def __exit__(self, *exc) -> None:
        for put, n in self._saved:
            try:
                put(n)
            except Exception:
                continue


def _lookup(cid: str) -> Claim:
    if cid not in _REGISTRY:
        registered()
    return _REGISTRY[cid]


def _run_task(task: _Task) -> Any:
    """Run one task of :func:`run_claims` (module level: picklable for the pools).

    A ``"claim"`` task returns its :class:`ClaimResult`; a ``"units"`` task a list
    of ``(True, record)`` per unit, ending at the first unit that raised with
    ``(False, message, traceback)``.
    """
    with _SingleThreadBLAS():
        if task[0] == "claim":
            _, cid, n_random, seed = task
            return _run_whole(_lookup(cid), n_random, seed)
        _, cid, seed, keys = task
        unit = _lookup(cid).split.unit
        out: list[tuple] = []
        for kind, index in keys:
            try:
                out.append((True, unit(kind, index, unit_rng(seed, cid, kind, index))))
            except Exception as exc:
                out.append((False, _exc_line(exc), traceback.format_exc()))
                break
        return out


def _assemble(c: Claim, tasks: Sequence[_Task], outs: Sequence[Any], n_random: int,
              seed: int) -> ClaimResult:
    """Combine the unit records of a split claim (in key order) into its result."""
    thesis: list[Any] = []
    rand: list[Any] = []
    for task, out in zip(tasks, outs, strict=True):
        for (kind, index), rec in zip(task[3], out, strict=False):
            if not rec[0]:
                return _raised(c, rec[1], rec[2], seed, n_random, unit=(kind, index))
            (thesis if kind == "thesis" else rand).append(rec[1])
    try:
        res = c.split.combine(thesis, rand, n_random)
    except Exception as exc:
        return _raised(c, _exc_line(exc), traceback.format_exc(), seed, n_random)
    return _finish(c, res, seed, n_random)


def run_claim(c: Claim, n_random: int = DEFAULT_RANDOM, seed: int = DEFAULT_SEED) -> ClaimResult:
    """Run one claim's check with its own generator (:func:`claim_rng`).

    An exception in the check (or a result that breaks the rules of the module
    docstring) is caught: the result then has ``verdict="inconclusive"`` and
    ``error`` set to the traceback.  A split claim runs its units serially through
    the task function of :func:`run_claims` (identical results).
    """
    n_random = _check_int(n_random, "n_random", 0)
    seed = _check_int(seed, "seed", 0)
    if c.split is not None:
        plan = _plan(c, n_random, seed)
        if isinstance(plan, ClaimResult):
            return plan
        return _assemble(c, plan, [_run_task(t) for t in plan], n_random, seed)
    with _SingleThreadBLAS():
        return _run_whole(c, n_random, seed)


def _run_whole(c: Claim, n_random: int, seed: int) -> ClaimResult:
    try:
        res = c.check(claim_rng(seed, c.id), n_random)
    except Exception as exc:
        return _raised(c, _exc_line(exc), traceback.format_exc(), seed, n_random)
    return _finish(c, res, seed, n_random)


def count_tasks(ids: Iterable[str] | None = None, n_random: int = DEFAULT_RANDOM) -> int:
    """Number of tasks :func:`run_claims` hands to the executor (e.g. a progress total)."""
    n_random = _check_int(n_random, "n_random", 0)
    return sum(len(p) if isinstance(p, list) else 0
               for p in (_plan(c, n_random, 0) for c in select_claims(ids)))


def run_claims(
    ids: Iterable[str] | None = None,
    n_random: int = DEFAULT_RANDOM,
    seed: int = DEFAULT_SEED,
    executor: str = "serial",
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
) -> list[ClaimResult]:
    """Run the selected claims (all by default) and return their results.

    The claims -- and the units of split claims, random systems in chunks -- are
    tasks of :func:`workbench.app.parallel.map_tasks`; the results do not depend on
    ``executor`` or ``jobs`` (module docstring, "Parallel runs and split claims").

    Parameters
    ----------
    ids : iterable of str, optional
        Claim ids or patterns (:func:`select_claims`).
    n_random : int
        Seeded random systems per claim, ``>= 0`` (0: the thesis's systems only).
    seed : int
        Seed, ``>= 0``.
    executor : {"serial", "process", "dask"}
        Where the tasks run (:func:`workbench.app.parallel.map_tasks`).
    jobs : int, optional
        Worker processes (default ``os.cpu_count()``).
    scheduler : str, optional
        Dask scheduler address (``executor="dask"`` only).
    progress : Progress, optional
        Advanced once per task; :func:`count_tasks` gives the total.

    Returns
    -------
    list of ClaimResult
        In chapter / id order; a result whose check raised has ``error`` set.

    Raises
    ------
    WorkbenchError
        Unknown claim id, bad ``n_random`` / ``seed``, or bad executor arguments.
    """
    n_random = _check_int(n_random, "n_random", 0)
    seed = _check_int(seed, "seed", 0)
    check_executor(executor, jobs, scheduler)
    selected = select_claims(ids)
    plans = [_plan(c, n_random, seed) for c in selected]
    # whole claims first (indivisible, often the longest), then thesis units, then chunks
    order: list[tuple[int, int, int]] = []   # (rank, claim position, task position)
    for ci, plan in enumerate(plans):
        if isinstance(plan, list):
            for ti, t in enumerate(plan):
                rank = 0 if t[0] == "claim" else (1 if t[3][0][0] == "thesis" else 2)
                order.append((rank, ci, ti))
    order.sort()
    flat = [plans[ci][ti] for _, ci, ti in order]
    outs = map_tasks(_run_task, flat, executor=executor, jobs=jobs, scheduler=scheduler,
                     progress=progress)
    got: dict[tuple[int, int], Any] = {(ci, ti): o for (_, ci, ti), o in zip(order, outs,
                                                                              strict=True)}
    results: list[ClaimResult] = []
    for ci, (c, plan) in enumerate(zip(selected, plans, strict=True)):
        if isinstance(plan, ClaimResult):
            results.append(plan)
        elif c.split is None:
            results.append(got[(ci, 0)])
        else:
            results.append(_assemble(c, plan, [got[(ci, ti)] for ti in range(len(plan))],
                                     n_random, seed))
    return results


# ========================================================================================
# exact observer spectra (sec. 5.4.3)
# ========================================================================================

SPECTRUM_TOL = observers.STRUCTURAL_TOL
"""Relative tolerance below which a characteristic-polynomial coefficient is rounding residue."""

COMPARE_TOL = 1e-6
"""Two spectral radii / pole sets closer than this (relative to max(1, value)) are equal."""


def _siso(model) -> DualModel:
    if not isinstance(model, DualModel):
        raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
    if model.ny != 1 or any(model.d) or model.steady_state:
        raise WorkbenchError(
            "model: the observer claims need a SISO dual model with d = 0 and no steady-state "
            f"state (got ny = {model.ny}, d = {list(model.d)}, steady_state = "
            f"{model.steady_state})"
        )
    return model


def _gain(model: DualModel, K) -> np.ndarray:
    k = np.asarray(K, dtype=float).ravel()
    if k.size != model.nx or not np.all(np.isfinite(k)):
        raise WorkbenchError(f"K: expected {model.nx} finite gains, got shape {np.shape(K)}")
    return k


def _charpoly_terms(r: Sequence, k: Sequence) -> tuple[list, list]:
    """``[1, c_1, .., c_n, c_(n+1)]`` of ``det(lam I - (I - K H) Phi)`` and term-modulus sums.

    The structural formula of the module docstring in generic arithmetic (floats or
    :class:`~fractions.Fraction`), for the exact rational checks; the library's
    float version is :func:`workbench.estimation.observers.characteristic_polynomial`.
    ``k`` has ``n + 1`` entries, ``r`` at most ``n + 1``.
    """
    m = len(k)
    rr = list(r) + [0] * (m - len(r))
    nr = len(r)
    coeffs: list = [1]
    scale: list = [1]
    for i in range(1, m):  # c_i, i = 1..n  (k_(i+1) is k[i], r_i is rr[i-1])
        acc = k[i] - rr[i - 1]
        s = abs(k[i]) + abs(rr[i - 1])
        for j in range(1, min(i, nr + 1)):
            acc -= rr[j - 1] * k[i - j]
            s += abs(rr[j - 1] * k[i - j])
        coeffs.append(acc)
        scale.append(s)
    coeffs.append(-(1 - k[0]) * rr[m - 1])
    scale.append(abs((1 - k[0]) * rr[m - 1]))
    return coeffs, scale


@dataclass(frozen=True)
class ObserverSpectrum:
    """Eigenvalues of ``(I - K H) Phi`` by three methods.

    Attributes
    ----------
    exact : ndarray of complex
        :func:`workbench.estimation.observers.observer_poles` (deflated eq. 5.20
        polynomial), by decreasing modulus.
    zeros : int
        Eigenvalues exactly at the origin (structural zeros factored out).
    nonzero : ndarray of complex
        Roots of the deflated polynomial.
    krylov : ndarray of complex
        Cross-check: restriction to the ``Phi``-invariant subspace generated by ``K``
        plus the structural poles of ``Phi`` outside it.
    krylov_dim : int
        Dimension of that subspace (-1 when not computed).
    naive : ndarray of complex
        ``numpy.linalg.eigvals`` of the full matrix.
    tol : float
        Relative structural-zero tolerance and Krylov tolerance.
    model, K : DualModel, ndarray
        What the spectrum is of (for :attr:`charpoly`).
    matrix : ndarray
        ``(I - K H) Phi`` itself.
    """

    exact: np.ndarray
    zeros: int
    nonzero: np.ndarray
    krylov: np.ndarray
    krylov_dim: int
    naive: np.ndarray
    tol: float
    model: DualModel = field(repr=False, compare=False, default=None)
    K: np.ndarray = field(repr=False, compare=False, default=None)
    matrix: np.ndarray = field(repr=False, compare=False, default=None)

    @property
    def charpoly(self) -> np.ndarray:
        """Undeflated coefficients
        (:func:`workbench.estimation.observers.characteristic_polynomial`)."""
        return observers.characteristic_polynomial(self.model, self.K)

    @cached_property
    def spectral_radius(self) -> float:
        """``max |z|`` of the exact eigenvalues."""
        return float(np.max(np.abs(self.exact))) if self.exact.size else 0.0

    @property
    def spectral_radius_krylov(self) -> float:
        """``max |z|`` of the Krylov cross-check (nan when not computed)."""
        if self.krylov_dim < 0:
            return math.nan
        return float(np.max(np.abs(self.krylov))) if self.krylov.size else 0.0

    @cached_property
    def spectral_radius_naive(self) -> float:
        """``max |z|`` of ``numpy.linalg.eigvals``."""
        return float(np.max(np.abs(self.naive))) if self.naive.size else 0.0

    def summary(self) -> dict[str, Any]:
        """Radii by the three methods, the non-zero poles and the origin's multiplicity."""
        return {
            "SR": self.spectral_radius,
            "SR_krylov": self.spectral_radius_krylov,
            "SR_naive": self.spectral_radius_naive,
            "nonzero_poles": sort_poles(self.nonzero),
            "zeros_at_origin": self.zeros,
            "krylov_dim": self.krylov_dim,
        }


def observer_spectrum(
    model: DualModel, K, tol: float = SPECTRUM_TOL, krylov: bool = True
) -> ObserverSpectrum:
    """Exact eigenvalues of the observer error matrix ``(I - K H) Phi`` (eqs. 5.18-5.20).

    The exact poles are those of :func:`workbench.estimation.observers.observer_poles`;
    this adds the Krylov cross-check of the module docstring.

    Parameters
    ----------
    model : DualModel
        SISO, ``d = 0``, no steady-state state.
    K : array_like, shape (n + 1,) or (n + 1, 1)
        Observer gain (:mod:`workbench.estimation.observers`).
    tol : float
        Relative structural-zero tolerance (``observer_poles``) and relative
        tolerance of the Krylov basis.
    krylov : bool
        Compute the Krylov cross-check (otherwise ``krylov`` is empty, dim -1).

    Returns
    -------
    ObserverSpectrum
    """
    return observer_spectra(model, [K], tol, krylov)[0]


def observer_spectra(
    model: DualModel, Ks, tol: float = SPECTRUM_TOL, krylov: bool = True
) -> list[ObserverSpectrum]:
    """:func:`observer_spectrum` of each gain in ``Ks`` on one model (eigenproblems batched,
    :func:`workbench.estimation.observers.observer_poles_many`; the same values)."""
    model = _siso(model)
    ks = [_gain(model, K) for K in Ks]
    if not (np.isfinite(tol) and 0 < tol < 1):
        raise WorkbenchError(f"tol: expected a relative tolerance in (0, 1), got {tol!r}")
    out = []
    if krylov and ks:   # per model, not per gain: ||Phi||_2 and the structural poles of Phi
        Phi, tiny = model.Phi, np.finfo(float).tiny
        phi_norm = np.linalg.norm(Phi, 2)
        open_loop = model.open_loop_poles()
    for k, poles in zip(ks, observers.observer_poles_many(model, ks, tol=float(tol)),
                        strict=True):
        if krylov:
            F = poles.matrix
            # controllable_basis(Phi, k, tol) with ||Phi||_2 computed once
            kc = k[:, None]
            scale = max(phi_norm, np.linalg.norm(kc, 2), tiny)
            Q = krylov_basis(Phi, kc, tol * scale).Q
            w = Q.shape[1]
            inner = np.linalg.eigvals(Q.T @ F @ Q) if w else np.zeros(0)
            open_in = np.linalg.eigvals(Q.T @ Phi @ Q) if w else np.zeros(0)
            kry = sort_poles(np.concatenate([inner, multiset_minus(open_loop, open_in)]))
        else:
            kry, w = np.zeros(0, dtype=complex), -1
        out.append(ObserverSpectrum(
            exact=poles.exact, zeros=int(poles.structural_zeros), nonzero=poles.controllable,
            krylov=kry, krylov_dim=w, naive=poles.naive, tol=float(tol), model=model, K=k,
            matrix=poles.matrix))
    return out


def _beta(model: DualModel, K0, K1, beta: float) -> np.ndarray:
    """``K0 + beta (K1 - K0)`` as a flat vector (:func:`workbench.estimation.observers.beta`)."""
    return observers.beta(model, beta, K0=np.reshape(K0, (-1, 1)),
                          K1=np.reshape(K1, (-1, 1))).ravel()


def _betas(model: DualModel, K0, K1, betas: Sequence[float]) -> list[np.ndarray]:
    """:func:`_beta` of each of ``betas`` (one :func:`workbench.estimation.observers.beta`)."""
    return list(observers.beta(model, list(betas), K0=np.reshape(K0, (-1, 1)),
                               K1=np.reshape(K1, (-1, 1))).reshape(len(betas), -1))


def _method_note(tol: float = SPECTRUM_TOL) -> dict[str, Any]:
    return {
        "exact": "structure: workbench.estimation.observers.observer_poles -- the "
                 "characteristic polynomial of (I - KH)Phi from r and K (eq. 5.20 with the "
                 "constant term for k_1 != 1; the identity is checked in exact rational "
                 "arithmetic by claim eq5.20); a coefficient below tol * (sum of the moduli "
                 "of its terms) is rounding residue and set to 0, the trailing zeros are "
                 "eigenvalues at the origin, the rest are numpy.roots of the deflated "
                 "polynomial",
        "tol": tol,
        "cross_check": "Krylov: Phi-invariant subspace generated by K (observable subspace of "
                       "the dual pair (Phi^T, K^T); workbench.base.spectra.controllable_"
                       "basis, relative tol as above); eig of the restriction of (I - KH)Phi "
                       "plus the structural open-loop poles of Phi outside it",
        "naive": "numpy.linalg.eigvals of the full (I - KH)Phi",
        "compare_tol": COMPARE_TOL,
    }


# ========================================================================================
# exact rational arithmetic
# ========================================================================================


def _charpoly_fraction(A: Sequence[Sequence]) -> list[Fraction]:
    """Exact ``det(lam I - A)`` coefficients (descending) of a rational matrix.

    Hessenberg reduction by elementary similarity transforms (nothing to do for an
    upper Hessenberg input such as ``((I - KH) Phi)^T``), then the Hessenberg
    determinant recurrence; all in :class:`fractions.Fraction`, except that an input
    already upper Hessenberg runs the recurrence in integers (the matrix times the
    common denominator ``D`` of its entries: ``c_i(A) = c_i(D A) / D^i``, exact, without
    a gcd per operation).
    """
    n = len(A)
    H = [[Fraction(x) for x in row] for row in A]
    if all(H[i][j] == 0 for i in range(2, n) for j in range(i - 1)):
        D = math.lcm(*(x.denominator for row in H for x in row)) if n else 1
        B = [[x.numerator * (D // x.denominator) for x in row] for row in H]
        return [Fraction(c, D ** i) for i, c in enumerate(_hessenberg_charpoly(B, 1, 0))]
    for m in range(1, n - 1):
        piv = next((i for i in range(m, n) if H[i][m - 1] != 0), None)
        if piv is None:
            continue
        if piv != m:
            H[m], H[piv] = H[piv], H[m]
            for row in H:
                row[m], row[piv] = row[piv], row[m]
        x = H[m][m - 1]
        for i in range(m + 1, n):
            if H[i][m - 1] == 0:
                continue
            y = H[i][m - 1] / x
            for j in range(m - 1, n):
                H[i][j] -= y * H[m][j]
            for row in H:
                row[m] += y * row[i]
    return _hessenberg_charpoly(H, Fraction(1), Fraction(0))


def _hessenberg_charpoly(H: Sequence[Sequence], one, zero) -> list:
    """``det(lam I - H)`` of an upper Hessenberg ``H`` by the determinant recurrence, in the
    arithmetic of its entries (``one``, ``zero``: that arithmetic's 1 and 0)."""
    n = len(H)
    polys: list[list] = [[one]]
    for kk in range(n):
        prev = polys[-1]
        new = [*prev, zero]
        d = H[kk][kk]
        for idx, cv in enumerate(prev):
            new[idx + 1] -= d * cv
        t = one
        for i in range(kk - 1, -1, -1):
            t *= H[i + 1][i]
            if t == 0:
                break
            cf = t * H[i][kk]
            q = polys[i]
            off = len(new) - len(q)
            for idx, cv in enumerate(q):
                new[off + idx] -= cf * cv
        polys.append(new)
    return polys[-1]


def _transpose(A: Sequence[Sequence]) -> list[list]:
    """``A^T``; ``((I - KH)Phi)^T`` is upper Hessenberg, so the reduction has nothing to do."""
    return [list(col) for col in zip(*A, strict=True)]


def _poly_mul(a: Sequence, b: Sequence) -> list:
    out = [0] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def _r_from_A2_exact(A2: Sequence[Fraction]) -> list[Fraction]:
    """``r`` of eq. 2.13 (``A2 Delta = 1 - r_1 q^-1 - ..``), exactly."""
    return [-x for x in _poly_mul(A2, [1, -1])[1:]]


def _phi_exact(r: Sequence[Fraction], n: int) -> list[list[Fraction]]:
    m = n + 1
    P = [[Fraction(0)] * m for _ in range(m)]
    for i in range(m - 1):
        P[i][i + 1] = Fraction(1)
    for j, rj in enumerate(r, start=1):
        P[m - 1][m - j] = Fraction(rj)
    return P


def _error_matrix_exact(r: Sequence[Fraction], k: Sequence[Fraction]) -> list[list[Fraction]]:
    """``(I - K H) Phi = Phi - K e_2^T`` exactly."""
    n = len(k) - 1
    P = _phi_exact(r, n)
    for i in range(n + 1):
        P[i][1] -= Fraction(k[i])
    return P


def _deadbeat_exact(r: Sequence[Fraction], m: int) -> list[Fraction]:
    L: list[Fraction] = []
    for i in range(m):
        acc = Fraction(1) if i == 0 else Fraction(0)
        for j, rj in enumerate(r, start=1):
            if i - j >= 0:
                acc += rj * L[i - j]
        L.append(acc)
    return L


def _exact_thesis_cases() -> list[tuple[str, list[Fraction], int]]:
    """Thesis systems whose slow polynomial is rational as printed: ``(name, A2, n)``.

    Table 4.1's ``A2`` is studies/cases.py's denominator read back as its printed decimals
    (``Fraction(str(x))``), not the binary values of the floats.
    """
    t41_A2 = [Fraction(str(float(x))) for x in TABLE_4_1_PROCESS.den]
    return [
        ("fig5.8", [Fraction(1), Fraction(-4, 5)], 20),
        ("table4.1", t41_A2, 20),
        ("sec2.4.5.integrating", [Fraction(1), Fraction(-1)], 10),
        ("dmc_model", [Fraction(1)], 10),
    ]


# ========================================================================================
# systems: the thesis's own and seeded random ones
# ========================================================================================


@dataclass(frozen=True, eq=False)
class Case:
    """A system a ch. 6-8 claim is tried on, with the settings tried on it and its provenance.

    One record for all three chapters: every chapter uses ``name``, ``source``, ``model``,
    ``plant`` and ``category``; the other fields belong to one chapter each and default to
    "not used".

    Attributes
    ----------
    name, source : str
        Case name and where in the thesis (or which random draw) it comes from.
    model : DualModel
        The dual model the claim is evaluated on.
    plant : dict
        JSON description of the plant (evidence).
    category : str
        ``"stable"``, ``"marginal"`` or ``"unstable"`` (slow-model poles).
    designs : tuple of (P, M, lam, observer)
        Ch. 6: the designs tried on the case.
    thesis : bool
        Ch. 6: True for the thesis's own systems, False for random ones.
    A2 : ndarray or None
        Ch. 7: slow-model polynomial ``A2(q^-1)`` coefficients.
    settings : tuple of (P, M, lams)
        Ch. 7: the horizon pairs and weight grids tried.
    pairs : tuple of ((P, M, lam), (P, M, lam), kind)
        Ch. 8: the design pairs compared.
    group : str
        Ch. 8: ``"thesis"``, ``"fixed"`` or ``"random"``.
    """

    name: str
    source: str
    model: DualModel
    plant: dict[str, Any]
    category: str
    designs: tuple[tuple[int, int, float, str], ...] = ()
    thesis: bool = True
    A2: np.ndarray | None = None
    settings: tuple[tuple[int, int, tuple[float, ...]], ...] = ()   # (P, M, lams)
    pairs: tuple[tuple[tuple[int, int, float], tuple[int, int, float], str], ...] = ()
    group: str = "thesis"   # "thesis", "fixed" or "random"


@dataclass(frozen=True, eq=False)
class _System:
    """A dual model the observer claims are tried on, with its provenance."""

    name: str
    source: str
    model: DualModel
    slow_poles: np.ndarray  # roots of A2 (z-plane)
    plant: dict[str, Any]
    A2: np.ndarray
    A2_exact: tuple[Fraction, ...] | None = None
    D2: tuple[float, ...] | None = None  # disturbance factor of A2 (sec. 5.5.3 designs)

    def describe(self) -> dict[str, Any]:
        return {
            "system": self.name,
            "source": self.source,
            "plant": self.plant,
            "model": {
                "n": self.model.n[0],
                "nx": self.model.nx,
                "form": self.model.form,
                "A2": self.A2,
                "r": self.model.r[0],
                "slow_poles": sort_poles(self.slow_poles),
            },
        }

    @property
    def n(self) -> int:
        return self.model.n[0]

    @property
    def category(self) -> str:
        rho = float(np.max(np.abs(self.slow_poles))) if self.slow_poles.size else 0.0
        if rho < 1 - 1e-12:
            return "stable"
        return "marginal" if rho <= 1 + 1e-12 else "unstable"


def _from_plant(name, source, plant, n, plant_doc, slow="exact", Ts=None, D2=None) -> _System:
    model = DualModel.from_plant(plant, n, slow=slow, Ts=Ts)
    if isinstance(slow, str):
        poles = np.asarray(plant.discrete_poles(Ts)[0], dtype=complex)
    else:
        poles = np.asarray(slow, dtype=complex)
    A2 = np.poly(poles).real if poles.size else np.ones(1)
    return _System(name, source, model, poles, plant_doc, A2, D2=D2)


def thesis_systems() -> list[_System]:
    """The thesis's own SISO systems the observer claims are tried on (cached; a new list)."""
    return list(_thesis_systems())


@functools.lru_cache(maxsize=1)
def _thesis_systems() -> tuple[_System, ...]:
    """The thesis's own SISO systems the observer claims are tried on (case descriptions).

    ``n`` is the thesis's where it states one; otherwise the value named in the
    ``plant`` note.
    """
    e1, e2 = math.exp(-0.1), math.exp(-0.05)
    g553 = plants.tf([1.0], [10.0, 1.0], delay=1.0, Ts=1.0)
    third = THIRD_ORDER
    t41 = TABLE_4_1_PROCESS
    first = plants.dtf([0.0, 0.2], [1.0, -0.8], Ts=1.0)
    ch6 = FIRST_ORDER_TS03
    case1 = plants.tf([1.0], np.convolve([1.0, 0.2], [1.0, 1.0, 1.0]).tolist(), Ts=0.2)
    case2 = plants.tf([1.0], np.convolve([1.0, -0.2], [1.0, 1.0, 1.0]).tolist(), Ts=0.2)
    integ = plants.tf([1.0], [1.0, 0.0], Ts=1.0)
    return (
        _from_plant(
            "sec5.5.3", "sec. 5.5.3 (Figs. 5.9-5.11)", g553, 21,
            {"process": "e^-s/(10s+1)", "disturbance": "1/(20s+1)", "Ts": 1.0,
             "note": "Phi from A2*D2*Delta, A2 = 1 - e^-0.1 q^-1, D2 = 1 - e^-0.05 q^-1"},
            slow=[e1, e2], D2=(1.0, -e2)),
        _from_plant(
            "sec5.5.3.integrator", "sec. 5.5.3, 'integrator' design", g553, 21,
            {"process": "e^-s/(10s+1)", "Ts": 1.0,
             "note": "D2 replaced by 1 - q^-1: Phi from A2*(1 - q^-1)*Delta"},
            slow=[e1, 1.0]),
        _from_plant(
            "fig5.8", "sec. 5.5.2, Table 5.1, Fig. 5.8", first, 20,
            {"process": "0.2 q^-1/(1 - 0.8 q^-1)", "Ts": 1.0,
             "note": "first-order slow model A2 = 1 + r2 q^-1, r2 = -0.8; n not stated, 20 used"}),
        _from_plant(
            "sec5.3.2", "sec. 5.3.2 (also secs. 2.5, 3.6, 7.3.1)", third, 10,
            {"process": "1/((s+1)(3s+1)(5s+1))", "Ts": 1.0, "note": "exact model, n = 10"}),
        _from_plant(
            "table4.1", "sec. 4.4.1, Table 4.1", t41, 20,
            {"process": "(0.0014 q^-1 + 0.0054 q^-2)/(1 - 1.94 q^-1 + 0.9527 q^-2)", "Ts": 1.0,
             "note": "exact model, n = P = 20"}),
        _from_plant(
            "ch6", "ch. 6 (1/(s+1), Ts = 0.3)", ch6, 10,
            {"process": "1/(s+1)", "Ts": 0.3, "note": "exact slow mode e^-0.3; n = 10 used"}),
        _from_plant(
            "sec2.7.case1", "sec. 2.7, Case 1", case1, 30,
            {"process": "1/((s+0.2)(s^2+s+1))", "Ts": 0.2, "note": "exact model, n = 30"}),
        _from_plant(
            "sec2.7.case2", "sec. 2.7, Case 2 (unstable)", case2, 30,
            {"process": "1/((s-0.2)(s^2+s+1))", "Ts": 0.2, "note": "exact model, n = 30"}),
        _from_plant(
            "sec2.4.5.integrating", "secs. 2.4.5, 5.4.3 (integrating process)", integ, 10,
            {"process": "1/s", "Ts": 1.0, "note": "exact model (A2 = 1 - q^-1), n = 10 used"}),
    )


def _random_factor(rng: np.random.Generator, unstable: bool) -> list[tuple[Fraction, ...]]:
    """One real pole or one complex pair, on a 1/64 grid; modulus in the requested range."""
    lo, hi = (66, 83) if unstable else (4, 62)  # |p| * 64
    if rng.random() < 0.6:
        p = Fraction(int(rng.integers(lo, hi + 1)) * (1 if rng.random() < 0.75 else -1), 64)
        return [(Fraction(1), -p)]
    while True:
        rad = int(rng.integers(max(lo, 13), hi + 1))
        ang = float(rng.uniform(0.1, math.pi - 0.1))
        sig = round(rad * math.cos(ang))
        om = max(1, round(rad * math.sin(ang)))
        mod = math.hypot(sig, om)
        if (unstable and mod > 64.5) or (not unstable and mod < 63.5):
            break
    s, w = Fraction(sig, 64), Fraction(om, 64)
    return [(Fraction(1), -2 * s, s * s + w * w)]


def random_system(rng: np.random.Generator, index: int, orders: Sequence[int] = (1, 2, 3),
                  n_max: int = 25) -> _System:
    """A seeded random SISO dual model: stable (even ``index``) or unstable (odd) slow poles.

    Slow poles lie on a 1/64 grid so that ``A2`` and ``r`` are exact in floating
    point and in :class:`~fractions.Fraction`; the numerator is random.
    """
    unstable = index % 2 == 1
    m = int(rng.choice(list(orders)))
    factors: list[tuple[Fraction, ...]] = []
    deg = 0
    first = True
    while deg < m:
        f = _random_factor(rng, unstable and first)
        if deg + len(f[0]) - 1 > m:
            continue
        factors.extend(f)
        deg += len(f[0]) - 1
        first = False
    A2x: list = [Fraction(1)]
    for f in factors:
        A2x = _poly_mul(A2x, list(f))
    A2x = [Fraction(x) for x in A2x]
    A2 = np.array([float(x) for x in A2x])
    n = int(rng.integers(max(m, 1), n_max + 1))
    if m >= 1 and rng.random() < 0.15:
        n = m  # n_r = n + 1: the block-companion size (sec. 2.4.2)
    num = [0.0, *np.round(rng.normal(0.0, 1.0, size=max(1, m)), 4).tolist()]
    plant = plants.dtf(num, A2.tolist(), Ts=1.0)
    model = DualModel.from_plant(plant, n, slow={"A2": A2.tolist()})
    poles = np.roots(A2).astype(complex) if A2.size > 1 else np.zeros(0, dtype=complex)
    doc = {"process": "random discrete TF", "num_q^-1": num, "den_q^-1": A2, "Ts": 1.0,
           "note": f"random system {index} ({'unstable' if unstable else 'stable'} draw)"}
    return _System(f"random{index}", "seeded random", model, poles, doc, A2, tuple(A2x))


def _random_systems(rng, n_random: int, **kw) -> list[_System]:
    return [random_system(rng, i, **kw) for i in range(n_random)]


def _overview_of(s: _System) -> dict[str, Any]:
    """What :func:`_overview_from` counts of one system (plain data, for split units)."""
    return {"category": s.category, "slow_order": int(s.A2.size - 1), "n": s.n,
            "r_equals_n_plus_1": bool(s.model.r[0].size == s.n + 1)}


def _overview_from(recs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts of random systems by stability, slow order and ``n`` (from :func:`_overview_of`)."""
    if not recs:
        return {"count": 0}
    cats: dict[str, int] = {}
    orders: dict[str, int] = {}
    for o in recs:
        cats[o["category"]] = cats.get(o["category"], 0) + 1
        orders[str(o["slow_order"])] = orders.get(str(o["slow_order"]), 0) + 1
    ns = [o["n"] for o in recs]
    return {"count": len(recs), "by_stability": cats, "by_slow_order": orders,
            "n_range": [min(ns), max(ns)],
            "n_r_equals_n_plus_1": sum(1 for o in recs if o["r_equals_n_plus_1"])}


def _random_overview(systems: Sequence[_System]) -> dict[str, Any]:
    return _overview_from([_overview_of(s) for s in systems])


def _match_error(got: np.ndarray, want: np.ndarray) -> float:
    """Largest distance after nearest matching of two pole multisets (inf if sizes differ)."""
    got = np.asarray(got, dtype=complex)
    want = np.asarray(want, dtype=complex)
    if got.size != want.size:
        return math.inf
    rest = list(got)
    worst = 0.0
    for w in sorted(want, key=lambda z: -abs(z)):
        i = int(np.argmin([abs(w - g) for g in rest]))
        worst = max(worst, abs(w - rest.pop(i)))
    return worst


def fmt(x: float) -> str:
    """A number for a claim's one-line summary (4 significant digits)."""
    return format_value(float(x), digits=4)


def public(d: Mapping[str, Any]) -> dict[str, Any]:
    """A record without its private ``_``-keys (kept objects such as loops, not evidence)."""
    return {k: v for k, v in d.items() if not k.startswith("_")}


# ========================================================================================
# claim eq5.20: the observer's characteristic equation
# ========================================================================================


def _printed_520(r: Sequence, k: Sequence) -> list:
    """Eq. 5.20 literally: ``c_i = k_(i+1) - sum_{j=0}^{i-1} r_(j+1) k_(i-j)``, no constant."""
    m = len(k)
    rr = list(r) + [0] * (m - len(r))
    out: list = [1]
    for i in range(1, m):
        acc = k[i]
        for j in range(0, i):
            acc -= rr[j] * k[i - 1 - j]
        out.append(acc)
    out.append(0)
    return out


@claim(
    "eq5.20",
    source="sec. 5.4.3 (p. 78 ff.), eq. 5.20 and the remarks below it",
    statement="det[lam I - (I - KH)Phi] = lam^(n+1) + (k2 - r1) lam^n + ... + "
              "(k_(i+1) - sum_{j=0}^{i-1} r_(j+1) k_(i-j)) lam^(n+1-i) + ... ; the coefficients "
              "are independent of k1 (let k1 = 1) and there is no constant term, so at least "
              "one eigenvalue is at the origin.",
)
def _check_eq5_20(rng: np.random.Generator, n_random: int) -> ClaimResult:
    """Exact rational check of eq. 5.20 against the characteristic polynomial of ``F``."""
    # 1. thesis systems: the library's characteristic_polynomial (floats) against the exact
    #    characteristic polynomial of the same float matrix
    thesis_rows = []
    worst_float = 0.0
    for s in thesis_systems():
        m = s.model
        gains = {
            "dmc": dmc(m).ravel(),
            "deadbeat": deadbeat(m).ravel(),
            "beta0.2": observers.beta(m, 0.2).ravel(),
            "lee_morari(fa=0.5,fb=0.1)": observers.lee_morari(m, 0.5, 0.1).ravel(),
        }
        for gname, K in gains.items():
            F = error_dynamics(m, K)
            exact = _charpoly_fraction(F.T.tolist())
            lib = observers.characteristic_polynomial(m, K)
            _, scale = _charpoly_terms(m.r[0].tolist(), K.tolist())
            err = max(abs(float(Fraction(float(c)) - e)) / max(1.0, sc)
                      for c, e, sc in zip(lib, exact, scale, strict=True))
            worst_float = max(worst_float, err)
            thesis_rows.append({"system": s.name, "gain": gname, "n": s.n,
                                "max_rel_coeff_error": err})
    # 2. exact rational systems: formula vs charpoly, identically (random + forced cases)
    cases = []
    bc = DualModel.block_companion(TABLE_4_1_PROCESS)
    forced_r = [Fraction(x) for x in bc.r[0].tolist()]  # exact binary values of the floats
    cases.append(("table4.1.block_companion", forced_r, 2,
                  [Fraction(1, 2), Fraction(6, 10), Fraction(7, 10)]))
    for name, A2x, n in _exact_thesis_cases():
        r = _r_from_A2_exact(A2x)
        kdb = _deadbeat_exact(r, n + 1)
        k1s = [Fraction(1)] * (n + 1)
        beta = Fraction(1, 5)
        cases += [
            (f"{name}.dmc", r, n, k1s),
            (f"{name}.deadbeat", r, n, kdb),
            (f"{name}.beta0.2", r, n, [a + beta * (b - a) for a, b in zip(k1s, kdb, strict=True)]),
            (f"{name}.lee_morari", r, n,
             [Fraction(1, 2) + Fraction(i, 10) for i in range(n + 1)]),
        ]
    for i in range(n_random):
        s = random_system(rng, i, orders=(0, 1, 2, 3), n_max=16)
        r = _r_from_A2_exact(s.A2_exact)
        n = s.n
        if rng.random() < 0.5:
            k = [Fraction(1)] + [Fraction(int(v), 16) for v in rng.integers(-64, 65, size=n)]
        else:
            k = [Fraction(int(v), 16) for v in rng.integers(-64, 65, size=n + 1)]
        cases.append((s.name, r, n, k))
    gen_ok = 0
    printed_ok = 0
    printed_ok_k1 = 0
    n_k1 = 0
    const_cases = 0
    first_printed_fail = None
    first_general_fail = None
    for name, r, n, k in cases:
        exact = _charpoly_fraction(_transpose(_error_matrix_exact(r, k)))
        general, _ = _charpoly_terms(r, k)
        printed = _printed_520(r, k)
        ok_g = [Fraction(x) for x in general] == exact
        ok_p = [Fraction(x) for x in printed] == exact
        gen_ok += ok_g
        printed_ok += ok_p
        if k[0] == 1:
            n_k1 += 1
            printed_ok_k1 += ok_p
        if exact[-1] != 0:
            const_cases += 1
        if not ok_g and first_general_fail is None:
            first_general_fail = {"case": name, "n": n, "r": r, "K": k, "exact_charpoly": exact,
                                  "formula": general}
        if not ok_p and first_printed_fail is None:
            first_printed_fail = {
                "case": name, "n": n, "r": [float(x) for x in r], "K": [float(x) for x in k],
                "k1": float(k[0]), "n_r": len(r),
                "exact_charpoly": [float(x) for x in exact],
                "printed_eq5_20": [float(x) for x in printed],
            }
    total = len(cases)
    evidence: dict[str, Any] = {
        "method": "characteristic polynomial of (I - KH)Phi = Phi - K e_2^T in exact rational "
                  "arithmetic (fractions.Fraction; Hessenberg reduction + recurrence), "
                  "compared with eq. 5.20 term by term",
        "general_form": "c_i = k_(i+1) - r_i - sum_{j=1}^{i-1} r_j k_(i+1-j) (i = 1..n), "
                        "constant term -(1 - k_1) r_(n+1)",
        "thesis_systems": thesis_rows,
        "thesis_systems_max_rel_error": worst_float,
        "thesis_systems_note": "workbench.estimation.observers.characteristic_polynomial "
                               "(floats) against the exact characteristic polynomial of the "
                               "same float matrix (Fraction); error relative to max(1, sum "
                               "of the moduli of the coefficient's terms)",
        "exact_cases": total,
        "exact_cases_general_form_identical": gen_ok,
        "exact_cases_printed_identical": printed_ok,
        "exact_cases_with_k1_eq_1": n_k1,
        "exact_cases_with_k1_eq_1_printed_identical": printed_ok_k1,
        "exact_cases_with_constant_term": const_cases,
        "exact_thesis_cases": [c[0] for c in _exact_thesis_cases()],
        "random_systems": n_random,
    }
    if first_general_fail is not None or worst_float > 1e-9:
        evidence["counterexample"] = first_general_fail or max(
            thesis_rows, key=lambda r_: r_["max_rel_coeff_error"])
        return ClaimResult("fails", "the characteristic polynomial differs from the "
                           "structural formula (see counterexample)", evidence)
    if printed_ok == total:
        return ClaimResult("holds", f"eq. 5.20 equals the exact characteristic polynomial in "
                           f"all {total} exact cases", evidence)
    evidence["correction"] = (
        "Exact as printed when k_1 = 1 (the thesis's convention) and with the last coefficient "
        "read k_(n+1) - sum_{j=0}^{n-1} r_(j+1) k_(n-j) (the print has k_(i-j)). For general "
        "k_1 the coefficients of lam^n..lam^1 are the printed ones with k_1 replaced by 1 "
        "(they are independent of k_1, as the text says), and a constant term "
        "-(1 - k_1) r_(n+1) appears when n_r = n + 1 (then no eigenvalue need be at 0)."
    )
    if first_printed_fail is not None:
        evidence["printed_form_mismatch_example"] = first_printed_fail
    ok_k1 = printed_ok_k1 == n_k1
    return ClaimResult(
        "holds-with-correction" if ok_k1 else "fails",
        f"structural formula exact in {gen_ok}/{total} rational cases; printed form exact "
        f"for k1 = 1 ({printed_ok_k1}/{n_k1}), not for k1 != 1 ({printed_ok - printed_ok_k1}/"
        f"{total - n_k1}); constant term -(1-k1) r_(n+1) in {const_cases} case(s); library "
        f"characteristic_polynomial within {worst_float:.1e} on the thesis systems",
        evidence if ok_k1 else {**evidence, "counterexample": first_printed_fail},
    )


# ========================================================================================
# claim lemma5.1: unit gain K = 1 gives the open-loop poles
# ========================================================================================


@claim(
    "lemma5.1",
    source="sec. 5.5.2 (pp. 85-89), Lemma 5.1 and its proof (eq. 5.23)",
    statement="The dominant poles of the state observer (I - KH)Phi are equal to the open loop "
              "poles of the process if a unit element feedback gain K = [1, 1, ..., 1]^T is "
              "used, i.e. det[lam I - (I - KH)Phi] = A2(lam^-1) lam^n.",
)
def _check_lemma5_1(rng: np.random.Generator, n_random: int) -> ClaimResult:
    rows = []
    worst = {"pole_error": 0.0}
    fails = []
    krylov_dev = 0.0
    naive_dev = 0.0
    for s in thesis_systems():
        m = s.model
        spec = observer_spectrum(m, dmc(m))
        want = np.concatenate([s.slow_poles, np.zeros(s.n + 1 - s.slow_poles.size)])
        err = _match_error(spec.exact, want)
        kerr = _match_error(spec.krylov, want)
        nerr = _match_error(spec.naive, want)
        krylov_dev = max(krylov_dev, kerr)
        naive_dev = max(naive_dev, nerr)
        target = np.concatenate([[1.0], s.A2[1:], np.zeros(s.n + 1 - (s.A2.size - 1))])
        cerr = float(np.max(np.abs(spec.charpoly - target)))
        row = {**s.describe(), "open_loop_poles": sort_poles(s.slow_poles),
               **spec.summary(), "pole_error": err, "pole_error_krylov": kerr,
               "pole_error_naive": nerr, "charpoly_error_vs_lam^(n+1)A2": cerr}
        rows.append(row)
        if err > COMPARE_TOL or cerr > 1e-9:
            fails.append(row)
        if err >= worst["pole_error"]:
            worst = row
    # exact rational identity on the thesis's rational slow polynomials
    exact_rows = []
    for name, A2x, n in _exact_thesis_cases():
        r = _r_from_A2_exact(A2x)
        exact = _charpoly_fraction(_transpose(_error_matrix_exact(r, [Fraction(1)] * (n + 1))))
        corrected = list(A2x) + [Fraction(0)] * (n + 2 - len(A2x))
        printed = [Fraction(0)] + list(A2x) + [Fraction(0)] * (n + 1 - len(A2x))
        exact_rows.append({"system": name, "n": n, "A2": [str(x) for x in A2x],
                           "identity_lam^(n+1)A2": exact == corrected,
                           "identity_printed_lam^n_A2": exact == printed})
        if exact != corrected:
            fails.append({"system": name, "n": n, "A2": [str(x) for x in A2x],
                          "exact_charpoly": [str(x) for x in exact], "pole_error": math.inf})
    # random systems: float spectra and the exact rational identity
    rand = _random_systems(rng, n_random, orders=(0, 1, 2, 3, 4))
    exact_ok = printed_ok = 0
    rand_worst: dict[str, Any] = {"pole_error": 0.0}
    for s in rand:
        m = s.model
        spec = observer_spectrum(m, dmc(m))
        want = np.concatenate([s.slow_poles, np.zeros(s.n + 1 - s.slow_poles.size)])
        err = _match_error(spec.exact, want)
        krylov_dev = max(krylov_dev, _match_error(spec.krylov, want))
        naive_dev = max(naive_dev, _match_error(spec.naive, want))
        r = _r_from_A2_exact(s.A2_exact)
        n = s.n
        exact = _charpoly_fraction(_transpose(_error_matrix_exact(r, [Fraction(1)] * (n + 1))))
        A2x = list(s.A2_exact)
        corrected = A2x + [Fraction(0)] * (n + 2 - len(A2x))        # lam^(n+1) A2(1/lam)
        printed = [Fraction(0)] + A2x + [Fraction(0)] * (n + 1 - len(A2x))  # lam^n A2(1/lam)
        ok = exact == corrected
        exact_ok += ok
        printed_ok += exact == printed
        row = {**s.describe(), "open_loop_poles": sort_poles(s.slow_poles), **spec.summary(),
               "pole_error": err, "exact_identity_lam^(n+1)A2": ok}
        if err > COMPARE_TOL or not ok:
            fails.append(row)
        if err >= rand_worst["pole_error"]:
            rand_worst = row
    # the other form: eq. 2.16 (absolute input), where the proof's A2*Delta is not in Phi
    s0 = thesis_systems()[3]
    abs_model = DualModel.from_plant(THIRD_ORDER, 10, slow="exact", form="absolute")
    abs_spec = observer_spectrum(abs_model, np.ones(abs_model.nx))
    evidence: dict[str, Any] = {
        "method": _method_note(),
        "thesis_systems": rows,
        "thesis_worst": worst,
        "thesis_exact_rational": exact_rows,
        "random": _random_overview(rand),
        "random_worst": rand_worst if rand else None,
        "random_exact_identity_lam^(n+1)A2": f"{exact_ok}/{len(rand)}",
        "random_exact_identity_printed_lam^n_A2": f"{printed_ok}/{len(rand)}",
        "max_pole_error_krylov": krylov_dev,
        "max_pole_error_naive": naive_dev,
        "other_reading_absolute_form": {
            "system": s0.name, "form": "absolute (eq. 2.16)", "n": 10,
            "open_loop_poles": sort_poles(s0.slow_poles), **abs_spec.summary(),
            "note": "out of the lemma's scope (its proof uses A2*Delta, eq. 2.13): with Phi "
                    "built from A2 alone, K = 1 does not give the open-loop poles",
        },
        "not_varied": "P, M, lam (controller settings) do not enter (I - KH)Phi",
    }
    if fails:
        cx = max(fails, key=lambda r_: r_["pole_error"] if math.isfinite(r_["pole_error"])
                 else 1e300)
        evidence["counterexample"] = cx
        return ClaimResult("fails", f"K = 1 observer poles differ from the open-loop poles on "
                           f"{len(fails)} system(s), e.g. {cx['system']}", evidence)
    printed_holds = printed_ok == len(rand) and all(
        r_["identity_printed_lam^n_A2"] for r_ in exact_rows)
    n_exact = len(rand) + len(exact_rows)
    if printed_holds:
        return ClaimResult("holds", f"K = 1 poles = roots of A2 plus zeros on {len(rows)} "
                           f"thesis and {len(rand)} random systems", evidence)
    evidence["correction"] = (
        "det[lam I - (I - KH)Phi] = lam^(n+1) A2(lam^-1) (degree n + 1 = the number of "
        "states; the printed lam^n A2(lam^-1) has degree n: the proof's geometric sum "
        "sum_{j=1}^{n+1} lam^j is written (lam - lam^(n+1))/(1 - lam)). So the non-zero "
        "poles are exactly the roots of A2 (the slow poles in Phi: process and disturbance "
        "model; the process's open-loop poles when the model is exact), and n + 1 - deg A2 "
        "poles are at the origin; for an unstable or integrating A2 the K = 1 observer is "
        "unstable or marginal. Holds for the incremental dual model (eq. 2.13)."
    )
    return ClaimResult(
        "holds-with-correction",
        f"K = 1 poles = roots of A2 plus zeros on {len(rows)} thesis and {len(rand)} random "
        f"systems (max error {fmt(max(worst['pole_error'], rand_worst['pole_error']))}; "
        f"naive eigvals off by up to {fmt(naive_dev)}); in exact rational arithmetic "
        f"det = lam^(n+1) A2(1/lam), not the printed lam^n A2(1/lam) ({n_exact} cases)",
        evidence,
    )


# ========================================================================================
# claim lemma5.2: SR of K0 + beta (K1 - K0)
# ========================================================================================

BETA_GRID = tuple(round(0.1 * i, 10) for i in range(11))
"""beta values tried: 0, 0.1, .., 1 (including both ends)."""


def _gain_menu(s: _System, rng: np.random.Generator | None) -> dict[str, np.ndarray]:
    """Observer gains of ch. 5 for the 'any two gains' reading (plus seeded random ones).

    :mod:`workbench.estimation.observers` gains: DMC, deadbeat, Lee-Morari
    ``f_a 1 + f_b [0..n]`` (``f_a = f_b = 1`` is the integrating-process deadbeat
    gain ``[1..n+1]`` of sec. 5.4.3), deadbeat with a feedback horizon, the sec.
    5.5.3 "integrator" gain where the system has that design; for random systems
    ``f_a, f_b, N_FB`` are drawn and a random gain (``k_1 = 1``) is added.
    """
    model = s.model
    n = model.n[0]
    menu = {
        "dmc": dmc(model).ravel(),
        "deadbeat": deadbeat(model).ravel(),
        "lee_morari(fa=1,fb=1)": observers.lee_morari(model, 1.0, 1.0).ravel(),
    }
    if s.D2 is not None:
        menu["integrator(sec. 5.5.3)"] = observers.integrator(model, s.D2).ravel()
    if rng is None:
        menu["lee_morari(fa=0.5,fb=0.1)"] = observers.lee_morari(model, 0.5, 0.1).ravel()
        nf = max(1, n // 2)
    else:
        fa, fb = int(rng.integers(1, 9)) / 8, int(rng.integers(0, 9)) / 8
        menu[f"lee_morari(fa={fa:g},fb={fb:g})"] = observers.lee_morari(model, fa, fb).ravel()
        nf = int(rng.integers(1, n + 1))
        rand = np.concatenate([[1.0], 1.0 + np.cumsum(rng.normal(0.0, 0.5, size=n))])
        menu["random"] = np.round(rand, 6)
    menu[f"nfb(N_FB={nf})"] = observers.nfb(model, nf).ravel()
    return menu


def _norms2(Es: np.ndarray) -> np.ndarray:
    """``||E||_2`` of each stacked matrix (``numpy.linalg.norm(E, 2)``: largest singular value,
    one stacked SVD)."""
    if not len(Es):
        return np.zeros(0)
    return np.max(np.linalg.svd(Es, compute_uv=False), axis=-1)


def _mix_cases(s: _System, menu: Mapping[str, np.ndarray], pairs, cache) -> list[dict]:
    """``SR^beta`` against ``(1 - beta) SR^0 + beta SR^1`` for every pair and beta.

    The end gains' spectra (with the Krylov cross-check) go to ``cache``; the interior
    gains of all pairs are solved in one batch (:func:`observer_spectra`, stacked SVDs)."""
    out = []
    m = s.model
    new = [name for a, b in pairs for name in (a, b) if name not in cache]
    new = list(dict.fromkeys(new))
    if new:
        spectra = observer_spectra(m, [menu[name] for name in new])
        norms = _norms2(np.stack([sp.matrix for sp in spectra]))
        for name, sp, nrm in zip(new, spectra, norms.tolist(), strict=True):
            cache[name] = sp
            cache[name + "#norm"] = nrm
    inner = [beta for beta in BETA_GRID if beta not in (0.0, 1.0)]
    Kbs = [Kb for a, b in pairs for Kb in _betas(m, menu[a], menu[b], inner)]
    spbs = observer_spectra(m, Kbs, krylov=False) if Kbs else []
    nbs = _norms2(np.stack([sp.matrix for sp in spbs])).tolist() if spbs else []
    pos = 0
    for a, b in pairs:
        sp0, sp1 = cache[a], cache[b]
        n0, n1 = cache[a + "#norm"], cache[b + "#norm"]
        for beta in BETA_GRID:
            if beta == 0.0:
                spb, nb = sp0, n0
            elif beta == 1.0:
                spb, nb = sp1, n1
            else:
                spb, nb = spbs[pos], nbs[pos]
                pos += 1
            rhs = (1 - beta) * sp0.spectral_radius + beta * sp1.spectral_radius
            rhs_naive = (1 - beta) * sp0.spectral_radius_naive + beta * sp1.spectral_radius_naive
            out.append({
                "system": s.name, "K0": a, "K1": b, "beta": beta,
                "SR0": sp0.spectral_radius, "SR1": sp1.spectral_radius,
                "SR_beta": spb.spectral_radius, "rhs": rhs,
                "margin": spb.spectral_radius - rhs,
                "margin_naive": spb.spectral_radius_naive - rhs_naive,
                "norm_margin": nb - ((1 - beta) * n0 + beta * n1),
                "norm_beta": nb,
            })
    return out


def _violates(case: Mapping[str, Any]) -> bool:
    return case["margin"] > COMPARE_TOL * max(1.0, case["rhs"])


def _counterexample(s: _System, menu, case, cache: Mapping[str, Any] | None = None
                    ) -> dict[str, Any]:
    """A re-runnable counterexample: the model, both gains, beta and all three radii.

    ``cache``: the end gains' spectra of :func:`_mix_cases` (the same
    ``observer_spectrum(model, K)`` calls), reused instead of recomputed."""
    m = s.model
    K0, K1 = menu[case["K0"]], menu[case["K1"]]
    beta = case["beta"]
    cache = cache or {}
    sp0 = cache.get(case["K0"]) or observer_spectrum(m, K0)
    sp1 = cache.get(case["K1"]) or observer_spectrum(m, K1)
    spb = observer_spectrum(m, _beta(m, K0, K1, beta))
    return {
        **s.describe(),
        "K0_name": case["K0"], "K1_name": case["K1"],
        "K0": K0, "K1": K1, "beta": beta,
        "K_beta": _beta(m, K0, K1, beta),
        "SR0": sp0.summary(), "SR1": sp1.summary(), "SR_beta": spb.summary(),
        "rhs_(1-beta)SR0+beta*SR1": (1 - beta) * sp0.spectral_radius
        + beta * sp1.spectral_radius,
        "margin": case["margin"],
        "rerun": "from studies.claims.framework import recheck_mix; "
                 "recheck_mix(counterexample)  # rebuilds Phi from model.r and model.n",
    }


def recheck_mix(counterexample: Mapping[str, Any], tol: float = SPECTRUM_TOL) -> dict[str, Any]:
    """Re-run a ``lemma5.2`` counterexample from its evidence alone.

    Rebuilds ``Phi`` from ``model.r`` and ``model.n`` (``theta`` does not enter
    ``(I - KH)Phi``), forms ``K = K0 + beta (K1 - K0)`` and recomputes the three
    spectral radii.

    Parameters
    ----------
    counterexample : mapping
        ``evidence["counterexample"]`` of ``lemma5.2`` (a ``results.json`` entry).
    tol : float

    Returns
    -------
    dict
        ``SR0``, ``SR1``, ``SR_beta``, ``rhs``, ``margin`` and ``violated``.
    """
    mdl = counterexample["model"]
    n = int(mdl["n"])
    r = np.asarray(mdl["r"], dtype=float)
    model = DualModel.from_step(np.ones(n + 1), n, r)
    K0 = np.asarray(counterexample["K0"], dtype=float)
    K1 = np.asarray(counterexample["K1"], dtype=float)
    beta = float(counterexample["beta"])
    sr0 = observer_spectrum(model, K0, tol).spectral_radius
    sr1 = observer_spectrum(model, K1, tol).spectral_radius
    srb = observer_spectrum(model, _beta(model, K0, K1, beta), tol).spectral_radius
    rhs = (1 - beta) * sr0 + beta * sr1
    return {"SR0": sr0, "SR1": sr1, "SR_beta": srb, "rhs": rhs, "margin": srb - rhs,
            "violated": srb - rhs > COMPARE_TOL * max(1.0, rhs)}


def _reading_stats(cases: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    viol = [c for c in cases if _violates(c)]
    tight = [c for c in cases if abs(c["margin"]) <= COMPARE_TOL * max(1.0, c["rhs"])
             and 0 < c["beta"] < 1]
    worst = max(cases, key=lambda c: c["margin"]) if cases else None
    return {
        "cases": len(cases),
        "violations": len(viol),
        "violating_systems": sorted({c["system"] for c in viol}),
        "tight_interior_cases": len(tight),
        "worst": worst,
        "violations_naive_radii": sum(1 for c in cases
                                      if c["margin_naive"] > COMPARE_TOL * max(1.0, c["rhs"])),
        "violations_norm_reading": sum(1 for c in cases if c["norm_margin"] > COMPARE_TOL
                                       * max(1.0, c["norm_beta"])),
    }


def _n_thesis_systems() -> int:
    return len(_thesis_systems())


def _best(cases: Sequence[Mapping[str, Any]], key: str) -> Mapping[str, Any] | None:
    """The first case of largest ``case[key]`` (as ``max`` picks it), ``None`` if empty."""
    return max(cases, key=lambda c: c[key]) if cases else None


def _unit_lemma5_2(kind: str, index: int, rng: np.random.Generator) -> dict[str, Any]:
    """One system of ``lemma5.2``: every mix case, plus the counterexamples it may supply.

    A thesis unit is ``thesis_systems()[index]`` with the fixed gain menu; a random
    unit draws ``random_system(rng, index)`` and its gain menu from its own generator
    (:func:`unit_rng`), so the draw does not depend on the executor or the workers.
    The combining step picks the global worst case as ``max`` over all systems in
    order would; each unit therefore carries the re-runnable counterexample of its own
    first worst case of each kind (``_counterexample``).
    """
    if kind == "thesis":
        s = _thesis_systems()[index]
        menu = _gain_menu(s, None)
    else:
        s = random_system(rng, index)
        menu = _gain_menu(s, rng)
    adjacent_pairs = [("dmc", "deadbeat")]
    cache: dict[str, Any] = {}
    adjacent = _mix_cases(s, menu, adjacent_pairs, cache)
    names = list(menu)
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
             if (a, b) not in adjacent_pairs]
    any_two = _mix_cases(s, menu, pairs, cache)
    krylov_dev = 0.0
    for sp in cache.values():
        if isinstance(sp, ObserverSpectrum):
            krylov_dev = max(krylov_dev, abs(sp.spectral_radius_krylov - sp.spectral_radius))
    mix = [c for c in any_two if c["SR0"] < 1 and c["SR1"] < 1
           and c["SR_beta"] > 1 + COMPARE_TOL]
    cands = {
        "mix": _best(mix, "SR_beta"),
        "adj": _best([c for c in adjacent if _violates(c)], "margin"),
        "any": _best([c for c in any_two if _violates(c)], "margin"),
        "own": next((c for c in adjacent if c["system"] == "sec5.5.3" and c["beta"] == 0.2
                     and _violates(c)), None),
    }
    return {
        "system": s.describe() if kind == "thesis" else {"system": s.name},
        "overview": _overview_of(s),
        "first_order": bool(s.A2.size == 2),
        "adjacent": adjacent, "any_two": any_two, "krylov_dev": krylov_dev,
        "stable_mix": mix,
        "counterexamples": {k: (c, _counterexample(s, menu, c, cache)) for k, c in cands.items()
                            if c is not None},
    }


def _pick(recs: Sequence[Mapping[str, Any]], kind: str, key: str) -> dict[str, Any] | None:
    """The counterexample of the first case of largest ``key`` over all units' ``kind``."""
    best = None
    for r in recs:
        got = r["counterexamples"].get(kind)
        if got is not None and (best is None or got[0][key] > best[0][key]):
            best = got
    return best[1] if best is not None else None


@split_claim(
    "lemma5.2",
    source="sec. 5.5.2 (pp. 85-89), Lemma 5.2 and its proof",
    statement="Assuming SR^0 and SR^1 are the spectral radius of the state observer with K^0 "
              "and K^1 respectively, the spectral radius SR^beta of the state observer with "
              "K = K^0 + beta (K^1 - K^0) satisfies SR^beta <= (1 - beta) SR^0 + beta SR^1.",
    thesis=_n_thesis_systems, unit=_unit_lemma5_2, chunk=5,
)
def _check_lemma5_2(thesis_recs, rand_recs, n_random: int) -> ClaimResult:
    recs = [*thesis_recs, *rand_recs]
    adjacent = [c for r in recs for c in r["adjacent"]]
    any_two = [c for r in recs for c in r["any_two"]]
    stable_ends_unstable_mix = [c for r in recs for c in r["stable_mix"]]
    krylov_dev = max([0.0, *(r["krylov_dev"] for r in recs)])
    first_order_names = {r["system"]["system"] for r in recs if r["first_order"]}
    thesis_names = {r["system"]["system"] for r in thesis_recs}
    adj_thesis = [c for c in adjacent if c["system"] in thesis_names]
    first_order = [c for c in adjacent if c["system"] in first_order_names]
    stats = {
        "adjacent_thesis": _reading_stats(adj_thesis),
        "adjacent_random": _reading_stats([c for c in adjacent if c["system"] not in
                                           thesis_names]),
        "any_two_thesis": _reading_stats([c for c in any_two if c["system"] in thesis_names]),
        "any_two_random": _reading_stats([c for c in any_two if c["system"] not in
                                          thesis_names]),
        "adjacent_first_order_slow_model": _reading_stats(first_order),
    }
    evidence: dict[str, Any] = {
        "method": _method_note(),
        "beta_grid": list(BETA_GRID),
        "readings": {
            "adjacent": "K0 = K_DMC = [1..1], K1 = K_db (deadbeat, eq. 5.21): the beta-observer "
                        "K = 1 + beta (K_db - 1) of sec. 5.5.2",
            "any_two": "every other pair of ch. 5 gains (workbench.estimation.observers): "
                       "DMC, deadbeat, Lee-Morari f_a 1 + f_b [0..n] (f_a = f_b = 1: the "
                       "integrating-process gain [1..n+1]), deadbeat with feedback horizon "
                       "N_FB, the sec. 5.5.3 'integrator' gain on that system, and (random "
                       "systems) a seeded random gain",
        },
        "thesis_systems": [r["system"] for r in thesis_recs],
        "random": _overview_from([r["overview"] for r in rand_recs]),
        "stats": stats,
        "stable_endpoints_unstable_mix": len(stable_ends_unstable_mix),
        "max_krylov_deviation_of_SR0_SR1": krylov_dev,
        "krylov_deviation_note": "the Krylov cross-check keeps the nilpotent residue of the "
                                 "(small) restriction, e.g. ~1e-5 for a deadbeat gain; the "
                                 "structural radius is exactly 0 there",
        "thesis_proof_error": "the proof sets SR^beta = ||(I - KH)Phi||_2; the spectral "
                              "radius is only bounded by the norm (rho(F) <= ||F||_2) and is "
                              "not a convex function of the matrix, so the triangle "
                              "inequality for the norm does not carry over",
        "norm_reading": {
            "reading": "SR read as the 2-norm ||(I - KH)Phi||_2, as the proof writes it: the "
                       "inequality is then the triangle inequality ((I - KH)Phi is affine "
                       "in K; violations counted below), but the norm is not the "
                       "convergence rate, and the special case SR^beta = (1 - beta) r2 is "
                       "far off under it (norm below for sec. 5.5.3, beta = 0.2)",
            "violations": sum(1 for c in [*adjacent, *any_two] if c["norm_margin"]
                              > COMPARE_TOL * max(1.0, c["norm_beta"])),
            "cases": len(adjacent) + len(any_two),
            "sec5.5.3_beta0.2_norm": next((c["norm_beta"] for c in adjacent
                                           if c["system"] == "sec5.5.3" and c["beta"] == 0.2),
                                          None),
        },
        "not_varied": "P, M, lam (controller settings) do not enter (I - KH)Phi",
    }
    if stable_ends_unstable_mix:
        evidence["stable_endpoints_unstable_mix_example"] = _pick(recs, "mix", "SR_beta")
    adj_viol = [c for c in adjacent if _violates(c)]
    any_viol = [c for c in any_two if _violates(c)]
    own = [c for c in adj_thesis if c["system"] == "sec5.5.3" and c["beta"] == 0.2]
    if adj_viol or any_viol:
        if own and _violates(own[0]):
            # the thesis's own beta-observer design (sec. 5.5.3, beta = 0.2)
            evidence["counterexample"] = _pick(recs, "own", "margin")
        else:
            evidence["counterexample"] = _pick(recs, "adj" if adj_viol else "any", "margin")
        if any_viol:
            evidence["worst_any_two_counterexample"] = _pick(recs, "any", "margin")
        fo = stats["adjacent_first_order_slow_model"]
        evidence["where_it_holds"] = (
            "adjacent pair with a first-order slow model (A2 = 1 + r2 q^-1): "
            f"{fo['cases'] - fo['violations']}/{fo['cases']} cases hold, with equality "
            "(SR^beta = (1 - beta)|r2|); for gains in the model-consistent subspace (DMC, "
            "deadbeat and their mixes) and a first-order A2 the only non-zero pole is affine "
            "in K, so the inequality holds there for any beta in [0, 1]"
        )
        if adj_viol:
            verdict = "fails"
            cx = evidence["counterexample"]
            summary = (
                f"fails already for the adjacent pair (DMC, deadbeat): {cx['system']} beta = "
                f"{cx['beta']:g}: SR^beta = {fmt(cx['SR_beta']['SR'])} > "
                f"{fmt(cx['rhs_(1-beta)SR0+beta*SR1'])}; violations: adjacent "
                f"{len(adj_viol)}/{len(adjacent)}, any two {len(any_viol)}/{len(any_two)}; "
                f"stable K0, K1 with unstable mix: {len(stable_ends_unstable_mix)}"
            )
        else:
            verdict = "holds-with-correction"
            evidence["correction"] = ("holds for K0 = K_DMC, K1 = K_db only; fails for other "
                                      "pairs (see counterexample)")
            summary = (f"holds for (DMC, deadbeat) only; any two gains: {len(any_viol)}/"
                       f"{len(any_two)} cases violate")
        return ClaimResult(verdict, summary, evidence)
    return ClaimResult("holds", f"no violation in {len(adjacent) + len(any_two)} cases "
                       f"(adjacent and any-two readings)", evidence)


# ========================================================================================
# claim lemma5.2.dmc_deadbeat: the special case SR^beta = (1 - beta) r2
# ========================================================================================


@claim(
    "lemma5.2.dmc_deadbeat",
    source="sec. 5.5.2 (pp. 85-89), after Lemma 5.2; Table 5.1; Fig. 5.8",
    statement="If the feedback gains K^0 = K^DMC and K^1 = K^db, Lemma 5.2 shows that the "
              "beta-observer has SR^beta = (1 - beta) r2 (where r2 is the dominant pole of the "
              "open loop process).",
)
def _check_lemma5_2_special(rng: np.random.Generator, n_random: int) -> ClaimResult:
    rows = []
    first_ok = first_total = 0
    higher_dev = []
    closed_form_err = 0.0
    worst_first = 0.0
    for s in [*thesis_systems(), *_random_systems(rng, n_random)]:
        m = s.model
        K0, K1 = dmc(m).ravel(), deadbeat(m).ravel()
        rho = float(np.max(np.abs(s.slow_poles))) if s.slow_poles.size else 0.0
        a = s.A2[1:]
        specs = observer_spectra(m, _betas(m, K0, K1, BETA_GRID[1:-1]), krylov=False)
        for beta, spec in zip(BETA_GRID[1:-1], specs, strict=True):
            sr = spec.spectral_radius
            claimed = (1 - beta) * rho
            # corrected: non-zero poles = roots of lam^m + (1 - beta)(a_1 lam^(m-1) + .. + a_m)
            cf = np.roots(np.concatenate([[1.0], (1 - beta) * a])) if a.size else np.zeros(0)
            closed_form_err = max(closed_form_err, _match_error(
                sort_poles(spec.nonzero), sort_poles(cf[np.abs(cf) > 0])))
            dev = sr - claimed
            row = {"system": s.name, "slow_order": int(a.size), "beta": beta,
                   "dominant_pole_modulus": rho, "SR_beta": sr, "(1-beta)*rho": claimed,
                   "deviation": dev, "SR_beta_naive": spec.spectral_radius_naive}
            if a.size == 1:
                first_total += 1
                first_ok += abs(dev) <= COMPARE_TOL * max(1.0, claimed)
                worst_first = max(worst_first, abs(dev))
            elif abs(dev) > COMPARE_TOL * max(1.0, claimed):
                higher_dev.append(row)
            if s.name in ("sec5.5.3", "fig5.8") and beta == 0.2:
                rows.append(row)
    evidence: dict[str, Any] = {
        "method": _method_note(),
        "beta_grid_interior": list(BETA_GRID[1:-1]),
        "thesis_cases_beta_0.2": rows,
        "first_order_cases": first_total,
        "first_order_equal": first_ok,
        "first_order_max_deviation": worst_first,
        "higher_order_cases_differing": len(higher_dev),
        "closed_form_max_error": closed_form_err,
    }
    if higher_dev:
        own = [r for r in higher_dev if r["system"] == "sec5.5.3" and r["beta"] == 0.2]
        evidence["general_reading_counterexample"] = own[0] if own else max(
            higher_dev, key=lambda r: abs(r["deviation"]))
    if first_ok != first_total or closed_form_err > COMPARE_TOL:
        evidence["counterexample"] = evidence.get("general_reading_counterexample") or rows[0]
        return ClaimResult("fails", "SR^beta differs from (1 - beta)|r2| for a first-order "
                           "slow model", evidence)
    if not higher_dev:
        return ClaimResult("holds", f"SR^beta = (1 - beta) x dominant pole in all "
                           f"{first_total} cases", evidence)
    gx = evidence["general_reading_counterexample"]
    evidence["correction"] = (
        "Exact for a first-order slow model A2 = 1 + r2 q^-1 (the case sec. 5.5.2 derives: "
        "SR^beta = (1 - beta)|r2|, e.g. 0.64 for r2 = -0.8, beta = 0.2). In general, with "
        "A2 = 1 + a_1 q^-1 + .. + a_m q^-m, the beta-observer's characteristic polynomial is "
        "lam^(n+1-m) (lam^m + (1 - beta)(a_1 lam^(m-1) + .. + a_m)), i.e. its non-zero poles "
        "solve A2(1/lam) = -beta/(1 - beta); for m >= 2 SR^beta is not (1 - beta) times the "
        "dominant pole (their product is (1 - beta)|a_m|, so for poles of equal modulus "
        "SR^beta >= (1 - beta)^(1/m) rho > (1 - beta) rho)."
    )
    return ClaimResult(
        "holds-with-correction",
        f"first-order slow models: equal in {first_ok}/{first_total} cases; higher order: "
        f"{len(higher_dev)} cases differ, e.g. {gx['system']} beta = {gx['beta']:g}: "
        f"SR^beta = {fmt(gx['SR_beta'])} vs (1 - beta) rho = {fmt(gx['(1-beta)*rho'])}",
        evidence,
    )
