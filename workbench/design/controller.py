"""The controller protocol: one ``move`` for every control law the simulator runs.

Every controller -- :class:`~workbench.design.mpc.UnconstrainedMPC`, the
alpha-controller at one alpha (``FractionalMPC.at``), the dynamically tuned
:class:`~workbench.design.tuning.TunedAlpha`, MPC-QP / MPC-LP, the cvxpy
cross-check, the USL controller, :class:`~workbench.estimation.feedforward.FeedforwardMPC`
-- implements::

    move(X, u_prev, Ysp, *, dD=None, innovation=None, memory=None, lib=numpy) -> Move

at sample ``k``: ``X`` the state estimate ``X(k)`` (``nx``), ``u_prev`` the input
``u(k-1)`` (``nu``), ``Ysp`` the setpoints over the prediction horizon
(``sum(P)``, per output), ``dD`` the measured-disturbance moves over the horizon
(``nd * max(P)``: ``[dd_1(k) .. dd_1(k+max(P)-1), dd_2(k) ..]``), ``innovation``
the output residual ``y(k) - y_hat(k)`` (``ny``) and ``memory`` the controller's
own state (``memory_size``).  ``lib`` is ``numpy`` (numpy operands, one sample) or
``casadi`` (symbolic operands of type ``controller.symbol``, for the compiled loop):
the same equations run in both (:func:`mtimes`, :func:`vcat`).
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from workbench.model.dualmodel import DualModel

__all__ = ["Controller", "Move", "mtimes", "vcat"]


class Move(NamedTuple):
    """What a controller returns at one sample.

    Attributes
    ----------
    du : ndarray or CasADi expression (nu,)
        The move applied, ``u(k) = u(k-1) + du``.
    memory : same kind (memory_size,) or None
        The controller's next memory (``None`` when ``memory_size == 0``).
    extra : same kind or None
        Per-step record, laid out as ``controller.records`` (``None`` when empty).
    """

    du: Any
    memory: Any = None
    extra: Any = None


@runtime_checkable
class Controller(Protocol):
    """What :func:`workbench.simulation.simulate` needs of a controller.

    Attributes
    ----------
    model : DualModel
        The model the controller predicts with (the estimator runs on it).
    P : tuple of int
        Prediction horizon per output (the layout of ``Ysp``).
    memory_size : int
        Length of the controller's own state (0 for a static law).
    records : tuple of (name, width)
        Layout of ``Move.extra`` (e.g. ``(("status", 1), ("margins", rows))``); a
        width-1 record is a per-step scalar unless named in the optional
        ``vector_records``.  A ``status`` record holds codes into the optional
        ``statuses`` tuple of names.
    symbol : type
        ``casadi.SX``, or ``casadi.MX`` when ``move`` calls a solver object.

    Examples
    --------
    Every design of the library is a controller:

    >>> import numpy as np, casadi as ca, workbench as wb
    >>> plant = wb.tf([2.0], [5.0, 1.0], Ts=1.0)               # 2 / (5 s + 1), Ts = 1
    >>> model = wb.DualModel.from_plant(plant, n=4, slow="exact")
    >>> isinstance(wb.unconstrained(model, P=8, M=1), wb.Controller)
    True

    A law of one's own runs in the same simulator once it has the protocol; here pure
    integral action on the estimated output, ``du(k) = ki (y_sp - H X(k))``, written
    once for numpy and CasADi operands (:func:`mtimes`):

    >>> from workbench.design.controller import Move, mtimes
    >>> class Integral:
    ...     P, memory_size, records, symbol = (1,), 0, (), ca.SX
    ...     def __init__(self, model, ki):
    ...         self.model, self.ki = model, ki
    ...     def move(self, X, u_prev, Ysp, *, dD=None, innovation=None, memory=None,
    ...              lib=np):
    ...         return Move(self.ki * (Ysp - mtimes(lib, self.model.H, X)))
    >>> law = Integral(model, ki=0.2)
    >>> isinstance(law, wb.Controller)
    True
    >>> res = wb.simulate(law, None, 120)
    >>> round(float(res.y[-1, 0]), 4), round(float(res.u[-1, 0]), 4)   # u = 1 / gain
    (1.0, 0.5)
    """

    model: DualModel
    P: tuple[int, ...]
    memory_size: int
    records: tuple[tuple[str, int], ...]
    symbol: type

    def move(self, X, u_prev, Ysp, *, dD=None, innovation=None, memory=None,
             lib=np) -> Move: ...


def mtimes(lib, A: np.ndarray, x):
    """``A @ x`` on numpy or CasADi operands (``A`` numeric)."""
    if lib is np:
        return A @ x
    return ca.mtimes(ca.DM(A), x)


def vcat(lib, parts):
    """Stack column pieces on numpy or CasADi operands."""
    if lib is np:
        return np.concatenate([np.atleast_1d(np.asarray(p, dtype=float)) for p in parts])
    return ca.vertcat(*parts)
