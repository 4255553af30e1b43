"""Sec. 8.4 (OCR lines ~4000-4080): fractional horizon with hard constraints, the USL algorithm.

Case: the process of Table 4.1, exact dual model n = 20; controller 1 (slow,
alpha = 0): P = 20, M = 1, lam = 0; controller 2 (fast, alpha = 1): P = 20,
M = 3, lam = 0; hard constraints |u_k| <= 5, |y_k| <= 3 on the predicted inputs
(control horizon) and outputs (prediction horizon); DMC bias feedback; the true
plant is the process itself (no mismatch).

Setpoint: not stated (REPRODUCTION.md: a step 0 -> 2).  Fig. 8.7 shows the
moves over samples 120-150 with the constraint limits active, so the step is
placed at k = 120 (the step time is not stated either); 240 samples are run.

The constrained QP of comparison has the fast controller's P = 20, M = 3,
lam = 0 and the same constraints, plant, feedback and setpoint
(:func:`workbench.simulation.simulate` of the MPC-QP, CasADi daqp).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import scipy.optimize
import scipy.spatial

from studies.cases import TABLE_4_1_PROCESS as PROCESS
from workbench import design
from workbench.analysis.response import settling_index
from workbench.model.dualmodel import DualModel
from workbench.problems import usl as U
from workbench.simulation import simulate

ID = "ch8.usl"
TITLE = "Fractional horizon MPC with hard constraints (USL algorithm)"
SOURCE = "Sec. 8.4, Figs. 8.3-8.7"

N, P, LAM = 20, 20, 0.0
M_SLOW, M_FAST = 1, 3            # controllers 1 and 2 of sec. 8.4
U_MAX, Y_MAX = 5.0, 3.0          # |u_k| <= 5, |y_k| <= 3
SETPOINT = 2.0                   # REPRODUCTION.md
STEP_AT, STEPS = 120, 240        # see module docstring
FIG8_7_WINDOW = (120, 150)       # "for the control interval from 120 to 150"
FIG8_3_FAST = 2                  # fig. 8.3 is drawn in the plane of M = 2 moves


def run(study) -> None:
    model = DualModel.exact(PROCESS, n=N)
    slow = design.unconstrained(model, P, M_SLOW, LAM)
    fast = design.unconstrained(model, P, M_FAST, LAM)
    ctrl = U.usl(slow, fast, u=U_MAX, y=Y_MAX)
    sp = np.r_[np.zeros(STEP_AT), np.full(STEPS - STEP_AT, SETPOINT)]
    res = simulate(ctrl, PROCESS, STEPS, setpoint=sp)
    qp = simulate(ctrl.problem, PROCESS, STEPS, setpoint=sp)
    open_slow = simulate(slow, PROCESS, STEPS, setpoint=sp, method="python")
    open_fast = simulate(fast, PROCESS, STEPS, setpoint=sp, method="python")
    params = {"P": P, "M": f"{M_SLOW} / {M_FAST}", "lam": LAM, "u": f"+-{U_MAX:g}",
              "y": f"+-{Y_MAX:g}", "setpoint": f"0 -> {SETPOINT:g} at k = {STEP_AT}",
              "steps": STEPS}
    _records(study, ctrl, res, qp, open_slow, open_fast, params)
    _fig8_3(study, model, slow)
    _fig8_4(study, open_slow)
    _fig8_5(study, res, qp, open_slow)
    _fig8_6(study, res)
    _fig8_7(study, res)


def _records(study, ctrl, res, qp, open_slow, open_fast, params) -> None:
    k_min = int(np.argmin(res.alpha))
    counts = {s: int(np.sum(res.status == s)) for s in U.USL_STATUSES}
    study.new("ch8.usl.alpha_min", float(res.alpha.min()), params=params,
              quantity="smallest alpha of the run",
              note=f"at k = {k_min}; statuses {counts}")
    study.new("ch8.usl.max_u", float(np.max(np.abs(res.u))), params=params,
              quantity="max |u_k| of the USL loop (bound 5)")
    study.new("ch8.usl.max_y", float(np.max(np.abs(res.y))), params=params,
              quantity="max |y_k| of the USL loop (bound 3)")
    study.new("ch8.usl.ise", float(res.ise[0]), params=params,
              quantity="ISE sum (ysp - y)^2 of the USL loop")
    qp_ise = float(np.sum((qp.ysp - qp.y) ** 2))
    study.new("ch8.qp.ise", qp_ise, params={**params, "M": M_FAST},
              quantity="ISE of the constrained QP loop (fast controller's P, M)",
              note=f"max |u| {np.max(np.abs(qp.u)):.6f}, max |y| {np.max(np.abs(qp.y)):.4f}; "
                   f"QP statuses {sorted(set(qp.status.tolist()))}; USL / QP ISE "
                   f"{res.ise[0] / qp_ise:.4f}; unconstrained M = 1 ISE "
                   f"{np.sum((open_slow.ysp - open_slow.y) ** 2):.4f}")
    study.new("ch8.usl.assumption2_failures", int(res.assumption2_failures.size), params=params,
              quantity="samples where even alpha = 0 violated a predicted constraint")
    worst = float(res.margins.min())
    study.qualitative("ch8.usl.feasible", bool(worst >= -ctrl.tol), params=params,
                      quantity="every applied move satisfies every predicted constraint",
                      note=f"smallest predicted margin {worst:.3g} (tolerance {ctrl.tol:g}) over "
                           f"{res.margins.shape[1]} rows x {STEPS} samples")
    su, sy = np.max(np.abs(open_slow.u)), np.max(np.abs(open_slow.y))
    study.qualitative("ch8.fig8_4.inside", bool(su <= U_MAX and sy <= Y_MAX), params=params,
                      quantity="the unconstrained M = 1 response stays inside the constraints",
                      note=f"max |u| {su:.4f}, max |y| {sy:.4f}")
    fu = np.max(np.abs(open_fast.u))
    limited = int(np.sum(res.line < 1.0))
    study.qualitative("ch8.fig8_7.fast_violates", bool(fu > U_MAX and limited > 0),
                      params=params,
                      quantity="the fast (M = 3) controller's action violates the input constraint",
                      note=f"unconstrained M = 3 loop: max |u| {fu:.2f}; in the USL loop the "
                           f"1-controller's prediction violates a constraint at {limited} samples")
    ts = {name: settling_index(r.y[STEP_AT:, 0], final=SETPOINT, band=0.02)
          for name, r in (("usl", res), ("slow", open_slow), ("qp", qp))}
    study.qualitative("ch8.fig8_5.faster", bool(ts["usl"] < ts["slow"]), params=params,
                      quantity="the variable-horizon controller responds much faster than M = 1",
                      note=f"2 % settling after the step: USL {ts['usl']}, M = 1 {ts['slow']}, "
                           f"QP {ts['qp']} samples")


def _polygon(G: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Vertices (in order) of ``{x in R^2 : G x >= b}`` (Chebyshev centre as interior point)."""
    norms = np.linalg.norm(G, axis=1)
    c = np.array([0.0, 0.0, -1.0])
    A_ub = np.column_stack([-G, norms])
    lp = scipy.optimize.linprog(c, A_ub=A_ub, b_ub=-b, bounds=[(None, None)] * 2 + [(0, None)])
    hs = scipy.spatial.HalfspaceIntersection(np.column_stack([-G, b]), lp.x[:2])
    v = hs.intersections
    ang = np.arctan2(v[:, 1] - v[:, 1].mean(), v[:, 0] - v[:, 0].mean())
    return v[np.argsort(ang)]


def _fig8_3(study, model, slow) -> None:
    fast2 = design.unconstrained(model, P, FIG8_3_FAST, LAM)
    c2 = U.usl(slow, fast2, u=U_MAX, y=Y_MAX)
    X, up = np.zeros(model.nx), np.zeros(1)
    st = c2.step(X, up, [SETPOINT])
    p = c2.params(X, up, [SETPOINT])
    b = c2.Bp @ p + c2.b0
    poly = _polygon(c2.G, b)
    qp = c2.problem.solve(X, up, [SETPOINT])
    fig, axes = plt.subplots(1, 2, figsize=(8.4, 4.0))
    pts = (("dU0 (M=1)", st.dU0, "s", "tab:orange"), ("dU1 (M=2)", st.dU1, "s", "tab:blue"),
           (f"P, alpha={st.alpha:.4f}", st.dU, "o", "k"),
           ("C, constrained QP (M=2)", qp.dU, "^", "tab:red"))
    for ax, zoom in zip(axes, (False, True), strict=True):
        ax.fill(poly[:, 0], poly[:, 1], color="tab:green", alpha=0.25,
                label="predicted constraint set")
        ax.plot(*zip(st.dU0, st.dU1, strict=True), "k-", lw=1.0, label="USL")
        for lab, pt, mk, col in pts:
            ax.plot(*pt, mk, ms=6, color=col, label=lab)
        ax.set_xlabel("du(k)")
        ax.grid(alpha=0.3)
        if zoom:
            span = np.ptp(poly, axis=0)
            lo, hi = poly.min(axis=0) - 0.15 * span, poly.max(axis=0) + 0.15 * span
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_title("zoom on the constraint set", fontsize=8)
            ax.legend(fontsize=6, loc="lower left")
        else:
            ax.set_ylabel("du(k+1)")
            ax.set_title("moves of the two designs", fontsize=8)
    fig.suptitle("Fig. 8.3: USL and the constraint set (|u| <= 5, |y| <= 3; step 0 -> 2 at rest, "
                 "M = 1 / M = 2)", fontsize=9)
    fig.tight_layout()
    study.figure("fig8_3", fig)
    study.log(f"Fig. 8.3 (computed, M = 1 / M = 2 so that the move space is a plane): "
              f"dU0 = ({st.dU0[0]:.4f}, 0), dU1 = ({st.dU1[0]:.4f}, {st.dU1[1]:.4f}); the line "
              f"meets the boundary at alpha = {st.alpha:.4f}, P = ({st.dU[0]:.4f}, "
              f"{st.dU[1]:.4f}) ({st.status}); the fixed-structure QP solution is C = "
              f"({qp.dU[0]:.4f}, {qp.dU[1]:.4f}).")


def _fig8_4(study, r) -> None:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    a1.plot(r.t, r.y[:, 0], "k-", lw=1.1, label="y")
    a1.plot(r.t, r.ysp[:, 0], "k:", lw=0.8, label="setpoint")
    a1.axhline(Y_MAX, color="0.4", ls="--", lw=0.7)
    a2.plot(r.t, r.u[:, 0], "k-", lw=1.1, label="u")
    a2.axhline(U_MAX, color="0.4", ls="--", lw=0.7)
    a1.set_ylabel("y")
    a2.set_ylabel("u")
    a2.set_xlabel("sample k")
    a1.set_title("Fig. 8.4: unconstrained response of the M = 1 controller", fontsize=9)
    a1.legend(fontsize=7)
    fig.tight_layout()
    study.figure("fig8_4", fig)


def _fig8_5(study, r, qp, slow) -> None:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    a1.plot(r.t, r.y[:, 0], "k-", lw=1.2, label="USL (alpha-controller)")
    a1.plot(qp.t, qp.y[:, 0], "tab:blue", ls="--", lw=0.9, label="constrained QP, M = 3")
    a1.plot(slow.t, slow.y[:, 0], "tab:orange", ls=":", lw=0.9, label="M = 1 (unconstrained)")
    a1.axhline(Y_MAX, color="0.4", ls="--", lw=0.7)
    a2.plot(r.t, r.u[:, 0], "k-", lw=1.2)
    a2.plot(qp.t, qp.u[:, 0], "tab:blue", ls="--", lw=0.9)
    a2.plot(slow.t, slow.u[:, 0], "tab:orange", ls=":", lw=0.9)
    a2.axhline(U_MAX, color="0.4", ls="--", lw=0.7)
    a2.axhline(-U_MAX, color="0.4", ls="--", lw=0.7)
    a1.set_ylabel("y")
    a2.set_ylabel("u")
    a2.set_xlabel("sample k")
    a1.set_title("Fig. 8.5: constrained response of the variable-horizon controller", fontsize=9)
    a1.legend(fontsize=7)
    fig.tight_layout()
    study.figure("fig8_5", fig)


def _fig8_6(study, r) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    ax.step(r.t, r.alpha, "k-", where="post", lw=1.0)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("sample k")
    ax.set_ylabel("alpha")
    ax.set_title("Fig. 8.6: variable control horizon alpha (M = 1 + 2 alpha)", fontsize=9)
    fig.tight_layout()
    study.figure("fig8_6", fig)


def _fig8_7(study, r) -> None:
    k0, k1 = FIG8_7_WINDOW
    k = np.arange(k0, k1 + 1)
    u_prev = np.r_[0.0, r.u[:-1, 0]][k]
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    ax.step(k, U_MAX - u_prev, "0.3", ls="--", where="post", lw=0.8,
            label="limits on du(k) from |u| <= 5")
    ax.step(k, -U_MAX - u_prev, "0.3", ls="--", where="post", lw=0.8)
    ax.step(k, r.du0[k, 0], "tab:orange", ls=":", where="post", lw=1.2,
            label="0-controller (M = 1)")
    ax.step(k, r.du1[k, 0], "tab:blue", ls="-.", where="post", lw=1.0,
            label="1-controller (M = 3)")
    ax.step(k, r.du[k, 0], "k-", where="post", lw=1.3, label="alpha-controller")
    lo = min(r.du0[k, 0].min(), r.du[k, 0].min(), (-U_MAX - u_prev).min())
    hi = max(r.du0[k, 0].max(), r.du[k, 0].max(), (U_MAX - u_prev).max())
    ax.set_ylim(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo))
    ax.set_xlabel("sample k")
    ax.set_ylabel("du(k)")
    ax.set_title("Fig. 8.7: constraint limits and control moves (1-controller moves clipped by "
                 "the axis)", fontsize=8)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    study.figure("fig8_7", fig)
    study.log(f"Fig. 8.7: over k = {k0}..{k1} the 1-controller asks for moves between "
              f"{r.du1[k, 0].min():.2f} and {r.du1[k, 0].max():.2f}; alpha ranges "
              f"{r.alpha[k].min():.4f}..{r.alpha[k].max():.4f}.")
