"""The review as a registry (workbench.app.review.registry): entries run in order when their
needs hold, a guarded entry reports its checks skipped, advice comes from the entry, and
adding a check to the review is one entry."""

from __future__ import annotations

import tomllib

import pytest

from tests.documents import BASE
from workbench.app.review import analyses, review
from workbench.app.review.registry import (
    NEEDS,
    Entry,
    Review,
    Stage,
    advice_tables,
    evaluate,
    skipped_record,
)
from workbench.app.spec import parse
from workbench.base.errors import WorkbenchError

SPEC = parse(tomllib.loads(BASE + '\n[mismatch]\ngain = 0.1\n'), "t.toml")
"""No [constraints], no step data, a [mismatch]: decides the toy entries' needs."""

GUARD = {"reason": "too big: size = 9 > CAP = 3", "advice": "make it smaller"}


def toy(skipped=None) -> Review:
    return Review(spec=SPEC, fit=None, model=None, ctrl=None, guard=[],
                  skipped=skipped or {})


def keep(r: Review, checks: list[dict]) -> tuple[list[dict], dict]:
    return checks, {"status": "pass", "reason": "toy"}


class Ticks:
    def __init__(self):
        self.notes = []

    def advance(self, n, note):
        self.notes.append(note)


def test_entries_run_in_order_when_their_needs_hold():
    calls = []

    def analysis(name):
        def run_(r):
            calls.append(name)
            return {"value": len(calls)}
        return run_

    stages = (
        Stage("one", (Entry("a", analysis=analysis("a"),
                            check=lambda r: {"id": "a_ok", "status": "pass", "detail": ""},
                            checks=("a_ok",)),
                      Entry("b", needs=("constraints",), analysis=analysis("b")),
                      Entry("c", needs=("mismatch",), analysis=analysis("c"),
                            check=lambda r: None))),
        Stage("two", (Entry("d", check=lambda r: [
            {"id": "d1", "status": "warn", "detail": str(r.analyses["c"]["value"])},
            {"id": "d2", "status": "pass", "detail": ""}],
            advice={"d1": "do d1", "d2": "never shown on a pass"}),)),
    )
    ticks = Ticks()
    r = evaluate(stages, toy(), keep, ticks)
    assert calls == ["a", "c"] and list(r.analyses) == ["a", "c"]
    assert [c["id"] for c in r.checks] == ["a_ok", "d1", "d2"]
    assert r.checks[1] == {"id": "d1", "status": "warn", "detail": "2", "advice": "do d1"}
    assert "advice" not in r.checks[2]
    assert ticks.notes == ["one", "two", "done"] and r.verdict["reason"] == "toy"


@pytest.mark.parametrize("on_guard, analyses_, checks", [
    ("skip", {"big": {"status": "skipped", "reason": GUARD["reason"]}},
     [{"id": "big_ok", "status": "skipped", "detail": GUARD["reason"],
       "advice": GUARD["advice"]}]),
    ("check", {"big": {"status": "skipped", "reason": GUARD["reason"]}},
     [{"id": "big_ok", "status": "skipped", "detail": "from the record: skipped",
       "advice": "own skipped advice"}]),
    ("drop", {"big": {"status": "skipped", "reason": GUARD["reason"]}}, []),
])
def test_a_guarded_entry_records_its_skip(on_guard, analyses_, checks):
    ran = []
    entry = Entry("big", guard="big", guarded=skipped_record, on_guard=on_guard,
                  analysis=lambda r: ran.append(1) or {"status": "done"},
                  check=lambda r: {"id": "big_ok", "status": r.analyses["big"]["status"],
                                   "detail": "from the record: " + r.analyses["big"]["status"]},
                  checks=("big_ok",), skipped_advice={"big_ok": "own skipped advice"})
    r = evaluate((Stage("s", (entry,)),), toy({"big": GUARD}), keep)
    assert not ran
    assert r.analyses == analyses_ and r.checks == checks
    r = evaluate((Stage("s", (entry,)),), toy(), keep)          # not guarded: it runs
    assert ran == [1]


def test_lead_checks_come_first_and_once_shares_a_computation():
    n = []

    def shared(r):
        return r.once("x", lambda: n.append(1) or {"computed": len(n)})

    stages = (Stage("s", (
        Entry("p", analysis=shared, check=lambda r: {"id": "p", "status": "pass", "detail": ""}),
        Entry("q", analysis=shared, lead=True,
              check=lambda r: {"id": "q", "status": "pass", "detail": ""}))),)
    r = evaluate(stages, toy(), keep)
    assert [c["id"] for c in r.checks] == ["q", "p"]
    assert n == [1] and r.analyses["p"] is r.analyses["q"]


@pytest.mark.parametrize("kwargs, message", [
    (dict(needs=("constraint",), analysis=abs), "needs: unknown condition"),
    (dict(), "expected an analysis, a check or a guard"),
    (dict(check=abs, advice={"other": "x"}, checks=("e",)), "advice for ['other']"),
    (dict(guard="g", on_guard="ignore"), "on_guard: expected one of"),
])
def test_bad_entries_are_refused(kwargs, message):
    with pytest.raises(WorkbenchError, match=message.replace("[", r"\[").replace("(", r"\(")):
        Entry("e", **kwargs)


def test_advice_for_one_check_comes_from_one_entry():
    twice = (Stage("s", (Entry("a", check=abs, advice={"x": "1"}),
                         Entry("b", check=abs, advice={"x": "2"}))),)
    with pytest.raises(WorkbenchError, match="advice for check 'x' is given by two entries"):
        advice_tables(twice)


def test_the_review_registry():
    ids = [e.id for s in analyses.REGISTRY for e in s.entries]
    assert len(ids) == len(set(ids))
    assert analyses.REVIEW_STAGES == len(analyses.REGISTRY) + 1 == 8
    used = {n for s in analyses.REGISTRY for e in s.entries for n in e.needs}
    assert used == set(NEEDS)                  # no condition nobody needs
    assert set(analyses.ADVICE) >= {"nominal_stability", "robust_gain", "usl_feasible"}
    assert analyses.ADVICE["qp_hessian"].startswith("add a move weight")


def test_adding_a_check_is_one_entry(monkeypatch):
    """One Entry appended to a stage: its analysis is stored, its check listed and advised."""
    extra = Entry("gain_sign", analysis=lambda r: {"dcgain": float(r.spec.plant.dcgain())},
                  check=lambda r: {"id": "gain_sign", "detail": "DC gain negative?",
                                   "status": "warn" if r.analyses["gain_sign"]["dcgain"] > 0
                                   else "pass"},
                  advice={"gain_sign": "planted advice"})
    stages = list(analyses.REGISTRY)
    stages[2] = Stage(stages[2].note, stages[2].entries + (extra,))
    monkeypatch.setattr(analyses, "REGISTRY", tuple(stages))
    doc = review(tomllib.loads(BASE), source="t.toml")
    assert doc["analyses"]["gain_sign"] == {"dcgain": 1.0}
    (c,) = [c for c in doc["checks"] if c["id"] == "gain_sign"]
    assert c == {"id": "gain_sign", "detail": "DC gain negative?", "status": "warn",
                 "advice": "planted advice"}
    assert doc["verdict"]["status"] == "warn"
