"""``workbench compare``: MPC-QP vs MPC-LP on a PLANT.toml (workbench.app.compare)."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from workbench.analysis import constrained as cs
from workbench.analysis import regions as rg
from workbench.analysis.constrained import constraint_set
from workbench.app.build import build_controller, build_model, build_mpc_spec, build_problems
from workbench.app.compare import compare, compare_file, strip_private
from workbench.app.spec import parse
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import as_dict, to_json
from workbench.loop.plant import Mismatch
from workbench.problems import CvxProblem
from workbench.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "compare.toml"
WOODBERRY = ROOT / "examples" / "woodberry.toml"
STEPS = 60
BOUNDS = {"du": (-0.5, 0.5), "u": (-2.0, 2.0), "y": (-1.5, 1.5)}
#: The stated mismatch of the violation test: the true plant has twice the model's gain.
GAIN_MISMATCH = 1.0


def _doc(edit=None) -> dict:
    data = tomllib.loads(EXAMPLE.read_text())
    if edit:
        edit(data)
    return data


def _json(result: dict) -> dict:
    return json.loads(json.dumps(to_json(result), allow_nan=False))


@pytest.fixture(scope="module")
def nominal() -> dict:
    return _json(compare_file(str(EXAMPLE)))


@pytest.fixture(scope="module")
def mismatched() -> dict:
    data = _doc(lambda d: d.__setitem__("mismatch", {"gain": GAIN_MISMATCH}))
    return _json(compare(parse(data, "mismatch.toml")))


# --------------------------------------------------------------------------- contract
def test_json_keys_and_shapes(nominal):
    for name in ("qp", "lp"):
        c = nominal[name]
        for key in ("y", "u", "du", "solve_time_s", "status"):
            assert isinstance(c[key], list) and len(c[key]) == STEPS, (name, key)
        assert all(isinstance(v, float) for v in c["y"] + c["u"] + c["du"])
        assert all(s in ("optimal", "softened", "infeasible", "failed") for s in c["status"])
        assert all(isinstance(v, float) and v > 0 for v in c["solve_time_s"])
        assert isinstance(c["iae"], float) and isinstance(c["max_violation"], float)
        assert c["solve_time"]["method"].startswith("per-step")
        assert len(c["solve_time"]["solve_p_s"]) == STEPS
        inner, outer = np.array(c["solve_time_s"]), np.array(c["solve_time"]["solve_p_s"])
        assert np.all(inner <= outer)  # the conic solve is part of each solve_p call
    s = nominal["summary"]
    assert {"qp", "lp", "tracking"} <= set(s)
    assert s["qp"]["unconstrained"]["verdict"] in ("stable", "marginal", "unstable")
    for key in ("selections", "stable", "marginal", "unstable", "max_rho", "worst",
                "unconstrained_rho", "kind"):
        assert key in s["lp"]
    assert s["tracking"]["better"] in ("qp", "lp", "tie")
    assert nominal["qp"]["plugin"] == "daqp" and nominal["lp"]["plugin"] == "highs"
    assert "iae" in nominal["definitions"] and "max_violation" in nominal["definitions"]


def test_compiled_and_timed_runs_agree(nominal):
    """The timed Python loop runs the same equations as the compiled trajectories."""
    for name in ("qp", "lp"):
        d = nominal[name]["python_vs_compiled"]
        assert d["u"] < 1e-9 and d["y"] < 1e-9 and d["status_equal"]


def test_iae_definition(nominal, tmp_path):
    for name in ("qp", "lp"):
        y = np.array(nominal[name]["y"])
        assert nominal[name]["iae"] == pytest.approx(np.sum(np.abs(y - 1.0)) * 1.0, rel=1e-12)
    # Ts enters: the 1/(s+1), Ts = 0.3 example
    res = _json(compare_file(str(ROOT / "examples" / "PLANT.toml")))
    y = np.array(res["qp"]["y"])
    assert res["qp"]["iae"] == pytest.approx(0.3 * np.sum(np.abs(y - 1.0)), rel=1e-12)


def test_tracking_verdict_follows_iae(nominal):
    tr = nominal["summary"]["tracking"]
    a, b = nominal["qp"]["iae"], nominal["lp"]["iae"]
    assert tr["better"] == ("qp" if a < b else "lp")


# --------------------------------------------------------------------------- constraints
def test_hard_constraints_hold_and_bite_in_the_nominal_run(nominal):
    for name in ("qp", "lp"):
        c = nominal[name]
        u, du, y = (np.array(c[k]) for k in ("u", "du", "y"))
        assert c["max_violation"] == 0.0
        assert set(c["status"]) == {"optimal"}
        assert np.max(u) <= 2.0 + 1e-9 and np.max(np.abs(du)) <= 0.5 + 1e-9
        assert np.max(np.abs(y)) <= 1.5
        # the bounds are reached (an unconstrained design moves by ~70 here)
        assert np.max(u) == pytest.approx(2.0, abs=1e-9)
        assert np.max(np.abs(du)) == pytest.approx(0.5, abs=1e-9)
        assert c["active"]["counts"].get("u[0]<=max", 0) >= 1


def test_mismatch_makes_the_true_output_exceed_its_bound(mismatched):
    """Delta k = 1: the QP keeps its *predictions* inside |y| <= 1.5, the true y is not."""
    for name in ("qp", "lp"):
        c = mismatched[name]
        y = np.array(c["y"])
        excess = float(np.max(y) - 1.5)
        assert excess > 1e-3
        assert c["max_violation"] == pytest.approx(excess, rel=1e-12)
        assert c["violation"]["worst"] == "y"
        assert c["violation"]["step"] == int(np.argmax(y))
        # the applied moves still respect their hard bounds
        assert c["violation"]["du"] == 0.0 and c["violation"]["u"] == 0.0
    assert mismatched["summary"]["max_violation"]["qp"] > 0


def test_infeasible_steps_are_statuses_not_errors(mismatched):
    st = mismatched["qp"]["status"]
    assert "infeasible" in st  # the measured overshoot makes the hard y rows infeasible
    k = st.index("infeasible")
    assert mismatched["qp"]["du"][k] == 0.0  # input held
    assert all(math.isfinite(v) for v in mismatched["qp"]["y"])


# --------------------------------------------------------------------------- cross-check
@pytest.mark.parametrize("gain", [0.0, GAIN_MISMATCH])
def test_trajectories_agree_with_a_cvxpy_clarabel_loop(gain):
    """Per-step cvxpy + Clarabel solves of the same problems reproduce both trajectories."""
    data = _doc(lambda d: d.__setitem__("mismatch", {"gain": gain}))
    spec = parse(data, "x.toml")
    doc = _json(compare(spec))
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, lp = build_problems(spec, model, build_mpc_spec(spec, ctrl))
    for name, pb, tol_u in (("qp", qp, 1e-5), ("lp", lp, 1e-4)):
        ref = simulate(CvxProblem(pb), spec.plant, STEPS, mismatch=Mismatch(gain),
                       method="python")
        assert np.max(np.abs(ref.u[:, 0] - doc[name]["u"])) < tol_u, name
        assert np.max(np.abs(ref.y[:, 0] - doc[name]["y"])) < 1e-6, name
        assert list(ref.status) == doc[name]["status"], name


def test_qpoases_plugin_gives_the_same_loop(nominal):
    data = _doc(lambda d: d.__setitem__("qp", {"plugin": "qpoases"}))
    res = _json(compare(parse(data, "x.toml")))
    assert res["qp"]["plugin"] == "qpoases"
    assert np.max(np.abs(np.array(res["qp"]["u"]) - nominal["qp"]["u"])) < 1e-7


def test_lp_weights_change_the_lp_only(nominal):
    data = _doc(lambda d: d.__setitem__("lp", {"psi": [1, 1, 1, 1, 1, 1, 1, 10]}))
    res = _json(compare(parse(data, "x.toml")))
    assert res["qp"]["u"] == pytest.approx(nominal["qp"]["u"], abs=1e-12)
    assert res["settings"]["psi"] == [1, 1, 1, 1, 1, 1, 1, 10]
    assert np.max(np.abs(np.array(res["lp"]["u"]) - nominal["lp"]["u"])) > 1e-3


# --------------------------------------------------------------------------- sec. 7.3 summary
def _example_problem():
    spec = parse(_doc(), "x.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, _ = build_problems(spec, model, build_mpc_spec(spec, ctrl))
    return spec, ctrl, qp


def test_constraint_set_equals_constraint_rows():
    _, ctrl, qp = _example_problem()
    rows = constraint_set(qp)
    ref = cs.constraint_rows(ctrl, **BOUNDS)
    for f in ("G", "b0", "Bx", "Bu", "D"):
        assert np.array_equal(getattr(rows.cons, f), getattr(ref, f)), f
    assert rows.cons.labels == ref.labels and rows.cons.kinds == ref.kinds
    assert not rows.absent.any()
    # every row is the problem's row negated
    assert np.array_equal(rows.cons.G, -qp.G[rows.problem_row])


def test_per_step_bounds_are_carried_over():
    """Per-step u bounds over the horizon M = 3, one-sided y bound: rows and b follow."""
    def edit(d):
        d["constraints"] = {"u": [[-2, 2], [-1, 1], [-0.5, 0.5]], "y": [-math.inf, 1.5]}
    spec = parse(_doc(edit), "x.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, _ = build_problems(spec, model, build_mpc_spec(spec, ctrl))
    assert qp.spec.u_max.tolist() == [2, 1, 0.5]
    rows = constraint_set(qp)
    assert rows.cons.n_equations == 3 + 8
    assert rows.cons.b0[1:6:2].tolist() == [2, 1, 0.5]  # u upper rows
    y_low = [2 * e for e, k in enumerate(rows.cons.kinds) if k == "y"]
    assert rows.absent[y_low].all() and not rows.absent[[r + 1 for r in y_low]].any()
    out = cs.constrained_analysis(ctrl, qp, rows=rows, lp_budget=rg.LP_BUDGET)
    assert out.status == "done"
    assert out.realizable.with_absent_bound > 0


def test_constrained_summary_matches_a_direct_enumeration(nominal):
    """Counts of the summary equal a direct run of the library on constraint_rows."""
    _, ctrl, _ = _example_problem()
    cons = cs.constraint_rows(ctrl, **BOUNDS)
    en = cs.enumerate_active_sets(ctrl, cons)
    con = nominal["summary"]["qp"]["constrained"]
    assert con["status"] == "done"
    assert con["full_rank_one_sided"] == en.full_rank_one_sided
    assert con["counts"] == en.counts() and con["counts_one_sided"] == en.counts(one_sided=True)
    assert con["subsets_two_sided"] == 2 ** 14 - 1
    sets = [a for a, _ in cs.one_sided_sets(en)]
    regs = cs.realizable_sets(ctrl, cons, sets, space=con["realizable"]["space"],
                              setpoint="constant", box=con["realizable"]["box"])
    assert con["realizable"]["status"] == "done"
    assert con["realizable"]["realizable"] == sum(r.realizable for r in regs)
    n_unstable = sum(1 for r, (_, k) in zip(regs, cs.one_sided_sets(en), strict=True)
                     if r.realizable and en.verdicts[k] == "unstable")
    assert con["realizable"]["counts"]["unstable"] == n_unstable
    assert con["verdict"] == ("unstable" if n_unstable else con["verdict"])
    assert con["unconstrained_rho"] == pytest.approx(
        nominal["summary"]["qp"]["unconstrained"]["spectral_radius"])


def test_visited_active_sets_are_realizable(nominal):
    """Every non-degenerate active set the QP loop visited has a non-empty critical region."""
    v = nominal["summary"]["qp"]["constrained"]["visited"]
    assert v["distinct_nonempty_sets"] == nominal["qp"]["active"]["distinct_sets"] > 0
    assert v["in_enumeration"] > 0
    assert v["realizable"] == v["in_enumeration"]


def test_lp_summary_worst_selection_is_a_qp_structure(nominal):
    """A square output selection is also a full-rank QP structure with the same law."""
    lp = nominal["summary"]["lp"]
    assert lp["status"] == "done" and lp["kind"] == "output"
    assert lp["selections"] == lp["stable"] + lp["marginal"] + lp["unstable"]
    con = nominal["summary"]["qp"]["constrained"]
    if con["worst"]["equations"] == lp["worst"]:
        assert con["worst"]["rho"] == pytest.approx(lp["max_rho"], rel=1e-9)


def test_budget_and_size_limits_are_stated():
    _, ctrl, qp = _example_problem()
    out = cs.constrained_analysis(ctrl, qp, enum_cost_limit=1.0, lp_budget=rg.LP_BUDGET)
    assert out.status == "skipped" and "exceeds" in out.reason and out.verdict is None
    assert out.realizable is None and "realizable" not in as_dict(out)
    out = cs.constrained_analysis(ctrl, qp, lp_budget=100)
    assert out.realizable.status == "partial"
    assert out.realizable.checked == out.realizable.lp_budget == 100
    assert out.realizable.checked < out.full_rank_one_sided
    assert "budget of 100 critical-region LPs" in out.realizable.reason
    with pytest.raises(WorkbenchError, match="^lp_budget"):
        cs.constrained_analysis(ctrl, qp, lp_budget=2.5)


def test_lp_budget_is_work_not_time(monkeypatch):
    """The budget counts LPs: a clock that runs 1000x faster changes no count (issue 13)."""
    import time as _time

    _, ctrl, qp = _example_problem()
    a = cs.constrained_analysis(ctrl, qp, lp_budget=300)
    real = _time.perf_counter
    monkeypatch.setattr(cs.time, "perf_counter", lambda: 1000.0 * real())
    b = cs.constrained_analysis(ctrl, qp, lp_budget=300)
    for key in ("status", "checked", "realizable", "counts", "regions", "degenerate"):
        assert getattr(a.realizable, key) == getattr(b.realizable, key), key


# --------------------------------------------------------------------------- MIMO
def test_woodberry_mimo_runs_and_states_why_the_enumeration_is_skipped():
    data = tomllib.loads(WOODBERRY.read_text())
    data["constraints"] = {"du": [-0.05, 0.05], "u": [-0.2, 0.2], "y": [-1.2, 1.2]}
    res = _json(compare(parse(data, "woodberry.toml")))
    for name in ("qp", "lp"):
        assert np.array(res[name]["y"]).shape == (80, 2)
        assert np.array(res[name]["u"]).shape == (80, 2)
        assert len(res[name]["status"]) == 80 and len(res[name]["solve_time_s"]) == 80
        assert len(res[name]["iae_per_output"]) == 2
        assert np.max(np.abs(res[name]["u"])) <= 0.2 + 1e-9
        assert res[name]["max_violation"] == 0.0
    con = res["summary"]["qp"]["constrained"]
    assert con["status"] == "skipped" and "MIMO" in con["reason"]
    assert res["summary"]["lp"]["status"] == "skipped"
    assert "exceeds" in res["summary"]["lp"]["reason"]


# --------------------------------------------------------------------------- bad input
BAD = [
    ("lp_psi_length", lambda d: d.__setitem__("lp", {"psi": [1, 2, 3]}), "[lp].psi"),
    ("lp_unknown", lambda d: d.__setitem__("lp", {"weights": 1}), "[lp].weights"),
    ("qp_plugin", lambda d: d.__setitem__("qp", {"plugin": "gurobi"}), "[qp].plugin"),
    ("lp_plugin", lambda d: d.__setitem__("lp", {"plugin": "daqp"}), "[lp].plugin"),
    ("y_per_step_length", lambda d: d["constraints"].__setitem__("y", [[-1, 1]] * 3),
     "[constraints].y"),
    ("u_never_met", lambda d: d["constraints"].__setitem__("u", [math.inf, math.inf]),
     "[constraints].u"),
]


@pytest.mark.parametrize("name,edit,field", BAD, ids=[b[0] for b in BAD])
def test_bad_input_names_the_field(name, edit, field):
    with pytest.raises(WorkbenchError) as info:
        compare(parse(_doc(edit), f"{name}.toml"))
    msg = str(info.value)
    assert msg.startswith(f"{name}.toml: ") and field in msg and "\n" not in msg


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 1.0, 1e3, 1e6])
def test_violation_is_relative_to_the_bound(scale):
    """Issue 19 item 3: du = -2.0196 x the rate bound is a violation of 1.0196 of the bound in
    any units (it used to pass under an absolute 1e-9 at 1e-6 units); rounding is not."""
    from workbench.app.compare import _violation
    from workbench.base.tol import VIOLATION_RTOL as VIOLATION_TOL

    lo, hi = np.array([-0.5 * scale]), np.array([0.5 * scale])
    x = np.array([[0.1], [-1.0098], [0.3]]) * scale
    exc, rel, k = _violation(x, lo, hi)
    assert k == 1
    assert rel == pytest.approx(0.5098 / 0.5, rel=1e-12)
    assert exc == pytest.approx(0.5098 * scale, rel=1e-12)
    x = np.array([[0.5 * (1 + VIOLATION_TOL / 2)]]) * scale       # rounding: below the tol
    assert _violation(x, lo, hi)[1] <= VIOLATION_TOL
    # a channel bounded at 0 only is judged against the signal's own magnitude
    exc, rel, _ = _violation(np.array([[2.0], [-1e-3]]) * scale, np.array([0.0]),
                             np.array([np.inf]))
    assert rel == pytest.approx(1e-3 / 2.0, rel=1e-12)


# --------------------------------------------------------------------------- region graph
def test_region_graph_counts_equal_the_review(nominal):
    """compare.json's region graph (issue 16 item 2) is the review's: the same counts by
    verdict as the review's ``analyses.constrained.graph`` built from the spec on its own
    route, 631 active sets on this example (as tests/test_explicit.py), the same
    ``constrained_stability`` sentence, and the switched-loop statement shown in the page."""
    from workbench.app.build import certificate_setpoint
    from workbench.app.report.compare_page import summary_rows
    from workbench.app.review.analyses import _review_qp
    from workbench.app.review.checks import check_constrained_graph

    g = nominal["summary"]["qp"]["constrained"]["graph"]
    spec = parse(_doc(), "compare.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    rv = _json(strip_private(as_dict(rg.problem_summary(
        ctrl, _review_qp(spec, model, ctrl), certify_at=certificate_setpoint(spec, model.ny)))))
    assert g["status"] == rv["status"] == "done"
    assert g["sets"] == rv["sets"] == 631
    assert g["counts"] == rv["counts"]
    assert sum(g["counts"].values()) == g["sets"]
    assert (g["regions"], g["space"], g["box"]) == (rv["regions"], rv["space"], rv["box"])
    assert g["check"]["detail"] == check_constrained_graph(rv)["detail"]
    assert g["switched_loop"] == ("not certified: per-region verdicts only (necessary, not "
                                  "sufficient)")
    rows = {a: b for a, b, _ in summary_rows(nominal)}
    cell = next(b for a, b in rows.items() if a.startswith("critical regions explored"))
    assert cell.startswith(f"{g['regions']} regions (631 active sets): "
                           f"{g['counts']['stable']} stable")
    assert rows["switched loop (region graph)"] == g["switched_loop"]
