"""Tests of workbench.model.dualmodel: the dual-model state space of thesis ch. 2 (eqs.
2.13-2.17)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.base.errors import WorkbenchError
from workbench.model import plants
from workbench.model.dualmodel import A2_from_poles, DualModel, r_from_A2

TABLE41 = plants.dtf([0.0, 0.0014, 0.0054], [1.0, -1.94, 0.9527])
THIRD_ORDER = plants.tf([1.0], np.polymul(np.polymul([1, 1], [3, 1]), [5, 1]), Ts=1.0)


def wood_berry():
    """Wood & Berry column (thesis sec. 4.4.3), Ts = 2.5 min."""
    return plants.mimo(
        [
            [plants.tf([12.8], [16.7, 1], 1.0), plants.tf([-18.9], [21.0, 1], 3.0)],
            [plants.tf([6.6], [10.9, 1], 7.0), plants.tf([-19.4], [14.4, 1], 3.0)],
        ],
        Ts=2.5,
    )


def shift_matrix(m):
    return np.eye(m, k=1)


# --------------------------------------------------------------------------- structure


@st.composite
def random_models(draw):
    n = draw(st.integers(1, 14))
    nr = draw(st.integers(1, n + 1))
    r = draw(st.lists(st.floats(-3, 3, allow_nan=False), min_size=nr, max_size=nr))
    extra = draw(st.integers(0, 5))
    S = draw(st.lists(st.floats(-10, 10, allow_nan=False), min_size=n + 1 + extra,
                      max_size=n + 1 + extra))
    ss = draw(st.booleans())
    return n, np.array(r), np.array(S), ss


@settings(max_examples=50, deadline=None)
@given(random_models())
def test_observability_matrix_is_identity(case):
    """Eq. 2.17: [H; H Phi; ..; H Phi^n] = I_(n+1) for every dual model (any r, any S)."""
    n, r, S, ss = case
    m = DualModel.from_step(S, n, r, steady_state=ss)
    np.testing.assert_array_equal(m.observability_matrix(0), np.eye(n + 1))
    # the same, computed independently over all states (the ss state column is 0)
    obs = np.vstack([m.H @ np.linalg.matrix_power(m.Phi, i) for i in range(n + 1)])
    expected = np.eye(n + 1, m.nx)
    np.testing.assert_array_equal(obs, expected)


@settings(max_examples=50, deadline=None)
@given(random_models())
def test_from_step_matrices_follow_eq_2_13(case):
    """Phi: upper shift, last row [.., r_2, r_1]; theta = [S_1 .. S_{n+1}]; H = [1 0 .. 0]."""
    n, r, S, _ = case
    m = DualModel.from_step(S, n, r)
    assert m.nx == n + 1 and m.nu == 1 and m.ny == 1
    expected = shift_matrix(n + 1)
    expected[n, n + 1 - r.size:] = r[::-1]
    np.testing.assert_array_equal(m.Phi, expected)
    np.testing.assert_array_equal(m.theta[:, 0], S[: n + 1])
    np.testing.assert_array_equal(m.H, np.eye(1, n + 1))
    # the first n + 1 model step coefficients are the data themselves
    np.testing.assert_allclose(m.step(n + 1)[:, 0, 0], S[: n + 1], rtol=0, atol=0)


def test_markov_extrapolates_with_slow_recursion():
    """Beyond n the model's step data obey A2 Delta S_i = 0, i.e. S_i = sum r_j S_{i-j}."""
    S = THIRD_ORDER.step(12)
    r = np.array([1.7, -0.72])
    m = DualModel.from_step(S, 5, r)
    Sm = m.step(40)[:, 0, 0]
    np.testing.assert_array_equal(Sm[:6], S[:6])
    for i in range(6, 40):
        assert Sm[i] == pytest.approx(r[0] * Sm[i - 1] + r[1] * Sm[i - 2], rel=1e-12)


# --------------------------------------------------------------------------- exact models


def test_exact_model_reproduces_discrete_plant_far_beyond_n():
    """Table 4.1 process, n = 20: A2 = A (sec. 2.2.3 case 1) makes the model exact."""
    m = DualModel.exact(TABLE41, n=20)
    assert m.nx == 21
    np.testing.assert_allclose(m.r[0], [2.94, -2.8927, 0.9527], rtol=1e-13)
    S = TABLE41.step(200)
    np.testing.assert_allclose(m.step(200)[:, 0, 0], S, rtol=0, atol=1e-10 * np.max(np.abs(S)))


def test_exact_model_reproduces_continuous_plant_far_beyond_n():
    """1/((s+1)(3s+1)(5s+1)), Ts = 1, n = 10: exact ZOH poles in A2."""
    m = DualModel.exact(THIRD_ORDER, n=10)
    S = THIRD_ORDER.step(200)
    np.testing.assert_allclose(m.step(200)[:, 0, 0], S, rtol=0, atol=1e-11)
    p = np.exp(-np.array([1.0, 1 / 3, 1 / 5]))
    expected_r = r_from_A2(np.poly(p))
    np.testing.assert_allclose(m.r[0], expected_r, rtol=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    taus=st.lists(st.floats(0.3, 20.0), min_size=1, max_size=3),
    K=st.floats(0.1, 5.0),
    sign=st.sampled_from([-1.0, 1.0]),
    delay=st.floats(0.0, 10.0),
    Ts=st.floats(0.2, 3.0),
    n=st.integers(4, 12),
    form=st.sampled_from(["incremental", "absolute"]),
)
def test_exact_model_of_random_delayed_plant_is_exact(taus, K, sign, delay, Ts, n, form):
    """Sec. 2.2.3 case 1 with eq. 2.15: A2 = A and a shift d make the model exact for n >= 4.

    After the shift at most one fractional-delay term remains in B, so n_b <= n_a + 1 <= 4.
    """
    den = np.array([1.0])
    for tau in taus:
        den = np.polymul(den, [tau, 1.0])
    g = plants.tf([sign * K], den, delay=delay, Ts=Ts)
    m = DualModel.exact(g, n, delay="auto", form=form)
    d = m.d[0]
    assert d == int(np.flatnonzero(g.step(n + 200))[0])
    S = g.step(d + 150)
    np.testing.assert_allclose(m.step(150)[:, 0, 0], S[d:], rtol=0, atol=1e-8 * K)


def test_exact_mimo_row_with_common_denominator():
    """A row whose channels share a pole needs it once in A2 (common denominator)."""
    a = plants.tf([1.0], [4.0, 1.0])
    b = plants.tf([-2.0], [4.0, 1.0], delay=1.5)
    G = plants.mimo([[a, b]], Ts=1.0)
    m = DualModel.exact(G, 6)
    np.testing.assert_allclose(m.r[0], [1 + np.exp(-0.25), -np.exp(-0.25)], rtol=1e-12)
    np.testing.assert_allclose(m.step(100)[:, 0, :], G.step(100)[:, 0, :], rtol=0, atol=1e-10)


def test_dmc_model_is_wrong_beyond_n_for_slow_plant():
    """A2 = 1 holds S constant after n: exact up to n + 1, then frozen at S_{n+1}."""
    S = THIRD_ORDER.step(60)
    m = DualModel.from_plant(THIRD_ORDER, 10, slow="dmc")
    Sm = m.step(60)[:, 0, 0]
    np.testing.assert_allclose(Sm[:11], S[:11], rtol=1e-14)
    np.testing.assert_allclose(Sm[11:], S[10], rtol=1e-14)


def test_slow_pole_list_and_A2_table():
    p = np.exp(-1 / 5)
    m1 = DualModel.from_plant(THIRD_ORDER, 10, slow=[p])
    m2 = DualModel.from_plant(THIRD_ORDER, 10, slow={"A2": [1.0, -p]})
    np.testing.assert_allclose(m1.r[0], [1 + p, -p])
    np.testing.assert_allclose(m2.Phi, m1.Phi)
    with pytest.raises(WorkbenchError, match="slow"):
        DualModel.from_plant(THIRD_ORDER, 10, slow="fast")
    with pytest.raises(WorkbenchError, match="slow"):
        DualModel.from_plant(THIRD_ORDER, 10, slow={"B": [1]})


# --------------------------------------------------------------------------- special cases


def test_dmc_builder_r_is_one():
    """Sec. 2.4.1: A2 Delta = 1 - q^-1, r_1 = 1, n_r = 1."""
    m = DualModel.dmc(THIRD_ORDER.step(30), 10)
    np.testing.assert_array_equal(m.r[0], [1.0])
    assert m.Phi[10, 10] == 1.0 and np.count_nonzero(m.Phi[10]) == 1


def test_integrating_builder():
    """Sec. 2.4.5: A2 = 1 - q^-1, A2 Delta = 1 - 2 q^-1 + q^-2, r = [2, -1]."""
    m = DualModel.integrating(THIRD_ORDER.step(30), 10)
    np.testing.assert_array_equal(m.r[0], [2.0, -1.0])
    np.testing.assert_array_equal(m.Phi[10, 9:], [-1.0, 2.0])


@pytest.mark.parametrize("p", [1.05, 1.5, 3.0, -1.2])
def test_unstable_builder(p):
    """Sec. 2.4.6: A2 = 1 - p q^-1, r = [p + 1, -p]."""
    m = DualModel.unstable(THIRD_ORDER.step(30), 10, p)
    np.testing.assert_allclose(m.r[0], [p + 1, -p], rtol=1e-15)


@pytest.mark.parametrize("p", [1.0, 0.5, -1.0, np.nan])
def test_unstable_builder_rejects_stable_pole(p):
    with pytest.raises(WorkbenchError, match=r"^p\b"):
        DualModel.unstable(THIRD_ORDER.step(30), 10, p)


@pytest.mark.parametrize("sigma, omega", [(0.9, 0.1), (0.5, 0.4), (0.95, 0.2), (0.3, 0.0)])
def test_lightly_damped_builder_matches_polynomial_product(sigma, omega):
    """Sec. 2.4.7, checked against the algebra rather than the printed text.

    A2 = (1 - (sigma + j omega) q^-1)(1 - (sigma - j omega) q^-1)
       = 1 - 2 sigma q^-1 + (sigma^2 + omega^2) q^-2, and
    A2 Delta = 1 - (1 + 2 sigma) q^-1 + (sigma^2 + omega^2 + 2 sigma) q^-2
               - (sigma^2 + omega^2) q^-3.
    The thesis prints r_1 = 3 sigma, which is the coefficient only when sigma = 1
    (an OCR or typesetting error); r_2 and r_3 as printed are right. The correct
    r_1 is 1 + 2 sigma.
    """
    A2 = np.array([1.0, -2 * sigma, sigma**2 + omega**2])
    np.testing.assert_allclose(np.real(np.poly([sigma + 1j * omega, sigma - 1j * omega])), A2,
                               atol=1e-15)
    A2Delta = np.convolve(A2, [1.0, -1.0])
    m = DualModel.lightly_damped(THIRD_ORDER.step(30), 10, sigma, omega)
    np.testing.assert_allclose(m.r[0], -A2Delta[1:], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(
        m.r[0], [1 + 2 * sigma, -(sigma**2 + omega**2 + 2 * sigma), sigma**2 + omega**2],
        rtol=1e-14, atol=1e-15,
    )
    assert m.r[0][0] != pytest.approx(3 * sigma)


def test_r_from_A2_forms_and_errors():
    np.testing.assert_allclose(r_from_A2([1.0, -0.8]), [1.8, -0.8])
    np.testing.assert_allclose(r_from_A2([1.0, -0.8], "absolute"), [0.8])
    np.testing.assert_allclose(r_from_A2([2.0, -1.6]), [1.8, -0.8])  # normalised
    with pytest.raises(WorkbenchError, match="A2"):
        r_from_A2([0.0, 1.0])
    with pytest.raises(WorkbenchError, match="form"):
        r_from_A2([1.0], "relative")
    np.testing.assert_allclose(A2_from_poles([0.5, 0.2]), [1.0, -0.7, 0.1])
    with pytest.raises(WorkbenchError, match="conjugate"):
        A2_from_poles([0.5 + 0.1j])


# --------------------------------------------------------------------------- absolute input


def test_absolute_form_eq_2_16():
    """Eq. 2.16: theta holds h_i = S_i - S_{i-1}; the last row holds A2 alone."""
    S = THIRD_ORDER.step(60)
    m = DualModel.exact(THIRD_ORDER, 10, form="absolute")
    assert m.form == "absolute"
    h = np.diff(np.concatenate([[0.0], S]))
    np.testing.assert_allclose(m.theta[:, 0], h[:11], rtol=1e-14)
    p = np.exp(-np.array([1.0, 1 / 3, 1 / 5]))
    np.testing.assert_allclose(m.r[0], -np.poly(p)[1:], rtol=1e-12)
    # markov parameters are impulse coefficients, step() their cumulative sum
    np.testing.assert_allclose(m.markov(60)[:, 0, 0], h, rtol=0, atol=1e-13)


@pytest.mark.parametrize("plant, n", [(THIRD_ORDER, 10), (TABLE41, 20), (TABLE41, 4)])
def test_absolute_and_incremental_exact_models_agree(plant, n):
    inc = DualModel.exact(plant, n)
    ab = DualModel.exact(plant, n, form="absolute")
    assert ab.Phi.shape == inc.Phi.shape
    assert ab.r[0].size == inc.r[0].size - 1
    np.testing.assert_allclose(ab.step(200), inc.step(200), rtol=0, atol=1e-10)


def test_absolute_dmc_is_fir():
    m = DualModel.dmc(THIRD_ORDER.step(30), 10, form="absolute")
    assert m.r[0].size == 0
    assert np.all(m.Phi[10] == 0.0)


# --------------------------------------------------------------------------- block companion


def test_block_companion_for_discrete_tf():
    """Sec. 2.4.2: n = n_a, last row = coefficients of A Delta, r_i = -(a_i - a_{i-1}).

    (a_0 = 1, a_{n_a+1} = 0; the thesis prints r_i = a_i - a_{i-1}, whose sign does not
    match its own definition A2 Delta = 1 - r_1 q^-1 - ...; the test uses the definition.)
    """
    m = DualModel.block_companion(TABLE41)
    assert m.n == (2,) and m.nx == 3
    a = np.array([1.0, -1.94, 0.9527, 0.0])
    r = -(a[1:] - a[:-1])
    np.testing.assert_allclose(m.r[0], r, rtol=1e-14)
    np.testing.assert_allclose(m.Phi[2], r[::-1], rtol=1e-14)
    np.testing.assert_array_equal(m.Phi[:2], np.eye(3)[1:])
    np.testing.assert_allclose(m.theta[:, 0], TABLE41.step(3), rtol=1e-14)
    # a minimal realisation that is still exact
    np.testing.assert_allclose(m.step(200)[:, 0, 0], TABLE41.step(200), rtol=0, atol=1e-10)


def test_block_companion_rejects_mimo_and_long_numerator():
    with pytest.raises(WorkbenchError, match="plant"):
        DualModel.block_companion(wood_berry())
    with pytest.raises(WorkbenchError, match="plant"):
        DualModel.block_companion(plants.dtf([0, 1, 1, 1, 1], [1, -0.5]))


# --------------------------------------------------------------------------- delay, ss


@pytest.mark.parametrize("delay, Ts, d", [(2.5, 1.0, 2), (5.0, 2.5, 2), (1.0, 2.5, 0)])
def test_known_delay_shifts_theta(delay, Ts, d):
    """Eq. 2.15: with d leading zero step coefficients the states start at Ym(k+d|k)."""
    g = plants.tf([2.0], [4.0, 1.0], delay=delay, Ts=Ts)
    m = DualModel.exact(g, 8, delay="auto")
    assert m.d == (d,)
    S = g.step(d + 9)
    np.testing.assert_allclose(m.theta[:, 0], S[d:d + 9], rtol=1e-14)
    assert m.theta[0, 0] != 0.0
    np.testing.assert_allclose(m.step(50)[:, 0, 0], g.step(d + 50)[d:], rtol=1e-10)
    # an explicit delay gives the same model
    m2 = DualModel.exact(g, 8, delay=d)
    np.testing.assert_array_equal(m2.theta, m.theta)
    # without the shift theta starts with the d zeros
    m0 = DualModel.exact(g, 8)
    assert np.all(m0.theta[:d, 0] == 0.0)


def test_discrete_plant_delay_auto():
    g = plants.dtf([0.0, 0.0014, 0.0054], [1.0, -1.94, 0.9527], delay=3)
    m = DualModel.exact(g, 6, delay="auto")
    assert m.d == (3,)
    np.testing.assert_allclose(m.theta[:, 0], g.step(10)[3:10])


def test_delay_auto_exact_multiple_decimal_sampling():
    g = plants.tf([1.0], [1.0, 1.0], delay=0.3, Ts=0.1)
    assert DualModel.from_plant(g, 5, delay="auto").d == (3,)


def test_steady_state_state_eq_2_14():
    """Eq. 2.14: one more state Ym(ss|k) per output, Phi = 1 on it, theta = dc gain."""
    m = DualModel.exact(THIRD_ORDER, 10, steady_state=True)
    base = DualModel.exact(THIRD_ORDER, 10)
    assert m.nx == 12 and m.steady_state
    assert m.ss_index(0) == 11
    np.testing.assert_array_equal(m.Phi[:11, :11], base.Phi)
    assert m.Phi[11, 11] == 1.0
    assert np.count_nonzero(m.Phi[11]) == 1 and np.count_nonzero(m.Phi[:11, 11]) == 0
    assert m.theta[11, 0] == pytest.approx(1.0)
    np.testing.assert_allclose(m.S_ss, [[1.0]])
    assert m.H[0, 11] == 0.0
    np.testing.assert_allclose(m.step(100), base.step(100))
    with pytest.raises(WorkbenchError, match="steady"):
        base.ss_index(0)


def test_steady_state_needs_finite_gain_and_incremental_form():
    with pytest.raises(WorkbenchError, match="steady_state"):
        DualModel.exact(plants.tf([1.0], [1.0, 0.0], Ts=1.0), 5, steady_state=True)
    with pytest.raises(WorkbenchError, match="steady_state"):
        DualModel.exact(THIRD_ORDER, 5, steady_state=True, form="absolute")


def test_from_step_steady_state_default_is_last_coefficient():
    S = THIRD_ORDER.step(40)
    m = DualModel.from_step(S, 10, [1.0], steady_state=True)
    assert m.theta[-1, 0] == S[-1]


# --------------------------------------------------------------------------- MIMO


def test_wood_berry_delay_auto_structure():
    """2x2 Wood & Berry, n = 20, delay='auto': d = (0, 1), nx = 2 (n + 1) = 42."""
    W = wood_berry()
    m = DualModel.exact(W, 20, delay="auto")
    assert m.d == (0, 1)
    assert (m.nx, m.ny, m.nu) == (42, 2, 2)
    assert m.blocks == (slice(0, 21), slice(21, 42))
    # block-diagonal Phi, each block an upper shift with its own slow row
    assert np.all(m.Phi[:21, 21:] == 0) and np.all(m.Phi[21:, :21] == 0)
    for j, blk in enumerate(m.blocks):
        P = m.Phi[blk, blk]
        np.testing.assert_array_equal(P[:20], np.eye(21)[1:])
        np.testing.assert_allclose(P[20, 18:], m.r[j][::-1])
    # slow rows: the common denominator of each output row
    p0 = np.exp(-2.5 / np.array([16.7, 21.0]))
    p1 = np.exp(-2.5 / np.array([10.9, 14.4]))
    np.testing.assert_allclose(m.r[0], r_from_A2(np.poly(p0)), rtol=1e-12)
    np.testing.assert_allclose(m.r[1], r_from_A2(np.poly(p1)), rtol=1e-12)
    # H picks the first state of each block
    expected_H = np.zeros((2, 42))
    expected_H[0, 0] = expected_H[1, 21] = 1.0
    np.testing.assert_array_equal(m.H, expected_H)
    # theta column l of block j holds S^{jl}_{d_j+1 .. d_j+n+1}
    S = W.step(30)
    np.testing.assert_allclose(m.theta[:21], S[0:21, 0, :], rtol=1e-14)
    np.testing.assert_allclose(m.theta[21:], S[1:22, 1, :], rtol=1e-14)
    assert S[0, 1, 0] == 0.0 and S[0, 1, 1] == 0.0
    for j in range(2):
        np.testing.assert_array_equal(m.observability_matrix(j), np.eye(21))


def test_wood_berry_exact_model_reproduces_step_data():
    W = wood_berry()
    m = DualModel.exact(W, 20, delay="auto")
    S = W.step(201)
    Sm = m.step(200)
    for j in range(2):
        d = m.d[j]
        np.testing.assert_allclose(Sm[:, j, :], S[d:d + 200, j, :], rtol=0, atol=1e-9)


def test_mimo_per_output_n_and_steady_state():
    W = wood_berry()
    m = DualModel.exact(W, [10, 15], delay="auto", steady_state=True)
    assert m.n == (10, 15)
    assert m.nx == 11 + 1 + 16 + 1
    assert m.ss_index(0) == 11 and m.ss_index(1) == 28
    np.testing.assert_allclose(m.theta[11], [12.8, -18.9])
    np.testing.assert_allclose(m.theta[28], [6.6, -19.4])
    assert m.prediction_rows(1) == slice(12, 28)
    with pytest.raises(WorkbenchError, match="n"):
        DualModel.exact(W, [10, 15, 3])


# --------------------------------------------------------------------------- poles


def match_sorted(a, b):
    key = lambda z: (round(z.real, 8), round(z.imag, 8))  # noqa: E731
    return np.array(sorted(a, key=key)), np.array(sorted(b, key=key))


@pytest.mark.parametrize("n", [2, 3, 4])
@pytest.mark.parametrize(
    "builder",
    [
        lambda n: DualModel.exact(THIRD_ORDER, max(n, 3)),
        lambda n: DualModel.dmc(THIRD_ORDER.step(30), n),
        lambda n: DualModel.unstable(THIRD_ORDER.step(30), n, 1.3),
        lambda n: DualModel.lightly_damped(THIRD_ORDER.step(30), n, 0.6, 0.3),
        lambda n: DualModel.exact(THIRD_ORDER, max(n, 3), steady_state=True),
    ],
    ids=["exact", "dmc", "unstable", "lightly-damped", "steady-state"],
)
def test_open_loop_poles_equal_numpy_eigvals(builder, n):
    """Structural poles: n+1-n_r zeros, roots of z^n_r - r_1 z^(n_r-1) - .., and 1 for ss."""
    m = builder(n)
    got, ref = match_sorted(m.open_loop_poles(), np.linalg.eigvals(m.Phi))
    assert got.size == m.nx
    np.testing.assert_allclose(got, ref, atol=1e-6)


def test_open_loop_poles_exact_model_contains_plant_poles_and_one():
    m = DualModel.exact(TABLE41, 20)
    p = m.open_loop_poles()
    assert p.size == 21
    nonzero = np.sort_complex(p[np.abs(p) > 0])
    expected = np.sort_complex(np.concatenate([np.roots([1, -1.94, 0.9527]), [1.0]]))
    np.testing.assert_allclose(nonzero, expected, atol=1e-12)


# --------------------------------------------------------------------------- errors


def test_n_too_small_for_r():
    S = THIRD_ORDER.step(30)
    with pytest.raises(WorkbenchError, match=r"^n\b"):
        DualModel.from_step(S, 1, [1.0, 2.0, 3.0])
    with pytest.raises(WorkbenchError, match=r"^n\b"):
        DualModel.integrating(S, 0)
    DualModel.integrating(S, 1)  # n_r = n + 1 is allowed


def test_too_few_step_coefficients():
    S = THIRD_ORDER.step(10)
    with pytest.raises(WorkbenchError, match=r"^S\b"):
        DualModel.from_step(S, 10, [1.0])
    with pytest.raises(WorkbenchError, match=r"^S\b"):
        DualModel.from_step(S, 5, [1.0], d=5)
    DualModel.from_step(S, 9, [1.0])  # N = n + 1 is enough


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(n=-1, r=[1.0]), "n"),
        (dict(n=2.5, r=[1.0]), "n"),
        (dict(n=3, r=[np.nan]), "r"),
        (dict(n=3, r=[1.0], d=-1), "d"),
        (dict(n=3, r=[1.0], form="relative"), "form"),
    ],
)
def test_from_step_bad_arguments(kwargs, name):
    with pytest.raises(WorkbenchError, match=rf"^{name}"):
        DualModel.from_step(THIRD_ORDER.step(20), **kwargs)


def test_from_step_bad_S():
    with pytest.raises(WorkbenchError, match=r"^S\b"):
        DualModel.from_step([], 0, [1.0])
    with pytest.raises(WorkbenchError, match=r"^S\b"):
        DualModel.from_step([1.0, np.inf, 2.0], 1, [1.0])


def test_from_plant_rejects_feedthrough_and_bad_delay():
    with pytest.raises(WorkbenchError, match="plant"):
        DualModel.exact(plants.tf([1.0, 1.0], [1.0, 2.0], Ts=1.0), 5)
    with pytest.raises(WorkbenchError, match="delay"):
        DualModel.exact(THIRD_ORDER, 5, delay="sometimes")
