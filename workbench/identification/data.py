"""Open-loop identification data from a plant with exact ZOH sampling (sec. 3.6).

The plant is simulated from rest with its exact pulse-response coefficients
(:meth:`workbench.model.plants.Plant.impulse`), so the data carry no integration
error::

    y0(k) = sum_{i=0}^{k} h_i u(k - i),      y(k) = y0(k) + v(k)

with ``h_0 = S_0`` (zero for a strictly proper ZOH plant), ``u(k)`` held over
``[k Ts, (k+1) Ts)`` and ``v`` seeded Gaussian white measurement noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.model.plants import Plant, as_plant

__all__ = ["IOData", "simulate_io", "free_response_states"]


@dataclass(frozen=True)
class IOData:
    """One identification experiment.

    Attributes
    ----------
    u : ndarray, shape (N,)
        Input ``u(0) .. u(N-1)``.
    y : ndarray, shape (N,)
        Measured output ``y(k) = y0(k) + v(k)``.
    y0 : ndarray, shape (N,)
        Noise-free output.
    noise_std : float
        Standard deviation of ``v`` (output units).
    seed : int or None
        Seed of ``numpy.random.default_rng`` used for ``v``.
    Ts : float
        Sampling interval (time units).
    """

    u: np.ndarray
    y: np.ndarray
    y0: np.ndarray
    noise_std: float
    seed: int | None
    Ts: float


def _signal(u, name: str = "u") -> np.ndarray:
    arr = np.asarray(u, dtype=float)
    if arr.ndim != 1 or arr.size < 2:
        raise WorkbenchError(f"{name}: expected a 1-D signal of at least 2 samples, "
                             f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise WorkbenchError(f"{name}: samples must be finite")
    return arr


def simulate_io(
    plant: Plant,
    u,
    *,
    noise_std: float = 0.0,
    seed: int | None = None,
    Ts: float | None = None,
) -> IOData:
    """Response of ``plant`` (from rest) to the input ``u``, plus seeded white noise.

    Parameters
    ----------
    plant : Plant or python-control system
        SISO plant.
    u : array_like, shape (N,)
        Input samples, held by a zero-order hold.
    noise_std : float
        Standard deviation of the Gaussian measurement noise ``v(k)``, ``>= 0``.
    seed : int, optional
        Seed for the noise (required when ``noise_std > 0``, so runs reproduce).
    Ts : float, optional
        Sampling interval (default: the plant's).

    Returns
    -------
    IOData
    """
    plant = as_plant(plant)
    if plant.ny != 1 or plant.nu != 1:
        raise WorkbenchError("plant: identification data are simulated for SISO plants")
    u = _signal(u)
    if not np.isfinite(noise_std) or noise_std < 0:
        raise WorkbenchError(f"noise_std: expected a standard deviation >= 0, got {noise_std!r}")
    if noise_std > 0 and seed is None:
        raise WorkbenchError("seed: a seed is required with noise_std > 0 (reproducible noise)")
    Ts = plant._resolve_Ts(Ts)
    N = u.size
    h = np.concatenate([[float(plant.step0(Ts))], plant.impulse(N, Ts)])
    y0 = np.convolve(u, h)[:N]
    v = np.zeros(N)
    if noise_std > 0:
        v = noise_std * np.random.default_rng(seed).standard_normal(N)
    return IOData(u=u, y=y0 + v, y0=y0, noise_std=float(noise_std), seed=seed, Ts=Ts)


def free_response_states(plant: Plant, u, n: int, Ts: float | None = None) -> np.ndarray:
    """True dual-model states of the absolute-input form (eq. 2.16) along an input record.

    ``X(k) = [y(k|k), y(k+1|k), .., y(k+n|k)]`` where ``y(k+i|k)`` is the
    plant's output at ``k + i`` if the input were zero from ``k`` on (the
    open-loop predictions the absolute-form states stand for)::

        x_{i+1}(k) = sum_{j=1}^{k} h_{i+j} u(k - j)

    Parameters
    ----------
    plant : Plant
        Strictly proper SISO plant.
    u : array_like, shape (N,)
    n : int
        Dual-model order (``n + 1`` states).
    Ts : float, optional

    Returns
    -------
    ndarray, shape (N, n + 1)
    """
    plant = as_plant(plant)
    u = _signal(u)
    n = checks.integer(n, "n", 0)
    Ts = plant._resolve_Ts(Ts)
    N = u.size
    h = plant.impulse(N + n + 1, Ts)  # h[i-1] = h_i
    X = np.zeros((N, n + 1))
    for i in range(n + 1):
        # x_{i+1}(k) = sum_{j>=1} h_{i+j} u(k-j): convolve u with [0, h_{i+1}, h_{i+2}, ..]
        kern = np.concatenate([[0.0], h[i:]])
        X[:, i] = np.convolve(u, kern)[:N]
    return X
