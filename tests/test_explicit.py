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
    na = emp.basis.shape[1]
    hits = 0
    for _ in range(300):
        a = rng.uniform(-2.0, 2.0, na)
        p = emp.basis @ a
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
    seen = {emp.locate(emp.basis @ rng.uniform(-2.0, 2.0, na)) for _ in range(200)}
    assert len(seen) > 20


def test_regions_json_roundtrip(law, tmp_path):
    emp, qp, _ = law
    path = emp.save(tmp_path)
    assert path.name == "regions.json"
    back = ExplicitMPC.load(tmp_path)
    assert back.actives == emp.actives and back.verdicts == emp.verdicts
    rng = np.random.default_rng(1)
    for _ in range(50):
        p = emp.basis @ rng.uniform(-2.0, 2.0, emp.basis.shape[1])
        a, b = emp.moves(p), back.moves(p)
        assert (a is None) == (b is None)
        if a is not None:
            assert np.array_equal(a, b)
    X, u, y = np.zeros(qp.nx), 0.0, 1.0
    assert back.first_move(X, u, y) == pytest.approx(emp.first_move(X, u, y), abs=0)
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


# ------------------------------------------------------------------ controller protocol
DAQP_PRIMAL_TOL = 1e-6
"""DAQP's default primal feasibility tolerance (CasADi passes no ``primal_tol``): the online
QP may call a row inactive that is violated by up to this much, so its move can differ from
the exact active-set (KKT) law by that order; the explicit law is the KKT law to rounding."""


@pytest.fixture(scope="module")
def third_order():
    """Sec. 7.3.1's plant 1 / (15 s^3 + 23 s^2 + 9 s + 1), P = 8, M = 1, du and u bounds."""
    import workbench as wb

    plant = wb.tf([1.0], [15.0, 23.0, 9.0, 1.0], Ts=1.0)
    model = wb.DualModel.exact(plant, 8)
    spec = wb.MPCSpec(P=8, M=1, lam=0.0, du_min=-0.5, du_max=0.5, u_min=-2.0, u_max=2.0)
    qp = wb.MPCQP(model, spec)
    ctrl = wb.unconstrained(model, P=8, M=1, lam=0.0)
    rows = cs.constraint_set(qp)
    with np.errstate(all="ignore"):
        ex = rg.explore(ctrl, rows.cons, absent=rows.absent)
    return wb, model, qp, ctrl, ExplicitMPC.from_exploration(ctrl, rows.cons, ex)


def test_explicit_law_is_a_controller_and_simulates_as_the_online_qp(third_order):
    wb, model, qp, ctrl, emp = third_order
    assert isinstance(emp, wb.Controller) and emp.P == (8,) and emp.symbol is None
    sp = [1.0] * 20 + [-1.5] * 20 + [3.0] * 20          # the last step saturates u <= 2
    a = wb.simulate(emp, None, 60, setpoint=sp, method="python")
    b = wb.simulate(qp, None, 60, setpoint=sp, method="python")
    assert (a.status == "inside").all() and (b.status == "optimal").all()
    tol = 10 * DAQP_PRIMAL_TOL * (1.0 + np.abs(b.u).max())
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=tol)
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=tol * (1.0 + np.abs(b.y).max()))
    assert np.abs(a.du).max() == pytest.approx(0.5, abs=tol)      # the du bound is met
    assert a.u.max() == pytest.approx(2.0, abs=tol)               # and the u bound
    assert len(set(a.records["region"][:, 0].astype(int))) >= 3   # several laws ran


def test_explicit_law_with_a_move_bound_is_the_saturated_unconstrained_move(third_order):
    """Textbook: with M = 1 the QP is one-dimensional, so with only a bound on du its
    minimiser is the unconstrained minimiser (eq. 4.3) clipped to the interval."""
    wb, model, _, ctrl, _ = third_order
    qp = wb.MPCQP(model, wb.MPCSpec(P=8, M=1, lam=0.0, du_min=-0.2, du_max=0.2))
    rows = cs.constraint_set(qp)
    with np.errstate(all="ignore"):
        emp = ExplicitMPC.from_exploration(ctrl, rows.cons,
                                           rg.explore(ctrl, rows.cons, absent=rows.absent))
    assert emp.n_regions == 3
    res = wb.simulate(emp, None, 40, setpoint=1.0, method="python")
    for k in range(40):
        u_prev = res.u[k - 1] if k else np.zeros(1)
        free = ctrl.move(res.X[k], u_prev, np.ones(8)).du
        assert res.du[k] == pytest.approx(np.clip(free, -0.2, 0.2), abs=1e-12)
    assert (res.du[:3, 0] == pytest.approx(0.2)) and abs(res.y[-1, 0] - 1.0) < 1e-3


def test_explicit_law_outside_the_regions_holds_the_input(third_order):
    _, model, _, _, emp = third_order
    far = emp.basis @ np.full(emp.basis.shape[1], 1e3)   # far outside the explored box
    X, up, Y = far[:model.nx], far[model.nx:model.nx + 1], far[model.nx + 1:]
    mv = emp.move(X, up, Y)
    assert mv.du.tolist() == [0.0] and emp.statuses[int(mv.extra[0])] == "outside"
    assert mv.extra[1] == -1.0
    with pytest.raises(WorkbenchError, match="method"):
        emp.move(X, up, Y, lib=object())


def test_loaded_law_needs_a_matching_model(third_order, tmp_path):
    import workbench as wb

    _, model, _, _, emp = third_order
    emp.save(tmp_path)
    assert ExplicitMPC.load(tmp_path, model=model).model is model
    assert ExplicitMPC.load(tmp_path).model is None
    other = wb.DualModel.exact(wb.tf([1.0], [5.0, 1.0], Ts=1.0), 4)
    with pytest.raises(WorkbenchError, match="model: the law was explored on nx"):
        ExplicitMPC.load(tmp_path, model=other)
