"""The true-plant + observer + MPC loop of sec. 2.7 (workbench.analysis.loops)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench import design, plants
from workbench.analysis.loops import observer_loop, plant_ss
from workbench.dualmodel import DualModel
from workbench.errors import WorkbenchError
from workbench.estimation import deadbeat
from workbench.identification.tail import fit_tail
from workbench.simulate import simulate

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
    res = simulate(ctrl, 150, plant=plant, observer=gains[L])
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
    res = simulate(ctrl, 80, plant=plant, observer="none" if L is None else "dmc")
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
        X = model.Phi @ X + model.theta[:, 0] * ctrl.move(X, np.ones(10))[0]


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
