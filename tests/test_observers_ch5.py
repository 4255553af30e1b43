"""Chapter 5 observers (workbench.estimation.observers): gains, eq. 5.20, exact poles, Kalman."""

from __future__ import annotations

import json

import mpmath
import numpy as np
import pytest

from studies.cases import WOOD_BERRY
from workbench import design
from workbench.base.errors import SolverError, WorkbenchError
from workbench.base.jsonify import to_json
from workbench.estimation import (
    KINDS,
    beta,
    characteristic_polynomial,
    deadbeat,
    dmc,
    error_dynamics,
    integrator,
    integrator_model,
    kalman,
    lee_morari,
    nfb,
    noise_propagation,
    observer_gain,
    observer_poles,
    observer_report,
    riccati,
)
from workbench.estimation.observers import observer_poles_many
from workbench.model import plants
from workbench.model.dualmodel import DualModel, r_from_A2
from workbench.simulation import simulate

A = np.exp(-0.1)
B = np.exp(-0.05)
PROCESS = plants.tf([1.0], [10.0, 1.0], delay=1.0, Ts=1.0)  # sec. 5.5.3
DIST = plants.tf([1.0], [20.0, 1.0], Ts=1.0)
THIRD = plants.tf([1.0], [15.0, 23.0, 9.0, 1.0], Ts=1.0)
FIRST = plants.dtf([0.0, 0.2], [1.0, -0.8])


@pytest.fixture(scope="module")
def sec553():
    return DualModel.from_plant(PROCESS, 21, slow={"A2": np.convolve([1, -A], [1, -B])})


def first_order(n=20, r2=-0.8):
    return DualModel.from_step(FIRST.step(n + 1), n, r_from_A2([1.0, r2]))


# ------------------------------------------------------------------------ gains
def test_deadbeat_is_the_recursion_of_eq_5_21(sec553):
    r = sec553.r[0]
    k = deadbeat(sec553)[:, 0]
    assert k[0] == 1.0
    for i in range(1, 22):  # k_(i+1) = sum_(j=0..i-1) r_(j+1) k_(i-j)
        expected = sum(r[j] * k[i - 1 - j] for j in range(min(i, r.size)))
        assert k[i] == pytest.approx(expected, rel=1e-14)
    assert k[1] == pytest.approx(1 + A + B, rel=1e-14)
    pr = observer_poles(sec553, k)
    assert pr.spectral_radius == 0.0 and pr.structural_zeros == 22
    E = error_dynamics(sec553, k)
    assert np.max(np.abs(np.linalg.matrix_power(E, 22))) < 1e-10


def test_dmc_integrating_special_cases_of_eq_5_21():
    """Sec. 5.4.3: r1 = 1 gives [1 .. 1]; r1 = 2, r2 = -1 gives [1, 2, .., n + 1]."""
    S = THIRD.step(12)
    np.testing.assert_array_equal(deadbeat(DualModel.dmc(S, 10)), np.ones((11, 1)))
    np.testing.assert_array_equal(deadbeat(DualModel.integrating(S, 10))[:, 0],
                                  np.arange(1.0, 12.0))
    np.testing.assert_array_equal(lee_morari(DualModel.integrating(S, 10), 1.0, 1.0),
                                  deadbeat(DualModel.integrating(S, 10)))


@pytest.mark.parametrize("b", [0.0, 0.2, 0.5, 1.0])
def test_beta_interpolates_dmc_and_deadbeat(sec553, b):
    K = beta(sec553, b)
    np.testing.assert_allclose(K, (1 - b) + b * deadbeat(sec553), rtol=1e-15)
    if b == 0.0:
        np.testing.assert_array_equal(K, dmc(sec553))
    if b == 1.0:
        np.testing.assert_array_equal(K, deadbeat(sec553))
    K0, K1 = lee_morari(sec553, 0.3), nfb(sec553, 5)
    np.testing.assert_allclose(beta(sec553, b, K0=K0, K1=K1), K0 + b * (K1 - K0))


@pytest.mark.parametrize("b", [0.1, 0.2, 0.5, 0.9])
@pytest.mark.parametrize("r2", [-0.8, -0.3, 0.5])
def test_beta_pole_is_minus_one_minus_beta_r2(b, r2):
    """Table 5.1: A2 = 1 + r2 q^-1 gives one pole at -(1 - beta) r2, the rest at 0."""
    model = first_order(15, r2)
    pr = observer_poles(model, beta(model, b))
    assert pr.controllable_dim == 1 and pr.structural_zeros == 15
    assert pr.dominant == pytest.approx(-(1 - b) * r2, abs=1e-12)


def test_batched_observer_poles_are_the_single_calls_and_the_closed_form(sec553):
    """observer_poles_many (stacked eigenproblems) = observer_poles gain by gain, bit for bit;
    the stacked beta gains are the beta-observers, whose non-zero poles are the roots of
    z^2 + (1 - beta)(a_1 z + a_2) (closed form, sec. 5.5.2)."""
    betas = [0.1, 0.2, 0.5, 0.9]
    stacked = beta(sec553, betas)
    assert stacked.shape == (4, sec553.nx, 1)
    Ks = [*stacked, lee_morari(sec553, 0.5, 0.25), nfb(sec553, 3)]
    many = observer_poles_many(sec553, Ks)
    for K, got in zip(Ks, many, strict=True):
        one = observer_poles(sec553, K)
        for f in ("exact", "controllable", "uncontrollable", "naive", "matrix"):
            assert np.array_equal(getattr(got, f), getattr(one, f)), f
        assert got.structural_zeros == one.structural_zeros
    A2 = np.convolve([1, -A], [1, -B])
    for b, K, got in zip(betas, stacked, many, strict=False):
        np.testing.assert_array_equal(K, beta(sec553, b))
        np.testing.assert_allclose(np.sort_complex(got.controllable), np.sort_complex(
            np.roots([1, (1 - b) * A2[1], (1 - b) * A2[2]])), rtol=1e-12)
    assert observer_poles_many(sec553, []) == []


def test_beta_polynomial_general(sec553):
    """beta-observer: det = z^(n+1) [beta + (1 - beta) A2(z^-1)] for any slow polynomial."""
    b = 0.2
    A2 = np.convolve([1, -A], [1, -B])
    c = characteristic_polynomial(sec553, beta(sec553, b))
    expected = np.zeros(23)
    expected[0] = 1.0
    expected[1:3] = (1 - b) * A2[1:]
    np.testing.assert_allclose(c, expected, atol=1e-12)
    pr = observer_poles(sec553, beta(sec553, b))
    np.testing.assert_allclose(np.sort_complex(pr.controllable),
                               np.sort_complex(np.roots([1, (1 - b) * A2[1], (1 - b) * A2[2]])))


@pytest.mark.parametrize("N", [2, 3, 5, 8, 13, 20])
def test_nfb_ring_radius_eq_5_22(N):
    model = first_order(20)
    K = nfb(model, N)
    k_db = deadbeat(model)[:, 0]
    np.testing.assert_array_equal(K[:N, 0], k_db[:N])
    np.testing.assert_array_equal(K[N:, 0], k_db[N - 1])
    pr = observer_poles(model, K)
    radius = abs(-0.8 * (k_db[N - 1] - k_db[N - 2])) ** (1 / N)
    assert pr.controllable_dim == N and pr.structural_zeros == 21 - N
    np.testing.assert_allclose(np.abs(pr.controllable), radius, rtol=1e-10)
    assert radius == pytest.approx(0.8, rel=1e-12)  # |r2 (k_N - k_(N-1))| = 0.8^N


def test_nfb_full_horizon_is_the_base_and_combines_with_beta(sec553):
    np.testing.assert_array_equal(nfb(sec553, 22), deadbeat(sec553))
    Kb = beta(sec553, 0.2)
    np.testing.assert_array_equal(observer_gain(sec553, "nfb", N_FB=6, beta=0.2),
                                  nfb(sec553, 6, Kb))


def test_integrator_design_of_sec_5_5_3(sec553):
    mi = integrator_model(sec553, [1.0, -B])
    np.testing.assert_allclose(mi.r[0], r_from_A2(np.convolve([1, -A], [1, -1])), rtol=1e-13)
    np.testing.assert_array_equal(mi.theta, sec553.theta)
    k = integrator(sec553, [1.0, -B])[:, 0]
    i = np.arange(1, 23)
    closed = np.array([sum(A ** j * (m - j) for j in range(m)) for m in i])
    np.testing.assert_allclose(k, closed, rtol=1e-13)
    assert observer_poles(mi, k).spectral_radius == 0.0  # deadbeat for its own model
    # in the D2 model the same gain leaves z^(n+1) - B z^n - (1 - B) / (z - 1) (see notes)
    pr = observer_poles(sec553, k)
    expected = np.roots(np.concatenate([[1.0], np.full(21, 1 - B)]))
    np.testing.assert_allclose(np.sort_complex(pr.controllable), np.sort_complex(expected),
                               atol=1e-9)


def test_lee_morari_pole_on_a_dmc_model():
    model = DualModel.dmc(THIRD.step(21), 20)
    for f in (0.1, 0.5, 0.9):
        pr = observer_poles(model, lee_morari(model, f))
        assert pr.dominant == pytest.approx(1 - f, abs=1e-13)
        assert pr.structural_zeros == 20


def test_kalman_satisfies_the_dare(sec553):
    T = DIST.step(22)
    W, V = 2.0, 0.5
    P = riccati(sec553, T, W, V)
    Phi, H = sec553.Phi, sec553.H
    S = H @ P @ H.T + V
    res = Phi @ P @ Phi.T - Phi @ P @ H.T @ np.linalg.solve(S, H @ P @ Phi.T) \
        + W * np.outer(T, T) - P
    assert np.max(np.abs(res)) <= 1e-10 * max(1.0, np.max(np.abs(P)))
    ev = np.linalg.eigvalsh(P)
    assert ev.min() > -1e-10 * ev.max()
    K = kalman(sec553, T, W, V)
    np.testing.assert_allclose(K, P @ H.T / S, rtol=1e-12)
    assert observer_poles(sec553, K).verdict == "stable"


@pytest.mark.parametrize("W,V", [(1.0, 1.0), (0.1, 1.0), (4.0, 0.25)])
def test_kalman_of_the_step_model_is_lee_morari(W, V):
    """T = [1 .. 1] on a DMC model: K = f [1 .. 1], f = p / (p + V) (Morari & Lee)."""
    model = DualModel.dmc(THIRD.step(16), 15)
    p = (W + np.sqrt(W * W + 4 * W * V)) / 2
    np.testing.assert_allclose(kalman(model, W=W, V=V), p / (p + V) * np.ones((16, 1)),
                               rtol=1e-9)


# ----------------------------------------------------- eq. 5.20 in high precision
def mp_charpoly(E: np.ndarray, dps: int = 60) -> list:
    """Coefficients of det(zI - E) (descending), Faddeev-LeVerrier in mpmath."""
    with mpmath.workdps(dps):
        n = E.shape[0]
        A = mpmath.matrix([[mpmath.mpf(float(x)) for x in row] for row in E])
        c = [mpmath.mpf(1)]
        Mk = mpmath.zeros(n, n)
        for k in range(1, n + 1):
            Mk = A * Mk + c[-1] * mpmath.eye(n)
            AM = A * Mk
            c.append(-sum(AM[i, i] for i in range(n)) / k)
        return c


SMALL = {
    "first_order_n4": lambda: first_order(4),
    "third_exact_n5": lambda: DualModel.exact(THIRD, 5),
    "full_row_n3": lambda: DualModel.exact(THIRD, 3),  # nr = n + 1: constant term r_m (k1 - 1)
    "absolute_n6": lambda: DualModel.exact(THIRD, 6, form="absolute"),
    "integrating_n5": lambda: DualModel.integrating(THIRD.step(6), 5),
    "unstable_n6": lambda: DualModel.unstable(THIRD.step(7), 6, 1.2),
    "n0": lambda: DualModel.from_step([0.5], 0, [0.7]),
}


@pytest.mark.parametrize("name", list(SMALL))
@pytest.mark.parametrize("seed", [0, 1])
def test_eq_5_20_equals_high_precision_determinant(name, seed):
    model = SMALL[name]()
    rng = np.random.default_rng(seed)
    K = rng.normal(size=(model.nx, 1)) * 2
    c = characteristic_polynomial(model, K)
    exact = mp_charpoly(error_dynamics(model, K))
    scale = 1.0 + np.max(np.abs(c))
    np.testing.assert_allclose(c, [float(v) for v in exact], atol=1e-13 * scale)
    if name == "full_row_n3":
        assert c[-1] == pytest.approx(model.r[0][-1] * (K[0, 0] - 1), rel=1e-12)
        assert abs(c[-1]) > 1e-3


def test_eq_5_20_is_independent_of_k1_when_the_last_row_is_short():
    model = DualModel.exact(THIRD, 6)
    K = deadbeat(model)
    K2 = K.copy()
    K2[0] = 0.3
    np.testing.assert_array_equal(characteristic_polynomial(model, K),
                                  characteristic_polynomial(model, K2))


def test_steady_state_model_adds_the_unobservable_pole():
    model = DualModel.exact(plants.tf([1.0], [1.0, 1.0], Ts=0.3), 8, steady_state=True)
    pr = observer_poles(model, deadbeat(model))
    assert sorted(np.abs(pr.exact))[-1] == 1.0 and pr.controllable_dim == 0
    assert np.sum(pr.exact == 0) == 9


# ---------------------------------------------------------------- exact vs naive
def test_exact_vs_naive_poles_on_the_sec_5_5_3_model(sec553):
    pr = observer_poles(sec553, deadbeat(sec553))
    assert pr.spectral_radius == 0.0 and pr.largest_zeroed < 1e-14
    assert pr.spectral_radius_naive > 0.1  # the eps^(1/22) ring of eigvals
    # the ideal deadbeat gain in 60-digit arithmetic: the matrix is nilpotent
    with mpmath.workdps(60):
        r = [mpmath.mpf(float(x)) for x in sec553.r[0]]
        k = [mpmath.mpf(1)]
        for i in range(1, 22):
            k.append(sum(r[j] * k[i - 1 - j] for j in range(min(i, 3))))
        n = 22
        E = mpmath.matrix(n, n)
        for i in range(n - 1):
            E[i, i + 1] = 1
        for j in range(3):
            E[n - 1, n - 1 - j] = r[j]
        Kv = mpmath.matrix(k)
        E = E - Kv * E[0, :]
        Ep = E ** n
        assert max(abs(Ep[i, j]) for i in range(n) for j in range(n)) < mpmath.mpf(10) ** -30
    # where the poles are well conditioned, exact and naive agree
    prb = observer_poles(sec553, beta(sec553, 0.2))
    assert prb.spectral_radius == pytest.approx(prb.spectral_radius_naive, abs=1e-9)
    assert prb.spectral_radius == pytest.approx(np.sqrt(0.8 * A * B), rel=1e-12)


def test_lemma_5_1_shape_dmc_poles_are_the_open_loop_poles(sec553):
    """K = [1 .. 1]: det = z^(n+1) A2(z^-1) (the thesis prints z^n, a degree off)."""
    for model, slow in ((sec553, [A, B]), (first_order(12), [0.8]),
                        (DualModel.exact(THIRD, 10), list(np.exp(-np.array([1, 1 / 3, 0.2]))))):
        pr = observer_poles(model, dmc(model))
        np.testing.assert_allclose(np.sort(pr.controllable.real), np.sort(slow), rtol=1e-9)
        assert pr.dominant == pytest.approx(max(slow), rel=1e-9)
        A2 = np.poly(slow)
        c = characteristic_polynomial(model, dmc(model))
        np.testing.assert_allclose(c[: A2.size], A2, atol=1e-12)
        assert np.all(c[A2.size:] == 0)
        assert c.size == model.nx + 1  # degree n + 1


def test_mimo_block_poles():
    model = DualModel.exact(WOOD_BERRY, 10)
    pr = observer_poles(model, deadbeat(model))
    assert pr.spectral_radius == 0.0 and pr.exact.size == model.nx
    prd = observer_poles(model, dmc(model))
    slow = np.concatenate([np.roots(np.concatenate([[1], -r]))
                           for r in model.r])  # includes 1 per block (Delta)
    slow = slow[np.abs(slow - 1) > 1e-6]
    np.testing.assert_allclose(np.sort(np.abs(prd.controllable)), np.sort(np.abs(slow)),
                               rtol=1e-8)


# ------------------------------------------------------------------- noise vector
def test_noise_vector_reproduces_the_bullets_of_sec_5_5():
    model = DualModel.from_step(THIRD.step(4), 3, r_from_A2([1.0]))
    t = np.array([0.3, 0.5, 0.6, 0.65])
    e1 = noise_propagation(model, [1, 1, 1, 1], t, differenced=True)[:, 0]
    np.testing.assert_allclose(e1, [0, t[0] - t[1], t[1] - t[2], t[2] - t[3]], atol=1e-15)
    e2 = noise_propagation(model, [1, 2, 3, 4], t, differenced=True)[:, 0]
    np.testing.assert_allclose(
        e2, [0, 2 * t[0] - t[1], t[0] + t[1] - t[2], t[0] + t[2] - t[3]], atol=1e-15)
    g = noise_propagation(model, [1, 2, 3, 4], t)[:, 0]
    np.testing.assert_allclose(g, t - np.array([1, 2, 3, 4]) * t[0])


def test_noise_nfb_cuts_off_and_beta_scales():
    model = first_order(20)
    e_db = noise_propagation(model, deadbeat(model), differenced=True)[:, 0]
    e_n = noise_propagation(model, nfb(model, 8), differenced=True)[:, 0]
    e_b = noise_propagation(model, beta(model, 0.2), differenced=True)[:, 0]
    np.testing.assert_allclose(e_n[:8], e_db[:8])
    assert np.all(e_n[8:] == 0)
    np.testing.assert_allclose(e_b, 0.2 * e_db, atol=1e-15)
    assert np.all(noise_propagation(model, dmc(model)) == 0)


# ------------------------------------------------------------------ API and report
@pytest.mark.parametrize("kind,params", [("none", {}), ("dmc", {}), ("deadbeat", {}),
                                         ("beta", {"beta": 0.2}), ("nfb", {"N_FB": 4}),
                                         ("lee_morari", {"f": 0.5}), ("kalman", {}),
                                         ("integrator", {"D2": [1.0, -B]})])
def test_observer_gain_and_report(sec553, kind, params):
    K = observer_gain(sec553, kind, **params)
    assert K.shape == (22, 1)
    rep = observer_report(sec553, kind, **params)
    assert rep.kind == kind
    np.testing.assert_array_equal(rep.K, K[:, 0])
    assert rep.spectral_radius == rep.poles.spectral_radius == float(np.max(np.abs(
        rep.poles.exact)))
    doc = to_json(rep)
    assert list(doc) == ["kind", "params", "K", "poles", "spectral_radius", "verdict",
                         "stability", "noise"]
    assert set(doc["poles"]) >= {"exact", "naive", "spectral_radius", "spectral_radius_naive",
                                 "verdict"}
    json.dumps(doc, allow_nan=False)
    assert kind in KINDS


def test_dmc_gain_in_the_simulation_equals_the_dmc_option(sec553):
    ctrl = design.unconstrained(sec553, 20, 2)
    w = np.r_[np.zeros(6), DIST.step(54)]
    ref = simulate(ctrl, PROCESS, 60, setpoint=0.0, disturbance=w, observer="dmc")
    got = simulate(ctrl, PROCESS, 60, setpoint=0.0, disturbance=w,
                   observer=observer_gain(sec553, "dmc"))
    np.testing.assert_allclose(got.y, ref.y, atol=1e-10)


def test_deadbeat_reconstructs_a_representable_disturbance(sec553):
    """D2 in Phi represents the 1/(20s+1) disturbance: after n + 1 samples the deadbeat
    estimate of y(k|k) equals the measurement and the prediction error is zero."""
    ctrl = design.unconstrained(sec553, 20, 2)
    w = np.r_[np.zeros(6), DIST.step(74)]
    res = simulate(ctrl, PROCESS, 80, setpoint=0.0, disturbance=w, observer=deadbeat(sec553))
    prior = [sec553.Phi @ res.X[k - 1] + sec553.theta[:, 0] * res.du[k - 1, 0]
             for k in range(1, 80)]
    innov = np.array([res.y[k, 0] - prior[k - 1][0] for k in range(1, 80)])
    assert np.max(np.abs(innov[6 + 23:])) < 1e-9


# --------------------------------------------------------------------- bad input
def test_bad_input_names_the_argument(sec553):
    cases = [
        (lambda: observer_gain(sec553, "lqg"), r"^kind:"),
        (lambda: observer_gain(sec553, "beta"), r"^beta:.*needs"),
        (lambda: observer_gain(sec553, "beta", beta=0.2, f=1), r"^f: not a parameter"),
        (lambda: beta(sec553, 1.5), r"^beta:"),
        (lambda: beta(sec553, float("nan")), r"^beta:"),
        (lambda: beta(sec553, 0.2, K0=np.ones(3)), r"^K0:"),
        (lambda: nfb(sec553, 0), r"^N_FB:"),
        (lambda: nfb(sec553, 23), r"^N_FB:.*n \+ 1"),
        (lambda: nfb(sec553, 2.5), r"^N_FB:"),
        (lambda: lee_morari(sec553, -0.1), r"^f:"),
        (lambda: lee_morari(sec553, 0.5, fb=2), r"^fb:"),
        (lambda: integrator(sec553, [1.0, -0.5]), r"^D2:.*does not divide"),
        (lambda: integrator(sec553, [2.0, -0.5]), r"^D2:"),
        (lambda: kalman(sec553, V=0.0), r"^V:"),
        (lambda: kalman(sec553, V=[[1, 2], [3, 4]]), r"^V:"),
        (lambda: kalman(sec553, T=np.ones(5)), r"^T:"),
        (lambda: kalman(sec553, W=-1.0), r"^W:"),
        (lambda: observer_poles(sec553, np.ones(5)), r"^K:"),
        (lambda: observer_poles(sec553, np.full(22, np.inf)), r"^K:"),
        (lambda: observer_poles(sec553, dmc(sec553), tol=-1), r"^tol:"),
        (lambda: characteristic_polynomial(sec553, dmc(sec553), output=1), r"^output:"),
        (lambda: observer_gain(np.eye(3), "dmc"), r"^model:"),
        (lambda: kalman(DualModel.exact(THIRD, 6, steady_state=True)), r"^model:.*steady"),
    ]
    for fn, pattern in cases:
        with pytest.raises(WorkbenchError, match=pattern):
            fn()
    mimo = DualModel.exact(WOOD_BERRY, 6)
    coupled = dmc(mimo)
    coupled[0, 1] = 0.5
    with pytest.raises(WorkbenchError, match=r"^K:.*block"):
        observer_poles(mimo, coupled)


@pytest.mark.parametrize("T", [np.zeros(7), np.r_[1.0, np.zeros(6)]])
def test_riccati_without_a_stabilising_solution_is_a_solver_error(T):
    """The integrator mode of a DMC model not excited by T: scipy returns P with a filter
    pole at 1; that is reported, not returned."""
    model = DualModel.dmc(THIRD.step(8), 6)
    with pytest.raises(SolverError, match="does not stabilise") as info:
        riccati(model, T)
    assert info.value.status == "not-stabilising"


# ------------------------------------------------------------------ the study, pinned
@pytest.fixture(scope="module")
def study_items(study_runs):
    ran = study_runs(["ch5.observers"])  # the session's shared run (conftest), as run_studies
    assert all(s.error is None for s in ran), [s.error for s in ran]
    return {it.id: it for s in ran for it in s.items}


@pytest.mark.parametrize("kind,close,differs", [
    ("deadbeat", {2}, set()), ("integrator", {5}, {6}), ("beta", {3, 4}, set())])
def test_study_gain_statuses(study_items, kind, close, differs):
    for i in (1, 2, 3, 4, 5, 6, 22):
        item = study_items[f"ch5.gain.{kind}.k{i}"]
        expected = "close" if i in close else "differs" if i in differs else "match"
        assert item.status == expected, (item.id, item.computed, item.thesis)
    assert len(study_items[f"ch5.gain.{kind}"].computed) == 22


def test_study_poles_and_claims(study_items):
    for key in ("ch5.nfb8_radius", "ch5.beta_pole", "ch5.table5_1.deadbeat.pole",
                "ch5.table5_1.beta.beta0_2.pole", "ch5.table5_1.lee_morari.f0_5.pole"):
        assert study_items[key].status == "match", key
    assert study_items["ch5.gain.integrator.k6"].note.startswith("ocr")
    for d in ("dmc", "integrator", "deadbeat", "beta"):
        for q in ("iae", "max_du", "max_y", "settle"):
            assert study_items[f"ch5.sim.{d}.{q}"].status == "new"
    claims = [v for k, v in study_items.items() if k.startswith("ch5.sim.claim.")]
    assert len(claims) == 4 and all(c.status == "qualitative-pass" for c in claims)
