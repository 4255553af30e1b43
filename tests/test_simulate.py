"""The one closed-loop simulator (workbench.simulation.simulate) and the controller protocol.

Every controller kind is checked against a textbook loop written here from the formulas
(exact ZOH first-order plant, DMC bias update, the law of the kind), its compiled CasADi
loop against its numpy twin, and the meaning of ``Mismatch(gain, delay)`` across kinds.
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studies.cases import WOOD_BERRY
from workbench import WorkbenchError, design
from workbench.base.signals import sequence
from workbench.design.controller import Controller, Move
from workbench.design.fractional import FractionalMPC, fractional
from workbench.design.tuning import TunedAlpha, gain_step
from workbench.estimation import feedforward as ff
from workbench.loop.plant import Mismatch
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.problems import MPCLP, MPCQP, CvxProblem, MPCSpec
from workbench.problems.usl import usl
from workbench.simulation import SimulationResult, simulate

TS = 0.3
G = plants.tf([1.0], [1.0, 1.0], Ts=TS)
A_P, B_P = math.exp(-TS), 1.0 - math.exp(-TS)     # exact ZOH of 1/(s+1)
SP = [0.0, 1.0, 1.0, 1.0, -0.5]                    # held from k = 4 on


def _ctrl(M: int = 1, lam: float = 0.0, slow="exact", n: int = 8, P: int = 8):
    return design.unconstrained(DualModel.from_plant(G, n, slow=slow), P, M, lam)


@pytest.fixture(scope="module")
def model():
    return DualModel.from_plant(G, 8, slow="exact")


def textbook(law, model, steps, setpoint=SP, gain=0.0, delay=0, dist=0.0, observer="dmc"):
    """The loop from the formulas: x+ = a x + b (1 + dk_k) u(k - delay), y = x + w;
    DMC: X = X_m + 1 (y - H X_m); u = u_prev + du; X_m+ = Phi X_m + theta du."""
    ysp = sequence(setpoint, steps, 1, "s")[:, 0]
    w = sequence(dist, steps, 1, "w")[:, 0]
    dk = np.broadcast_to(np.asarray(gain, dtype=float), (steps,))
    x, Xm, up = 0.0, np.zeros(model.nx), 0.0
    past = [0.0] * delay
    ys, us = [], []
    for k in range(steps):
        y = x + w[k]
        d = y - (model.H @ Xm)[0]
        X = Xm + (d if observer == "dmc" else 0.0) * np.ones(model.nx)
        du = float(np.ravel(law(X, up, ysp[k], d, k))[0])
        u = up + du
        past.append(u)
        x = A_P * x + B_P * (1.0 + dk[k]) * past.pop(0)
        Xm = model.Phi @ Xm + model.theta[:, 0] * du
        up = u
        ys.append(y)
        us.append(u)
    return np.array(ys), np.array(us)


def _spec(**kw):
    return MPCSpec(P=8, M=kw.pop("M", 2), lam=kw.pop("lam", 0.1), **kw)


def _qp_law(model, M, lam=0.0, du_max=None, u_max=None, lp=False, P=8):
    """The MPC problem of eq. 7.2 (2-norm) / sec. 7.4 (1-norm) written with cvxpy."""
    from workbench.design.matrices import Phi_p, dynamic_matrix
    A = dynamic_matrix(model.step(P), [P], [M])
    Pp = Phi_p(model, [P])

    def law(X, up, ysp, d, k):
        dU = cp.Variable(M)
        r = ysp * np.ones(P) - Pp @ X - A @ dU
        obj = cp.norm1(r) if lp else cp.sum_squares(r) + lam * cp.sum_squares(dU)
        cons = []
        if du_max is not None:
            cons.append(cp.abs(dU) <= du_max)
        if u_max is not None:
            cons.append(cp.abs(up + cp.cumsum(dU)) <= u_max)
        cp.Problem(cp.Minimize(obj), cons).solve(solver="CLARABEL")
        return dU.value[0]
    return law


# ------------------------------------------------------------- textbook loop per kind
def test_unconstrained_follows_the_textbook_loop(model):
    ctrl = design.unconstrained(model, 8, 2, 0.1)
    ref_y, ref_u = textbook(lambda X, up, s, d, k: -ctrl.K @ X + ctrl.R.sum(axis=1) * s,
                            model, 40, gain=0.3, delay=1, dist=[0] * 20 + [0.2])
    for method in ("python", "compiled"):
        res = simulate(ctrl, G, 40, setpoint=SP, disturbance=[0] * 20 + [0.2],
                       mismatch=Mismatch(0.3, 1), method=method)
        np.testing.assert_allclose(res.y[:, 0], ref_y, atol=1e-12)
        np.testing.assert_allclose(res.u[:, 0], ref_u, atol=1e-12)


def test_fractional_at_alpha_follows_the_textbook_loop(model):
    fr = fractional(model, 8, 1, 3, lam=0.0)
    a = 0.4
    K = fr.ctrl0.K + a * (fr.ctrl1.K - fr.ctrl0.K)
    R = fr.R(0.0) + a * (fr.R(1.0) - fr.R(0.0))
    ref_y, _ = textbook(lambda X, up, s, d, k: -K @ X + R.sum(axis=1) * s, model, 30)
    res = simulate(fr.at(a), G, 30, setpoint=SP, method="python")
    np.testing.assert_allclose(res.y[:, 0], ref_y, atol=1e-12)


def test_tuned_alpha_follows_eq_8_8(model):
    fr = fractional(model, 8, 1, 2, lam=0.0)
    eta = 0.5

    def law(X, up, s, d, k):
        a = 1.0 - 2.0 / np.pi * np.arctan(abs(d) ** eta) if abs(d) > 1e-9 else 1.0
        du0 = -fr.ctrl0.K @ X + fr.R(0.0).sum(axis=1) * s
        du1 = -fr.ctrl1.K @ X + fr.R(1.0).sum(axis=1) * s
        return du0 + a * (du1 - du0)

    g = gain_step(40, 15, 0.0, 2.0)
    ref_y, _ = textbook(law, model, 40, gain=g)
    res = simulate(TunedAlpha(fr, eta=eta), G, 40, setpoint=SP, mismatch=Mismatch(g))
    np.testing.assert_allclose(res.y[:, 0], ref_y, atol=1e-10)
    assert res.alpha[:15] == pytest.approx(1.0) and np.min(res.alpha[15:]) < 0.9
    np.testing.assert_allclose(res.residual, res.y[:, 0] - res.ym, atol=0)


def test_mpc_qp_and_cvx_cross_check_follow_the_textbook_qp(model):
    spec = _spec(du_min=-0.4, du_max=0.4, u_min=-1.2, u_max=1.2)
    qp = MPCQP(model, spec)
    sp = [0.0, 1.5, 1.5, -1.5]
    ref_y, ref_u = textbook(_qp_law(model, 2, 0.1, 0.4, 1.2), model, 25, setpoint=sp)
    res = simulate(qp, G, 25, setpoint=sp)
    assert np.any(np.abs(res.du) >= 0.4 - 1e-9) and set(res.status) == {"optimal"}
    np.testing.assert_allclose(res.y[:, 0], ref_y, atol=1e-6)
    cv = simulate(CvxProblem(qp), G, 25, setpoint=sp, method="python")
    np.testing.assert_allclose(cv.u[:, 0], ref_u, atol=1e-6)


def test_mpc_lp_follows_the_textbook_lp(model):
    spec = MPCSpec(P=8, M=1, du_min=-0.3, du_max=0.3)
    lp = MPCLP(model, spec)
    ref_y, _ = textbook(_qp_law(model, 1, du_max=0.3, lp=True), model, 20)
    res = simulate(lp, G, 20, setpoint=SP)
    np.testing.assert_allclose(res.y[:, 0], ref_y, atol=1e-6)


def test_usl_follows_the_textbook_ratio_test(model):
    slow, fast = (design.unconstrained(model, 8, m, 0.0) for m in (1, 2))
    ctrl = usl(slow, fast, u=1.1)
    G_, Bp, b0 = ctrl.G, ctrl.Bp, ctrl.b0

    def law(X, up, s, d, k):
        p = np.r_[X, up, s * np.ones(8)]
        E = s * np.ones(8) - ctrl.fr.Phi_p @ X
        dU0, dU1 = ctrl.fr.A_star(0.0) @ E, ctrl.fr.A_star(1.0) @ E
        g0, gd = G_ @ dU0 - (Bp @ p + b0), G_ @ (dU1 - dU0)
        lim = [g / -v for g, v in zip(g0, gd, strict=True) if v < -1e-12]
        a = min(1.0, min(lim, default=1.0)) if np.min(g0) >= -1e-9 else 0.0
        return (dU0 + max(a, 0.0) * (dU1 - dU0))[0]

    ref_y, _ = textbook(law, model, 30, setpoint=[0.0, 1.0])
    res = simulate(ctrl, G, 30, setpoint=[0.0, 1.0])
    assert np.min(res.alpha) < 1.0 and "limited" in set(res.status)
    np.testing.assert_allclose(res.y[:, 0], ref_y, atol=1e-9)


def test_feedforward_follows_eq_5_9(model):
    dm = ff.with_disturbances(model, measured=plants.tf([0.5], [2.0, 1.0], Ts=TS))
    ctrl = design.unconstrained(dm.model, 8, 2, 0.1)
    K_FF = [0.7]
    c = ff.FeedforwardMPC(ctrl, dm, K_FF)
    Kd = ff.feedforward_move_gain(ctrl, dm, K_FF)
    m = dm.model
    d = np.r_[np.zeros(3), np.ones(27)]
    dd = np.diff(d, prepend=0.0)
    X, ys = np.zeros(m.nx), []
    for k in range(30):                     # observer "none", plant = the model (eq. 5.9)
        ys.append((m.H @ X)[0])
        du = -ctrl.K @ X - Kd @ [dd[k]]
        X = m.Phi @ X + m.theta @ du + m.Gamma[:, 0] * dd[k]
    for method in ("python", "compiled"):
        res = simulate(c, None, 30, setpoint=0.0, measured=d, disturbance_plant="model",
                       observer="none", method=method)
        np.testing.assert_allclose(res.y[:, 0], ys, atol=1e-12)
        np.testing.assert_array_equal(res.dd[:, 0], dd)


# ------------------------------------------------------- compiled == python per kind
def _kinds(model):
    slow, fast = (design.unconstrained(model, 8, m, 0.0) for m in (1, 2))
    fr = FractionalMPC(slow, fast)
    dm = ff.with_disturbances(model, measured=plants.tf([0.5], [2.0, 1.0], Ts=TS))
    return {
        "unconstrained": (fast, {}),
        "fractional": (fr.at(0.3), {}),
        "tuned": (TunedAlpha(fr, eta=0.3, window=3), {"mismatch": Mismatch(gain_step(30, 10))}),
        "qp": (MPCQP(model, _spec(u_min=-1.2, u_max=1.2)), {}),
        "lp": (MPCLP(model, MPCSpec(P=8, M=1, du_min=-0.3, du_max=0.3)), {}),
        "usl": (usl(slow, fast, u=1.1), {}),
        "feedforward": (ff.FeedforwardMPC(design.unconstrained(dm.model, 8, 2, 0.1), dm, [1.0]),
                        {"measured": [0, 0, 1.0], "disturbance_plant": dm.measured}),
    }


@pytest.mark.parametrize("kind", ["unconstrained", "fractional", "tuned", "qp", "lp", "usl",
                                  "feedforward"])
def test_compiled_equals_python(model, kind):
    ctl, kw = _kinds(model)[kind]
    assert isinstance(ctl, Controller)
    kw.setdefault("mismatch", Mismatch(0.2))
    a = simulate(ctl, G, 30, setpoint=[0.0, 1.5], **kw)
    b = simulate(ctl, G, 30, setpoint=[0.0, 1.5], method="python", **kw)
    assert a.timing == "amortized" and b.timing == "per-step"
    np.testing.assert_allclose(a.y, b.y, atol=1e-9)
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)
    assert a.records.keys() == b.records.keys() == dict(ctl.records).keys()
    for name in a.records:
        np.testing.assert_allclose(a.records[name], b.records[name], atol=1e-8)


# ---------------------------------------------------- one meaning of the mismatch
@pytest.mark.parametrize("mm", [Mismatch(0.4, 0), Mismatch(-0.3, 2),
                                Mismatch(gain_step(40, 12, 0.0, 1.0), 1)])
def test_mismatch_means_the_same_for_every_kind(model, mm):
    """Controllers that all apply the same K (no bound active, alpha = 1, K_FF = 0) give
    the same loop under the same Mismatch, and it is the textbook loop with the plant
    gain 1 + Delta k and Delta d samples of input delay."""
    slow, fast = (design.unconstrained(model, 8, m, 0.1) for m in (1, 2))
    fr = FractionalMPC(slow, fast)
    dm = ff.with_disturbances(model, measured=plants.tf([0.5], [2.0, 1.0], Ts=TS))
    kinds = [fast, fr.at(1.0), TunedAlpha(fr, alpha=1.0), MPCQP(model, _spec()),
             usl(slow, fast), ff.FeedforwardMPC(design.unconstrained(dm.model, 8, 2, 0.1), dm,
                                                [0.0])]
    gains = mm.gains(40)
    ref_y, _ = textbook(lambda X, up, s, d, k: -fast.K @ X + fast.R.sum(axis=1) * s, model, 40,
                        gain=gains, delay=mm.delay)
    for ctl in kinds:
        res = simulate(ctl, G, 40, setpoint=SP, mismatch=mm)
        np.testing.assert_allclose(res.y[:, 0], ref_y, atol=1e-9, err_msg=type(ctl).__name__)
        np.testing.assert_array_equal(res.gain, gains)


def test_constant_gain_per_step_equals_the_scalar(model):
    ctrl = design.unconstrained(model, 8, 2, 0.1)
    a = simulate(ctrl, G, 30, mismatch=Mismatch(0.5))
    b = simulate(ctrl, G, 30, mismatch=Mismatch(np.full(30, 0.5)))
    np.testing.assert_allclose(a.y, b.y, atol=1e-12)


# ------------------------------------------------------------- the loop's own laws
def test_nominal_first_sample_is_the_designed_move():
    """At k = 0 the estimate is zero, so du(0) = R Y_sp (eq. 4.3) and y(1) = S_1 du(0)."""
    ctrl = _ctrl()
    res = simulate(ctrl, G, 5, method="python")
    assert res.du[0, 0] == pytest.approx(ctrl.R.sum())
    assert res.y[1, 0] == pytest.approx(G.step(1)[0] * res.du[0, 0])


def test_nominal_loop_matches_state_recursion():
    """With the exact plant and the DMC observer the estimate equals the true state (eq. 4.6)."""
    ctrl = _ctrl(M=2, lam=0.1)
    model = ctrl.model
    res = simulate(ctrl, G, 30, method="python")
    X = np.zeros(model.nx)
    for k in range(30):
        np.testing.assert_allclose(res.X[k], X, atol=1e-12)
        X = model.Phi @ X + model.theta @ (-ctrl.K @ X + ctrl.R @ np.ones(8))


@pytest.mark.parametrize("gain,delay", [(0.0, 0), (0.5, 0), (-0.3, 0), (0.0, 1)])
def test_offset_free_under_mismatch(gain, delay):
    """Integral action of the incremental form: a stable loop removes the offset."""
    res = simulate(_ctrl(lam=0.5), G, 200, mismatch=Mismatch(gain, delay))
    assert res.y[-1, 0] == pytest.approx(1.0, abs=1e-6)


def test_dmc_model_against_exact_plant():
    """A truncated DMC model (n = 8, r1 = 1) controlling the exact plant still reaches y = 1."""
    res = simulate(_ctrl(slow="dmc"), G, 200)
    assert res.y[-1, 0] == pytest.approx(1.0, abs=1e-6)


def test_disturbance_is_rejected_with_feedback_but_not_without():
    w = [0.0] * 10 + [0.4]
    fb = simulate(_ctrl(), G, 120, setpoint=0.0, disturbance=w)
    ol = simulate(_ctrl(), G, 120, setpoint=0.0, disturbance=w, observer="none")
    assert fb.y[-1, 0] == pytest.approx(0.0, abs=1e-6)
    assert ol.y[-1, 0] == pytest.approx(0.4, abs=1e-9)
    assert fb.iae[0] < ol.iae[0]


def test_observer_gain_of_ones_equals_dmc():
    """Phi 1 = 1 for an incremental dual model, so L = [1 .. 1] is the DMC bias update."""
    ctrl = _ctrl(M=2)
    kw = dict(mismatch=Mismatch(0.4), disturbance=[0] * 5 + [0.2], method="python")
    a = simulate(ctrl, G, 40, **kw)
    b = simulate(ctrl, G, 40, observer=np.ones((ctrl.model.nx, 1)), **kw)
    np.testing.assert_allclose(a.y, b.y, atol=1e-12)


def test_mimo_wood_berry_tracks_and_decouples():
    model = DualModel.exact(WOOD_BERRY, n=20, delay="auto")
    ctrl = design.unconstrained(model, 20, 2, lam=1.0)
    res = simulate(ctrl, WOOD_BERRY, 150, setpoint=[1.0, 0.0])
    assert res.y.shape == (150, 2) and res.u.shape == (150, 2)
    np.testing.assert_allclose(res.y[-1], [1.0, 0.0], atol=1e-5)
    assert res.y[1, 1] == 0.0  # output 2 has a one-sample dead time beyond the ZOH delay


@settings(max_examples=25, deadline=None)
@given(gain=st.floats(-0.5, 0.5), lam=st.floats(0.0, 2.0))
def test_u_is_cumulative_du(gain, lam):
    res = simulate(_ctrl(M=2, lam=lam), G, 30, mismatch=Mismatch(gain), method="python")
    np.testing.assert_allclose(res.u, np.cumsum(res.du, axis=0), atol=1e-12)


def test_sequence_broadcasting():
    assert sequence(2.0, 3, 1, "s").tolist() == [[2.0]] * 3
    assert sequence([0.0, 1.0], 4, 1, "s")[:, 0].tolist() == [0.0, 1.0, 1.0, 1.0]
    assert sequence([1.0, -1.0], 2, 2, "s").tolist() == [[1.0, -1.0], [1.0, -1.0]]


def test_result_views_and_records(model):
    res = simulate(usl(*(design.unconstrained(model, 8, m, 0.0) for m in (1, 2)), u=1.1), G,
                   20, setpoint=[0.0, 1.0])
    assert isinstance(res, SimulationResult) and res.alpha.shape == (20,)
    assert res.margins.shape[0] == 20 and len(res.row_labels) == res.margins.shape[1]
    assert set(res.status) <= {"fast", "limited", "assumption2-failed", "no-feasible-alpha"}
    with pytest.raises(AttributeError, match="no_record"):
        res.no_record  # noqa: B018
    c = _ctrl()
    mv = c.move(np.zeros(c.model.nx), None, np.ones(8))
    assert isinstance(mv, Move) and mv.du.shape == (1,)


@pytest.mark.parametrize(
    "call,name",
    [(lambda c: simulate(c, G, 0), "steps"),
     (lambda c: simulate(c, G, 5, mismatch=Mismatch(delay=-1)), "delay"),
     (lambda c: simulate(c, G, 5, mismatch=Mismatch(float("nan"))), "gain"),
     (lambda c: simulate(c, G, 5, mismatch=Mismatch(np.zeros(4))), "gain"),
     (lambda c: simulate(c, G, 5, mismatch=0.3), "mismatch"),
     (lambda c: simulate(c, G, 5, observer="kalman"), "observer"),
     (lambda c: simulate(c, G, 5, observer=np.ones(3)), "observer"),
     (lambda c: simulate(c, G, 5, setpoint=[float("inf")]), "setpoint"),
     (lambda c: simulate(c, G, 5, method="fast"), "method"),
     (lambda c: simulate(c, G, 5, measured=1.0), "measured"),
     (lambda c: simulate(c, G, 5, x0=np.ones(8)), "x0"),
     (lambda c: simulate(c, G, 5, u0=[1.0, 2.0]), "u0"),
     (lambda c: simulate(c.K, G, 5), "controller"),
     (lambda c: simulate(c, WOOD_BERRY, 5), "plant"),
     (lambda c: simulate(CvxProblem(MPCQP(c.model, _spec())), G, 5), "method"),
     (lambda c: TunedAlpha(fractional(c.model, 8, 1), window=0), "window"),
     (lambda c: TunedAlpha(c), "fr")],
)
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(WorkbenchError, match=rf"^{name}"):
        call(_ctrl())


def test_step_data_measured_without_hold_must_cover_the_run():
    data = plants.StepData(G.step(10), Ts=TS, hold=False)
    simulate(_ctrl(), data, 10)
    with pytest.raises(WorkbenchError, match="^N"):
        simulate(_ctrl(), data, 11)
