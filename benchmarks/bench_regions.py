"""Critical regions as a graph (workbench.analysis.regions), the explicit law and PPOPT.

* graph exploration vs PPOPT's algorithms (combinatorial, graph, geometric: the fastest in
  this run is the reference) on sec. 7.3.1 with M = 3, P = 3, du and u bounds, reachable
  space with the setpoint as a parameter -- the same region set is asserted;
* graph exploration vs the full enumeration (sec. 7.3.1 as in the thesis; Wood & Berry
  with du and u bounds at growing M, where the enumeration grows as C(rows, M));
* explicit-law evaluation (point location + affine law) vs the online QP called from
  Python (MPCQP, DAQP) vs PPOPT's point location, per point.

PPOPT's sub-solvers here are free ones (GLPK through cvxopt, DAQP).  Times are wall-clock
medians in one run on whatever machine runs it; only the ratios mean anything.
Run: ``.venv/bin/python benchmarks/bench_regions.py`` (``make bench`` runs every benchmark).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

from studies.cases import THIRD_ORDER
from workbench import compare as cmp
from workbench import design
from workbench.analysis import constrained as cs
from workbench.analysis import regions as rg
from workbench.analysis.explicit import ExplicitMPC
from workbench.dualmodel import DualModel
from workbench.review.analyses import build_controller, build_model
from workbench.review.schema import load_toml, parse

ROOT = Path(__file__).resolve().parents[1]


def _median(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _ppopt_program(ctrl, cons, space: str, box: float):
    from ppopt.mpqp_program import MPQP_Program
    from ppopt.solver import Solver

    P, units = cs.normalised_basis(ctrl, cons, space, "constant")
    Qn = P / units[:, None]
    nP, nM = ctrl.A.shape
    A, Pp, W = ctrl.A, ctrl.Phi_p, ctrl.gamma_y
    H = A.T @ (W[:, None] * A) + np.diag(ctrl.lam)
    E = np.hstack([-Pp, np.zeros((nP, ctrl.model.nu)), np.eye(nP)]) @ P
    F = np.hstack([cons.Bx, cons.Bu, np.zeros((cons.n_rows, nP))]) @ P
    Bx, bb = cs._box_rows(Qn, box)
    return MPQP_Program(cons.G, cons.b0.reshape(-1, 1), np.zeros((nM, 1)),
                        -2.0 * A.T @ (W[:, None] * E), 2.0 * H, Bx, bb.reshape(-1, 1), F,
                        post_process=False,
                        solver=Solver({"lp": "glpk", "qp": "daqp", "milp": "glpk",
                                       "miqp": "daqp"}))


def bench_ppopt() -> None:
    from ppopt.mp_solvers.solve_mpqp import mpqp_algorithm, solve_mpqp

    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 3, 3, 0.0)
    cons = cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-2.0, 2.0))
    t_graph, ex = _median(lambda: rg.explore(ctrl, cons, space="reachable"), 3)
    print(f"sec. 7.3.1, P = 3, M = 3, du + u bounds: {len(ex.regions)} sets "
          f"({ex.tested} tested), workbench graph {t_graph:.3f} s")
    best = None
    for alg in (mpqp_algorithm.combinatorial, mpqp_algorithm.graph, mpqp_algorithm.geometric):
        prog = _ppopt_program(ctrl, cons, "reachable", cs.REGION_BOX)
        t0 = time.perf_counter()
        try:
            sol = solve_mpqp(prog, alg)
        except Exception as exc:  # noqa: BLE001 -- a peer's failure is reported, not raised
            print(f"  PPOPT {alg.value:14s} failed: {type(exc).__name__}: {exc}")
            continue
        t = time.perf_counter() - t0
        sets = {tuple(sorted(int(i) for i in r.active_set)) for r in sol.critical_regions}
        same = sets == ex.active_sets()
        print(f"  PPOPT {alg.value:14s} {t:8.3f} s  {len(sets)} regions, same set: {same}, "
              f"ratio {t / t_graph:.1f}")
        if best is None or t < best[0]:
            best = (t, alg.value, sol)
    if best:
        print(f"  fastest PPOPT ({best[1]}) / workbench graph: {best[0] / t_graph:.1f}x")
    return ctrl, cons, ex, best[2] if best else None


def _woodberry(M: int, bounds: dict):
    data = load_toml(ROOT / "examples" / "woodberry.toml")
    data["constraints"] = bounds
    data["controller"]["M"] = M
    spec = parse(data, "woodberry.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, _ = cmp.build_problems(spec, model, cmp.build_mpc_spec(spec, ctrl))
    return ctrl, qp, cmp.constraint_set(qp)


def bench_growth() -> None:
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 3, 0.0)
    cons = cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-2.0, 2.0), y=(-1.5, 1.5))

    def enum(ctrl, cons, absent=None):
        en = cs.enumerate_active_sets(ctrl, cons)
        sets = [a for a, _ in cs.one_sided_sets(en)
                if absent is None or not any(absent[r] for r in a)]
        regs = cs.realizable_sets(ctrl, cons, sets, space="reachable", absent=absent)
        return {tuple(sorted(r.active)) for r in regs if r.realizable}, len(sets)

    print("\ngraph vs enumeration (reachable space, constant setpoint)")
    print(f"{'case':34s} {'rows':>5s} {'C(rows<=M)':>12s} {'sets':>6s} {'tested':>7s} "
          f"{'graph s':>8s} {'enum s':>8s}  same")
    t_g, ex = _median(lambda: rg.explore(ctrl, cons), 1)
    t_e, (ref, n) = _median(lambda: enum(ctrl, cons), 1)
    print(f"{'sec. 7.3.1 P=8 M=3 du,u,y':34s} {cons.n_rows:5d} "
          f"{cs.n_subsets_at_most(cons.n_equations, 3):12d} {len(ex.regions):6d} "
          f"{ex.tested:7d} {t_g:8.2f} {t_e:8.2f}  {ex.active_sets() - {()} == ref}")
    for M in (2, 3):
        c2, _, rows = _woodberry(M, {"du": [-0.5, 0.5], "u": [-2.0, 2.0]})
        nM = c2.A.shape[1]
        cand = cs.n_subsets_at_most(rows.cons.n_equations, nM)
        t_g, ex = _median(lambda c2=c2, rows=rows: rg.explore(c2, rows.cons,
                                                               absent=rows.absent), 1)
        cost = cand * float(c2.model.nx + c2.model.nu) ** 3
        if cost <= cmp.ENUM_COST_LIMIT:
            t_e, (ref, n) = _median(lambda c2=c2, rows=rows: enum(c2, rows.cons, rows.absent), 1)
            te, same = f"{t_e:8.2f}", str(ex.active_sets() - {()} == ref)
        else:
            te, same = "     n/a", f"(enumeration cost {cost:.1e} > {cmp.ENUM_COST_LIMIT:.0e})"
        print(f"{'Wood & Berry M=' + str(M) + ' du,u':34s} {rows.cons.n_rows:5d} {cand:12d} "
              f"{len(ex.regions):6d} {ex.tested:7d} {t_g:8.2f} {te}  {same}")


def bench_evaluation(ppopt_sol=None) -> None:
    spec = parse(load_toml(ROOT / "examples" / "compare.toml"), "compare.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, _ = cmp.build_problems(spec, model, cmp.build_mpc_spec(spec, ctrl))
    rows = cmp.constraint_set(qp)
    ex = rg.explore(ctrl, rows.cons, absent=rows.absent)
    emp = ExplicitMPC.from_exploration(ctrl, rows.cons, ex)
    rng = np.random.default_rng(0)
    pts = [emp.P @ rng.uniform(-2.0, 2.0, emp.P.shape[1]) for _ in range(400)]
    zeros = np.zeros(qp.nD)
    t_e, _ = _median(lambda: [emp.moves(p) for p in pts], 5)
    t_q, _ = _median(lambda: [qp.solve_p(np.r_[p, zeros]) for p in pts], 3)
    print(f"\nexplicit law vs online QP, sec. 7.3.1 ({emp.n_regions} regions, {len(pts)} "
          "points)")
    print(f"  explicit (locate + law)   {t_e / len(pts) * 1e6:8.1f} us/point")
    print(f"  online QP (MPCQP, DAQP)   {t_q / len(pts) * 1e6:8.1f} us/point  "
          f"ratio {t_q / t_e:.1f}")
    if ppopt_sol is not None:
        print("  PPOPT point location on the P = 3 case (below) vs ours on the same case:")


def bench_ppopt_location(ctrl, cons, ex, sol) -> None:
    emp = ExplicitMPC.from_exploration(ctrl, cons, ex)
    rng = np.random.default_rng(1)
    A = [rng.uniform(-2.0, 2.0, emp.P.shape[1]) for _ in range(400)]
    t_o, _ = _median(lambda: [emp.moves(emp.P @ a) for a in A], 5)
    t_p, _ = _median(lambda: [sol.evaluate(a.reshape(-1, 1)) for a in A], 3)
    print(f"  P = 3 case ({emp.n_regions} regions): ours {t_o / len(A) * 1e6:.1f} us/point, "
          f"PPOPT evaluate {t_p / len(A) * 1e6:.1f} us/point, ratio {t_p / t_o:.1f}")


def main() -> None:
    ctrl, cons, ex, sol = bench_ppopt()
    bench_growth()
    bench_evaluation(sol)
    if sol is not None:
        bench_ppopt_location(ctrl, cons, ex, sol)


if __name__ == "__main__":
    main()
