"""Constraint softening with variable output weights (workbench.analysis.softening, sec. 7.5)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studies.cases import TABLE_4_1_PROCESS, THIRD_ORDER
from workbench import design
from workbench.analysis import constrained as cs
from workbench.analysis import softening as sf
from workbench.base.errors import WorkbenchError
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles

MODEL = DualModel.exact(THIRD_ORDER, 8)


@pytest.fixture(scope="module")
def example():
    return design.unconstrained(MODEL, 8, 3, 0.0)


@pytest.fixture(scope="module")
def weighted():
    return design.unconstrained(MODEL, 8, 3, 0.3, gamma_y=np.linspace(0.5, 2.0, 8))


def _inf_at(n, J):
    p = np.zeros(n)
    p[list(J)] = np.inf
    return p


# ----------------------------------------------------------------------------- eq. 7.19
@pytest.mark.parametrize("name", ["example", "weighted"])
def test_psi_zero_is_the_unconstrained_gain(name, request):
    ctrl = request.getfixturevalue(name)
    g = sf.gain(ctrl, 0.0)
    np.testing.assert_array_equal(g.K, ctrl.K)
    np.testing.assert_array_equal(g.R, ctrl.R)
    np.testing.assert_array_equal(g.T, ctrl.A_star)
    assert g.infinite == () and g.equality


def test_finite_psi_is_eq_7_19(weighted):
    """K = C^T [A^T (G + Psi) A + lam I]^-1 A^T (G + Psi) Phi_p, written out (normal equations
    only as an independent reference on this well-conditioned case)."""
    rng = np.random.default_rng(0)
    psi = rng.uniform(0, 50, 8)
    g = sf.gain(weighted, psi)
    W = np.diag(weighted.gamma_y + psi)
    A = weighted.A
    T = np.linalg.solve(A.T @ W @ A + np.diag(weighted.lam), A.T @ W)
    np.testing.assert_allclose(g.K, (T @ weighted.Phi_p)[:1], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", ["example", "weighted"])
@pytest.mark.parametrize("J", [(0,), (3,), (7,), (1, 4), (0, 2, 6), (1, 2, 3, 5), tuple(range(8))])
def test_limit_is_approached_at_rate_one_over_psi(name, J, request):
    ctrl = request.getfixturevalue(name)
    lim = sf.gain(ctrl, _inf_at(8, J))
    if name == "example" and len(J) == 8:
        # lam = 0, gamma = 1: a uniform psi rescales J and leaves K unchanged, limit included
        np.testing.assert_allclose(lim.K, ctrl.K, rtol=1e-10, atol=1e-10)
        return
    # asymptotic once psi S_1^2 >> lam (S_1 = 0.0077): psi ||K(psi) - K(inf)|| -> constant
    scaled = []
    for psi in (1e6, 1e7, 1e8):
        p = np.zeros(8)
        p[list(J)] = psi
        err = np.linalg.norm(sf.gain(ctrl, p).K - lim.K, 2)
        scaled.append(psi * err)
    scaled = np.array(scaled)
    assert scaled[-1] > 0                              # not trivially equal
    assert abs(scaled[1] / scaled[0] - 1) < 0.1        # O(1/psi), not slower or faster
    assert abs(scaled[2] / scaled[1] - 1) < 0.02


def test_limit_rate_fails_for_a_wrong_limit(example):
    """The rate check can fail: against the unconstrained gain the error does not decay."""
    p = np.zeros(8)
    p[2] = 1e6
    assert 1e6 * np.linalg.norm(sf.gain(example, p).K - example.K, 2) > 1e6


@settings(derandomize=True, max_examples=40, deadline=None)
@given(
    J=st.sets(st.integers(0, 7), min_size=1, max_size=3),
    lam=st.sampled_from([0.0, 0.01, 1.0]),
    seed=st.integers(0, 2**31 - 1),
)
def test_infinite_psi_makes_the_predictions_equal_the_setpoint(J, lam, seed):
    """psi_j -> inf (|J| <= M): y(k+j|k) = Phi_p,j X + A_j dU = y_sp,j for every state."""
    ctrl = design.unconstrained(MODEL, 8, 3, lam)
    g = sf.gain(ctrl, _inf_at(8, sorted(J)))
    assert g.equality and g.rank == len(J)
    rng = np.random.default_rng(seed)
    X = rng.normal(size=MODEL.nx) * 10
    Ysp = rng.normal(size=8)
    y = ctrl.Phi_p @ X + ctrl.A @ g.moves(X, Ysp)
    scale = 1 + np.abs(ctrl.Phi_p @ X).max() + np.abs(Ysp).max()
    np.testing.assert_allclose(y[sorted(J)], Ysp[sorted(J)], atol=1e-10 * scale)
    # and it is the limit of finite weights, not some other solution of the equalities:
    # the error falls like 1/psi (ill-conditioned sets start from a large constant)
    target = g.moves(X, Ysp)
    err = []
    for w in (1e9, 1e11):   # past the pre-asymptotic range of ill-conditioned sets
        p = np.zeros(8)
        p[sorted(J)] = w
        err.append(np.linalg.norm(sf.gain(ctrl, p).moves(X, Ysp) - target))
    assert err[1] <= max(0.05 * err[0], 1e-7 * (1 + np.linalg.norm(target)))  # or rounding


@pytest.mark.parametrize("j", range(1, 9))
def test_limit_gain_equals_the_hard_constraint_law(example, weighted, j):
    """Setpoint reading (y = y_sp) and bound reading (y = y_b, kkt_law) share K."""
    for ctrl in (example, weighted):
        cons = cs.constraint_rows(ctrl, y=(-1.5, 1.5))
        law = cs.kkt_law(ctrl, cons, cons.rows([cons.labels.index(f"y1(k+{j})")], "hi"))
        g = sf.gain(ctrl, _inf_at(8, [j - 1]))
        np.testing.assert_allclose(g.K, law.Kx, rtol=1e-9, atol=1e-9 * np.abs(law.Kx).max())


def test_overdetermined_limit_is_least_squares_on_J(example):
    J = [1, 3, 4, 6, 7]
    g = sf.gain(example, _inf_at(8, J))
    assert not g.equality and g.rank == 3
    rng = np.random.default_rng(3)
    X, Ysp = rng.normal(size=MODEL.nx), rng.normal(size=8)
    e = Ysp - example.Phi_p @ X
    ref = np.linalg.lstsq(example.A[J], e[J], rcond=None)[0]
    np.testing.assert_allclose(g.moves(X, Ysp), ref, rtol=1e-9, atol=1e-12)


@settings(derandomize=True, max_examples=25, deadline=None)
@given(lam=st.floats(0.0, 10.0), gam=st.lists(st.floats(0.1, 10.0), min_size=8, max_size=8),
       rest=st.floats(0.0, 100.0))
def test_psi1_infinite_is_one_step_deadbeat_for_any_weights(lam, gam, rest):
    """y(k+1) = S_1 du(k) + y_m(k+1) fixes du(k): K = Phi_p,1 / S_1 whatever lam, gamma, psi."""
    ctrl = design.unconstrained(MODEL, 8, 3, lam, gamma_y=gam)
    p = np.full(8, rest)
    p[0] = np.inf
    K = sf.gain(ctrl, p).K
    np.testing.assert_allclose(K[0], ctrl.Phi_p[0] / ctrl.A[0, 0], rtol=1e-9)


def test_degenerate_limit_is_refused():
    ctrl = design.unconstrained(MODEL, 8, 3, 0.0, gamma_y=[1, 0, 0, 0, 0, 0, 0, 0],
                                solve="pinv", rcond=1e-12)
    with pytest.raises(WorkbenchError, match="psi"):
        sf.gain(ctrl, _inf_at(8, [1]))


# ----------------------------------------------------------------------------- Fig. 7.3
def test_gain_norm_curve(example):
    grid = np.logspace(-2, 8, 31)
    c = sf.gain_norm_curve(example, grid, j=[1, 4])
    assert c.norms.shape == (2, 31) and c.predictions == (1, 4)
    assert c.base == pytest.approx(np.linalg.norm(example.K))
    for jj, lim in zip((1, 4), c.limit, strict=True):
        assert lim == pytest.approx(sf.gain(example, _inf_at(8, [jj - 1])).norm, rel=1e-12)
    np.testing.assert_allclose(c.norms[:, -1], c.limit, rtol=1e-5)
    assert c.monotone().all()  # on the sec. 7.3.1 example (the thesis's Fig. 7.3 claim)
    # the monotone check detects a decrease
    fake = sf.NormCurve((1,), grid[:3], np.array([[3.0, 2.0, 4.0]]), np.array([4.0]), 1.0)
    assert not fake.monotone()[0] and fake.largest_drop()[0] == pytest.approx(1 / 3)


# ----------------------------------------------------------------------------- sec. 7.5.4
def test_sufficient_condition_counts(example):
    sc = sf.sufficient_condition(example, psi_grid=None)
    assert len(sc.single) == 8 and len(sc.sets) == 255
    assert sum(sc.counts_all.values()) == 255 and sum(sc.counts_single.values()) == 8
    assert len({r.predictions for r in sc.sets}) == 255
    assert sum(not r.equality for r in sc.sets) == sum(
        1 for s in range(4, 9) for _ in itertools.combinations(range(8), s))
    # every verdict is the exact-pole verdict of the limit gain
    for r in sc.sets[::17]:
        g = sf.gain(example, _inf_at(8, [i - 1 for i in r.predictions]))
        pr = closed_loop_poles(MODEL, g.K)
        assert r.rho == pytest.approx(pr.spectral_radius) and r.verdict == pr.verdict
    # y(k+1) -> y_sp cancels the ZOH sampling zero outside the unit circle
    assert sc.single[0].verdict == "unstable"
    assert not sc.satisfied
    only = sf.sufficient_condition(example, combinations=False, psi_grid=None)
    assert only.sets == only.single


def test_finite_sweep_holds_on_the_example(example):
    sw = sf.finite_sweep(example, np.logspace(-3, 7, 21))
    assert sw.rho.shape == (8, 21)
    assert sw.tested == 7  # y(k+1) is unstable at psi = inf
    assert sw.claim == "holds-on-grid" and not sw.counterexamples


def test_finite_sweep_finds_the_table4_1_counterexample():
    """Stable at psi_2 = 0 and psi_2 = inf, unstable in between: the finite-psi claim fails."""
    model = DualModel.exact(TABLE_4_1_PROCESS, 20)
    ctrl = design.unconstrained(model, 10, 1, 1.0)
    sw = sf.finite_sweep(ctrl, np.logspace(-3, 7, 41), j=[2, 3])
    assert sw.claim == "fails"
    cx = sw.counterexamples[0]
    assert cx["set"] == (2,) and cx["rho0"] < 1 and cx["rho_inf"] < 1 and cx["rho"] > 1
    # independently: design.unconstrained with the weight, exact poles
    gy = np.ones(10)
    gy[1] += cx["psi"]
    d = design.unconstrained(model, 10, 1, 1.0, gamma_y=gy)
    assert closed_loop_poles(model, d.K).spectral_radius == pytest.approx(cx["rho"], rel=1e-9)
    assert closed_loop_poles(model, ctrl.K).verdict == "stable"


def test_finite_sweep_on_sets(example):
    sw = sf.finite_sweep(example, [1.0, 100.0], sets=[(2, 3), (1,)], refine=False)
    assert sw.sets == ((2, 3), (1,))
    p = np.zeros(8)
    p[[1, 2]] = 100.0
    assert sw.rho[0, 1] == pytest.approx(
        closed_loop_poles(MODEL, sf.gain(example, p).K).spectral_radius)


# ----------------------------------------------------------------------------- eq. 7.18
def test_psi_function_values(example):
    spec = sf.PsiSpec(y_hi=1.0, y_lo=-2.0, c=0.5, d0=0.8, eps=0.01)
    rng = np.random.default_rng(1)
    X = rng.normal(size=MODEL.nx)
    ym = example.Phi_p @ X
    d = np.minimum(1.0 - ym, ym + 2.0)
    ref = np.where(d >= 0.8, 0.0, 0.5 * (1 / np.maximum(d, 0.01) - 1 / 0.8))
    np.testing.assert_allclose(sf.psi_function(example, X, spec), ref, rtol=1e-14)
    assert spec.psi_max == pytest.approx(0.5 * (100 - 1.25))
    # beyond the bound: clipped at psi_max; far inside: zero
    assert np.all(sf.psi_function(example, np.full(MODEL.nx, 5.0), spec) == spec.psi_max)
    assert np.all(sf.psi_function(example, np.full(MODEL.nx, -0.5), spec) == 0.0)


def _numpy_loop(ctrl, spec, steps, ysp, d, v):
    """Plain per-step loop on the library's gain (eq. 7.19) and psi_function (eq. 7.18)."""
    m = ctrl.model
    E = np.ones((m.nx, 1))
    X = np.zeros(m.nx)
    u = 0.0
    out = {"y": [], "u": [], "du": [], "psi": []}
    dprev = vprev = 0.0
    for k in range(steps):
        X = X + E[:, 0] * (d[k] - dprev)
        dprev = d[k]
        psi = np.zeros(ctrl.A.shape[0]) if spec is None else sf.psi_function(ctrl, X, spec)
        g = sf.gain(ctrl, psi)
        du = float((-g.K @ X + g.R @ np.full(ctrl.A.shape[0], ysp[k]))[0])
        u += du
        out["y"].append(m.H[0] @ X)
        out["u"].append(u)
        out["du"].append(du)
        out["psi"].append(psi)
        X = m.Phi @ X + m.theta[:, 0] * (du + v[k] - vprev)
        vprev = v[k]
    return {k: np.array(val) for k, val in out.items()}


@pytest.mark.parametrize("lam", [0.0, 0.1])
@pytest.mark.parametrize("spec", [sf.PsiSpec(y_hi=1.05, c=0.1, d0=0.5, eps=1e-3),
                                  sf.PsiSpec(y_hi=1.1, y_lo=-0.2, c=2.0, eps=1e-2), None])
def test_compiled_loop_equals_numpy_loop(lam, spec):
    ctrl = design.unconstrained(MODEL, 8, 3, lam)
    steps = 35
    ysp = np.r_[np.zeros(2), np.ones(20), 0.5 * np.ones(13)]
    d = np.r_[np.zeros(25), 0.1 * np.ones(10)]
    v = np.r_[np.zeros(12), -0.3 * np.ones(23)]
    run = sf.simulate_softened(ctrl, spec, steps, setpoint=ysp, disturbance=d, load=v)
    ref = _numpy_loop(ctrl, spec, steps, ysp, d, v)
    np.testing.assert_allclose(run.y[:, 0], ref["y"], atol=1e-9)
    np.testing.assert_allclose(run.u[:, 0], ref["u"], atol=1e-9)
    np.testing.assert_allclose(run.du[:, 0], ref["du"], atol=1e-9)
    np.testing.assert_allclose(run.psi, ref["psi"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(run.ym, run.X @ ctrl.Phi_p.T, atol=1e-12)
    if spec is not None:
        assert run.psi.max() > 0  # softening was active


def test_softening_lowers_the_overshoot():
    ctrl = design.unconstrained(MODEL, 8, 3, 0.1)
    spec = sf.PsiSpec(y_hi=1.05, c=0.1, d0=0.5, eps=1e-3)
    soft = sf.simulate_softened(ctrl, spec, 30)
    plain = sf.simulate_softened(ctrl, None, 30)
    assert plain.y.max() > 1.05 > soft.y.max()


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs(example):
    with pytest.raises(WorkbenchError, match="ctrl"):
        sf.gain(MODEL, 0.0)
    with pytest.raises(WorkbenchError, match="ctrl"):
        sf.gain(design.unconstrained(DualModel.exact(THIRD_ORDER, 8, steady_state=True), 8, 3,
                                     gamma_s=1.0), 0.0)
    for bad in (-1.0, np.nan, [0.0] * 5, "x", -np.inf):
        with pytest.raises(WorkbenchError, match="psi"):
            sf.gain(example, bad)
    with pytest.raises(WorkbenchError, match="rank_tol"):
        sf.gain(example, 0.0, rank_tol=0.0)
    for grid in ([], [1.0, 0.5], [-1.0, 1.0], [1.0, np.inf]):
        with pytest.raises(WorkbenchError, match="psi_grid"):
            sf.gain_norm_curve(example, grid)
    with pytest.raises(WorkbenchError, match="j"):
        sf.gain_norm_curve(example, [1.0], j=9)
    with pytest.raises(WorkbenchError, match="j"):
        sf.finite_sweep(example, [1.0], j=0)
    with pytest.raises(WorkbenchError, match="sets"):
        sf.finite_sweep(example, [1.0], sets=[(1, 1)])
    with pytest.raises(WorkbenchError, match="psi_rest"):
        sf.sufficient_condition(example, psi_rest=np.inf, psi_grid=None)
    with pytest.raises(WorkbenchError, match="max_sets"):
        sf.sufficient_condition(example, max_sets=100, psi_grid=None)
    with pytest.raises(WorkbenchError, match="y_hi, y_lo"):
        sf.PsiSpec()
    with pytest.raises(WorkbenchError, match="eps"):
        sf.PsiSpec(y_hi=1.0, eps=0.0)
    with pytest.raises(WorkbenchError, match="c"):
        sf.PsiSpec(y_hi=1.0, c=-1.0)
    with pytest.raises(WorkbenchError, match="d0"):
        sf.PsiSpec(y_hi=1.0, d0=1e-4, eps=1e-3)
    with pytest.raises(WorkbenchError, match="y_lo, y_hi"):
        sf.psi_function(example, np.zeros(MODEL.nx), sf.PsiSpec(y_hi=0.0, y_lo=1.0))
    with pytest.raises(WorkbenchError, match="y_hi"):
        sf.psi_function(example, np.zeros(MODEL.nx), sf.PsiSpec(y_hi=[1.0, 2.0]))
    with pytest.raises(WorkbenchError, match="X"):
        sf.psi_function(example, np.zeros(3), sf.PsiSpec(y_hi=1.0))
    with pytest.raises(WorkbenchError, match="spec"):
        sf.psi_function(example, np.zeros(MODEL.nx), {"y_hi": 1.0})
    with pytest.raises(WorkbenchError, match="steps"):
        sf.simulate_softened(example, None, 0)
    with pytest.raises(WorkbenchError, match="spec"):
        sf.simulate_softened(example, 1.0, 5)
    with pytest.raises(WorkbenchError, match="X0"):
        sf.simulate_softened(example, None, 5, X0=np.zeros(2))
    with pytest.raises(WorkbenchError, match="setpoint"):
        sf.simulate_softened(example, None, 5, setpoint=[np.nan])


def test_mimo_wood_berry():
    from studies.cases import WOOD_BERRY

    m = DualModel.exact(WOOD_BERRY, [10, 10])
    ctrl = design.unconstrained(m, [6, 6], [2, 2], 0.1)
    np.testing.assert_array_equal(sf.gain(ctrl, 0.0).K, ctrl.K)
    g = sf.gain(ctrl, _inf_at(12, [2, 8]))     # y1(k+3) and y2(k+3)
    rng = np.random.default_rng(5)
    X, Ysp = rng.normal(size=m.nx), rng.normal(size=12)
    y = ctrl.Phi_p @ X + ctrl.A @ g.moves(X, Ysp)
    np.testing.assert_allclose(y[[2, 8]], Ysp[[2, 8]], atol=1e-10)
    spec = sf.PsiSpec(y_hi=[1.1, 0.5], c=0.1)
    run = sf.simulate_softened(ctrl, spec, 15, setpoint=[1.0, 0.2])
    for k in (0, 4, 14):
        gk = sf.gain(ctrl, sf.psi_function(ctrl, run.X[k], spec))
        du = -gk.K @ run.X[k] + gk.R @ np.repeat([1.0, 0.2], 6)
        np.testing.assert_allclose(run.du[k], du, atol=1e-10)
