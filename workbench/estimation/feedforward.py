"""Measured disturbances and predictive feedforward (thesis secs. 5.2-5.3, eqs. 5.1-5.13).

Dual model with disturbances (eq. 5.1)::

    X(k) = Phi X(k-1) + theta du(k-1) + Gamma dd(k-1) + T dw(k-1),    Y(k) = H X(k) + v(k)

``Gamma`` holds the step coefficients ``G_1 .. G_{n+1}`` of the output with
respect to each measured disturbance ``d`` (laid out like ``theta``), ``T`` a
step model of an unmeasured / random input ``w``.  The predictions over the
horizon (eq. 5.2) are ``Y_p = Phi_p X + A dU + B dD + C dW``; ``B`` (the
*dynamic feedforward matrix*) and ``C`` (the *dynamic feedback matrix*) are
dynamic matrices of the disturbance channels, ``B[i, j] = G_{i-j+1}``, built
by the package's one builder :func:`workbench.design.matrices` from the
model's own disturbance Markov parameters ``H Phi^(i-1) Gamma`` (exactly
``G_1 .. G_P`` for ``P <= n + 1``, the slow-model extrapolation beyond).

Predictive feedforward (sec. 5.3).  The future disturbance moves are a
profile of the measured one (eq. 5.5): ``dD(k) = K_FF dd(k)``,
``K_FF = [f_1 .. f_NFF]^T`` (DMC: ``f_1 = 1``, the rest 0).  Solving the
regulatory objective (eq. 5.6) for the moves and keeping the first (eqs. 5.7,
5.8) gives::

    du(k) = -K_mpc X(k) + R Y_sp(k) - C^T A* B K_FF dd(k)

(the sign as in eqs. 5.7 and 5.9; eq. 5.8 prints ``+``, a sign typo), so the
loop is (eq. 5.9) ``X(k) = (Phi - theta K_mpc) X(k-1) + (Gamma - F K_FF)
dd(k-1)`` with ``F = theta C^T A* B`` (``nx x N_FF``).

* :func:`dynamic_compensator` -- eq. 5.10, ``F K_FF = Gamma`` in the least
  squares sense with weight ``gamma``: ``K_FF = (F^T F + gamma I)^-1 F^T Gamma``;
* :func:`steady_state_compensator` -- eqs. 5.11-5.13, the closed-loop steady
  state output ``H (I - Phi + theta K_mpc)^-1 (Gamma - F K_FF) = 0``.  The
  printed ``theta K_mpc B`` cannot be formed (``K_mpc`` is ``nu x nx``, ``B`` is
  ``P x N_FF``); the dimensionally consistent term is ``F = theta (C^T A* B)``,
  the one eq. 5.9 carries.  One equation per output, ``N_FF`` unknowns:
  under-determined for ``N_FF >= 2``, so both the *basic* solution
  (column-pivoted QR, what MATLAB's backslash returns) and the *minimum-norm*
  solution are reported;
* :func:`conventional` -- ``f_1 = 1``;
* :class:`FeedforwardMPC` -- the controller with the feedforward move, for the
  closed loop with a measured disturbance (Figs. 5.2, 5.3):
  ``workbench.simulation.simulate(FeedforwardMPC(ctrl, dm, K_FF), plant, steps,
  measured=d, disturbance_plant=...)``.

A note on eq. 5.11: ``(I - Phi + theta K_mpc)^-1`` is the DC gain of the loop
of eq. 5.9 from ``dd`` to the state, so the quantity set to zero by eq. 5.13 is
``sum_k y(k)`` after a unit measured step (the integrated output error), not
the final output, which returns to zero for every ``K_FF`` of a stable loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg

from workbench.base.errors import WorkbenchError
from workbench.base.tol import EPS
from workbench.design.controller import Move, mtimes, vcat
from workbench.design.matrices import dynamic_matrix, first_move_selector, horizons
from workbench.design.mpc import UnconstrainedMPC, unconstrained
from workbench.model.dualmodel import DualModel
from workbench.model.plants import Plant, as_plant

__all__ = [
    "DisturbanceModel",
    "with_disturbances",
    "dynamic_feedforward_matrix",
    "dynamic_feedback_matrix",
    "compensator_matrix",
    "DynamicCompensator",
    "dynamic_compensator",
    "SteadyStateCompensator",
    "steady_state_compensator",
    "basic_solution",
    "conventional",
    "feedforward_row",
    "feedforward_move_gain",
    "closed_loop_disturbance_matrix",
    "steady_output_gain",
    "FeedforwardMPC",
    "ConventionalFeedforward",
    "DynamicFeedforward",
    "FeedforwardReport",
    "SteadyFeedforward",
    "feedforward_report",
]



# ----------------------------------------------------------------------------- model
@dataclass(frozen=True, eq=False)
class DisturbanceModel:
    """A dual model with disturbance inputs (eq. 5.1).

    Attributes
    ----------
    model : DualModel
        The process dual model with ``Gamma`` set (``dataclasses.replace``).
    T : ndarray or None, shape (nx, nw)
        Step model of the unmeasured / random input ``w``.
    measured : Plant or ndarray or None
        Source of ``Gamma``: the disturbance channel (a plant, ``ny x nd``) or its
        step coefficients ``(N, ny, nd)``; the default "true" disturbance channel
        of a feedforward simulation (:class:`FeedforwardMPC`).
    unmeasured : Plant, ndarray, str or None
        Source of ``T`` (``"step"`` for the unit vector).
    """

    model: DualModel
    T: np.ndarray | None = None
    measured: Any = None
    unmeasured: Any = None

    @property
    def Gamma(self) -> np.ndarray:
        """Measured-disturbance input matrix ``Gamma`` (``nx x nd``)."""
        if self.model.Gamma is None:
            raise WorkbenchError(
                "dm: this model has no measured disturbance (Gamma); build it with "
                "with_disturbances(model, measured=...)"
            )
        return self.model.Gamma

    @property
    def nd(self) -> int:
        """Number of measured disturbances."""
        return 0 if self.model.Gamma is None else self.model.Gamma.shape[1]

    def disturbance_step(self, N: int, which: str = "measured") -> np.ndarray:
        """The model's disturbance step coefficients ``H Phi^(i-1) E``, ``i = 1..N``.

        ``E`` is ``Gamma`` (``which="measured"``) or ``T`` (``"unmeasured"``);
        shape ``(N, ny, nd)``.  For ``N <= n + 1`` these are the coefficients
        stored in ``E`` (starting after the model's dead-time shift ``d``).
        """
        if which not in ("measured", "unmeasured"):
            raise WorkbenchError(f"which: expected 'measured' or 'unmeasured', got {which!r}")
        E = self.Gamma if which == "measured" else self.T
        if E is None:
            raise WorkbenchError(
                "dm: this model has no unmeasured-input matrix T; build it with "
                "with_disturbances(model, unmeasured=...)"
            )
        return dataclasses.replace(self.model, theta=E).markov(int(N))


def _channel_step(src, model: DualModel, N: int, name: str) -> np.ndarray:
    """Step coefficients ``(N, ny, n_in)`` of a disturbance channel (plant or array)."""
    if isinstance(src, np.ndarray) or isinstance(src, (list, tuple)):
        S = np.asarray(src, dtype=float)
        if S.ndim == 1:
            S = S[:, None, None]
        if S.ndim != 3 or S.shape[1] != model.ny or S.shape[0] == 0:
            raise WorkbenchError(
                f"{name}: expected step coefficients of shape (N,) or (N, {model.ny}, nd), "
                f"got {np.shape(src)}"
            )
        if S.shape[0] < N:
            raise WorkbenchError(f"{name}: needs at least {N} step coefficients, got {S.shape[0]}")
        if not np.all(np.isfinite(S)):
            raise WorkbenchError(f"{name}: step coefficients must be finite")
        return S[:N]
    try:
        plant = as_plant(src)
    except WorkbenchError:
        raise WorkbenchError(
            f"{name}: expected a plant or an array of step coefficients, got {src!r}"
        ) from None
    if plant.ny != model.ny:
        raise WorkbenchError(f"{name}: has {plant.ny} outputs, the model {model.ny}")
    Ts = model.Ts if model.Ts else None
    if np.any(np.atleast_1d(plant.step0(Ts)) != 0):
        raise WorkbenchError(f"{name}: has direct feed-through (G_0 != 0)")
    S = np.asarray(plant.step(N, Ts), dtype=float)
    return S.reshape(N, model.ny, -1)


def _gain(src, model: DualModel):
    """Steady-state gain of a channel for the eq. 2.14 state (last coefficient of data)."""
    if not model.steady_state:
        return None
    if isinstance(src, Plant):
        return np.asarray(src.dcgain(), dtype=float)
    S = np.asarray(src, dtype=float)
    return S[-1] if S.ndim > 1 else np.array([[S[-1]]])


def _input_matrix(model: DualModel, S: np.ndarray, name: str, ss=None) -> np.ndarray:
    """Lay step coefficients out like ``theta`` (per output block, after the shift ``d``)."""
    E = np.zeros((model.nx, S.shape[2]))
    for j in range(model.ny):
        rows = model.prediction_rows(j)
        dj, m = model.d[j], model.n[j] + 1
        E[rows, :] = S[dj:dj + m, j, :]
        if model.steady_state:
            if ss is None or not np.all(np.isfinite(ss)):
                raise WorkbenchError(
                    f"{name}: a model with the steady-state state (eq. 2.14) needs a finite "
                    "disturbance gain"
                )
            E[model.ss_index(j), :] = np.asarray(ss, dtype=float).reshape(model.ny, -1)[j]
    return E


def with_disturbances(model: DualModel, measured=None, unmeasured=None) -> DisturbanceModel:
    """Dual model with measured and unmeasured disturbances, eq. 5.1.

    Parameters
    ----------
    model : DualModel
        Incremental-form process model (eq. 2.13), SISO or MIMO.
    measured : Plant or array_like, optional
        Measured-disturbance channel(s) ``d -> y`` (``ny x nd`` plant, sampled at
        ``model.Ts``) or its step coefficients ``G_1 .. G_N`` (shape ``(N,)`` or
        ``(N, ny, nd)``, ``N >= d + n + 1``).  ``Gamma`` holds
        ``G_{d+1} .. G_{d+n+1}`` per output block, like ``theta``.
    unmeasured : Plant, array_like or "step", optional
        Model ``T`` of the unmeasured / random input: a plant or step
        coefficients (as ``measured``), or ``"step"`` for ``T = [1 .. 1]^T``
        (white ``dw``: a step-type, integrated disturbance; Lee & Morari).

    Returns
    -------
    DisturbanceModel
        ``model`` with ``Gamma`` set (``dataclasses.replace``), and ``T``.

    Raises
    ------
    WorkbenchError
        Not an incremental :class:`DualModel`; a channel with the wrong number of
        outputs, too few coefficients or direct feed-through.

    Examples
    --------
    Process ``2 / (5 s + 1)`` and a measured disturbance entering through
    ``1 / (3 s + 1)``, both sampled at ``Ts = 1``:

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], Ts=1.0), n=6, slow="exact")
    >>> dist = wb.tf([1.0], [3.0, 1.0], Ts=1.0)
    >>> dm = wb.with_disturbances(model, measured=dist)
    >>> dm.nd, dm.Gamma.shape
    (1, (7, 1))

    Up to ``n + 1`` samples the model's disturbance steps are the channel's own,
    ``1 - e^(-k/3)``:

    >>> np.round(dm.disturbance_step(4)[:, 0, 0], 4), np.round(dist.step(4), 4)
    (array([0.2835, 0.4866, 0.6321, 0.7364]), array([0.2835, 0.4866, 0.6321, 0.7364]))
    """
    if not isinstance(model, DualModel):
        raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
    if model.form != "incremental":
        raise WorkbenchError("model: eq. 5.1 is the incremental form (eq. 2.13)")
    N = max(model.d[j] + model.n[j] + 1 for j in range(model.ny))
    Gamma = None
    if measured is not None:
        S = _channel_step(measured, model, N, "measured")
        Gamma = _input_matrix(model, S, "measured", _gain(measured, model))
    T = None
    if isinstance(unmeasured, str):
        if unmeasured != "step":
            raise WorkbenchError(
                f"unmeasured: expected 'step', a plant or step coefficients, got {unmeasured!r}"
            )
        T = _input_matrix(model, np.ones((N, model.ny, model.ny)) * np.eye(model.ny),
                          "unmeasured", np.eye(model.ny))
    elif unmeasured is not None:
        S = _channel_step(unmeasured, model, N, "unmeasured")
        T = _input_matrix(model, S, "unmeasured", _gain(unmeasured, model))
    return DisturbanceModel(model=dataclasses.replace(model, Gamma=Gamma), T=T,
                            measured=measured, unmeasured=unmeasured)


# ----------------------------------------------------------------- dynamic matrices
def _check_dm(dm) -> DisturbanceModel:
    if not isinstance(dm, DisturbanceModel):
        raise WorkbenchError(f"dm: expected a DisturbanceModel, got {type(dm).__name__}")
    return dm


def dynamic_feedforward_matrix(dm: DisturbanceModel, P: int | Sequence[int], N_FF: int
                               ) -> np.ndarray:
    """Dynamic feedforward matrix ``B`` of eq. 5.2, ``B[i, j] = G_{i-j+1}``.

    Parameters
    ----------
    dm : DisturbanceModel
        With a measured disturbance (``Gamma``).
    P : int or sequence of int
        Prediction horizon per output.
    N_FF : int
        Disturbance horizon (eq. 5.4), ``>= 1``.

    Returns
    -------
    ndarray, shape (sum(P), nd * N_FF)
        Rows per output, ``N_FF`` columns per disturbance (lower-triangular
        Toeplitz blocks of the model's disturbance step coefficients).
    """
    dm = _check_dm(dm)
    Ps = horizons(P, dm.model.ny, "P")
    N = horizons(N_FF, 1, "N_FF")[0]
    return dynamic_matrix(dm.disturbance_step(max(Ps), "measured"), Ps, [N] * dm.nd)


def dynamic_feedback_matrix(dm: DisturbanceModel, P: int | Sequence[int], N_W: int
                            ) -> np.ndarray:
    """Dynamic feedback matrix ``C`` of eq. 5.2 (the ``T`` channel), like ``B``.

    Shape ``(sum(P), nw * N_W)``, ``C[i, j] = t_{i-j+1}``.
    """
    dm = _check_dm(dm)
    Ps = horizons(P, dm.model.ny, "P")
    N = horizons(N_W, 1, "N_W")[0]
    T = dm.disturbance_step(max(Ps), "unmeasured")
    return dynamic_matrix(T, Ps, [N] * T.shape[2])


def _check_ctrl(ctrl) -> UnconstrainedMPC:
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    return ctrl


def _check_B(ctrl: UnconstrainedMPC, B) -> np.ndarray:
    B = np.atleast_2d(np.asarray(B, dtype=float))
    if B.shape[0] != ctrl.A.shape[0]:
        raise WorkbenchError(
            f"B: expected {ctrl.A.shape[0]} rows (the prediction horizon), got shape {B.shape}"
        )
    return B


def compensator_matrix(ctrl: UnconstrainedMPC, B: np.ndarray) -> np.ndarray:
    """``F = theta C^T A* B`` of eq. 5.10 (``nx x cols(B)``).

    ``C^T A* B`` (``nu x cols(B)``) maps the disturbance profile to the first
    move (eq. 5.8); ``theta`` carries it into the state (eq. 5.9).
    """
    ctrl = _check_ctrl(ctrl)
    B = _check_B(ctrl, B)
    C = first_move_selector(ctrl.M, ctrl.model.nu)
    return ctrl.model.theta @ (C @ ctrl.A_star @ B)


def _blocks(N_FF: int, nd: int) -> list[slice]:
    return [slice(l * N_FF, (l + 1) * N_FF) for l in range(nd)]


def _check_K_FF(K_FF, N_FF: int, nd: int) -> np.ndarray:
    K = np.asarray(K_FF, dtype=float)
    if K.ndim == 1 and nd == 1:
        K = K[:, None]
    if K.shape != (N_FF, nd) or not np.all(np.isfinite(K)):
        raise WorkbenchError(
            f"K_FF: expected finite values of shape ({N_FF},) or ({N_FF}, {nd}), got "
            f"shape {np.shape(K_FF)}"
        )
    return K


def _gamma(gamma) -> float:
    g = float(gamma)
    if not np.isfinite(g) or g < 0:
        raise WorkbenchError(f"gamma: expected a weight >= 0, got {gamma!r}")
    return g


# ------------------------------------------------------------------ compensators
@dataclass(frozen=True, eq=False)
class DynamicCompensator:
    """Dynamic state compensator (eq. 5.10) for each measured disturbance.

    Attributes
    ----------
    K_FF : ndarray, shape (N_FF, nd)
        Disturbance profiles (column ``l`` for disturbance ``l``).
    F : ndarray, shape (nx, nd * N_FF)
        ``theta C^T A* B``.
    residual : ndarray, shape (nd,)
        ``||Gamma_l - F_l K_FF_l||_2``, the disturbance left in the state.
    rank : tuple of int
        Numerical rank of each ``F_l`` (singular values above ``rcond * s_max``).
    singular_values : tuple of ndarray
        Of each ``F_l``.
    gamma : float
        Weight ``gamma``; ``0`` means the minimum-norm least-squares solution.
    rcond : float
        Relative cut-off of the rank count (and of the ``gamma = 0`` solve).
    """

    K_FF: np.ndarray
    F: np.ndarray
    residual: np.ndarray
    rank: tuple[int, ...]
    singular_values: tuple[np.ndarray, ...]
    gamma: float
    rcond: float


def dynamic_compensator(
    ctrl: UnconstrainedMPC,
    dm: DisturbanceModel,
    N_FF: int,
    gamma: float = 0.0,
    *,
    rcond: float | None = None,
) -> DynamicCompensator:
    """Dynamic state compensator ``K_FF = (F^T F + gamma I)^-1 F^T Gamma`` (eq. 5.10).

    Each disturbance ``l`` gets its own profile, minimising
    ``||Gamma_l - F_l K||^2 + gamma ||K||^2``.  With ``gamma > 0`` the solution
    is computed as the least-squares solution of the stacked system
    ``[F_l; sqrt(gamma) I] K = [Gamma_l; 0]`` (equal to the printed formula,
    without forming ``F^T F``).  With ``gamma = 0`` it is the minimum-norm
    least-squares solution ``F^+ Gamma`` with singular values below
    ``rcond * s_max`` dropped: for a single input ``F = theta (C^T A* B)`` has
    rank one, so ``F^T F`` is singular for ``N_FF >= 2`` (why the thesis adds
    ``gamma``).

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Design on ``dm.model``.
    dm : DisturbanceModel
        With a measured disturbance.
    N_FF : int
        Disturbance horizon.
    gamma : float
        Weight ``gamma >= 0`` (thesis: ``0.001`` for ``N_FF >= 2``).
    rcond : float, optional
        Relative cut-off; default ``max(nx, N_FF) * eps``.

    Returns
    -------
    DynamicCompensator

    Examples
    --------
    Profiles of the measured disturbance ``1 / (3 s + 1)`` for a design on
    ``2 / (5 s + 1)`` (``Ts = 1``); one input gives ``F`` rank one, so a longer
    profile (with the thesis's ``gamma = 0.001``) does not lower the residual:

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], Ts=1.0), n=6, slow="exact")
    >>> dm = wb.with_disturbances(model, measured=wb.tf([1.0], [3.0, 1.0], Ts=1.0))
    >>> ctrl = wb.unconstrained(dm.model, P=8, M=2, lam=0.1)
    >>> for N_FF, gamma in ((1, 0.0), (3, 0.001)):
    ...     comp = wb.dynamic_compensator(ctrl, dm, N_FF, gamma)
    ...     print(np.round(comp.K_FF[:, 0], 4), comp.rank, np.round(comp.residual, 4))
    [1.0222] (1,) [0.1242]
    [ 0.8995  0.3309 -0.0258] (1,) [0.1242]
    """
    ctrl, dm = _check_ctrl(ctrl), _check_dm(dm)
    N = horizons(N_FF, 1, "N_FF")[0]
    g = _gamma(gamma)
    B = dynamic_feedforward_matrix(dm, ctrl.P, N)
    F = compensator_matrix(ctrl, B)
    Gam = dm.Gamma
    rc = float(max(F.shape[0], N) * EPS) if rcond is None else float(rcond)
    K = np.zeros((N, dm.nd))
    res, ranks, svals = [], [], []
    for l, cols in enumerate(_blocks(N, dm.nd)):
        Fl = F[:, cols]
        s = np.linalg.svd(Fl, compute_uv=False)
        ranks.append(int(np.count_nonzero(s > rc * s[0])) if s.size and s[0] > 0 else 0)
        svals.append(s)
        if g > 0:
            W = np.vstack([Fl, np.sqrt(g) * np.eye(N)])
            rhs = np.concatenate([Gam[:, l], np.zeros(N)])
            K[:, l] = np.linalg.lstsq(W, rhs, rcond=None)[0]
        else:
            K[:, l] = np.linalg.lstsq(Fl, Gam[:, l], rcond=rc)[0]
        res.append(float(np.linalg.norm(Gam[:, l] - Fl @ K[:, l])))
    return DynamicCompensator(K_FF=K, F=F, residual=np.array(res), rank=tuple(ranks),
                              singular_values=tuple(svals), gamma=g, rcond=rc)


@dataclass(frozen=True, eq=False)
class SteadyStateCompensator:
    """Steady-state output compensator (eqs. 5.11-5.13) for each measured disturbance.

    The system per disturbance ``l`` is ``lhs_l K = rhs_l`` with
    ``lhs_l = H (I - Phi + theta K_mpc)^-1 F_l`` (``ny x N_FF``) and
    ``rhs_l = H (I - Phi + theta K_mpc)^-1 Gamma_l`` (``ny``).

    Attributes
    ----------
    lhs : ndarray, shape (nd, ny, N_FF)
    rhs : ndarray, shape (nd, ny)
    basic : ndarray, shape (N_FF, nd)
        Basic solution: column-pivoted QR, at most ``rank`` non-zero entries on
        the pivot columns (MATLAB's ``lhs \\ rhs``).
    min_norm : ndarray, shape (N_FF, nd)
        Minimum-norm least-squares solution (SVD, cut-off ``rcond``).
    rank : tuple of int
        Numerical rank of each ``lhs_l``.
    pivots : tuple of ndarray
        Column order chosen by the pivoted QR.
    residual_basic, residual_min_norm : ndarray, shape (nd,)
        ``||lhs_l K - rhs_l||`` of each solution.
    rcond : float
        Relative rank cut-off used by both solutions.
    """

    lhs: np.ndarray
    rhs: np.ndarray
    basic: np.ndarray
    min_norm: np.ndarray
    rank: tuple[int, ...]
    pivots: tuple[np.ndarray, ...]
    residual_basic: np.ndarray
    residual_min_norm: np.ndarray
    rcond: float

    @property
    def underdetermined(self) -> bool:
        """Whether every system has fewer independent equations than unknowns."""
        return all(r < self.lhs.shape[2] for r in self.rank)


def basic_solution(A: np.ndarray, b: np.ndarray, rcond: float) -> tuple[np.ndarray, int,
                                                                            np.ndarray]:
    """Basic least-squares solution of ``A x = b`` by column-pivoted QR (MATLAB ``A \\ b``).

    ``A P = Q R``; the rank ``k`` counts ``|R_ii| > rcond |R_11|``; the ``k``
    pivot columns get ``R_11^-1 Q_1^T b``, the others 0.

    Returns ``(x, k, piv)``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    b = np.asarray(b, dtype=float).ravel()
    Q, R, piv = scipy.linalg.qr(A, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    k = int(np.count_nonzero(d > rcond * d[0])) if d.size and d[0] > 0 else 0
    x = np.zeros(A.shape[1])
    if k:
        x[piv[:k]] = scipy.linalg.solve_triangular(R[:k, :k], Q[:, :k].T @ b)
    return x, k, piv


def _dc_rows(ctrl: UnconstrainedMPC) -> np.ndarray:
    """``H (I - Phi + theta K_mpc)^-1`` (``ny x nx``), the closed-loop DC map of eq. 5.11."""
    m = ctrl.model
    Mcl = np.eye(m.nx) - m.Phi + m.theta @ ctrl.K
    s = np.linalg.svd(Mcl, compute_uv=False)
    if not np.all(np.isfinite(s)) or s[-1] <= m.nx * EPS * s[0]:
        raise WorkbenchError(
            "ctrl: I - Phi + theta K_mpc is singular (a closed-loop pole at 1); the steady "
            "state of eq. 5.11 does not exist"
        )
    return np.linalg.solve(Mcl.T, m.H.T).T


def steady_state_compensator(
    ctrl: UnconstrainedMPC,
    dm: DisturbanceModel,
    N_FF: int,
    *,
    rcond: float | None = None,
) -> SteadyStateCompensator:
    """Steady-state output compensator, eq. 5.13 with ``theta K_mpc B`` read as ``F``.

    Solves ``H (I - Phi + theta K_mpc)^-1 F K_FF = H (I - Phi + theta K_mpc)^-1 Gamma``
    with ``F = theta C^T A* B`` (module docstring) per disturbance, giving the
    basic and the minimum-norm solution.

    Parameters
    ----------
    ctrl : UnconstrainedMPC
        Stabilising design on ``dm.model`` (``I - Phi + theta K_mpc`` invertible).
    dm : DisturbanceModel
    N_FF : int
        Disturbance horizon.
    rcond : float, optional
        Relative rank cut-off for both solutions; default ``max(ny, N_FF) * eps``.

    Returns
    -------
    SteadyStateCompensator
    """
    ctrl, dm = _check_ctrl(ctrl), _check_dm(dm)
    N = horizons(N_FF, 1, "N_FF")[0]
    B = dynamic_feedforward_matrix(dm, ctrl.P, N)
    F = compensator_matrix(ctrl, B)
    W = _dc_rows(ctrl)
    ny = ctrl.model.ny
    rc = float(max(ny, N) * EPS) if rcond is None else float(rcond)
    lhs = np.zeros((dm.nd, ny, N))
    rhs = np.zeros((dm.nd, ny))
    basic = np.zeros((N, dm.nd))
    mn = np.zeros((N, dm.nd))
    ranks, pivs, rb, rm = [], [], [], []
    for l, cols in enumerate(_blocks(N, dm.nd)):
        lhs[l] = W @ F[:, cols]
        rhs[l] = W @ dm.Gamma[:, l]
        x, k, piv = basic_solution(lhs[l], rhs[l], rc)
        basic[:, l] = x
        mn[:, l] = np.linalg.lstsq(lhs[l], rhs[l], rcond=rc)[0]
        ranks.append(k)
        pivs.append(piv)
        rb.append(float(np.linalg.norm(lhs[l] @ x - rhs[l])))
        rm.append(float(np.linalg.norm(lhs[l] @ mn[:, l] - rhs[l])))
    return SteadyStateCompensator(lhs=lhs, rhs=rhs, basic=basic, min_norm=mn, rank=tuple(ranks),
                                  pivots=tuple(pivs), residual_basic=np.array(rb),
                                  residual_min_norm=np.array(rm), rcond=rc)


def conventional(N_FF: int, nd: int = 1) -> np.ndarray:
    """Conventional (DMC) profile ``f_1 = 1, f_2 = .. = f_NFF = 0`` (eq. 5.5), ``(N_FF, nd)``."""
    N = horizons(N_FF, 1, "N_FF")[0]
    nd = horizons(nd, 1, "nd")[0]
    K = np.zeros((N, nd))
    K[0, :] = 1.0
    return K


def feedforward_row(ctrl: UnconstrainedMPC, dm: DisturbanceModel, N_FF: int) -> np.ndarray:
    """``c = C^T A* B`` (``nu x nd N_FF``): first move per unit of each future ``dd`` (eq. 5.8).

    ``F = theta c`` (eq. 5.10); for a single input ``F`` has rank one, so every
    dynamic-compensator ``K_FF`` is a multiple of ``c^T`` whatever ``gamma``.
    """
    ctrl, dm = _check_ctrl(ctrl), _check_dm(dm)
    B = dynamic_feedforward_matrix(dm, ctrl.P, N_FF)
    return first_move_selector(ctrl.M, ctrl.model.nu) @ ctrl.A_star @ B


def feedforward_move_gain(ctrl: UnconstrainedMPC, dm: DisturbanceModel, K_FF) -> np.ndarray:
    """``K_d = C^T A* B K_FF`` (``nu x nd``): the move is ``du(k) = .. - K_d dd(k)`` (eq. 5.8).

    ``K_FF`` has shape ``(N_FF, nd)`` (or ``(N_FF,)`` for one disturbance);
    ``N_FF`` is taken from it.
    """
    ctrl, dm = _check_ctrl(ctrl), _check_dm(dm)
    K = np.asarray(K_FF, dtype=float)
    N = K.shape[0] if K.ndim else 0
    if N < 1:
        raise WorkbenchError(f"K_FF: expected a profile of N_FF >= 1 values, got {K_FF!r}")
    K = _check_K_FF(K, N, dm.nd)
    c = feedforward_row(ctrl, dm, N)
    return np.column_stack([c[:, cols] @ K[:, l] for l, cols in enumerate(_blocks(N, dm.nd))])


def closed_loop_disturbance_matrix(ctrl: UnconstrainedMPC, dm: DisturbanceModel, K_FF
                                   ) -> np.ndarray:
    """``Gamma - F K_FF`` of eq. 5.9 (``nx x nd``): what the feedforward leaves in the state."""
    return dm.Gamma - ctrl.model.theta @ feedforward_move_gain(ctrl, dm, K_FF)


def steady_output_gain(ctrl: UnconstrainedMPC, dm: DisturbanceModel, K_FF) -> np.ndarray:
    """``H (I - Phi + theta K_mpc)^-1 (Gamma - F K_FF)`` of eqs. 5.11-5.12 (``ny x nd``).

    Under the loop of eq. 5.9 this is ``sum_k y(k)`` after a unit step of each
    measured disturbance (module docstring); eq. 5.13 makes it zero.
    """
    return _dc_rows(_check_ctrl(ctrl)) @ closed_loop_disturbance_matrix(ctrl, dm, K_FF)


# ------------------------------------------------------------------- the controller
@dataclass(frozen=True, eq=False)
class FeedforwardMPC:
    """MPC with predictive feedforward of a measured disturbance (eqs. 5.7-5.9).

    A controller of :mod:`workbench.design.controller`::

        du(k) = -K_mpc X(k) + R Y_sp(k) (+ R_s y_sp(inf)) - K_d dd(k),   K_d = C^T A* B K_FF

    with ``dd(k)`` the current measured-disturbance move (the first entry of each
    disturbance's block of ``dD``).  The estimator runs on ``ctrl.model`` (``Gamma``
    set), where ``Gamma dd(k-1)`` enters like ``theta du(k-1)``.

    Attributes
    ----------
    ctrl : UnconstrainedMPC
        Design on ``dm.model``.
    dm : DisturbanceModel
    K_FF : array_like (N_FF,) or (N_FF, nd)
        Disturbance profile (eq. 5.5); zeros for no feedforward.

    Examples
    --------
    A unit step of the measured disturbance ``1 / (3 s + 1)`` at ``k = 0`` on the
    regulated output of ``2 / (5 s + 1)`` (``Ts = 1``, setpoint 0).  Without
    feedforward the controller first sees it in ``y(1) = G_1 = 1 - e^(-1/3)``; the
    DMC profile (``f_1 = 1``) and the dynamic compensator of eq. 5.10 act at once:

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], Ts=1.0), n=6, slow="exact")
    >>> dm = wb.with_disturbances(model, measured=wb.tf([1.0], [3.0, 1.0], Ts=1.0))
    >>> ctrl = wb.unconstrained(dm.model, P=8, M=2, lam=0.1)
    >>> profiles = {"none": [0.0], "dmc": [1.0],
    ...             "eq. 5.10": wb.dynamic_compensator(ctrl, dm, 3, 0.001).K_FF}
    >>> for name, K_FF in profiles.items():
    ...     res = wb.simulate(wb.FeedforwardMPC(ctrl, dm, K_FF), None, 40, setpoint=0.0,
    ...                       measured=1.0)
    ...     print(f"{name:8s} peak {res.max_abs_y[0]:.4f}  IAE {res.iae[0]:.4f}")
    none     peak 0.2835  IAE 0.5068
    dmc      peak 0.0559  IAE 0.0977
    eq. 5.10 peak 0.0509  IAE 0.0904
    >>> round(1.0 - float(np.exp(-1.0 / 3.0)), 4)
    0.2835
    """

    ctrl: UnconstrainedMPC
    dm: DisturbanceModel
    K_FF: Any

    memory_size = 0
    records: tuple = ()
    symbol = ca.SX

    def __post_init__(self) -> None:
        ctrl, dm = _check_ctrl(self.ctrl), _check_dm(self.dm)
        model = ctrl.model
        if dm.model.nx != model.nx or not np.array_equal(dm.model.Phi, model.Phi) \
                or model.Gamma is None:
            raise WorkbenchError("dm: the controller was not designed on this disturbance model")
        object.__setattr__(self, "K_d", feedforward_move_gain(ctrl, dm, self.K_FF))

    @property
    def model(self) -> DualModel:
        return self.ctrl.model

    @property
    def P(self) -> tuple[int, ...]:
        return self.ctrl.P

    def move(self, X, u_prev=None, Ysp=None, *, dD=None, innovation=None, memory=None,
             lib=np) -> Move:
        """The move of the class docstring (``dD`` of ``nd * max(P)`` moves, or ``nd``)."""
        nd, Pd = self.dm.nd, max(self.P)
        if dD is None:
            raise WorkbenchError("dD: the feedforward controller needs the measured moves")
        if lib is np:
            dD = np.atleast_1d(np.asarray(dD, dtype=float)).ravel()
            if dD.size not in (nd, nd * Pd):
                raise WorkbenchError(f"dD: expected {nd * Pd} measured-disturbance moves (or "
                                     f"{nd}), got {dD.size}")
            dd = dD if dD.size == nd else dD[::Pd]
        else:
            dd = vcat(lib, [dD[i * Pd] for i in range(nd)])
        du = self.ctrl.move(X, u_prev, Ysp, lib=lib).du - mtimes(lib, self.K_d, dd)
        return Move(du)


# ------------------------------------------------------------------------ report
@dataclass(frozen=True)
class DynamicFeedforward:
    """The dynamic compensator of eq. 5.10 in a :class:`FeedforwardReport`.

    Attributes
    ----------
    K_FF : list
        The feedforward gain (per disturbance when ``nd > 1``, else flat).
    residual : list of float
        :attr:`DynamicCompensator.residual`.
    rank_F : list of int
        Numerical rank of each ``F_l``.
    rcond : float
        The relative singular-value cut used.
    steady_output : list of float
        ``H (I - Phi + theta K_mpc)^-1 (Gamma - F K_FF)`` (eq. 5.11): the steady output
        per unit measured disturbance.
    """

    K_FF: list
    residual: list[float]
    rank_F: list[int]
    rcond: float
    steady_output: list[float]


@dataclass(frozen=True)
class SteadyFeedforward:
    """The steady-state compensator in a :class:`FeedforwardReport`.

    Attributes
    ----------
    lhs, rhs : list
        The steady-state equations ``lhs K_FF = rhs``.
    basic, min_norm : list
        The basic (column-pivoted QR) and minimum-norm (SVD) solutions.
    norm_basic, norm_min_norm : list of float
        Their 2-norms per disturbance.
    residual_basic, residual_min_norm : list of float
        Their residuals.
    rank : list of int
    rcond : float
    underdetermined : bool
        More unknowns than independent equations (the solutions differ).
    method_basic, method_min_norm : str
        How each solution is computed.
    """

    lhs: list
    rhs: list
    basic: list
    min_norm: list
    norm_basic: list[float]
    norm_min_norm: list[float]
    residual_basic: list[float]
    residual_min_norm: list[float]
    rank: list[int]
    rcond: float
    underdetermined: bool
    method_basic: str = "column-pivoted QR (MATLAB backslash)"
    method_min_norm: str = "SVD least squares (lstsq)"


@dataclass(frozen=True)
class ConventionalFeedforward:
    """The conventional compensator (``K_FF = [1, 0, ..]``) in a :class:`FeedforwardReport`.

    Attributes
    ----------
    K_FF : list
    steady_output : list of float
        As :attr:`DynamicFeedforward.steady_output`.
    """

    K_FF: list
    steady_output: list[float]


@dataclass(frozen=True)
class FeedforwardReport:
    """Predictive feedforward of a design (:func:`feedforward_report`; ``analyses.feedforward``).

    Vectors are per disturbance (lists of lists) when ``nd > 1``, flat lists otherwise.

    Attributes
    ----------
    N_FF : int
        Disturbance horizon.
    gamma : float
        Weight of the dynamic compensator (eq. 5.10).
    Gamma : list
        ``G_1 .. G_{n+1}`` per disturbance.
    first_move_row : list of float
        ``C^T A* B``.
    dynamic : DynamicFeedforward
    steady : SteadyFeedforward
    conventional : ConventionalFeedforward
    """

    N_FF: int
    gamma: float
    Gamma: list
    first_move_row: list[float]
    dynamic: DynamicFeedforward
    steady: SteadyFeedforward
    conventional: ConventionalFeedforward


def feedforward_report(
    model: DualModel,
    disturbance_plant,
    P: int | Sequence[int],
    M: int | Sequence[int],
    lam: float | Sequence[float] = 0.0,
    N_FF: int = 1,
    gamma: float = 0.0,
) -> FeedforwardReport:
    """Predictive feedforward of a design (``review``: ``analyses.feedforward``).

    Parameters
    ----------
    model : DualModel
        Incremental process model.
    disturbance_plant : Plant or array_like
        Measured-disturbance channel (see :func:`with_disturbances`).
    P, M, lam
        Controller settings (:func:`workbench.design.mpc`).
    N_FF : int
        Disturbance horizon.
    gamma : float
        Weight of the dynamic compensator (eq. 5.10).

    Returns
    -------
    FeedforwardReport
        Plain lists and floats (JSON-ready through :func:`workbench.base.jsonify.to_json`).
    """
    dm = with_disturbances(model, measured=disturbance_plant)
    if dm.nd == 0:
        raise WorkbenchError("disturbance_plant: expected a measured-disturbance channel")
    N = horizons(N_FF, 1, "N_FF")[0]
    ctrl = unconstrained(dm.model, P, M, lam)
    dyn = dynamic_compensator(ctrl, dm, N, gamma)
    ss = steady_state_compensator(ctrl, dm, N)
    conv = conventional(N, dm.nd)
    c = feedforward_row(ctrl, dm, N)

    def per(a: np.ndarray) -> list:
        a = np.asarray(a, dtype=float)
        return a[:, 0].tolist() if a.ndim == 2 and a.shape[1] == 1 else a.T.tolist()

    def sout(K) -> list:
        return steady_output_gain(ctrl, dm, K).ravel().tolist()

    return FeedforwardReport(
        N_FF=N, gamma=float(gamma), Gamma=per(dm.Gamma), first_move_row=c.tolist(),
        dynamic=DynamicFeedforward(
            K_FF=per(dyn.K_FF), residual=dyn.residual.tolist(), rank_F=list(dyn.rank),
            rcond=dyn.rcond, steady_output=sout(dyn.K_FF)),
        steady=SteadyFeedforward(
            lhs=ss.lhs.tolist(), rhs=ss.rhs.tolist(), basic=per(ss.basic),
            min_norm=per(ss.min_norm), norm_basic=np.linalg.norm(ss.basic, axis=0).tolist(),
            norm_min_norm=np.linalg.norm(ss.min_norm, axis=0).tolist(),
            residual_basic=ss.residual_basic.tolist(),
            residual_min_norm=ss.residual_min_norm.tolist(), rank=list(ss.rank),
            rcond=ss.rcond, underdetermined=ss.underdetermined),
        conventional=ConventionalFeedforward(K_FF=per(conv), steady_output=sout(conv)))
