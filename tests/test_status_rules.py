"""The one status rule, item roles, verdict/evidence consistency (issue 17).

Fails when a status is assigned against a value the thesis does not print (a number
instead of the printed text), when a qualitative comparison of two computed values
has no tolerance, or when a claim's verdict and its evidence disagree.
"""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studies.claims import framework as claims
from studies.claims.framework import ClaimResult
from workbench.app.report.records import (
    CLOSE_REL,
    REASON_MEANINGS,
    REASONS,
    ROLES,
    STATUS_RULE,
    VERDICT_MEANINGS,
    VERDICTS,
    Study,
    classify,
    exceeds,
    parse_printed,
)
from workbench.app.report.render import render_claims_text, render_markdown
from workbench.base.errors import WorkbenchError

STUDIES = Path(__file__).resolve().parents[1] / "studies"


# ---------------------------------------------------------------------------- status rule


@pytest.mark.parametrize("thesis, computed, pole, status", [
    ("0.6430", 0.643063, True, "close"),      # rounds to 0.6431: not the printed digits
    ("0.643", 0.643063, True, "match"),
    ("0.9638", 0.96380, True, "match"),
    ("0.9638", 0.96105, False, "close"),      # 0.29 % in a ...
    ("0.9638", 0.96105, True, "differs"),     # ... but 7.6 % in 1 - a
    ("0.9638", 0.96293, True, "differs"),     # 2.4 % in 1 - a
    ("1.4292", 1.42696, True, "close"),       # 0.5 % of the distance 0.43 to the circle
    ("0.2277", 0.2290, True, "close"),        # far from the circle: the plain 1 % rule
    ("inf", math.inf, False, "match"),
])
def test_the_status_rule(thesis, computed, pole, status):
    assert classify(parse_printed(thesis), computed, pole=pole) == status


@settings(max_examples=200, deadline=None)
@given(t=st.floats(-3, 3, allow_nan=False).filter(lambda x: abs(x) > 1e-3),
       rel=st.floats(-0.05, 0.05, allow_nan=False), decimals=st.integers(1, 5))
def test_the_pole_rule_only_tightens_close(t, rel, decimals):
    printed = parse_printed(f"{t:.{decimals}f}")
    c = float(printed.value) * (1 + rel)
    plain, pole = classify(printed, c), classify(printed, c, pole=True)
    if plain == "match":
        assert pole == "match"                 # agreement to the printed digits is a match
    if pole == "close":
        assert plain == "close"
        t0 = float(printed.value)
        assert abs(c - t0) <= CLOSE_REL * abs(1 - abs(t0)) * (1 + 1e-12)


@pytest.mark.parametrize("placeholder", [0.0, 0, 1.0, np.float64(0.5), 0.5 + 1j])
def test_a_number_that_is_not_the_printed_text_is_refused(placeholder):
    s = Study("ch0.x", "t", "s")
    with pytest.raises(WorkbenchError, match="as printed"):
        s.compare("ch0.x.rms", placeholder, 0.0031)
    with pytest.raises(WorkbenchError, match="as printed"):
        s.compare_artifact("ch0.x.pole", placeholder, 0.1, 0.1)
    assert s.compare("ch0.x.ok", "0.0031", 0.0031).status == "match"


def _calls(attr: str):
    for path in sorted(STUDIES.glob("*.py")):
        tree = ast.parse(path.read_text())
        for fn in [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)]:
            for node in ast.walk(fn):
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                        and node.func.attr == attr):
                    yield path.name, fn, node


def _arg(node: ast.Call, pos: int, name: str):
    if len(node.args) > pos:
        return node.args[pos]
    return next((k.value for k in node.keywords if k.arg == name), None)


def test_no_study_compares_against_a_number_literal():
    bad = []
    for fname, _fn, node in [*_calls("compare"), *_calls("compare_artifact")]:
        t = _arg(node, 1, "thesis")
        if isinstance(t, ast.UnaryOp):
            t = t.operand
        if isinstance(t, ast.Constant) and isinstance(t.value, int | float | complex):
            bad.append(f"{fname}:{node.lineno}")
    assert not bad, f"compare against a number, not the printed text: {bad}"


# a comparison of two computed values must carry a tolerance (records.exceeds / trend /
# strictly_*); these compare integers (settling samples, delay margins), exactly
_EXACT_INTEGER_COMPARISONS = {
    ("ch3_dmekf.py", "a['k']['x9'] < a['k']['h9']"),     # settling sample indices
    ("ch8_usl.py", "ts['usl'] < ts['slow']"),           # settling sample indices
    ("ch8_fractional.py", "dm[1] >= dm[2]"),            # integer delay margins
}
_LIMIT = re.compile(r"(tol|TOL|lim|LIM|^[A-Z][A-Z0-9_]*$|MAX|MIN|BAND|PUBLISHED)")


def _limit_like(n: ast.AST) -> bool:
    """A constant, a named limit (upper case, *tol*, *lim*) or an expression with a number."""
    if isinstance(n, ast.Constant) or (isinstance(n, ast.UnaryOp)
                                       and isinstance(n.operand, ast.Constant)):
        return True
    names = [x.id for x in ast.walk(n) if isinstance(x, ast.Name)]
    names += [x.attr for x in ast.walk(n) if isinstance(x, ast.Attribute)]
    if isinstance(n, ast.BinOp) and any(
            isinstance(x, ast.Constant) and isinstance(x.value, int | float)
            and not isinstance(x.value, bool) for x in ast.walk(n)):
        return True
    return any(_LIMIT.search(s) for s in names)


def _expand(expr: ast.AST, fn: ast.FunctionDef, lineno: int, depth: int = 0) -> list[ast.AST]:
    """``expr`` and the right-hand sides of the local names it uses (a few levels)."""
    out = [expr]
    if depth > 3:
        return out
    for nm in [x for x in ast.walk(expr) if isinstance(x, ast.Name)]:
        asg = [a for a in ast.walk(fn) if isinstance(a, ast.Assign) and a.lineno < lineno
               and any(isinstance(t, ast.Name) and t.id == nm.id for t in a.targets)]
        if asg:
            a = max(asg, key=lambda a: a.lineno)
            out += _expand(a.value, fn, a.lineno, depth + 1)
    return out


def test_qualitative_comparisons_of_computed_values_have_a_tolerance():
    bad = []
    for fname, fn, node in _calls("qualitative"):
        passed = _arg(node, 1, "passed")
        for e in _expand(passed, fn, node.lineno):
            for c in [c for c in ast.walk(e) if isinstance(c, ast.Compare)]:
                ops = [c.left, *c.comparators]
                for op, left, right in zip(c.ops, ops[:-1], ops[1:], strict=True):
                    if (isinstance(op, ast.Lt | ast.Gt | ast.LtE | ast.GtE)
                            and not _limit_like(left) and not _limit_like(right)):
                        text = ast.unparse(ast.Compare(left, [op], [right]))
                        if (fname, text) not in _EXACT_INTEGER_COMPARISONS:
                            bad.append(f"{fname}:{c.lineno}: {text}")
    assert not bad, ("qualitative comparison of two computed values without a tolerance "
                     f"(use records.exceeds / trend): {bad}")


def test_exceeds_is_a_tie_aware_comparison():
    assert exceeds(1.0 + 1e-6, 1.0) and not exceeds(1.0, 1.0)
    assert not exceeds(1.0 + 1e-12, 1.0)     # round-off is a tie, not an increase
    assert not exceeds(0.9, 1.0)


# ---------------------------------------------------------------------------- roles


def test_the_headline_counts_each_printed_number_once():
    s = Study("ch0.y", "t", "s")
    s.compare("ch0.y.cell", "4", 4)
    s.compare("ch0.y.cell.strict", "4", 3, role="reading", if_differs="unspecified-in-thesis")
    s.compare("ch0.y.lam0.5.cell", "4", 4, role="expanded")
    assert s.counts()["match"] == 1 and s.counts()["differs"] == 0
    assert s.counts("reading")["differs"] == 1 and s.counts("expanded")["match"] == 1
    assert sum(s.counts("all").values()) == 3
    assert "role" not in s.items[0].to_dict() and s.items[1].to_dict()["role"] == "reading"
    with pytest.raises(WorkbenchError, match="role"):
        s.compare("ch0.y.bad", "1", 1, role="grid")
    md = render_markdown([s])
    assert "3 items" not in md and "1 items (each printed number once)" in md
    assert "1 second readings" in md and "1 expanded-grid items" in md
    assert STATUS_RULE in md
    assert set(ROLES) == {"printed", "reading", "expanded"}


def test_every_reason_and_verdict_has_a_meaning():
    assert set(REASON_MEANINGS) == set(REASONS)
    assert set(VERDICT_MEANINGS) == set(VERDICTS) and "vacuous" in VERDICTS
    assert claims.VERDICTS == VERDICTS


# ---------------------------------------------------------------------------- verdicts


@pytest.mark.parametrize("res, match", [
    (ClaimResult("fails", "s", {}), "counterexample"),
    (ClaimResult("holds-with-correction", "s", {}), "correction"),
    (ClaimResult("holds", "s", {"counterexample": {}}), "cannot carry"),
    (ClaimResult("vacuous", "s", {"counterexample": {}, "vacuity": {"cases": 1,
                                                                    "informative": 0}}),
     "cannot carry"),
    (ClaimResult("vacuous", "s", {}), "vacuity"),
    (ClaimResult("vacuous", "s", {"vacuity": {"cases": 3, "informative": 1}}), "informative"),
    (ClaimResult("vacuous", "s", {"vacuity": {"cases": 0, "informative": 0}}), "informative"),
    (ClaimResult("holds", "s", {"vacuity": {"cases": 3, "informative": 0}}), "vacuous"),
])
def test_a_verdict_its_evidence_contradicts_is_rejected(res, match):
    with pytest.raises(ValueError, match=match):
        claims._validate(res)


def test_consistent_verdicts_pass_and_the_table_leads_with_the_meaning():
    ok = [ClaimResult("vacuous", "s", {"vacuity": {"cases": 3, "informative": 0}}),
          ClaimResult("holds", "s", {"vacuity": {"cases": 3, "informative": 2}}),
          ClaimResult("holds-with-correction", "s", {"correction": "c", "counterexample": {}})]
    for r in ok:
        claims._validate(r)
    text = render_claims_text([dict(r.to_dict(), id=f"lemma0.{i}") for i, r in enumerate(ok)])
    assert text.startswith("verdicts: vacuous = " + VERDICT_MEANINGS["vacuous"])
    assert VERDICT_MEANINGS["holds"] in text
