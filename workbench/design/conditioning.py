"""Dynamic-matrix conditioning and the choice of M and lam (thesis sec. 4.4).

* :func:`cond` -- 2-norm condition number ``sigma_max / sigma_min`` of ``A``;
* :func:`cond_lam` -- eq. 4.10, ``sqrt((S_max^2 + lam) / (S_min^2 + lam))``;
* :func:`cond_weighted` -- ``cond(A^T Gamma_y A + lam I + gamma_s A_s^T A_s)``,
  the matrix that is actually inverted (sec. 4.4.2);
* :func:`variance_explained` -- step 5 of sec. 4.4.1,
  ``r = 1 - ||E||_F^2 / ||A_a||_F^2`` with ``E = A_a - A A* A_a``;
* :func:`decompose` -- steps 1-6 of sec. 4.4.1 (choose M);
* :func:`lam_for_cond` -- eq. 4.11, the smallest ``lam`` with ``cond_lam <= C_max``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.design.matrices import dynamic_matrix, horizons

__all__ = [
    "singular_values",
    "cond",
    "cond_lam",
    "cond_weighted",
    "variance_explained",
    "Decomposition",
    "decompose",
    "lam_for_cond",
]


def singular_values(A: np.ndarray) -> np.ndarray:
    """Singular values of ``A`` in decreasing order (LAPACK ``gesdd``)."""
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.size == 0:
        raise WorkbenchError(f"A: expected a non-empty matrix, got shape {np.shape(A)}")
    return np.linalg.svd(A, compute_uv=False)


def cond(A: np.ndarray) -> float:
    """2-norm condition number ``S_max / S_min`` (``inf`` for a singular matrix).

    Examples
    --------
    Sec. 4.4: more moves make the dynamic matrix of ``2 e^-s / (5 s + 1)`` (``Ts = 1``)
    worse conditioned; one move is a single column, condition number 1; a move weight
    lowers it (eq. 4.10).

    >>> import workbench as wb
    >>> from workbench.design.conditioning import cond_lam
    >>> S = wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0).step(10)
    >>> [round(wb.cond(wb.dynamic_matrix(S, P=10, M=M)), 4) for M in (1, 2, 4)]
    [1.0, 14.6684, 50.7212]
    >>> A = wb.dynamic_matrix(S, P=10, M=4)
    >>> round(cond_lam(A, 0.0), 4), round(cond_lam(A, 0.1), 4)
    (50.7212, 18.3133)
    """
    s = singular_values(A)
    smin = s[min(A.shape) - 1]
    return float("inf") if smin == 0 else float(s[0] / smin)


def cond_lam(A: np.ndarray, lam: float) -> float:
    """Condition number with control weighting, eq. 4.10.

    ``Cond(A, lam) = ((S_max^2 + lam) / (S_min^2 + lam))^(1/2)``.
    """
    if not np.isfinite(lam) or lam < 0:
        raise WorkbenchError(f"lam: expected a weight >= 0, got {lam!r}")
    s = singular_values(A)
    smin = s[min(np.shape(A)) - 1]
    if smin == 0 and lam == 0:
        return float("inf")
    return float(np.sqrt((s[0] ** 2 + lam) / (smin**2 + lam)))


def cond_weighted(
    A: np.ndarray,
    lam: float | Sequence[float] = 0.0,
    gamma_y: float | Sequence[float] = 1.0,
    gamma_s: float = 0.0,
    A_s: np.ndarray | None = None,
) -> float:
    """``cond(A^T Gamma_y A + lam I + gamma_s A_s^T A_s)`` (sec. 4.4.2, eq. 4.9).

    Computed from the singular values of the stacked matrix
    ``[Gamma_y^1/2 A; lam^1/2 I; gamma_s^1/2 A_s]`` (squared), so that the
    normal-equation matrix is never formed.
    """
    A = np.asarray(A, dtype=float)
    P, M = A.shape
    lam_v = np.broadcast_to(np.asarray(lam, dtype=float), (M,))
    gy = np.broadcast_to(np.asarray(gamma_y, dtype=float), (P,))
    blocks = [np.sqrt(gy)[:, None] * A, np.diag(np.sqrt(lam_v))]
    if gamma_s:
        if A_s is None:
            raise WorkbenchError("A_s: the steady-state gain row is needed when gamma_s > 0")
        blocks.append(np.sqrt(gamma_s) * np.atleast_2d(A_s))
    s = singular_values(np.vstack(blocks))
    smin = s[M - 1]
    return float("inf") if smin == 0 else float((s[0] / smin) ** 2)


def variance_explained(A_a: np.ndarray, A: np.ndarray, rcond: float | None = None) -> float:
    """Variance explained ``r = 1 - ||E||_F^2 / ||A_a||_F^2`` (sec. 4.4.1, steps 3-5).

    ``E = A_a - A P_a^T`` with the least-squares ``P_a^T = A* A_a``; ``A`` is the
    first ``M`` columns of ``A_a`` (per input for MIMO).  The projection is
    formed with an orthonormal basis of ``range(A)`` from a QR (or, with
    ``rcond``, an SVD truncated at ``rcond * sigma_max``).
    """
    A_a = np.asarray(A_a, dtype=float)
    A = np.asarray(A, dtype=float)
    if rcond is None:
        Q, _ = np.linalg.qr(A, mode="reduced")
    else:
        U, s, _ = np.linalg.svd(A, full_matrices=False)
        Q = U[:, s > rcond * s[0]]
    E = A_a - Q @ (Q.T @ A_a)
    total = np.sum(A_a**2)
    if total == 0:
        raise WorkbenchError("A_a: the full dynamic matrix is zero (no response within P)")
    return float(min(1.0, max(0.0, 1.0 - np.sum(E**2) / total)))


@dataclass(frozen=True)
class Decomposition:
    """Outcome of the decomposition procedure of sec. 4.4.1.

    Attributes
    ----------
    M : int
        Chosen control horizon (per input).
    rows : list of dict
        One row per M tried, in the order tried: ``M``, ``cond``, ``ve``,
        ``accepted``.
    ve_min, cond_max : float
        Acceptance thresholds used (step 6).
    """

    M: int
    rows: list
    ve_min: float
    cond_max: float


def decompose(
    S,
    P: int | Sequence[int],
    *,
    ve_min: float = 0.95,
    cond_max: float = 100.0,
    M_start: int | None = None,
    search: str = "scan",
) -> Decomposition:
    """Decomposition procedure, sec. 4.4.1 steps 1-6.

    Step 1 builds the full ``P x P`` matrix ``A_a``; steps 2-6 try
    ``M = P - 1, P - 2, ..`` (equal per input for MIMO) and stop at the first
    ``M`` with ``r >= ve_min`` and ``cond(A) <= cond_max``.  ``M = 1`` always has
    ``cond = 1`` for SISO, so SISO always terminates; if no ``M`` qualifies
    (possible for MIMO) the ``M`` with the smallest ``cond`` among those
    meeting ``ve_min`` is returned, or ``M = 1``.

    Parameters
    ----------
    S : array_like, shape (N,) or (N, ny, nu)
        Step coefficients (``N >= P``).
    P : int or sequence of int
        Prediction horizon per output.
    search : ``"scan"`` or ``"bracket"``
        ``"scan"`` (default, the thesis's procedure, one row per ``M`` from ``M_start``
        down) costs ``O(P^4)`` when it runs far.  ``"bracket"`` gives the same ``M`` from
        one QR of ``A_a`` and ``O(log P)`` singular-value decompositions (:func:`_bracket`);
        its ``rows`` are the ``M`` it evaluated, in that order.
    """
    S_arr = np.asarray(S, dtype=float)
    ny = 1 if S_arr.ndim == 1 else S_arr.shape[1]
    Ps = horizons(P, ny, "P")
    Pmin = min(Ps)
    A_a = dynamic_matrix(S_arr, Ps, Pmin)
    start = Pmin - 1 if M_start is None else int(M_start)
    if start < 1:
        raise WorkbenchError(f"P: the procedure needs P >= 2, got {Ps}")
    rows = []
    chosen = None
    nu = 1 if S_arr.ndim == 1 else S_arr.shape[2]
    if search == "bracket":
        return _bracket(A_a, Pmin, nu, start, ve_min, cond_max)
    if search != "scan":
        raise WorkbenchError(f"search: expected 'scan' or 'bracket', got {search!r}")
    for M in range(start, 0, -1):
        cols = np.concatenate([np.arange(l * Pmin, l * Pmin + M) for l in range(nu)])
        A = A_a[:, cols]
        c = cond(A)
        r = variance_explained(A_a, A)
        ok = (r >= ve_min) and (c <= cond_max)
        rows.append({"M": M, "cond": c, "ve": r, "accepted": ok})
        if ok:
            chosen = M
            break
    if chosen is None:
        good = [row for row in rows if row["ve"] >= ve_min]
        chosen = min(good, key=lambda row: row["cond"])["M"] if good else 1
    return Decomposition(M=chosen, rows=rows, ve_min=ve_min, cond_max=cond_max)


def _bracket(A_a: np.ndarray, Pmin: int, nu: int, start: int, ve_min: float,
             cond_max: float) -> Decomposition:
    """:func:`decompose` by bracketing instead of scanning (same ``M``).

    With the columns ordered by move then input, ``A(M)`` (the first ``M`` moves of every
    input) is the first ``k = M nu`` columns, so one QR ``A_a = Q R`` gives
    ``||E(M)||_F^2 = ||R[k:, :]||_F^2`` for every ``M`` (the projection of step 4 onto
    ``range(Q_k) = range(A(M))`` for a full-rank ``A(M)``) and ``cond(A(M)) = cond(R[:k,
    :k])``.  Both are monotone in ``M``: ``ve`` grows (nested ranges) and ``cond`` grows
    (singular values interlace when a column is added).  So the scan's first accepted ``M``
    from the top is the largest ``M <= start`` with ``cond <= cond_max``, provided it meets
    ``ve_min``; it is found by doubling then bisecting (``O(log P)`` SVDs, the largest of
    the size of the answer); the fallback (no ``M`` accepted) is the smallest ``M`` meeting
    ``ve_min`` (the smallest ``cond`` among them), else 1, as in the scan.
    """
    order = np.array([l * Pmin + j for j in range(Pmin) for l in range(nu)])
    B = A_a[:, order]
    total = float(np.sum(A_a ** 2))
    if total == 0:
        raise WorkbenchError("A_a: the full dynamic matrix is zero (no response within P)")
    R = np.linalg.qr(B, mode="r")
    tail = np.cumsum(np.sum(R ** 2, axis=1)[::-1])[::-1]      # tail[k] = ||R[k:, :]||^2
    tail = np.concatenate([tail, [0.0]])

    def ve(M: int) -> float:
        k = min(M * nu, R.shape[0])
        return float(min(1.0, max(0.0, 1.0 - tail[k] / total)))

    rows: list[dict] = []
    memo: dict[int, float] = {}

    def cnd(M: int) -> float:
        if M not in memo:
            k = M * nu
            if k > R.shape[0]:
                memo[M] = math.inf      # more columns than rows: rank deficient
            else:
                memo[M] = cond(R[:k, :k])
            r = ve(M)
            rows.append({"M": M, "cond": memo[M], "ve": r,
                         "accepted": bool(r >= ve_min and memo[M] <= cond_max)})
        return memo[M]

    # largest M in [1, start] with cond <= cond_max (cond(1) may already exceed it: MIMO)
    # (doubling from M = 1, so the cost is that of SVDs of the answer's size)
    if cnd(1) > cond_max:
        Mc = 0
    else:
        lo, step = 1, 2               # cond(lo) <= cond_max
        while step < start and cnd(step) <= cond_max:
            lo, step = step, step * 2
        if step >= start:
            hi = start + 1 if cnd(start) <= cond_max else start
            if hi > start:
                lo = start
        else:
            hi = step                 # cond(hi) > cond_max
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if cnd(mid) <= cond_max:
                lo = mid
            else:
                hi = mid
        Mc = lo
    if Mc >= 1 and ve(Mc) >= ve_min:
        return Decomposition(M=Mc, rows=rows, ve_min=ve_min, cond_max=cond_max)
    good = [M for M in range(1, start + 1) if ve(M) >= ve_min]
    chosen = good[0] if good else 1
    cnd(chosen)
    return Decomposition(M=chosen, rows=rows, ve_min=ve_min, cond_max=cond_max)


def lam_for_cond(C_max: float, *, A: np.ndarray | None = None, S_min: float | None = None,
                 C0: float | None = None) -> float:
    """Smallest control weight meeting a target condition number, eq. 4.11.

    ``lam >= S_min^2 (C0^2 - C_max^2) / (C_max^2 - 1)``; returns ``0`` when
    ``C0 <= C_max`` already.  Give either the matrix ``A`` or both ``S_min``
    and ``C0 = S_max / S_min``.
    """
    if not np.isfinite(C_max) or C_max <= 1:
        raise WorkbenchError(f"C_max: expected a target condition number > 1, got {C_max!r}")
    if A is not None:
        s = singular_values(A)
        S_min = float(s[min(np.shape(A)) - 1])
        C0 = float("inf") if S_min == 0 else float(s[0] / S_min)
        if S_min == 0:
            # eq. 4.11 in the S_max form: lam >= (S_max^2 - C_max^2 S_min^2)/(C_max^2 - 1)
            return float(s[0] ** 2 / (C_max**2 - 1))
    if S_min is None or C0 is None:
        raise WorkbenchError("lam_for_cond: give A, or both S_min and C0")
    if C0 <= C_max:
        return 0.0
    return float(S_min**2 * (C0**2 - C_max**2) / (C_max**2 - 1))
