"""Checks of the review that ``workbench compare`` also makes (the constrained graph).

Moved from :mod:`workbench.app.review.analyses` (issue 15), so that compare imports checks,
not the review.
"""

from __future__ import annotations

import math

from workbench.analysis.certificate import VERDICTS as CERT_VERDICTS
from workbench.analysis.regions import switched_loop


def format_number(x: float | None) -> str:
    """A number in a check's detail: 4 significant digits (complex as a+bj; None: none)."""
    if x is None:
        return "none"
    if isinstance(x, complex):
        sign = "-" if x.imag < 0 else "+"
        return f"{x.real:.4g}{sign}{abs(x.imag):.4g}j"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}"


_g = format_number


def format_rows(rows: list) -> str:
    """A set of constraint-row labels as ``{a, b}``."""
    return "{" + ", ".join(rows) + "}"


def constrained_extras(r: dict, degenerate: str) -> str:
    """The degenerate-region, partial and worst-set clauses of a ``constrained_stability``
    detail (enumeration ``r`` or region graph)."""
    out = ""
    if r.get("degenerate"):
        out += (f"; {len(r['degenerate'])} {degenerate} (dependent tight rows, one set per "
                "LICQ basis)")
    if r["status"] == "partial":
        out += f"; partial: {r['reason']}"
    worst = r.get("worst")
    if worst:
        out += f"; worst {format_rows(worst['rows'])} rho = {_g(worst['rho'])}"
    return out


def constrained_found(cid: str, head: str, n: dict) -> dict | None:
    """The ``warn`` of ``constrained_stability`` when an unstable or marginal active set was
    found (by the enumeration or the region graph); ``None`` when none was."""
    if n["unstable"]:
        return {"id": cid, "status": "warn",
                "detail": head + ". If the loop can dwell in such a set it diverges: check the "
                                 "visited sets with 'workbench compare', raise lam, shorten P "
                                 "or relax the output bounds"}
    if n["marginal"]:
        return {"id": cid, "status": "warn",
                "detail": head + ". Marginal sets (a pole on |z| = 1, e.g. a move held at its "
                                 "bound ramping the input) do not decay while active; the loop "
                                 "recovers only once it leaves them (see 'workbench compare')"}
    return None


def check_constrained_graph(g: dict) -> dict:
    """``constrained_stability`` from the graph exploration of the critical regions."""
    cid = "constrained_stability"
    n = g["counts"]
    where = f"{g['space']} parameter space, {g['setpoint']} setpoint, box {_g(g['box'])}"
    head = (f"{g['regions']} critical regions ({g['sets']} active sets, the unconstrained one "
            f"included) explored as a graph ({where}): {n['stable']} stable, {n['marginal']} "
            f"marginal, {n['unstable']} unstable active sets")
    head += constrained_extras(g, "degenerate regions")
    head += f"; switched loop: {switched_loop(g.get('certificate'))}"
    cert = g.get("certificate")
    if cert:
        head += certificate_clause(cert)
        if cert["verdict"] == CERT_VERDICTS[0]:
            # a certified loop is reported, but does not pass the
            # check: the certificate's outcome is not yet invariant under a change of units
            # (tests/test_review_units_mimo.py)
            head += (" (the certificate is reported, it does not set this check's status: "
                     "its outcome can change with the units of the channels)")
        if cert["verdict"] == CERT_VERDICTS[2]:
            return {"id": cid, "status": "warn",
                    "detail": head + ". The constrained loop can diverge by switching "
                                     "between its regions (analyses.constrained.graph."
                                     "certificate.trajectory)"}
    found = constrained_found(cid, head, n)
    if found is not None:
        return found
    if g["status"] == "partial":
        # Every region found so far is stable, but not every region was reached: nothing
        # is decided (a `skipped` check, with the advice of SKIPPED_ADVICE).
        return {"id": cid, "status": "skipped",
                "detail": "not decided: " + head + "; not all regions explored"}
    return {"id": cid, "status": "pass", "detail": head}


def certificate_clause(cert: dict) -> str:
    """The certificate's clause of a ``constrained_stability`` detail: kind, margin, the
    independent check, and the reason when nothing is certified."""
    r = cert.get("setpoint")
    at = f" at setpoint {format_rows([_g(v) for v in r])}" if r else ""
    if cert["verdict"] == CERT_VERDICTS[0]:
        chk = cert.get("check") or {}
        return (f" ({cert['kind']} Lyapunov function{at}, margin {_g(cert.get('margin'))}, "
                f"independent eigenvalue check of {chk.get('blocks')} LMI blocks: largest "
                f"decrease eigenvalue {_g(chk.get('max_eig_decrease'))})")
    return f" (certificate{at}: {cert.get('reason', 'no reason given')})"
