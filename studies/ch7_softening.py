"""Sec. 7.5 (OCR lines ~3624-3760): constraint softening with variable output weights.

Case: the sec. 7.3.1 example, 1/((s+1)(3s+1)(5s+1)), Ts = 1, exact dual model
n = 8, P = 8, M = 3, lam = 0 (gamma_j = 1).  The thesis prints no numbers for
sec. 7.5; Fig. 7.3 is a sketch of ||K_mpc||_2 against psi.  Computed here
(workbench.analysis.softening):

* ||K_mpc(psi_j)||_2 of eq. 7.19 along psi_j, one prediction at a time (others
  psi = 0), and its exact limit psi_j -> inf (equality y(k+j|k) = y_sp: the
  setpoint reading of remark 2; the bound reading y = y_b has the same K);
* the sufficient condition of sec. 7.5.4: exact spectral radius of
  Phi - theta K_mpc(psi = inf) on every single prediction and all 2^8 - 1 = 255
  combinations (infinite entries growing at the same rate; |J| > M gives a
  least-squares, not an equality, limit);
* the claim that stability at psi = inf implies stability for every finite psi,
  tested on a grid per prediction; the same test on the Table 4.1 process
  (P = 10, M = 1, lam = 1) finds a counterexample;
* a closed loop with the state-dependent weights of eq. 7.18 (one CasADi
  function), as a computed analogue of the sketch of Fig. 7.2.  At lam = 0 the
  unconstrained step response overshoots by under 2 %, so the demo also uses
  lam = 0.1 (stated).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from studies.cases import TABLE_4_1_PROCESS, THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.analysis import softening as sf
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles

ID = "ch7.softening"
TITLE = "Constraint softening with variable output weights"
SOURCE = "Sec. 7.5.3-7.5.4, eqs. 7.16-7.19, Figs. 7.2 and 7.3"

EXAMPLE = dict(n=8, P=8, M=3, lam=0.0)
SMALL_LAM = 0.1
PSI_GRID = np.logspace(-3, 7, 61)
RATE_PSI = (1e4, 1e5, 1e6)
#: Finite-psi counterexample search on the Table 4.1 process.
CEX = dict(n=20, P=10, M=1, lam=1.0)
CEX_GRID = np.logspace(-3, 7, 41)
#: Closed-loop demo (eq. 7.18): setpoint step, upper bound, F(d) = c max(0, 1/max(d, eps) - 1/d0).
DEMO = dict(steps=30, setpoint=1.0, y_hi=1.05, c=0.1, d0=0.5, eps=1e-3, lam=SMALL_LAM)


def run(study) -> None:
    model = DualModel.exact(THIRD_ORDER, EXAMPLE["n"])
    ctrl = design.unconstrained(model, EXAMPLE["P"], EXAMPLE["M"], EXAMPLE["lam"])
    params = dict(EXAMPLE)
    curve = sf.gain_norm_curve(ctrl, PSI_GRID)
    suff = sf.sufficient_condition(ctrl, psi_grid=PSI_GRID)
    _limits(study, ctrl, curve, suff, params)
    _fig7_3(study, curve, params)
    _sufficient(study, ctrl, suff, params)
    _finite_claim(study, suff, params)
    _demo(study, model, params)


def _limits(study, ctrl, curve, suff, params) -> None:
    cons = cs.constraint_rows(ctrl, y=(-1.5, 1.5))
    study.new("ch7.softening.knorm_unconstrained", curve.base, params=params,
              quantity="||K_mpc||_2 at psi = 0 (unconstrained, eq. 7.19)")
    kkt_diff, rate_ok, rate_notes = [], True, []
    for j, lim in zip(curve.predictions, curve.limit, strict=True):
        p = np.zeros(ctrl.A.shape[0])
        p[j - 1] = np.inf
        g = sf.gain(ctrl, p)
        row = suff.single[j - 1]
        law = cs.kkt_law(ctrl, cons, cons.rows([cons.labels.index(f"y1(k+{j})")], "hi"))
        kkt_diff.append(float(np.abs(law.Kx - g.K).max() / np.abs(g.K).max()))
        c = []
        for psi in RATE_PSI:
            q = np.zeros_like(p)
            q[j - 1] = psi
            c.append(psi * float(np.linalg.norm(sf.gain(ctrl, q).K - g.K, 2)))
        spread = (max(c) - min(c)) / max(c)
        rate_ok &= spread < 0.01
        rate_notes.append(f"y{j}: {c[-1]:.4g} (spread {spread:.1e})")
        study.new(f"ch7.softening.knorm_limit.y{j}", lim, params=params,
                  quantity=f"||K_mpc||_2 as psi_{j} -> inf (other psi = 0), exact limit",
                  note=f"rho(Phi - theta K) = {row.rho:.4f} ({row.verdict}); "
                       f"y(k+{j}|k) = y_sp holds exactly (equality limit)")
    study.qualitative(
        "ch7.softening.limit_rate", bool(rate_ok), params=params,
        quantity="K(psi_j) -> K(inf) at rate O(1/psi): psi ||K(psi) - K(inf)||_2 constant "
                 f"within 1 % over psi = {', '.join(f'{v:.0e}' for v in RATE_PSI)}",
        note="psi ||dK||_2 at 1e6 per prediction: " + "; ".join(rate_notes))
    study.qualitative(
        "ch7.softening.limit_vs_bound_reading", bool(max(kkt_diff) < 1e-9), params=params,
        quantity="the psi_j -> inf limit (y(k+j) = y_sp) has the same state feedback K as the "
                 "hard-constraint law with y(k+j) = y_b active (kkt_law)",
        note=f"max relative |K difference| over j: {max(kkt_diff):.2e}; the readings differ "
             "only in the setpoint / constant terms")


def _fig7_3(study, curve, params) -> None:
    mono = curve.monotone()
    drops = curve.largest_drop()
    study.qualitative(
        "ch7.softening.fig7_3.monotone", bool(np.all(mono)), params=params,
        quantity="'as the weighting increases, the controller gain increases' (||K_mpc||_2 "
                 "non-decreasing in psi_j, every prediction)",
        note="; ".join(f"y{j}: {'monotone' if m else f'drops {d:.2e}'}"
                       for j, m, d in zip(curve.predictions, mono, drops, strict=True))
             + f" (grid {curve.psi[0]:.0e}..{curve.psi[-1]:.0e}, {curve.psi.size} points)")
    gap = np.abs(curve.norms[:, -1] - curve.limit) / curve.limit
    study.qualitative(
        "ch7.softening.fig7_3.converges", bool(np.all(gap < 1e-3)), params=params,
        quantity="'... and eventually converges to a constant' (||K(psi_max)|| within 0.1 % "
                 "of the exact limit)",
        note=f"max relative gap at psi = {curve.psi[-1]:.0e}: {gap.max():.2e}; limits "
             + ", ".join(f"y{j} {v:.3f}" for j, v in zip(curve.predictions, curve.limit,
                                                          strict=True)))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    colors = plt.cm.viridis(np.linspace(0, 0.95, len(curve.predictions)))
    for j, n, lim, col in zip(curve.predictions, curve.norms, curve.limit, colors, strict=True):
        ax.semilogx(curve.psi, n, color=col, label=f"$\\psi_{{{j}}}$")
        ax.axhline(lim, color=col, ls="--", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel(r"$\psi_j$ (other $\psi = 0$)")
    ax.set_ylabel(r"$\|K_{mpc}\|_2$")
    ax.set_title("Fig. 7.3: effect of the output weighting on the state feedback gain\n"
                 "(dashed: exact limits $\\psi_j \\to \\infty$)", fontsize=10)
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    study.figure("fig7_3", fig)


def _sufficient(study, ctrl, suff, params) -> None:
    for label, counts in (("single", suff.counts_single), ("all", suff.counts_all)):
        n = sum(counts.values())
        for what in ("stable", "marginal", "unstable"):
            study.new(f"ch7.softening.sufficient.{label}.{what}", counts[what], params=params,
                      quantity=f"{what} loops Phi - theta K_mpc(psi = inf) over "
                               + ("single predictions" if label == "single"
                                  else "all non-empty sets of predictions"),
                      note=f"of {n}; exact spectral radius, other psi = 0")
    over = sum(not r.equality for r in suff.sets)
    study.new("ch7.softening.sufficient.all.least_squares", over, params=params,
              quantity="sets with |J| > rank(A_J) (limit = least-squares fit on J, not "
                       "equalities; infinite psi growing at the same rate)")
    study.new("ch7.softening.sufficient.min_pivot_ratio",
              min(r.pivot_ratio for r in suff.sets), params=params,
              quantity="smallest pivot ratio of the limits' QR factors over the 255 sets",
              note=f"rank tolerance {sf.RANK_TOL:.0e}: no limit is degenerate at lam = 0")
    bad = [r.predictions for r in suff.sets if r.verdict != "stable"]
    study.new("ch7.softening.sufficient.satisfied", bool(suff.satisfied), params=params,
              quantity="the sec. 7.5.4 sufficient condition holds (every limit stable)",
              note=f"unstable sets all contain y(k+1): {all(1 in s for s in bad)}; "
                   f"smallest: {bad[0] if bad else None}")
    # psi_1 -> inf forces S_1 du(k) = y_sp - y_m(k+1): one-step deadbeat, whatever lam.
    p = np.zeros(ctrl.A.shape[0])
    p[0] = np.inf
    K1 = sf.gain(ctrl, p).K
    model = ctrl.model
    pole = closed_loop_poles(model, K1).dominant
    c = np.concatenate([[1.0], -model.r[0]])
    S = model.step(40)[:, 0, 0]
    b = np.convolve(c, np.concatenate([[0.0], S]))[:c.size + 1]  # B = A Delta S (q^-1)
    zeros = np.roots(np.trim_zeros(b, "f"))
    small = design.unconstrained(model, EXAMPLE["P"], EXAMPLE["M"], SMALL_LAM)
    K1s = sf.gain(small, p).K
    study.log(
        f"psi_1 -> inf makes y(k+1|k) = y_sp an equality: S_1 du(k) = y_sp - y_m(k+1), a "
        f"one-step deadbeat law independent of lam and of the other weights (lam = {SMALL_LAM} "
        f"gives the same K to {np.abs(K1s - K1).max():.1e}). Its dominant exact pole "
        f"{pole.real:.4f}{pole.imag:+.4f}j is the sampling zero of the ZOH plant (zeros of "
        f"B = A Delta S: {', '.join(f'{z.real:.4f}' for z in zeros)}), cancelled by the law: "
        "the thesis's 'similar to reducing the prediction horizon to P = 1'.")
    s2 = sf.sufficient_condition(small, psi_grid=None)
    p2 = {**params, "lam": SMALL_LAM}
    for label, counts in (("single", s2.counts_single), ("all", s2.counts_all)):
        for what in ("stable", "unstable"):
            study.new(f"ch7.softening.sufficient.lam_small.{label}.{what}", counts[what],
                      params=p2, quantity=f"{what} limits ({label}) with lam = {SMALL_LAM}")
    rows = []
    sw = suff.sweep
    for a, (j, lim) in enumerate(zip(sw.sets, sw.rho_inf, strict=True)):
        r = suff.single[a]
        b = int(np.argmax(sw.rho[a]))
        rows.append([f"y(k+{j[0]})", r.norm, float(sw.rho0[a]), float(lim), r.verdict,
                     float(sw.rho[a, b]), float(sw.psi[b]), bool(sw.rho_monotone[a]),
                     bool(sw.inf_is_worst[a])])
    study.table("table7_softening",
                ["prediction", "||K||_2 (psi=inf)", "rho (psi=0)", "rho (psi=inf)",
                 "verdict (psi=inf)", "max rho (finite psi)", "at psi", "rho monotone",
                 "psi=inf worst"], rows,
                title="Sec. 7.5.4: exact spectral radius along psi_j, one prediction at a time")


def _finite_claim(study, suff, params) -> None:
    sw = suff.sweep
    nonmono = [s[0] for s, m in zip(sw.sets, sw.rho_monotone, strict=True) if not m]
    study.qualitative(
        "ch7.softening.finite_claim", sw.claim == "holds-on-grid", params=params,
        quantity="'if the stability of the closed loop system with psi = inf can be ensured, "
                 "there would not be any stability problem' (no unstable finite psi_j while "
                 "psi_j = 0 and psi_j = inf are stable)",
        note=f"{sw.claim} on {sw.psi.size} log-spaced psi_j in [{sw.psi[0]:.0e}, "
             f"{sw.psi[-1]:.0e}]; {sw.tested} of {len(sw.sets)} predictions have both endpoints "
             f"stable (y(k+1) is unstable at psi = inf); rho is not monotone in psi for "
             f"predictions {nonmono}, so psi = inf is not the worst case in general")
    model = DualModel.exact(TABLE_4_1_PROCESS, CEX["n"])
    ctrl = design.unconstrained(model, CEX["P"], CEX["M"], CEX["lam"])
    cx = sf.finite_sweep(ctrl, CEX_GRID)
    p = {**CEX, "plant": "Table 4.1 process"}
    worst = max(cx.counterexamples, key=lambda c: c["rho"]) if cx.counterexamples else None
    note = f"{cx.claim}: {len(cx.counterexamples)} of {cx.tested} predictions with stable ends"
    if worst:
        note += (f"; worst y(k+{worst['set'][0]}): rho = {worst['rho']:.4f} at psi = "
                 f"{worst['psi']:.4g} (unstable for grid psi in [{worst['unstable_grid'][0]:.3g}, "
                 f"{worst['unstable_grid'][1]:.3g}]) while rho(psi = 0) = {worst['rho0']:.4f} "
                 f"and rho(psi = inf) = {worst['rho_inf']:.4f}")
    study.qualitative(
        "ch7.softening.finite_claim.table4_1", cx.claim != "fails", params=p,
        quantity="the same finite-psi claim on the Table 4.1 process (P = 10, M = 1, lam = 1)",
        note=note)
    if worst:
        study.new("ch7.softening.finite_claim.table4_1.rho_peak", worst["rho"], params=p,
                  quantity=f"largest exact spectral radius over finite psi_{worst['set'][0]}",
                  note=f"at psi = {worst['psi']:.6g} (bounded search between grid points)")


def _demo(study, model, params) -> None:
    d = DEMO
    spec = sf.PsiSpec(y_hi=d["y_hi"], c=d["c"], d0=d["d0"], eps=d["eps"])
    p = {**params, "lam": d["lam"], "y_hi": d["y_hi"], "c": d["c"], "d0": d["d0"],
         "eps": d["eps"]}
    ctrl = design.unconstrained(model, EXAMPLE["P"], EXAMPLE["M"], d["lam"])
    soft = sf.simulate_softened(ctrl, spec, d["steps"], setpoint=d["setpoint"])
    K0 = sf.gain(ctrl, 0.0)
    off = sf.simulate_softened(ctrl, None, d["steps"], setpoint=d["setpoint"])  # psi = 0
    ctrl0 = design.unconstrained(model, EXAMPLE["P"], EXAMPLE["M"], EXAMPLE["lam"])
    off0 = sf.simulate_softened(ctrl0, None, d["steps"], setpoint=d["setpoint"])
    soft0 = sf.simulate_softened(ctrl0, spec, d["steps"], setpoint=d["setpoint"])
    # per-step cross-check of the compiled loop against the library gain (eq. 7.19)
    err = 0.0
    Ysp = np.full(ctrl.A.shape[0], d["setpoint"])
    for k in range(d["steps"]):
        g = sf.gain(ctrl, sf.psi_function(ctrl, soft.X[k], spec))
        err = max(err, float(np.abs(-g.K @ soft.X[k] + g.R @ Ysp - soft.du[k]).max()))
    study.new("ch7.softening.demo.peak_unconstrained", float(off.y.max()), params=p,
              quantity="peak y, setpoint step 0 -> 1, psi = 0 (lam = 0.1)",
              note=f"unconstrained K_mpc norm {K0.norm:.3f}; bound y_hi = {d['y_hi']}")
    study.new("ch7.softening.demo.peak_softened", float(soft.y.max()), params=p,
              quantity="peak y with psi_j = F(y_hi - y_m(k+j)) (eq. 7.18), lam = 0.1",
              note=f"largest psi used {soft.psi.max():.4g} (psi_max {spec.psi_max:.4g}); "
                   f"IAE {np.abs(soft.ysp - soft.y).sum():.3f} vs "
                   f"{np.abs(off.ysp - off.y).sum():.3f} unconstrained; compiled loop vs "
                   f"per-step library gain: max |du difference| {err:.1e}")
    study.new("ch7.softening.demo.lam0.peaks", [float(off0.y.max()), float(soft0.y.max())],
              params={**p, "lam": 0.0},
              quantity="peak y at lam = 0: [psi = 0, softened]",
              note="at lam = 0 the unconstrained overshoot is below the bound already")
    # the first sample at which a free-response prediction reaches the bound
    at_bound = np.flatnonzero(soft.psi.max(axis=1) >= spec.psi_max)
    k_star = int(at_bound[0]) if at_bound.size else int(np.argmax(soft.psi.max(axis=1)))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.6, 3.9))
    ax1.step(off.t, off.y[:, 0], where="post", label=r"$\psi = 0$")
    ax1.step(soft.t, soft.y[:, 0], where="post", label=r"softened, $\psi_j = F(y_b - y_m)$")
    ax1.axhline(d["y_hi"], color="r", ls="--", lw=0.8, label="$y_b$")
    ax1.axhline(d["setpoint"], color="k", ls=":", lw=0.8)
    ax1.axvline(soft.t[k_star], color="0.6", lw=0.6)
    ax1.set_xlabel("t")
    ax1.set_ylabel("y")
    ax1.set_title(f"closed loop (P = 8, M = 3, lam = {d['lam']})", fontsize=9)
    ax1.legend(fontsize=7)
    jj = np.arange(1, soft.ym.shape[1] + 1)
    ax2.plot(jj, soft.ym[k_star], "o-", label=f"$y_m(k+j|k)$, k = {k_star}")
    ax2.axhline(d["y_hi"], color="r", ls="--", lw=0.8, label="$y_b$")
    ax2.axhline(d["setpoint"], color="k", ls=":", lw=0.8, label="$y_{sp}$")
    ax2.set_xlabel("j")
    ax2.set_ylabel("prediction")
    tw = ax2.twinx()
    tw.bar(jj, soft.psi[k_star], alpha=0.3, color="C2", label=r"$\psi_j$")
    tw.set_yscale("log")
    tw.set_ylim(1e-3, 10 * spec.psi_max)
    tw.set_ylabel(r"$\psi_j$ (eq. 7.18, log scale)")
    ax2.set_zorder(tw.get_zorder() + 1)
    ax2.patch.set_visible(False)
    ax2.legend(fontsize=7, loc="upper left")
    ax2.set_title("predictions, bound and weights (computed analogue of Fig. 7.2)", fontsize=9)
    fig.tight_layout()
    study.figure("fig7_2", fig)
