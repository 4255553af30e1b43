"""Slow-mode AR fit to the final stage of a step response (thesis sec. 2.6, 2.7).

The dual model (eq. 2.13) keeps the first ``n + 1`` step coefficients
``S_1 .. S_{n+1}`` in ``theta`` and describes the rest of the response by the AR
part ``A2(q^-1)`` of a low-order DARMA model.  Under a unit step every past
input is 1, so the final stage ``S_{n+1} .. S_N`` obeys (sec. 2.6.2)::

    S(k) = a_1 S(k-1) + .. + a_nr S(k-nr) + b,     k = n+1 .. N
    A2(q^-1) = 1 - a_1 q^-1 - .. - a_nr q^-nr,     B(q^-1) = b q^-1

(the thesis's sign convention: ``A = 1 - 0.9638 q^-1`` means ``a_1 = 0.9638``).
Only ``B(1) = b`` is identifiable from step data; ``B`` is reported as
``b q^-1``.  Three estimators (``method``):

``"ee"``
    Equation-error batch least squares (BLS): regress ``S_k`` on the *data*
    ``S_{k-1} .. S_{k-nr}, 1``; linear, solved with :func:`numpy.linalg.lstsq`.
``"oe"``
    Output-error least squares started at ``S(n) = S_n`` (the continuity
    condition of sec. 2.6.3; for ``nr > 1`` the ``nr`` anchors
    ``S_{n-nr+1} .. S_n``).  The model is *simulated* from the anchor and
    ``(a, b)`` minimise ``sum_k (S_k - S(k))^2`` over ``k = n+1 .. N``.  This is
    nonlinear in ``a``: :func:`scipy.optimize.least_squares` (Levenberg-Marquardt)
    with the exact Jacobian from the sensitivity recursion, started at the EE
    solution.  REPRODUCTION.md: this reproduces sec. 2.7 Case 2.
``"slope"``
    The constrained BLS of sec. 2.6.3 / 2.7: the EE objective with the
    continuity *and* slope conditions at the division point as linear equality
    constraints, a QP solved with cvxpy + Clarabel (posed in QR-whitened variables so
    that the solver tolerance is the accuracy of the fit).  Continuity ``S(n) = S_n``
    fixes the model's initial condition (the anchor, as for ``"oe"``); the slope
    condition ``S(n+1) - S(n) = S_{n+1} - S_n`` is then the linear row
    ``a_1 S_n + .. + a_nr S_{n+1-nr} + b = S_{n+1}``.  (Also imposing the
    backward slope would leave a first-order model no freedom at all.)

Every fit reports its *fitted step response* ``S(n+1) .. S(N)`` -- the model
simulated from the anchor -- and the output-error RMS over ``k = n+1 .. N``
(comparable across methods), beside its own equation-error RMS.

:meth:`TailFit.dual_model` builds the dual model of the fit: ``r`` from
``A2 Delta`` and ``theta = [S_1 .. S_{n+1}]`` (the data).  Note that the dual
model uses the AR part only: beyond ``n + 1`` it continues the response by
``A2 Delta S = 0`` from the data points ``S_{n+1-nr} .. S_{n+1}``, so its
steady-state gain is set by those points and ``A2``, not by ``b``.

Helpers choose the division point ``n`` (sec. 2.6.1): :func:`scan_n` fits a range
of ``n`` and returns the parameter / residual trajectories (Figs. 2.2, 2.3), and
:func:`suggest_n` the smallest ``n`` after which the AR parameters stay put.
:func:`add_noise` adds seeded zero-mean uniform (or Gaussian) noise of a given
variance.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from workbench.base import checks
from workbench.base.errors import SolverError, WorkbenchError
from workbench.model.dualmodel import DualModel

__all__ = [
    "METHODS",
    "TailFit",
    "TailScan",
    "fit_tail",
    "scan_n",
    "suggest_n",
    "add_noise",
    "simulate_tail",
]

#: Estimators accepted by :func:`fit_tail`.
METHODS: tuple[str, ...] = ("oe", "ee", "slope")

_SOLVERS = {
    "ee": "numpy.linalg.lstsq (equation-error BLS)",
    "oe": "scipy.optimize.least_squares (Levenberg-Marquardt, exact Jacobian)",
    "slope": "cvxpy + Clarabel (equality-constrained BLS, QP)",
}


@dataclass(frozen=True, eq=False)
class TailFit:
    """A fitted slow-mode DARMA model of the final stage of a step response.

    Attributes
    ----------
    A2 : ndarray, shape (order + 1,)
        ``[1, -a_1, .., -a_nr]``, coefficients of ``A2(q^-1)``.
    B : ndarray, shape (2,)
        ``[0, b]``, coefficients of ``B(q^-1) = b q^-1``.
    a : ndarray, shape (order,)
        AR coefficients ``a_1 .. a_nr`` of ``S(k) = sum_i a_i S(k-i) + b``.
    b : float
        ``B(1)``, the constant term under a unit step.
    rms : float
        Output-error RMS ``sqrt(mean_k (S_k - S(k))^2)``, ``k = n+1 .. N``, of the
        anchored simulation (same definition for every method).
    ee_rms : float
        Equation-error RMS ``sqrt(mean_k (S_k - sum_i a_i S_{k-i} - b)^2)``.
    method : str
        ``"oe"``, ``"ee"`` or ``"slope"``.
    n, N : int
        Division point and last step coefficient used; the fit covers
        ``k = n+1 .. N`` (``N - n`` points).
    order : int
        ``nr``, the order of ``A2``.
    fitted : ndarray, shape (N - n,)
        Fitted step response ``S(n+1) .. S(N)`` (anchored at the data
        ``S_{n-nr+1} .. S_n``).
    S : ndarray, shape (N,)
        The step data ``S_1 .. S_N`` the fit used (``S[0]`` is ``S_1``).
    solver : str
        Back-end used.
    status : str
        Back-end status (``"optimal"``, or the least-squares termination text).
    """

    A2: np.ndarray
    B: np.ndarray
    a: np.ndarray
    b: float
    rms: float
    ee_rms: float
    method: str
    n: int
    N: int
    order: int
    fitted: np.ndarray
    S: np.ndarray
    solver: str
    status: str

    @property
    def k(self) -> np.ndarray:
        """Sample indices ``n+1 .. N`` of :attr:`fitted`."""
        return np.arange(self.n + 1, self.N + 1)

    @property
    def gain(self) -> float:
        """Steady-state gain of the DARMA fit, ``B(1) / A2(1)`` (``inf`` if ``A2(1) = 0``)."""
        den = float(np.sum(self.A2))
        return float("inf") if den == 0 else self.b / den

    @property
    def poles(self) -> np.ndarray:
        """Roots of ``z^nr A2(z^-1)``, the fitted slow poles (z-plane)."""
        return np.roots(self.A2).astype(complex)

    def residuals(self) -> np.ndarray:
        """Output errors ``S_k - S(k)``, ``k = n+1 .. N``."""
        return self.S[self.n: self.N] - self.fitted

    def dual_model(self, Ts: float | None = None, **kw):
        """The dual model of this fit (eq. 2.13): ``r`` from ``A2 Delta``, ``theta = S_1..S_{n+1}``.

        Parameters
        ----------
        Ts : float, optional
            Sampling interval kept by the model (time axes).
        **kw
            Passed to :meth:`workbench.model.dualmodel.DualModel.from_A2`
            (e.g. ``steady_state=True``).

        Returns
        -------
        DualModel
            ``n + 1`` prediction states; its step response equals the data up to
            ``S_{n+1}`` and continues with ``A2 Delta S = 0`` beyond.
        """

        return DualModel.from_A2(self.S[: self.n + 1], self.n, self.A2, Ts=Ts, **kw)

    def to_dict(self) -> dict:
        """Plain summary (JSON-able with :mod:`workbench.base.jsonify`)."""
        return {
            "method": self.method, "n": self.n, "N": self.N, "order": self.order,
            "A2": self.A2.tolist(), "B": self.B.tolist(), "a": self.a.tolist(), "b": self.b,
            "rms": self.rms, "ee_rms": self.ee_rms, "gain": self.gain,
            "solver": self.solver, "status": self.status,
        }


# ------------------------------------------------------------------------ input checks


def _check_S(S) -> np.ndarray:
    arr = np.asarray(S, dtype=float)
    if arr.ndim == 3 and arr.shape[1:] == (1, 1):
        arr = arr[:, 0, 0]
    if arr.ndim != 1 or arr.size == 0:
        raise WorkbenchError(
            f"S: expected SISO step coefficients S_1 .. S_N of shape (N,), got {np.shape(S)}"
        )
    if not np.all(np.isfinite(arr)):
        raise WorkbenchError("S: step coefficients must be finite")
    return arr


def _check_args(S, n, order, method, N) -> tuple[np.ndarray, int, int, str, int]:
    S = _check_S(S)
    order = checks.integer(order, "order", 1)
    n = checks.integer(n, "n", order)
    checks.choice(method, "method", METHODS)
    N = S.size if N is None else checks.integer(N, "N", 1)
    if N > S.size:
        raise WorkbenchError(f"N: {N} exceeds the {S.size} step coefficients given in S")
    # order + 1 parameters; the slope constraint takes one degree of freedom
    need = order + 1 + (method == "slope")
    if N - n < need:
        raise WorkbenchError(
            f"N: the final stage k = n+1..N has {N - n} points (n = {n}, N = {N}); "
            f"method {method!r} with order {order} needs at least {need}"
        )
    return S, n, order, method, N


# ------------------------------------------------------------------------- the model


def _regressors(S: np.ndarray, n: int, N: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """EE regression ``S_k = [S_{k-1} .. S_{k-nr}, 1] (a, b)``, ``k = n+1 .. N`` (0-based S)."""
    k = np.arange(n + 1, N + 1)
    cols = [S[k - 1 - i] for i in range(1, order + 1)]
    Phi = np.column_stack(cols + [np.ones(k.size)])
    return Phi, S[n:N]


def simulate_tail(a, b: float, anchor, steps: int) -> np.ndarray:
    """Step response of ``S(k) = sum_i a_i S(k-i) + b`` continued from ``anchor``.

    Parameters
    ----------
    a : array_like, shape (nr,)
        AR coefficients ``a_1 .. a_nr``.
    b : float
        Constant term ``B(1)`` (unit-step input).
    anchor : array_like, shape (nr,)
        Initial values ``[S(n-nr+1), .., S(n)]`` (oldest first).
    steps : int
        Number of samples to produce, ``S(n+1) .. S(n+steps)``.

    Returns
    -------
    ndarray, shape (steps,)
    """
    a = np.atleast_1d(np.asarray(a, dtype=float))
    anchor = np.atleast_1d(np.asarray(anchor, dtype=float))
    if anchor.size != a.size:
        raise WorkbenchError(f"anchor: expected {a.size} initial values, got {anchor.size}")
    den = np.concatenate([[1.0], -a])
    zi = scipy.signal.lfiltic([1.0], den, anchor[::-1])
    return scipy.signal.lfilter([1.0], den, np.full(steps, float(b)), zi=zi)[0]


def _oe_residual_and_jac(p: np.ndarray, anchor: np.ndarray, y: np.ndarray):
    """Output errors ``S(k) - S_k`` and their exact Jacobian.

    The sensitivities obey the same recursion as the model:
    ``A2 dS(k)/da_j = S(k-j)`` and ``A2 dS(k)/db = 1`` with zero initial values
    (the anchors are data), so every column is one :func:`scipy.signal.lfilter`.
    """
    nr = p.size - 1
    a, b = p[:nr], p[nr]
    m = y.size
    yh = simulate_tail(a, b, anchor, m)
    ext = np.concatenate([anchor, yh])  # S(n-nr+1) .. S(N)
    den = np.concatenate([[1.0], -a])
    J = np.empty((m, nr + 1))
    for j in range(1, nr + 1):
        J[:, j - 1] = scipy.signal.lfilter([1.0], den, ext[nr - j: nr - j + m])
    J[:, nr] = scipy.signal.lfilter([1.0], den, np.ones(m))
    return yh - y, J


def _fit_ee(S, n, N, order):
    Phi, y = _regressors(S, n, N, order)
    p, *_ = np.linalg.lstsq(Phi, y, rcond=None)
    return p, "optimal"


def _fit_oe(S, n, N, order):
    p0, _ = _fit_ee(S, n, N, order)
    anchor = S[n - order: n]
    y = S[n:N]

    def fun(p):
        return _oe_residual_and_jac(p, anchor, y)[0]

    def jac(p):
        return _oe_residual_and_jac(p, anchor, y)[1]

    res = scipy.optimize.least_squares(
        fun, p0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000
    )
    if res.status <= 0 or not np.all(np.isfinite(res.x)):
        raise SolverError(f"fit_tail(method='oe'): least_squares failed: {res.message}",
                          status=str(res.status))
    return res.x, str(res.message)


def _fit_slope(S, n, N, order):
    """Equality-constrained BLS as a QP (cvxpy + Clarabel), preconditioned by a QR step.

    ``min ||Phi p - y||^2  s.t.  g^T p = S_{n+1}`` is posed in the whitened
    variable ``w = R (p - p_ls)`` (``Phi = Q R``, ``p_ls`` the unconstrained
    solution), where it reads ``min ||w||^2  s.t.  (R^-T g)^T w = c`` -- the same
    QP, but with condition number 1, so the solver's tolerance is the accuracy
    of ``w`` (the regressors ``S_{k-1} .. S_{k-nr}`` are nearly collinear).
    """
    import cvxpy as cp

    Phi, y = _regressors(S, n, N, order)
    Q, R = np.linalg.qr(Phi)
    p_ls = scipy.linalg.solve_triangular(R, Q.T @ y)
    # slope row: a_1 S_n + .. + a_nr S_{n+1-nr} + b = S_{n+1}  (0-based: S[n-1] is S_n)
    g = np.concatenate([S[n - 1 - np.arange(order)], [1.0]])
    h = scipy.linalg.solve_triangular(R, g, trans="T")
    c = float(S[n] - g @ p_ls)
    hn = float(np.linalg.norm(h))
    w = cp.Variable(order + 1)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(w)), [(h / hn) @ w == c / hn])
    try:
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-14, tol_gap_rel=1e-14, tol_feas=1e-14)
    except cp.error.SolverError as exc:  # pragma: no cover - back-end failure
        raise SolverError(f"fit_tail(method='slope'): Clarabel failed: {exc}") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or w.value is None:
        raise SolverError(
            f"fit_tail(method='slope'): Clarabel returned status {prob.status!r}",
            status=str(prob.status),
        )
    return p_ls + scipy.linalg.solve_triangular(R, w.value), str(prob.status)


_FITTERS = {"ee": _fit_ee, "oe": _fit_oe, "slope": _fit_slope}


def fit_tail(S, n: int, order: int = 1, method: str = "oe", N: int | None = None) -> TailFit:
    """Fit the slow AR model ``A2`` (and ``B``) to ``S_{n+1} .. S_N`` (sec. 2.6).

    Parameters
    ----------
    S : array_like, shape (N_data,)
        Unit-step coefficients ``S_1 .. S_{N_data}`` (``S[0]`` is ``S_1``; the
        output of ``plant.step(N)``), possibly noisy.
    n : int
        Division point (sec. 2.6.1), ``n >= order``: the dual model keeps
        ``S_1 .. S_{n+1}``, the fit covers ``k = n+1 .. N``.
    order : int
        ``nr``, the order of ``A2``.
    method : {"oe", "ee", "slope"}
        Estimator (module docstring).
    N : int, optional
        Last coefficient used (default: all of ``S``).

    Returns
    -------
    TailFit

    Raises
    ------
    WorkbenchError
        Bad ``S``, ``n``, ``order``, ``method`` or ``N`` (the message names it).
    SolverError
        The back-end failed (its status is carried).

    Examples
    --------
    >>> from workbench.model.plants import dtf
    >>> fit = fit_tail(dtf([0.0, 0.5], [1.0, -0.5]).step(30), n=4)    # A2 = 1 - 0.5 q^-1
    >>> fit.A2.round(6), round(fit.b, 6)
    (array([ 1. , -0.5]), 0.5)
    """
    S, n, order, method, N = _check_args(S, n, order, method, N)
    Phi, y = _regressors(S, n, N, order)
    rank = int(np.linalg.matrix_rank(Phi))
    if rank < order + 1:
        raise WorkbenchError(
            f"S: the final stage S_{n + 1}..S_{N} does not determine an order-{order} model "
            f"(regressor rank {rank} < {order + 1}); use a lower order or an earlier n"
        )
    p, status = _FITTERS[method](S, n, N, order)
    a, b = np.array(p[:order], dtype=float), float(p[order])
    anchor = S[n - order: n]
    fitted = simulate_tail(a, b, anchor, N - n)
    ee = y - Phi @ np.concatenate([a, [b]])
    oe = S[n:N] - fitted
    return TailFit(
        A2=np.concatenate([[1.0], -a]),
        B=np.array([0.0, b]),
        a=a,
        b=b,
        rms=float(np.sqrt(np.mean(oe**2))),
        ee_rms=float(np.sqrt(np.mean(ee**2))),
        method=method,
        n=n,
        N=N,
        order=order,
        fitted=fitted,
        S=S[:N].copy(),
        solver=_SOLVERS[method],
        status=status,
    )


# ------------------------------------------------------------------- division point n


@dataclass(frozen=True, eq=False)
class TailScan:
    """Fits over a range of division points (the trajectories of Figs. 2.2, 2.3).

    Attributes
    ----------
    n : ndarray of int, shape (m,)
        Division points scanned.
    a : ndarray, shape (m, order)
        AR coefficients per ``n``.
    b : ndarray, shape (m,)
    rms, ee_rms : ndarray, shape (m,)
        Output- and equation-error RMS per ``n``.
    method : str
    order : int
    N : int
    fits : tuple of TailFit
    """

    n: np.ndarray
    a: np.ndarray
    b: np.ndarray
    rms: np.ndarray
    ee_rms: np.ndarray
    method: str
    order: int
    N: int
    fits: tuple[TailFit, ...]

    def at(self, n: int) -> TailFit:
        """The fit at division point ``n`` (``KeyError`` if not scanned)."""
        idx = np.flatnonzero(self.n == n)
        if not idx.size:
            raise KeyError(n)
        return self.fits[int(idx[0])]


def scan_n(S, n_values: Iterable[int], order: int = 1, method: str = "oe",
           N: int | None = None) -> TailScan:
    """Fit :func:`fit_tail` for every division point in ``n_values``.

    Parameters
    ----------
    S : array_like, shape (N_data,)
        Step coefficients (``S[0]`` is ``S_1``).
    n_values : iterable of int
        Division points, each ``>= order`` and leaving enough points before ``N``.
    order, method, N
        As in :func:`fit_tail`.

    Returns
    -------
    TailScan
    """
    ns = [int(v) for v in n_values]
    if not ns:
        raise WorkbenchError("n_values: expected at least one division point")
    fits = tuple(fit_tail(S, n, order=order, method=method, N=N) for n in ns)
    return TailScan(
        n=np.array(ns, dtype=int),
        a=np.array([f.a for f in fits]),
        b=np.array([f.b for f in fits]),
        rms=np.array([f.rms for f in fits]),
        ee_rms=np.array([f.ee_rms for f in fits]),
        method=fits[0].method,
        order=fits[0].order,
        N=fits[0].N,
        fits=fits,
    )


def suggest_n(scan: TailScan, rtol: float = 1e-3, window: int | None = None) -> int | None:
    """Smallest scanned ``n`` from which the AR parameters have stabilised.

    The AR part is what the dual model uses (sec. 2.6.4), so only ``a`` is
    tested: ``n_i`` qualifies when every ``a_j`` at the following scanned points
    (the next ``window`` points, or all remaining ones for ``window=None``)
    stays within ``rtol`` (relative to ``max(|a_j(n_i)|, 1e-12)``) of its value
    at ``n_i``.

    Parameters
    ----------
    scan : TailScan
        From :func:`scan_n` (increasing ``n``).
    rtol : float
        Relative band.
    window : int, optional
        Number of scanned points (including ``n_i``) that must stay in the band;
        default all remaining points of the scan.

    Returns
    -------
    int or None
        The suggested ``n``, or ``None`` when no point of the scan qualifies
        (with ``window=None`` the last scanned point, which has nothing to be
        compared with, never does).

    Examples
    --------
    >>> from workbench.model.plants import dtf
    >>> S = dtf([0.0, 0.5], [1.0, -0.5]).step(40)
    >>> suggest_n(scan_n(S, range(2, 12)))                # every n fits the first-order tail
    2
    """
    if not (rtol > 0):
        raise WorkbenchError(f"rtol: expected a positive tolerance, got {rtol!r}")
    if window is not None:
        window = checks.integer(window, "window", 1)
    if np.any(np.diff(scan.n) <= 0):
        raise WorkbenchError("scan: expected increasing division points")
    a = scan.a
    m = a.shape[0]
    for i in range(m - 1 if window is None else m):
        stop = m if window is None else i + window
        if stop > m:
            break
        ref = np.maximum(np.abs(a[i]), 1e-12)
        if np.all(np.abs(a[i:stop] - a[i]) <= rtol * ref):
            return int(scan.n[i])
    return None


# ----------------------------------------------------------------------------- noise


def add_noise(S, variance: float, seed: int, dist: str = "uniform") -> np.ndarray:
    """``S`` plus seeded zero-mean noise of the given variance (sec. 2.6.4, Fig. 2.3).

    Parameters
    ----------
    S : array_like
        Step coefficients.
    variance : float
        Noise variance ``>= 0`` (output units squared).  Uniform noise of
        variance ``v`` is uniform on ``[-sqrt(3 v), sqrt(3 v)]``.
    seed : int
        Seed of :func:`numpy.random.default_rng`.
    dist : {"uniform", "normal"}

    Returns
    -------
    ndarray, same shape as ``S``
    """
    S = np.asarray(S, dtype=float)
    if not np.isfinite(variance) or variance < 0:
        raise WorkbenchError(f"variance: expected a finite value >= 0, got {variance!r}")
    seed = checks.integer(seed, "seed", None)
    checks.choice(dist, "dist", ("uniform", "normal"))
    rng = np.random.default_rng(int(seed))
    if dist == "uniform":
        h = np.sqrt(3.0 * variance)
        noise = rng.uniform(-h, h, size=S.shape)
    elif dist == "normal":
        noise = rng.normal(0.0, np.sqrt(variance), size=S.shape)
    else:
        raise WorkbenchError(f"dist: expected 'uniform' or 'normal', got {dist!r}")
    return S + noise
