"""The explicit law (workbench.analysis.explicit) against the online QP of the workbench
(MPCQP, DAQP) at random feasible parameter points of sec. 7.3.1, and its regions.json."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.analysis import constrained as cs
from workbench.analysis import regions as rg
from workbench.analysis.explicit import ExplicitMPC
from workbench.app import build
from workbench.app.build import build_controller, build_model
from workbench.app.spec import load_toml, parse
from workbench.base.errors import WorkbenchError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "compare.toml"


@pytest.fixture(scope="module")
def law():
    spec = parse(load_toml(EXAMPLE), str(EXAMPLE))
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    qp, _ = build.build_problems(spec, model, build.build_mpc_spec(spec, ctrl))
    rows = cs.constraint_set(qp)
    ex = rg.explore(ctrl, rows.cons, absent=rows.absent)
    return ExplicitMPC.from_exploration(ctrl, rows.cons, ex), qp, ex


def test_explicit_move_equals_the_online_qp_at_random_feasible_points(law):
    emp, qp, ex = law
    assert emp.n_regions == len(ex.regions) == 631
    rng = np.random.default_rng(0)
    na = emp.P.shape[1]
    hits = 0
    for _ in range(300):
        a = rng.uniform(-2.0, 2.0, na)
        p = emp.P @ a
        sol = qp.solve_p(np.r_[p, np.zeros(qp.nD)])
        dU = emp.moves(p)
        if sol.status != "optimal":
            continue
        assert dU is not None, a                     # every feasible point is in a region
        scale = 1.0 + np.abs(sol.dU).max()
        assert np.abs(dU - sol.dU).max() <= 1e-8 * scale
        hits += 1
    assert hits >= 100
    # regions of every kind were visited, not only the unconstrained one
    seen = {emp.locate(emp.P @ rng.uniform(-2.0, 2.0, na)) for _ in range(200)}
    assert len(seen) > 20


def test_regions_json_roundtrip(law, tmp_path):
    emp, qp, _ = law
    path = emp.save(tmp_path)
    assert path.name == "regions.json"
    back = ExplicitMPC.load(tmp_path)
    assert back.actives == emp.actives and back.verdicts == emp.verdicts
    rng = np.random.default_rng(1)
    for _ in range(50):
        p = emp.P @ rng.uniform(-2.0, 2.0, emp.P.shape[1])
        a, b = emp.moves(p), back.moves(p)
        assert (a is None) == (b is None)
        if a is not None:
            assert np.array_equal(a, b)
    X, u, y = np.zeros(qp.nx), 0.0, 1.0
    assert back.move(X, u, y) == pytest.approx(emp.move(X, u, y), abs=0)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "regions.json").write_text('{"format": "other"}')
    with pytest.raises(WorkbenchError, match="format"):
        ExplicitMPC.load(tmp_path / "bad")


def test_cli_regions_writes_a_loadable_law(tmp_path, capsys):
    from workbench.app.cli import main

    toml = EXAMPLE.read_text().replace("P = 8", "P = 3").replace("y = [-1.5, 1.5]\n", "")
    plant = tmp_path / "p3.toml"
    plant.write_text(toml)
    assert main(["regions", str(plant), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("done: 89 regions (95 active sets")
    back = ExplicitMPC.load(tmp_path / "out")
    assert back.n_regions == 95 and back.meta["space"] == "reachable"
    free = tmp_path / "free.toml"                                  # no [constraints]
    free.write_text(toml.split("[constraints]")[0] + "[simulation]\nsteps = 10\n")
    assert main(["regions", str(free), "--out", str(tmp_path / "wb")]) != 0
    assert "[constraints]" in capsys.readouterr().err
