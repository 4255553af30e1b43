"""Tests of workbench.analysis.controllability: sec. 2.5 of the thesis (eqs. 2.13-2.17).

The thesis model of sec. 2.5.1 (1/((s+1)(3s+1)(5s+1)), Ts = 1, absolute-input
form, n = 11) is used for structural facts only; its printed numbers are compared
in studies/ch2_controllability.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from tests import tolerances
from workbench.analysis import (
    controllability_report,
    controllable_basis,
    ctrb,
    ctrb_summary,
    ctrbf_default_tol,
    krylov_basis,
    numerical_rank,
    obsv,
    staircase,
    steady_state_controllable,
)
from workbench.analysis.controllability import absolute_steady_state_system
from workbench.base.errors import WorkbenchError
from workbench.model import plants
from workbench.model.dualmodel import DualModel

THIRD_ORDER = plants.tf([1.0], np.polymul(np.polymul([1, 1], [3, 1]), [5, 1]), Ts=1.0)
EPS = np.finfo(float).eps


def thesis_model() -> DualModel:
    """Sec. 2.5.1: absolute-input dual model, full A(q^-1) in the last row, 12 states."""
    return DualModel.from_plant(THIRD_ORDER, 11, form="absolute")


def random_orthogonal(rng, n):
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def planted(nx, nc, seed):
    """(A, B) = T^T ([[Auc, 0], [A21, Ac]], [0; Bc]) T with (Ac, Bc) in Hessenberg form.

    Ac is upper Hessenberg with sub-diagonal entries of modulus in [0.5, 1.5] and
    Bc = b e_1 (|b| in [0.5, 1.5]), so the Krylov residuals of the controllable part
    are exactly |b| and the |sub-diagonals| (well separated from zero), and the
    controllable subspace has dimension exactly nc.
    """
    rng = np.random.default_rng(seed)
    nuc = nx - nc
    Ac = np.triu(rng.uniform(-1, 1, (nc, nc)), -1)
    sub = rng.uniform(0.5, 1.5, nc - 1) * rng.choice([-1, 1], nc - 1)
    Ac[np.arange(1, nc), np.arange(nc - 1)] = sub
    Bc = np.zeros((nc, 1))
    Bc[0, 0] = rng.uniform(0.5, 1.5) * rng.choice([-1, 1])
    Abar = np.zeros((nx, nx))
    Abar[:nuc, :nuc] = rng.uniform(-1, 1, (nuc, nuc))
    Abar[nuc:, :nuc] = rng.uniform(-1, 1, (nc, nuc))
    Abar[nuc:, nuc:] = Ac
    Bbar = np.vstack([np.zeros((nuc, 1)), Bc])
    T = random_orthogonal(rng, nx)
    return T.T @ Abar @ T, T.T @ Bbar


# --------------------------------------------------------------------------- ctrb / obsv


def test_ctrb_small_system_direct_formula():
    A = np.array([[0.5, 1.0, 0.0], [0.0, 0.2, 1.0], [0.1, 0.0, 0.3]])
    B = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    C = ctrb(A, B)
    assert C.shape == (3, 6)
    expected = np.hstack([B, A @ B, A @ A @ B])
    # products of up to 3 x 3 terms, associated differently: rounding of | A |^2 | B |
    scale = np.max(np.abs(A) @ np.abs(A) @ np.abs(B))
    np.testing.assert_allclose(C, expected, rtol=0, atol=tolerances.rounding(3, scale))
    C2 = ctrb(A, B, k=2)
    np.testing.assert_allclose(C2, expected[:, :4])
    assert ctrb(A, B[:, 0]).shape == (3, 3)  # flat vector = one input
    np.testing.assert_allclose(ctrb(A, B[:, 0]), expected[:, ::2])


def test_obsv_small_system_direct_formula():
    A = np.array([[0.5, 1.0], [-0.2, 0.3]])
    H = np.array([[1.0, 2.0]])
    O = obsv(A, H)
    np.testing.assert_allclose(O, np.vstack([H, H @ A]))
    assert obsv(A, H[0], k=4).shape == (4, 2)
    np.testing.assert_allclose(obsv(A, H, k=4)[3], H[0] @ np.linalg.matrix_power(A, 3))


@pytest.mark.parametrize("form", ["absolute", "incremental"])
@pytest.mark.parametrize("n", [3, 11, 20])
def test_dual_model_observability_matrix_is_identity(form, n):
    """Eq. 2.17: [H; H Phi; ..; H Phi^n] = I_(n+1), exactly (shift structure)."""
    m = DualModel.from_plant(THIRD_ORDER, n, form=form)
    assert np.array_equal(obsv(m.Phi, m.H), np.eye(n + 1))


def test_dual_model_ctrb_columns_are_shifted_markov_windows():
    """C[:, i] = [h_(i+1) .. h_(i+12)] for the absolute-input exact model."""
    m = thesis_model()
    C = ctrb(m.Phi, m.theta)
    h = THIRD_ORDER.impulse(30).ravel()
    # Phi^i theta (i <= 11 products of the shift structure + the A-row) vs the plant's
    # own impulse response: both rounding, 12 x 12 products of entries <= max |h|
    tol = tolerances.rounding(12 * 12, np.max(np.abs(h)))
    for i in range(12):
        np.testing.assert_allclose(C[:, i], h[i: i + 12], rtol=0, atol=tol)


# --------------------------------------------------------------------------- rank / summary


def test_numerical_rank_explicit_and_matlab_default():
    M = np.diag([1.0, 1e-3, 1e-9, 1e-17])
    assert numerical_rank(M, 1e-2).rank == 1
    assert numerical_rank(M, 1e-6).rank == 2
    assert numerical_rank(M, 1e-12).rank == 3
    assert numerical_rank(M, 1e-20).rank == 4
    r = numerical_rank(M)
    assert r.rule == "max(size)*eps*sigma_max"
    assert r.tol == pytest.approx(4 * EPS * 1.0)
    assert r.rank == 3
    assert numerical_rank(M, 1e-6).rule == "explicit"
    np.testing.assert_allclose(r.singular_values, [1.0, 1e-3, 1e-9, 1e-17])


def test_ctrb_summary_small_system():
    A = np.array([[0.0, 1.0], [-0.5, 1.2]])
    b = np.array([0.0, 1.0])
    s = ctrb_summary(A, b)
    C = np.column_stack([b, A @ b])
    assert s.det == pytest.approx(np.linalg.det(C))
    assert s.det_sign == np.sign(np.linalg.det(C))
    assert s.log10_abs_det == pytest.approx(np.log10(abs(np.linalg.det(C))))
    assert s.cond == pytest.approx(np.linalg.cond(C, 2))
    assert s.rank == 2 and s.rank_tol_rule == "max(size)*eps*sigma_max"
    s1 = ctrb_summary(A, b, tol=10.0)
    assert s1.rank == 0 and s1.rank_tol == 10.0 and s1.rank_tol_rule == "explicit"


def test_ctrb_summary_det_does_not_underflow():
    """slogdet keeps sign and log10 |det| far below the double range."""
    A = np.diag(np.ones(39), k=-1)  # down shift
    b = np.zeros(40)
    b[0] = 1e-20
    s = ctrb_summary(A, b)  # C = 1e-20 I_40: det = 1e-800, not a double
    np.testing.assert_allclose(s.C, 1e-20 * np.eye(40))
    assert s.det is None
    assert s.det_sign == 1.0
    assert s.log10_abs_det == pytest.approx(-800.0, rel=1e-12)
    assert s.det_text == "1.0000e-800"
    assert s.cond == pytest.approx(1.0)


def test_ctrb_summary_singular_and_nonsquare():
    A = np.diag([0.5, 0.5])
    s = ctrb_summary(A, np.array([1.0, 0.0]))
    assert s.det == 0.0 and s.det_sign == 0.0 and s.log10_abs_det == -np.inf
    assert s.cond == np.inf and s.rank == 1
    wide = ctrb_summary(A, np.eye(2))
    assert wide.C.shape == (2, 4) and wide.det is None and wide.det_sign is None


def test_thesis_model_ctrb_rank_depends_on_tolerance():
    """Exact model: C has rank 3 (3rd-order plant); only noise below 1e-15 beyond it."""
    m = thesis_model()
    s = ctrb_summary(m.Phi, m.theta)
    assert s.rank == 3
    assert s.singular_values[2] > 1e-3 > 1e-14 > s.singular_values[3]
    assert ctrb_summary(m.Phi, m.theta, tol=1e-10).rank == 3
    assert ctrb_summary(m.Phi, m.theta, tol=1e-25).rank == 12


# --------------------------------------------------------------------------- staircase


def check_staircase(st_, Phi, theta):
    nx = Phi.shape[0]
    scale = max(1.0, np.linalg.norm(Phi, 2), np.linalg.norm(theta, 2))
    # Gram-Schmidt done twice keeps T orthogonal to O(n eps); T Phi T^T is n x n products
    np.testing.assert_allclose(st_.T @ st_.T.T, np.eye(nx), atol=tolerances.rounding(nx))
    np.testing.assert_allclose(st_.Phi_bar, st_.T @ Phi @ st_.T.T,
                               atol=tolerances.rounding(nx, scale))
    # what is zeroed is what the staircase dropped: below its tolerance (relative to
    # max(||Phi||, ||theta||)) plus rounding
    dropped = st_.tol * scale + tolerances.rounding(nx, scale)
    assert np.max(np.abs(st_.Phi_zero), initial=0.0) <= dropped
    assert np.max(np.abs(st_.theta_uc), initial=0.0) <= dropped
    assert st_.Phi_c.shape == (st_.nc, st_.nc)
    assert st_.Phi_uc.shape == (nx - st_.nc, nx - st_.nc)


@pytest.mark.parametrize("order", ["uncontrollable_first", "controllable_first"])
def test_staircase_known_uncontrollable_mode(order):
    """A = V diag(0.5, 0.8, 0.9) V^T, B = V [1, 1, 0]^T: mode 0.9 is uncontrollable."""
    V = random_orthogonal(np.random.default_rng(1), 3)
    A = V @ np.diag([0.5, 0.8, 0.9]) @ V.T
    B = V @ np.array([1.0, 1.0, 0.0])
    st_ = staircase(A, B, 1e-10, order=order)
    assert st_.nc == 2
    check_staircase(st_, A, B[:, None])
    # A is symmetric (normal): each eigenvalue's condition is 1, ||A|| = 0.9
    tol = tolerances.rounding(3, 0.9)
    np.testing.assert_allclose(np.sort(st_.controllable_poles.real), [0.5, 0.8], atol=tol)
    np.testing.assert_allclose(st_.uncontrollable_poles.real, [0.9], atol=tol)
    if order == "uncontrollable_first":
        assert abs(st_.theta_bar[-1, 0]) == pytest.approx(np.linalg.norm(B))
        np.testing.assert_allclose(st_.Phi_bar[:1, 1:], 0.0, atol=tol)  # upper right zero
    else:
        assert st_.theta_bar[0, 0] == pytest.approx(np.linalg.norm(B))
        np.testing.assert_allclose(st_.Phi_bar[2:, :2], 0.0, atol=tol)  # lower left zero


def test_staircase_sign_convention_and_ctrbf_layout():
    """theta_c = [0 .. 0, ||theta||] and positive Arnoldi couplings above the diagonal."""
    A, B = planted(6, 4, seed=3)
    st_ = staircase(A, B, 1e-10)
    assert st_.nc == 4
    tc = st_.theta_c[:, 0]
    zero = tolerances.rounding(6, max(np.linalg.norm(A, 2), np.linalg.norm(B)))  # T B
    np.testing.assert_allclose(tc[:-1], 0.0, atol=zero)
    assert tc[-1] == pytest.approx(np.linalg.norm(B))
    # reversed Krylov order: q_(j+1)^T A q_j sits at Phi_c[nc-j-2, nc-j-1] and is > 0
    for j in range(st_.nc - 1):
        assert st_.Phi_c[st_.nc - j - 2, st_.nc - j - 1] > 0
    # reversed Hessenberg: zeros above the first super-diagonal
    assert np.max(np.abs(np.triu(st_.Phi_c, 2))) <= zero


def test_staircase_fully_controllable_and_uncontrollable():
    A = np.array([[0.0, 1.0], [-0.5, 1.2]])
    st_ = staircase(A, [0.0, 1.0], 1e-12)
    assert st_.nc == 2 and st_.Phi_uc.shape == (0, 0) and st_.uncontrollable_poles.size == 0
    st0 = staircase(A, [0.0, 0.0], 1e-12)
    assert st0.nc == 0 and st0.controllable_poles.size == 0
    np.testing.assert_allclose(st0.T, np.eye(2))


def test_staircase_output_matrix_and_multi_input():
    A, B1 = planted(7, 3, seed=5)
    B = np.hstack([B1, 2.0 * B1])  # second input adds nothing
    H = np.ones((1, 7))
    st_ = staircase(A, B, 1e-10, H=H)
    assert st_.nc == 3 and st_.block_sizes == (1, 1, 1)
    np.testing.assert_allclose(st_.H_bar, H @ st_.T.T)
    check_staircase(st_, A, B)


@settings(max_examples=60, deadline=None)
@given(nx=st.integers(2, 9), data=st.data(), seed=st.integers(0, 2**31 - 1))
def test_staircase_recovers_planted_controllable_dimension(nx, data, seed):
    nc = data.draw(st.integers(1, nx))
    A, B = planted(nx, nc, seed)
    st_ = staircase(A, B, 1e-8)
    assert st_.nc == nc
    check_staircase(st_, A, B)
    # same core as the closed-loop poles' basis
    assert controllable_basis(A, B, 1e-8).shape[1] == nc


def test_staircase_and_controllable_basis_share_the_krylov_core():
    m = thesis_model()
    st_ = staircase(m.Phi, m.theta, 1e-13)
    kb = krylov_basis(m.Phi, m.theta, 1e-13)
    np.testing.assert_allclose(st_.T[-kb.dim:][::-1], kb.Q.T, atol=0)
    Q = controllable_basis(m.Phi, m.theta, 1e-10)
    assert Q.shape[1] == 3
    # two orthonormal bases of the same 3-dim. space: |Q^T Q'| = I up to the rounding of
    # the 12-row Gram-Schmidt (the 4th residual, 3e-14, is far below both tolerances)
    np.testing.assert_allclose(np.abs(Q.T @ kb.Q), np.eye(3), atol=tolerances.rounding(12))


def test_thesis_model_controllable_part_is_the_plant():
    """Sec. 2.5.2 with tol ~1e-13: nc = 3, eig(Phi_c) = e^-1, e^-1/3, e^-1/5."""
    m = thesis_model()
    st_ = staircase(m.Phi, m.theta, 1e-13)
    assert st_.nc == 3
    check_staircase(st_, m.Phi, m.theta)
    # eigenvalues of the computed 3 x 3 block: Wilkinson's bound with the 12-state
    # staircase's rounding (n = 12, ||Phi||) over each eigenvalue's condition (5e-14 here)
    _, cond_tol = tolerances.eigenvalue_conditions(st_.Phi_c, n=12,
                                                   scale=np.linalg.norm(m.Phi, 2))
    np.testing.assert_allclose(np.sort(st_.controllable_poles.real),
                               np.exp([-1.0, -1.0 / 3.0, -1.0 / 5.0]), atol=cond_tol.max())
    assert np.max(np.abs(st_.controllable_poles.imag)) <= cond_tol.max()
    # the 4th Krylov residual is rounding noise, the 3rd is O(0.1)
    assert st_.residuals[2] > 0.1 and st_.residuals[3] < 1e-13
    # any tolerance in the gap gives the same split
    for tol in (1e-12, 1e-8, 1e-3):
        assert staircase(m.Phi, m.theta, tol).nc == 3


def test_thesis_model_ctrbf_default_tolerance_is_too_tight():
    """MATLAB ctrbf's default 12 ||Phi||_1 eps (~7.7e-15) lies below the 4th residual:
    the staircase then splits nothing off (nc = 12)."""
    m = thesis_model()
    tol = ctrbf_default_tol(m.Phi)
    assert tol == pytest.approx(12 * np.linalg.norm(m.Phi, 1) * EPS)
    assert tol < 1e-14
    assert staircase(m.Phi, m.theta, tol).nc == 12


# --------------------------------------------------------------------------- steady state


def test_steady_state_controllable_by_du_not_by_u():
    m = DualModel.from_plant(THIRD_ORDER, 11, steady_state=True)
    du = steady_state_controllable(m, by="du")
    u = steady_state_controllable(m, by="u")
    assert du.controllable is True and du.row_rank == (1,)
    assert du.input_coefficient[0, 0] == pytest.approx(1.0)  # S_ss = gain
    assert u.controllable is False and u.row_rank == (0,)
    assert u.input_coefficient[0, 0] == 0.0 and u.row_norm == (0.0,)
    assert u.distance[0] == pytest.approx(1.0)
    assert du.tol == u.tol


def test_absolute_steady_state_system_is_eq_2_16_plus_integrator():
    m = DualModel.from_plant(THIRD_ORDER, 11, steady_state=True)
    Phi, theta, ss = absolute_steady_state_system(m)
    ref = DualModel.from_plant(THIRD_ORDER, 11, form="absolute")
    # the A-row coefficients come by polynomial division by Delta (up to 4 terms each)
    np.testing.assert_allclose(Phi[:12, :12], ref.Phi, atol=tolerances.rounding(4, 3.0))
    np.testing.assert_allclose(theta[:12], ref.theta, atol=tolerances.rounding(12, 1.0))
    assert ss == [12] and Phi[12, 12] == 1.0 and theta[12, 0] == 0.0
    assert np.all(Phi[12, :12] == 0) and np.all(Phi[:12, 12] == 0)


def test_steady_state_mimo_and_dmc():
    W = plants.mimo([[plants.tf([2.0], [4.0, 1.0]), plants.tf([1.0], [2.0, 1.0])]], Ts=1.0)
    m = DualModel.from_plant(W, 6, steady_state=True)
    assert steady_state_controllable(m, "du").controllable
    assert not steady_state_controllable(m, "u").controllable
    d = DualModel.from_plant(THIRD_ORDER, 8, slow="dmc", steady_state=True)
    assert steady_state_controllable(d, "du").controllable
    assert not steady_state_controllable(d, "u").controllable


# --------------------------------------------------------------------------- report


def test_controllability_report_fields_and_its_json():
    import json

    from workbench.base.jsonify import to_json

    m = DualModel.from_plant(THIRD_ORDER, 11, steady_state=True)
    rep = controllability_report(m)
    doc = to_json(rep)
    json.dumps(doc, allow_nan=False)
    assert rep.controllable_dim == 4  # 3 plant poles + the integrator of Delta
    assert rep.staircase_tol_rule.startswith("1e-10")
    poles = sorted(z["re"] for z in doc["controllable_poles"])
    assert poles == sorted(np.real(rep.controllable_poles))
    # staircase at 1e-10 of the 13-state steady-state system: the block it drops is below
    # 1e-10 max(||Phi||, ||theta||); Wilkinson's bound over each eigenvalue's condition
    Phi_s, theta_s, _ = absolute_steady_state_system(m)
    st_ = staircase(Phi_s, theta_s, 1e-10)
    scale = max(np.linalg.norm(Phi_s, 2), np.linalg.norm(theta_s))
    bound = tolerances.eigenvalue_conditions(
        st_.Phi_c, perturbation=1e-10 * scale + tolerances.rounding(13, scale))[1].max()
    np.testing.assert_allclose(poles, np.exp([-1.0, -1.0 / 3.0, -1.0 / 5.0, 0.0]), atol=bound)
    assert doc["steady_state"] == {"by_du": True, "by_u": False, "tol": 1e-10}
    assert rep.steady_state.by_du and not rep.steady_state.by_u
    assert rep.observability_identity is True
    rep2 = controllability_report(thesis_model(), tol=1e-13, rank_tol=1e-10)
    assert rep2.staircase_tol == 1e-13 and rep2.staircase_tol_rule == "explicit"
    assert rep2.rank == 3 and rep2.rank_tol == 1e-10
    assert rep2.steady_state is None and "steady_state" not in to_json(rep2)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: ctrb(np.ones((2, 3)), np.ones(2)), "Phi"),
        (lambda: ctrb(np.eye(2), np.ones(3)), "theta"),
        (lambda: ctrb(np.eye(2), np.ones(2), k=0), "k"),
        (lambda: ctrb(np.eye(2), [np.nan, 1.0]), "Phi, theta"),
        (lambda: obsv(np.eye(2), np.ones((1, 3))), "H"),
        (lambda: obsv(np.ones(3), np.ones(3)), "Phi"),
        (lambda: obsv(np.eye(2), np.ones(2), k=1.5), "k"),
        (lambda: numerical_rank(np.eye(2), tol=-1.0), "tol"),
        (lambda: numerical_rank(np.zeros((0, 2))), "M"),
        (lambda: ctrb_summary(np.eye(2), np.ones(2), tol=0.0), "tol"),
        (lambda: staircase(np.eye(2), np.ones(2), None), "tol"),
        (lambda: staircase(np.eye(2), np.ones(2), 0.0), "tol"),
        (lambda: staircase(np.eye(2), np.ones(2), 1e-9, order="ctrbf"), "order"),
        (lambda: staircase(np.eye(2), np.ones(2), 1e-9, H=np.ones(3)), "H"),
        (lambda: staircase(np.eye(3), np.ones(2), 1e-9), "theta"),
        (lambda: ctrbf_default_tol(np.ones((2, 3))), "Phi"),
        (lambda: krylov_basis(np.eye(2), np.ones(2), 0.0), "threshold"),
        (lambda: steady_state_controllable(thesis_model(), "du"), "model"),
        (lambda: steady_state_controllable(np.eye(2), "du"), "model"),
        (lambda: steady_state_controllable(
            DualModel.from_plant(THIRD_ORDER, 5, steady_state=True), "v"), "by"),
        (lambda: steady_state_controllable(
            DualModel.from_plant(THIRD_ORDER, 5, steady_state=True), "du", tol=0), "tol"),
        (lambda: controllability_report("model"), "model"),
        (lambda: controllability_report(thesis_model(), rel_tol=-1), "rel_tol"),
    ],
)
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(WorkbenchError, match=rf"^{name}\b"):
        call()


def test_absolute_system_needs_delta_factor():
    S = THIRD_ORDER.step(10)
    m = DualModel.from_step(S, 5, [0.5], steady_state=True)  # 1 - 0.5 q^-1: no Delta
    with pytest.raises(WorkbenchError, match="^model: .*Delta"):
        absolute_steady_state_system(m)


def test_scipy_orthogonal_complement_reference():
    """The uncontrollable rows span the orthogonal complement of the Krylov space."""
    A, B = planted(6, 2, seed=11)
    st_ = staircase(A, B, 1e-10)
    Kry = ctrb(A, B)[:, :2]
    ref = scipy.linalg.null_space(Kry.T, rcond=1e-12)
    Tuc = st_.T[:4]
    # principal cosines of two orthonormal bases of one space: 1 up to rounding over the
    # gap sigma_2(Kry) (the subspace's condition)
    gap = np.linalg.svd(Kry, compute_uv=False)[-1] / np.linalg.norm(Kry, 2)
    np.testing.assert_allclose(np.abs(np.linalg.svd(Tuc @ ref, compute_uv=False)), 1.0,
                               atol=tolerances.rounding(6, 1.0, 1.0 / gap))
