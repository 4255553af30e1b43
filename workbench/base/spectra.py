"""Spectra: eigenvalue tolerances, classification against the unit circle, sorting,
verdicts, Krylov bases and the minimal (exact) pole sets of a realization.

Moved from :mod:`workbench.model.poles` (issue 15, step 0).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg

from workbench.base.errors import WorkbenchError
from workbench.base.roots import CLUSTER_MAX_RTOL, single_linkage
from workbench.base.tol import EPS, JORDAN_RTOL, MARGINAL_TOL, TIE_RTOL

__all__ = [
    "PoleResult",
    "KrylovBasis",
    "krylov_basis",
    "controllable_basis",
    "eigvals_geev",
    "minimal_poles",
    "verdict",
    "sort_poles",
    "dominant_pole",
    "multiset_minus",
    "DEFAULT_TOL",
    "MARGINAL_TOL",
    "JORDAN_RTOL",
    "CIRCLE_CLUSTER_RTOL",
    "CirclePole",
    "Stability",
    "classify",
    "eig_condition",
    "refine_eigenvalues",
    "EIG_CLUSTER_FACTOR",
    "EIG_CLUSTER_MAX",
]


DEFAULT_TOL = 1e-10
"""Default relative Krylov tolerance (times ``||A||_2``)."""

CIRCLE_CLUSTER_RTOL = 1e-6
"""Computed poles within this distance of each other and of ``|z| = 1`` form one
candidate multiple pole (a defective double pole is scattered by
``~sqrt(eps ||A||)``); a candidate is accepted only by the rank test
(:data:`JORDAN_RTOL`)."""

EIG_CLUSTER_FACTOR = 100.0
"""A cluster of ``m`` computed eigenvalues of ``A`` is one ``m``-fold eigenvalue at its
mean when its spread (largest distance from the mean) is at most
``EIG_CLUSTER_FACTOR * (eps ||A||_2)^(1/m) * max(1, |z|)`` -- the scatter rounding gives
a Jordan block of size ``m`` -- and ``nullity((A - z I)^m) >= m`` (:data:`JORDAN_RTOL`)."""

EIG_CLUSTER_MAX = 8
"""Largest group of computed eigenvalues :func:`refine_eigenvalues` tests as one multiple
eigenvalue (the ``eps^(1/8)`` of :data:`workbench.base.roots.CLUSTER_MAX_RTOL`: an 8-fold
root).  A larger single-linkage group is chaining, not a rounding cluster -- the
``N``-fold scatter ring of a nilpotent block of size ``N >~ 600`` has neighbours closer
than ``CLUSTER_MAX_RTOL`` -- and ``(A - z I)^m`` for such ``m`` is neither cheap
(``m`` products and SVDs of size ``N``) nor representable (``||A - z I||^m`` overflows):
its members are refined one by one (the structural-value test)."""

_NAMES = {1: "simple", 2: "double", 3: "triple", 4: "quadruple"}


@dataclass(frozen=True)
class CirclePole:
    """A pole on the unit circle with its multiplicities (a cluster taken at its mean).

    Attributes
    ----------
    z : complex
    algebraic : int
        Number of poles in the cluster.
    geometric : int or None
        ``nx - rank(A - z I)`` (``None``: no matrix, or ``algebraic == 1``).
    jordan : int or None
        Size of the largest Jordan block: smallest ``k`` with
        ``nullity((A - z I)^k) = algebraic``.
    """

    z: complex
    algebraic: int
    geometric: int | None = None
    jordan: int | None = None

    @property
    def defective(self) -> bool:
        """``True`` when the pole has a Jordan block larger than 1 (unbounded modes ``k z^k``)."""
        return self.jordan is not None and self.jordan > 1

    def describe(self) -> str:
        """E.g. ``simple pole at z = 1`` or ``defective double pole at z = 1, Jordan block of
        size 2``."""
        name = _NAMES.get(self.algebraic, f"{self.algebraic}-fold")
        where = f"z = {_fmt(self.z)}"
        if self.algebraic == 1:
            return f"simple pole at {where}"
        if self.jordan is None:
            return f"{name} pole at {where} (Jordan structure not decided: no matrix)"
        if self.defective:
            return f"defective {name} pole at {where}, Jordan block of size {self.jordan}"
        return f"semisimple {name} pole at {where} ({self.geometric} independent eigenvectors)"

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return {"z": self.z, "algebraic": self.algebraic, "geometric": self.geometric,
                "jordan": self.jordan, "defective": self.defective, "text": self.describe()}


@dataclass(frozen=True)
class Stability:
    """Verdict of a pole set with its reason (issue 12, item 1).

    ``stable``: every pole strictly inside (``rho < 1 - marginal_tol``);
    ``marginal``: no pole outside the band and every pole on the circle simple (or
    semisimple); ``unstable``: a pole outside the band, or a defective pole on the
    circle (a Jordan block: modes grow like ``k``).
    """

    verdict: str
    reason: str
    spectral_radius: float
    circle: tuple[CirclePole, ...]
    marginal_tol: float
    jordan_rtol: float

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return {"verdict": self.verdict, "reason": self.reason,
                "spectral_radius": self.spectral_radius,
                "circle": [c.to_dict() for c in self.circle],
                "marginal_tol": self.marginal_tol, "jordan_rtol": self.jordan_rtol}


def _fmt(z: complex) -> str:
    z = complex(z)
    if z.imag == 0:
        return f"{z.real:.10g}"
    return f"{z.real:.10g}{z.imag:+.10g}j"


def _nullities(A: np.ndarray, z0: complex, kmax: int, rtol: float) -> list[int]:
    """``nx - rank((A - z0 I)^k)`` for ``k = 1..kmax`` (relative singular-value test)."""
    N = A.shape[0]
    B = A.astype(complex) - z0 * np.eye(N)
    nb = max(1.0, float(np.linalg.norm(B, 2)))
    P = np.eye(N, dtype=complex)
    out = []
    for k in range(1, kmax + 1):
        P = P @ B
        sv = np.linalg.svd(P, compute_uv=False)
        out.append(int(np.sum(sv <= rtol * nb**k)))
    return out


def _circle_clusters(p: np.ndarray, band: float) -> list[list[int]]:
    """Indices of poles near the circle, grouped by single linkage at CIRCLE_CLUSTER_RTOL."""
    idx = [i for i in range(p.size) if abs(abs(p[i]) - 1.0) <= band]
    groups: list[list[int]] = []
    for i in idx:
        hit = [g for g in groups if any(abs(p[i] - p[j]) <= CIRCLE_CLUSTER_RTOL for j in g)]
        merged = [i] + [j for g in hit for j in g]
        groups = [g for g in groups if g not in hit] + [merged]
    return groups


def classify(
    poles,
    A: np.ndarray | None = None,
    *,
    marginal_tol: float = MARGINAL_TOL,
    jordan_rtol: float = JORDAN_RTOL,
) -> Stability:
    """Stability verdict of ``poles`` (the eigenvalues of ``A``) with simple vs defective.

    Poles within :data:`CIRCLE_CLUSTER_RTOL` of each other near ``|z| = 1`` are one
    candidate pole at their mean ``z0`` with algebraic multiplicity ``m``; with the
    matrix ``A`` the nullities of ``(A - z0 I)^k`` (:data:`JORDAN_RTOL`) decide it:
    ``nullity((A - z0 I)^m) < m`` means the cluster is not an ``m``-fold eigenvalue
    (its members are judged one by one), else the geometric multiplicity is
    ``nullity(A - z0 I)`` and the largest Jordan block the smallest ``k`` with
    ``nullity((A - z0 I)^k) = m``.  Without ``A`` a multiple pole on the circle is
    judged ``marginal`` and its reason says that the Jordan structure was not
    decided (no matrix).

    Parameters
    ----------
    poles : array_like of complex
    A : ndarray, optional
        The matrix whose eigenvalues the poles are (for the Jordan test).
    marginal_tol : float
        Half-width of the band around ``|z| = 1`` called marginal.
    jordan_rtol : float
        Relative rank tolerance (:data:`JORDAN_RTOL`).
    """
    p = np.asarray(poles, dtype=complex).ravel()
    if not (marginal_tol >= 0 and jordan_rtol > 0):
        raise WorkbenchError(f"marginal_tol, jordan_rtol: expected >= 0 and > 0, got "
                             f"{marginal_tol!r}, {jordan_rtol!r}")
    if A is not None:
        A = np.asarray(A)
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] != p.size:
            raise WorkbenchError(f"A: expected a square matrix of size {p.size}, got shape "
                                 f"{A.shape}")
    circle: list[CirclePole] = []
    values = p.copy()
    band = max(marginal_tol, CIRCLE_CLUSTER_RTOL)
    for g in _circle_clusters(p, band):
        z0 = complex(np.mean(p[g]))
        if abs(z0.imag) <= 4 * np.finfo(float).eps:
            z0 = complex(z0.real)
        m = len(g)
        if abs(abs(z0) - 1.0) > marginal_tol:
            continue
        if m == 1:
            circle.append(CirclePole(z0, 1))
            continue
        if A is None:
            values[g] = z0
            circle.append(CirclePole(z0, m))
            continue
        nul = _nullities(A, z0, m, jordan_rtol)
        if nul[-1] < m:  # not an m-fold eigenvalue at z0: the members stand alone
            for i in g:
                if abs(abs(p[i]) - 1.0) <= marginal_tol:
                    circle.append(CirclePole(complex(p[i]), 1))
            continue
        values[g] = z0
        jordan = next(k + 1 for k, v in enumerate(nul) if v >= m)
        circle.append(CirclePole(z0, m, geometric=nul[0], jordan=jordan))
    rho = float(np.max(np.abs(values))) if values.size else 0.0
    tol_txt = f"marginal_tol {marginal_tol:g}"
    if rho < 1.0 - marginal_tol:
        return Stability("stable", f"every pole inside the unit circle (rho = {rho:.10g}; "
                         f"{tol_txt})", rho, (), marginal_tol, jordan_rtol)
    if rho > 1.0 + marginal_tol:
        top = values[int(np.argmax(np.abs(values)))]
        return Stability("unstable", f"pole {_fmt(top)} outside the unit circle (|z| = "
                         f"{abs(top):.10g} > 1 + {marginal_tol:g})", rho, tuple(circle),
                         marginal_tol, jordan_rtol)
    bad = [c for c in circle if c.defective]
    if bad:
        return Stability("unstable", "; ".join(c.describe() for c in bad)
                         + f"; rank test rtol {jordan_rtol:g}", rho, tuple(circle),
                         marginal_tol, jordan_rtol)
    text = "; ".join(c.describe() for c in circle)
    return Stability("marginal", f"{text}; {tol_txt}"
                     + (f", rank test rtol {jordan_rtol:g}" if A is not None else ""),
                     rho, tuple(circle), marginal_tol, jordan_rtol)


def refine_eigenvalues(w, A: np.ndarray, structural=()) -> np.ndarray:
    """Computed eigenvalues ``w`` of ``A`` with rounding clusters and structural values exact.

    * A group of eigenvalues within :data:`workbench.base.roots.CLUSTER_MAX_RTOL` of each
      other (single linkage) is replaced by its mean when it passes the
      :data:`EIG_CLUSTER_FACTOR` spread test and the rank test (the mean of a
      cluster is accurate where its members are not).
    * A simple eigenvalue within ``N kappa eps ||A||_2`` (its first-order error bound
      times the size) of a ``structural`` value ``c`` (a pole known to be there: the
      plant's ``e^(p Ts)``, the ``1`` of an integrator) with
      ``nullity(A - c I) >= 1`` is replaced by ``c``; a merged cluster likewise
      within its spread.

    Returns the refined eigenvalues, by decreasing modulus.
    """

    A = np.asarray(A)
    w = np.asarray(w, dtype=complex).ravel().copy()
    N = w.size
    if N == 0:
        return w
    nA = float(np.linalg.norm(A, 2))
    _, kappa = eig_condition(A) if A.shape[0] == N else (None, np.full(N, np.inf))
    struct = np.asarray(structural, dtype=complex).ravel()
    memo: dict[tuple[complex, int], list[int]] = {}

    def nullities(z: complex, k: int) -> list[int]:
        # one rank test per distinct (value, power): the structural values repeat (every
        # zero of the shift blocks is tested at the same c), an O(N^3) SVD each
        key = (complex(z), int(k))
        if key not in memo:
            memo[key] = _nullities(A, z, k, JORDAN_RTOL)
        return memo[key]

    groups = []
    for g in map(list, single_linkage(w, CLUSTER_MAX_RTOL)):
        groups += [g] if len(g) <= EIG_CLUSTER_MAX else [[i] for i in g]
    for g in groups:
        z0 = complex(np.mean(w[g]))
        m = len(g)
        if m > 1:
            spread = float(np.max(np.abs(w[g] - z0)))
            if spread > EIG_CLUSTER_FACTOR * (EPS * nA) ** (1.0 / m) * max(1.0, abs(z0)):
                continue
            if nullities(z0, m)[-1] < m:
                continue
            radius = max(spread, N * EPS * nA)
        else:
            radius = N * float(kappa[g[0]]) * EPS * nA
        if abs(z0.imag) <= 4 * EPS * max(1.0, abs(z0.real)):
            z0 = complex(z0.real)
        if struct.size:
            k = int(np.argmin(np.abs(struct - z0)))
            c = complex(struct[k])
            if abs(c - z0) <= radius and nullities(c, 1)[0] >= 1:
                z0 = c
        w[g] = z0
    return sort_poles(w)


def sort_poles(p: np.ndarray, *, rows: bool = False) -> np.ndarray:
    """Poles by decreasing modulus, then by decreasing real part, then imaginary part.

    ``p`` is flattened first; with ``rows=True`` a 2-d ``p`` is sorted row by row
    instead (one stacked sort, each row as its own call would sort it).

    Examples
    --------
    >>> sort_poles([0.5, -0.9, 0.3j])
    array([-0.9+0.j ,  0.5+0.j ,  0. +0.3j])
    """
    p = np.asarray(p, dtype=complex)
    if not (rows and p.ndim == 2):
        p = p.ravel()
        return p[np.lexsort((-p.imag, -p.real, -np.round(np.abs(p), 12)))]
    order = np.lexsort((-p.imag, -p.real, -np.round(np.abs(p), 12)), axis=-1)
    return np.take_along_axis(p, order, axis=-1)


def verdict(rho: float, marginal_tol: float = MARGINAL_TOL) -> str:
    """``"stable"`` (rho < 1 - tol), ``"marginal"`` (|rho - 1| <= tol) or ``"unstable"``.

    Examples
    --------
    >>> verdict(0.99), verdict(1.0 + 1e-12), verdict(1.2)
    ('stable', 'marginal', 'unstable')
    """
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


def as_pair(A, B) -> tuple[np.ndarray, np.ndarray]:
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
    A, B = as_pair(A, B)
    if not (np.isfinite(threshold) and threshold > 0):
        raise WorkbenchError(f"threshold: expected a positive finite number, got {threshold!r}")
    nx = A.shape[0]
    Q = np.zeros((nx, 0))
    residuals: list[float] = []
    kept: list[bool] = []
    sizes: list[int] = []
    if B.shape[1] == 1:
        # one input: the same steps as the block loop below with blocks of one column
        # (``A @ q`` equals ``A @ q[:, None]``; Q stays C-contiguous as concatenated there),
        # without its per-block list and stacking overhead
        v = B[:, 0]
        k = 0
        sqrt = math.sqrt
        while True:
            w = v.copy()
            if k:
                w -= Q @ (Q.T @ w)
                w -= Q @ (Q.T @ w)
            nrm = sqrt(float(w.dot(w)))
            residuals.append(nrm)
            keep = nrm > threshold
            kept.append(keep)
            if not keep:
                break
            q = w / nrm
            sizes.append(1)
            Q = np.concatenate((Q, q[:, None]), axis=1)
            k += 1
            if k >= nx:
                break
            v = A @ q
        return KrylovBasis(Q=Q, residuals=np.array(residuals),
                           kept=np.array(kept, dtype=bool), threshold=float(threshold),
                           block_sizes=tuple(sizes))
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
            nrm = math.sqrt(float(w.dot(w)))  # numpy.linalg.norm(w), without its overhead
            residuals.append(nrm)
            keep = nrm > threshold and Q.shape[1] + len(new) < nx
            kept.append(keep)
            if keep:
                new.append(w / nrm)
        if not new:
            break
        sizes.append(len(new))
        Nb = np.array(new).T
        Q = np.concatenate((Q, Nb), axis=1)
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
    A, B = as_pair(A, B)
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(B, 2), np.finfo(float).tiny)
    return krylov_basis(A, B, tol * scale).Q


class _LazyNaive:
    """The ``naive`` field of :class:`PoleResult`: given (an array) or ``None``, then
    ``sort_poles(eigvals(matrix))`` on first read (most callers never read it)."""

    slot = "_naive"

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        v = obj.__dict__.get(self.slot)
        if v is None:
            M = obj.matrix
            v = sort_poles(np.linalg.eigvals(M)) if M is not None and M.size \
                else np.zeros(0, dtype=complex)
            obj.__dict__[self.slot] = v
        return v

    def __set__(self, obj, value) -> None:
        obj.__dict__[self.slot] = value


class _LazyBound:
    """The ``error_bound`` field of :class:`PoleResult`: a float, or a picklable zero-argument
    callable (a ``functools.partial``) evaluated on first read and then kept.  Forming the
    bound needs the eigenvector condition numbers of the controllable block, which most
    callers (spectral radii of gain and alpha grids) never read."""

    slot = "_error_bound"

    def __get__(self, obj, objtype=None):
        if obj is None:
            return 0.0   # the dataclass default
        v = obj.__dict__.get(self.slot, 0.0)
        if callable(v):
            v = float(v())
            obj.__dict__[self.slot] = v
        return v

    def __set__(self, obj, value) -> None:
        obj.__dict__[self.slot] = value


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
        ``numpy.linalg.eigvals`` of the full closed-loop matrix (:func:`closed_loop_poles`:
        of the channel-balanced one, so that units do not change it).  ``None`` at
        construction means "from ``matrix`` on first read" (computed once, then kept).
    controllable_dim : int
    tol : float
        Krylov tolerance used.
    marginal_tol : float
    matrix : ndarray or None
        The matrix the poles belong to (for the Jordan test of :attr:`stability`);
        :func:`closed_loop_poles` stores the channel-balanced loop (a diagonal
        similarity of ``Phi - theta K``, the same poles).
    error_bound : float
        Bound on the absolute error of every value in :attr:`exact` (first-order
        ``kappa * u * ||.||`` of the small controllable eigenproblem in the working
        precision ``u``, plus the error of the gain it was formed from; 0 for
        structural poles).  ``inf`` when it could not be bounded.  May be given as a
        zero-argument callable, evaluated on first read (:class:`_LazyBound`).
    precision : str
        ``"double"`` or ``"mpmath-<digits>"`` (extended precision, issue 12 item 3).

    Examples
    --------
    >>> from workbench.model.dualmodel import DualModel
    >>> from workbench.model.plants import dtf
    >>> from workbench.model.poles import closed_loop_poles
    >>> m = DualModel.from_plant(dtf([0.0, 0.5], [1.0, -0.5]), n=3, slow="exact")
    >>> pr = closed_loop_poles(m, [[0.0, 0.0, 0.0, 0.0]])   # K = 0: the open loop
    >>> pr.verdict, round(pr.spectral_radius, 12)           # the integrator of Delta at 1
    ('marginal', 1.0)
    """

    exact: np.ndarray
    controllable: np.ndarray
    uncontrollable: np.ndarray
    naive: np.ndarray
    controllable_dim: int
    tol: float
    marginal_tol: float = MARGINAL_TOL
    matrix: np.ndarray | None = field(default=None, repr=False)
    error_bound: float = 0.0
    precision: str = "double"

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
        return dominant_pole(self.exact)

    @property
    def dominant_naive(self) -> complex:
        """Naive pole of largest modulus."""
        return dominant_pole(self.naive)

    @cached_property
    def stability(self) -> Stability:
        """Verdict with its reason, simple vs defective poles on the circle (:func:`classify`)."""
        return classify(self.exact, self.matrix, marginal_tol=self.marginal_tol)

    @property
    def verdict(self) -> str:
        """Stability verdict of the exact poles (:attr:`stability`; a defective pole on the
        unit circle is ``unstable``)."""
        return self.stability.verdict


PoleResult.naive = _LazyNaive()  # type: ignore[assignment]  # after @dataclass: no default
PoleResult.error_bound = _LazyBound()  # type: ignore[assignment]  # after @dataclass


def dominant_pole(p: np.ndarray) -> complex:
    """The pole of largest modulus (of those tied with it within
    :data:`~workbench.base.tol.TIE_RTOL`, the one of largest imaginary part: the upper
    member of a complex pair); ``0`` for none."""
    p = sort_poles(p)
    if not p.size:
        return 0j
    top = p[np.isclose(np.abs(p), np.abs(p[0]), rtol=TIE_RTOL, atol=1e-14)]
    best = top[np.argmax(top.imag)]
    return complex(best)


def multiset_minus(full: np.ndarray, part: np.ndarray) -> np.ndarray:
    """Remove from ``full`` the entry nearest to each entry of ``part`` (greedy, largest
    ``|part|`` first; both flattened): the multiset difference of two pole sets, the one
    implementation of the library."""
    rest = list(np.asarray(full, dtype=complex).ravel())
    for p in sorted(np.asarray(part, dtype=complex).ravel(), key=lambda z: -abs(z)):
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



_I = np.array(1j, dtype="F")  # as scipy.linalg.eig forms w = wr + 1j wi


@functools.lru_cache(maxsize=1)
def _dgeev():
    """``(geev, geev_lwork)`` for float64, as ``scipy.linalg.eig`` looks them up."""
    return scipy.linalg.get_lapack_funcs(("geev", "geev_lwork"), (np.zeros((1, 1)),))


@functools.lru_cache(maxsize=64)
def _geev_lwork(n: int) -> int:
    """The workspace ``scipy.linalg.eig`` passes to ``dgeev`` for an ``n x n`` matrix."""
    return scipy.linalg.lapack._compute_lwork(_dgeev()[1], n, compute_vl=True,
                                              compute_vr=True)


def _complex_eigvecs(w: np.ndarray, vin: np.ndarray) -> np.ndarray:
    """Complex eigenvectors from ``dgeev``'s real storage of conjugate pairs (as
    ``scipy.linalg.eig``)."""
    v = np.array(vin, dtype=w.dtype)
    m = w.imag > 0
    m[:-1] |= w.imag[1:] < 0
    for i in np.flatnonzero(m):
        v.imag[:, i] = vin[:, i + 1]
        np.conj(v[:, i], v[:, i + 1])
    return v


def _eig_left_right(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``scipy.linalg.eig(F, left=True, right=True)``: the same ``dgeev`` call with the same
    workspace, without the per-call overhead (which dominates for the small controllable
    blocks); anything but a finite real square matrix, or a failed ``dgeev``, goes to
    ``scipy.linalg.eig`` itself."""
    if not (isinstance(F, np.ndarray) and F.dtype == np.float64 and F.ndim == 2
            and F.shape[0] == F.shape[1] and F.size and np.isfinite(F).all()):
        return scipy.linalg.eig(F, left=True, right=True)
    wr, wi, vl, vr, info = _dgeev()[0](
        F, compute_vl=True, compute_vr=True, lwork=_geev_lwork(F.shape[0]), overwrite_a=False)
    if info != 0:
        return scipy.linalg.eig(F, left=True, right=True)
    w = wr + _I * wi
    if not np.all(w.imag == 0.0):
        vl, vr = _complex_eigvecs(w, vl), _complex_eigvecs(w, vr)
    return w, vl, vr


def eigvals_geev(F: np.ndarray) -> np.ndarray:
    """The eigenvalues :func:`eig_condition` returns, without the eigenvectors: the same
    ``dgeev`` (same library, same workspace) with ``jobvl = jobvr = 'N'``, whose Hessenberg
    QR iteration on the eigenvalue window is the one the vector run performs.  Anything
    :func:`_eig_left_right` hands to ``scipy.linalg.eig`` goes to it here too."""
    if not (isinstance(F, np.ndarray) and F.dtype == np.float64 and F.ndim == 2
            and F.shape[0] == F.shape[1] and F.size and np.isfinite(F).all()):
        return scipy.linalg.eig(F, left=True, right=True)[0].astype(complex)
    wr, wi, _, _, info = _dgeev()[0](
        F, compute_vl=False, compute_vr=False, lwork=_geev_lwork(F.shape[0]), overwrite_a=False)
    if info != 0:
        return scipy.linalg.eig(F, left=True, right=True)[0].astype(complex)
    return (wr + _I * wi).astype(complex)


def eig_condition(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of ``F`` and their condition numbers ``1 / |y^H x|`` (unit ``x``, ``y``).

    A defective (or numerically defective) eigenvalue has ``y^H x = 0``: its
    condition number is ``inf``.

    Examples
    --------
    >>> import numpy as np
    >>> w, kappa = eig_condition(np.array([[0.5, 1.0], [0.0, 0.2]]))
    >>> w.real, kappa.round(3)
    (array([0.5, 0.2]), array([3.48, 3.48]))
    """
    w, vl, vr = _eig_left_right(F)
    s = np.abs(np.sum(np.conj(vl) * vr, axis=0)) / (
        np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0))
    with np.errstate(divide="ignore"):
        kappa = np.where(s > 0, 1.0 / np.maximum(s, np.finfo(float).tiny), np.inf)
    return w.astype(complex), kappa
