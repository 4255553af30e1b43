"""Perturbation robustness bounds (thesis secs. 6.2-6.3, workbench.analysis.robustness).

* the vectorised RB(w) against a direct, one-frequency-at-a-time evaluation;
* the eq. 6.1 factorisation dA_c = B E against the loop of the mismatched plant, and that
  loop against a time-domain simulation of plant + observer + controller;
* sufficiency: structured random mismatches below min RB keep the loop stable (spectral
  radius in 30-digit arithmetic), and Theorem 6.2 is tight at w = 0 for unstructured dA_c;
* finite-difference sensitivities against analytic derivatives in lam;
* bad input.
"""

from __future__ import annotations

import json

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from tests import tolerances
from workbench import design
from workbench.analysis import robustness as rb
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import to_json
from workbench.model import plants
from workbench.model.dualmodel import DualModel

G1 = plants.tf([1.0], [1.0, 1.0], Ts=0.3)           # the chapter-6 process
G2 = plants.tf([1.0], [2.0, 3.0, 1.0], Ts=0.5)      # 1/((s+1)(2s+1)): a second slow pole
STRUCTURED = ("general", "phi", "theta", "gain")


def _ctrl(plant=G1, P=8, M=1, lam=0.0, n=None):
    return design.unconstrained(DualModel.exact(plant, n=P if n is None else n), P, M, lam)


@pytest.fixture(scope="module")
def thesis_loop():
    return rb.nominal_loop(_ctrl(), "dmc")


def _rho_exact(A: np.ndarray, dps: int = 30) -> float:
    """Spectral radius of a float matrix in ``dps``-digit arithmetic (mpmath, exact input).

    The dominant eigenvalue is simple, so its error is ~kappa 10^-dps; the nilpotent
    cluster near 0 (error (10^-dps)^(1/m)) cannot reach the unit circle.
    """
    with mpmath.workdps(dps):
        ev = mpmath.eig(mpmath.matrix(A.tolist()), left=False, right=False)
        return float(max(abs(z) for z in ev))


def _rb_rtol(loop, w) -> float:
    """Relative error bound of RB(w) evaluated two ways (batched LU solve + Gram eigvalsh,
    or an explicit inverse + SVD): each is backward stable, so each is off by
    ``N eps cond(A_c - e^jw I)`` (and ``sigma_max`` by ``N eps``): twice
    ``tolerances.rounding(N, 1, max_w cond)``."""
    N = loop.A.shape[0]
    cond = max(np.linalg.cond(loop.A - np.exp(1j * x) * np.eye(N)) for x in np.atleast_1d(w))
    return 2 * tolerances.rounding(N, 1.0, cond)


def _entry_tol(*mats) -> float:
    """Two builders of the same matrix (products and sums of N-vectors): rounding of N
    terms of the largest entry."""
    N = max(m.shape[0] for m in mats)
    return tolerances.rounding(N, max(float(np.max(np.abs(m))) for m in mats))


# ----------------------------------------------------------------- direct evaluation
def _direct(loop: rb.NominalLoop, kind: str, w: float) -> float:
    """RB(w) of Table 6.2 (reconstructed) at one frequency, with explicit inverses."""
    N = loop.A.shape[0]
    Mw = np.linalg.inv(loop.A - np.exp(1j * w) * np.eye(N))
    K, th = loop.K, loop.model.theta
    ILH = np.eye(loop.nx) - loop.L @ loop.model.H
    if kind == "unstructured":
        return 1.0 / np.linalg.norm(Mw, 2)
    if kind == "phi":
        return 1.0 / (np.sqrt(2.0) * np.linalg.norm(Mw, 2))
    if kind == "general":
        return 1.0 / np.linalg.norm(Mw @ loop.B, 2)
    if kind in ("theta", "delay"):
        return 1.0 / (np.linalg.norm(Mw @ loop.B, 2) * np.linalg.norm(K, 2))
    Bk = np.block([[-th @ K, th @ K], [-ILH @ th @ K, ILH @ th @ K]])  # eq. 6.5 as printed
    return 1.0 / np.linalg.norm(Mw @ Bk, 2)


@pytest.mark.parametrize("lam", [0.0, 1.0])
@pytest.mark.parametrize("kind", rb.KINDS)
def test_vectorised_bound_equals_direct_evaluation(kind, lam):
    loop = rb.nominal_loop(_ctrl(lam=lam), "dmc")
    w = np.array([0.0, 0.13, 0.5, 1.7, np.pi])
    curve = rb.robustness_bound(loop, kind, w)
    direct = np.array([_direct(loop, kind, x) for x in w])
    np.testing.assert_allclose(curve.rb, direct, rtol=_rb_rtol(loop, w))


def test_mimo_free_form_matches_direct_for_deadbeat_observer():
    loop = rb.nominal_loop(_ctrl(G2, P=6, M=2, lam=0.3), "deadbeat")
    w = np.linspace(0.0, np.pi, 7)
    for kind in rb.KINDS:
        got = rb.robustness_bound(loop, kind, w).rb
        np.testing.assert_allclose(got, [_direct(loop, kind, x) for x in w],
                                   rtol=_rb_rtol(loop, w))


def test_minimum_is_refined_and_located(thesis_loop):
    grid = rb.frequency_grid(41)
    coarse = rb.robustness_bounds(thesis_loop, rb.KINDS, grid, refine=False)
    fine = rb.robustness_bounds(thesis_loop, rb.KINDS, grid)
    for k in rb.KINDS:
        # refining evaluates the grid points again: the same numbers, or a smaller one
        assert fine[k].min <= coarse[k].min * (1 + _rb_rtol(thesis_loop, grid))
        assert 0.0 <= fine[k].omega_min <= np.pi
        assert fine[k].min == pytest.approx(_direct(thesis_loop, k, fine[k].omega_min),
                                            rel=_rb_rtol(thesis_loop, fine[k].omega_min))
    # an interior minimum: a grid that skips w = 0 puts the minimum at its first point
    w = np.linspace(0.2, 3.0, 30)
    c = rb.robustness_bound(thesis_loop, "theta", w)
    assert c.omega_min == pytest.approx(0.2) and c.f_min == pytest.approx(0.2 / np.pi)


def test_thesis_case_values(thesis_loop):
    """P = 8, M = 1, lam = 0: all bounds are smallest at w = 0 (pinned values)."""
    curves = rb.robustness_bounds(thesis_loop, rb.KINDS)
    assert thesis_loop.verdict == "stable"
    assert thesis_loop.spectral_radius == pytest.approx(np.exp(-0.3))
    # pinned to 14 digits; K_mpc of M = 1 is a P = 8 term least-squares row (cond 1)
    assert thesis_loop.norm_K == pytest.approx(0.49947803800211,
                                               rel=tolerances.rounding(8 * 9) + 1e-13)
    # pinned to 8 significant digits (rel 1e-7 is the print's precision, far above
    # _rb_rtol, about 1e-12 here)
    expect = {"general": 0.0067322348, "phi": 0.0069201392, "theta": 0.0134785402,
              "gain": 0.1371542672, "unstructured": 0.0097865547}
    for k, v in expect.items():
        assert curves[k].min == pytest.approx(v, rel=1e-7)
        assert curves[k].omega_min == 0.0
    assert curves["delay"].min == curves["theta"].min


# --------------------------------------------------------------- Table 6.1 / eq. 6.1
def _simulate_states(loop, dphi, dtheta, x0, steps):
    """Plant + filter-form observer + K_mpc in the time domain; returns [X; X - X^] per step."""
    m, K, L = loop.model, loop.K, loop.L
    Pt = m.Phi + dphi
    tt = m.theta + dtheta
    X, Xh = x0[: m.nx].copy(), (x0[: m.nx] - x0[m.nx:]).copy()
    out = [np.concatenate([X, X - Xh])]
    for _ in range(steps):
        du = -(K @ Xh)
        X = Pt @ X + tt @ du
        pred = m.Phi @ Xh + m.theta @ du
        Xh = pred + L @ (m.H @ X - m.H @ pred)
        out.append(np.concatenate([X, X - Xh]))
    return np.array(out)


def test_perturbed_loop_matches_time_domain_simulation():
    loop = rb.nominal_loop(_ctrl(G2, P=5, M=2, lam=0.2), "deadbeat")
    rng = np.random.default_rng(3)
    nx = loop.nx
    dphi = np.zeros((nx, nx))
    dphi[-1, -3:] = 0.02 * rng.normal(size=3)
    dtheta = 0.05 * rng.normal(size=(nx, 1))
    A = rb.perturbed_loop(loop, delta_phi=dphi, delta_theta=dtheta)
    x0 = rng.normal(size=2 * nx)
    sim = _simulate_states(loop, dphi, dtheta, x0, 12)
    # 12 steps of N-term products, each step's rounding amplified by the transient
    # growth max_k ||A^k|| of the loop
    N = A.shape[0]
    growth = max(np.linalg.norm(np.linalg.matrix_power(A, k), 2) for k in range(13))
    tol = tolerances.rounding(12 * N, np.max(np.abs(sim)), growth)
    z = x0.copy()
    for k in range(1, 13):
        z = A @ z
        np.testing.assert_allclose(sim[k], z, rtol=0, atol=tol)


@pytest.mark.parametrize("kind", ["general", "phi", "theta", "gain", "delay"])
def test_factorisation_equals_mismatched_loop(thesis_loop, kind):
    loop = thesis_loop
    nx = loop.nx
    rng = np.random.default_rng(7)
    dphi = np.zeros(nx)
    dphi[-2:] = rng.normal(size=2) * 0.01
    dtheta = rng.normal(size=nx) * 0.01
    kw = {"general": dict(delta_phi=dphi, delta_theta=dtheta), "phi": dict(delta_phi=dphi),
          "theta": dict(delta_theta=dtheta), "gain": dict(delta_k=0.3),
          "delay": dict(delta_d=2)}[kind]
    plant = {"gain": dict(delta_theta=0.3 * loop.model.theta),
             "delay": dict(delta_theta=rb.delay_error(loop.model, 2))}.get(kind, kw)
    em = rb.error_matrices(loop, kind, **kw)
    direct = rb.perturbed_loop(loop, **plant) - loop.A
    # B E (N-term products) against a difference of two loop matrices: their rounding
    np.testing.assert_allclose(em.B @ em.E, direct, atol=_entry_tol(loop.A, em.B @ em.E))


def test_error_norms_follow_table_6_2(thesis_loop):
    loop, nx = thesis_loop, thesis_loop.nx
    dphi = np.zeros(nx)
    dphi[-2:] = [-0.01, 0.01]
    em = rb.error_matrices(loop, "phi", delta_phi=dphi)
    assert em.error_norm == pytest.approx(np.sqrt(2) * 0.01)
    assert em.E_norm == pytest.approx(np.sqrt(2) * em.error_norm)       # ||E|| = sqrt 2 ||dphi||
    dth = np.linspace(0.1, 0.2, nx)
    em = rb.error_matrices(loop, "theta", delta_theta=dth)
    assert em.E_norm == pytest.approx(np.linalg.norm(dth) * loop.norm_K)  # rank one
    S = loop.model.theta[:, 0]
    d1 = rb.delay_error(loop.model, 1)[:, 0]
    np.testing.assert_allclose(d1, np.concatenate([[0.0], S[:-1]]) - S)
    assert rb.error_matrices(loop, "gain", delta_k=-0.2).error_norm == pytest.approx(0.2)


# -------------------------------------------------------------------- sufficiency
def _scaled(rng_vec: np.ndarray, target: float) -> np.ndarray:
    n = np.linalg.norm(rng_vec)
    return rng_vec * (target / n)


def _perturbed(loop, kind, frac, seed, curves):
    """A structured mismatch with bounded quantity frac * min RB, and its loop matrix."""
    rng = np.random.default_rng(seed)
    nx, m = loop.nx, loop.model
    bound = frac * curves[kind].min
    if kind == "phi":
        d = _scaled(rng.normal(size=nx), bound)          # any change of the last row
        em = rb.error_matrices(loop, "phi", delta_phi=d)
        return em, rb.perturbed_loop(loop, delta_phi=d)
    if kind == "theta":
        d = _scaled(rng.normal(size=nx), bound)
        em = rb.error_matrices(loop, "theta", delta_theta=d)
        return em, rb.perturbed_loop(loop, delta_theta=d)
    if kind == "gain":
        dk = bound * (1 if rng.random() < 0.5 else -1)
        em = rb.error_matrices(loop, "gain", delta_k=dk)
        return em, rb.perturbed_loop(loop, delta_theta=dk * m.theta)
    # general: scale (dphi, dtheta) together until ||E|| = bound (E is homogeneous)
    dphi = rng.normal(size=nx)
    dth = rng.normal(size=nx) * rng.uniform(0.1, 3.0)
    em1 = rb.error_matrices(loop, "general", delta_phi=dphi, delta_theta=dth)
    s = bound / em1.E_norm
    em = rb.error_matrices(loop, "general", delta_phi=s * dphi, delta_theta=s * dth)
    return em, rb.perturbed_loop(loop, delta_phi=s * dphi, delta_theta=s * dth)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(plant=st.sampled_from([G1, G2]), P=st.integers(3, 6), M=st.integers(1, 2),
       lam=st.floats(0.0, 2.0), obs=st.sampled_from(["dmc", "deadbeat"]),
       kind=st.sampled_from(STRUCTURED),
       frac=st.one_of(st.just(0.0), st.floats(1e-6, 0.99)),  # no denormal scalings
       seed=st.integers(0, 2**16))
def test_structured_mismatch_below_bound_keeps_loop_stable(plant, P, M, lam, obs, kind, frac,
                                                           seed):
    loop = rb.nominal_loop(_ctrl(plant, P=P, M=M, lam=lam), obs)
    assume(loop.verdict == "stable")
    curves = rb.robustness_bounds(loop, STRUCTURED)
    em, A = _perturbed(loop, kind, frac, seed, curves)
    # the mismatch is scaled to the bound; its norm (an N-term 2-norm) is off by rounding
    N = A.shape[0]
    assert em.error_norm <= frac * curves[kind].min * (1 + tolerances.rounding(N))
    np.testing.assert_allclose(A - loop.A, em.delta_A, atol=_entry_tol(A, loop.A))
    assert _rho_exact(A) < 1.0


@pytest.mark.parametrize("kind", STRUCTURED)
def test_thesis_case_mismatch_at_99_percent_of_bound_is_stable(thesis_loop, kind):
    curves = rb.robustness_bounds(thesis_loop, STRUCTURED)
    for seed in (1, 2):
        _, A = _perturbed(thesis_loop, kind, 0.99, seed, curves)
        assert _rho_exact(A) < 1.0


def test_theorem_6_2_is_tight_at_zero_frequency(thesis_loop):
    """At w = 0 everything is real: the rank-one dA_c = -sigma_min u v^T puts a pole at 1."""
    A = thesis_loop.A
    N = A.shape[0]
    U, s, Vt = np.linalg.svd(A - np.eye(N))
    rb0 = rb.robustness_bound(thesis_loop, "unstructured").min
    # sigma_min by two SVDs: absolute error N eps sigma_max, relative N eps cond(A - I)
    assert rb0 == pytest.approx(s[-1], rel=_rb_rtol(thesis_loop, 0.0))
    dA = -s[-1] * np.outer(U[:, -1], Vt[-1])
    assert np.linalg.norm(dA, 2) == pytest.approx(rb0)
    singular = tolerances.rounding(N, s[0])  # sigma_min of an exactly singular matrix
    assert np.linalg.svd(A + dA - np.eye(N), compute_uv=False)[-1] < singular
    # just below the bound the loop is stable, and Theorem 6.1's homotopy margin is positive
    margin, _, _ = rb.theorem_6_1_margin(A, 0.9 * dA)
    assert margin > 0.09 * s[-1] * 0.9
    assert _rho_exact(A + 0.9 * dA) < 1.0
    # at the bound, the homotopy check finds the singular point
    assert rb.theorem_6_1_margin(A, dA, eps=[0.0, 1.0])[0] < singular


def test_corollary_6_2_elementwise_bound_is_sufficient(thesis_loop):
    loop = thesis_loop
    N = loop.A.shape[0]
    nx = loop.nx
    Pi = np.zeros((N, N))
    Pi[nx - 1, nx - 2: nx] = 1.0          # slow-row entries of dPhi - dtheta K ...
    Pi[:nx, 1:nx] += 0.05                 # ... and of the theta-K blocks
    Pi[nx:, nx + 1:] = 0.05
    curve = rb.corollary_6_2_bound(loop, Pi)
    rng = np.random.default_rng(11)
    for _ in range(3):
        E = 0.98 * curve.min * Pi * rng.uniform(-1, 1, size=Pi.shape)
        assert _rho_exact(loop.A + loop.B @ E) < 1.0
    # scalar gain error E = dk I, Pi = I: B_k has rank one, so rho(|M B_k|) <= ||M B_k||
    # and the elementwise bound is at least Corollary 6.1's
    tK = loop.model.theta @ loop.K
    Bk = loop.B @ np.block([[-tK, np.zeros_like(tK)], [np.zeros_like(tK), tK]])
    w = rb.frequency_grid(101)
    c62 = rb.corollary_6_2_bound(loop, np.eye(N), B=Bk, omegas=w)
    assert c62.min >= rb.robustness_bound(loop, "gain", w).min * (1 - _rb_rtol(loop, w))
    assert _rho_exact(loop.A + 0.98 * c62.min * Bk) < 1.0


# -------------------------------------------------------------------- conversions
def test_parameter_bound_readings():
    S = G1.step(10).ravel()
    # against the thesis's printed values: the print's precision (half its last digit);
    # 5.78137 is the sum printed to 6 digits (rel 1e-6)
    assert float(np.sum(S**2)) == pytest.approx(5.7814, abs=5e-5)
    assert 100 * rb.relative_step_bound(0.033, S, "thesis") == pytest.approx(7.555, abs=1e-3)
    assert 100 * rb.relative_step_bound(0.033, S[9], "thesis") == pytest.approx(19.12, abs=5e-3)
    assert rb.relative_step_bound(0.033, S, "consistent") == pytest.approx(0.033 / np.sqrt(5.78137),
                                                                            rel=1e-6)
    assert rb.slow_parameter_bound(0.023, reading="thesis") == pytest.approx(np.sqrt(0.023 / 2))
    assert rb.slow_parameter_bound(0.023, reading="consistent") == pytest.approx(0.023 / np.sqrt(2))


def test_consistent_slow_bound_is_sufficient(thesis_loop):
    """|da| below the consistent bound keeps the loop stable (a = e^-0.3 shifted)."""
    rb_phi = rb.robustness_bound(thesis_loop, "phi").min
    da = 0.99 * rb.slow_parameter_bound(rb_phi, reading="consistent")
    nx = thesis_loop.nx
    for sign in (1, -1):
        d = np.zeros(nx)
        d[-2:] = sign * da * np.array([-1.0, 1.0])
        em = rb.error_matrices(thesis_loop, "phi", delta_phi=d)
        assert em.error_norm < rb_phi
        assert _rho_exact(rb.perturbed_loop(thesis_loop, delta_phi=d)) < 1.0


# -------------------------------------------------------------------- sensitivities
def _analytic_dlam(loop: rb.NominalLoop, ctrl, kind: str, w: np.ndarray) -> np.ndarray:
    """d RB / d lam for gamma_y = 1: dK = -C^T (A^T A + lam I)^-2 A^T Phi_p."""
    A, lam = ctrl.A, float(ctrl.lam[0])
    Mm = A.shape[1]
    Hinv = np.linalg.inv(A.T @ A + lam * np.eye(Mm))
    C = np.zeros((1, Mm))
    C[0, 0] = 1.0
    dK = -C @ Hinv @ Hinv @ A.T @ ctrl.Phi_p
    th = loop.model.theta
    nx = loop.nx
    Z0 = np.zeros((nx, nx))
    dA = np.block([[-th @ dK, th @ dK], [Z0, Z0]])
    K = loop.K
    nK = np.linalg.norm(K)
    dnK = float((K @ dK.T).item() / nK)
    ILH = np.eye(nx) - loop.L @ loop.model.H
    out = []
    for x in w:
        Zm = loop.A - np.exp(1j * x) * np.eye(2 * nx)
        Mw = np.linalg.inv(Zm)
        if kind == "phi":
            U, s, Vh = np.linalg.svd(Zm)
            ds = np.real(U[:, -1].conj() @ dA @ Vh[-1].conj())
            out.append(ds / np.sqrt(2))
            continue
        if kind == "gain":
            b = np.vstack([th, ILH @ th])
            Mb = Mw @ b
            dMb = -Mw @ dA @ Mb
            n = np.linalg.norm(Mb)
            dn = np.real(np.vdot(Mb, dMb)) / n
            sig, dsig = n * np.sqrt(2) * nK, dn * np.sqrt(2) * nK + n * np.sqrt(2) * dnK
            out.append(-dsig / sig**2)
            continue
        X = Mw @ loop.B
        dX = -Mw @ dA @ X
        U, s, Vh = np.linalg.svd(X)
        ds = np.real(U[:, 0].conj() @ dX @ Vh[0].conj())
        if kind == "general":
            out.append(-ds / s[0] ** 2)
        else:  # theta: RB = 1 / (sigma ||K||)
            out.append(-(ds * nK + s[0] * dnK) / (s[0] * nK) ** 2)
    return np.array(out)


@pytest.mark.parametrize("kind", STRUCTURED)
@pytest.mark.parametrize("lam0", [0.2, 1.0])
def test_lambda_sensitivity_matches_analytic_derivative(kind, lam0):
    w = np.pi * np.array([0.0, 0.17, 0.6])
    sens = rb.rb_sensitivity(lambda v: _ctrl(lam=v), lam0, 1e-4, param="lam", omegas=w,
                             kinds=[kind])
    ctrl = _ctrl(lam=lam0)
    loop = rb.nominal_loop(ctrl, "dmc")
    exact = _analytic_dlam(loop, ctrl, kind, w)
    # central difference with h = 1e-4: truncation h^2 |RB'''| / |RB'| ~ 1e-8 and cancellation
    # eps RB / h ~ 1e-12; rtol 1e-5 bounds the method, not rounding (a wrong derivative
    # formula is off by O(1))
    np.testing.assert_allclose(sens.drb[kind], exact, rtol=1e-5, atol=1e-10)
    # d||K||/dlam of M = 1: ||K|| = c s / (s + lam)
    s = float(np.sum(ctrl.A**2))
    assert sens.dK == pytest.approx(-loop.norm_K / (s + lam0), rel=1e-6)


def test_integer_differences_are_the_stated_schemes():
    w = np.array([0.0, 1.0])
    c = rb.rb_sensitivity(lambda P: _ctrl(P=P), 8, 1, param="P", omegas=w, kinds=["theta"])
    f = rb.rb_sensitivity(lambda M: _ctrl(M=M), 1, 1, param="M", scheme="forward", omegas=w,
                          kinds=["theta"])
    r = {P: rb.robustness_bound(_ctrl(P=P), "theta", w, refine=False).rb for P in (7, 9)}
    np.testing.assert_allclose(c.drb["theta"], (r[9] - r[7]) / 2)
    assert c.points == (7.0, 9.0) and f.points == (1.0, 2.0)
    rM = {M: rb.robustness_bound(_ctrl(M=M), "theta", w, refine=False).rb for M in (1, 2)}
    np.testing.assert_allclose(f.drb["theta"], rM[2] - rM[1])
    np.testing.assert_allclose(f.per_gain("theta"), -(rM[2] - rM[1]) / (f.norm_K[1] - f.norm_K[0]))


# -------------------------------------------------------------------------- report
def test_perturbation_report(thesis_loop):
    ctrl = _ctrl()
    rep = rb.perturbation_report(ctrl, "dmc")
    json.dumps(to_json(rep), allow_nan=False)
    assert rep["nominal"]["verdict"] == "stable"
    curves = rb.robustness_bounds(thesis_loop, rb.KINDS)
    for k in ("general", "phi", "theta", "gain", "unstructured"):
        b = rep["bounds"][k]
        assert b["min"] == pytest.approx(curves[k].min)
        assert b["omega"] == pytest.approx(curves[k].omega_min)
        assert b["frequency"] == pytest.approx(b["omega"] / 0.3)
    rep2 = rb.perturbation_report(ctrl, thesis_loop.L, omegas=np.linspace(0.1, 3.0, 50))
    assert rep2["observer"] == "matrix" and rep2["bounds"]["theta"]["omega"] >= 0.1
    bad = rb.perturbation_report(_ctrl(P=4), 3.0 * np.ones((5, 1)))
    assert bad["nominal"]["verdict"] == "unstable"
    assert all(v["min"] == 0.0 and v["omega"] is None for v in bad["bounds"].values())


# ------------------------------------------------------------------------ bad input
def test_bad_input(thesis_loop):
    loop, nx = thesis_loop, thesis_loop.nx
    ctrl = _ctrl()
    with pytest.raises(WorkbenchError, match="ctrl"):
        rb.nominal_loop("not a design")
    with pytest.raises(WorkbenchError, match="observer_gain"):
        rb.nominal_loop(ctrl, "kalman")
    with pytest.raises(WorkbenchError, match="observer_gain"):
        rb.nominal_loop(ctrl, np.ones(3))
    with pytest.raises(WorkbenchError, match="observer_gain"):
        rb.nominal_loop(ctrl, np.full(nx, np.nan))
    with pytest.raises(WorkbenchError, match="loop"):
        rb.error_matrices("x", "phi", delta_phi=np.zeros(nx))
    with pytest.raises(WorkbenchError, match="kind"):
        rb.error_matrices(loop, "noise")
    with pytest.raises(WorkbenchError, match="delta_phi"):
        rb.error_matrices(loop, "phi")
    with pytest.raises(WorkbenchError, match="delta_phi"):
        rb.error_matrices(loop, "phi", delta_phi=np.ones(3))
    with pytest.raises(WorkbenchError, match="last prediction row"):
        rb.error_matrices(loop, "phi", delta_phi=np.eye(nx))
    with pytest.raises(WorkbenchError, match="delta_theta"):
        rb.error_matrices(loop, "theta", delta_theta=np.ones(nx + 1))
    with pytest.raises(WorkbenchError, match="delta_phi, delta_theta"):
        rb.error_matrices(loop, "general")
    with pytest.raises(WorkbenchError, match="delta_k"):
        rb.error_matrices(loop, "gain", delta_k=float("nan"))
    with pytest.raises(WorkbenchError, match="delta_d"):
        rb.error_matrices(loop, "delay", delta_d=0)
    with pytest.raises(WorkbenchError, match="delta_d"):
        rb.delay_error(loop.model, nx)
    with pytest.raises(WorkbenchError, match="delta_A"):
        rb.error_matrices(loop, "unstructured", delta_A=np.eye(3))
    with pytest.raises(WorkbenchError, match="kinds"):
        rb.robustness_bounds(loop, ["phi", "wind"])
    with pytest.raises(WorkbenchError, match="omegas"):
        rb.robustness_bounds(loop, omegas=[])
    with pytest.raises(WorkbenchError, match="omegas"):
        rb.robustness_bounds(loop, omegas=[0.0, np.nan])
    with pytest.raises(WorkbenchError, match="points"):
        rb.frequency_grid(1)
    unstable = rb.nominal_loop(_ctrl(P=4), 3.0 * np.ones((5, 1)))
    with pytest.raises(WorkbenchError, match="loop: the nominal loop is unstable"):
        rb.robustness_bounds(unstable)
    with pytest.raises(WorkbenchError, match="marginal"):
        rb.robustness_bounds(rb.nominal_loop(_ctrl(P=4), np.zeros((5, 1))))
    with pytest.raises(WorkbenchError, match="reading"):
        rb.relative_step_bound(0.03, [1.0], "squared")
    with pytest.raises(WorkbenchError, match="rb"):
        rb.relative_step_bound(-1.0, [1.0])
    with pytest.raises(WorkbenchError, match="S"):
        rb.relative_step_bound(0.03, [0.0, 0.0])
    with pytest.raises(WorkbenchError, match="direction"):
        rb.slow_parameter_bound(0.03, direction=[0.0, 0.0])
    with pytest.raises(WorkbenchError, match="step"):
        rb.rb_sensitivity(lambda v: ctrl, 0.5, 0.0)
    with pytest.raises(WorkbenchError, match="scheme"):
        rb.rb_sensitivity(lambda v: ctrl, 0.5, 0.1, scheme="backward")
    with pytest.raises(WorkbenchError, match="design"):
        rb.rb_sensitivity("not callable", 0.5, 0.1)
    with pytest.raises(WorkbenchError, match="design"):
        rb.rb_sensitivity(lambda v: None, 0.5, 0.1)
    with pytest.raises(WorkbenchError, match="A, delta_A"):
        rb.theorem_6_1_margin(np.eye(2), np.eye(3))
    with pytest.raises(WorkbenchError, match="eps"):
        rb.theorem_6_1_margin(np.eye(2) * 0.5, np.eye(2), eps=[2.0])
    with pytest.raises(WorkbenchError, match="Pi"):
        rb.corollary_6_2_bound(loop, -np.ones((2 * nx, 2 * nx)))
    with pytest.raises(WorkbenchError, match="B"):
        rb.corollary_6_2_bound(loop, np.ones((2, 2)), B=np.ones((3, 2)))


# ---------------------------------------------------------------------------- study
def test_study_statuses(study_runs):
    (s,) = study_runs(["ch6.perturbation"])  # the session's shared run (conftest)
    assert s.error is None, s.error
    items = {it.id: it for it in s.items}
    for i in ("ch6.a", "ch6.sumS2", "ch6.S10sq", "ch6.bounds.delta_s.printed_rb",
              "ch6.bounds.delta_s_S10.printed_rb"):
        assert items[i].status == "match", i
    for kind in ("general", "gain", "theta", "phi"):
        assert f"ch6.rb.{kind}.lam0.min" in items and f"ch6.rb.{kind}.lam1.min" in items
    assert items["ch6.rb.theta.lam1.min"].status == "differs"
    assert items["ch6.rb.theta.lam1.min"].note.startswith("unspecified-in-thesis")
    assert items["ch6.table6_1.factorisation"].status == "qualitative-pass"
    assert items["ch6.fc_normalized"].note.startswith("thesis-error")
    assert {f"figures/fig6_{i}.png" for i in range(1, 7)} <= set(s.figures)
    assert {t.name for t in s.tables} == {"table6_1", "table6_2", "table6_3"}


def test_agrees_with_the_eq_6_1_builder_of_loops(thesis_loop):
    """Cross-check with :func:`workbench.analysis.loops.mismatch_loop` (sec. 6.4's builder)."""
    from workbench.analysis import loops

    if not hasattr(loops, "mismatch_loop"):
        pytest.skip("loops.mismatch_loop not available")
    ctrl, loop, nx = _ctrl(), thesis_loop, thesis_loop.nx
    ml = loops.mismatch_loop(ctrl, "dmc")
    np.testing.assert_allclose(ml.A_nominal, loop.A, atol=_entry_tol(loop.A))
    rng = np.random.default_rng(5)
    dPhi = np.zeros((nx, nx))
    dPhi[-1, -2:] = 0.01 * rng.normal(size=2)
    dth = 0.01 * rng.normal(size=(nx, 1))
    ml = loops.mismatch_loop(ctrl, "dmc", dPhi=dPhi, dtheta=dth)
    A = rb.perturbed_loop(loop, delta_phi=dPhi, delta_theta=dth)
    np.testing.assert_allclose(ml.A, A, atol=_entry_tol(A))
    # the dominant pole is simple: Wilkinson's bound over its condition number
    w, cond_tol = tolerances.eigenvalue_conditions(A)
    dominant = cond_tol[np.argmax(np.abs(w))]
    assert float(np.max(np.abs(ml.poles))) == pytest.approx(_rho_exact(A), abs=dominant)
    ml = loops.mismatch_loop(ctrl, "dmc", delay=1)
    np.testing.assert_allclose(ml.theta_true - loop.model.theta,
                               rb.delay_error(loop.model, 1),
                               atol=tolerances.rounding(1, np.max(np.abs(loop.model.theta))))
    ml = loops.mismatch_loop(ctrl, "dmc", gain=0.3)
    em = rb.error_matrices(loop, "gain", delta_k=0.3)
    np.testing.assert_allclose(ml.A - loop.A, em.delta_A, atol=_entry_tol(ml.A, loop.A))


@pytest.mark.parametrize("obs", ["dmc", "deadbeat"])
def test_nominal_loop_is_the_eq6_1_loop_written_out(obs):
    """``nominal_loop``'s ``A_c`` is eq. 6.1 written out by hand, ``[[Phi - theta K, theta K],
    [0, (I - L H) Phi]]`` (the same products, so equal to rounding of nx terms), and it and
    the exact observer poles are those of ``mismatch_loop`` (the full builder it no longer
    calls) at no mismatch."""
    ctrl = _ctrl(G2, P=10, M=2, lam=0.1, n=10)
    loop = rb.nominal_loop(ctrl, obs)
    m, K, L = ctrl.model, ctrl.K, loop.L
    nx = m.nx
    ILH = np.eye(nx) - L @ m.H
    A = np.block([[m.Phi - m.theta @ K, m.theta @ K], [np.zeros((nx, nx)), ILH @ m.Phi]])
    assert np.max(np.abs(loop.A - A)) <= _entry_tol(loop.A, A)
    from workbench.analysis.loops import mismatch_loop
    full = mismatch_loop(ctrl, L)
    assert np.array_equal(loop.A, full.A_nominal)
    assert np.array_equal(np.sort_complex(loop.observer_poles),
                          np.sort_complex(full.observer_poles))
