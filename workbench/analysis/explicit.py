"""The explicit MPC law on the explored critical regions (thesis sec. 7.3, eqs. 7.2-7.9).

On each critical region found by :func:`workbench.analysis.regions.explore` the optimal
move is the affine KKT law of its active set, ``dU = -F_x X - F_u u(k-1) + F_r Y_sp + f_0``
(:func:`~workbench.analysis.constrained.kkt_law`).  :class:`ExplicitMPC` stores, per
region, its half-spaces ``E a <= f`` in the orthonormal coordinates ``a`` of the normalised
parameter space (``p = [X; u(k-1); Y_sp] = P a``; unit-norm rows), the law, the active set,
the verdict of its closed loop and its Chebyshev radius; :meth:`ExplicitMPC.locate` finds
the region of a parameter point with one matrix-vector product over all regions' rows, and
:meth:`ExplicitMPC.moves` evaluates the law.  ``save`` / ``load`` write and read
``regions.json`` (written atomically).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from workbench.analysis import constrained as cs
from workbench.base.errors import WorkbenchError
from workbench.design.controller import Move
from workbench.design.matrices import first_move_selector
from workbench.design.mpc import UnconstrainedMPC
from workbench.model.dualmodel import DualModel

if TYPE_CHECKING:
    from workbench.analysis.regions import Exploration

__all__ = ["ExplicitMPC", "LOCATE_RTOL", "FORMAT", "STATUSES"]

LOCATE_RTOL = 1e-9
"""A point lies in a region when no unit-norm half-space row is violated by more than
``LOCATE_RTOL * (1 + |a|)`` (normalised parameters); regions overlap only on shared faces,
where the laws agree (the optimal move is continuous)."""

FORMAT = "workbench-regions/1"

STATUSES = ("inside", "outside")
"""Status codes of :meth:`ExplicitMPC.move`: the parameter lies in an explored region, or
in none (then the move is ``0``)."""


def _law_matrix(ctrl: UnconstrainedMPC, cons: cs.ConstraintSet, act) -> tuple:
    st = cs.kkt_stack(ctrl, cons, np.array([act], dtype=int).reshape(1, len(act)))
    D = np.hstack([-st.Fx[0], -st.Fu[0], st.Fr[0]])
    return D, st.f0[0]


@dataclass(frozen=True, eq=False)
class ExplicitMPC:
    """Piecewise-affine explicit law ``dU = D_i p + d_i`` on regions ``E_i a <= f_i``.

    Attributes
    ----------
    E, f : ndarray
        All regions' rows stacked (``(rows, na)``, ``(rows,)``); ``starts[i]`` is region
        ``i``'s first row.
    D, d : ndarray
        Laws, ``(regions, nM, np)`` and ``(regions, nM)``; ``C`` selects the first move.
    basis, units : ndarray
        ``p = basis a`` (the thesis's ``P`` of the parameter space; ``"P"`` in
        ``regions.json``); ``a = Q^T (p / units)`` with ``Q = basis / units``.
    model : DualModel or None
        The model of the design (controller protocol; ``None`` after :meth:`load` without
        ``model=``).

    As a controller (:mod:`workbench.design.controller`, numpy only: ``symbol = None``,
    run it with ``simulate(..., method="python")``), :meth:`move` applies the law of the
    region holding ``p = [X; u(k-1); Y_sp]``; its records are ``status`` (a code into
    :data:`STATUSES`: ``"inside"``, or ``"outside"`` when ``p`` lies in no explored region
    -- then the move is ``0``, the input is held) and ``region`` (the region's index,
    ``-1`` outside).

    Examples
    --------
    The explicit law of a first-order plant with bounded moves, run in closed loop; it
    equals the online QP (:class:`~workbench.problems.qp.MPCQP`) on the same bounds:

    >>> import numpy as np, workbench as wb
    >>> from workbench.analysis import constrained as cs, regions as rg
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], Ts=1.0), n=4, slow="exact")
    >>> qp = wb.MPCQP(model, wb.MPCSpec(P=6, M=1, lam=0.0, du_min=-0.3, du_max=0.3))
    >>> ctrl = wb.unconstrained(model, P=6, M=1, lam=0.0)
    >>> rows = cs.constraint_set(qp)
    >>> emp = wb.ExplicitMPC.from_exploration(ctrl, rows.cons, rg.explore(ctrl, rows.cons))
    >>> emp.n_regions, emp.statuses
    (3, ('inside', 'outside'))
    >>> a = wb.simulate(emp, None, 20, method="python")
    >>> b = wb.simulate(qp, None, 20, method="python")
    >>> bool(np.allclose(a.u, b.u, atol=1e-6)), str(a.status[0]), np.round(a.u[:3, 0], 3)
    (True, 'inside', array([0.3  , 0.6  , 0.795]))
    """

    E: np.ndarray
    f: np.ndarray
    starts: np.ndarray
    D: np.ndarray
    d: np.ndarray
    C: np.ndarray
    basis: np.ndarray
    units: np.ndarray
    actives: list
    verdicts: list
    rho: np.ndarray
    radius: np.ndarray
    meta: dict
    model: DualModel | None = None

    def __post_init__(self):
        # a = Q^T (p / units) as one matrix; rows of E made contiguous for the matvec
        object.__setattr__(self, "_T", np.ascontiguousarray(
            (self.basis / self.units[:, None]).T / self.units[None, :]))
        object.__setattr__(self, "_ET", np.ascontiguousarray(self.E.T))

    # ------------------------------------------------------------------ build
    @classmethod
    def from_exploration(cls, ctrl: UnconstrainedMPC, cons: cs.ConstraintSet,
                         ex: Exploration, labels: bool = True) -> ExplicitMPC:
        """The explicit law of an exploration (its regions, space and box)."""
        Es, fs, starts, Ds, ds = [], [], [], [], []
        Bx, bb = cs.box_rows(ex.P / ex.units[:, None], ex.box)
        n = 0
        for reg in ex.regions:
            act = np.array([reg.active], dtype=int).reshape(1, len(reg.active))
            R, r0, ref, _ = cs.region_rows(ctrl, cons, act, ex.P, ex.keep)
            R, r0, ref = R[0], r0[0], ref[0]
            rn = np.linalg.norm(R, axis=1)
            keep = rn > cs.ROW_RTOL * ref
            E = np.vstack([-R[keep] / rn[keep, None], Bx])
            f = np.r_[r0[keep] / rn[keep], bb]
            starts.append(n)
            n += E.shape[0]
            Es.append(E)
            fs.append(f)
            D, d0 = _law_matrix(ctrl, cons, reg.active)
            Ds.append(D)
            ds.append(d0)
        meta = {"space": ex.space, "setpoint": ex.setpoint, "box": ex.box,
                "status": ex.status, "rtol": ex.rtol, "nx": ctrl.model.nx,
                "nu": ctrl.model.nu, "nP": int(ctrl.A.shape[0]), "M": list(ctrl.M),
                "horizons": [int(v) for v in ctrl.P],
                "labels": list(cons.labels) if labels else []}
        return cls(E=np.vstack(Es), f=np.concatenate(fs), starts=np.array(starts, int),
                   D=np.array(Ds), d=np.array(ds), C=first_move_selector(ctrl.M, ctrl.model.nu),
                   basis=ex.P, units=ex.units, actives=[tuple(r.active) for r in ex.regions],
                   verdicts=[r.verdict for r in ex.regions],
                   rho=np.array([r.rho for r in ex.regions]),
                   radius=np.array([r.radius for r in ex.regions]), meta=meta,
                   model=ctrl.model)

    # ------------------------------------------------------------------ evaluate
    @property
    def n_regions(self) -> int:
        return len(self.actives)

    def params(self, X, u_prev, Ysp) -> np.ndarray:
        """``p = [X; u(k-1); Y_sp]`` (``Ysp``: one value per prediction or per output)."""
        nx, nu, nP = self.meta["nx"], self.meta["nu"], self.meta["nP"]
        X = np.asarray(X, float).ravel()
        up = np.atleast_1d(np.asarray(u_prev, float)).ravel()
        Y = np.atleast_1d(np.asarray(Ysp, float)).ravel()
        if Y.size != nP:
            reps = nP // max(Y.size, 1)
            if Y.size * reps != nP:
                raise WorkbenchError(f"Ysp: expected {nP} values or one per output, got {Y.size}")
            Y = np.repeat(Y, reps)
        if X.size != nx or up.size != nu:
            raise WorkbenchError(f"X, u_prev: expected {nx} and {nu} values, got {X.size}, "
                                 f"{up.size}")
        return np.concatenate([X, up, Y])

    def coordinates(self, p: np.ndarray) -> np.ndarray:
        """``a`` of a parameter point (its projection on the parameter space)."""
        return self._T @ np.asarray(p, float)

    def locate(self, p: np.ndarray) -> int:
        """Index of a region containing ``p`` (:data:`LOCATE_RTOL`), ``-1`` if none."""
        a = self.coordinates(p)
        v = a @ self._ET - self.f
        worst = np.maximum.reduceat(v, self.starts)
        i = int(np.argmin(worst))
        return i if worst[i] <= LOCATE_RTOL * (1.0 + np.abs(a).max(initial=0.0)) else -1

    def moves(self, p: np.ndarray) -> np.ndarray | None:
        """The whole move vector ``dU`` at ``p`` (``None`` outside the explored regions)."""
        i = self.locate(p)
        if i < 0:
            return None
        return self.D[i] @ np.asarray(p, float) + self.d[i]

    def first_move(self, X, u_prev, Ysp) -> np.ndarray | None:
        """First moves ``du(k) = C^T dU`` (eq. 4.3), ``None`` outside the explored regions."""
        dU = self.moves(self.params(X, u_prev, Ysp))
        return None if dU is None else self.C @ dU

    # ------------------------------------------------------------------ controller protocol
    memory_size = 0
    symbol = None                 # numpy only: the region search is not a CasADi graph
    statuses = STATUSES
    records = (("status", 1), ("region", 1))

    @property
    def P(self) -> tuple[int, ...]:
        """Prediction horizon per output (the layout of ``Y_sp``; controller protocol)."""
        h = self.meta.get("horizons")
        return tuple(int(v) for v in h) if h else (int(self.meta["nP"]),)

    def move(self, X, u_prev, Ysp, *, dD=None, innovation=None, memory=None,
             lib=np) -> Move:
        """The explicit law as a controller (:mod:`workbench.design.controller`).

        ``du(k) = C^T (D_i p + d_i)`` in the region ``i`` holding ``p``; outside every
        explored region ``du = 0`` with status ``"outside"`` (``extra = [status code;
        region]``, region ``-1``).  numpy only (``lib=numpy``); no measured disturbance.
        """
        if lib is not np:
            raise WorkbenchError("method: the explicit law runs per step only "
                                 "(method='python')")
        if dD is not None and np.size(dD) and np.any(np.asarray(dD, float) != 0.0):
            raise WorkbenchError("dD: the explicit law has no measured-disturbance "
                                 "parameters")
        p = self.params(X, u_prev, Ysp)
        i = self.locate(p)
        if i < 0:
            return Move(np.zeros(self.C.shape[0]), None,
                        np.array([float(STATUSES.index("outside")), -1.0]))
        return Move(self.C @ (self.D[i] @ p + self.d[i]), None,
                    np.array([float(STATUSES.index("inside")), float(i)]))

    @staticmethod
    def _check_model(model, meta: dict):
        if model is None:
            return None
        if not isinstance(model, DualModel):
            raise WorkbenchError(f"model: expected a DualModel, got {type(model).__name__}")
        if (model.nx, model.nu) != (meta["nx"], meta["nu"]):
            raise WorkbenchError(f"model: the law was explored on nx = {meta['nx']}, "
                                 f"nu = {meta['nu']}; the model has nx = {model.nx}, "
                                 f"nu = {model.nu}")
        return model

    # ------------------------------------------------------------------ files
    def to_json(self) -> dict:
        regions = []
        ends = np.r_[self.starts[1:], self.E.shape[0]]
        for i, (s, e) in enumerate(zip(self.starts, ends, strict=True)):
            regions.append({
                "active": [int(r) for r in self.actives[i]],
                "active_labels": ([f"{self.meta['labels'][r // 2]} "
                                   f"{'high' if r % 2 else 'low'}" for r in self.actives[i]]
                                  if self.meta["labels"] else []),
                "E": self.E[s:e].tolist(), "f": self.f[s:e].tolist(),
                "law": {"D": self.D[i].tolist(), "d": self.d[i].tolist()},
                "verdict": self.verdicts[i], "rho": float(self.rho[i]),
                "radius": float(self.radius[i]),
            })
        return {
            "format": FORMAT,
            "parameters": "p = [X; u(k-1); Y_sp] = P a; region: E a <= f; law: dU = D p + d; "
                          "first move du = C dU",
            "space": {**self.meta, "P": self.basis.tolist(), "units": self.units.tolist(),
                      "C": self.C.tolist()},
            "regions": regions,
        }

    def save(self, directory: str | os.PathLike) -> Path:
        """Write ``DIR/regions.json`` atomically; returns its path."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        path = d / "regions.json"
        fd, tmp = tempfile.mkstemp(dir=d, prefix=".regions.", suffix=".json")
        try:
            with os.fdopen(fd, "w") as fh:
                json.dump(self.to_json(), fh)
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, directory: str | os.PathLike, model: DualModel | None = None) -> ExplicitMPC:
        """Read ``DIR/regions.json`` (or the file itself) written by :meth:`save`.

        ``model`` (the design's :class:`~workbench.model.dualmodel.DualModel`) makes the
        law a controller again (the file stores the law, not the model)."""
        path = Path(directory)
        if path.is_dir():
            path = path / "regions.json"
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise WorkbenchError(f"{path}: cannot read regions.json ({exc})") from exc
        if doc.get("format") != FORMAT:
            raise WorkbenchError(f"{path}: format: expected {FORMAT!r}, got "
                                 f"{doc.get('format')!r}")
        sp = dict(doc["space"])
        P, units, C = (np.array(sp.pop(k), float) for k in ("P", "units", "C"))
        regs = doc["regions"]
        Es = [np.array(r["E"], float).reshape(-1, P.shape[1]) for r in regs]
        starts = np.cumsum([0] + [E.shape[0] for E in Es[:-1]])
        return cls(E=np.vstack(Es), f=np.concatenate([np.array(r["f"], float) for r in regs]),
                   starts=starts.astype(int),
                   D=np.array([r["law"]["D"] for r in regs], float),
                   d=np.array([r["law"]["d"] for r in regs], float), C=C, basis=P, units=units,
                   actives=[tuple(r["active"]) for r in regs],
                   verdicts=[r["verdict"] for r in regs],
                   rho=np.array([r["rho"] for r in regs], float),
                   radius=np.array([r["radius"] for r in regs], float), meta=sp,
                   model=cls._check_model(model, sp))
