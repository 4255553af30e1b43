"""The review's size guard (issue 14 item 7): expensive analyses are skipped by their sizes,
said up front, the same on every machine."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.app import build
from workbench.app.review import analyses as an
from workbench.app.review import review
from workbench.app.review.text import render_review
from workbench.app.spec import parse
from workbench.base.jsonify import to_json

ROOT = Path(__file__).resolve().parents[1]


def _doc(n: int, P: int, M: int = 2, d: float = 0.0, constraints: bool = True) -> dict:
    doc = {"plant": {"kind": "tf", "num": [1.0], "den": [10.0, 1.0], "delay": d, "Ts": 1.0},
           "model": {"n": n}, "controller": {"P": P, "M": M, "lam": 0.1}}
    if constraints:
        doc["constraints"] = {"du": [-0.5, 0.5], "u": [-2.0, 2.0], "y": [-1.5, 1.5]}
    return doc


def test_a_large_accepted_input_is_told_up_front_what_is_skipped():
    # loop dimension 2 (nx + d) = 2 (91 + 0) = 182 > PERTURBATION_MAX_DIM; rows^2 (rows + nx) =
    # 208^2 x 299 over CONSTRAINED_MAX_WORK: both skipped, said before the checklist, and fast;
    # the whole loop (1 + 91 + 1 = 93 states) is under its caps: margins, poles, steady state run
    out = json.loads(json.dumps(to_json(review(_doc(90, 100))), allow_nan=False))
    guard = {g["analysis"]: g for g in out["size_guard"]}
    assert guard["perturbation_bounds"]["decision"] == "skip"
    assert guard["perturbation_bounds"]["value"] == 182
    assert guard["constrained"]["decision"] == "skip"
    assert guard["constrained"]["rows"] == 2 * (2 + 2 + 100)
    checks = {c["id"]: c for c in out["checks"]}
    for cid in ("perturbation_bounds", "constrained_stability", "constrained_simulation",
                "lp_stability", "softening_sufficient"):
        assert checks[cid]["status"] == "skipped", cid
        assert "skipped" in checks[cid]["detail"] and checks[cid]["advice"]
    assert "loop dimension 2 (nx + d) = 182 > PERTURBATION_MAX_DIM" in \
        checks["perturbation_bounds"]["detail"]
    for a in ("robustness", "whole_loop", "steady_state"):
        assert guard[a]["decision"] == "run" and guard[a]["value"] == (93 if a != "steady_state"
                                                                       else 91), a
    assert out["analyses"]["robustness"]["perturbation"]["status"] == "skipped"
    # the exact margins still run (cheap: Kalman split + rank-one pencil)
    assert checks["robust_gain"]["status"] in ("pass", "warn")
    lines = render_review(out).splitlines()
    first_check = lines.index("checks:")
    guard_lines = [ln for ln in lines[:first_check] if ln.startswith("size guard:")]
    assert len(guard_lines) == 2
    assert "PERTURBATION_MAX_DIM" in guard_lines[0] and "CONSTRAINED_MAX_WORK" in guard_lines[1]
    schema = json.loads((ROOT / "docs/schemas/review.schema.json").read_text())
    jsonschema.Draft202012Validator(schema).validate(out)


def test_a_small_input_runs_everything():
    spec = parse(_doc(8, 10), "x")
    model = build.build_model(spec)
    guard = an.size_guard(spec, model, build.build_controller(spec, model))
    assert [g["analysis"] for g in guard] == list(an.SIZE_GUARD)
    assert [g["decision"] for g in guard] == ["run"] * 5


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 120), P=st.integers(1, 400), M=st.integers(1, 3),
       d=st.integers(0, 30), lam=st.floats(0.0, 10.0), gain=st.floats(0.1, 50.0),
       tau=st.floats(0.5, 50.0), y=st.booleans())
def test_the_decision_depends_only_on_sizes(n, P, M, d, lam, gain, tau, y):
    """Same sizes, any coefficients and weights: the same decisions; and the decision is
    the closed form of the documented caps (an independent count of rows and states)."""
    M = min(M, P)
    decisions = []
    for g, t, lm in ((gain, tau, lam), (1.0, 10.0, 0.0)):
        doc = _doc(n, P, M, float(d))
        doc["plant"].update(num=[g], den=[t, 1.0])
        doc["controller"]["lam"] = lm
        if not y:
            del doc["constraints"]["y"]
        spec = parse(doc, "x")
        model = build.build_model(spec)
        guard = an.size_guard(spec, model, build.build_controller(spec, model))
        decisions.append([(x["analysis"], x["value"], x["decision"]) for x in guard])
    assert decisions[0] == decisions[1]
    # first-order plant, exact slow model: nx = n + 1 states, d = the dead time in samples
    nx = n + 1
    rows = 2 * (2 * M + (P if y else 0))
    # whole loop: the first-order plant's 1 state + its d past inputs, the model's nx
    # states on the d shift states, the held input
    loop = 1 + d + nx + d + 1

    def dec(v, cap):
        return "run" if v <= cap else "skip"

    want = [("perturbation_bounds", 2 * (nx + d), dec(2 * (nx + d), an.PERTURBATION_MAX_DIM)),
            ("robustness", loop, dec(loop, an.ROBUSTNESS_MAX_DIM)),
            ("whole_loop", loop, dec(loop, an.WHOLE_LOOP_MAX_DIM)),
            ("steady_state", nx, dec(nx, an.STEADY_STATE_MAX_DIM)),
            ("constrained", rows**2 * (rows + nx), dec(rows**2 * (rows + nx),
                                                       an.CONSTRAINED_MAX_WORK))]
    assert decisions[0] == want


def test_the_largest_accepted_siso_input_is_guarded_up_front():
    # n = P = MAX_SIZE, M = 50: everything super-cubic is skipped by its sizes (the design
    # itself is built: about 1 s); the measured review is in docs/PLANT.md
    from workbench.app.spec import MAX_SIZE

    spec = parse(_doc(MAX_SIZE, MAX_SIZE, 50), "x")
    model = build.build_model(spec)
    guard = {g["analysis"]: g for g in an.size_guard(spec, model,
                                                     build.build_controller(spec, model))}
    loop = 1 + (MAX_SIZE + 1) + 1
    assert {a: (g["value"], g["decision"]) for a, g in guard.items()} == {
        "perturbation_bounds": (2 * (MAX_SIZE + 1), "skip"),
        "robustness": (loop, "skip"), "whole_loop": (loop, "skip"),
        "steady_state": (MAX_SIZE + 1, "skip"),
        "constrained": (guard["constrained"]["value"], "skip")}
    for g in guard.values():
        assert g["cap"]["name"] in g["reason"] and g["advice"]


def _forbid(monkeypatch, module, name):
    def boom(*a, **k):
        raise AssertionError(f"{name} ran although the size guard skipped it")
    monkeypatch.setattr(module, name, boom)


def test_skipped_analyses_are_not_run_and_say_why(monkeypatch):
    # caps lowered to 0 on a small document: every guarded analysis is skipped before it
    # starts (its function is never called), with the reason and the advice in the checks
    from workbench.analysis import steady_state
    from workbench.app.review import analyses, guard, verdicts

    for cap in ("ROBUSTNESS_MAX_DIM", "WHOLE_LOOP_MAX_DIM", "STEADY_STATE_MAX_DIM"):
        monkeypatch.setattr(guard, cap, 0)
    _forbid(monkeypatch, analyses, "robustness_report")
    _forbid(monkeypatch, analyses, "steady_state_report")
    _forbid(monkeypatch, verdicts, "whole_loop")
    _forbid(monkeypatch, steady_state, "_circle")
    doc = _doc(8, 10, constraints=False)
    doc["simulation"] = {"steps": 30, "setpoint": 1.0}
    out = json.loads(json.dumps(to_json(review(doc)), allow_nan=False))
    checks = {c["id"]: c for c in out["checks"]}
    for cid, cap in (("internal_stability", "ROBUSTNESS_MAX_DIM"),
                     ("robust_gain", "ROBUSTNESS_MAX_DIM"),
                     ("robust_delay", "ROBUSTNESS_MAX_DIM"),
                     ("steady_state_gain", "STEADY_STATE_MAX_DIM")):
        assert checks[cid]["status"] == "skipped", cid
        assert f"> {cap} = 0" in checks[cid]["detail"] and checks[cid]["advice"], cid
    assert out["analyses"]["whole_loop"]["status"] == "skipped"
    assert "WHOLE_LOOP_MAX_DIM = 0" in out["analyses"]["whole_loop"]["reason"]
    assert checks["offset_free"]["status"] in ("pass", "warn")  # the simulation still runs
    lines = render_review(out).splitlines()
    guard_lines = [ln for ln in lines[:lines.index("checks:")] if ln.startswith("size guard:")]
    assert len(guard_lines) == 3
    schema = json.loads((ROOT / "docs/schemas/review.schema.json").read_text())
    jsonschema.Draft202012Validator(schema).validate(out)


def test_compare_uses_the_same_guard(monkeypatch):
    import pytest

    from workbench.app import compare as cmp
    from workbench.app.report.compare_page import render_compare_text
    from workbench.app.review import guard
    from workbench.base.errors import WorkbenchError

    doc = _doc(6, 8)
    doc["simulation"] = {"steps": 12, "setpoint": 1.0}
    monkeypatch.setattr(guard, "CONSTRAINED_MAX_WORK", 0)
    with pytest.raises(WorkbenchError, match="compare not run: .*> CONSTRAINED_MAX_WORK = 0"):
        cmp.compare(parse(doc, "x"))
    monkeypatch.setattr(guard, "CONSTRAINED_MAX_WORK", 12_000_000)
    monkeypatch.setattr(guard, "WHOLE_LOOP_MAX_DIM", 0)
    _forbid(monkeypatch, cmp, "whole_loop")
    out = json.loads(json.dumps(to_json(cmp.compare(parse(doc, "x"))), allow_nan=False))
    assert out["summary"]["whole_loop"]["status"] == "skipped"
    spec = parse(doc, "x")
    model = build.build_model(spec)
    assert out["size_guard"] == json.loads(json.dumps(to_json(
        an.size_guard(spec, model, build.build_controller(spec, model)))))
    assert render_compare_text(out).startswith("size guard: whole-loop poles")
    schema = json.loads((ROOT / "docs/schemas/compare.schema.json").read_text())
    jsonschema.Draft202012Validator(schema).validate(out)

