"""Predictive feedforward, sec. 5.3.2 (pp. 74-78), Figs. 5.2 and 5.3.

Case: 1/((s+1)(3s+1)(5s+1)), Ts = 1, P = 9, M = 2, lam = 0; measured disturbance
1/(10s+1).  Dual model n = 10 (theta = S_1..S_11, Gamma = G_1..G_11), Phi from the
full third-order A(q^-1) Delta (REPRODUCTION.md).  K_FF: dynamic state compensator
(eq. 5.10, gamma = 0.001 for N_FF >= 2) and steady-state output compensator (eq. 5.13
read with F = theta C^T A* B; basic and minimum-norm solutions for N_FF = 2).
Figs. 5.2/5.3: N_FF = 1, a unit step of d at k = 0, the exact ZOH plant and
disturbance channel, DMC output feedback; the K_FF values shown are not printed, so
the computed dynamic and steady-state values, the conventional f_1 = 1 and none.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from studies.cases import THIRD_ORDER as PROCESS
from workbench import design
from workbench.analysis import closed_loop_poles
from workbench.app.report.records import strictly_decreasing, strictly_increasing
from workbench.estimation import feedforward as ff
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.simulation import simulate

ID = "ch5.feedforward"
TITLE = "Predictive feedforward: dynamic and steady-state compensators"
SOURCE = "Sec. 5.3.2 (pp. 74-78), Figs. 5.2, 5.3"

DISTURBANCE = plants.tf([1.0], [10.0, 1.0], Ts=1.0)
N, P, M, LAM = 10, 9, 2, 0.0
GAMMA = {1: 0.0, 2: 0.001, 5: 0.001}
STEPS = 80

#: Printed in sec. 5.3.2: dominant poles, K_FF of both compensators.
PUBLISHED_POLE = "0.3402+0.1731j"
PUBLISHED_DYNAMIC = {1: ["0.3104"], 2: ["0.2161", "0.1427"],
                     5: ["0.1968", "0.1300", "0.0596", "-0.0014", "-0.0420"]}
PUBLISHED_STEADY = {1: ["1.8170"], 2: ["1.8170", "0"]}

SAME_MOVE = ("only c K_FF (c = C^T A* B) enters the receding-horizon move, and both "
             "compensators fix it (rank-one F): every N_FF, basic or min-norm, gives the same "
             "loop, up to the gamma shrinkage")


def run(study) -> None:
    dm = ff.with_disturbances(DualModel.exact(PROCESS, n=N), measured=DISTURBANCE)
    ctrl = design.unconstrained(dm.model, P, M, LAM)
    params = {"P": P, "M": M, "lam": LAM, "n": N}
    poles = closed_loop_poles(dm.model, ctrl.K)
    study.compare("ch5.poles_p9m2", PUBLISHED_POLE, poles.dominant, params=params,
                  quantity="dominant closed-loop pole (exact, Krylov)", pole=True)
    study.compare("ch5.poles_p9m2.naive", PUBLISHED_POLE, poles.dominant_naive, params=params,
                  quantity="dominant pole, numpy eigvals of Phi - theta K", pole=True,
                  role="reading")
    rows = []
    for nff, printed in PUBLISHED_DYNAMIC.items():
        dyn = ff.dynamic_compensator(ctrl, dm, nff, GAMMA[nff])
        _entries(study, f"ch5.kff_dynamic.N{nff}", printed, dyn.K_FF[:, 0],
                 {**params, "N_FF": nff, "gamma": GAMMA[nff]}, "K_FF, dynamic compensator "
                 "(eq. 5.10)", _rank_one_note(ctrl, dm, nff, printed) if nff == 5 else "")
        study.new(f"ch5.kff_dynamic.N{nff}.K_d", ff.feedforward_move_gain(ctrl, dm, dyn.K_FF)
                  .item(), params={**params, "N_FF": nff, "gamma": GAMMA[nff]},
                  quantity="feedforward move gain C^T A* B K_FF (du(k) = .. - K_d dd(k))",
                  note=SAME_MOVE)
        rows.append([nff, "dynamic", GAMMA[nff], dyn.K_FF[:, 0].round(6).tolist(),
                     dyn.residual[0], dyn.rank[0]])
    for nff, printed in PUBLISHED_STEADY.items():
        ss = ff.steady_state_compensator(ctrl, dm, nff)
        p = {**params, "N_FF": nff, "rcond": ss.rcond}
        what = "K_FF, steady-state compensator (eq. 5.13)"
        if nff == 1:
            _entries(study, "ch5.kff_steady.N1", printed, ss.basic[:, 0], p, what, "")
        else:
            _entries(study, "ch5.kff_steady.N2_basic", printed, ss.basic[:, 0], p,
                     what + ", basic solution (column-pivoted QR, MATLAB backslash)", "")
            study.new("ch5.kff_steady.N2_minnorm", ss.min_norm[:, 0], params=p,
                      quantity=what + ", minimum-norm solution (vector)",
                      note="not printed by the thesis (it prints the basic solution)")
            for i, v in enumerate(ss.min_norm[:, 0], start=1):
                study.new(f"ch5.kff_steady.N2_minnorm.{i}", v, params=p,
                          quantity=what + f", minimum-norm solution, entry {i}",
                          note=f"rank {ss.rank[0]} system, residual "
                               f"{ss.residual_min_norm[0]:.1e}; norm "
                               f"{np.linalg.norm(ss.min_norm):.4f} vs basic "
                               f"{np.linalg.norm(ss.basic):.4f} (residual "
                               f"{ss.residual_basic[0]:.1e}); the thesis prints the basic one")
        for name, K, res in (("basic", ss.basic, ss.residual_basic),
                             ("minnorm", ss.min_norm, ss.residual_min_norm)):
            if nff == 2:
                study.new(f"ch5.kff_steady.N2_{name}.K_d",
                          ff.feedforward_move_gain(ctrl, dm, K).item(), params=p,
                          quantity="feedforward move gain C^T A* B K_FF", note=SAME_MOVE)
            rows.append([nff, f"steady {name}", "", K[:, 0].round(6).tolist(), res[0],
                         ss.rank[0]])
    study.table("table5_kff", ["N_FF", "compensator", "gamma", "K_FF", "residual", "rank"],
                rows, title="K_FF of sec. 5.3.2 (residual: ||Gamma - F K_FF|| for the dynamic "
                            "compensator, of eq. 5.13 for the steady-state one)")
    _figures(study, ctrl, dm)


def _entries(study, prefix, printed, computed, params, quantity, note) -> None:
    # the rank-one note proves the printed vector unreachable: a thesis inconsistency
    reason = "thesis-error" if note.startswith("F = theta") else "unexplained"
    if len(printed) == 1:
        study.compare(prefix, printed[0], computed[0], params=params, quantity=quantity,
                      note=note, if_differs=reason)
        return
    items = [study.compare(f"{prefix}.{i}", t, c, params=params,
                           quantity=f"{quantity}, entry {i}", note=note, if_differs=reason)
             for i, (t, c) in enumerate(zip(printed, computed, strict=True), start=1)]
    study.new(prefix, np.asarray(computed), params=params, quantity=f"{quantity} (vector)",
              note="entries compared one by one under " + f"{prefix}.1 .. .{len(items)}: "
                   + ", ".join(it.status for it in items))


def _rank_one_note(ctrl, dm, nff, printed) -> str:
    """F = theta c has rank one, so K_FF = s c for every gamma: compare the printed ratios."""
    c = ff.feedforward_row(ctrl, dm, nff).ravel()
    ratio = np.array([float(t) for t in printed]) / c
    return (f"F = theta (C^T A* B) has rank 1, so K_FF is a multiple of c = C^T A* B = "
            f"{np.round(c, 5).tolist()} whatever gamma; (printed / c) relative to entry 1 = "
            f"{np.round(ratio / ratio[0], 3).tolist()}: the printed vector is not parallel to "
            "c, so no gamma reproduces all five entries")


def _figures(study, ctrl, dm) -> None:
    choices = {"none": 0.0, "dynamic": ff.dynamic_compensator(ctrl, dm, 1).K_FF[0, 0],
               "conventional": ff.conventional(1)[0, 0],
               "steady": ff.steady_state_compensator(ctrl, dm, 1).basic[0, 0]}
    runs = {k: simulate(ff.FeedforwardMPC(ctrl, dm, [v]), PROCESS, STEPS, setpoint=0.0,
                        measured=1.0, disturbance_plant=DISTURBANCE, observer="dmc",
                        method="python")
            for k, v in choices.items()}
    params = {"P": P, "M": M, "lam": LAM, "N_FF": 1, "steps": STEPS, "observer": "dmc",
              "d": "unit step at k = 0"}
    for k, r in runs.items():
        p = {**params, "K_FF": round(float(choices[k]), 4)}
        study.new(f"ch5.fig5_2.{k}.iae", r.iae[0], params=p, quantity="IAE = sum |y(k)|")
        study.new(f"ch5.fig5_2.{k}.max_abs_y", r.max_abs_y[0], params=p, quantity="max |y(k)|")
        study.new(f"ch5.fig5_3.{k}.max_abs_u", float(np.max(np.abs(r.u))), params=p,
                  quantity="max |u(k)|")
        study.new(f"ch5.fig5_3.{k}.du0", float(r.du[0, 0]), params=p,
                  quantity="first move du(0) (the feedforward reaction)")
    iae = [runs[k].iae[0] for k in choices]
    du0 = [abs(runs[k].du[0, 0]) for k in choices]
    study.qualitative("ch5.fig5_2.trend", bool(strictly_decreasing(iae) and
                                              strictly_increasing(du0)),
                      quantity="as K_FF increases the disturbance is rejected faster with "
                               "larger control inputs", params=params,
                      note=f"K_FF {[round(float(v), 4) for v in choices.values()]}: IAE "
                           f"{np.round(iae, 4).tolist()}, |du(0)| {np.round(du0, 3).tolist()}")
    loop = simulate(ff.FeedforwardMPC(ctrl, dm, [choices["steady"]]), None, STEPS,
                    setpoint=0.0, measured=1.0, disturbance_plant="model", observer="none",
                    method="python")
    study.new("ch5.kff_steady.N1.sum_y_eq5_9", loop.integral_error[0],
              params={**params, "observer": "none", "plant": "the model (eq. 5.9)"},
              quantity="sum_k y(k) under the loop of eq. 5.9 with the steady-state K_FF",
              note="eq. 5.13 zeroes the closed-loop DC gain from dd to y, i.e. the integrated "
                   f"error; with the true plant and DMC feedback it is "
                   f"{runs['steady'].integral_error[0]:.4f}")
    for name, field, label in (("fig5_2", "y", "output y"), ("fig5_3", "u", "input u")):
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        for k, r in runs.items():
            ax.step(r.t, getattr(r, field)[:, 0], where="post", lw=1.2,
                    label=f"{k}: K_FF = {choices[k]:.4f}")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel("sample k")
        ax.set_ylabel(label)
        ax.set_title("Fig. 5.2: disturbance rejection by predictive feedforward"
                     if name == "fig5_2" else "Fig. 5.3: control actions to reject disturbance")
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        study.figure(name, fig)
    study.log(f"Figs. 5.2/5.3: N_FF = 1, unit step of the measured d at k = 0, {STEPS} "
              "samples; the true plant and disturbance channel are the exact ZOH responses, "
              "the controller uses the n = 10 model above with DMC output feedback. Its Phi "
              "holds only the process poles, so the model's disturbance response beyond "
              "G_11 is extrapolated with the wrong poles: the slow bump after k = 12 is that "
              "error being corrected by feedback, the same for every K_FF.")
