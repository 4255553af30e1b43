"""CPU time of each thesis claim of ``workbench verify``, against a peer run in the same process.

Every claim runs serially (:func:`studies.claims.framework.run_claim`, the units of a
split claim one after the other), timed as CPU time of this process
(``time.process_time``: user + system), which unlike the wall time does not grow
when other sessions load the machine -- but it still grows somewhat on a loaded
two-core machine (shared caches, hyper-threads).  So a fixed peer workload -- the
kind of work the claims do: stacked ``eigvals`` and ``svd`` of small matrices and a
Python loop of small solves -- is timed before and after the claims, and each
claim's time is also printed in units of the peer (``x peer``): compare those
between runs on a loaded machine, the seconds only between runs on an idle one.

Run by hand (about a minute on an idle machine)::

    .venv/bin/python benchmarks/bench_verify.py                  # --random 200 --seed 1
    .venv/bin/python benchmarks/bench_verify.py --random 40 --only 'cor6.*'

``benchmarks/bench_suite.py --only verify`` times the whole command (serial and
``--jobs 2``, wall and CPU); ``benchmarks/compare_verify.py`` checks that a faster
``verify`` gives identical verdicts and evidence.  Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from studies.claims import framework


def peer() -> float:
    """CPU seconds of the fixed peer workload (deterministic inputs)."""
    rng = np.random.default_rng(0)
    A = rng.normal(size=(400, 20, 20))
    Z = A + 1j * rng.normal(size=A.shape)
    b = rng.normal(size=20)
    t = time.process_time()
    for _ in range(5):
        np.linalg.eigvals(A)
        np.linalg.svd(Z, compute_uv=False)
        for M in A[:200]:
            np.linalg.solve(M, b)
    return time.process_time() - t


def main(argv: list[str] | None = None) -> int:
    """Print one line per claim: CPU seconds, share of the total, and in units of the peer."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--random", type=int, default=200)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--only", default=None, help="comma-separated claim ids or patterns")
    args = p.parse_args(argv)
    ids = [s.strip() for s in args.only.split(",")] if args.only else None
    claims = framework.select_claims(ids)
    before = peer()
    rows = []
    for c in claims:
        t = time.process_time()
        res = framework.run_claim(c, args.random, args.seed)
        rows.append((c.id, time.process_time() - t, res.verdict))
    ref = 0.5 * (before + peer())
    total = sum(r[1] for r in rows)
    print(f"verify --random {args.random} --seed {args.seed}, serial, CPU time; "
          f"load average at the end {os.getloadavg()[0]:.1f}; peer {ref:.2f} s")
    print(f"{'claim':24s} {'cpu':>8s} {'share':>6s} {'x peer':>7s}  verdict")
    for cid, sec, verdict in rows:
        print(f"{cid:24s} {sec:7.2f}s {sec / total:6.1%} {sec / ref:7.1f}  {verdict}")
    print(f"{'total':24s} {total:7.2f}s {1:6.0%} {total / ref:7.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
