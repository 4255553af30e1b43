"""Seeded pseudo-random binary sequences (PRBS) for identification experiments (sec. 3.6).

The thesis excites its example process with "a PRBS signal sequence" (sec. 3.6)
and states nothing more.  Two generators are provided, both reproducible from a
seed:

``kind="lfsr"`` (default)
    A maximum-length sequence from a Fibonacci linear-feedback shift register of
    ``order`` bits with a primitive feedback polynomial (:data:`TAPS`).  One period
    has ``2**order - 1`` bits, ``2**(order-1)`` ones and ``2**(order-1) - 1`` zeros
    (balanced to one bit) and a two-valued periodic autocorrelation.  The seed
    picks the (non-zero) initial register, i.e. the phase of the sequence.  Each
    bit is held for ``hold`` samples (the "clock period"): a larger hold moves the
    excitation power to lower frequencies, which slow processes need.
``kind="random"``
    A seeded random binary signal (``numpy.random.default_rng(seed)``): every
    ``hold`` samples a fair coin picks the level, so no level lasts less than
    ``hold`` samples.  Balanced only in expectation.

Bits map to levels ``offset + amplitude`` (bit 1) and ``offset - amplitude``
(bit 0).
"""

from __future__ import annotations

import numpy as np

from workbench.base import checks
from workbench.base.errors import WorkbenchError

__all__ = ["TAPS", "prbs", "mls_bits"]

#: Feedback taps (1-based register positions) of primitive polynomials
#: ``x^m + x^t2 + .. + 1`` for register lengths ``m = 2..24`` (standard
#: maximal-length LFSR tables).  Each gives a period of ``2**m - 1``.
TAPS: dict[int, tuple[int, ...]] = {
    2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4),
    9: (9, 5), 10: (10, 7), 11: (11, 9), 12: (12, 11, 10, 4), 13: (13, 12, 11, 8),
    14: (14, 13, 12, 2), 15: (15, 14), 16: (16, 15, 13, 4), 17: (17, 14), 18: (18, 11),
    19: (19, 18, 17, 14), 20: (20, 17), 21: (21, 19), 22: (22, 21), 23: (23, 18),
    24: (24, 23, 22, 17),
}


def mls_bits(order: int, length: int, seed: int = 0) -> np.ndarray:
    """``length`` bits (0/1, ``int8``) of the maximum-length LFSR sequence of ``order`` bits.

    Parameters
    ----------
    order : int
        Register length ``m`` (a key of :data:`TAPS`); the period is ``2**m - 1``.
    length : int
        Number of bits returned (the sequence repeats after one period).
    seed : int
        Chooses the non-zero initial register (the phase of the sequence), drawn
        uniformly from ``1 .. 2**m - 1`` by ``numpy.random.default_rng(seed)``.

    Returns
    -------
    ndarray of int8, shape (length,)
    """
    order = checks.integer(order, "order", 2)
    if order not in TAPS:
        raise WorkbenchError(f"order: expected a register length in {min(TAPS)}..{max(TAPS)}, "
                             f"got {order}")
    length = checks.integer(length, "length", 1)
    seed = checks.integer(seed, "seed", 0)
    period = (1 << order) - 1
    state = int(np.random.default_rng(int(seed)).integers(1, period + 1))
    taps = TAPS[order]
    out = np.empty(min(length, period), dtype=np.int8)
    for i in range(out.size):
        out[i] = state & 1
        fb = 0
        for t in taps:
            fb ^= (state >> (order - t)) & 1
        state = (state >> 1) | (fb << (order - 1))
    if length > period:
        out = np.resize(out, length)  # periodic continuation
    return out


def prbs(
    N: int,
    *,
    amplitude: float = 1.0,
    seed: int = 0,
    hold: int = 1,
    order: int | None = None,
    kind: str = "lfsr",
    offset: float = 0.0,
) -> np.ndarray:
    """A seeded PRBS input ``u(0) .. u(N-1)`` with levels ``offset +- amplitude``.

    Parameters
    ----------
    N : int
        Number of samples.
    amplitude : float
        Half the distance between the two levels (input units), ``> 0``.
    seed : int
        ``"lfsr"``: initial register (phase); ``"random"``: seed of
        ``numpy.random.default_rng``.
    hold : int
        Samples each bit is held (clock period, minimum run length), ``>= 1``.
    order : int, optional
        LFSR register length; default the smallest with ``(2**order - 1) * hold >= N``
        (at least 2), so the record holds at most one period.
    kind : {"lfsr", "random"}
        Maximum-length LFSR sequence or seeded random binary (see module docstring).
    offset : float
        Mean level.

    Returns
    -------
    ndarray, shape (N,)

    Examples
    --------
    >>> prbs(8, seed=0, hold=2)                            # deterministic for a seed
    array([-1., -1.,  1.,  1.,  1.,  1.,  1.,  1.])
    """
    N = checks.integer(N, "N", 1)
    hold = checks.integer(hold, "hold", 1)
    if not np.isfinite(amplitude) or amplitude <= 0:
        raise WorkbenchError(f"amplitude: expected a positive number, got {amplitude!r}")
    if not np.isfinite(offset):
        raise WorkbenchError(f"offset: expected a finite number, got {offset!r}")
    nbits = -(-N // hold)
    if kind == "lfsr":
        if order is None:
            order = 2
            while ((1 << order) - 1) < nbits:
                order += 1
        bits = mls_bits(order, nbits, seed)
    elif kind == "random":
        seed = checks.integer(seed, "seed", 0)
        bits = np.random.default_rng(int(seed)).integers(0, 2, size=nbits).astype(np.int8)
    else:
        raise WorkbenchError(f"kind: expected 'lfsr' or 'random', got {kind!r}")
    levels = offset + amplitude * (2.0 * bits - 1.0)
    return np.repeat(levels, hold)[:N]
