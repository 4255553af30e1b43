"""Tests of workbench.model.poles: exact closed-loop poles of eq. 4.6 (DESIGN.md, "Closed-loop
poles"), including the Table 4.1 values (thesis p. 58)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from workbench import design
from workbench.analysis import closed_loop_poles, controllable_basis, minimal_poles, verdict
from workbench.base.errors import WorkbenchError
from workbench.base.spectra import DEFAULT_TOL, MARGINAL_TOL, sort_poles
from workbench.model import plants
from workbench.model.dualmodel import DualModel

TABLE41_NUM = [0.0, 0.0014, 0.0054]
TABLE41_DEN = [1.0, -1.94, 0.9527]
TABLE41 = plants.dtf(TABLE41_NUM, TABLE41_DEN)
FIRST = plants.tf([1.0], [1.0, 1.0], Ts=0.3)


def table41_loop(M, n=20, P=20, **kw):
    m = DualModel.exact(TABLE41, n)
    ctrl = design.unconstrained(m, P, M, **kw)
    return m, ctrl, closed_loop_poles(m, ctrl.K)


def multiset_close(a, b, atol):
    """Every entry of a has its own entry of b within atol (greedy nearest matching)."""
    a = list(np.asarray(a, dtype=complex))
    b = list(np.asarray(b, dtype=complex))
    if len(a) != len(b):
        return False
    for z in sorted(a, key=lambda z: -abs(z)):
        k = int(np.argmin([abs(z - w) for w in b]))
        if abs(z - b[k]) > atol:
            return False
        b.pop(k)
    return True


def minimal_closed_loop_poles(model, K):
    """Independent reference: the loop on a minimal realisation of the Table 4.1 plant.

    With the exact dual model X(k) = O x(k), O = [C; C A; ..; C A^n] for the minimal
    realisation (A, B, C) of the du -> y plant B(q^-1) q^-1 / (A(q^-1) Delta) (theta = O B
    are its step coefficients). du = -K X = -K O x, so the controllable closed-loop poles
    are eig(A - B K O), a 3 x 3 eigenproblem with no nilpotent block.
    """
    num_z = [0.0014, 0.0054, 0.0]  # z^3 (0.0014 q^-1 + 0.0054 q^-2)
    den_z = np.convolve(TABLE41_DEN, [1.0, -1.0])
    A, B, C, _ = scipy.signal.tf2ss(num_z, den_z)
    O = np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(model.n[0] + 1)])
    np.testing.assert_allclose(O @ B[:, 0], model.theta[:, 0], rtol=1e-9, atol=1e-12)
    return np.linalg.eigvals(A - B @ K @ O)


# --------------------------------------------------------------------------- small loops


@pytest.mark.parametrize(
    "model, P, M, lam",
    [
        (DualModel.from_plant(FIRST, 3, slow="dmc"), 4, 1, 0.0),
        (DualModel.from_plant(FIRST, 3, slow="dmc"), 4, 2, 0.1),
        (DualModel.from_plant(FIRST, 2, slow="dmc"), 3, 3, 0.0),
        (DualModel.exact(FIRST, 2), 3, 1, 0.0),
        (DualModel.exact(plants.tf([1.0], [2.0, 3.0, 1.0], Ts=0.5), 3), 4, 2, 0.0),
        (DualModel.integrating(FIRST.step(10), 4), 5, 2, 0.2),
    ],
    ids=["dmc-n3-M1", "dmc-n3-M2", "dmc-n2-M3", "exact-first", "exact-second", "integrating"],
)
def test_exact_poles_equal_eigvals_for_small_well_conditioned_loops(model, P, M, lam):
    """Without large nilpotent blocks numpy's eigvals of Phi - theta K is accurate."""
    ctrl = design.unconstrained(model, P, M, lam)
    res = closed_loop_poles(model, ctrl.K)
    assert res.exact.size == model.nx
    naive = np.linalg.eigvals(model.Phi - model.theta @ ctrl.K)
    assert multiset_close(res.exact, naive, atol=1e-6)
    # ``naive`` is eigvals of the channel-balanced loop (a diagonal similarity)
    assert multiset_close(res.naive, np.linalg.eigvals(res.matrix), atol=1e-12)
    assert multiset_close(res.naive, naive, atol=1e-6)
    assert res.spectral_radius == pytest.approx(np.max(np.abs(naive)), abs=1e-6)
    assert res.controllable.size == res.controllable_dim
    assert res.controllable.size + res.uncontrollable.size == model.nx


def test_zero_gain_gives_open_loop_poles():
    m = DualModel.exact(TABLE41, 6)
    res = closed_loop_poles(m, np.zeros((1, m.nx)))
    assert multiset_close(res.exact, m.open_loop_poles(), atol=1e-8)
    assert res.verdict == "marginal"  # the integrator of Delta at z = 1


# --------------------------------------------------------------------------- Table 4.1


def test_table41_M1_dominant_pole():
    """Table 4.1, M = 1: 0.928 + 0.0973 j (4 significant digits)."""
    _, ctrl, res = table41_loop(1)
    z = res.dominant
    assert round(z.real, 3) == 0.928 and round(z.imag, 4) == 0.0973
    assert res.verdict == "stable"
    assert multiset_close(res.exact[:2], [z, z.conjugate()], atol=1e-12)


def test_table41_M2_dominant_pole():
    """Table 4.1, M = 2: 0.8008."""
    _, _, res = table41_loop(2)
    assert res.dominant.imag == 0.0
    assert round(res.dominant.real, 4) == 0.8008


@pytest.mark.parametrize("M", [1, 2, 3, 4])
def test_table41_exact_poles_match_minimal_realisation(M):
    """The Krylov/Kalman poles agree with an independent 3-state minimal loop."""
    m, ctrl, res = table41_loop(M)
    ref = minimal_closed_loop_poles(m, ctrl.K)
    big_ref = ref[np.abs(ref) > 1e-5]
    big = res.exact[np.abs(res.exact) > 1e-5]
    assert multiset_close(big, big_ref, atol=1e-8)
    assert res.controllable_dim == 3


def test_table41_M3_naive_poles_are_spurious():
    """M = 3: eigvals shows poles of modulus > 0.1 that are exactly 0 (nilpotent block)."""
    _, _, res = table41_loop(3)
    others = res.exact[1:]
    assert np.all(np.abs(others) < 1e-5)
    assert abs(res.dominant) > 1e-3
    naive = np.sort(np.abs(res.naive))[::-1]
    assert naive[1] > 0.1  # a second "pole" that does not exist
    assert res.spectral_radius_naive > 0.1 > res.spectral_radius


@pytest.mark.parametrize("M", [1, 2, 3])
def test_exact_poles_do_not_depend_on_n(M):
    """n >= P: a longer step-response part changes no closed-loop pole."""
    ref = None
    for n in (20, 25, 30, 40):
        _, _, res = table41_loop(M, n=n)
        big = res.exact[np.abs(res.exact) > 1e-5]
        if ref is None:
            ref = big
            assert big.size >= 1
        else:
            assert multiset_close(big, ref, atol=1e-8)
        assert res.exact.size == n + 1


@pytest.mark.parametrize("tol", [1e-8, 1e-9, 1e-10, 1e-11, 1e-12])
def test_table41_controllable_dim_is_plant_order_plus_integrator(tol):
    m, ctrl, _ = table41_loop(2)
    res = closed_loop_poles(m, ctrl.K, tol=tol)
    assert res.controllable_dim == 3
    assert res.tol == tol
    Q = controllable_basis(m.Phi, m.theta, tol)
    np.testing.assert_allclose(Q.T @ Q, np.eye(3), atol=1e-12)


def test_table41_M20_pinv_and_exact():
    """M = P = 20: pinv (rank 19) gives -0.2593; the exact inverse cancels the NMP zero.

    The exact deadbeat inverse places a pole at the plant zero -0.0054/0.0014 = -3.857
    (outside the unit circle): unstable.
    """
    _, ctrl, res = table41_loop(20, solve="pinv")
    assert ctrl.rank == 19
    assert round(res.dominant.real, 4) == -0.2593 and res.dominant.imag == 0.0
    assert res.verdict == "stable"
    _, ctrl_x, res_x = table41_loop(20, solve="exact")
    assert ctrl_x.rank == 20
    assert res_x.dominant.real == pytest.approx(-0.0054 / 0.0014, rel=1e-3)
    assert res_x.verdict == "unstable"
    assert res_x.spectral_radius > 3.8


def test_minimal_poles_returns_basis():
    m = DualModel.exact(TABLE41, 10)
    p, Q = minimal_poles(m.Phi, m.theta)
    assert Q.shape == (11, 3)
    expected = np.concatenate([np.roots(TABLE41_DEN), [1.0]])
    assert multiset_close(p, expected, atol=1e-8)
    p0, Q0 = minimal_poles(m.Phi, np.zeros((11, 1)))
    assert p0.size == 0 and Q0.shape == (11, 0)


def test_controllable_basis_accepts_row_vector_and_rejects_bad_tol():
    m = DualModel.exact(TABLE41, 10)
    Q = controllable_basis(m.Phi, m.theta[:, 0])
    assert Q.shape[1] == 3
    with pytest.raises(WorkbenchError, match="tol"):
        controllable_basis(m.Phi, m.theta, tol=0.0)


# --------------------------------------------------------------------------- verdict, sorting


@pytest.mark.parametrize(
    "rho, tol, expected",
    [
        (0.0, MARGINAL_TOL, "stable"),
        (0.999, MARGINAL_TOL, "stable"),
        (1.0 - 1e-7, MARGINAL_TOL, "stable"),
        (1.0 - 1e-9, MARGINAL_TOL, "marginal"),
        (1.0, MARGINAL_TOL, "marginal"),
        (1.0 + 1e-9, MARGINAL_TOL, "marginal"),
        (1.0 + 1e-7, MARGINAL_TOL, "unstable"),
        (3.857, MARGINAL_TOL, "unstable"),
        (0.9995, 1e-3, "marginal"),
        (1.0005, 1e-3, "marginal"),
        (0.998, 1e-3, "stable"),
        (1.002, 1e-3, "unstable"),
    ],
)
def test_verdict_bands(rho, tol, expected):
    assert verdict(rho, tol) == expected


def test_pole_result_verdict_uses_its_marginal_tol():
    m, ctrl, _ = table41_loop(1)
    rho = closed_loop_poles(m, ctrl.K).spectral_radius
    wide = closed_loop_poles(m, ctrl.K, marginal_tol=1.0 - rho + 1e-6)
    assert wide.verdict == "marginal"
    assert wide.marginal_tol == pytest.approx(1.0 - rho + 1e-6)
    assert closed_loop_poles(m, ctrl.K).marginal_tol == MARGINAL_TOL
    assert closed_loop_poles(m, ctrl.K).tol == DEFAULT_TOL


def test_sort_poles_by_decreasing_modulus_and_dominant():
    p = sort_poles([0.1, -0.5, 0.3 + 0.4j, 0.3 - 0.4j, 0.0])
    np.testing.assert_allclose(np.abs(p), [0.5, 0.5, 0.5, 0.1, 0.0])
    _, _, res = table41_loop(1)
    assert res.dominant.imag > 0  # of a conjugate pair, the upper one
    assert np.all(np.diff(np.abs(res.exact)) <= 1e-12)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize("shape", [(1, 20), (2, 21), (21, 1), (1, 22)])
def test_wrong_K_shape(shape):
    m = DualModel.exact(TABLE41, 20)
    with pytest.raises(WorkbenchError, match=r"^K\b"):
        closed_loop_poles(m, np.zeros(shape))


def test_flat_K_of_right_length_is_one_row():
    m, ctrl, res = table41_loop(2)
    flat = closed_loop_poles(m, ctrl.K[0])
    np.testing.assert_allclose(flat.exact, res.exact)


def test_mimo_wood_berry_poles_consistent():
    """2x2 loop: the well-separated naive poles (|z| > 0.5) are all exact poles too."""
    W = plants.mimo(
        [
            [plants.tf([12.8], [16.7, 1], 1.0), plants.tf([-18.9], [21.0, 1], 3.0)],
            [plants.tf([6.6], [10.9, 1], 7.0), plants.tf([-19.4], [14.4, 1], 3.0)],
        ],
        Ts=2.5,
    )
    m = DualModel.exact(W, 20, delay="auto")
    ctrl = design.unconstrained(m, 20, 2)
    res = closed_loop_poles(m, ctrl.K)
    assert res.exact.size == m.nx
    big = res.naive[np.abs(res.naive) > 0.5]
    assert big.size >= 1
    for z in big:
        assert np.min(np.abs(res.exact - z)) < 1e-6
    assert res.spectral_radius < 1.0


# ------------------------------------------------------- kernels = the library calls they replace
@pytest.mark.parametrize("kind", ["random", "triangular", "companion", "nilpotent", "integer"])
def test_eig_condition_uses_exactly_scipy_eig(kind):
    """The direct dgeev call of eig_condition returns scipy.linalg.eig(F, left, right) bit for
    bit (same workspace; conjugate pairs unpacked the same way); a list input still works."""
    import scipy.linalg

    from workbench.base.spectra import _eig_left_right, eig_condition

    rng = np.random.default_rng(len(kind))
    for n in (1, 2, 5, 12):
        F = rng.normal(size=(n, n))
        if kind == "triangular":
            F = np.triu(F)
        elif kind in ("companion", "nilpotent"):
            F = np.diag(np.ones(n - 1), 1)
            F[-1] = rng.normal(size=n) if kind == "companion" else 0.0
        elif kind == "integer":
            F = np.round(3 * F)
        want = scipy.linalg.eig(F, left=True, right=True)
        got = _eig_left_right(F)
        for a, b in zip(want, got, strict=True):
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    w, kappa = eig_condition(F.tolist())
    assert w.shape == kappa.shape == (12,)


def test_sort_poles_rows_sorts_each_row_as_one_call():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(6, 7)) + 1j * rng.normal(size=(6, 7))
    P[2] = [1, -1, 1j, -1j, 0, 1, 0.5]  # ties in modulus
    got = sort_poles(P, rows=True)
    for row, want in zip(got, P, strict=True):
        assert np.array_equal(row, sort_poles(want))
    assert np.array_equal(sort_poles(P), sort_poles(P.ravel()))  # default: flattened
