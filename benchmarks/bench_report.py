"""``workbench report`` wall time per chapter, and the executors against each other.

Each chapter's studies are run serially in this process (``run_studies(ids=["chN.*"])``);
then the whole report serially and with the process executor (2 workers), and the
report's claims (``run_report_claims``).  Ratios are against the serial whole report
measured in the same run.

Run by hand: ``.venv/bin/python benchmarks/bench_report.py``.
"""

from __future__ import annotations

import time

from workbench.app.report import run_studies
from workbench.app.report.registry import discover
from workbench.app.report.runner import run_report_claims


def wall(fn, **kw) -> float:
    t = time.perf_counter()
    fn(**kw)
    return time.perf_counter() - t


def main() -> None:
    ids = sorted(discover())
    chapters = sorted({i.split(".", 1)[0] for i in ids})
    print(f"{'part':14s} {'studies':>7s} {'wall':>8s}")
    for ch in chapters:
        n = sum(1 for i in ids if i.startswith(ch + "."))
        print(f"{ch:14s} {n:7d} {wall(run_studies, ids=[ch + '.*']):7.2f}s")
    t_claims = wall(run_report_claims)
    print(f"{'claims':14s} {'':7s} {t_claims:7.2f}s")
    serial = wall(run_studies)
    proc = wall(run_studies, executor="process", jobs=2)
    print(f"{'all, serial':14s} {len(ids):7d} {serial:7.2f}s")
    print(f"{'all, process 2':14s} {len(ids):7d} {proc:7.2f}s   ratio {proc / serial:.2f}")


if __name__ == "__main__":
    main()
