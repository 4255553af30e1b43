"""Sec. 5.4-5.5 (pp. 75-91 per the contents): dual-model observers, Table 5.1, Figs. 5.4-5.11.

Cases
-----
* Sec. 5.5.3: Y = e^-s/(10s+1) U + 1/(20s+1) D, Ts = 1, P = 20, M = 2, lam = 0; n = 21
  (22 gains), Phi from A2 D2 Delta with A2 = 1 - e^-0.1 q^-1, D2 = 1 - e^-0.05 q^-1
  (REPRODUCTION.md).  Integrator design: D2 replaced by 1 - q^-1 in the model the
  observer predicts with and in its deadbeat gain; beta-observer K = 1 + beta (K_db - 1),
  beta = 0.2.
* Sec. 5.4.3 / 5.5.1-5.5.2 (Figs. 5.4-5.8, Table 5.1): a first-order slow mode
  A2 = 1 + r2 q^-1 with r2 = -0.8 (the pole at 0.8 the text names).

Settings the thesis does not state: the first-order example's process and order
(G = 0.2 q^-1 / (1 - 0.8 q^-1), n = 20; the observer results depend only on r and n);
Lee-Morari f = 0.5 and 0.8; Kalman noise model T = [1 .. 1] (step-type, T dw with white
dw), W = V = 1; the disturbance of Figs. 5.10-5.11 (a unit step in D at k = 10, setpoint
0, 150 samples); the settling band (|y| <= 0.02, 2 % of the disturbance); for Fig. 5.7 the
noise vector (I - K H) T Delta read as the differenced (I - K H) T with T = [1 .. 1]
(the reading that reproduces the bullets of sec. 5.5, see noise_propagation).
Also reported, as variants: the integrator gain used inside the D2 model (Phi unchanged,
ids *.integrator_fixed_phi) and a Kalman design for sec. 5.5.3 (T = step coefficients of
1/(20s+1), W = V = 1; ids *.kalman).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from workbench import design
from workbench.app.report.records import strictly_increasing
from workbench.estimation import observers as obs
from workbench.model import plants
from workbench.model.dualmodel import DualModel, r_from_A2
from workbench.simulation import simulate

ID = "ch5.observers"
TITLE = "Observer design for the dual model: deadbeat, beta, N_FB, Lee-Morari, Kalman"
SOURCE = "Sec. 5.4-5.5 (pp. 75-91), Table 5.1, Figs. 5.4-5.11"

# --- sec. 5.5.3 ---------------------------------------------------------------------
TS, N, P, M, LAM = 1.0, 21, 20, 2, 0.0
PROCESS = plants.tf([1.0], [10.0, 1.0], delay=1.0, Ts=TS)
DISTURBANCE = plants.tf([1.0], [20.0, 1.0], Ts=TS)
A2 = [1.0, -np.exp(-0.1)]
D2 = [1.0, -np.exp(-0.05)]
BETA = 0.2
#: Printed gain vectors (sec. 5.5.3, p. 89): entry index (1-based) -> value.
PUBLISHED_GAINS = {
    "integrator": {1: "1", 2: "2.90", 3: "5.63", 4: "9.09", 5: "13.22", 6: "19.97", 22: "142.34"},
    "deadbeat": {1: "1", 2: "2.85", 3: "5.44", 4: "8.64", 5: "12.35", 6: "16.49", 22: "98.23"},
    "beta": {1: "1", 2: "1.37", 3: "1.88", 4: "2.52", 5: "3.27", 6: "4.10", 22: "20.45"},
}
#: Why a printed entry may not reproduce (evidence in the item note).
GAIN_NOTES = {("integrator", 6): "ocr", ("deadbeat", 2): "ocr"}
DIST_STEP_K, DIST_SIZE, STEPS, SETTLE_BAND = 10, 1.0, 150, 0.02
DESIGNS = ("dmc", "integrator", "deadbeat", "beta")
STYLE = {"dmc": "-.", "integrator": ":", "deadbeat": "-", "beta": "--"}  # as in Figs. 5.10/5.11

# --- first-order example (secs. 5.4.3, 5.5.1, 5.5.2) --------------------------------
R2 = -0.8
N1 = 20
FIRST_ORDER = plants.dtf([0.0, 1.0 + R2], [1.0, R2], Ts=1.0)
N_FB = 8
#: Sec. 5.5.1: "the eigenvalues ... are changed significantly from the origin to 0.8".
PUBLISHED_NFB8_RADIUS = "0.8"
#: Sec. 5.5.2: "for beta = 0.2, the dominant pole ... becomes (1-0.2)*0.80 = 0.64".
PUBLISHED_BETA_POLE = "0.64"
#: Table 5.1 (sec. 5.5.2, pp. 85-89), pole column, as formulas of the tuning parameter.
TABLE_5_1 = {
    "lee_morari": dict(T="step type [0 .. 0 1]", gain="f [1 .. 1]", pole=lambda f: 1 - f),
    "deadbeat": dict(T="general", gain="deadbeat K_db", pole=lambda _: 0.0),
    "beta": dict(T="general", gain="1 + beta (K_db - 1)", pole=lambda b: -(1 - b) * R2),
    "kalman": dict(T="general (here [1 .. 1], W = V = 1)", gain="optimal Riccati solution",
                   pole=None),
}
TUNING = {"lee_morari": (0.5, 0.8), "beta": (0.2, 0.5)}


def run(study) -> None:
    head = "Settings the thesis does not state: "
    study.log(head + " ".join(__doc__.split(head)[1].split()))
    model = DualModel.from_plant(PROCESS, N, slow={"A2": np.convolve(A2, D2)})
    model_int = obs.integrator_model(model, D2)
    gains = {"dmc": obs.dmc(model), "integrator": obs.deadbeat(model_int),
             "deadbeat": obs.deadbeat(model), "beta": obs.beta(model, BETA),
             "kalman": obs.kalman(model, T=DISTURBANCE.step(N + 1), W=1.0, V=1.0)}
    models = {"dmc": model, "integrator": model_int, "deadbeat": model, "beta": model,
              "kalman": model}
    _gain_vectors(study, gains)
    _observer_poles_5_5_3(study, model, gains)
    first = DualModel.from_step(FIRST_ORDER.step(N1 + 1), N1, r_from_A2([1.0, R2]))
    _table_5_1(study, first)
    _figs_5_4_to_5_8(study, first)
    _simulations(study, models, gains, model)


# ------------------------------------------------------------------------ gains (p. 94)
def _gain_vectors(study, gains) -> None:
    rows = []
    for kind, printed in PUBLISHED_GAINS.items():
        k = gains[kind][:, 0]
        diffs = []
        for i, text in printed.items():
            reason = GAIN_NOTES.get((kind, i), "unexplained")
            study.compare(f"ch5.gain.{kind}.k{i}", text, k[i - 1],
                                 quantity=f"{kind} observer gain k_{i}",
                                 params={"n": N, "beta": BETA} if kind == "beta" else {"n": N},
                                 if_differs=reason, note=_gain_note(kind, i, k))
            diffs.append(abs(k[i - 1] - float(text)))
        study.new(f"ch5.gain.{kind}", k, quantity=f"{kind} gain vector K (22 entries)",
                  params={"n": N},
                  note=f"max |computed - printed| over the {len(printed)} printed entries "
                       f"{max(diffs):.4f}; printed entries k_1..k_6, k_22")
    for i in range(N + 1):
        rows.append([i + 1] + [gains[kd][i, 0] for kd in ("integrator", "deadbeat", "beta")]
                    + [PUBLISHED_GAINS[kd].get(i + 1, "") for kd in
                       ("integrator", "deadbeat", "beta")])
    study.table("ch5_gains", ["i", "integrator", "deadbeat", "beta = 0.2", "thesis integrator",
                              "thesis deadbeat", "thesis beta"], rows,
                title="Observer gain vectors of sec. 5.5.3 (n = 21)")


def _gain_note(kind: str, i: int, k: np.ndarray) -> str:
    if (kind, i) == ("integrator", 6):
        return (f"k_6 = {k[5]:.4f}; the printed 19.97 breaks the smooth sequence 13.22 -> "
                f"19.97 -> .. (computed increments {k[4] - k[3]:.2f}, {k[5] - k[4]:.2f}); "
                "17.97 misread as 19.97")
    if (kind, i) == ("deadbeat", 2):
        return (f"k_2 = 1 + e^-0.1 + e^-0.05 = {k[1]:.5f} rounds to 2.86; the beta vector's "
                f"printed k_2 = 1.37 = 1 + 0.2 (k_2^db - 1) needs k_2^db in [2.825, 2.875), "
                "both consistent with 2.856")
    if kind == "beta" and i in (3, 4):
        k_db = float(PUBLISHED_GAINS["deadbeat"][i])
        return (f"computed {k[i - 1]:.5f}; the printed value is its truncation, not its "
                f"rounding; the thesis's own printed k_{i}^db = {k_db:g} gives "
                f"1 + {BETA} ({k_db:g} - 1) = {1 + BETA * (k_db - 1):.4f}, which also rounds "
                "up (the other printed entries are rounded)")
    if kind == "integrator" and i == 5:
        return (f"computed {k[4]:.7f}, which rounds to 13.23; the printed 13.22 is its "
                "truncation (the other printed entries are rounded)")
    return ""


POLE_NOTES = {
    "integrator": "; deadbeat on its own model (A2 (1 - q^-1) Delta in Phi)",
    "integrator_fixed_phi": "; variant reading: the integrator gain used in the D2 model",
    "nfb8": "; N_FB = 8 on the second-order slow polynomial A2 D2: eq. 5.22 covers only a "
            "first-order A2, here the feedback horizon destabilises the observer",
    "kalman": "; T = step coefficients t_1..t_22 of 1/(20s+1), W = V = 1 (eq. 5.16); the "
              "process mode e^-0.1 is not excited by T and stays",
}


# ------------------------------------------------------- observer poles, sec. 5.5.3
def _observer_poles_5_5_3(study, model, gains) -> None:
    model_int = obs.integrator_model(model, D2)
    cases = {"dmc": (model, gains["dmc"]), "deadbeat": (model, gains["deadbeat"]),
             "beta": (model, gains["beta"]), "integrator": (model_int, gains["integrator"]),
             "integrator_fixed_phi": (model, gains["integrator"]),
             "nfb8": (model, obs.nfb(model, N_FB)), "kalman": (model, gains["kalman"])}
    for name, (mdl, K) in cases.items():
        pr = obs.observer_poles(mdl, K)
        study.new(f"ch5.poles.{name}.radius", pr.spectral_radius,
                  quantity="exact spectral radius of (I - K H) Phi (eq. 5.20)",
                  params={"n": N, "observer": name},
                  note=f"set poles {_fmt_list(pr.controllable)}, {pr.structural_zeros} "
                       f"structural zeros (largest zeroed |c_i|/sum|terms| "
                       f"{pr.largest_zeroed:.1e}); naive eigvals radius "
                       f"{pr.spectral_radius_naive:.4f}; verdict {pr.verdict}"
                       + POLE_NOTES.get(name, ""))
    pb = obs.observer_poles(model, gains["beta"])
    study.new("ch5.beta_pole.sec5_5_3", pb.dominant, quantity="dominant beta-observer pole",
              params={"beta": BETA, "n": N},
              note="second-order slow polynomial A2 D2: the poles are the roots of "
                   "z^2 [beta + (1 - beta) A2 D2(z^-1)], not -(1 - beta) r2; modulus "
                   f"{abs(pb.dominant):.4f} = sqrt((1 - beta) e^-0.15)")


# ------------------------------------------------------------------------ Table 5.1
def _table_5_1(study, first) -> None:
    dmc_model = DualModel.from_step(FIRST_ORDER.step(N1 + 1), N1, r_from_A2([1.0]))
    rows = []
    for method, spec in TABLE_5_1.items():
        for t in TUNING.get(method, (None,)):
            sym = "f" if method == "lee_morari" else "beta"
            tag = "" if t is None else f".{sym}{t:g}".replace("0.", "0_")
            if method == "lee_morari":
                mdl, K = dmc_model, obs.lee_morari(dmc_model, t)
            elif method == "beta":
                mdl, K = first, obs.beta(first, t)
            else:
                mdl, K = first, obs.observer_gain(first, method)
            pr = obs.observer_poles(mdl, K)
            formula = spec["pole"]
            printed = None if formula is None else f"{formula(t):.4g}"
            params = {"n": N1, "r2": R2 if mdl is first else 0.0}
            if t is not None:
                params[sym] = t
            study.compare(f"ch5.table5_1.{method}{tag}.pole", printed, pr.dominant,
                          quantity="dominant exact observer pole", params=params,
                          note=f"naive eigvals radius {pr.spectral_radius_naive:.4f}; set poles "
                               f"{_fmt_list(pr.controllable)}", pole=True)
            extra = ""
            if method == "lee_morari":
                pr8 = obs.observer_poles(first, obs.lee_morari(first, t))
                extra = f"on r2 = {R2}: {_fmt_list(pr8.controllable)}"
                study.new(f"ch5.table5_1.{method}{tag}.poles_slow_model", pr8.controllable,
                          quantity="set poles of f [1..1] on the first-order slow model",
                          params={**params, "r2": R2},
                          note="1 - f plus the unmoved open-loop slow pole -r2: Table 5.1's "
                               "1 - f is the pole for a DMC model (A2 = 1)")
            if method == "kalman":
                extra = f"K = {K[0, 0]:.4f} [1 .. 1] (Lee-Morari f = 0.6180)"
            rows.append([method, spec["T"], spec["gain"], "" if t is None else t,
                         "N/A" if printed is None else printed, _fmt_list(pr.controllable),
                         pr.spectral_radius, pr.spectral_radius_naive, extra])
    study.table("table5_1", ["method", "disturbance model T", "gain K", "f / beta",
                             "thesis pole", "exact set poles", "exact radius",
                             "naive eigvals radius", "note"], rows,
                title=f"Table 5.1 recomputed (n = {N1}; Lee-Morari on A2 = 1, others on "
                      f"A2 = 1 {R2:+g} q^-1)")


# ---------------------------------------------------------------------- Figs. 5.4-5.8
def _figs_5_4_to_5_8(study, first) -> None:
    S = FIRST_ORDER.step(N1 + 1)
    idx = np.arange(1, N1 + 2)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    shapes = {}
    for label, D2x in (("D2 = 1 (step)", [1.0]), ("D2 = 1 - q^-1 (ramp)", [1.0, -1.0]),
                       ("D2 = 1 - 0.8 q^-1", [1.0, -0.8])):
        k = obs.deadbeat(DualModel.from_step(S, N1, r_from_A2(D2x)))[:, 0]
        shapes[label] = k
        ax.plot(idx, k, "o-", ms=3, label=label)
    ax.set(xlabel="state index i", ylabel="deadbeat gain k_i",
           title="Fig. 5.4: deadbeat feedback gain trajectories (A2 = 1, n = 20)")
    ax.legend()
    _save(study, "fig5_4", fig)
    k_step, k_ramp, k_fo = shapes.values()
    dk = np.diff(k_fo)
    study.qualitative("ch5.fig5_4.shapes", bool(
        np.max(np.abs(k_step - 1)) < 1e-12 and np.max(np.abs(k_ramp - idx)) < 1e-12
        and strictly_increasing(k_fo) and np.allclose(dk[1:] / dk[:-1], 0.8)),
        quantity="step D2: flat; ramp D2: straight line; 1 - 0.8 q^-1: first-order damped",
        params={"n": N1},
        note=f"max |k - 1| {np.max(np.abs(k_step - 1)):.1e}; max |k_i - i| "
             f"{np.max(np.abs(k_ramp - idx)):.1e}; first-order: increments ratio "
             f"{dk[1] / dk[0]:.4f}, k_21 = {k_fo[-1]:.4f} -> 1/(1 - 0.8) = 5")

    K_db, K_b = obs.deadbeat(first), obs.beta(first, BETA)
    K_n = obs.nfb(first, N_FB)
    K_bn = obs.nfb(first, N_FB, K_b)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for lab, K, ls in (("deadbeat", K_db, "-"), (f"N_FB = {N_FB}", K_n, "--"),
                       (f"beta = {BETA}", K_b, "-."), ("beta + N_FB", K_bn, ":")):
        ax.plot(idx, K[:, 0], ls, marker="o", ms=3, label=lab)
    ax.set(xlabel="state index i", ylabel="gain k_i",
           title="Fig. 5.5: modifications of the feedback gain trajectory (r2 = -0.8)")
    ax.legend()
    _save(study, "fig5_5", fig)

    pr_db, pr_n = obs.observer_poles(first, K_db), obs.observer_poles(first, K_n)
    dk8 = K_db[N_FB - 1, 0] - K_db[N_FB - 2, 0]
    formula = abs(R2 * dk8) ** (1 / N_FB)
    study.compare("ch5.nfb8_radius", PUBLISHED_NFB8_RADIUS, pr_n.spectral_radius,
                  quantity=f"exact spectral radius of the N_FB = {N_FB} observer",
                  params={"N_FB": N_FB, "r2": R2, "n": N1},
                  note=f"{pr_n.controllable_dim} poles on |z| = {pr_n.spectral_radius:.6f}, "
                       f"{pr_n.structural_zeros} at 0; eq. 5.22 radius "
                       f"|r2 (k_8 - k_7)|^(1/8) = {formula:.6f}; naive eigvals radius "
                       f"{pr_n.spectral_radius_naive:.6f}", pole=True)
    study.new("ch5.nfb8_radius.naive", pr_n.spectral_radius_naive,
              quantity="naive eigvals spectral radius, N_FB = 8", params={"N_FB": N_FB})
    ring = np.abs(pr_n.controllable)
    study.qualitative("ch5.fig5_6.ring", bool(
        pr_n.controllable_dim == N_FB and np.allclose(ring, 0.8, atol=1e-9)
        and pr_n.structural_zeros == N1 + 1 - N_FB and pr_db.spectral_radius == 0.0),
        quantity="deadbeat: all poles at 0; N_FB = 8: 8 poles on a circle of radius 0.8",
        params={"N_FB": N_FB, "r2": R2},
        note=f"N_FB poles: {pr_n.controllable_dim} with |z| in [{ring.min():.6f}, "
             f"{ring.max():.6f}], {pr_n.structural_zeros} at 0; deadbeat exact radius "
             f"{pr_db.spectral_radius}, naive {pr_db.spectral_radius_naive:.4f}")
    _eig_figure(study, "fig5_6", "Fig. 5.6: observer eigenvalues, deadbeat and N_FB = 8",
                [("deadbeat", pr_db), (f"N_FB = {N_FB}", pr_n)])

    noise = {lab: obs.noise_propagation(first, K, differenced=True)[:, 0]
             for lab, K in (("deadbeat", K_db), (f"N_FB = {N_FB}", K_n), (f"beta = {BETA}", K_b),
                            ("beta + N_FB", K_bn))}
    direct = {lab: obs.noise_propagation(first, K)[:, 0]
              for lab, K in (("deadbeat", K_db), (f"N_FB = {N_FB}", K_n),
                             (f"beta = {BETA}", K_b))}
    e_db, e_n, e_b = noise["deadbeat"], noise[f"N_FB = {N_FB}"], noise[f"beta = {BETA}"]
    study.qualitative("ch5.fig5_7.noise", bool(
        np.allclose(e_n[:N_FB], e_db[:N_FB]) and np.all(e_n[N_FB:] == 0)
        and np.allclose(e_b, BETA * e_db)),
        quantity="N_FB keeps the noise on the first N_FB states and cuts it off beyond; "
                 "beta reduces it",
        params={"T": "[1 .. 1]", "N_FB": N_FB, "beta": BETA},
        note=f"differenced (I - K H) T: deadbeat {_fmt_list(e_db[:4])} ..; N_FB entries "
             f"9..21 max {np.max(np.abs(e_n[N_FB:])):.1e}; beta / deadbeat = "
             f"{e_b[1] / e_db[1]:.3f}")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    for lab, e in noise.items():
        a1.plot(idx, e, "o-", ms=3, label=lab)
    for lab, g in direct.items():
        a2.plot(idx, g, "o-", ms=3, label=lab)
    a1.set(ylabel="(I - KH) T Delta", title="Fig. 5.7: effects of noise on the state estimates "
                                             "(T = [1 .. 1])")
    a2.set(xlabel="state index i", ylabel="(I - KH) T")
    a1.legend()
    _save(study, "fig5_7", fig)

    pr_b = obs.observer_poles(first, K_b)
    study.compare("ch5.beta_pole", PUBLISHED_BETA_POLE, pr_b.dominant,
                  quantity="dominant exact pole of the beta-observer",
                  params={"beta": BETA, "r2": R2, "n": N1},
                  note=f"naive eigvals dominant {pr_b.dominant_naive:.6f}; "
                       f"{pr_b.structural_zeros} structural zeros", pole=True)
    _eig_figure(study, "fig5_8", "Fig. 5.8: observer eigenvalues with beta factor",
                [(f"beta = {b:g}", obs.observer_poles(first, obs.beta(first, b)))
                 for b in (0.2, 0.5, 0.8)])


def _eig_figure(study, name, title, results) -> None:
    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(th), np.sin(th), color="0.7", lw=0.8)
    for i, (lab, pr) in enumerate(results):
        c = f"C{i}"
        ax.plot(pr.exact.real, pr.exact.imag, "o", color=c, ms=7, mfc="none",
                label=f"{lab}: exact")
        ax.plot(pr.naive.real, pr.naive.imag, "x", color=c, ms=4, label=f"{lab}: naive eigvals")
    ax.set(xlabel="Re", ylabel="Im", title=title, aspect="equal")
    ax.legend(fontsize=7, loc="lower left")
    _save(study, name, fig)


# ------------------------------------------------------------------- Figs. 5.9-5.11
def _simulations(study, models, gains, model) -> None:
    S = PROCESS.step(STEPS)
    T = DISTURBANCE.step(STEPS)
    w = np.zeros(STEPS)  # y-effect of a step of size DIST_SIZE in D at k = DIST_STEP_K (exact ZOH)
    w[DIST_STEP_K + 1:] = DIST_SIZE * T[: STEPS - DIST_STEP_K - 1]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(np.arange(STEPS + 1), np.r_[0, S], "k-", label="process e^-s/(10s+1)")
    ax.plot(np.arange(STEPS + 1), np.r_[0, T], "k--", label="disturbance 1/(20s+1)")
    ax.set(xlabel="time (min)", ylabel="step response", xlim=(0, 100),
           title="Fig. 5.9: process and disturbance step responses (Ts = 1)")
    ax.legend()
    _save(study, "fig5_9", fig)

    runs = {d: (models[d], gains[d]) for d in (*DESIGNS, "kalman")}
    runs["integrator_fixed_phi"] = (model, gains["integrator"])
    res, met = {}, {}
    for name, (mdl, K) in runs.items():
        ctrl = design.unconstrained(mdl, P, M, LAM)
        r = simulate(ctrl, PROCESS, STEPS, setpoint=0.0, disturbance=w, observer=K,
                     method="python")
        y, du = r.y[:, 0], r.du[:, 0]
        out = np.flatnonzero(np.abs(y) > SETTLE_BAND * DIST_SIZE)
        met[name] = dict(iae=float(np.sum(np.abs(y))), max_du=float(np.max(np.abs(du))),
                         max_y=float(np.max(np.abs(y))),
                         settle=int(out[-1] + 1 - DIST_STEP_K) if out.size else 0)
        res[name] = r
        params = {"P": P, "M": M, "lam": LAM, "n": N, "observer": name,
                  "disturbance": f"{DIST_SIZE:g} step in D at k = {DIST_STEP_K}",
                  "steps": STEPS}
        what = {"iae": "sum_k |y(k)| (setpoint 0)", "max_du": "max_k |du(k)|",
                "max_y": "max_k |y(k)|",
                "settle": f"samples after the step until |y| <= {SETTLE_BAND:g} for good"}
        for q, v in met[name].items():
            study.new(f"ch5.sim.{name}.{q}", v, quantity=what[q], params=params,
                      note=SIM_NOTES.get(name, ""))
    _claims(study, met)
    for name, ylab, key, fig_title in (
            ("fig5_10", "output y", "y", "Fig. 5.10: disturbance rejection of MPC control"),
            ("fig5_11", "input u", "u", "Fig. 5.11: control actions to reject the disturbance")):
        fig, ax = plt.subplots(figsize=(6.4, 3.8))
        for d in DESIGNS:
            ax.plot(res[d].t, getattr(res[d], key)[:, 0], STYLE[d], label=d,
                    drawstyle="steps-post" if key == "u" else "default")
        ax.set(xlabel=f"time (min); unit step in D at t = {DIST_STEP_K}", ylabel=ylab,
               title=fig_title, xlim=(0, 60))
        ax.legend()
        _save(study, name, fig)


SIM_NOTES = {
    "integrator_fixed_phi": "variant: the integrator gain inside the D2 model (Phi unchanged)",
    "kalman": "not in the thesis's figure: Kalman gain (eq. 5.16) with T = step coefficients "
              "of 1/(20s+1), W = V = 1",
}


def _claims(study, met) -> None:
    m = {d: met[d] for d in DESIGNS}
    slowest = max(m, key=lambda d: m[d]["settle"])
    checks = {
        "dmc_slow": (slowest == "dmc" or m["dmc"]["settle"] == m[slowest]["settle"],
                     "DMC feedback takes a long time to reject the disturbance (longest settling)"),
        "integrator_pulse": (all(m["integrator"][q] >= m[d][q] for d in DESIGNS
                                 for q in ("max_du", "max_y")),
                             "integrator feedback over-reacts: the largest input and output "
                             "pulse"),
        "deadbeat_fast": (all(m["deadbeat"]["settle"] <= m[d]["settle"] for d in DESIGNS)
                          and m["deadbeat"]["max_du"] > max(m["beta"]["max_du"],
                                                            m["dmc"]["max_du"]),
                          "deadbeat rejects fastest but needs strong control effort"),
        "beta_compromise": (m["deadbeat"]["settle"] < m["beta"]["settle"]
                            and m["beta"]["max_du"] < m["deadbeat"]["max_du"]
                            and m["beta"]["iae"] < min(m["dmc"]["iae"], m["integrator"]["iae"]),
                            "beta: slower than deadbeat, milder input, IAE better than DMC and "
                            "integrator"),
    }
    table = "; ".join(f"{d}: iae {v['iae']:.3f}, max|du| {v['max_du']:.3f}, max|y| "
                      f"{v['max_y']:.3f}, settle {v['settle']}" for d, v in m.items())
    for key, (ok, claim) in checks.items():
        study.qualitative(f"ch5.sim.claim.{key}", bool(ok), quantity=claim,
                          params={"P": P, "M": M, "lam": LAM}, note=table)


def _save(study, name: str, fig) -> None:
    fig.tight_layout()
    study.figure(name, fig)


def _fmt_list(z) -> str:
    z = np.atleast_1d(np.asarray(z, dtype=complex))
    if not z.size:
        return "[]"
    parts = [f"{v.real:.4f}" if abs(v.imag) < 5e-12 else f"{v.real:.4f}{v.imag:+.4f}j"
             for v in z[:6]]
    return "[" + ", ".join(parts) + (", ..]" if z.size > 6 else "]")
