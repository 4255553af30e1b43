"""The vectorised pieces of the chapter-6 determinant sweeps against independent references."""

from __future__ import annotations

import numpy as np
import pytest

from studies.claims import ch6 as claims_ch6
from workbench.base.affine import _krylov_Q, affine_split
from workbench.base.spectra import krylov_basis


def test_rank_one_sweep_crossings_are_poles_on_the_circle():
    """Every crossing ``(s, w)``: ``A + s u v^T`` has the eigenvalue ``e^(jw)`` (the smallest
    singular value of ``A + s u v^T - e^(jw) I`` at rounding level relative to the norms)."""
    rng = np.random.default_rng(3)
    N = 9
    A = rng.normal(size=(N, N)) * 0.25
    u, v = rng.normal(size=N), rng.normal(size=N)
    cr = claims_ch6._sweep_crossings(A, u, v, points=513)
    assert len(cr) >= 2
    for s, w in cr:
        M = A + s * np.outer(u, v) - np.exp(1j * w) * np.eye(N)
        sig = np.linalg.svd(M, compute_uv=False)
        assert sig[-1] <= 1e-9 * sig[0]


def test_resolvent_gain_matches_scalar_solves():
    """``v^T (A - zI)^-1 u`` on the Hessenberg form vs one LAPACK solve per frequency: relative
    ``10 N eps cond_2(A - zI)``."""
    rng = np.random.default_rng(4)
    N = 17
    A = rng.normal(size=(N, N)) * 0.2
    u, v = rng.normal(size=N), rng.normal(size=N)
    res = claims_ch6._Resolvent(A)
    w = np.linspace(0.0, np.pi, 257)
    Z = claims_ch6._shifted(A, w)
    x = np.linalg.solve(Z, np.broadcast_to(u.astype(complex), (w.size, N))[..., None])[..., 0]
    ref = x @ v
    tol = 10 * N * np.finfo(float).eps * np.linalg.cond(Z) * np.linalg.norm(x, axis=1) \
        * np.linalg.norm(v)
    assert np.all(np.abs(res.gain(w, u, v) - ref) <= tol)


def test_resolvent_remembers_grid_solves_read_only():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(8, 8)) * 0.2
    res = claims_ch6._Resolvent(A)
    w = np.linspace(0.0, np.pi, 129)
    X = rng.normal(size=(8, 2))
    a = res.solve(w, X)
    assert res.solve(w, X.copy()) is a and not a.flags.writeable
    assert res.solve(w, X, transpose=True) is not a
    with pytest.raises(ValueError):
        a[0, 0, 0] = 0


def test_memoised_krylov_basis_is_the_basis_of_the_same_input():
    """Same bytes and memory order in, the very basis ``krylov_basis`` gives (also for the
    transposed views ``affine_split`` passes)."""
    rng = np.random.default_rng(6)
    A = rng.normal(size=(7, 7))
    B = rng.normal(size=(2, 7))
    for a, b in ((A, B.T), (A.T, B.T), (A, np.ascontiguousarray(B.T))):
        np.testing.assert_array_equal(_krylov_Q(a, b, 1e-10), krylov_basis(a, b, 1e-10).Q)
    exact = np.linalg.eigvals(A)
    T1, f1 = affine_split(A, exact, B.T[:, :1], B[1:], 1e-10)
    T2, f2 = affine_split(A, exact, B.T[:, :1], B[1:], 1e-10)
    np.testing.assert_array_equal(T1, T2)
    np.testing.assert_array_equal(f1, f2)


@pytest.mark.parametrize("printed", [False, True])
def test_norm_of_M_B_with_the_twin_factor_matches_svd(printed):
    """``||M B||`` / ``||B M||`` through ``B = [C, C]`` (half the columns) vs the SVD of the
    full product of an explicit inverse: relative ``10 N eps cond_2(A_c - zI)``."""
    case = claims_ch6._thesis_cases()[0]
    lp = claims_ch6._make_loop(case.model, 8, 1, 0.0, "dmc")
    B = lp.loop.B
    assert claims_ch6.rb._twin_half(B) is not None
    w = np.linspace(0.0, np.pi, 129)
    Z = claims_ch6._shifted(lp.A, w)
    M = np.linalg.inv(Z)
    ref = np.linalg.svd((B[None] @ M) if printed else (M @ B[None]), compute_uv=False)[..., 0]
    tol = 10 * lp.N * np.finfo(float).eps * np.linalg.cond(Z)
    got = claims_ch6._nMB(lp, B, printed)(w)
    assert np.all(np.abs(got - ref) <= tol * ref)


def test_remembered_sweep_is_the_sweep_of_the_same_input():
    """A repeated ``(A, u, v, points)`` gets the crossings of a fresh sweep on a resolvent
    (the uncached path), as a new list each time (a caller's edit does not reach the memo);
    a changed ``v`` is a different sweep."""
    rng = np.random.default_rng(5)
    N = 8
    A = rng.normal(size=(N, N)) * 0.25
    u, v = rng.normal(size=N), rng.normal(size=N)
    fresh = claims_ch6._sweep_crossings(claims_ch6._Resolvent(A), u, v, points=257)
    first = claims_ch6._sweep_crossings(A, u, v, points=257)
    first.append((0.0, 0.0))
    again = claims_ch6._sweep_crossings(A.copy(order="F"), u.copy(), v.copy(), points=257)
    assert again == fresh and again is not first
    other = claims_ch6._sweep_crossings(A, u, -v, points=257)
    assert [s for s, _ in other] == sorted(-s for s, _ in fresh)
