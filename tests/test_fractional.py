"""Tests of workbench.design.fractional and workbench.design.tuning (thesis ch. 8)."""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest
import scipy.linalg
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import workbench as wb
from workbench import design
from workbench.analysis import fractional
from workbench.analysis.loops import gain_family
from workbench.analysis.margins import gain_margins
from workbench.app.parallel import map_tasks
from workbench.base.errors import WorkbenchError
from workbench.design import fractional as fx
from workbench.design import tuning
from workbench.loop.plant import Mismatch
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.simulation import simulate

TABLE41 = plants.dtf([0.0, 0.0014, 0.0054], [1.0, -1.94, 0.9527])


@pytest.fixture(scope="module")
def model():
    return DualModel.exact(TABLE41, n=20)


@st.composite
def stable_step(draw):
    """Step data of a random stable, strictly proper plant (1-3 real poles), P and m."""
    npoles = draw(st.integers(1, 3))
    poles = draw(st.lists(st.floats(-0.9, 0.97), min_size=npoles, max_size=npoles))
    num = draw(st.lists(st.floats(-2, 2), min_size=1, max_size=3))
    gain = draw(st.floats(0.2, 5.0))
    g = plants.dtf(np.concatenate([[0.0], num]), np.poly(poles))
    P = draw(st.integers(3, 15))
    S = g.step(P) * gain
    assume(np.all(np.isfinite(S)) and np.max(np.abs(S)) > 1e-2)
    m = draw(st.integers(1, P - 1))
    q = draw(st.integers(1, P - m))
    return S, P, m, q


def _normal_equation_reference(A, X, E, lam, lam_new):
    """Eqs. 8.3-8.5 literally, with explicit inverses (reference only, small cases)."""
    N = A.T @ A + lam * np.eye(A.shape[1])
    G3 = np.linalg.solve(N, A.T @ X)
    G2 = np.linalg.inv(X.T @ X + lam_new * np.eye(X.shape[1]) - X.T @ A @ G3)
    dU0 = np.linalg.solve(N, A.T @ E)
    res = E - A @ dU0
    G1 = G3 @ G2
    return dU0 - G1 @ X.T @ res, G2 @ X.T @ res, G1


# ------------------------------------------------------------------- eqs. 8.3-8.5


@settings(max_examples=60, deadline=None)
@given(case=stable_step(), lam=st.sampled_from([0.0, 1e-3, 0.1, 1.0]))
def test_recursive_update_equals_direct_solve(case, lam):
    S, P, m, q = case
    A_m = design.dynamic_matrix(S, P, m)
    X = fx.horizon_columns(S, P, m, m + q)
    A_n = design.dynamic_matrix(S, P, m + q)
    W = np.vstack([A_n, np.sqrt(lam) * np.eye(m + q)]) if lam else A_n
    c = np.linalg.cond(W)
    assume(c < 1e8)
    E = np.column_stack([np.ones(P), np.linspace(-1.0, 2.0, P)])
    r = fx.recursive_update(A_m, X, E, lam)
    d = fx.direct_solve(A_n, E, lam)
    scale = max(1.0, float(np.max(np.abs(d))))
    assert np.max(np.abs(r.dU - d)) <= 1e-12 * c * scale + 1e-13
    # the reduced problem alone is the M = m solution
    assert np.allclose(r.dU0, fx.direct_solve(A_m, E, lam), rtol=1e-9, atol=1e-9 * scale)
    assert r.dU.shape == (m + q, 2) and r.G2.shape == (q, q) and r.G1.shape == (m, q)


def test_recursive_update_matches_thesis_formulas(model):
    S = model.step(8)[:, 0, 0]
    A_m, x = design.dynamic_matrix(S, 8, 2), fx.horizon_columns(S, 8, 2)
    E = np.linspace(1.0, 2.0, 8)
    lam = 0.05
    r = fx.recursive_update(A_m, x, E, lam)
    dUm, du_new, G1 = _normal_equation_reference(A_m, x, E, lam, lam)
    assert np.allclose(r.dU[:2], dUm, rtol=1e-10)
    assert np.allclose(r.du_new, du_new, rtol=1e-10)
    assert np.allclose(r.G1, G1, rtol=1e-10)
    assert np.allclose(r.G1, r.G3 @ r.G2)
    # eq. 8.6's second form: dU_m = dU0 - K_m (E - A_m dU0)
    assert np.allclose(r.dU[:2], r.dU0 - r.Km @ r.residual, rtol=1e-10)
    assert np.allclose(r.interpolate(0.4), r.dU0 - 0.4 * r.Km @ r.residual, rtol=1e-10)
    assert r.G2.shape == (1, 1)  # scalar for one new column (remark 3)


def test_recursive_update_block_form_equals_successive_columns(model):
    S = model.step(12)[:, 0, 0]
    E = np.ones(12)
    block = fx.recursive_update(design.dynamic_matrix(S, 12, 1), fx.horizon_columns(S, 12, 1, 4),
                                E, 0.0)
    A = design.dynamic_matrix(S, 12, 1)
    dU = None
    for m in range(1, 4):
        r = fx.recursive_update(A, fx.horizon_columns(S, 12, m), E, 0.0)
        A = design.dynamic_matrix(S, 12, m + 1)
        dU = r.dU
    assert np.allclose(block.dU, dU, rtol=1e-9)


def test_recursive_update_bad_inputs_name_the_argument():
    A = np.ones((5, 2)) + np.eye(5, 2)
    with pytest.raises(WorkbenchError, match=r"^A_m\b"):
        fx.recursive_update(np.ones(5), np.ones(5), np.ones(5))
    with pytest.raises(WorkbenchError, match=r"^x_new\b"):
        fx.recursive_update(A, np.ones(4), np.ones(5))
    with pytest.raises(WorkbenchError, match=r"^E\b"):
        fx.recursive_update(A, np.ones(5), np.ones(3))
    with pytest.raises(WorkbenchError, match=r"^lam\b"):
        fx.recursive_update(A, np.ones(5), np.ones(5), lam=-1.0)
    with pytest.raises(WorkbenchError, match=r"^lam_new\b"):
        fx.recursive_update(A, np.ones(5), np.ones(5), lam=[0.1, 0.2])
    with pytest.raises(WorkbenchError, match=r"^x_new\b"):  # G2 does not exist (lam_new = 0)
        fx.recursive_update(A, np.zeros(5), np.ones(5), 0.0)
    r = fx.recursive_update(A, np.zeros(5), np.ones(5), 0.0, lam_new=1.0)  # exists with weight
    assert np.all(r.du_new == 0.0)
    with pytest.raises(WorkbenchError, match=r"^n\b"):
        fx.horizon_columns(np.ones(5), 5, 3, 3)


# ------------------------------------------------------------------- eqs. 8.6-8.7


def test_gain_interpolation_endpoints_and_linearity(model):
    fr = fx.fractional(model, 20, 1)
    c0, c1 = fr.ctrl0, fr.ctrl1
    assert np.array_equal(fr.gain(0.0), c0.K)
    assert np.allclose(fr.gain(1.0), c1.K, rtol=0, atol=1e-14 * np.abs(c1.K).max())
    a, b = 0.3, 0.8
    lin = (b * fr.gain(a) - a * fr.gain(b)) / (b - a)  # affine => reconstruct K0
    assert np.allclose(lin, c0.K, atol=1e-12 * np.abs(c1.K).max())
    # eq. 8.7 as printed (K0 - alpha (K1 - K0)) is not the gain of eq. 8.6
    assert not np.allclose(fr.gain(0.5), c0.K - 0.5 * (c1.K - c0.K))
    assert np.allclose(fr.loop_matrix(0.5), model.Phi - model.theta @ fr.gain(0.5))


def test_moves_are_eq_8_6_and_match_the_gain(model):
    fr = fx.fractional(model, 20, 1, 3)
    rng = np.random.default_rng(1)
    X = rng.normal(size=model.nx)
    Ysp = rng.normal(size=20)
    d0 = fr.ctrl0.A_star @ (Ysp - fr.ctrl0.Phi_p @ X)
    d1 = fr.ctrl1.A_star @ (Ysp - fr.ctrl1.Phi_p @ X)
    assert np.allclose(fr.moves(0.0, X, Ysp), np.r_[d0, 0.0, 0.0])   # padded with zeros
    assert np.allclose(fr.moves(1.0, X, Ysp), d1)
    a = 0.37
    dU = fr.moves(a, X, Ysp)
    assert np.allclose(dU, np.r_[d0, 0, 0] + a * (d1 - np.r_[d0, 0, 0]))
    # first move = -K^a X + R^a Ysp
    assert np.isclose(dU[0], fr.at(a).move(X, None, Ysp).du[0])
    # the adjacent pair: eq. 8.6 equals the recursive form dU0 - alpha K_m (E - A_m dU0)
    fr12 = fx.fractional(model, 20, 1)
    E = Ysp - fr12.Phi_p @ X
    r = fx.recursive_update(fr12.ctrl0.A, fx.horizon_columns(model.step(20)[:, 0, 0], 20, 1),
                            E, 0.0)
    assert np.allclose(fr12.moves(a, X, Ysp)[:1], r.interpolate(a), rtol=1e-9)


def test_any_two_controllers_pad_the_setpoints(model):
    c0 = design.unconstrained(model, 10, 1, 0.1)
    c1 = design.unconstrained(model, 20, 2, 0.0)
    fr = fx.between(c0, c1)
    assert fr.P == (20,) and fr.M == (2,)
    X = np.linspace(0, 1, model.nx)
    Ysp = np.linspace(1, 2, 20)
    assert np.allclose(fr.at(0.0).move(X, None, Ysp).du, c0.move(X, None, Ysp[:10]).du)
    assert np.allclose(fr.at(1.0).move(X, None, Ysp).du, c1.move(X, None, Ysp).du)
    mpc = fr.as_mpc(0.5)
    assert np.allclose(mpc.move(X, None, Ysp).du, -fr.gain(0.5) @ X + fr.R(0.5) @ Ysp)
    assert np.isclose(fr.moves(0.5, X, Ysp)[0], fr.at(0.5).move(X, None, Ysp).du[0])


def test_fractional_bad_inputs_name_the_argument(model):
    other = DualModel.exact(TABLE41, n=12)
    c = design.unconstrained(model, 20, 1)
    with pytest.raises(WorkbenchError, match=r"^ctrl1\b"):
        fx.between(c, design.unconstrained(other, 12, 2))
    with pytest.raises(WorkbenchError, match=r"^ctrl0\b"):
        fx.FractionalMPC("x", c)
    with pytest.raises(WorkbenchError, match=r"^n\b"):
        fx.fractional(model, 20, 2, 2)
    fr = fx.fractional(model, 20, 1)
    with pytest.raises(WorkbenchError, match=r"^alpha\b"):
        fr.gain(math.nan)
    with pytest.raises(WorkbenchError, match=r"^X\b"):
        fr.moves(0.5, np.ones(3), np.ones(20))
    with pytest.raises(WorkbenchError, match=r"^Ysp\b"):
        fr.moves(0.5, np.ones(model.nx), np.ones(7))
    with pytest.raises(WorkbenchError, match=r"^fr\b"):
        fractional.spectral_radius(c, 0.5)
    with pytest.raises(WorkbenchError, match=r"^upper\b"):
        fractional.alpha_max_exact(fr, upper=0.0)
    with pytest.raises(WorkbenchError, match=r"^basis\b"):
        fractional.alpha_max_formula(fr, basis="other")


# ------------------------------------------------------------------------ sec. 8.3


def test_spectral_radius_is_exact_at_the_endpoints(model):
    fr = fx.fractional(model, 20, 1, 3)
    rho = fractional.radius_curve(fr, [0.0, 1.0])
    assert rho[0] == pytest.approx(np.hypot(0.9280047, 0.0973402), abs=1e-6)
    assert rho[1] == pytest.approx(0.0689, abs=1e-4)   # exact, not the naive 0.2286
    fam = fr.family
    for a in (0.0, 0.25, 0.7, 1.0):
        assert fam.spectral_radius(a) == pytest.approx(fractional.spectral_radius(fr, a), abs=1e-9)


def _bisect_boundary(fr, lo, hi, iters=60):
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if fractional.spectral_radius(fr, mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_alpha_max_exact_is_a_true_boundary(model):
    fr = fx.fractional(model, 20, 19, 20)          # stable M = 19, unstable M = 20
    am = fractional.alpha_max_exact(fr)
    assert am.limited_by == "crossing" and am.verified
    a = am.alpha_max
    assert 0.0 < a < 1.0
    for eps in (1e-6, 1e-4):
        lo, hi = fractional.spectral_radius(fr, a - eps), fractional.spectral_radius(fr, a + eps)
        assert lo < 1.0 < hi
    grid = np.linspace(0.0, a - 1e-6, 40)
    assert np.all(fractional.radius_curve(fr, grid) < 1.0)
    # independent check: bisection on the exact radius
    assert a == pytest.approx(_bisect_boundary(fr, 0.0, 1.0), abs=1e-9)
    assert abs(abs(am.pole) - 1.0) < 1e-9


def test_alpha_max_exact_range_and_unstable_start(model):
    fr = fx.fractional(model, 20, 1, 2)
    am = fractional.alpha_max_exact(fr)
    assert am.limited_by == "range" and am.alpha_max == 1.0 and am.verified
    beyond = fractional.alpha_max_exact(fr, upper=5.0)      # extrapolation: crosses at ~1.935
    assert beyond.limited_by == "crossing"
    assert fractional.spectral_radius(fr, beyond.alpha_max + 1e-6) > 1.0
    unstable = design.unconstrained(model, 20, 20)          # exact inverse: rho = 3.857
    assert fractional.alpha_max_exact(fx.between(unstable, fr.ctrl0)).limited_by == "unstable-at-0"


def test_alpha_max_formula_is_sufficient_or_says_it_gives_nothing(model):
    fr = fx.fractional(model, 20, 19, 20)
    full = fractional.alpha_max_formula(fr)
    assert not full.applies and full.alpha_max is None
    assert full.norm0 >= 1.0 and full.rho0 < 1.0                    # stable, yet no bound
    assert full.norm0 == pytest.approx(np.linalg.norm(fr.loop_matrix(0.0), 2))
    fr23 = fx.fractional(model, 20, 2, 3)
    mov = fractional.alpha_max_formula(fr23, basis="moving")
    assert mov.applies and 0 < mov.alpha_max
    grid = np.linspace(0.0, mov.alpha_max, 25)
    assert np.all(fractional.radius_curve(fr23, grid) < 1.0)


def test_robust_alpha_matches_gain_margins_of_the_bounds(model):
    fr = fx.fractional(model, 20, 1)
    ra = fractional.robust_alpha(fr, [0.0, 1.0], alphas=[0.0, 0.2, 1.0])
    assert ra.rho.shape == (3, 2)
    for i, c in ((0, fr.ctrl0), (2, fr.ctrl1)):
        gm = gain_margins(c)
        assert ra.gain_margin_up[i] == pytest.approx(gm.gain_margin_up, rel=1e-9)
        assert ra.rho[i, 1] == pytest.approx(gain_family(c).spectral_radius(1.0), abs=1e-12)
    # sec. 8.3.3: alpha = 0.2 has a larger margin than M = 2 and a smaller one than M = 1
    assert ra.gain_margin_up[2] < ra.gain_margin_up[1] < ra.gain_margin_up[0]


# ----------------------------------------------------------------------- eq. 8.8


@pytest.mark.parametrize("eta", [0.2, 0.5, 1.0, 5.0])
def test_eq_8_8_boundary_conditions(eta):
    assert tuning.alpha_residual(0.0, eta) == 1.0
    assert tuning.alpha_residual(1e12, eta) < 0.01
    assert tuning.alpha_residual(-3.0, eta) == tuning.alpha_residual(3.0, eta)
    d = np.linspace(0, 50, 200)
    assert np.all(np.diff(tuning.alpha_residual(d, eta)) < 0)
    assert tuning.alpha_residual(1.0, eta) == pytest.approx(0.5)


def test_eq_8_8_ends_of_the_eta_range():
    assert np.all(tuning.alpha_residual([0.0, 0.3, 7.0], 0.0) == 0.5)   # fails alpha(0) = 1
    assert list(tuning.alpha_residual([0.5, 1.0, 2.0], math.inf)) == [1.0, 0.5, 0.0]
    with pytest.raises(WorkbenchError, match=r"^eta\b"):
        tuning.alpha_residual(1.0, -0.1)


@pytest.fixture(scope="module")
def pair12(model):
    return fx.fractional(model, 20, 1)


def test_tuned_loop_compiled_equals_python(pair12):
    g = Mismatch(tuning.gain_step(160, 60))
    for kw in (dict(eta=0.2), dict(eta=1.0, window=4), dict(alpha=0.3)):
        ctl = tuning.TunedAlpha(pair12, **kw)
        a = simulate(ctl, TABLE41, 160, mismatch=g)
        b = simulate(ctl, TABLE41, 160, mismatch=g, method="python")
        assert np.allclose(a.y, b.y, rtol=0, atol=1e-10)
        assert np.allclose(a.alpha, b.alpha, rtol=0, atol=1e-10)


@pytest.mark.parametrize("alpha", [0.0, 0.4, 1.0])
@pytest.mark.parametrize("gain", [0.0, 1.0])
def test_fixed_alpha_loop_equals_the_alpha_controller(pair12, alpha, gain):
    r = simulate(tuning.TunedAlpha(pair12, alpha=alpha), TABLE41, 90, setpoint=1.0,
                 mismatch=Mismatch(np.full(90, gain)))
    s = simulate(pair12.at(alpha), TABLE41, 90, mismatch=Mismatch(gain), setpoint=1.0,
                 method="python")
    assert np.allclose(r.y, s.y, atol=1e-9)
    assert np.allclose(r.u, s.u, atol=1e-9)


def test_tuned_alpha_reacts_to_the_gain_change(pair12):
    r = simulate(tuning.TunedAlpha(pair12, eta=0.2), TABLE41, 200,
                 mismatch=Mismatch(tuning.gain_step(200, 124)))
    assert np.all(r.alpha[:124] == 1.0)                # exact model: residual at rounding level
    assert r.alpha[125] < 0.9 and np.mean(r.alpha[124:]) < 0.7
    assert np.allclose(r.residual, r.y[:, 0] - r.ym)
    raw = simulate(tuning.TunedAlpha(pair12, eta=0.2, d_floor=0.0), TABLE41, 200)
    assert raw.alpha[:124].min() < 1.0                # the floor is what keeps alpha at 1


def test_gain_step_is_relative():
    g = tuning.gain_step(6, 2)
    assert g.tolist() == [0.0, 0.0, 2.0, 2.0, 2.0, 2.0]   # nominal, then three times the gain
    assert (1.0 + g).tolist() == [1.0, 1.0, 3.0, 3.0, 3.0, 3.0]


def test_tuned_alpha_bad_inputs_name_the_argument(pair12, model):
    with pytest.raises(WorkbenchError, match=r"^window\b"):
        tuning.TunedAlpha(pair12, window=0)
    with pytest.raises(WorkbenchError, match=r"^eta\b"):
        tuning.TunedAlpha(pair12, eta=math.inf)
    with pytest.raises(WorkbenchError, match=r"^fr\b"):
        tuning.TunedAlpha(pair12.ctrl0)
    with pytest.raises(WorkbenchError, match=r"^d_floor\b"):
        tuning.TunedAlpha(pair12, d_floor=-1.0)
    with pytest.raises(WorkbenchError, match=r"^alpha\b"):
        tuning.TunedAlpha(pair12, alpha=float("nan"))
    with pytest.raises(WorkbenchError, match=r"^innovation\b"):
        tuning.TunedAlpha(pair12).move(np.zeros(model.nx), None, np.ones(20))
    with pytest.raises(WorkbenchError, match=r"^steps\b"):
        simulate(tuning.TunedAlpha(pair12), TABLE41, 0)
    with pytest.raises(WorkbenchError, match=r"^at\b"):
        tuning.gain_step(10, -1)


def test_radius_curve_is_the_same_for_every_executor():
    """The alpha sweep fans out through workbench.app.parallel; the curve does not depend on it."""
    from studies.cases import TABLE_4_1_PROCESS

    fr = fx.fractional(DualModel.exact(TABLE_4_1_PROCESS, 20), 20, 1)
    alphas = np.linspace(0.0, 1.0, 6)
    serial = fractional.radius_curve(fr, alphas)
    proc = fractional.radius_curve(fr, alphas, map=partial(map_tasks, executor="process", jobs=2))
    np.testing.assert_array_equal(serial, proc)
    assert serial[0] == pytest.approx(abs(0.928 + 0.0973j), abs=1e-3)


def test_poles_per_alpha_are_the_closed_loop_poles_of_k_alpha(pair12):
    from workbench.model.poles import closed_loop_poles

    for a in (0.0, 0.37, 1.0, 0.37):   # a repeated alpha gives the same (kept) result
        got = pair12.poles(a)
        ref = closed_loop_poles(pair12.model, pair12.gain(a))
        np.testing.assert_array_equal(got.exact, ref.exact)
        assert fractional.spectral_radius(pair12, a) == ref.spectral_radius
    assert pair12.poles(0.37) is pair12.poles(0.37)
    # independent reference: the dominant eigenvalue of the loop matrix, to kappa eps ||A||
    # (kappa its condition number, from the left and right eigenvectors)
    A = pair12.loop_matrix(0.37)
    w, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    i = int(np.argmax(np.abs(w)))
    kappa = np.linalg.norm(vl[:, i]) * np.linalg.norm(vr[:, i]) / abs(vl[:, i].conj() @ vr[:, i])
    tol = 10 * A.shape[0] * kappa * np.finfo(float).eps * np.linalg.norm(A, 2)
    assert abs(fractional.spectral_radius(pair12, 0.37) - abs(w[i])) <= tol


def test_robust_alpha_rows_are_the_gain_family_of_each_alpha(pair12):
    alphas = [0.0, 0.5, 1.0]
    ra = fractional.robust_alpha(pair12, [0.0, 0.3], alphas=alphas)
    for i, a in enumerate(alphas):
        fam = gain_family(pair12.as_mpc(a), "dmc")
        assert list(ra.rho[i]) == [fam.spectral_radius(0.0), fam.spectral_radius(0.3)]
        gm = gain_margins(fam)
        assert (ra.gain_margin_up[i], ra.gain_margin_down[i]) == (gm.gain_margin_up,
                                                                   gm.gain_margin_down)


def test_fractional_builds_its_two_designs_with_the_given_builder():
    """``design=`` replaces :func:`workbench.design.mpc` for both ends (m, then n);
    with the library function itself the controller is the default one."""
    model = DualModel.from_plant(plants.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0), n=6,
                                 slow="exact")
    calls = []

    def builder(mdl, P, M, lam, **kw):
        calls.append(tuple(M))
        return design.unconstrained(mdl, P, M, lam, **kw)

    fr = fx.fractional(model, 8, 1, lam=0.5, design=builder)
    ref = fx.fractional(model, 8, 1, lam=0.5)
    assert calls == [(1,), (2,)]
    assert fr.label == ref.label
    assert np.array_equal(fr.gain(0.3), ref.gain(0.3))


def test_moves_take_a_scalar_setpoint_like_the_unconstrained_move():
    """A SISO setpoint may be a scalar, as for ``UnconstrainedMPC.move`` (was refused)."""
    m = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], Ts=1.0), n=4, slow="exact")
    fr = wb.fractional(m, P=8, m=1)
    X = np.arange(m.Phi.shape[0], dtype=float) / 10
    np.testing.assert_array_equal(fr.moves(0.3, X, 1.0), fr.moves(0.3, X, [1.0]))
