"""State-space realizations of a plant at a sampling time: the true plant that loops,
simulators and tuned loops close (dead time as shift states, step data as an FIR).

Moved from :mod:`workbench.analysis.loops` (issue 15, step 0).
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.signal

from workbench.base.errors import WorkbenchError
from workbench.model.plants import ContinuousTF, DiscreteTF, MIMOPlant, StepData, as_plant

__all__ = [
    "plant_ss",
    "realization",
]


def plant_ss(plant, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimal ZOH state space ``(A_p, B_p, C_p)`` of a strictly proper SISO plant.

    A continuous plant ``num/den e^(-delay s)`` is realised by ``tf2ss`` and
    discretised with ``scipy.signal.cont2discrete(..., method="zoh")``.  A dead
    time ``delay = (d + f) Ts`` (``d`` integer, ``0 <= f < 1``) adds the past
    inputs as states, with the modified-z split
    ``x(k+1) = A x + G0 u(k-d) + G1 u(k-d-1)`` for ``f > 0``.  A
    :class:`~workbench.model.plants.DiscreteTF` in ``q^-1`` is realised with
    ``tf2ss`` directly (its whole-sample ``delay`` as past inputs).

    Parameters
    ----------
    plant : Plant or python-control system (SISO)
    Ts : float
        Sampling interval (time units).

    Returns
    -------
    (A_p, B_p, C_p) : ndarrays of shape (np, np), (np, 1), (1, np)
    """
    plant = as_plant(plant)
    if plant.ny != 1 or plant.nu != 1:
        raise WorkbenchError("plant: the loop helper is SISO (got a MIMO plant)")
    if isinstance(plant, DiscreteTF):
        num = np.asarray(plant.num, dtype=float)
        den = np.asarray(plant.den, dtype=float)
        if num[0] != 0:
            raise WorkbenchError("plant: expected b0 = 0 (a strictly proper discrete plant)")
        size = max(num.size, den.size)
        num = np.pad(num, (0, size - num.size))
        den = np.pad(den, (0, size - den.size))
        with warnings.catch_warnings():  # b0 = 0 is the point, not a bad coefficient
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            A, B, C, _ = scipy.signal.tf2ss(num, den)
        return delay_line(A, B, np.zeros_like(B), C, plant.delay)
    if not isinstance(plant, ContinuousTF):  # pragma: no cover - as_plant covers the kinds
        raise WorkbenchError(f"plant: unsupported plant {plant!r}")
    if len(plant.num) == len(plant.den) and plant.num[0] != 0:
        raise WorkbenchError("plant: expected a strictly proper plant (no direct feed-through)")
    Ac, Bc, Cc, _ = scipy.signal.tf2ss(plant.num, plant.den)
    ratio = plant.delay / Ts
    d = int(np.floor(ratio + 1e-12))
    f = ratio - d
    if f <= 1e-12:
        f = 0.0
    if f == 0.0:
        A, B, C, _, _ = scipy.signal.cont2discrete((Ac, Bc, Cc, np.zeros((1, 1))), Ts, "zoh")
        return delay_line(A, B, np.zeros_like(B), C, d)
    nx = Ac.shape[0]
    aug = np.zeros((nx + 1, nx + 1))
    aug[:nx, :nx] = Ac
    aug[:nx, nx:] = Bc

    def phi_gamma(tau: float):
        E = scipy.linalg.expm(aug * tau)
        return E[:nx, :nx], E[:nx, nx:]

    # u(k-d-1) acts during the first f Ts of the interval, u(k-d) during the last (1 - f) Ts
    Ad, _ = phi_gamma(Ts)
    Ea, G0 = phi_gamma((1.0 - f) * Ts)
    _, Gf = phi_gamma(f * Ts)
    return delay_line(Ad, G0, Ea @ Gf, Cc, d)


def _step_fir(plant: StepData, Ts: float):
    """FIR realisation of measured step data on the absolute input (``h_i = S_i - S_(i-1)``).

    States are the past inputs ``u(k-1) .. u(k-N)``; beyond ``N`` samples the
    response is taken as settled (``S_N`` held, :class:`~workbench.model.plants.StepData`).
    """
    S = np.asarray(plant.step(len(plant.S), Ts), dtype=float)
    h = np.diff(np.concatenate([[0.0], S]))
    N = h.size
    A = np.eye(N, k=-1)
    B = np.zeros((N, 1))
    B[0, 0] = 1.0
    return A, B, h.reshape(1, N)


def realization(plant, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State space ``(A_p, B_p, C_p)`` of any plant on the absolute input ``u``.

    SISO continuous / discrete plants use :func:`plant_ss` (minimal ZOH, exact
    fractional dead time); measured step data a FIR on ``u`` (:func:`_step_fir`);
    a :class:`~workbench.model.plants.MIMOPlant` stacks one realisation per channel
    (block diagonal ``A_p``; ``B_p`` routes input ``j`` to the channels of column
    ``j``; ``C_p`` sums the channels of row ``i``).  Not minimal for MIMO, which
    does not matter for simulation.

    Returns
    -------
    (A_p, B_p, C_p) : ndarrays of shape (np, np), (np, nu), (ny, np)
    """
    plant = as_plant(plant)
    channels = plant.channels if isinstance(plant, MIMOPlant) else [[plant]]
    ny, nu = len(channels), len(channels[0])
    blocks = []
    for i, row in enumerate(channels):
        for j, g in enumerate(row):
            A, B, C = _step_fir(g, Ts) if isinstance(g, StepData) else plant_ss(g, Ts)
            blocks.append((i, j, A, B, C))
    n = sum(b[2].shape[0] for b in blocks)
    Ap, Bp, Cp = np.zeros((n, n)), np.zeros((n, nu)), np.zeros((ny, n))
    o = 0
    for i, j, A, B, C in blocks:
        m = A.shape[0]
        Ap[o:o + m, o:o + m] = A
        Bp[o:o + m, j] = B[:, 0]
        Cp[i, o:o + m] = C[0]
        o += m
    return Ap, Bp, Cp


def delay_line(A, G0, G1, C, d: int):
    """Realise ``x(k+1) = A x + G0 u(k-d) + G1 u(k-d-1)`` with past inputs as states."""
    nx = A.shape[0]
    G0 = np.asarray(G0, dtype=float).reshape(nx, 1)
    G1 = np.asarray(G1, dtype=float).reshape(nx, 1)
    C = np.asarray(C, dtype=float).reshape(1, nx)
    has_g1 = bool(np.any(G1 != 0))
    need = d + int(has_g1)  # states w_i(k) = u(k-i), i = 1..need
    if need == 0:
        return np.asarray(A, dtype=float), G0, C
    nz = nx + need
    Az = np.zeros((nz, nz))
    Bz = np.zeros((nz, 1))
    Az[:nx, :nx] = A
    Bz[nx, 0] = 1.0
    for i in range(1, need):
        Az[nx + i, nx + i - 1] = 1.0
    if d == 0:
        Bz[:nx] += G0
    else:
        Az[:nx, nx + d - 1: nx + d] += G0
    if has_g1:
        Az[:nx, nx + d: nx + d + 1] += G1
    return Az, Bz, np.hstack([C, np.zeros((1, need))])


def plant_poles(plant, Ts: float, n_states: int) -> np.ndarray:
    """Discrete poles of the realisation of :func:`plant_ss`, from the plant's own poles."""
    p = np.asarray(plant.discrete_poles(Ts)[0], dtype=complex)
    return np.concatenate([p, np.zeros(n_states - p.size, dtype=complex)])
