"""Tests of workbench.app.progress and its use by workbench.app.parallel.map_tasks."""

from __future__ import annotations

import io

import pytest

from workbench.app.parallel import map_tasks
from workbench.app.progress import ENV, Progress, enabled


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def _square(x: int) -> int:
    return x * x


def test_silent_when_not_a_terminal(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    s = io.StringIO()
    with Progress(3, "run", stream=s) as p:
        p.advance()
    assert s.getvalue() == "" and not enabled(stream=s)


def test_draws_on_a_terminal_and_quiet_wins(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    s = _Tty()
    with Progress(4, "report", stream=s) as p:
        p.advance(note="ch4.table4_1")
        p.advance(3)
    text = s.getvalue()
    assert "report [" in text and "4/4" in text and "ch4.table4_1" in text and text.endswith("\n")
    q = _Tty()
    with Progress(4, "report", stream=q, quiet=True) as p:
        p.advance()
    assert q.getvalue() == ""


@pytest.mark.parametrize("value, want", [("0", False), ("1", True)])
def test_environment_forces(monkeypatch, value, want):
    monkeypatch.setenv(ENV, value)
    assert enabled(stream=io.StringIO()) is want
    assert enabled(quiet=True, stream=_Tty()) is False


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_map_tasks_advances_once_per_task(monkeypatch, executor):
    monkeypatch.setenv(ENV, "1")
    s = io.StringIO()
    p = Progress(5, "sweep", stream=s)
    assert map_tasks(_square, range(5), executor=executor, jobs=2, progress=p) == [0, 1, 4, 9, 16]
    assert p.done == 5 and "5/5" in s.getvalue()


def test_delay_keeps_short_work_silent_and_names_stages(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    s = _Tty()
    with Progress(3, "review", stream=s, delay=3600.0) as p:
        p.stage("poles")
        p.advance(note="margins")
    assert s.getvalue() == ""          # finished before the delay: nothing drawn, no newline
    s = _Tty()
    with Progress(3, "review", stream=s, delay=0.0) as p:
        p.stage("poles")
        p.advance(note="margins")
    assert "poles" in s.getvalue() and "margins" in s.getvalue() and "1/3" in s.getvalue()


def test_review_reports_every_stage(monkeypatch):
    from workbench.app.review import review
    from workbench.app.review.analyses import REVIEW_STAGES

    notes = []

    class _Bar:
        def advance(self, n=1, note=""):
            notes.append(note)

    review({"plant": {"kind": "tf", "num": [1.0], "den": [5.0, 1.0], "Ts": 1.0},
            "model": {"n": 10}, "controller": {"P": 10, "M": 2, "lam": 0.1}},
           progress=_Bar())
    assert len(notes) == REVIEW_STAGES and notes[-1] == "done"
