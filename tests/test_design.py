"""Tests of workbench.design: dynamic matrix, unconstrained MPC, conditioning (thesis ch. 4)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from workbench import design
from workbench.analysis import closed_loop_poles
from workbench.base.errors import WorkbenchError
from workbench.model import plants
from workbench.model.dualmodel import DualModel

TABLE41 = plants.dtf([0.0, 0.0014, 0.0054], [1.0, -1.94, 0.9527])
FIRST = plants.tf([1.0], [1.0, 1.0], Ts=0.3)


def wood_berry():
    """Wood & Berry column (thesis sec. 4.4.3), Ts = 2.5 min."""
    return plants.mimo(
        [
            [plants.tf([12.8], [16.7, 1], 1.0), plants.tf([-18.9], [21.0, 1], 3.0)],
            [plants.tf([6.6], [10.9, 1], 7.0), plants.tf([-19.4], [14.4, 1], 3.0)],
        ],
        Ts=2.5,
    )


def toeplitz_reference(S, P, M):
    """Eq. 4.1 written out: A[i, j] = S_{i-j+1} (1-based), zero above the diagonal."""
    A = np.zeros((P, M))
    for i in range(P):
        for j in range(M):
            if i >= j:
                A[i, j] = S[i - j]
    return A


@st.composite
def stable_step_data(draw, min_len=2, max_len=25):
    """Step data of a random stable, strictly proper discrete plant with 1-3 real poles."""
    npoles = draw(st.integers(1, 3))
    poles = draw(st.lists(st.floats(-0.9, 0.97), min_size=npoles, max_size=npoles))
    num = draw(st.lists(st.floats(-2, 2), min_size=1, max_size=3))
    gain = draw(st.floats(0.2, 5.0))
    den = np.poly(poles)
    num = np.concatenate([[0.0], num])
    g = plants.dtf(num, den)
    N = draw(st.integers(min_len, max_len))
    S = g.step(N) * gain
    assume(np.all(np.isfinite(S)) and np.max(np.abs(S)) > 1e-3)
    return S


# --------------------------------------------------------------------------- dynamic matrix


@pytest.mark.parametrize("P, M", [(1, 1), (5, 1), (5, 3), (8, 8), (20, 4)])
def test_dynamic_matrix_is_lower_triangular_toeplitz(P, M):
    S = np.arange(1.0, 31.0) ** 1.5
    A = design.dynamic_matrix(S, P, M)
    assert A.shape == (P, M)
    np.testing.assert_array_equal(A, toeplitz_reference(S, P, M))
    assert np.all(np.triu(A, 1) == 0)


def test_dynamic_matrix_mimo_block_layout():
    """MIMO: row blocks per output (P_j rows), column blocks per input (M_l columns)."""
    rng = np.random.default_rng(4)
    S = rng.normal(size=(12, 2, 3))
    P, M = [6, 4], [2, 3, 1]
    A = design.dynamic_matrix(S, P, M)
    assert A.shape == (10, 6)
    r0 = 0
    for j, Pj in enumerate(P):
        c0 = 0
        for l, Ml in enumerate(M):
            blk = A[r0:r0 + Pj, c0:c0 + Ml]
            np.testing.assert_array_equal(blk, toeplitz_reference(S[:, j, l], Pj, Ml))
            c0 += Ml
        r0 += Pj


def test_dynamic_matrix_errors():
    S = np.ones(5)
    with pytest.raises(WorkbenchError, match=r"^S\b"):
        design.dynamic_matrix(S, 6, 1)
    with pytest.raises(WorkbenchError, match=r"^P\b"):
        design.dynamic_matrix(S, 0, 1)
    with pytest.raises(WorkbenchError, match=r"^M\b"):
        design.dynamic_matrix(S, 3, [1, 1])
    with pytest.raises(WorkbenchError, match=r"^S\b"):
        design.dynamic_matrix(np.ones((2, 2, 2, 2)), 1, 1)


def test_first_move_selector():
    C = design.first_move_selector([3, 2], 2)
    np.testing.assert_array_equal(C, [[1, 0, 0, 0, 0], [0, 0, 0, 1, 0]])


# --------------------------------------------------------------------------- Phi_p


@pytest.mark.parametrize("P", [1, 5, 10, 11])
def test_phi_p_selects_states_2_to_P_plus_1(P):
    """Eq. 4.1 for P <= n (+1): Phi_p = [0 I_P 0], picks Ym(k+1|k) .. Ym(k+P|k)."""
    m = DualModel.exact(TABLE41, 10)
    Pp = design.Phi_p(m, min(P, 10))
    k = min(P, 10)
    np.testing.assert_array_equal(Pp, np.eye(11)[1:k + 1])


@pytest.mark.parametrize("P", [11, 15, 30])
def test_phi_p_beyond_n_uses_slow_model(P):
    """Sec. 2.3 remark 7: for P > n the rows are H Phi^i, i = 1..P."""
    m = DualModel.exact(TABLE41, 10)
    Pp = design.Phi_p(m, P)
    ref = np.vstack([m.H @ np.linalg.matrix_power(m.Phi, i) for i in range(1, P + 1)])
    np.testing.assert_allclose(Pp, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(Pp[:10], np.eye(11)[1:11])
    # the extrapolated rows predict the step response of the exact model
    S = TABLE41.step(P + 11)
    X = S[:11]  # states after a unit step at k = -1: Ym(k+i|k) = S_{i+1}
    np.testing.assert_allclose(Pp @ X, S[1:P + 1], rtol=1e-9)


def test_phi_p_mimo_blocks():
    m = DualModel.exact(wood_berry(), 20, delay="auto")
    Pp = design.Phi_p(m, [5, 7])
    assert Pp.shape == (12, 42)
    np.testing.assert_array_equal(Pp[:5], np.eye(42)[1:6])
    np.testing.assert_array_equal(Pp[5:], np.eye(42)[22:29])


# --------------------------------------------------------------------------- unconstrained


def direct_gain(model, P, M, lam):
    """K = C^T (A^T A + lam I)^-1 A^T Phi_p, R = C^T (A^T A + lam I)^-1 A^T (eqs. 4.3-4.5)."""
    S = model.step(P)[:, 0, 0]
    A = toeplitz_reference(S, P, M)
    Pp = np.vstack([model.H @ np.linalg.matrix_power(model.Phi, i) for i in range(1, P + 1)])
    Ainv = np.linalg.solve(A.T @ A + lam * np.eye(M), A.T)
    return Ainv[0] @ Pp, Ainv[0]


@pytest.mark.parametrize("M", [1, 2, 3])
@pytest.mark.parametrize("lam", [0.0, 0.5])
@pytest.mark.parametrize("slow", ["exact", "dmc"])
def test_unconstrained_gain_matches_normal_equations(M, lam, slow):
    """1/(s+1), Ts = 0.3, n = 8, P = 8: a well-conditioned case."""
    m = DualModel.from_plant(FIRST, 8, slow=slow)
    ctrl = design.unconstrained(m, 8, M, lam)
    K, R = direct_gain(m, 8, M, lam)
    assert ctrl.K.shape == (1, m.nx) and ctrl.R.shape == (1, 8)
    np.testing.assert_allclose(ctrl.K[0], K, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ctrl.R[0], R, rtol=1e-10, atol=1e-12)
    assert ctrl.rank == M
    np.testing.assert_allclose(ctrl.Acl, m.Phi - m.theta @ ctrl.K)
    X = np.linspace(0.1, 1.0, m.nx)
    Ysp = np.ones(8)
    np.testing.assert_allclose(ctrl.move(X, None, Ysp).du, -ctrl.K @ X + ctrl.R @ Ysp)


def test_unconstrained_P_beyond_n_matches_normal_equations():
    m = DualModel.exact(TABLE41, 5)
    ctrl = design.unconstrained(m, 12, 2, 0.1)
    K, _ = direct_gain(m, 12, 2, 0.1)
    np.testing.assert_allclose(ctrl.K[0], K, rtol=1e-9, atol=1e-12)


def test_unconstrained_output_and_move_weights():
    """Eq. 4.9: A* = (A^T Gamma_y A + lam I)^-1 A^T Gamma_y with per-step weights."""
    m = DualModel.exact(FIRST, 8)
    gy = np.linspace(0.5, 2.0, 8)
    lam = np.array([0.1, 0.4])
    ctrl = design.unconstrained(m, 8, 2, lam, gamma_y=gy)
    A = ctrl.A
    G = np.diag(gy)
    Ainv = np.linalg.solve(A.T @ G @ A + np.diag(lam), A.T @ G)
    np.testing.assert_allclose(ctrl.A_star, Ainv, rtol=1e-10)
    np.testing.assert_allclose(ctrl.K[0], Ainv[0] @ ctrl.Phi_p, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("M", [1, 2, 3, 4])
def test_pinv_equals_exact_when_well_conditioned(M):
    m = DualModel.exact(FIRST, 8)
    a = design.unconstrained(m, 8, M, solve="exact")
    b = design.unconstrained(m, 8, M, solve="pinv")
    assert b.rank == M
    np.testing.assert_allclose(b.K, a.K, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.R, a.R, rtol=1e-9, atol=1e-12)


def test_pinv_truncates_rank_for_table41_at_M20():
    """Table 4.1, P = M = 20: cond(A) ~ 7.4e14 > 1/(20 eps), so the default cut-off drops one."""
    m = DualModel.exact(TABLE41, 20)
    pinv = design.unconstrained(m, 20, 20, solve="pinv")
    exact = design.unconstrained(m, 20, 20, solve="exact")
    assert pinv.rank == 19
    assert pinv.rcond == pytest.approx(20 * np.finfo(float).eps)
    assert exact.rank == 20 and exact.rcond is None
    # an explicit, smaller cut-off keeps the full rank
    assert design.unconstrained(m, 20, 20, solve="pinv", rcond=1e-17).rank == 20


def test_gamma_s_needs_steady_state_model():
    m = DualModel.exact(FIRST, 8)
    with pytest.raises(WorkbenchError, match="gamma_s"):
        design.unconstrained(m, 8, 2, gamma_s=1.0)
    with pytest.raises(WorkbenchError, match="gamma_s"):
        design.unconstrained(m, 8, 2, gamma_s=-1.0)


def test_gamma_s_changes_gain_per_eq_4_9():
    """K = C^T N^-1 (A^T Phi_p + gs A_s^T Phi_ss), N = A^T A + lam I + gs A_s^T A_s."""
    m = DualModel.exact(FIRST, 8, steady_state=True)
    base = design.unconstrained(m, 8, 3, 0.1)
    gs = 2.0
    ctrl = design.unconstrained(m, 8, 3, 0.1, gamma_s=gs)
    assert not np.allclose(ctrl.K, base.K)
    A, Pp = ctrl.A, ctrl.Phi_p
    As = np.full((1, 3), m.S_ss[0, 0])
    Phi_ss = np.eye(m.nx)[[m.ss_index(0)]]
    N = A.T @ A + 0.1 * np.eye(3) + gs * As.T @ As
    K = np.linalg.solve(N, A.T @ Pp + gs * As.T @ Phi_ss)[0]
    Rs = np.linalg.solve(N, gs * As.T)[0]
    np.testing.assert_allclose(ctrl.K[0], K, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ctrl.R_s[0], Rs, rtol=1e-10)
    np.testing.assert_allclose(design.steady_state_matrix(m, [3]), As)
    # with gamma_s = 0 the steady-state state carries no gain
    assert base.K[0, m.ss_index(0)] == 0.0 and base.R_s is None


def test_unconstrained_errors():
    m = DualModel.exact(FIRST, 8)
    with pytest.raises(WorkbenchError, match=r"^M\b"):
        design.unconstrained(m, 4, 5)
    with pytest.raises(WorkbenchError, match="solve"):
        design.unconstrained(m, 4, 2, solve="lu")
    with pytest.raises(WorkbenchError, match="lam"):
        design.unconstrained(m, 4, 2, lam=-1.0)
    with pytest.raises(WorkbenchError, match="gamma_y"):
        design.unconstrained(m, 4, 2, gamma_y=[1.0, 2.0, 3.0])
    with pytest.raises(WorkbenchError, match="model"):
        design.unconstrained(DualModel.exact(FIRST, 8, form="absolute"), 4, 2)
    delayed = DualModel.exact(plants.tf([1.0], [1.0, 1.0], delay=1.0, Ts=0.5), 8)
    with pytest.raises(WorkbenchError, match=r"^M\b.*rank"):
        design.unconstrained(delayed, 4, 4)  # two zero rows: A has rank 2 < M


def closed_loop_dc_gain(ctrl):
    """Setpoint -> output dc gain of eq. 4.6 with Y_sp(k) = ysp [1 .. 1]^T."""
    m = ctrl.model
    Acl = m.Phi - m.theta @ ctrl.K
    B = m.theta @ ctrl.R @ np.ones((ctrl.R.shape[1], 1))
    return (m.H @ np.linalg.solve(np.eye(m.nx) - Acl, B)).item()


@pytest.mark.parametrize(
    "model, P, M, lam",
    [
        (DualModel.exact(FIRST, 8), 8, 1, 0.0),
        (DualModel.exact(FIRST, 8), 8, 3, 0.5),
        (DualModel.from_plant(FIRST, 8, slow="dmc"), 8, 2, 0.0),
        (DualModel.from_plant(FIRST, 8, slow="dmc"), 8, 3, 1.0),
        (DualModel.exact(TABLE41, 20), 20, 1, 0.0),
        (DualModel.exact(TABLE41, 20), 20, 2, 0.0),
        (DualModel.exact(TABLE41, 20), 25, 3, 0.01),
        (DualModel.exact(plants.tf([1.0], [1.0, 0.0], Ts=0.5), 6), 6, 2, 0.2),
    ],
    ids=["first-M1", "first-M3-lam", "dmc-M2", "dmc-M3-lam", "t41-M1", "t41-M2", "t41-P25",
         "integrator"],
)
def test_nominal_offset_free_unit_dc_gain(model, P, M, lam):
    """Offset-free tracking of a constant setpoint.

    Derivation: with A2 Delta(1) = 0 the last row of Phi sums to 1, so Phi 1 = 1 and
    Phi_p 1 = 1. At a steady state of eq. 4.6, du = 0, X = Phi X, hence X = c 1 (each
    block) and 0 = -K c 1 + R 1 ysp = C^T A* (ysp - c) 1, so c = ysp whenever
    R 1 = K 1 != 0. Closed-loop stability makes the steady state unique: dc gain 1.
    """
    ctrl = design.unconstrained(model, P, M, lam)
    ones = np.ones(model.nx)
    np.testing.assert_allclose(ctrl.K @ ones, ctrl.R.sum(axis=1), rtol=1e-9)
    assert closed_loop_poles(model, ctrl.K).verdict == "stable"
    assert closed_loop_dc_gain(ctrl) == pytest.approx(1.0, rel=1e-8)


@settings(max_examples=40, deadline=None)
@given(
    S=stable_step_data(min_len=6, max_len=20),
    M=st.integers(1, 4),
    lam=st.floats(0.0, 2.0),
    slow=st.sampled_from(["dmc", "integrating"]),
)
def test_gain_row_sum_equals_setpoint_gain_sum(S, M, lam, slow):
    """K 1 = R 1 for every incremental dual model (Phi 1 = 1): the basis of offset-freeness."""
    n = S.size - 1
    m = DualModel.dmc(S, n) if slow == "dmc" else DualModel.integrating(S, n)
    P = S.size
    assume(M <= P)
    A = design.dynamic_matrix(S, P, M)
    assume(design.cond(A) < 1e6)
    ctrl = design.unconstrained(m, P, M, lam)
    np.testing.assert_allclose(ctrl.K @ np.ones(m.nx), ctrl.R.sum(axis=1), rtol=1e-7,
                               atol=1e-9 * np.max(np.abs(ctrl.R)))


# --------------------------------------------------------------------------- conditioning


@st.composite
def matrices(draw, max_dim=6):
    p = draw(st.integers(1, max_dim))
    q = draw(st.integers(1, p))
    vals = draw(st.lists(st.floats(-5, 5), min_size=p * q, max_size=p * q))
    A = np.array(vals).reshape(p, q)
    s = np.linalg.svd(A, compute_uv=False)
    assume(s[-1] > 1e-3 * max(s[0], 1e-300) and s[0] > 1e-3)
    return A


@settings(max_examples=50, deadline=None)
@given(A=matrices())
def test_cond_is_2norm_and_cond_lam_at_zero(A):
    """Cond(A) = S_max / S_min (2-norm), eq. 4.10 at lam = 0 gives the same."""
    assert design.cond(A) == pytest.approx(np.linalg.cond(A, 2), rel=1e-9)
    assert design.cond_lam(A, 0.0) == pytest.approx(design.cond(A), rel=1e-12)


@settings(max_examples=50, deadline=None)
@given(A=matrices(), l1=st.floats(0.0, 100.0), dl=st.floats(1e-3, 100.0))
def test_cond_lam_decreasing_in_lam(A, l1, dl):
    """Eq. 4.10: Cond(A, lam) is non-increasing in lam (strictly when C0 > 1), and >= 1."""
    c1, c2 = design.cond_lam(A, l1), design.cond_lam(A, l1 + dl)
    assert c2 <= c1 * (1 + 1e-12)
    assert c2 >= 1.0 - 1e-12
    if design.cond(A) > 1.0 + 1e-6:
        assert c2 < c1


@settings(max_examples=50, deadline=None)
@given(A=matrices(), lam=st.floats(0.0, 10.0))
def test_cond_weighted_equals_cond_of_normal_matrix(A, lam):
    """cond(A^T A + lam I), the matrix actually inverted (sec. 4.4.2) = Cond(A, lam)^2."""
    Nm = A.T @ A + lam * np.eye(A.shape[1])
    direct = np.linalg.cond(Nm, 2)
    assert design.cond_weighted(A, lam) == pytest.approx(direct, rel=1e-7)
    assert design.cond_weighted(A, lam) == pytest.approx(design.cond_lam(A, lam) ** 2, rel=1e-9)


def test_cond_weighted_with_gamma_s_and_errors():
    A = toeplitz_reference(FIRST.step(8), 8, 3)
    As = np.ones((1, 3))
    Nm = A.T @ A + 0.2 * np.eye(3) + 3.0 * As.T @ As
    assert design.cond_weighted(A, 0.2, gamma_s=3.0, A_s=As) == pytest.approx(
        np.linalg.cond(Nm), rel=1e-9)
    with pytest.raises(WorkbenchError, match="A_s"):
        design.cond_weighted(A, 0.2, gamma_s=3.0)
    with pytest.raises(WorkbenchError, match="lam"):
        design.cond_lam(A, -1.0)
    with pytest.raises(WorkbenchError, match=r"^A\b"):
        design.cond(np.zeros((0, 2)))
    assert design.cond(np.array([[1.0, 0.0], [0.0, 0.0]])) == np.inf
    assert design.cond_lam(np.array([[1.0, 0.0], [0.0, 0.0]]), 0.0) == np.inf


@settings(max_examples=40, deadline=None)
@given(S=stable_step_data(min_len=3, max_len=20))
def test_variance_explained_bounded_monotone_and_complete(S):
    """Sec. 4.4.1 step 5: r in [0, 1], non-decreasing in M (nested column spaces), 1 at M = P."""
    P = S.size
    A_a = design.dynamic_matrix(S, P, P)
    ves = [design.variance_explained(A_a, design.dynamic_matrix(S, P, M)) for M in range(1, P + 1)]
    assert all(0.0 <= v <= 1.0 for v in ves)
    assert all(b >= a - 1e-9 for a, b in zip(ves, ves[1:], strict=False))
    if S[0] != 0.0:
        assert ves[-1] == pytest.approx(1.0, abs=1e-9)


def test_variance_explained_definition():
    """r = 1 - ||E||_F^2 / ||A_a||_F^2 with E = A_a - A A* A_a (least squares)."""
    S = TABLE41.step(10)
    A_a = design.dynamic_matrix(S, 10, 10)
    A = A_a[:, :3]
    E = A_a - A @ np.linalg.lstsq(A, A_a, rcond=None)[0]
    expected = 1 - np.sum(E**2) / np.sum(A_a**2)
    assert design.variance_explained(A_a, A) == pytest.approx(expected, rel=1e-12)
    assert design.variance_explained(A_a, A, rcond=1e-12) == pytest.approx(expected, rel=1e-10)
    with pytest.raises(WorkbenchError, match="A_a"):
        design.variance_explained(np.zeros((3, 3)), np.eye(3)[:, :1])


# Table 4.1 (thesis p. 58): (0.0014 q^-1 + 0.0054 q^-2)/(1 - 1.94 q^-1 + 0.9527 q^-2), P = 20


@pytest.mark.parametrize("M, printed, digits", [(1, 1.0, 1), (2, 41.97, 2), (3, 668.81, 2)])
def test_table41_condition_numbers(M, printed, digits):
    A = design.dynamic_matrix(TABLE41.step(20), 20, M)
    assert round(design.cond(A), digits) == printed


def test_table41_condition_numbers_M4_and_M20():
    S = TABLE41.step(20)
    c4 = design.cond(design.dynamic_matrix(S, 20, 4))
    assert round(c4 / 1e3, 2) == 2.49  # printed 2.49 x 10^3
    c20 = design.cond(design.dynamic_matrix(S, 20, 20))
    assert c20 == pytest.approx(7.44e14, rel=0.01)


@pytest.mark.parametrize("M, printed", [(1, 95.93), (2, 99.28)])
def test_table41_variance_explained(M, printed):
    S = TABLE41.step(20)
    A_a = design.dynamic_matrix(S, 20, 20)
    ve = design.variance_explained(A_a, design.dynamic_matrix(S, 20, M))
    assert round(100 * ve, 2) == printed


def test_table41_decompose_selects_M2():
    """Steps 1-6 of sec. 4.4.1 with r >= 95 % and Cond <= 100: M = 2 (as the thesis)."""
    dec = design.decompose(TABLE41.step(20), 20)
    assert dec.M == 2
    Ms = [row["M"] for row in dec.rows]
    assert Ms == list(range(19, 1, -1))
    assert dec.rows[-1]["accepted"] and not any(row["accepted"] for row in dec.rows[:-1])
    assert dec.rows[-1]["cond"] == pytest.approx(41.974, rel=1e-4)
    assert dec.ve_min == 0.95 and dec.cond_max == 100.0


def test_decompose_thresholds_and_errors():
    S = TABLE41.step(20)
    assert design.decompose(S, 20, cond_max=1000.0).M == 3
    # nothing meets both thresholds: the smallest cond among those with r >= ve_min
    # (M = 7: r(7) = 0.99922, r(6) = 0.99884 < 0.999)
    dec = design.decompose(S, 20, ve_min=0.999)
    assert dec.M == 7 and not any(row["accepted"] for row in dec.rows)
    assert [row["M"] for row in dec.rows] == list(range(19, 0, -1))
    # and M = 1 when no M explains enough
    assert design.decompose(S, 20, ve_min=1.1).M == 1
    assert design.decompose(S, 20, M_start=5).rows[0]["M"] == 5
    with pytest.raises(WorkbenchError, match=r"^P\b"):
        design.decompose(S, 1)


@settings(max_examples=50, deadline=None)
@given(A=matrices(), frac=st.floats(0.05, 0.95))
def test_lam_for_cond_hits_target(A, frac):
    """Eq. 4.11: lam = S_min^2 (C0^2 - C_max^2)/(C_max^2 - 1) gives Cond(A, lam) = C_max."""
    C0 = design.cond(A)
    assume(C0 > 1.01)
    C_max = 1.0 + frac * (C0 - 1.0)
    lam = design.lam_for_cond(C_max, A=A)
    assert lam > 0
    assert design.cond_lam(A, lam) == pytest.approx(C_max, rel=1e-9)
    # the same from (S_min, C0)
    smin = np.linalg.svd(A, compute_uv=False)[-1]
    assert design.lam_for_cond(C_max, S_min=smin, C0=C0) == pytest.approx(lam, rel=1e-9)


def test_lam_for_cond_already_good_singular_and_errors():
    A = np.diag([2.0, 1.0])
    assert design.lam_for_cond(5.0, A=A) == 0.0
    sing = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    lam = design.lam_for_cond(10.0, A=sing)
    assert design.cond_lam(sing, lam) == pytest.approx(10.0, rel=1e-12)
    with pytest.raises(WorkbenchError, match="C_max"):
        design.lam_for_cond(1.0, A=A)
    with pytest.raises(WorkbenchError, match="lam_for_cond"):
        design.lam_for_cond(5.0, S_min=1.0)


@settings(max_examples=25, deadline=None)
@given(st.floats(min_value=0.5, max_value=60.0), st.floats(min_value=0.0, max_value=2.0),
       st.integers(min_value=3, max_value=40),
       st.sampled_from([10.0, 100.0, 1e4]), st.sampled_from([0.9, 0.95, 0.999]))
def test_decompose_bracket_chooses_the_scans_M(tau, zeta, P, cond_max, ve_min):
    """search="bracket" (one QR, O(log P) SVDs) gives the M of the thesis's scan."""
    G = plants.tf([1.0], [tau * tau, 2 * zeta * tau, 1.0], Ts=1.0)
    S = G.step(P, 1.0)
    a = design.decompose(S, P, cond_max=cond_max, ve_min=ve_min)
    b = design.decompose(S, P, cond_max=cond_max, ve_min=ve_min, search="bracket")
    assert b.M == a.M
    assert len(b.rows) <= 2 * int(np.log2(P)) + 3
    scan = {r["M"]: r for r in a.rows}
    for r in b.rows:               # the rows it evaluated equal the scan's, to rounding
        if r["M"] in scan and np.isfinite(r["cond"]):
            assert r["cond"] == pytest.approx(scan[r["M"]]["cond"], rel=1e-8)
            assert r["ve"] == pytest.approx(scan[r["M"]]["ve"], abs=1e-12)


def test_decompose_bracket_on_mimo_matches_the_scan():
    def ch(k, tau):
        return plants.tf([k], [tau, 1.0], Ts=1.0)

    G = plants.mimo([[ch(12.8, 16.7), ch(-18.9, 21.0)], [ch(6.6, 10.9), ch(-19.4, 14.4)]])
    S = G.step(20, 1.0)
    for cm in (10.0, 100.0, 1e3):
        a = design.decompose(S, 20, cond_max=cm)
        b = design.decompose(S, 20, cond_max=cm, search="bracket")
        assert a.M == b.M
