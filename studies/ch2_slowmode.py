"""Sec. 2.6.4 (p. 28), Figs. 2.2 (p. 29), 2.3 (p. 30): slow-mode estimates vs the division point.

Process G(s) = 1/((s+0.2)(s^2+s+1)) (slow overdamped mode + fast oscillatory mode), first-order
slow model S(k) = a S(k-1) + b fitted to S_{n+1}..S_N.  Ts = 0.2 is not repeated in sec. 2.6.4;
it is the Ts of the same process in sec. 2.7.1 (p. 30), with N = 120 ("reaches steady state
within 120 steps").  Estimates are normalised by the true slow-mode values a = exp(-0.2 Ts),
b = G(0) (1 - a) (not printed in sec. 2.6.4; sec. 2.7.1, p. 30, prints them as 0.9608 and 0.1961,
compared in ch2.cases).

Settings the thesis does not state: the estimator (equation-error BLS, which sec. 2.6.2 names,
and output-error LS anchored at S(n) = S_n, the default of ch2.cases; both shown), the range of
n (1..60, so that at least 60 points remain), the noise (uniform, zero mean; the literal
variance 0.1 and a smaller variance 1e-3; seeds 0..4, seed 0 plotted) and the thresholds of the
qualitative checks (stated in each note).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import scipy.signal

from workbench.identification.tail import add_noise, scan_n, suggest_n
from workbench.model import plants

ID = "ch2.slowmode"
TITLE = "Slow-mode DARMA estimates from step response data: division point and noise"
SOURCE = "Sec. 2.6.4 (p. 28), Figs. 2.2 (p. 29), 2.3 (p. 30)"

TS, N_DATA, SLOW_POLE = 0.2, 120, -0.2
PLANT = plants.tf([1.0], np.polymul([1.0, 0.2], [1.0, 1.0, 1.0]), Ts=TS)
N_RANGE = np.arange(1, 61)
N_STATED = 30  # the division point of sec. 2.7
METHODS = {"oe": "output error (anchored)", "ee": "equation error (BLS)"}
NOISE = {"literal": 0.1, "small": 1e-3}  # variances; "literal" is the text's 0.1
SEEDS = range(5)
NOISE_RANGE = slice(9, 60)  # n = 10..60 for the noise statistics


def run(study) -> None:
    S = PLANT.step(N_DATA)
    a_true = float(np.exp(SLOW_POLE * TS))
    b_true = float(PLANT.dcgain()) * (1.0 - a_true)
    clean = {m: scan_n(S, N_RANGE, method=m, N=N_DATA) for m in METHODS}
    for q, true in (("a", a_true), ("b", b_true)):
        fit = clean["oe"].at(N_STATED)
        value = fit.a[0] if q == "a" else fit.b
        ee = clean["ee"].at(N_STATED)
        ee_value = ee.a[0] if q == "a" else ee.b
        study.new(f"{ID}.{q}", value, quantity=f"estimated {q} at n = {N_STATED} (output error)",
                  params={"n": N_STATED, "N": N_DATA, "Ts": TS, "noise": 0},
                  note=f"normalised {value / true:.5f}; true slow mode {q} = {true:.6f} "
                       f"(a = exp(-0.2 Ts), b = G(0)(1 - a)); equation-error BLS gives "
                       f"{ee_value:.6f} ({ee_value / true:.5f})")
    _claims_noise_free(study, S, clean, a_true, b_true)
    noisy = {(lvl, m, seed): scan_n(add_noise(S, var, seed), N_RANGE, method=m, N=N_DATA)
             for lvl, var in NOISE.items() for m in METHODS for seed in SEEDS}
    _claims_noise(study, S, clean, noisy, a_true, b_true)
    std, rise = np.sqrt(NOISE["literal"]), float(S[-1] - S[N_STATED - 1])
    study.log(f"Literal noise level: uniform noise of variance 0.1 is +-{np.sqrt(3) * std:.3f} "
              f"(std {std:.3f}), {100 * std / float(PLANT.dcgain()):.0f} % of the gain and "
              f"{100 * std / rise:.0f} % of the rise over the final stage (S_30 -> S_120). It "
              "drives the equation-error (BLS) estimate of a towards 0 as n grows (errors in the "
              "regressors) and makes b meaningless; the anchored output-error fit keeps a within "
              "about 1 % but b still moves by tens of per cent. The smaller variance 1e-3 shows "
              "the behaviour the text describes for both estimators.")
    _figure_2_2(study, clean, a_true, b_true)
    _figure_2_3(study, clean, noisy, a_true, b_true)


def _settles(scan, idx, true, band) -> int | None:
    """First scanned n from which |estimate / true - 1| <= band for every larger n."""
    values = scan.a[:, 0] if idx == "a" else scan.b
    out = np.abs(values / true - 1.0) > band
    if out[-1]:
        return None
    bad = np.flatnonzero(out)
    return int(scan.n[0] if not bad.size else scan.n[bad[-1] + 1])


def _claims_noise_free(study, S, clean, a_true, b_true) -> None:
    band = 0.02
    parts, ok = [], True
    for m, scan in clean.items():
        na, nb = _settles(scan, "a", a_true, band), _settles(scan, "b", b_true, band)
        ok &= na is not None and (nb is None or na < nb)
        parts.append(f"{m}: a from n = {na}, b from n = {nb if nb is not None else '> 60'}")
    study.qualitative(f"{ID}.fig2_2.a_faster_than_b", bool(ok),
                      quantity="A(q^-1) estimate converges very quickly, B(q^-1) more slowly",
                      params={"band": band, "n": "1..60", "N": N_DATA},
                      note=f"first n after which the normalised estimate stays within "
                           f"{100 * band:g} % of 1: " + "; ".join(parts))
    # the fast mode's envelope at the division point, from the partial fractions of G(s)/s
    r, p, _ = scipy.signal.residue(PLANT.num, np.polymul(PLANT.den, [1.0, 0.0]))
    fast = np.abs(p.imag) > 0
    env = float(np.sum(np.abs(r[fast])))  # |r| + |conj r| = amplitude of the oscillation
    env25 = env * np.exp(p[fast][0].real * 25 * TS) / float(PLANT.dcgain())
    tol = 0.005
    parts, ok = [], True
    for m, scan in clean.items():
        err = np.abs(scan.a[:, 0] / a_true - 1.0)
        late, early = float(np.max(err[scan.n > 25])), float(np.max(err[scan.n <= 25]))
        ok &= late <= tol
        parts.append(f"{m}: max |a/a_true - 1| = {100 * late:.2f} % for n = 26..60 "
                     f"({100 * early:.2f} % for n <= 25), suggest_n (a within 0.3 % / 0.1 % of "
                     f"a(n) for all larger n) = {suggest_n(scan, 3e-3)} / {suggest_n(scan, 1e-3)}")
    study.qualitative(f"{ID}.fig2_2.n_gt_25", bool(ok),
                      quantity="for n > 25 the fast mode is negligible and the AR part is "
                               "estimated correctly",
                      params={"tol": tol, "N": N_DATA},
                      note=f"fast-mode envelope at k = 25 is {100 * env25:.2f} % of the gain; "
                           f"criterion {100 * tol:g} %: " + "; ".join(parts))


def _deviation(noisy, clean, lvl, m, true_a, true_b) -> tuple[float, float]:
    """Mean over seeds of the median (over n = 10..60) change of a/a_true and b/b_true by noise.

    The median keeps the occasional n where the fit of a short, noisy tail jumps from
    deciding the verdict.
    """
    ref = clean[m]
    da, db = [], []
    for seed in SEEDS:
        sc = noisy[lvl, m, seed]
        da.append(np.median(np.abs(sc.a[NOISE_RANGE, 0] - ref.a[NOISE_RANGE, 0])) / true_a)
        db.append(np.median(np.abs(sc.b[NOISE_RANGE] - ref.b[NOISE_RANGE])) / true_b)
    return float(np.mean(da)), float(np.mean(db))


def _claims_noise(study, S, clean, noisy, a_true, b_true) -> None:
    tail_change = float(S[-1] - S[N_STATED - 1])
    for lvl, var in NOISE.items():
        for m in METHODS:
            da, db = _deviation(noisy, clean, lvl, m, a_true, b_true)
            ok = da <= 0.05 and db >= 5 * da
            study.qualitative(
                f"{ID}.fig2_3.{lvl}.{m}", bool(ok),
                quantity="with noise the MA part changes significantly, the AR part only a "
                         f"little ({METHODS[m]})",
                params={"variance": var, "uniform half-width": round(float(np.sqrt(3 * var)), 4),
                        "seeds": len(SEEDS), "n": "10..60"},
                note=f"change of the normalised estimates caused by the noise (median over n, "
                     f"mean of {len(SEEDS)} seeds): AR {100 * da:.2f} %, MA {100 * db:.1f} %; "
                     f"criterion AR <= 5 % and MA >= 5 x AR; noise std {np.sqrt(var):.3g} vs "
                     f"the final-stage rise S_120 - S_30 = {tail_change:.3f}"
                     + ("" if ok or da <= 0.05 else "; the AR estimate is not robust at this "
                        "level either: noise in the regressors biases the equation-error a "
                        "towards 0"))


def _figure_2_2(study, clean, a_true, b_true) -> None:
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    for m, style in (("oe", "k-"), ("ee", "b--")):
        ax1.plot(clean[m].n, clean[m].a[:, 0] / a_true, style, lw=1.1, label=METHODS[m])
        ax2.plot(clean[m].n, clean[m].b / b_true, style, lw=1.1, label=METHODS[m])
    for ax, name in ((ax1, "a / a_true  (A = 1 - a q^-1)"), (ax2, "b / b_true  (B = b q^-1)")):
        ax.axhline(1.0, color="0.6", lw=0.7)
        ax.axvline(25, color="tab:red", ls=":", lw=0.8)
        ax.set_ylabel(name, fontsize=8)
    ax1.legend(loc="lower right", fontsize=8)
    ax1.set_title("Fig. 2.2: normalised estimates vs truncation point (noise free)")
    ax2.set_xlabel(f"truncation point n (N = {N_DATA}, Ts = {TS})")
    fig.tight_layout()
    study.figure("fig2_2", fig)


def _figure_2_3(study, clean, noisy, a_true, b_true) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(8.4, 5.2), sharex=True)
    for col, (lvl, var) in enumerate(NOISE.items()):
        for m, style in (("oe", "k-"), ("ee", "b--")):
            sc = noisy[lvl, m, 0]
            axes[0, col].plot(sc.n, sc.a[:, 0] / a_true, style, lw=1.0, label=METHODS[m])
            axes[1, col].plot(sc.n, sc.b / b_true, style, lw=1.0, label=METHODS[m])
        axes[0, col].plot(clean["oe"].n, clean["oe"].a[:, 0] / a_true, color="0.6", lw=0.8,
                          label="noise free (oe)")
        axes[1, col].plot(clean["oe"].n, clean["oe"].b / b_true, color="0.6", lw=0.8)
        axes[0, col].set_title(f"uniform noise, variance {var:g}"
                               + (" (as in the text)" if lvl == "literal" else ""), fontsize=9)
        axes[1, col].set_xlabel("truncation point n")
    axes[0, 0].set_ylabel("a / a_true")
    axes[1, 0].set_ylabel("b / b_true")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.suptitle("Fig. 2.3: effect of noise on the estimates (seed 0)")
    fig.tight_layout()
    study.figure("fig2_3", fig)
