"""Secs. 6.2-6.3: robust stability of unconstrained DMPC by matrix perturbation.

Theorems 6.1-6.2, Corollaries 6.1-6.2, Tables 6.1-6.3, Figs. 6.1-6.6.

Case (sec. 6.3.4): process 1/(s+1), Ts = 0.3, exact dual model (slow mode
A2 = 1 - a q^-1, a = e^-0.3) with n = P (the text: the model order follows the
horizons), DMC observer L = [1 .. 1] (REPRODUCTION.md), nominal design P = 8, M = 1,
lam = 0 and lam = 1.  Loop of eq. 6.1 in [X; X - X^]; dA_c = B E with B on the left,
so the norms are ||M(w) B(w)||; 2-norms; frequencies w in [0, pi] rad/sample (401
points), plotted against the thesis's normalised frequency w / pi.

Settings the thesis does not state: the observer, the model order, the frequency grid,
the lam / P / M values drawn in Figs. 6.1-6.6 besides lam = 0, 1, P = 8, M = 1 (here
lam = 0, 0.5, 1, 2; P = 4 .. 12; M = 1 .. 4), the lam at which "0.22 vs. 0.012" is read,
and the finite-difference scheme of Table 6.3.
"""

from __future__ import annotations

import functools

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import FuncFormatter, LogLocator

from workbench import design
from workbench.analysis import robustness as rb
from workbench.app.report.records import exceeds, strictly_decreasing, strictly_increasing
from workbench.model import plants
from workbench.model.dualmodel import DualModel

ID = "ch6.perturbation"
TITLE = "Robust stability of unconstrained DMPC: matrix perturbation bounds"
SOURCE = "Secs. 6.2-6.3: Theorems 6.1-6.2, Corollaries 6.1-6.2, Tables 6.1-6.3, Figs. 6.1-6.6"

TS = 0.3
PROCESS = plants.tf([1.0], [1.0, 1.0], Ts=TS)
P0, M0 = 8, 1
OBSERVER = "dmc"
OMEGAS = rb.frequency_grid(401)
KINDS = ("general", "phi", "theta", "gain")
PANEL = {"general": "(a) general", "phi": "(b) dPhi (slow dynamics)",
         "theta": "(c) dtheta (fast dynamics)", "gain": "(d) dk (gain)"}
LAMS, PS, MS = (0.0, 0.5, 1.0, 2.0), (4, 6, 8, 10, 12), (1, 2, 3, 4)
PLAIN = FuncFormatter(lambda y, _: f"{y:g}")
F0, FM, FC = 0.0, 0.17, 0.6  # Table 6.3 frequencies (normalised): low, medium, "critical"

#: Sec. 6.3.4 as printed.
PUBLISHED = {
    "a": "0.7408", "sumS2": "5.7814", "S10sq": "0.9029",
    "theta.lam1": "0.033", "phi.lam1": "0.023",           # "lam = 1.0 gives ... 0.033"; 0.023
    "gain": "0.22", "general": "0.012",                   # "0.22 vs. 0.012", lam not stated
    "delta_s": "7.56", "delta_s_S10": "19.12",            # per cent
    "delta_r": "0.1073", "delta_r_rel": "14.48",          # |dr|, per cent of a
    "fc_normalized": "0.6",                               # "f_c = 1 rad/s ... becomes 0.6"
}
K_BAND = (0.45, 0.50)  # sec. 6.3.5: "||K_mpc|| is in the neighbourhood of 0.45 to 0.50"
#: Table 6.3 recomputed: (parameter, scheme, base, step); other parameters at P0, M0, lam = 0.
SENSITIVITY = (("lam", "central", 0.2, 0.2), ("P", "central", 8, 1), ("M", "forward", 1, 1),
               ("P_fixed_n", "central", 8, 1))


N_FIXED = max(PS)  # the other reading of Fig. 6.3: one model order for every P


@functools.lru_cache(maxsize=32)
def _model(n: int) -> DualModel:
    return DualModel.exact(PROCESS, n=n)


def _ctrl(P=P0, M=M0, lam=0.0, n=None):
    return design.unconstrained(_model(P if n is None else n), P, M, lam)


def _bounds(P=P0, M=M0, lam=0.0, n=None, observer=OBSERVER):
    """Nominal loop and RB curves of one design (cached: the families share designs)."""
    return _cached(int(P), int(M), float(lam), P if n is None else int(n), observer)


@functools.lru_cache(maxsize=64)
def _cached(P, M, lam, n, observer):
    loop = rb.nominal_loop(_ctrl(P, M, lam, n), observer)
    return loop, rb.robustness_bounds(loop, rb.KINDS, OMEGAS)


def run(study) -> None:
    S = PROCESS.step(10).ravel()
    model = _model(P0)
    a = -float(model.r[0][1])  # A2 Delta = 1 - (1 + a) q^-1 + a q^-2
    p = {"process": "1/(s+1)", "Ts": TS}
    study.compare("ch6.a", PUBLISHED["a"], a, quantity="slow-mode parameter a = e^-Ts", params=p,
                  pole=True)
    study.compare("ch6.sumS2", PUBLISHED["sumS2"], float(np.sum(S**2)),
                  quantity="sum_{i=1}^{10} S_i^2", params=p)
    study.compare("ch6.S10sq", PUBLISHED["S10sq"], float(S[9] ** 2), quantity="S_10^2", params=p)
    study.new("ch6.sumS2.theta", float(np.sum(model.theta**2)), params={**p, "n": P0},
              quantity="sum S_i^2 over theta = [S_1 .. S_(n+1)] with n = P = 8",
              note="theta has 9 entries for n = P = 8; the text sums 10 coefficients")
    fam_lam = {lam: _bounds(lam=lam) for lam in LAMS}
    fam_P = {P: _bounds(P=P) for P in PS}
    fam_M = {M: _bounds(M=M) for M in MS}
    _table6_1(study)
    _minima(study, fam_lam)
    _parameter_bounds(study, S, fam_lam[1.0][1])
    _table6_2(study, fam_lam)
    _frequency_axis(study)
    _figures(study, fam_lam, fam_P, fam_M)
    _table6_3(study)


# ------------------------------------------------------------------------- Table 6.1
def _table6_1(study) -> None:
    loop = rb.nominal_loop(_ctrl(), OBSERVER)
    m = loop.model
    S = m.theta[:, 0]
    dphi = np.zeros(m.nx)
    dphi[-2:] = [-0.01, 0.01]                     # da = 0.01 in A2 = 1 - a q^-1
    dtheta = 0.01 * S * (-1.0) ** np.arange(S.size)
    cases = {
        "general": (dict(delta_phi=dphi, delta_theta=dtheta), dict(delta_phi=dphi,
                                                                  delta_theta=dtheta)),
        "phi": (dict(delta_phi=dphi), dict(delta_phi=dphi)),
        "theta": (dict(delta_theta=dtheta), dict(delta_theta=dtheta)),
        "gain": (dict(delta_k=0.1), dict(delta_theta=0.1 * m.theta)),
        "delay": (dict(delta_d=1), dict(delta_theta=rb.delay_error(m, 1))),
    }
    text = {
        "general": ("diag(dPhi - dtheta K_mpc, dtheta K_mpc)", "[[I, I], [I-KH, I-KH]]"),
        "phi": ("[[dPhi, 0], [dPhi, 0]]", "I"),
        "theta": ("diag(-dtheta K_mpc, dtheta K_mpc)", "[[I, I], [I-KH, I-KH]]"),
        "gain": ("dk", "[[-theta K, theta K], [-(I-KH) theta K, (I-KH) theta K]]"),
        "delay": ("diag(-Phi_s C_d K_mpc, Phi_s C_d K_mpc)", "[[I, I], [I-KH, I-KH]]"),
    }
    rows, worst = [], 0.0
    for kind, (kw, plant) in cases.items():
        em = rb.error_matrices(loop, kind, **kw)
        direct = rb.perturbed_loop(loop, **plant) - loop.A
        res = float(np.max(np.abs(em.delta_A - direct)))
        worst = max(worst, res)
        rows.append([kind, *text[kind], np.linalg.matrix_rank(em.delta_A), em.error_norm,
                     em.E_norm, res])
    study.table("table6_1", ["mismatch", "E(w)", "B(w) (left factor)", "rank dA_c (example)",
                             "bounded quantity (example)", "||E|| (example)",
                             "max |B E - dA_c(plant)|"], rows,
                title="Table 6.1: error matrices, dA_c = B E with B on the left; example "
                      "mismatches (da = 0.01, dS_i = +-0.01 S_i, dk = 0.1, dd = 1) checked "
                      "against the loop built from the mismatched plant")
    study.qualitative("ch6.table6_1.factorisation", passed=worst < 1e-12,
                      quantity="dA_c = B E (Table 6.1) equals the loop of the mismatched plant",
                      params={"P": P0, "M": M0, "lam": 0.0, "observer": OBSERVER},
                      note=f"max entry residual {worst:.2e} over the five mismatch types "
                           "(plant + observer + controller assembled in [X; X^], then "
                           "transformed to [X; X - X^])")


# --------------------------------------------------------------- minima (Fig. 6.1 text)
def _reached(curve, value: float) -> str:
    hit = np.flatnonzero(curve.rb >= float(value))
    return f"f = {curve.omega[hit[0]] / np.pi:.3f}" if hit.size else "never on [0, 1]"


def _minima(study, fam_lam) -> None:
    reached, ratios = [], []
    for lam, tag in ((0.0, "lam0"), (1.0, "lam1")):
        loop, curves = fam_lam[lam]
        alt = {"n = 9 (theta = S_1..S_10)": _bounds(lam=lam, n=9)[1],
               "deadbeat observer": _bounds(lam=lam, observer="deadbeat")[1]}
        for kind in ("general", "gain", "theta", "phi"):
            c = curves[kind]
            thesis = PUBLISHED.get(f"{kind}.{tag}", PUBLISHED.get(kind))
            params = {"P": P0, "M": M0, "lam": lam, "n": P0, "observer": OBSERVER,
                      "grid": "401 points on [0, pi]"}
            note = (f"reading: RB = {rb.BOUND_KINDS[kind]['rb']} bounds "
                    f"{rb.BOUND_KINDS[kind]['bounds']} ({rb.BOUND_KINDS[kind]['source']}); "
                    f"minimum at normalised f = {c.f_min:.3f} (RB rises with f to "
                    f"{c.rb[-1]:.4g} at f = 1)")
            if thesis is not None:
                note += (f"; the printed {thesis} is reached on this curve at "
                         f"{_reached(c, float(thesis))}")
                reached.append(f"{kind} lam = {lam:g}: {thesis} at {_reached(c, float(thesis))}")
                ratios.append(float(thesis) / c.min)
                note += "; variants: " + ", ".join(f"{k} {v[kind].min:.4g}" for k, v in alt.items())
                if kind in ("general", "gain"):
                    note += "; the text does not say which lam '0.22 vs. 0.012' is read at"
            study.compare(f"ch6.rb.{kind}.{tag}.min", thesis, c.min,
                          quantity=f"min_w RB_{kind}(w)", params=params,
                          if_differs="unspecified-in-thesis", note=note)
    at_zero = all(fam_lam[lam][1][k].omega_min == 0.0 for lam in (0.0, 1.0) for k in KINDS)
    study.log("Minimum bounds. For P = 8, M = 1, lam = 0 and 1 every RB(w) is "
              + ("smallest at w = 0" if at_zero else "NOT always smallest at w = 0")
              + ", the frequency Theorem 6.2 / Corollary 6.1 include (all w >= 0); the printed "
              f"minima are {min(ratios):.2f}-{max(ratios):.2f} times the computed ones. On the "
              "computed curves the printed values are reached at normalised frequencies "
              + "; ".join(reached) + ". A minimum read off a grid that starts near f = 0.1 "
              "rather than at 0 would give the general, gain and theta values (the thesis "
              "does not state its grid); the phi value needs f = 0.18 and stays unexplained "
              "beyond that. The note of each item lists the nearest variants (model order "
              "n = 9, whose theta holds the ten S_i the text sums; deadbeat observer).")
    loop, curves = fam_lam[0.0]
    dd = rb.error_matrices(loop, "delay", delta_d=1).error_norm
    study.new("ch6.rb.delay.lam0.min", curves["delay"].min, quantity="min_w RB_delay(w)",
              params={"P": P0, "M": M0, "lam": 0.0},
              note=f"bounds ||Phi_s C_d||; one extra sample of dead time has ||Phi_s C_d|| = "
                   f"{dd:.4f}, {dd / curves['delay'].min:.0f} x the bound: not certified")
    g, e = fam_lam[0.0][1]["gain"].min, fam_lam[0.0][1]["general"].min
    g1, e1 = fam_lam[1.0][1]["gain"].min, fam_lam[1.0][1]["general"].min
    study.qualitative("ch6.fig6_1.gain_vs_general", passed=min(g / e, g1 / e1) >= 10,
                      quantity="the gain bound is much larger (>= 10 x) than the general one",
                      params={"P": P0, "M": M0, "lam": [0.0, 1.0]},
                      note=f"thesis 0.22 vs 0.012 (x18); computed lam = 0: {g:.4g} vs {e:.4g} "
                           f"(x{g / e:.1f}); lam = 1: {g1:.4g} vs {e1:.4g} (x{g1 / e1:.1f})")


# ------------------------------------------------------------------- parameter bounds
def _parameter_bounds(study, S, curves1) -> None:
    rth, rph = curves1["theta"].min, curves1["phi"].min
    a = float(np.exp(-TS))
    p = {"P": P0, "M": M0, "lam": 1.0}
    why = "unspecified-in-thesis"
    src = (f"from the computed min RB_theta (lam = 1) = {rth:.4g} (thesis 0.033)")
    study.compare("ch6.bounds.delta_s", PUBLISHED["delta_s"],
                  100 * rb.relative_step_bound(rth, S, "thesis"), params=p, if_differs=why,
                  quantity="ds (%), thesis reading: sum dS_i^2 <= RB",
                  note=f"{src}; differs because the RB does")
    study.new("ch6.bounds.delta_s_consistent", 100 * rb.relative_step_bound(rth, S, "consistent"),
              params=p, quantity="ds (%), consistent reading: (sum dS_i^2)^(1/2) <= RB",
              note=src)
    study.compare("ch6.bounds.delta_s_S10", PUBLISHED["delta_s_S10"],
                  100 * rb.relative_step_bound(rth, S[9], "thesis"), params=p, if_differs=why,
                  quantity="ds (%) of S_10 alone, thesis reading: S_10^2 ds^2 <= RB",
                  note=f"{src}; differs because the RB does")
    study.new("ch6.bounds.delta_s_S10_consistent",
              100 * rb.relative_step_bound(rth, S[9], "consistent"), params=p,
              quantity="ds (%) of S_10 alone, consistent reading: S_10 ds <= RB", note=src)
    src = f"from the computed min RB_phi (lam = 1) = {rph:.4g} (thesis 0.023)"
    study.compare("ch6.bounds.delta_r", PUBLISHED["delta_r"],
                  rb.slow_parameter_bound(rph, reading="thesis"), params=p, if_differs=why,
                  quantity="|dr|, thesis reading: ||dphi|| = 2 (dr)^2 <= RB",
                  note=f"{src}; differs because the RB does")
    study.new("ch6.bounds.delta_r_consistent", rb.slow_parameter_bound(rph, reading="consistent"),
              params=p, quantity="|dr|, consistent reading: ||dphi|| = sqrt(2) |dr| <= RB",
              note=src)
    study.compare("ch6.bounds.delta_r_rel", PUBLISHED["delta_r_rel"],
                  100 * rb.slow_parameter_bound(rph, reading="thesis") / a, params=p,
                  if_differs=why, quantity="|dr| / a (%), thesis reading", note=src)
    # the thesis's arithmetic and reading, applied to its own printed bounds
    pr = {"rb": "printed"}
    study.compare("ch6.bounds.delta_s.printed_rb", PUBLISHED["delta_s"],
                  100 * rb.relative_step_bound(PUBLISHED["theta.lam1"], S, "thesis"), params=pr,
                  quantity="ds (%) from the printed RB 0.033, thesis reading")
    study.compare("ch6.bounds.delta_s_S10.printed_rb", PUBLISHED["delta_s_S10"],
                  100 * rb.relative_step_bound(PUBLISHED["theta.lam1"], S[9], "thesis"),
                  params=pr, quantity="ds (%) of S_10 from the printed RB 0.033, thesis reading")
    study.compare("ch6.bounds.delta_r.printed_rb", PUBLISHED["delta_r"],
                  rb.slow_parameter_bound(PUBLISHED["phi.lam1"], reading="thesis"), params=pr,
                  quantity="|dr| from the printed RB 0.023, thesis reading",
                  note="sqrt(0.023 / 2) = 0.10724; 0.1073 needs RB >= 0.023026 (rounding of "
                       "the printed 0.023)")


# ------------------------------------------------------------------------- Table 6.2
def _table6_2(study, fam_lam) -> None:
    objective = {"general": "||M B||", "phi": "||M||", "theta": "||M B||, ||K_mpc||",
                 "gain": "||M B_k|| (<= ||M B|| ||theta K_mpc||)", "delay": "||M B||, ||K_mpc||",
                 "unstructured": "||M||"}
    thesis_cond = {"phi": "2 (dr)^2 <= RB", "theta": "Theta = sum dS_i^2 <= RB",
                   "delay": "sum (S_i - S_(i-dd))^2 <= RB"}
    consistent = {"phi": "sqrt(2) |dr| <= RB", "theta": "Theta^(1/2) <= RB",
                  "delay": "||Phi_s C_d|| <= RB"}
    rows = []
    for kind in ("general", "phi", "theta", "gain", "delay", "unstructured"):
        c0, c1 = fam_lam[0.0][1][kind], fam_lam[1.0][1][kind]
        info = rb.BOUND_KINDS[kind]
        rows.append([kind, info["bounds"], info["rb"], objective[kind], info["source"],
                     thesis_cond.get(kind, "same"), consistent.get(kind, info["bounds"] + " < RB"),
                     c0.min, c0.f_min, c1.min, c1.f_min])
    study.table("table6_2", ["mismatch", "||E(w)|| (bounded quantity)", "RB(w)",
                             "design objective: minimise", "source",
                             "thesis's parameter condition", "dimensionally consistent",
                             "min RB lam=0", "f_min lam=0", "min RB lam=1", "f_min lam=1"], rows,
                title="Table 6.2 reconstructed from Theorem 6.2 / Corollaries 6.1-6.2 (2-norms, "
                      "M(w) = (A_c - e^jw I)^-1, B on the left), P = 8, M = 1, DMC observer")
    study.log("Table 6.2 reading. The OCR keeps only fragments ('||Delta phi||', "
              "'sqrt(2)||M(w)||', '||M(w)B(w)|| ||K_mpc||', 'Theta = sum (dS_i)^2'). Each row is "
              "rebuilt from Table 6.1 and the theorems: dPhi gives ||E|| = sqrt(2) ||dphi|| "
              "with B = I, so ||dphi|| < 1/(sqrt(2) ||M||); dtheta and dd give ||E|| = "
              "||dtheta|| ||K_mpc|| (rank one), so ||dtheta|| < 1/(||M B|| ||K_mpc||); dk "
              "gives |dk| < 1/||M B_k||; the general case ||E|| < 1/||M B||. The thesis "
              "prints dA_c = E B and ||B M||; with its own Table 6.1 factors dA_c = B E, so the "
              "proof needs ||M B|| (REPRODUCTION.md).")


def _frequency_axis(study) -> None:
    f = 1.0 * TS / np.pi  # 1 rad/s on the axis w / pi with w = omega Ts
    study.compare("ch6.fc_normalized", PUBLISHED["fc_normalized"], f,
                  quantity="process corner 1 rad/s on the normalised axis (w Ts / pi)",
                  params={"Ts": TS}, if_differs="thesis-error",
                  note=f"1 rad/s is w = 0.3 rad/sample, f = {f:.4f} of Nyquist (pi/Ts = "
                       "10.47 rad/s); 0.6 = 1 Hz / 1.667 Hz: the text calls the Nyquist "
                       "frequency f_s/2 = 1.667 'rad/sec' but it is in Hz. Table 6.3's "
                       "f_c = 0.6 is used as printed (on the w / pi axis)")


# ----------------------------------------------------------------------- Figs. 6.1-6.6
def _ratio(fam, hi, lo, kind, i):
    return float(fam[hi][1][kind].rb[i] / fam[lo][1][kind].rb[i])


def _figures(study, fam_lam, fam_P, fam_M) -> None:
    _bounds_fig(study, "fig6_1", "Fig. 6.1: effect of lam on the robustness bounds (P = 8, M = 1)",
                {f"lam = {k:g}": v for k, v in fam_lam.items()})
    _bounds_fig(study, "fig6_3", "Fig. 6.3: effect of P on the robustness bounds (lam = 0, M = 1)",
                {f"P = {k}": v for k, v in fam_P.items()})
    _bounds_fig(study, "fig6_5", "Fig. 6.5: effect of M on the robustness bounds (lam = 0, P = 8)",
                {f"M = {k}": v for k, v in fam_M.items()})
    lam_grid = np.linspace(0.0, 2.0, 41)
    knorm = np.array([np.linalg.norm(_ctrl(lam=v).K) for v in lam_grid])
    _gain_fig(study, "fig6_2", "Fig. 6.2: effect of lam on K_mpc (P = 8, M = 1)",
              {f"lam = {k:g}": v[0] for k, v in fam_lam.items()}, (lam_grid, knorm, "lam"))
    _gain_fig(study, "fig6_4", "Fig. 6.4: effect of P on K_mpc (lam = 0, M = 1)",
              {f"P = {k}": v[0] for k, v in fam_P.items()})
    _gain_fig(study, "fig6_6", "Fig. 6.6: effect of M on K_mpc (lam = 0, P = 8)",
              {f"M = {k}": v[0] for k, v in fam_M.items()})
    hi, lo = LAMS[-1], LAMS[0]
    pl = {"P": P0, "M": M0, "lam": list(LAMS)}
    r_hi = {k: _ratio(fam_lam, hi, lo, k, -1) for k in KINDS}
    r_lo = {k: _ratio(fam_lam, hi, lo, k, 0) for k in KINDS}
    ev = "; ".join(f"{k}: x{r_lo[k]:.3f} at f = 0, x{r_hi[k]:.3f} at f = 1" for k in KINDS)
    study.qualitative("ch6.fig6_1.lam_high_freq",
                      passed=all(exceeds(r_hi[k], r_lo[k]) for k in KINDS),
                      quantity="raising lam improves RB more at high than at low frequency",
                      params=pl, note=f"RB(lam = {hi:g}) / RB(lam = 0): {ev}")
    limited = {k: (r_lo[k] - 1) <= 0.5 * (r_hi[k] - 1) for k in ("gain", "phi")}
    study.qualitative("ch6.fig6_1.lam_low_freq_limited", passed=all(limited.values()),
                      quantity="for gain and slow-mode mismatch the effect of lam at low "
                               "frequency is limited (gain at f = 0 at most half that at f = 1)",
                      params=pl, note="; ".join(f"{k}: {r_lo[k] - 1:+.3f} at f = 0 vs "
                                                f"{r_hi[k] - 1:+.3f} at f = 1" for k in limited))
    kl = [fam_lam[v][0].norm_K for v in LAMS]
    study.qualitative("ch6.fig6_2.K_decreases", passed=bool(strictly_decreasing(knorm)),
                      quantity="raising lam lowers ||K_mpc||", params=pl,
                      note="||K_mpc|| at lam = " + ", ".join(f"{v:g}: {k:.4f}"
                                                            for v, k in zip(LAMS, kl, strict=True)))
    fit = np.polyfit(lam_grid, knorm, 1)
    r2 = 1 - np.sum((knorm - np.polyval(fit, lam_grid)) ** 2) / np.sum((knorm - knorm.mean()) ** 2)
    study.qualitative("ch6.fig6_2.almost_linear", passed=bool(r2 >= 0.99),
                      quantity="||K_mpc|| is almost linear in lam (R^2 of a line >= 0.99)",
                      params={"P": P0, "M": M0, "lam": "0..2"},
                      note=f"R^2 = {r2:.4f}, slope {fit[0]:.4f} per unit lam (M = 1: "
                           "||K|| = c s / (s + lam) with s = A^T A = "
                           f"{float(np.sum(_ctrl().A ** 2)):.3f})")
    _detuning(study, fam_lam, fam_P)
    _p_claims(study, fam_lam, fam_P)
    _m_claims(study, fam_M)


def _detuning(study, fam_lam, fam_P) -> None:
    ev, ok = [], True
    for name, fam in (("lam", fam_lam), ("P", fam_P)):
        keys = sorted(fam, key=lambda v: -fam[v][0].norm_K)  # decreasing ||K||
        for k in KINDS:
            mins = np.array([fam[v][1][k].min for v in keys])
            good = bool(np.all(np.diff(mins) >= -1e-12))
            ok &= good
            if not good:
                ev.append(f"{name}/{k}: min RB {', '.join(f'{m:.4g}' for m in mins)} as ||K|| "
                          "falls")
    study.qualitative("ch6.sec6_3_3.detuning", passed=ok,
                      quantity="the robustness bound increases as the MPC is detuned "
                               "(smaller ||K_mpc||), for lam and P, every mismatch type",
                      params={"lam": list(LAMS), "P": list(PS)},
                      note="; ".join(ev) if ev else "min RB non-decreasing along both families")


def _p_claims(study, fam_lam, fam_P) -> None:
    p = {"lam": 0.0, "M": M0, "P": list(PS), "n": "P"}
    fixed = {P: _bounds(P=P, n=N_FIXED) for P in PS}

    def low(fam, k):
        return [fam[P][1][k].rb[0] for P in PS]

    ok = all(strictly_increasing(low(fam_P, k)) for k in KINDS)
    ok_fixed = {k: bool(strictly_increasing(low(fixed, k))) for k in KINDS}
    study.qualitative("ch6.fig6_3.low_freq", passed=bool(ok),
                      quantity="raising P raises the low-frequency (f = 0) robustness bound",
                      params=p, note="RB(f = 0) for P = 4 .. 12: " + "; ".join(
                          f"{k}: " + ", ".join(f"{x:.4g}" for x in low(fam_P, k)) for k in KINDS)
                      + f". With one model order n = {N_FIXED} for every P it rises for "
                      + ", ".join(k for k, v in ok_fixed.items() if v) + " only: "
                      + "; ".join(f"{k}: {low(fixed, k)[0]:.4g} -> {low(fixed, k)[-1]:.4g}"
                                  for k in KINDS)
                      + ". The bounds shrink as the (non-minimal) loop grows with n")
    kp = [fam_P[P][0].norm_K for P in PS]
    study.qualitative("ch6.fig6_4.K_decreases", passed=bool(strictly_decreasing(kp)),
                      quantity="raising P lowers ||K_mpc|| (like lam)", params=p,
                      note=", ".join(f"P = {P}: {k:.4f}" for P, k in zip(PS, kp, strict=True)))
    rP = _ratio(fam_P, 12, 8, "gain", -1)
    rL = _ratio(fam_lam, 2.0, 0.0, "gain", -1)
    kP, kL = fam_P[12][0].norm_K, fam_lam[2.0][0].norm_K
    study.qualitative("ch6.fig6_3.gain_P_limited", passed=bool(rL - 1 > rP - 1),
                      quantity="gain mismatch: P does little at high frequency, lam a lot",
                      params={"P": [8, 12], "lam": [0.0, 2.0], "n": "P"},
                      note=f"RB_gain at f = 1: P 8 -> 12 x{rP:.3f} (||K|| -> {kP:.3f}); "
                           f"lam 0 -> 2 x{rL:.3f} (||K|| -> {kL:.3f}); at f = 0: P x"
                           f"{_ratio(fam_P, 12, 8, 'gain', 0):.3f}, lam x"
                           f"{_ratio(fam_lam, 2.0, 0.0, 'gain', 0):.3f}; with n = {N_FIXED} "
                           f"for both P: x{_ratio(fixed, 12, 8, 'gain', -1):.3f} at f = 1")
    th = fam_P[12][1]["theta"].rb / fam_P[8][1]["theta"].rb
    thf = fixed[12][1]["theta"].rb / fixed[8][1]["theta"].rb
    study.qualitative("ch6.fig6_3.theta_P_good", passed=bool(np.mean(th > 1) >= 0.9),
                      quantity="P is a good tuning parameter for dtheta (RB_theta rises "
                               "with P at >= 90 % of frequencies)", params={"P": [8, 12], "n": "P"},
                      note=f"RB_theta(P = 12) / RB_theta(P = 8) > 1 at {100 * np.mean(th > 1):.0f} "
                           f"% of the grid (ratio {th.min():.3f} .. {th.max():.3f}); with one "
                           f"model order n = {N_FIXED}: {100 * np.mean(thf > 1):.0f} % (ratio "
                           f"{thf.min():.3f} .. {thf.max():.3f})")


def _m_claims(study, fam_M) -> None:
    ev, ok = [], True
    for k in KINDS:
        R = np.array([fam_M[M][1][k].rb for M in MS])
        frac = float(np.mean(R[0] >= R.max(axis=0) * (1 - 1e-12)))
        ok &= frac >= 0.9
        ev.append(f"{k}: {100 * frac:.0f} %")
    study.qualitative("ch6.fig6_5.M1_best", passed=bool(ok),
                      quantity="M = 1 gives the largest bound for every mismatch type at "
                               "almost every frequency (>= 90 % of the grid)",
                      params={"P": P0, "lam": 0.0, "M": list(MS)},
                      note="share of frequencies where M = 1 is best: " + "; ".join(ev)
                           + "; min RB per M: " + "; ".join(
                               f"M = {M}: " + ", ".join(f"{k} {fam_M[M][1][k].min:.3g}"
                                                        for k in KINDS) for M in MS))
    kn = [fam_M[M][0].norm_K for M in MS]
    study.qualitative("ch6.fig6_6.K_sensitive_M", passed=kn[1] / kn[0] > 2,
                      quantity="||K_mpc|| is very sensitive to M (M = 1 -> 2 changes it by > 2 x)",
                      params={"P": P0, "lam": 0.0, "M": list(MS)},
                      note=", ".join(f"M = {M}: {k:.4f}" for M, k in zip(MS, kn, strict=True))
                           + "; lam = 0, M >= 2 places the controller poles at 0 (deadbeat)")


def _bounds_fig(study, name, title, fam) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(8.4, 6.4), sharex=True)
    f = OMEGAS / np.pi
    for ax, kind in zip(axes.ravel(), KINDS, strict=True):
        for label, (_, curves) in fam.items():
            ax.semilogy(f, curves[kind].rb, lw=1.1, label=label)
        ax.set_title(PANEL[kind], fontsize=9)
        ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        for which in (ax.yaxis.set_major_formatter, ax.yaxis.set_minor_formatter):
            which(PLAIN)  # plain labels: mathtext log labels are slow to lay out
        ax.grid(True, which="both", lw=0.3)
    for ax in axes[1]:
        ax.set_xlabel("normalised frequency w / pi")
    for ax in axes[:, 0]:
        ax.set_ylabel("RB(w)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.08, top=0.90, hspace=0.22, wspace=0.2)
    study.figure(name, fig)


def _gain_fig(study, name, title, loops, curve=None) -> None:
    ncol = 2 if curve is not None else 1
    fig, axes = plt.subplots(1, ncol, figsize=(4.2 * ncol + 1.0, 3.6), squeeze=False)
    ax = axes[0, 0]
    for label, loop in loops.items():
        k = loop.K.ravel()
        ax.plot(np.arange(1, k.size + 1), k, "o-", ms=3, lw=1,
                label=f"{label} (||K|| = {loop.norm_K:.3f})")
    ax.set_xlabel("state index (Ym(k+i-1|k))")
    ax.set_ylabel("K_mpc entry")
    ax.legend(fontsize=7)
    ax.grid(True, lw=0.3)
    if curve is not None:
        x, y, xl = curve
        axes[0, 1].plot(x, y, "k-")
        axes[0, 1].set_xlabel(xl)
        axes[0, 1].set_ylabel("||K_mpc||_2")
        axes[0, 1].grid(True, lw=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    study.figure(name, fig)


# ------------------------------------------------------------------------- Table 6.3
def _table6_3(study) -> None:
    w = np.pi * np.array([F0, FM, FC])
    maker = {"lam": lambda v: _ctrl(lam=float(v)), "P": lambda v: _ctrl(P=int(v)),
             "M": lambda v: _ctrl(M=int(v)), "P_fixed_n": lambda v: _ctrl(P=int(v), n=N_FIXED)}
    sens = {name: rb.rb_sensitivity(maker[name], base, step, param=name, scheme=scheme,
                                    omegas=w, kinds=KINDS, observer_gain=OBSERVER)
            for name, scheme, base, step in SENSITIVITY}
    rows = []
    for kind in KINDS:
        for name, s in sens.items():
            rows.append([kind, name, f"{s.scheme} at {s.base:g}, h = {s.step:g}",
                         f"{s.norm_K[0]:.4f} / {s.norm_K[1]:.4f}",
                         *(1e3 * s.drb[kind]), *(1e3 * s.per_gain(kind))])
    study.table("table6_3", ["mismatch", "zeta", "difference", "||K|| at the two points",
                             "dRB/dzeta f0=0 (x1e-3)", "dRB/dzeta fm=0.17 (x1e-3)",
                             "dRB/dzeta fc=0.6 (x1e-3)", "dRB/d(-||K||) f0 (x1e-3)",
                             "dRB/d(-||K||) fm (x1e-3)", "dRB/d(-||K||) fc (x1e-3)"], rows,
                title="Table 6.3 recomputed (the printed table is garbled beyond recovery of "
                      "its column order): finite differences of RB at P = 8, M = 1, lam = 0; "
                      "lam central at 0.2 (h = 0.2), P central at 8 (h = 1, n = P; P_fixed_n: "
                      f"n = {N_FIXED} for both), M forward at 1 (h = 1; M = 0 does not exist). "
                      "The last three columns divide by the change of ||K_mpc|| ('compared "
                      "using the same controller gain')")
    k0 = rb.nominal_loop(_ctrl(), OBSERVER).norm_K
    k9 = rb.nominal_loop(_ctrl(P=9), OBSERVER).norm_K
    study.qualitative("ch6.table6_3.K_band", passed=bool(K_BAND[0] <= k9 and exceeds(k0, k9)
                                                         and k0 <= K_BAND[1]),
                      quantity="the nominal design sits in the ||K_mpc|| band 0.45-0.50 the "
                               "text names",
                      params={"P": [8, 9], "M": M0, "lam": 0.0},
                      note=f"||K_mpc|| = {k0:.4f} (P = 8) and {k9:.4f} (P = 9); lam = 0 .. 0.4 "
                           f"spans {sens['lam'].norm_K[0]:.4f} .. {sens['lam'].norm_K[1]:.4f}")
    g = {n: {k: s.per_gain(k) for k in KINDS} for n, s in sens.items()}
    claims = {
        "phi": ("dPhi: P helps most at low frequency, lam at medium and high",
                g["P"]["phi"][0] > g["lam"]["phi"][0]
                and all(g["lam"]["phi"][i] > g["P"]["phi"][i] for i in (1, 2))),
        "theta": ("dtheta: every parameter raises RB per unit gain reduction, lam the most",
                  all(np.all(g[n]["theta"] > 0) for n in ("lam", "P"))
                  and np.all(g["lam"]["theta"] >= np.maximum(g["P"]["theta"], g["M"]["theta"]))),
        "gain": ("dk: lam raises RB at high frequency; only P acts at low frequency",
                 g["lam"]["gain"][2] > 0
                 and abs(g["P"]["gain"][0]) > abs(g["lam"]["gain"][0])),
        "general": ("general: lam has the largest effect at high frequency, P at medium and low",
                    g["lam"]["general"][2] > g["P"]["general"][2]
                    and all(g["P"]["general"][i] > g["lam"]["general"][i] for i in (0, 1))),
    }
    for kind, (claim, ok) in claims.items():
        study.qualitative(f"ch6.table6_3.{kind}", passed=bool(ok), quantity=claim,
                          params={"frequencies": [F0, FM, FC], "measure": "dRB/d(-||K||)"},
                          note="; ".join(f"{n}: " + ", ".join(f"{1e3 * x:.3g}" for x in g[n][kind])
                                         for n in sens) + " (x1e-3 at f0, fm, fc)")
