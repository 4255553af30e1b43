"""Poles known by structure taken exactly; simple vs defective on the unit circle; extended
precision where double is not enough (issue 12, items 1 and 3).

References are independent of the code under test: closed forms (``e^-0.5``, the
sampling zero ``-27/7``), hand-built Jordan matrices, ``mpmath`` eigenvalues and
singular values of the loop matrix at 40 digits, and a textbook state-space MPC
loop written in ``mpmath`` inside the test.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from workbench.analysis.extended import EXACT_RTOL, design_poles
from workbench.analysis.loops import mismatch_loop, observer_loop
from workbench.base.errors import WorkbenchError
from workbench.base.roots import ROOT_BACKWARD_RTOL, polynomial_roots, polynomial_roots_many
from workbench.base.spectra import JORDAN_RTOL, classify
from workbench.design import unconstrained
from workbench.model.dualmodel import DualModel
from workbench.model.plants import dtf, tf

EPS = float(np.finfo(float).eps)
TS = 0.5


def _design(den, n=10, P=10, M=2, lam=0.5):
    plant = tf([1.0], den, Ts=TS)
    return plant, unconstrained(DualModel.exact(plant, n=n), P, M, lam)


def _mp_near(A: np.ndarray, z0: complex, radius: float, dps: int = 40):
    """mpmath eigenvalues of ``A`` within ``radius`` of ``z0`` and the nullities of
    ``(A - z0 I)^k``, k = 1, 2.

    ``A`` holds double-precision entries, so a structural null direction survives only up
    to the data rounding: a singular value counts as zero below
    ``10 N eps max(1, ||A - z0 I||_2)^k`` (N the size)."""
    N = A.shape[0]
    nb = max(1.0, float(np.linalg.norm(A - z0 * np.eye(N), 2)))
    with mpmath.workdps(dps):
        Am = mpmath.matrix(A.tolist())
        ev = mpmath.eig(Am, left=False, right=False)
        near = [complex(z) for z in ev if abs(z - z0) < radius]
        B = Am - z0 * mpmath.eye(N)
        nul = [sum(1 for s in mpmath.svd_r(B ** k, compute_uv=False)
                   if s < 10 * N * EPS * nb ** k) for k in (1, 2)]
    return near, nul


# ----------------------------------------------------------------- item 1, structure
def test_integrator_pole_is_exactly_one_and_simple():
    """1/(s(s+1)), DMC observer: the whole loop has one simple pole exactly at z = 1."""
    _, ctrl = _design([1.0, 1.0, 0.0])
    loop = mismatch_loop(ctrl, "dmc")
    near, nul = _mp_near(loop.A, 1.0, 1e-6)
    assert len(near) == 1 and nul[0] == 1  # reference: one eigenvalue at 1, simple
    assert np.sum(np.abs(loop.poles - 1.0) < 1e-6) == 1
    assert loop.poles[np.argmin(np.abs(loop.poles - 1.0))] == 1.0  # exactly, not 1 +- 4.9e-8
    st_ = loop.stability
    assert st_.verdict == "marginal" and loop.verdict == "marginal"
    assert st_.spectral_radius == 1.0
    assert [(c.z, c.algebraic) for c in st_.circle] == [(1.0, 1)]
    assert "simple pole at z = 1" in st_.reason
    # the affine gain family (margins) sees the same classification at Delta k = 0
    assert loop.family.stability(0.0).verdict == "marginal"


def test_double_integrator_pole_is_defective():
    """1/s^2, DMC observer: a defective double pole at 1 (Jordan block of size 2) -> unstable."""
    _, ctrl = _design([1.0, 0.0, 0.0])
    loop = mismatch_loop(ctrl, "dmc")
    near, nul = _mp_near(loop.A, 1.0, 1e-6)
    assert len(near) == 2 and nul == [1, 2]  # reference: algebraic 2, geometric 1
    st_ = loop.stability
    assert st_.verdict == "unstable"
    (c,) = st_.circle
    assert (c.z, c.algebraic, c.geometric, c.jordan, c.defective) == (1.0, 2, 1, 2, True)
    assert "defective double pole at z = 1, Jordan block of size 2" in st_.reason
    # the plant-route loop (minimal ZOH plant) reaches the same verdict and reason
    plant, _ = _design([1.0, 0.0, 0.0])
    ol = observer_loop(ctrl, plant, "dmc")
    assert ol.verdict == "unstable" and "Jordan block of size 2" in ol.stability.reason


def test_triple_pole_exact():
    """(s+1)^-3: the triple pole e^-0.5 exact to ~1e-12 (np.roots scatters it by ~6e-6)."""
    plant, ctrl = _design([1.0, 3.0, 3.0, 1.0])
    ref = math.exp(-0.5)
    p = plant.discrete_poles()[0]
    assert p.size == 3 and np.max(np.abs(p - ref)) <= 1e-12
    model = ctrl.model
    ol = model.open_loop_poles()
    assert np.sum(np.abs(ol - ref) <= 1e-12) == 3
    assert np.sum(ol == 1.0) == 1  # the increment Delta
    fixed = mismatch_loop(ctrl, "dmc").family.fixed
    assert np.sum(np.abs(fixed - ref) <= 1e-12) >= 1
    assert not np.any((np.abs(fixed - ref) > 1e-12) & (np.abs(fixed - ref) < 1e-3))
    # plant route (eigvals of the loop with a minimal ZOH plant): the scattered triple
    # cluster comes back at e^-0.5 (naive eigvals are ~1e-5 off)
    ol = observer_loop(ctrl, plant, "dmc")
    assert np.sum(np.abs(ol.poles - ref) <= 1e-12) == 3
    assert np.max(np.abs(ol.naive[np.abs(ol.naive - ref) < 1e-3] - ref)) > 1e-8


def test_from_A2_without_exact_poles_clusters_and_deflates():
    """A model built from coefficients only: z = 1 of Delta deflated, the double root clustered."""
    a = 0.8
    S = dtf([0.0, 1.0], [1.0, -2 * a, a * a]).step(12)
    model = DualModel.from_A2(S, 4, [1.0, -2 * a, a * a])
    ol = model.open_loop_poles()
    assert np.sum(ol == 1.0) == 1
    assert np.sum(np.abs(ol - a) <= 1e-13) == 2


def test_slow_poles_must_reproduce_r():
    S = dtf([0.0, 1.0], [1.0, -0.5]).step(8)
    with pytest.raises(WorkbenchError, match="slow_poles"):
        DualModel.from_step(S, 3, [1.5, -0.5], slow_poles=[0.6])


def test_stale_slow_poles_are_not_used():
    """If r changes after building (dataclasses.replace), the stored poles are ignored."""
    import dataclasses

    m = DualModel.exact(tf([1.0], [1.0, 1.0], Ts=TS), n=3)
    r = np.array([1.5, -0.5])
    m2 = dataclasses.replace(m, r=(r,))
    ol = m2.open_loop_poles()
    assert np.sum(np.abs(ol - 0.5) <= 1e-14) == 1 and np.sum(ol == 1.0) == 1


# ------------------------------------------------------------- item 1, classification
def test_classify_against_hand_built_jordan_structures():
    J = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.5]])
    D = np.diag([1.0, 1.0, 0.5])
    S1 = np.diag([1.0, 0.5, 0.2])
    jd = classify(np.linalg.eigvals(J), J)
    assert jd.verdict == "unstable" and jd.circle[0].jordan == 2 and jd.circle[0].geometric == 1
    dd = classify(np.linalg.eigvals(D), D)
    assert dd.verdict == "marginal" and dd.circle[0].geometric == 2 and not dd.circle[0].defective
    assert "semisimple double pole" in dd.reason
    ss = classify(np.linalg.eigvals(S1), S1)
    assert ss.verdict == "marginal" and "simple pole at z = 1" in ss.reason
    # a rotation by theta: simple complex pair on the circle
    th = 0.3
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    assert classify(np.linalg.eigvals(R), R).verdict == "marginal"
    assert classify([0.5, -0.2]).verdict == "stable"
    assert classify([1.5, 0.2]).verdict == "unstable"
    assert f"{JORDAN_RTOL:g}" in jd.reason


def test_classify_rejects_bad_matrix():
    with pytest.raises(WorkbenchError, match="A:"):
        classify([1.0, 0.5], np.eye(3))


# --------------------------------------------------------------------- clusters (law)
_GRID = [k / 4 for k in range(-8, 9)]


@given(st.lists(st.tuples(st.sampled_from(_GRID), st.integers(1, 3)), min_size=1, max_size=3,
                unique_by=lambda t: t[0]))
def test_repeated_roots_come_back_with_their_multiplicity(spec):
    """Polynomials with known repeated roots (grid points, separation >= 1/4): every root is
    found with its multiplicity, its value within a bound from the conditioning."""
    roots = np.repeat([z for z, _ in spec], [m for _, m in spec]).astype(float)
    c = np.poly(roots)
    got = polynomial_roots(c)
    want = {z: m for z, m in spec}
    assert sorted(got.multiplicity.tolist()) == sorted(want.values())
    deg = roots.size
    for z0, m in want.items():
        k = int(np.argmin(np.abs(got.values - z0)))
        assert got.multiplicity[k] == m
        # conditioning of the cluster mean: contour of radius rho = 1/8 around z0
        rho = 0.125
        ring = z0 + rho * np.exp(2j * np.pi * np.arange(64) / 64)
        pmin = float(np.min(np.abs(np.polyval(c, ring))))
        scale = float(np.sum(np.abs(c))) * (abs(z0) + rho + 1.0) ** deg
        bound = 100 * deg * EPS * scale * rho / (m * pmin)
        assert abs(got.values[k] - z0) <= bound, (z0, m, bound)
    assert got.backward_error <= ROOT_BACKWARD_RTOL


@given(st.floats(1e-3, 1e-2), st.sampled_from([-1.0, 0.5, 2.0]))
def test_distinct_close_roots_stay_distinct(delta, z0):
    c = np.poly([z0, z0 + delta, 0.1])
    got = polynomial_roots(c)
    assert sorted(got.multiplicity.tolist()) == [1, 1, 1]


@given(st.lists(st.lists(st.integers(-9, 9), min_size=1, max_size=7), min_size=1, max_size=6))
def test_batched_roots_are_numpy_roots_and_the_single_call(polys):
    """The batched eigenproblems (stacked companion matrices, grouped by size) give exactly
    ``numpy.roots`` of each computed part and exactly the one-at-a-time result."""
    polys = [np.array([1, *p], dtype=float) for p in polys]  # leading 1: never all zero
    many = polynomial_roots_many(polys)
    for c, got in zip(polys, many, strict=True):
        one = polynomial_roots(c)
        assert np.array_equal(got.values, one.values)
        assert np.array_equal(got.multiplicity, one.multiplicity)
        assert np.array_equal(got.known, one.known)
        assert np.array_equal(got.coeffs, one.coeffs)
    # roots 0.1 apart are never merged: the values are numpy.roots itself, up to the
    # imaginary parts below 4 eps |z| that a real root's rounding leaves (set to 0)
    for c, got in zip(polys, many, strict=True):
        ref = np.sort_complex(np.roots(c).astype(complex))
        if np.min(np.abs(ref[:, None] - ref[None, :]) + np.eye(ref.size) * 9, initial=9) > 0.1:
            mine = np.sort_complex(got.expanded())
            assert np.all(np.abs(mine - ref) <= 4 * EPS * np.maximum(1.0, np.abs(ref)))


def test_batched_roots_keep_known_roots_and_check_arguments():
    got = polynomial_roots_many([np.poly([1.0, 0.5, 0.0]), np.poly([0.25 + 0.5j, 0.25 - 0.5j])],
                                [[1.0], []])
    assert got[0].known.tolist() == [True, True, False]
    assert sorted(got[0].expanded().real.tolist()) == pytest.approx([0.0, 0.5, 1.0], abs=1e-15)
    assert got[1].expanded().size == 2
    with pytest.raises(WorkbenchError, match="known"):
        polynomial_roots_many([np.poly([0.5])], [[], []])


def test_known_root_must_be_a_root():
    with pytest.raises(WorkbenchError, match="known"):
        polynomial_roots(np.poly([0.5, 0.2]), known=[1.0])


# ---------------------------------------------------------------------- item 3, mpmath
def _textbook_mpc_pole(dps: int = 60) -> complex:
    """Table 4.1 case, P = M = 20, lam = 0, as a minimal state-space MPC in mpmath.

    Plant y = (0.0014 q^-1 + 0.0054 q^-2) / (1 - 1.94 q^-1 + 0.9527 q^-2) u in observer
    form; predictions Y = Psi x + Ups u(k-1) + Theta dU (Maciejowski, ch. 2); the first move
    of dU = Theta^-1 (0 - Psi x - Ups u(k-1)); closed loop z = [x; u(k-1)].
    """
    P = 20
    with mpmath.workdps(dps):
        b1, b2 = mpmath.mpf("0.0014"), mpmath.mpf("0.0054")
        a1, a2 = mpmath.mpf("-1.94"), mpmath.mpf("0.9527")
        A = mpmath.matrix([[-a1, 1], [-a2, 0]])
        B = mpmath.matrix([[b1], [b2]])
        C = mpmath.matrix([[1, 0]])
        Psi = mpmath.matrix(P, 2)
        Ups = mpmath.matrix(P, 1)
        Theta = mpmath.matrix(P, P)
        Ak = mpmath.eye(2)
        steps = []  # S_i = C sum_{j<i} A^j B
        acc = mpmath.matrix(2, 1)
        for i in range(P):
            acc = acc + Ak * B
            Ak = A * Ak
            row = C * Ak
            Psi[i, 0], Psi[i, 1] = row[0, 0], row[0, 1]
            steps.append((C * acc)[0, 0])
            Ups[i, 0] = steps[-1]
        for i in range(P):
            for j in range(i + 1):
                Theta[i, j] = steps[i - j]
        G = mpmath.inverse(Theta)
        kx = -(G[0, :] * Psi)
        ku = -(G[0, :] * Ups)[0, 0]
        Acl = mpmath.matrix(3, 3)
        for i in range(2):
            for j in range(2):
                Acl[i, j] = A[i, j] + B[i, 0] * kx[0, j]
            Acl[i, 2] = B[i, 0] * (1 + ku)
        Acl[2, 0], Acl[2, 1], Acl[2, 2] = kx[0, 0], kx[0, 1], 1 + ku
        ev = mpmath.eig(Acl, left=False, right=False)
        return complex(max(ev, key=lambda z: abs(z)))


def test_table4_1_M20_pole_is_the_sampling_zero():
    ref = _textbook_mpc_pole()
    assert abs(ref - (-27 / 7)) < 1e-12  # the reference agrees with the closed form
    from studies.cases import TABLE_4_1_PROCESS

    model = DualModel.exact(TABLE_4_1_PROCESS, n=20)
    ctrl = unconstrained(model, 20, 20)
    pr = design_poles(ctrl)
    assert pr.precision.startswith("mpmath-")
    assert abs(pr.dominant - ref) <= 1e-9
    assert pr.error_bound <= 1e-12 and abs(pr.dominant - ref) <= pr.error_bound + 1e-12
    assert pr.verdict == "unstable"


def test_well_conditioned_design_stays_in_double():
    _, ctrl = _design([1.0, 1.0, 0.0])
    pr = design_poles(ctrl)
    assert pr.precision == "double"
    assert pr.error_bound <= EXACT_RTOL * max(1.0, float(np.max(np.abs(pr.exact))))


def test_controllable_poles_of_the_report_are_structural():
    """controllability_report: eig(Phi_c) of 1/(s(s+1)) is {1, 1, e^-0.5} exactly (closed form),
    not 1 +- 3e-8 j."""
    from workbench.analysis.controllability import controllability_report

    plant, ctrl = _design([1.0, 1.0, 0.0])
    got = np.asarray(controllability_report(ctrl.model).controllable_poles, dtype=complex)
    assert np.sum(got == 1.0) == 2
    assert np.sum(np.abs(got - math.exp(-0.5)) <= 1e-15) == 1


def test_no_feedback_integrator_loop_is_defective():
    """No observer feedback on 1/(s(s+1)): the input level (pole 1) drives the plant's
    integrator (pole 1): a Jordan block, an input offset ramps the output."""
    plant, ctrl = _design([1.0, 1.0, 0.0])
    ol = observer_loop(ctrl, plant, None)
    near, nul = _mp_near(ol.A, 1.0, 1e-6)
    assert len(near) == 2 and nul == [1, 2]
    assert ol.verdict == "unstable" and "Jordan block of size 2" in ol.stability.reason
