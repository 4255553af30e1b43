"""Constrained MPC specification (thesis sec. 7.2, eq. 7.2; weights of eq. 4.9).

:class:`MPCSpec` holds the horizons, the weights and the hard / soft bounds of the
three constraint sets of sec. 7.2::

    C_du:  L_du <= dU(k)                 <= H_du
    C_u:   L_u  <= L dU(k) + u(k-1)      <= H_u
    C_y:   L_y  <= A dU(k) + Phi_p X(k)  <= H_y

A bound is ``None`` (absent), a scalar (the thesis's simplified form, remark 3),
one value per channel (input for du / u, output for y), or one value per step of
the horizon (``sum(M)`` for du / u, ``sum(P)`` for y).  :meth:`MPCSpec.resolve`
broadcasts everything against a model and validates it; every error is a
:class:`~workbench.base.errors.WorkbenchError` whose message starts with the field name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.design.matrices import horizons
from workbench.design.mpc import broadcast, weights
from workbench.model.dualmodel import DualModel

__all__ = ["MPCSpec", "ResolvedSpec", "broadcast_bound"]

Bound = float | Sequence[float] | None


def broadcast_bound(value, length: int, groups: Sequence[int], name: str, sign: float):
    """A bound as a float array of ``length``; ``None`` gives ``sign * inf``.

    ``value`` may be a scalar, one entry per channel (repeated over its horizon) or
    one entry per step.  NaN is rejected; +-inf means "no bound".
    """
    if value is None:
        return np.full(length, sign * np.inf)
    arr = broadcast(value, length, groups, name)
    if np.any(np.isnan(arr)):
        raise WorkbenchError(f"{name}: bounds must not be NaN (use None for no bound)")
    return arr


@dataclass(frozen=True)
class MPCSpec:
    """Constrained dual-model MPC settings.

    Attributes
    ----------
    P, M : int or sequence of int
        Prediction horizon per output, control horizon per input.
    lam : float or sequence
        Move weight of eq. 4.9 (scalar, per input or per move).  QP only.
    gamma_y : float or sequence
        Output weights of eq. 4.9 (scalar, per output or per prediction).  QP only.
    gamma_s : float
        Steady-state weight of eq. 4.9 (needs a model with ``steady_state=True``);
        the steady-state setpoint is the last setpoint of each output's horizon.
    psi : float or sequence
        Output weights of the 1-norm objective of sec. 7.4 (MPC-LP).
    du_min, du_max, u_min, u_max, y_min, y_max : bound
        Hard bounds (see the module docstring); ``None`` = absent.
    soft_y : float or None
        Linear (exact-penalty) weight on the slack of the output constraints; the
        output bounds become soft with one slack ``s_i >= 0`` per prediction:
        ``y_min - s <= Y_p <= y_max + s``.  ``None``: output bounds are hard.
    soft_y_sq : float
        Additional quadratic slack weight (QP only), used with ``soft_y``.

    Examples
    --------
    Moves within ``+-0.5`` and the input below ``0.6`` over two moves, no output
    bound, for ``2 e^-s / (5 s + 1)`` (``Ts = 1``); :meth:`resolve` broadcasts every
    bound to one value per step of its horizon:

    >>> import workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0),
    ...                                 n=6, slow="exact")
    >>> spec = wb.MPCSpec(P=8, M=2, lam=0.1, du_min=-0.5, du_max=0.5, u_max=0.6)
    >>> rs = spec.resolve(model)
    >>> rs.nP, rs.nM, rs.du_max, rs.u_max, rs.u_min
    (8, 2, array([0.5, 0.5]), array([0.6, 0.6]), array([-inf, -inf]))

    An inconsistent bound is named in the error:

    >>> try:
    ...     wb.MPCSpec(P=8, M=2, u_min=1.0, u_max=0.0).resolve(model)
    ... except wb.WorkbenchError as exc:
    ...     print(exc)
    u_min: lower bound 1 exceeds u_max = 0 (entry 0)
    """

    P: int | Sequence[int]
    M: int | Sequence[int]
    lam: float | Sequence[float] = 0.0
    gamma_y: float | Sequence[float] = 1.0
    gamma_s: float = 0.0
    psi: float | Sequence[float] = 1.0
    du_min: Bound = None
    du_max: Bound = None
    u_min: Bound = None
    u_max: Bound = None
    y_min: Bound = None
    y_max: Bound = None
    soft_y: float | None = None
    soft_y_sq: float = 0.0

    def __post_init__(self) -> None:
        for name in ("gamma_s", "soft_y_sq") + (("soft_y",) if self.soft_y is not None else ()):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise WorkbenchError(f"{name}: expected a number >= 0, got {v!r}")
            if not np.isfinite(v) or v < 0:
                raise WorkbenchError(f"{name}: expected a finite weight >= 0, got {v!r}")
        if self.soft_y_sq and self.soft_y is None:
            raise WorkbenchError("soft_y_sq: a quadratic slack weight needs soft_y (use 0.0)")

    @property
    def has_y_bounds(self) -> bool:
        return self.y_min is not None or self.y_max is not None

    def resolve(self, model: DualModel) -> ResolvedSpec:
        """Broadcast and validate against ``model`` (incremental form)."""
        if model.form != "incremental":
            raise WorkbenchError("model: constrained MPC (eq. 7.1) needs the incremental form")
        Ps = horizons(self.P, model.ny, "P")
        Ms = horizons(self.M, model.nu, "M")
        if any(Ml > max(Ps) for Ml in Ms):
            raise WorkbenchError(f"M: each control horizon must be <= P (got M={Ms}, P={Ps})")
        if self.gamma_s > 0 and not model.steady_state:
            raise WorkbenchError(
                "gamma_s: steady-state weighting needs a model with the steady-state state "
                "(eq. 2.14); build it with steady_state=True"
            )
        nP, nM = sum(Ps), sum(Ms)
        b = {}
        for name, length, groups, sign in (
            ("du_min", nM, Ms, -1.0), ("du_max", nM, Ms, 1.0),
            ("u_min", nM, Ms, -1.0), ("u_max", nM, Ms, 1.0),
            ("y_min", nP, Ps, -1.0), ("y_max", nP, Ps, 1.0),
        ):
            b[name] = broadcast_bound(getattr(self, name), length, groups, name, sign)
        for lo, hi in (("du_min", "du_max"), ("u_min", "u_max"), ("y_min", "y_max")):
            bad = np.flatnonzero(b[lo] > b[hi])
            if bad.size:
                i = int(bad[0])
                raise WorkbenchError(
                    f"{lo}: lower bound {b[lo][i]:g} exceeds {hi} = {b[hi][i]:g} (entry {i})"
                )
        for name in ("du_min", "u_min", "y_min"):
            if np.any(b[name] == np.inf):
                raise WorkbenchError(f"{name}: a lower bound of +inf can never be met")
        for name in ("du_max", "u_max", "y_max"):
            if np.any(b[name] == -np.inf):
                raise WorkbenchError(f"{name}: an upper bound of -inf can never be met")
        return ResolvedSpec(
            P=tuple(Ps), M=tuple(Ms),
            lam=weights(self.lam, nM, Ms, "lam"),
            gamma_y=weights(self.gamma_y, nP, Ps, "gamma_y"),
            gamma_s=float(self.gamma_s),
            psi=weights(self.psi, nP, Ps, "psi"),
            soft_y=None if self.soft_y is None else float(self.soft_y),
            soft_y_sq=float(self.soft_y_sq),
            **b,
        )


@dataclass(frozen=True, eq=False)
class ResolvedSpec:
    """:class:`MPCSpec` broadcast against a model: every array is full length."""

    P: tuple[int, ...]
    M: tuple[int, ...]
    lam: np.ndarray
    gamma_y: np.ndarray
    gamma_s: float
    psi: np.ndarray
    soft_y: float | None
    soft_y_sq: float
    du_min: np.ndarray
    du_max: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    y_min: np.ndarray
    y_max: np.ndarray

    @property
    def nP(self) -> int:
        return sum(self.P)

    @property
    def nM(self) -> int:
        return sum(self.M)

    @property
    def soft(self) -> bool:
        """Whether the output constraints carry slack variables."""
        return self.soft_y is not None and bool(
            np.any(np.isfinite(self.y_min)) or np.any(np.isfinite(self.y_max))
        )
