"""Closed-loop measures of workbench.analysis.performance against hand computations, and the
chattering flag on real MPC-LP runs (workbench.app.compare)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from workbench.analysis import performance as perf

ROOT = Path(__file__).resolve().parents[1]

# a 6-step SISO run, Ts = 0.5, setpoint 1 from k = 0, y(0) = 0
Y = [0.0, 0.6, 1.2, 1.01, 0.995, 1.0]
R = [1.0] * 6
DU = [0.5, 0.3, -0.3, 0.1, -0.05, 0.0]
U = list(np.cumsum(DU))      # 0.5, 0.8, 0.5, 0.6, 0.55, 0.55


def test_each_measure_equals_the_hand_computation():
    m = perf.measures(Y, R, U, DU, 0.5, {"du": (-0.5, 0.5), "u": (-1.0, 0.8)})
    e = [-1.0, -0.4, 0.2, 0.01, -0.005, 0.0]
    assert m.iae == pytest.approx(0.5 * sum(abs(x) for x in e), rel=1e-14)
    assert m.ise == pytest.approx(0.5 * sum(x * x for x in e), rel=1e-14)
    assert m.overshoot == pytest.approx(0.2, rel=1e-12)           # (1.2 - 1) / 1
    # 2 % band of the unit step: |e| <= 0.02 from k = 3 on -> t = 1.5
    assert m.settling_step == 3 and m.settling_time == pytest.approx(1.5)
    assert m.input_tv == pytest.approx(0.5 + 0.3 + 0.3 + 0.1 + 0.05, rel=1e-14)
    # last half = last 3 steps: |0.1|, |-0.05|, 0
    assert m.tail_steps == 3
    assert m.tail_mean_abs_du == pytest.approx(0.15 / 3, rel=1e-14)
    # du at +-0.5 at k = 0; u at 0.8 at k = 1 -> 2 steps, 1.0 time units in all
    assert m.time_at_bound == perf.TimeAtBound(du=0.5, u=0.5, any=1.0)
    # after k = 3: active moves (|du| > 0.01 * 0.5) 0.1, -0.05: one reversal
    assert m.chattering.flag is False and m.chattering.reversals == (1,)


def test_undefined_values_carry_their_reason():
    m = perf.measures([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0, 0, 0], [0, 0, 0], 1.0)
    assert m.overshoot is None and "no setpoint change" in m.reasons["overshoot"]
    m = perf.measures([0.0, 0.5, 0.7], [1.0, 1.0, 1.0], [0, 0, 0], [0, 0, 0], 1.0)
    assert m.settling_time is None and "not within" in m.reasons["settling_time"]
    assert m.chattering.flag is False and "does not settle" in m.reasons["chattering"]


def test_chattering_counts_sign_reversals_after_settling():
    y = [0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    du = [1.0, 0.0, 0.2, -0.2, 0.2, -0.2, 0.2]
    m = perf.measures(y, [1.0] * 7, np.cumsum(du), du, 1.0, {"du": (-1.0, 1.0)})
    assert m.settling_step == 1
    assert m.chattering.reversals == (4,) and m.chattering.flag is True
    # the same moves below CHATTER_DU_RTOL of the bound are rounding, not chattering
    du_small = [1.0, 0.0] + [x * 1e-3 for x in du[2:]]
    m = perf.measures(y, [1.0] * 7, np.cumsum(du_small), du_small, 1.0, {"du": (-1.0, 1.0)})
    assert m.chattering.flag is False


def test_better_names_the_lower_and_the_settled():
    a = perf.measures(Y, R, U, DU, 0.5)
    b = perf.measures([0.0, 0.5, 0.7, 0.8, 0.85, 0.9], R, U, DU, 0.5)
    assert perf.better(a, b, "iae").better == "qp"
    s = perf.better(a, b, "settling_time")
    assert s.better == "qp" and "LP" in s.reason
    assert perf.better(a, a, "ise").better == "tie"
    z = perf.measures([0.0] * 3, [0.0] * 3, [0] * 3, [0] * 3, 1.0)
    o = perf.better(z, z, "overshoot")
    assert o.better is None and "no setpoint change" in o.reason


CHATTER = """
[plant]
kind = "tf"
num = [1.0]
den = [15.0, 23.0, 9.0, 1.0]
Ts = 1.0
[model]
n = 20
[controller]
P = 3
M = 3
lam = 0.0
[constraints]
du = [-0.3, 0.3]
u = [-3.0, 3.0]
[simulation]
steps = 60
setpoint = 1.0
"""


def test_chattering_mpc_lp_is_flagged_and_a_settled_one_is_not():
    """P = 3 = M, lam = 0: the MPC-LP settles y within 2e-4 while du keeps alternating at
    about half its bound (the issue's bang-bang); examples/compare.toml's LP settles."""
    from workbench.app.compare import compare, compare_file
    from workbench.app.spec import parse

    doc = compare(parse(tomllib.loads(CHATTER), "chatter.toml"))
    lp = doc["lp"]["metrics"]
    assert lp["chattering"]["flag"] is True
    du = np.asarray(doc["lp"]["du"], dtype=float)
    k = lp["settling_step"]
    assert k is not None and np.max(np.abs(np.asarray(doc["lp"]["y"])[k:] - 1.0)) <= 0.02
    tail = du[k:]
    assert np.sum(np.sign(tail[np.abs(tail) > 3e-3])[1:] != np.sign(
        tail[np.abs(tail) > 3e-3])[:-1]) >= 10            # it keeps switching
    assert lp["tail_mean_abs_du"] == pytest.approx(np.mean(np.abs(du[30:])), rel=1e-12)
    assert "LP input chatters" in doc["summary"]["tracking"]["detail"]
    calm = compare_file(str(ROOT / "examples" / "compare.toml"))
    assert calm["lp"]["metrics"]["chattering"]["flag"] is False
    assert calm["qp"]["metrics"]["chattering"]["flag"] is False
    summary = calm["summary"]["metrics"]
    assert set(summary) == set(perf.METRICS)
    assert all(m["better"] in ("qp", "lp", "tie") for m in summary.values())
    assert set(perf.DEFINITIONS) <= set(calm["definitions"])
    assert math.isclose(calm["qp"]["metrics"]["iae"], calm["qp"]["iae"], rel_tol=1e-12)


def test_a_missing_stability_verdict_shows_its_reason():
    from workbench.app.report.compare_page import _verdict_cell

    assert _verdict_cell({"verdict": "stable"}) == "stable"
    cell = _verdict_cell({"verdict": None, "status": "skipped",
                          "reason": "C(40, 4) candidate vertex selections: too many"})
    assert cell == "not decided: C(40, 4) candidate vertex selections: too many"
    cell = _verdict_cell({"verdict": None, "status": "done",
                          "realizable": {"status": "partial", "reason": "LP budget reached"}})
    assert cell == "not decided: LP budget reached"
    assert _verdict_cell({"verdict": None}).startswith("not decided: ")


def test_the_document_form_leaves_out_undefined_optional_fields():
    """base.jsonify's one rule for result dataclasses: an OMIT_NONE field that is None is
    not a key (the compare document's shape); nested results become dicts, tuples lists."""
    from workbench.base.jsonify import as_dict, to_json

    open_run = perf.measures([0.0, 0.5, 0.7], [1.0] * 3, [0] * 3, [0] * 3, 1.0)
    assert to_json(open_run.chattering) == {"flag": False, "reversals": None,
                                            "reason": open_run.chattering.reason}
    d = as_dict(perf.measures(Y, R, U, DU, 0.5))
    assert d["chattering"] == {"flag": False, "reversals": [1], "from_step": 3,
                               "steps_after_settling": 3}
    assert d["time_at_bound"] == {"du": 0.0, "u": 0.0, "any": 0.0}
    assert isinstance(d["overshoot_per_output"], list) and isinstance(d["reasons"], dict)
    a = perf.measures(Y, R, U, DU, 0.5)
    assert to_json(perf.better(a, a, "iae")) == {"qp": a.iae, "lp": a.iae, "better": "tie"}
    with pytest.raises(ValueError, match="key"):
        perf.better(a, a, "iea")
