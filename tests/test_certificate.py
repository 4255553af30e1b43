"""Switched-loop certificate (workbench.analysis.certificate) on hand-built PWA systems
whose answer is known (stable modes whose switching diverges; modes with a common
quadratic Lyapunov function, P = I; a saturated 1-D loop) and on the real sec. 7.3.1 loop
(P = 8, M = 1, du and u bounds): a certificate accepted by the independent check, a
perturbed answer rejected, and the decrease verified at sampled points of every region
from the PWA maps alone (no LMI)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.analysis import certificate as ct
from workbench.base.jsonify import to_json


def _quadrants(A_odd, A_even, box=10.0):
    """Q1, Q3 -> A_odd; Q2, Q4 -> A_even (linear modes on the four quadrants)."""
    signs = [(1, 1), (-1, 1), (-1, -1), (1, -1)]
    E = [np.array([[-sx, 0.0], [0.0, -sy]]) for sx, sy in signs]
    f = [np.zeros(2)] * 4
    A = [A_odd, A_even, A_odd, A_even]
    return ct.PWASystem(A=A, c=[np.zeros(2)] * 4, E=E, f=f, box=box)


def _rot(t):
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def test_two_stable_laws_whose_switching_diverges_are_not_certified():
    s = 4.0
    A1 = 0.95 * np.array([[0.0, -1 / s], [s, 0.0]])       # |eig| = 0.95
    A2 = 0.95 * np.array([[0.0, -s], [1 / s, 0.0]])
    assert max(abs(np.linalg.eigvals(A1))) < 1 and max(abs(np.linalg.eigvals(A2))) < 1
    out = ct.certify(_quadrants(A1, A2))
    assert out.verdict == "diverging switching trajectory found by simulation"
    assert out.kind == "none"
    traj = np.array(out.trajectory)
    assert np.linalg.norm(traj[-1]) >= ct.GROWTH * np.linalg.norm(traj[0])
    # the trajectory is a genuine one of the system (a minimal loop of its own)
    sysm = _quadrants(A1, A2)
    for x, y in zip(traj[:-1], traj[1:], strict=True):
        q = (x[0] >= 0) == (x[1] >= 0)
        assert np.allclose(y, (A1 if q else A2) @ x, rtol=1e-12, atol=0)
    assert sysm.mode(traj[0]) >= 0


def test_common_quadratic_function_is_found_and_checked():
    """Contractions in the 2-norm (0.5 and 0.6 times rotations): V = |x|^2 works."""
    sysm = _quadrants(0.5 * _rot(0.3), 0.6 * _rot(-0.5))
    out = ct.certify(sysm)
    assert out.verdict == ct.VERDICTS[0]
    assert out.kind == "cqlf" and out.margin > 0
    ok, lam = ct.check(out.certificate)
    assert ok and out.check["accepted"]
    thr = -ct.ROUND_RTOL
    assert all(v <= thr for k, v in lam.items() if k[0] == "dec")
    doc = to_json(out)                  # the JSON keys of the accepted path, no certificate
    assert set(doc) == {"margin", "check", "check_margin", "work_cap", "attempts",
                        "conditioning", "verdict", "kind", "reason", "cpu_s"}
    json.dumps(doc, allow_nan=False)


def test_check_rejects_a_perturbed_answer():
    sysm = _quadrants(0.5 * _rot(0.3), 0.6 * _rot(-0.5))
    cert = ct.certify(sysm).certificate
    low = 0.4 * cert.P[0] / np.linalg.eigvalsh(cert.P[0])[0]
    bad = ct.Certificate(cert.kind, [low], cert.U, cert.cond, cert.margin)
    assert not ct.check(bad)[0]                    # P >= CHECK_MARGIN I fails
    worse = ct.Certificate(cert.kind, [np.diag([1.0, 40.0])], cert.U, cert.cond, cert.margin)
    assert not ct.check(worse)[0]                  # decrease fails for the rotations
    # a claimed decrease larger than V itself (V(y) - V(y+) <= V(y) <= lambda_max |y|^2)
    lam_max = np.linalg.eigvalsh(cert.P[0])[-1]
    greedy = ct.Certificate(cert.kind, cert.P, cert.U, cert.cond,
                            2.0 * lam_max / ct.CHECK_MARGIN)
    assert not ct.check(greedy)[0]


def test_affine_modes_piecewise_certificate():
    """A 1-D saturated loop: x+ = 0.5 x on |x| <= 1, x+ = 0.9 x - 0.4 sign(x) beyond (an
    affine law on each side, continuous at |x| = 1)."""
    sysm = ct.PWASystem(
        A=[np.array([[0.5]]), np.array([[0.9]]), np.array([[0.9]])],
        c=[np.zeros(1), np.array([-0.4]), np.array([0.4])],
        E=[np.array([[1.0], [-1.0]]), np.array([[-1.0], [1.0]]), np.array([[1.0], [-1.0]])],
        f=[np.array([1.0, 1.0]), np.array([-1.0, 10.0]), np.array([-1.0, 10.0])], box=10.0)
    out = ct.certify(sysm)
    assert out.verdict == ct.VERDICTS[0], out.attempts


def test_work_cap_counts_the_sdp_coefficients(monkeypatch):
    """The SDP cap counts (n + 1)^4 per LMI block (4 modes of dimension 2 and the P bound:
    5 x 3^4 = 405 for the common quadratic); the conditioning cap regions x dimension."""
    sysm = _quadrants(0.5 * _rot(0.3), 0.6 * _rot(-0.5))
    out = ct.certify(sysm, work_cap=404)
    assert out.verdict == ct.VERDICTS[1] and out.kind == "none"
    assert "SDP work 405 > work cap 404" in out.reason
    assert out.attempts["cqlf"] == {"work": 405, "status": "skipped"}
    monkeypatch.setattr(ct, "CONDITION_CAP", 7)        # 4 regions x 2 = 8 > 7
    out = ct.certify(sysm)
    assert out.kind == "none" and "8 > CONDITION_CAP 7" in out.reason
    assert set(to_json(out)) == {"margin", "check", "check_margin", "work_cap", "attempts",
                                 "verdict", "kind", "reason"}
    assert out.check is None and out.certificate is None


def test_bad_system():
    with pytest.raises(Exception, match="one A, c, E, f"):
        ct.PWASystem(A=[], c=[], E=[], f=[])
    out = ct.certify(ct.PWASystem(A=[np.eye(1) * 0.5], c=[np.zeros(1)], E=[np.ones((1, 1))],
                                  f=[np.ones(1)]))
    assert out.verdict == ct.VERDICTS[1] and "box" in out.reason


# --------------------------------------------------------------------------- sec. 7.3.1
@pytest.fixture(scope="module")
def thesis_loop():
    """Sec. 7.3.1 plant, P = 8, M = 1, du and u bounds (5 regions), setpoint 1."""
    from studies.cases import THIRD_ORDER
    from workbench import design
    from workbench.analysis import constrained as cs
    from workbench.analysis import regions as rg
    from workbench.analysis.explicit import ExplicitMPC
    from workbench.model.dualmodel import DualModel

    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 1, 0.0)
    cons = cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-2.0, 2.0))
    with np.errstate(all="ignore"):
        ex = rg.explore(ctrl, cons)
    emp = ExplicitMPC.from_exploration(ctrl, cons, ex)
    sysm, info = ct.mpc_pwa(ctrl, emp, [1.0])
    return ctrl, cons, ex, emp, sysm, info, ct.certify(sysm)


def test_mpc_pwa_modes_are_the_region_closed_loops(thesis_loop):
    """Every mode's spectrum is the region's exact reachable spectrum (computed by
    constrained.closed_loop in another basis) and the equilibrium's region is the
    unconstrained one, with no offset."""
    ctrl, cons, ex, emp, sysm, info, _ = thesis_loop
    assert info["equilibrium_region"] == 0 and emp.actives[0] == ()
    k0 = info["regions"].index(0)
    assert np.abs(sysm.c[k0]).max() <= 1e-9
    for k, i in enumerate(info["regions"]):
        rho = max(abs(np.linalg.eigvals(sysm.A[k])))
        assert rho == pytest.approx(ex.regions[i].rho, rel=1e-9)
    with pytest.raises(Exception, match="setpoint"):
        ct.mpc_pwa(ctrl, emp, [1.0, 2.0])


def test_thesis_loop_is_certified_and_the_check_agrees(thesis_loop):
    """The honest outcome on the real loop: a common quadratic function with the S-procedure
    on the bounded regions (two of them marginal: du held at its bound ramps u), accepted
    by the independent check; a perturbed P (one direction shrunk) is rejected."""
    *_, sysm, _, out = thesis_loop
    assert out.verdict == ct.VERDICTS[0], out.reason
    assert out.kind == "cqlf" and out.check["accepted"]
    cert = out.certificate
    ok, lam = ct.check(cert)
    assert ok and len(lam) == out.check["blocks"]
    w, V = np.linalg.eigh(cert.P[0])
    for shrink in (0.5, 0.9):
        Pb = V @ np.diag(np.r_[w[:1], w[1:-1], w[-1] * shrink]) @ V.T
        assert not ct.check(ct.Certificate("cqlf", [Pb], cert.U, cert.cond, cert.margin))[0]


def test_thesis_certificate_decreases_at_sampled_points(thesis_loop):
    """Independent of the LMIs: at seeded random points of every region of the original
    PWA system (convex combinations of vertices found by scipy LPs with random objectives),
    V = y' P y (y = x / scale) drops by at least CHECK_MARGIN * margin |y|^2 after one step
    of the region's own law."""
    from scipy.optimize import linprog

    *_, sysm, _, out = thesis_loop
    cert = out.certificate
    s, P = cert.cond.scale, cert.P[0]
    rng = np.random.default_rng(1)
    tested = 0
    for i in range(len(sysm.A)):
        E, f = np.asarray(sysm.E[i]), np.asarray(sysm.f[i])
        V = []
        for _ in range(12):
            res = linprog(rng.standard_normal(sysm.n), A_ub=E, b_ub=f,
                          bounds=[(-sysm.box, sysm.box)] * sysm.n, method="highs")
            assert res.status == 0
            V.append(res.x)
        V = np.array(V)
        for w in rng.dirichlet(np.full(len(V), 0.3), size=40):
            x = w @ V
            assert np.all(E @ x <= f + 1e-9 * (1 + np.abs(f)))
            y, yp = x / s, (sysm.A[i] @ x + sysm.c[i]) / s
            drop = yp @ P @ yp - y @ P @ y
            assert drop <= -ct.CHECK_MARGIN * cert.margin * (y @ y), (i, drop)
            tested += 1
    assert tested == 40 * len(sysm.A)


def test_chebyshev_radii_of_slices_match_closed_forms():
    """Batched Chebyshev radii (mpc_pwa's region filter) against closed forms: a box
    ``[lo, hi]`` has radius ``min (hi - lo) / 2``, the triangle ``x, y >= 0, x + y <= 1``
    has ``1 / (2 + sqrt 2)``; an empty slice has no radius above REGION_RTOL, nor has a
    segment (no interior); rows of different counts in one call."""
    from workbench.analysis import constrained as cs

    I2 = np.eye(2)
    box = np.vstack([I2, -I2])
    slices = [
        (box, np.array([1.0, 3.0, 1.0, 3.0])),                     # [-1,1] x [-3,3]: 1
        (box, np.array([0.5, 0.25, 0.0, 0.25])),                   # [0,.5] x [-.25,.25]
        (np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]]), np.array([0.0, 0.0, 1.0])),
        (box, np.array([-1.0, 1.0, 0.5, 1.0])),                    # x <= -1 and x >= -.5
        (box, np.array([0.3, 1.0, -0.3, 1.0])),                    # x = .3: a segment
    ]
    r = ct._chebyshev_radii(slices, 10.0, 4)
    np.testing.assert_allclose(r[:3], [1.0, 0.25, 1.0 / (2.0 + np.sqrt(2.0))],
                               rtol=1e-9, atol=1e-9)
    assert not r[3] > cs.REGION_RTOL
    assert abs(r[4]) <= 1e-9 and not r[4] > 1e-9
