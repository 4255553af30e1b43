"""DMEKF engines: one CasADi ``mapaccum`` call per record vs one CasADi call per sample.

Run by hand: ``.venv/bin/python benchmarks/bench_dmekf.py``.  Prints the ratio of
the per-sample engine's time to the mapaccum engine's, same record, same process.
"""

from __future__ import annotations

import timeit

from studies import ch3_case as case
from workbench.identification import dmekf

if __name__ == "__main__":
    d = case.experiment(noisy=False)
    tun = case.tuning_for(case.STABILISED, noisy=False)
    for n in (1, 4, 8):
        dmekf(d.u, d.y, n, tuning=tun)  # build and cache the CasADi functions first
        fast = min(timeit.repeat(lambda n=n: dmekf(d.u, d.y, n, tuning=tun), number=3, repeat=3))
        slow = min(timeit.repeat(lambda n=n: dmekf(d.u, d.y, n, tuning=tun, engine="loop"),
                                 number=1, repeat=2)) * 3
        print(f"n = {n}: loop / mapaccum = {slow / fast:.1f}")
