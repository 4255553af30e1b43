"""The result of :func:`workbench.simulation.simulate`: trajectories plus per-step records."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SimulationResult"]


@dataclass(frozen=True)
class SimulationResult:
    """Closed-loop trajectories, one row per sample ``k = 0 .. steps-1``.

    Attributes
    ----------
    t : ndarray (steps,)
        Time ``k * Ts`` (or ``k`` when the model has no ``Ts``).
    y, ysp, w : ndarray (steps, ny)
        Measured (true plant) output, disturbance included; current setpoint;
        unmeasured output disturbance.
    u, du : ndarray (steps, nu)
        Input held over ``[k, k+1)`` and its move.
    X : ndarray (steps, nx)
        State estimate the controller used at ``k``.
    records : dict of str -> ndarray (steps, width)
        The controller's per-step records (``controller.records``), e.g.
        ``status`` codes and ``margins`` of MPC-QP / MPC-LP, ``alpha`` of the USL or
        the tuned controller; each reads as an attribute, a per-step scalar (width 1,
        not in ``controller.vector_records``) as ``(steps,)``: ``res.alpha`` is
        ``records["alpha"][:, 0]``, ``res.du0`` of the USL ``records["du0"]``.
    statuses : tuple of str or None
        Names of the ``status`` codes (``res.status`` maps them).
    row_labels : list of str
        Labels of the ``margins`` columns.
    d, dd : ndarray (steps, nd)
        Measured disturbance and its move (empty without one).
    gain : ndarray (steps,)
        Relative gain error ``Delta k`` of the plant at each sample (0 = nominal).
    solve_time_s : ndarray (steps,)
        Seconds per step: each controller call (``timing="per-step"``) or the
        compiled loop's wall time / steps (``timing="amortized"``).  Wall time, for
        information only: no status depends on it.
    timing, method, plant : str

    Examples
    --------
    A setpoint step at ``k = 0`` and an unmeasured output disturbance of ``0.2`` from
    ``k = 15`` for a DMC design on ``2 e^-s / (5 s + 1)`` (``Ts = 1``):

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0),
    ...                                 n=6, slow="exact")
    >>> res = wb.simulate(wb.unconstrained(model, P=8, M=1), None, 40,
    ...                   setpoint=1.0, disturbance=[0.0] * 15 + [0.2] * 25)
    >>> res.t[:3], res.y.shape, res.u.shape, res.X.shape, res.method
    (array([0., 1., 2.]), (40, 1), (40, 1), (40, 7), 'compiled')
    >>> np.round(res.y[14:18, 0], 4)                 # the disturbance is seen at k = 15
    array([0.992 , 1.1944, 1.1962, 1.1354])
    >>> np.round(res.iae, 4), round(float(res.y[-1, 0]), 4)
    (array([5.036]), 1.0)

    A constrained controller's records read as attributes (:class:`~workbench.problems.qp.MPCQP`:
    the status and the predicted margins of eq. 7.2 per step):

    >>> qp = wb.MPCQP(model, wb.MPCSpec(P=8, M=1, du_min=-0.3, du_max=0.3))
    >>> res = wb.simulate(qp, None, 25)
    >>> res.status[:3].tolist(), res.margins.shape         # 2 du, 2 u and 16 y rows
    (['optimal', 'optimal', 'optimal'], (25, 20))
    >>> [[qp.row_labels[i] for i in rows] for rows in res.active_sets()[:3]]
    [['du[0]<=max'], ['du[0]<=max'], []]
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    du: np.ndarray
    ysp: np.ndarray
    w: np.ndarray
    X: np.ndarray
    records: dict = field(default_factory=dict)
    statuses: tuple | None = None
    row_labels: list = field(default_factory=list)
    d: np.ndarray | None = None
    dd: np.ndarray | None = None
    gain: np.ndarray | None = None
    solve_time_s: np.ndarray | None = None
    timing: str = "per-step"
    method: str = "python"
    plant: str = ""
    scalars: frozenset = frozenset()

    def __getattr__(self, name: str):
        recs = self.__dict__.get("records")
        if recs is not None and name in recs:
            r = recs[name]
            return r[:, 0] if name in self.__dict__.get("scalars", ()) else r
        raise AttributeError(f"{type(self).__name__} has no attribute or record {name!r}")

    # ---------------------------------------------------------------- views
    @property
    def status(self) -> np.ndarray:
        """Per-step status names (``records["status"]`` through ``statuses``)."""
        if "status" not in self.records or self.statuses is None:
            raise AttributeError("status: this controller records no status")
        return np.array([self.statuses[int(c)] for c in np.rint(self.records["status"][:, 0])])

    @property
    def margins(self) -> np.ndarray:
        """Predicted constraint margins ``G dU - b`` per step (``(steps, rows)``)."""
        if "margins" not in self.records:
            raise AttributeError("margins: this controller records no margins")
        return self.records["margins"]

    def active(self, tol: float = 1e-7) -> np.ndarray:
        """Boolean ``(steps, rows)``: row active (margin <= tol) at each step."""
        return self.margins <= tol

    def active_sets(self, tol: float = 1e-7) -> list[tuple[int, ...]]:
        """Active row indices per step."""
        return [tuple(np.flatnonzero(r).tolist()) for r in self.active(tol)]

    @property
    def iae(self) -> np.ndarray:
        """Integral (sum) of absolute error per output, ``sum_k |ysp(k) - y(k)|``."""
        return np.sum(np.abs(self.ysp - self.y), axis=0)

    @property
    def ise(self) -> np.ndarray:
        """``sum_k (ysp(k) - y(k))^2`` per output."""
        return np.sum((self.ysp - self.y) ** 2, axis=0)

    @property
    def max_abs_y(self) -> np.ndarray:
        """``max_k |y(k) - ysp(k)|`` per output."""
        return np.max(np.abs(self.y - self.ysp), axis=0)

    @property
    def integral_error(self) -> np.ndarray:
        """``sum_k (y(k) - ysp(k))`` per output (the quantity of eq. 5.11)."""
        return np.sum(self.y - self.ysp, axis=0)

    @property
    def ym(self) -> np.ndarray:
        """Model output ``y - residual`` (controllers that record the residual)."""
        return self.y[:, 0] - self.records["residual"][:, 0]

    @property
    def assumption2_failures(self) -> np.ndarray:
        """Samples at which the USL's Assumption 2 failed (alpha fell back to 0)."""
        return np.flatnonzero(np.isin(self.status, self.statuses[2:]))
