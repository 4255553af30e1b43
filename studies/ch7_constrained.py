"""Sec. 7.3 (OCR lines ~3300-3480): stability of MPC with active hard constraints.

Sec. 7.3.1 example: 1/((s+1)(3s+1)(5s+1)), Ts = 1, exact dual model n = 8 (Phi
from the full third-order A*Delta), P = 8, M = 3, lam = 0; bounds
|du| <= 0.5, |u| <= 2, |y| <= 1.5 on the 3 moves, 3 inputs and 8 predictions: 14
two-sided equations, 28 one-sided rows of G in eq. 7.2.

The worked active set is printed as the rows [0.0435 0.0077 0] (lower bound) and
[0.1064 0.0435 0.0077] (upper bound) with the states x3, x4 on the right-hand side:
these are rows 2 and 3 of A and the free responses y(k+2|k), y(k+3|k), although the
text calls them the "1st" and "2nd" output predictions.  Rows and states agree with
each other, so the set used here is {y(k+2) low, y(k+3) high}.

Three gains are compared (workbench.analysis.constrained):

* printed: the vector printed after the step-5 formula;
* literal: the example's step-5 formula taken literally, from the printed 4-decimal
  rows, K = C^T Q2 (A Q2)^* Phi_p - C^T [I - Q2 (A Q2)^* A] Q1 K^c1 with
  K^c1 = R1^-1 [e3; e4] as the example computes it (R1^-1, not the R1^-T of eq. 7.6;
  minus sign on the range term);
* kkt: the law of the KKT system of the equality-constrained least-squares problem.
  Eq. 7.9 itself, with R1^-T P^T b_a and b_a substituted, equals it (checked).

The critical regions are found twice: by the enumeration above (every one-sided
full-rank set tested by its Chebyshev LP) and by the graph exploration of
workbench.analysis.regions (from the unconstrained region across region rows, on the
MPC-QP the review builds); both must give the same sets in the reachable space.

Closed loops are analysed on z = [X; u(k-1)] (exact poles of the part reachable
from rest; the augmented pair's invariant mode at 1 is excluded and reported
separately), beside the thesis's X-only loop Phi - theta K.

Sec. 7.3.2 / Fig. 7.1: e^(-0.06 s)/(s+1), Ts = 0.1, M = 1, P = 5, lam = 0; seven
active structures (du, u, y(k+1) .. y(k+5)).  The model order is not stated: the
exact model with n = 5 is used (exact poles do not depend on n beyond the plant
order, apart from poles at 0).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from studies.cases import THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.analysis import regions as rg
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles
from workbench.problems import MPCQP, MPCSpec

ID = "ch7.constrained"
TITLE = "Closed-loop stability of MPC with active constraints"
SOURCE = "Sec. 7.3.1 (example), sec. 7.3.2 and Fig. 7.1"

EXAMPLE = dict(n=8, P=8, M=3, lam=0.0)
BOUNDS = dict(du=(-0.5, 0.5), u=(-2.0, 2.0), y=(-1.5, 1.5))
#: Sec. 7.3.1, as printed.
UNCONSTRAINED_POLE = "-0.0695+0.1398j"
N_COMBINATIONS = "16383"
GA_ROWS = [["0.0435", "0.0077", "0"], ["0.1064", "0.0435", "0.0077"]]
GA_PRED = (2, 3)            # prediction index of each row (rows 2, 3 of A; states x3, x4)
GA_SIDES = ("lo", "hi")
Q_PRINTED = [["-0.9847", "0.1662", "0.0527"], ["-0.1743", "-0.9387", "-0.2976"],
             ["0", "-0.3022", "0.9532"]]
R1_PRINTED = [["-0.0442", "-0.1124"], ["0", "-0.0255"]]
R1_INV_PRINTED = [["-22.64", "99.82"], ["0", "-39.25"]]
RANGE_CONST = ["183.67", "-58.87"]
KC_PRINTED = ["0", "0.0004", "0", "0", "0.0194", "0.0597", "0.1141", "0.1752", "0.2378"]
EXAMPLE_POLE = "0.7851+0.2091j"

#: Parameter spaces of the critical-region LPs (workbench.analysis.constrained.SPACES).
REGION_SPACES = {"free": "x_free", "controllable": "controllable", "reachable": "reachable"}
REGION_SETPOINT = "constant"
REGION_BOX = cs.REGION_BOX  # in units of the bounds (workbench.analysis.constrained)

FIG7_1_PLANT = plants.tf([1.0], [1.0, 1.0], delay=0.06, Ts=0.1)
FIG7_1 = dict(n=5, P=5, M=1, lam=0.0)
FIG7_1_UNCONSTRAINED = "0.6430"
FIG7_1_Y1 = "1.4292"
#: The printed discrete model G(q^-1) = (0.03921 q^-1 + 0.056 q^-2) / (1 - 0.9048 q^-1).
FIG7_1_DISCRETE = {"b1": "0.03921", "b2": "0.056", "a1": "-0.9048"}


def run(study) -> None:
    model = DualModel.exact(THIRD_ORDER, EXAMPLE["n"])
    ctrl = design.unconstrained(model, EXAMPLE["P"], EXAMPLE["M"], EXAMPLE["lam"])
    params = {k: EXAMPLE[k] for k in ("n", "P", "M", "lam")}
    pr = closed_loop_poles(model, ctrl.K)
    study.compare("ch7.unconstrained.pole", UNCONSTRAINED_POLE, pr.dominant,
                  quantity="largest unconstrained closed-loop pole (exact)", params=params,
                  note=f"naive eigvals: {pr.dominant_naive:.4f}", pole=True)
    cons = cs.constraint_rows(ctrl, **BOUNDS)
    _example(study, ctrl, cons, params)
    _enumeration(study, ctrl, cons, params)
    _fig7_1(study)


def _eq(cons, pred: int) -> int:
    return cons.labels.index(f"y1(k+{pred})")


def _example(study, ctrl, cons, params) -> None:
    eqs = [_eq(cons, i) for i in GA_PRED]
    act = cons.rows(eqs, GA_SIDES)
    A = ctrl.A
    for r, (pred, row) in enumerate(zip(GA_PRED, GA_ROWS, strict=True)):
        for c, v in enumerate(row):
            study.compare(f"ch7.example.Ga.r{r + 1}c{c + 1}", v, A[pred - 1, c],
                          quantity=f"active row {r + 1} = row {pred} of A", params=params)
    Gp = np.array(GA_ROWS, dtype=float)
    Q, R = np.linalg.qr(Gp.T, mode="complete")
    for i, row in enumerate(Q_PRINTED):
        for j, v in enumerate(row):
            study.compare(f"ch7.example.Q.r{i + 1}c{j + 1}", v, Q[i, j],
                          quantity="Q of G_a^T = Q R (printed rows)", params=params)
    R1 = R[:2, :2]
    R1i = np.linalg.inv(R1)
    for name, printed, val in (("R1", R1_PRINTED, R1), ("R1inv", R1_INV_PRINTED, R1i)):
        for i, row in enumerate(printed):
            for j, v in enumerate(row):
                study.compare(f"ch7.example.{name}.r{i + 1}c{j + 1}", v, val[i, j],
                              quantity=f"{name} (from the printed rows)", params=params)
    ba_const = np.array([-1.5, 1.5])  # as printed: rows written with + sign
    const = R1i @ ba_const
    const_t = np.linalg.solve(R1.T, ba_const)
    for i, v in enumerate(RANGE_CONST):
        study.compare(f"ch7.example.range_const.r{i + 1}", v, const[i],
                      quantity="range constant R1^-1 b (as the example computes it)",
                      params=params,
                      note=f"eq. 7.6 (R1^-T) gives {const_t[i]:.4f}")
    # Eq. 7.6 term by term: which of R1^-T / R1^-1 satisfies G_a dU = b_a.
    res_t = np.abs(Gp @ Q[:, :2] @ const_t - ba_const).max()
    res_i = np.abs(Gp @ Q[:, :2] @ const - ba_const).max()
    study.qualitative(
        "ch7.check.eq7_6", bool(res_t < 1e-9 < res_i),
        quantity="eq. 7.6 (dU1 = R1^-T P^T b_a) solves G_a Q1 dU1 = b_a; the example's "
                 "R1^-1 does not", params=params,
        note=f"max residual: R1^-T {res_t:.2e}, R1^-1 {res_i:.3g}")

    kkt = cs.kkt_law(ctrl, cons, act)
    eq79 = cs.range_null_law(ctrl, cons, act)
    diff = max(np.abs(kkt.Fx - eq79.Fx).max(), np.abs(kkt.f0 - eq79.f0).max(),
               np.abs(kkt.Fr - eq79.Fr).max())
    study.qualitative("ch7.check.eq7_9", bool(diff < 1e-8),
                      quantity="eq. 7.9 (R1^-T, b_a substituted) equals the KKT law",
                      params=params, note=f"max |difference| {diff:.2e}")
    sign = np.where(np.array(GA_SIDES) == "lo", -1.0, 1.0)[:, None]
    literal = cs.range_null_law(ctrl, cons, act, Ga=Gp * sign, r1="inverse", range_sign=-1.0)
    printed = np.array(KC_PRINTED, dtype=float)
    null_part = (eq79.C @ eq79.Fr @ ctrl.Phi_p).ravel()
    nz = np.abs(null_part) > 1e-6
    ratio = printed[nz] / null_part[nz]
    study.log(
        "Sec. 7.3.1 printed gain: its zero pattern (states 1, 3, 4) is that of the null-space "
        "term C^T Q2 (A Q2)^* Phi_p alone, whose entries are "
        + ", ".join(f"{v:.4f}" for v in null_part)
        + f"; printed / null-space term = {ratio.min():.3f} .. {ratio.max():.3f}. The range "
        "term (entries on x3, x4) is missing from the printed vector.")
    gains = {"kc_printed": printed, "kc_literal": literal.Kx.ravel(), "kc_kkt": kkt.Kx.ravel()}
    for name, K in gains.items():
        if name != "kc_printed":
            for i, v in enumerate(KC_PRINTED):
                study.compare(
                    f"ch7.example.{name}.k{i + 1}", v, K[i], params=params,
                    quantity=f"K^c entry {i + 1} ({name.removeprefix('kc_')})",
                    if_differs="thesis-error",
                    note="the printed vector carries no range term (see log); "
                         + ("literal step-5 formula (R1^-1, minus sign)" if name == "kc_literal"
                            else "KKT-correct law"))
        else:
            study.new(f"ch7.example.{name}", [float(x) for x in K],
                      quantity="K^c as printed", params=params)
        loop = cs.closed_loop(ctrl, K[None, :])
        study.compare(
            f"ch7.example.{name}.pole", EXAMPLE_POLE, loop.dominant, params=params,
            quantity=f"largest closed-loop pole with K^c {name.removeprefix('kc_')} (exact)",
            if_differs="thesis-error",
            note=f"X-only loop {loop.dominant_x_only:.4f}; naive {loop.rho_naive:.4f}",
            pole=True)
        study.new(f"ch7.example.{name}.rho", loop.rho, params=params,
                  quantity="exact spectral radius (reachable part of [X; u(k-1)])",
                  note=f"{loop.verdict}; X-only loop rho {loop.rho_x_only:.6f}; naive eigvals "
                       f"of the augmented matrix {loop.rho_naive:.6f} (includes the invariant "
                       f"mode at 1), naive X-only {loop.rho_x_only_naive:.6f}")


def _enumeration(study, ctrl, cons, params) -> None:
    en = cs.enumerate_active_sets(ctrl, cons)
    study.compare("ch7.enum.subsets_two_sided", N_COMBINATIONS, en.subsets_two_sided,
                  quantity="2^14 - 1 subsets of the 14 two-sided equations", params=params)
    study.new("ch7.enum.subsets_one_sided", en.subsets_one_sided, params=params,
              quantity="3^14 - 1 sign-consistent subsets (each equation off / low / high)")
    study.new("ch7.enum.subsets_one_sided_raw", en.subsets_one_sided_raw, params=params,
              quantity="2^28 - 1 subsets of the 28 one-sided rows")
    study.new("ch7.enum.full_rank", en.full_rank_two_sided, params=params,
              quantity="two-sided subsets of <= M linearly independent rows",
              note=f"of {cs.n_subsets_at_most(en.n_equations, en.max_rows)} with <= M rows")
    study.new("ch7.enum.full_rank_one_sided", en.full_rank_one_sided, params=params,
              quantity="sign-consistent one-sided subsets of <= M independent rows")
    c2, c1, cx = en.counts(), en.counts(one_sided=True), en.counts(x_only=True)
    for what in ("stable", "marginal", "unstable"):
        study.new(f"ch7.enum.{what}", c2[what], params=params,
                  quantity=f"{what} full-rank two-sided structures ([X; u(k-1)], reachable)",
                  note=f"one-sided: {c1[what]}; thesis's X-only loop: {cx[what]}")
        study.new(f"ch7.enum.{what}_one_sided", c1[what], params=params,
                  quantity=f"{what} full-rank one-sided structures")
    regs = _regions(study, ctrl, cons, en, params)
    if regs is not None:
        _graph(study, ctrl, cons, en, regs, params)
    rows = [[" + ".join(cons.labels[e] for e in eqs), float(r), v, float(rx), vx]
            for eqs, r, v, rx, vx in zip(en.equations, en.rho, en.verdicts, en.rho_x_only,
                                         en.verdicts_x_only, strict=True)]
    study.table("table7_enum", ["active equations", "rho [X;u]", "verdict", "rho X-only",
                                "verdict X-only"], rows,
                title="Sec. 7.3.1: every full-rank active structure (exact spectral radius)")


def _regions(study, ctrl, cons, en, params) -> list | None:
    """Realizability of every enumerated set per space; the reachable space's regions."""
    sets = cs.one_sided_sets(en)
    ex = tuple(cons.rows([_eq(cons, i) for i in GA_PRED], GA_SIDES))
    reachable = None
    for space, name in REGION_SPACES.items():
        regs = cs.realizable_sets(ctrl, cons, [a for a, _ in sets], space=space,
                                  setpoint=REGION_SETPOINT, box=REGION_BOX)
        p = {**params, "space": space, "setpoint": REGION_SETPOINT, "box": REGION_BOX}
        ok = [r.realizable for r in regs]
        study.new(f"ch7.enum.realizable.{name}", int(sum(ok)), params=p,
                  quantity="one-sided full-rank sets with a full-dimensional critical region",
                  note=f"of {len(regs)}; Chebyshev radius > {cs.REGION_RTOL:g} in parameters "
                       "normalised by the bounds (box in those units); degenerate regions "
                       "count once per LICQ basis")
        deg = cs.degenerate_regions(cons, regs)
        where = {a: k for a, k in sets}
        study.new(f"ch7.enum.degenerate.{name}", len(deg), params=p,
                  quantity="full-dimensional regions whose tight rows are dependent (LICQ "
                           "fails), each tiled by its realizable LICQ bases",
                  note="; ".join(f"{{{', '.join(_row_label(cons, r) for r in d.rows)}}} rank "
                                 f"{d.rank}, {len(d.pieces)} pieces, radius {d.radius:.3g}, "
                                 f"rho {en.rho[where[d.pieces[0]]]:.4f} "
                                 f"({en.verdicts[where[d.pieces[0]]]})"
                                 for d in deg))
        for what in ("stable", "marginal", "unstable"):
            n = sum(1 for (_, k), o in zip(sets, ok, strict=True)
                    if o and en.verdicts[k] == what)
            study.new(f"ch7.enum.realizable.{name}.{what}", n, params=p,
                      quantity=f"realizable one-sided sets that are {what} ([X; u(k-1)])")
        reg = next(r for r in regs if r.active == ex)
        study.new(f"ch7.example.realizable.{name}", bool(reg.realizable), params=p,
                  quantity="the worked active set has a non-empty critical region",
                  note=f"Chebyshev radius {reg.radius:.4g}")
        if space == "reachable":
            reachable = regs
    return reachable


def _graph(study, ctrl, cons, en, regs, params) -> None:
    """The graph exploration on the MPC-QP of the example beside the enumeration."""
    bounds = {f"{k}_{side}": v for k, (lo, hi) in BOUNDS.items()
              for side, v in (("min", lo), ("max", hi))}
    qp = MPCQP(ctrl.model, MPCSpec(P=EXAMPLE["P"], M=EXAMPLE["M"], lam=EXAMPLE["lam"],
                                   **bounds))
    g = rg.problem_summary(ctrl, qp, space="reachable", setpoint=REGION_SETPOINT,
                           box=REGION_BOX)
    p = {**params, "space": "reachable", "setpoint": REGION_SETPOINT, "box": REGION_BOX}
    if g.status == "skipped":
        study.new("ch7.graph.sets", None, params=p, note=g.reason,
                  quantity="active sets found by the graph exploration")
        return
    ex, gcons = g.exploration, g.cons
    graph = {frozenset(_row_label(gcons, r) for r in a) for a in ex.active_sets()}
    real = [r for r in regs if r.realizable]
    enum = {frozenset(_row_label(cons, r) for r in reg.active) for reg in real} | {frozenset()}
    where = {a: k for a, k in cs.one_sided_sets(en)}
    by_verdict = {w: sum(en.verdicts[where[r.active]] == w for r in real) for w in g.counts}
    by_verdict[cs.closed_loop(ctrl, ctrl.K).verdict] += 1    # the unconstrained set
    study.new("ch7.graph.sets", g.sets, params=p,
              quantity="active sets found by the graph exploration (the unconstrained one "
                       "included)",
              note=f"status {g.status}; {g.tested} region LPs in {g.batches} batches "
                   f"(the enumeration: {len(regs)} LPs, one per one-sided full-rank set); "
                   f"{g.regions} regions (a degenerate region counted once)")
    for what, n in g.counts.items():
        study.new(f"ch7.graph.{what}", n, params=p,
                  quantity=f"{what} active sets found by the graph exploration ([X; u(k-1)], "
                           "reachable)",
                  note=f"enumeration: {by_verdict[what]} (its realizable sets, the "
                       "unconstrained one added)")
    n_deg = len(cs.degenerate_regions(cons, regs))
    study.new("ch7.graph.degenerate", len(g.degenerate), params=p,
              quantity="degenerate regions found by the graph exploration",
              note=f"enumeration: {n_deg}")
    study.table("table7_graph", ["quantity", "enumeration", "graph exploration"],
                [[what, by_verdict[what], n] for what, n in g.counts.items()]
                + [["active sets", len(enum), g.sets], ["degenerate regions", n_deg,
                                                           len(g.degenerate)],
                   ["region LPs", len(regs), g.tested]],
                title="Sec. 7.3.1: critical regions by verdict (reachable space, constant "
                      "setpoint), the unconstrained set included")
    study.qualitative(
        "ch7.graph.same_as_enumeration", g.status == "done" and graph == enum, params=p,
        quantity="the graph exploration finds exactly the enumeration's realizable one-sided "
                 "sets (rule: equal as sets of active rows named by label and side, degenerate "
                 "pieces and the unconstrained set included, and the exploration done)",
        note=f"{len(graph)} graph sets, {len(enum)} enumerated; only in the graph: "
             f"{len(graph - enum)}, only enumerated: {len(enum - graph)}; exploration "
             f"{g.status}")
    study.new("ch7.graph.switched_loop", rg.switched_loop(g.certificate), params=p,
              quantity="statement on the switched (piecewise-affine) loop of the explored "
                       "regions")


def _row_label(cons, r: int) -> str:
    return f"{cons.labels[r // 2]} {'high' if r % 2 else 'low'}"


def _fig7_1(study) -> None:
    c = FIG7_1
    model = DualModel.exact(FIG7_1_PLANT, c["n"])
    ctrl = design.unconstrained(model, c["P"], c["M"], c["lam"])
    params = dict(c)
    _fig7_1_discrete(study, params)
    pr = closed_loop_poles(model, ctrl.K)
    study.compare("ch7.siso.unconstrained", FIG7_1_UNCONSTRAINED, pr.spectral_radius,
                  quantity="unconstrained spectral radius (exact)", params=params,
                  note=f"naive {pr.spectral_radius_naive:.4f}", pole=True)
    cons = cs.constraint_rows(ctrl, du=(-1.0, 1.0), u=(-1.0, 1.0), y=(-1.0, 1.0))
    rho, rho_x = [pr.spectral_radius], [pr.spectral_radius]
    for e, label in enumerate(cons.labels):
        loop = cs.closed_loop(ctrl, cs.kkt_law(ctrl, cons, cons.rows([e], "hi")))
        rho.append(loop.rho)
        rho_x.append(loop.rho_x_only)
        id_ = f"ch7.siso.rho.{_siso_name(label)}"
        note = (f"active {label}; {loop.verdict}; X-only loop rho {loop.rho_x_only:.4f} "
                f"({loop.verdict_x_only}); naive {loop.rho_naive:.4f}")
        if label == "y1(k+1)":
            S = FIG7_1_PLANT.step(2, FIG7_1_PLANT.Ts)
            zero = (S[1] - S[0] - np.exp(-FIG7_1_PLANT.Ts) * S[0]) / S[0]   # b2 / b1
            study.compare(id_, FIG7_1_Y1, loop.rho, quantity="spectral radius, y(k+1) active",
                          params=params,
                          note=note + f"; equals |b2/b1| = {zero:.5f}, the sampled zero of "
                          "the fractional delay: y(k+1) active inverts the plant", pole=True)
        else:
            study.new(id_, loop.rho, quantity=f"spectral radius, {label} active",
                      params=params, note=note)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    idx = np.arange(len(rho))
    ax.bar(idx - 0.2, rho, 0.4, label="[X; u(k-1)], reachable part")
    ax.bar(idx + 0.2, rho_x, 0.4, label="X only (thesis)")
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xticks(idx, ["#0"] + [f"#{i + 1}\n{lab}" for i, lab in enumerate(cons.labels)],
                  fontsize=7)
    ax.set_ylabel("spectral radius")
    ax.set_title("Fig. 7.1: closed-loop spectral radius for active constraints", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    study.figure("fig7_1", fig)


def _siso_name(label: str) -> str:
    """``du1(k+0)`` -> ``du``, ``u1(k+0)`` -> ``u``, ``y1(k+3)`` -> ``y3`` (M = 1, SISO)."""
    kind = label.split("1(", 1)[0]
    return kind if kind in ("du", "u") else f"y{label.split('k+', 1)[1].rstrip(')')}"


def _fig7_1_discrete(study, params) -> None:
    """The printed ZOH model of e^(-0.06 s)/(s+1) at Ts = 0.1 (fractional delay)."""
    S = FIG7_1_PLANT.step(3, FIG7_1_PLANT.Ts)
    a1 = -float(np.exp(-FIG7_1_PLANT.Ts))                  # the plant pole, exactly
    b1 = S[0]
    b2 = S[1] - S[0] + a1 * S[0]                               # S2 = b1 + b2 - a1 S1
    for key, val in (("b1", b1), ("b2", b2), ("a1", a1)):
        study.compare(f"ch7.siso.model.{key}", FIG7_1_DISCRETE[key], val, params=params,
                      quantity=f"{key} of G(q^-1) (exact ZOH step data, fractional delay)")
