"""Units do not change the constrained-stability analysis (issue 19 item 2).

The same loop written in other units -- outputs times ``10^ky``, inputs times ``10^ku``:
the plant's gain times ``10^(ky - ku)``, y bounds and setpoints times ``10^ky``, du and u
bounds times ``10^ku``, lam times ``10^(2 (ky - ku))`` -- has the same closed loops and
the same critical regions (mapped by the units).  The reference is the loop in its base
units: a property, not a stored number.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from workbench import design
from workbench.analysis import constrained as cs
from workbench.analysis import regions as rg
from workbench.app.build import build_controller, build_model, build_mpc_spec, build_problems
from workbench.app.spec import parse
from workbench.base.jsonify import as_dict
from workbench.model import plants
from workbench.model.dualmodel import DualModel

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "compare.toml"


def _analysis(ky: int, ku: int, P: int, lam: float = 0.0, space: str = "controllable"):
    cy, cu = 10.0 ** ky, 10.0 ** ku
    g = plants.tf([cy / cu], [15.0, 23.0, 9.0, 1.0], Ts=1.0)       # sec. 7.3.1 plant
    model = DualModel.exact(g, 8)
    ctrl = design.unconstrained(model, P, 3, lam * (cy / cu) ** 2)
    cons = cs.constraint_rows(ctrl, du=(-0.5 * cu, 0.5 * cu), u=(-2.0 * cu, 2.0 * cu),
                              y=(-1.5 * cy, 1.5 * cy))
    en = cs.enumerate_active_sets(ctrl, cons)
    sets = cs.one_sided_sets(en)
    regs = cs.realizable_sets(ctrl, cons, [a for a, _ in sets], space=space)
    return {
        "structures": en.equations,
        "verdicts": en.verdicts,
        "counts": en.counts(one_sided=True),
        "realizable": sorted((a, en.verdicts[k]) for (a, k), r in zip(sets, regs, strict=True)
                             if r.realizable),
        "degenerate": sorted((d.rows, d.rank, d.pieces)
                             for d in cs.degenerate_regions(cons, regs)),
    }


_BASE: dict = {}


@settings(max_examples=6, deadline=None, derandomize=True, database=None)
@given(ky=st.integers(-6, 6), ku=st.integers(-6, 6), lam=st.sampled_from([0.0, 0.3]))
@example(ky=4, ku=0, lam=0.0)
@example(ky=6, ku=0, lam=0.0)
@example(ky=-6, ku=0, lam=0.0)
@example(ky=0, ku=-6, lam=0.3)
def test_rescaled_units_give_identical_structures_regions_and_verdicts(ky, ku, lam):
    """P = 3 (582 one-sided structures, two degenerate regions): every structure's
    verdict, every realizable set and every degenerate region are unit-free."""
    if lam not in _BASE:
        _BASE[lam] = _analysis(0, 0, 3, lam)
    assert _analysis(ky, ku, 3, lam) == _BASE[lam]


def test_base_case_is_not_vacuous():
    """The compared quantities are not empty: marginal and unstable structures, realizable
    sets of each verdict and the two degenerate regions are there to be compared."""
    base = _analysis(0, 0, 3)
    assert base["counts"]["marginal"] > 0 and base["counts"]["unstable"] > 0
    assert {v for _, v in base["realizable"]} == {"stable", "marginal", "unstable"}
    assert len(base["degenerate"]) == 2


def _compare_toml(gain: float) -> dict:
    data = tomllib.loads(EXAMPLE.read_text())
    data["plant"]["num"] = [gain * v for v in data["plant"]["num"]]
    data["constraints"]["y"] = [gain * v for v in data["constraints"]["y"]]
    spec = parse(data, "compare.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, _ = build_problems(spec, model, build_mpc_spec(spec, ctrl))
    return as_dict(cs.constrained_analysis(ctrl, qp, lp_budget=rg.LP_BUDGET))


def test_compare_toml_times_1e4_and_1e6_equals_the_base_scale():
    """examples/compare.toml with the gain (and the y bounds) times 1e4 and 1e6: the issue's
    2494 / 0 / 438 and "all 2932 stable, none realizable" are gone; counts, worst set,
    realizable counts and degenerate regions equal the base scale's, and the parameter box
    scales with the units."""
    base = _compare_toml(1.0)
    assert base["counts_one_sided"] == {"stable": 2008, "marginal": 462, "unstable": 462}
    for gain in (1e4, 1e6):
        out = _compare_toml(gain)
        for key in ("counts", "counts_one_sided", "counts_x_only", "full_rank_one_sided",
                    "verdict"):
            assert out[key] == base[key], (gain, key)
        assert out["worst"]["equations"] == base["worst"]["equations"]
        assert abs(out["worst"]["rho"] - base["worst"]["rho"]) <= 1e-9 * base["worst"]["rho"]
        ro, rb = out["realizable"], base["realizable"]
        for key in ("status", "checked", "realizable", "counts", "regions"):
            assert ro[key] == rb[key], (gain, key)
        assert [d["rows"] for d in ro["degenerate"]] == [d["rows"] for d in rb["degenerate"]]
        assert ro["units"]["y"] == pytest.approx([gain * v for v in rb["units"]["y"]], rel=1e-15)
        assert ro["units"]["u"] == rb["units"]["u"]
