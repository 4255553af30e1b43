"""``workbench review PLANT.toml``: schema validation and the review dictionary."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests.documents import BASE, table41
from workbench.app.review import review, review_file
from workbench.base.errors import WorkbenchError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "PLANT.toml"
WOODBERRY = ROOT / "examples" / "woodberry.toml"


UNSTABLE = """\
[plant]
kind = "dtf"
num = [0, 0.0014, 0.0054]
den = [1, -1.94, 0.9527]

[model]
n = 20

[controller]
P = 20
M = 20
lam = 0.0
solve = "exact"
"""


def _write(tmp_path: Path, text: str, name: str = "PLANT.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _json_roundtrip(result: dict) -> dict:
    jsonify = pytest.importorskip("workbench.base.jsonify")
    return json.loads(json.dumps(jsonify.to_json(result), allow_nan=False))


@pytest.fixture(scope="module")
def example() -> dict:
    return review_file(str(EXAMPLE))


@pytest.fixture(scope="module")
def woodberry() -> dict:
    """The review of examples/woodberry.toml, once for the tests that only read it."""
    return review_file(str(WOODBERRY))


# --------------------------------------------------------------------------- the examples
def test_example_model_and_step(example):
    a = math.exp(-0.3)
    assert np.allclose(example["model"]["r"], [1 + a, -a])
    assert np.round(example["model"]["r"], 4).tolist() == [1.7408, -0.7408]
    assert example["plant"]["Ts"] == 0.3
    assert example["plant"]["step"][0] == pytest.approx(1 - a)
    assert round(example["plant"]["step"][0], 4) == 0.2592
    assert example["model"]["n"] == 8
    assert example["model"]["variant"] == "incremental"
    assert example["model"]["d"] == 0


def test_example_controller_and_poles(example):
    K = np.asarray(example["controller"]["K"])
    assert K.shape == (9,)
    assert K[0] == 0.0
    c = example["controller"]
    assert (c["P"], c["M"], c["lam"]) == (8, 1, 0.0)
    p = example["analyses"]["poles"]
    assert p["verdict"] == "stable"
    assert p["spectral_radius"] < 1
    assert len(p["exact"]) == len(p["naive"]) == 9
    cnd = example["analyses"]["conditioning"]
    assert cnd["cond"] == pytest.approx(1.0)
    assert 0 < cnd["ve"] <= 1
    assert isinstance(cnd["recommended_M"], int)
    checks = {c["id"]: c for c in example["checks"]}
    assert checks["nominal_stability"]["status"] == "pass"
    assert checks["conditioning"]["status"] == "pass"
    assert {"naive_vs_exact", "offset_free"} <= set(checks)
    for chk in example["checks"]:
        assert chk["status"] in ("pass", "warn", "fail")
        assert isinstance(chk["detail"], str) and chk["detail"]


def test_example_json_has_the_contract_keys(example):
    doc = _json_roundtrip(example)
    assert doc["plant"]["Ts"] == 0.3 and isinstance(doc["plant"]["step"], list)
    for key in ("n", "variant", "r"):
        assert key in doc["model"]
    for key in ("P", "M", "lam", "K"):
        assert key in doc["controller"]
    for key in ("cond", "ve", "recommended_M"):
        assert key in doc["analyses"]["conditioning"]
    poles = doc["analyses"]["poles"]
    for key in ("exact", "naive", "spectral_radius", "verdict"):
        assert key in poles
    assert set(poles["exact"][0]) == {"re", "im"}
    assert all(set(c) >= {"id", "status", "detail"} for c in doc["checks"])


def test_example_constraints_echoed_not_enforced(example):
    c = example["analyses"]["constraints"]
    assert c["du"] == {"form": "pair", "lo": -0.5, "hi": 0.5}
    assert c["enforced"] is False and "analyses.constrained" in c["note"]


def test_woodberry_mimo(woodberry):
    res = woodberry
    assert (res["plant"]["ny"], res["plant"]["nu"]) == (2, 2)
    assert res["model"]["d"] == [0, 1]
    assert np.asarray(res["plant"]["step"]).shape[1:] == (2, 2)
    assert len(res["model"]["r"]) == 2
    K = np.asarray(res["controller"]["K"])
    assert K.shape == (2, res["model"]["nx"])
    assert res["analyses"]["poles"]["verdict"] == "stable"
    sim = res["analyses"]["simulation"]
    assert np.asarray(sim["y"]).shape == (80, 2)
    assert np.max(np.abs(sim["final_error"])) < 1e-3
    _json_roundtrip(res)


# --------------------------------------------------------------------------- findings
def test_unstable_design_is_a_finding(tmp_path):
    res = review_file(str(_write(tmp_path, UNSTABLE)))
    assert res["analyses"]["poles"]["verdict"] == "unstable"
    assert res["analyses"]["poles"]["spectral_radius"] > 1
    chk = next(c for c in res["checks"] if c["id"] == "nominal_stability")
    assert chk["status"] == "fail"
    _json_roundtrip(res)


def test_unstable_design_simulation_does_not_raise(tmp_path):
    text = UNSTABLE + "\n[simulation]\nsteps = 40\n"
    res = review_file(str(_write(tmp_path, text)))
    checks = {c["id"]: c for c in res["checks"]}
    # Table 4.1's M = P = 20 at lam = 0: sigma_min / sigma_max = 1.3e-15 is below the
    # stated rank rule max(size) * eps = 4.4e-15, so the exact design is rank deficient
    # in double precision: design_rank fails and the run (|z| = 3.86 per step) is not shown
    assert checks["design_rank"]["status"] == "fail"
    assert checks["offset_free"]["status"] == "skipped"
    assert res["verdict"]["status"] == "fail"
    _json_roundtrip(res)


def test_simulation_lengths_and_offset(tmp_path):
    text = BASE + "\n[simulation]\nsteps = 40\nsetpoint = 2.0\n"
    sim = review_file(str(_write(tmp_path, text)))["analyses"]["simulation"]
    for key in ("t", "y", "u", "du"):
        assert len(sim[key]) == 40
    assert sim["steps"] == 40
    assert abs(sim["final_error"]) < 1e-5
    assert sim["iae"] > 0


def test_mismatch_and_disturbance_simulation(tmp_path):
    text = (BASE + "\n[mismatch]\ngain = 0.2\ndelay = 1\n"
            "\n[simulation]\nsteps = 120\nsetpoint = 1.0\ndisturbance = [0.0, 0.0, 0.5]\n")
    res = review_file(str(_write(tmp_path, text)))
    assert res["analyses"]["mismatch"]["gain"] == 0.2
    assert res["analyses"]["simulation"]["mismatch"] == {"gain": 0.2, "delay": 1}
    chk = next(c for c in res["checks"] if c["id"] == "offset_free")
    assert chk["status"] == "pass"  # the DMC observer removes offset under gain mismatch


def test_slow_poles_complex_and_dmc(tmp_path):
    text = BASE.replace("n = 8", 'n = 8\nslow = [0.7, [0.5, 0.2], [0.5, -0.2]]')
    res = review_file(str(_write(tmp_path, text)))
    assert len(res["model"]["r"]) == 4
    assert sorted(np.round(np.abs(res["model"]["slow_poles"]), 6)) == sorted(
        np.round([0.7, abs(0.5 + 0.2j), abs(0.5 + 0.2j)], 6))
    text = BASE.replace("n = 8", 'n = 8\nslow = "dmc"')
    res = review_file(str(_write(tmp_path, text)))
    assert np.allclose(res["model"]["r"], [1.0])


def test_dead_time_auto_shift(tmp_path):
    text = BASE.replace('Ts = 0.3', 'Ts = 0.3\ndelay = 0.75')
    res = review_file(str(_write(tmp_path, text)))
    assert res["model"]["d"] == 2  # S_1 = S_2 = 0, S_3 > 0
    assert res["plant"]["step"][0] == 0.0
    assert res["analyses"]["poles"]["verdict"] == "stable"


def test_review_of_a_dict():
    import tomllib

    res = review(tomllib.loads(BASE))
    assert res["controller"]["M"] == 1


# --------------------------------------------------------------------------- bad input
BAD = [
    ("missing_plant", "[model]\nn = 8\n[controller]\nP = 8\nM = 1\n", "[plant]"),
    ("kind_foo", BASE.replace('kind = "tf"', 'kind = "foo"'), "[plant].kind"),
    ("den_string", BASE.replace("den = [1.0, 1.0]", 'den = "abc"'), "[plant].den"),
    ("Ts_negative", BASE.replace("Ts = 0.3", "Ts = -1"), "[plant].Ts"),
    ("unknown_key", BASE.replace("M = 1", "M = 1\nPP = 3"), "[controller].PP"),
    ("M_gt_P", BASE.replace("M = 1", "M = 9"), "[controller].M"),
    ("n_zero", BASE.replace("n = 8", "n = 0"), "[model].n"),
    ("observer_unknown", BASE + '\n[observer]\nkind = "luenberger"\n', "[observer].kind"),
    ("observer_beta_missing", BASE + '\n[observer]\nkind = "beta"\n', "[observer].beta"),
    ("observer_wrong_key", BASE + '\n[observer]\nkind = "dmc"\nN_FB = 3\n', "[observer].N_FB"),
    ("du_lo_gt_hi", BASE + "\n[constraints]\ndu = [1, -1]\n", "[constraints].du"),
    ("unknown_table", BASE + "\n[simulaton]\nsteps = 3\n", "[simulaton]"),
    ("missing_num", BASE.replace("num = [1.0]\n", ""), "[plant].num"),
    ("missing_Ts", BASE.replace("Ts = 0.3\n", ""), "[plant].Ts"),
    ("absolute_form", BASE.replace("n = 8", 'n = 8\nform = "absolute"'), "[model].form"),
    ("slow_not_conjugate", BASE.replace("n = 8", "n = 8\nslow = [[0.5, 0.2]]"), "[model].slow"),
    ("n_float", BASE.replace("n = 8", "n = 8.0"), "[model].n"),
    ("improper_tf", BASE.replace("num = [1.0]", "num = [1.0, 2.0, 3.0]"), "[plant].num"),
    ("feedthrough", BASE.replace("num = [1.0]", "num = [1.0, 0.0]"), "[plant]"),
    ("rcond_exact", BASE.replace("M = 1", "M = 1\nrcond = 1e-6"), "[controller].rcond"),
    ("gamma_s_no_ss", BASE.replace("M = 1", "M = 1\ngamma_s = 1.0"), "[controller].gamma_s"),
    ("lam_negative", BASE.replace("M = 1", "M = 1\nlam = -1"), "[controller].lam"),
    ("lam_wrong_length", BASE.replace("M = 1", "M = 1\nlam = [1, 2, 3]"), "[controller].lam"),
    ("steps_zero", BASE + "\n[simulation]\nsteps = 0\n", "[simulation].steps"),
    ("setpoint_str", BASE + '\n[simulation]\nsetpoint = "x"\n', "[simulation].setpoint"),
    ("mismatch_delay", BASE + "\n[mismatch]\ndelay = 0.5\n", "[mismatch].delay"),
    ("observer_unknown", BASE + '\n[observer]\nkind = "magic"\n', "[observer].kind"),
    ("plant_not_table", "plant = 3\n[model]\nn = 8\n[controller]\nP = 8\nM = 1\n",
     "[plant]"),
    ("u_per_step_bad", BASE + "\n[constraints]\nu = [[0, 1], [2, 1]]\n", "[constraints].u[1]"),
    ("dtf_delay_float", UNSTABLE.replace("den = [1, -1.94, 0.9527]",
                                         "den = [1, -1.94, 0.9527]\ndelay = 1.5"),
     "[plant].delay"),
]


@pytest.mark.parametrize("name,text,field", BAD, ids=[b[0] for b in BAD])
def test_bad_input_names_file_and_field(tmp_path, name, text, field):
    path = _write(tmp_path, text, f"{name}.toml")
    with pytest.raises(WorkbenchError) as info:
        review_file(str(path))
    msg = str(info.value)
    assert msg.startswith(f"{path}: ")
    assert field in msg
    assert "\n" not in msg


@pytest.mark.parametrize("table,radius", [
    ('kind = "dmc"', math.exp(-0.3)), ('kind = "deadbeat"', 0.0),
    ('kind = "beta"\nbeta = 0.5', 0.5 * math.exp(-0.3)),
    ('kind = "kalman"', None), ('kind = "nfb"\nN_FB = 3', None),
    ('kind = "lee_morari"\nf = 0.5', None), ('kind = "none"', 1.0),
])
def test_every_observer_kind_is_reviewed(tmp_path, table, radius):
    """[observer] -> analyses.observer: the gain and its exact poles (eq. 5.20); the
    simulation runs with that observer. DMC keeps the open-loop pole (Lemma 5.1),
    deadbeat has radius 0, the beta observer (1 - beta) times the slow pole."""
    text = BASE + f"\n[observer]\n{table}\n\n[simulation]\nsteps = 40\n"
    result = _json_roundtrip(review_file(str(_write(tmp_path, text))))
    obs = result["analyses"]["observer"]
    assert len(obs["K"]) == 9
    if radius is not None:
        assert obs["spectral_radius"] == pytest.approx(radius, abs=1e-9)
    assert len(result["analyses"]["simulation"]["y"]) == 40


def test_den_message_shows_the_value(tmp_path):
    path = _write(tmp_path, BASE.replace("den = [1.0, 1.0]", 'den = "abc"'))
    with pytest.raises(WorkbenchError) as info:
        review_file(str(path))
    expected = '[plant].den: expected a non-empty list of numbers, got "abc"'
    assert str(info.value) == f"{path}: {expected}"


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(WorkbenchError, match="nope.toml: no such file"):
        review_file(str(path))


def test_toml_syntax_error_names_line(tmp_path):
    path = _write(tmp_path, BASE.replace("M = 1", "M = = 1"))
    with pytest.raises(WorkbenchError) as info:
        review_file(str(path))
    msg = str(info.value)
    assert msg.startswith(f"{path}: TOML syntax error") and "line 12" in msg


# --------------------------------------------------------------------------- mimo schema
MIMO = """\
[plant]
kind = "mimo"
channel_kind = "dtf"
num = [[[0, 0.5], [0, 0.2]], [[0, 0, 0.3], [0, 0.8]]]
den = [[[1, -0.5], [1, -0.8]], [[1, -0.6], [1, -0.4]]]

[model]
n = [6, 7]
slow = "exact"

[controller]
P = [8, 8]
M = [2, 2]
lam = 0.01
"""


def test_mimo_dtf_channels():
    import tomllib

    res = review(tomllib.loads(MIMO))
    assert res["model"]["n"] == [6, 7]
    assert res["model"]["d"] == [0, 0]
    assert res["controller"]["P"] == [8, 8]
    assert np.asarray(res["controller"]["K"]).shape == (2, 15)


@pytest.mark.parametrize("edit,field", [
    (("den = [[[1, -0.5], [1, -0.8]], [[1, -0.6], [1, -0.4]]]", "den = [[[1, -0.5]]]"),
     "[plant].den"),
    (("n = [6, 7]", "n = [6, 7, 8]"), "[model].n"),
    (("num = [[[0, 0.5], [0, 0.2]]", "num = [[[0, 0.5], \"x\"]"), "[plant].num[0][1]"),
    (('slow = "exact"', "slow = [0.5, 0.6]"), "[model].slow"),
    (("lam = 0.01", "lam = 0.01\n[simulation]\nsetpoint = [1, 2, 3]"),
     "[simulation].setpoint"),
])
def test_mimo_bad_input(edit, field):
    import tomllib

    with pytest.raises(WorkbenchError) as info:
        review(tomllib.loads(MIMO.replace(*edit)), source="m.toml")
    assert f"m.toml: {field}" in str(info.value)


def test_example_controllability(example):
    """analyses.controllability: the exact first-order model has a 2-dimensional
    controllable part (the slow pole e^-0.3 and the integrator of Delta), the rest of
    the 9 prediction states are nilpotent and uncontrollable; observability is eq. 2.17."""
    c = _json_roundtrip(example)["analyses"]["controllability"]
    assert c["controllable_dim"] == 2 and c["nx"] == 9
    poles = sorted(p["re"] for p in c["controllable_poles"])
    assert poles == pytest.approx([math.exp(-0.3), 1.0], abs=1e-9)
    assert c["observability_identity"] is True


FIT = """\
[plant]
kind = "tf"
num = [1.0]
den = [1.0, 1.2, 1.2, 0.2]
Ts = 0.2

[model]
n = 30
slow = {fit = 1, method = "oe", N = 120}

[controller]
P = 10
M = 1
"""


def test_fitted_slow_model_reports_A2_and_residual(tmp_path):
    """Sec. 2.6: slow = {fit = 1} fits A2 to S_31..S_120 and the model uses it."""
    result = _json_roundtrip(review_file(str(_write(tmp_path, FIT))))
    fit = result["model"]["fit"]
    assert fit["n"] == 30 and fit["N"] == 120 and fit["order"] == 1
    a = fit["a"][0]
    assert 0.95 < a < 0.97  # close to the slow mode e^{-0.2*0.2} = 0.9608
    assert result["model"]["r"] == pytest.approx([1 + a, -a])
    assert fit["residual_rms"] >= 0


def test_step_data_plant_with_fitted_slow_model(tmp_path):
    """kind = "step": measured data; with slow = 1 the fit uses all of them."""
    S = [1 - math.exp(-0.3 * k) for k in range(1, 41)]
    text = (f"[plant]\nkind = \"step\"\nS = {S}\nTs = 0.3\n\n[model]\nn = 8\nslow = 1\n\n"
            "[controller]\nP = 8\nM = 1\n")
    result = _json_roundtrip(review_file(str(_write(tmp_path, text))))
    assert result["model"]["fit"]["N"] == 40
    assert result["model"]["fit"]["a"][0] == pytest.approx(math.exp(-0.3), abs=1e-9)
    assert result["analyses"]["poles"]["verdict"] == "stable"


@pytest.mark.parametrize("slow,field", [("{fit = 0}", "slow.fit"),
                                         ('{fit = 1, method = "x"}', "slow.method"),
                                         ("{fit = 1, M = 3}", "slow")])
def test_bad_fit_spec_names_the_field(tmp_path, slow, field):
    path = _write(tmp_path, FIT.replace('{fit = 1, method = "oe", N = 120}', slow))
    with pytest.raises(WorkbenchError, match=rf"\[model\]\.{field}"):
        review_file(str(path))


def test_step_data_needs_a_slow_choice(tmp_path):
    text = ('[plant]\nkind = "step"\nS = [0.5, 0.8, 1.0]\n[model]\nn = 1\n'
            "[controller]\nP = 1\nM = 1\n")
    with pytest.raises(WorkbenchError, match=r"\[model\]\.slow"):
        review_file(str(_write(tmp_path, text)))


FEEDFORWARD = """\
[plant]
kind = "tf"
num = [1.0]
den = [15.0, 23.0, 9.0, 1.0]
Ts = 1.0

[model]
n = 10

[controller]
P = 9
M = 2

[feedforward]
num = [1.0]
den = [10.0, 1.0]
N_FF = 2
gamma = 0.001
"""


def test_feedforward_table_reports_the_compensators(tmp_path):
    """Sec. 5.3.2 through review: K_FF (N_FF = 2, gamma = 0.001) and eq. 5.13's solutions."""
    result = _json_roundtrip(review_file(str(_write(tmp_path, FEEDFORWARD))))
    ff = result["analyses"]["feedforward"]
    assert ff["dynamic"]["K_FF"] == pytest.approx([0.2161, 0.1427], abs=5e-5)
    assert ff["steady"]["basic"] == pytest.approx([1.8170, 0.0], abs=5e-5)
    mn = np.asarray(ff["steady"]["min_norm"])
    assert np.linalg.norm(mn) < np.linalg.norm(ff["steady"]["basic"])


def test_feedforward_table_rejects_unknown_keys(tmp_path):
    path = _write(tmp_path, FEEDFORWARD + "NFF = 3\n")
    with pytest.raises(WorkbenchError, match=r"\[feedforward\]\.NFF"):
        review_file(str(path))


def test_example_robustness(example):
    """analyses.robustness (ch. 6): exact gain margins (the loop of eq. 6.1 with the DMC
    observer), an integer delay margin, and the minimum perturbation bound per mismatch
    type; the gain bound of Cor. 6.1 is far above the general one (sec. 6.3)."""
    r = _json_roundtrip(example)["analyses"]["robustness"]
    assert r["observer"] == "dmc" and r["nominal"]["verdict"] == "stable"
    assert r["gain_margin_up"] > 1.0 and r["gain_margin_down"] == pytest.approx(-1.0)
    assert isinstance(r["delay_margin"], int) and r["delay_margin"] >= 1
    bounds = r["perturbation"]["bounds"]
    assert bounds["gain"]["min"] > 10 * bounds["general"]["min"] > 0


def test_robustness_for_mimo_gives_every_channel_a_margin_line(woodberry):
    """Per-input, simultaneous and common-delay margins (values: test_margins_deadtime_mimo)."""
    doc = woodberry
    r = doc["analyses"]["robustness"]
    assert r["status"] == "done" and len(r["channels"]) == 2
    checks = {c["id"]: c for c in doc["checks"]}
    gain = checks["robust_gain"]["detail"]
    assert "u1 (" in gain and "u2 (" in gain and "all inputs together (" in gain
    assert checks["robust_delay"]["status"] in ("pass", "warn")
    assert "common extra delay" in checks["robust_delay"]["detail"]


# --------------------------------------------------------------------------- chapter 7
COMPARE = ROOT / "examples" / "compare.toml"


def test_example_constrained_and_lp_analyses(example):
    """examples/PLANT.toml (M = 1, du/u/y bounds): du- or u-active sets remove the feedback."""
    con = example["analyses"]["constrained"]
    assert con["status"] == "done"
    assert con["equations"] == 1 + 1 + 8 and con["max_rows"] == 1
    assert con["full_rank_two_sided"] == 10 and con["full_rank_one_sided"] == 20
    # du active (M = 1): the move is fixed, no feedback, u ramps -> a pole at 1 (marginal);
    # u active: u held, the stable plant pole e^-0.3 remains; y rows: stable laws
    assert con["counts"] == {"stable": 9, "marginal": 1, "unstable": 0}
    real = con["realizable"]
    assert real["status"] == "done" and real["space"] == "controllable"
    assert real["realizable"] <= real["checked"] == 20
    lp = example["analyses"]["lp"]
    for key in ("selections", "stable", "marginal", "unstable", "max_rho", "worst",
                "unconstrained_rho", "kind"):
        assert key in lp
    assert lp["selections"] == 8 and lp["kind"] == "output"
    checks = {c["id"]: c for c in example["checks"]}
    # the marginal du/u sets warn; the switched loop's checked certificate is reported
    # beside them (workbench.analysis.certificate) but does not set the status
    cert = con["graph"]["certificate"]
    assert cert["verdict"].startswith("certified") and cert["check"]["accepted"]
    assert checks["constrained_stability"]["status"] == "warn"
    assert "does not set this check's status" in checks["constrained_stability"]["detail"]
    n_marg = con["graph"]["counts"]["marginal"]
    assert n_marg > 0 and f"{n_marg} marginal" in checks["constrained_stability"]["detail"]
    assert checks["lp_stability"]["status"] == "pass"
    _json_roundtrip(example)


def test_constrained_stability_passes_when_every_realizable_set_is_stable(tmp_path):
    res = review_file(str(_write(tmp_path, BASE + "\n[constraints]\ny = [-1.5, 1.5]\n")))
    con = res["analyses"]["constrained"]
    assert con["verdict"] == "stable"
    assert con["realizable"]["counts"]["marginal"] == con["realizable"]["counts"]["unstable"] == 0
    checks = {c["id"]: c for c in res["checks"]}
    assert checks["constrained_stability"]["status"] == "pass"
    assert checks["lp_stability"]["status"] == "pass"


def test_constrained_review_uses_the_compare_summary():
    """analyses.constrained of review and summary.qp.constrained of compare: one implementation."""
    from workbench.app.compare import compare_file

    rev = _json_roundtrip(review_file(str(COMPARE)))
    cmp = _json_roundtrip(compare_file(str(COMPARE)))
    a, b = rev["analyses"]["constrained"], cmp["summary"]["qp"]["constrained"]
    for key in ("counts", "counts_one_sided", "full_rank_one_sided", "verdict", "worst"):
        assert a[key] == b[key], key
    assert a["realizable"]["counts"] == b["realizable"]["counts"]
    assert rev["analyses"]["lp"]["worst"] == cmp["summary"]["lp"]["worst"]
    checks = {c["id"]: c for c in rev["checks"]}
    # sec. 7.3.1: some realizable structures are unstable (e.g. three y rows active)
    assert a["realizable"]["counts"]["unstable"] > 0
    assert checks["constrained_stability"]["status"] == "warn"
    assert "unstable" in checks["constrained_stability"]["detail"]
    assert checks["lp_stability"]["status"] == "warn"


def test_no_constrained_analysis_without_constraints_or_lp(tmp_path):
    res = review_file(str(_write(tmp_path, BASE)))
    assert "constrained" not in res["analyses"] and "lp" not in res["analyses"]
    ids = {c["id"] for c in res["checks"]}
    assert not ids & {"constrained_stability", "lp_stability"}
    res = review_file(str(_write(tmp_path, BASE + "\n[lp]\npsi = 2.0\n", "lp.toml")))
    assert "constrained" not in res["analyses"] and res["analyses"]["lp"]["status"] == "done"


def test_mimo_constrained_review_explores_the_regions_within_a_work_budget(monkeypatch):
    """Wood & Berry with y bounds over P = 20: the enumeration is skipped (its cost), the
    graph exploration (more than 20000 regions) stops at its LP budget (counted in work,
    lowered here to keep the test short) with unstable regions found and says what it
    explored."""
    import tomllib

    from workbench.analysis import regions

    LP_BUDGET = 1500
    monkeypatch.setattr(regions, "LP_BUDGET", LP_BUDGET)
    data = tomllib.loads(WOODBERRY.read_text())
    data["constraints"] = {"u": [-0.2, 0.2], "y": [-1.2, 1.2]}
    res = review(data, source="woodberry.toml")
    con = res["analyses"]["constrained"]
    assert con["status"] == "skipped" and "exceeds" in con["reason"]
    g = con["graph"]
    assert g["status"] == "partial" and g["tested"] == LP_BUDGET
    assert g["counts"]["unstable"] > 0
    checks = {c["id"]: c for c in res["checks"]}
    assert checks["constrained_stability"]["status"] == "warn"
    detail = checks["constrained_stability"]["detail"]
    assert "partial" in detail and "LP budget" in detail and "unstable" in detail


BAD_CH7 = [
    ("per_step_length", BASE + "\n[constraints]\ny = [[0, 1], [0, 2]]\n", "[constraints].y"),
    ("qp_unknown", BASE + "\n[qp]\nsolver = \"daqp\"\n", "[qp].solver"),
    ("lp_psi_negative", BASE + "\n[lp]\npsi = -1\n", "[lp].psi"),
    ("lp_psi_length", BASE + "\n[lp]\npsi = [1, 2]\n", "[lp].psi"),
]


@pytest.mark.parametrize("name,text,field", BAD_CH7, ids=[b[0] for b in BAD_CH7])
def test_bad_ch7_input_names_file_and_field(tmp_path, name, text, field):
    path = _write(tmp_path, text, f"{name}.toml")
    with pytest.raises(WorkbenchError) as info:
        review_file(str(path))
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and field in msg and "\n" not in msg


# ------------------------------------------------------------------ checklist additions
def _checks(result: dict) -> dict:
    return {c["id"]: c for c in result["checks"]}


def test_checklist_covers_hessian_observer_and_margins(tmp_path):
    res = review_file(str(_write(tmp_path, BASE)))
    ch = _checks(res)
    for cid in ("nominal_stability", "internal_stability", "qp_hessian", "observer_stability",
                "robust_gain",
                "robust_delay"):
        assert cid in ch, cid
    assert res["analyses"]["qp_hessian"]["positive_definite"] is True
    assert ch["qp_hessian"]["status"] == "pass"
    # every non-pass check says what to do
    for c in res["checks"]:
        assert (c["status"] == "pass") != bool(c.get("advice")), c


def test_semidefinite_hessian_warns_with_advice(tmp_path):
    """A dead time the model ignores (delay = "none") leaves all-zero columns in A:
    with lam = 0 the QP Hessian A^T A is only semidefinite."""
    text = """\
[plant]
kind = "dtf"
num = [0, 0, 0, 0, 0.5]
den = [1, -0.5]

[model]
n = 6
delay = "none"

[controller]
P = 4
M = 3
lam = 0.0
solve = "pinv"
"""
    res = review_file(str(_write(tmp_path, text)))
    h = res["analyses"]["qp_hessian"]
    assert h["positive_definite"] is False and h["plugin"] == "qpoases"
    c = _checks(res)["qp_hessian"]
    assert c["status"] == "warn" and "lam" in c["advice"]


def test_constraints_run_the_constrained_loops(tmp_path):
    text = BASE + """
[constraints]
du = [-0.3, 0.3]
u = [-2.0, 2.0]
y = [-1.5, 1.5]

[simulation]
steps = 30
setpoint = 1.0

[mismatch]
gain = 0.8
"""
    res = review_file(str(_write(tmp_path, text)))
    sim = res["analyses"]["constrained_simulation"]
    assert set(sim) >= {"qp", "lp", "t", "bounds"}
    assert len(sim["qp"]["y"]) == 30
    assert np.max(np.abs(np.diff(np.r_[0.0, sim["qp"]["u"]]))) <= 0.3 + 1e-9   # du bound held
    ch = _checks(res)
    assert {"constrained_stability", "constrained_simulation", "lp_stability",
            "softening_sufficient"} <= set(ch)
    sf = res["analyses"]["softening"]
    assert sf["status"] == "done" and sum(sf["combinations"].values()) == 2**8 - 1


TABLE41 = table41(1)
"""The Table 4.1 process with the slow controller of sec. 8.4 (P = 20, M = 1)."""


def test_fractional_table_gives_radius_curve_and_alpha_max(tmp_path):
    """[fractional] (ch. 8): exact radius along alpha, exact alpha_max and Lemma 8.2's."""
    text = TABLE41 + """
[fractional]
M0 = 1
M1 = 2
alphas = 11
"""
    res = review_file(str(_write(tmp_path, text)))
    fr = res["analyses"]["fractional"]
    rho = np.asarray(fr["spectral_radius"], dtype=float)
    assert rho.shape == (11,) and np.all(rho < 1)
    # the ends are the two integer-horizon designs (Table 4.1: M = 1 pole 0.928+0.0973j)
    assert rho[0] == pytest.approx(abs(0.928 + 0.0973j), abs=1e-3)
    assert fr["alpha_max_exact"] >= 1.0 and fr["alpha_max_formula"] is None
    c = _checks(res)["fractional_stability"]
    assert c["status"] == "pass" and "no bound" in c["detail"]


def test_fractional_with_constraints_runs_the_usl_algorithm(tmp_path):
    """[fractional] + [constraints]: the USL algorithm of sec. 8.4 in closed loop."""
    text = TABLE41 + """
[fractional]
M0 = 1
M1 = 3

[constraints]
u = [-5.0, 5.0]
y = [-3.0, 3.0]

[simulation]
steps = 120
setpoint = 2.0
"""
    res = review_file(str(_write(tmp_path, text)))
    u = res["analyses"]["usl"]
    assert u["status"] == "done" and len(u["alpha"]) == 120
    assert np.max(np.abs(u["u"])) <= 5.0 + 1e-6          # the USL keeps |u| <= 5
    assert 0.0 <= u["alpha_min"] < 1.0                   # the fast controller was limited
    assert _checks(res)["usl_feasible"]["status"] == "pass"


def test_fractional_eta_runs_dynamic_tuning(tmp_path):
    """[fractional].eta (sec. 8.5.1): eq. 8.8 on line, the gain change half-way."""
    text = TABLE41 + """
[fractional]
M0 = 1
M1 = 2
eta = 0.2

[mismatch]
gain = 2.0

[simulation]
steps = 200
setpoint = 1.0
"""
    res = review_file(str(_write(tmp_path, text)))
    dt = res["analyses"]["dynamic_tuning"]
    a = np.asarray(dt["alpha"], dtype=float)
    assert dt["status"] == "done" and a.shape == (200,) and dt["gain_change_at"] == 100
    assert np.all((a >= 0) & (a <= 1))
    assert np.mean(a[:100]) > dt["alpha_mean_after_change"]   # the residual lowers alpha
    assert "dynamic_tuning" in _checks(res)
    with pytest.raises(WorkbenchError, match=r"\[fractional\]\.window"):
        review_file(str(_write(tmp_path, TABLE41 + "\n[fractional]\nwindow = 3\n", "w.toml")))
