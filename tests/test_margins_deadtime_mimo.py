"""Margins with dead time, of MIMO designs, of loops with a fixed mode on the circle, and
their independence of units (issues 12 items 1 and 4, 19 item 1).

The reference is a textbook DMC loop written here from the thesis's equations, with no
workbench loop code: the true plant is the dual model itself (asserted to reproduce the
plant's step response), delayed by its own ``d``-sample output buffer; the controller
keeps its open-loop model, corrects every prediction by the output bias
``y(k) - H X(k - d)`` and applies ``du(k) = -K X_hat(k)``; a gain error scales the
plant's inputs, an extra delay is a buffer of past moves.  Its transition matrix is
read off column by column from that update, and the margins are found by scanning its
spectral radius (numpy ``eigvals``) and bisecting.

This realisation carries one pole at ``z = 1`` per output that no loop has: a constant
added to the controller's model block (``xm + c 1``) is cancelled exactly by the output
bias, so it never reaches ``du`` or ``y``.  Those poles are counted (asserted) and left
out of the reference radius (:func:`ref_radius`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench import design
from workbench.analysis.margins import CIRCLE_TOL, delay_margin, gain_margins, robustness_report
from workbench.analysis.mimo_margins import mimo_robustness_report
from workbench.app.review import review
from workbench.estimation import observers
from workbench.loop.plant import Mismatch
from workbench.model import deadtime as model_deadtime
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.simulation import simulate

EPS = float(np.finfo(float).eps)
FOPDT = plants.tf([2.0], [10.0, 1.0], delay=8.0, Ts=1.0)
INTEG = plants.tf([1.0], [1.0, 1.0, 0.0], Ts=0.5)
WOODBERRY = plants.mimo([[plants.tf([12.8], [16.7, 1], delay=1.0),
                          plants.tf([-18.9], [21.0, 1], delay=3.0)],
                         [plants.tf([6.6], [10.9, 1], delay=7.0),
                          plants.tf([-19.4], [14.4, 1], delay=3.0)]], Ts=2.5) \
    if hasattr(plants, "mimo") else None


# ------------------------------------------------------------------ the reference loop
def reference_loop(model: DualModel, K: np.ndarray, gains, extra_delay: int = 0) -> np.ndarray:
    """Transition matrix of the textbook DMC loop (module docstring).

    State: true plant model ``xt``, controller model ``xm``, per output the last ``d_j``
    values of ``H xt`` and ``H xm`` (oldest first), the last ``extra_delay`` moves.
    """
    nx, nu, ny = model.nx, model.nu, model.ny
    d = list(model.d)
    first = [blk.start for blk in model.blocks]
    ones = np.zeros((nx, ny))
    for j, blk in enumerate(model.blocks):
        ones[blk, j] = 1.0
    scale = np.diag(1.0 + np.asarray(gains, dtype=float))
    nb = sum(d)
    n = 2 * nx + 2 * nb + extra_delay * nu

    def unpack(z):
        o = 0
        xt, o = z[o:o + nx], o + nx
        xm, o = z[o:o + nx], o + nx
        bt, o = z[o:o + nb], o + nb
        bm, o = z[o:o + nb], o + nb
        bu = z[o:].reshape(extra_delay, nu) if extra_delay else np.zeros((0, nu))
        return xt, xm, bt, bm, bu

    def update(z):
        xt, xm, bt, bm, bu = unpack(z)
        # y(k) = H xt(k - d): the oldest buffered value (or now, for d = 0)
        y, yhat, o = np.zeros(ny), np.zeros(ny), 0
        for j in range(ny):
            if d[j]:
                y[j], yhat[j] = bt[o], bm[o]
            else:
                y[j], yhat[j] = xt[first[j]], xm[first[j]]
            o += d[j]
        du = -K @ (xm + ones @ (y - yhat))
        applied = bu[0] if extra_delay else du
        xt_next = model.Phi @ xt + model.theta @ (scale @ applied)
        xm_next = model.Phi @ xm + model.theta @ du
        bt_next, bm_next, o = np.zeros(nb), np.zeros(nb), 0
        for j in range(ny):
            if d[j]:  # the buffers hold H x(k - d) .. H x(k - 1): shift in H x(k)
                bt_next[o:o + d[j]] = np.append(bt[o + 1:o + d[j]], xt[first[j]])
                bm_next[o:o + d[j]] = np.append(bm[o + 1:o + d[j]], xm[first[j]])
            o += d[j]
        bu_next = np.vstack([bu[1:], du[None]]) if extra_delay else bu
        return np.concatenate([xt_next, xm_next, bt_next, bm_next, bu_next.ravel()])

    return np.column_stack([update(e) for e in np.eye(n)])


def radius(A: np.ndarray, drop: int = 0) -> float:
    """Spectral radius, leaving out the ``drop`` eigenvalues nearest ``z = 1``."""
    w = np.linalg.eigvals(A)
    if drop:
        w = w[np.argsort(np.abs(w - 1.0))[drop:]]
    return float(np.max(np.abs(w)))


def ones_at_one(A: np.ndarray) -> int:
    """Number of eigenvalues of ``A`` within ``1e-9`` of ``z = 1``."""
    return int(np.sum(np.abs(np.linalg.eigvals(A) - 1.0) <= 1e-9))


def ref_radius(model: DualModel, A: np.ndarray, extra: int = 0) -> float:
    """Radius without the ``ny`` bias-cancelled poles at 1 (and ``extra`` fixed ones)."""
    return radius(A, drop=model.ny + extra)


def scan_margin(rho, sign: float, gain_max: float, grid: int = 60) -> float:
    """First ``Delta k`` (towards ``sign``) with ``rho >= 1``: grid scan, then Brent's method
    on ``rho - 1`` in the first bracket (``xtol`` 1e-13)."""
    prev = 0.0
    for g in sign * np.linspace(0.0, gain_max, grid)[1:]:
        if rho(g) >= 1.0:
            return scipy.optimize.brentq(lambda x: rho(x) - 1.0, prev, float(g), xtol=1e-13,
                                         rtol=4 * EPS)
        prev = float(g)
    return sign * math.inf


def scan_delay(rho_of_delay, max_delay: int) -> int | None:
    """Largest ``Delta d`` with every ``0 .. Delta d`` strictly stable."""
    best = None
    for dd in range(max_delay + 1):
        if rho_of_delay(dd) >= 1.0:
            break
        best = dd
    return best


def gain_tol(A_of, g: float, drop: int = 0) -> float:
    """Error allowed on a crossing gain: the eigenvalue's rounding over the radius slope.

    ``kappa * eps * ||A||_2`` (first-order error of the crossing eigenvalue, unit
    eigenvectors) divided by ``|d rho / d g|`` (central difference), times 100.
    """
    A = A_of(g)
    w, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    i = int(np.argmin(np.abs(np.abs(w) - 1.0)))
    s = abs(np.vdot(vl[:, i], vr[:, i])) / (np.linalg.norm(vl[:, i]) * np.linalg.norm(vr[:, i]))
    h = 1e-6 * (1.0 + abs(g))
    slope = abs(radius(A_of(g + h), drop) - radius(A_of(g - h), drop)) / (2 * h)
    return 100.0 * EPS * np.linalg.norm(A, 2) / max(s, EPS) / max(slope, 1e-3) + 1e-12


def _assert_exact_model(model: DualModel, plant, Ts: float) -> None:
    """The reference takes the dual model as the true plant: it must be the plant."""
    N = model.nx + max(model.d) + 60
    S_p = np.asarray(plant.step(N, Ts), dtype=float).reshape(N, model.ny, model.nu)
    for j in range(model.ny):
        d = model.d[j]
        np.testing.assert_allclose(S_p[:d, j], 0.0, atol=0)
        np.testing.assert_allclose(model.step(N - d)[:, j], S_p[d:, j], rtol=0,
                                   atol=1e-9 * np.max(np.abs(S_p)))


# ------------------------------------------------------------------ dead time (SISO)
FOPDT_TUNINGS = [(25, 2, 0.0), (25, 1, 0.0), (20, 2, 1.0)]


@pytest.mark.parametrize("P,M,lam", FOPDT_TUNINGS)
def test_fopdt_margins_match_a_scan_of_the_textbook_loop(P, M, lam):
    """2 e^-8s / (10 s + 1), Ts = 1, d = 8 shift: the margins equal the reference scan."""
    model = DualModel.exact(FOPDT, n=10, delay="auto")
    assert model.d == (8,)
    _assert_exact_model(model, FOPDT, 1.0)
    ctrl = design.unconstrained(model, P, M, lam)
    rep = robustness_report(ctrl, FOPDT, "dmc", max_delay=12)
    assert rep["dead_time_shift"] == 8 and rep["route"] == "eq6.1"

    def A_of(g):
        return reference_loop(model, ctrl.K, [g])

    assert ones_at_one(A_of(0.0)) == ones_at_one(A_of(0.37)) == 1
    for sign, key in ((1.0, "gain_margin_up"), (-1.0, "gain_margin_down")):
        ref = scan_margin(lambda g: ref_radius(model, A_of(g)), sign, 4.0)
        if math.isinf(ref):
            assert rep[key] == ref
        else:
            assert rep[key] == pytest.approx(ref, abs=gain_tol(A_of, ref, 1))
    ref_d = scan_delay(lambda dd: ref_radius(model, reference_loop(model, ctrl.K, [0.0], dd)),
                       12)
    if ref_d is not None and ref_d < 12:
        assert rep["delay_margin"] == ref_d
    else:
        assert rep["delay_margin"] == ref_d or rep["delay_margin_is_lower_bound"]


def test_fopdt_review_file_margins():
    """/tmp/plants/fopdt.toml (P 25, M 2, lam 0): Delta k in (-1, 1), delay margin 0.

    lam = 0 with M = 2 is deadbeat on the model, so the error obeys e(k+1) = -Delta k e(k)
    and the upper margin is exactly 1; one extra sample of delay destabilises (the
    reference above agrees; the issue's (-1, 1.038) and 2 samples are for another loop).
    """
    doc = review({"plant": {"kind": "tf", "num": [2.0], "den": [10.0, 1.0], "delay": 8.0,
                            "Ts": 1.0},
                  "model": {"n": 10}, "controller": {"P": 25, "M": 2, "lam": 0.0},
                  "observer": {"kind": "dmc"}})
    checks = {c["id"]: c for c in doc["checks"]}
    rb = doc["analyses"]["robustness"]
    assert rb["dead_time_shift"] == 8
    assert rb["gain_margin_down"] == pytest.approx(-1.0, abs=1e-9)
    assert rb["gain_margin_up"] == pytest.approx(1.0, abs=1e-9)
    assert rb["delay_margin"] == 0
    assert "stable for Delta k in (-1, 1)" in checks["robust_gain"]["detail"]
    assert checks["robust_delay"]["status"] == "warn"
    assert "0 extra samples" in checks["robust_delay"]["detail"]


# ------------------------------------------------------------------ a fixed mode on |z| = 1
def test_integrator_margins_are_those_of_the_rest_and_name_the_integrator():
    """1/(s(s+1)), Ts 0.5, P 10, M 2, lam 0.5, DMC: the observer's z = 1 is fixed."""
    model = DualModel.exact(INTEG, n=10)
    _assert_exact_model(model, INTEG, 0.5)
    ctrl = design.unconstrained(model, 10, 2, 0.5)
    rep = robustness_report(ctrl, INTEG, "dmc", max_delay=8)
    assert rep["excluded"] == [1 + 0j] and rep["delay_excluded"] == [1 + 0j]

    def A_of(g):
        return reference_loop(model, ctrl.K, [g])

    # besides the bias-cancelled pole, the reference has one more eigenvalue at 1 for every
    # gain (the fixed mode)
    for g in (0.0, 1.0, -0.5):
        w = np.linalg.eigvals(A_of(g))
        assert np.sum(np.abs(w - 1.0) <= CIRCLE_TOL) == 2
    up = scan_margin(lambda g: ref_radius(model, A_of(g), 1), 1.0, 8.0)
    dn = scan_margin(lambda g: ref_radius(model, A_of(g), 1), -1.0, 1.5)
    assert rep["gain_margin_up"] == pytest.approx(up, abs=gain_tol(A_of, up, 2))
    assert rep["gain_margin_down"] == pytest.approx(dn, abs=gain_tol(A_of, dn, 2))
    ref_d = scan_delay(
        lambda dd: ref_radius(model, reference_loop(model, ctrl.K, [0.0], dd), 1), 8)
    assert rep["delay_margin"] == ref_d == 3


def test_integrator_review_lines():
    doc = review({"plant": {"kind": "tf", "num": [1.0], "den": [1.0, 1.0, 0.0], "Ts": 0.5},
                  "model": {"n": 10}, "controller": {"P": 10, "M": 2, "lam": 0.5},
                  "observer": {"kind": "dmc"}})
    checks = {c["id"]: c for c in doc["checks"]}
    assert "apart from the integrator at z = 1" in checks["robust_gain"]["detail"]
    assert "(0, 0)" not in checks["robust_gain"]["detail"]
    assert checks["robust_gain"]["status"] == "pass"
    assert checks["robust_delay"]["status"] == "pass"
    assert "3 extra samples" in checks["robust_delay"]["detail"]
    assert "apart from the integrator at z = 1" in checks["robust_delay"]["detail"]
    assert checks["internal_stability"]["status"] == "warn"
    assert "marginal" in checks["internal_stability"]["detail"]


# ------------------------------------------------------------------ MIMO
def _woodberry():
    model = DualModel.exact(WOODBERRY, n=30, delay="auto")
    return model, design.unconstrained(model, 20, 2, 0.1)


@pytest.mark.skipif(WOODBERRY is None, reason="plants.mimo missing")
def test_woodberry_channel_simultaneous_and_delay_margins_match_a_scan():
    model, ctrl = _woodberry()
    assert model.d == (0, 1)
    _assert_exact_model(model, WOODBERRY, 2.5)
    rep = mimo_robustness_report(ctrl, WOODBERRY, "dmc")
    assert rep["status"] == "done"
    cases = [([1.0, 0.0], rep["channels"][0]), ([0.0, 1.0], rep["channels"][1]),
             ([1.0, 1.0], rep["simultaneous"])]
    for direction, got in cases:
        # the loop is affine in the gain change (it scales theta's input): A(g) = A0 + g dA,
        # built from two reference loops instead of one per scan point
        A0 = reference_loop(model, ctrl.K, [0.0, 0.0])
        dA = reference_loop(model, ctrl.K, direction) - A0

        def A_of(g, A0=A0, dA=dA):
            return A0 + g * dA

        assert ones_at_one(A_of(0.0)) == 2
        np.testing.assert_allclose(A_of(0.37), reference_loop(
            model, ctrl.K, 0.37 * np.asarray(direction)), rtol=0, atol=1e-12 * np.abs(dA).max())
        for sign, key in ((1.0, "gain_margin_up"), (-1.0, "gain_margin_down")):
            ref = scan_margin(lambda g, A_of=A_of: ref_radius(model, A_of(g)), sign, 5.0,
                              grid=11)
            assert got[key] == pytest.approx(ref, abs=gain_tol(A_of, ref, 2)), (direction, key)
    ref_d = scan_delay(
        lambda dd: ref_radius(model, reference_loop(model, ctrl.K, [0.0, 0.0], dd)), 4)
    assert rep["delay"]["strict"] == ref_d


# ------------------------------------------------------------------ units (issue 19 item 1)
def _pressure(k: float):
    G = plants.tf([k], [5.0, 1.0], Ts=1.0)
    ctrl = design.unconstrained(DualModel.exact(G, n=10), 10, 2, 0.01 * k * k)
    return G, ctrl


def test_pressure_loop_in_pa_and_kpa_has_the_same_margins():
    """Gain 2e5 Pa / % against 200 kPa / % (lam scaled by the gain squared)."""
    out = []
    for k in (2e5, 2e2):
        G, ctrl = _pressure(k)
        out.append(robustness_report(ctrl, G, "dmc"))
    pa, kpa = out
    for key in ("gain_margin_up", "gain_margin_down"):
        assert math.isfinite(pa[key])
        assert pa[key] == pytest.approx(kpa[key], rel=1e-9)
    assert pa["delay_margin"] == kpa["delay_margin"]
    assert pa["tolerances"]["co_dim"] == kpa["tolerances"]["co_dim"] > 0
    G, ctrl = _pressure(2e2)
    ref = scan_margin(lambda g: ref_radius(ctrl.model, reference_loop(ctrl.model, ctrl.K, [g])),
                      1.0, 4.0)
    assert kpa["gain_margin_up"] == pytest.approx(ref, abs=gain_tol(
        lambda g: reference_loop(ctrl.model, ctrl.K, [g]), ref, 1))


@settings(max_examples=12, deadline=None)
@given(st.integers(min_value=-6, max_value=6))
def test_margins_do_not_depend_on_the_gain_units(k):
    """The plant gain x 10^k (lam x 10^2k: the same loop) changes no margin (relative 1e-9)."""
    G0, c0 = _pressure(1.0)
    G1, c1 = _pressure(10.0 ** k)
    r0, r1 = robustness_report(c0, G0, "dmc"), robustness_report(c1, G1, "dmc")
    for key in ("gain_margin_up", "gain_margin_down", "gain_margin_up_marginal",
                "gain_margin_down_marginal"):
        assert r1[key] == pytest.approx(r0[key], rel=1e-9), key
    assert r1["delay_margin"] == r0["delay_margin"]
    assert r1["nominal"]["spectral_radius"] == pytest.approx(r0["nominal"]["spectral_radius"],
                                                             rel=1e-9)


# ------------------------------------------------------------------ d > 0: shift states
def test_undelayed_model_is_the_delay_none_model_of_order_n_plus_d():
    """Independent construction: DualModel.exact(plant, n + d, delay="none")."""
    shifted = DualModel.exact(FOPDT, n=10, delay="auto")
    flat = DualModel.exact(FOPDT, n=18, delay="none")
    got = model_deadtime.undelayed(shifted)
    np.testing.assert_allclose(got.Phi, flat.Phi, rtol=0, atol=1e-14)
    np.testing.assert_allclose(got.theta, flat.theta, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(got.H, flat.H)
    assert got.n == flat.n and got.d == (0,)


@pytest.mark.parametrize("kind,params", [
    ("dmc", {}), ("deadbeat", {}), ("beta", {"beta": 0.5}), ("nfb", {"N_FB": 3}),
    ("kalman", {"W": 1.0, "V": 0.1}), ("lee_morari", {"f": 0.5})])
def test_observers_for_a_dead_time_model(kind, params):
    """Every observer designs on the shift states; the d > 0 design simulates with it."""
    shifted = DualModel.exact(FOPDT, n=10, delay="auto")
    flat = DualModel.exact(FOPDT, n=18, delay="none")
    L = observers.observer_gain(shifted, kind, **params)
    assert L.shape == (19, 1)
    np.testing.assert_allclose(L, observers.observer_gain(flat, kind, **params), rtol=1e-10,
                               atol=1e-12)
    ctrl = design.unconstrained(shifted, 25, 2, 1.0)
    res = simulate(ctrl, FOPDT, 60, mismatch=Mismatch(0.1), observer=L)
    assert np.all(np.isfinite(res.y))
    if kind == "dmc":  # the gain form equals the output-bias update on the old prediction
        ref = simulate(ctrl, FOPDT, 60, mismatch=Mismatch(0.1), observer="dmc")
        np.testing.assert_allclose(res.y, ref.y, rtol=0, atol=1e-10)
    if kind == "deadbeat":  # nilpotent error dynamics: (I - L H) Phi to the 19th is 0
        m0 = model_deadtime.undelayed(shifted)
        E = (np.eye(19) - L @ m0.H) @ m0.Phi
        assert np.max(np.abs(np.linalg.matrix_power(E, 19))) <= 1e-10


def test_gain_margins_of_a_dead_time_design_equal_the_flat_model():
    shifted = DualModel.exact(FOPDT, n=10, delay="auto")
    flat = DualModel.exact(FOPDT, n=18, delay="none")
    a = gain_margins(design.unconstrained(shifted, 20, 2, 1.0), "dmc")
    # the flat model predicts from k + 1: P = 20 + 8 rows over the same k + 9 .. k + 28
    # horizon is a different design, so compare against its own loop through the reference
    model = shifted
    ctrl = design.unconstrained(shifted, 20, 2, 1.0)
    ref = scan_margin(lambda g: ref_radius(model, reference_loop(model, ctrl.K, [g])), 1.0, 6.0)
    assert a.gain_margin_up == pytest.approx(ref, abs=gain_tol(
        lambda g: reference_loop(model, ctrl.K, [g]), ref, 1))
    dm = delay_margin(ctrl, "dmc", plant=FOPDT, max_delay=6)
    assert dm.strict == scan_delay(
        lambda dd: ref_radius(model, reference_loop(model, ctrl.K, [0.0], dd)), 6)
    assert flat.nx == 19


# ------------------------------------------------------------------ skipped checks
def test_undecidable_margins_say_skipped_with_the_reason():
    doc = review({"plant": {"kind": "tf", "num": [1.0], "den": [5.0, 1.0], "Ts": 1.0},
                  "model": {"n": 10, "steady_state": True},
                  "controller": {"P": 10, "M": 2, "lam": 0.1}, "observer": {"kind": "dmc"}})
    checks = {c["id"]: c for c in doc["checks"]}
    for cid in ("robust_gain", "robust_delay"):
        assert checks[cid]["status"] == "skipped"
        assert checks[cid]["detail"].startswith("not decided: ")
        assert checks[cid]["advice"].startswith("to have it decided")
        assert "steady_state" in checks[cid]["advice"]


def test_skipped_is_rendered_and_counted_on_its_own():
    from workbench.app.cli import render_review
    from workbench.app.report.review_page import CHECK_COLOURS, render_review_html

    doc = {"source": "x.toml", "checks": [
        {"id": "robust_gain", "status": "skipped", "detail": "not decided: no plant"},
        {"id": "robust_delay", "status": "skipped", "detail": "not decided: no plant"},
        {"id": "conditioning", "status": "pass", "detail": "ok"},
        {"id": "offset_free", "status": "warn", "detail": "offset", "advice": "look"}]}
    text = render_review(doc)
    assert "[skipped] robust_gain: not decided: no plant" in text
    assert "skipped" in CHECK_COLOURS
    html = render_review_html(doc)
    assert "1 pass, 1 warn, 0 fail, 2 skipped (not decided)" in html


def _truncated(k: float):
    """A second-order plant behind a DMC-tail model (A2 = 1, n = 6): the plant route."""
    G = plants.tf([k], [5.0, 6.0, 1.0], Ts=1.0)
    return G, design.unconstrained(DualModel.from_plant(G, n=6, slow="dmc"), 10, 2, 0.01 * k * k)


@settings(max_examples=10, deadline=None)
@given(st.integers(min_value=-6, max_value=6))
def test_plant_route_margins_do_not_depend_on_the_gain_units(k):
    G0, c0 = _truncated(1.0)
    G1, c1 = _truncated(10.0 ** k)
    r0, r1 = robustness_report(c0, G0, "dmc"), robustness_report(c1, G1, "dmc")
    assert r0["route"] == r1["route"] == "plant"
    for key in ("gain_margin_up", "gain_margin_down"):
        assert math.isfinite(r0[key])
        assert r1[key] == pytest.approx(r0[key], rel=1e-9), key
    assert r1["delay_margin"] == r0["delay_margin"]
    assert r1["tolerances"]["co_dim"] == r0["tolerances"]["co_dim"]
