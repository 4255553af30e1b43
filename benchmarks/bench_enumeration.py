"""Constrained-stability enumeration and critical-region LPs (sec. 7.3.1 example).

Case: 1/((s+1)(3s+1)(5s+1)), Ts = 1, n = 8, P = 8, M = 3, lam = 0, |du| <= 0.5,
|u| <= 2, |y| <= 1.5 (14 two-sided equations, 28 one-sided rows).

* enumeration with exact verdicts of every full-rank subset: the batched library
  routine vs a naive loop (one ``kkt_law`` + ``closed_loop`` per subset);
* realizability of every signed active set: the mapped CasADi/HiGHS LPs vs one
  ``scipy.optimize.linprog`` per set on the same LP data.

Run by hand: ``.venv/bin/python benchmarks/bench_enumeration.py``.  Prints medians and ratios.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from scipy.optimize import linprog

from studies.cases import THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.model.dualmodel import DualModel


def _median(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 3, 0.0)
    cons = cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-2.0, 2.0), y=(-1.5, 1.5))
    en = cs.enumerate_active_sets(ctrl, cons)
    sets = [a for a, _ in cs.one_sided_sets(en)]

    def naive():
        return [cs.closed_loop(ctrl, cs.kkt_law(ctrl, cons, cons.rows(eqs, "hi"))).rho
                for eqs in en.equations]

    t_enum = _median(lambda: cs.enumerate_active_sets(ctrl, cons), 7)
    t_naive = _median(naive, 3)
    print(f"{en.full_rank_two_sided} full-rank subsets ({en.full_rank_one_sided} signed)")
    print(f"enumeration, batched          {t_enum * 1e3:8.1f} ms  (target < 100 ms)")
    print(f"enumeration, naive loop       {t_naive * 1e3:8.1f} ms  ratio {t_naive / t_enum:.1f}")

    for space in cs.SPACES:
        t_reg = _median(lambda s=space: cs.realizable_sets(ctrl, cons, sets, space=s), 3)
        print(f"realizability ({space:12s}) {t_reg:8.2f} s   (target < 2 s, {len(sets)} LPs)")
    P, units = cs.normalised_basis(ctrl, cons, "free")
    keep = np.ones(cons.n_rows, bool)
    sub = sets[::10]

    def scipy_loop():
        for act in sub:
            R, r0, ref, _ = cs.region_rows(ctrl, cons, np.array([act]), P, keep)
            A, rhs, _, _ = cs._chebyshev_rows(R, r0, ref, P / units[:, None], cs.REGION_BOX)
            linprog(np.r_[np.zeros(P.shape[1]), -1.0], A_ub=A[0], b_ub=rhs[0],
                    bounds=[(None, None)] * P.shape[1] + [(None, cs.REGION_BOX)],
                    method="highs")

    t_lib = _median(lambda: cs.realizable_sets(ctrl, cons, sub, space="free"), 3)
    t_sc = _median(scipy_loop, 3)
    print(f"{len(sub)} LPs: mapped CasADi {t_lib * 1e3:.0f} ms, scipy per set {t_sc * 1e3:.0f} ms, "
          f"ratio {t_sc / t_lib:.1f}")


if __name__ == "__main__":
    main()
