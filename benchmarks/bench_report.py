"""Whole-report cost relative to one Table 4.1 study, in the same process.

Run by hand: ``.venv/bin/python benchmarks/bench_report.py``.  Prints a ratio and
the serial / process executor ratio.
"""

from __future__ import annotations

import time

from workbench.report import run_studies


def wall(**kw) -> float:
    t = time.perf_counter()
    run_studies(**kw)
    return time.perf_counter() - t


if __name__ == "__main__":
    one = wall(ids=["ch4.table4_1"])
    full = wall()
    proc = wall(executor="process", jobs=2)
    print(f"all studies / ch4.table4_1 = {full / one:.1f}")
    print(f"process(2) / serial       = {proc / full:.2f}")
