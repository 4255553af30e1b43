"""Wall and CPU time of the test suite (serial vs pytest-xdist) and of ``workbench verify``.

Each command runs in a subprocess; the CPU time is the children's user + system time
(``resource.getrusage(RUSAGE_CHILDREN)``), which, unlike the wall time, does not grow
when other processes load the machine.  The load average before each command is
printed beside it: read the wall times against it.

Run by hand (minutes)::

    .venv/bin/python benchmarks/bench_suite.py            # suite serial, -n 2, verify
    .venv/bin/python benchmarks/bench_suite.py --only verify

Targets (issue 13, item 6): suite at most 300 s wall and ``verify --random 200`` at most
30 s wall on an idle 2-core machine.  The parallel run's wall speed-up over its serial
peer and its CPU overhead are printed after the table.  ``benchmarks/compare_verify.py``
checks that a faster ``verify`` still gives identical verdicts and evidence.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def timed(cmd: list[str]) -> tuple[float, float, int]:
    """Run ``cmd`` in the repository root; return (wall s, children CPU s, exit code)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    rc = subprocess.run(cmd, cwd=ROOT, env={**os.environ, "MPLBACKEND": "Agg"},
                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                        check=False).returncode
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, rc


def main(argv: list[str] | None = None) -> int:
    """Print one line per command: wall, CPU, exit code and the load average before it."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", choices=("suite", "verify"), default=None)
    args = p.parse_args(argv)
    pytest = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
    verify = [str(BIN / "workbench"), "verify", "--random", "200", "--seed", "1", "--quiet"]
    runs = []
    if args.only in (None, "suite"):
        runs += [("suite, serial (-n 0)", [*pytest, "-n", "0"]),
                 ("suite, xdist -n 2", [*pytest, "-n", "2", "--dist", "loadfile"])]
    if args.only in (None, "verify"):
        runs += [("verify --random 200 --seed 1, serial", [*verify, "--executor", "serial"]),
                 ("verify --random 200 --seed 1, process 2",
                  [*verify, "--executor", "process", "--jobs", "2"])]
    print(f"{os.cpu_count()} CPUs")
    print(f"{'command':42s} {'wall':>8s} {'cpu':>8s} {'rc':>3s} {'load':>5s}")
    got: dict[str, tuple[float, float]] = {}
    for name, cmd in runs:
        load = os.getloadavg()[0]
        wall, cpu, rc = timed(cmd)
        got[name] = (wall, cpu)
        print(f"{name:42s} {wall:7.1f}s {cpu:7.1f}s {rc:3d} {load:5.1f}", flush=True)
    # each parallel run against its serial peer: wall speed-up and CPU overhead
    for serial, parallel in PEERS:
        if serial in got and parallel in got:
            (ws, cs), (wp, cp) = got[serial], got[parallel]
            print(f"{parallel} vs serial: wall x{ws / wp:.2f} faster, "
                  f"cpu x{cp / cs:.2f} of serial")
    return 0


#: (serial run, parallel run) pairs whose ratio is printed
PEERS = (("suite, serial (-n 0)", "suite, xdist -n 2"),
         ("verify --random 200 --seed 1, serial", "verify --random 200 --seed 1, process 2"))


if __name__ == "__main__":
    raise SystemExit(main())
