"""1000-step constrained closed-loop MPC-QP: compiled CasADi loop vs per-step cvxpy + Clarabel.

Case of sec. 7.3.1 (1/((s+1)(3s+1)(5s+1)), Ts = 1, n = 8, P = 8, M = 3, lam = 0,
|du| <= 0.5, |u| <= 2, |y| <= 1.5), exact plant, setpoint switching every 50 steps.

Run by hand: ``.venv/bin/python benchmarks/bench_qp_loop.py``.  Prints CPU times
(``time.process_time``: user + sys of this process, not wall time) and ratios.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from studies.cases import THIRD_ORDER
from workbench.model.dualmodel import DualModel
from workbench.problems import MPCQP, CvxProblem, MPCSpec
from workbench.simulation import simulate

STEPS = 1000


def main() -> None:
    model = DualModel.exact(THIRD_ORDER, 8)
    spec = MPCSpec(P=8, M=3, du_min=-0.5, du_max=0.5, u_min=-2, u_max=2, y_min=-1.5, y_max=1.5)
    qp = MPCQP(model, spec)
    levels = np.array([1.0, -1.4, 1.45, 0.0, -1.0])
    sp = levels[(np.arange(STEPS) // 50) % levels.size]

    clock = time.process_time
    t0 = clock()
    a = simulate(qp, None, STEPS, setpoint=sp)  # first call: builds the loop, allocates memory
    t_build = clock() - t0
    runs = []
    for _ in range(7):
        t0 = clock()
        simulate(qp, None, STEPS, setpoint=sp)
        runs.append(clock() - t0)
    t_comp = statistics.median(runs)
    t0 = clock()
    b = simulate(qp, None, STEPS, setpoint=sp, method="python")
    t_py = clock() - t0
    cv = CvxProblem(qp)
    t0 = clock()
    c = simulate(cv, None, STEPS, setpoint=sp, method="python")
    t_cvx = clock() - t0

    dy_py = np.max(np.abs(a.y - b.y))
    dy_cvx = np.max(np.abs(a.y - c.y))
    active = sum(bool(s) for s in a.active_sets())
    print(f"plugin {qp.plugin}; {STEPS} steps, {active} with an active constraint")
    print(f"build + first compiled run   {t_build * 1e3:8.1f} ms CPU")
    print(f"compiled CasADi loop         {t_comp * 1e3:8.1f} ms CPU (median of 7; target < 10 ms)")
    print(f"Python loop, same solver     {t_py * 1e3:8.1f} ms CPU (max |dy| {dy_py:.1e})")
    print(f"Python loop, cvxpy+Clarabel  {t_cvx * 1e3:8.1f} ms CPU (max |dy| {dy_cvx:.1e})")
    print(f"ratio cvxpy / compiled = {t_cvx / t_comp:.0f} (target >= 50); "
          f"python / compiled = {t_py / t_comp:.1f}")


if __name__ == "__main__":
    main()
