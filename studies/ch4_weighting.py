"""Matrix weighting, sec. 4.4.2: eqs. 4.10-4.11 and Fig. 4.2 (pp. 59-62).

Case: the Table 4.1 process, P = 20.  Fig. 4.2 shows the condition number of the
matrix that is inverted, A^T A + lam I (top, gamma_s = 0) and
A^T A + gamma_s A_s^T A_s (bottom, lam = 0), with A_s the steady-state gain row
of eq. 4.9.  The thesis does not say which M the figure uses; M = 2, 3, 4 and 20
are drawn.  Eq. 4.11 example: C0 = 1e5, C_max = 50 gives "lam > 1.35".
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from studies.cases import TABLE_4_1_PROCESS as PROCESS
from workbench import design

ID = "ch4.weighting"
TITLE = "Control and steady-state weighting and the condition number"
SOURCE = "Sec. 4.4.2, eqs. 4.10-4.11 (p. 60), Fig. 4.2 (p. 62)"

P = 20
EXAMPLE_C0, EXAMPLE_CMAX = 1e5, 50.0
PUBLISHED_LAM = "1.35"  # "the control weighting should be lam > 1.35"
WEIGHTS = np.logspace(-4, 2, 61)
FIG_M = (2, 3, 4, 20)


def run(study) -> None:
    # Eq. 4.11 needs S_min, which the example does not give.
    implied_smin = float(np.sqrt(1.35 * (EXAMPLE_CMAX**2 - 1) / (EXAMPLE_C0**2 - EXAMPLE_CMAX**2)))
    study.compare(f"{ID}.eq4_11.lam", PUBLISHED_LAM, None,
                  quantity="lam from eq. 4.11 for C0 = 1e5, C_max = 50",
                  params={"C0": EXAMPLE_C0, "C_max": EXAMPLE_CMAX},
                  if_differs="unspecified-in-thesis",
                  note=f"eq. 4.11 needs S_min, not stated; lam = 1.35 implies S_min = "
                       f"{implied_smin:.3e} (S_max = {implied_smin * EXAMPLE_C0:.1f})")
    study.new(f"{ID}.eq4_11.S_min_implied", implied_smin,
              quantity="S_min that makes the example's lam = 1.35",
              params={"C0": EXAMPLE_C0, "C_max": EXAMPLE_CMAX})
    S = PROCESS.step(P)
    A_s_gain = float(PROCESS.dcgain())
    for M in (3, 4):
        A = design.dynamic_matrix(S, P, M)
        lam = design.lam_for_cond(EXAMPLE_CMAX, A=A)
        achieved = design.cond_lam(A, lam)
        study.qualitative(f"{ID}.eq4_11.M{M}.achieves_cmax", passed=abs(achieved - 50) < 1e-6,
                          quantity="Cond(A, lam) after lam from eq. 4.11",
                          params={"P": P, "M": M, "C_max": EXAMPLE_CMAX},
                          note=f"cond(A) = {design.cond(A):.2f}, lam = {lam:.4g}, "
                               f"Cond(A, lam) = {achieved:.6f}")
    _figure_4_2(study, S, A_s_gain)


def _figure_4_2(study, S, gain: float) -> None:
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True)
    lam_monotone, gs_slower = True, True
    evidence, gs_improves = [], {}
    for M in FIG_M:
        A = design.dynamic_matrix(S, P, M)
        A_s = gain * np.ones((1, M))
        c_lam = np.array([design.cond_weighted(A, lam=w) for w in WEIGHTS])
        c_gs = np.array([design.cond_weighted(A, gamma_s=w, A_s=A_s) for w in WEIGHTS])
        lam_monotone &= bool(np.all(np.diff(c_lam) <= 1e-9 * c_lam[:-1]))
        gs_slower &= bool(np.all(c_gs >= c_lam * (1 - 1e-9)))
        best = int(np.argmin(c_gs))
        gs_improves[M] = (bool(c_gs[best] < c_gs[0]), WEIGHTS[best], c_gs[best] / c_gs[0],
                          c_gs[-1] / c_gs[0])
        evidence.append(f"M={M}: cond(A^T A) {c_lam[0]:.3g} -> {c_lam[-1]:.3g} with lam, "
                        f"-> {c_gs[-1]:.3g} with gamma_s (at 100)")
        top.loglog(WEIGHTS, c_lam, label=f"M = {M}")
        bottom.loglog(WEIGHTS, c_gs, label=f"M = {M}")
    study.qualitative(f"{ID}.fig4_2.lam_improves", passed=lam_monotone,
                      quantity="cond(A^T A + lam I) non-increasing in lam",
                      params={"P": P, "M": list(FIG_M)}, note="; ".join(evidence))
    study.qualitative(f"{ID}.fig4_2.gamma_s_slower", passed=gs_slower,
                      quantity="gamma_s improves cond less than lam at every equal weight",
                      params={"P": P, "M": list(FIG_M)},
                      note="A_s^T A_s = S_ss^2 11^T is rank one: it can lift one direction only")
    study.qualitative(f"{ID}.fig4_2.gamma_s_improves",
                      passed=all(v[0] for v in gs_improves.values()),
                      quantity="some gamma_s > 0 lowers cond(A^T A + gamma_s A_s^T A_s)",
                      params={"P": P, "M": list(FIG_M)},
                      note="text: 'as gamma_s increases, the condition of A+ improves'; it does "
                           "only up to a point, then the rank-one term dominates; per M: "
                           + "; ".join(f"M={m}: best x{r:.2g} at gamma_s={w:.2g}, x{e:.2g} at 100"
                                       for m, (_, w, r, e) in gs_improves.items()))
    top.set_ylabel("cond(A^T A + lam I)")
    top.set_title("Fig. 4.2: effect of lam (gamma_s = 0) ...")
    bottom.set_ylabel("cond(A^T A + gamma_s A_s^T A_s)")
    bottom.set_xlabel("weight (lam, top; gamma_s, bottom)")
    bottom.set_title("... and of gamma_s (lam = 0)")
    for ax in (top, bottom):
        ax.legend(fontsize=8)
        ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    study.figure("fig4_2", fig)
