"""Switched-loop certificate (workbench.analysis.certificate) on hand-built PWA systems
whose answer is known: stable modes whose switching diverges; modes with a common
quadratic Lyapunov function (P = I); a wrong answer rejected by the independent check."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.analysis import certificate as ct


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
    assert out["verdict"] == "diverging switching trajectory found by simulation"
    traj = np.array(out["trajectory"])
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
    assert out["verdict"].startswith("certified")
    assert out["kind"] == "common"
    cert = out["_certificate"]
    ok, lam = ct.check(sysm, cert)
    assert ok
    assert all(v <= -ct.CHECK_MARGIN * ct.LMI_MARGIN for k, v in lam.items() if k[0] == "dec")


def test_check_rejects_a_perturbed_answer():
    sysm = _quadrants(0.5 * _rot(0.3), 0.6 * _rot(-0.5))
    cert = ct.certify(sysm)["_certificate"]
    bad = ct.Certificate(cert.kind, [cert.P[0] * np.diag([1.0, 0.2, 1.0])], cert.U)
    ok, _ = ct.check(sysm, bad)
    assert not ok                              # P >= I fails
    worse = ct.Certificate(cert.kind, [np.diag([1.0, 40.0, 0.0])], cert.U)
    assert not ct.check(sysm, worse)[0]        # decrease fails for the rotations


def test_affine_modes_piecewise_certificate():
    """A 1-D saturated loop: x+ = 0.5 x on |x| <= 1, x+ = 0.9 x - 0.4 sign(x) beyond (an
    affine law on each side, continuous at |x| = 1)."""
    sysm = ct.PWASystem(
        A=[np.array([[0.5]]), np.array([[0.9]]), np.array([[0.9]])],
        c=[np.zeros(1), np.array([-0.4]), np.array([0.4])],
        E=[np.array([[1.0], [-1.0]]), np.array([[-1.0], [1.0]]), np.array([[1.0], [-1.0]])],
        f=[np.array([1.0, 1.0]), np.array([-1.0, 10.0]), np.array([-1.0, 10.0])], box=10.0)
    out = ct.certify(sysm)
    assert out["verdict"].startswith("certified"), out["attempts"]


def test_bad_system():
    with pytest.raises(Exception, match="one A, c, E, f"):
        ct.PWASystem(A=[], c=[], E=[], f=[])


def test_mpc_pwa_modes_are_the_region_closed_loops():
    """Sec. 7.3.1 plant, P = 8, M = 1, du and u bounds (5 regions), setpoint 1: every mode's
    spectrum is the region's exact reachable spectrum (computed by constrained.closed_loop
    in another basis) and the equilibrium's region is the unconstrained one, with no
    offset."""
    from studies.cases import THIRD_ORDER
    from workbench import design
    from workbench.analysis import constrained as cs
    from workbench.analysis import regions as rg
    from workbench.analysis.explicit import ExplicitMPC
    from workbench.dualmodel import DualModel

    model = DualModel.exact(THIRD_ORDER, 8)
    ctrl = design.unconstrained(model, 8, 1, 0.0)
    cons = cs.constraint_rows(ctrl, du=(-0.5, 0.5), u=(-2.0, 2.0))
    ex = rg.explore(ctrl, cons)
    emp = ExplicitMPC.from_exploration(ctrl, cons, ex)
    sysm, info = ct.mpc_pwa(ctrl, emp, [1.0])
    assert info["equilibrium_region"] == 0 and emp.actives[0] == ()
    k0 = info["regions"].index(0)
    assert np.abs(sysm.c[k0]).max() <= 1e-9
    for k, i in enumerate(info["regions"]):
        rho = max(abs(np.linalg.eigvals(sysm.A[k])))
        assert rho == pytest.approx(ex.regions[i].rho, rel=1e-9)
    with pytest.raises(Exception, match="setpoint"):
        ct.mpc_pwa(ctrl, emp, [1.0, 2.0])
