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

import functools
import math

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.base.spectra import (
    DEFAULT_TOL,
    MARGINAL_TOL,
    PoleResult,
    controllable_basis,
    eig_condition,
    eigvals_geev,
    multiset_minus,
    sort_poles,
)
from workbench.base.tol import EPS
from workbench.model.dualmodel import DualModel

__all__ = [
    "channel_balance",
    "closed_loop_poles",
]


def _log_fit(n_nodes: int, edges: list[tuple[int, int, float]]) -> np.ndarray:
    """Least-squares ``x`` with ``x_p - x_q ~= w`` over ``edges`` (minimum norm; a new array,
    the solve memoised by value: many gains on one model fit the same edges)."""
    return _log_fit_of(n_nodes, tuple(edges)).copy()


@functools.lru_cache(maxsize=256)
def _log_fit_of(n_nodes: int, edges: tuple[tuple[int, int, float], ...]) -> np.ndarray:
    x = np.zeros(n_nodes)
    if not edges:
        return x
    G = np.zeros((len(edges), n_nodes))
    w = np.zeros(len(edges))
    for k, (p, q, v) in enumerate(edges):
        G[k, p], G[k, q], w[k] = 1.0, -1.0, v
    return np.linalg.lstsq(G, w, rcond=None)[0]


def channel_balance(model: DualModel, K: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Per-output state scale ``d`` (length ``nx``) and per-input scale ``e`` (length ``nu``).

    Writing output ``i`` in units ``c_i`` and input ``j`` in units ``c'_j`` multiplies the
    rows of output ``i``'s state block by ``c_i`` and column ``j`` of ``theta`` by
    ``1 / c'_j`` (``K_mpc`` the inverse way); the balanced system
    ``(D^-1 Phi D, D^-1 theta E, E^-1 K D)`` (``D = diag(d)``, ``E = diag(e)``) does not
    change (issue 19).  ``log d_i - log e_j`` is the least-squares fit of
    ``log ||theta_ij||_2`` over the channel blocks with ``theta_ij != 0`` (so every such
    block of the balanced ``theta`` has a norm near 1, exactly 1 for one input and one
    output); the shift left free on each connected set of channels is fitted to
    ``-log ||K_ji||`` over the gain blocks between sets (when ``K`` is given).  A model
    without output blocks (built by hand) gets ``d = 1``, ``e = 1``.  The scales are the
    exponentials of a linear least-squares fit (``numpy.linalg.lstsq``), covariant with
    the units up to rounding.
    """
    blocks = tuple(model.blocks)
    ny, nu, nx = len(blocks), model.nu, model.nx
    if not blocks or sum(b.stop - b.start for b in blocks) != nx:
        return np.ones(nx), np.ones(nu)
    th = np.asarray(model.theta, dtype=float)
    edges, parent = [], list(range(ny + nu))

    def root(p: int) -> int:
        while parent[p] != p:
            parent[p] = parent[parent[p]]
            p = parent[p]
        return p

    for i, b in enumerate(blocks):
        for j in range(nu):
            nrm = float(np.linalg.norm(th[b, j]))
            if nrm > 0 and np.isfinite(nrm):
                edges.append((i, ny + j, math.log(nrm)))
                parent[root(i)] = root(ny + j)
    x = _log_fit(ny + nu, edges)
    comps = sorted({root(p) for p in range(ny + nu)})
    if K is not None and len(comps) > 1:
        Km = np.atleast_2d(np.asarray(K, dtype=float))
        cid = {c: k for k, c in enumerate(comps)}
        cross = []
        for i, b in enumerate(blocks):
            for j in range(nu):
                ci, cj = cid[root(i)], cid[root(ny + j)]
                nrm = float(np.linalg.norm(Km[j, b]))
                if ci != cj and nrm > 0 and np.isfinite(nrm):
                    cross.append((ci, cj, -math.log(nrm) - (x[i] - x[ny + j])))
        g = _log_fit(len(comps), cross)
        x = x + np.array([g[cid[root(p)]] for p in range(ny + nu)])
    d = np.ones(nx)
    for i, b in enumerate(blocks):
        d[b] = math.exp(x[i])
    return d, np.exp(x[ny:])


def _open_loop_split(Phi_b: np.ndarray, theta_b: np.ndarray, tol: float, open_loop: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The part of :func:`closed_loop_poles` that ``K`` does not change: the controllable
    basis ``Q`` of the balanced ``(Phi_b, theta_b)``, the open-loop poles on it, the
    structural (uncontrollable) poles and ``||Q^T theta_b||_2``.  Memoised by value (the
    bytes of the arrays): many gains on one model (alpha grids, gain families) split the
    model once."""
    key = (Phi_b.shape, theta_b.shape, Phi_b.tobytes(), theta_b.tobytes(), float(tol),
           np.asarray(open_loop, dtype=complex).tobytes())
    return _open_loop_split_of(key)


@functools.lru_cache(maxsize=128)
def _open_loop_split_of(key: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    sA, sB, bA, bB, tol, bP = key
    Phi_b = np.frombuffer(bA, dtype=float).reshape(sA).copy()
    theta_b = np.frombuffer(bB, dtype=float).reshape(sB).copy()
    Q = controllable_basis(Phi_b, theta_b, tol)
    if Q.shape[1]:
        open_c = np.linalg.eigvals(Q.T @ Phi_b @ Q).astype(complex)
    else:
        open_c = np.zeros(0, dtype=complex)
    unctrl = multiset_minus(np.frombuffer(bP, dtype=complex), open_c)
    for a in (Q, open_c, unctrl):
        a.setflags(write=False)
    QtB = float(np.linalg.norm(Q.T @ theta_b, 2)) if Q.shape[1] else 0.0
    return Q, open_c, unctrl, QtB


def _error_bound(F: np.ndarray, QtB: float, dK_b: float) -> float:
    """:attr:`PoleResult.error_bound` of :func:`closed_loop_poles`: ``max kappa_i (eps ||F||_2
    + ||Q^T theta_b||_2 dK_b)``, ``kappa_i`` the eigenvalue condition numbers of the
    controllable block ``F``; ``inf`` when that is not a number (``inf * 0``)."""
    _, kappa = eig_condition(F)
    with np.errstate(over="ignore", invalid="ignore"):
        bound = float(np.max(kappa) * (EPS * np.linalg.norm(F, 2) + QtB * dK_b))
    return bound if bound >= 0 else float("inf")


def closed_loop_poles(
    model: DualModel,
    K: np.ndarray,
    *,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
    gain_error: float = 0.0,
) -> PoleResult:
    """Exact poles of the state-feedback loop ``Phi - theta K`` (eq. 4.6).

    The split is made on the channel-balanced system of :func:`channel_balance`
    (a diagonal similarity, so the same poles): the controllable dimension, the
    controllable poles and the Jordan test of :attr:`PoleResult.stability` (on
    ``matrix``, the balanced ``D^-1 (Phi - theta K) D``) do not depend on the units of
    any output or input (issue 19); the Krylov tolerance is relative,
    ``tol * max(||Phi_b||_2, ||theta_b||_2)``.

    Parameters
    ----------
    model : DualModel
    K : ndarray, shape (nu, nx)
        State-feedback gain, e.g. ``K_mpc``.
    tol : float
        Relative Krylov tolerance of :func:`controllable_basis`.
    marginal_tol : float
        Band around the unit circle called marginal.
    gain_error : float
        Bound on ``||K_computed - K_true||_2`` (e.g. ``cond * eps * ||K||`` of the
        least-squares solve that formed ``K``); enters :attr:`PoleResult.error_bound`
        as ``kappa_i ||Q^T theta_b||_2 ||E^-1||_2 ||D||_2 gain_error`` beside the rounding
        ``kappa_i eps ||Q^T A_b Q||_2`` of the small eigenproblem
        (``kappa_i`` its eigenvalue condition numbers, ``A_b`` the balanced loop).

    Examples
    --------
    >>> import workbench as wb
    >>> m = wb.DualModel.from_plant(wb.tf([1.0], [1.0, 1.0], Ts=0.3), n=8, slow="exact")
    >>> pr = closed_loop_poles(m, wb.unconstrained(m, P=8, M=1, lam=0.0).K)
    >>> pr.verdict, round(pr.spectral_radius, 4)
    ('stable', 0.6508)
    """
    if not (gain_error >= 0):  # inf allowed: an unbounded gain error (singular solve)
        raise WorkbenchError(f"gain_error: expected a bound >= 0, got {gain_error!r}")
    K = np.atleast_2d(np.asarray(K, dtype=float))
    if K.shape != (model.nu, model.nx):
        raise WorkbenchError(f"K: expected shape {(model.nu, model.nx)}, got {K.shape}")
    d, e = channel_balance(model, K)
    Phi_b = model.Phi * (d[None, :] / d[:, None])
    theta_b = model.theta * (e[None, :] / d[:, None])
    Acl_b = Phi_b - theta_b @ (K * (d[None, :] / e[:, None]))
    Q, _, unctrl, QtB = _open_loop_split(Phi_b, theta_b, tol, model.open_loop_poles())
    nc = Q.shape[1]
    bound: float | functools.partial = 0.0
    if nc:
        F = Q.T @ Acl_b @ Q
        # eig_condition's eigenvalues (eigvals_geev: the same dgeev without vectors); the
        # condition numbers are formed only when error_bound is read (_LazyBound)
        ctrl = eigvals_geev(F)
        F.setflags(write=False)
        bound = functools.partial(_error_bound, F, QtB,
                                  gain_error * float(np.max(d)) / float(np.min(e)))
    else:
        ctrl = np.zeros(0, dtype=complex)
    exact = sort_poles(np.concatenate([ctrl, unctrl]))
    return PoleResult(
        exact=exact,
        controllable=sort_poles(ctrl),
        uncontrollable=sort_poles(unctrl),
        naive=None,   # eigvals(Acl_b) on first read (_LazyNaive)
        controllable_dim=nc,
        tol=tol,
        marginal_tol=marginal_tol,
        matrix=Acl_b,
        error_bound=bound,
    )


