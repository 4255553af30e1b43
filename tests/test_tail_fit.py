"""Slow-mode tail fits of sec. 2.6-2.7 (workbench.identification.tail)."""

from __future__ import annotations

import numpy as np
import pytest

from tests import tolerances
from workbench.base.errors import WorkbenchError
from workbench.identification.tail import (
    METHODS,
    _oe_residual_and_jac,
    _regressors,
    add_noise,
    fit_tail,
    scan_n,
    simulate_tail,
    suggest_n,
)
from workbench.model import plants

FAST = [1.0, 1.0, 1.0]
CASE1 = plants.tf([1.0], np.polymul([1.0, 0.2], FAST), Ts=0.2)
CASE2 = plants.tf([1.0], np.polymul([1.0, -0.2], FAST), Ts=0.2)
FIRST = plants.dtf([0.0, 0.3], [1.0, -0.85])  # S_k = 0.85 S_{k-1} + 0.3 exactly
SECOND = plants.dtf([0.0, 0.3, 0.1], [1.0, -1.2, 0.35])
#: Clarabel's gap / feasibility tolerance in ``tail._fit_slope`` (QR-whitened variables w).
SLOPE_QP_TOL = 1e-14


def fit_tol(S, n: int, order: int, method: str) -> float:
    """Error bound on the fitted ``(a, b)`` of an exact tail (every method hits the same fit).

    ``tolerances.lstsq`` of the equation-error regression (``10 m eps cond(Phi) ||p||``;
    OE starts from it and stops at a zero residual); the slope QP is solved in whitened
    variables ``w`` to ``SLOPE_QP_TOL``, and ``p = p_ls + R^-1 w`` maps that through
    ``1 / sigma_min(Phi)``.
    """
    Phi, y = _regressors(S, n, S.size, order)
    p = np.linalg.lstsq(Phi, y, rcond=None)[0]
    tol = tolerances.lstsq(Phi, p)
    if method == "slope":
        tol += tolerances.SAFETY * SLOPE_QP_TOL / np.linalg.svd(Phi, compute_uv=False)[-1]
    return tol


def response_tol(S, p_tol: float, pole: float, order: int = 1) -> float:
    """Error bound on a response simulated from ``(a, b)`` off by ``p_tol``: each step adds
    ``p_tol (order |S| + 1)``, summed geometrically by the slowest pole, plus the rounding
    of the recursion itself."""
    scale = float(np.max(np.abs(S)))
    return (p_tol * (order * scale + 1.0) / (1.0 - abs(pole))
            + tolerances.rounding(S.size, scale, 1.0 / (1.0 - abs(pole))))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("n", [1, 5, 20])
def test_exact_recovery_of_a_first_order_tail(method, n):
    S = FIRST.step(80)
    fit = fit_tail(S, n, method=method)
    tol = fit_tol(S, n, 1, method)  # 2e-12 (n = 1) .. 4e-11 (n = 20, cond 293)
    assert fit.a[0] == pytest.approx(0.85, abs=tol)
    assert fit.b == pytest.approx(0.3, abs=tol)
    np.testing.assert_allclose(fit.A2, [1.0, -0.85], atol=tol)
    np.testing.assert_allclose(fit.B, [0.0, 0.3], atol=tol)
    y_tol = response_tol(S, tol, 0.85)
    np.testing.assert_allclose(fit.fitted, S[n:], atol=y_tol)
    assert fit.rms < y_tol and fit.ee_rms < y_tol
    assert fit.gain == pytest.approx(2.0, abs=tol * (1 + 2.0) / (1 - 0.85))  # b / (1 - a)
    assert (fit.n, fit.N, fit.order, fit.method) == (n, 80, 1, method)
    np.testing.assert_array_equal(fit.k, np.arange(n + 1, 81))


@pytest.mark.parametrize("method", METHODS)
def test_exact_recovery_of_a_second_order_tail(method):
    S = SECOND.step(80)
    fit = fit_tail(S, 10, order=2, method=method)
    tol = fit_tol(S, 10, 2, method)  # cond(Phi) = 1.4e5: 3e-8
    np.testing.assert_allclose(fit.a, [1.2, -0.35], atol=tol)
    assert fit.b == pytest.approx(0.4, abs=tol)
    # simple roots of z^2 - 1.2 z + 0.35: |dz| <= tol (1 + |z|) / |p'(z)|, p'(z) = +-0.2
    pole_tol = tolerances.root_tol([1.0, -1.2, 0.35], tol)
    np.testing.assert_allclose(np.sort(fit.poles.real), [0.5, 0.7], atol=float(pole_tol.max()))


def test_third_order_fit_recovers_the_plant_poles():
    """The exact ZOH plant of order 3 obeys a third-order recursion under a unit step."""
    S = CASE1.step(120)
    fit = fit_tail(S, 30, order=3, method="ee")
    expected = np.sort_complex(CASE1.discrete_poles(0.2)[0])
    tol = fit_tol(S, 30, 3, "ee")  # cond(Phi) = 5.4e4
    pole_tol = tolerances.root_tol(fit.A2, tol).max()  # the three poles lie within 0.2
    np.testing.assert_allclose(np.sort_complex(fit.poles), expected, atol=pole_tol)
    assert fit.ee_rms < tol * (3 * np.max(np.abs(S)) + 1)  # one equation's residual


def test_case2_reproduces_the_printed_fit():
    """Sec. 2.7.2 (p. 32): A = 1 - 1.0408 q^-1, B = 0.2019 q^-1 (output error, n = 30, N = 120)."""
    fit = fit_tail(CASE2.step(120), 30, order=1, method="oe", N=120)
    assert round(fit.a[0], 4) == 1.0408
    assert round(fit.b, 4) == 0.2019


def test_equation_error_and_output_error_minimise_their_own_residual():
    S = CASE2.step(120)
    ee, oe = fit_tail(S, 30, method="ee"), fit_tail(S, 30, method="oe")
    assert oe.rms < ee.rms  # output error is what OE minimises
    assert ee.ee_rms < oe.ee_rms  # equation error is what BLS minimises
    assert abs(ee.b - oe.b) > 1e-3  # they differ at the printed precision
    assert round(ee.b, 4) != 0.2019


@pytest.mark.parametrize("plant", [CASE1, CASE2, SECOND])
@pytest.mark.parametrize("order", [1, 2])
def test_slope_fit_satisfies_continuity_and_slope(plant, order):
    S = plant.step(120)
    n = 30
    fit = fit_tail(S, n, order=order, method="slope")
    # continuity: the fitted response is the model simulated from the data anchor S(n) = S_n
    # (the same lfilter recursion of 120 - n steps: only its rounding may differ)
    np.testing.assert_allclose(fit.fitted, simulate_tail(fit.a, fit.b, S[n - order: n], 120 - n),
                               rtol=0, atol=response_tol(S[n:], 0.0, max(abs(fit.poles))))
    # slope at the division point: S(n+1) - S(n) = S_{n+1} - S_n, to the QP's tolerance
    # (whitened variables: mapped back through cond(Phi)) plus the regression's rounding
    Phi, _ = _regressors(S, n, 120, order)
    cond = np.linalg.cond(Phi)
    slope_err = (fit.fitted[0] - S[n - 1]) - (S[n] - S[n - 1])
    assert abs(slope_err) <= (tolerances.rounding(Phi.shape[0], max(1.0, abs(S[n])), cond)
                              + tolerances.SAFETY * SLOPE_QP_TOL * cond)
    assert fit.status.startswith("optimal")


def test_slope_fit_is_the_equality_constrained_least_squares_solution():
    """Cross-check against eliminating b with the constraint (b = S_31 - a S_30)."""
    S = CASE1.step(120)
    n = 30
    fit = fit_tail(S, n, method="slope")
    x, y = S[n - 1: 119] - S[n - 1], S[n:120] - S[n]
    a = float(x @ y / (x @ x))
    tol = fit_tol(S, n, 1, "slope")  # the QP and the closed form solve the same problem
    assert fit.a[0] == pytest.approx(a, abs=tol)
    assert fit.b == pytest.approx(S[n] - a * S[n - 1], abs=tol * (1 + abs(S[n - 1])))


def test_oe_jacobian_matches_finite_differences():
    S = CASE1.step(120)
    anchor, y = S[28:30], S[30:120]
    p = np.array([1.5, -0.55, 0.2])
    r0, J = _oe_residual_and_jac(p, anchor, y)
    # central differences: truncation h^2 |d3r/dp3| and cancellation eps |r| / h ~ 1e-8 |r|;
    # rtol 1e-5 leaves room for the former, a wrong column is off by O(1) (not a rounding bound)
    h = 1e-7
    for j in range(3):
        dp = np.zeros(3)
        dp[j] = h
        up = _oe_residual_and_jac(p + dp, anchor, y)[0]
        down = _oe_residual_and_jac(p - dp, anchor, y)[0]
        np.testing.assert_allclose(J[:, j], (up - down) / (2 * h), rtol=1e-5, atol=1e-6)


def test_dual_model_of_the_fit():
    """theta = S_1..S_{n+1}, r from A2 Delta; exact plant for a pure first-order tail."""
    S = FIRST.step(60)
    fit = fit_tail(S, 10)
    model = fit.dual_model(Ts=1.0)
    assert model.nx == 11 and model.Ts == 1.0
    np.testing.assert_array_equal(model.theta[:, 0], S[:11])  # a copy of the data
    tol = fit_tol(S, 10, 1, "oe")
    np.testing.assert_allclose(model.r[0], [1.85, -0.85], atol=2 * tol)  # A2 (1 - q^-1)
    # 60 steps of an 11-state product: each step's rounding, summed by the pole 0.85
    np.testing.assert_allclose(model.step(60)[:, 0, 0], S,
                               atol=response_tol(S, 2 * tol, 0.85) * model.nx)


def test_scan_and_suggest_n():
    S = FIRST.step(80)
    scan = scan_n(S, range(1, 40))
    tols = [fit_tol(S, n, 1, "oe") for n in range(1, 40)]  # grows with cond(Phi(n))
    np.testing.assert_array_less(np.abs(scan.a[:, 0] - 0.85), tols)
    assert suggest_n(scan) == 1
    assert scan.at(7).n == 7
    with pytest.raises(KeyError):
        scan.at(70)
    # Case 1: the AR estimate settles after the fast mode has decayed (sec. 2.6.4: n > 25)
    case1 = scan_n(CASE1.step(120), range(1, 61))
    assert 15 <= suggest_n(case1, rtol=3e-3) <= 35
    assert suggest_n(case1, rtol=1e-3, window=5) is not None


def test_seeded_noise_is_reproducible():
    S = CASE1.step(120)
    a1, a2 = add_noise(S, 0.1, seed=3), add_noise(S, 0.1, seed=3)
    np.testing.assert_array_equal(a1, a2)
    assert not np.array_equal(a1, add_noise(S, 0.1, seed=4))
    f1, f2 = fit_tail(a1, 30), fit_tail(a2, 30)
    assert (f1.a[0], f1.b) == (f2.a[0], f2.b)
    noise = add_noise(np.zeros(200_000), 0.1, seed=0)
    assert np.max(np.abs(noise)) <= np.sqrt(0.3)
    # statistical, seeded (PCG64 draws are the same on every platform): the mean's sd is
    # sqrt(0.1 / 2e5) = 7e-4 (5e-3 = 7 sd); the sample variance's relative sd is
    # sqrt((9/5 - 1) / 2e5) = 2e-3 for a uniform law, sqrt(2 / 2e5) = 3e-3 for a normal
    assert np.mean(noise) == pytest.approx(0.0, abs=5e-3)
    assert np.var(noise) == pytest.approx(0.1, rel=0.02)
    assert np.var(add_noise(np.zeros(200_000), 0.1, seed=0, dist="normal")) == pytest.approx(
        0.1, rel=0.02)
    np.testing.assert_array_equal(add_noise(S, 0.0, seed=1), S)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(n=0), "n"),
        (dict(n=2.5), "n"),
        (dict(n=30, order=0), "order"),
        (dict(n=30, method="bls"), "method"),
        (dict(n=30, N=500), "N"),
        (dict(n=119), "N"),
        (dict(n=118, method="slope"), "N"),
    ],
)
def test_bad_input_names_the_argument(kwargs, name):
    with pytest.raises(WorkbenchError, match=rf"^{name}:"):
        fit_tail(CASE1.step(120), **kwargs)


def test_bad_data_names_the_argument():
    with pytest.raises(WorkbenchError, match=r"^S:"):
        fit_tail(np.ones((5, 2)), 1)
    with pytest.raises(WorkbenchError, match=r"^S:"):
        fit_tail([1.0, np.nan, 2.0, 3.0, 4.0], 1)
    with pytest.raises(WorkbenchError, match=r"^S:.*rank"):
        fit_tail(FIRST.step(60), 10, order=2)  # a first-order tail cannot fix 3 parameters
    with pytest.raises(WorkbenchError, match=r"^variance:"):
        add_noise([1.0], -1.0, seed=0)
    with pytest.raises(WorkbenchError, match=r"^seed:"):
        add_noise([1.0], 0.1, seed=None)
    with pytest.raises(WorkbenchError, match=r"^dist:"):
        add_noise([1.0], 0.1, seed=0, dist="cauchy")
    with pytest.raises(WorkbenchError, match=r"^n_values:"):
        scan_n(FIRST.step(20), [])
    with pytest.raises(WorkbenchError, match=r"^anchor:"):
        simulate_tail([0.5, 0.1], 1.0, [0.0], 3)
