"""Sec. 2.7 case studies (pp. 29-31; Figs. 2.4-2.6, pp. 31-33).

Slow-mode tail fits and DMPC without / with feedback.

Case 1: G(s) = 1/((s+0.2)(s^2+s+1)), Case 2: 1/((s-0.2)(s^2+s+1)), Ts = 0.2, n = 30,
N = 120 (the "remainder of the 90 points"), first-order slow model fitted to S_31..S_120.
MPC: M = 1, P = 10, lam = 0, no constraints, on the fitted dual model (theta = S_1..S_31,
r from A2 Delta).  The true plant is the exact continuous plant (ZOH).

Settings the thesis does not state: the estimator (default: output-error LS anchored at
S(30) = S_30, REPRODUCTION.md; equation-error and slope-constrained variants reported
beside it), the figures' setpoint (a unit step at k = 0) and length (300 samples,
t = 0..60, long enough for Case 2's divergence to show), and the deadbeat observer's form
(workbench.estimation.deadbeat, filter form of workbench.simulation.loop).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from workbench import design
from workbench.analysis.loops import observer_loop
from workbench.estimation import deadbeat
from workbench.identification.tail import METHODS, fit_tail
from workbench.model import plants
from workbench.simulation import simulate

ID = "ch2.cases"
TITLE = "Dual-model tail fits and DMPC of a stable and an unstable process"
SOURCE = "Sec. 2.7.1 (p. 30), 2.7.2 (p. 31), Figs. 2.4-2.6 (pp. 31-33)"

TS, N_DIV, N_DATA = 0.2, 30, 120
#: The window end that reproduces the print: equation-error LS, n = 30, k = 31..88 gives
#: all eight printed digits of both cases; over n = 20..44, N <= 200 it is the only
#: (n, N) that does for the equation-error estimator (the text suggests N = 120).
N_REPRO, METHOD_REPRO = 88, "ee"
P, M, LAM = 10, 1, 0.0
STEPS, SETPOINT = 300, 1.0
DEFAULT_METHOD = "oe"
FAST = [1.0, 1.0, 1.0]  # s^2 + s + 1
CASES = {
    1: dict(plant=plants.tf([1.0], np.polymul([1.0, 0.2], FAST), Ts=TS), slow_pole=-0.2),
    2: dict(plant=plants.tf([1.0], np.polymul([1.0, -0.2], FAST), Ts=TS), slow_pole=0.2),
}
#: Printed fits A = 1 - a q^-1, B = b q^-1 (sec. 2.7.1, p. 30; sec. 2.7.2, p. 31).
PUBLISHED_FIT = {1: dict(a="0.9638", b="0.1823"), 2: dict(a="1.0408", b="0.2019")}
#: Printed "true discrete model corresponding to the slow mode 1/(s+0.2)" (sec. 2.7.1, p. 30).
PUBLISHED_TRUE = {1: dict(a="0.9608", b="0.1961")}


def run(study) -> None:
    rows = []
    fits = {}
    for c, case in CASES.items():
        S = case["plant"].step(N_DATA + 1)  # one more for the N = 121 sensitivity note
        a_true, b_true = _true_slow_mode(case)
        _record_true(study, c, case, a_true, b_true)
        for method in METHODS:
            fit = fit_tail(S, N_DIV, order=1, method=method, N=N_DATA)
            fits[c, method] = fit
            ids = [f"ch2.case{c}.{method}"] + ([f"ch2.case{c}"] if method == DEFAULT_METHOD else [])
            note = (_fit_note(c, fit, S) + f"; the window end is not stated: {METHOD_REPRO} "
                    f"with N = {N_REPRO} (k = {N_DIV + 1}..{N_REPRO}) reproduces the print "
                    f"(ch2.case{c}.{METHOD_REPRO}_N{N_REPRO})")
            for prefix in ids:
                for q in ("a", "b"):
                    # the default reading counts the printed number; the others are readings
                    study.compare(
                        f"{prefix}.{q}", PUBLISHED_FIT[c][q], getattr(fit, q),
                        quantity=f"fitted {'A = 1 - a q^-1' if q == 'a' else 'B = b q^-1'}",
                        params={"n": N_DIV, "N": N_DATA, "order": 1, "method": method},
                        if_differs="unspecified-in-thesis", note=note, pole=q == "a",
                        role="printed" if prefix == f"ch2.case{c}" else "reading")
            rows.append([c, method, fit.a[0], fit.b, PUBLISHED_FIT[c]["a"], PUBLISHED_FIT[c]["b"],
                         fit.rms, fit.gain, fit.solver])
        fit = fit_tail(S, N_DIV, order=1, method=METHOD_REPRO, N=N_REPRO)
        for q in ("a", "b"):
            study.compare(
                f"ch2.case{c}.{METHOD_REPRO}_N{N_REPRO}.{q}", PUBLISHED_FIT[c][q],
                getattr(fit, q), role="reading", pole=q == "a",
                quantity=f"fitted {'A = 1 - a q^-1' if q == 'a' else 'B = b q^-1'}, window "
                         f"k = {N_DIV + 1}..{N_REPRO}",
                params={"n": N_DIV, "N": N_REPRO, "order": 1, "method": METHOD_REPRO},
                if_differs="unexplained",
                note=f"the reading that reproduces the print: plain equation-error least "
                     f"squares, n = {N_DIV} as printed, window k = {N_DIV + 1}..{N_REPRO} "
                     f"(a = {fit.a[0]:.5f}, b = {fit.b:.5f}); found by a search over n = "
                     "20..44, N <= 200 (the only (n, N) matching both cases); the N = 120 "
                     "items beside it do not reproduce the print")
        rows.append([c, f"{METHOD_REPRO} N={N_REPRO}", fit.a[0], fit.b, PUBLISHED_FIT[c]["a"],
                     PUBLISHED_FIT[c]["b"], fit.rms, fit.gain, fit.solver])
    study.table("ch2_cases_fits", ["case", "method", "a", "b", "thesis a", "thesis b",
                                   "output-error RMS", "DARMA gain b/(1-a)", "solver"], rows,
                title=f"First-order tail fits, n = 30, N = 120 (sec. 2.7), and the reading "
                      f"that reproduces the print ({METHOD_REPRO}, N = {N_REPRO})")
    _case1_nofeedback(study, fits[1, DEFAULT_METHOD])
    _case2_loops(study, fits[2, DEFAULT_METHOD])


def _true_slow_mode(case) -> tuple[float, float]:
    """a = exp(p Ts) of the slow pole; b = K (1 - a) with K the plant gain (tail S_k -> K)."""
    a = float(np.exp(case["slow_pole"] * TS))
    return a, float(case["plant"].dcgain()) * (1.0 - a)


def _record_true(study, c, case, a_true, b_true) -> None:
    zoh_b = (a_true - 1.0) / case["slow_pole"]  # ZOH of 1/(s - p): (e^{pTs} - 1)/p q^-1
    note = (f"a = exp({case['slow_pole']:+g} * {TS}) = {a_true:.6f}; B(1) of the tail "
            f"S_k -> K + c a^k is b = K (1 - a) with K = G(0) = {float(case['plant'].dcgain()):g}: "
            f"{b_true:.6f}, the same number as the ZOH numerator of the slow factor "
            f"1/(s {-case['slow_pole']:+g}) alone ({zoh_b:.6f}) because that factor's gain "
            "equals the plant's (s^2 + s + 1 has unit gain)")
    params = {"Ts": TS, "slow pole": case["slow_pole"]}
    pub = PUBLISHED_TRUE.get(c, {})
    for q, v in (("a", a_true), ("b", b_true)):
        study.compare(f"ch2.case{c}.true.{q}", pub.get(q), v, params=params,
                      quantity=f"true slow-mode discretisation, {q}", note=note)


def _fit_note(c, fit, S) -> str:
    """Solver, residual and how far the neighbouring settings move the estimate."""
    near = [fit_tail(S, n, method=fit.method, N=N) for n in (29, 31) for N in (119, 121)]
    a_rng = (min(f.a[0] for f in near), max(f.a[0] for f in near))
    b_rng = (min(f.b for f in near), max(f.b for f in near))
    pub = PUBLISHED_FIT[c]
    text = (f"{fit.solver}; output-error RMS {fit.rms:.3g}, DARMA gain {fit.gain:.4f} (printed "
            f"fit: {float(pub['b']) / (1 - float(pub['a'])):.4f}); n = 29, 31 and N = 119, 121 "
            f"give a in [{a_rng[0]:.5f}, {a_rng[1]:.5f}], b in [{b_rng[0]:.5f}, {b_rng[1]:.5f}]")
    if fit.method != "slope":
        scan = [fit_tail(S, n, method=fit.method, N=N_DATA).a[0] for n in range(10, 61)]
        text += f"; over n = 10..60 a stays in [{min(scan):.5f}, {max(scan):.5f}]"
    return text


def _design(fit):
    model = fit.dual_model(Ts=TS)
    return model, design.unconstrained(model, P, M, LAM)


def _case1_nofeedback(study, fit) -> None:
    plant = CASES[1]["plant"]
    model, ctrl = _design(fit)
    res = simulate(ctrl, plant, STEPS, setpoint=SETPOINT, observer="none", method="python")
    offset = SETPOINT - res.y[-1, 0]
    g_model = float(model.step(5000)[-1, 0, 0])  # settled: slow pole 0.963^5000 ~ 0
    g_true = float(plant.dcgain())
    predicted = SETPOINT * (1.0 - g_true / g_model)
    params = {"n": N_DIV, "P": P, "M": M, "lam": LAM, "observer": "none", "setpoint": SETPOINT,
              "steps": STEPS}
    study.new("ch2.case1.offset_nofeedback", offset, params=params,
              quantity="steady-state error ysp - y(k = 299), exact plant, no feedback",
              note=f"the dual model's gain is {g_model:.4f} (true {g_true:g}; it continues the "
                   f"data beyond S_31 with A2 Delta, not with b: the DARMA gain b/(1-a) is "
                   f"{fit.gain:.4f}); ysp (1 - G/G_model) = {predicted:.5f}; y(k = 299) - "
                   f"y(k = 249) = {res.y[-1, 0] - res.y[-51, 0]:.1e}")
    small = 0.0 < abs(offset) <= 0.05 * SETPOINT
    study.qualitative("ch2.case1.fig2_4.small_offset", bool(small), params=params,
                      quantity="small gain mismatch -> small steady-state error (Fig. 2.4)",
                      note=f"criterion 0 < |offset| <= 5 % of the setpoint: offset {offset:.5f} "
                           f"({100 * offset / SETPOINT:.2f} %), model gain error "
                           f"{100 * (g_model / g_true - 1):.2f} %")
    loop = observer_loop(ctrl, plant, None)
    study.new("ch2.case1.rho_nofeedback", loop.spectral_radius, params=params,
              quantity="spectral radius, plant + model + MPC loop without feedback",
              note=_loop_note(loop) + "; the pole at 1 is the input level, never corrected "
                   "without feedback (the loop is marginal, y still settles from rest)")
    _figure(study, "fig2_4", res, "Fig. 2.4: Case 1, DMPC without feedback")


def _case2_loops(study, fit) -> None:
    plant = CASES[2]["plant"]
    model, ctrl = _design(fit)
    base = {"n": N_DIV, "P": P, "M": M, "lam": LAM, "setpoint": SETPOINT, "steps": STEPS}
    res_none = simulate(ctrl, plant, STEPS, setpoint=SETPOINT, observer="none", method="python")
    loop_none = observer_loop(ctrl, plant, None)
    study.new("ch2.case2.rho_nofeedback", loop_none.spectral_radius,
              params={**base, "observer": "none"},
              quantity="spectral radius, plant + model + MPC loop without feedback",
              note=_loop_note(loop_none) + f"; = the plant's unstable pole exp(0.2 Ts) = "
                   f"{np.exp(0.2 * TS):.7f}, which no model-side loop can move")
    y = res_none.y[:, 0]
    growth = (y[-1] - y[-2]) / (y[-2] - y[-3])
    diverges = abs(y[-1]) > 10 * SETPOINT and abs(growth - loop_none.spectral_radius) < 1e-3
    study.qualitative("ch2.case2.fig2_5.diverges", bool(diverges),
                      params={**base, "observer": "none"},
                      quantity="without feedback the unstable process diverges (Fig. 2.5)",
                      note=f"|y - 1| <= {np.max(np.abs(y[50:100] - SETPOINT)):.3f} for k = 50..99, "
                           f"then y(k = 299) = {y[-1]:.1f}; late growth ratio "
                           f"dy(299)/dy(298) = {growth:.5f} (rho = "
                           f"{loop_none.spectral_radius:.5f}); criterion |y(299)| > 10 and "
                           "growth ratio within 1e-3 of rho")
    _figure(study, "fig2_5", res_none, "Fig. 2.5: Case 2, DMPC without feedback")

    L = deadbeat(model)
    res_db = simulate(ctrl, plant, STEPS, setpoint=SETPOINT, observer=L, method="python")
    loop_db = observer_loop(ctrl, plant, L)
    study.new("ch2.case2.rho_deadbeat", loop_db.spectral_radius,
              params={**base, "observer": "deadbeat"},
              quantity="spectral radius, plant + deadbeat observer + MPC loop",
              note=_loop_note(loop_db) + f"; verdict {loop_db.verdict}; deadbeat L_i = "
                   f"sum_j r_j L_(i-j): L_2 = {L[1, 0]:.4f}, L_31 = {L[-1, 0]:.4f}")
    loop_dmc = observer_loop(ctrl, plant, "dmc")
    study.new("ch2.case2.rho_dmc", loop_dmc.spectral_radius,
              params={**base, "observer": "dmc"},
              quantity="spectral radius with the DMC bias observer L = [1 .. 1] instead",
              note=_loop_note(loop_dmc) + f"; verdict {loop_dmc.verdict}: output-bias feedback "
                   "cannot stabilise the open-loop unstable process")
    e = np.abs(res_db.y[:, 0] - SETPOINT)
    tracks = loop_db.verdict == "stable" and e[-1] < 1e-3
    study.qualitative("ch2.case2.fig2_6.stable", bool(tracks),
                      params={**base, "observer": "deadbeat"},
                      quantity="deadbeat feedback gives stable closed-loop control (Fig. 2.6)",
                      note=f"|ysp - y| at k = 299: {e[-1]:.1e} (criterion < 1e-3 and a stable "
                           f"loop), max |y| {np.max(np.abs(res_db.y)):.3f}, rho "
                           f"{loop_db.spectral_radius:.4f}")
    _figure(study, "fig2_6", res_db, "Fig. 2.6: Case 2, DMPC with deadbeat feedback")


def _loop_note(loop) -> str:
    return (f"{loop.method}: dominant pole {loop.dominant:.6f}, naive eigvals spectral radius "
            f"{loop.spectral_radius_naive:.7f}, condition number {loop.dominant_condition:.3g} "
            f"(error bound {loop.error_bound:.1e})")


def _figure(study, name: str, res, title: str) -> None:
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    ax1.plot(res.t, res.ysp[:, 0], color="0.5", ls="--", lw=0.8, label="setpoint")
    ax1.plot(res.t, res.y[:, 0], "k-", lw=1.2, label="y (exact plant)")
    ax1.set_ylabel("output y")
    ax1.legend(loc="best")
    ax1.set_title(title)
    ax2.step(res.t, res.u[:, 0], "tab:blue", where="post", lw=1.0)
    ax2.set_ylabel("input u")
    ax2.set_xlabel(f"time (Ts = {TS}, n = {N_DIV}, P = {P}, M = {M}, lam = {LAM:g})")
    fig.tight_layout()
    study.figure(name, fig)
