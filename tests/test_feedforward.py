"""Measured disturbances and predictive feedforward (sec. 5.2-5.3, eqs. 5.1-5.13)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from studies.cases import THIRD_ORDER
from workbench import design
from workbench.app.report import run_studies
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import to_json
from workbench.estimation import feedforward as ff
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.simulation import simulate

DIST = plants.tf([1.0], [10.0, 1.0], Ts=1.0)


def _loop(ctrl, dm, K_FF, steps, *, plant=None, d=1.0, disturbance_plant=None,
          observer="dmc", method="python"):
    """A unit measured step (default) at setpoint 0 with the feedforward controller; the
    true disturbance channel is dm.measured unless given."""
    dp = disturbance_plant if disturbance_plant is not None else dm.measured
    return simulate(ff.FeedforwardMPC(ctrl, dm, K_FF), plant, steps, setpoint=0.0, measured=d,
                    disturbance_plant=dp, observer=observer, method=method)


@pytest.fixture(scope="module")
def case():
    dm = ff.with_disturbances(DualModel.exact(THIRD_ORDER, n=10), measured=DIST)
    return design.unconstrained(dm.model, 9, 2), dm


def _small():
    """A small first-order case (n = 4, P = 4, M = 2) for direct numpy comparisons."""
    plant = plants.tf([2.0], [4.0, 1.0], Ts=1.0)
    dm = ff.with_disturbances(DualModel.exact(plant, n=4), measured=plants.tf([1.0], [2.0, 1.0],
                                                                             Ts=1.0))
    return plant, dm, design.unconstrained(dm.model, 4, 2)


# ----------------------------------------------------------------------- eq. 5.1 / 5.2
def test_gamma_holds_the_disturbance_step_coefficients(case):
    _, dm = case
    G = DIST.step(11)
    np.testing.assert_allclose(dm.Gamma[:, 0], G, rtol=0, atol=1e-15)
    assert dm.model.Gamma is dm.Gamma and dm.nd == 1 and dm.T is None


@pytest.mark.parametrize("kw", [{}, {"steady_state": True}, {"delay": 2}])
def test_gamma_is_laid_out_like_theta(kw):
    """The process itself as the 'disturbance' gives Gamma == theta (same layout)."""
    plant = plants.tf([1.0], [3.0, 1.0], delay=2.0 if "delay" in kw else 0.0, Ts=1.0)
    model = DualModel.exact(plant, n=6, **kw)
    dm = ff.with_disturbances(model, measured=plant)
    np.testing.assert_allclose(dm.Gamma, model.theta, rtol=0, atol=1e-14)


def test_B_is_the_disturbance_dynamic_matrix(case):
    ctrl, dm = case
    G = DIST.step(20)
    for N_FF in (1, 2, 5, 9):
        B = ff.dynamic_feedforward_matrix(dm, 9, N_FF)
        assert B.shape == (9, N_FF)
        for i in range(9):
            for j in range(N_FF):
                want = G[i - j] if i >= j else 0.0  # B[i, j] = G_{i-j+1}, 0-based G[i-j]
                assert B[i, j] == pytest.approx(want, abs=1e-14)


def test_dynamic_feedback_matrix_of_a_step_T_is_lower_triangular_ones():
    model = DualModel.exact(THIRD_ORDER, n=10)
    dm = ff.with_disturbances(model, unmeasured="step")
    np.testing.assert_array_equal(dm.T[:, 0], np.ones(11))
    C = ff.dynamic_feedback_matrix(dm, 9, 3)
    np.testing.assert_allclose(C, np.tril(np.ones((9, 3))), atol=1e-12)


# -------------------------------------------------------------------- K_FF formulas
def test_F_and_dynamic_KFF_against_direct_numpy():
    _, dm, ctrl = _small()
    G = np.asarray(plants.tf([1.0], [2.0, 1.0], Ts=1.0).step(4))
    Gam = dm.Gamma[:, 0]
    for N_FF, gamma in ((1, 0.0), (2, 0.01), (3, 0.001), (4, 1e-5)):
        B = np.array([[G[i - j] if i >= j else 0.0 for j in range(N_FF)] for i in range(4)])
        F = dm.model.theta @ ctrl.A_star[:1] @ B          # theta C^T A* B, C^T = e_1^T
        np.testing.assert_allclose(ff.compensator_matrix(ctrl, B), F, atol=1e-13)
        got = ff.dynamic_compensator(ctrl, dm, N_FF, gamma)
        if gamma > 0:
            want = np.linalg.solve(F.T @ F + gamma * np.eye(N_FF), F.T @ Gam)
        else:
            want = np.linalg.pinv(F) @ Gam
        np.testing.assert_allclose(got.K_FF[:, 0], want, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got.residual[0], np.linalg.norm(Gam - F @ want), rtol=1e-9)
        assert got.rank == (1,)  # F = theta c is rank one for one input


def test_dynamic_KFF_is_a_multiple_of_the_first_move_row(case):
    ctrl, dm = case
    c = ff.feedforward_row(ctrl, dm, 5).ravel()
    K = ff.dynamic_compensator(ctrl, dm, 5, 0.001).K_FF[:, 0]
    np.testing.assert_allclose(K / c, np.full(5, K[0] / c[0]), rtol=1e-10)
    # ... so every N_FF gives (nearly) the same feedforward move
    K1 = ff.dynamic_compensator(ctrl, dm, 1).K_FF
    assert ff.feedforward_move_gain(ctrl, dm, K1).item() == pytest.approx(
        ff.feedforward_move_gain(ctrl, dm, K).item(), rel=1e-4)


def test_sec_5_3_2_values(case):
    ctrl, dm = case
    assert ff.dynamic_compensator(ctrl, dm, 1).K_FF[0, 0] == pytest.approx(0.3104, abs=5e-5)
    np.testing.assert_allclose(ff.dynamic_compensator(ctrl, dm, 2, 0.001).K_FF[:, 0],
                               [0.2161, 0.1427], atol=5e-5)
    assert ff.steady_state_compensator(ctrl, dm, 1).basic[0, 0] == pytest.approx(1.8170,
                                                                                 abs=5e-5)


# --------------------------------------------------------------- steady-state (eq. 5.13)
def test_steady_state_basic_and_min_norm_both_solve_the_system(case):
    ctrl, dm = case
    for N_FF in (2, 3, 5):
        ss = ff.steady_state_compensator(ctrl, dm, N_FF)
        A, b = ss.lhs[0], ss.rhs[0]
        assert A.shape == (1, N_FF) and ss.underdetermined and ss.rank == (1,)
        for x in (ss.basic[:, 0], ss.min_norm[:, 0]):
            assert abs((A @ x - b).item()) <= 1e-12 * abs(b.item())
        assert np.linalg.norm(ss.min_norm) < np.linalg.norm(ss.basic)
        np.testing.assert_allclose(ss.min_norm[:, 0], np.linalg.pinv(A) @ b, rtol=1e-12)
        # basic: one non-zero, on the column of largest magnitude (pivoted QR)
        j = int(np.argmax(np.abs(A[0])))
        assert np.count_nonzero(ss.basic[:, 0]) == 1
        assert ss.basic[j, 0] == pytest.approx(b.item() / A[0, j], rel=1e-12)
        # both give the same feedforward move (only c K_FF enters the loop)
        assert ff.feedforward_move_gain(ctrl, dm, ss.basic).item() == pytest.approx(
            ff.feedforward_move_gain(ctrl, dm, ss.min_norm).item(), rel=1e-10)


def test_steady_state_lhs_is_eq_5_13_with_F(case):
    ctrl, dm = case
    m = dm.model
    W = m.H @ np.linalg.inv(np.eye(m.nx) - m.Phi + m.theta @ ctrl.K)
    F = ff.compensator_matrix(ctrl, ff.dynamic_feedforward_matrix(dm, 9, 2))
    ss = ff.steady_state_compensator(ctrl, dm, 2)
    np.testing.assert_allclose(ss.lhs[0], W @ F, rtol=1e-10)
    np.testing.assert_allclose(ss.rhs[0], W @ dm.Gamma[:, 0], rtol=1e-10)
    assert ff.steady_output_gain(ctrl, dm, ss.basic).item() == pytest.approx(0.0, abs=1e-12)


def test_basic_solution_of_a_rank_deficient_system():
    A = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]])  # rank 1
    b = np.array([1.0, 2.0])
    x, k, piv = ff.basic_solution(A, b, 1e-12)
    assert k == 1 and piv[0] == 2
    np.testing.assert_allclose(x, [0.0, 0.0, 1.0 / 3.0], atol=1e-14)


# ------------------------------------------------------------------- closed loop
def test_eq_5_9_loop_and_the_meaning_of_eq_5_11(case):
    """Model as plant, no observer: X follows eq. 5.9 and sum y = H (I - Acl)^-1 Gamma_cl."""
    ctrl, dm = case
    K = ff.dynamic_compensator(ctrl, dm, 2, 0.001).K_FF
    res = _loop(ctrl, dm, K, 120, disturbance_plant="model", observer="none")
    Acl = dm.model.Phi - dm.model.theta @ ctrl.K
    Gcl = ff.closed_loop_disturbance_matrix(ctrl, dm, K)[:, 0]
    X = np.zeros(dm.model.nx)
    for k in range(120):
        np.testing.assert_allclose(res.X[k], X, atol=1e-12)
        X = Acl @ X + Gcl * res.dd[k, 0]
    np.testing.assert_allclose(res.y[:, 0], res.X[:, 0], atol=1e-12)
    assert res.integral_error[0] == pytest.approx(ff.steady_output_gain(ctrl, dm, K).item(),
                                                  abs=1e-9)


def test_perfect_feedforward_rejects_an_input_disturbance_exactly():
    """d enters at the plant input (G = S): K_FF = 1 / c_1 gives du = -dd, so y == 0."""
    plant = THIRD_ORDER
    dm = ff.with_disturbances(DualModel.exact(plant, n=10), measured=plant)
    ctrl = design.unconstrained(dm.model, 9, 2)
    dyn = ff.dynamic_compensator(ctrl, dm, 1)
    assert dyn.residual[0] < 1e-12
    assert ff.feedforward_move_gain(ctrl, dm, dyn.K_FF).item() == pytest.approx(1.0, rel=1e-12)
    d = [0.0] * 3 + [1.0] * 20 + [-0.5]
    on = _loop(ctrl, dm, dyn.K_FF, 60, plant=plant, d=d)
    off = _loop(ctrl, dm, [0.0], 60, plant=plant, d=d)
    assert np.max(np.abs(on.y)) < 1e-12
    assert off.iae[0] > 0.1 and off.max_abs_y[0] > 0.02


def test_feedforward_improves_rejection_with_true_plant_and_dmc_feedback(case):
    ctrl, dm = case
    K = ff.dynamic_compensator(ctrl, dm, 1).K_FF
    on = _loop(ctrl, dm, K, 80, plant=THIRD_ORDER, disturbance_plant=DIST)
    off = _loop(ctrl, dm, [0.0], 80, plant=THIRD_ORDER, disturbance_plant=DIST)
    assert on.iae[0] < off.iae[0] and on.max_abs_y[0] < off.max_abs_y[0]
    assert abs(on.y[-1, 0]) < 1e-3 and abs(off.y[-1, 0]) < 1e-3  # DMC feedback: no offset
    assert on.du[0, 0] == pytest.approx(-ff.feedforward_move_gain(ctrl, dm, K).item())
    assert on.u.shape == (80, 1) and on.d.shape == (80, 1)


def test_exact_joint_model_needs_no_feedback(case):
    """Phi with the disturbance pole too: the model is exact, 'none' equals 'dmc'."""
    _, dm0 = case
    poles = list(THIRD_ORDER.discrete_poles()[0]) + list(DIST.discrete_poles()[0])
    dm = ff.with_disturbances(DualModel.from_plant(THIRD_ORDER, 10, slow=poles), measured=DIST)
    ctrl = design.unconstrained(dm.model, 9, 2)
    K = ff.steady_state_compensator(ctrl, dm, 1).basic
    a = _loop(ctrl, dm, K, 150, plant=THIRD_ORDER, observer="none")
    b = _loop(ctrl, dm, K, 150, plant=THIRD_ORDER, observer="dmc")
    np.testing.assert_allclose(a.y, b.y, atol=1e-10)
    assert abs(a.integral_error[0]) < 1e-6  # eq. 5.13 zeroes the integrated error


def test_mimo_two_disturbances():
    p = plants.mimo([[plants.tf([1.0], [3.0, 1.0]), plants.tf([0.5], [2.0, 1.0])],
                     [plants.tf([0.3], [4.0, 1.0]), plants.tf([1.0], [5.0, 1.0])]], Ts=1.0)
    dp = plants.mimo([[plants.tf([1.0], [6.0, 1.0]), plants.tf([0.2], [2.0, 1.0])],
                      [plants.tf([0.7], [4.0, 1.0]), plants.tf([1.0], [1.0, 1.0])]], Ts=1.0)
    dm = ff.with_disturbances(DualModel.exact(p, n=6), measured=dp)
    ctrl = design.unconstrained(dm.model, 6, 2)
    assert dm.Gamma.shape == (14, 2)
    assert ff.dynamic_feedforward_matrix(dm, 6, 3).shape == (12, 6)
    dyn = ff.dynamic_compensator(ctrl, dm, 3, 1e-3)
    ss = ff.steady_state_compensator(ctrl, dm, 3)
    assert dyn.K_FF.shape == ss.basic.shape == (3, 2)
    assert np.max(ss.residual_basic) < 1e-12 and np.max(ss.residual_min_norm) < 1e-12
    on = _loop(ctrl, dm, dyn.K_FF, 40, plant=p, d=[1.0, -1.0])
    off = _loop(ctrl, dm, np.zeros((3, 2)), 40, plant=p, d=[1.0, -1.0])
    assert np.all(on.iae < off.iae) and on.u.shape == (40, 2)


# ------------------------------------------------------------------------ report
def test_feedforward_report_is_json_and_consistent(case):
    ctrl, dm = case
    rep = ff.feedforward_report(DualModel.exact(THIRD_ORDER, n=10), DIST, 9, 2, 0.0, 2, 0.001)
    doc = to_json(rep)
    json.dumps(doc, allow_nan=False)
    assert list(doc) == ["N_FF", "gamma", "Gamma", "first_move_row", "dynamic", "steady",
                         "conventional"]
    assert doc["steady"]["method_basic"].startswith("column-pivoted QR")
    np.testing.assert_allclose(rep.dynamic.K_FF,
                               ff.dynamic_compensator(ctrl, dm, 2, 0.001).K_FF[:, 0])
    ss = ff.steady_state_compensator(ctrl, dm, 2)
    np.testing.assert_allclose(rep.steady.basic, ss.basic[:, 0])
    np.testing.assert_allclose(rep.steady.min_norm, ss.min_norm[:, 0])
    assert rep.steady.underdetermined is True
    assert rep.conventional.K_FF == [1.0, 0.0]
    assert len(rep.Gamma) == 11 and rep.N_FF == 2


# --------------------------------------------------------------------- bad input
def test_bad_input(case):
    ctrl, dm = case
    model = dm.model
    cases = [
        (lambda: ff.with_disturbances("model", measured=DIST), "model"),
        (lambda: ff.with_disturbances(DualModel.exact(THIRD_ORDER, n=4, form="absolute"),
                                      measured=DIST), "model"),
        (lambda: ff.with_disturbances(model, measured=[0.1, 0.2]), "measured"),
        (lambda: ff.with_disturbances(model, measured=np.ones((20, 2, 1))), "measured"),
        (lambda: ff.with_disturbances(model, measured="abc"), "measured"),
        (lambda: ff.with_disturbances(model, unmeasured="white"), "unmeasured"),
        (lambda: ff.with_disturbances(model, measured=plants.tf([1.0, 0.0], [1.0, 1.0],
                                                                Ts=1.0)), "measured"),
        (lambda: ff.dynamic_feedforward_matrix(dm, 9, 0), "N_FF"),
        (lambda: ff.dynamic_feedforward_matrix(ff.with_disturbances(model), 9, 1), "dm"),
        (lambda: ff.dynamic_feedback_matrix(dm, 9, 1), "dm: .* T"),
        (lambda: dm.disturbance_step(5, "both"), "which"),
        (lambda: ff.dynamic_compensator(ctrl, dm, 2, -1.0), "gamma"),
        (lambda: ff.dynamic_compensator("ctrl", dm, 2), "ctrl"),
        (lambda: ff.dynamic_compensator(ctrl, "dm", 2), "dm"),
        (lambda: ff.compensator_matrix(ctrl, np.ones((3, 1))), "B"),
        (lambda: ff.feedforward_move_gain(ctrl, dm, [[1.0, 2.0]]), "K_FF"),
        (lambda: ff.feedforward_move_gain(ctrl, dm, [np.nan]), "K_FF"),
        (lambda: _loop(ctrl, dm, [0.3], 0), "steps"),
        (lambda: _loop(ctrl, dm, [0.3], 10, plant=THIRD_ORDER, disturbance_plant="true"),
         "disturbance_plant"),
        (lambda: simulate(ff.FeedforwardMPC(ctrl, dm, [0.3]), THIRD_ORDER, 10, measured=1.0),
         "disturbance_plant"),
        (lambda: ff.FeedforwardMPC(ctrl, ff.with_disturbances(DualModel.exact(THIRD_ORDER, 4),
                                                              measured=DIST), [0.3]), "dm"),
        (lambda: ff.FeedforwardMPC(ctrl, dm, [0.3]).move(np.zeros(model.nx), None, 0.0), "dD"),
        (lambda: _loop(ctrl, dm, [0.3], 10, d=[np.inf]), "measured"),
        (lambda: _loop(ctrl, dm, [0.3], 30, plant=THIRD_ORDER, disturbance_plant=np.ones(5)),
         "disturbance_plant"),
        (lambda: ff.feedforward_report(model, None, 9, 2), "disturbance_plant"),
        (lambda: ff.conventional(0), "N_FF"),
    ]
    for call, word in cases:
        with pytest.raises(WorkbenchError, match=word):
            call()


def test_singular_closed_loop_is_reported():
    """A loop with a pole at 1 (no feedback: K = 0) has no steady state (eq. 5.11)."""
    import dataclasses

    dm = ff.with_disturbances(DualModel.exact(THIRD_ORDER, n=10), measured=DIST)
    ctrl = design.unconstrained(dm.model, 9, 2)
    zero = dataclasses.replace(ctrl, K=np.zeros_like(ctrl.K))
    with pytest.raises(WorkbenchError, match="singular"):
        ff.steady_state_compensator(zero, dm, 1)


# ------------------------------------------------------------------------- study
def test_study_statuses_are_pinned():
    (study,) = run_studies(ids=["ch5.feedforward"])
    assert study.error is None, study.error
    items = {it.id: it for it in study.items}
    match = ["ch5.poles_p9m2", "ch5.poles_p9m2.naive", "ch5.kff_dynamic.N1",
             "ch5.kff_dynamic.N2.1", "ch5.kff_dynamic.N2.2", "ch5.kff_dynamic.N5.2",
             "ch5.kff_dynamic.N5.4", "ch5.kff_steady.N1", "ch5.kff_steady.N2_basic.1",
             "ch5.kff_steady.N2_basic.2"]
    assert {i: items[i].status for i in match} == dict.fromkeys(match, "match")
    assert items["ch5.kff_dynamic.N5.1"].status == "close"
    assert items["ch5.kff_dynamic.N5.3"].status == "close"
    assert items["ch5.kff_dynamic.N5.5"].status == "differs"
    assert items["ch5.kff_dynamic.N5.5"].note.startswith("thesis-error: F = theta")
    assert items["ch5.poles_p9m2.naive"].role == "reading"
    assert items["ch5.kff_steady.N2_minnorm.1"].status == "new"
    assert items["ch5.fig5_2.trend"].status == "qualitative-pass"
    assert set(study.figures) == {"figures/fig5_2.png", "figures/fig5_3.png"}
