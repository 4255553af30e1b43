"""State observers of the dual model (thesis sec. 2.7 and ch. 5, eqs. 5.14-5.23).

Form.  Every gain here is the ``K`` of the two-stage observer of eq. 5.15, the
form :func:`workbench.simulation.loop.simulate` runs for a gain matrix::

    X^(k)  = Phi X*(k-1) + theta du(k-1)                  (model prediction)
    X*(k)  = X^(k) + K (Y(k) - H X^(k))                    (output correction)

With the disturbance model of eq. 5.14, ``X(k) = Phi X(k-1) + theta du(k-1) +
T dw(k-1)``, ``Y = H X + v``, the estimation error ``Xbar = X - X*`` obeys
(eq. 5.18)::

    Xbar(k) = (I - K H) Phi Xbar(k-1) + (I - K H) T dw(k-1)

Gains (``nx x ny``; MIMO models are handled per output block, ``Phi`` being
block diagonal and ``H`` selecting each block's first state):

=============  ==================================================  ===========
kind           gain                                                thesis
=============  ==================================================  ===========
``none``       ``K = 0`` (open-loop model)
``dmc``        ``K = [1 .. 1]``                                    sec. 5.4.2
``lee_morari`` ``K = f_a [1 .. 1] + f_b [0, 1, .., n]``            sec. 5.4.2
``kalman``     ``K = P H^T (H P H^T + V)^-1``, ``P`` from the DARE  eq. 5.16
``deadbeat``   ``k_1 = 1, k_(i+1) = sum_j r_(j+1) k_(i-j)``         eq. 5.21
``beta``       ``K = 1 + beta (K_db - 1)``                         sec. 5.5.2
``nfb``        ``[k_1 .. k_NFB, k_NFB, .., k_NFB]``                 sec. 5.5.1
``integrator`` deadbeat gain with ``D2`` replaced by ``1 - q^-1``  sec. 5.5.3
=============  ==================================================  ===========

Characteristic polynomial (eq. 5.20).  ``(I - K H) Phi`` and
``Phi (I - K H) = Phi - (Phi K) H`` have the same characteristic polynomial; the
latter is a predictor-form observer on the upper-shift ``Phi`` whose polynomial
follows from the structure alone.  With ``L = Phi K`` (so ``L_i = k_(i+1)`` for
``i <= n``) and ``L_0 = 1``, per output block of ``m = n + 1`` states::

    det(z I - (I - K H) Phi) = z^m + sum_(i=1..m) c_i z^(m-i),
    c_i = L_i - sum_(j=1..i) r_j L_(i-j)

which is eq. 5.20 (``c_i = k_(i+1) - sum_(j=0..i-1) r_(j+1) k_(i-j)`` with
``k_1`` read as 1) plus the constant term ``c_m = r_m (k_1 - 1)`` that eq. 5.20
omits; it vanishes unless the last row is full (``nr = n + 1``) and
``k_1 != 1``.  A steady-state state (eq. 2.14) adds the unobservable pole 1.

Exact poles.  ``(I - K H) Phi`` keeps ``Phi``'s nilpotent shift structure: the
deadbeat gain makes it nilpotent of index ``n + 1``, and ``numpy.linalg.eigvals``
then reports a ring of spurious poles of modulus about ``eps^(1/(n+1))``
(0.1-0.3).  :func:`observer_poles` computes the poles from the coefficients
``c_i`` instead: each is evaluated with compensated summation, a coefficient
whose modulus is below ``tol`` times the sum of the moduli of its terms is a
structural zero (it is zero in exact arithmetic for the intended gain), the
trailing zeros are factored out as roots at the origin and only the remaining,
low-degree polynomial is solved.  The naive ``eigvals`` are always kept beside.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from workbench.base import checks
from workbench.base.errors import SolverError, WorkbenchError
from workbench.base.roots import polynomial_roots_many
from workbench.base.spectra import MARGINAL_TOL, PoleResult, sort_poles, verdict
from workbench.model.deadtime import undelayed
from workbench.model.dualmodel import DualModel

__all__ = [
    "KINDS",
    "STRUCTURAL_TOL",
    "ObserverPoles",
    "dmc",
    "deadbeat",
    "lee_morari",
    "riccati",
    "kalman",
    "beta",
    "nfb",
    "integrator_model",
    "integrator",
    "observer_gain",
    "error_dynamics",
    "characteristic_polynomial",
    "observer_poles",
    "observer_poles_many",
    "noise_propagation",
    "ObserverPoleSummary",
    "ObserverReport",
    "observer_report",
]

KINDS: tuple[str, ...] = (
    "none", "dmc", "lee_morari", "kalman", "deadbeat", "beta", "nfb", "integrator",
)
"""Observer kinds :func:`observer_gain` knows."""

STRUCTURAL_TOL = 1e-10
"""Default relative tolerance below which a coefficient ``c_i`` of eq. 5.20 is a structural zero."""


# ----------------------------------------------------------------------------- helpers
def _ar_impulse(r: np.ndarray, m: int) -> np.ndarray:
    """``k_1 .. k_m`` with ``k_1 = 1`` and ``k_(i+1) = sum_j r_j k_(i+1-j)`` (eq. 5.21)."""
    k = np.zeros(m)
    for i in range(m):
        acc = 1.0 if i == 0 else 0.0
        for j, rj in enumerate(r, start=1):
            if i - j >= 0:
                acc += rj * k[i - j]
        k[i] = acc
    return k


def _check_model(model) -> DualModel:
    """``model`` on states that start at ``Ym(k|k)``.

    A dead-time shift ``d > 0`` (eq. 2.15) becomes ``d`` shift states in front of each
    block (:func:`workbench.model.deadtime.undelayed`, the same plant model), so every
    observer here is designed -- and its gain sized ``(nx + sum d) x ny`` -- on those states;
    :func:`workbench.simulation.loop.simulate` and the loop analyses accept such a gain with the
    ``d > 0`` design.
    """
    if not isinstance(model, DualModel):
        raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
    if any(model.d):
        return undelayed(model)
    return model


def _check_gain(model: DualModel, K, name: str = "K") -> np.ndarray:
    """An observer gain as an ``nx x ny`` matrix (a flat vector for SISO models)."""
    try:
        column = model.ny == 1 and np.ndim(K) == 1
    except ValueError:  # ragged: checks.matrix says so
        column = False
    if column:
        K = np.reshape(K, (-1, 1))  # a SISO gain given as a vector is a column
    return checks.matrix(K, name, (model.nx, model.ny))


def _fraction(value, name: str) -> float:
    """A real scalar in ``[0, 1]``."""
    return checks.real(value, name, lo=0.0, hi=1.0)


def _slow_polynomial(r: np.ndarray, form: str) -> np.ndarray:
    """``A2`` from the last-row coefficients (``r`` holds ``A2 Delta`` or ``A2``)."""
    poly = np.concatenate([[1.0], -r])
    if form == "absolute":
        return poly
    # divide A2 Delta by Delta = 1 - q^-1 (exact: A2 Delta has a root at q = 1)
    q, rem = np.polynomial.polynomial.polydiv(poly, [1.0, -1.0])
    if np.max(np.abs(rem), initial=0.0) > 1e-9 * max(1.0, np.max(np.abs(poly))):
        raise WorkbenchError("model: the last row is not of the form A2 Delta (eq. 2.13)")
    return np.asarray(q, dtype=float)


# ----------------------------------------------------------------------------- gains
def dmc(model: DualModel) -> np.ndarray:
    """The DMC observer ``K = [1 .. 1]^T`` per output block (sec. 5.4.2, Table 5.1).

    Output-bias correction of every prediction: the innovation is added to all
    states alike.  Equals ``simulate(..., observer="dmc")`` for ``d = 0`` because
    ``Phi 1 = 1`` for every incremental dual model.  By Lemma 5.1 its observer
    poles are the roots of the slow polynomial ``A2`` (plus zeros).

    Parameters
    ----------
    model : DualModel
        With ``d = 0``.

    Returns
    -------
    ndarray, shape (nx, ny)

    Examples
    --------
    >>> from workbench.model.dualmodel import DualModel
    >>> from workbench.model.plants import dtf
    >>> m = DualModel.from_plant(dtf([0.0, 0.5], [1.0, -0.5]), n=3, slow="exact")
    >>> dmc(m).ravel()
    array([1., 1., 1., 1.])
    """
    model = _check_model(model)
    K = np.zeros((model.nx, model.ny))
    for j, blk in enumerate(model.blocks):
        K[blk, j] = 1.0
    return K


def deadbeat(model: DualModel) -> np.ndarray:
    """Deadbeat pole-placement gain ``K_db`` (Qi & Fisher 1993; eq. 5.21).

    All coefficients of eq. 5.20 are set to zero, which gives the recursion::

        k_1 = 1,   k_(i+1) = sum_(j=0..i-1) r_(j+1) k_(i-j),   i = 1 .. n

    (``r_j = 0`` for ``j > nr``): the impulse response of ``1 / (A2 Delta)``
    (incremental form) or ``1 / A2`` (absolute form), equal to the last column
    of ``Phi^n`` (Ackermann's formula with the identity observability matrix of
    eq. 2.17).  ``(I - K H) Phi`` is then nilpotent on the prediction states: the
    error vanishes after ``n + 1`` samples.  For a DMC model (``r_1 = 1``) this is
    ``[1 .. 1]``; for an integrating one (``r = [2, -1]``) ``[1, 2, .., n + 1]``.

    A steady-state state (eq. 2.14) is unobservable (no prediction depends on
    it), so its eigenvalue 1 stays; its gain is set to ``1 / A2(1)``, the limit
    of ``k_i``, so that a state whose steady-state entry equals the limit of its
    predictions stays so after the correction.  This needs a stable ``A2``.

    Parameters
    ----------
    model : DualModel
        Incremental (eq. 2.13) or absolute-input (eq. 2.16) form, SISO or MIMO,
        with ``d = 0``.

    Returns
    -------
    ndarray, shape (nx, ny)

    Raises
    ------
    WorkbenchError
        Not a dual model, a dead-time shift ``d > 0``, or a steady-state state
        with an unstable / integrating slow polynomial.

    Examples
    --------
    >>> from workbench.model.dualmodel import DualModel
    >>> from workbench.model.plants import dtf
    >>> m = DualModel.from_plant(dtf([0.0, 0.5], [1.0, -0.5]), n=3, slow="exact")
    >>> deadbeat(m).ravel()                                # k_1 = 1, k_(i+1) = sum r_(j+1) k_(i-j)
    array([1.   , 1.5  , 1.75 , 1.875])
    >>> float(observer_poles(m, deadbeat(m)).spectral_radius)
    0.0
    """
    model = _check_model(model)
    K = np.zeros((model.nx, model.ny))
    for j in range(model.ny):
        rows = model.prediction_rows(j)
        r = np.asarray(model.r[j], dtype=float)
        K[rows, j] = _ar_impulse(r, model.n[j] + 1)
        if model.steady_state:
            A2 = _slow_polynomial(r, model.form)
            roots = np.roots(A2) if A2.size > 1 else np.zeros(0)
            if roots.size and np.max(np.abs(roots)) >= 1.0:
                raise WorkbenchError(
                    f"model: output {j} has a steady-state state (eq. 2.14) but an unstable or "
                    f"integrating slow polynomial A2 = {np.round(A2, 6).tolist()}; its "
                    "steady state is undefined"
                )
            K[model.ss_index(j), j] = 1.0 / float(np.sum(A2))
    return K


def lee_morari(model: DualModel, f: float, fb: float = 0.0) -> np.ndarray:
    """Lee-Morari gain ``K = f_a [1 .. 1]^T + f_b [0, 1, .., n]^T`` (sec. 5.4.2).

    The Kalman filter of the step-type disturbance model ``T = [1 .. 1]``
    (``T Delta = [0 .. 0 1]``) with white ``dw``: ``f`` (``f_b = 0``) for open-loop
    stable processes, ``f_a = f, f_b = fb`` for integrating ones.  The scalars
    depend on the signal-to-noise ratio and are tuning parameters in ``[0, 1]``.
    On a DMC model (``A2 = 1``) the observer pole is ``1 - f`` (Table 5.1).

    Parameters
    ----------
    model : DualModel
        With ``d = 0``; ``fb != 0`` needs a model without steady-state state.
    f : float
        ``f`` (``f_a``), in ``[0, 1]``.
    fb : float
        ``f_b``, in ``[0, 1]``.

    Returns
    -------
    ndarray, shape (nx, ny)

    Examples
    --------
    >>> from workbench.model.dualmodel import DualModel
    >>> m = DualModel.dmc([0.5, 0.75, 0.875, 0.9375], n=3)
    >>> lee_morari(m, 0.5).ravel()
    array([0.5, 0.5, 0.5, 0.5])
    """
    model = _check_model(model)
    fa = _fraction(f, "f")
    fbv = _fraction(fb, "fb")
    if fbv and model.steady_state:
        raise WorkbenchError("fb: the ramp term has no limit for a steady-state state (eq. 2.14)")
    K = fa * dmc(model)
    for j in range(model.ny):
        rows = model.prediction_rows(j)
        K[rows, j] += fbv * np.arange(model.n[j] + 1, dtype=float)
    return K


def _noise_input(model: DualModel, T, name: str = "T") -> np.ndarray:
    """The disturbance input vector(s) ``T`` (``nx x nw``); default ``[1 .. 1]`` per output."""
    if T is None:
        return dmc(model)
    try:
        Tm = np.asarray(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"{name}: expected a numeric vector or matrix, got {T!r}") from exc
    if Tm.ndim == 1:
        Tm = Tm[:, None]
    if Tm.ndim != 2 or Tm.shape[0] != model.nx or Tm.shape[1] == 0:
        raise WorkbenchError(
            f"{name}: expected {model.nx} rows (one per state; shape (nx,) or (nx, nw)), "
            f"got shape {np.shape(T)}"
        )
    if not np.all(np.isfinite(Tm)):
        raise WorkbenchError(f"{name}: entries must be finite")
    return Tm


def _covariance(value, size: int, name: str) -> np.ndarray:
    """A symmetric covariance: scalar (times identity), a diagonal, or a full matrix."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"{name}: expected a covariance, got {value!r}") from exc
    if arr.ndim == 0:
        arr = arr * np.eye(size)
    elif arr.ndim == 1 and arr.size == size:
        arr = np.diag(arr)
    if arr.shape != (size, size):
        raise WorkbenchError(f"{name}: expected a scalar or a {size} x {size} covariance, "
                             f"got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)) or not np.allclose(arr, arr.T):
        raise WorkbenchError(f"{name}: expected a finite symmetric covariance")
    return arr


def riccati(model: DualModel, T=None, W=1.0, V=1.0) -> np.ndarray:
    """Stationary a-priori error covariance ``P`` of the Kalman filter (eq. 5.16).

    Solves ``P = Phi P Phi^T - Phi P H^T (H P H^T + V)^-1 H P Phi^T + T W T^T``
    with :func:`scipy.linalg.solve_discrete_are` (no hand-written iteration).
    Noise model (eq. 5.14): ``X(k) = Phi X(k-1) + theta du(k-1) + T dw(k-1)``,
    ``Y(k) = H X(k) + v(k)`` with white ``dw`` (covariance ``W``) and white ``v``
    (covariance ``V``); ``T`` holds the disturbance's step coefficients (the
    default ``[1 .. 1]`` per output is the step-type model of Lee and Morari).

    Parameters
    ----------
    model : DualModel
        With ``d = 0`` and without steady-state state (its eigenvalue-1 mode is
        unobservable, so the equation has no stabilising solution).
    T : array_like, shape (nx,) or (nx, nw), optional
    W : float or array_like (nw x nw)
        Covariance of ``dw``; a scalar means ``W I``.
    V : float or array_like (ny x ny)
        Covariance of ``v``, positive definite.

    Returns
    -------
    ndarray, shape (nx, nx)

    Raises
    ------
    WorkbenchError
        Bad input (the message names the argument).
    SolverError
        The Riccati equation has no stabilising solution for this noise model
        (e.g. a mode on or outside the unit circle that ``T`` does not excite; the
        solution scipy returns is checked: ``(I - K H) Phi`` must have spectral
        radius below ``1 - MARGINAL_TOL``, :data:`workbench.base.tol.MARGINAL_TOL`).
    """
    model = _check_model(model)
    if model.steady_state:
        raise WorkbenchError(
            "model: the steady-state state (eq. 2.14) is an unobservable mode at 1; the "
            "Riccati equation of eq. 5.16 has no stabilising solution (build without it)"
        )
    Tm = _noise_input(model, T)
    Wm = _covariance(W, Tm.shape[1], "W")
    Vm = _covariance(V, model.ny, "V")
    if np.min(np.linalg.eigvalsh(Wm)) < 0:
        raise WorkbenchError("W: expected a positive semi-definite covariance")
    if np.min(np.linalg.eigvalsh(Vm)) <= 0:
        raise WorkbenchError("V: expected a positive definite measurement-noise covariance")
    Q = Tm @ Wm @ Tm.T
    try:
        P = scipy.linalg.solve_discrete_are(model.Phi.T, model.H.T, Q, Vm)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(f"kalman: the Riccati equation (eq. 5.16) has no stabilising "
                          f"solution for this T, W, V: {exc}", status="no-solution") from exc
    if not np.all(np.isfinite(P)):
        raise SolverError("kalman: the Riccati solver returned non-finite values",
                          status="no-solution")
    P = 0.5 * (P + P.T)
    # scipy does not certify that the solution is the stabilising one: check the filter.
    # The modes near |z| = 1 are simple and well separated from the rounding cluster at 0,
    # so eigvals is reliable for this test (exact poles: observer_poles).
    K = np.linalg.solve(model.H @ P @ model.H.T + Vm, model.H @ P).T
    rho = float(np.max(np.abs(np.linalg.eigvals(error_dynamics(model, K)))))
    if rho >= 1.0 - MARGINAL_TOL:
        raise SolverError(
            f"kalman: the Riccati solution does not stabilise the filter (spectral radius of "
            f"(I - K H) Phi = {rho:.6g}); a mode on or outside the unit circle is not excited "
            "by T (choose T so that every such mode is driven by the noise)",
            status="not-stabilising")
    return P


def kalman(model: DualModel, T=None, W=1.0, V=1.0) -> np.ndarray:
    """Stationary Kalman filter gain ``K = P H^T (H P H^T + V)^-1`` (eq. 5.16).

    ``P`` is the solution of :func:`riccati` (same arguments and noise model).
    For the step-type model ``T = [1 .. 1]`` on a DMC model it is the Lee-Morari
    gain ``f [1 .. 1]`` with ``f = p / (p + V)``, ``p = (W + sqrt(W^2 + 4 W V)) / 2``.

    Returns
    -------
    ndarray, shape (nx, ny)

    Examples
    --------
    >>> from workbench.model.dualmodel import DualModel
    >>> m = DualModel.dmc([0.5, 0.75, 0.875, 0.9375], n=3)
    >>> kalman(m, W=1.0, V=1.0).ravel().round(4)           # f = p / (p + V), p = (1 + sqrt 5) / 2
    array([0.618, 0.618, 0.618, 0.618])
    """
    P = riccati(model, T, W, V)
    Vm = _covariance(V, model.ny, "V")
    H = model.H
    return np.linalg.solve(H @ P @ H.T + Vm, H @ P).T


def beta(model: DualModel, beta: float, *, K0=None, K1=None) -> np.ndarray:
    """The beta-observer ``K = 1 + beta (K_db - 1)`` (sec. 5.5.2, Table 5.1).

    ``k_j = (1 - beta) + beta k_j^db``: ``beta = 0`` is the DMC observer,
    ``beta = 1`` the deadbeat one.  For ``A2 = 1 + r2 q^-1`` the observer has one
    pole at ``-(1 - beta) r2`` and the rest at 0; in general its characteristic
    polynomial is ``z^(n+1) [beta + (1 - beta) A2(z^-1)]``.  With ``K0``/``K1``
    given, the interpolation ``K0 + beta (K1 - K0)`` of Lemma 5.2.

    Parameters
    ----------
    model : DualModel
        With ``d = 0``.
    beta : float or sequence of float
        Rotating factor in ``[0, 1]`` (a sequence: the gains of each, stacked).
    K0, K1 : array_like (nx x ny), optional
        End points (default :func:`dmc` and :func:`deadbeat`).

    Returns
    -------
    ndarray, shape (nx, ny) (or (len(beta), nx, ny))
    """
    model = _check_model(model)
    many = isinstance(beta, (list, tuple, np.ndarray))
    b = np.array([_fraction(x, "beta") for x in beta])[:, None, None] if many else \
        _fraction(beta, "beta")
    G0 = dmc(model) if K0 is None else _check_gain(model, K0, "K0")
    G1 = deadbeat(model) if K1 is None else _check_gain(model, K1, "K1")
    return G0 + b * (G1 - G0)


def nfb(model: DualModel, N_FB: int, K=None) -> np.ndarray:
    """Feedback-horizon gain ``[k_1 .. k_NFB, k_NFB, .., k_NFB]^T`` (sec. 5.5.1).

    The first ``N_FB`` entries of the base gain are kept and the remaining
    predictions (and a steady-state state) get ``k_NFB``.  With the deadbeat base
    and ``A2 = 1 + r2 q^-1`` the characteristic polynomial is
    ``z^(n+1) + r2 (k_NFB - k_(NFB-1)) z^(n+1-NFB)`` (eq. 5.22): ``N_FB`` poles on a
    circle of radius ``|r2 (k_NFB - k_(NFB-1))|^(1/NFB)``.

    Parameters
    ----------
    model : DualModel
        With ``d = 0``.
    N_FB : int
        Feedback horizon, ``1 <= N_FB <= n + 1`` (every output).
    K : array_like (nx x ny), optional
        Base gain (default :func:`deadbeat`); e.g. a beta-observer gain for the
        combination of STEP 4.

    Returns
    -------
    ndarray, shape (nx, ny)
    """
    model = _check_model(model)
    N_FB = checks.integer(N_FB, "N_FB", 1)
    if N_FB > min(model.n) + 1:
        raise WorkbenchError(
            f"N_FB: expected at most n + 1 = {min(model.n) + 1} (the prediction states), "
            f"got {N_FB}"
        )
    base = deadbeat(model) if K is None else _check_gain(model, K, "K")
    out = base.copy()
    for j, blk in enumerate(model.blocks):
        start = blk.start
        out[start + N_FB: blk.stop, j] = base[start + N_FB - 1, j]
    return out


def _poly_input(D2, name: str) -> np.ndarray:
    try:
        p = np.atleast_1d(np.asarray(D2, dtype=float)).ravel()
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"{name}: expected coefficients [1, d1, ..], got {D2!r}") from exc
    if p.size < 2 or p[0] != 1.0 or not np.all(np.isfinite(p)):
        raise WorkbenchError(
            f"{name}: expected a slow disturbance polynomial [1, d1, ..] (leading 1, degree "
            f">= 1) in q^-1, got {D2!r}"
        )
    return p


def integrator_model(model: DualModel, D2) -> DualModel:
    """The dual model with the disturbance factor ``D2`` replaced by ``1 - q^-1`` (sec. 5.5.3).

    The last row of ``Phi`` holds ``A2 D2 Delta`` (sec. 5.4.1); it is divided by
    ``D2`` (exactly: the remainder must vanish) and multiplied by ``Delta``, so
    the observer assumes an integrated (ramp-like) disturbance, as Lee and
    Morari suggest for slow disturbances.  ``theta`` and ``n`` are unchanged (the
    new last row still annihilates the process's step tail, so the model stays
    exact for the input channel).

    Parameters
    ----------
    model : DualModel
        SISO or MIMO (the same ``D2`` in every output), ``d = 0``, no
        steady-state state.
    D2 : array_like
        ``[1, d1, ..]``, coefficients of ``D2(q^-1)``; it must divide every
        output's slow polynomial.

    Returns
    -------
    DualModel
    """
    model = _check_model(model)
    if model.steady_state:
        raise WorkbenchError("model: an integrated disturbance has no steady state (eq. 2.14); "
                             "build the model without the steady-state state")
    D2p = _poly_input(D2, "D2")
    Phi = model.Phi.copy()
    rs = []
    for j in range(model.ny):
        poly = np.concatenate([[1.0], -np.asarray(model.r[j], dtype=float)])
        q, rem = np.polynomial.polynomial.polydiv(poly, D2p)
        if np.max(np.abs(rem), initial=0.0) > 1e-9 * max(1.0, np.max(np.abs(poly))):
            raise WorkbenchError(
                f"D2: {D2p.tolist()} does not divide the slow polynomial of output {j} "
                f"({np.round(poly, 8).tolist()})"
            )
        new = np.convolve(np.asarray(q, dtype=float), [1.0, -1.0])
        r_new = -new[1:]
        m = model.n[j] + 1
        if r_new.size > m:
            raise WorkbenchError(f"model: n = {model.n[j]} is too small for {r_new.size} "
                                 "slow coefficients")
        rows = model.prediction_rows(j)
        last = rows.start + m - 1
        Phi[last, rows] = 0.0
        Phi[last, rows.start + m - r_new.size: rows.start + m] = r_new[::-1]
        rs.append(r_new)
    return dataclasses.replace(model, Phi=Phi, r=tuple(rs))


def integrator(model: DualModel, D2) -> np.ndarray:
    """The "integrator" gain of sec. 5.5.3: deadbeat for :func:`integrator_model`.

    ``k`` is the impulse response of ``1 / (A2 (1 - q^-1) Delta)`` instead of
    ``1 / (A2 D2 Delta)`` (eq. 5.21 on the modified last row).

    Returns
    -------
    ndarray, shape (nx, ny)
    """
    return deadbeat(integrator_model(model, D2))


_PARAMS: dict[str, tuple[str, ...]] = {
    "none": (),
    "dmc": (),
    "deadbeat": (),
    "lee_morari": ("f", "fb"),
    "kalman": ("T", "W", "V"),
    "beta": ("beta",),
    "nfb": ("N_FB", "beta"),
    "integrator": ("D2",),
}


def observer_gain(model: DualModel, kind: str, **params) -> np.ndarray:
    """Observer gain ``K`` (``nx x ny``) of eq. 5.15 by name (see the module table).

    Parameters
    ----------
    model : DualModel
    kind : str
        One of :data:`KINDS`: ``"none"``, ``"dmc"``, ``"deadbeat"``,
        ``"lee_morari"`` (``f``, ``fb=0``), ``"kalman"`` (``T=None, W=1, V=1``),
        ``"beta"`` (``beta``), ``"nfb"`` (``N_FB``; with ``beta`` the base gain is
        the beta-observer, else deadbeat), ``"integrator"`` (``D2``).
    **params
        The kind's parameters.

    Returns
    -------
    ndarray, shape (nx, ny)

    Examples
    --------
    >>> from workbench.model.dualmodel import DualModel
    >>> m = DualModel.dmc([0.5, 0.75, 0.875, 0.9375], n=3)
    >>> observer_gain(m, "lee_morari", f=0.25).ravel()
    array([0.25, 0.25, 0.25, 0.25])
    """
    checks.choice(kind, "kind", KINDS)
    extra = sorted(set(params) - set(_PARAMS[kind]))
    if extra:
        allowed = ", ".join(_PARAMS[kind]) or "none"
        raise WorkbenchError(f"{extra[0]}: not a parameter of observer kind {kind!r} "
                             f"(allowed: {allowed})")

    def need(name: str):
        if name not in params:
            raise WorkbenchError(f"{name}: observer kind {kind!r} needs it")
        return params[name]

    model = _check_model(model)
    if kind == "none":
        return np.zeros((model.nx, model.ny))
    if kind == "dmc":
        return dmc(model)
    if kind == "deadbeat":
        return deadbeat(model)
    if kind == "lee_morari":
        return lee_morari(model, need("f"), params.get("fb", 0.0))
    if kind == "kalman":
        return kalman(model, params.get("T"), params.get("W", 1.0), params.get("V", 1.0))
    if kind == "beta":
        return beta(model, need("beta"))
    if kind == "nfb":
        base = beta(model, params["beta"]) if "beta" in params else None
        return nfb(model, need("N_FB"), base)
    return integrator(model, need("D2"))


# ----------------------------------------------------------------------------- analysis
def error_dynamics(model: DualModel, L) -> np.ndarray:
    """``(I - K H) Phi``, the estimation-error map of eq. 5.18 (``nx x nx``).

    ``L`` of shape ``(N, nx, ny)`` gives the ``N`` maps stacked, ``(N, nx, nx)`` (the
    same products per gain).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.model.dualmodel import DualModel
    >>> from workbench.model.plants import dtf
    >>> m = DualModel.from_plant(dtf([0.0, 0.5], [1.0, -0.5]), n=3, slow="exact")
    >>> F = error_dynamics(m, dmc(m))                      # (I - K H) Phi
    >>> F.shape, round(float(np.max(np.abs(np.linalg.eigvals(F)))), 12)
    ((4, 4), 0.5)
    """
    L = np.asarray(L, dtype=float)
    L = L.reshape(L.shape[0], model.nx, model.ny) if L.ndim == 3 else \
        L.reshape(model.nx, model.ny)
    return (np.eye(model.nx) - L @ model.H) @ model.Phi


def _block_gain(model: DualModel, K: np.ndarray, j: int) -> np.ndarray:
    """Column ``j`` of ``K`` on block ``j``; the gain must not couple the output blocks."""
    blk = model.blocks[j]
    if model.ny == 1 and blk.start == 0 and blk.stop == K.shape[0]:
        return K[model.prediction_rows(j), 0]  # one block: nothing to couple
    col = K[:, j]
    if np.any(col[:blk.start] != 0) or np.any(col[blk.stop:] != 0) or \
            np.any(K[blk, :j] != 0) or np.any(K[blk, j + 1:] != 0):
        raise WorkbenchError(
            "K: the exact observer poles need a gain that corrects each output block with "
            "its own innovation only (K[block j, l] = 0 for l != j)"
        )
    return K[model.prediction_rows(j), j]


def _coefficients(r: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``c_1 .. c_m`` of eq. 5.20 and the sum of the moduli of their terms.

    The terms of every ``c_i`` are formed at once (a zero where a term does not exist)
    and each ``c_i`` is their compensated sum (``math.fsum``, correctly rounded)."""
    m = k.size
    r = np.asarray(r, dtype=float)
    R = min(r.size, m)
    fsum = math.fsum
    # L = Phi_b k: L_i = k_(i+1) (i < m), L_m = sum_j r_j k_(m+1-j); L_0 = 1
    last_terms = r[:R] * k[m - 1 - np.arange(R)]
    L = np.concatenate([[1.0], k[1:], [fsum(last_terms.tolist())]])
    Lmag = np.concatenate([[1.0], np.abs(k[1:]), [fsum(np.abs(last_terms).tolist())]])
    # row i - 1: L_i, -r_j L_(i-j) (j = 1..min(i, r.size)); |r_j| |L_(i-j)| likewise
    T = np.zeros((m, R + 1))
    T[:, 0] = L[1:]
    Tm = np.zeros((m, R))
    for j in range(1, R + 1):
        T[j - 1:, j] = -r[j - 1] * L[: m - j + 1]
        Tm[j - 1:, j - 1] = abs(r[j - 1]) * Lmag[: m - j + 1]
    c = np.array(list(map(fsum, T.tolist())))
    mag = Lmag[1:] + np.array(list(map(fsum, Tm.tolist())))
    return c, mag


def characteristic_polynomial(model: DualModel, K, output: int = 0) -> np.ndarray:
    """``det(z I - (I - K H) Phi)`` on one output's prediction block (eq. 5.20).

    Coefficients in descending powers of ``z``: ``[1, c_1, .., c_(n+1)]`` with
    ``c_i = L_i - sum_j r_j L_(i-j)``, ``L = Phi K``, ``L_0 = 1`` (module
    docstring); the constant term ``c_(n+1) = r_(n+1) (k_1 - 1)`` is zero unless
    the last row is full.  Computed from ``r`` and ``K`` alone (compensated
    sums), no eigensolve.  A steady-state state adds a factor ``(z - 1)`` that is
    not included.

    Parameters
    ----------
    model : DualModel
        With ``d = 0``.
    K : array_like, shape (nx, ny) (or (nx,) for SISO)
        Observer gain; it must not couple the output blocks.
    output : int
        Output block.

    Returns
    -------
    ndarray, shape (n + 2,)
    """
    model = _check_model(model)
    Km = _check_gain(model, K)
    output = checks.integer(output, "output", 0, model.ny - 1)
    c, _ = _coefficients(model.r[output], _block_gain(model, Km, output))
    return np.concatenate([[1.0], c])


@dataclass(frozen=True)
class ObserverPoles(PoleResult):
    """Exact poles of ``(I - K H) Phi`` (a :class:`~workbench.base.spectra.PoleResult`).

    Field meanings for an observer: ``exact`` all ``nx`` poles (by decreasing
    modulus); ``controllable`` the poles the gain sets, i.e. the roots of the
    eq. 5.20 polynomial after its structural zero roots are factored out;
    ``uncontrollable`` the structural poles (those roots at the origin and the
    unobservable steady-state pole 1); ``controllable_dim`` the number of set
    poles; ``tol`` the structural-zero tolerance; ``naive`` the ``eigvals`` of the
    full matrix.

    Attributes
    ----------
    polynomials : tuple of ndarray
        Per output, ``[1, c_1, .., c_(n+1)]`` after zeroing structural zeros.
    structural_zeros : int
        Number of roots at the origin factored out (all outputs).
    largest_zeroed : float
        Largest ``|c_i| / sum |terms|`` among the coefficients set to zero (the
        evidence that they are rounding of an exact zero).
    method : str
    """

    polynomials: tuple = ()
    structural_zeros: int = 0
    largest_zeroed: float = 0.0
    method: str = "eq5.20-polynomial"


def observer_poles(
    model: DualModel,
    K,
    *,
    tol: float = STRUCTURAL_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> ObserverPoles:
    """Exact poles of the observer error map ``(I - K H) Phi`` (eqs. 5.19-5.20).

    Per output block, the coefficients ``c_i`` of eq. 5.20 are computed from
    ``r`` and ``K`` with compensated summation; ``c_i`` with
    ``|c_i| <= tol * sum|terms of c_i|`` is a structural zero (exactly zero for
    the intended gain; rounding otherwise).  The trailing zeros give roots at the
    origin, the remaining low-degree polynomial is solved by ``numpy.roots``; a
    steady-state state adds the unobservable pole 1.  ``numpy.linalg.eigvals`` of
    the full matrix is kept in ``naive``.

    Parameters
    ----------
    model : DualModel
        With ``d = 0``.
    K : array_like, shape (nx, ny) (or (nx,) for SISO)
        Observer gain that does not couple the output blocks.
    tol : float
        Relative structural-zero tolerance, ``0 <= tol < 1``.
    marginal_tol : float
        Band around ``|z| = 1`` called marginal.

    Returns
    -------
    ObserverPoles

    Examples
    --------
    >>> from workbench.model.dualmodel import DualModel
    >>> from workbench.model.plants import dtf
    >>> m = DualModel.from_plant(dtf([0.0, 0.5], [1.0, -0.5]), n=3, slow="exact")
    >>> op = observer_poles(m, dmc(m))                     # Lemma 5.1: the roots of A2, and zeros
    >>> op.verdict, float(op.spectral_radius)
    ('stable', 0.5)
    """
    return observer_poles_many(model, [K], tol=tol, marginal_tol=marginal_tol)[0]


def observer_poles_many(
    model: DualModel,
    Ks,
    *,
    tol: float = STRUCTURAL_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> list[ObserverPoles]:
    """:func:`observer_poles` of each gain in ``Ks`` on one model, the eigenproblems batched.

    The same values as one :func:`observer_poles` call per gain: the eq. 5.20
    polynomials are solved by :func:`workbench.base.roots.polynomial_roots_many` and the
    ``naive`` eigenvalues by one stacked ``numpy.linalg.eigvals`` (the same LAPACK
    call per matrix).

    Parameters
    ----------
    model : DualModel
        With ``d = 0``.
    Ks : sequence of array_like, each (nx, ny) (or (nx,) for SISO)
        Observer gains that do not couple the output blocks.
    tol, marginal_tol : float
        As :func:`observer_poles`.

    Returns
    -------
    list of ObserverPoles
        One per gain, in order.
    """
    model = _check_model(model)
    gains = [_check_gain(model, K) for K in Ks]
    if not (isinstance(tol, (int, float)) and np.isfinite(tol) and 0.0 <= tol < 1.0):
        raise WorkbenchError(f"tol: expected a relative tolerance in [0, 1), got {tol!r}")
    if not gains:
        return []
    tiny = np.finfo(float).tiny
    fsum = math.fsum
    G, ny = len(gains), model.ny
    # the eq. 5.20 coefficients of every gain and output at once: the terms of each c_i as
    # _coefficients forms them (the same products), each c_i their math.fsum
    coeffs, mags = [], []    # per output: (G, m) arrays
    for j in range(ny):
        kk = np.array([_block_gain(model, Km, j) for Km in gains], dtype=float).reshape(G, -1)
        m = kk.shape[1]
        r = np.asarray(model.r[j], dtype=float)
        R = min(r.size, m)
        last_terms = r[:R][None, :] * kk[:, m - 1 - np.arange(R)]
        L = np.empty((G, m + 1))
        Lmag = np.empty((G, m + 1))
        L[:, 0] = Lmag[:, 0] = 1.0
        L[:, 1:m] = kk[:, 1:]
        Lmag[:, 1:m] = np.abs(kk[:, 1:])
        L[:, m] = list(map(fsum, last_terms.tolist()))
        Lmag[:, m] = list(map(fsum, np.abs(last_terms).tolist()))
        T = np.zeros((G, m, R + 1))
        T[:, :, 0] = L[:, 1:]
        Tm = np.zeros((G, m, R))
        for i in range(1, R + 1):
            T[:, i - 1:, i] = -r[i - 1] * L[:, : m - i + 1]
            Tm[:, i - 1:, i - 1] = abs(r[i - 1]) * Lmag[:, : m - i + 1]
        c = np.array(list(map(fsum, T.reshape(G * m, R + 1).tolist()))).reshape(G, m)
        mag = Lmag[:, 1:] + np.array(list(map(fsum, Tm.reshape(G * m, R).tolist()))
                                     ).reshape(G, m)
        coeffs.append(c)
        mags.append(mag)
    per_gain = [([], [], 0.0) for _ in range(G)]   # (polys, trailing counts, zeroed) per gain
    reduced_all = []     # every reduced polynomial of degree >= 1, in gain then output order
    polys_j = []
    for c, mag in zip(coeffs, mags, strict=True):
        small = np.abs(c) <= tol * np.maximum(mag, tiny)
        hit = small & (c != 0)
        ratio = np.divide(np.abs(c), mag, out=np.zeros_like(c), where=hit)
        zeroed = ratio.max(axis=1, initial=0.0).tolist()
        poly = np.concatenate([np.ones((G, 1)), np.where(small, 0.0, c)], axis=1)
        trailing = np.argmax(poly[:, ::-1] != 0, axis=1).tolist()
        polys_j.append((poly, trailing, zeroed))
    for g in range(G):
        polys, trailings, zeroed = per_gain[g]
        for poly, trailing, zr in polys_j:
            t = trailing[g]
            reduced = poly[g, : poly.shape[1] - t]
            if reduced.size > 1:
                reduced_all.append(reduced)
            polys.append(poly[g])
            trailings.append(t)
            zeroed = max(zeroed, zr[g])
        per_gain[g] = (polys, trailings, zeroed)
    # equal polynomials (a gain met twice, the same mix of two gains) are solved once
    first: dict[bytes, int] = {}
    where = [first.setdefault(p.tobytes(), len(first)) for p in reduced_all]
    unique = list({p.tobytes(): p for p in reduced_all}.values())
    solved = polynomial_roots_many(unique)
    roots_iter = iter([solved[i] for i in where])
    E_all = error_dynamics(model, np.stack(gains)) if gains else np.zeros((0, model.nx, model.nx))
    naive_all = np.linalg.eigvals(E_all) if gains and model.nx else \
        np.zeros((len(gains), 0), dtype=complex)
    naive_all = sort_poles(naive_all, rows=True)
    ctrls, unctrls = [], []
    for polys, trailings, _ in per_gain:
        moved: list[np.ndarray] = []
        structural: list[np.ndarray] = []
        for poly, trailing in zip(polys, trailings, strict=True):
            moved.append(next(roots_iter).expanded() if poly.size - trailing > 1
                         else np.zeros(0, complex))
            structural.append(np.zeros(trailing, dtype=complex))
            if model.steady_state:
                structural.append(np.ones(1, dtype=complex))
        ctrls.append(np.concatenate(moved) if moved else np.zeros(0, complex))
        unctrls.append(np.concatenate(structural) if structural else np.zeros(0, complex))

    def sorted_rows(rows: list[np.ndarray]) -> list[np.ndarray]:
        # sort_poles of each row: rows of one length in one stacked sort (the same order)
        out: list = [None] * len(rows)
        by_len: dict[int, list[int]] = {}
        for i, p in enumerate(rows):
            by_len.setdefault(p.size, []).append(i)
        for idx in by_len.values():
            for i, p in zip(idx, sort_poles(np.stack([rows[i] for i in idx]), rows=True),
                            strict=True):
                out[i] = p
        return out

    exacts = sorted_rows([np.concatenate([a, b]) for a, b in zip(ctrls, unctrls, strict=True)])
    ctrl_sorted = sorted_rows(ctrls)
    out: list[ObserverPoles] = []
    for g, (polys, trailings, zeroed) in enumerate(per_gain):
        ctrl, unctrl = ctrls[g], unctrls[g]
        out.append(ObserverPoles(
            exact=exacts[g],
            controllable=ctrl_sorted[g],
            # all at the origin: already in order (sort_poles is stable)
            uncontrollable=unctrl if not unctrl.any() else sort_poles(unctrl),
            naive=naive_all[g],
            controllable_dim=int(ctrl.size),
            tol=float(tol),
            marginal_tol=marginal_tol,
            matrix=E_all[g],
            polynomials=tuple(polys),
            structural_zeros=int(sum(trailings)),
            largest_zeroed=zeroed,
        ))
    return out


def noise_propagation(model: DualModel, K, T=None, *, differenced: bool = False) -> np.ndarray:
    """Noise input of the estimation error, ``(I - K H) T`` (eq. 5.18, Fig. 5.7).

    ``Xbar(k) = (I - K H) Phi Xbar(k-1) + g dw(k-1)`` with ``g = (I - K H) T``.
    ``differenced=True`` gives the vector sec. 5.5 writes as ``(I - K H) T Delta``:
    per prediction block ``e_1 = 0`` and ``e_i = g_(i-1) - g_i`` (``g_0 = 0``),
    i.e. ``e_i = (k_i - k_(i-1)) t_1 - (t_i - t_(i-1))``; this reading reproduces
    the thesis's worked cases (``K = [1,1,1,1]``: ``[0, t1 - t2, t2 - t3, t3 - t4]``;
    ``K = [1,2,3,4]``: ``[0, 2 t1 - t2, t1 + t2 - t3, t1 + t3 - t4]``).

    Parameters
    ----------
    model : DualModel
        With ``d = 0``.
    K : array_like, shape (nx, ny) (or (nx,) for SISO)
    T : array_like, shape (nx,) or (nx, nw), optional
        Disturbance step coefficients per state (default ``[1 .. 1]`` per
        output: the step-type model of Lee and Morari).
    differenced : bool

    Returns
    -------
    ndarray, shape (nx, nw)
    """
    model = _check_model(model)
    Km = _check_gain(model, K)
    Tm = _noise_input(model, T)
    g = (np.eye(model.nx) - Km @ model.H) @ Tm
    if not differenced:
        return g
    e = np.zeros_like(g)
    for j in range(model.ny):
        rows = model.prediction_rows(j)
        gb = g[rows]
        e[rows] = np.vstack([np.zeros((1, g.shape[1])), gb[:-1]]) - gb
        if model.steady_state:
            ss = model.ss_index(j)
            e[ss] = g[rows][-1] - g[ss]
    return e


@dataclass(frozen=True)
class ObserverPoleSummary:
    """The estimation-error poles of an observer as ``workbench review`` shows them.

    Attributes
    ----------
    exact, naive : ndarray of complex
        :attr:`ObserverPoles.exact` (eq. 5.20, all ``nx``) and the plain ``eigvals``.
    set : ndarray of complex
        The poles the gain sets (:attr:`ObserverPoles.controllable`).
    structural : ndarray of complex
        The structural poles (:attr:`ObserverPoles.uncontrollable`).
    dominant, dominant_naive : complex
        Largest-modulus pole of ``exact`` / ``naive``.
    spectral_radius, spectral_radius_naive : float
        Their moduli.
    verdict, verdict_naive : str
        ``stable`` / ``marginal`` / ``unstable`` of each (``marginal_tol`` of the poles).
    structural_zeros : int
        Zero roots factored out of the eq. 5.20 polynomial.
    largest_zeroed : float
        The largest modulus among them before they were zeroed.
    tol : float
        The tolerance of that decision.
    method : str
        How ``exact`` was computed.
    """

    exact: np.ndarray
    naive: np.ndarray
    set: np.ndarray
    structural: np.ndarray
    dominant: complex
    dominant_naive: complex
    spectral_radius: float
    spectral_radius_naive: float
    verdict: str
    verdict_naive: str
    structural_zeros: int
    largest_zeroed: float
    tol: float
    method: str


@dataclass(frozen=True)
class ObserverReport:
    """Summary of an observer design (:func:`observer_report`; ``analyses.observer``).

    Attributes
    ----------
    kind : str
        As in :func:`observer_gain`.
    params : mapping
        The kind's parameters as given.
    K : ndarray
        The gain, ``(nx,)`` for SISO models, else ``(nx, ny)``.
    poles : ObserverPoleSummary
    spectral_radius : float
        ``poles.spectral_radius``.
    verdict : str
        ``poles.verdict``.
    stability : dict
        :meth:`~workbench.base.spectra.Stability.to_dict` of the poles' stability.
    noise : ndarray
        ``(I - K H) T`` for the step-type ``T = [1 .. 1]`` (flat for SISO models).
    """

    kind: str
    params: dict[str, Any]
    K: np.ndarray
    poles: ObserverPoleSummary
    spectral_radius: float
    verdict: str
    stability: dict[str, Any]
    noise: np.ndarray


def observer_report(model: DualModel, kind: str, **params) -> ObserverReport:
    """Summary of an observer design for ``workbench review`` (``analyses.observer``).

    Parameters
    ----------
    model : DualModel
    kind : str
        As in :func:`observer_gain`.
    **params
        The kind's parameters.

    Returns
    -------
    ObserverReport
        Arrays are numpy arrays (its JSON: :func:`workbench.base.jsonify.to_json`).
    """
    K = observer_gain(model, kind, **params)
    pr = observer_poles(model, K)
    noise = noise_propagation(model, K)
    siso = model.ny == 1
    return ObserverReport(
        kind=kind, params=dict(params), K=K[:, 0] if siso else K,
        poles=ObserverPoleSummary(
            exact=pr.exact, naive=pr.naive, set=pr.controllable, structural=pr.uncontrollable,
            dominant=pr.dominant, dominant_naive=pr.dominant_naive,
            spectral_radius=pr.spectral_radius, spectral_radius_naive=pr.spectral_radius_naive,
            verdict=pr.verdict, verdict_naive=verdict(pr.spectral_radius_naive, pr.marginal_tol),
            structural_zeros=pr.structural_zeros, largest_zeroed=pr.largest_zeroed, tol=pr.tol,
            method=pr.method),
        spectral_radius=pr.spectral_radius, verdict=pr.verdict,
        stability=pr.stability.to_dict(), noise=noise[:, 0] if siso else noise)
