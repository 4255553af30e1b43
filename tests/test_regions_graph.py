"""The graph exploration of critical regions (workbench.analysis.regions) against the full
enumeration of every full-rank active set (workbench.analysis.constrained): the same region
set, degenerate pieces included, on sec. 7.3.1 and on small random problems; the same
result on the process executor; the facet-LP variant crosses a subset of the rows and
finds the same regions."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from studies.cases import THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.analysis import regions as rg
from workbench.app.parallel import map_tasks
from workbench.base.errors import WorkbenchError
from workbench.model import plants
from workbench.model.dualmodel import DualModel


def _enumerated(ctrl, cons, space):
    en = cs.enumerate_active_sets(ctrl, cons)
    sets = cs.one_sided_sets(en)
    regs = cs.realizable_sets(ctrl, cons, [a for a, _ in sets], space=space)
    rho = {a: en.rho[k] for a, k in sets}
    return {tuple(sorted(r.active)): r for r in regs if r.realizable}, rho, regs


@pytest.fixture(scope="module")
def small():
    """Sec. 7.3.1 plant, P = 3, M = 3, du and u bounds (94 regions, two degenerate)."""
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 3, 3, 0.0)
    return ctrl, cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-2.0, 2.0))


def test_thesis_example_graph_equals_enumeration():
    """Sec. 7.3.1 as in the thesis (P = 8, M = 3, du, u, y bounds): 630 realizable sets in
    the reachable space, each with the enumeration's radius and exact spectral radius."""
    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 3, 0.0)
    cons = cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-2.0, 2.0), y=(-1.5, 1.5))
    ex = rg.explore(ctrl, cons, space="reachable")
    ref, rho, regs = _enumerated(ctrl, cons, "reachable")
    assert ex.status == "done"
    assert ex.active_sets() - {()} == set(ref)
    assert len(ref) == 630
    # fewer region LPs than the enumeration's one per signed full-rank set
    assert ex.tested < len(regs)
    for r in ex.regions[1:]:
        a = tuple(sorted(r.active))
        assert r.radius == pytest.approx(ref[a].radius, rel=1e-9, abs=1e-12)
        assert r.rho == pytest.approx(rho[a], rel=1e-12, abs=1e-14)
    assert sorted(d.rows for d in ex.degenerate(cons)) == sorted(
        d.rows for d in cs.degenerate_regions(cons, regs))


def test_small_case_degenerate_pieces_facet_lps_and_executor(small):
    ctrl, cons = small
    ref, _, regs = _enumerated(ctrl, cons, "reachable")
    ex = rg.explore(ctrl, cons)
    assert ex.status == "done" and ex.active_sets() - {()} == set(ref)
    assert len(ex.degenerate(cons)) == 2
    by_lp = rg.explore(ctrl, cons, facets="lp")
    assert by_lp.active_sets() == ex.active_sets()
    assert 0 < by_lp.facets < ex.facets          # facets are a subset of the rows
    par = rg.explore(ctrl, cons, map=partial(map_tasks, executor="process", jobs=2), chunk=16)
    assert [r.active for r in par.regions] == [r.active for r in ex.regions]
    assert [r.radius for r in par.regions] == [r.radius for r in ex.regions]


@pytest.mark.parametrize("seed", [3, 11])
def test_random_problems_graph_equals_enumeration(seed):
    """Random stable second-order plants, P = 5, M = 2, random bounds and lam."""
    rng = np.random.default_rng(seed)
    p1, p2 = rng.uniform(0.5, 6.0, 2)
    g = plants.tf([float(rng.uniform(0.3, 3.0))], [p1 * p2, p1 + p2, 1.0], Ts=1.0)
    model = DualModel.exact(g, 6)
    ctrl = design.unconstrained(model, 5, 2, float(rng.choice([0.0, 0.1])))
    cons = cs.constraint_rows(ctrl, du=(-rng.uniform(0.2, 1.0), rng.uniform(0.2, 1.0)),
                              u=(-rng.uniform(1.0, 3.0), rng.uniform(1.0, 3.0)),
                              y=(-rng.uniform(1.0, 2.0), rng.uniform(1.0, 2.0)))
    for space in ("reachable", "controllable"):
        ref, _, _ = _enumerated(ctrl, cons, space)
        ex = rg.explore(ctrl, cons, space=space)
        assert ex.status == "done"
        assert ex.active_sets() - {()} == set(ref), (seed, space)


def test_budget_and_bad_input(small):
    ctrl, cons = small
    ex = rg.explore(ctrl, cons, max_regions=5)
    assert ex.status == "partial" and ex.unresolved
    assert ex.unresolved[0][2] == "region budget of 5 reached"
    with pytest.raises(WorkbenchError, match="facets"):
        rg.explore(ctrl, cons, facets="all")
    with pytest.raises(WorkbenchError, match="max_regions"):
        rg.explore(ctrl, cons, max_regions=0)


# --------------------------------------------------------------------------- memo
def _small_problem(lam: float = 0.0):
    """examples/compare.toml on P = 3, M = 2 with du and u bounds: (ctrl, the review's QP)."""
    import tomllib
    from pathlib import Path

    from workbench.app.build import build_controller, build_model
    from workbench.app.review.analyses import _review_qp
    from workbench.app.spec import parse

    doc = tomllib.loads((Path(__file__).resolve().parents[1] / "examples"
                         / "compare.toml").read_text())
    doc["controller"].update(P=3, M=2, lam=lam)
    del doc["constraints"]["y"]
    spec = parse(doc, "memo.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    return ctrl, _review_qp(spec, model, ctrl)


def test_problem_summary_memo_is_keyed_by_every_input(monkeypatch):
    """A repeated summary on rebuilt, byte-equal inputs is a copy of the kept one (equal to
    a fresh computation); a changed design or a changed budget constant is computed anew."""
    from workbench.app.compare import strip_private
    from workbench.base.jsonify import as_dict, to_json

    def js(s):   # without the measured runtime (wall-clock, not a result)
        return {k: v for k, v in to_json(strip_private(as_dict(s))).items() if k != "runtime_s"}

    monkeypatch.setattr(rg, "_MEMO", type(rg._MEMO)())
    first = rg.problem_summary(*_small_problem())
    assert first.status == "done" and len(rg._MEMO) == 1
    again = rg.problem_summary(*_small_problem())          # rebuilt from the spec: a hit
    assert len(rg._MEMO) == 1 and again is not first
    assert again.exploration is not first.exploration
    assert js(again) == js(first)
    again.counts["stable"] = -1                             # a caller's edit is its own
    assert rg.problem_summary(*_small_problem()).counts == first.counts
    rg.clear_memo()
    assert js(rg.problem_summary(*_small_problem())) == js(first)   # recomputed: the same
    other = rg.problem_summary(*_small_problem(lam=0.5))
    assert len(rg._MEMO) == 2 and other.status == "done"
    monkeypatch.setattr(rg, "LP_BUDGET", 3)                 # read when called: a new key
    cut = rg.problem_summary(*_small_problem())
    assert cut.status == "partial" and cut.tested == 3 and len(rg._MEMO) == 3
    monkeypatch.setattr(cs, "REGION_RTOL", cs.REGION_RTOL * 2)   # a module constant
    rg.problem_summary(*_small_problem())
    assert len(rg._MEMO) == 4
