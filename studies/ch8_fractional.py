"""Sec. 8.2-8.3 (OCR lines ~3790-3990) and sec. 8.4 (controllers 1, 2): fractional horizon.

Case: the process of Table 4.1, (0.0014 q^-1 + 0.0054 q^-2) / (1 - 1.94 q^-1 +
0.9527 q^-2), exact dual model n = 20, P = 20, lam = 0.  Eq. 8.7 is printed with
``-alpha``; the gain used is K0 + alpha (K1 - K0) (REPRODUCTION.md).

Lemma 8.2 needs a pair stable at M = m and unstable at M = m + 1.  On this process
with P = 20 and lam = 0 the only such adjacent pair is M = 19 / M = 20 (scan of
M = 1..20 and lam in {0, 1e-6, 1e-4, 1e-3, 1e-2}: every other design is stable);
M = 20 = P inverts the square dynamic matrix exactly and cancels the sampled zero
at -3.857, an unstable pole.  That pair is used for ``ch8.alpha_max.*``.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from studies.cases import TABLE_4_1_PROCESS as PROCESS
from workbench import design
from workbench.analysis import fractional
from workbench.analysis.margins import delay_margin
from workbench.app.report.records import exceeds, strictly_decreasing
from workbench.design import fractional as fx
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles
from workbench.simulation import simulate

ID = "ch8.fractional"
TITLE = "Fractional control horizon: recursive update, alpha-controller, stability"
SOURCE = "Secs. 8.2-8.3, Figs. 8.1-8.2; controllers 1 and 2 of sec. 8.4"

N, P, LAM = 20, 20, 0.0
#: Sec. 8.4, "Controller 1: P = 20, M = 1, lambda = 0.0 gives closed poles at 0.9288 +- 0.0973j".
CTRL1_POLE = "0.9288+0.0973j"
#: Sec. 8.4, "Controller 2: P = 20, M = 3, lambda = 0.0 gives a closed pole at 0.2277".
CTRL2_POLE = "0.2277"
#: Lemma 8.2 pair on this process (module docstring).
LEMMA82_PAIR = (19, 20)
#: Sec. 8.3.3: "for the choice of M=1 and M=2, an alpha-controller with alpha=0.2 gives
#: much better robustness than M=2 without the excessive decrease in control performance".
ROBUST_ALPHA = 0.2
FIG8_2_ALPHAS = (0.0, 0.25, 0.5, 0.75, 1.0)
STEPS = 80


def run(study) -> None:
    model = DualModel.exact(PROCESS, n=N)
    _controllers(study, model)
    _recursive(study, model)
    _alpha_max(study, model)
    fr = fx.fractional(model, P, 1, lam=LAM)
    _robustness(study, fr)
    _fig8_1(study, model)
    _fig8_2(study, fr)


def _controllers(study, model) -> None:
    for name, M, printed in (("ctrl1", 1, CTRL1_POLE), ("ctrl2", 3, CTRL2_POLE)):
        pr = closed_loop_poles(model, design.unconstrained(model, P, M, LAM).K)
        params = {"P": P, "M": M, "lam": LAM, "n": N}
        study.compare(f"ch8.{name}.pole", printed, pr.dominant, params=params,
                      quantity="dominant closed-loop pole (exact, Krylov)",
                      if_differs="numerical-artifact" if M != 1 else "thesis-error",
                      note=("the thesis prints this design's pole twice, 0.9288+0.0973j here "
                            "and 0.928+0.0973j in Table 4.1, which the computed value matches "
                            "(ch4.table4_1.M1.pole); " if M == 1 else "")
                      + f"exact poles {', '.join(f'{z:.4f}' for z in pr.exact[:3])} ..., "
                           f"controllable part dim {pr.controllable_dim}; naive eigvals "
                           f"dominant {pr.dominant_naive:.4f}", pole=True)
        if M == 3:
            study.compare_artifact(
                f"ch8.{name}.pole_naive", printed, pr.spectral_radius_naive,
                abs(complex(pr.dominant)), params=params,
                quantity="largest |pole| of numpy eigvals(Phi - theta K) (naive)",
                if_differs="numerical-artifact",
                note=f"naive dominant {pr.dominant_naive:.4f}: rounding noise of the "
                     f"{sum(abs(z) < 1e-5 for z in pr.exact)} poles at 0 (nilpotent part of the "
                     f"shift, exact value 0); the printed value is near "
                     f"this artefact's modulus on some LAPACK builds, not the exact dominant "
                     f"pole "
                     f"{pr.dominant.real:.4f}", pole=True, role="reading")


def _recursive(study, model) -> None:
    S = model.step(P)[:, 0, 0]
    E = np.eye(P)  # every right-hand side: the whole gain A* of the M = m + 1 problem
    rows, worst, worst_sq = [], 0.0, None
    for m in range(1, P):
        r = fx.recursive_update(design.dynamic_matrix(S, P, m), fx.horizon_columns(S, P, m), E,
                                LAM)
        A1 = design.dynamic_matrix(S, P, m + 1)
        d = fx.direct_solve(A1, E, LAM)
        err = float(np.max(np.abs(r.dU - d)))
        rel = err / float(np.max(np.abs(d)))
        c = design.cond(A1)
        rows.append([m, m + 1, c, err, rel])
        if m + 1 < P:
            worst = max(worst, rel)
        else:
            worst_sq = (rel, err, c)
    params = {"P": P, "lam": LAM, "m": f"1..{P - 2}", "E": "I_P"}
    study.new("ch8.recursive.max_err", worst, params=params,
              quantity="max |recursive (eqs. 8.4-8.5) - direct QR| / max |direct| over "
                       "M = m -> m + 1, all P right-hand sides",
              note=f"largest cond(A_(m+1)) {max(r[2] for r in rows[:-1]):.4g}; the last step "
                   f"M = {P - 1} -> {P} (square A, cond {worst_sq[2]:.3g}) has relative error "
                   f"{worst_sq[0]:.3g}, both solves limited by cond * eps")
    study.new("ch8.recursive.err_square", worst_sq[0], params={"P": P, "lam": LAM, "m": P - 1},
              quantity="same, M = P - 1 -> P (square dynamic matrix)",
              note=f"absolute {worst_sq[1]:.3g} on entries up to 1.9e14; cond {worst_sq[2]:.3g}")
    study.table("table8_recursive", ["m", "m+1", "cond(A_m+1)", "max abs err", "max rel err"],
                rows, title="Recursive horizon update (eqs. 8.3-8.5) vs direct QR solve, "
                            "E = I (P = 20, lam = 0)")


def _alpha_max(study, model) -> None:
    m, n = LEMMA82_PAIR
    fr = fx.fractional(model, P, m, n, lam=LAM)
    params = {"P": P, "M": f"{m} -> {n}", "lam": LAM}
    ex = fractional.alpha_max_exact(fr)
    full = fractional.alpha_max_formula(fr)
    moving = fractional.alpha_max_formula(fr, basis="moving")
    raw = (1.0 - full.norm0) / full.norm_dK
    study.new("ch8.alpha_max.formula", raw, params=params,
              quantity="Lemma 8.2: (1 - ||Phi - theta K0||_2) / ||theta (K1 - K0)||_2 "
                       "(negative: no bound)",
              note=full.note + f"; rho(alpha = 1) = {fractional.spectral_radius(fr, 1.0):.4f}; "
                               f"restricted to the part alpha moves: {moving.note}")
    study.new("ch8.alpha_max.exact", ex.alpha_max, params=params,
              quantity="exact alpha_max (first unit-circle crossing of the affine family)",
              note=f"{ex.limited_by}; pole {ex.pole.real:.6f}{ex.pole.imag:+.1e}j on the circle; "
                   f"exact rho {ex.rho_below:.7f} at alpha_max - {ex.delta:g}, "
                   f"{ex.rho_above:.7f} at + {ex.delta:g}; all crossings "
                   f"{', '.join(f'{c:.6f}' for c in ex.crossings)} ({ex.method})")
    rows = []
    for mm in range(1, P):
        f2 = fx.fractional(model, P, mm, lam=LAM)
        e2 = fractional.alpha_max_exact(f2, upper=3.0)
        b_full = fractional.alpha_max_formula(f2)
        b_mov = fractional.alpha_max_formula(f2, basis="moving")
        rows.append([mm, mm + 1, e2.rho0, fractional.spectral_radius(f2, 1.0), b_full.norm0,
                     b_full.alpha_max if b_full.applies else "none",
                     b_mov.alpha_max if b_mov.applies else "none", e2.alpha_max, e2.limited_by])
    study.table("table8_alpha_max", ["m", "m+1", "rho(0)", "rho(1)", "||A0||_2",
                                     "Lemma 8.2 bound", "bound, moving part",
                                     "exact alpha_max (<= 3)", "limited by"], rows,
                title="alpha_max per adjacent pair (P = 20, lam = 0): Lemma 8.2 vs exact")


def _robustness(study, fr) -> None:
    alphas = [0.0, ROBUST_ALPHA, 1.0]
    ra = fractional.robust_alpha(fr, [0.0], alphas=alphas)
    iae, dm = [], []
    for a in alphas:
        iae.append(float(simulate(fr.at(a), None, 200, setpoint=1.0, method="python").iae[0]))
        dm.append(delay_margin(fr.as_mpc(a), "dmc").strict)
    gm = ra.gain_margin_up
    params = {"P": P, "M": "1 -> 2", "lam": LAM, "observer": "dmc"}
    for a, g in zip(alphas, gm, strict=True):
        study.new(f"ch8.robust.alpha{str(a).replace('.', '_')}.gain_margin", float(g),
                  params={**params, "alpha": a},
                  quantity="exact gain margin Delta k (eq. 6.1 loop, DMC observer)")
    share_gm = (gm[1] - gm[2]) / (gm[0] - gm[2])
    share_iae = (iae[1] - iae[2]) / (iae[0] - iae[2])
    # dm are integer delay margins (exact); gm and the shares are computed floats
    passed = bool(exceeds(gm[1], gm[2]) and dm[1] >= dm[2] and exceeds(share_gm, share_iae))
    study.qualitative(
        "ch8.robust.remark", passed, params=params,
        quantity="alpha = 0.2 gives much better robustness than M = 2 without excessive loss "
                 "of performance (sec. 8.3.3)",
        note=f"gain margin {gm[2]:.3f} (M = 2), {gm[1]:.3f} (alpha = 0.2), {gm[0]:.3f} (M = 1): "
             f"alpha = 0.2 recovers {100 * share_gm:.0f} % of the margin M = 2 gives up, for "
             f"{100 * share_iae:.0f} % of the IAE (unit step: {iae[2]:.3f}, {iae[1]:.3f}, "
             f"{iae[0]:.3f}); delay margins {dm[2]}, {dm[1]}, {dm[0]} samples. Better than "
             f"proportional, but not 'much better'; the delay margin does not improve")


def _moves_at_step(ctrl, ysp: float) -> np.ndarray:
    """Full unconstrained move vector at rest for a setpoint step (eq. 8.2)."""
    nP = sum(ctrl.P)
    return ctrl.A_star @ (np.full(nP, ysp) - ctrl.Phi_p @ np.zeros(ctrl.model.nx))


def _fig8_1(study, model) -> None:
    c1, c2, c3 = (design.unconstrained(model, P, M, LAM) for M in (1, 2, 3))
    A = np.r_[_moves_at_step(c1, 1.0), 0.0]
    B = _moves_at_step(c2, 1.0)
    C = _moves_at_step(c3, 1.0)[:2]
    S = model.step(P)[:, 0, 0]
    r = fx.recursive_update(design.dynamic_matrix(S, P, 1), fx.horizon_columns(S, P, 1),
                            np.ones(P), LAM)
    fig, ax = plt.subplots(figsize=(6.0, 4.4))
    ax.plot(*zip(A, B, strict=True), "k-", lw=1.2,
            label="A-B: M = 1 + alpha (eq. 8.6; dots alpha = 0.25, 0.5, 0.75)")
    ax.plot(*zip(A, C, strict=True), "k--", lw=1.0, label="A-C: M = 1 + 2 alpha (first two moves)")
    for a in (0.25, 0.5, 0.75):
        p = A + a * (B - A)
        ax.plot(*p, "o", ms=4, color="tab:blue")
        ax.annotate(f"{a}", p, textcoords="offset points", xytext=(-4, -12), fontsize=7,
                    color="tab:blue")
    for lab, p in (("A (M=1)", A), ("B (M=2)", B), ("C (M=3)", C)):
        ax.plot(*p, "s", ms=6, color="tab:red")
        ax.annotate(lab, p, textcoords="offset points", xytext=(8, 2), fontsize=8)
    ax.set_xlabel("du(k)")
    ax.set_ylabel("du(k+1)")
    ax.set_title("Fig. 8.1: control actions and interpolations (unit setpoint step at rest)",
                 fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    study.figure("fig8_1", fig)
    study.log(f"Fig. 8.1 (computed): at rest with a unit setpoint step, M = 1 moves "
              f"du = {A[0]:.4f}; M = 2 moves ({B[0]:.4f}, {B[1]:.4f}) "
              f"(recursive eq. 8.4-8.5: ({r.dU[0]:.4f}, {r.dU[1]:.4f})); M = 3 moves "
              f"({C[0]:.4f}, {C[1]:.4f}, ..).")


def _fig8_2(study, fr) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    iae = []
    for a in FIG8_2_ALPHAS:
        res = simulate(fr.at(a), None, STEPS, setpoint=1.0, method="python")
        iae.append(float(res.iae[0]))
        rho = fractional.spectral_radius(fr, a)
        ax.plot(res.t, res.y[:, 0], lw=1.1, label=f"alpha = {a} (rho {rho:.3f})")
    ax.axhline(1.0, color="0.5", lw=0.7, ls=":")
    ax.set_xlabel("sample k")
    ax.set_ylabel("y")
    ax.set_title("Fig. 8.2: response with the alpha horizon, M = 1 -> 2 (P = 20)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    study.figure("fig8_2", fig)
    dec = bool(strictly_decreasing(iae))
    study.qualitative(
        "ch8.fig8_2.faster", dec, params={"P": P, "M": "1 -> 2", "alphas": list(FIG8_2_ALPHAS)},
        quantity="as alpha goes 0 -> 1 the response moves from M = 1 to M = 2, i.e. faster",
        note="IAE (unit step, 80 samples): " + ", ".join(
            f"{a}: {v:.3f}" for a, v in zip(FIG8_2_ALPHAS, iae, strict=True)))
