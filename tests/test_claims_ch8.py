"""Tests of the chapter 8 claims (Lemmas 8.1 - 8.4) and of the parallel claim runner.

The chapter 6 claims are tested in test_claims_ch6.py.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from studies.claims import ch6 as claims_ch6
from studies.claims import ch8 as claims_ch8
from studies.claims import framework as claims
from studies.claims.framework import (
    ClaimResult,
    Split,
    claim_rng,
    count_tasks,
    run_claim,
    run_claims,
    select_claims,
    split_claim,
    unit_rng,
)
from tests.claim_checks import check_verdicts
from workbench.analysis import fractional
from workbench.base.errors import WorkbenchError
from workbench.design import fractional as fx

CH6 = ["cor6.1", "cor6.1.sec6_3_3", "cor6.2", "thm6.1", "thm6.2"]
IDS = ["lemma8.1", "lemma8.1_ext", "lemma8.2", "lemma8.3", "lemma8.4"]
EXPECTED = {
    "lemma8.1": "fails", "lemma8.1_ext": "fails", "lemma8.2": "vacuous", "lemma8.3": "fails",
    "lemma8.4": "fails",
}


@pytest.fixture(scope="module")
def results():
    """The chapter 8 claims with two random systems (one run, through JSON)."""
    return _as_json(run_claims(IDS, n_random=2, seed=3))


def _as_json(out):
    return {r.id: json.loads(json.dumps(r.to_dict(), allow_nan=False)) for r in out}


@pytest.fixture
def scratch_registry(monkeypatch):
    claims.registered()  # import every claim module first: the copy holds them all
    monkeypatch.setattr(claims, "_REGISTRY", dict(claims._REGISTRY))
    return claims._REGISTRY


def _cx(results, cid, key="counterexample"):
    return results[cid]["evidence"][key]


# ----------------------------------------------------------------------------------------
# registry and the split / parallel framework
# ----------------------------------------------------------------------------------------


def test_registry_keeps_old_ids_and_adds_chapter6_8():
    ids = [c.id for c in claims.registered()]
    for cid in ["eq5.20", "lemma5.1", "lemma5.2", "lemma5.2.dmc_deadbeat", "thm7.1", *CH6, *IDS]:
        assert cid in ids
    assert ids.index("thm6.2") < ids.index("thm7.1") < ids.index("lemma8.1")
    for c in select_claims(CH6 + IDS):
        if c.id == "cor6.1.sec6_3_3":   # the sec. 6.3.4 designs only: one plain task
            assert c.split is None
            continue
        assert isinstance(c.split, Split) and c.split.thesis_units() > 0


def test_unit_rng_is_a_child_of_the_claim_rng():
    ss = claim_rng(7, "thm6.2").bit_generator.seed_seq
    child = np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=(1, 4)))
    x = unit_rng(7, "thm6.2", "random", 4).random()
    assert x == child.random()
    assert x != unit_rng(7, "thm6.2", "thesis", 4).random()
    assert x != unit_rng(8, "thm6.2", "random", 4).random()
    with pytest.raises(WorkbenchError, match="kind"):
        unit_rng(7, "thm6.2", "other", 0)


def test_split_check_equals_run_claim():
    c = select_claims("lemma8.4")[0]
    direct = claims._finish(c, c.check(claim_rng(5, c.id), 3), 5, 3)
    assert direct.to_dict() == run_claim(c, 3, 5).to_dict()


def test_thm7_1_same_seed_same_results():
    """thm7.1 twice; with the chapter 5 module's, test_claims_ch6.py's and
    test_same_seed_same_results_serial_and_process below, every registered claim is
    checked for same seed -> same result."""
    ch5 = ["eq5.20", "lemma5.1", "lemma5.2", "lemma5.2.dmc_deadbeat"]
    assert {c.id for c in claims.registered()} == set(ch5 + CH6 + IDS) | {"thm7.1"}
    a, b = (run_claims(["thm7.1"], n_random=2, seed=5)[0].to_dict() for _ in range(2))
    assert json.dumps(a, allow_nan=False) == json.dumps(b, allow_nan=False)


def test_results_do_not_depend_on_the_chunking(scratch_registry):
    c = scratch_registry["lemma8.2"]
    a = run_claim(c, 5, 2).to_dict()
    scratch_registry["lemma8.2"] = dataclasses.replace(
        c, split=dataclasses.replace(c.split, chunk=2))
    b = run_claims(["lemma8.2"], n_random=5, seed=2)[0].to_dict()
    assert a == b
    assert count_tasks(["lemma8.2"], 5) == c.split.thesis_units() + 3


def test_unit_records_depend_only_on_seed_id_kind_and_index():
    unit = select_claims("lemma8.2")[0].split.unit
    t1, t2 = (unit("thesis", 0, unit_rng(s, "lemma8.2", "thesis", 0)) for s in (1, 2))
    assert json.dumps(t1, default=str) == json.dumps(t2, default=str)   # no randomness used
    r1, r1b, r2 = (unit("random", 0, unit_rng(s, "lemma8.2", "random", 0)) for s in (1, 1, 2))
    assert json.dumps(r1, default=str) == json.dumps(r1b, default=str)
    assert json.dumps(r1, default=str) != json.dumps(r2, default=str)


def test_a_raising_unit_is_inconclusive_identically_in_every_executor(scratch_registry):
    def unit(kind, index, rng):
        if kind == "random" and index == 1:
            raise ValueError("planted failure")
        return float(rng.random())

    @split_claim("lemma0.9", statement="a planted claim", source="test", thesis=1, unit=unit,
                 chunk=1)
    def _combine(th, rd, n):
        return ClaimResult("holds", "fine", {"x": [*th, *rd]})

    a = run_claims(["lemma0.9"], n_random=3, seed=1)[0]
    b = run_claims(["lemma0.9"], n_random=3, seed=1, executor="process", jobs=2)[0]
    assert a.verdict == "inconclusive" and "planted failure" in a.summary
    assert a.evidence["unit"] == {"kind": "random", "index": 1}
    assert a.to_dict() == b.to_dict() and a.error == b.error
    ok = run_claims(["lemma0.9"], n_random=1, seed=1)[0]
    assert ok.verdict == "holds" and len(ok.evidence["x"]) == 2


def test_run_claims_rejects_bad_executor_arguments():
    with pytest.raises(WorkbenchError, match="executor"):
        run_claims(["lemma8.2"], n_random=0, executor="threads")
    with pytest.raises(WorkbenchError, match="jobs"):
        run_claims(["lemma8.2"], n_random=0, executor="process", jobs=0)


# ----------------------------------------------------------------------------------------
# chapter 8 verdicts and counterexamples
# ----------------------------------------------------------------------------------------


def test_verdicts(results):
    check_verdicts(results, EXPECTED, seed=3, n_random=2)


def test_lemma8_1_fixed_counterexample_reruns(results):
    cx = _cx(results, "lemma8.1")
    assert cx["system"].startswith("search.adjacent")
    out = claims_ch8.recheck_lemma8_1(cx)
    assert out["violated"]
    assert out["rho_alpha"] == pytest.approx(cx["rho_alpha"], rel=1e-9)
    assert out["rho0"] < 1 and out["rho1"] < 1 and len(out["crossings"]) >= 2
    assert cx["M1"] == cx["M0"] + 1 and cx["P0"] == cx["P1"] and cx["lam0"] == cx["lam1"]


def test_lemma8_1_ext_counterexample_reruns(results):
    out = claims_ch8.recheck_lemma8_1_ext(_cx(results, "lemma8.1_ext"))
    assert out["violated"]


def test_lemma8_1_holds_where_the_thesis_uses_it():
    case = claims_ch8._thesis_cases()[0]
    fr = fx.fractional(case.model, 20, 1, lam=0.0)
    am = fractional.alpha_max_exact(fr)
    assert am.limited_by == "range" and am.verified


def test_lemma8_2_formula_is_vacuous_but_never_wrong(results):
    ev = results["lemma8.2"]["evidence"]
    assert ev["violations"] == 0
    assert ev["moving_basis"]["violations"] == 0
    assert ev["norm0_=_||Phi_-_theta_K0||_2"]["min"] >= 1
    own = ev["sec8_pair_M19_M20"]
    assert own["premise_unstable_at_m+1"] and own["exact"]["alpha_max"] > 0
    vac = ev["vacuity"]
    assert vac["informative"] == 0 and vac["cases"] == ev["premise_stable_m_unstable_m+1"]
    assert vac["own_case_M19_M20"]["printed_formula"] < 0   # -0.2676: no bound
    assert vac["own_case_M19_M20"]["exact_alpha_max"] == pytest.approx(7 / 34, abs=1e-3)


def test_lemma8_3_counterexample_reruns(results):
    cx = _cx(results, "lemma8.3")
    out = claims_ch8.recheck_lemma8_3(cx)
    assert out["ends_robust_on_range"] and out["violated"]


def test_lemma8_4_both_readings_fail_and_rerun(results):
    ev = results["lemma8.4"]["evidence"]
    cx = ev["counterexample"]
    assert cx["reading"] == "convex" and 0 < cx["alpha"] < 1
    assert claims_ch8.recheck_lemma8_4(cx)["violated"]
    cp = ev["printed_reading_counterexample"]
    out = claims_ch8.recheck_lemma8_4(cp)
    assert out["violated"] and out["SR_alpha"] > out["rhs_printed"]
    assert ev["norm_reading"]["violations_at_alpha_0.5"] == 0


# ----------------------------------------------------------------------------------------
# same seed, same results; serial = process
# ----------------------------------------------------------------------------------------


def test_same_seed_same_results_serial_and_process(results):
    """A second run of every chapter 8 claim, through the process pool, equals the
    module's serial run (same seed): same seed -> same results, and the executor
    does not matter.  A serial eq5.20 is compared with its process run beside them."""
    serial = _as_json(run_claims(["eq5.20"], n_random=2, seed=3))
    b = [json.loads(json.dumps(r.to_dict(), allow_nan=False))
         for r in run_claims(["eq5.20", *IDS], n_random=2, seed=3, executor="process", jobs=2)]
    assert [d["id"] for d in b] == ["eq5.20", *IDS]
    assert b == [serial["eq5.20"], *(results[cid] for cid in IDS)]


def test_rechecks_reject_malformed_input():
    with pytest.raises(WorkbenchError, match="counterexample"):
        claims_ch8.recheck_lemma8_1([1, 2])
    with pytest.raises(WorkbenchError, match="missing key"):
        claims_ch8.recheck_lemma8_4({"model": {}})
    with pytest.raises(WorkbenchError, match="missing key"):
        claims_ch6.recheck_thm6_2({"model": {}, "P": 8})


def test_pairs_of_one_system_share_their_designs():
    """``_fr`` remembers an alpha-controller per (model, pair) and each design per (model,
    P, M, lam): overlapping adjacent pairs share the middle design; the gains are those of
    fresh designs; another model object is another key."""
    from studies.claims import ch8 as c8
    from workbench import design
    from workbench.model import plants
    from workbench.model.dualmodel import DualModel

    def model():
        return DualModel.from_plant(plants.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0), n=6,
                                    slow="exact")

    m = model()
    a = c8._fr(m, (8, 1, 0.0), (8, 2, 0.0))
    b = c8._fr(m, (8, 2, 0.0), (8, 3, 0.0))
    assert c8._fr(m, (8, 1, 0.0), (8, 2, 0.0)) is a
    assert a.ctrl1 is b.ctrl0
    assert np.array_equal(b.ctrl0.K, design.unconstrained(m, 8, 2, 0.0).K)
    assert c8._fr(model(), (8, 1, 0.0), (8, 2, 0.0)) is not a
