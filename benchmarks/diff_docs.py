"""Record and compare the review / compare documents of ``examples/*.toml``.

A change of the application layer that must not change results (issue 15: the review
registry, the build step) is gated by recording the documents before and after::

    python benchmarks/diff_docs.py record /tmp/before      # old code
    python benchmarks/diff_docs.py record /tmp/after       # new code
    python benchmarks/diff_docs.py diff /tmp/before /tmp/after
    python benchmarks/diff_docs.py diff --ignore-key-order /tmp/before /tmp/after

``record`` runs, for every ``examples/*.toml`` that ``workbench review`` accepts,
``review --json``, ``review`` (text) and ``review --verbose``, and ``compare --json`` /
``compare`` for every example that ``compare`` accepts.  ``diff`` compares the JSON
exactly (floats bit for bit) and the text line by line, with the fields that only time
the run left out (:data:`TIMING`: wall / CPU seconds of a solver call or a stage; they
differ from run to run) -- nothing else.  The order of an object's keys is compared too
(a ``key order differs`` line) unless ``--ignore-key-order`` is given: JSON objects are
unordered, so a change that only reorders keys (a report dict turned into a dataclass whose
fields follow one order on every path) passes with it, while values, key sets and list
order are still compared exactly.  A text document (the verbose review prints the document
in its key order) then passes when it has the same lines in another order -- a weaker test
than the JSON's, which is why the JSON is recorded too.  Exit 0 when identical, 1 with the
differences printed otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

TIMING = frozenset({"runtime_s", "enumeration_runtime_s", "cpu_s", "compiled_wall_s",
                    "compiled_per_step_s", "solve_p_s", "solve_p_mean", "solve_time",
                    "solve_time_s", "solve_time_mean_s"})
"""JSON keys whose (non-string) values are timings, dropped before the comparison."""

_TEXT_TIMING = re.compile(r"^\s*(?:" + "|".join(sorted(TIMING)) + r")\s*:"
                          r"|solve time per step|runtime")
"""Text lines that show a timing (their numbers are masked)."""

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def strip_timing(doc: Any) -> Any:
    """``doc`` without the :data:`TIMING` keys (string values, i.e. definitions, kept)."""
    if isinstance(doc, dict):
        return {k: strip_timing(v) for k, v in doc.items()
                if not (k in TIMING and not isinstance(v, str))}
    if isinstance(doc, list):
        return [strip_timing(v) for v in doc]
    return doc


def _mask(line: str) -> str:
    """A timing line with its numbers as ``#`` and its column padding as one space."""
    return re.sub(r"\s+", " ", _NUMBER.sub("#", line)).rstrip()


def mask_text(text: str) -> list[str]:
    """Lines of a text document with the timings masked (numbers ``#``, padding one space).

    A line ``solve_time:`` of the verbose output opens a block of timings: every line
    indented deeper than it is masked too.
    """
    out: list[str] = []
    block: int | None = None
    for line in text.splitlines():
        indent = len(line) - len(line.lstrip())
        if block is not None and line.strip() and indent > block:
            out.append(_mask(line))
            continue
        block = None
        if _TEXT_TIMING.search(line):
            if line.rstrip().endswith(":"):
                block = indent
            line = _mask(line)
        out.append(line)
    return out


def diff_json(a: Any, b: Any, path: str, out: list[str], *,
              ignore_key_order: bool = False) -> None:
    """Append one line per difference between ``a`` and ``b`` (exact, types included).

    ``ignore_key_order``: two objects with the same keys in another order are not a
    difference (their values still are compared).
    """
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b) and set(a) == set(b) and not ignore_key_order:
            out.append(f"{path}: key order differs")
        for k in list(a) + [k for k in b if k not in a]:
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'after' if k not in a else 'before'}")
            else:
                diff_json(a[k], b[k], f"{path}.{k}", out, ignore_key_order=ignore_key_order)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} != {len(b)}")
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            diff_json(x, y, f"{path}[{i}]", out, ignore_key_order=ignore_key_order)
    elif type(a) is not type(b) or (a != b and not (a != a and b != b)):   # nan == nan
        out.append(f"{path}: {a!r} != {b!r}")


def _run(args: list[str]) -> tuple[int, str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    p = subprocess.run([sys.executable, "-m", "workbench", *args], cwd=ROOT, env=env,
                       capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def record(out: Path) -> int:
    """Write every document of ``examples/*.toml`` to ``out``; print what was accepted."""
    out.mkdir(parents=True, exist_ok=True)
    for toml in sorted((ROOT / "examples").glob("*.toml")):
        rel = str(toml.relative_to(ROOT))
        for cmd in ("review", "compare"):
            for flag, ext in (("--json", "json"), (None, "txt"), ("--verbose", "verbose.txt")):
                if cmd == "compare" and flag == "--verbose":
                    continue
                rc, so, se = _run([cmd, rel] + ([flag] if flag else []))
                name = f"{cmd}_{toml.stem}.{ext}"
                if rc not in (0, 1):      # 1: a document with a failing verdict
                    print(f"{cmd} {rel}: exit {rc}, not recorded: {se.strip()[-200:]}")
                    break
                (out / name).write_text(so, encoding="utf-8")
                (out / f"{name}.rc").write_text(f"{rc}\n", encoding="utf-8")
                print(f"{cmd} {rel} {flag or '(text)'}: exit {rc}")
    return 0


def diff(before: Path, after: Path, *, ignore_key_order: bool = False) -> int:
    """Compare two directories written by :func:`record` (``ignore_key_order``: see
    :func:`diff_json`)."""
    names = sorted({p.name for p in before.iterdir()} | {p.name for p in after.iterdir()})
    bad = 0
    for name in names:
        a, b = before / name, after / name
        if not a.exists() or not b.exists():
            print(f"{name}: only in {'before' if a.exists() else 'after'}")
            bad += 1
            continue
        ta, tb = a.read_text(encoding="utf-8"), b.read_text(encoding="utf-8")
        if name.endswith(".json"):
            lines: list[str] = []
            diff_json(strip_timing(json.loads(ta)), strip_timing(json.loads(tb)), "", lines,
                      ignore_key_order=ignore_key_order)
        else:
            la, lb = mask_text(ta), mask_text(tb)
            lines = [f"line {i + 1}: {x!r} != {y!r}"
                     for i, (x, y) in enumerate(zip(la, lb, strict=False)) if x != y]
            if len(la) != len(lb):
                lines.append(f"{len(la)} != {len(lb)} lines")
            if lines and ignore_key_order and sorted(la) == sorted(lb):
                print(f"{name}: same lines in another order (key order ignored)")
                continue
        print(f"{name}: {'identical' if not lines else f'{len(lines)} differences'}")
        for line in lines[:20]:
            print("   ", line)
        bad += bool(lines)
    print(f"{len(names)} files, {bad} differ")
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="write the documents of examples/*.toml to DIR")
    r.add_argument("dir", type=Path)
    d = sub.add_parser("diff", help="compare two recorded directories")
    d.add_argument("before", type=Path)
    d.add_argument("after", type=Path)
    d.add_argument("--ignore-key-order", action="store_true",
                   help="objects with the same keys in another order are equal (JSON objects "
                        "are unordered); values, key sets and list order are still compared")
    args = p.parse_args(argv)
    if args.cmd == "record":
        return record(args.dir)
    return diff(args.before, args.after, ignore_key_order=args.ignore_key_order)


if __name__ == "__main__":
    sys.exit(main())
