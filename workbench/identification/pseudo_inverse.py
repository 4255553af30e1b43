"""LRPI: long-range predictive identification (Shook, Mohtadi & Shah 1991; thesis sec. 3.3).

The thesis (sec. 3.3, term ``J_11``) writes the criterion as the mean squared
multi-step prediction error over the prediction horizon::

    J = 1/(#origins) sum_k sum_{j=N1}^{N2} [y(k+j) - y_hat(k+j|k)]^2

where ``y_hat(k+j|k)`` is the ``j``-step-ahead prediction of the DARMA / ARX model
``A(q^-1) y(k) = B(q^-1) u(k-d)`` (see :mod:`workbench.identification.arx`) made
at time ``k``: the model is iterated forward with the recorded inputs, measured
outputs up to ``k`` and its own predictions after ``k``::

    y_hat(t|k) = -sum_i a_i y~(t-i) + sum_l b_l u(t-d-l),
    y~(s) = y(s) for s <= k,  y~(s) = y_hat(s|k) for s > k.

The origins are ``k = t0-1 .. N-1-N2`` (``t0 = max(na, d + nb)``), the same for
every ``j``.  For ``j >= 2`` the prediction is polynomial in the parameters, so
the problem is posed as a nonlinear least-squares problem and solved with
``scipy.optimize.least_squares`` (Levenberg-Marquardt, ``method="lm"``) using the
exact Jacobian from the predictor's sensitivity recursion
``D_j = phi~_j - sum_i a_i D_(j-i)``, started at the BLS estimate.

Relation to BLS: with ``N1 = N2 = 1`` the prediction ``y_hat(k+1|k) = phi(k+1)^T p``
is linear in ``p`` and the residual set is exactly the BLS one (targets
``t = t0 .. N-1``), so LRPI reduces to equation-error least squares: the same
minimiser (the solver starts at it and stops with a zero gradient).
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

from workbench.base import checks
from workbench.base.errors import SolverError, WorkbenchError
from workbench.identification.arx import ARXModel, bls, check_orders, io_signals

__all__ = ["lrpi", "predictions"]


def _predict(p: np.ndarray, u: np.ndarray, y: np.ndarray, na: int, nb: int, d: int,
             N2: int, origins: np.ndarray, jac: bool) -> tuple[list, list]:
    """``y_hat(k+j|k)`` for ``j = 1..N2`` (one array over origins each) and their sensitivities."""
    a, b = p[:na], p[na:]
    K = origins.size
    npar = p.size
    Yh: dict[int, np.ndarray] = {}
    D: dict[int, np.ndarray] = {}
    zero = np.zeros((K, npar))

    def ytil(s: int) -> np.ndarray:
        return y[origins + s] if s <= 0 else Yh[s]

    def dtil(s: int) -> np.ndarray:
        return zero if s <= 0 else D[s]

    for j in range(1, N2 + 1):
        ycols = [ytil(j - i) for i in range(1, na + 1)]
        ucols = [u[origins + j - d - l] for l in range(nb + 1)]
        yh = np.zeros(K)
        for i in range(na):
            yh -= a[i] * ycols[i]
        for l in range(nb + 1):
            yh += b[l] * ucols[l]
        Yh[j] = yh
        if jac:
            phi = np.column_stack([-c for c in ycols] + ucols) if npar else zero
            Dj = phi.copy()
            for i in range(na):
                Dj -= a[i] * dtil(j - 1 - i)
            D[j] = Dj
    return [Yh[j] for j in range(1, N2 + 1)], [D.get(j) for j in range(1, N2 + 1)]


def _origins(N: int, na: int, nb: int, d: int, N2: int) -> np.ndarray:
    t0 = max(na, d + nb)
    return np.arange(t0 - 1, N - N2)


def predictions(model: ARXModel, u, y, N2: int) -> np.ndarray:
    """Multi-step predictions ``y_hat(k+j|k)`` of a model, shape ``(N2, #origins)``.

    Row ``j-1`` holds the ``j``-step-ahead predictions for the origins
    ``k = t0-1 .. N-1-N2`` (see the module docstring).
    """
    u, y = io_signals(u, y)
    N2 = checks.integer(N2, "N2", 1)
    origins = _origins(u.size, model.na, model.nb, model.delay, N2)
    if origins.size == 0:
        raise WorkbenchError(f"N2: horizon {N2} leaves no prediction origins in {u.size} samples")
    Yh, _ = _predict(model.params, u, y, model.na, model.nb, model.delay, N2, origins, False)
    return np.array(Yh)


def lrpi(u, y, na: int, nb: int, delay: int = 1, *, N2: int, N1: int = 1,
         xtol: float = 1e-12, ftol: float = 1e-12, gtol: float = 1e-12) -> ARXModel:
    """LRPI estimate of an ARX / DARMA model over the prediction horizon ``N1 .. N2``.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input and output records.
    na, nb, delay : int
        Degrees of ``A`` and ``B`` and the delay ``d`` (as in :func:`arx.bls`).
    N2 : int
        Prediction horizon (the thesis's Fig. 3.6 uses ``N2 = 2``).
    N1 : int
        First predicted step (default 1).
    xtol, ftol, gtol : float
        Tolerances of ``scipy.optimize.least_squares``.

    Returns
    -------
    ARXModel
        ``method = "lrpi"``; ``info`` holds ``N1``, ``N2``, the optimiser's status,
        message, number of evaluations and the criterion ``J`` (mean squared error).
        ``cov`` is the nominal ``sigma^2 (J^T J)^-1`` (multi-step errors are
        correlated, so it understates the uncertainty for ``N2 > 1``).

    Examples
    --------
    >>> from workbench.identification import prbs, simulate_io
    >>> from workbench.model.plants import dtf
    >>> d = simulate_io(dtf([0.0, 0.5], [1.0, -0.5]), prbs(200, seed=0, hold=3))
    >>> est = lrpi(d.u, d.y, 1, 1, N2=5)                   # predictions 1 .. 5 steps ahead
    >>> est.a.round(6), est.b.round(6)
    (array([-0.5]), array([0.5, 0. ]))
    """
    u, y = io_signals(u, y)
    na, nb, delay = check_orders(na, nb, delay)
    N2 = checks.integer(N2, "N2", 1)
    N1 = checks.integer(N1, "N1", 1)
    if N1 > N2:
        raise WorkbenchError(f"N1: expected N1 <= N2 = {N2}, got {N1}")
    start = bls(u, y, na, nb, delay)
    origins = _origins(u.size, na, nb, delay, N2)
    npar = na + nb + 1
    if origins.size * (N2 - N1 + 1) < npar:
        raise WorkbenchError(f"N2: horizon {N2} leaves too few prediction errors in {u.size} "
                             f"samples for {npar} parameters")
    targets = [y[origins + j] for j in range(N1, N2 + 1)]

    def resid(p):
        Yh, _ = _predict(p, u, y, na, nb, delay, N2, origins, False)
        return np.concatenate([targets[j - N1] - Yh[j - 1] for j in range(N1, N2 + 1)])

    def jacobian(p):
        _, D = _predict(p, u, y, na, nb, delay, N2, origins, True)
        return -np.vstack([D[j - 1] for j in range(N1, N2 + 1)])

    sol = scipy.optimize.least_squares(resid, start.params, jac=jacobian, method="lm",
                                       xtol=xtol, ftol=ftol, gtol=gtol)
    if not sol.success or not np.all(np.isfinite(sol.x)):
        raise SolverError(f"lrpi: least_squares did not converge ({sol.message})",
                          status=str(sol.status))
    res = sol.fun
    dof = max(res.size - npar, 1)
    sigma2 = float(res @ res) / dof
    Jm = sol.jac
    cov = sigma2 * np.linalg.pinv(Jm.T @ Jm)
    info = {
        "N1": N1, "N2": N2, "origins": int(origins.size),
        "optimizer": "scipy.optimize.least_squares(method='lm', analytic Jacobian)",
        "status": int(sol.status), "message": str(sol.message), "nfev": int(sol.nfev),
        "J": float(res @ res) / origins.size, "start": "bls",
    }
    return ARXModel(a=sol.x[:na].copy(), b=sol.x[na:].copy(), delay=delay, cov=cov,
                    sigma2=sigma2, residuals=res, method="lrpi", info=info)
