"""Per-step constrained MPC solve on the sec. 7.3.1 example through every back-end.

Case: 1/((s+1)(3s+1)(5s+1)), Ts = 1, n = 8, P = 8, M = 3, lam = 0, |du| <= 0.5,
|u| <= 2, |y| <= 1.5.  The same 200 parameter points (state, past input,
setpoint, drawn once with a fixed seed so that many bounds are active) are
solved by each CasADi ``conic`` plugin of the MPC-QP (daqp, qpoases, osqp,
qrqp), by the MPC-LP (highs), and by the cvxpy + Clarabel twins of both.
Prints the median time per solve, the ratio to cvxpy + Clarabel of the same
problem, and the largest move difference from it.

Run by hand: ``.venv/bin/python benchmarks/bench_backends.py``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from studies.cases import THIRD_ORDER
from workbench.base.errors import SolverError
from workbench.model.dualmodel import DualModel
from workbench.problems import MPCLP, MPCQP, CvxProblem, MPCSpec

POINTS = 200
SPEC = MPCSpec(P=8, M=3, du_min=-0.5, du_max=0.5, u_min=-2, u_max=2, y_min=-1.5, y_max=1.5)


def _points(model, qp) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    out = []
    for _ in range(POINTS):
        X = 0.6 * rng.normal(size=model.nx)
        out.append(qp.params(X, rng.uniform(-1.8, 1.8), rng.uniform(-1.5, 1.5)))
    return out


def _time(stepper, pts) -> tuple[float, np.ndarray, str]:
    times, moves, status = [], [], []
    for p in pts:
        t0 = time.perf_counter()
        sol = stepper.solve_p(p)
        times.append(time.perf_counter() - t0)
        moves.append(sol.dU)
        status.append(sol.status)
    counts = ", ".join(f"{s} {status.count(s)}" for s in dict.fromkeys(status))
    return statistics.median(times), np.array(moves), counts


def main() -> None:
    model = DualModel.exact(THIRD_ORDER, 8)
    rows = []
    for cls, plugins in ((MPCQP, ("daqp", "qpoases", "osqp", "qrqp")), (MPCLP, ("highs",))):
        ref_pb = cls(model, SPEC, plugin=plugins[0])
        pts = _points(model, ref_pb)
        t_ref, m_ref, st = _time(CvxProblem(ref_pb), pts)
        rows.append((f"{cls.__name__} cvxpy+Clarabel", t_ref, 1.0, 0.0, st))
        for plugin in plugins:
            try:
                pb = cls(model, SPEC, plugin=plugin)
            except SolverError as exc:
                print(f"{cls.__name__} {plugin}: unavailable ({exc})")
                continue
            t, m, st = _time(pb, pts)
            rows.append((f"{cls.__name__} casadi/{plugin}", t, t_ref / t,
                         float(np.max(np.abs(m - m_ref))), st))
    print(f"{'back-end':28s} {'median/solve':>14s} {'x faster':>9s} {'max |dU - cvx|':>15s}"
          "  statuses")
    for name, t, ratio, err, st in rows:
        print(f"{name:28s} {t * 1e6:11.1f} us {ratio:9.1f} {err:15.2e}  {st}")


if __name__ == "__main__":
    main()
