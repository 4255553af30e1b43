"""Observability of the augmented dual model (thesis sec. 3.4), linearised with CasADi.

The augmented system of eq. 3.3, ``Z = [X; Theta]``, is linearised along a
nominal trajectory of the model ``(h, r)`` with the CasADi Jacobian
``F_k = df/dZ (Z_k, u_k)`` of :mod:`workbench.identification.ekf`::

    O = [C; C F_0; C F_1 F_0; ..; C F_(rows-2) .. F_0],     C = [H, 0]

Its column rank is the number of directions of ``Z(0)`` (states and parameters)
that the output distinguishes locally.  Sec. 3.4.1 shows that for a constant
input at most ``n + 2`` of the ``2 (n + 1) + nr`` directions are observable; a
time-varying (PRBS) input can make the linearisation full rank.  The rank is
counted with an explicit relative tolerance on the singular values, and the
singular values on either side of the cut are kept as evidence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.identification.ekf import functions

__all__ = ["ObservabilityResult", "augmented_observability"]


@dataclass(frozen=True)
class ObservabilityResult:
    """Rank of the linearised augmented observability matrix (sec. 3.4.1).

    Attributes
    ----------
    rank : int
        Number of singular values ``> tol * sigma_max``.
    dim : int
        Augmented dimension ``2 (n + 1) + nr`` (full rank).
    singular_values : ndarray
        All singular values of ``O``, descending.
    tol : float
        Relative rank tolerance used.
    O : ndarray, shape (rows, dim)
        The observability matrix.
    """

    rank: int
    dim: int
    singular_values: np.ndarray
    tol: float
    O: np.ndarray

    @property
    def gap(self) -> tuple[float, float]:
        """Relative singular values at the cut: (last one kept, first one dropped or 0)."""
        s = self.singular_values / self.singular_values[0]
        kept = float(s[self.rank - 1]) if self.rank else float("nan")
        dropped = float(s[self.rank]) if self.rank < s.size else 0.0
        return kept, dropped


def augmented_observability(
    h,
    r,
    u,
    *,
    X0="steady",
    rows: int | None = None,
    frozen: bool = False,
    tol: float = 1e-10,
) -> ObservabilityResult:
    """Observability rank of the augmented dual model (eq. 3.3) along a nominal trajectory.

    Parameters
    ----------
    h : array_like, shape (n + 1,)
        Nominal impulse coefficients (``n`` follows from their count).
    r : array_like, shape (nr,)
        Nominal AR coefficients.
    u : float or array_like
        A constant input (scalar) or an input sequence of at least ``rows - 1`` samples.
    X0 : "steady" or array_like, shape (n + 1,)
        Nominal initial state; ``"steady"`` is the equilibrium for ``u_0``,
        ``(I - Phi)^-1 theta u_0`` (a constant input then keeps the state constant,
        so the trajectory and the frozen linearisation coincide).
    rows : int, optional
        Rows of ``O`` (default ``2 * dim``; at least ``dim``).
    frozen : bool
        Use the Jacobian at ``(Z_0, u_0)`` for every row: the time-invariant
        ``O = [C; C A; ..; C A^(rows-1)]`` of sec. 3.4.1.
    tol : float
        Relative rank tolerance on the singular values, in ``(0, 1)``.

    Returns
    -------
    ObservabilityResult
    """
    h = np.atleast_1d(np.asarray(h, dtype=float)).ravel()
    r = np.atleast_1d(np.asarray(r, dtype=float)).ravel()
    if h.size < 1 or not np.all(np.isfinite(h)):
        raise WorkbenchError("h: expected at least one finite impulse coefficient")
    if r.size < 1 or not np.all(np.isfinite(r)):
        raise WorkbenchError("r: expected at least one finite AR coefficient")
    n, nr = h.size - 1, r.size
    fun = functions(n, nr)
    dim, m = fun.dim, fun.m
    if rows is None:
        rows = 2 * dim
    rows = checks.integer(rows, "rows", dim)
    tol = checks.real(tol, "tol", lo=0.0, hi=1.0, open_lo=True, open_hi=True)
    u_arr = np.asarray(u, dtype=float)
    if u_arr.ndim == 0:
        u_arr = np.full(rows, float(u_arr))
    if u_arr.ndim != 1 or u_arr.size < rows - 1:
        raise WorkbenchError(f"u: expected a scalar or at least rows - 1 = {rows - 1} samples, "
                             f"got shape {u_arr.shape}")
    if not np.all(np.isfinite(u_arr)):
        raise WorkbenchError("u: samples must be finite")
    Theta = np.concatenate([h, r])
    if isinstance(X0, str):
        if X0 != "steady":
            raise WorkbenchError(f"X0: expected 'steady' or a state vector, got {X0!r}")
        Phi = np.array(fun.F(np.concatenate([np.zeros(m), Theta]), 0.0))[:m, :m]
        A = np.eye(m) - Phi
        if np.linalg.matrix_rank(A) < m:
            raise WorkbenchError("X0: the slow model has a pole at 1 (no steady state); "
                                 "pass X0 explicitly")
        X = np.linalg.solve(A, h * u_arr[0])
    else:
        X = np.asarray(X0, dtype=float).ravel()
        if X.size != m or not np.all(np.isfinite(X)):
            raise WorkbenchError(f"X0: expected {m} finite states, got {np.shape(X0)}")
    Z = np.concatenate([X, Theta])
    C = np.zeros(dim)
    C[0] = 1.0
    O = np.zeros((rows, dim))
    trans = np.eye(dim)  # F_(k-1) .. F_0
    F0 = np.array(fun.F(Z, u_arr[0]))
    for k in range(rows):
        O[k] = C @ trans
        if k == rows - 1:
            break
        F = F0 if frozen else np.array(fun.F(Z, u_arr[k]))
        trans = F @ trans
        Z = np.array(fun.f(Z, u_arr[k])).ravel()
    sv = np.linalg.svd(O, compute_uv=False)
    rank = int(np.sum(sv > tol * sv[0])) if sv[0] > 0 else 0
    return ObservabilityResult(rank=rank, dim=dim, singular_values=sv, tol=float(tol), O=O)
