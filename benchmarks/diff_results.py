"""Compare two ``results.json`` files: every status, role and verdict that changed.

Usage::

    python benchmarks/diff_results.py OLD/results.json NEW/results.json

Prints the headline counts of both (all items, and each printed number once: items
whose ``role`` is ``printed``, the default), then one line per item whose status or
role changed (with the new note's reason), items added or removed, and every claim
whose verdict changed (with the new summary).
"""

from __future__ import annotations

import collections
import json
import sys
from pathlib import Path

STATUSES = ("match", "close", "differs", "qualitative-pass", "qualitative-fail", "new")


def _items(doc: dict) -> dict[str, dict]:
    return {it["id"]: it for st in doc["studies"] for it in st["items"]}


def _counts(items: dict[str, dict], printed_only: bool) -> dict[str, int]:
    c = collections.Counter(it["status"] for it in items.values()
                            if not printed_only or it.get("role", "printed") == "printed")
    return {s: c.get(s, 0) for s in STATUSES}


def _fmt_counts(c: dict[str, int]) -> str:
    return f"{sum(c.values())} items: " + ", ".join(f"{v} {s}" for s, v in c.items())


def _why(item: dict) -> str:
    """The reason prefix of a ``differs`` note."""
    return str(item.get("note", "")).split(":", 1)[0]


def _reason(note: str) -> str:
    return " ".join(str(note).split())[:160]


def diff(old: dict, new: dict) -> list[str]:
    """The report lines (see the module docstring)."""
    a, b = _items(old), _items(new)
    out = ["headline (all items)", f"  old: {_fmt_counts(_counts(a, False))}",
           f"  new: {_fmt_counts(_counts(b, False))}",
           "headline (each printed number once: role 'printed')",
           f"  old: {_fmt_counts(_counts(a, True))}", f"  new: {_fmt_counts(_counts(b, True))}",
           "", "status changes"]
    both = sorted(set(a) & set(b))
    roles: collections.Counter = collections.Counter()
    reasons = []
    for k in both:
        sa, sb = a[k]["status"], b[k]["status"]
        ra, rb = a[k].get("role", "printed"), b[k].get("role", "printed")
        role = f" [role {ra} -> {rb}]" if ra != rb else ""
        if sa != sb:
            out.append(f"  {k}: {sa} -> {sb}{role} | {_reason(b[k]['note'])}")
        elif ra != rb:
            roles[(k.split(".")[0] + "." + k.split(".")[1], ra, rb, sb)] += 1
        if sa == sb == "differs" and _why(a[k]) != _why(b[k]):
            reasons.append(f"  {k}: {_why(a[k])} -> {_why(b[k])} | {_reason(b[k]['note'])}")
    out += ["", "reason changes (differs both times)", *reasons]
    out += ["", "role changes without a status change (count: artifact, role, status)"]
    out += [f"  {n} x {g}: {ra} -> {rb} ({st})" for (g, ra, rb, st), n in sorted(roles.items())]
    gone = sorted(set(a) - set(b))
    added = sorted(set(b) - set(a))
    out += ["", f"removed items ({len(gone)})"] + [f"  {k} ({a[k]['status']})" for k in gone]
    out += ["", f"added items ({len(added)})"] + [
        f"  {k}: {b[k]['status']}{' [' + b[k]['role'] + ']' if 'role' in b[k] else ''} | "
        f"{_reason(b[k]['note'])}" for k in added]
    ca = {c["id"]: c for c in old.get("claims", [])}
    cb = {c["id"]: c for c in new.get("claims", [])}
    out += ["", "claim verdicts"]
    for k in sorted(set(ca) | set(cb)):
        va = ca[k]["verdict"] if k in ca else "(absent)"
        vb = cb[k]["verdict"] if k in cb else "(absent)"
        if va != vb:
            out.append(f"  {k}: {va} -> {vb} | {_reason(cb.get(k, {}).get('summary', ''))}")
    vc = collections.Counter(c["verdict"] for c in cb.values())
    va_ = collections.Counter(c["verdict"] for c in ca.values())
    out.append(f"  old: {dict(va_)}; new: {dict(vc)}")
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__)
        return 2
    old, new = (json.loads(Path(p).read_text()) for p in argv)
    print("\n".join(diff(old, new)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
