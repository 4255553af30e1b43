"""DMEKF vs LRPI vs BLS, sec. 3.6 and Fig. 3.6 (pp. 48-50).

Case: the sec. 3.6 experiment (studies/ch3_case.py).  "For a fair comparison, a
low order dual-model, n = 1, is used": DMEKF with 3 unknowns (h_1, h_2, r) and 2
output predictions; LRPI with first-order A and B (a_1, b_0, b_1; delay 1) and
N2 = 2; BLS with the same first-order A and B.  The three model classes coincide
(h_1 q^-1 + (h_2 - r h_1) q^-2) / (1 - r q^-1), so only the criterion differs.
Published: "Even with a model order less than optimal, DMEKF gives much better
estimation, due to its control relevant formulation."  The figure has no numbers;
the error measure is the RMS difference of S_1..S_60 from the true step response.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from studies import ch3_case as case
from workbench.app.report.records import exceeds
from workbench.identification import bls, dmekf, lrpi

ID = "ch3.compare"
TITLE = "DMEKF, LRPI and BLS step responses compared (n = 1)"
SOURCE = "Sec. 3.6, Fig. 3.6 (p. 50)"

N_DMEKF = 1
NA, NB, DELAY = 1, 1, 1
N2 = 2


def run(study) -> None:
    curves = {}
    for noisy in (False, True):
        d = case.experiment(noisy)
        tun = case.tuning_for(case.STABILISED, noisy)
        models = {
            "bls": bls(d.u, d.y, NA, NB, DELAY),
            "lrpi": lrpi(d.u, d.y, NA, NB, DELAY, N2=N2),
        }
        est = dmekf(d.u, d.y, N_DMEKF, nr=case.NR, tuning=tun)
        S = {k: m.step(case.HORIZON) for k, m in models.items()}
        S["dmekf"] = est.step(case.HORIZON)
        err = {k: case.rmse(v) for k, v in S.items()}
        tag = "" if not noisy else "noisy."
        base = case.params(noisy, horizon=case.HORIZON)
        study.new(f"ch3.fig3_6.{tag}rmse.bls", err["bls"],
                  params={**base, "na": NA, "nb": NB, "delay": DELAY},
                  quantity="RMS error of the BLS step response (S_1..S_60)",
                  note=f"a, b0, b1 = {_fmt(models['bls'].params)}")
        study.new(f"ch3.fig3_6.{tag}rmse.lrpi", err["lrpi"],
                  params={**base, "na": NA, "nb": NB, "delay": DELAY, "N1": 1, "N2": N2},
                  quantity="RMS error of the LRPI step response (S_1..S_60)",
                  note=f"a, b0, b1 = {_fmt(models['lrpi'].params)}; "
                       f"{models['lrpi'].info['optimizer']}, {models['lrpi'].info['nfev']} "
                       f"evaluations")
        study.new(f"ch3.fig3_6.{tag}rmse.dmekf", err["dmekf"],
                  params={**case.params(noisy, tun, horizon=case.HORIZON), "n": N_DMEKF},
                  quantity="RMS error of the DMEKF step response (S_1..S_60)",
                  note=f"h1, h2, r = {_fmt(est.Theta)}")
        study.qualitative(
            f"ch3.fig3_6.{tag}dmekf_best",
            passed=bool(exceeds(err["lrpi"], err["dmekf"]) and exceeds(err["bls"], err["dmekf"])),
            quantity="'DMEKF gives much better estimation' than LRPI (N2 = 2) and BLS, "
                     "n = 1" + (" (noisy data)" if noisy else ""),
            params={**base, "n": N_DMEKF, "N2": N2},
            note=f"RMSE DMEKF {err['dmekf']:.4f}, LRPI {err['lrpi']:.4f}, BLS "
                 f"{err['bls']:.4f}; gains S_60: DMEKF {S['dmekf'][-1]:.3f}, LRPI "
                 f"{S['lrpi'][-1]:.3f}, BLS {S['bls'][-1]:.3f} (true "
                 f"{case.TRUE_STEP[-1]:.3f})")
        if not noisy:
            curves = S
    study.log(f"DMEKF tuning: {case.tuning_text(case.STABILISED, False)} (noisy record: "
              f"R = sigma^2 = {case.NOISE_STD**2:g}). LRPI: min sum_k sum_(j=1..{N2}) "
              "[y(k+j) - y_hat(k+j|k)]^2 by scipy.optimize.least_squares (Levenberg-Marquardt, "
              "analytic Jacobian), started at the BLS estimate.")
    _figure(study, curves)


def _fmt(v) -> str:
    return ", ".join(f"{float(x):.4f}" for x in np.ravel(v))


def _figure(study, S) -> None:
    i = np.arange(1, case.HORIZON + 1)
    f, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(i, case.TRUE_STEP, "k-", lw=1.8, label="true")
    ax.plot(i, S["dmekf"], "b--", lw=1.3, label=f"DMEKF (n = {N_DMEKF})")
    ax.plot(i, S["lrpi"], "g-.", lw=1.3, label=f"LRPI (N2 = {N2})")
    ax.plot(i, S["bls"], "r:", lw=1.5, label="BLS")
    ax.set_xlabel("sample i")
    ax.set_ylabel("S_i")
    ax.set_title("Fig. 3.6: a comparison of DMEKF, LRPI and BLS (first-order models, "
                 "no noise)", fontsize=10)
    ax.legend(loc="lower right")
    f.tight_layout()
    study.figure("fig3_6", f)
