"""Sec. 8.5.1 (OCR lines ~4090-4130): dynamic tuning of the fractional horizon, eq. 8.8.

Case: the process of Table 4.1, exact dual model n = 20, P = 20, lam = 0;
alpha_k = 1 - (2/pi) arctan(|d_k|^eta) with eta = 0.2 and d_k = y_k - y_k^m;
"gain mismatch added (from 1.0 to 3.0) at step 124".

Not stated in the thesis, taken here (REPRODUCTION.md and the library docstring):

* feedback: DMC output bias (the residual d_k is the bias);
* the bounding pair: the text of sec. 8.5 names none.  Two are run, each
  labelled: M = 1 / M = 2 (the adjacent pair of eq. 8.6 and of the sec. 8.3.3
  example) and M = 1 / M = 3 (controllers 1 and 2 of the sec. 8.4 example);
* setpoint: a unit step at k = 0; 300 samples;
* the gain multiplies the plant's absolute input from k = 124 on (so the output
  of the plant at rest moves to three times its value);
* a residual at or below 1e-9 counts as 0 (rounding floor of the tuning module:
  with eta = 0.2, rounding noise of 1e-13 would otherwise give alpha = 0.998).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from studies.cases import TABLE_4_1_PROCESS as PROCESS
from workbench.analysis import fractional
from workbench.design import fractional as fx
from workbench.design import tuning
from workbench.loop.plant import Mismatch
from workbench.model.dualmodel import DualModel
from workbench.simulation import simulate

ID = "ch8.dynamic"
TITLE = "Dynamic tuning of the fractional horizon from the model residual"
SOURCE = "Sec. 8.5.1, eq. 8.8, Figs. 8.8-8.10"

N, P, LAM = 20, 20, 0.0
ETA = 0.2                       # "where eta = 0.2"
GAIN_BEFORE, GAIN_AFTER, GAIN_AT = 1.0, 3.0, 124   # "from 1.0 to 3.0 at step 124" (absolute)
FIG8_8_ETAS = (0.5, 1.0, 5.0, 0.2)                 # curves of Fig. 8.8
PAIRS = {"M1_M2": (1, 2), "M1_M3": (1, 3)}
STEPS, SETPOINT = 300, 1.0


def run(study) -> None:
    model = DualModel.exact(PROCESS, n=N)
    # relative gain error Delta k per step: 1 -> 3 (absolute) is 0 -> 2, exactly
    g = tuning.gain_step(STEPS, GAIN_AT, GAIN_BEFORE - 1.0, GAIN_AFTER - 1.0)
    _fig8_8(study)
    runs = {}
    for name, (m, n) in PAIRS.items():
        fr = fx.fractional(model, P, m, n, lam=LAM)
        kw = dict(setpoint=SETPOINT, mismatch=Mismatch(gain=g))
        runs[name] = dict(
            tuned=simulate(tuning.TunedAlpha(fr, eta=ETA), PROCESS, STEPS, **kw),
            slow=simulate(tuning.TunedAlpha(fr, alpha=0.0), PROCESS, STEPS, **kw),
            fast=simulate(tuning.TunedAlpha(fr, alpha=1.0), PROCESS, STEPS, **kw),
            fr=fr,
        )
        _records(study, name, m, n, runs[name])
    _fig8_9(study, runs)
    _fig8_10(study, runs)


def _ise_after(r) -> float:
    return float(np.sum((r.ysp - r.y)[GAIN_AT:] ** 2))


def _records(study, name, m, n, rr) -> None:
    tuned, slow, fast, fr = rr["tuned"], rr["slow"], rr["fast"], rr["fr"]
    params = {"P": P, "lam": LAM, "pair": f"M = {m} / M = {n}", "eta": ETA,
              "gain": f"{GAIN_BEFORE:g} -> {GAIN_AFTER:g} at k = {GAIN_AT}",
              "setpoint": SETPOINT, "steps": STEPS, "feedback": "DMC bias"}
    rid = "ch8.dyn.alpha_after_mismatch" + ("" if name == "M1_M2" else f".{name}")
    ra = fractional.robust_alpha(fr, [GAIN_AFTER / GAIN_BEFORE - 1.0],
                                 alphas=np.linspace(0, 1, 101))
    bad = np.flatnonzero(ra.rho[:, 0] >= 1.0)
    a_ok = ra.alphas[bad[0] - 1] if bad.size else 1.0
    study.new(rid, float(np.mean(tuned.alpha[GAIN_AT:])), params=params,
              quantity=f"mean alpha over k >= {GAIN_AT} (pair M = {m} / M = {n})",
              note=f"alpha before the change: min {tuned.alpha[:GAIN_AT].min():.6f}; at k = "
                   f"{GAIN_AT}..{GAIN_AT + 4}: "
                   + ", ".join(f"{a:.3f}" for a in tuned.alpha[GAIN_AT:GAIN_AT + 5])
                   + f"; final {tuned.alpha[-1]:.4f}; the frozen alpha-controller is stable "
                     f"under gain x{GAIN_AFTER:g} (exact spectral radius, eq. 6.1 DMC loop) for "
                     f"every alpha of the 0.01 grid up to {a_ok:.2f}"
                     + (f" and unstable at {ra.alphas[bad[0]]:.2f}" if bad.size else ""))
    end = np.abs(tuned.y[-30:] - SETPOINT).max()
    settled = bool(end < 0.02)
    study.qualitative(
        f"ch8.dyn.{name}.robust_performance", settled, params=params,
        quantity="with the tuned alpha the loop stays stable and settles after the gain change "
                 "(Fig. 8.10)",
        note=f"max |y - ysp| over the last 30 samples {end:.3g}; ISE after k = {GAIN_AT}: tuned "
             f"{_ise_after(tuned):.4g}, fixed alpha = 0 (M = {m}) {_ise_after(slow):.4g}, fixed "
             f"alpha = 1 (M = {n}) {_ise_after(fast):.4g}")


def _fig8_8(study) -> None:
    d = np.linspace(-3.0, 3.0, 601)
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    for eta in FIG8_8_ETAS:
        ax.plot(d, tuning.alpha_residual(d, eta), lw=1.1, label=f"eta = {eta:g}")
    ax.set_xlabel("residual d_k")
    ax.set_ylabel("alpha_k")
    ax.set_title("Fig. 8.8: eq. 8.8, the fractional horizon vs the residual", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    study.figure("fig8_8", fig)
    a_small = {eta: float(tuning.alpha_residual(0.1, eta)) for eta in FIG8_8_ETAS}
    study.qualitative(
        "ch8.fig8_8.shape", bool(a_small[0.5] < 0.85 and a_small[5.0] > 0.999),
        params={"d": 0.1},
        quantity="eta = 0.5: alpha drops fast for a small residual; eta = 5: a dead zone",
        note="alpha at |d| = 0.1: " + ", ".join(f"eta {k:g}: {v:.4f}" for k, v in a_small.items()))


def _fig8_9(study, runs) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    for name, rr in runs.items():
        r = rr["tuned"]
        ax.plot(r.t, r.alpha, lw=1.0, label=name.replace("_", " / ").replace("M", "M = "))
    ax.axvline(GAIN_AT, color="0.5", ls=":", lw=0.8)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("sample k")
    ax.set_ylabel("alpha")
    ax.set_title(f"Fig. 8.9: fractional horizon, eta = {ETA:g}, gain x{GAIN_AFTER:g} at "
                 f"k = {GAIN_AT}", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    study.figure("fig8_9", fig)


def _fig8_10(study, runs) -> None:
    fig, axes = plt.subplots(len(runs), 1, figsize=(6.4, 5.2), sharex=True)
    for ax, (name, rr) in zip(axes, runs.items(), strict=True):
        m, n = PAIRS[name]
        r = rr["tuned"]
        ax.plot(r.t, r.y, "k-", lw=1.1, label="tuned alpha (eq. 8.8)")
        ax.plot(r.t, rr["slow"].y, "tab:orange", ls=":", lw=0.9, label=f"M = {m}")
        ax.plot(r.t, rr["fast"].y, "tab:blue", ls="--", lw=0.9, label=f"M = {n}")
        ax.axvline(GAIN_AT, color="0.5", ls=":", lw=0.8)
        lim = max(2.0, 1.2 * float(np.max(np.abs(r.y))))
        ax.set_ylim(-min(lim, 5.0), min(lim, 5.0))
        ax.set_ylabel(f"y (M = {m} / {n})")
        ax.legend(fontsize=7, loc="lower left")
    axes[-1].set_xlabel("sample k")
    axes[0].set_title("Fig. 8.10: response with the variable fractional horizon (axis clipped "
                      "at +-5)", fontsize=9)
    fig.tight_layout()
    study.figure("fig8_10", fig)
