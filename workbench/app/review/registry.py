"""The review as a registry: ordered stages of (analysis, check, advice) entries.

``workbench review`` is a list of :class:`Stage` s, each a list of :class:`Entry` s
(:data:`workbench.app.review.analyses.REGISTRY`).  :func:`evaluate` walks them in order:
an entry whose :attr:`~Entry.needs` hold (:data:`NEEDS`, read off the PLANT.toml) runs its
``analysis`` (stored under ``analyses[id]``) and then its ``check`` (appended to the
checklist).  An entry with a :attr:`~Entry.guard` that the size guard
(:func:`workbench.app.review.guard.size_guard`) skipped runs neither: it records
:attr:`~Entry.guarded` instead and reports each of its :attr:`~Entry.checks` as
``skipped`` with the guard's reason and advice.  Adding a check to the review is one
entry; its advice is part of it.

The progress of a run is advanced once before every stage (naming it) and once at the
end (``"done"``): ``len(stages) + 1`` times (:data:`~workbench.app.review.analyses.REVIEW_STAGES`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from workbench.app.spec import Spec
from workbench.base.errors import WorkbenchError

__all__ = ["Entry", "Review", "Stage", "NEEDS", "advice_tables", "evaluate",
           "skipped_record", "skipped_record_with_advice"]


def _constraints(s: Spec) -> bool:
    return bool(s.constraints)


NEEDS: Mapping[str, Callable[[Spec], bool]] = MappingProxyType({
    "step_data": lambda s: s.kind == "step",
    "simulation": lambda s: s.simulation is not None or s.mismatch is not None,
    "constraints_table": lambda s: s.constraints is not None,
    "constraints": _constraints,
    "output_bounds": lambda s: _constraints(s) and s.constraints.get("y") is not None,
    "constraints_or_lp": lambda s: _constraints(s) or s.lp is not None,
    "feedforward": lambda s: s.feedforward is not None,
    "fractional": lambda s: getattr(s, "fractional", None) is not None,
    "eta": lambda s: getattr(s, "fractional", None) is not None
    and s.fractional.get("eta") is not None,
    "mismatch": lambda s: s.mismatch is not None,
})
"""The conditions an :class:`Entry` may need, by name: each reads the validated spec only
(which tables the PLANT.toml has), so which analyses run is decided before any runs."""


@dataclass
class Review:
    """The state of one review while :func:`evaluate` walks the registry.

    ``spec``, ``fit``, ``model``, ``ctrl`` are the built design
    (:mod:`workbench.app.build`); ``guard`` the size guard's entries and ``skipped``
    those it skipped, by analysis; ``head`` the ``plant`` / ``model`` / ``controller``
    echo of the review dictionary; ``analyses`` and ``checks`` fill up in registry
    order.  ``res`` is the unconstrained simulation's result (when one ran), for the
    checks that read its trajectories; :meth:`once` shares one computation between
    entries (the constrained run, the fractional pair).
    """

    spec: Spec
    fit: Any
    model: Any
    ctrl: Any
    guard: list[dict]
    skipped: dict[str, dict]
    head: dict[str, Any] = field(default_factory=dict)
    analyses: dict[str, Any] = field(default_factory=dict)
    checks: list[dict] = field(default_factory=list)
    verdict: dict | None = None
    res: Any = None
    _memo: dict[str, Any] = field(default_factory=dict, repr=False)

    def once(self, key: str, compute: Callable[[], Any]) -> Any:
        """``compute()`` the first time ``key`` is asked for, the same value afterwards."""
        if key not in self._memo:
            self._memo[key] = compute()
        return self._memo[key]

    @property
    def noisy(self) -> bool:
        """The step data are noisy (``analyses.step_noise``): the loop runs on the model."""
        return bool(self.analyses.get("step_noise", {}).get("noisy"))


def skipped_record(r: Review, g: dict) -> dict:
    """``{status: "skipped", reason}`` of a size-guard entry ``g``."""
    return {"status": "skipped", "reason": g["reason"]}


def skipped_record_with_advice(r: Review, g: dict) -> dict:
    """``{status: "skipped", reason, advice}`` of a size-guard entry ``g``."""
    return {"status": "skipped", "reason": g["reason"], "advice": g["advice"]}


CheckResult = dict | list[dict] | None

ON_GUARD = ("skip", "check", "drop")
"""What an :class:`Entry` the size guard skipped reports (:attr:`Entry.on_guard`)."""


@dataclass(frozen=True)
class Entry:
    """One analysis of the review and / or the check(s) that judge it.

    Attributes
    ----------
    id : str
        The key under ``analyses`` the ``analysis`` writes (an entry without analysis:
        the name of its check).
    needs : tuple of str
        Names in :data:`NEEDS` that must all hold for the entry to run.
    analysis : callable, optional
        ``analysis(review) -> value`` stored as ``review.analyses[id]``.
    check : callable, optional
        ``check(review) -> dict | list[dict] | None``: the check(s), appended in order
        (None: nothing to judge).  Runs after ``analysis``, so it reads
        ``review.analyses`` (its own and earlier entries').
    advice : mapping
        Check id -> what to do when it warns or fails (added unless the check gave its
        own).
    checks : tuple of str
        The ids of the checks the entry makes (defaults to the keys of ``advice``, or
        ``id``): the ones reported ``skipped`` when the guard skips the entry.
    skipped_advice : mapping
        Check id -> what to do to get a ``skipped`` check decided.
    guard : str, optional
        The size-guard analysis (:func:`workbench.app.review.guard.skips`) that skips the
        entry when it is too large to run.
    guarded : callable, optional
        ``guarded(review, g) -> value`` stored as ``analyses[id]`` instead, when skipped
        (None: nothing is stored).
    on_guard : {"skip", "check", "drop"}
        What a guarded entry reports: each of ``checks`` as ``skipped`` with the guard's
        reason and advice (``"skip"``), its ``check`` run on the ``guarded`` record
        (``"check"``), or nothing (``"drop"``).
    lead : bool
        The entry's check leads the checklist (the steady-state gain, which explains
        the others).
    """

    id: str
    needs: tuple[str, ...] = ()
    analysis: Callable[[Review], Any] | None = None
    check: Callable[[Review], CheckResult] | None = None
    advice: Mapping[str, str] = field(default_factory=dict)
    checks: tuple[str, ...] = ()
    skipped_advice: Mapping[str, str] = field(default_factory=dict)
    guard: str | None = None
    guarded: Callable[[Review, dict], Any] | None = None
    on_guard: str = "skip"
    lead: bool = False

    def __post_init__(self) -> None:
        unknown = [n for n in self.needs if n not in NEEDS]
        if unknown:
            raise WorkbenchError(f"Entry {self.id!r}: needs: unknown condition(s) {unknown} "
                                 f"(expected names of NEEDS: {sorted(NEEDS)})")
        if self.on_guard not in ON_GUARD:
            raise WorkbenchError(f"Entry {self.id!r}: on_guard: expected one of {ON_GUARD}, "
                                 f"got {self.on_guard!r}")
        if self.analysis is None and self.check is None and self.guard is None:
            raise WorkbenchError(f"Entry {self.id!r}: expected an analysis, a check or a "
                                 "guard (an entry that does nothing)")
        if not self.checks:
            if self.advice:
                ids = tuple(self.advice)
            elif self.check is not None or self.guarded is None:
                ids = (self.id,)          # a check named like the entry, or a guard alone
            else:
                ids = ()                  # an analysis whose skip is its record alone
            object.__setattr__(self, "checks", ids)
        stray = [k for k in (*self.advice, *self.skipped_advice) if k not in self.checks]
        if stray:
            raise WorkbenchError(f"Entry {self.id!r}: advice for {stray}, which are not among "
                                 f"its checks {list(self.checks)}")


@dataclass(frozen=True)
class Stage:
    """Entries run one after the other under one progress note (the step that follows)."""

    note: str
    entries: tuple[Entry, ...]


def advice_tables(stages: Sequence[Stage]) -> tuple[dict[str, str], dict[str, str]]:
    """``(advice, skipped_advice)`` by check id, merged over every entry of ``stages``."""
    advice: dict[str, str] = {}
    skipped: dict[str, str] = {}
    for stage in stages:
        for e in stage.entries:
            for table, own in ((advice, e.advice), (skipped, e.skipped_advice)):
                for cid, text in own.items():
                    if cid in table:
                        raise WorkbenchError(f"Entry {e.id!r}: advice for check {cid!r} is "
                                             "given by two entries")
                    table[cid] = text
    return advice, skipped


def _as_list(result: CheckResult) -> list[dict]:
    if result is None:
        return []
    return list(result) if isinstance(result, list) else [result]


def evaluate(stages: Sequence[Stage], review: Review,
             finish: Callable[[Review, list[dict]], tuple[list[dict], dict]],
             progress: Any = None) -> Review:
    """Run every entry of ``stages`` whose needs hold, in order, on ``review``.

    ``finish(review, checks) -> (checks, verdict)`` then applies the rules over the
    whole checklist (structural directions, internal instability first); last, every
    warning or failing check gets the advice of its entry, and every skipped one its
    ``skipped_advice`` (a check's own advice takes precedence).  ``progress``: an object
    with ``advance(n, note)``, advanced ``len(stages) + 1`` times.
    """
    def tick(note: str) -> None:
        if progress is not None:
            progress.advance(1, note)

    lead: list[dict] = []
    for stage in stages:
        tick(stage.note)
        for e in stage.entries:
            if not all(NEEDS[n](review.spec) for n in e.needs):
                continue
            out = lead if e.lead else review.checks
            g = review.skipped.get(e.guard) if e.guard is not None else None
            if g is not None:
                if e.guarded is not None:
                    review.analyses[e.id] = e.guarded(review, g)
                if e.on_guard == "skip":
                    out += [{"id": cid, "status": "skipped", "detail": g["reason"],
                             "advice": g["advice"]} for cid in e.checks]
                if e.on_guard != "check":
                    continue
            elif e.analysis is not None:
                review.analyses[e.id] = e.analysis(review)
            if e.check is not None:
                out += _as_list(e.check(review))
    tick("done")
    checks, review.verdict = finish(review, lead + review.checks)
    advice, skipped_advice = advice_tables(stages)
    for c in checks:
        if c["status"] in ("warn", "fail") and c["id"] in advice:
            c.setdefault("advice", advice[c["id"]])
        elif c["status"] == "skipped" and c["id"] in skipped_advice:
            c.setdefault("advice", skipped_advice[c["id"]])
    review.checks = checks
    return review
