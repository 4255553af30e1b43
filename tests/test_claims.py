"""Tests of the claim framework (studies.claims.framework) and the chapter 5 claims."""

from __future__ import annotations

import json
import math
from fractions import Fraction

import numpy as np
import pytest

from studies.claims import framework as claims
from studies.claims.framework import (
    VERDICTS,
    ClaimResult,
    claim,
    observer_spectrum,
    recheck_mix,
    run_claims,
    select_claims,
    thesis_systems,
)
from workbench.app import cli
from workbench.app.cli import main
from workbench.base.errors import WorkbenchError
from workbench.estimation.observers import characteristic_polynomial, deadbeat, dmc

CH5 = ["eq5.20", "lemma5.1", "lemma5.2", "lemma5.2.dmc_deadbeat"]


@pytest.fixture(scope="module")
def results():
    """The chapter 5 claims on the thesis systems plus a few random ones (one run)."""
    return {r.id: r for r in run_claims(CH5, n_random=4, seed=11)}


@pytest.fixture
def scratch_registry(monkeypatch):
    """A private copy of the registry: fake claims registered in a test vanish after it."""
    claims.registered()  # import every claim module first: the copy holds them all
    monkeypatch.setattr(claims, "_REGISTRY", dict(claims._REGISTRY))
    return claims._REGISTRY


def _system(name: str):
    return next(s for s in thesis_systems() if s.name == name)


# ----------------------------------------------------------------------------------------
# registry
# ----------------------------------------------------------------------------------------


def test_registry_has_chapter5_claims_in_order():
    ids = [c.id for c in claims.registered()]
    assert ids[:4] == CH5
    for c in claims.registered():
        assert c.statement and c.source and callable(c.check)


def test_select_claims_patterns_and_unknown():
    assert [c.id for c in select_claims(["lemma5.2*"])] == ["lemma5.2", "lemma5.2.dmc_deadbeat"]
    assert [c.id for c in select_claims("eq5.20")] == ["eq5.20"]
    with pytest.raises(WorkbenchError, match="unknown claim id 'lemma9.9'.*lemma5.1"):
        select_claims(["lemma9.9"])


def test_register_rejects_bad_and_duplicate_ids(scratch_registry):
    def check(rng, n):
        return ClaimResult("holds", "ok")

    with pytest.raises(WorkbenchError, match="claim id"):
        claim("Lemma 5.1", statement="s", source="p")(check)
    with pytest.raises(WorkbenchError, match="registered twice"):
        claim("lemma5.1", statement="s", source="p")(check)
    with pytest.raises(WorkbenchError, match="non-empty"):
        claim("lemma0.1", statement=" ", source="p")(check)
    claim("lemma0.1", statement="fake", source="nowhere")(check)
    assert "lemma0.1" in scratch_registry
    assert [c.id for c in claims.registered()][0] == "lemma0.1"  # chapter 0 sorts first


def test_run_claims_rejects_bad_sizes():
    with pytest.raises(WorkbenchError, match="n_random"):
        run_claims(n_random=-1)
    with pytest.raises(WorkbenchError, match="seed"):
        run_claims(seed=1.5)


def test_claim_rng_is_per_claim_and_seeded():
    a = claims.claim_rng(3, "lemma5.1").random(3)
    assert np.array_equal(a, claims.claim_rng(3, "lemma5.1").random(3))
    assert not np.array_equal(a, claims.claim_rng(3, "lemma5.2").random(3))
    assert not np.array_equal(a, claims.claim_rng(4, "lemma5.1").random(3))


# ----------------------------------------------------------------------------------------
# framework: planted counterexample, rule enforcement, errors
# ----------------------------------------------------------------------------------------


def _fake_dmc_radius_claim(rng, n_random):
    """Planted false claim: 'the DMC observer always has SR < 0.95' (sec. 5.5.3 has 0.9512)."""
    tried = []
    for s in thesis_systems():
        sr = observer_spectrum(s.model, dmc(s.model)).spectral_radius
        tried.append({"system": s.name, "SR": sr})
        if sr >= 0.95 and s.category == "stable":
            return ClaimResult("fails", f"{s.name}: SR = {sr:.4f} >= 0.95",
                               {"counterexample": {**s.describe(), "SR": sr}, "tried": tried})
    return ClaimResult("holds", "no system with SR >= 0.95", {"tried": tried})


def test_planted_counterexample_is_detected(scratch_registry):
    claim("lemma0.2", statement="The DMC observer has SR < 0.95 for stable processes.",
          source="planted")(_fake_dmc_radius_claim)
    (res,) = run_claims(["lemma0.2"], n_random=0, seed=0)
    assert res.error is None
    assert res.verdict == "fails"
    cx = res.evidence["counterexample"]
    assert cx["system"] in ("sec5.5.3", "sec2.7.case1")
    assert cx["SR"] >= 0.95
    assert res.id == "lemma0.2" and res.source == "planted"
    assert res.evidence["seed"] == 0 and res.evidence["n_random"] == 0
    json.dumps(res.to_dict(), allow_nan=False)


@pytest.mark.parametrize(
    "bad, match",
    [
        (ClaimResult("fails", "no counterexample", {}), "counterexample"),
        (ClaimResult("holds-with-correction", "no correction", {}), "correction"),
        (ClaimResult("maybe", "bad verdict", {}), "verdict"),
        (ClaimResult("holds", "two\nlines", {}), "one non-empty line"),
        (ClaimResult("holds", "not json", {"x": object()}), "to_json"),
        ({"verdict": "holds"}, "expected ClaimResult"),
    ],
)
def test_rule_breaking_results_count_as_raised(scratch_registry, bad, match):
    claim("lemma0.3", statement="s", source="p")(lambda rng, n: bad)
    (res,) = run_claims(["lemma0.3"], n_random=0)
    assert res.verdict == "inconclusive" and res.error is not None
    assert match in res.error
    assert res.summary.startswith("check raised: ")


def test_raising_check_is_caught(scratch_registry):
    def boom(rng, n):
        raise RuntimeError("solver exploded")

    claim("lemma0.4", statement="s", source="p")(boom)
    (res,) = run_claims(["lemma0.4"])
    assert res.verdict == "inconclusive"
    assert "RuntimeError: solver exploded" in res.summary and "Traceback" in res.error
    assert res.to_dict()["error"] == res.error


def test_non_finite_evidence_is_json_safe(scratch_registry):
    claim("lemma0.5", statement="s", source="p")(
        lambda rng, n: ClaimResult("inconclusive", "nan inside",
                                   {"x": float("nan"), "y": np.inf, "z": 1 + 2j}))
    (res,) = run_claims(["lemma0.5"])
    assert res.error is None
    doc = res.to_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["evidence"]["x"] == "nan" and doc["evidence"]["y"] == "inf"
    assert doc["evidence"]["z"] == {"re": 1.0, "im": 2.0}


# ----------------------------------------------------------------------------------------
# determinism and JSON
# ----------------------------------------------------------------------------------------


def test_results_are_json_and_have_the_schema(results):
    for cid in CH5:
        doc = results[cid].to_dict()
        assert set(doc) == {"id", "statement", "source", "verdict", "summary", "evidence"}
        assert doc["verdict"] in VERDICTS
        assert "\n" not in doc["summary"]
        json.dumps(doc, allow_nan=False)


def test_same_seed_same_results(results):
    """A second run of the chapter 5 claims equals the module's run (same seed).

    The chapters 6 - 8 claims get the same check against their own module run in
    ``tests/test_claims_ch6.py`` and ``_ch8.py`` (each claim is run twice in all, not three).
    """
    a = [results[cid].to_dict() for cid in CH5]
    b = [r.to_dict() for r in run_claims(CH5, n_random=4, seed=11)]
    assert json.dumps(a, allow_nan=False) == json.dumps(b, allow_nan=False)
    c = {r.id: r.to_dict() for r in run_claims(["lemma5.1"], n_random=4, seed=6)}
    a1 = next(d for d in a if d["id"] == "lemma5.1")
    assert c["lemma5.1"]["evidence"]["random_worst"] != a1["evidence"]["random_worst"]
    assert c["lemma5.1"]["evidence"]["thesis_systems"] == a1["evidence"]["thesis_systems"]


# ----------------------------------------------------------------------------------------
# exact observer spectra
# ----------------------------------------------------------------------------------------


def test_deadbeat_spectrum_is_exactly_zero_where_eigvals_is_polluted():
    s = _system("sec5.5.3")
    spec = observer_spectrum(s.model, deadbeat(s.model))
    assert spec.spectral_radius == 0.0 and spec.zeros == s.model.nx
    assert spec.spectral_radius_naive > 0.1  # the spurious ring of DESIGN.md
    assert spec.spectral_radius_krylov < 1e-3 and spec.krylov_dim == 3


def test_dmc_spectrum_is_the_slow_poles():
    s = _system("sec5.5.3")
    spec = observer_spectrum(s.model, dmc(s.model))
    assert spec.spectral_radius == pytest.approx(math.exp(-0.05), abs=1e-12)
    assert sorted(spec.nonzero.real) == pytest.approx([math.exp(-0.1), math.exp(-0.05)])
    assert spec.zeros == s.model.nx - 2
    assert spec.spectral_radius_krylov == pytest.approx(spec.spectral_radius, abs=1e-9)


def test_charpoly_matches_exact_rational_characteristic_polynomial():
    rng = np.random.default_rng(0)
    s = _system("table4.1")
    K = np.concatenate([[0.7], rng.normal(size=s.model.nx - 1)])
    F = (np.eye(s.model.nx) - np.outer(K, s.model.H[0])) @ s.model.Phi
    exact = claims._charpoly_fraction(F.tolist())  # general path (with Hessenberg reduction)
    got = characteristic_polynomial(s.model, K)
    assert np.allclose(got, [float(x) for x in exact], atol=1e-12)
    assert claims._charpoly_fraction(F.T.tolist()) == exact


def test_charpoly_identity_is_exact_in_rationals():
    r = claims._r_from_A2_exact([Fraction(1), Fraction(-3, 2), Fraction(5, 9)])
    k = [Fraction(2, 3), Fraction(1, 7), Fraction(-4), Fraction(5, 11)]  # n = 3, n_r = 3
    general, _ = claims._charpoly_terms(r, k)
    exact = claims._charpoly_fraction(claims._error_matrix_exact(r, k))
    assert [Fraction(x) for x in general] == exact


def test_charpoly_of_a_rational_companion_matrix_is_its_polynomial():
    # upper Hessenberg input (the integer recurrence): the companion matrix of
    # lam^n + a_1 lam^(n-1) + .. + a_n has exactly that characteristic polynomial
    a = [Fraction(3, 7), Fraction(-5, 2), Fraction(1, 64), Fraction(-9, 11), Fraction(2)]
    n = len(a)
    C = [[-x for x in a]] + [[Fraction(int(j == i)) for j in range(n)] for i in range(n - 1)]
    assert claims._charpoly_fraction(C) == [Fraction(1), *a]
    # the same matrix under a rational similarity (no longer Hessenberg: the reduction path)
    S = [[Fraction(int(i == j)) + (Fraction(1, 3) if i > j else 0) for j in range(n)]
         for i in range(n)]
    Si = [[Fraction(0)] * n for _ in range(n)]
    for j in range(n):   # S^-1 column by column (S unit lower triangular)
        for i in range(n):
            Si[i][j] = Fraction(int(i == j)) - sum(S[i][m] * Si[m][j] for m in range(i))
    SCSi = [[sum(S[i][p] * C[p][q] * Si[q][j] for p in range(n) for q in range(n))
             for j in range(n)] for i in range(n)]
    assert any(SCSi[i][j] != 0 for i in range(2, n) for j in range(i - 1))
    assert claims._charpoly_fraction(SCSi) == [Fraction(1), *a]


def test_observer_spectrum_rejects_bad_input():
    s = _system("ch6")
    with pytest.raises(WorkbenchError, match="K: expected"):
        observer_spectrum(s.model, np.ones(3))
    with pytest.raises(WorkbenchError, match="SISO"):
        observer_spectrum(claims.DualModel.from_step(np.ones(6), 4, [1.0], d=1), np.ones(5))
    with pytest.raises(WorkbenchError, match="model: expected a DualModel"):
        observer_spectrum("model", np.ones(3))


# ----------------------------------------------------------------------------------------
# the chapter 5 verdicts
# ----------------------------------------------------------------------------------------


def test_eq5_20_holds_with_correction(results):
    r = results["eq5.20"]
    assert r.verdict == "holds-with-correction"
    ev = r.evidence
    assert ev["exact_cases_general_form_identical"] == ev["exact_cases"]
    assert ev["exact_cases_with_k1_eq_1_printed_identical"] == ev["exact_cases_with_k1_eq_1"]
    assert ev["exact_cases_with_constant_term"] >= 1  # the block-companion case, k1 = 1/2
    assert "k_1" in ev["correction"]


def test_lemma5_1_holds_with_degree_correction(results):
    r = results["lemma5.1"]
    assert r.verdict == "holds-with-correction"
    assert "lam^(n+1) A2(lam^-1)" in r.evidence["correction"]
    for row in r.evidence["thesis_systems"]:
        assert row["pole_error"] < 1e-9, row["system"]
    for row in r.evidence["thesis_exact_rational"]:
        assert row["identity_lam^(n+1)A2"] and not row["identity_printed_lam^n_A2"]
    assert r.evidence["max_pole_error_naive"] > 0.1  # why the exact method is needed


def test_lemma5_2_fails_on_the_thesis_beta_observer(results):
    r = results["lemma5.2"]
    assert r.verdict == "fails"
    cx = r.evidence["counterexample"]
    assert cx["system"] == "sec5.5.3" and cx["beta"] == 0.2
    assert (cx["K0_name"], cx["K1_name"]) == ("dmc", "deadbeat")
    # non-zero poles solve lam^2 + 0.8 (a1 lam + a2) = 0: modulus sqrt(0.8 e^-0.15)
    assert cx["SR_beta"]["SR"] == pytest.approx(math.sqrt(0.8 * math.exp(-0.15)), abs=1e-12)
    assert cx["rhs_(1-beta)SR0+beta*SR1"] == pytest.approx(0.8 * math.exp(-0.05), abs=1e-12)
    assert cx["K_beta"][-1] == pytest.approx(20.45, abs=0.005)  # the printed beta gain
    # re-run from the JSON evidence alone
    again = recheck_mix(json.loads(json.dumps(r.to_dict()))["evidence"]["counterexample"])
    assert again["violated"] and again["margin"] == pytest.approx(cx["margin"], abs=1e-12)
    stats = r.evidence["stats"]
    assert stats["adjacent_first_order_slow_model"]["violations"] == 0
    assert stats["any_two_thesis"]["violations"] > 0
    assert "worst_any_two_counterexample" in r.evidence
    norm = r.evidence["norm_reading"]  # the proof's ||.||_2 reading: triangle inequality
    assert norm["violations"] == 0 and norm["sec5.5.3_beta0.2_norm"] > 1


def test_lemma5_2_stable_gains_can_mix_to_an_unstable_observer(results):
    ex = results["lemma5.2"].evidence["stable_endpoints_unstable_mix_example"]
    assert ex["SR0"]["SR"] < 1 and ex["SR1"]["SR"] < 1 and ex["SR_beta"]["SR"] > 1
    assert recheck_mix(ex)["SR_beta"] > 1


def test_lemma5_2_is_split_per_system_and_its_draw_is_executor_independent(results):
    """lemma5.2 runs as one unit per system: the process pool (2 workers, chunks of
    systems) gives the serial module run's evidence exactly, and a random unit's record
    depends only on (seed, claim, kind, index)."""
    c = select_claims("lemma5.2")[0]
    assert c.split is not None and c.split.thesis_units() == len(thesis_systems())
    (par,) = run_claims(["lemma5.2"], n_random=4, seed=11, executor="process", jobs=2)
    assert json.dumps(par.to_dict(), default=str) == \
        json.dumps(results["lemma5.2"].to_dict(), default=str)
    unit = c.split.unit
    a, b = (unit("random", 2, claims.unit_rng(11, "lemma5.2", "random", 2)) for _ in range(2))
    assert a["system"] == {"system": "random2"}
    assert json.dumps(a, default=str) == json.dumps(b, default=str)


def test_lemma5_2_counterexamples_are_the_global_worst_cases(results):
    """The counterexamples the units carry are the worst cases over all systems."""
    ev = results["lemma5.2"].evidence
    worst = [ev["stats"][k]["worst"] for k in ("any_two_thesis", "any_two_random")]
    want = max(w["margin"] for w in worst if w is not None)
    assert ev["worst_any_two_counterexample"]["margin"] == want


def test_lemma5_2_special_case_only_first_order(results):
    r = results["lemma5.2.dmc_deadbeat"]
    assert r.verdict == "holds-with-correction"
    ev = r.evidence
    assert ev["first_order_equal"] == ev["first_order_cases"] > 0
    assert ev["higher_order_cases_differing"] > 0
    assert ev["closed_form_max_error"] < 1e-9
    rows = {row["system"]: row for row in ev["thesis_cases_beta_0.2"]}
    assert rows["fig5.8"]["SR_beta"] == pytest.approx(0.64, abs=1e-12)  # Fig. 5.8's 0.64
    assert rows["sec5.5.3"]["SR_beta"] > rows["sec5.5.3"]["(1-beta)*rho"] + 0.05


# ----------------------------------------------------------------------------------------
# CLI: workbench verify
# ----------------------------------------------------------------------------------------


def test_verify_defaults_agree_with_the_library():
    assert cli.VERIFY_RANDOM == claims.DEFAULT_RANDOM
    assert cli.VERIFY_SEED == claims.DEFAULT_SEED


def test_verify_table(capsys):
    # the chapter 5 claims: every assertion below is about them (the whole registry took
    # 236 s here on a loaded 2-core machine and adds no assertion)
    assert main(["verify", "--random", "1", "--seed", "3", "--only", ",".join(CH5)]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].startswith("verdicts: ")      # the table leads with the meanings
    assert "holds-with-correction = not true as printed" in lines[0]
    assert lines[2].split()[:4] == ["claim", "verdict", "meaning", "evidence"]
    for cid in CH5:
        assert any(line.startswith(cid + " ") for line in lines), cid
    verdicts = {line.split()[0]: line.split()[1] for line in lines[4:] if line.strip()
                and not line.startswith(("summary:", "seed "))}
    assert verdicts["lemma5.2"] == "fails"
    assert verdicts["lemma5.1"] == "holds-with-correction"
    assert "--seed 3 --random 1" in out


def test_verify_json_is_one_document(capsys):
    assert main(["verify", "--random", "0", "--only", "lemma5.1,lemma5.2", "--json"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)  # exactly one JSON document on stdout
    assert list(doc) == ["claims"]
    assert [c["id"] for c in doc["claims"]] == ["lemma5.1", "lemma5.2"]
    assert doc["claims"][1]["verdict"] == "fails"
    assert doc["claims"][1]["evidence"]["seed"] == claims.DEFAULT_SEED


@pytest.mark.parametrize(
    "argv",
    [
        ["verify", "--random", "-1"],
        ["verify", "--random", "x"],
        ["verify", "--seed", "-2"],
        ["verify", "--only", "lemma9.9"],
        ["verify", "--only", ","],
    ],
)
def test_verify_bad_input_exits_2(capsys, argv):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("workbench: error: ")
    assert "Traceback" not in captured.err


def test_verify_failing_claim_is_exit_0(capsys, scratch_registry):
    claim("lemma0.2", statement="planted", source="planted")(_fake_dmc_radius_claim)
    assert main(["verify", "--only", "lemma0.2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["claims"][0]["verdict"] == "fails"


def test_verify_raising_check_is_exit_1(capfd, scratch_registry):
    """capfd: with the process executor the claim prints from a worker (fd level)."""
    def boom(rng, n):
        print("noise on stdout")
        raise RuntimeError("worker died")

    claim("lemma0.4", statement="s", source="p")(boom)
    assert main(["verify", "--only", "lemma0.4,lemma5.1", "--random", "0", "--json"]) == 1
    captured = capfd.readouterr()
    doc = json.loads(captured.out)  # still exactly one document, the raised claim marked
    assert [c["id"] for c in doc["claims"]] == ["lemma0.4", "lemma5.1"]
    assert "error" in doc["claims"][0] and "error" not in doc["claims"][1]
    assert "noise on stdout" in captured.err
    assert captured.err.strip().splitlines()[-1].startswith(
        "workbench: failed: claim check lemma0.4 raised: RuntimeError: worker died")


def test_verify_executors_give_the_same_document(capsys):
    """`workbench verify` fans out through workbench.app.parallel; the JSON does not depend on
    it."""
    docs = []
    for extra in (["--executor", "serial"], ["--executor", "process", "--jobs", "2"]):
        assert main(["verify", "--only", "thm7.1,lemma8.2", "--random", "2", "--seed", "3",
                     "--json", *extra]) == 0
        docs.append(json.loads(capsys.readouterr().out))
    assert docs[0] == docs[1]
    assert [c["id"] for c in docs[0]["claims"]] == ["thm7.1", "lemma8.2"]
