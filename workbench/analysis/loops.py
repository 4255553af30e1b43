"""Poles of the loop true plant + dual-model observer + MPC (thesis sec. 2.7, Figs. 2.4-2.6).

:func:`observer_loop` builds the closed loop that :func:`workbench.simulation.loop.simulate`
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

The matrices are not assembled here: they are read off the one symbolic loop of
:func:`workbench.loop.symbolic.build_loop` (CasADi; the Jacobians of one sample, the gain
direction ``A1 = U1 V1`` from its gain channel).  Measured against the numpy block
assembly this replaced: the nominal and family matrices (``A_c``, ``A0``, ``U1``, ``V1``,
hence ``B0``, ``B1`` and every exact pole) are bit for bit the same; a loop at
``Delta k != 0`` (``(1 + Delta k) theta`` evaluated in the graph instead of
``A0 + Delta k A1``) and the plant loop differ by at most ``0.1 n eps ||A||``
(``tests/test_symbolic_loop.py`` asserts ``n eps ||A||``).

Poles.  ``A_loop`` carries the dual model's shift block, whose nilpotent part
makes ``numpy.linalg.eigvals`` unreliable for the small poles (DESIGN.md,
"Closed-loop poles").  Two treatments, named in :attr:`LoopResult.method`:

* ``"block-triangular"`` (no feedback, ``L = None``): the plant does not act on
  the controller, so ``A_loop`` is block lower-triangular with diagonal blocks
  ``A_p``, ``Phi - theta K`` and ``1`` (the input level: an input offset is
  never corrected).  The poles are the plant's discrete poles
  (``Plant.discrete_poles``, ``exp(s Ts)``, plus 0 per dead-time state), the
  exact model-loop poles of :func:`workbench.model.poles.closed_loop_poles`
  (orthonormal Krylov, explicit tolerance) and 1 -- no eigensolve of the full
  matrix.  An unstable plant therefore stays unstable (Fig. 2.5).
* ``"eigvals+condition"`` (feedback): the loop does not decouple; the poles are
  ``eigvals(A_loop)`` and the result carries the condition number ``kappa`` of
  the dominant pole (unit left / right eigenvectors) and the first-order bound
  ``kappa * eps * ||A_loop||_2`` on its error.  The dominant pole is simple and
  far from the cluster that rounding scatters around 0, so this bound is what
  limits the reported spectral radius.  The eigenvalues are then refined
  (:func:`~workbench.base.spectra.refine_eigenvalues`): a rounding cluster
  (a repeated plant pole scattered by ``eps^(1/m)``) is taken at its mean, and a
  pole within its error bound of a structural value (the plant's ``e^(p Ts)``,
  the model's open-loop poles, the input level ``1``) that the rank test
  confirms is taken exactly.  (Under plant-model mismatch the
  observer's deadbeat poles at 0 move to a ring of radius about
  ``|mismatch|^(1/(n+1))``: a genuine feature of the loop, not rounding.)

The naive ``eigvals`` of the full matrix are kept beside the result either way.
``gain=`` and ``delay=`` make the true plant ``(1 + Delta k)`` times the plant with
``Delta d`` extra samples of dead time (as in :func:`workbench.simulation.loop.simulate`).

Eq. 6.1: the mismatch loop
--------------------------
:func:`mismatch_loop` is the augmented loop of thesis eq. 6.1 (sec. 6.2): the
true plant is a dual model ``(Phi + Delta Phi, theta + Delta theta)`` of the
controller's model and the state is ``z = [X; Xbar]`` with the estimation error
``Xbar = X - X_hat`` (filter-form observer of gain ``L``)::

    X(k+1)    = (Phi + dPhi - (theta + dtheta) K) X + (theta + dtheta) K Xbar
    Xbar(k+1) = (I - L H)(dPhi - dtheta K) X + (I - L H)(Phi + dtheta K) Xbar

so ``A = A_c + Delta A_c`` with ``A_c = [[Phi - theta K, theta K], [0, (I - L H) Phi]]``
(eq. 4.6 and the observer, separated) and
``Delta A_c = [I; I - L H] [dPhi - dtheta K, dtheta K]`` (eq. 6.1).  The
mismatch types of secs. 6.2.1-6.2.4 are parameters: ``dPhi`` (slow dynamics,
any ``nx x nx`` matrix; the thesis's is the last row only), ``dtheta`` (fast
dynamics), ``gain`` (``Delta k``: the true step response is ``(1 + Delta k)``
times the model's) and ``delay`` (``Delta d`` samples: ``theta`` shifted down,
``Delta theta = Phi_s C_d - theta`` of sec. 6.2.4).  Together the true plant is
``Phi_t = Phi + dPhi``, ``theta_t = (1 + Delta k) (shift_Delta_d(theta) + dtheta)``.
A delay is accepted only when the order-``n`` model represents the delayed
plant exactly (its step response obeys the model's slow tail beyond ``n + 1``;
for ``1/(s+1)`` that is ``Delta d <= n``); otherwise use :func:`observer_loop`
with ``delay=``.

Exact poles of eq. 6.1 (method ``"kalman-split"``).  The nominal poles are known
without eigensolving the loop: ``A_c`` is block triangular, its poles are the
exact controller poles (:func:`~workbench.model.poles.closed_loop_poles`)
and the observer poles ``eig((I - L H) Phi) = eig(Phi - Phi L H)``, a rank-``ny``
update of ``Phi`` whose own poles are structural
(:meth:`DualModel.open_loop_poles`) and which is split the same way.  The
mismatch enters as a low-rank product ``Delta A_c = U V`` (``U`` spans
``[I; I - L H] [e_rows, dtheta]``, ``V`` the rows ``[dPhi_rows, 0]`` and
``[-K, K]``; the non-zero rows of ``dPhi`` are taken as they are, no SVD).
Let ``T`` be an orthonormal basis of the part of ``A_c`` that is controllable
from ``U`` and observable from ``V`` (block Arnoldi of
:func:`~workbench.base.spectra.krylov_basis` on ``(A_c, U)``, then on the
transposed compression with ``V``; relative tolerance ``tol``).  In Kalman
coordinates ``U V`` changes only that block, so the poles of ``A_c + U V`` are
the nominal poles outside it (*fixed*: exact, matched nearest-first against
``eig(T^T A_c T)``) and ``eig(T^T (A_c + U V) T)`` (*moving*: a small matrix,
of dimension ``co_dim``, 1-6 for the thesis cases).  The nilpotent shift blocks
of the dual model stay among the fixed poles, so ``numpy.linalg.eigvals``
rounding noise around 0 never enters the spectral radius.  The same split
makes the loop an affine family in the gain error, :class:`AffineLoop`:
``poles(Delta k)`` = ``fixed`` and ``eig(B0 + Delta k B1)``, which
:mod:`workbench.analysis.margins` uses for exact gain margins.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.signal

from workbench.base.affine import AffineLoop, affine_split
from workbench.base.errors import WorkbenchError
from workbench.base.spectra import (
    DEFAULT_TOL,
    MARGINAL_TOL,
    PoleResult,
    Stability,
    classify,
    refine_eigenvalues,
    sort_poles,
)
from workbench.base.tol import EPS
from workbench.design.mpc import UnconstrainedMPC, undelayed_design
from workbench.loop.symbolic import (
    build_loop,
    check_delay,
    check_matrix,
    max_delay,
    observer_matrix,
)
from workbench.model.plants import as_plant
from workbench.model.poles import channel_balance, closed_loop_poles
from workbench.model.realize import plant_poles

__all__ = [
    "LoopResult",
    "MismatchLoop",
    "gain_families",
    "gain_family",
    "max_delay",
    "mismatch_loop",
    "nominal_matrix",
    "observer_loop",
    "plant_gain_family",
]



class _LoopPoles:
    """Summary properties shared by the loop results (``poles`` sorted by modulus)."""

    poles: np.ndarray
    naive: np.ndarray
    marginal_tol: float
    A: np.ndarray

    @cached_property
    def stability(self) -> Stability:
        """Verdict with its reason: a cluster of poles on the unit circle is one pole at
        its mean, simple or defective by the rank of ``(A - z I)^k``
        (:func:`workbench.base.spectra.classify`)."""
        return classify(self.poles, self.A, marginal_tol=self.marginal_tol)

    @property
    def spectral_radius(self) -> float:
        """``max |z|`` over :attr:`poles` (a cluster on the unit circle at its mean)."""
        return self.stability.spectral_radius if self.poles.size else 0.0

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
        """``stable`` / ``marginal`` / ``unstable`` (:attr:`stability`; a defective pole on
        the unit circle is ``unstable``)."""
        return self.stability.verdict


@dataclass(frozen=True, eq=False)
class LoopResult(_LoopPoles):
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
    B_ss : ndarray, shape (nz, 1), or None
        Input of the steady-state setpoint ``y_sp(inf)`` (designs with ``gamma_s > 0``).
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
    B_ss: np.ndarray | None = None

    def simulate(self, steps: int, setpoint: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Run the linear loop from rest for a constant setpoint: ``(y, u)``, shape ``(steps,)``."""
        z = np.zeros(self.A.shape[0])
        ysp = np.full(self.B_sp.shape[1], float(setpoint))
        drive = self.B_sp @ ysp
        if self.B_ss is not None:
            drive = drive + self.B_ss @ np.full(self.B_ss.shape[1], float(setpoint))
        y = np.zeros(steps)
        u = np.zeros(steps)
        for k in range(steps):
            y[k] = (self.C @ z).item()
            z = self.A @ z + drive
            u[k] = z[-1]
        return y, u


def _check_ctrl(ctrl) -> UnconstrainedMPC:
    """``ctrl``, on states that start at ``Ym(k|k)``: a dead-time shift ``d > 0`` becomes
    ``d`` shift states (:func:`workbench.design.mpc.undelayed_design`, the same loop)."""
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")

    return undelayed_design(ctrl)


def check_gain_error(gain) -> float:
    if isinstance(gain, bool) or not isinstance(gain, (int, float, np.integer, np.floating)) \
            or not np.isfinite(gain):
        raise WorkbenchError(f"gain: expected a finite relative gain error Delta k, got {gain!r}")
    return float(gain)


def _plant_model(ctrl: UnconstrainedMPC, plant, L, Ts: float, delay: int):
    """The symbolic plant loop (:func:`workbench.loop.symbolic.build_loop`) of
    :func:`observer_loop`: true plant ``(1 + Delta k) P`` with ``delay`` extra samples,
    observer ``L``, controller ``ctrl``; state ``[x_p; X(k|k-1); u(k-1)]``."""
    return build_loop(ctrl, plant, L, delay=delay, symbols=("dk",), Ts=Ts)


def _dominant_condition(A: np.ndarray) -> tuple[np.ndarray, float, float]:
    """``eigvals(A)``, the condition number of its dominant eigenvalue and the error bound."""
    if A.size == 0:
        return np.zeros(0, dtype=complex), 1.0, 0.0
    w, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    i = int(np.argmax(np.abs(w)))
    s = abs(np.vdot(vl[:, i], vr[:, i])) / (np.linalg.norm(vl[:, i]) * np.linalg.norm(vr[:, i]))
    kappa = float("inf") if s == 0 else float(1.0 / s)
    return w, kappa, kappa * EPS * float(np.linalg.norm(A, 2))


def observer_loop(
    ctrl: UnconstrainedMPC,
    plant,
    L=None,
    Ts: float | None = None,
    *,
    gain: float = 0.0,
    delay: int = 0,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> LoopResult:
    """Augmented loop of true plant, dual-model observer and unconstrained MPC; its poles.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        SISO design from :func:`workbench.design.mpc`.
    plant : Plant or python-control system
        True plant (continuous or discrete SISO, strictly proper).
    L : None, "dmc", "deadbeat" or array_like (nx, 1)
        ``None``: no feedback (``simulate(..., observer="none")``); ``"dmc"``:
        ``L = [1 .. 1]``; ``"deadbeat"``: :func:`workbench.estimation.deadbeat`;
        or a gain matrix (the ``observer=L`` of :func:`workbench.simulation.loop.simulate`).
    Ts : float, optional
        Sampling interval (default: the model's, else the plant's).
    gain : float
        Relative gain error ``Delta k`` of the true plant (``(1 + gain)`` times ``plant``).
    delay : int
        Extra dead time ``Delta d`` of the true plant, in samples.
    tol : float
        Relative Krylov tolerance of the model-loop poles (no-feedback case).
    marginal_tol : float
        Band around ``|z| = 1`` called marginal.

    Returns
    -------
    LoopResult

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> loop = wb.observer_loop(ctrl, plant, "dmc", gain=0.5)
    >>> loop.verdict, loop.method, round(loop.spectral_radius, 6)
    ('stable', 'eigvals+condition', 0.818731)
    """
    ctrl = _check_ctrl(ctrl)
    model = ctrl.model
    if model.ny != 1 or model.nu != 1:
        raise WorkbenchError("ctrl: the loop helper is SISO (got a MIMO design)")
    gain = check_gain_error(gain)
    delay = check_delay(delay)
    plant = as_plant(plant)
    Ts = plant._resolve_Ts(model.Ts if Ts is None else Ts)
    feedback = L is not None
    loop = _plant_model(ctrl, plant, L, Ts, delay)
    Lm = observer_matrix(model, L)
    A, B, C, _ = loop.linear(dk=gain)
    C = C[: model.ny]
    Ap, Bp, Cp = loop.plant
    npl = Ap.shape[0]
    Bp = (1.0 + gain) * Bp
    nsp = loop.n_setpoint
    B_sp, B_ss = B[:, :nsp], (B[:, nsp:] if ctrl.R_s is not None else None)
    w, kappa, bound = _dominant_condition(A)
    naive = sort_poles(w)
    model_loop = None
    if feedback:
        # rounding clusters at their means, structural poles (the plant's, the model's,
        # the input level 1) exact where the rank test confirms them
        structural = np.concatenate([plant_poles(plant, Ts, npl), model.open_loop_poles(),
                                     np.ones(1, dtype=complex)])
        poles, method = refine_eigenvalues(w, A, structural), "eigvals+condition"
    else:
        model_loop = closed_loop_poles(model, ctrl.K, tol=tol, marginal_tol=marginal_tol)
        poles = sort_poles(np.concatenate([
            plant_poles(plant, Ts, npl), model_loop.exact, np.ones(1, dtype=complex)]))
        method = "block-triangular"
    return LoopResult(
        A=A, B_sp=B_sp, C=C, plant=(Ap, Bp, Cp), L=Lm, feedback=feedback, poles=poles,
        naive=naive, method=method, dominant_condition=kappa, error_bound=bound,
        model_loop=model_loop, marginal_tol=marginal_tol, B_ss=B_ss,
    )


# ----------------------------------------------------------------------------- eq. 6.1


@dataclass(frozen=True, eq=False)
class MismatchLoop(_LoopPoles):
    """The eq. 6.1 loop ``z = [X; Xbar]`` at one mismatch, with its exact poles.

    Attributes
    ----------
    A : ndarray, shape (2 nx, 2 nx)
        ``A_c + Delta A_c`` (eq. 6.1).
    A_nominal : ndarray, shape (2 nx, 2 nx)
        ``A_c`` (no mismatch): ``[[Phi - theta K, theta K], [0, (I - L H) Phi]]``.
    U, V : ndarray
        Low-rank factors with ``A - A_nominal = U V``.
    B_sp : ndarray, shape (2 nx, sum P)
        Setpoint input: ``[theta_t R; (I - L H) dtheta R]``.
    C : ndarray, shape (ny, 2 nx)
        Plant output ``y = H X``.
    L, K, R : ndarray
        Observer gain (filter form), ``K_mpc`` and the setpoint gain ``R``.
    R_s, B_ss : ndarray or None
        Steady-state setpoint gain of the design (``gamma_s > 0``) and its loop input.
    Phi_true, theta_true : ndarray
        The true plant as a dual model.
    mismatch : dict
        ``gain``, ``delay``, ``dPhi`` (bool: given), ``dtheta`` (bool).
    nominal_poles : ndarray of complex
        Exact poles of ``A_nominal``: :attr:`controller_poles` and :attr:`observer_poles`.
    controller_poles, observer_poles : ndarray of complex
    family : AffineLoop
        The same loop as a function of the gain error (the other mismatches held),
        channel-balanced: ``family.matrix(gain) = D^-1 A D`` (``D`` of
        :func:`~workbench.model.poles.channel_balance` on ``X`` and ``Xbar``).
    poles, naive : ndarray of complex
        Exact poles (method ``"kalman-split"``) and ``eigvals(A)``, by decreasing modulus.
    dominant_condition, error_bound : float
        Condition number of the dominant pole in the matrix it was computed from
        (1 for a structural, fixed pole) and ``kappa * eps * ||.||_2``.
    """

    A: np.ndarray
    A_nominal: np.ndarray
    U: np.ndarray
    V: np.ndarray
    B_sp: np.ndarray
    C: np.ndarray
    L: np.ndarray
    K: np.ndarray
    R: np.ndarray
    R_s: np.ndarray | None
    B_ss: np.ndarray | None
    Phi_true: np.ndarray
    theta_true: np.ndarray
    mismatch: dict
    nominal_poles: np.ndarray
    controller_poles: np.ndarray
    observer_poles: np.ndarray
    family: AffineLoop
    poles: np.ndarray
    naive: np.ndarray
    dominant_condition: float
    error_bound: float
    method: str = "kalman-split"
    tol: float = DEFAULT_TOL
    marginal_tol: float = MARGINAL_TOL

    @property
    def stable_strict(self) -> bool:
        """Strict rule: every pole inside, ``rho < 1 - marginal_tol``."""
        return self.verdict == "stable"

    @property
    def stable_marginal(self) -> bool:
        """Marginal rule: ``rho <= 1 + marginal_tol``."""
        return self.verdict != "unstable"

    def simulate(self, steps: int, setpoint: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Run the loop from rest for a constant setpoint: ``(y, du)``, shape ``(steps, ny)``.

        Same timing as :func:`workbench.simulation.loop.simulate` (``observer=L``):
        ``y(k) = H X(k)`` is measured, then ``du(k)`` applied.
        """
        z = np.zeros(self.A.shape[0])
        ysp = np.full(self.B_sp.shape[1], float(setpoint))
        nx = self.K.shape[1]
        y = np.zeros((steps, self.C.shape[0]))
        du = np.zeros((steps, self.K.shape[0]))
        drive, ref = self.B_sp @ ysp, self.R @ ysp
        if self.R_s is not None:
            yss = np.full(self.R_s.shape[1], float(setpoint))
            drive, ref = drive + self.B_ss @ yss, ref + self.R_s @ yss
        for k in range(steps):
            y[k] = self.C @ z
            du[k] = -self.K @ (z[:nx] - z[nx:]) + ref
            z = self.A @ z + drive
        return y, du


def _balanced(d: np.ndarray, A: np.ndarray, U: np.ndarray, V: np.ndarray):
    """``(D^-1 A D, D^-1 U, V D)`` for ``D = diag(d)``: a similarity, the same poles."""
    return A * (d[None, :] / d[:, None]), U / d[:, None], V * d[None, :]


def _observer_poles(model, Lm: np.ndarray, tol: float) -> np.ndarray:
    """Exact ``eig((I - L H) Phi)`` as the rank-``ny`` update ``Phi - (Phi L) H`` of ``Phi``.

    Split on the channel-balanced model (:func:`~workbench.model.poles.channel_balance`,
    a diagonal similarity), so the split does not depend on the output units."""
    d, _ = channel_balance(model)
    Phi, U, H = _balanced(d, model.Phi, -model.Phi @ Lm, model.H)
    T, fixed = affine_split(Phi, model.open_loop_poles(), U, H, tol)
    if T.shape[1] == 0:
        return sort_poles(fixed)
    moving = np.linalg.eigvals(T.T @ (Phi + U @ H) @ T)
    return sort_poles(np.concatenate([fixed, moving]))


def _observer_part(model, L, tol) -> tuple[np.ndarray, np.ndarray]:
    """``(Lm, observer poles)`` of the eq. 6.1 loop: they depend on the model and ``L`` only."""
    Lm = observer_matrix(model, L)
    return Lm, _observer_poles(model, Lm, tol)


def nominal_matrix(ctrl: UnconstrainedMPC, L="dmc", tol: float = DEFAULT_TOL,
                   observer: tuple[np.ndarray, np.ndarray] | None = None, *,
                   matrix: bool = True):
    """The nominal eq. 6.1 loop ``A_c`` (no mismatch) and its exact observer poles only.

    ``A_c = [[Phi - theta K, theta K], [0, (I - L H) Phi]]``, the Jacobian of the symbolic
    loop (:func:`nominal_model`, :func:`workbench.loop.symbolic.build_loop` at
    ``Delta k = 0``); the observer poles are the
    exact ``eig((I - L H) Phi)`` of :func:`_observer_poles`.  What :func:`nominal_parts` (and
    every family and :func:`mismatch_loop` built on it) uses, without the controller
    poles, the channel balance and the norm (e.g.
    :func:`workbench.analysis.robustness.nominal_loop`, which has its own
    :func:`~workbench.model.poles.closed_loop_poles`).

    ``matrix=False`` leaves ``A_c`` out (``None``; :func:`nominal_parts` keeps the model).

    Returns
    -------
    (ctrl, Lm, I - L H, A_c, observer poles)
    """
    ctrl = _check_ctrl(ctrl)
    model = ctrl.model
    nx = model.nx
    Lm, obs_poles = observer if observer is not None else _observer_part(model, L, tol)
    ILH = np.eye(nx) - Lm @ model.H
    A_nom = nominal_model(ctrl, Lm).matrix() if matrix else None
    return ctrl, Lm, ILH, A_nom, obs_poles


def nominal_model(ctrl: UnconstrainedMPC, Lm: np.ndarray, **mismatch):
    """The eq. 6.1 loop of ``ctrl`` and observer gain ``Lm`` as a symbolic
    :class:`~workbench.loop.symbolic.LoopModel` in ``Delta k`` (``mismatch``: ``delay``,
    ``dPhi``, ``dtheta`` of :func:`~workbench.loop.symbolic.build_loop`)."""
    return build_loop(ctrl, None, Lm, symbols=("dk",), **mismatch)


def nominal_parts(ctrl, L, tol, observer: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """The nominal eq. 6.1 loop ``A_c`` and its exact poles (no mismatch).

    ``observer``: :func:`_observer_part` of ``ctrl.model`` and ``L`` when the caller has it
    (several controllers on one model, :func:`gain_families`)."""
    ctrl, Lm, ILH, _, obs_poles = nominal_matrix(ctrl, L, tol, observer, matrix=False)
    loop = nominal_model(ctrl, Lm)
    A_nom = loop.matrix()
    model, K = ctrl.model, ctrl.K
    ctrl_poles = closed_loop_poles(model, K, tol=tol).exact
    d, _ = channel_balance(model, K)
    dd = np.concatenate([d, d])
    A_norm = float(np.linalg.norm(A_nom * (dd[None, :] / dd[:, None]), 2))
    return dict(ctrl=ctrl, L=L, tol=tol, model=model, Lm=Lm, ILH=ILH, A_nom=A_nom,
                exact=np.concatenate([ctrl_poles, obs_poles]), ctrl_poles=ctrl_poles,
                obs_poles=obs_poles, scale=dd, A_norm=A_norm, loop=loop)


def eq61_parts(ctrl, L, delay, dPhi, dtheta, tol, nominal=None):
    """Nominal loop, its exact poles, and the factors of the mismatch (gain held apart)."""
    nom = nominal if nominal is not None else nominal_parts(ctrl, L, tol)
    model, ILH = nom["model"], nom["ILH"]
    nx, nu = model.nx, model.nu
    delay = check_delay(delay)
    dPhi = check_matrix(dPhi, (nx, nx), "dPhi")
    dtheta = check_matrix(dtheta, (nx, nu), "dtheta")
    theta, K = model.theta, nom["ctrl"].K
    # the true plant of the symbolic loop (a delay or dtheta is another theta_t of the same
    # graph, checked there -- max_delay; dPhi another loop); its input matrix theta_b
    if dPhi is not None:
        loop = nominal_model(nom["ctrl"], nom["Lm"], delay=delay, dPhi=dPhi, dtheta=dtheta)
    else:
        loop = nom.get("loop") or nominal_model(nom["ctrl"], nom["Lm"])
        if delay or dtheta is not None:
            loop = loop.with_mismatch(delay=delay, dtheta=dtheta)
    theta_b = loop.p_value.reshape((nx, nu), order="F")
    I = np.eye(nx)
    stack = np.vstack([I, ILH])
    KK = np.hstack([-K, K])
    # base perturbation (gain = 0): [I; I-LH] ([dPhi, 0] + (theta_b - theta) [-K, K])
    Ucols, Vrows = [], []
    if dPhi is not None:
        rows = np.flatnonzero(np.any(dPhi != 0, axis=1))
        if rows.size:
            Ucols.append(stack[:, rows])
            Vrows.append(np.hstack([dPhi[rows], np.zeros((rows.size, nx))]))
    dth0 = theta_b - theta
    if np.any(dth0):
        Ucols.append(stack @ dth0)
        Vrows.append(KK)
    U0 = np.hstack(Ucols) if Ucols else np.zeros((2 * nx, 0))
    V0 = np.vstack(Vrows) if Vrows else np.zeros((0, 2 * nx))
    # gain direction d/dg of (1 + g) theta_b, read off the symbolic loop's gain channel:
    # U1 = dz+/dw = [theta_b; (I - L H) theta_b], V1 = d du/dz = [-K, K]
    U1, V1 = loop.factors("dk")
    return dict(nom, U0=U0, V0=V0, U1=U1, V1=V1, theta_b=theta_b, dPhi=dPhi, dtheta=dtheta,
                delay=delay, loop=loop)


def affine_family(A_nom, exact, U0, V0, U1, V1, tol, marginal_tol, route, Ts,
            scale: np.ndarray | None = None, A_norm: float | None = None) -> AffineLoop:
    """The affine loop ``A_nom + U0 V0 + g U1 V1`` split once (:func:`affine_split`).

    ``scale`` (the eq. 6.1 routes: the channel balance of
    :func:`~workbench.model.poles.channel_balance` for ``X`` and ``Xbar``) makes the
    family the balanced one ``D^-1 A(g) D`` -- the same poles, and a split, a Jordan test
    (:meth:`AffineLoop.stability`) and margins that do not depend on the output and
    input units (issue 19).  ``A_norm``: ``||A_nom||_2`` of the (balanced) nominal loop
    when the caller has it (:func:`nominal_parts` computes it once for all families)."""
    if scale is not None:
        d = np.asarray(scale, dtype=float)
        A_nom, U0, V0 = _balanced(d, A_nom, U0, V0)
        U1, V1 = U1 / d[:, None], V1 * d[None, :]
    U = np.hstack([U0, U1])
    V = np.vstack([V0, V1])
    T, fixed = affine_split(A_nom, exact, U, V, tol, A_norm=A_norm)
    A0 = A_nom + U0 @ V0
    A1 = U1 @ V1
    return AffineLoop(
        A0=A0, A1=A1, fixed=sort_poles(fixed), T=T, B0=T.T @ A0 @ T, B1=T.T @ A1 @ T,
        U1=T.T @ U1, V1=V1 @ T, route=route, Ts=Ts, tol=tol, marginal_tol=marginal_tol,
    )


def gain_family(
    ctrl: UnconstrainedMPC,
    L="dmc",
    *,
    delay: int = 0,
    dPhi=None,
    dtheta=None,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> AffineLoop:
    """The eq. 6.1 loop as an affine function of the gain error ``Delta k`` (eq. 6.5).

    ``A(Delta k) = A0 + Delta k A1`` with ``A0`` the loop at ``Delta k = 0``
    (including ``delay``, ``dPhi``, ``dtheta``) and
    ``A1 = [theta_b; (I - L H) theta_b] [-K, K]`` (rank ``nu``), where
    ``theta_b = shift_Delta_d(theta) + dtheta``.  Parameters as in
    :func:`mismatch_loop`.

    Returns
    -------
    AffineLoop
        ``route = "eq6.1"``; fixed poles exact from structure.
    """
    return _gain_family(ctrl, L, delay, dPhi, dtheta, tol, marginal_tol)


def _gain_family(ctrl, L, delay, dPhi, dtheta, tol, marginal_tol, observer=None) -> AffineLoop:
    nom = nominal_parts(ctrl, L, tol, observer)
    parts = eq61_parts(ctrl, L, delay, dPhi, dtheta, tol, nominal=nom)
    return affine_family(parts["A_nom"], parts["exact"], parts["U0"], parts["V0"], parts["U1"],
                   parts["V1"], tol, marginal_tol, "eq6.1", parts["model"].Ts,
                   scale=parts["scale"], A_norm=parts["A_norm"])


def gain_families(
    ctrls: Sequence[UnconstrainedMPC],
    L="dmc",
    *,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> list[AffineLoop]:
    """:func:`gain_family` (no delay, ``dPhi`` or ``dtheta``) of several controllers on one model.

    The observer poles ``eig((I - L H) Phi)`` do not depend on the controller: they are
    split once for all (e.g. the alpha grid of
    :func:`workbench.analysis.fractional.robust_alpha`); each family is the one
    :func:`gain_family` returns for that controller.

    Raises
    ------
    WorkbenchError
        A controller that is not on the first one's model.
    """
    ctrls = [_check_ctrl(c) for c in ctrls]
    if not ctrls:
        return []
    model = ctrls[0].model
    for i, c in enumerate(ctrls):
        if c.model is not model:
            raise WorkbenchError(f"ctrls[{i}]: expected a controller on the same model as "
                                 "ctrls[0] (the same DualModel object)")
    observer = _observer_part(model, L, tol)
    return [_gain_family(c, L, 0, None, None, tol, marginal_tol, observer) for c in ctrls]


def mismatch_loop(
    ctrl: UnconstrainedMPC,
    L="dmc",
    *,
    gain: float = 0.0,
    delay: int = 0,
    dPhi=None,
    dtheta=None,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> MismatchLoop:
    """Augmented loop of eq. 6.1 (state and estimation error) under model-plant mismatch.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Design on an incremental dual model without dead-time shift (``d = 0``).
    L : "dmc", "deadbeat", None or array_like (nx, ny)
        Observer gain of the filter form ``X = X(k|k-1) + L (y - H X(k|k-1))``;
        ``"dmc"`` is ``[1 .. 1]`` (the thesis's ch. 6 loop, an IMC structure);
        ``None`` is no feedback (``L = 0``).
    gain : float
        ``Delta k`` (sec. 6.2.3): the true step response is ``(1 + Delta k)`` times nominal.
    delay : int
        ``Delta d`` (sec. 6.2.4), extra samples of dead time (SISO; at most
        :func:`max_delay` of the model).
    dPhi : array_like (nx, nx), optional
        ``Delta Phi`` (sec. 6.2.1), slow-dynamics mismatch.
    dtheta : array_like (nx, nu), optional
        ``Delta theta`` (sec. 6.2.2), fast-dynamics mismatch (added before the gain scaling).
    tol : float
        Relative Krylov tolerance of the exact poles.
    marginal_tol : float
        Band around ``|z| = 1`` called marginal.

    Returns
    -------
    MismatchLoop

    Examples
    --------
    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [5.0, 1.0])
    >>> ctrl = wb.unconstrained(wb.DualModel.exact(plant, 6, Ts=1.0), 6, 1, 0.1)
    >>> loop = wb.mismatch_loop(ctrl, "dmc", gain=0.5)
    >>> loop.verdict, loop.method, loop.A.shape
    ('stable', 'kalman-split', (14, 14))
    >>> wb.mismatch_loop(ctrl, "dmc", gain=6.0).verdict
    'unstable'
    """
    gain = check_gain_error(gain)
    parts = eq61_parts(ctrl, L, delay, dPhi, dtheta, tol)
    model = parts["model"]
    fam = affine_family(parts["A_nom"], parts["exact"], parts["U0"], parts["V0"], parts["U1"],
                  parts["V1"], tol, marginal_tol, "eq6.1", model.Ts, scale=parts["scale"],
                  A_norm=parts["A_norm"])
    # the loop matrix and the setpoint input at Delta k = gain from the symbolic loop
    A, B, _, _ = parts["loop"].linear(dk=gain)
    U = np.hstack([parts["U0"], gain * parts["U1"]])
    V = np.vstack([parts["V0"], parts["V1"]])
    theta_t = (1.0 + gain) * parts["theta_b"]
    nsp = parts["loop"].n_setpoint
    B_sp = B[:, :nsp]
    B_ss = B[:, nsp:] if ctrl.R_s is not None else None
    C = np.hstack([model.H, np.zeros_like(model.H)])
    Bg = fam.B0 + gain * fam.B1
    moving, kappa, bound = _dominant_condition(Bg)
    poles = sort_poles(np.concatenate([fam.fixed, moving]))
    if fam.fixed.size and (not moving.size or
                           np.max(np.abs(fam.fixed)) >= np.max(np.abs(moving))):
        kappa, bound = 1.0, 0.0
    Phi_t = model.Phi + (parts["dPhi"] if parts["dPhi"] is not None else 0.0)
    return MismatchLoop(
        A=A, A_nominal=parts["A_nom"], U=U, V=V, B_sp=B_sp, C=C, L=parts["Lm"],
        K=parts["ctrl"].K, R=ctrl.R,
        R_s=ctrl.R_s, B_ss=B_ss,
        Phi_true=Phi_t, theta_true=theta_t,
        mismatch=dict(gain=gain, delay=parts["delay"], dPhi=parts["dPhi"] is not None,
                      dtheta=parts["dtheta"] is not None),
        nominal_poles=sort_poles(parts["exact"]), controller_poles=sort_poles(parts["ctrl_poles"]),
        observer_poles=parts["obs_poles"], family=fam, poles=poles,
        naive=sort_poles(np.linalg.eigvals(A)), dominant_condition=kappa, error_bound=bound,
        tol=tol, marginal_tol=marginal_tol,
    )


def plant_gain_family(
    ctrl: UnconstrainedMPC,
    plant,
    L="dmc",
    Ts: float | None = None,
    *,
    delay: int = 0,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
) -> AffineLoop:
    """:func:`observer_loop` as an affine function of the plant's gain error ``Delta k``.

    The true plant ``(1 + Delta k) P`` enters through its input matrix only, so
    ``A(Delta k) = A(0) + Delta k [B_p; 0; 0] M_u`` (rank 1).  For a plant the
    model does not represent exactly the nominal poles have no structure to
    exploit: ``fixed`` comes from ``eigvals(A(0))`` (``route = "plant"``); the
    moving part is the same Kalman split as for eq. 6.1.  The family is in balanced
    coordinates ``D^-1 A D`` (``scipy.linalg.matrix_balance``, diagonal ``D`` of powers of
    2): the same poles for every ``Delta k``, and a split that does not depend on the units
    of the plant gain.
    """
    ctrl = _check_ctrl(ctrl)
    model = ctrl.model
    if model.ny != 1 or model.nu != 1:
        raise WorkbenchError("ctrl: the loop helper is SISO (got a MIMO design)")
    delay = check_delay(delay)
    plant = as_plant(plant)
    Ts = plant._resolve_Ts(model.Ts if Ts is None else Ts)
    loop = _plant_model(ctrl, plant, L, Ts, delay)
    A = loop.matrix()
    u1, v1 = loop.factors("dk")
    N = A.shape[0]
    # units: the plant's states, the predictions and the input carry different units, so the
    # loop matrix is scaled by the plant gain; a diagonal similarity (LAPACK balancing, powers
    # of 2) removes that before the split -- same poles, same family in Delta k (issue 19)
    _, (dscale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    A = (A * dscale[None, :]) / dscale[:, None]  # D^-1 A D
    u1, v1 = u1 / dscale[:, None], v1 * dscale[None, :]
    exact = np.linalg.eigvals(A)
    return affine_family(A, exact, np.zeros((N, 0)), np.zeros((0, N)), u1, v1, tol, marginal_tol,
                   "plant", Ts)
