"""Deadbeat and DMC observer gains of the dual model (workbench.estimation.observers)."""

from __future__ import annotations

import numpy as np
import pytest

from studies.cases import WOOD_BERRY
from workbench import design
from workbench.base.errors import WorkbenchError
from workbench.estimation import deadbeat, dmc, error_dynamics
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.simulation import simulate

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


EPS = float(np.finfo(float).eps)


def power_residual(E: np.ndarray, G: np.ndarray, m: int) -> tuple[float, float]:
    """``max |E^m|`` computed in floating point, and the rounding bound it must stay under.

    For a nilpotent ``E`` (index <= m) the exact ``E^m`` is 0.  Rounding in forming ``E``
    and in each of the ``m`` products is a perturbation ``dE`` with
    ``||dE||_inf <= eps * ||G||_inf``, ``G = |I - L H| |Phi|`` (the absolute values the
    entries of ``E`` are summed from).  To first order
    ``(E + dE)^m - E^m = sum_k E^k dE E^(m-1-k)``, so
    ``max |E^m| <= m * eps * s^2 * ||G||_inf`` with the transient growth
    ``s = max_(k <= m) ||E^k||_inf`` (>= 1): the tolerance is ``eps x cond x n`` with
    ``cond = s^2 ||G||`` -- independent of the BLAS kernel, unlike a fixed ``1e-12``
    (which a fresh AMD machine exceeded: 1.12e-12 for case2_exact_n30).
    """
    n = E.shape[0]
    P = np.eye(n)
    s = 1.0
    for _ in range(m):
        P = E @ P
        s = max(s, float(np.linalg.norm(P, np.inf)))
    return float(np.max(np.abs(P))), m * EPS * s * s * float(np.linalg.norm(G, np.inf))


def rounding_scale(model, L: np.ndarray) -> np.ndarray:
    """``G = |I - L H| |Phi|``: entrywise the sums whose rounding perturbs ``E``."""
    return np.abs(np.eye(model.nx) - L @ model.H) @ np.abs(model.Phi)


@pytest.mark.parametrize("name", list(MODELS))
def test_deadbeat_error_dynamics_are_nilpotent(name):
    model = MODELS[name]()
    L = deadbeat(model)
    assert L.shape == (model.nx, model.ny)
    E = error_dynamics(model, L)
    np.testing.assert_allclose(E, (np.eye(model.nx) - L @ model.H) @ model.Phi)
    G = rounding_scale(model, L)
    res, tol = power_residual(E, G, model.nx)
    assert res <= tol
    # every block's error vanishes after n_j + 1 steps (same bound on the block)
    for j in range(model.ny):
        rows = model.prediction_rows(j)
        res, tol = power_residual(E[rows, rows], G[rows, rows], model.n[j] + 1)
        assert res <= tol
        assert L[rows.start, j] == 1.0  # the measurement replaces Ym(k|k)


def test_nilpotency_bound_rejects_a_non_deadbeat_gain():
    """The bound discriminates: the DMC gain on the exact model is not deadbeat, and a
    deadbeat gain perturbed by 1e-5 (relative) already leaves E^nx above the bound (by
    about 100x; 1e-6 gives about 10x)."""
    model = MODELS["case2_exact_n30"]()
    for L in (dmc(model), deadbeat(model) * (1 + 1e-5)):
        res, tol = power_residual(error_dynamics(model, L), rounding_scale(model, L), model.nx)
        assert res > tol


def test_small_model_is_nilpotent_to_rounding():
    model = DualModel.from_plant(CASE2, 6, slow=[0.9])
    L = deadbeat(model)
    res, tol = power_residual(error_dynamics(model, L), rounding_scale(model, L), model.nx)
    assert res <= tol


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
    G = rounding_scale(model, L)
    res, tol = power_residual(E[rows, rows], G[rows, rows], 9)
    assert res <= tol
    assert np.max(np.abs(np.linalg.eigvals(E))) == pytest.approx(1.0, abs=1e-6)
    # a consistent error: e_ss equals the limit of the predictions' continuation
    rng = np.random.default_rng(0)
    e_pred = rng.normal(size=9)
    limit = e_pred[-1] + (e_pred[-1] - e_pred[-2]) * a / (1.0 - a)
    e = np.concatenate([e_pred, [limit]])
    # same first-order rounding bound as power_residual, times ||e||_inf
    _, tol = power_residual(E, G, model.nx)
    np.testing.assert_allclose(np.linalg.matrix_power(E, model.nx) @ e, 0.0,
                               atol=tol * float(np.max(np.abs(e))))


def test_deadbeat_observer_in_the_simulation():
    """With the exact plant the deadbeat estimate stays the true state: nominal response."""
    model = DualModel.exact(CASE2, 12)
    ctrl = design.unconstrained(model, 10, 1)
    ref = simulate(ctrl, CASE2, 60, observer="none")
    db = simulate(ctrl, CASE2, 60, observer=deadbeat(model))
    np.testing.assert_allclose(db.y, ref.y, atol=1e-9)


def test_errors_name_the_argument():
    with pytest.raises(WorkbenchError, match=r"^model:"):
        deadbeat(np.eye(3))
    integ = DualModel.from_step(THIRD.step(12), 10, [2.0, -1.0], steady_state=True)
    with pytest.raises(WorkbenchError, match=r"^model:.*steady-state"):
        deadbeat(integ)
