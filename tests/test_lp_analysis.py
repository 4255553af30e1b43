"""MPC-LP vertex analysis (workbench.analysis.lp, sec. 7.4) and claim thm7.1."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
import scipy.signal
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from studies.cases import THIRD_ORDER
from studies.claims import ch7 as claims_ch7
from studies.claims import framework as claims
from workbench import design
from workbench.analysis import constrained as cs
from workbench.analysis import lp
from workbench.base import tol
from workbench.base.errors import WorkbenchError
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles

BOUNDS = dict(du=(-0.5, 0.5), u=(-2.0, 2.0), y=(-1.5, 1.5))
SUMMARY_KEYS = {"selections", "stable", "marginal", "unstable", "max_rho", "worst",
                "unconstrained_rho", "kind"}


@pytest.fixture(scope="module")
def third():
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 3, 0.0)
    return ctrl, cs.constraint_rows(ctrl, **BOUNDS)


@pytest.fixture(scope="module")
def mimo():
    p = plants.mimo([[plants.dtf([0, 0.2], [1, -0.8]), plants.dtf([0, 0.1], [1, -0.5])],
                     [plants.dtf([0, -0.1], [1, -0.6]), plants.dtf([0, 0.3, 0.1], [1, -0.7])]],
                    Ts=1.0)
    ctrl = design.unconstrained(DualModel.exact(p, 4), [4, 4], [2, 1], 0.0)
    return ctrl, cs.constraint_rows(ctrl, du=(-1, 1), u=(-1, 1), y=(-1, 1))


@pytest.fixture(scope="module")
def third_sel(third):
    ctrl, cons = third
    return lp.selections(ctrl, cons)


@pytest.fixture(scope="module")
def third_all(third):
    ctrl, cons = third
    return lp.selections(ctrl, cons, kind="all")


# ----------------------------------------------------------------------------- the gain
@pytest.mark.parametrize("case", ["third", "mimo"])
def test_lp_gain_equals_kkt_law_for_square_output_sets(case, request):
    ctrl, cons = request.getfixturevalue(case)
    ye = [e for e, k in enumerate(cons.kinds) if k == "y"]
    nM = ctrl.A.shape[1]
    tried = 0
    for rows in itertools.combinations(range(len(ye)), nM):
        if lp.selection_ratio(ctrl, rows) <= tol.SELECTION_RANK_RTOL:
            continue
        K = lp.lp_gain(ctrl, rows)
        for sides in ("hi", "lo", ["lo", "hi", "lo"][:nM]):
            law = cs.kkt_law(ctrl, cons, cons.rows([ye[i] for i in rows], sides))
            np.testing.assert_allclose(K, law.Kx, rtol=1e-9, atol=1e-9 * np.abs(K).max())
            np.testing.assert_allclose(law.Ku, 0.0, atol=1e-12)
        tried += 1
    assert tried >= 40


def test_lp_gain_accepts_labels_and_matches_eq7_13(third):
    ctrl, _ = third
    K = lp.lp_gain(ctrl, ["y1(k+2)", "y1(k+4)", "y1(k+7)"])
    rows = [1, 3, 6]
    want = np.linalg.solve(ctrl.A[rows], ctrl.Phi_p[rows])[:1]
    np.testing.assert_allclose(K, want, rtol=1e-12)
    np.testing.assert_array_equal(K, lp.lp_gain(ctrl, rows))


def test_p_equals_m_remark_all_rows_active_gives_k_mpc():
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 3, 3, 0.0)
    K = lp.lp_gain(ctrl, [0, 1, 2])
    np.testing.assert_allclose(K, ctrl.K, rtol=1e-10, atol=1e-12)
    # with a move weight the QP gain differs: the remark is for lam = 0 only
    weighted = design.unconstrained(model, 3, 3, 0.5)
    assert np.abs(lp.lp_gain(weighted, [0, 1, 2]) - weighted.K).max() > 1e-3
    np.testing.assert_array_equal(lp.lp_gain(weighted, [0, 1, 2]), K)


def test_first_row_selections_are_output_deadbeat_at_the_sampled_zero(third, third_sel):
    ctrl, _ = third
    assert lp.first_move_rows(ctrl) == [0]
    num, _, _ = scipy.signal.cont2discrete(([1.0], [15.0, 23.0, 9.0, 1.0]), 1.0, method="zoh")
    zeros = np.roots(np.trim_zeros(num.ravel(), "f"))
    np.testing.assert_allclose(np.sort(lp.model_zeros(ctrl.model).real), np.sort(zeros.real),
                               rtol=1e-8)
    S1 = ctrl.A[0, 0]
    for i, c in enumerate(third_sel.combos):
        if 0 in c:
            K = lp.lp_gain(ctrl, c)
            np.testing.assert_allclose(K, ctrl.Phi_p[:1] / S1, rtol=1e-9, atol=1e-9)
            assert third_sel.rho[i] == pytest.approx(np.abs(zeros).max(), rel=1e-9)
            assert third_sel.verdicts[i] == "unstable"
        else:
            assert third_sel.verdicts[i] == "stable"


# ----------------------------------------------------------------------------- selections
def test_selections_summary_contract(third, third_sel):
    ctrl, _ = third
    s = third_sel.summary()
    assert set(s) == SUMMARY_KEYS
    assert s["kind"] == "output"
    assert s["selections"] == 56 == s["stable"] + s["marginal"] + s["unstable"]
    assert (s["stable"], s["marginal"], s["unstable"]) == (35, 0, 21)
    assert s["worst"] == ["y1(k+1)", "y1(k+2)", "y1(k+3)"]
    assert s["max_rho"] == pytest.approx(2.5861912739925, rel=1e-10)
    assert s["unconstrained_rho"] == pytest.approx(
        closed_loop_poles(ctrl.model, ctrl.K).spectral_radius, rel=1e-12)
    json.dumps(s, allow_nan=False)
    assert len(third_sel.rows()) == 56 and third_sel.rows()[0][0] == "y1(k+1) + y1(k+2) + y1(k+3)"


def test_lp_analysis_result_and_its_json(third, third_sel):
    """:func:`lp.lp_analysis`: the summary of the selections plus verdict and details; the
    skipped form (over the cost limit) carries the candidate count and no summary."""
    from workbench.base.jsonify import to_json

    ctrl, _ = third
    res = lp.lp_analysis(ctrl)
    assert isinstance(res, lp.LPAnalysis) and res.status == "done"
    doc = to_json(res)
    s = third_sel.summary()
    assert {k: doc[k] for k in s} == to_json(s)
    assert set(doc) == SUMMARY_KEYS | {"status", "verdict", "details", "runtime_s"}
    assert doc["verdict"] == "unstable" and res.enumeration is not None
    json.dumps(doc, allow_nan=False)
    skip = lp.lp_analysis(ctrl, cost_limit=1.0)
    assert isinstance(skip, lp.LPSkipped) and skip.verdict is None
    assert set(to_json(skip)) == {"status", "kind", "verdict", "candidates", "reason",
                                  "runtime_s"}
    assert skip.candidates == 56 and "exceeds 1" in skip.reason


def test_batched_radii_equal_closed_loop_poles(third_sel, third):
    ctrl, _ = third
    for i, c in enumerate(third_sel.combos):
        pr = closed_loop_poles(ctrl.model, lp.lp_gain(ctrl, c))
        assert third_sel.rho[i] == pytest.approx(pr.spectral_radius, rel=1e-9, abs=1e-12)
        assert third_sel.rho_naive[i] == pytest.approx(pr.spectral_radius_naive, rel=1e-9,
                                                       abs=1e-12)
        assert third_sel.verdicts[i] == pr.verdict
    assert third_sel.check_deviation < 1e-10


def test_mimo_selections(mimo):
    ctrl, cons = mimo
    sel = lp.selections(ctrl, cons)
    assert len(sel) == sel.candidates - sel.rejected == 56
    assert lp.first_move_rows(ctrl) == [0, 4]
    for i in (0, len(sel) // 2, len(sel) - 1):
        pr = closed_loop_poles(ctrl.model, lp.lp_gain(ctrl, sel.combos[i]))
        assert sel.rho[i] == pytest.approx(pr.spectral_radius, rel=1e-9, abs=1e-12)
    assert sel.labels[4] == "y2(k+1)"


def test_all_kind_agrees_with_output_kind_on_output_rows(third_sel, third_all):
    by_labels = {tuple(third_all.selection_labels(i)): third_all.rho[i]
                 for i in range(len(third_all))}
    for i in range(len(third_sel)):
        assert by_labels[tuple(third_sel.selection_labels(i))] == pytest.approx(
            third_sel.rho[i], rel=1e-8, abs=1e-10)
    s = third_all.summary()
    assert set(s) == SUMMARY_KEYS and s["kind"] == "all"
    assert third_all.candidates == 364 and len(third_all) + third_all.rejected == 364


def test_input_only_selections_leave_the_open_loop_poles(third, third_all):
    ctrl, cons = third
    model = ctrl.model
    open_loop = np.sort_complex(model.open_loop_poles())
    n = 0
    for i in range(len(third_all)):
        if third_all.composition(i) != "input":
            continue
        n += 1
        law = cs.kkt_law(ctrl, cons, cons.rows([int(j) for j in third_all.combos[i]], "hi"))
        np.testing.assert_array_equal(law.Kx, 0.0)
        pr = closed_loop_poles(model, law.Kx)
        np.testing.assert_allclose(np.sort_complex(pr.exact), open_loop, atol=1e-9)
        assert third_all.rho_x_only[i] == pytest.approx(1.0, abs=1e-9)   # the Delta pole
        assert third_all.verdicts[i] in ("stable", "marginal")
    assert n == 13


def test_sec7_4_1_example_poles_not_moved():
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 2, 0.0)
    cons = cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-0.5, 0.5))
    act = cons.rows([cons.labels.index("du1(k+0)"), cons.labels.index("u1(k+1)")],
                    ["hi", "lo"])
    law = cs.kkt_law(ctrl, cons, act)
    np.testing.assert_allclose(law.f0, [0.5, -1.0], atol=1e-12)
    np.testing.assert_allclose(law.Fu.ravel(), [0.0, 1.0], atol=1e-12)
    np.testing.assert_array_equal(law.Kx, 0.0)
    np.testing.assert_array_equal(law.Ku, 0.0)


def test_fig7_1_single_row_vertices_match_constrained_module():
    model = DualModel.exact(plants.tf([1.0], [1.0, 1.0], delay=0.06, Ts=0.1), 5)
    ctrl = design.unconstrained(model, 5, 1, 0.0)
    sel = lp.selections(ctrl)
    cons = cs.constraint_rows(ctrl, y=(-1.0, 1.0))
    assert len(sel) == 5
    for i in range(5):
        loop = cs.closed_loop(ctrl, cs.kkt_law(ctrl, cons, cons.rows([i], "hi")))
        assert sel.rho[i] == pytest.approx(loop.rho_x_only, rel=1e-9)
    assert sel.summary()["unstable"] == 1 and sel.summary()["worst"] == ["y1(k+1)"]


def test_rank_tolerance_is_explicit_and_applied():
    # e^-s/(10s+1), Ts = 1: S_1 = 0, so row y(k+1) of A is zero
    model = DualModel.exact(plants.tf([1.0], [10.0, 1.0], delay=1.0, Ts=1.0), 10)
    ctrl = design.unconstrained(model, 6, 2, 0.0)
    sel = lp.selections(ctrl)
    assert sel.rejected == 5 and len(sel) == 10          # every pair with the zero row
    assert all(0 not in c for c in sel.combos)
    with pytest.raises(WorkbenchError, match=r"^rows: .*singular"):
        lp.lp_gain(ctrl, [0, 3])
    ratio = lp.selection_ratio(ctrl, [4, 5])
    assert 0 < ratio < 0.5
    lp.lp_gain(ctrl, [4, 5])
    with pytest.raises(WorkbenchError, match="rank_rtol"):
        lp.lp_gain(ctrl, [4, 5], rank_rtol=0.5)
    assert len(lp.selections(ctrl, rank_rtol=0.5)) < len(sel)


# ----------------------------------------------------------------------------- eq. 7.15
def test_eq7_15_on_the_example(third, third_sel):
    ctrl, _ = third
    for c in third_sel.combos[::7]:
        e = lp.eq7_15_residual(ctrl, c)
        assert e.holds_printed and e.holds
        assert e.exact_residual < 1e-30
        assert e.residual < 1e-9
        assert not e.lemma_printed_conformable and e.lemma_printed_residual is None
        assert e.lemma_corrected_residual < 1e-10


def test_eq7_15_printed_lemma_is_wrong_when_conformable():
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 6, 3, 0.0)          # G_b is 3 x 3
    e = lp.eq7_15_residual(ctrl, [0, 2, 5])
    assert e.lemma_printed_conformable
    assert e.lemma_printed_residual > 0.1
    assert e.lemma_corrected_residual < 1e-10
    assert e.holds_printed


def test_eq7_15_with_lam_needs_the_lam_rows():
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 3, 0.5, gamma_y=np.linspace(0.5, 2.0, 8))
    e = lp.eq7_15_residual(ctrl, [1, 4, 6])
    assert not e.holds_printed and e.exact_residual > 1.0
    assert e.holds and e.exact_residual_general < 1e-30
    assert e.residual_general < 1e-9
    assert e.summary()["weighted"] is True
    fast = lp.eq7_15_residual(ctrl, [1, 4, 6], exact=False)
    assert fast.exact_residual is None and fast.holds is None


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), M=st.integers(1, 3), extra=st.integers(0, 5),
       lam=st.sampled_from([0.0, 0.0, 0.01, 1.0]))
def test_eq7_15_identity_on_random_stable_plants(seed, M, extra, lam):
    rng = np.random.default_rng(seed)
    s = claims.random_system(rng, 2 * int(rng.integers(0, 50)), n_max=12)  # even: stable
    assert s.category == "stable"
    P = M + extra
    ctrl = design.unconstrained(s.model, P, M, lam)
    rows = sorted(rng.choice(P, size=M, replace=False).tolist())
    if lp.selection_ratio(ctrl, rows) <= 1e-6:
        return
    e = lp.eq7_15_residual(ctrl, rows)
    assert e.holds, e.summary()
    if lam == 0.0:
        assert e.holds_printed, e.summary()
    if P == M and lam == 0.0:
        np.testing.assert_allclose(e.K_lp, ctrl.K, rtol=1e-8, atol=1e-10)


# ----------------------------------------------------------------------------- bad input
def test_bad_input_names_the_argument(third):
    ctrl, cons = third
    cases = [
        (lambda: lp.lp_gain("ctrl", [0, 1, 2]), "^ctrl:"),
        (lambda: lp.lp_gain(ctrl, [0, 1]), r"^rows: .*nM = sum\(M\) = 3"),
        (lambda: lp.lp_gain(ctrl, [0, 1, 1]), "^rows: repeated"),
        (lambda: lp.lp_gain(ctrl, [0, 1, 8]), "^rows: row index 8 out of range"),
        (lambda: lp.lp_gain(ctrl, ["y1(k+1)", "y1(k+2)", "y1(k+9)"]), "^rows: unknown"),
        (lambda: lp.lp_gain(ctrl, "012"), "^rows:"),
        (lambda: lp.lp_gain(ctrl, [0.5, 1, 2]), "^rows: expected integer"),
        (lambda: lp.lp_gain(ctrl, [0, 1, 2], rank_rtol=2.0), "^rank_rtol:"),
        (lambda: lp.selections(ctrl, kind="bogus"), "^kind:"),
        (lambda: lp.selections(ctrl, cons="x"), "^cons:"),
        (lambda: lp.selections(ctrl, cs.constraint_rows(ctrl, du=(-1, 1))), "^cons:"),
        (lambda: lp.selections(ctrl, max_selections=10), "^max_selections:"),
        (lambda: lp.selections(ctrl, max_selections=0), "^max_selections:"),
        (lambda: lp.eq7_15_residual(ctrl, [0, 1]), "^rows:"),
        (lambda: lp.lp_gains(ctrl, [[0, 1]]), "^combos:"),
        (lambda: lp.model_zeros("m"), "^model:"),
        (lambda: claims_ch7.recheck_thm7_1([1, 2]), "^counterexample:"),
        (lambda: claims_ch7.recheck_thm7_1({"model": {}, "P": 8, "M": 3}),
         "^counterexample: missing key 'rows'"),
        (lambda: claims_ch7.recheck_thm7_1({"model": {}, "P": 8, "M": 3, "rows": [0]}),
         "^counterexample.model:"),
    ]
    for fn, pattern in cases:
        with pytest.raises(WorkbenchError, match=pattern):
            fn()


def test_eq7_15_rejects_gamma_s():
    model = DualModel.exact(THIRD_ORDER, 8, steady_state=True)
    ctrl = design.unconstrained(model, 8, 3, 0.0, gamma_s=1.0)
    with pytest.raises(WorkbenchError, match="^ctrl: .*gamma_s"):
        lp.eq7_15_residual(ctrl, [0, 1, 2])


# ----------------------------------------------------------------------------- claim thm7.1
@pytest.fixture(scope="module")
def thm():
    c = next(c for c in claims.registered() if c.id == "thm7.1")
    return c, claims.run_claim(c, n_random=6, seed=1997)


def test_claim_is_registered_and_fails_with_a_counterexample(thm):
    _, res = thm
    assert res.error is None, res.error
    assert res.verdict == "fails"
    cx = res.evidence["counterexample"]
    assert cx["system"] == "sec7.3.1" and (cx["P"], cx["M"], cx["lam_premise"]) == (8, 3, 0.0)
    assert cx["labels"] == ["y1(k+1)", "y1(k+2)", "y1(k+3)"]
    assert cx["rho_lp"] > 1 > cx["rho_qp"]
    assert cx["max_abs_sampled_zero"] == pytest.approx(cx["rho_lp"], rel=1e-9)
    assert res.evidence["eq7_15"]["holds"]
    assert res.evidence["stats"]["lam0"]["thesis"]["violated"] > 0
    assert "counterexample_fig7_1" in res.evidence
    assert "\n" not in res.summary and "sec. 7.3.1" in res.summary


def test_claim_is_deterministic(thm):
    c, res = thm
    again = claims.run_claim(c, n_random=6, seed=1997)
    assert json.dumps(again.to_dict(), sort_keys=True) == json.dumps(res.to_dict(),
                                                                     sort_keys=True)
    other = claims.run_claim(c, n_random=6, seed=7)
    assert other.evidence["random_cases_worst"] != res.evidence["random_cases_worst"]


def test_counterexamples_recheck_from_json(thm):
    _, res = thm
    doc = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    for key in ("counterexample", "counterexample_fig7_1", "counterexample_random_worst",
                "counterexample_without_first_move_row"):
        if key not in doc["evidence"]:
            continue
        cx = doc["evidence"][key]
        out = claims_ch7.recheck_thm7_1(cx)
        assert out["violated"], key
        assert out["rho_lp"] == pytest.approx(cx["rho_lp"], rel=1e-9)
        assert out["rho_qp"] == pytest.approx(cx["rho_qp"], rel=1e-9)
        assert out["K_LP_deviation"] < 1e-9 * max(1.0, np.abs(cx["K_LP"]).max())


def test_recheck_reports_no_violation_for_a_stable_vertex(thm):
    _, res = thm
    cx = dict(res.evidence["counterexample"])
    cx["rows"] = [1, 2, 3]                       # no y(k+1): a stable vertex of the example
    cx.pop("K_LP")
    out = claims_ch7.recheck_thm7_1(cx)
    assert out["verdict_lp"] == "stable" and not out["violated"]


# ----------------------------------------------------------------------------- the study
def test_study_records(study_runs):
    (s,) = study_runs(["ch7.lp"])  # the session's shared run_study (conftest)
    assert s.error is None, s.error
    items = {it.id: it for it in s.items}
    assert items["ch7.lp.selections"].computed == 56
    assert items["ch7.lp.unstable"].computed == 21
    assert items["ch7.lp.stable"].computed == 35
    assert items["ch7.lp.max_rho"].computed == pytest.approx(2.58619127, rel=1e-8)
    assert items["ch7.check.eq7_15"].status == "qualitative-pass"
    assert items["ch7.check.eq7_15_lemma"].status == "qualitative-fail"
    assert items["ch7.check.p_eq_m"].status == "qualitative-pass"
    assert items["ch7.lp.thm7_1"].status == "qualitative-fail"
    assert items["ch7.lp.ex741.poles_not_moved"].status == "qualitative-pass"
    assert items["ch7.lp.input_only"].status == "qualitative-pass"
    for k in ("du0", "du1_const", "du1_u", "theta_const"):
        assert items[f"ch7.lp.ex741.{k}"].status == "match"
    assert all(it.status == "new" for i, it in items.items() if i.startswith("ch7.lp.all."))
    assert [t.name for t in s.tables] == ["table7_lp"]
