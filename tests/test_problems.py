"""Tests of workbench.problems: constrained MPC-QP / MPC-LP (thesis ch. 7).

Case of sec. 7.3.1: 1/((s+1)(3s+1)(5s+1)), Ts = 1, n = 8, P = 8, M = 3, lam = 0,
exact dual model; bounds |du| <= 0.5, |u| <= 2, |y| <= 1.5.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studies.cases import THIRD_ORDER
from workbench.base.errors import WorkbenchError
from workbench.design import unconstrained
from workbench.loop.plant import Mismatch
from workbench.model.dualmodel import DualModel
from workbench.problems import (
    MPCLP,
    MPCQP,
    CvxProblem,
    MPCSpec,
    map_solver_status,
)
from workbench.simulation import simulate

BOUNDS = dict(du_min=-0.5, du_max=0.5, u_min=-2.0, u_max=2.0, y_min=-1.5, y_max=1.5)
SETPOINT = [1.0] * 15 + [-1.4] * 15 + [1.45] * 15


@pytest.fixture(scope="module")
def model():
    return DualModel.exact(THIRD_ORDER, 8)


@pytest.fixture(scope="module")
def qp(model):
    return MPCQP(model, MPCSpec(P=8, M=3, **BOUNDS))


@pytest.fixture(scope="module")
def lp(model):
    return MPCLP(model, MPCSpec(P=8, M=3, **BOUNDS))


def _points(model, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (0.6 * rng.normal(size=model.nx), rng.uniform(-1.8, 1.8), rng.uniform(-1.5, 1.5))


def test_layout_of_eq_7_2(qp):
    # 3 du + 3 u + 8 y two-sided bounds = 28 one-sided rows of G
    assert qp.G.shape == (28, 3)
    assert qp.plugin == "daqp"
    p = qp.params(np.arange(9.0) / 10, 0.3, 1.0)
    H, f, G, b = (np.array(v) for v in qp.dense(p))
    np.testing.assert_allclose(H, qp.H)
    np.testing.assert_allclose(f.ravel(), qp.f(p))
    np.testing.assert_allclose(G, qp.G)
    np.testing.assert_allclose(b.ravel(), qp.b(p))
    # last block of b is -H_y + Phi_p X (eq. 7.2 misprints the sign)
    np.testing.assert_allclose(qp.b(p)[-8:], -1.5 + qp.Phi_p @ p[:9])


@pytest.mark.parametrize(
    "kw", [dict(lam=0.0), dict(lam=0.3, gamma_y=[1, 1, 2, 2, 3, 3, 4, 4])]
)
def test_unconstrained_first_move_equals_K_mpc(model, kw):
    ctrl = unconstrained(model, 8, 3, kw["lam"], gamma_y=kw.get("gamma_y", 1.0))
    loose = dict(du_min=-1e3, du_max=1e3, y_min=-1e3, y_max=1e3)
    for bounds in ({}, loose):
        q = MPCQP(model, MPCSpec(P=8, M=3, **kw, **bounds))
        rng = np.random.default_rng(3)
        for _ in range(5):
            X = rng.normal(size=model.nx)
            Ysp = rng.normal(size=8)
            sol = q.solve(X, 0.0, Ysp)
            assert sol.status == "optimal"
            np.testing.assert_allclose(sol.du, ctrl.move(X, None, Ysp).du, rtol=0, atol=1e-8)


def test_qpoases_agrees_with_daqp(model, qp):
    q2 = MPCQP(model, MPCSpec(P=8, M=3, **BOUNDS), plugin="qpoases")
    assert q2.plugin == "qpoases"
    for X, up, ysp in _points(model, 5, 7):
        np.testing.assert_allclose(q2.solve(X, up, ysp).dU, qp.solve(X, up, ysp).dU, atol=1e-8)


def test_qp_matches_cvxpy_clarabel(model, qp):
    cv = CvxProblem(qp)
    n_active = 0
    for X, up, ysp in _points(model, 10, 1):
        a, b = qp.solve(X, up, ysp), cv.solve(X, up, ysp)
        assert a.status == b.status  # a random X may predict outputs out of reach
        if a.status != "optimal":
            continue
        np.testing.assert_allclose(a.dU, b.dU, atol=1e-6)
        assert abs(a.objective - b.objective) < 1e-6 * (1 + abs(a.objective))
        n_active += bool(a.active().size)
        assert np.all(a.margins >= -1e-7)
    assert n_active >= 4  # the cases really are constrained


def test_lp_matches_cvxpy_clarabel(model, lp):
    assert lp.plugin == "highs"
    cv = CvxProblem(lp)
    n_opt = 0
    for X, up, ysp in _points(model, 10, 2):
        a, b = lp.solve(X, up, ysp), cv.solve(X, up, ysp)
        assert a.status == b.status
        if a.status != "optimal":
            continue
        n_opt += 1
        assert abs(a.objective - b.objective) < 1e-6 * (1 + abs(a.objective))
        np.testing.assert_allclose(a.dU, b.dU, atol=1e-6)
        assert np.all(a.margins >= -1e-7)
    assert n_opt >= 5


@pytest.mark.parametrize("cls", [MPCQP, MPCLP])
def test_infeasible_bounds_give_a_status(model, cls):
    spec = MPCSpec(P=8, M=3, du_min=-0.01, du_max=0.01, y_min=0.9, y_max=1.1)
    prob = cls(model, spec)
    for sol in (prob.solve(np.zeros(model.nx), 0.0, 1.0),
                CvxProblem(prob).solve(np.zeros(model.nx), 0.0, 1.0)):
        assert sol.status == "infeasible"
        assert np.all(np.isfinite(sol.du)) and np.all(sol.du == 0.0)
    assert prob.solve(np.zeros(model.nx), 0.0, 1.0).solver_status in ("infeasible", "failed")
    res = simulate(prob, None, 5, setpoint=1.0)
    assert list(res.status) == ["infeasible"] * 5
    assert np.all(np.isfinite(res.y)) and np.all(res.u == 0.0)


@pytest.mark.parametrize("cls", [MPCQP, MPCLP])
def test_soft_output_constraints_give_softened_solution(model, cls):
    spec = MPCSpec(P=8, M=3, du_min=-0.01, du_max=0.01, y_min=0.9, y_max=1.1, soft_y=100.0)
    prob = cls(model, spec)
    a = prob.solve(np.zeros(model.nx), 0.0, 1.0)
    b = CvxProblem(prob).solve(np.zeros(model.nx), 0.0, 1.0)
    assert a.status == b.status == "softened"
    np.testing.assert_allclose(a.du, [0.01], atol=1e-8)
    np.testing.assert_allclose(a.objective, b.objective, rtol=1e-6)


def test_map_solver_status():
    assert map_solver_status({"success": True, "return_status": "x"}) == "optimal"
    assert map_solver_status({"success": False, "return_status": "Infeasible"}) == "infeasible"
    assert map_solver_status({"success": False, "return_status": "-1"}) == "infeasible"
    assert map_solver_status({"success": False, "return_status": "max iter"}) == "failed"


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(y_min=2.0, y_max=1.0), "y_min"),
        (dict(du_min=[-1, -1, -1], du_max=[1, -2, 1]), "du_min"),
        (dict(du_max=[1.0, 2.0]), "du_max"),
        (dict(u_min=float("nan")), "u_min"),
        (dict(u_max="high"), "u_max"),
        (dict(y_max=-np.inf), "y_max"),
        (dict(soft_y=-1.0), "soft_y"),
        (dict(soft_y_sq=1.0), "soft_y_sq"),
        (dict(gamma_s=1.0), "gamma_s"),
        (dict(lam=-1.0), "lam"),
        (dict(psi=[1.0, 2.0]), "psi"),
        (dict(M=9), "M"),
        (dict(P=0), "P"),
    ],
)
def test_bounds_validation_names_the_field(model, kw, field):
    args = dict(P=8, M=3) | kw
    with pytest.raises(WorkbenchError, match=rf"^{field}:"):
        MPCSpec(**args).resolve(model)


@pytest.mark.parametrize("which", ["qp", "lp"])
def test_compiled_loop_equals_python_loop(request, which):
    prob = request.getfixturevalue(which)
    a = simulate(prob, None, len(SETPOINT), setpoint=SETPOINT)
    b = simulate(prob, None, len(SETPOINT), setpoint=SETPOINT, method="python")
    for name in ("y", "u", "du", "X"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-8)
    assert np.array_equal(a.status, b.status) and set(a.status) == {"optimal"}
    assert np.array_equal(np.isinf(a.margins), np.isinf(b.margins))
    fin = np.isfinite(a.margins)
    np.testing.assert_allclose(a.margins[fin], b.margins[fin], atol=1e-8)
    # the constraints hold along the loop (exact plant: y(k) is a past prediction)
    assert np.all(np.abs(a.du) <= 0.5 + 1e-9) and np.all(np.abs(a.u) <= 2 + 1e-9)
    assert np.all(np.abs(a.y) <= 1.5 + 1e-7)
    assert sum(bool(s) for s in a.active_sets()) > 5
    assert a.active().shape == (len(SETPOINT), 28)


def test_gamma_s_first_move_equals_K_mpc():
    model = DualModel.exact(THIRD_ORDER, 8, steady_state=True)
    ctrl = unconstrained(model, 8, 3, 0.1, gamma_s=2.0)
    q = MPCQP(model, MPCSpec(P=8, M=3, lam=0.1, gamma_s=2.0))
    rng = np.random.default_rng(5)
    for _ in range(3):
        X, Ysp = rng.normal(size=model.nx), rng.normal(size=8)
        sol = q.solve(X, 0.0, Ysp)
        np.testing.assert_allclose(sol.du, ctrl.move(X, None, Ysp).du, atol=1e-8)


# ---------------------------------------------------------------- mismatch, observers
_MISMATCH = [
    dict(),
    dict(mismatch=Mismatch(gain=0.3)),
    dict(mismatch=Mismatch(delay=2)),
    dict(plant=THIRD_ORDER, mismatch=Mismatch(-0.2, 1)),
    dict(observer="none", mismatch=Mismatch(0.2)),
]


@pytest.mark.parametrize("kw", _MISMATCH, ids=lambda kw: ",".join(kw) or "nominal")
@pytest.mark.parametrize("method", ["compiled", "python"])
def test_unbounded_loop_equals_unconstrained_simulation(model, kw, method):
    """Without bounds the QP is K_mpc: the loop must reproduce simulate() exactly,
    whatever the plant mismatch and the observer (one timing, two implementations)."""
    kw = dict(kw)
    plant = kw.pop("plant", None)
    ctrl = unconstrained(model, 8, 3, 0.1)
    q = MPCQP(model, MPCSpec(P=8, M=3, lam=0.1))
    sp, w = [1.0] * 20 + [0.5] * 20, [0.0] * 10 + [0.2] * 30
    a = simulate(ctrl, plant, 40, setpoint=sp, disturbance=w, method="python", **kw)
    b = simulate(q, plant, 40, setpoint=sp, disturbance=w, method=method, **kw)
    for name in ("y", "u", "du", "X"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=1e-9)
    assert b.timing == ("amortized" if method == "compiled" else "per-step")
    assert b.solve_time_s.shape == (40,) and np.all(b.solve_time_s > 0)


def test_observer_gain_and_delayed_model_match_simulation():
    from workbench.estimation.observers import observer_gain
    from workbench.model import plants
    m = DualModel.exact(THIRD_ORDER, 8)
    L = observer_gain(m, "deadbeat")
    ctrl = unconstrained(m, 8, 3, 0.1)
    q = MPCQP(m, MPCSpec(P=8, M=3, lam=0.1))
    a = simulate(ctrl, THIRD_ORDER, 30, mismatch=Mismatch(0.1), observer=L)
    b = simulate(q, THIRD_ORDER, 30, mismatch=Mismatch(0.1), observer=L)
    np.testing.assert_allclose(b.y, a.y, atol=1e-9)
    # a model with a known dead time (eq. 2.15, d = 2) against the fractional-delay plant
    P2 = plants.tf([1.0], [5.0, 1.0], delay=2.5, Ts=1.0)
    m2 = DualModel.from_plant(P2, 10, delay="auto")
    assert m2.d == (2,)
    c2 = unconstrained(m2, 10, 2, 0.1)
    q2 = MPCQP(m2, MPCSpec(P=10, M=2, lam=0.1))
    for plant, mm in ((None, Mismatch()), (P2, Mismatch(0.2))):
        a = simulate(c2, plant, 30, mismatch=mm, method="python")
        for method in ("compiled", "python"):
            b = simulate(q2, plant, 30, method=method, mismatch=mm)
            np.testing.assert_allclose(b.u, a.u, atol=1e-9)


def test_mimo_plant_loop_matches_simulation():
    from studies.cases import WOOD_BERRY

    m = DualModel.from_plant(WOOD_BERRY, 12, delay="auto")
    ctrl = unconstrained(m, 12, 2, 0.5)
    q = MPCQP(m, MPCSpec(P=12, M=2, lam=0.5))
    sp = np.array([[1.0, 0.0]] * 25)
    a = simulate(ctrl, WOOD_BERRY, 25, mismatch=Mismatch(0.1), setpoint=sp)
    b = simulate(q, WOOD_BERRY, 25, mismatch=Mismatch(0.1), setpoint=sp)
    np.testing.assert_allclose(b.y, a.y, atol=1e-8)


def test_mismatch_can_violate_output_bounds_but_predictions_respect_them(model):
    """Hard bounds hold on the predictions; a +60 % gain error makes the true output overshoot."""
    q = MPCQP(model, MPCSpec(P=8, M=3, **BOUNDS))
    nom = simulate(q, None, 40, setpoint=1.45)
    bad = simulate(q, None, 40, mismatch=Mismatch(0.6), setpoint=1.45)
    assert np.max(nom.y) <= 1.5 + 1e-7
    assert np.max(bad.y) > 1.5


def test_preview_uses_future_setpoints(model):
    q = MPCQP(model, MPCSpec(P=8, M=3, lam=0.1))
    sp = [0.0] * 10 + [1.0] * 20
    a = simulate(q, None, 30, setpoint=sp)
    b = simulate(q, None, 30, setpoint=sp, preview=True)
    assert np.all(a.u[:10] == 0) and np.any(b.u[:10] != 0)   # preview moves before the step


@pytest.mark.parametrize("kw, field", [
    (dict(observer="kalman"), "observer"),
    (dict(observer=np.ones(3)), "observer"),
    (dict(mismatch=0.3), "mismatch"),
    (dict(plant=THIRD_ORDER, x0=np.ones(10)), "x0"),
    (dict(u0=[1.0, 2.0]), "u0"),
])
def test_loop_arguments_are_validated(qp, kw, field):
    kw = dict(kw)
    plant = kw.pop("plant", None)
    with pytest.raises(WorkbenchError, match=rf"^{field}:"):
        simulate(qp, plant, 5, **kw)


def test_measured_disturbance_profile_is_dmc_feedforward():
    """dD = [dd(k), 0, ..] in the problem is the conventional feedforward of sec. 5.3:
    the loop equals FeedforwardMPC(K_FF = [1, 0, ..]) on the same true plants."""
    from workbench.estimation import feedforward as ff
    from workbench.model import plants

    m = DualModel.exact(THIRD_ORDER, 8)
    Dp = plants.tf([0.5], [4.0, 1.0], Ts=1.0)
    dm = ff.with_disturbances(m, measured=Dp)
    ctrl = unconstrained(dm.model, 8, 3, 0.1)
    q = MPCQP(dm.model, MPCSpec(P=8, M=3, lam=0.1))
    assert (q.nd, q.nD, q.npar) == (1, 8, m.nx + 1 + 8 + 8)
    dseq = [0.0] * 5 + [1.0] * 25
    a = simulate(ff.FeedforwardMPC(ctrl, dm, ff.conventional(8)), THIRD_ORDER, 30,
                 setpoint=0.0, measured=dseq, disturbance_plant=Dp, method="python")
    for method in ("compiled", "python"):
        b = simulate(q, THIRD_ORDER, 30, setpoint=0.0, measured=dseq, disturbance_plant=Dp,
                     method=method)
        np.testing.assert_allclose(b.y, a.y, atol=1e-12)
    # knowing the disturbance ahead (preview) rejects it better than reacting to it
    late = simulate(q, None, 30, setpoint=0.0, measured=dseq, preview=True)
    now = simulate(q, None, 30, setpoint=0.0, measured=dseq)
    assert np.sum(np.abs(late.y)) < np.sum(np.abs(now.y))
    # the dense data carry the disturbance columns: b depends on dD through B of eq. 5.2
    p0 = q.params(np.zeros(m.nx), 0.0, np.zeros(8))
    p1 = q.params(np.zeros(m.nx), 0.0, np.zeros(8), dD=[1.0])
    np.testing.assert_allclose((q.f(p1) - q.f(p0))[:3], 2 * (q.A.T @ q.Bd[:, 0]), atol=1e-12)


def test_measured_disturbance_errors(qp):
    with pytest.raises(WorkbenchError, match="^measured:"):
        simulate(qp, None, 5, measured=1.0)
    with pytest.raises(WorkbenchError, match="^dD:"):
        qp.params(np.zeros(qp.nx), 0.0, 1.0, dD=[1.0])


# --------------------------------------------------------------- units (issue 19, item 3)
def _scaled_loop(kin: int, kout: int):
    """The sec. 7.3.1 loop with the input in units 10^kin and the output in units 10^kout.

    Plant gain times 10^(kout - kin); du / u bounds times 10^kin, y bounds and the
    setpoints times 10^kout; lam = 0.2 times gain^2 (the same loop, other units).
    """
    from workbench.model import plants

    gi, go = 10.0 ** kin, 10.0 ** kout
    plant = plants.tf([go / gi], [15.0, 23.0, 9.0, 1.0], Ts=1.0)
    m = DualModel.exact(plant, 8)
    spec = MPCSpec(P=8, M=3, lam=0.2 * (go / gi) ** 2,
                   du_min=-0.5 * gi, du_max=0.5 * gi, u_min=-2.0 * gi, u_max=2.0 * gi,
                   y_min=-1.5 * go, y_max=1.5 * go)
    out = {}
    for cls in (MPCQP, MPCLP):
        pb = cls(m, spec)
        res = simulate(pb, None, len(SETPOINT), setpoint=[go * s for s in SETPOINT])
        out[pb.kind] = (pb, res)
    return out


def _relative_violation(x, lo, hi):
    """Worst excess of ``x`` over ``[lo, hi]`` divided by the bound's magnitude (reference)."""
    return float(np.max(np.maximum(np.maximum(lo - x, x - hi), 0.0)) / max(abs(lo), abs(hi)))


@pytest.fixture(scope="module")
def base_loop():
    return _scaled_loop(0, 0)


@settings(max_examples=8, deadline=None)
@given(kin=st.integers(-6, 6), kout=st.integers(-6, 6))
def test_units_do_not_change_the_constrained_loop(base_loop, kin, kout):
    """Issue 19 item 3: the same loop in other units has the same statuses, plugin, IAE
    (relative 1e-6 in scaled units) and relative bound violations, for QP and LP."""
    gi, go = 10.0 ** kin, 10.0 ** kout
    loop = _scaled_loop(kin, kout)
    for kind in ("qp", "lp"):
        pb0, r0 = base_loop[kind]
        pb, r = loop[kind]
        assert pb.plugin == pb0.plugin, pb.plugin_reason
        assert list(r.status) == list(r0.status)
        assert set(r.status) <= {"optimal"}
        np.testing.assert_allclose(r.iae / go, r0.iae, rtol=1e-6)
        np.testing.assert_allclose(r.du / gi, r0.du, rtol=0, atol=1e-7)
        for x, x0, b in ((r.du / gi, r0.du, 0.5), (r.u / gi, r0.u, 2.0), (r.y / go, r0.y, 1.5)):
            v, v0 = _relative_violation(x, -b, b), _relative_violation(x0, -b, b)
            assert v <= 1e-9 and v0 <= 1e-9
        # the normalised problem the back-end sees is the same (to rounding)
        np.testing.assert_allclose(pb.Hs, pb0.Hs, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(pb.As, pb0.As, rtol=1e-9, atol=1e-12)


def test_tiny_rate_bound_is_respected_and_qp_plugin_reported():
    """The reported cases of issue 19: gain 1e6 with du in 1e-6 units (daqp used to apply
    twice the rate bound) and gain 1e-6 (used to switch silently to qpOASES)."""
    for kin, kout in ((-6, 0), (6, 0), (0, -3)):
        loop = _scaled_loop(kin, kout)
        pb, r = loop["qp"]
        assert pb.plugin == "daqp" and "positive definite" in pb.plugin_reason
        gi = 10.0 ** kin
        assert np.max(np.abs(r.du)) <= 0.5 * gi * (1 + 1e-9)
        assert set(r.status) == {"optimal"}


def test_active_rows_relative_to_the_row_scale():
    """The rows active along the loop (margin <= 1e-7 of the row's channel scale) are the same
    in any units (on examples/compare.toml's loop an absolute 1e-7 counted 30 active
    row-steps instead of 27 with the input in 1e-6 and the output in 1e3 units)."""
    base = _scaled_loop(0, 0)["qp"]
    pb0, r0 = base
    act0 = r0.margins <= 1e-7 * pb0.row_scale[None, :]
    for kin, kout in ((-6, 3), (6, 0)):
        pb, r = _scaled_loop(kin, kout)["qp"]
        np.testing.assert_allclose(pb.row_scale / pb0.row_scale,
                                   np.r_[[10.0 ** kin] * (4 * pb.nM), [10.0 ** kout] * (2 * pb.nP)])
        assert np.array_equal(r.margins <= 1e-7 * pb.row_scale[None, :], act0)
