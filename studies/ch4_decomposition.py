"""Decomposition procedure of sec. 4.4.1 (steps 1-6) on the Table 4.1 process (p. 57).

The text: "for this process, the control horizon can be chosen as M = 2 or M = 3
which gives a good conditioning of the dynamic matrix (~100) and small matrix
error (< 1 %)".  Thresholds of step 6: r >= 95 %, Cond(A) <= 100, start at M = P - 1.
"""

from __future__ import annotations

from studies.cases import TABLE_4_1_PROCESS as PROCESS
from workbench import design

ID = "ch4.decomposition"
TITLE = "Choosing the control horizon by dynamic-matrix decomposition"
SOURCE = "Sec. 4.4.1 steps 1-6 (pp. 55-57)"

P = 20
PUBLISHED_M = "2"  # "M = 2 or M = 3"; the procedure as stated stops at the first M (from P-1 down)


def run(study) -> None:
    result = design.decompose(PROCESS.step(P), P, ve_min=0.95, cond_max=100.0)
    study.compare(f"{ID}.M", PUBLISHED_M, result.M, quantity="selected control horizon M",
                  params={"P": P, "ve_min": 0.95, "cond_max": 100.0}, if_differs="unexplained",
                  note="the text names M = 2 or 3; M = 3 has cond 668.81 > 100, so steps 1-6 "
                       "as stated select M = 2")
    study.table("decomposition", ["M", "cond(A)", "VE %", "accepted"],
                [[r["M"], r["cond"], 100 * r["ve"], r["accepted"]] for r in result.rows],
                title="Steps 2-6 from M = P - 1 = 19 down (P = 20)")
