"""Compare two ``workbench verify --json`` outputs: verdicts and evidence must be identical.

A performance change to the claim checks must not change any verdict or any number.
Record the JSON before and after the change and compare::

    workbench verify --random 200 --seed 1 --json > before.json   # old code
    workbench verify --random 200 --seed 1 --json > after.json    # new code
    .venv/bin/python benchmarks/compare_verify.py before.json after.json

Floats are compared exactly unless ``--rtol`` is given (then ``|a - b| <= rtol *
max(|a|, |b|)``).  Keys that only time the run (``runtime``, ``seconds``, ``elapsed``)
are ignored.  Exit 0 when identical, 1 with the first differences printed otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

IGNORED = frozenset({"runtime", "runtime_s", "seconds", "elapsed", "wall"})


def diff(a: Any, b: Any, path: str, rtol: float, out: list[str]) -> None:
    """Append to ``out`` one line per difference between ``a`` and ``b`` below ``path``."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in IGNORED:
                continue
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'after' if k not in a else 'before'}")
                continue
            diff(a[k], b[k], f"{path}.{k}", rtol, out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} != {len(b)}")
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            diff(x, y, f"{path}[{i}]", rtol, out)
    elif (isinstance(a, float) and isinstance(b, (int, float))
          and not isinstance(b, bool) and rtol > 0):
        if not (a == b or (math.isfinite(a) and math.isfinite(b)
                           and abs(a - b) <= rtol * max(abs(a), abs(b)))):
            out.append(f"{path}: {a!r} != {b!r}")
    elif a != b or type(a) is not type(b):
        out.append(f"{path}: {a!r} != {b!r}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--rtol", type=float, default=0.0)
    args = p.parse_args(argv)
    with open(args.before, encoding="utf-8") as fa, open(args.after, encoding="utf-8") as fb:
        a, b = json.load(fa), json.load(fb)
    out: list[str] = []
    ca = {c["id"]: c for c in a["claims"]}
    cb = {c["id"]: c for c in b["claims"]}
    if list(ca) != list(cb):
        out.append(f"claim ids differ: {list(ca)} != {list(cb)}")
    for cid in ca:
        if cid in cb:
            if ca[cid].get("verdict") != cb[cid].get("verdict"):
                out.append(f"{cid}: verdict {ca[cid].get('verdict')} != {cb[cid].get('verdict')}")
            diff(ca[cid], cb[cid], cid, args.rtol, out)
    for line in out[:40]:
        print(line)
    verdicts = ", ".join(f"{cid} {c.get('verdict')}" for cid, c in ca.items())
    print(f"{len(ca)} claims ({verdicts}): "
          + ("identical" if not out else f"{len(out)} differences"))
    return 0 if not out else 1


if __name__ == "__main__":
    sys.exit(main())
