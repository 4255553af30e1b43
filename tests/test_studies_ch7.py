"""The ch. 7 constrained study's graph items (studies/ch7_constrained.py, ``_graph``): the
region counts of the graph exploration beside the enumeration's and the set-equality rule,
on a small case of the sec. 7.3.1 plant (P = 3, M = 3, du and u bounds) so the test stays
fast; the full example runs in the report (tests/test_constrained.py::test_study_runs)."""

from __future__ import annotations

import pytest

from studies import ch7_constrained as mod
from studies.cases import THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.app.report.records import Study
from workbench.base.spectra import verdict
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles

SMALL = dict(n=8, P=3, M=3, lam=0.0)
BOUNDS = dict(du=(-0.5, 0.5), u=(-2.0, 2.0))


def _study(ctrl, cons, en, regs) -> Study:
    st = Study(mod.ID, mod.TITLE, mod.SOURCE)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(mod, "EXAMPLE", SMALL)
        mp.setattr(mod, "BOUNDS", BOUNDS)
        mod._graph(st, ctrl, cons, en, regs, dict(SMALL))
    return st


@pytest.fixture(scope="module")
def case():
    ctrl = design.unconstrained(DualModel.exact(THIRD_ORDER, SMALL["n"]), SMALL["P"],
                                SMALL["M"], SMALL["lam"])
    cons = cs.constraint_rows(ctrl, **BOUNDS)
    en = cs.enumerate_active_sets(ctrl, cons)
    regs = cs.realizable_sets(ctrl, cons, [a for a, _ in cs.one_sided_sets(en)],
                              space="reachable", setpoint=mod.REGION_SETPOINT,
                              box=mod.REGION_BOX)
    return ctrl, cons, en, regs, _study(ctrl, cons, en, regs)


def test_graph_counts_beside_the_enumeration(case):
    ctrl, cons, en, regs, st = case
    where = dict(cs.one_sided_sets(en))
    real = [r for r in regs if r.realizable]
    want = {w: sum(en.verdicts[where[r.active]] == w for r in real)
            for w in ("stable", "marginal", "unstable")}
    # the unconstrained set, by the exact poles of the unconstrained loop (ch. 4 route)
    want[verdict(closed_loop_poles(ctrl.model, ctrl.K).spectral_radius)] += 1
    assert st.item("ch7.graph.sets").computed == len(real) + 1
    for w, n in want.items():
        assert st.item(f"ch7.graph.{w}").status == "new"
        assert st.item(f"ch7.graph.{w}").computed == n
        assert st.item(f"ch7.graph.{w}").note.startswith(f"enumeration: {n} ")
    assert st.item("ch7.graph.degenerate").computed == len(cs.degenerate_regions(cons, regs))
    tab = next(t for t in st.tables if t.name == "table7_graph")
    assert tab.rows[:3] == [[w, n, n] for w, n in want.items()]


def test_same_region_set_rule_passes_and_can_fail(case):
    ctrl, cons, en, regs, st = case
    assert st.item("ch7.graph.same_as_enumeration").status == "qualitative-pass"
    # one realizable set hidden from the enumeration's side: the rule must fail
    k = next(i for i, r in enumerate(regs) if r.realizable)
    bad = _study(ctrl, cons, en, regs[:k] + regs[k + 1:])
    it = bad.item("ch7.graph.same_as_enumeration")
    assert it.status == "qualitative-fail"
    assert "only in the graph: 1, only enumerated: 0" in it.note


def test_switched_loop_statement_is_shown(case):
    it = case[4].item("ch7.graph.switched_loop")
    assert it.status == "new"
    assert isinstance(it.computed, str)
    assert it.computed.startswith(("certified", "not certified"))
