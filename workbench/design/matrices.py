"""The dynamic matrix and the free-response selector (thesis eqs. 4.1-4.2).

One builder serves SISO and MIMO: rows are grouped per output (``P_j`` rows
each), columns per input (``M_l`` moves each), and block ``(j, l)`` is the
lower-triangular Toeplitz matrix ``A_jl[i, m] = S^{jl}_{i-m+1}``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.model.dualmodel import DualModel

__all__ = ["dynamic_matrix", "Phi_p", "horizons", "first_move_selector"]


def horizons(value: int | Sequence[int], count: int, name: str) -> list[int]:
    """Broadcast a horizon to ``count`` channels and validate it (integers >= 1)."""
    vals = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value] * count
    if len(vals) != count:
        raise WorkbenchError(f"{name}: expected {count} values (one per channel), got {len(vals)}")
    out = []
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise WorkbenchError(f"{name}: expected integers >= 1, got {value!r}")
        out.append(int(v))
    return out


def dynamic_matrix(S, P: int | Sequence[int], M: int | Sequence[int]) -> np.ndarray:
    """Dynamic matrix ``A`` of eq. 4.1 (shape ``sum(P) x sum(M)``).

    Parameters
    ----------
    S : array_like, shape (N,) or (N, ny, nu)
        Step coefficients, ``S[0] = S_1``; ``N >= max(P)``.
    P : int or sequence of int
        Prediction horizon per output.
    M : int or sequence of int
        Control horizon (moves) per input.

    Returns
    -------
    ndarray
        ``A[i, j] = S_{i-j+1}`` per block, zero above the diagonal.

    Examples
    --------
    The step response of ``0.5 q^-1 / (1 - 0.5 q^-1)`` over ``P = 4`` with two moves:

    >>> import workbench as wb
    >>> S = wb.dtf([0.0, 0.5], [1.0, -0.5], Ts=1.0).step(4)
    >>> wb.dynamic_matrix(S, P=4, M=2)
    array([[0.5   , 0.    ],
           [0.75  , 0.5   ],
           [0.875 , 0.75  ],
           [0.9375, 0.875 ]])
    """
    S = np.asarray(S, dtype=float)
    if S.ndim == 1:
        S = S[:, None, None]
    if S.ndim != 3:
        raise WorkbenchError(f"S: expected shape (N,) or (N, ny, nu), got {S.shape}")
    N, ny, nu = S.shape
    Ps = horizons(P, ny, "P")
    Ms = horizons(M, nu, "M")
    if max(Ps) > N:
        raise WorkbenchError(f"S: P = {max(Ps)} needs at least {max(Ps)} step coefficients, "
                             f"got {N}")
    A = np.zeros((sum(Ps), sum(Ms)))
    r0 = 0
    for j, Pj in enumerate(Ps):
        c0 = 0
        i = np.arange(Pj)[:, None]
        for l, Ml in enumerate(Ms):
            m = np.arange(Ml)[None, :]
            k = i - m
            blk = np.where(k >= 0, S[np.clip(k, 0, N - 1), j, l], 0.0)
            A[r0:r0 + Pj, c0:c0 + Ml] = blk
            c0 += Ml
        r0 += Pj
    return A


def Phi_p(model: DualModel, P: int | Sequence[int]) -> np.ndarray:
    """Free-response selector of eq. 4.1: rows ``H_j Phi^i``, ``i = 1..P_j``, per output.

    For ``P_j <= n_j`` these rows select states ``2 .. P_j + 1`` of block ``j``
    (the thesis's ``Phi_p``); for ``P_j > n_j`` the later rows extrapolate with
    the slow model (sec. 2.3, remark 7).  Shape ``sum(P) x nx``.
    """
    Ps = horizons(P, model.ny, "P")
    rows = []
    for j, Pj in enumerate(Ps):
        h = model.H[j].copy()
        for _ in range(Pj):
            h = h @ model.Phi
            rows.append(h.copy())
    return np.array(rows)


def first_move_selector(M: int | Sequence[int], nu: int) -> np.ndarray:
    """``C^T`` of eq. 4.3: picks ``du_l(k)`` out of the stacked moves (shape ``nu x sum(M)``)."""
    Ms = horizons(M, nu, "M")
    C = np.zeros((nu, sum(Ms)))
    c0 = 0
    for l, Ml in enumerate(Ms):
        C[l, c0] = 1.0
        c0 += Ml
    return C
