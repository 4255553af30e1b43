"""Batch least-squares (BLS) estimation of ARX / DARMA models (thesis sec. 3.1, 3.6).

Model (orders written as polynomial degrees, as the thesis does: "first order
polynomials for both A(q^-1) and B(q^-1)" means ``na = nb = 1``)::

    A(q^-1) y(k) = B(q^-1) u(k - d) + e(k)
    A = 1 + a_1 q^-1 + .. + a_na q^-na,   B = b_0 + b_1 q^-1 + .. + b_nb q^-nb

``d >= 0`` is the delay in samples (``d = 1`` for a ZOH-sampled plant without
dead time).  BLS minimises the one-step-ahead equation error
``sum_t [y(t) - phi(t)^T p]^2`` over ``t = t0 .. N-1``, ``t0 = max(na, d + nb)``,
with ``phi(t) = [-y(t-1) .. -y(t-na), u(t-d) .. u(t-d-nb)]`` and
``p = [a_1 .. a_na, b_0 .. b_nb]``, by ``numpy.linalg.lstsq``.  The covariance
is the usual ``sigma^2 (Phi^T Phi)^-1`` with ``sigma^2 = SSR / (M - dim p)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from workbench.base import checks
from workbench.base.errors import WorkbenchError
from workbench.model.plants import DiscreteTF

__all__ = ["ARXModel", "bls", "regressors"]


def check_orders(na, nb, delay) -> tuple[int, int, int]:
    return (checks.integer(na, "na", 0), checks.integer(nb, "nb", 0),
            checks.integer(delay, "delay", 0))


def io_signals(u, y) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.ndim != 1 or u.size < 2:
        raise WorkbenchError(f"u: expected a 1-D input record of >= 2 samples, got shape "
                             f"{u.shape}")
    if y.shape != u.shape:
        raise WorkbenchError(f"y: expected the same shape as u {u.shape}, got {y.shape}")
    if not np.all(np.isfinite(u)):
        raise WorkbenchError("u: samples must be finite")
    if not np.all(np.isfinite(y)):
        raise WorkbenchError("y: samples must be finite")
    return u, y


@dataclass(frozen=True, eq=False)
class ARXModel:
    """An estimated ARX / DARMA model ``A y(k) = B u(k - d)``.

    Attributes
    ----------
    a : ndarray, shape (na,)
        ``a_1 .. a_na`` (``A = 1 + a_1 q^-1 + ..``).
    b : ndarray, shape (nb + 1,)
        ``b_0 .. b_nb``.
    delay : int
        ``d`` (samples).
    cov : ndarray, shape (na + nb + 1, na + nb + 1)
        Covariance of ``[a, b]`` (nominal: from the residual variance and the
        regressor / Jacobian Gram matrix).
    sigma2 : float
        Residual variance estimate.
    residuals : ndarray
        Residuals of the fitted criterion (one-step equation errors for BLS; stacked
        multi-step prediction errors for LRPI).
    method : str
        ``"bls"`` or ``"lrpi"``.
    info : dict
        Method details (LRPI horizon, optimiser status, ..).
    """

    a: np.ndarray
    b: np.ndarray
    delay: int
    cov: np.ndarray
    sigma2: float
    residuals: np.ndarray
    method: str = "bls"
    info: dict = field(default_factory=dict)

    @property
    def na(self) -> int:
        """Degree of ``A``."""
        return self.a.size

    @property
    def nb(self) -> int:
        """Degree of ``B``."""
        return self.b.size - 1

    @property
    def params(self) -> np.ndarray:
        """``[a_1 .. a_na, b_0 .. b_nb]``."""
        return np.concatenate([self.a, self.b])

    def interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Normal-approximation interval of :attr:`params` from :attr:`cov`."""
        import scipy.stats

        if not (0 < level < 1):
            raise WorkbenchError(f"level: expected a probability in (0, 1), got {level!r}")
        z = scipy.stats.norm.ppf(0.5 + level / 2)
        sd = np.sqrt(np.clip(np.diag(self.cov), 0.0, None))
        return self.params - z * sd, self.params + z * sd

    def plant(self, Ts: float = 1.0) -> DiscreteTF:
        """The model as a :class:`~workbench.model.plants.DiscreteTF` in ``q^-1``."""
        num = np.concatenate([np.zeros(self.delay), self.b])
        return DiscreteTF(num, np.concatenate([[1.0], self.a]), Ts)

    def impulse(self, N: int) -> np.ndarray:
        """Pulse-response coefficients ``h_1 .. h_N``."""
        N = checks.integer(N, "N", 1)
        pulse = np.zeros(N + 1)
        pulse[0] = 1.0
        num = np.concatenate([np.zeros(self.delay), self.b])
        return scipy.signal.lfilter(num, np.concatenate([[1.0], self.a]), pulse)[1:]

    def step(self, N: int) -> np.ndarray:
        """Implied step coefficients ``S_1 .. S_N`` (``S[0]`` is ``S_1``; DESIGN.md)."""
        N = checks.integer(N, "N", 1)
        num = np.concatenate([np.zeros(self.delay), self.b])
        return scipy.signal.lfilter(num, np.concatenate([[1.0], self.a]), np.ones(N + 1))[1:]

    def simulate(self, u) -> np.ndarray:
        """Output-error simulation from rest, ``y_m = B / A q^-d u``, shape like ``u``."""
        u = np.asarray(u, dtype=float).ravel()
        num = np.concatenate([np.zeros(self.delay), self.b])
        return scipy.signal.lfilter(num, np.concatenate([[1.0], self.a]), u)


def regressors(u, y, na: int, nb: int, delay: int = 1) -> tuple[np.ndarray, np.ndarray, int]:
    """Regression matrix of the ARX equation error.

    Returns ``(Phi, target, t0)`` with rows ``phi(t)^T`` for ``t = t0 .. N-1``,
    ``phi(t) = [-y(t-1) .. -y(t-na), u(t-d) .. u(t-d-nb)]`` and ``target = y[t0:]``.
    """
    u, y = io_signals(u, y)
    na, nb, delay = check_orders(na, nb, delay)
    t0 = max(na, delay + nb)
    N = u.size
    if N - t0 < na + nb + 1:
        raise WorkbenchError(f"u: {N} samples are too few for {na + nb + 1} parameters "
                             f"(first usable sample t0 = {t0})")
    t = np.arange(t0, N)
    cols = [-y[t - i] for i in range(1, na + 1)] + [u[t - delay - j] for j in range(nb + 1)]
    return np.column_stack(cols), y[t0:], t0


def bls(u, y, na: int, nb: int, delay: int = 1) -> ARXModel:
    """Batch least-squares ARX estimate (one-step equation error), ``numpy.linalg.lstsq``.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input and output records.
    na, nb : int
        Degrees of ``A`` and ``B`` (``nb + 1`` numerator coefficients).
    delay : int
        ``d`` in ``B(q^-1) u(k - d)``.

    Returns
    -------
    ARXModel

    Examples
    --------
    >>> from workbench.identification import prbs, simulate_io
    >>> from workbench.model.plants import dtf
    >>> d = simulate_io(dtf([0.0, 0.5], [1.0, -0.5]), prbs(200, seed=0, hold=3))
    >>> est = bls(d.u, d.y, na=1, nb=1)                    # noise-free: the exact ARX model
    >>> est.a.round(6), est.b.round(6)
    (array([-0.5]), array([0.5, 0. ]))
    """
    Phi, target, t0 = regressors(u, y, na, nb, delay)
    p = Phi.shape[1]
    theta, _, rank, sv = np.linalg.lstsq(Phi, target, rcond=None)
    if rank < p:
        raise WorkbenchError(
            f"u: the regressors are rank deficient ({rank} < {p}); the input is not "
            "persistently exciting for these orders"
        )
    res = target - Phi @ theta
    dof = max(target.size - p, 1)
    sigma2 = float(res @ res) / dof
    cov = sigma2 * np.linalg.inv(Phi.T @ Phi)
    na = int(na)
    return ARXModel(a=theta[:na].copy(), b=theta[na:].copy(), delay=int(delay), cov=cov,
                    sigma2=sigma2, residuals=res, method="bls",
                    info={"t0": t0, "samples": int(target.size), "cond": float(sv[0] / sv[-1])})
