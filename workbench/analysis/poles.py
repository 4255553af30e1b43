"""Exact closed-loop poles of dual-model loops (DESIGN.md, "Closed-loop poles").

Dual models are non-minimal: ``Phi`` carries a nilpotent shift block of size up
to ``n + 1``, and a perturbation ``eps`` of a nilpotent Jordan block of size
``m`` moves its eigenvalues by ``eps^(1/m)``.  In double precision
``numpy.linalg.eigvals(Phi - theta K)`` therefore reports spurious poles of
modulus 0.1-0.3 where the exact ones are 0.

The exact poles are obtained by a Kalman decomposition, not by eigensolving the
full matrix:

1. an orthonormal basis ``Q_c`` of the controllable subspace of
   ``(Phi, theta)`` is built by block Arnoldi with re-orthogonalisation; a new
   direction is kept when its component orthogonal to the basis exceeds
   ``tol * ||Phi||_2`` (an explicit, reported tolerance).  This Krylov core,
   :func:`krylov_basis`, is the package's only one: the controllability
   staircase of sec. 2.5.2 (:mod:`workbench.analysis.controllability`) uses it too;
2. the controllable closed-loop poles are the eigenvalues of the small,
   well-conditioned ``Q_c^T (Phi - theta K) Q_c``;
3. state feedback cannot move uncontrollable modes, so the remaining poles are
   the open-loop eigenvalues of ``Phi`` -- known from its structure
   (:meth:`DualModel.open_loop_poles`, no eigensolve) -- less those of the
   controllable part ``Q_c^T Phi Q_c`` (matched nearest-first).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.dualmodel import DualModel
from workbench.errors import WorkbenchError

__all__ = [
    "PoleResult",
    "KrylovBasis",
    "krylov_basis",
    "controllable_basis",
    "closed_loop_poles",
    "minimal_poles",
    "verdict",
    "sort_poles",
    "DEFAULT_TOL",
    "MARGINAL_TOL",
]

DEFAULT_TOL = 1e-10
"""Default relative Krylov tolerance (times ``||A||_2``)."""

MARGINAL_TOL = 1e-8
"""Default half-width of the band around ``|z| = 1`` called marginal."""


def sort_poles(p: np.ndarray) -> np.ndarray:
    """Poles by decreasing modulus, then by decreasing real part, then imaginary part."""
    p = np.asarray(p, dtype=complex).ravel()
    order = np.lexsort((-p.imag, -p.real, -np.round(np.abs(p), 12)))
    return p[order]


def verdict(rho: float, marginal_tol: float = MARGINAL_TOL) -> str:
    """``"stable"`` (rho < 1 - tol), ``"marginal"`` (|rho - 1| <= tol) or ``"unstable"``."""
    if rho < 1.0 - marginal_tol:
        return "stable"
    if rho <= 1.0 + marginal_tol:
        return "marginal"
    return "unstable"


@dataclass(frozen=True)
class KrylovBasis:
    """Orthonormal Krylov basis of ``(A, B)`` with its deflation record.

    Attributes
    ----------
    Q : ndarray, shape (nx, nc)
        Orthonormal basis ``[q_1 .. q_nc]`` of ``span[B, A B, A^2 B, ..]``, in the
        order the block Arnoldi process found it.  Sign convention: every kept
        direction is its own normalised Gram-Schmidt residual, so ``q_1 = b/||b||``
        (single input) and the Arnoldi couplings ``q_(j+1)^T A q_j`` are positive.
    residuals : ndarray, shape (m,)
        Norm of every candidate direction after orthogonalisation, in the order it
        was tried (kept and rejected ones; for a single input the last entry is the
        first rejected residual unless the basis became complete).
    kept : ndarray of bool, shape (m,)
        Whether each candidate was kept (``residual > threshold``).
    threshold : float
        Absolute deflation threshold used.
    block_sizes : tuple of int
        Number of directions kept per Krylov block (MATLAB ``ctrbf``'s ``k``).
    """

    Q: np.ndarray
    residuals: np.ndarray
    kept: np.ndarray
    threshold: float
    block_sizes: tuple[int, ...]

    @property
    def dim(self) -> int:
        """Dimension ``nc`` of the Krylov (controllable) subspace."""
        return self.Q.shape[1]


def _as_pair(A, B) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``A`` (square, finite) and ``B`` (``nx`` rows; a flat vector is a column)."""
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise WorkbenchError(f"A: expected a non-empty square matrix, got shape {A.shape}")
    B = np.atleast_2d(np.asarray(B, dtype=float))
    if B.ndim != 2:
        raise WorkbenchError(f"B: expected a matrix with {A.shape[0]} rows, got shape {B.shape}")
    if B.shape[0] != A.shape[0]:
        B = B.T
    if B.shape[0] != A.shape[0]:
        raise WorkbenchError(f"B: expected {A.shape[0]} rows, got shape {B.T.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise WorkbenchError("A, B: entries must be finite")
    return A, B


def krylov_basis(A: np.ndarray, B: np.ndarray, threshold: float) -> KrylovBasis:
    """Block Arnoldi basis of the controllable subspace ``span[B, A B, ..]`` (the one core).

    Each candidate column (first the columns of ``B``, then ``A`` times the
    previous block's new directions) is orthogonalised twice by Gram-Schmidt
    against the basis so far and the block's earlier new directions; it is kept
    when its norm then exceeds ``threshold`` (absolute).  The process stops when
    a block adds no direction or the basis spans the whole space.  This is the
    Krylov core of :func:`controllable_basis` (closed-loop poles, eq. 4.6) and of
    :func:`workbench.analysis.controllability.staircase` (sec. 2.5.2).

    Parameters
    ----------
    A : ndarray, shape (nx, nx)
    B : ndarray, shape (nx, nu) (a flat ``(nx,)`` vector is one column)
    threshold : float
        Absolute deflation threshold, ``> 0``.

    Returns
    -------
    KrylovBasis
    """
    A, B = _as_pair(A, B)
    if not (np.isfinite(threshold) and threshold > 0):
        raise WorkbenchError(f"threshold: expected a positive finite number, got {threshold!r}")
    nx = A.shape[0]
    Q = np.zeros((nx, 0))
    residuals: list[float] = []
    kept: list[bool] = []
    sizes: list[int] = []
    block = B
    while Q.shape[1] < nx and block.shape[1] > 0:
        new: list[np.ndarray] = []
        for v in block.T:
            w = v.copy()
            for _ in range(2):
                if Q.shape[1]:
                    w -= Q @ (Q.T @ w)
                for q in new:
                    w -= q * (q @ w)
            nrm = float(np.linalg.norm(w))
            residuals.append(nrm)
            keep = nrm > threshold and Q.shape[1] + len(new) < nx
            kept.append(keep)
            if keep:
                new.append(w / nrm)
        if not new:
            break
        sizes.append(len(new))
        Nb = np.array(new).T
        Q = np.hstack([Q, Nb])
        block = A @ Nb
    return KrylovBasis(Q=Q, residuals=np.array(residuals), kept=np.array(kept, dtype=bool),
                       threshold=float(threshold), block_sizes=tuple(sizes))


def controllable_basis(A: np.ndarray, B: np.ndarray, tol: float = DEFAULT_TOL) -> np.ndarray:
    """Orthonormal basis of the controllable subspace of ``(A, B)`` (block Arnoldi).

    Parameters
    ----------
    A : ndarray, shape (nx, nx)
    B : ndarray, shape (nx, nu)
    tol : float
        A direction is kept when its norm after two Gram-Schmidt passes
        exceeds ``tol * max(||A||_2, ||B||_2)`` (see :func:`krylov_basis`).

    Returns
    -------
    ndarray, shape (nx, nc)
    """
    if not (tol > 0):
        raise WorkbenchError(f"tol: expected a positive tolerance, got {tol!r}")
    A, B = _as_pair(A, B)
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(B, 2), np.finfo(float).tiny)
    return krylov_basis(A, B, tol * scale).Q


@dataclass(frozen=True)
class PoleResult:
    """Closed-loop poles with their provenance.

    Attributes
    ----------
    exact : ndarray of complex
        All ``nx`` poles from the Kalman decomposition, by decreasing modulus.
    controllable : ndarray of complex
        The poles of the controllable part (the ones the controller sets).
    uncontrollable : ndarray of complex
        Structural open-loop poles the controller cannot move.
    naive : ndarray of complex
        ``numpy.linalg.eigvals`` of the full closed-loop matrix.
    controllable_dim : int
    tol : float
        Krylov tolerance used.
    marginal_tol : float
    """

    exact: np.ndarray
    controllable: np.ndarray
    uncontrollable: np.ndarray
    naive: np.ndarray
    controllable_dim: int
    tol: float
    marginal_tol: float = MARGINAL_TOL

    @property
    def spectral_radius(self) -> float:
        """``max |z|`` over the exact poles."""
        return float(np.max(np.abs(self.exact))) if self.exact.size else 0.0

    @property
    def spectral_radius_naive(self) -> float:
        """``max |z|`` over the naive ``eigvals`` poles."""
        return float(np.max(np.abs(self.naive))) if self.naive.size else 0.0

    @property
    def dominant(self) -> complex:
        """Exact pole of largest modulus (the one with non-negative imaginary part)."""
        return _dominant(self.exact)

    @property
    def dominant_naive(self) -> complex:
        """Naive pole of largest modulus."""
        return _dominant(self.naive)

    @property
    def verdict(self) -> str:
        """Stability verdict of the exact poles (see :func:`verdict`)."""
        return verdict(self.spectral_radius, self.marginal_tol)


def _dominant(p: np.ndarray) -> complex:
    p = sort_poles(p)
    if not p.size:
        return 0j
    top = p[np.isclose(np.abs(p), np.abs(p[0]), rtol=1e-9, atol=1e-14)]
    best = top[np.argmax(top.imag)]
    return complex(best)


def _multiset_minus(full: np.ndarray, part: np.ndarray) -> np.ndarray:
    """Remove from ``full`` the entry nearest to each entry of ``part`` (greedy)."""
    rest = list(np.asarray(full, dtype=complex))
    for p in sorted(np.asarray(part, dtype=complex), key=lambda z: -abs(z)):
        if not rest:
            break
        k = int(np.argmin([abs(p - q) for q in rest]))
        rest.pop(k)
    return np.array(rest, dtype=complex)


def minimal_poles(A: np.ndarray, B: np.ndarray, tol: float = DEFAULT_TOL):
    """Eigenvalues of the controllable part of ``(A, B)`` and its basis.

    Returns ``(poles, Q)`` with ``poles = eig(Q^T A Q)``.
    """
    Q = controllable_basis(A, B, tol)
    if Q.shape[1] == 0:
        return np.zeros(0, dtype=complex), Q
    return np.linalg.eigvals(Q.T @ A @ Q).astype(complex), Q


def closed_loop_poles(
    model: DualModel,
    K: np.ndarray,
    *,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> PoleResult:
    """Exact poles of the state-feedback loop ``Phi - theta K`` (eq. 4.6).

    Parameters
    ----------
    model : DualModel
    K : ndarray, shape (nu, nx)
        State-feedback gain, e.g. ``K_mpc``.
    tol : float
        Relative Krylov tolerance of :func:`controllable_basis`.
    marginal_tol : float
        Band around the unit circle called marginal.
    """
    K = np.atleast_2d(np.asarray(K, dtype=float))
    if K.shape != (model.nu, model.nx):
        raise WorkbenchError(f"K: expected shape {(model.nu, model.nx)}, got {K.shape}")
    Acl = model.Phi - model.theta @ K
    Q = controllable_basis(model.Phi, model.theta, tol)
    nc = Q.shape[1]
    if nc:
        ctrl = np.linalg.eigvals(Q.T @ Acl @ Q).astype(complex)
        open_c = np.linalg.eigvals(Q.T @ model.Phi @ Q).astype(complex)
    else:
        ctrl = open_c = np.zeros(0, dtype=complex)
    unctrl = _multiset_minus(model.open_loop_poles(), open_c)
    exact = sort_poles(np.concatenate([ctrl, unctrl]))
    return PoleResult(
        exact=exact,
        controllable=sort_poles(ctrl),
        uncontrollable=sort_poles(unctrl),
        naive=sort_poles(np.linalg.eigvals(Acl)),
        controllable_dim=nc,
        tol=tol,
        marginal_tol=marginal_tol,
    )
