"""The text of ``workbench review``: a verdict line, the checklist, a compact summary.

:func:`render_review` prints, in this order,

1. one verdict line: ``FAIL: 2 fail, 1 warn, 9 pass, 3 skipped -- <reason>``, then one
   ``size guard: ...`` line per analysis the size guard skips
   (:func:`workbench.app.review.analyses.size_guard`, decided from the sizes alone);
2. the checklist, one line per check: ``[status] id: detail -> advice`` (the detail cut
   to :data:`DETAIL_CHARS` characters at a clause boundary; the advice in full);
3. a compact summary of the design (plant, model, controller, poles, conditioning,
   observer, simulations), a few lines;

at most :data:`MAX_LINES` lines whatever the size of the design (a design with more
checks than fit is not possible today: there are at most 24 check ids).  With
``verbose`` every field of the review document follows (the former full listing);
``--json`` has all of it as one document.
"""

from __future__ import annotations

from typing import Any

from workbench.base.jsonify import format_value, from_json

__all__ = ["DETAIL_CHARS", "MAX_LINES", "render_review", "render_full", "verdict_line"]

MAX_LINES = 40
"""Lines of the default (non-verbose) text review at most."""

DETAIL_CHARS = 110
"""A check's detail is cut to about this many characters in the default text (full detail:
``--verbose``, ``--json``, review.html)."""

STATUSES = ("fail", "warn", "pass", "skipped")


def _fmt(value: Any) -> str:
    return "none" if value is None else format_value(from_json(value))


def counts(checks: list[dict]) -> dict[str, int]:
    """Number of checks per status (``fail``, ``warn``, ``pass``, ``skipped``)."""
    return {s: sum(1 for c in checks if isinstance(c, dict) and c.get("status") == s)
            for s in STATUSES}


def verdict_line(doc: dict[str, Any]) -> str:
    """``FAIL: 2 fail, 1 warn, 9 pass, 3 skipped -- reason`` (first line of the review)."""
    checks = doc.get("checks") or []
    n = counts(checks)
    overall = doc.get("verdict") or {}
    status = str(overall.get("status") or ("fail" if n["fail"] else "warn" if n["warn"]
                                           else "pass"))
    line = f"{status.upper()}: " + ", ".join(f"{n[s]} {s}" for s in STATUSES)
    if overall.get("reason"):
        line += f" -- {overall['reason']}"
    return line


def short(text: str, limit: int = DETAIL_CHARS) -> str:
    """``text`` cut to at most about ``limit`` characters, at a ``; `` or ``. `` boundary
    when one falls in the second half, else at a space, with ``...`` appended."""
    text = " ".join(str(text).split())
    if len(text) <= limit:
        return text
    head = text[:limit]
    cut = max(head.rfind("; "), head.rfind(". "))
    if cut < limit // 2:
        cut = head.rfind(" ")
    if cut < limit // 2:
        cut = limit
    return head[:cut].rstrip(" ;.,") + " ..."


def check_line(chk: dict) -> str:
    """``[status] id: short detail -> advice`` (one line)."""
    line = f"[{chk.get('status', '?')}] {chk.get('id', '?')}"
    detail = chk.get("detail", "")
    if detail != "":
        line += f": {short(detail if isinstance(detail, str) else _fmt(detail))}"
    if chk.get("advice"):
        line += f" -> {chk['advice']}"
    return line


def _per(value: Any) -> str:
    """A per-output / per-input value as ``8`` or ``[8, 10]``."""
    v = from_json(value)
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return _fmt(v)


def _summary(doc: dict[str, Any]) -> list[str]:
    plant, model = doc.get("plant") or {}, doc.get("model") or {}
    ctrl, an = doc.get("controller") or {}, doc.get("analyses") or {}
    out = []
    if plant:
        line = (f"plant: {plant.get('kind')} {plant.get('ny', 1)} x {plant.get('nu', 1)}, "
                f"Ts = {_fmt(plant.get('Ts'))}")
        if "dcgain" in plant:
            line += f"; DC gain {_per(plant['dcgain'])}"
        if "delay" in plant:
            line += f"; dead time {_per(plant['delay'])}"
        out.append(line)
    if model:
        out.append(f"model: n = {_per(model.get('n'))}, dead-time shift d = "
                   f"{_per(model.get('d'))} samples, nx = {_fmt(model.get('nx'))}, slow = "
                   f"{short(_fmt(model.get('slow')), 40)}")
    if ctrl:
        line = (f"controller: P = {_per(ctrl.get('P'))}, M = {_per(ctrl.get('M'))}, lam = "
                f"{short(_per(ctrl.get('lam')), 40)}")
        out.append(line)
        note = (ctrl.get("horizon") or {}).get("note")
        if note:   # the parser's statement of the P convention (schema._horizon)
            out.append(f"horizon: {short(note, 160)}")
    pol = an.get("poles") or {}
    if "spectral_radius" in pol:
        out.append(f"poles: rho = {_fmt(pol['spectral_radius'])} exact ("
                   f"{_fmt(pol.get('spectral_radius_naive'))} naive eigvals), "
                   f"{pol.get('verdict')}; {len(pol.get('exact') or [])} poles")
    cnd = an.get("conditioning") or {}
    if "cond" in cnd:
        line = f"conditioning: cond(A) = {_fmt(cnd['cond'])}"
        if cnd.get("recommended_M") is not None:
            line += f"; sec. 4.4.1 recommends M = {_per(cnd['recommended_M'])}"
        if cnd.get("lam_for_cond_100") is not None:
            line += f"; lam for cond 100: {_fmt(cnd['lam_for_cond_100'])}"
        out.append(line)
    ob = an.get("observer") or {}
    if ob.get("kind"):
        line = f"observer: {ob['kind']}"
        if ob.get("spectral_radius") is not None:
            line += f", error rho = {_fmt(ob['spectral_radius'])} ({ob.get('verdict')})"
        out.append(line)
    sim = an.get("simulation") or {}
    if sim.get("status") == "skipped":
        out.append(f"simulation: skipped ({short(sim.get('reason', ''), 60)})")
    elif "iae" in sim:
        out.append(f"simulation: {sim.get('steps')} steps, iae {_per(sim['iae'])}, final "
                   f"error {_per(sim.get('final_error'))}")
    cs = an.get("constrained_simulation") or {}
    if "qp" in cs and "lp" in cs:
        out.append(f"constrained loops: MPC-QP iae {_fmt(cs['qp'].get('iae'))}, MPC-LP iae "
                   f"{_fmt(cs['lp'].get('iae'))}")
    cert = ((an.get("constrained") or {}).get("graph") or {}).get("certificate")
    if cert:
        line = f"switched loop: {cert['verdict']}"
        if cert.get("kind") in ("cqlf", "pwq"):
            chk = cert.get("check") or {}
            line += (f" ({cert['kind']}, margin {_fmt(cert.get('margin'))}, check of "
                     f"{chk.get('blocks')} LMI blocks accepted)")
        else:
            line += f" ({short(cert.get('reason', ''), 90)})"
        out.append(line)
    return out


def render_review(doc: dict[str, Any], verbose: bool = False) -> str:
    """The text review of a JSON-ready review document (module docstring).

    Parameters
    ----------
    doc : dict
        The review (already passed through ``jsonify.to_json``).
    verbose : bool
        Append every field of the document (:func:`render_full`).

    Returns
    -------
    str
    """
    if not isinstance(doc, dict):
        return render_full(doc)
    checks = [c for c in doc.get("checks") or [] if isinstance(c, dict)]
    lines = [verdict_line(doc)]
    skips = [g for g in doc.get("size_guard") or []
             if isinstance(g, dict) and g.get("decision") == "skip"]
    if skips:  # stated before the checklist (issue 14 item 7)
        lines += ["size guard: " + g["reason"] + (f" -> {g['advice']}" if g.get("advice") else "")
                  for g in skips]
    lines += ["", "checks:"]
    lines += ["  " + check_line(c) for c in checks]
    summary = _summary(doc)
    if summary:
        lines += ["", "summary:"] + ["  " + s for s in summary]
    if not verbose:
        lines += ["", "(full details: --verbose; every field: --json or --out DIR)"]
        return "\n".join(lines) + "\n"
    return "\n".join(lines) + "\n\n" + render_full(doc)


# --------------------------------------------------------------------------- --verbose
def _leaf(value: Any) -> str:
    return "none" if value is None else format_value(value)


def _lines(doc: Any, indent: int = 0) -> list[str]:
    pad = "  " * indent
    lines: list[str] = []
    if isinstance(doc, dict) and not (set(doc) == {"re", "im"}):
        for key, value in doc.items():
            if key == "checks" and isinstance(value, list):
                lines.append(f"{pad}checks:")
                for chk in value:
                    if isinstance(chk, dict) and "id" in chk:
                        detail = chk.get("detail", "")
                        lines.append(f"{pad}  [{chk.get('status', '?')}] {chk['id']}"
                                     + (f": {_leaf(detail)}" if detail != "" else ""))
                        if chk.get("advice"):
                            lines.append(f"{pad}      -> {chk['advice']}")
                    else:
                        lines.append(f"{pad}  {_leaf(chk)}")
            elif isinstance(value, dict) and not (set(value) == {"re", "im"}):
                lines.append(f"{pad}{key}:")
                lines.extend(_lines(value, indent + 1))
            elif isinstance(value, list) and any(isinstance(v, dict) and set(v) != {"re", "im"}
                                                 for v in value):
                lines.append(f"{pad}{key}:")
                for v in value:
                    sub = _lines(v, indent + 2)
                    if sub:
                        sub[0] = f"{pad}  - " + sub[0].lstrip()
                    lines.extend(sub)
            else:
                lines.append(f"{pad}{key}: {_leaf(value)}")
    else:
        lines.append(f"{pad}{_leaf(doc)}")
    return lines


_ORDER = ("plant", "model", "controller", "analyses", "checks")


def render_full(doc: Any) -> str:
    """Every field of a review document, nested (``workbench review --verbose``)."""
    if not isinstance(doc, dict):
        return "\n".join(_lines(doc)) + "\n"
    ordered = {k: doc[k] for k in _ORDER if k in doc}
    ordered.update({k: v for k, v in doc.items() if k not in ordered})
    return "\n".join(_lines(ordered)) + "\n"
