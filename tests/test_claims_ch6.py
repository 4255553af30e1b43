"""Tests of the chapter 6 claims (Theorems 6.1, 6.2, Corollaries 6.1, 6.2) and their numerics.

The chapter 8 claims and the parallel claim runner are tested in test_claims_ch8.py.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from studies.claims import ch6 as claims_ch6
from studies.claims.framework import run_claim, run_claims, select_claims
from tests.claim_checks import check_verdicts

IDS = ["cor6.1", "cor6.1.sec6_3_3", "cor6.2", "thm6.1", "thm6.2"]
EXPECTED = {
    "thm6.1": "holds-with-correction", "thm6.2": "holds", "cor6.1": "holds",
    "cor6.1.sec6_3_3": "holds-with-correction", "cor6.2": "holds-with-correction",
}


@pytest.fixture(scope="module")
def results():
    """The chapter 6 claims with two random systems (one run, through JSON)."""
    return _as_json(run_claims(IDS, n_random=2, seed=3))


def _as_json(out):
    return {r.id: json.loads(json.dumps(r.to_dict(), allow_nan=False)) for r in out}


def _cx(results, cid, key="counterexample"):
    return results[cid]["evidence"][key]


# ----------------------------------------------------------------------------------------
# chapter 6 numerics
# ----------------------------------------------------------------------------------------


def test_hessenberg_resolvent_matches_lapack():
    """Two backward-stable solves of ``(A - e^(jw) I) x = X`` agree to their forward error
    bound: relative ``c N eps cond_2(A - e^(jw) I)`` at each ``w`` (``c = 10`` covers the
    pivot growth of both eliminations and the Hessenberg reduction)."""
    rng = np.random.default_rng(0)
    N = 23
    A = rng.normal(size=(N, N)) * 0.15
    res = claims_ch6._Resolvent(A)
    w = np.linspace(0.0, np.pi, 257)
    X = rng.normal(size=(N, 2))
    eps = np.finfo(float).eps
    for tr in (False, True):
        Z = claims_ch6._shifted(A, w, tr)
        ref = np.linalg.solve(Z, np.broadcast_to(X.astype(complex), (w.size, N, 2)))
        tol = 10 * N * eps * np.linalg.cond(Z)                       # per frequency
        err = np.max(np.abs(res.solve(w, X, tr) - ref), axis=(1, 2))
        assert np.all(err <= tol * np.max(np.abs(ref), axis=(1, 2))), np.max(tol)


def _sec634(P=8, M=1, lam=0.0):
    case = claims_ch6._thesis_cases()[0]
    return claims_ch6._make_loop(case.model, P, M, lam, "dmc")


def test_determinant_sweep_gives_the_exact_gain_margins():
    lp = _sec634()
    up, dn, doc = claims_ch6._gain_margins(lp, True)
    assert doc["max_deviation"] < 1e-8
    fam = claims_ch6._family(lp, *claims_ch6._dtheta_factors(lp, lp.loop.model.theta[:, 0]))
    assert fam.spectral_radius(up * (1 - 1e-6)) < 1 < fam.spectral_radius(up * (1 + 1e-6))


def test_worst_case_direction_is_tight_and_an_inflated_bound_fails():
    lp = _sec634()
    bound, _ = claims_ch6._rb_unstructured(lp.A)
    s0, u, v = claims_ch6._worst_real(lp.A, 0.0)
    U, V = -u.real[:, None], v.real[None]
    p = claims_ch6._probe(lp, "worst", U, V, bound)
    assert p["stable_below"]
    assert p["crossing"] == pytest.approx(s0, rel=1e-9)
    fam = claims_ch6._family(lp, U, V)
    assert fam.spectral_radius(s0 * (1 + 1e-6)) > 1 > fam.spectral_radius(s0 * (1 - 1e-6))
    # a deliberately false bound (1.5 x RB) is caught when the minimum is at w = 0
    if abs(s0 - bound) <= 1e-9 * bound:
        assert not claims_ch6._probe(lp, "worst", U, V, 1.5 * bound)["stable_below"]


def test_table61_factors_are_B_E_not_E_B():
    lp = _sec634()
    rng = np.random.default_rng(1)
    from workbench.analysis import robustness as rb
    dphi = claims_ch6._slow_dphi(lp, rng) * 1e-3
    dth = claims_ch6._rel_dtheta(lp, rng) * 1e-3
    em = rb.error_matrices(lp.loop, "general", delta_phi=dphi, delta_theta=dth)
    dA = rb.perturbed_loop(lp.loop, delta_phi=dphi, delta_theta=dth) - lp.A
    n = np.linalg.norm(dA, 2)
    assert np.linalg.norm(em.B @ em.E - dA, 2) <= 1e-12 * max(n, 1)
    assert np.linalg.norm(em.E @ em.B - dA, 2) > 0.1 * n


def test_false_thm6_2_bound_gives_fails_with_a_recheckable_counterexample(monkeypatch):
    """A deliberately false variant (RB x 3) must be caught and its counterexample re-run."""
    real_rb, real_cases = claims_ch6._rb_unstructured, claims_ch6._thesis_cases

    def inflated(A, points=claims_ch6.GRID):
        v, w = real_rb(A, points)
        return 3.0 * v, w

    monkeypatch.setattr(claims_ch6, "_rb_unstructured", inflated)
    monkeypatch.setattr(claims_ch6, "_thesis_cases", lambda: real_cases()[:1])
    r = run_claim(select_claims("thm6.2")[0], 0, 1)
    assert r.verdict == "fails"
    cx = json.loads(json.dumps(r.to_dict()["evidence"]["counterexample"]))
    assert cx["system"] == "sec6.3.4"
    out = claims_ch6._recheck_generic(cx)
    assert out["violated"] and out["rho"] >= 1 and out["size_below_bound"]
    monkeypatch.undo()
    assert claims_ch6.recheck_thm6_2(cx)["bound_recomputed"] < cx["size"]


# ----------------------------------------------------------------------------------------
# chapter 6 verdicts and counterexamples
# ----------------------------------------------------------------------------------------


def test_verdicts(results):
    check_verdicts(results, EXPECTED, seed=3, n_random=2)


def test_thm6_1_printed_form_counterexample_reruns(results):
    cx = _cx(results, "thm6.1", "printed_form_counterexample")
    assert cx["nominal_verdict"] == "unstable"
    out = claims_ch6.recheck_thm6_1(cx, points=claims_ch6.FINE_SWEEP)
    assert out["condition"] and out["rho_end"] >= 1 and out["nominal_rho"] > 1
    assert out["rho_end"] == pytest.approx(cx["rho_end"], rel=1e-9)
    ev = results["thm6.1"]["evidence"]["nominally_stable"]
    assert ev["condition_true"] > 0 and ev["condition_true_but_unstable"] == 0


def test_thm6_2_no_violation_and_tight_worst_cases(results):
    ev = results["thm6.2"]["evidence"]
    assert ev["violations"] == 0
    tight, total = (int(x) for x in ev["tight_worst_case_probes"].split("/"))
    assert 0 < tight <= total


def test_cor6_1_factor_order_and_printed_counterexample(results):
    ev = results["cor6.1"]["evidence"]
    assert ev["factorisation_check"]["max ||B E - dA_c|| / ||dA_c||"] < 1e-8
    assert ev["factorisation_check"]["min ||E B - dA_c|| / ||dA_c||"] > 0.1
    assert ev["library_bound_max_relative_deviation"] < 1e-3
    assert "printed_form_counterexample" not in ev and "correction" not in ev
    assert "Sylvester" in ev["printed_corollary"]
    use = ev["sec6_3_3_use"]
    assert use["claim"] == "cor6.1.sec6_3_3"
    if use["example"] is not None:
        out = claims_ch6.recheck_cor6_1(use["example"])
        assert out["violated"]
        assert out["printed_bound_recomputed"] <= out["bound"] * (1 + 1e-6)


def test_cor6_1_sec6_3_3_misapplication_reruns(results):
    ev = results["cor6.1.sec6_3_3"]["evidence"]
    cx = ev["printed_use_counterexample"]
    assert cx["system"] == "sec6.3.4" and cx["size"] < cx["bound"]
    assert cx["bound_corrected"] < cx["size"]        # the corrected bound excludes it
    out = claims_ch6.recheck_cor6_1(cx)
    assert out["violated"] and out["rho"] > 1
    for row in ev["designs"]:
        if "directions" in row:
            assert row["stable_below_corrected"] == row["directions"]


def test_cor6_2_corrected_bound_holds(results):
    ev = results["cor6.2"]["evidence"]
    assert ev["violations"] == 0
    assert ev["stats"]["gain"]["actual_over_corrected"]["min"] >= 1 - 1e-9


# ----------------------------------------------------------------------------------------
# same seed, same results
# ----------------------------------------------------------------------------------------


def test_same_seed_same_results(results):
    """A second run of every chapter 6 claim equals the module's run (same seed).

    ``thm6.1`` gets its second run through the process pool (so serial and process
    results are compared too); the others are re-run serially.
    """
    again = _as_json(run_claims([c for c in IDS if c != "thm6.1"], n_random=2, seed=3))
    again.update(_as_json(run_claims(["thm6.1"], n_random=2, seed=3, executor="process",
                                     jobs=2)))
    assert set(again) == set(results)
    for cid in IDS:
        assert again[cid] == results[cid], cid


