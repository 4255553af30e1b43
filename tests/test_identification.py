"""Identification library (thesis ch. 3): PRBS, BLS, LRPI, DMEKF, observability, order."""

from __future__ import annotations

import numpy as np
import pytest

from studies import ch3_case as case
from workbench.base.errors import WorkbenchError
from workbench.identification import (
    Tuning,
    augmented_observability,
    bls,
    dmekf,
    free_response_states,
    functions,
    lrpi,
    model_step,
    prbs,
    select_order,
    simulate_io,
)
from workbench.identification.excitation import TAPS, mls_bits
from workbench.identification.pseudo_inverse import predictions
from workbench.model import plants


def _dual_plant(h, r):
    """A discrete plant that is exactly an absolute-form dual model (n = len(h) - 1, nr = 1)."""
    n = len(h) - 1
    num = np.zeros(n + 3)
    for i in range(1, n + 1):  # sum_{i<=n} h_i q^-i (1 - r q^-1) + h_{n+1} q^-(n+1)
        num[i] += h[i - 1]
        num[i + 1] -= r * h[i - 1]
    num[n + 1] += h[n]
    return plants.dtf(num, [1.0, -r])


# ------------------------------------------------------------------------------- PRBS
def test_prbs_is_reproducible_and_seeded():
    a = prbs(300, seed=4, hold=3)
    assert np.array_equal(a, prbs(300, seed=4, hold=3))
    assert not np.array_equal(a, prbs(300, seed=5, hold=3))
    r = prbs(300, seed=4, hold=3, kind="random")
    assert np.array_equal(r, prbs(300, seed=4, hold=3, kind="random"))


@pytest.mark.parametrize("order", [3, 5, 7, 10])
def test_mls_is_balanced_over_one_period_and_has_full_period(order):
    period = 2**order - 1
    bits = mls_bits(order, 2 * period, seed=11)
    assert np.array_equal(bits[:period], bits[period:])
    assert bits[:period].sum() - (period - bits[:period].sum()) == 1  # 2^(m-1) ones
    # period is minimal: no proper divisor d of the period repeats the sequence
    for d in range(1, period):
        if period % d == 0:
            assert not np.array_equal(bits[:period - d], bits[d:period])


def test_prbs_levels_hold_and_balance():
    u = prbs(127 * 4, amplitude=0.5, offset=2.0, hold=4, order=7, seed=0)
    assert set(np.unique(u)) == {1.5, 2.5}
    runs = np.diff(np.flatnonzero(np.diff(u) != 0))
    assert runs.min() >= 4
    assert abs(np.mean(u) - 2.0) <= 0.5 / 127 + 1e-12  # one bit of imbalance


def test_prbs_taps_give_maximal_length():
    for order in (2, 4, 6, 8, 9, 11, 12):
        period = 2**order - 1
        bits = mls_bits(order, period, seed=0)
        assert bits.sum() == 2 ** (order - 1), order
    assert set(TAPS) >= set(range(2, 21))


@pytest.mark.parametrize("kwargs,name", [
    (dict(N=0), "N"), (dict(N=10, hold=0), "hold"), (dict(N=10, amplitude=0.0), "amplitude"),
    (dict(N=10, kind="gauss"), "kind"), (dict(N=10, order=40), "order"),
    (dict(N=10, seed=-1), "seed"),
])
def test_prbs_bad_input_names_argument(kwargs, name):
    with pytest.raises(WorkbenchError, match=name):
        prbs(**kwargs)


# -------------------------------------------------------------------------------- BLS
def test_bls_recovers_exact_arx_model():
    plant = plants.dtf([0.0, 0.1, 0.05], [1.0, -1.2, 0.35])
    d = simulate_io(plant, prbs(200, hold=2, seed=3))
    m = bls(d.u, d.y, na=2, nb=1, delay=1)
    np.testing.assert_allclose(m.params, [-1.2, 0.35, 0.1, 0.05], atol=1e-10)
    np.testing.assert_allclose(m.step(40), plant.step(40), atol=1e-10)
    assert m.cov.shape == (4, 4) and np.all(np.diag(m.cov) >= 0)
    lo, hi = m.interval()
    assert np.all(lo <= m.params) and np.all(m.params <= hi)


def test_bls_covariance_matches_the_spread_over_noise_realisations():
    est = []
    for s in range(30):  # equation-error noise: y(k) = 0.7 y(k-1) + 0.2 u(k-1) + e(k)
        u = prbs(300, seed=s, kind="random")
        e = 0.05 * np.random.default_rng(100 + s).standard_normal(u.size)
        y = np.zeros_like(u)
        for k in range(1, u.size):
            y[k] = 0.7 * y[k - 1] + 0.2 * u[k - 1] + e[k]
        est.append(bls(u, y, 1, 0, 1))
    a = np.array([m.a[0] for m in est])
    sd_pred = np.mean([np.sqrt(m.cov[0, 0]) for m in est])
    assert abs(a.mean() + 0.7) < 3 * sd_pred
    assert 0.5 < a.std() / sd_pred < 1.6


def test_bls_bad_input_names_argument():
    u = prbs(50, seed=0)
    with pytest.raises(WorkbenchError, match="na"):
        bls(u, u, -1, 1)
    with pytest.raises(WorkbenchError, match="y"):
        bls(u, u[:-1], 1, 1)
    with pytest.raises(WorkbenchError, match="u"):
        bls(np.ones(50), np.ones(50), 1, 1)  # constant input: not exciting


# ------------------------------------------------------------------------------- LRPI
def test_lrpi_with_N2_1_is_bls():
    d = case.experiment(noisy=True)
    b = bls(d.u, d.y, 1, 1, 1)
    l1 = lrpi(d.u, d.y, 1, 1, 1, N2=1)
    np.testing.assert_allclose(l1.params, b.params, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.sort(np.abs(l1.residuals)), np.sort(np.abs(b.residuals)),
                               atol=1e-12)


def test_lrpi_recovers_exact_arx_for_any_horizon():
    plant = plants.dtf([0.0, 0.1, 0.05], [1.0, -1.2, 0.35])
    d = simulate_io(plant, prbs(200, hold=2, seed=3))
    for N2 in (2, 5):
        m = lrpi(d.u, d.y, 2, 1, 1, N2=N2)
        np.testing.assert_allclose(m.params, [-1.2, 0.35, 0.1, 0.05], atol=1e-8)


def test_lrpi_minimises_its_multistep_criterion_and_jacobian_is_exact():
    from workbench.identification.pseudo_inverse import _origins, _predict

    d = case.experiment(noisy=False)
    b = bls(d.u, d.y, 1, 1, 1)
    l2 = lrpi(d.u, d.y, 1, 1, 1, N2=2)
    origins = _origins(d.u.size, 1, 1, 1, 2)  # k = t0 - 1 .. N - 1 - N2, t0 = 2

    def J(model):
        Yh = predictions(model, d.u, d.y, 2)
        Y = np.array([d.y[origins + j] for j in (1, 2)])
        return float(np.sum((Y - Yh) ** 2))

    assert J(l2) == pytest.approx(float(l2.residuals @ l2.residuals), rel=1e-12)
    assert J(l2) < J(b)
    assert not np.allclose(l2.params, b.params, atol=1e-3)
    # the analytic Jacobian of the predictor against central differences
    origins = _origins(d.u.size, 1, 1, 1, 3)
    p = l2.params
    _, D = _predict(p, d.u, d.y, 1, 1, 1, 3, origins, True)
    eps = 1e-6
    for i in range(p.size):
        dp = np.zeros_like(p)
        dp[i] = eps
        hi, _ = _predict(p + dp, d.u, d.y, 1, 1, 1, 3, origins, False)
        lo, _ = _predict(p - dp, d.u, d.y, 1, 1, 1, 3, origins, False)
        for j in range(3):
            np.testing.assert_allclose(D[j][:, i], (hi[j] - lo[j]) / (2 * eps), atol=1e-7)


def test_lrpi_bad_input_names_argument():
    u = prbs(50, seed=0)
    with pytest.raises(WorkbenchError, match="N2"):
        lrpi(u, u, 1, 1, N2=0)
    with pytest.raises(WorkbenchError, match="N1"):
        lrpi(u, u, 1, 1, N2=2, N1=3)


# ------------------------------------------------------------------------ CasADi Jacobian
@pytest.mark.parametrize("n,nr", [(1, 1), (4, 1), (8, 1), (5, 2)])
def test_casadi_M_equals_central_difference(n, nr):
    fun = functions(n, nr)
    rng = np.random.default_rng(n + 10 * nr)
    X = rng.standard_normal(n + 1)
    Th = rng.standard_normal(n + 1 + nr)
    u = 0.7
    M = np.array(fun.M(X, Th, u))
    assert M.shape == (n + 1, n + 1 + nr)
    eps = 1e-6
    fd = np.zeros_like(M)
    for j in range(Th.size):
        d = np.zeros_like(Th)
        d[j] = eps
        g1 = np.array(fun.g(X, Th + d, u)).ravel()
        g0 = np.array(fun.g(X, Th - d, u)).ravel()
        fd[:, j] = (g1 - g0) / (2 * eps)
    np.testing.assert_allclose(M, fd, atol=1e-7)
    # the structure printed under eq. 3.4: [u I | x_(n+2-i) in the last row]
    np.testing.assert_allclose(M[:, : n + 1], u * np.eye(n + 1), atol=1e-15)
    for i in range(nr):
        assert M[n, n + 1 + i] == pytest.approx(X[n - i])
    # full augmented Jacobian F against central differences too
    Z = np.concatenate([X, Th])
    F = np.array(fun.F(Z, u))
    for j in range(Z.size):
        d = np.zeros_like(Z)
        d[j] = eps
        col = (np.array(fun.f(Z + d, u)) - np.array(fun.f(Z - d, u))).ravel() / (2 * eps)
        np.testing.assert_allclose(F[:, j], col, atol=1e-7)


def test_functions_are_built_once_per_order():
    assert functions(6, 1) is functions(6, 1)
    fun = functions(6, 1)
    assert fun.accum(123) is fun.accum(123)


# ---------------------------------------------------------------------------------- DMEKF
@pytest.fixture(scope="module")
def noisefree_n8():
    d = case.experiment(noisy=False)
    return d, dmekf(d.u, d.y, 8, tuning=case.STABILISED)


def test_dmekf_converges_on_noise_free_thesis_example(noisefree_n8):
    _, res = noisefree_n8
    assert res.finite
    assert abs(res.r[0] - case.SLOW_POLE) < 0.05  # r -> slow pole neighbourhood (0.8187)
    assert case.rmse(res.step(case.HORIZON)) < 0.02
    assert not res.projected[50:].any()  # the safeguard is only active in the transient


def test_dmekf_engines_agree(noisefree_n8):
    d, res = noisefree_n8
    ref = dmekf(d.u, d.y, 8, tuning=case.STABILISED, engine="loop")
    np.testing.assert_allclose(ref.Z, res.Z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref.P, res.P, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ref.projected, res.projected)


def test_dmekf_initialisation_follows_the_thesis(noisefree_n8):
    d, res = noisefree_n8
    m = 9
    np.testing.assert_allclose(res.Z_prior[0, :m], d.y[0])
    np.testing.assert_allclose(res.Z_prior[0, m:2 * m], 0.0)
    assert res.Z_prior[0, -1] == 0.6


def test_dmekf_covariance_stays_symmetric_psd_and_gives_intervals(noisefree_n8):
    _, res = noisefree_n8
    np.testing.assert_allclose(res.P, res.P.T, atol=1e-14)
    assert np.linalg.eigvalsh(res.P).min() > -1e-12 * np.abs(res.P).max()
    lo, hi = res.interval(0.95)
    assert np.all(lo <= res.Theta) and np.all(res.Theta <= hi)
    slo, shi = res.step_interval(30)
    S = res.step(30)
    assert slo.shape == (30,) and np.all(slo <= S + 1e-15) and np.all(S <= shi + 1e-15)


def test_dmekf_exact_model_class_is_identified():
    h, r = np.array([0.05, 0.15, 0.2, 0.15]), 0.8
    plant = _dual_plant(h, r)
    d = simulate_io(plant, prbs(400, hold=3, seed=2))
    res = dmekf(d.u, d.y, 3, tuning=case.STABILISED)
    np.testing.assert_allclose(res.h, h, atol=3e-3)
    assert res.r[0] == pytest.approx(r, abs=3e-3)
    # the estimated DualModel reproduces the estimated step response
    np.testing.assert_allclose(res.model().step(20)[:, 0, 0], res.step(20), atol=1e-12)


def test_dmekf_noisy_intervals_cover_true_step_response():
    d = case.experiment(noisy=True)
    res = dmekf(d.u, d.y, 8, tuning=case.tuning_for(case.STABILISED, True))
    lo, hi = res.step_interval(case.HORIZON)
    inside = np.mean((case.TRUE_STEP >= lo) & (case.TRUE_STEP <= hi))
    assert inside > 0.8


def test_plain_ekf_fails_where_the_stated_tuning_converges():
    """REPRODUCTION.md: the plain EKF (standard update, R ~ 0, Q = 0) becomes over-confident."""
    plain_bad = stab_ok = 0
    for s in range(5):
        d = case.experiment(noisy=True, prbs_seed=s, noise_seed=1000 + s)
        plain = dmekf(d.u, d.y, 8, tuning=Tuning(joseph=False, R=1e-6 * case.NOISE_STD**2))
        with np.errstate(all="ignore"):
            err = case.rmse(plain.step(case.HORIZON)) if plain.finite else np.inf
        plain_bad += bool(not plain.finite or np.nanmax(plain.Theta_path[:, -1]) > 1.0
                          or err > 1.0)
        stab = dmekf(d.u, d.y, 8, tuning=case.tuning_for(case.STABILISED, True))
        stab_ok += bool(abs(stab.r[0] - case.SLOW_POLE) < 0.05
                        and case.rmse(stab.step(case.HORIZON)) < 0.05)
    assert plain_bad >= 4
    assert stab_ok >= 4  # phase 3 ends at RMSE 0.079 (the study's robustness table: 19 / 20)


def test_free_response_states_first_state_is_output():
    d = case.experiment(noisy=False)
    X = free_response_states(case.PROCESS, d.u, 4)
    np.testing.assert_allclose(X[:, 0], d.y, atol=1e-12)
    # x_(i+1)(k) = x_(i+2)(k-1) + h_(i+1) u(k-1): the dual-model shift (eq. 2.16)
    h = case.PROCESS.impulse(5)
    np.testing.assert_allclose(X[1:, :-1], X[:-1, 1:] + np.outer(d.u[:-1], h[:-1]), atol=1e-12)


def test_model_step_is_impulse_then_geometric_tail():
    S = model_step([0.1, 0.2, 0.5], 1, 1, 5)
    np.testing.assert_allclose(np.diff(np.concatenate([[0], S])), [0.1, 0.2, 0.1, 0.05, 0.025])


@pytest.mark.parametrize("call,name", [
    (lambda u, y: dmekf(u, y[:-1], 2), "y"),
    (lambda u, y: dmekf(u, y, -1), "n"),
    (lambda u, y: dmekf(u, y, 2, engine="gpu"), "engine"),
    (lambda u, y: dmekf(u, y, 2, tuning={"R": 1}), "tuning"),
    (lambda u, y: dmekf(u, np.zeros_like(y), 2), "y"),
    (lambda u, y: dmekf(u, y, 2, nr=3, tuning=Tuning(project=True)), "project"),
    (lambda u, y: Tuning(R=-1.0), "R"),
    (lambda u, y: Tuning(P0=(1.0, 100.0)), "P0"),
    (lambda u, y: Tuning(P0=(1.0, 0.0, 1.0)), "P0"),
    (lambda u, y: Tuning(Q_X=-1.0), "Q_X"),
    (lambda u, y: Tuning(X0="random"), "X0"),
    (lambda u, y: dmekf(u, y, 2).interval(1.5), "level"),
    (lambda u, y: simulate_io(case.PROCESS, u, noise_std=0.1), "seed"),
    (lambda u, y: simulate_io(case.PROCESS, u, noise_std=-0.1), "noise_std"),
    (lambda u, y: model_step([1.0, 2.0], 3, 1, 5), "Theta"),
])
def test_dmekf_bad_input_names_argument(call, name):
    d = case.experiment(noisy=False)
    with pytest.raises(WorkbenchError, match=name):
        call(d.u[:60], d.y[:60])


# --------------------------------------------------------------------------- observability
@pytest.mark.parametrize("n", [1, 3, 8])
def test_observability_ranks(n):
    h, r = case.PROCESS.impulse(n + 1), [case.SLOW_POLE]
    dim = 2 * (n + 1) + 1
    const = augmented_observability(h, r, 1.0, tol=1e-10)
    assert const.rank == n + 2 and const.dim == dim
    kept, dropped = const.gap
    assert kept > 1e-3 and dropped < 1e-14  # a clean gap: the rank does not hang on tol
    frozen = augmented_observability(h, r, 0.5, X0=np.linspace(-1, 1, n + 1), frozen=True)
    assert frozen.rank == n + 2
    rows = 2 * dim + 40
    varying = augmented_observability(h, r, prbs(rows, hold=5, seed=0), rows=rows, tol=1e-10)
    assert varying.rank == dim
    assert varying.singular_values[-1] / varying.singular_values[0] > 1e-4


def test_observability_zero_input_and_bad_input():
    h, r = case.PROCESS.impulse(4), [case.SLOW_POLE]
    assert augmented_observability(h, r, 0.0).rank == 4  # only the n + 1 states
    with pytest.raises(WorkbenchError, match="tol"):
        augmented_observability(h, r, 1.0, tol=2.0)
    with pytest.raises(WorkbenchError, match="rows"):
        augmented_observability(h, r, 1.0, rows=3)
    with pytest.raises(WorkbenchError, match="u"):
        augmented_observability(h, r, [1.0, 2.0])
    with pytest.raises(WorkbenchError, match="X0"):
        augmented_observability(h, [1.0], 1.0)


# ---------------------------------------------------------------------------- order
def test_order_selection_finds_the_exact_order_after_convergence():
    h, r = np.array([0.05, 0.15, 0.2, 0.15]), 0.8  # exact dual model with n = 3
    d = simulate_io(_dual_plant(h, r), prbs(400, hold=3, seed=0))
    sel = select_order(d.u, d.y, range(1, 7), tuning=case.STABILISED, skip=200)
    assert sel.best_n >= 3
    J = dict(zip(sel.n.tolist(), sel.residual, strict=True))
    assert J[3] < 0.3 * J[2] < 0.3 * J[1]
    assert sel.result(3).n == 3


def test_order_selection_noise_free_thesis_example_is_sensible():
    d = case.experiment(noisy=False)
    sel = select_order(d.u, d.y, range(1, 13), tuning=case.STABILISED)
    assert sel.best_n >= 7  # past the knee of Fig. 3.3 (largest drop n = 6 -> 7)
    assert np.all(np.isfinite(sel.residual))


def test_order_selection_bad_input_names_argument():
    d = case.experiment(noisy=False)
    with pytest.raises(WorkbenchError, match="n_range"):
        select_order(d.u, d.y, [])
    with pytest.raises(WorkbenchError, match="skip"):
        select_order(d.u, d.y, [1], skip=-1)
    with pytest.raises(WorkbenchError, match="n:"):
        select_order(d.u, d.y, [1]).result(5)


def test_the_thesis_tuning_lives_in_studies_and_equals_the_ch3_case():
    """The Fig. 3.1 setting is thesis data (studies/cases.py); the library's default
    ``Tuning()`` is a documented neutral one that happens to coincide with it."""
    import workbench.identification as ident
    from studies import ch3_case
    from studies.cases import THESIS_TUNING

    assert not hasattr(ident, "THESIS_TUNING")
    assert THESIS_TUNING == ch3_case.THESIS
    assert THESIS_TUNING == Tuning()  # the default: a change of it must be deliberate
