"""Unconstrained MPC as a state feedback (thesis eqs. 4.3-4.9).

The receding-horizon solution of

    J = sum_i gamma_i (y_sp(k+i) - y(k+i))^2 + lam sum_j du(k+j-1)^2
        + gamma_s (y_sp(inf) - y(inf))^2                                (4.9)

is ``du(k) = -K_mpc X(k) + R Y_sp(k) (+ R_s y_sp(inf))`` (eq. 4.3) with

    A* = (A^T Gamma_y A + lam I + gamma_s A_s^T A_s)^-1 A^T Gamma_y
    K_mpc = C^T (A* Phi_p + A*_s Phi_ss),   R = C^T A*                  (4.4-4.5)

``A*`` is formed from a QR (``solve="exact"``: no rank truncation at all) or a
singular value decomposition with an explicit relative cut-off (``solve="pinv"``)
of the stacked, weighted least-squares matrix -- never from the normal
equations, whose condition number is the square of ``cond(A)``.

Units (issue 19).  The columns of the stacked matrix are first divided by their
input's scale (:func:`input_scales`: the RMS column 2-norm of that input's block), so
the rank decision, the ``"pinv"`` cut-off and the QR see the same matrix whatever units
each input is written in (with ``lam`` scaled to the same loop); the moves are mapped
back (``dU = E^-1 dU_n``).  The output side needs no scaling: ``Gamma_y^1/2 A`` is the
problem solved, and output units enter it only through ``gamma_y``.  For one input the
scale is a single number and every decision is unchanged.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg

from workbench.base.errors import WorkbenchError
from workbench.design.controller import Move, mtimes, vcat
from workbench.design.matrices import Phi_p, dynamic_matrix, first_move_selector, horizons
from workbench.model.deadtime import state_map, undelayed
from workbench.model.dualmodel import DualModel

__all__ = ["RANK_RULE", "ControllerSettings", "UnconstrainedMPC", "input_scales", "rank_rtol",
           "unconstrained", "weights"]

RANK_RULE = "max(size) * eps"
"""Relative tolerance of every rank decision on the stacked weighted matrix ``W``
(``[Gamma_y^1/2 A; lam^1/2 I; gamma_s^1/2 A_s]``, eq. 4.9): ``W`` has full column
rank when ``sigma_min(W) > max(W.shape) * eps * sigma_max(W)`` (MATLAB's ``rank`` /
``pinv`` default, so ``solve="pinv"`` with its default ``rcond`` truncates exactly
the designs this rule calls rank deficient).  Below it the gains of eq. 4.4 are
rounding noise amplified by ``1 / sigma_min``: not a design."""


def input_scales(W: np.ndarray, M: Sequence[int]) -> np.ndarray:
    """Per-column scale of a stacked matrix whose columns are ``M[j]`` moves per input.

    Input ``j``'s scale is the RMS 2-norm of its ``M[j]`` columns (``||W_j||_F /
    sqrt(M[j])``), repeated over them; an all-zero block gets 1.  Writing input ``j``
    in units ``c_j`` (``lam_j`` by ``c_j^-2``) divides its columns, hence its scale, by
    ``c_j``: ``W / scale`` does not depend on the input units (issue 19).
    """
    W = np.asarray(W, dtype=float)
    out = np.ones(W.shape[1])
    o = 0
    for Ml in M:
        blk = W[:, o:o + Ml]
        e = float(np.linalg.norm(blk)) / np.sqrt(Ml) if Ml else 0.0
        if e > 0 and np.isfinite(e):
            out[o:o + Ml] = e
        o += Ml
    return out


def rank_rtol(shape: Sequence[int]) -> float:
    """The relative singular-value tolerance of :data:`RANK_RULE` for a matrix of ``shape``."""
    return float(max(shape) * np.finfo(float).eps)


def _setting(value):
    """A design argument as a settings value: sequences and arrays become tuples."""
    if isinstance(value, np.ndarray | list | tuple):
        return tuple(np.asarray(value).tolist())
    return value.item() if isinstance(value, np.generic) else value


@dataclass(frozen=True)
class ControllerSettings:
    """The arguments :func:`unconstrained` was called with, as the PLANT.toml
    ``[controller]`` table has them (docs/PLANT.md): ``P``, ``M``, ``lam``, ``gamma_y``,
    ``gamma_s``, ``solve``, ``rcond`` (``P`` counted after the dead time,
    ``horizon_from = "dead_time"``)."""

    P: int | tuple[int, ...]
    M: int | tuple[int, ...]
    lam: float | tuple[float, ...]
    gamma_y: float | tuple[float, ...]
    gamma_s: float
    solve: str
    rcond: float | None

    def table(self) -> dict:
        """The ``[controller]`` table of these settings (``rcond`` left out when None)."""
        out = {"P": self.P, "M": self.M, "lam": self.lam, "gamma_y": self.gamma_y,
               "gamma_s": self.gamma_s, "solve": self.solve}
        if self.rcond is not None:
            out["rcond"] = self.rcond
        return out


@dataclass(frozen=True, eq=False)
class UnconstrainedMPC:
    """An unconstrained dual-model MPC design and its state-feedback gains.

    Attributes
    ----------
    model : DualModel
    P, M : tuple of int
        Prediction horizon per output, control horizon per input.
    lam, gamma_y : ndarray
        Move weights (length ``sum(M)``) and output weights (length ``sum(P)``).
    gamma_s : float
        Steady-state output weight of eq. 4.9.
    A : ndarray
        Dynamic matrix (``sum(P) x sum(M)``).
    Phi_p : ndarray
        Free-response selector (``sum(P) x nx``).
    A_star : ndarray
        ``sum(M) x sum(P)`` weighted pseudo-inverse.
    K : ndarray
        ``K_mpc`` (``nu x nx``).
    R : ndarray
        Setpoint gain (``nu x sum(P)``).
    R_s : ndarray or None
        Steady-state setpoint gain (``nu x ny``) when ``gamma_s > 0``.
    solve : str
        ``"exact"`` or ``"pinv"``.
    rcond : float or None
        Relative singular value cut-off used by ``"pinv"``.
    rank : int
        Rank kept by the solve (full for ``"exact"``).
    numerical_rank : int or None
        Numerical rank of the stacked weighted matrix at :data:`RANK_RULE`
        (``< sum(M)``: rank deficient -- an ``"exact"`` design is then not meaningful).
    rank_rtol : float or None
        The relative tolerance that decided :attr:`numerical_rank`.
    sigma_ratio : float or None
        ``sigma_min / sigma_max`` of the stacked weighted matrix (columns divided by
        :attr:`col_scale`).
    col_scale : ndarray or None
        Per-move column scale of :func:`input_scales` (length ``sum(M)``) that the
        rank decision and the solve divided the columns by.
    settings : ControllerSettings or None
        The arguments :func:`unconstrained` designed it from (what
        ``wb.review(controller=<UnconstrainedMPC>)`` writes into ``[controller]``).

    Examples
    --------
    Two designs for ``2 e^-s / (5 s + 1)`` (``Ts = 1``) that differ only in the move
    weight.  Without it, two moves fit this first-order response exactly: the loop is
    deadbeat (first move ``1 / S_2``, every pole at 0 up to the ``sqrt(eps)`` split of a
    double root); ``lam = 1`` moves less at once and leaves a pole pair at ``|z| = 0.59``.

    >>> import numpy as np, workbench as wb
    >>> plant = wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0)
    >>> model = wb.DualModel.from_plant(plant, n=6, slow="exact")
    >>> fast = wb.unconstrained(model, P=8, M=2, lam=0.0)
    >>> calm = wb.unconstrained(model, P=8, M=2, lam=1.0)
    >>> calm.P, calm.M, calm.lam
    ((8,), (2,), array([1., 1.]))
    >>> x0 = np.zeros(model.nx)                                 # at rest
    >>> [round(float(c.move(x0, 0.0, 1.0).du[0]), 4) for c in (fast, calm)]
    [2.7583, 0.6521]
    >>> round(1.0 / float(plant.step(2)[1]), 4)                # deadbeat: y(2) = 1
    2.7583
    >>> [round(wb.closed_loop_poles(model, c.K).spectral_radius, 4) for c in (fast, calm)]
    [0.0, 0.5873]

    The move is the state feedback of eq. 4.3, ``du = -K X + R Y_sp``:

    >>> X = np.linspace(0.0, 0.6, model.nx)
    >>> du = calm.move(X, 0.0, 1.0).du
    >>> bool(np.allclose(du, -calm.K @ X + calm.R @ np.ones(8)))
    True
    """

    model: DualModel
    P: tuple[int, ...]
    M: tuple[int, ...]
    lam: np.ndarray
    gamma_y: np.ndarray
    gamma_s: float
    A: np.ndarray
    Phi_p: np.ndarray
    A_star: np.ndarray
    K: np.ndarray
    R: np.ndarray
    R_s: np.ndarray | None
    solve: str
    rcond: float | None
    rank: int
    numerical_rank: int | None = None
    rank_rtol: float | None = None
    sigma_ratio: float | None = None
    col_scale: np.ndarray | None = None
    settings: ControllerSettings | None = field(default=None, repr=False, compare=False)

    @property
    def rank_deficient(self) -> bool:
        """True when the stacked weighted matrix is numerically rank deficient
        (:attr:`numerical_rank` ``< sum(M)`` at :data:`RANK_RULE`)."""
        return self.numerical_rank is not None and self.numerical_rank < sum(self.M)

    @property
    def Acl(self) -> np.ndarray:
        """Nominal closed-loop matrix ``Phi - theta K_mpc`` (eq. 4.6)."""
        return self.model.Phi - self.model.theta @ self.K

    # the controller protocol (workbench.design.controller): a static law, no records
    memory_size = 0
    records: tuple = ()
    symbol = ca.SX

    def move(self, X, u_prev=None, Ysp=None, *, dD=None, innovation=None, memory=None,
             lib=np) -> Move:
        """``du(k) = -K X + R Y_sp (+ R_s y_sp(inf))`` (eq. 4.3), as :class:`Move`.

        ``Ysp`` holds ``sum(P)`` setpoints (or, with numpy, one per output);
        ``y_sp(inf)`` is the last setpoint of each output's horizon.  ``u_prev`` and
        the other protocol arguments are not used by this law.
        """
        if lib is np:
            X = np.asarray(X, dtype=float).ravel()
            Ysp = np.atleast_1d(np.asarray(Ysp, dtype=float)).ravel()
            if Ysp.size == self.model.ny and Ysp.size != sum(self.P):
                Ysp = np.repeat(Ysp, self.P)
            if X.size != self.K.shape[1] or Ysp.size != sum(self.P):
                raise WorkbenchError(f"X, Ysp: expected {self.K.shape[1]} states and "
                                     f"{sum(self.P)} setpoints, got {X.size} and {Ysp.size}")
        du = -mtimes(lib, self.K, X) + mtimes(lib, self.R, Ysp)
        if self.R_s is not None:
            ends = np.cumsum(self.P) - 1
            du = du + mtimes(lib, self.R_s, Ysp[ends] if lib is np
                             else vcat(lib, [Ysp[int(i)] for i in ends]))
        return Move(du)


def broadcast(value, length: int, groups: Sequence[int], name: str) -> np.ndarray:
    """A per-step array of ``length`` from a scalar, one value per channel (repeated
    over that channel's horizon, ``groups``) or one value per step."""
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(
            f"{name}: expected a number or a list of numbers, got {value!r}"
        ) from exc
    if arr.size == 1:
        arr = np.full(length, arr[0])
    elif arr.size == len(groups) and arr.size != length:
        arr = np.repeat(arr, groups)
    if arr.size != length:
        raise WorkbenchError(
            f"{name}: expected a scalar, one value per channel ({len(groups)}) or one per "
            f"step ({length}), got {arr.size} values"
        )
    return arr


def weights(value, length: int, groups: Sequence[int], name: str) -> np.ndarray:
    """Broadcast a weight (see :func:`broadcast`); weights must be finite and >= 0."""
    arr = broadcast(value, length, groups, name)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise WorkbenchError(f"{name}: weights must be finite and >= 0, got {value!r}")
    return arr


def steady_state_matrix(model: DualModel, M: Sequence[int]) -> np.ndarray:
    """``A_s`` of eq. 4.9: ``y(inf) = Y_ss(k) + A_s dU`` with ``A_s[j, l-block] = S_ss^{jl}``."""
    if model.S_ss is None:
        raise WorkbenchError(
            "gamma_s: steady-state weighting needs a model with the steady-state state "
            "(eq. 2.14); build it with steady_state=True"
        )
    return np.hstack([np.outer(model.S_ss[:, l], np.ones(Ml)) for l, Ml in enumerate(M)])


def unconstrained(
    model: DualModel,
    P: int | Sequence[int],
    M: int | Sequence[int],
    lam: float | Sequence[float] = 0.0,
    *,
    gamma_y: float | Sequence[float] = 1.0,
    gamma_s: float = 0.0,
    solve: str = "exact",
    rcond: float | None = None,
) -> UnconstrainedMPC:
    """Design the unconstrained MPC state feedback of eqs. 4.3-4.9.

    Parameters
    ----------
    model : DualModel
        Incremental-form dual model (eq. 2.13).
    P : int or sequence of int
        Prediction horizon per output (``P_j > n_j`` allowed).
    M : int or sequence of int
        Control horizon per input.
    lam : float or sequence
        Move weight ``lam`` (scalar, per input or per move).
    gamma_y : float or sequence
        Output weights ``gamma_j`` (scalar, per output or per prediction).
    gamma_s : float
        Steady-state weight of eq. 4.9.
    solve : {"exact", "pinv"}
        ``"exact"``: QR of the stacked weighted matrix, no truncation (the
        exact inverse for a square ``A``); ``"pinv"``: SVD, singular values
        below ``rcond * sigma_max`` are dropped (both of the matrix with its columns
        divided by :func:`input_scales`).
    rcond : float, optional
        Relative cut-off for ``"pinv"``; default MATLAB's ``max(size) * eps``.

    Examples
    --------
    A DMC-type design (``M = 1``, ``lam = 0``) for ``2 e^-s / (5 s + 1)`` sampled at 1:

    >>> import numpy as np, workbench as wb
    >>> plant = wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0)
    >>> model = wb.DualModel.from_plant(plant, n=6, slow="exact")
    >>> ctrl = wb.unconstrained(model, P=8, M=1, lam=0.0)
    >>> ctrl.K.shape, ctrl.R.shape, ctrl.rank_deficient
    ((1, 7), (1, 8), False)
    >>> wb.closed_loop_poles(model, ctrl.K).verdict          # eq. 4.6
    'stable'

    From rest, the first move towards a unit setpoint is the least-squares fit of one
    move to the step response, ``du = sum(S) / sum(S^2)`` (eq. 4.4 with ``M = 1``):

    >>> S = plant.step(8)
    >>> du = ctrl.move(np.zeros(model.nx), 0.0, 1.0).du
    >>> round(float(du[0]), 6), round(float(S.sum() / (S @ S)), 6)
    (0.854882, 0.854882)
    """
    if model.form != "incremental":
        raise WorkbenchError("model: the MPC law of eq. 4.3 needs the incremental form (eq. 2.13)")
    Ps = horizons(P, model.ny, "P")
    Ms = horizons(M, model.nu, "M")
    if any(Ml > max(Ps) for Ml in Ms):
        raise WorkbenchError(f"M: each control horizon must be <= P (got M={Ms}, P={Ps})")
    if solve not in ("exact", "pinv"):
        raise WorkbenchError(f"solve: expected 'exact' or 'pinv', got {solve!r}")
    if not np.isfinite(gamma_s) or gamma_s < 0:
        raise WorkbenchError(f"gamma_s: expected a weight >= 0, got {gamma_s!r}")
    nP, nM = sum(Ps), sum(Ms)
    lam_v = weights(lam, nM, Ms, "lam")
    gy = weights(gamma_y, nP, Ps, "gamma_y")
    A = dynamic_matrix(model.step(max(Ps)), Ps, Ms)
    Pp = Phi_p(model, Ps)
    blocks = [np.sqrt(gy)[:, None] * A]
    if np.any(lam_v > 0):
        blocks.append(np.diag(np.sqrt(lam_v)))
    As = None
    if gamma_s > 0:
        As = steady_state_matrix(model, Ms)
        blocks.append(np.sqrt(gamma_s) * As)
    W = np.vstack(blocks)
    col = input_scales(W, Ms)
    W = W / col[None, :]          # unit-free columns; the moves are mapped back below
    # Right-hand-side map: residual rows of W that carry Y_sp - Phi_p X (first nP) and,
    # with gamma_s, y_sp(inf) - Y_ss (last ny).
    sv = np.linalg.svd(W, compute_uv=False)
    rtol = rank_rtol(W.shape)
    num_rank = int(np.count_nonzero(sv > rtol * sv[0])) if sv[0] > 0 else 0
    sigma_ratio = float(sv[-1] / sv[0]) if sv.size == nM and sv[0] > 0 else 0.0
    if solve == "exact":
        Q, Rr = np.linalg.qr(W, mode="reduced")
        # No truncation: a numerically rank-deficient W is reported (numerical_rank),
        # not refused; only a W the triangular solve cannot invert at all is an error.
        try:
            with np.errstate(all="ignore"):
                Winv = scipy.linalg.solve_triangular(Rr, Q.T)
        except (np.linalg.LinAlgError, ValueError):
            Winv = None
        if Winv is None or Rr.shape[0] < nM or not np.all(np.isfinite(Winv)):
            raise WorkbenchError(
                f"M: the weighted dynamic matrix is rank deficient (numerical rank {num_rank} "
                f"< {nM} at rtol {rtol:.2g} = {RANK_RULE}); give lam > 0 or use solve='pinv'"
            )
        rank, rc = nM, None
    else:
        U, s, Vt = np.linalg.svd(W, full_matrices=False)
        rc = float(max(W.shape) * np.finfo(float).eps) if rcond is None else float(rcond)
        keep = s > rc * s[0]
        rank = int(np.count_nonzero(keep))
        Winv = (Vt[keep].T / s[keep]) @ U[:, keep].T
    Winv = Winv / col[:, None]    # dU = dU_n / scale
    A_star = Winv[:, :nP] * np.sqrt(gy)[None, :]
    C = first_move_selector(Ms, model.nu)
    K = C @ A_star @ Pp
    R = C @ A_star
    R_s = None
    if As is not None:
        A_star_s = Winv[:, -model.ny:] * np.sqrt(gamma_s)
        Phi_ss = np.zeros((model.ny, model.nx))
        for j in range(model.ny):
            Phi_ss[j, model.ss_index(j)] = 1.0
        K = K + C @ A_star_s @ Phi_ss
        R_s = C @ A_star_s
    return UnconstrainedMPC(
        model=model, P=tuple(Ps), M=tuple(Ms), lam=lam_v, gamma_y=gy, gamma_s=float(gamma_s),
        A=A, Phi_p=Pp, A_star=A_star, K=K, R=R, R_s=R_s, solve=solve, rcond=rc, rank=rank,
        numerical_rank=num_rank, rank_rtol=rtol, sigma_ratio=sigma_ratio, col_scale=col,
        settings=ControllerSettings(P=_setting(P), M=_setting(M), lam=_setting(lam),
                                    gamma_y=_setting(gamma_y), gamma_s=_setting(gamma_s),
                                    solve=solve, rcond=_setting(rcond)),
    )


def undelayed_design(ctrl: UnconstrainedMPC) -> UnconstrainedMPC:
    """The same controller on :func:`undelayed` states: ``K0 = [0, K]`` (see
    :mod:`workbench.model.deadtime`)."""
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    model = ctrl.model
    if not any(model.d):
        return ctrl
    model0 = undelayed(model)
    where = state_map(model)
    K0 = np.zeros((ctrl.K.shape[0], model0.nx))
    K0[:, where] = ctrl.K
    Phi_p0 = np.zeros((ctrl.Phi_p.shape[0], model0.nx))
    Phi_p0[:, where] = ctrl.Phi_p
    return dataclasses.replace(ctrl, model=model0, K=K0, Phi_p=Phi_p0, settings=None)
