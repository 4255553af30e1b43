"""Cost of the exact (Krylov) closed-loop poles relative to naive eigvals, same process.

Run by hand: ``.venv/bin/python benchmarks/bench_poles.py``.  Prints ratios, not times.
"""

from __future__ import annotations

import timeit

import numpy as np

from studies.cases import TABLE_4_1_PROCESS, WOOD_BERRY
from workbench import design
from workbench.analysis import closed_loop_poles
from workbench.model.dualmodel import DualModel


def ratio(model: DualModel, P: int, M: int, repeat: int = 200) -> float:
    K = design.unconstrained(model, P, M).K
    Acl = model.Phi - model.theta @ K
    t_exact = min(timeit.repeat(lambda: closed_loop_poles(model, K), number=repeat, repeat=3))
    t_naive = min(timeit.repeat(lambda: np.linalg.eigvals(Acl), number=repeat, repeat=3))
    return t_exact / t_naive


if __name__ == "__main__":
    siso = DualModel.exact(TABLE_4_1_PROCESS, n=20)
    mimo = DualModel.exact(WOOD_BERRY, n=20, delay="auto")
    print(f"Table 4.1 process (nx = {siso.nx}): exact / eigvals = {ratio(siso, 20, 2):.1f}")
    print(f"Wood & Berry (nx = {mimo.nx}):      exact / eigvals = {ratio(mimo, 20, 8):.1f}")
