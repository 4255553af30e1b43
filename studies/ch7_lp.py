"""Sec. 7.4 (OCR lines ~3466-3622): MPC with a linear objective (MPC-LP).

An LP is solved at a vertex: ``nM = sum(M)`` independent constraints active, all
moves fixed by them, ``dU = G_a^-1 b_a``.  With output rows active (eq. 7.11) the
loop is ``Phi - theta K^LP``, ``K^LP = C^T G_a^-1 Phi_p,a`` (eq. 7.13); with only
input rows active (sec. 7.4.1) ``dU`` does not depend on ``X``.

Case: the sec. 7.3.1 example (1/((s+1)(3s+1)(5s+1)), Ts = 1, exact dual model
n = 8, P = 8, M = 3, lam = 0; bounds |du| <= 0.5, |u| <= 2, |y| <= 1.5): C(8, 3) = 56
selections of three of the eight prediction rows; with du and u rows, C(14, 3) =
364 square mixes.  The thesis prints no LP numbers for it, so the counts and radii
are ``new`` items; where it makes a claim (eq. 7.15, the P = M remark, Theorem 7.1,
"the open loop poles are not moved", the mixed-constraint remark) the computed
verdict is recorded as a qualitative item.

Sec. 7.4.1 example: M = 2, the upper limit on du(k|k) and the lower limit on
u(k+1|k) active.  The plant is not stated (the feedback does not depend on it):
the sec. 7.3.1 plant with P = 8 is used; the bounds are read off the printed
right-hand side (0.5, -0.5 - u(k-1)): du <= 0.5, u >= -0.5.

The sec. 7.3.2 / Fig. 7.1 plant (e^(-0.06 s)/(s+1), Ts = 0.1, M = 1, P = 5) is an
LP too (with M = 1 every single active row is a vertex); its vertex count is
recorded beside, as the thesis's own second example for Theorem 7.1.
"""

from __future__ import annotations

import numpy as np

from studies.cases import THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.analysis import lp
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles

ID = "ch7.lp"
TITLE = "MPC-LP: stability of the linear-programming vertices (Theorem 7.1)"
SOURCE = "Sec. 7.4 (7.4.1, 7.4.2), eqs. 7.10-7.15, Theorem 7.1"

EXAMPLE = dict(n=8, P=8, M=3, lam=0.0)
BOUNDS = dict(du=(-0.5, 0.5), u=(-2.0, 2.0), y=(-1.5, 1.5))
LAM_CHECK = 0.1                      # eq. 7.15 with a move weight (the thesis has none)

#: Sec. 7.4.1 example, as printed: dU = (0.5, -1 - u(k-1)), closed loop Phi X + 0.5 theta.
EX741 = dict(P=8, M=2, lam=0.0)
EX741_BOUNDS = dict(du=(-0.5, 0.5), u=(-0.5, 0.5))
EX741_ACTIVE = (("du1(k+0)", "hi"), ("u1(k+1)", "lo"))
EX741_DU0 = "0.5"
EX741_DU1_CONST = "-1"
EX741_DU1_U = "-1"                   # coefficient of u(k-1) in du(k+1|k)
EX741_THETA_CONST = "0.5"

FIG7_1_PLANT = plants.tf([1.0], [1.0, 1.0], delay=0.06, Ts=0.1)
FIG7_1 = dict(n=5, P=5, M=1, lam=0.0)

POLE_TOL = 1e-9                      # pole sets closer than this are "not moved"


def run(study) -> None:
    model = DualModel.exact(THIRD_ORDER, EXAMPLE["n"])
    ctrl = design.unconstrained(model, EXAMPLE["P"], EXAMPLE["M"], EXAMPLE["lam"])
    params = dict(EXAMPLE)
    cons = cs.constraint_rows(ctrl, **BOUNDS)
    sel = lp.selections(ctrl, cons)
    _outputs(study, model, ctrl, sel, params)
    _eq7_15(study, model, ctrl, sel, params)
    _all_kinds(study, model, ctrl, cons, params)
    _ex741(study, model)
    _fig7_1(study)


def _outputs(study, model, ctrl, sel, params) -> None:
    s, d = sel.summary(), sel.details()
    study.new("ch7.lp.selections", s["selections"], params=params,
              quantity="full-rank selections of nM = 3 output prediction rows (LP vertices)",
              note=f"of C(8, 3) = {d['candidates']}; rejected as singular: "
                   f"{d['rejected_singular']} (row-normalised sigma_min/sigma_max <= "
                   f"{d['rank_rtol']:g}; smallest kept {d['min_kept_ratio']:.3g}); each "
                   f"stands for {d['one_sided_vertices_per_selection']} sign choices")
    for what in ("stable", "marginal", "unstable"):
        study.new(f"ch7.lp.{what}", s[what], params=params,
                  quantity=f"{what} output selections (exact spectral radius of "
                           "Phi - theta K^LP)")
    w = sel.worst_index
    study.new("ch7.lp.max_rho", s["max_rho"], params=params,
              quantity="largest exact spectral radius over the output selections",
              note=f"{' + '.join(s['worst'])} (first of the ties); naive eigvals "
                   f"{sel.rho_naive[w]:.6f}; batched vs closed_loop_poles deviation "
                   f"{d['check_deviation']:.1e}")
    study.new("ch7.lp.unconstrained_rho", s["unconstrained_rho"], params=params,
              quantity="exact spectral radius of the unconstrained MPC-QP loop",
              note=d["unconstrained_verdict"])
    first = set(lp.first_move_rows(ctrl))
    with_first = [i for i in range(len(sel)) if first & {int(j) for j in sel.combos[i]}]
    bad_without = [i for i, v in enumerate(sel.verdicts) if v != "stable"
                   and i not in with_first]
    rho_first = sel.rho[with_first]
    zeros = lp.model_zeros(model)
    study.new("ch7.lp.unstable_without_y1", len(bad_without), params=params,
              quantity="selections that are not stable and do not contain y(k+1)",
              note=f"all {len(with_first)} selections containing y(k+1) have rho "
                   f"{rho_first.min():.6f} .. {rho_first.max():.6f}; largest |zero| of the "
                   f"sampled plant {np.abs(zeros).max():.6f}")
    study.log(
        "Every selection that contains y(k+1|k) fixes the first move by that row alone "
        "(row 1 of A is [S_1, 0, 0]): du(k) = (b - x_2(k))/S_1, K^LP = e_2^T/S_1 whatever "
        "the other two rows are. That is one-step output deadbeat control, which cancels "
        "the zeros of the sampled plant; ZOH sampling of this third-order plant at Ts = 1 "
        "gives the zeros " + ", ".join(f"{z.real:.4f}" for z in zeros)
        + f" (workbench.analysis.lp.model_zeros), hence rho = {rho_first.max():.4f} for all "
        f"{len(with_first)} of them. The other {len(sel) - len(with_first)} selections are "
        "stable.")
    unstable_qp = s["unconstrained_rho"] < 1 and s["unstable"] > 0
    study.qualitative(
        "ch7.lp.thm7_1", not unstable_qp, params=params,
        quantity="Theorem 7.1: output-constrained MPC-LP is stable when the unconstrained "
                 "MPC-QP is stable",
        note=f"QP rho {s['unconstrained_rho']:.4f} ({d['unconstrained_verdict']}); "
             f"{s['unstable']}/{s['selections']} output vertices unstable, max rho "
             f"{s['max_rho']:.4f}; see claim thm7.1 (the proof applies inequality 7.14 to a "
             "state-feedback term)")
    study.table("table7_lp", ["active output rows", "rho (exact)", "rho (naive eigvals)",
                              "verdict"], sel.rows(),
                title="Sec. 7.4.2 on the sec. 7.3.1 example: every MPC-LP output vertex "
                      "(P = 8, M = 3)")


def _eq7_15(study, model, ctrl, sel, params) -> None:
    checks = [lp.eq7_15_residual(ctrl, [int(j) for j in c]) for c in sel.combos]
    ex = max(c.exact_residual for c in checks)
    dbl = max(c.residual for c in checks)
    lem = max(c.lemma_corrected_residual for c in checks)
    study.qualitative(
        "ch7.check.eq7_15", all(c.holds_printed for c in checks), params=params,
        quantity="eq. 7.15 (K_mpc = K^LP - C^T P_a G_b^T [I + G_b P_a G_b^T]^-1 "
                 "[-Phi_p,b + G_b G_a^-1 Phi_p,a]) reproduces the unconstrained K_mpc",
        note=f"all {len(checks)} selections; max relative residual {ex:.1e} in "
             f"{lp.EXACT_DPS}-digit arithmetic, {dbl:.1e} in double precision")
    conf = any(c.lemma_printed_conformable for c in checks)
    study.qualitative(
        "ch7.check.eq7_15_lemma", conf, params=params,
        quantity="the lemma as printed, P_a+b = P_a - P_a G_b [I + G_b^T P_a G_b]^-1 "
                 "G_b^T P_a, is defined",
        note=f"G_b is {ctrl.A.shape[0] - ctrl.A.shape[1]} x {ctrl.A.shape[1]}, so P_a G_b "
             f"(3 x 3 times 5 x 3) is not conformable; the matrix inversion lemma gives "
             f"P_a - P_a G_b^T [I + G_b P_a G_b^T]^-1 G_b P_a (the placements of eq. 7.15), "
             f"max residual {lem:.1e}")
    c_lam = design.unconstrained(model, EXAMPLE["P"], EXAMPLE["M"], LAM_CHECK)
    r = [int(j) for j in sel.combos[sel.worst_index]]
    e = lp.eq7_15_residual(c_lam, r)
    study.new("ch7.check.eq7_15_lam", e.exact_residual, params={**params, "lam": LAM_CHECK},
              quantity="eq. 7.15 as printed against K_mpc of a design with lam > 0 "
                       "(relative residual)",
              note=f"eq. 7.15 has no lam; with the rows sqrt(lam) e_j^T appended to G_b "
                   f"(zeros to Phi_p,b) it is exact again: residual "
                   f"{e.exact_residual_general:.1e} ({lp.EXACT_DPS} digits)")
    sq = design.unconstrained(model, EXAMPLE["M"], EXAMPLE["M"], 0.0)
    K_all = lp.lp_gain(sq, list(range(EXAMPLE["M"])))
    diff = float(np.max(np.abs(K_all - sq.K)) / np.max(np.abs(sq.K)))
    study.qualitative(
        "ch7.check.p_eq_m", diff < 1e-9, params={**params, "P": EXAMPLE["M"]},
        quantity="remark: with P = M (all output rows active) K^LP = K_mpc",
        note=f"max relative |K^LP - K_mpc| = {diff:.1e}")


def _all_kinds(study, model, ctrl, cons, params) -> None:
    sel = lp.selections(ctrl, cons, kind="all")
    s, d = sel.summary(), sel.details()
    comp = d["by_composition"]
    p = {**params, "kind": "all"}
    study.new("ch7.lp.all.selections", s["selections"], params=p,
              quantity="full-rank square mixes of du / u / y equations (one side each)",
              note=f"of C(14, 3) = {d['candidates']}; {d['rejected_singular']} singular; "
                   f"loop on [X; u(k-1)] (reachable part)")
    for what in ("stable", "marginal", "unstable"):
        study.new(f"ch7.lp.all.{what}", s[what], params=p,
                  quantity=f"{what} mixes",
                  note="; ".join(f"{k}: {v[what]}" for k, v in comp.items()))
    # sec. 7.4.1: input-only vertices feed no state back
    moved = 0.0
    n_inp = 0
    for i in range(len(sel)):
        if sel.composition(i) != "input":
            continue
        n_inp += 1
        law = cs.kkt_law(ctrl, cons, cons.rows([int(j) for j in sel.combos[i]], "hi"))
        pr = closed_loop_poles(model, law.Kx)
        moved = max(moved, _match(pr.exact, model.open_loop_poles()))
    study.qualitative(
        "ch7.lp.input_only", moved < POLE_TOL, params=p,
        quantity="sec. 7.4.1: input-only vertices leave the open-loop poles of Phi",
        note=f"{n_inp} input-only vertices: K_x = 0, largest pole displacement {moved:.1e}; "
             f"on [X; u(k-1)]: {comp.get('input', {})}")
    mixed = comp.get("mixed", {"stable": 0, "marginal": 0, "unstable": 0})
    mixed_y1 = [i for i in range(len(sel)) if sel.composition(i) == "mixed"
                and sel.verdicts[i] == "unstable"
                and "y1(k+1)" not in sel.selection_labels(i)]
    study.qualitative(
        "ch7.lp.mixed", mixed["unstable"] == 0, params=p,
        quantity="sec. 7.4.2 (last remark): with input and output rows active the MPC-LP "
                 "result still applies for an open-loop stable plant",
        note=f"open-loop stable plant, stable QP; mixed vertices: {mixed}; unstable ones "
             f"without y(k+1): {len(mixed_y1)}")


def _match(a, b) -> float:
    rest = list(np.asarray(b, dtype=complex))
    worst = 0.0
    for z in sorted(np.asarray(a, dtype=complex), key=lambda z: -abs(z)):
        k = int(np.argmin([abs(z - q) for q in rest]))
        worst = max(worst, abs(z - rest.pop(k)))
    return worst


def _ex741(study, model) -> None:
    c = EX741
    ctrl = design.unconstrained(model, c["P"], c["M"], c["lam"])
    cons = cs.constraint_rows(ctrl, **EX741_BOUNDS)
    params = {**c, "n": EXAMPLE["n"]}
    eqs = [cons.labels.index(lab) for lab, _ in EX741_ACTIVE]
    act = cons.rows(eqs, [side for _, side in EX741_ACTIVE])
    law = cs.kkt_law(ctrl, cons, act)
    Ga = cons.D[eqs]
    study.new("ch7.lp.ex741.Ga", Ga.tolist(), params=params,
              quantity="active constraint matrix (du(k|k) high, u(k+1|k) low)")
    # dU = -Fu u(k-1) + f0 (Fx = 0): du(k+1|k) = f0[1] - Fu[1] u(k-1)
    study.compare("ch7.lp.ex741.du0", EX741_DU0, float(law.f0[0]), params=params,
                  quantity="du(k|k) of the vertex")
    study.compare("ch7.lp.ex741.du1_const", EX741_DU1_CONST, float(law.f0[1]), params=params,
                  quantity="constant of du(k+1|k)")
    study.compare("ch7.lp.ex741.du1_u", EX741_DU1_U, float(-law.Fu[1, 0]), params=params,
                  quantity="coefficient of u(k-1) in du(k+1|k)")
    study.compare("ch7.lp.ex741.theta_const", EX741_THETA_CONST, float((law.C @ law.f0)[0]),
                  params=params, quantity="X(k+1) = Phi X(k) + c theta: c")
    pr = closed_loop_poles(model, law.Kx)
    moved = _match(pr.exact, model.open_loop_poles())
    gains = float(max(np.abs(law.Kx).max(), np.abs(law.Ku).max()))
    study.qualitative(
        "ch7.lp.ex741.poles_not_moved", moved < POLE_TOL and gains == 0.0, params=params,
        quantity="sec. 7.4.1: the open-loop poles in Phi are not moved",
        note=f"K_x, K_u max |entry| {gains:.1e}; exact closed-loop poles vs open-loop poles of "
             f"Phi: max distance {moved:.1e}; naive eigvals radius "
             f"{pr.spectral_radius_naive:.6f}")
    loop = cs.closed_loop(ctrl, law)
    study.new("ch7.lp.ex741.verdict", loop.verdict, params=params,
              quantity="stability of the vertex loop on [X; u(k-1)] (reachable part)",
              note=f"rho {loop.rho:.6f}; X-only loop {loop.verdict_x_only} (rho "
                   f"{loop.rho_x_only:.6f}): Phi of the incremental form has its Delta pole "
                   "at 1 and the constant du(k) = 0.5 drives it, so u and y ramp while this "
                   "vertex stays active ('closed loop = open loop' means marginal here)")


def _fig7_1(study) -> None:
    c = FIG7_1
    model = DualModel.exact(FIG7_1_PLANT, c["n"])
    ctrl = design.unconstrained(model, c["P"], c["M"], c["lam"])
    sel = lp.selections(ctrl)
    s = sel.summary()
    study.new("ch7.lp.fig7_1.unstable", s["unstable"], params=dict(c),
              quantity="unstable output vertices of the sec. 7.3.2 design (M = 1: one row)",
              note=f"of {s['selections']}; worst {' + '.join(s['worst'])} rho "
                   f"{s['max_rho']:.4f} with QP rho {s['unconstrained_rho']:.4f}: the "
                   "thesis's own Fig. 7.1 contradicts Theorem 7.1")
