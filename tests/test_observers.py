"""Deadbeat and DMC observer gains of the dual model (workbench.estimation.observers)."""

from __future__ import annotations

import numpy as np
import pytest

from studies.cases import WOOD_BERRY
from workbench import design, plants
from workbench.dualmodel import DualModel
from workbench.errors import WorkbenchError
from workbench.estimation import deadbeat, dmc, error_dynamics
from workbench.simulate import simulate

CASE2 = plants.tf([1.0], np.polymul([1.0, -0.2], [1.0, 1.0, 1.0]), Ts=0.2)
THIRD = plants.tf([1.0], np.polymul(np.polymul([1.0, 1.0], [3.0, 1.0]), [5.0, 1.0]), Ts=1.0)
TABLE41 = plants.dtf([0.0, 0.0014, 0.0054], [1.0, -1.94, 0.9527])

MODELS = {
    "case2_fitted_n30": lambda: DualModel.from_plant(CASE2, 30, slow=[1.04082346]),
    "case2_exact_n30": lambda: DualModel.exact(CASE2, 30),
    "third_exact_n10": lambda: DualModel.exact(THIRD, 10),
    "table41_exact_n20": lambda: DualModel.exact(TABLE41, 20),
    "dmc_n12": lambda: DualModel.from_plant(THIRD, 12, slow="dmc"),
    "integrating_n8": lambda: DualModel.integrating(THIRD.step(9), 8),
    "absolute_n12": lambda: DualModel.exact(THIRD, 12, form="absolute"),
    "full_row_n3": lambda: DualModel.exact(THIRD, 3),  # nr = n + 1: Phi invertible
    "mimo_wood_berry_n10": lambda: DualModel.exact(WOOD_BERRY, 10),
}


def nilpotency_residual(E: np.ndarray) -> float:
    """max |E^nx| relative to the largest transient max_k |E^k| (>= 1)."""
    P = np.eye(E.shape[0])
    scale = 1.0
    for _ in range(E.shape[0]):
        P = E @ P
        scale = max(scale, float(np.max(np.abs(P))))
    return float(np.max(np.abs(P))) / scale


@pytest.mark.parametrize("name", list(MODELS))
def test_deadbeat_error_dynamics_are_nilpotent(name):
    model = MODELS[name]()
    L = deadbeat(model)
    assert L.shape == (model.nx, model.ny)
    E = error_dynamics(model, L)
    np.testing.assert_allclose(E, (np.eye(model.nx) - L @ model.H) @ model.Phi)
    assert nilpotency_residual(E) <= 1e-12
    # every block's error vanishes after n_j + 1 steps
    for j in range(model.ny):
        rows = model.prediction_rows(j)
        blk = np.linalg.matrix_power(E[rows, rows], model.n[j] + 1)
        assert np.max(np.abs(blk)) <= 1e-12 * max(1.0, np.max(np.abs(L[rows, j])) ** 2)
        assert L[rows.start, j] == 1.0  # the measurement replaces Ym(k|k)


def test_small_model_is_nilpotent_to_rounding():
    model = DualModel.from_plant(CASE2, 6, slow=[0.9])
    E = error_dynamics(model, deadbeat(model))
    assert np.max(np.abs(np.linalg.matrix_power(E, model.nx))) <= 1e-12


@pytest.mark.parametrize("name", ["case2_exact_n30", "third_exact_n10", "full_row_n3"])
def test_deadbeat_gain_is_the_ackermann_solution(name):
    """L = Phi^n e_(n+1) (filter form of Ackermann's formula with O = I, eq. 2.17)."""
    model = MODELS[name]()
    expected = np.linalg.matrix_power(model.Phi, model.nx - 1)[:, -1]
    np.testing.assert_allclose(deadbeat(model)[:, 0], expected, rtol=1e-10, atol=1e-12)


def test_dmc_model_deadbeat_is_the_dmc_observer():
    model = MODELS["dmc_n12"]()
    np.testing.assert_array_equal(deadbeat(model), dmc(model))
    np.testing.assert_array_equal(dmc(model), np.ones((model.nx, 1)))


def test_first_order_gain_is_the_slow_mode_step():
    """A2 = 1 - a q^-1: L_i = 1 + a + .. + a^(i-1)."""
    a = 0.8
    model = DualModel.from_plant(CASE2, 9, slow=[a])
    expected = np.cumsum(a ** np.arange(10))
    np.testing.assert_allclose(deadbeat(model)[:, 0], expected, rtol=1e-14)


def test_steady_state_model():
    """The steady-state state (eq. 2.14) is unobservable: its eigenvalue 1 stays, but the
    prediction block is deadbeat and consistent errors die out in n + 1 steps."""
    G = plants.tf([1.0], [1.0, 1.0], Ts=0.3)
    model = DualModel.exact(G, 8, steady_state=True)
    L = deadbeat(model)
    E = error_dynamics(model, L)
    rows = model.prediction_rows(0)
    ss = model.ss_index(0)
    a = np.exp(-0.3)
    assert L[ss, 0] == pytest.approx(1.0 / (1.0 - a))  # lim L_i = 1 / A2(1)
    assert np.max(np.abs(np.linalg.matrix_power(E[rows, rows], 9))) <= 1e-12
    assert np.max(np.abs(np.linalg.eigvals(E))) == pytest.approx(1.0, abs=1e-6)
    # a consistent error: e_ss equals the limit of the predictions' continuation
    rng = np.random.default_rng(0)
    e_pred = rng.normal(size=9)
    limit = e_pred[-1] + (e_pred[-1] - e_pred[-2]) * a / (1.0 - a)
    e = np.concatenate([e_pred, [limit]])
    np.testing.assert_allclose(np.linalg.matrix_power(E, model.nx) @ e, 0.0, atol=1e-12)


def test_deadbeat_observer_in_the_simulation():
    """With the exact plant the deadbeat estimate stays the true state: nominal response."""
    model = DualModel.exact(CASE2, 12)
    ctrl = design.unconstrained(model, 10, 1)
    ref = simulate(ctrl, 60, plant=CASE2, observer="none")
    db = simulate(ctrl, 60, plant=CASE2, observer=deadbeat(model))
    np.testing.assert_allclose(db.y, ref.y, atol=1e-9)


def test_errors_name_the_argument():
    with pytest.raises(WorkbenchError, match=r"^model:"):
        deadbeat(np.eye(3))
    integ = DualModel.from_step(THIRD.step(12), 10, [2.0, -1.0], steady_state=True)
    with pytest.raises(WorkbenchError, match=r"^model:.*steady-state"):
        deadbeat(integ)
