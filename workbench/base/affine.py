"""Affine matrix families A0 + k A1: the exact split and its eigen-analysis.

Moved from :mod:`workbench.analysis.loops` (issue 15, step 0).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.signal

from workbench.base.errors import WorkbenchError
from workbench.base.spectra import (
    DEFAULT_TOL,
    MARGINAL_TOL,
    Stability,
    classify,
    krylov_basis,
    multiset_minus,
    sort_poles,
)

__all__ = [
    "AffineLoop",
    "affine_split",
]


SPLIT_ZERO = 0.0
"""A column of ``U`` (row of ``V``) with 2-norm ``<= SPLIT_ZERO`` is dropped before the split.

The Kalman split depends only on ``span(U)`` and the row span of ``V``, so
:func:`affine_split` scales every non-zero column of ``U`` and row of ``V`` to unit
2-norm before the Krylov steps: the deflation threshold ``tol * max(||A||_2, ||U||_2,
||V||_2)`` is then relative to ``A`` alone and the split does not change when the plant
gain (hence ``theta`` ~ gain, ``K`` ~ 1 / gain) is written in other units (issue 19).
Only exact zeros are dropped (a zero column spans nothing)."""


def _unit_columns(M: np.ndarray) -> np.ndarray:
    """``M`` with its non-zero columns scaled to unit 2-norm and its zero columns dropped."""
    nrm = np.linalg.norm(M, axis=0)
    keep = nrm > SPLIT_ZERO
    return M[:, keep] / nrm[keep]


_NORM_SLACK = 1e-8
"""Relative slack of the bound ``||X||_2 <= sqrt(k)`` for ``k`` unit columns (or rows)
that :func:`_unit_norm` relies on: rounding moves a computed 2-norm by a few ``eps``."""


def _unit_norm(X: np.ndarray, k: int, floor: float) -> float:
    """``||X||_2`` of ``k`` unit-normalised columns (or rows), or ``0`` when it cannot
    exceed ``floor``: ``||X||_2 <= ||X||_F = sqrt(k)``, so the ``max`` in
    :func:`affine_split` is ``floor`` whenever ``sqrt(k) (1 + slack) < floor`` (the same
    scale, no SVD)."""
    if np.sqrt(k) * (1.0 + _NORM_SLACK) < floor:
        return 0.0
    return float(np.linalg.norm(X, 2))


def affine_split(A: np.ndarray, exact, U: np.ndarray, V: np.ndarray, tol: float = DEFAULT_TOL,
                 A_norm: float | None = None):
    """Kalman split of ``A + U X V`` (any ``X``): basis of the moving part and the fixed poles.

    ``T`` is an orthonormal basis of the part of ``A`` controllable from ``U``
    and observable from ``V`` (block Arnoldi on the unit-normalised columns of ``U`` and
    rows of ``V`` (:data:`SPLIT_ZERO`), directions kept above
    ``tol * max(||A||_2, ||U||_2, ||V||_2)``); every perturbation ``U X V``
    leaves the other Kalman blocks, hence the poles
    ``fixed = exact \\ eig(T^T A T)`` (nearest-first matching), unchanged.

    Parameters
    ----------
    A : ndarray, shape (N, N)
    exact : array_like of complex, length N
        The poles of ``A`` (exact, from structure).
    U : ndarray, shape (N, r)
    V : ndarray, shape (r', N)
    tol : float
        Relative Krylov tolerance.
    A_norm : float, optional
        ``||A||_2`` when the caller already has it (one loop, many families).

    Returns
    -------
    (T, fixed) : ndarray (N, m), ndarray of complex (N - m,)
    """
    if not (tol > 0):
        raise WorkbenchError(f"tol: expected a positive tolerance, got {tol!r}")
    A = np.asarray(A, dtype=float)
    N = A.shape[0]
    exact = np.asarray(exact, dtype=complex).ravel()
    if exact.size != N:
        raise WorkbenchError(f"exact: expected {N} poles, got {exact.size}")
    U = np.asarray(U, dtype=float).reshape(N, -1)
    V = np.asarray(V, dtype=float).reshape(-1, N)
    if U.shape[1] == 0 or V.shape[0] == 0 or not (np.any(U) and np.any(V)):
        return np.zeros((N, 0)), exact
    U, V = _unit_columns(U), _unit_columns(V.T).T  # only the spans matter: units drop out
    a_norm = float(np.linalg.norm(A, 2)) if A_norm is None else float(A_norm)
    scale = max(a_norm, _unit_norm(U, U.shape[1], a_norm), _unit_norm(V, V.shape[0], a_norm),
                np.finfo(float).tiny)
    Qc = _krylov_Q(A, U, tol * scale)
    if Qc.shape[1] == 0:
        return Qc, exact
    Ac = Qc.T @ A @ Qc
    Vc = V @ Qc
    if not np.any(Vc):
        return np.zeros((N, 0)), exact
    Qo = _krylov_Q(Ac.T, Vc.T, tol * scale)
    T = Qc @ Qo
    inside = np.linalg.eigvals(T.T @ A @ T) if T.shape[1] else np.zeros(0)
    return T, multiset_minus(exact, inside)


def _krylov_Q(A: np.ndarray, B: np.ndarray, tol: float) -> np.ndarray:
    """``krylov_basis(A, B, tol).Q``, memoised by value (the bytes of ``A`` and ``B`` and
    their memory order, rebuilt as they came): the probe directions of one loop often
    share ``U`` or ``V`` (a structured error with both signs, one input matrix with many
    ``E``), so the same block Arnoldi recurs; the same inputs give the same basis.
    Read-only."""
    return _krylov_Q_of((_frozen(A), _frozen(B), float(tol)))


def _frozen(X: np.ndarray) -> tuple:
    X = np.asarray(X, dtype=float)
    f = bool(X.flags.f_contiguous and not X.flags.c_contiguous)
    return X.shape, f, X.tobytes(order="F" if f else "C")


def _thawed(key: tuple) -> np.ndarray:
    shape, f, b = key
    return np.frombuffer(b, dtype=float).reshape(shape, order="F" if f else "C")


@functools.lru_cache(maxsize=256)
def _krylov_Q_of(key: tuple) -> np.ndarray:
    kA, kB, tol = key
    Q = krylov_basis(_thawed(kA), _thawed(kB), tol).Q
    Q.setflags(write=False)
    return Q


_DGEEV = scipy.linalg.lapack.dgeev


def eigvals_real(B: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``B`` as complex (LAPACK ``dgeev`` without vectors for a real ``B``,
    the routine ``numpy.linalg.eigvals`` calls, without its per-call checks)."""
    if B.dtype == np.float64:
        wr, wi, _, _, info = _DGEEV(B, compute_vl=0, compute_vr=0)
        if info == 0:
            return wr + 1j * wi
    return np.linalg.eigvals(B).astype(complex)


@dataclass(frozen=True, eq=False)
class AffineLoop:
    """A loop matrix affine in one scalar, ``A(g) = A0 + g A1``, with exact poles.

    ``poles(g)`` = ``fixed`` and ``eig(B0 + g B1)``: ``fixed`` are exact poles that no
    value of ``g`` moves, ``B0 = T^T A0 T`` and ``B1 = T^T A1 T`` the
    compressions on the moving part (module docstring, "Exact poles of eq. 6.1").
    ``B1 = U1 V1`` is kept factored (``U1 = T^T u``, ``V1 = v T``) for the root
    locus: with one input the loop transfer function of the gain is
    ``G(z) = V1 (zI - B0)^-1 U1`` and ``det(zI - A(g)) = 0  <=>  1 - g G(z) = 0``.

    Attributes
    ----------
    A0, A1 : ndarray, shape (N, N)
    fixed : ndarray of complex
    T : ndarray, shape (N, m)
    B0, B1 : ndarray, shape (m, m)
    U1 : ndarray, shape (m, r)
    V1 : ndarray, shape (r, m)
    route : str
        ``"eq6.1"`` (fixed poles exact from structure) or ``"plant"`` (the
        :func:`observer_loop` matrix; fixed poles from ``eigvals`` of the nominal loop).
    Ts : float or None
    tol, marginal_tol : float
    """

    A0: np.ndarray
    A1: np.ndarray
    fixed: np.ndarray
    T: np.ndarray
    B0: np.ndarray
    B1: np.ndarray
    U1: np.ndarray
    V1: np.ndarray
    route: str
    Ts: float | None = None
    tol: float = DEFAULT_TOL
    marginal_tol: float = MARGINAL_TOL

    @property
    def co_dim(self) -> int:
        """Dimension of the moving part."""
        return self.B0.shape[0]

    def matrix(self, g: float) -> np.ndarray:
        """Full loop matrix ``A0 + g A1``."""
        return self.A0 + float(g) * self.A1

    def moving(self, g: float) -> np.ndarray:
        """``eig(B0 + g B1)``, the poles that depend on ``g``."""
        if self.co_dim == 0:
            return np.zeros(0, dtype=complex)
        return eigvals_real(self.B0 + float(g) * self.B1)

    def poles(self, g: float) -> np.ndarray:
        """All ``N`` poles at ``g``, by decreasing modulus."""
        return sort_poles(np.concatenate([self.fixed, self.moving(g)]))

    def naive(self, g: float) -> np.ndarray:
        """``numpy.linalg.eigvals`` of the full matrix at ``g``."""
        return sort_poles(np.linalg.eigvals(self.matrix(g)))

    def spectral_radius(self, g: float) -> float:
        """``max |z|`` over :meth:`poles` (the maximum needs no sorting)."""
        p = np.concatenate([self.fixed, self.moving(g)])
        return float(np.max(np.abs(p))) if p.size else 0.0

    def spectral_radii(self, gs) -> np.ndarray:
        """:meth:`spectral_radius` at every ``g`` of ``gs`` (one batched ``eigvals``)."""
        g = np.asarray(gs, dtype=float).ravel()
        fixed = float(np.max(np.abs(self.fixed))) if self.fixed.size else 0.0
        if self.co_dim == 0:
            return np.full(g.size, fixed)
        B = self.B0[None] + g[:, None, None] * self.B1[None]
        moving = np.max(np.abs(np.linalg.eigvals(B)), axis=-1)
        return np.maximum(moving, fixed)

    def fixed_radius(self) -> float:
        """``max |z|`` over the fixed poles (0 if there are none)."""
        return float(np.max(np.abs(self.fixed))) if self.fixed.size else 0.0

    def verdict(self, g: float) -> str:
        """``stable`` / ``marginal`` / ``unstable`` at ``g`` (:meth:`stability`)."""
        return self.stability(g).verdict

    def stability(self, g: float) -> Stability:
        """Verdict with its reason at ``g``: simple vs defective poles on the unit circle
        (:func:`workbench.base.spectra.classify` on :meth:`poles` and :meth:`matrix`)."""
        return classify(self.poles(g), self.matrix(g), marginal_tol=self.marginal_tol)
