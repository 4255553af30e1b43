"""Critical regions as a graph (workbench.analysis.regions), the explicit law and PPOPT.

* graph exploration vs PPOPT's algorithms (combinatorial, graph, geometric: the fastest in
  this run is the reference) on sec. 7.3.1 with M = 3, P = 3, du and u bounds, reachable
  space with the setpoint as a parameter -- the same region set is asserted;
* graph exploration vs the full enumeration (sec. 7.3.1 as in the thesis; Wood & Berry
  with du and u bounds at growing M, where the enumeration grows as C(rows, M));
* explicit-law evaluation (point location + affine law) vs the online QP called from
  Python (MPCQP, DAQP) vs PPOPT's point location, per point.

PPOPT's sub-solvers here are free ones (GLPK through cvxopt, DAQP).  Times are CPU times
(user + sys of this process, medians where repeated) in one run on whatever machine runs
it; only the ratios within one run mean anything.  The enumeration is run only when its
work count (region LPs) is within ENUM_LP_CAP; above it the row says so instead.
Run: ``.venv/bin/python benchmarks/bench_regions.py`` (``make bench`` runs every benchmark).
"""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import numpy as np

from studies.cases import THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.analysis import regions as rg
from workbench.analysis.explicit import ExplicitMPC
from workbench.app import build
from workbench.app.build import build_controller, build_model
from workbench.app.spec import load_toml, parse
from workbench.model.dualmodel import DualModel

ROOT = Path(__file__).resolve().parents[1]


def _median(fn, repeat: int) -> tuple[float, object]:
    """Median CPU time (user + sys of this process, ``time.process_time``) of ``repeat``
    calls and the last result: the machine is shared, so wall time would measure the
    load."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        times.append(time.process_time() - t0)
    return statistics.median(times), out


def _cpu(fn) -> tuple[float, object]:
    return _median(fn, 1)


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
    Bx, bb = cs.box_rows(Qn, box)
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
        t0 = time.process_time()
        try:
            sol = solve_mpqp(prog, alg)
        except Exception as exc:  # noqa: BLE001 -- a peer's failure is reported, not raised
            print(f"  PPOPT {alg.value:14s} failed: {type(exc).__name__}: {exc}")
            continue
        t = time.process_time() - t0
        sets = {tuple(sorted(int(i) for i in r.active_set)) for r in sol.critical_regions}
        same = sets == ex.active_sets()
        print(f"  PPOPT {alg.value:14s} {t:8.3f} s  {len(sets)} regions, same set: {same}, "
              f"ratio {t / t_graph:.1f}")
        if best is None or t < best[0]:
            best = (t, alg.value, sol)
    if best:
        print(f"  fastest PPOPT ({best[1]}) / workbench graph: {best[0] / t_graph:.1f}x")
    return ctrl, cons, ex, best[2] if best else None


ENUM_LP_CAP = 20_000
"""Work cap of the enumeration in this benchmark, counted in region LPs: it would test
every sign-consistent subset of at most ``sum(M)`` equations, at most
``sum_s C(equations, s) 2^s`` of them (:func:`_enum_lps`); above the cap it is not run."""

GRAPH_LP_CAP = 20_000
"""Work budget of the graph exploration here (``max_tested``, region LPs); an exploration
that reaches it is reported ``partial`` with what it found."""

GROWTH_M = (1, 2, 3, 4)
"""Control horizons of the Wood & Berry growth rows (the example's du and u bounds)."""


def _enum_lps(n_equations: int, max_rows: int) -> int:
    """Sign-consistent subsets of at most ``max_rows`` of ``n_equations`` two-sided
    equations (each active low or high): the enumeration's region LPs, an upper bound
    (dependent subsets are dropped before their LP)."""
    return sum(math.comb(n_equations, s) * 2 ** s for s in range(1, max_rows + 1))


def _woodberry(M: int):
    data = load_toml(ROOT / "examples" / "woodberry.toml")
    data["controller"]["M"] = M
    spec = parse(data, "woodberry.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, _ = build.build_problems(spec, model, build.build_mpc_spec(spec, ctrl))
    return ctrl, cs.constraint_set(qp)


def _enumerate(ctrl, cons, absent=None) -> tuple[set, int]:
    """The enumeration's realizable sets (reachable space) and its region LPs."""
    en = cs.enumerate_active_sets(ctrl, cons)
    sets = [a for a, _ in cs.one_sided_sets(en)
            if absent is None or not any(absent[r] for r in a)]
    regs = cs.realizable_sets(ctrl, cons, sets, space="reachable", absent=absent)
    return {tuple(sorted(r.active)) for r in regs if r.realizable}, len(sets)


def _growth_row(name: str, ctrl, cons, absent=None) -> None:
    m = ctrl.A.shape[1]
    rows = cons.n_rows
    t_g, ex = _cpu(lambda: rg.explore(ctrl, cons, absent=absent, max_tested=GRAPH_LP_CAP))
    line = (f"{name:28s} {rows:5d} {math.comb(rows, m):12d} {len(ex.regions):6d} "
            f"{ex.tested:7d} {ex.status:>8s} {t_g:8.2f}")
    n_lps = _enum_lps(cons.n_equations, m)
    if n_lps > ENUM_LP_CAP:
        print(f"{line}  enumeration infeasible: C(rows, M) = C({rows}, {m}) = "
              f"{math.comb(rows, m)} ({n_lps} sign-consistent sets > cap {ENUM_LP_CAP} LPs)")
        return
    t_e, (ref, n_lp) = _cpu(lambda: _enumerate(ctrl, cons, absent))
    same = ex.status == "done" and ex.active_sets() - {()} == ref
    print(f"{line} {t_e:8.2f} {t_e / t_g:6.1f}  {same} (enumeration: {n_lp} LPs)")


def bench_growth() -> None:
    print(f"\ngraph vs enumeration (reachable space, constant setpoint; CPU s; graph budget "
          f"{GRAPH_LP_CAP} LPs, enumeration cap {ENUM_LP_CAP} LPs)")
    print(f"{'case':28s} {'rows':>5s} {'C(rows, M)':>12s} {'sets':>6s} {'LPs':>7s} "
          f"{'status':>8s} {'graph s':>8s} {'enum s':>8s} {'e/g':>6s}  same set")
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 3, 0.0)
    cons = cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-2.0, 2.0), y=(-1.5, 1.5))
    _growth_row("sec. 7.3.1 P=8 M=3 du,u,y", ctrl, cons)
    for M in GROWTH_M:
        c2, rows = _woodberry(M)
        _growth_row(f"Wood & Berry M={M} du,u", c2, rows.cons, rows.absent)


def bench_evaluation(ppopt_sol=None) -> None:
    spec = parse(load_toml(ROOT / "examples" / "compare.toml"), "compare.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, _ = build.build_problems(spec, model, build.build_mpc_spec(spec, ctrl))
    rows = cs.constraint_set(qp)
    ex = rg.explore(ctrl, rows.cons, absent=rows.absent)
    emp = ExplicitMPC.from_exploration(ctrl, rows.cons, ex)
    rng = np.random.default_rng(0)
    pts = [emp.basis @ rng.uniform(-2.0, 2.0, emp.basis.shape[1]) for _ in range(400)]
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
    A = [rng.uniform(-2.0, 2.0, emp.basis.shape[1]) for _ in range(400)]
    t_o, _ = _median(lambda: [emp.moves(emp.basis @ a) for a in A], 5)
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
