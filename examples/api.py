"""Review and compare a PLANT.toml from Python (the format: docs/PLANT.md).

Run:   python examples/api.py [PLANT.toml]      (default: examples/PLANT.toml)

``load_spec`` is the one validation path: ``workbench review`` and ``workbench
compare`` read the file with it too, so a bad file raises the same one-line
``WorkbenchError`` here as the commands print (exit code 2).
"""

from __future__ import annotations

import sys
from pathlib import Path

from workbench.app.compare import compare
from workbench.app.review import review_spec
from workbench.app.spec import load_spec
from workbench.base.errors import WorkbenchError

HERE = Path(__file__).resolve().parent


def main(path: str | Path = HERE / "PLANT.toml") -> int:
    try:
        spec = load_spec(path)
    except WorkbenchError as exc:
        print(f"bad input: {exc}", file=sys.stderr)
        return 2
    print(spec.horizon["note"])                # what P predicts
    doc = review_spec(spec)
    verdict = doc["verdict"]
    print(f"review: {verdict['status']} ({verdict['reason']})")
    for check in doc["checks"]:
        print(f"  [{check['status']}] {check['id']}")
    result = compare(spec)                       # MPC-QP vs MPC-LP on the same spec
    print(f"compare: {result['summary']['tracking']['detail']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:2]))
