"""Order selection by the residual, sec. 3.5.3 and Fig. 3.3 (pp. 47-48).

Case: the sec. 3.6 experiment (studies/ch3_case.py), DMEKF with the STABILISED
tuning, nr = 1, n = 1 .. 12 (Fig. 3.5 names n up to 11).  The residual is the
thesis's J(n) = sum_k [y(k) - H X_hat(k)]^2 with X_hat the filter's one-step
prediction (the DMEKF innovations), over the whole record.  Published: "the
residual decreases to minimum point around n = 8 (Figure 3.3)" without noise and
"with noise, the best model order is n = 7" (sec. 3.6, p. 47).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from studies import ch3_case as case
from workbench.identification import select_order

ID = "ch3.order"
TITLE = "Dual-model order selection by the residual"
SOURCE = "Sec. 3.5.3 (p. 47), sec. 3.6 and Fig. 3.3 (p. 48)"

N_RANGE = tuple(range(1, 13))
PUBLISHED_BEST = {"noisefree": "8", "noisy": "7"}
PHASES = range(10)  # PRBS phases for the spread of the noisy best order


def run(study) -> None:
    study.log("DMEKF tuning (STABILISED, studies/ch3_case.py): "
              + case.tuning_text(case.STABILISED, False)
              + f"; noisy record: R = sigma^2 = {case.NOISE_STD**2:g}.")
    sels = {}
    for label, noisy in (("noisefree", False), ("noisy", True)):
        d = case.experiment(noisy)
        tun = case.tuning_for(case.STABILISED, noisy)
        sel = select_order(d.u, d.y, N_RANGE, nr=case.NR, tuning=tun)
        sels[label] = sel
        p = case.params(noisy, tun, n_range=f"{N_RANGE[0]}..{N_RANGE[-1]}",
                        residual="sum of squared innovations, all samples")
        J = sel.residual
        drops = -np.diff(J) / J[:-1]
        k = int(np.argmax(drops))
        why = (f"residual J(n) = {', '.join(f'{j:.3g}' for j in J)} for n = "
               f"{N_RANGE[0]}..{N_RANGE[-1]}; largest relative drop from n = {N_RANGE[k]} to "
               f"{N_RANGE[k + 1]} ({drops[k]:.0%}). The thesis gives neither the PRBS, the "
               f"data length, the noise level nor the EKF's R.")
        if label == "noisefree":
            why += " Without noise nothing penalises a larger n: J keeps falling as the " \
                   "first-order slow model approximates the third-order tail better."
        study.compare(f"ch3.order.best_n_{label}", PUBLISHED_BEST[label], sel.best_n,
                      quantity="order n minimising the residual", params=p,
                      if_differs="unspecified-in-thesis", note=why)
        study.new(f"ch3.order.residual_{label}", [float(j) for j in J], params=p,
                  quantity="residual J(n), n = 1..12")
    # Variant: the residual after convergence only (k >= N/2), which leaves out the
    # start-up transient that the whole-record sum charges to the larger models.
    late = {}
    for label, sel in sels.items():
        late[label] = np.array([res.residual(case.N // 2) for res in sel.results])
        best = int(sel.n[int(np.argmin(late[label]))])
        study.new(f"ch3.order.best_n_{label}.converged", best,
                  params=case.params(label == "noisy", sel.results[0].tuning,
                                     residual="sum of squared innovations, k >= N/2"),
                  quantity="order n minimising the residual after convergence (variant)")
    rows = [[int(n), float(a), float(b), float(c), float(d)] for n, a, b, c, d in
            zip(N_RANGE, sels["noisefree"].residual, sels["noisy"].residual,
                late["noisefree"], late["noisy"], strict=True)]
    study.table("ch3_order_residual",
                ["n", "J noise-free", f"J noise std {case.NOISE_STD}", "J(k >= N/2) noise-free",
                 f"J(k >= N/2) noise std {case.NOISE_STD}"],
                rows, title="Fig. 3.3 recomputed: residual (sum of squared DMEKF innovations, "
                            f"N = {case.N}) per dual-model order; whole record and k >= N/2")
    # Spread of the noisy best order over PRBS phases (same noise level, other seeds).
    best = []
    tun = case.tuning_for(case.STABILISED, True)
    for s in PHASES:
        d = case.experiment(True, prbs_seed=s, noise_seed=1000 + s)
        best.append(select_order(d.u, d.y, N_RANGE, nr=case.NR, tuning=tun).best_n)
    study.new("ch3.order.best_n_noisy.phases", best,
              params=case.params(True, tun, prbs_seed=f"{PHASES.start}..{PHASES.stop - 1}",
                                 noise_seed="1000 + prbs_seed"),
              quantity="best n per PRBS phase (noisy data)",
              note=f"median {float(np.median(best)):g}, range {min(best)}..{max(best)}")
    _figure(study, sels)


def _figure(study, sels) -> None:
    f, ax = plt.subplots(figsize=(6.4, 4.0))
    for (label, sel), mk in zip(sels.items(), ("o-", "s--"), strict=True):
        name = "no noise" if label == "noisefree" else f"noise std {case.NOISE_STD}"
        ax.semilogy(sel.n, sel.residual, mk, lw=1.2, label=f"{name} (best n = {sel.best_n})")
    ax.set_xlabel("dual-model order n")
    ax.set_ylabel("residual  sum (y - y_hat)^2")
    ax.set_xticks(list(N_RANGE))
    ax.set_title("Fig. 3.3: the effect of model dimension on the residual (DMEKF)", fontsize=10)
    ax.legend()
    f.tight_layout()
    study.figure("fig3_3", f)
