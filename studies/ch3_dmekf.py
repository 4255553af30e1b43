"""DMEKF on the sec. 3.6 process: effect of P0 (Figs. 3.1, 3.2), step responses (Figs. 3.4, 3.5).

Case (sec. 3.5.1, 3.6): 1/((s+1)(3s+1)(5s+1)), Ts = 1, PRBS excitation, absolute-input
dual model with a first-order slow model.  Figs. 3.1/3.2: n = 8, P0 = diag(I9, 100 I9, 100)
Var(y) and diag(I9, 500 I9, 500) Var(y), X(0) = y(0) 1, Theta(0) = 0, r(0) = 0.6; the
thesis plots the last parameter (9th, h_9) and the last state (x_9).  Figs. 3.4/3.5:
step responses estimated without and with measurement noise (n = 7, 8, 11 named for
Fig. 3.5).  The figures carry no numbers; the text's statements about them are checked
as qualitative items with the measured evidence.  Figs. 3.1/3.2 are judged on the EKF
in the two-step predictor form the thesis prints (eqs. 3.5-3.8; ``dmekf(...,
form="predictor")``, estimates X^(k), Theta^(k)); the filter form is recorded beside
it as a second reading (``ch3.fig3_*.filter_form.*``, role ``reading``).  Experiment and tunings:
studies/ch3_case.py.
"""

from __future__ import annotations

from dataclasses import replace

import matplotlib.pyplot as plt
import numpy as np

from studies import ch3_case as case
from workbench.analysis.response import settling_index
from workbench.app.report.records import TIE_RTOL, exceeds, strictly_decreasing, trend
from workbench.identification import dmekf, free_response_states
from workbench.identification.ekf import FORMS

ID = "ch3.dmekf"
TITLE = "Dual-model EKF: effect of P0, estimated step responses, robustness, uncertainty"
SOURCE = "Sec. 3.5-3.6, Figs. 3.1, 3.2 (p. 45-46), 3.4, 3.5 (p. 48-49)"

N_FIG31 = 8
#: Sec. 3.5.1 text on Figs. 3.1 / 3.2 (steps).
PUBLISHED_PARAM_STEPS = {"fig3_1": 100, "fig3_2": 50}
PUBLISHED_STATE_STEPS = 40
FIG34_N = (2, 4, 6, 8, 11)
FIG35_N = (7, 8, 11)  # "the best model order is n = 7 ... n = 8 and n = 11 move away"
BAND = 0.05  # settling band (relative) used for the convergence statements
ROBUST_SEEDS = range(20)
ROBUST_N = 8


def _settle(traj: np.ndarray) -> int:
    """First sample k after which the estimate stays within BAND of its final value."""
    return settling_index(traj, final=float(traj[-1]), band=BAND) - 1


def _settle_err(err: np.ndarray, scale: float) -> int:
    """First sample k after which |err| <= BAND * scale for good."""
    out = np.flatnonzero(np.abs(err) > BAND * scale)
    return 0 if out.size == 0 else int(out[-1]) + 1


def run(study) -> None:
    study.log("Tunings. THESIS: " + case.tuning_text(case.THESIS, False)
              + " (noisy data: R = sigma^2). STABILISED: "
              + case.tuning_text(case.STABILISED, False)
              + ". Figs. 3.1/3.2 use the thesis's P0 literally; Figs. 3.4/3.5, the order "
                "selection and the comparison use STABILISED (see the robustness table).")
    _fig3_1_3_2(study)
    _robustness(study)
    _fig3_4(study)
    _fig3_5(study)


# ------------------------------------------------------------------- Figs. 3.1 / 3.2
def _paths(res, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(h_9, r, x_9) at each sample k: the estimate available at k.

    Predictor form: ``X^(k), Theta^(k)`` of eqs. 3.5-3.6 (``Z(k|k-1)``, ``Z_prior``);
    filter form: ``Z(k|k)``.
    """
    Z = res.Z_prior if res.form == "predictor" else res.Z
    m = n + 1
    return Z[:, m + n], Z[:, -1], Z[:, n]


def _fig3_1_3_2(study) -> None:
    """Figs. 3.1 / 3.2 judged on the printed predictor form; the filter form beside it."""
    n = N_FIG31
    data = case.experiment(noisy=False)
    X_true = free_response_states(case.PROCESS, data.u, n)[:, n]
    h_true = float(case.PROCESS.impulse(n + 1)[n])
    for form in FORMS:
        printed = form == "predictor"
        tag = "" if printed else ".filter_form"
        role = "printed" if printed else "reading"
        what = ("the printed two-step predictor form (eqs. 3.5-3.8)" if printed else
                "second reading: the filter (measurement / time update) form")
        runs = {}
        for fig, w in (("fig3_1", 100.0), ("fig3_2", 500.0)):
            tun = replace(case.THESIS, P0=(1.0, w, w))
            res = dmekf(data.u, data.y, n, nr=case.NR, tuning=tun, form=form)
            h9, r, x9 = _paths(res, n)
            xerr = x9 - X_true
            k = {"h9": _settle(h9), "r": _settle(r),
                 "x9": _settle_err(xerr, float(np.max(np.abs(X_true))))}
            runs[fig] = dict(res=res, h9=h9, r=r, x9=x9, k=k, w=w,
                             xvar=float(np.max(np.abs(xerr[:100]))))
            p = {**case.params(False, tun, n=n, band=BAND), "form": form}
            for name, val in k.items():
                study.new(f"ch3.{fig}{tag}.{name}.settling", val, params=p, role=role,
                          quantity=f"samples until the {name} estimate stays within {BAND:.0%} "
                                   + ("of its final value" if name != "x9" else
                                      "(of max|x9|) of the true free-response state"),
                          note=what)
            study.new(f"ch3.{fig}{tag}.h9.final", float(h9[-1]), params=p, role=role,
                      quantity="final h_9 estimate", note=f"{what}; true h_9 = {h_true:.4f}; "
                      "the first-order slow model biases it")
            study.new(f"ch3.{fig}{tag}.r.final", float(r[-1]), params=p, role=role,
                      quantity="final r estimate",
                      note=f"{what}; slowest pole exp(-1/5) = {case.SLOW_POLE:.4f}; max r "
                           f"over the run {float(np.max(r)):.3f}")
        a, b = runs["fig3_1"], runs["fig3_2"]
        lim = PUBLISHED_PARAM_STEPS["fig3_1"]
        study.qualitative(
            f"ch3.fig3_1{tag}.params_converge_100",
            passed=bool(max(a["k"]["h9"], a["k"]["r"]) <= lim), role=role,
            quantity="Fig. 3.1: 'the parameter estimates converge within 100 steps'",
            params={"P0": "diag(I, 100 I, 100) Var(y)", "band": BAND, "form": form},
            note=f"{what}: h_9 settles at k = {a['k']['h9']}, r at k = {a['k']['r']} (within "
                 f"{BAND:.0%} of their final values)")
        study.qualitative(
            f"ch3.fig3_1{tag}.state_converges_40", role=role,
            passed=bool(a["k"]["x9"] < PUBLISHED_STATE_STEPS and a["k"]["x9"] < a["k"]["h9"]),
            quantity="Fig. 3.1: 'the state estimate converges much faster (< 40 steps)'",
            params={"P0": "diag(I, 100 I, 100) Var(y)", "band": BAND, "form": form},
            note=f"{what}: x_9 error stays within {BAND:.0%} of max|x_9| from k = "
                 f"{a['k']['x9']} on (h_9 from k = {a['k']['h9']})")
        lim2 = PUBLISHED_PARAM_STEPS["fig3_2"]
        study.qualitative(
            f"ch3.fig3_2{tag}.params_converge_50", role=role,
            passed=bool(max(b["k"]["h9"], b["k"]["r"]) <= lim2),
            quantity="Fig. 3.2 (P0 weights 500): 'the parameter estimate converges faster "
                     "(< 50 steps)'",
            params={"P0": "diag(I, 500 I, 500) Var(y)", "band": BAND, "form": form},
            note=f"{what}: h_9 settles at k = {b['k']['h9']} (P0 100: {a['k']['h9']}), r at "
                 f"k = {b['k']['r']} (P0 100: {a['k']['r']})")
        larger = trend([a["xvar"], b["xvar"]], rtol=TIE_RTOL)[0] > 0
        study.qualitative(
            f"ch3.fig3_2{tag}.larger_state_variation", passed=bool(larger), role=role,
            quantity="Fig. 3.2: faster parameter convergence 'at the expense of larger "
                     "variations in the state estimates'",
            params={"window": "k < 100", "form": form, "tie_rtol": TIE_RTOL},
            note=f"{what}: max |x9_hat - x9| over k < 100: {b['xvar']:.3f} (P0 500) vs "
                 f"{a['xvar']:.3f} (P0 100) (records.trend, ties within {TIE_RTOL:g} relative)")
        if printed:
            for fig, run_ in runs.items():
                _plot_p0(study, fig, run_, X_true, h_true)


def _plot_p0(study, fig: str, run_: dict, X_true: np.ndarray, h_true: float) -> None:
    K = 200
    k = np.arange(K)
    w = run_["w"]
    f, axes = plt.subplots(3, 1, figsize=(6.4, 6.4), sharex=True)
    axes[0].axhline(h_true, color="k", lw=1.2, label="true h_9")
    axes[0].plot(k, run_["h9"][:K], "b:", lw=1.4, label="estimate")
    axes[0].set_ylabel("h_9")
    axes[1].axhline(case.SLOW_POLE, color="k", lw=1.2, label="slowest pole e^-0.2")
    axes[1].plot(k, run_["r"][:K], "b:", lw=1.4, label="estimate")
    axes[1].set_ylabel("r")
    axes[2].plot(k, X_true[:K], "k-", lw=1.2, label="true x_9 = y(k+8|k)")
    axes[2].plot(k, run_["x9"][:K], "b:", lw=1.4, label="estimate")
    axes[2].set_ylabel("x_9")
    axes[2].set_xlabel("sample k")
    for ax in axes:
        ax.legend(loc="upper right", fontsize=7)
    lo, hi = np.percentile(run_["h9"][:K], [1, 99])
    axes[0].set_ylim(min(lo, h_true) - 0.05, max(hi, h_true) + 0.05)
    num = fig[-1]
    axes[0].set_title(f"Fig. 3.{num}: effect of P0 = diag(I9, {w:g} I9, {w:g}) Var(y), "
                      f"n = {N_FIG31}, no noise")
    f.tight_layout()
    study.figure(fig, f)


# ------------------------------------------------------------------- robustness
def _robustness(study) -> None:
    """Convergence of the DMEKF over PRBS phases for three tunings (n = 8)."""
    variants = {
        "plain": replace(case.THESIS, joseph=False, R_rel=1e-6),
        "thesis": case.THESIS,
        "stabilised": case.STABILISED,
    }
    rows = []
    for noisy in (False, True):
        datas = [case.experiment(noisy, prbs_seed=s, noise_seed=1000 + s) for s in ROBUST_SEEDS]
        for name, base in variants.items():
            tun = base if (name == "plain" and not noisy) else case.tuning_for(base, noisy)
            if name == "plain" and noisy:
                tun = replace(base, R=1e-6 * case.NOISE_STD**2)
            ok = above = 0
            errs = []
            for d in datas:
                res = dmekf(d.u, d.y, ROBUST_N, nr=case.NR, tuning=tun)
                r_path = res.Theta_path[:, -1]
                with np.errstate(over="ignore", invalid="ignore"):
                    S = res.step(case.HORIZON) if res.finite else None
                err = case.rmse(S) if S is not None else float("inf")
                errs.append(err)
                above += bool(np.nanmax(r_path) > 1.0) if res.finite else 1
                ok += bool(res.finite and 0 < res.r[0] < 1 and err < 0.05)
            label = "noisy" if noisy else "noisefree"
            p = case.params(noisy, tun, n=ROBUST_N, prbs_seed=f"{ROBUST_SEEDS.start}.."
                            f"{ROBUST_SEEDS.stop - 1}", criterion="finite, 0 < r < 1, "
                            "step RMSE < 0.05")
            if noisy:
                p["noise_seed"] = "1000 + prbs_seed"
            study.new(f"ch3.dmekf.robustness.{name}.{label}.converged", ok, params=p,
                      quantity=f"runs converged out of {len(datas)} PRBS phases",
                      note=f"{above} runs had r > 1 at some sample; median step RMSE "
                           f"{np.median(errs):.4g}")
            rows.append([name, label, ok, len(datas), above, float(np.median(errs))])
    study.table("ch3_dmekf_robustness",
                ["tuning", "data", "converged", "runs", "r > 1 at some k", "median RMSE"],
                rows, title="DMEKF (n = 8) over 20 PRBS phases: plain = standard update, "
                            "R = 1e-6 Var(y); thesis = P0 (1, 100, 100), Joseph, honest R; "
                            "stabilised = P0 (1, 100, 0.1), Joseph, honest R, |r| < 1")

    # The noise-free R stand-in: innovation power left at convergence by the slow model.
    d = case.experiment(False)
    res = dmekf(d.u, d.y, ROBUST_N, nr=case.NR, tuning=case.STABILISED)
    ratio = float(np.mean(res.e[case.N // 2:] ** 2) / res.var_y)
    study.new("ch3.dmekf.noisefree.innovation_power", ratio,
              params=case.params(False, case.STABILISED, n=ROBUST_N, window="k >= N/2"),
              quantity="mean squared innovation / Var(y) at convergence (noise-free data)",
              note=f"the noise-free tunings use R = {case.THESIS.R_rel:g} Var(y)")


# ------------------------------------------------------------------- Figs. 3.4 / 3.5
def _fig3_4(study) -> None:
    d = case.experiment(False)
    tun = case.tuning_for(case.STABILISED, False)
    curves = {}
    for n in FIG34_N:
        res = dmekf(d.u, d.y, n, nr=case.NR, tuning=tun)
        curves[n] = res.step(case.HORIZON)
        study.new(f"ch3.fig3_4.n{n}.rmse", case.rmse(curves[n]),
                  params=case.params(False, tun, n=n, horizon=case.HORIZON),
                  quantity="RMS error of the estimated step response (S_1..S_60)",
                  note=f"r = {float(res.r[0]):.4f}; projected updates: "
                       f"{int(res.projected.sum())}")
        if n == 8:
            study.new("ch3.dmekf.noisefree.n8.r", float(res.r[0]),
                      params=case.params(False, tun, n=n),
                      quantity="converged slow-model coefficient r (noise-free, n = 8)",
                      note=f"slowest process pole {case.SLOW_POLE:.4f}")
    errs = [case.rmse(curves[n]) for n in FIG34_N]
    study.qualitative(
        "ch3.fig3_4.closer_with_n", passed=bool(strictly_decreasing(errs)),
        quantity="Fig. 3.4: without noise the estimated step response moves closer to the "
                 "true one as the model order increases",
        params={"n": list(FIG34_N)},
        note="RMSE " + ", ".join(f"n={n}: {e:.4f}" for n, e in zip(FIG34_N, errs, strict=True)))
    _plot_steps(study, "fig3_4", curves, "Fig. 3.4: step response coefficients using DMEKF, "
                "no noise")


def _fig3_5(study) -> None:
    d = case.experiment(True)
    tun = case.tuning_for(case.STABILISED, True)
    curves, bands = {}, {}
    for n in FIG35_N:
        res = dmekf(d.u, d.y, n, nr=case.NR, tuning=tun)
        curves[n] = res.step(case.HORIZON)
        bands[n] = res.step_interval(case.HORIZON, 0.95)
        p = case.params(True, tun, n=n, horizon=case.HORIZON)
        study.new(f"ch3.fig3_5.n{n}.rmse", case.rmse(curves[n]), params=p,
                  quantity="RMS error of the estimated step response (S_1..S_60)",
                  note=f"r = {float(res.r[0]):.4f}")
        lo, hi = bands[n]
        inside = float(np.mean((case.TRUE_STEP >= lo) & (case.TRUE_STEP <= hi)))
        study.new(f"ch3.fig3_5.n{n}.band_coverage", inside, params=p,
                  quantity="fraction of the true S_1..S_60 inside the 95 % band (delta method "
                           "on P_Theta)",
                  note=f"mean band half-width {float(np.mean(hi - lo) / 2):.4f}")
        if n == 8:
            rlo, rhi = res.interval(0.95)
            study.new("ch3.dmekf.noisy.n8.r_interval", [float(rlo[-1]), float(rhi[-1])],
                      params=p, quantity="95 % interval of r from P_k (sec. 3.5.2)",
                      note=f"r = {float(res.r[0]):.4f}; slowest pole {case.SLOW_POLE:.4f}")
            h_true = case.PROCESS.impulse(n + 1)
            rows = [[f"h_{i + 1}", float(res.Theta[i]), float(rlo[i]), float(rhi[i]),
                     float(h_true[i])] for i in range(n + 1)]
            rows.append(["r", float(res.r[0]), float(rlo[-1]), float(rhi[-1]), case.SLOW_POLE])
            study.table("ch3_dmekf_theta_n8", ["parameter", "estimate", "lower 95 %",
                                               "upper 95 %", "true h_i / slowest pole"],
                        rows, title="DMEKF parameter estimates and 95 % intervals, n = 8, "
                                    f"noise std {case.NOISE_STD}")
    errs = {n: case.rmse(c) for n, c in curves.items()}
    study.qualitative(
        "ch3.fig3_5.n7_best", passed=bool(exceeds(errs[8], errs[7]) and exceeds(errs[11], errs[7])),
        quantity="Fig. 3.5: with noise n = 7 is best; n = 8 and n = 11 move away from the "
                 "true step response",
        params=case.params(True, tun, horizon=case.HORIZON),
        note="RMSE " + ", ".join(f"n={n}: {e:.4f}" for n, e in errs.items()))
    _plot_steps(study, "fig3_5", curves, "Fig. 3.5: step response coefficients using DMEKF, "
                f"noise std {case.NOISE_STD}", band=(7, bands[7]))


def _plot_steps(study, name: str, curves: dict, title: str, band=None) -> None:
    i = np.arange(1, case.HORIZON + 1)
    f, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(i, case.TRUE_STEP, "k-", lw=1.8, label="true")
    styles = ["--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1))]
    for (n, S), ls in zip(curves.items(), styles, strict=False):
        ax.plot(i, S, ls=ls, lw=1.2, label=f"DMEKF n = {n}")
    if band is not None:
        n, (lo, hi) = band
        ax.fill_between(i, lo, hi, color="tab:blue", alpha=0.15, label=f"95 % band, n = {n}")
    ax.set_xlabel("sample i")
    ax.set_ylabel("S_i")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    f.tight_layout()
    study.figure(name, f)
