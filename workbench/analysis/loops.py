"""Poles of the loop true plant + dual-model observer + MPC (thesis sec. 2.7, Figs. 2.4-2.6).

:func:`observer_loop` builds the closed loop that :func:`workbench.simulate.simulate`
runs as one linear system, with the true plant as a *minimal* ZOH state space
(``scipy.signal.cont2discrete`` of ``tf2ss`` of the continuous plant; a dead
time adds past-input states; a discrete plant is realised directly).  With the
state ``z(k) = [x_p(k); X(k|k-1); u(k-1)]``::

    y(k)      = C_p x_p(k)
    X(k)      = (I - L H) X(k|k-1) + L y(k)             (no feedback: L = 0)
    du(k)     = -K X(k) + R Y_sp(k)
    u(k)      = u(k-1) + du(k)
    x_p(k+1)  = A_p x_p(k) + B_p u(k)
    X(k+1|k)  = Phi X(k) + theta du(k)

so ``z(k+1) = A_loop z(k) + B_sp Y_sp(k)`` and ``y(k) = C_loop z(k)``.

Poles.  ``A_loop`` carries the dual model's shift block, whose nilpotent part
makes ``numpy.linalg.eigvals`` unreliable for the small poles (DESIGN.md,
"Closed-loop poles").  Two treatments, named in :attr:`LoopResult.method`:

* ``"block-triangular"`` (no feedback, ``L = None``): the plant does not act on
  the controller, so ``A_loop`` is block lower-triangular with diagonal blocks
  ``A_p``, ``Phi - theta K`` and ``1`` (the input level: an input offset is
  never corrected).  The poles are the plant's discrete poles
  (``Plant.discrete_poles``, ``exp(s Ts)``, plus 0 per dead-time state), the
  exact model-loop poles of :func:`workbench.analysis.poles.closed_loop_poles`
  (orthonormal Krylov, explicit tolerance) and 1 -- no eigensolve of the full
  matrix.  An unstable plant therefore stays unstable (Fig. 2.5).
* ``"eigvals+condition"`` (feedback): the loop does not decouple; the poles are
  ``eigvals(A_loop)`` and the result carries the condition number ``kappa`` of
  the dominant pole (unit left / right eigenvectors) and the first-order bound
  ``kappa * eps * ||A_loop||_2`` on its error.  The dominant pole is simple and
  far from the cluster that rounding scatters around 0, so this bound is what
  limits the reported spectral radius.  (Under plant-model mismatch the
  observer's deadbeat poles at 0 move to a ring of radius about
  ``|mismatch|^(1/(n+1))``: a genuine feature of the loop, not rounding.)

The naive ``eigvals`` of the full matrix are kept beside the result either way.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

from workbench.analysis.poles import (
    DEFAULT_TOL,
    MARGINAL_TOL,
    PoleResult,
    closed_loop_poles,
    sort_poles,
    verdict,
)
from workbench.design.unconstrained import UnconstrainedMPC
from workbench.errors import WorkbenchError
from workbench.plants import ContinuousTF, DiscreteTF, as_plant

__all__ = ["LoopResult", "observer_loop", "plant_ss"]

_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True, eq=False)
class LoopResult:
    """The augmented loop and its poles.

    Attributes
    ----------
    A : ndarray, shape (nz, nz)
        ``A_loop`` (state ``[x_p; X(k|k-1); u(k-1)]``).
    B_sp : ndarray, shape (nz, P)
        Setpoint input matrix (``Y_sp`` over the horizon, as in ``R``).
    C : ndarray, shape (1, nz)
        Plant output ``y(k) = C z(k)``.
    plant : tuple of ndarray
        ``(A_p, B_p, C_p)``, the minimal ZOH realisation of the true plant.
    L : ndarray, shape (nx, 1)
        Observer gain used (zeros without feedback).
    feedback : bool
    poles : ndarray of complex
        The reported poles, by decreasing modulus (see :attr:`method`).
    naive : ndarray of complex
        ``numpy.linalg.eigvals(A)``, by decreasing modulus.
    method : str
        ``"block-triangular"`` or ``"eigvals+condition"`` (module docstring).
    dominant_condition : float
        Eigenvalue condition number of the naive pole of largest modulus.
    error_bound : float
        ``dominant_condition * eps * ||A||_2``, first-order bound on the
        rounding error of that pole.
    model_loop : PoleResult or None
        Exact poles of ``Phi - theta K`` (block-triangular case).
    marginal_tol : float
    """

    A: np.ndarray
    B_sp: np.ndarray
    C: np.ndarray
    plant: tuple
    L: np.ndarray
    feedback: bool
    poles: np.ndarray
    naive: np.ndarray
    method: str
    dominant_condition: float
    error_bound: float
    model_loop: PoleResult | None = field(default=None, repr=False)
    marginal_tol: float = MARGINAL_TOL

    @property
    def spectral_radius(self) -> float:
        """``max |z|`` over :attr:`poles`."""
        return float(np.max(np.abs(self.poles))) if self.poles.size else 0.0

    @property
    def spectral_radius_naive(self) -> float:
        """``max |z|`` over :attr:`naive`."""
        return float(np.max(np.abs(self.naive))) if self.naive.size else 0.0

    @property
    def dominant(self) -> complex:
        """Pole of largest modulus (the one with non-negative imaginary part)."""
        p = self.poles
        top = p[np.isclose(np.abs(p), np.abs(p[0]), rtol=1e-9, atol=1e-14)]
        return complex(top[np.argmax(top.imag)])

    @property
    def verdict(self) -> str:
        """``stable`` / ``marginal`` / ``unstable`` from :attr:`spectral_radius`."""
        return verdict(self.spectral_radius, self.marginal_tol)

    def simulate(self, steps: int, setpoint: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Run the linear loop from rest for a constant setpoint: ``(y, u)``, shape ``(steps,)``."""
        z = np.zeros(self.A.shape[0])
        ysp = np.full(self.B_sp.shape[1], float(setpoint))
        y = np.zeros(steps)
        u = np.zeros(steps)
        for k in range(steps):
            y[k] = (self.C @ z).item()
            z = self.A @ z + self.B_sp @ ysp
            u[k] = z[-1]
        return y, u


def plant_ss(plant, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimal ZOH state space ``(A_p, B_p, C_p)`` of a strictly proper SISO plant.

    A continuous plant ``num/den e^(-delay s)`` is realised by ``tf2ss`` and
    discretised with ``scipy.signal.cont2discrete(..., method="zoh")``.  A dead
    time ``delay = (d + f) Ts`` (``d`` integer, ``0 <= f < 1``) adds the past
    inputs as states, with the modified-z split
    ``x(k+1) = A x + G0 u(k-d) + G1 u(k-d-1)`` for ``f > 0``.  A
    :class:`~workbench.plants.DiscreteTF` in ``q^-1`` is realised with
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
        return _delay_line(A, B, np.zeros_like(B), C, plant.delay)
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
        return _delay_line(A, B, np.zeros_like(B), C, d)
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
    return _delay_line(Ad, G0, Ea @ Gf, Cc, d)


def _delay_line(A, G0, G1, C, d: int):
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


def _plant_poles(plant, Ts: float, n_states: int) -> np.ndarray:
    """Discrete poles of the realisation of :func:`plant_ss`, from the plant's own poles."""
    p = np.asarray(plant.discrete_poles(Ts)[0], dtype=complex)
    return np.concatenate([p, np.zeros(n_states - p.size, dtype=complex)])


def _gain(model, L) -> np.ndarray:
    from workbench.estimation import observers

    if isinstance(L, str):
        if L == "dmc":
            return observers.dmc(model)
        if L == "deadbeat":
            return observers.deadbeat(model)
        raise WorkbenchError(f"L: expected None, 'dmc', 'deadbeat' or a matrix, got {L!r}")
    Lm = np.asarray(L, dtype=float)
    if Lm.size != model.nx or not np.all(np.isfinite(Lm)):
        raise WorkbenchError(
            f"L: expected {model.nx} finite gains (shape nx x 1), got shape {Lm.shape}"
        )
    if any(model.d):
        raise WorkbenchError("L: a gain matrix needs a model without dead-time shift (d = 0)")
    return Lm.reshape(model.nx, 1)


def observer_loop(
    ctrl: UnconstrainedMPC,
    plant,
    L=None,
    Ts: float | None = None,
    *,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> LoopResult:
    """Augmented loop of true plant, dual-model observer and unconstrained MPC; its poles.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        SISO design from :func:`workbench.design.unconstrained`.
    plant : Plant or python-control system
        True plant (continuous or discrete SISO, strictly proper).
    L : None, "dmc", "deadbeat" or array_like (nx, 1)
        ``None``: no feedback (``simulate(..., observer="none")``); ``"dmc"``:
        ``L = [1 .. 1]``; ``"deadbeat"``: :func:`workbench.estimation.deadbeat`;
        or a gain matrix (the ``observer=L`` of :func:`workbench.simulate.simulate`).
    Ts : float, optional
        Sampling interval (default: the model's, else the plant's).
    tol : float
        Relative Krylov tolerance of the model-loop poles (no-feedback case).
    marginal_tol : float
        Band around ``|z| = 1`` called marginal.

    Returns
    -------
    LoopResult
    """
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    model = ctrl.model
    if model.ny != 1 or model.nu != 1:
        raise WorkbenchError("ctrl: the loop helper is SISO (got a MIMO design)")
    plant = as_plant(plant)
    Ts = plant._resolve_Ts(model.Ts if Ts is None else Ts)
    feedback = L is not None
    Lm = _gain(model, L) if feedback else np.zeros((model.nx, 1))
    Ap, Bp, Cp = plant_ss(plant, Ts)
    npl, nx = Ap.shape[0], model.nx
    Phi, theta, H, K, R = model.Phi, model.theta, model.H, ctrl.K, ctrl.R
    # X(k) = Mx z and du(k) = Mdu z + R Y_sp with z = [x_p; X(k|k-1); u(k-1)]
    Mx = np.hstack([Lm @ Cp, np.eye(nx) - Lm @ H, np.zeros((nx, 1))])
    Mdu = -K @ Mx
    Mu = Mdu + np.hstack([np.zeros((1, npl + nx)), np.ones((1, 1))])
    A = np.vstack([np.hstack([Ap, np.zeros((npl, nx + 1))]) + Bp @ Mu,
                   Phi @ Mx + theta @ Mdu,
                   Mu])
    B_sp = np.vstack([Bp @ R, theta @ R, R])
    C = np.hstack([Cp, np.zeros((1, nx + 1))])

    w, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    i = int(np.argmax(np.abs(w)))
    s = abs(np.vdot(vl[:, i], vr[:, i])) / (np.linalg.norm(vl[:, i]) * np.linalg.norm(vr[:, i]))
    kappa = float("inf") if s == 0 else float(1.0 / s)
    bound = kappa * _EPS * float(np.linalg.norm(A, 2))
    naive = sort_poles(w)
    model_loop = None
    if feedback:
        poles, method = naive, "eigvals+condition"
    else:
        model_loop = closed_loop_poles(model, K, tol=tol, marginal_tol=marginal_tol)
        poles = sort_poles(np.concatenate([
            _plant_poles(plant, Ts, npl), model_loop.exact, np.ones(1, dtype=complex)]))
        method = "block-triangular"
    return LoopResult(
        A=A, B_sp=B_sp, C=C, plant=(Ap, Bp, Cp), L=Lm, feedback=feedback, poles=poles,
        naive=naive, method=method, dominant_condition=kappa, error_bound=bound,
        model_loop=model_loop, marginal_tol=marginal_tol,
    )
