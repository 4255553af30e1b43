"""Step-response measures used to check the thesis's statements about figures."""

from __future__ import annotations

import numpy as np

from workbench.base.errors import WorkbenchError

__all__ = ["settling_index"]


def settling_index(S: np.ndarray, final: float | None = None, band: float = 0.01) -> int:
    """Number of samples after which a step response stays within ``band`` of its final value.

    Parameters
    ----------
    S : array_like, shape (N,)
        Step coefficients ``S_1 .. S_N`` (``S[0] = S_1``).
    final : float, optional
        Steady-state value (default ``S[-1]``; pass the plant's dc gain when
        ``N`` is not long enough to settle).
    band : float
        Relative half-width of the band, e.g. ``0.01`` for 1 %.

    Returns
    -------
    int
        The smallest ``i`` such that ``|S_j - final| <= band |final|`` for all
        ``j >= i``; ``N + 1`` if the response never settles within the data.
    """
    S = np.asarray(S, dtype=float).ravel()
    if S.size == 0:
        raise WorkbenchError("S: expected a non-empty step response")
    final = float(S[-1]) if final is None else float(final)
    if final == 0 or not np.isfinite(final):
        raise WorkbenchError(f"final: expected a finite, non-zero steady state, got {final!r}")
    outside = np.flatnonzero(np.abs(S - final) > band * abs(final))
    return 1 if outside.size == 0 else int(outside[-1]) + 2
