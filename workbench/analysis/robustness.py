"""Robust stability of unconstrained DMPC by matrix perturbation (thesis secs. 6.2-6.3).

The loop.  With a filter-form observer ``X^(k) = X^(k|k-1) + L (y(k) - H X^(k|k-1))``
(``L`` is the thesis's observer gain ``K``; the DMC observer is ``L = [1 .. 1]``),
the control ``du(k) = -K_mpc X^(k)`` and the estimation error ``Xbar = X - X^``,
the nominal closed loop of eq. 6.1 is block upper-triangular::

    [X; Xbar](k+1) = A_c [X; Xbar](k),   A_c = [[Phi - theta K, theta K],
                                                [0,             (I - L H) Phi]]

A true plant ``(Phi + dPhi, theta + dtheta)`` adds (eq. 6.1)::

    dA_c = [[dPhi - dtheta K,           dtheta K          ],
            [(I - LH)(dPhi - dtheta K), (I - LH) dtheta K ]]
         = B E,   B = [[I, I], [I - LH, I - LH]],   E = diag(dPhi - dtheta K, dtheta K)

with the known factor ``B`` on the LEFT.  Hence (REPRODUCTION.md, "Chapter 6") the
quantity of Corollary 6.1 is ``||M(w) B(w)||`` with ``M(w) = (A_c - e^(jw) I)^-1``:
``det(A_c + B E - zI) = det(A_c - zI) det(I + M B E)`` and ``||M B E|| <= ||M B|| ||E||``.
(The thesis prints ``dA_c = E B`` and ``||B M||``; with its own Table 6.1 factors that
order is not the one the proof needs.)

Error matrices (Table 6.1; :func:`error_matrices`), each as ``dA_c = B E``:

================  ==========================================  ====================================
kind              E                                           B
================  ==========================================  ====================================
``general``       ``diag(dPhi - dtheta K, dtheta K)``         ``[[I, I], [I-LH, I-LH]]``
``phi``           ``[[dPhi, 0], [dPhi, 0]]`` (eq. 6.3)        ``I``
``theta``         ``diag(-dtheta K, dtheta K)`` (eq. 6.4)     ``[[I, I], [I-LH, I-LH]]``
``gain``          ``dk I``, ``dtheta = dk theta`` (eq. 6.5)   ``B_k = B diag(-theta K, theta K)``
``delay``         as ``theta``, ``dtheta = Phi_s C_d``        as ``theta``
``unstructured``  ``dA_c`` (Theorem 6.2)                      ``I``
================  ==========================================  ====================================

``phi`` uses ``H dPhi = 0`` (``dPhi`` lives in the last row of each output block), so
``(I - LH) dPhi = dPhi`` (eqs. 6.2-6.3).

Robustness bounds (Table 6.2, reconstructed; :func:`robustness_bounds`), all 2-norms.
Each ``RB(w)`` bounds the quantity in the second column: the loop stays asymptotically
stable if that quantity is below ``min_w RB(w)`` (``w`` over ``[0, pi]`` rad/sample;
real matrices make ``RB(-w) = RB(w)``):

================  ============================  ==================================  =======
kind              bounded quantity              RB(w)                               source
================  ============================  ==================================  =======
``unstructured``  ``||dA_c||``                  ``1 / ||M||``                       Thm 6.2
``general``       ``||E||``                     ``1 / ||M B||``                     Cor 6.1
``phi``           ``||dphi||`` (last row)       ``1 / (sqrt(2) ||M||)``             Thm 6.2
``theta``         ``||dtheta|| = Theta^(1/2)``  ``1 / (||M B|| ||K_mpc||)``         Cor 6.1
``gain``          ``|dk|``                      ``1 / ||M B_k||``                   Cor 6.1/6.2
``delay``         ``||Phi_s C_d||``             ``1 / (||M B|| ||K_mpc||)``         Cor 6.1
================  ============================  ==================================  =======

(``||E||`` of ``phi`` is ``sqrt(2) ||dphi||``; of ``theta`` / ``delay`` it is
``||dtheta|| ||K_mpc||`` since ``dtheta K_mpc`` has rank one for SISO, at most that
for MIMO.)  ``Theta = sum dS_i^2`` is the thesis's name for ``||dtheta||^2``; the
thesis compares the *squared* norms ``Theta`` and ``2 (dr)^2`` with ``RB`` (sec.
6.3.4); :func:`relative_step_bound` and :func:`slow_parameter_bound` give that reading
and the dimensionally consistent one.

Everything over frequency is vectorised: one batched LU solve ``(A_c - zI)^-1 B`` and
one batched SVD for the whole grid (no Python loop per frequency); the minimum is then
refined by vectorised zooming around the grid minimum.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.analysis.loops import nominal_matrix
from workbench.base.errors import WorkbenchError
from workbench.base.spectra import MARGINAL_TOL, PoleResult, sort_poles
from workbench.base.spectra import verdict as _verdict
from workbench.design.mpc import UnconstrainedMPC
from workbench.estimation import observers
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles

__all__ = [
    "KINDS",
    "BOUND_KINDS",
    "NominalLoop",
    "ErrorMatrices",
    "BoundCurve",
    "Sensitivity",
    "nominal_loop",
    "error_matrices",
    "delay_error",
    "perturbed_loop",
    "frequency_grid",
    "sigma_max",
    "stability_radius",
    "robustness_bounds",
    "robustness_bound",
    "theorem_6_1_margin",
    "corollary_6_2_bound",
    "relative_step_bound",
    "slow_parameter_bound",
    "rb_sensitivity",
    "perturbation_report",
]

#: Mismatch types of Table 6.1 (plus Theorem 6.2's unstructured ``dA_c``).
KINDS: tuple[str, ...] = ("general", "phi", "theta", "gain", "delay", "unstructured")

#: What each bound limits, and the theorem it comes from (Table 6.2, reconstructed).
BOUND_KINDS: dict[str, dict[str, str]] = {
    "general": {"bounds": "||E||_2, E = diag(dPhi - dtheta K_mpc, dtheta K_mpc)",
                "rb": "1 / ||M(w) B(w)||", "source": "Corollary 6.1"},
    "phi": {"bounds": "||dphi||_2 (last row of dPhi)", "rb": "1 / (sqrt(2) ||M(w)||)",
            "source": "Theorem 6.2 with ||dA_phi|| = sqrt(2) ||dphi|| (eq. 6.3)"},
    "theta": {"bounds": "||dtheta||_2 = Theta^(1/2)", "rb": "1 / (||M(w) B(w)|| ||K_mpc||)",
              "source": "Corollary 6.1 with ||E|| = ||dtheta|| ||K_mpc|| (eq. 6.4)"},
    "gain": {"bounds": "|dk|", "rb": "1 / ||M(w) B_k(w)||",
             "source": "Corollary 6.1 / 6.2 with E = dk (eq. 6.5)"},
    "delay": {"bounds": "||Phi_s C_d||_2", "rb": "1 / (||M(w) B(w)|| ||K_mpc||)",
              "source": "Corollary 6.1, dtheta = Phi_s C_d (sec. 6.2.4)"},
    "unstructured": {"bounds": "||dA_c||_2", "rb": "1 / ||M(w)||", "source": "Theorem 6.2"},
}

DEFAULT_POINTS = 401
"""Default number of grid frequencies on ``[0, pi]`` rad/sample."""


# ----------------------------------------------------------------------------- the loop
@dataclass(frozen=True, eq=False)
class NominalLoop:
    """The nominal closed loop of eq. 6.1 in the coordinates ``[X; Xbar]``.

    Attributes
    ----------
    A : ndarray, shape (2 nx, 2 nx)
        ``A_c = [[Phi - theta K, theta K], [0, (I - L H) Phi]]``.
    B : ndarray, shape (2 nx, 2 nx)
        The general left factor ``[[I, I], [I - L H, I - L H]]`` of eq. 6.1.
    K : ndarray, shape (nu, nx)
        ``K_mpc``.
    L : ndarray, shape (nx, ny)
        Observer gain (the thesis's ``K``).
    model : DualModel
    controller_poles : PoleResult
        Exact poles of ``Phi - theta K_mpc`` (Krylov, :func:`closed_loop_poles`).
    observer_poles : ndarray of complex
        ``numpy.linalg.eigvals((I - L H) Phi)``, by decreasing modulus.  The dual
        model is fully observable (eq. 2.17), so there is no uncontrollable part to
        split off; the small poles carry rounding of a nilpotent block, the dominant
        one (what the verdict uses) is simple.
    marginal_tol : float
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    L: np.ndarray
    model: DualModel
    controller_poles: PoleResult
    observer_poles: np.ndarray
    marginal_tol: float = MARGINAL_TOL

    @property
    def nx(self) -> int:
        """States of the dual model (``A`` is ``2 nx`` square)."""
        return self.model.nx

    @property
    def spectral_radius(self) -> float:
        """``max(rho(Phi - theta K) exact, rho((I - LH) Phi))``."""
        obs = float(np.max(np.abs(self.observer_poles))) if self.observer_poles.size else 0.0
        return max(self.controller_poles.spectral_radius, obs)

    @property
    def verdict(self) -> str:
        """``stable`` / ``marginal`` / ``unstable`` (see :func:`workbench.analysis.verdict`)."""
        return _verdict(self.spectral_radius, self.marginal_tol)

    @property
    def norm_K(self) -> float:
        """``||K_mpc||_2``."""
        return float(np.linalg.norm(self.K, 2))

    @property
    def gain_factor(self) -> np.ndarray:
        """``B_k = [[-theta K, theta K], [-(I-LH) theta K, (I-LH) theta K]]`` (eq. 6.5)."""
        tK = self.model.theta @ self.K
        return self.B @ _blockdiag(-tK, tK)


def _blockdiag(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n1, m1 = a.shape
    n2, m2 = b.shape
    out = np.zeros((n1 + n2, m1 + m2), dtype=np.result_type(a, b))
    out[:n1, :m1] = a
    out[n1:, m1:] = b
    return out


def _observer_gain(model: DualModel, observer_gain) -> np.ndarray:
    if isinstance(observer_gain, str):
        if observer_gain == "dmc":
            return observers.dmc(model)
        if observer_gain == "deadbeat":
            return observers.deadbeat(model)
        raise WorkbenchError(
            f"observer_gain: expected 'dmc', 'deadbeat' or a gain matrix (nx x ny), "
            f"got {observer_gain!r}"
        )
    try:
        Lm = np.asarray(observer_gain, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(
            f"observer_gain: expected a real gain matrix of shape ({model.nx}, {model.ny})"
        ) from exc
    if Lm.ndim == 1 and model.ny == 1:
        Lm = Lm[:, None]
    if Lm.shape != (model.nx, model.ny):
        raise WorkbenchError(
            f"observer_gain: expected shape ({model.nx}, {model.ny}), got {Lm.shape}"
        )
    if not np.all(np.isfinite(Lm)):
        raise WorkbenchError("observer_gain: entries must be finite")
    return Lm


def nominal_loop(
    ctrl: UnconstrainedMPC, observer_gain="dmc", *, marginal_tol: float = MARGINAL_TOL
) -> NominalLoop:
    """Nominal controller-observer loop ``A_c`` of eq. 6.1 and the factor ``B``.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Design from :func:`workbench.design.mpc` (``K_mpc``, eq. 4.4).
    observer_gain : "dmc", "deadbeat" or array_like, shape (nx, ny)
        Filter-form observer gain (the thesis's ``K`` in ``I - KH``); ``"dmc"`` is
        ``[1 .. 1]`` (:func:`workbench.estimation.dmc`).
    marginal_tol : float
        Band around ``|z| = 1`` called marginal.

    Returns
    -------
    NominalLoop

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> loop = wb.nominal_loop(ctrl)
    >>> loop.A.shape, round(loop.controller_poles.spectral_radius, 6)
    ((14, 14), 0.659082)
    """
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    model = ctrl.model
    L = _observer_gain(model, observer_gain)
    nx = model.nx
    eye = np.eye(nx)
    K = np.asarray(ctrl.K, dtype=float)
    # the one eq. 6.1 builder (workbench.analysis.loops), with its exact observer poles
    # (the nominal matrix only: no mismatch family is split here)
    _, _, _, A, obs = nominal_matrix(ctrl, L)
    ILH = eye - L @ model.H
    B = np.block([[eye, eye], [ILH, ILH]])
    cp = closed_loop_poles(model, K, marginal_tol=marginal_tol)
    op = sort_poles(obs)
    return NominalLoop(A=A, B=B, K=K, L=L, model=model, controller_poles=cp,
                       observer_poles=op, marginal_tol=marginal_tol)


def _as_loop(loop) -> NominalLoop:
    if not isinstance(loop, NominalLoop):
        raise WorkbenchError(
            f"loop: expected a NominalLoop (robustness.nominal_loop), got {type(loop).__name__}"
        )
    return loop


# ---------------------------------------------------------------------- error matrices
@dataclass(frozen=True, eq=False)
class ErrorMatrices:
    """One mismatch written as ``dA_c = B E`` (Table 6.1), ``B`` known, ``E`` unknown.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    B : ndarray, shape (2 nx, q)
        Known left factor.
    E : ndarray, shape (q, 2 nx)
        Error part.
    error_norm : float
        The quantity the kind's ``RB`` bounds (see :data:`BOUND_KINDS`):
        ``||E||`` (general, unstructured), ``||dphi||`` (phi), ``||dtheta||``
        (theta, delay) or ``|dk|`` (gain).
    E_norm : float
        ``||E||_2``.
    """

    kind: str
    B: np.ndarray
    E: np.ndarray
    error_norm: float
    E_norm: float

    @property
    def delta_A(self) -> np.ndarray:
        """``dA_c = B E``."""
        return self.B @ self.E


def _delta_phi(model: DualModel, delta_phi, *, structured: bool) -> np.ndarray:
    nx = model.nx
    try:
        d = np.asarray(delta_phi, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError("delta_phi: expected a real vector or matrix") from exc
    if d.ndim == 1:
        if model.ny != 1:
            raise WorkbenchError("delta_phi: a MIMO model needs the full (nx x nx) dPhi")
        if d.size != nx:
            raise WorkbenchError(f"delta_phi: expected the last-row change, {nx} entries, "
                                 f"got {d.size}")
        D = np.zeros((nx, nx))
        D[model.prediction_rows(0).stop - 1] = d
        d = D
    if d.shape != (nx, nx):
        raise WorkbenchError(f"delta_phi: expected shape ({nx},) or ({nx}, {nx}), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise WorkbenchError("delta_phi: entries must be finite")
    if structured:
        allowed = np.zeros(nx, dtype=bool)
        for j in range(model.ny):
            allowed[model.prediction_rows(j).stop - 1] = True
        if np.any(d[~allowed] != 0):
            raise WorkbenchError(
                "delta_phi: slow-dynamics mismatch (sec. 6.2.1) changes only the last "
                "prediction row of each output block of Phi"
            )
    return d


def _delta_theta(model: DualModel, delta_theta) -> np.ndarray:
    try:
        d = np.asarray(delta_theta, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError("delta_theta: expected a real vector or matrix") from exc
    if d.ndim == 1 and model.nu == 1:
        d = d[:, None]
    if d.shape != model.theta.shape:
        raise WorkbenchError(
            f"delta_theta: expected shape {model.theta.shape} (like theta), got {d.shape}"
        )
    if not np.all(np.isfinite(d)):
        raise WorkbenchError("delta_theta: entries must be finite")
    return d


def delay_error(model: DualModel, delta_d: int) -> np.ndarray:
    """``dtheta`` of a dead time ``delta_d`` samples longer than the model's (sec. 6.2.4).

    The true step coefficients are ``Sbar_i = S_(i - delta_d)`` (``S_i = 0`` for
    ``i <= 0``), so ``dtheta_i = Sbar_i - S_i``.  The thesis writes ``Phi_s C_d`` with
    ``C_d = [1 0 .. 0 -1 0 ..]``, which is ``S_i - S_(i-delta_d) = -dtheta_i``; the
    sign does not change any norm.  The slow recursion of the model's last row still
    holds for the shifted data when ``delta_d <= n``.

    Parameters
    ----------
    model : DualModel
        SISO, incremental form, ``d = 0``.
    delta_d : int
        Extra dead time in samples, ``1 <= delta_d <= n``.

    Returns
    -------
    ndarray, shape (nx, 1)
    """
    if not isinstance(model, DualModel):
        raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
    if model.ny != 1 or model.nu != 1 or model.steady_state or model.form != "incremental":
        raise WorkbenchError("model: delay mismatch is defined for a SISO incremental model "
                             "without the steady-state state")
    n = model.n[0]
    if isinstance(delta_d, bool) or not isinstance(delta_d, (int, np.integer)) \
            or not 1 <= delta_d <= n:
        raise WorkbenchError(f"delta_d: expected an integer in 1..n = {n}, got {delta_d!r}")
    S = model.theta[:, 0]
    shifted = np.concatenate([np.zeros(int(delta_d)), S[: S.size - int(delta_d)]])
    return (shifted - S)[:, None]


def error_matrices(
    loop: NominalLoop,
    kind: str,
    *,
    delta_phi=None,
    delta_theta=None,
    delta_k: float | None = None,
    delta_d: int | None = None,
    delta_A=None,
) -> ErrorMatrices:
    """Structured factors ``dA_c = B E`` of Table 6.1 for one mismatch.

    Parameters
    ----------
    loop : NominalLoop
        From :func:`nominal_loop`.
    kind : str
        ``"general"`` (``delta_phi`` and / or ``delta_theta``), ``"phi"``
        (``delta_phi``), ``"theta"`` (``delta_theta``), ``"gain"`` (``delta_k``),
        ``"delay"`` (``delta_d``) or ``"unstructured"`` (``delta_A``).
    delta_phi : array_like, shape (nx,) or (nx, nx)
        ``dPhi``; a vector is the change of the last row (SISO).  For ``"phi"`` only
        the last prediction row of each output block may change (sec. 6.2.1).
    delta_theta : array_like, shape (nx,) or (nx, nu)
        ``dtheta = [dS_1 .. dS_(n+1)]^T`` (true minus model, sec. 6.2.2).
    delta_k : float
        Relative gain error ``(K_a - K_n) / K_n`` (sec. 6.2.3).
    delta_d : int
        Extra dead time in samples (sec. 6.2.4, :func:`delay_error`).
    delta_A : array_like, shape (2 nx, 2 nx)
        Unstructured ``dA_c`` (Theorem 6.2).

    Returns
    -------
    ErrorMatrices
    """
    loop = _as_loop(loop)
    model, K, nx = loop.model, loop.K, loop.nx
    eye2 = np.eye(2 * nx)
    if kind == "general":
        if delta_phi is None and delta_theta is None:
            raise WorkbenchError("delta_phi, delta_theta: 'general' needs at least one of them")
        dP = np.zeros((nx, nx)) if delta_phi is None else _delta_phi(model, delta_phi,
                                                                       structured=False)
        dT = np.zeros_like(model.theta) if delta_theta is None else _delta_theta(model,
                                                                                 delta_theta)
        E = _blockdiag(dP - dT @ K, dT @ K)
        En = _norm2(E)
        return ErrorMatrices(kind, loop.B, E, En, En)
    if kind == "phi":
        if delta_phi is None:
            raise WorkbenchError("delta_phi: required for kind 'phi'")
        dP = _delta_phi(model, delta_phi, structured=True)
        Z = np.zeros((nx, nx))
        E = np.block([[dP, Z], [dP, Z]])
        return ErrorMatrices(kind, eye2, E, _norm2(dP), _norm2(E))
    if kind in ("theta", "delay"):
        if kind == "theta":
            if delta_theta is None:
                raise WorkbenchError("delta_theta: required for kind 'theta'")
            dT = _delta_theta(model, delta_theta)
        else:
            if delta_d is None:
                raise WorkbenchError("delta_d: required for kind 'delay'")
            dT = delay_error(model, delta_d)
        dTK = dT @ K
        E = _blockdiag(-dTK, dTK)
        return ErrorMatrices(kind, loop.B, E, _norm2(dT), _norm2(E))
    if kind == "gain":
        if delta_k is None or not np.isfinite(delta_k):
            raise WorkbenchError(f"delta_k: kind 'gain' needs a finite relative gain error, "
                                 f"got {delta_k!r}")
        E = float(delta_k) * eye2
        return ErrorMatrices(kind, loop.gain_factor, E, abs(float(delta_k)), abs(float(delta_k)))
    if kind == "unstructured":
        if delta_A is None:
            raise WorkbenchError("delta_A: required for kind 'unstructured'")
        dA = np.asarray(delta_A, dtype=float)
        if dA.shape != (2 * nx, 2 * nx) or not np.all(np.isfinite(dA)):
            raise WorkbenchError(f"delta_A: expected a finite ({2 * nx}, {2 * nx}) matrix, "
                                 f"got shape {dA.shape}")
        n = _norm2(dA)
        return ErrorMatrices(kind, eye2, dA, n, n)
    raise WorkbenchError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")


def _norm2(X: np.ndarray) -> float:
    return float(np.linalg.norm(X, 2)) if X.size else 0.0


def perturbed_loop(loop: NominalLoop, *, delta_phi=None, delta_theta=None) -> np.ndarray:
    """Closed loop with a mismatched plant, built from the plant, observer and controller.

    Independent of the factorisation of eq. 6.1: with the true plant
    ``X(k+1) = (Phi + dPhi) X(k) + (theta + dtheta) du(k)``, ``y = H X``, the
    observer ``X^(k+1) = (I - LH)(Phi X^ + theta du) + L y(k+1)`` and
    ``du = -K_mpc X^``, the loop in ``[X; X^]`` is assembled and transformed to
    ``[X; Xbar]`` with ``Xbar = X - X^``.  ``perturbed_loop(loop) - loop.A`` is then
    the ``dA_c`` of eq. 6.1.

    Parameters
    ----------
    loop : NominalLoop
    delta_phi, delta_theta : array_like, optional
        As in :func:`error_matrices` (any ``dPhi`` is accepted here).

    Returns
    -------
    ndarray, shape (2 nx, 2 nx)
    """
    loop = _as_loop(loop)
    model, K, L, nx = loop.model, loop.K, loop.L, loop.nx
    dP = np.zeros((nx, nx)) if delta_phi is None else _delta_phi(model, delta_phi,
                                                                   structured=False)
    dT = np.zeros_like(model.theta) if delta_theta is None else _delta_theta(model, delta_theta)
    Pt, tt = model.Phi + dP, model.theta + dT
    LH = L @ model.H
    eye = np.eye(nx)
    A_xh = np.block([
        [Pt, -tt @ K],
        [LH @ Pt, (eye - LH) @ (model.Phi - model.theta @ K) - LH @ tt @ K],
    ])
    T = np.block([[eye, np.zeros((nx, nx))], [eye, -eye]])  # T = T^-1
    return T @ A_xh @ T


# -------------------------------------------------------------------------- the bounds
@dataclass(frozen=True, eq=False)
class BoundCurve:
    """``RB(w)`` of one mismatch type over a frequency grid, and its minimum.

    Attributes
    ----------
    kind : str
    omega : ndarray, shape (nw,)
        Frequencies, rad/sample (``z = e^(jw)``; the thesis's normalised frequency is
        ``w / pi``).
    rb : ndarray, shape (nw,)
        ``RB(w)`` (:data:`BOUND_KINDS`).
    min : float
        ``min_w RB(w)``, refined between the grid points around the grid minimum.
    omega_min : float
        Where it occurs (rad/sample).
    bounds : str
        The quantity that must stay below ``min`` (:data:`BOUND_KINDS`).
    source : str
        Theorem / corollary used.
    """

    kind: str
    omega: np.ndarray
    rb: np.ndarray
    min: float
    omega_min: float
    bounds: str
    source: str

    @property
    def f_min(self) -> float:
        """Normalised frequency of the minimum, ``omega_min / pi`` (the thesis's axis)."""
        return self.omega_min / np.pi

    def at(self, omega) -> np.ndarray:
        """``RB`` linearly interpolated at ``omega`` (rad/sample)."""
        return np.interp(omega, self.omega, self.rb)


def frequency_grid(points: int = DEFAULT_POINTS) -> np.ndarray:
    """Uniform grid ``0 .. pi`` rad/sample (both ends included), ``points >= 2``."""
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 2:
        raise WorkbenchError(f"points: expected an integer >= 2, got {points!r}")
    return np.linspace(0.0, np.pi, int(points))


def _omegas(omegas) -> np.ndarray:
    if omegas is None:
        return frequency_grid()
    try:
        w = np.asarray(omegas, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError("omegas: expected real frequencies in rad/sample") from exc
    w = np.atleast_1d(w)
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)):
        raise WorkbenchError(f"omegas: expected a non-empty 1-D array of finite frequencies "
                             f"(rad/sample), got shape {w.shape}")
    return w


def _check_kinds(kinds) -> tuple[str, ...]:
    if isinstance(kinds, str):
        kinds = (kinds,)
    kinds = tuple(kinds)
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        raise WorkbenchError(f"kinds: expected a subset of {', '.join(KINDS)}, got {kinds!r}")
    return kinds


SIGMA_MAX_RTOL = 1e-12
"""Relative accuracy promised by :func:`sigma_max`.  The largest eigenvalue of the Gram
matrix ``G = X^H X`` (or ``X X^H``, the smaller one) has an absolute backward error of
about ``k eps ||G|| = k eps sigma_max^2`` (``k = min(m, n)``), so ``sqrt`` of it is
``sigma_max`` to a relative ``k eps / 2`` -- far inside this bound (and inside the
``1e-8`` every reported radius, bound and margin is reproduced to); unlike ``sigma_min``,
``sigma_max`` loses nothing to the squaring."""


def sigma_max(X) -> np.ndarray:
    """Largest singular value of each matrix of a stack ``(..., m, n)``.

    One batched ``eigvalsh`` of the smaller Gram matrix instead of a batched SVD (cheaper;
    accurate to :data:`SIGMA_MAX_RTOL` relative).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.analysis.robustness import sigma_max
    >>> float(sigma_max(np.array([[3.0, 0.0], [0.0, -4.0]])))
    4.0
    >>> sigma_max(np.stack([np.eye(2), 2.0 * np.eye(2)])).tolist()
    [1.0, 2.0]
    """
    X = np.asarray(X)
    if X.ndim < 2:
        raise WorkbenchError(f"X: expected a matrix or a stack of matrices, got shape {X.shape}")
    if X.shape[-1] == 0 or X.shape[-2] == 0:
        return np.zeros(X.shape[:-2])
    Xh = np.conj(np.swapaxes(X, -1, -2))
    G = Xh @ X if X.shape[-1] <= X.shape[-2] else X @ Xh
    return np.sqrt(np.maximum(np.linalg.eigvalsh(G)[..., -1], 0.0))


_sigma_max = sigma_max
"""Private alias kept for ``studies/claims/ch6.py`` (not edited in this change)."""


def _twin_half(B: np.ndarray) -> np.ndarray | None:
    """``C`` when ``B = [C, C]`` (eq. 6.1's factor ``B = [I; I - LH] [I, I]``), else None.

    Then ``||X B||_2 = sqrt(2) ||X C||_2`` for every ``X`` (``[I, I] [I, I]^T = 2 I``): the
    sweeps solve for half the columns and take the Gram matrix of half the size."""
    n = B.shape[1]
    if n % 2 or not np.array_equal(B[:, : n // 2], B[:, n // 2:]):
        return None
    return B[:, : n // 2]


def _rb_values(loop: NominalLoop, kinds: Sequence[str], w: np.ndarray) -> dict[str, np.ndarray]:
    """``RB(w)`` for every kind on ``w``: one batched solve and batched SVDs.

    The nominal loop is asymptotically stable (checked by the callers), so
    ``A_c - e^(jw) I`` is invertible on the whole unit circle.
    """
    N = loop.A.shape[0]
    Z = loop.A[None, :, :] - np.exp(1j * w)[:, None, None] * np.eye(N)[None, :, :]
    out: dict[str, np.ndarray] = {}
    if any(k in ("phi", "unstructured") for k in kinds):
        smin = np.linalg.svd(Z, compute_uv=False)[..., -1]  # ||M||_2 = 1 / sigma_min(A_c - zI)
        if "unstructured" in kinds:
            out["unstructured"] = smin
        if "phi" in kinds:
            out["phi"] = smin / np.sqrt(2.0)
    if any(k in ("general", "theta", "delay") for k in kinds):
        C = _twin_half(loop.B)
        Bs = loop.B if C is None else C
        MB = np.linalg.solve(Z, np.broadcast_to(Bs.astype(complex), (w.size,) + Bs.shape))
        nMB = sigma_max(MB) * (1.0 if C is None else math.sqrt(2.0))
        nK = loop.norm_K
        if "general" in kinds:
            out["general"] = 1.0 / nMB
        for k in ("theta", "delay"):
            if k in kinds:
                out[k] = 1.0 / (nMB * nK) if nK > 0 else np.full(w.shape, np.inf)
    if "gain" in kinds:
        # B_k = [I; I - LH] theta [-K, K] has rank nu: ||M B_k|| = ||M b c||, b and c thin
        th = loop.model.theta
        b = np.vstack([th, (np.eye(loop.nx) - loop.L @ loop.model.H) @ th]).astype(complex)
        c = np.hstack([-loop.K, loop.K])
        Mb = np.linalg.solve(Z, np.broadcast_to(b, (w.size,) + b.shape))
        nMBk = sigma_max(Mb @ c[None]) if c.shape[0] > 1 else (
            np.linalg.norm(Mb[..., 0], axis=-1) * np.linalg.norm(c))
        with np.errstate(divide="ignore"):
            out["gain"] = np.where(nMBk > 0, 1.0 / nMBk, np.inf)
    return out


def _refine(loop, kinds: Sequence[str], w: np.ndarray,
            vals: dict[str, np.ndarray], passes: int = 3, points: int = 17
            ) -> dict[str, tuple[float, float]]:
    """``(min, w_min)`` per kind, zooming on ``[w_(i-1), w_(i+1)]`` around the grid minimum.

    ``loop``: a :class:`NominalLoop` (:func:`_rb_values`) or a function ``(kinds, w) ->
    {kind: values}``.  Kinds whose grid minimum falls on the same grid point are refined
    together (one batched evaluation per pass); each pass shrinks the interval to one sub-step
    around the best point found so far.
    """
    idx = {k: int(np.argmin(vals[k])) for k in kinds}
    best = {k: (float(vals[k][i]), float(w[i])) for k, i in idx.items()}
    if w.size < 3 or not np.all(np.diff(w) > 0):
        return best
    for i in sorted(set(idx.values())):
        group = [k for k in kinds if idx[k] == i]
        lo, hi = float(w[max(i - 1, 0)]), float(w[min(i + 1, w.size - 1)])
        for _ in range(passes):
            ws = np.linspace(lo, hi, points)
            v = loop(group, ws) if callable(loop) else _rb_values(loop, group, ws)
            for k in group:
                j = int(np.argmin(v[k]))
                if v[k][j] < best[k][0]:
                    best[k] = (float(v[k][j]), float(ws[j]))
            step = (hi - lo) / (points - 1)
            at = [best[k][1] for k in group]
            lo, hi = max(min(at) - step, float(w[0])), min(max(at) + step, float(w[-1]))
    return best


def robustness_bounds(
    loop: NominalLoop | UnconstrainedMPC,
    kinds: Iterable[str] = ("general", "phi", "theta", "gain"),
    omegas=None,
    *,
    observer_gain="dmc",
    refine: bool = True,
) -> dict[str, BoundCurve]:
    """Robustness bounds ``RB(w)`` of Table 6.2 (reconstructed) over a frequency grid.

    ``RB(w)`` per kind is listed in the module docstring and :data:`BOUND_KINDS`
    (Theorem 6.2, Corollaries 6.1 / 6.2 with ``dA_c = B E``, ``B`` on the left, so the
    norms are ``||M(w) B(w)||``).  The loop is asymptotically stable under every
    mismatch whose bounded quantity is below ``min_w RB(w)``.

    Parameters
    ----------
    loop : NominalLoop or UnconstrainedMPC
        The nominal loop (a design is wrapped with :func:`nominal_loop` and
        ``observer_gain``).  It must be asymptotically stable (condition 1 of the
        theorems).
    kinds : iterable of str
        Subset of :data:`KINDS`.
    omegas : array_like, optional
        Frequencies in rad/sample (default :func:`frequency_grid`, 401 points on
        ``[0, pi]``).  The minimum is taken over these (refined locally when
        ``refine``), so cover ``[0, pi]`` for the bound to be the theorem's.
    observer_gain : "dmc", "deadbeat" or array_like
        Used only when ``loop`` is a design.
    refine : bool
        Refine the minimum between the neighbouring grid points (vectorised zoom).

    Returns
    -------
    dict of str to BoundCurve

    Raises
    ------
    WorkbenchError
        Bad arguments, or a nominal loop that is not asymptotically stable.

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> rb = wb.robustness_bounds(ctrl, ("general", "gain"))
    >>> round(rb["gain"].min, 6), rb["gain"].omega_min
    (0.095779, 0.0)
    """
    if isinstance(loop, UnconstrainedMPC):
        loop = nominal_loop(loop, observer_gain)
    loop = _as_loop(loop)
    kinds = _check_kinds(kinds)
    w = _omegas(omegas)
    if loop.verdict != "stable":
        raise WorkbenchError(
            f"loop: the nominal loop is {loop.verdict} (spectral radius "
            f"{loop.spectral_radius:.6g}); Theorems 6.1/6.2 need an asymptotically stable "
            "nominal system"
        )
    vals = _rb_values(loop, kinds, w)
    if refine:
        best = _refine(loop, kinds, w, vals)
    else:
        best = {k: (float(np.min(v)), float(w[int(np.argmin(v))])) for k, v in vals.items()}
    return {k: BoundCurve(kind=k, omega=w, rb=vals[k], min=best[k][0], omega_min=best[k][1],
                          bounds=BOUND_KINDS[k]["bounds"], source=BOUND_KINDS[k]["source"])
            for k in kinds}


def stability_radius(A, omegas=None, *, refine: bool = True) -> tuple[float, float]:
    """Unstructured (complex) stability radius of a Schur-stable ``A`` (Theorem 6.2).

    ``r(A) = min_w sigma_min(A - e^(jw) I) = 1 / max_w ||M(w)||_2``: every ``dA`` with
    ``||dA||_2 < r(A)`` keeps ``A + dA`` stable.  The minimum is taken on ``omegas``
    (default :func:`frequency_grid`) and, with ``refine``, zoomed between the neighbouring
    grid points exactly as :func:`robustness_bounds` does for its ``"unstructured"`` kind
    (the same numbers).

    Returns
    -------
    (radius, omega_min)

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.analysis.robustness import stability_radius
    >>> r, w = stability_radius(np.diag([0.5, -0.2]))
    >>> round(r, 12), round(w, 12)
    (0.5, 0.0)
    """
    try:
        A = np.asarray(A, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError("A: expected a real square matrix") from exc
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0 \
            or not np.all(np.isfinite(A)):
        raise WorkbenchError(f"A: expected a finite real square matrix, got shape {A.shape}")
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    if rho >= 1.0:
        raise WorkbenchError(f"A: the stability radius is that of a Schur-stable matrix "
                             f"(spectral radius {rho:.6g} >= 1)")
    w = _omegas(omegas)
    eye = np.eye(A.shape[0])

    def values(kinds, ws):
        Z = A[None] - np.exp(1j * ws)[:, None, None] * eye[None]
        return {"unstructured": np.linalg.svd(Z, compute_uv=False)[..., -1]}

    vals = values(("unstructured",), w)
    if refine:
        r, wmin = _refine(values, ("unstructured",), w, vals)["unstructured"]
    else:
        i = int(np.argmin(vals["unstructured"]))
        r, wmin = float(vals["unstructured"][i]), float(w[i])
    return float(r), float(wmin)


def robustness_bound(loop, kind: str, omegas=None, **kw) -> BoundCurve:
    """``RB(w)`` of one mismatch type (Table 6.2, reconstructed; Thm 6.2, Cors 6.1-6.2).

    Parameters
    ----------
    loop : NominalLoop or UnconstrainedMPC
    kind : str
        One of :data:`KINDS`.
    omegas : array_like, optional
        Frequencies in rad/sample, shape ``(nw,)``.
    **kw
        ``observer_gain``, ``refine`` as in :func:`robustness_bounds`.

    Returns
    -------
    BoundCurve
    """
    return robustness_bounds(loop, (kind,), omegas, **kw)[kind]


# ---------------------------------------------------- Theorem 6.1, Corollary 6.2 as such
def theorem_6_1_margin(A, delta_A, omegas=None, eps=None) -> tuple[float, float, float]:
    """Grid check of Theorem 6.1: ``min sigma_min(A + e dA - e^(jw) I)`` over ``e``, ``w``.

    Theorem 6.1 (eq. 6.8): if ``A`` is stable and ``A + e dA - e^(jw) I`` is
    invertible for all ``e in [0, 1]`` and all ``w``, then ``A + dA`` is stable.  On
    a grid this is a numerical check, not a proof; a positive margin that is large
    against the grid spacing times ``||dA||`` is convincing.

    Parameters
    ----------
    A, delta_A : array_like, shape (N, N)
    omegas : array_like, optional
        rad/sample, default :func:`frequency_grid`.
    eps : array_like, optional
        Homotopy values in ``[0, 1]``, default 21 points.

    Returns
    -------
    (margin, e, w) : tuple of float
        Smallest singular value found and where.

    Examples
    --------
    >>> import numpy as np, workbench as wb
    >>> A = np.diag([0.5, -0.2])
    >>> margin, e, w = wb.theorem_6_1_margin(A, 0.1 * np.eye(2))
    >>> round(margin, 12), e, w   # A + 0.1 I keeps every pole 0.4 inside the circle
    (0.4, 1.0, 0.0)
    """
    A = np.asarray(A, dtype=float)
    dA = np.asarray(delta_A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or dA.shape != A.shape:
        raise WorkbenchError(f"A, delta_A: expected two square matrices of one shape, got "
                             f"{A.shape} and {dA.shape}")
    w = _omegas(omegas)
    e = np.linspace(0.0, 1.0, 21) if eps is None else np.atleast_1d(np.asarray(eps, float))
    if e.ndim != 1 or np.any((e < 0) | (e > 1)) or not np.all(np.isfinite(e)):
        raise WorkbenchError("eps: expected homotopy values in [0, 1]")
    N = A.shape[0]
    Z = (A[None, None] + e[:, None, None, None] * dA[None, None]
         - np.exp(1j * w)[None, :, None, None] * np.eye(N)[None, None])
    s = np.linalg.svd(Z, compute_uv=False)[..., -1]
    i, j = np.unravel_index(int(np.argmin(s)), s.shape)
    return float(s[i, j]), float(e[i]), float(w[j])


def corollary_6_2_bound(loop: NominalLoop, Pi, B=None, omegas=None) -> BoundCurve:
    """Highly structured perturbations (Corollary 6.2): ``|E| <= mu Pi`` elementwise.

    With ``dA_c = B E`` and ``|E_ij| <= mu Pi_ij``, ``rho(M B E) <= mu rho(|M B| Pi)``
    (Perron-Frobenius monotonicity), so the loop is stable if
    ``mu < 1 / rho(|M(w) B| Pi)`` for all ``w``.  This is the elementwise reading of
    the printed ``mu < 1 / ||Pi B M||`` (which does not follow for a matrix ``Pi``).
    For the scalar gain error (``E = dk I``, ``Pi = I``, ``B = B_k`` of rank one) it gives
    ``|dk| < 1 / rho(|M B_k|)``, never below Corollary 6.1's ``1 / ||M B_k||``.

    Parameters
    ----------
    loop : NominalLoop
    Pi : array_like, shape (q, 2 nx), non-negative
        Elementwise bound pattern of ``E``.
    B : array_like, shape (2 nx, q), optional
        Known left factor; default ``loop.B``.
    omegas : array_like, optional

    Returns
    -------
    BoundCurve
        ``rb`` is the bound on ``mu``.

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> import numpy as np
    >>> loop = wb.nominal_loop(ctrl)
    >>> cb = wb.corollary_6_2_bound(loop, np.ones((loop.B.shape[1], loop.A.shape[0])))
    >>> bool(0.0 < cb.min < 1.0)
    True
    """
    loop = _as_loop(loop)
    Bm = loop.B if B is None else np.asarray(B, dtype=float)
    P = np.asarray(Pi, dtype=float)
    N = loop.A.shape[0]
    if Bm.ndim != 2 or Bm.shape[0] != N:
        raise WorkbenchError(f"B: expected {N} rows, got shape {Bm.shape}")
    if P.shape != (Bm.shape[1], N) or np.any(P < 0) or not np.all(np.isfinite(P)):
        raise WorkbenchError(f"Pi: expected a finite non-negative ({Bm.shape[1]}, {N}) matrix, "
                             f"got shape {P.shape}")
    if loop.verdict != "stable":
        raise WorkbenchError(f"loop: the nominal loop is {loop.verdict}; Corollary 6.2 needs "
                             "an asymptotically stable nominal system")
    w = _omegas(omegas)
    Z = loop.A[None] - np.exp(1j * w)[:, None, None] * np.eye(N)[None]
    MB = np.linalg.solve(Z, np.broadcast_to(Bm.astype(complex), (w.size,) + Bm.shape))
    R = np.abs(MB) @ P
    rho = np.max(np.abs(np.linalg.eigvals(R)), axis=-1)
    with np.errstate(divide="ignore"):
        rb = np.where(rho > 0, 1.0 / rho, np.inf)
    i = int(np.argmin(rb))
    return BoundCurve(kind="structured", omega=w, rb=rb, min=float(rb[i]),
                      omega_min=float(w[i]), bounds="mu with |E| <= mu Pi elementwise",
                      source="Corollary 6.2 (elementwise, spectral-radius reading)")


# -------------------------------------------------------------- parameter conversions
_READINGS = ("thesis", "consistent")


def _reading(reading: str) -> str:
    if reading not in _READINGS:
        raise WorkbenchError(f"reading: expected 'thesis' or 'consistent', got {reading!r}")
    return reading


def _rb_value(rb) -> float:
    try:
        v = float(rb)
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"rb: expected a robustness bound >= 0, got {rb!r}") from exc
    if not np.isfinite(v) or v < 0:
        raise WorkbenchError(f"rb: expected a finite robustness bound >= 0, got {rb!r}")
    return v


def relative_step_bound(rb, S, reading: str = "consistent") -> float:
    """Uniform relative error ``ds`` of step coefficients allowed by a ``theta`` bound.

    Sec. 6.3.4: with ``|dS_i| <= ds |S_i|``, ``Theta = sum dS_i^2 <= ds^2 sum S_i^2``.

    * ``"thesis"``: the thesis compares ``Theta`` itself with ``RB``
      (``5.7814 ds^2 <= 0.033``), so ``ds = sqrt(RB / sum S_i^2)``;
    * ``"consistent"``: ``RB`` bounds ``||dtheta|| = Theta^(1/2)`` (Corollary 6.1),
      so ``ds = RB / sqrt(sum S_i^2)``.

    Parameters
    ----------
    rb : float
        ``min_w RB_theta(w)``.
    S : array_like
        The uncertain step coefficients (all of ``theta``, or one ``S_i``).
    reading : {"thesis", "consistent"}

    Returns
    -------
    float
        ``ds`` (a fraction; times 100 for per cent).
    """
    v = _rb_value(rb)
    reading = _reading(reading)
    try:
        s = np.atleast_1d(np.asarray(S, dtype=float)).ravel()
    except (TypeError, ValueError) as exc:
        raise WorkbenchError("S: expected real step coefficients") from exc
    ss = float(np.sum(s**2))
    if s.size == 0 or not np.isfinite(ss) or ss <= 0:
        raise WorkbenchError("S: expected finite step coefficients, not all zero")
    return float(np.sqrt(v / ss)) if reading == "thesis" else float(v / np.sqrt(ss))


def slow_parameter_bound(rb, direction: Sequence[float] = (1.0, -1.0),
                         reading: str = "consistent") -> float:
    """Allowed change ``|dr|`` of one slow-model parameter from a ``phi`` bound.

    A slow parameter ``r`` enters the last row of ``Phi`` along a fixed ``direction``
    (for ``A2 = 1 - a q^-1`` in the incremental form, ``r_1 = 1 + a``,
    ``r_2 = -a``: ``dphi = da [.., -1, 1]``, ``||dphi|| = sqrt(2) |da|``).

    * ``"thesis"``: sec. 6.3.4 sets ``||dphi|| = 2 (dr)^2`` (the squared norm) and
      compares it with ``RB``: ``|dr| = sqrt(RB) / ||direction||``;
    * ``"consistent"``: ``||dphi|| = ||direction|| |dr| <= RB``:
      ``|dr| = RB / ||direction||``.

    Parameters
    ----------
    rb : float
        ``min_w RB_phi(w)``.
    direction : sequence of float
        ``d phi / d r``.
    reading : {"thesis", "consistent"}

    Returns
    -------
    float
    """
    v = _rb_value(rb)
    reading = _reading(reading)
    try:
        g = float(np.linalg.norm(np.asarray(direction, dtype=float)))
    except (TypeError, ValueError) as exc:
        raise WorkbenchError("direction: expected a real vector") from exc
    if not np.isfinite(g) or g <= 0:
        raise WorkbenchError("direction: expected a finite, non-zero vector")
    return float(np.sqrt(v) / g) if reading == "thesis" else float(v / g)


# ------------------------------------------------------------------------ sensitivity
@dataclass(frozen=True, eq=False)
class Sensitivity:
    """Finite-difference sensitivity of ``RB(w)`` to one tuning parameter (sec. 6.3.5).

    Attributes
    ----------
    param : str
    base : float
        Point the derivative is taken at.
    step : float
        ``h``.
    scheme : str
        ``"central"``: ``(RB(base + h) - RB(base - h)) / 2h``;
        ``"forward"``: ``(RB(base + h) - RB(base)) / h``.
    points : tuple of float
        The two parameter values evaluated.
    omega : ndarray
        Frequencies (rad/sample).
    drb : dict of str to ndarray
        ``dRB/dzeta`` per kind at ``omega``.
    rb : dict of str to tuple of ndarray
        ``RB`` at the two points.
    norm_K : tuple of float
        ``||K_mpc||`` at the two points.
    """

    param: str
    base: float
    step: float
    scheme: str
    points: tuple[float, float]
    omega: np.ndarray
    drb: dict[str, np.ndarray]
    rb: dict[str, tuple[np.ndarray, np.ndarray]]
    norm_K: tuple[float, float]

    @property
    def dK(self) -> float:
        """``d||K_mpc|| / dzeta`` by the same difference."""
        return (self.norm_K[1] - self.norm_K[0]) / (self.points[1] - self.points[0])

    def per_gain(self, kind: str) -> np.ndarray:
        """``dRB / d(-||K_mpc||)``: change of ``RB`` per unit *reduction* of the gain.

        Compares tuning parameters "at the same controller gain" (sec. 6.3.5):
        ``-(dRB/dzeta) / (d||K||/dzeta)``; NaN where the gain does not change.
        """
        if kind not in self.drb:
            raise WorkbenchError(f"kind: {kind!r} was not computed (have {sorted(self.drb)})")
        dK = self.dK
        if dK == 0:
            return np.full_like(self.drb[kind], np.nan)
        return -self.drb[kind] / dK


def rb_sensitivity(
    design: Callable[[Any], UnconstrainedMPC],
    base: float,
    step: float,
    *,
    param: str = "zeta",
    scheme: str = "central",
    omegas=None,
    kinds: Iterable[str] = ("general", "phi", "theta", "gain"),
    observer_gain="dmc",
) -> Sensitivity:
    """``dRB(w)/dzeta`` by finite differences (sec. 6.3.5, Table 6.3).

    Parameters
    ----------
    design : callable
        ``design(zeta) -> UnconstrainedMPC``; called at the two difference points (an
        integer parameter such as ``P`` or ``M`` receives ints when ``base`` and
        ``step`` are ints).
    base : float
        Where the derivative is taken.
    step : float
        ``h > 0``.
    param : str
        Name, for the record.
    scheme : {"central", "forward"}
        Central differences, or forward ones where ``base - h`` is not a valid design
        (``M = 1``, ``lam = 0``).
    omegas : array_like, optional
        Frequencies (rad/sample) at which ``RB`` is differenced.
    kinds : iterable of str
    observer_gain : "dmc", "deadbeat", array_like or callable
        Observer gain; a callable gets the design's model (for designs whose ``nx``
        changes with the parameter, e.g. ``n = P``).

    Returns
    -------
    Sensitivity
    """
    if not callable(design):
        raise WorkbenchError("design: expected a callable zeta -> UnconstrainedMPC")
    if scheme not in ("central", "forward"):
        raise WorkbenchError(f"scheme: expected 'central' or 'forward', got {scheme!r}")
    try:
        h_ok = bool(np.isfinite(step) and step > 0)
    except TypeError:
        h_ok = False
    if not h_ok:
        raise WorkbenchError(f"step: expected a finite step h > 0, got {step!r}")
    kinds = _check_kinds(kinds)
    w = _omegas(omegas)
    pts = (base - step, base + step) if scheme == "central" else (base, base + step)
    rbs, nks = [], []
    for p in pts:
        ctrl = design(p)
        if not isinstance(ctrl, UnconstrainedMPC):
            raise WorkbenchError(f"design: returned {type(ctrl).__name__} for {param} = {p!r}, "
                                 "expected an UnconstrainedMPC")
        L = observer_gain(ctrl.model) if callable(observer_gain) else observer_gain
        loop = nominal_loop(ctrl, L)
        curves = robustness_bounds(loop, kinds, w, refine=False)
        rbs.append({k: curves[k].rb for k in kinds})
        nks.append(loop.norm_K)
    dz = float(pts[1] - pts[0])
    drb = {k: (rbs[1][k] - rbs[0][k]) / dz for k in kinds}
    return Sensitivity(param=str(param), base=float(base), step=float(step), scheme=scheme,
                       points=(float(pts[0]), float(pts[1])), omega=w, drb=drb,
                       rb={k: (rbs[0][k], rbs[1][k]) for k in kinds},
                       norm_K=(float(nks[0]), float(nks[1])))


# ---------------------------------------------------------------------------- review
def perturbation_report(ctrl: UnconstrainedMPC, observer_gain="dmc", omegas=None
                        ) -> dict[str, Any]:
    """Minimum perturbation bound per mismatch type and where it occurs (for ``review``).

    Parameters
    ----------
    ctrl : UnconstrainedMPC
    observer_gain : "dmc", "deadbeat" or array_like (nx, ny)
    omegas : array_like, optional
        rad/sample; default 401 points on ``[0, pi]``.

    Returns
    -------
    dict
        ``{"method", "observer", "norm_K", "nominal": {"spectral_radius", "verdict"},
        "bounds": {kind: {"min", "omega", "frequency_normalized", "frequency",
        "bounds", "source"}}}`` with ``omega`` in rad/sample, ``frequency_normalized``
        ``= omega / pi`` and ``frequency`` in rad per time unit (``omega / Ts``, None
        without ``Ts``).  For a nominal loop that is not asymptotically stable every
        ``min`` is 0.0 and ``omega`` None (the theorems do not apply).

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> rep = wb.perturbation_report(ctrl)
    >>> rep["nominal"]["verdict"], round(rep["bounds"]["gain"]["min"], 6)
    ('stable', 0.095779)
    """
    loop = nominal_loop(ctrl, observer_gain)
    kinds = ("general", "phi", "theta", "gain", "delay", "unstructured")
    Ts = loop.model.Ts
    out: dict[str, Any] = {
        "method": "matrix perturbation, thesis sec. 6.3: RB(w) = Table 6.2 (reconstructed), "
                  "dA_c = B E with B on the left, 2-norms",
        "observer": observer_gain if isinstance(observer_gain, str) else "matrix",
        "norm_K": loop.norm_K,
        "nominal": {"spectral_radius": loop.spectral_radius, "verdict": loop.verdict},
        "bounds": {},
    }
    if loop.verdict != "stable":
        for k in kinds:
            out["bounds"][k] = {"min": 0.0, "omega": None, "frequency_normalized": None,
                                "frequency": None, **BOUND_KINDS[k],
                                "note": "nominal loop not asymptotically stable"}
        return out
    curves = robustness_bounds(loop, kinds, omegas)
    for k, c in curves.items():
        out["bounds"][k] = {
            "min": c.min, "omega": c.omega_min, "frequency_normalized": c.f_min,
            "frequency": (c.omega_min / Ts) if Ts else None, **BOUND_KINDS[k],
        }
    return out

