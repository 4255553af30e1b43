"""Verdicts that override the others (issue 12, items 2, 5, 7): a rank-deficient design
fails, an internally unstable whole loop is never a pass, noisy step data are called
noisy rather than unstable.

References are computed here, independently of the code under test: the dynamic
matrix from the closed-form step response and its numpy SVD rank, a minimal
state-space loop (plant + internal model + an offset-free bias-corrected control law,
the structure of the DMC observer) and the closed-form pole ``e^{p Ts}``, and noise of
a known standard deviation added to a closed-form step response.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.app.review import review
from workbench.app.review.verdicts import EPS, NOISE_RTOL, step_noise, steps_to_show
from workbench.simulation import simulate

# --------------------------------------------------------------------------- item 2
RANK_ONE = """\
[plant]
kind = "mimo"
Ts = 1.0
num = [[[1.0], [1.0]], [[1.0], [1.0]]]
den = [[[5.0, 1], [5.0, 1]], [[5.0, 1], [5.0, 1]]]

[model]
n = 30

[controller]
P = 10
M = 2
lam = {lam}
solve = "{solve}"

[simulation]
steps = 40
setpoint = [1.0, 0.5]
"""
P, M = 10, 2


def _rank_one_dynamic_matrix() -> np.ndarray:
    """``[[T, T], [T, T]]`` with ``T`` the P x M Toeplitz of ``S_k = 1 - e^{-k/5}``."""
    S = 1.0 - np.exp(-np.arange(1, P + 1) / 5.0)
    T = np.zeros((P, M))
    for j in range(M):
        T[j:, j] = S[: P - j]
    return np.block([[T, T], [T, T]])


def _doc(text: str) -> dict:
    return review(tomllib.loads(text), source="test.toml")


def _checks(doc: dict) -> dict:
    return {c["id"]: c for c in doc["checks"]}


def test_rank_one_plant_fails_design_rank_with_advice_and_is_not_simulated():
    A = _rank_one_dynamic_matrix()
    s = np.linalg.svd(A, compute_uv=False)
    rtol = max(A.shape) * np.finfo(float).eps  # the stated rule, max(size) * eps
    ref_rank = int(np.sum(s > rtol * s[0]))
    assert ref_rank == 2 < 2 * M  # two identical inputs

    doc = _doc(RANK_ONE.format(lam=0.0, solve="exact"))
    ctrl = doc["controller"]
    assert ctrl["numerical_rank"] == ctrl["rank"] == ref_rank
    assert ctrl["rank_rtol"] == pytest.approx(rtol, rel=1e-12)
    chk = _checks(doc)
    rank = chk["design_rank"]
    assert rank["status"] == "fail"
    assert f"{rtol:.3g}" in rank["detail"] and "max(size) * eps" in rank["detail"]
    assert "lam > 0" in rank["advice"] and "pinv" in rank["advice"]
    # no simulation with astronomically large inputs is shown
    sim = doc["analyses"]["simulation"]
    assert sim["status"] == "skipped" and "rank deficient" in sim["reason"]
    assert "u" not in sim
    assert chk["offset_free"]["status"] == "skipped"
    assert doc["verdict"]["status"] == "fail"
    for cid in ("nominal_stability", "naive_vs_exact"):
        assert "not meaningful" in chk[cid]["detail"]


@pytest.mark.parametrize("lam, solve", [(0.1, "exact"), (0.0, "pinv")])
def test_the_advice_works_lam_or_pinv(lam, solve):
    A = _rank_one_dynamic_matrix()
    W = np.vstack([A, math.sqrt(lam) * np.eye(2 * M)]) if lam else A
    s = np.linalg.svd(W, compute_uv=False)
    full = bool(np.sum(s > max(W.shape) * np.finfo(float).eps * s[0]) == 2 * M)
    assert full == (lam > 0)
    doc = _doc(RANK_ONE.format(lam=lam, solve=solve))
    chk = _checks(doc)
    assert chk["design_rank"]["status"] == "pass"
    if solve == "pinv":
        assert "pinv" in chk["design_rank"]["detail"]
    u = np.asarray(doc["analyses"]["simulation"]["u"], dtype=float)
    assert np.all(np.isfinite(u)) and np.max(np.abs(u)) < 1e3


def test_compare_does_not_judge_a_rank_deficient_unconstrained_design():
    from workbench.app.compare import compare
    from workbench.app.review import parse

    A = _rank_one_dynamic_matrix()
    s = np.linalg.svd(A, compute_uv=False)
    ref_rank = int(np.sum(s > max(A.shape) * np.finfo(float).eps * s[0]))
    text = RANK_ONE.format(lam=0.0, solve="exact").replace("steps = 40", "steps = 10")
    doc = compare(parse(tomllib.loads(text + "\n[constraints]\ndu = [-1.0, 1.0]\n"), "t.toml"))
    dr = doc["summary"]["design_rank"]
    assert dr["rank_deficient"] and dr["numerical_rank"] == ref_rank
    unc = doc["summary"]["qp"]["unconstrained"]
    assert unc["verdict"] is None and "rank deficient" in unc["verdict_reason"]


# --------------------------------------------------------------------------- item 5
UNSTABLE_PLANT = """\
[plant]
kind = "tf"
num = [1.0]
den = [5.0, {sign}1.0]
Ts = 0.5

[model]
n = 10

[controller]
P = 10
M = 2
lam = 0.1

[observer]
kind = "dmc"

[simulation]
steps = {steps}
setpoint = 1.0
"""
TS, TAU = 0.5, 5.0


def _minimal_dmc_loop(steps: int, e0: float = EPS) -> np.ndarray:
    """Plant ``1/(5s - 1)`` (ZOH: ``x+ = a x + b u``) + an internal model run open loop +
    the offset-free bias-corrected law ``y_m(k+1) = r - (y - y_m)``: the structure of
    the DMC observer, in the coordinates of eq. 6.1 (model state ``x_m`` and the error
    ``e = x_p - x_m``, so that a rounding-level ``e0`` is not lost against ``x_m ~ 1``).

    ``e(k+1) = a e(k)`` whatever the law: the loop matrix is ``[[0, -1], [0, a]]``,
    poles ``0`` and ``a = e^{Ts / 5}``.  Returns ``y(k) - r``.
    """
    a = math.exp(TS / TAU)
    b = a - 1.0  # 1/(5s - 1) = 0.2 / (s - 0.2): b = 0.2 (e^{0.2 Ts} - 1) / 0.2
    xm, e, r = 0.0, e0, 1.0
    err = np.zeros(steps)
    for k in range(steps):
        y = xm + e
        err[k] = y - r
        u = (r - e - a * xm) / b  # y_m(k+1) = r - d, d = y - y_m = e
        xm, e = a * xm + b * u, a * e
    return err


def test_unstable_whole_loop_simulation_is_never_a_pass():
    rho_ref = math.exp(TS / TAU)  # closed form: the plant pole, kept by the DMC observer
    err = _minimal_dmc_loop(1500)
    visible = 1 + int(np.argmax(np.abs(err[1:]) > 1e-3))  # after the setpoint step at k = 0
    assert 200 < visible < 1500 and np.abs(err[-1]) > 1e3  # the loop diverges

    doc = _doc(UNSTABLE_PLANT.format(sign="-", steps=80))
    wl = doc["analyses"]["whole_loop"]
    assert wl["verdict"] == "unstable"
    assert wl["spectral_radius"] == pytest.approx(rho_ref, rel=1e-9)
    chk = _checks(doc)
    off = chk["offset_free"]
    assert off["status"] == "fail"
    need = steps_to_show(rho_ref, 1e-3)
    assert f"shorter than the ~{need} steps" in off["detail"]
    assert abs(need - visible) / visible < 0.15  # the estimate matches the loop
    assert doc["verdict"]["status"] == "fail"
    assert all(c["status"] != "pass" for cid, c in chk.items()
               if cid in ("offset_free", "constraints_in_simulation"))
    assert "whole loop is internally unstable" in chk["nominal_stability"]["detail"]


def test_long_simulation_of_the_same_design_diverges():
    """The 80-step 'pass' was false: the library's own 1500-step run diverges too."""
    from workbench.design import unconstrained
    from workbench.model import plants
    from workbench.model.dualmodel import DualModel

    plant = plants.tf([1.0], [TAU, -1.0])
    model = DualModel.from_plant(plant, 10, Ts=TS, form="incremental")
    res = simulate(unconstrained(model, 10, 2, 0.1), plant, 1500)
    assert not np.all(np.abs(res.ysp - res.y)[-100:] < 1e-3)


def test_stable_counterpart_passes():
    doc = _doc(UNSTABLE_PLANT.format(sign="+", steps=80))
    wl = doc["analyses"]["whole_loop"]
    assert wl["verdict"] == "stable"
    # the DMC observer keeps the plant pole e^{-Ts/5} in the loop
    assert math.exp(-TS / TAU) - 1e-9 <= wl["spectral_radius"] < 1.0
    chk = _checks(doc)
    assert chk["offset_free"]["status"] == "pass"
    assert "whole loop" not in chk["nominal_stability"]["detail"]
    assert doc["verdict"]["status"] in ("pass", "warn")


def test_compare_never_calls_an_internally_unstable_loop_stable():
    from workbench.app.compare import compare
    from workbench.app.review import parse

    text = UNSTABLE_PLANT.format(sign="-", steps=40) + "\n[constraints]\ndu = [-1.0, 1.0]\n"
    doc = compare(parse(tomllib.loads(text), "test.toml"))
    s = doc["summary"]
    assert s["whole_loop"]["verdict"] == "unstable"
    assert s["whole_loop"]["spectral_radius"] == pytest.approx(math.exp(TS / TAU), rel=1e-9)
    for part in (s["qp"]["unconstrained"], s["qp"]["constrained"], s["lp"]):
        assert part["verdict"] == "unstable" and "verdict_reason" in part
    from workbench.app.report.compare_page import summary_rows

    rows = summary_rows(doc)
    assert any(r[0].startswith("whole loop") and "unstable" in r[1] for r in rows)


@settings(max_examples=50, deadline=None)
@given(rho=st.floats(1.0001, 50.0), rtol=st.sampled_from([1e-3, 1e-6, 1.0]))
def test_steps_to_show_is_the_first_k_with_rho_k_eps_above_rtol(rho, rtol):
    k = steps_to_show(rho, rtol)
    assert k is not None
    assert k * math.log(rho) >= math.log(rtol / EPS) - 1e-9
    assert (k - 1) * math.log(rho) < math.log(rtol / EPS) + 1e-9
    assert steps_to_show(1.0, rtol) is None and steps_to_show(0.5, rtol) is None


# --------------------------------------------------------------------------- item 7
def _step_doc(S: np.ndarray) -> str:
    return ('[plant]\nkind = "step"\nTs = 1.0\nS = [' + ", ".join(repr(float(x)) for x in S)
            + ']\n\n[model]\nn = 20\nslow = {fit = 1}\n\n[controller]\nP = 20\nM = 2\n'
            'lam = 0.1\n\n[simulation]\nsteps = 100\nsetpoint = 1.0\n')


SIGMA = 0.003  # 0.3 % of the unit gain


def _clean_step(N: int = 120, tau: float = 10.0) -> np.ndarray:
    return 1.0 - np.exp(-np.arange(1, N + 1) / tau)


def test_noisy_step_data_say_noisy_and_do_not_claim_instability():
    S = _clean_step() + np.random.default_rng(3).normal(0.0, SIGMA, 120)
    doc = _doc(_step_doc(S))
    chk = _checks(doc)
    noise = chk["step_data_noise"]
    assert noise["status"] == "warn" and "noisy" in noise["detail"]
    est = doc["analyses"]["step_noise"]["sigma"]
    assert 0.6 * SIGMA < est < 1.6 * SIGMA
    assert chk["offset_free"]["status"] == "pass"
    assert "dual model" in doc["analyses"]["simulation"]["plant"]
    for c in doc["checks"]:
        text = c["detail"] + c.get("advice", "")
        assert "unstable" not in text and "looks unstable" not in text, c["id"]


def test_clean_step_data_pass():
    doc = _doc(_step_doc(_clean_step()))
    chk = _checks(doc)
    assert chk["step_data_noise"]["status"] == "pass"
    assert doc["analyses"]["step_noise"]["relative"] < NOISE_RTOL
    assert chk["offset_free"]["status"] == "pass"
    assert doc["analyses"]["simulation"]["plant"] == "exact plant of [plant]"


@settings(max_examples=30, deadline=None)
@given(tau=st.floats(3.0, 30.0), log_sigma=st.floats(-3.0, -2.0),
       seed=st.integers(0, 2**31 - 1))
def test_noise_estimate_recovers_a_known_sigma(tau, log_sigma, seed):
    sigma = 10.0 ** log_sigma
    S = _clean_step(200, tau) + np.random.default_rng(seed).normal(0.0, sigma, 200)
    out = step_noise(S, 20)
    assert out["status"] == "done" and out["noisy"]
    assert 0.5 * sigma < out["sigma"] < 2.0 * sigma


@settings(max_examples=30, deadline=None)
@given(tau=st.floats(3.0, 30.0), zeta=st.floats(0.1, 0.9), wn=st.floats(0.2, 1.0))
def test_clean_first_and_second_order_tails_are_not_noisy(tau, zeta, wn):
    k = np.arange(1, 151, dtype=float)
    first = 1.0 - np.exp(-k / tau)
    wd = wn * math.sqrt(1.0 - zeta**2)  # closed-form underdamped unit step
    second = 1.0 - np.exp(-zeta * wn * k) * (np.cos(wd * k)
                                             + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * k))
    for S in (first, second):
        out = step_noise(S, 10)
        if out["status"] == "done":
            assert not out["noisy"], out


def test_a_late_setpoint_change_in_a_stable_loop_is_not_called_unstable():
    """Error larger at the end than at the start (a setpoint step at k = 75 of 80) in a
    loop whose whole-loop poles are stable: a warn that says so, not 'looks unstable'."""
    sp = "[" + ", ".join(["0.0"] * 75 + ["1.0"]) + "]"
    text = UNSTABLE_PLANT.format(sign="+", steps=80).replace("setpoint = 1.0",
                                                             f"setpoint = {sp}")
    doc = _doc(text)
    assert doc["analyses"]["whole_loop"]["verdict"] == "stable"
    off = _checks(doc)["offset_free"]
    assert off["status"] == "warn"
    assert "looks unstable" not in off["detail"] and "not instability" in off["detail"]


def test_compare_runs_noisy_step_data_against_the_dual_model():
    from workbench.app.compare import compare
    from workbench.app.review import parse

    S = _clean_step() + np.random.default_rng(3).normal(0.0, SIGMA, 120)
    text = _step_doc(S).replace("steps = 100", "steps = 40") + "\n[constraints]\ndu = [-1.0, 1.0]\n"
    doc = compare(parse(tomllib.loads(text), "test.toml"))
    assert doc["summary"]["step_noise"]["noisy"]
    assert doc["settings"]["plant"].startswith("the dual model")
    assert doc["summary"]["whole_loop"]["verdict"] == "stable"


def test_constrained_review_of_an_internally_unstable_loop_passes_nothing():
    text = UNSTABLE_PLANT.format(sign="-", steps=40) + "\n[constraints]\ndu = [-1.0, 1.0]\n"
    doc = _doc(text)
    chk = _checks(doc)
    assert chk["observer_stability"]["status"] == "fail"  # e^{Ts/5} > 1 kept by dmc
    for cid in ("offset_free", "constrained_simulation", "constrained_stability",
                "lp_stability"):
        assert chk[cid]["status"] == "fail", cid
        assert "internally unstable" in chk[cid]["detail"], cid
    assert doc["verdict"]["status"] == "fail"


def test_design_reports_rank_and_refuses_only_what_it_cannot_invert():
    from workbench.base.errors import WorkbenchError
    from workbench.design import unconstrained
    from workbench.model import plants
    from workbench.model.dualmodel import DualModel

    g = plants.tf([1.0], [5.0, 1.0])
    two = DualModel.from_plant(plants.mimo([[g, g], [g, g]], Ts=1.0), 30, Ts=1.0,
                               form="incremental")
    ctrl = unconstrained(two, P, M, 0.0)
    A = _rank_one_dynamic_matrix()
    s = np.linalg.svd(A, compute_uv=False)
    assert ctrl.rank_rtol == max(A.shape) * np.finfo(float).eps
    assert ctrl.numerical_rank == int(np.sum(s > ctrl.rank_rtol * s[0])) == 2
    assert ctrl.rank_deficient and ctrl.sigma_ratio == pytest.approx(s[-1] / s[0], abs=1e-15)
    assert not unconstrained(two, P, M, 0.1).rank_deficient
    # one output, two inputs, P = M = 1: W is 1 x 2, no triangular solve exists
    wide = DualModel.from_plant(plants.mimo([[g, g]], Ts=1.0), 10, Ts=1.0, form="incremental")
    with pytest.raises(WorkbenchError, match=r"M: .*numerical rank 1 < 2 at rtol"):
        unconstrained(wide, 1, 1, 0.0)
