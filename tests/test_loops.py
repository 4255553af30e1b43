"""The true-plant + observer + MPC loop of sec. 2.7 (workbench.analysis.loops)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench import design
from workbench.analysis.loops import (
    gain_families,
    gain_family,
    max_delay,
    mismatch_loop,
    observer_loop,
    plant_gain_family,
)
from workbench.base.errors import WorkbenchError
from workbench.estimation import deadbeat
from workbench.identification.tail import fit_tail
from workbench.loop.plant import Mismatch
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.model.realize import plant_ss
from workbench.simulation import simulate

FAST = [1.0, 1.0, 1.0]
CASE1 = plants.tf([1.0], np.polymul([1.0, 0.2], FAST), Ts=0.2)
CASE2 = plants.tf([1.0], np.polymul([1.0, -0.2], FAST), Ts=0.2)
LAG_FRACTIONAL = plants.tf([1.0], [3.0, 1.0], delay=0.7, Ts=0.3)
LAG_WHOLE = plants.tf([1.0], [3.0, 1.0], delay=0.6, Ts=0.3)
DISCRETE = plants.dtf([0.0, 0.1, 0.05], [1.0, -0.8], Ts=1.0, delay=2)


def fitted_ctrl(plant):
    model = fit_tail(plant.step(120), 30).dual_model(Ts=0.2)
    return design.unconstrained(model, 10, 1, 0.0)


@pytest.mark.parametrize("plant", [CASE1, CASE2, LAG_FRACTIONAL, LAG_WHOLE, DISCRETE])
def test_plant_realisation_reproduces_the_step_response(plant):
    Ts = plant.Ts
    A, B, C = plant_ss(plant, Ts)
    x = np.zeros(A.shape[0])
    S = []
    for _ in range(40):
        x = A @ x + B[:, 0]
        S.append((C @ x).item())
    np.testing.assert_allclose(S, plant.step(40), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("L", [None, "dmc", "deadbeat", "custom"])
@pytest.mark.parametrize("plant", [CASE1, CASE2])
def test_loop_matrix_reproduces_the_simulation(plant, L):
    ctrl = fitted_ctrl(plant)
    model = ctrl.model
    gains = {None: "none", "dmc": "dmc", "deadbeat": deadbeat(model),
             "custom": 0.5 * deadbeat(model)}
    loop = observer_loop(ctrl, plant, L if L != "custom" else gains["custom"])
    res = simulate(ctrl, plant, 150, observer=gains[L])
    y, u = loop.simulate(150)
    scale = max(1.0, float(np.max(np.abs(res.y))))
    np.testing.assert_allclose(y, res.y[:, 0], atol=1e-10 * scale)
    np.testing.assert_allclose(u, res.u[:, 0], atol=1e-10 * scale)


@pytest.mark.parametrize("plant", [LAG_FRACTIONAL, LAG_WHOLE, DISCRETE])
@pytest.mark.parametrize("L", [None, "dmc"])
def test_loop_with_dead_time(plant, L):
    ctrl = design.unconstrained(DualModel.from_plant(plant, 12, slow="dmc", Ts=plant.Ts), 8, 2,
                                0.1)
    loop = observer_loop(ctrl, plant, L)
    res = simulate(ctrl, plant, 80, observer="none" if L is None else "dmc")
    y, _ = loop.simulate(80)
    np.testing.assert_allclose(y, res.y[:, 0], atol=1e-10)


def test_case2_without_feedback_keeps_the_unstable_plant_pole():
    loop = observer_loop(fitted_ctrl(CASE2), CASE2, None)
    assert loop.method == "block-triangular"
    assert loop.spectral_radius == pytest.approx(np.exp(0.2 * 0.2), abs=1e-12)
    assert loop.spectral_radius_naive == pytest.approx(loop.spectral_radius, abs=1e-9)
    assert loop.verdict == "unstable"
    assert loop.poles.size == loop.A.shape[0]
    # the model-side loop itself is stable; the input level is the pole at 1
    assert loop.model_loop.spectral_radius < 1.0
    assert np.min(np.abs(loop.poles - 1.0)) < 1e-12


def test_case1_without_feedback_is_marginal():
    loop = observer_loop(fitted_ctrl(CASE1), CASE1, None)
    assert loop.verdict == "marginal"
    second = np.sort(np.abs(loop.poles))[-2]
    assert second == pytest.approx(np.exp(-0.2 * 0.2), abs=1e-12)


def test_case2_deadbeat_feedback_stabilises_and_dmc_does_not():
    ctrl = fitted_ctrl(CASE2)
    db = observer_loop(ctrl, CASE2, "deadbeat")
    assert db.method == "eigvals+condition"
    assert db.verdict == "stable" and db.spectral_radius < 0.99
    assert db.error_bound < 1e-9  # the dominant pole is well conditioned
    assert observer_loop(ctrl, CASE2, "dmc").verdict == "unstable"
    y, _ = db.simulate(300)
    assert y[-1] == pytest.approx(1.0, abs=1e-6)


def test_exact_model_without_mismatch_separates():
    """Exact model, exact plant, no feedback: y follows the model's nominal loop."""
    model = DualModel.exact(CASE1, 12)
    ctrl = design.unconstrained(model, 10, 1)
    loop = observer_loop(ctrl, CASE1, None)
    y, _ = loop.simulate(80)
    X = np.zeros(model.nx)
    for k in range(80):
        assert y[k] == pytest.approx(X[0], abs=1e-10)
        X = model.Phi @ X + model.theta[:, 0] * ctrl.move(X, None, np.ones(10)).du[0]


def test_bad_input():
    ctrl = fitted_ctrl(CASE1)
    with pytest.raises(WorkbenchError, match=r"^ctrl:"):
        observer_loop(ctrl.model, CASE1)
    with pytest.raises(WorkbenchError, match=r"^L:"):
        observer_loop(ctrl, CASE1, np.ones(3))
    with pytest.raises(WorkbenchError, match=r"^L:"):
        observer_loop(ctrl, CASE1, "kalman")
    with pytest.raises(WorkbenchError, match=r"^plant:"):
        observer_loop(ctrl, plants.tf([1.0, 0.0], [1.0, 1.0], Ts=0.2))
    with pytest.raises(WorkbenchError, match=r"^plant:"):
        plant_ss(plants.mimo([[CASE1, CASE1]]), 0.2)


# --------------------------------------------------------------------------- mismatch (ch. 6)

G6 = plants.tf([1.0], [1.0, 1.0], Ts=0.3)
MODEL6 = DualModel.exact(G6, 9)


@pytest.mark.parametrize("gain,delay", [(0.0, 0), (10.0, 0), (-0.5, 0), (0.0, 3), (2.5, 2)])
def test_observer_loop_with_mismatch_reproduces_the_simulation(gain, delay):
    ctrl = design.unconstrained(MODEL6, 9, 2, 0.5)
    loop = observer_loop(ctrl, G6, "dmc", gain=gain, delay=delay)
    res = simulate(ctrl, G6, 80, mismatch=Mismatch(gain, delay), observer="dmc")
    y, u = loop.simulate(80)
    scale = max(1.0, float(np.max(np.abs(res.y))))
    np.testing.assert_allclose(y, res.y[:, 0], atol=1e-10 * scale)
    np.testing.assert_allclose(u, res.u[:, 0], atol=1e-10 * scale)


@pytest.mark.parametrize("L", ["dmc", "deadbeat", "custom"])
@pytest.mark.parametrize("gain,delay", [(0.0, 0), (10.0, 0), (-0.5, 1), (0.0, 5), (2.5, 2)])
def test_eq61_loop_reproduces_the_simulation(gain, delay, L):
    ctrl = design.unconstrained(MODEL6, 9, 2, 0.5)
    gains = {"dmc": "dmc", "deadbeat": deadbeat(MODEL6), "custom": 0.5 * deadbeat(MODEL6)}
    loop = mismatch_loop(ctrl, gains[L] if L == "custom" else L, gain=gain, delay=delay)
    res = simulate(ctrl, None, 80, mismatch=Mismatch(gain, delay), observer=gains[L])
    y, du = loop.simulate(80)
    scale = max(1.0, float(np.max(np.abs(res.y))))
    np.testing.assert_allclose(y[:, 0], res.y[:, 0], atol=1e-10 * scale)
    np.testing.assert_allclose(du[:, 0], res.du[:, 0], atol=1e-10 * scale)


@pytest.mark.parametrize("lam,P,M", [(0.0, 8, 1), (2.0, 9, 1), (0.5, 9, 2), (3.0, 10, 2)])
@pytest.mark.parametrize("gain,delay", [(10.0, 0), (0.0, 1), (0.0, 5), (1.5, 3)])
def test_eq61_and_plant_loops_have_the_same_spectral_radius(lam, P, M, gain, delay):
    ctrl = design.unconstrained(MODEL6, P, M, lam)
    a = mismatch_loop(ctrl, "dmc", gain=gain, delay=delay)
    b = observer_loop(ctrl, G6, "dmc", gain=gain, delay=delay)
    assert a.method == "kalman-split"
    assert a.spectral_radius == pytest.approx(b.spectral_radius, abs=1e-9)
    assert a.spectral_radius == pytest.approx(a.spectral_radius_naive, abs=1e-9)
    assert a.poles.size == a.A.shape[0] == 2 * MODEL6.nx
    np.testing.assert_allclose(a.family.matrix(gain), a.A, atol=1e-14)


def test_eq61_matrix_is_the_thesis_formula():
    """A = A_c + [I; I - L H] [dPhi - dtheta K, dtheta K] (eq. 6.1), any dPhi, dtheta."""
    rng = np.random.default_rng(6)
    ctrl = design.unconstrained(MODEL6, 9, 2, 0.5)
    nx = MODEL6.nx
    dPhi = np.zeros((nx, nx))
    dPhi[-1, -2:] = [0.05, -0.05]  # slow-mode mismatch: last row only (sec. 6.2.1)
    dtheta = 0.01 * rng.standard_normal((nx, 1))
    loop = mismatch_loop(ctrl, "dmc", gain=0.3, dPhi=dPhi, dtheta=dtheta)
    K, L, H = ctrl.K, loop.L, MODEL6.H
    Phi, theta = MODEL6.Phi, MODEL6.theta
    dth = 1.3 * (theta + dtheta) - theta
    ILH = np.eye(nx) - L @ H
    Ac = np.block([[Phi - theta @ K, theta @ K], [np.zeros((nx, nx)), ILH @ Phi]])
    dA = np.vstack([np.eye(nx), ILH]) @ np.hstack([dPhi - dth @ K, dth @ K])
    np.testing.assert_allclose(loop.A_nominal, Ac, atol=1e-14)
    np.testing.assert_allclose(loop.A, Ac + dA, atol=1e-13)
    np.testing.assert_allclose(loop.U @ loop.V, dA, atol=1e-13)
    np.testing.assert_allclose(loop.theta_true, 1.3 * (theta + dtheta), atol=1e-15)
    # slow-dynamics mismatch: the rank-one split still gives the eigvals of the full loop
    assert loop.spectral_radius == pytest.approx(loop.spectral_radius_naive, abs=1e-9)


def test_eq61_slow_mismatch_matches_a_direct_simulation():
    """True plant = dual model (Phi + dPhi, theta); plant, observer and MPC simulated by hand."""
    ctrl = design.unconstrained(MODEL6, 9, 1, 1.0)
    nx = MODEL6.nx
    dPhi = np.zeros((nx, nx))
    dPhi[-1, -2:] = [0.1, -0.1]  # r1 + 0.1, r2 - 0.1: another slow pole, same steady state
    loop = mismatch_loop(ctrl, "dmc", dPhi=dPhi)
    y_loop, du_loop = loop.simulate(60)
    Phi, theta, H, L = MODEL6.Phi, MODEL6.theta, MODEL6.H, loop.L
    X = np.zeros(nx)
    Xh = np.zeros(nx)
    Ysp = np.ones(ctrl.R.shape[1])
    for k in range(60):
        y = (H @ X).item()
        assert y_loop[k, 0] == pytest.approx(y, abs=1e-10)
        du = (-ctrl.K @ Xh + ctrl.R @ Ysp).item()
        assert du_loop[k, 0] == pytest.approx(du, abs=1e-10)
        X = (Phi + dPhi) @ X + theta[:, 0] * du
        prior = Phi @ Xh + theta[:, 0] * du
        Xh = prior + L[:, 0] * ((H @ X).item() - (H @ prior).item())


def test_eq61_mimo_gain_mismatch_reproduces_the_simulation():
    mimo = plants.mimo([[G6, plants.tf([0.5], [2.0, 1.0])],
                        [plants.tf([0.3], [1.0, 1.0]), plants.tf([1.0], [3.0, 1.0])]], Ts=0.5)
    model = DualModel.exact(mimo, 8)
    ctrl = design.unconstrained(model, 8, 2, 0.1)
    loop = mismatch_loop(ctrl, "dmc", gain=0.7)
    res = simulate(ctrl, None, 50, mismatch=Mismatch(0.7), observer="dmc")
    y, _ = loop.simulate(50)
    np.testing.assert_allclose(y, res.y, atol=1e-10)
    assert loop.spectral_radius == pytest.approx(loop.spectral_radius_naive, abs=1e-8)


def test_max_delay_is_what_the_model_represents():
    assert max_delay(MODEL6) == MODEL6.n[0]
    model = DualModel.exact(CASE1, 6)  # third order: the tail needs nr past predictions
    d = max_delay(model)
    ctrl = design.unconstrained(model, 6, 1, 0.5)
    mismatch_loop(ctrl, "dmc", delay=d)
    with pytest.raises(WorkbenchError, match=r"^delay:"):
        mismatch_loop(ctrl, "dmc", delay=d + 1)


def test_mismatch_bad_input():
    ctrl = design.unconstrained(MODEL6, 9, 2, 0.5)
    nx = MODEL6.nx
    cases = [
        (lambda: mismatch_loop(MODEL6), r"^ctrl:"),
        (lambda: mismatch_loop(ctrl, "kalman"), r"^L:"),
        (lambda: mismatch_loop(ctrl, np.ones(3)), r"^L:"),
        (lambda: mismatch_loop(ctrl, gain=np.nan), r"^gain:"),
        (lambda: mismatch_loop(ctrl, gain="big"), r"^gain:"),
        (lambda: mismatch_loop(ctrl, delay=-1), r"^delay:"),
        (lambda: mismatch_loop(ctrl, delay=1.5), r"^delay:"),
        (lambda: mismatch_loop(ctrl, delay=nx + 5), r"^delay:"),
        (lambda: mismatch_loop(ctrl, dPhi=np.ones((3, 3))), r"^dPhi:"),
        (lambda: mismatch_loop(ctrl, dPhi=np.full((nx, nx), np.inf)), r"^dPhi:"),
        (lambda: mismatch_loop(ctrl, dtheta=np.ones(nx + 1)), r"^dtheta:"),
        (lambda: mismatch_loop(ctrl, tol=0.0), r"^tol:"),
        (lambda: gain_family(ctrl, delay=True), r"^delay:"),
        (lambda: observer_loop(ctrl, G6, "dmc", gain=np.inf), r"^gain:"),
        (lambda: observer_loop(ctrl, G6, "dmc", delay=-2), r"^delay:"),
        (lambda: plant_gain_family(MODEL6, G6), r"^ctrl:"),
    ]
    for call, pattern in cases:
        with pytest.raises(WorkbenchError, match=pattern):
            call()


def test_steady_state_weight_enters_both_loops():
    """gamma_s > 0 (eq. 4.9): the R_s y_sp(inf) term is part of the setpoint input."""
    model = DualModel.exact(G6, 9, steady_state=True)
    ctrl = design.unconstrained(model, 9, 2, 0.5, gamma_s=0.1)
    for gain, delay in [(0.0, 0), (2.0, 0), (0.0, 2)]:
        a = mismatch_loop(ctrl, "dmc", gain=gain, delay=delay)
        y, _ = a.simulate(60)
        res = simulate(ctrl, None, 60, mismatch=Mismatch(gain, delay), observer="dmc")
        np.testing.assert_allclose(y[:, 0], res.y[:, 0], atol=1e-10)
        b = observer_loop(ctrl, G6, "dmc", gain=gain, delay=delay)
        yb, _ = b.simulate(60)
        res = simulate(ctrl, G6, 60, mismatch=Mismatch(gain, delay), observer="dmc")
        np.testing.assert_allclose(yb, res.y[:, 0], atol=1e-10)
        # the steady-state state's eigenvalue 1 is unobservable: no observer moves it
        assert a.verdict == "marginal"


@pytest.mark.parametrize("L", ["dmc", "deadbeat"])
def test_gain_families_are_the_gain_family_of_each_controller(L):
    # several controllers on one model: the observer split is shared, nothing else changes
    model = DualModel.exact(plants.dtf([0.0, 0.3, 0.2], [1.0, -0.7], Ts=1.0), 6)
    ctrls = [design.unconstrained(model, 8, m, lam) for m, lam in ((1, 0.0), (2, 0.1), (3, 1.0))]
    fams = gain_families(ctrls, L)
    for c, fam in zip(ctrls, fams, strict=True):
        ref = gain_family(c, L)
        for name in ("A0", "A1", "fixed", "T", "B0", "B1", "U1", "V1"):
            np.testing.assert_array_equal(getattr(fam, name), getattr(ref, name))
    other = design.unconstrained(DualModel.exact(plants.dtf([0.0, 0.3, 0.2], [1.0, -0.7],
                                                              Ts=1.0), 6), 8, 1, 0.0)
    with pytest.raises(WorkbenchError, match="ctrls\\[1\\]"):
        gain_families([ctrls[0], other], L)
    assert gain_families([], L) == []


def test_spectral_radii_is_the_radius_at_each_gain():
    model = DualModel.exact(plants.dtf([0.0, 0.3, 0.2], [1.0, -0.7], Ts=1.0), 6)
    fam = gain_family(design.unconstrained(model, 8, 2, 0.0), "dmc")
    gs = np.linspace(-0.9, 3.0, 17)
    got = fam.spectral_radii(gs)
    np.testing.assert_array_equal(got, [fam.spectral_radius(g) for g in gs])
    # independent reference: eigvals of the full loop matrix (simple poles here; the
    # tolerance is eps x the 2-norm of the matrix times a small-size factor)
    for g, rho in zip(gs, got, strict=True):
        A = fam.matrix(g)
        ref = float(np.max(np.abs(np.linalg.eigvals(A))))
        assert abs(rho - ref) <= 1e-9 * max(1.0, np.linalg.norm(A, 2))
