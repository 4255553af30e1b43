"""Tests of the USL algorithm (workbench.problems.usl, thesis sec. 8.4)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench import design
from workbench.base.errors import WorkbenchError
from workbench.design import fractional as fx
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.problems import usl as U
from workbench.simulation import simulate

TABLE41 = plants.dtf([0.0, 0.0014, 0.0054], [1.0, -1.94, 0.9527])


@pytest.fixture(scope="module")
def model():
    return DualModel.exact(TABLE41, n=20)


@pytest.fixture(scope="module")
def pair(model):
    return design.unconstrained(model, 20, 1), design.unconstrained(model, 20, 3)


@pytest.fixture(scope="module")
def example(pair):
    ctrl = U.usl(*pair, u=5.0, y=3.0)
    sp = np.r_[np.zeros(10), np.full(70, 2.0)]
    return ctrl, sp, simulate(ctrl, TABLE41, 80, setpoint=sp)


def _brute_alpha(st: U.USLStep, ctrl, X, u_prev, Ysp, n=20001):
    """Largest grid alpha in [0, 1] with every predicted constraint met on [0, alpha]."""
    p = ctrl.params(X, u_prev, Ysp)
    b = ctrl.Bp @ p + ctrl.b0
    a = np.linspace(0.0, 1.0, n)
    g = ctrl.G @ (st.dU0[:, None] + (st.dU1 - st.dU0)[:, None] * a[None, :]) - b[:, None]
    ok = np.all(g >= -ctrl.tol, axis=0)
    if not ok[0]:
        return None, bool(ok.any())
    bad = np.flatnonzero(~ok)
    return (a[bad[0] - 1] if bad.size else 1.0), True


def test_compiled_loop_equals_numpy_loop(example):
    ctrl, sp, r = example
    rp = simulate(ctrl, TABLE41, 80, setpoint=sp, method="python")
    assert np.allclose(r.y, rp.y, atol=1e-10)
    assert np.allclose(r.u, rp.u, atol=1e-10)
    assert np.allclose(r.alpha, rp.alpha, atol=1e-10)
    assert np.array_equal(r.status, rp.status)
    assert np.allclose(r.margins, rp.margins, atol=1e-9)


def test_example_constraints_are_met_and_alpha_varies(example):
    ctrl, sp, r = example
    assert r.assumption2_failures.size == 0
    assert np.all(r.margins >= -ctrl.tol)
    assert np.max(np.abs(r.u)) <= 5.0 + 1e-9 and np.max(np.abs(r.y)) <= 3.0
    assert r.alpha.min() < 0.05 and r.alpha.max() == 1.0
    assert {"fast", "limited"} <= set(r.status.tolist())
    # the alpha-controller's move lies between the 0- and 1-controller moves (same state)
    du0, du1 = r.du0, r.du1
    lo = np.minimum(du0, du1) - 1e-12
    hi = np.maximum(du0, du1) + 1e-12
    assert np.all((r.du >= lo) & (r.du <= hi))


def test_alpha_is_the_largest_feasible_on_the_line(example):
    ctrl, sp, r = example
    Ysp = np.repeat(sp[:, None], 20, axis=1)
    u_prev = np.r_[0.0, r.u[:-1, 0]]
    for k in range(0, 80, 3):
        st = ctrl.step(r.X[k], [u_prev[k]], Ysp[k])
        assert st.alpha == pytest.approx(r.alpha[k], abs=1e-10)
        ref, _ = _brute_alpha(st, ctrl, r.X[k], [u_prev[k]], Ysp[k])
        assert st.alpha == pytest.approx(ref, abs=2e-4)


@settings(max_examples=25, deadline=None)
@given(sp=st.floats(0.5, 4.0), umax=st.floats(2.5, 8.0), ymax=st.floats(2.0, 5.0),
       m_fast=st.integers(2, 4), safety=st.sampled_from([1.0, 0.8]))
def test_never_violates_predicted_constraints_when_assumption_2_holds(pair, model, sp, umax,
                                                                      ymax, m_fast, safety):
    slow = pair[0]
    fast = design.unconstrained(model, 20, m_fast)
    ctrl = U.usl(slow, fast, u=umax, y=ymax, du=(-3.0, 3.0), safety=safety)
    r = simulate(ctrl, None, 60, setpoint=sp, method="python")
    ok = np.isin(r.status, ["fast", "limited"])
    assert np.all(r.margins[ok] >= -ctrl.tol)
    fail = ~ok
    assert np.all(r.alpha[fail] == 0.0)
    assert np.all(r.margins0_min[fail] < -ctrl.tol)   # a failure is reported only when true
    assert np.all(r.margins0_min[ok] >= -ctrl.tol)
    assert np.all((r.alpha >= 0) & (r.alpha <= 1))


def test_reports_assumption_2_failure(pair):
    ctrl = U.usl(*pair, y=2.1)            # the slow controller overshoots 2.1 for a step to 2
    r = simulate(ctrl, None, 80, setpoint=2.0, method="python")
    fails = r.assumption2_failures
    assert fails.size > 0
    assert np.all(r.alpha[fails] == 0.0)
    assert {"assumption2-failed", "no-feasible-alpha"} <= set(r.status.tolist())
    Ysp = np.full(20, 2.0)
    u_prev = np.r_[0.0, r.u[:-1, 0]]
    for k in fails[:12]:
        st = ctrl.step(r.X[k], [u_prev[k]], Ysp)
        _, exists = _brute_alpha(st, ctrl, r.X[k], [u_prev[k]], Ysp)
        assert st.status == ("assumption2-failed" if exists else "no-feasible-alpha")
    compiled = simulate(ctrl, None, 80, setpoint=2.0)
    assert np.array_equal(compiled.status, r.status)


def test_without_active_constraints_usl_is_the_fast_controller_and_the_qp(pair):
    slow, fast = pair
    ctrl = U.usl(slow, fast, u=1e4, y=1e4)
    r = simulate(ctrl, TABLE41, 50, setpoint=1.0)
    assert np.all(r.alpha == 1.0) and set(r.status.tolist()) == {"fast"}
    s = simulate(fast, TABLE41, 50, setpoint=1.0)
    assert np.allclose(r.y[:, 0], s.y[:, 0], atol=1e-9)
    qp = simulate(ctrl.problem, TABLE41, 50, setpoint=1.0)
    assert np.allclose(r.y, qp.y, atol=1e-6)
    none = U.usl(slow, fast)              # no bounds at all: no rows, alpha = 1
    assert none.rows.size == 0
    assert np.all(simulate(none, None, 20, setpoint=1.0).alpha == 1.0)


def test_usl_and_qp_share_plant_and_constraints(example):
    ctrl, sp, r = example
    qp = simulate(ctrl.problem, TABLE41, 80, setpoint=sp)
    assert ctrl.problem.spec.M == (3,) and ctrl.problem.spec.P == (20,)
    assert np.max(np.abs(qp.u)) <= 5.0 + 1e-6
    # the QP optimises the same objective the fast controller minimises unconstrained: it
    # cannot do worse than the USL by much on this case, and both track the setpoint
    ise_usl, ise_qp = float(r.ise[0]), float(np.sum((qp.ysp - qp.y) ** 2))
    assert ise_qp <= ise_usl * 1.05
    assert abs(r.y[-1, 0] - 2.0) < 1e-3 and abs(qp.y[-1, 0] - 2.0) < 1e-3


def test_accepts_a_fractional_mpc(pair):
    fr = fx.between(*pair)
    a = U.usl(fr, u=5.0)
    b = U.usl(*pair, u=5.0)
    ra = simulate(a, None, 30, setpoint=2.0)
    rb = simulate(b, None, 30, setpoint=2.0)
    assert np.allclose(ra.y, rb.y)


def test_bad_inputs_name_the_argument(pair, model):
    slow, fast = pair
    with pytest.raises(WorkbenchError, match=r"^fast\b"):
        U.usl(slow)
    with pytest.raises(WorkbenchError, match=r"^slow\b"):
        U.usl("slow", fast)
    with pytest.raises(WorkbenchError, match=r"^u\b"):
        U.usl(slow, fast, u="five")
    with pytest.raises(WorkbenchError, match=r"^y\b"):
        U.usl(slow, fast, y=(1.0, 2.0, 3.0))
    with pytest.raises(WorkbenchError, match=r"^safety\b"):
        U.usl(slow, fast, safety=0.0)
    with pytest.raises(WorkbenchError, match=r"^ctrl1\b"):
        U.usl(slow, design.unconstrained(DualModel.exact(TABLE41, n=10), 10, 2))
    ctrl = U.usl(slow, fast, u=5.0)
    with pytest.raises(WorkbenchError, match=r"^steps\b"):
        simulate(ctrl, None, 0)
    with pytest.raises(WorkbenchError, match=r"^method\b"):
        simulate(ctrl, None, 5, method="fast")
    with pytest.raises(WorkbenchError, match=r"^controller\b"):
        simulate("slow", None, 5)
    with pytest.raises(WorkbenchError, match=r"^setpoint\b"):
        simulate(ctrl, None, 5, setpoint=[np.nan])
