"""The closed-loop simulator: any controller against a (mismatched) true plant.

One sample ``k`` (thesis eqs. 4.3, 4.6; sec. 5.3 for the measured disturbance)::

    y(k)      = C_p x_p(k) + w(k)
    X(k)      = estimate from y(k) and the model       (observer, below)
    du(k)     = controller.move(X(k), u(k-1), Y_sp(k), dD(k), innovation, memory).du
    u(k)      = u(k-1) + du(k)
    x_p(k+1)  = A_p x_p(k) + B_p v(k) + B_d v_d(k)       (v = du or u: true_plant)
    X(k+1|k)  = Phi X(k) + theta du(k) + Gamma dd(k)

The true plant is :func:`workbench.loop.plant.true_plant` (the controller's own
dual model by default, or a realised :class:`~workbench.model.plants.Plant`) with
the :class:`~workbench.loop.plant.Mismatch` ``(Delta k, Delta d)``.  Observers:
``"dmc"`` (open-loop model ``X_m`` plus the output bias on every prediction --
the gain ``L = [1 .. 1]`` per output, because ``Phi 1 = 1`` for every incremental
dual model -- the model's dead time handled by a buffer of past model outputs),
``"none"`` (open-loop model, no feedback) or a gain matrix ``L`` (filter form
``X = X^- + L (y - H X^-)``; with a dead-time shift ``d > 0`` it acts on the
states of :func:`workbench.model.deadtime.undelayed`, for an
:class:`~workbench.design.mpc.UnconstrainedMPC`).  The innovation handed
to the controller is ``y(k) - y_hat(k)`` (the DMC residual for ``"dmc"``).

``method="compiled"`` builds the sample as one CasADi function of
``z = [x_p; X(k|k-1) or X_m(k); u(k-1); dead-time buffer; memory]`` from
``controller.move(..., lib=casadi)`` (SX, or MX when the controller calls a solver
object) and runs it with ``mapaccum``; ``method="python"`` runs the same equations
in numpy, one controller call per step (the cvxpy cross-check, and a reference).
"""

from __future__ import annotations

import time
import weakref

import casadi as ca
import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.base.quiet import c_stdout_silenced
from workbench.base.signals import sequence
from workbench.design.controller import mtimes
from workbench.design.mpc import UnconstrainedMPC, undelayed_design
from workbench.loop.plant import Mismatch, TruePlant, true_plant
from workbench.simulation.results import SimulationResult

__all__ = ["NOMINAL", "SimulationResult", "simulate"]

NOMINAL = Mismatch()
"""No mismatch: ``Mismatch(gain=0.0, delay=0)``, the default of :func:`simulate`."""

_COMPILED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Compiled loops per controller object, keyed by the loop's structure and data."""


class _Layout:
    """Slices of ``z`` and of one row of ``ext`` (module docstring)."""

    def __init__(self, ctl, model, plant: TruePlant, per_step: bool) -> None:
        nd = 0 if model.Gamma is None else model.Gamma.shape[1]
        self.nd, self.d = nd, list(model.d)
        self.nP, self.nD = sum(ctl.P), nd * max(ctl.P)
        self.z, self.size = _slices([("xp", plant.n), ("X", model.nx), ("up", model.nu),
                                     ("buf", int(sum(model.d))), ("mem", int(ctl.memory_size))])
        self.ext, self.width = _slices([("Ysp", self.nP), ("w", model.ny), ("dD", self.nD),
                                        ("dd", nd), ("d", nd), ("dk", int(per_step))])
        self.per_step = per_step


def _slices(sizes):
    out, o = {}, 0
    for name, s in sizes:
        out[name] = slice(o, o + s)
        o += s
    return out, o


def _observer(model, observer):
    """``(mode, L)``: mode ``"dmc" | "none" | "gain"``."""
    if isinstance(observer, str):
        if observer not in ("dmc", "none"):
            raise WorkbenchError(
                f"observer: expected 'dmc', 'none' or a gain matrix, got {observer!r}")
        ones = np.zeros((model.nx, model.ny))
        for j, blk in enumerate(model.blocks):
            ones[blk, j] = 1.0
        return observer, ones
    L = np.asarray(observer, dtype=float)
    if L.size != model.nx * model.ny or not np.all(np.isfinite(L)):
        raise WorkbenchError(f"observer: expected a finite {model.nx} x {model.ny} gain matrix, "
                             f"got {L.size} values")
    return "gain", L.reshape(model.nx, model.ny)


def _estimate(model, mode, L, lay, z, y, lib):
    """``(X(k), base, buffers_next, innovation)``; the next prior is
    ``Phi base + theta du(k)``.  numpy and CasADi operands alike."""
    if lib is np:
        mt = np.dot

        def cat(parts):
            return np.array([float(v) for v in parts])
    else:
        def mt(A, x):
            return ca.mtimes(ca.DM(A), x)

        def cat(parts):
            return ca.vertcat(*parts)
    prior = z[lay.z["X"]]                      # X(k|k-1), or the open-loop model X_m(k)
    if mode == "gain":
        e = y - mt(model.H, prior)
        X = prior + mt(L, e)
        return X, X, z[lay.z["buf"]], e
    ym = mt(model.H, prior)                    # model output at k
    buf = z[lay.z["buf"]]
    yhat, new, o = [], [], 0
    for i, di in enumerate(lay.d):
        if di == 0:
            yhat.append(ym[i])
            continue
        b = buf[o:o + di]
        yhat.append(b[di - 1])               # H_i X_m(k - d_i)
        new += [ym[i]] + [b[j] for j in range(di - 1)]
        o += di
    e = y - cat(yhat)
    X = prior if mode == "none" else prior + mt(L, e)
    return X, prior, cat(new) if new else buf, e


def _sample(ctl, model, mode, L, truth: TruePlant, lay: _Layout, z, row, lib):
    """One sample: ``(z_next, out)`` with
    ``out = [X(k); y(k); u(k); du(k); extra]``."""
    def mt(A, x):
        return mtimes(lib, A, x)

    e_ = lay.ext
    Ysp, w, dD, dd, d = (row[e_[k]] for k in ("Ysp", "w", "dD", "dd", "d"))
    xp, up, mem = z[lay.z["xp"]], z[lay.z["up"]], z[lay.z["mem"]]
    y = mt(truth.C, xp) + w
    X, base, buf, innov = _estimate(model, mode, L, lay, z, y, lib)
    mv = ctl.move(X, up, Ysp, dD=dD, innovation=innov,
                  memory=mem if ctl.memory_size else None, lib=lib)
    du = mv.du
    u = up + du
    v = du if truth.input == "du" else u
    if lay.per_step:
        v = (1.0 + row[e_["dk"]][0]) * v
    xp_next = mt(truth.A, xp) + mt(truth.B, v)
    Xn = mt(model.Phi, base) + mt(model.theta, du)
    if lay.nd:
        xp_next = xp_next + mt(truth.Bd, dd if truth.disturbance_input == "du" else d)
        Xn = Xn + mt(model.Gamma, dd)
    parts_z = [xp_next, Xn, u, buf] + ([mv.memory] if ctl.memory_size else [])
    parts_o = [X, y, u, du] + ([mv.extra] if mv.extra is not None else [])
    if lib is np:
        z_next = np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts_z])
        out = np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts_o])
    else:
        z_next, out = ca.vertcat(*parts_z), ca.vertcat(*parts_o)
    return z_next, out


def _compiled(ctl, model, mode, L, truth, lay, steps):
    """``mapaccum`` of the sample over ``steps`` (cached per controller object)."""
    cache = _COMPILED.setdefault(ctl, {})
    key = (steps, mode, L.tobytes(), truth.A.tobytes(), truth.B.tobytes(), truth.C.tobytes(),
           truth.Bd.tobytes(), truth.input, truth.disturbance_input, lay.per_step, lay.width,
           model.Phi.tobytes(), model.nx)
    if key not in cache:
        sym = ca.MX if ctl.symbol is ca.MX else ca.SX
        z, ext = sym.sym("z", lay.size), sym.sym("ext", lay.width)
        zn, out = _sample(ctl, model, mode, L, truth, lay, z, ext, ca)
        step = ca.Function("loop_step", [z, ext], [zn, out], ["z", "ext"], ["z_next", "out"])
        cache[key] = step.mapaccum("loop", steps)
    return cache[key]


def _python(ctl, model, mode, L, truth, lay, z, ext):
    cols, times = [], []
    for row in ext:
        t0 = time.perf_counter()
        z, out = _sample(ctl, model, mode, L, truth, lay, z, row, np)
        times.append(time.perf_counter() - t0)
        cols.append(out)
    return np.array(cols).T, np.array(times)


def _setpoints(P, ysp: np.ndarray, preview: bool) -> np.ndarray:
    """``(steps, sum(P))``: the horizon setpoint vector used at each step."""
    steps = ysp.shape[0]
    cols = []
    for i, Pi in enumerate(P):
        if preview:
            idx = np.minimum(np.arange(steps)[:, None] + np.arange(1, Pi + 1)[None, :], steps - 1)
            cols.append(ysp[idx, i])
        else:
            cols.append(np.repeat(ysp[:, i:i + 1], Pi, axis=1))
    return np.hstack(cols)


def _measured(nd: int, Pd: int, measured, steps: int, preview: bool):
    """``(d, dd, dD)`` per step: values, moves and the horizon move profile."""
    if measured is None:
        z = np.zeros((steps, nd))
        return z, z, np.zeros((steps, nd * Pd))
    if not nd:
        raise WorkbenchError("measured: the model has no measured disturbance (build it with "
                             "workbench.estimation.feedforward.with_disturbances)")
    d = sequence(measured, steps, nd, "measured")
    dd = np.diff(d, axis=0, prepend=np.zeros((1, nd)))
    cols = []
    for i in range(nd):
        if preview:
            idx = np.arange(steps)[:, None] + np.arange(Pd)[None, :]
            prof = np.where(idx < steps, dd[np.minimum(idx, steps - 1), i], 0.0)
        else:
            prof = np.zeros((steps, Pd))
            prof[:, 0] = dd[:, i]
        cols.append(prof)
    return d, dd, np.hstack(cols)


def _initial(lay: _Layout, truth: TruePlant, model, x0, u0) -> np.ndarray:
    z = np.zeros(lay.size)
    nx, nu = model.nx, model.nu
    if x0 is not None:
        X0 = np.asarray(x0, dtype=float).ravel()
        if X0.size != nx or not np.all(np.isfinite(X0)):
            raise WorkbenchError(f"x0: expected {nx} finite states, got {X0.size}")
        if truth.input != "du" or any(model.d) or truth.n != nx:
            raise WorkbenchError("x0: an initial state needs the default plant (the dual "
                                 "model, d = 0, no extra delay): a real plant starts from rest")
        z[lay.z["xp"]] = X0
        z[lay.z["X"]] = X0
    if u0 is not None:
        U0 = np.asarray(u0, dtype=float).ravel()
        if U0.size != nu or not np.all(np.isfinite(U0)):
            raise WorkbenchError(f"u0: expected {nu} finite inputs, got {U0.size}")
        z[lay.z["up"]] = U0
    return z


def simulate(
    controller,
    plant,
    steps: int,
    *,
    setpoint=1.0,
    disturbance=0.0,
    measured=None,
    disturbance_plant=None,
    mismatch: Mismatch = NOMINAL,
    observer="dmc",
    preview: bool = False,
    method: str = "compiled",
    x0=None,
    u0=None,
) -> SimulationResult:
    """Simulate a controller in closed loop against a (mismatched) true plant.

    Parameters
    ----------
    controller : Controller
        Anything with the protocol of :mod:`workbench.design.controller`:
        ``UnconstrainedMPC``, ``FractionalMPC.at(alpha)``, ``TunedAlpha``,
        ``MPCQP`` / ``MPCLP``, ``CvxProblem`` (``method="python"``),
        ``USLController``, ``FeedforwardMPC``.
    plant : Plant or None
        True plant; ``None``: the controller's dual model (no structural mismatch).
        Required positionally (pass ``None`` explicitly for the model itself).
    steps : int
        Number of samples.
    setpoint, disturbance : scalar, list per step or array (steps, ny)
        Setpoint (a step at ``k = 0`` for a scalar) and unmeasured additive output
        disturbance ``w(k)`` (:func:`workbench.base.signals.sequence`).
    measured : scalar, list per step or array (steps, nd), optional
        Measured disturbance ``d(k)`` (a model with ``Gamma``, eq. 5.1); its move
        ``dd(k)`` enters the controller's ``dD`` (``[dd(k), 0, ..]``, or the future
        moves with ``preview=True``) and the model update.
    disturbance_plant : Plant, step coefficients or "model", optional
        True channel ``d -> y`` (:func:`workbench.loop.plant.true_plant`); needed with
        a realised ``plant`` and ``measured``.
    mismatch : Mismatch
        Relative gain error ``Delta k`` (0 nominal; scalar or per step) and extra
        dead time ``Delta d``.
    observer : {"dmc", "none"} or ndarray (nx, ny)
        State-estimate update (module docstring).
    preview : bool
        Known future setpoints (and measured moves) over the horizon.
    method : {"compiled", "python"}
        One CasADi ``mapaccum`` function, or a per-step numpy loop.
    x0, u0 : array_like, optional
        Initial state (default plant, ``d = 0`` only; the estimate starts there too)
        and past input ``u(-1)`` (default zero: at rest).

    Examples
    --------
    A DMC design on ``2 e^-s / (5 s + 1)`` (``Ts = 1``) against the real plant 20 %
    stronger than its model: offset free, the input at ``1 / (2 * 1.2)``:

    >>> import numpy as np, workbench as wb
    >>> plant = wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0)
    >>> model = wb.DualModel.from_plant(plant, n=6, slow="exact")
    >>> ctrl = wb.unconstrained(model, P=8, M=1)
    >>> res = wb.simulate(ctrl, plant, 60, mismatch=wb.Mismatch(gain=0.2))
    >>> round(float(res.y[-1, 0]), 4), round(float(res.u[-1, 0]), 4)
    (1.0, 0.4167)
    >>> res.plant                                    # doctest: +ELLIPSIS
    'ContinuousTF(num=array([0.4]), den=array([1. , 0.2]), ...), gain x1.2'

    The exact gain margin of the loop (ch. 6) against simulation on either side of it:

    >>> round(wb.gain_margins(ctrl).gain_margin_up, 4)
    3.2266
    >>> for dk in (3.0, 3.5):
    ...     res = wb.simulate(ctrl, plant, 150, mismatch=wb.Mismatch(gain=dk))
    ...     err = float(np.abs(res.y[100:, 0] - 1.0).max())
    ...     print(dk, "settles" if err < 0.1 else "grows", f"{err:.2g}")
    3.0 settles 0.029
    3.5 grows 4.7e+02
    """
    if not all(hasattr(controller, a) for a in ("move", "model", "P", "memory_size",
                                                 "records", "symbol")):
        raise WorkbenchError(f"controller: expected a controller with move(X, u_prev, Ysp, "
                             f"...) (workbench.design.controller), got "
                             f"{type(controller).__name__}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise WorkbenchError(f"steps: expected a positive integer, got {steps!r}")
    if method not in ("compiled", "python"):
        raise WorkbenchError(f"method: expected 'compiled' or 'python', got {method!r}")
    if method == "compiled" and controller.symbol is None:
        raise WorkbenchError(f"method: {type(controller).__name__} runs per step only "
                             f"(method='python')")
    if not isinstance(mismatch, Mismatch):
        raise WorkbenchError(f"mismatch: expected a Mismatch(gain, delay), got {mismatch!r}")
    steps = int(steps)
    ctl = controller
    model = ctl.model
    nd = 0 if model.Gamma is None else model.Gamma.shape[1]
    ysp = sequence(setpoint, steps, model.ny, "setpoint")
    w = sequence(disturbance, steps, model.ny, "disturbance")
    d, dd, dD = _measured(nd, max(ctl.P), measured, steps, bool(preview))
    if measured is not None and plant is not None and disturbance_plant is None:
        raise WorkbenchError("disturbance_plant: the model has measured disturbances; give the "
                             "true channel d -> y as a plant (or 'model')")
    truth = true_plant(model, plant, mismatch, disturbance_plant, steps=steps)
    mode, L = _observer(model, observer) if isinstance(observer, str) or not any(model.d) \
        else (None, None)
    if mode is None:                     # a gain on the shift states of undelayed(model)
        if not isinstance(ctl, UnconstrainedMPC):
            raise WorkbenchError("observer: a gain matrix with a dead-time shift (d > 0) needs "
                                 "an UnconstrainedMPC (its undelayed design)")
        n0 = model.nx + sum(model.d)
        if np.size(observer) != n0 * model.ny:
            raise WorkbenchError(
                f"observer: with the dead-time shift d = {list(model.d)} a gain matrix acts on "
                f"the {n0} states of deadtime.undelayed(model) (the estimation.observers gains "
                f"are sized so); got {np.size(observer)} gains")
        ctl = undelayed_design(ctl)
        model = ctl.model
        mode, L = _observer(model, observer)
    gains = mismatch.gains(steps)
    lay = _Layout(ctl, model, truth, mismatch.per_step)
    z = _initial(lay, truth, model, x0, u0)
    Ysp = _setpoints(ctl.P, ysp, bool(preview))
    # a per-step gain scales u(k) when it reaches the plant, Delta d samples later
    arrive = gains[np.minimum(np.arange(steps) + mismatch.delay, steps - 1)]
    ext = np.hstack([Ysp, w, dD, dd, d] + ([arrive[:, None]] if mismatch.per_step else []))
    timing, out = "per-step", None
    if method == "compiled":
        loop = _compiled(ctl, model, mode, L, truth, lay, steps)
        t0 = time.perf_counter()
        try:
            with c_stdout_silenced():   # qpOASES prints its banner per solver memory
                _, res = loop(z, ext.T)
        except RuntimeError as exc:
            # a conic plugin threw inside the graph: rerun per step, where each throw is a
            # "failed" status of that step (never a traceback), and say so
            timing = f"per-step (the compiled loop raised: {str(exc).splitlines()[-1][-100:]})"
        else:
            out = np.array(res, dtype=float)
            times = np.full(steps, (time.perf_counter() - t0) / steps)
            timing = "amortized"
    if out is None:
        out, times = _python(ctl, model, mode, L, truth, lay, z, ext)
    return _unpack(ctl, model, out, ysp, w, d, dd, gains, times, timing, method, truth)


def _unpack(ctl, model, out, ysp, w, d, dd, gains, times, timing, method, truth):
    i, parts = 0, []
    for width in (model.nx, model.ny, model.nu, model.nu):
        parts.append(out[i:i + width].T)
        i += width
    X, y, u, du = parts
    records = {}
    for name, width in ctl.records:
        records[name] = out[i:i + width].T
        i += width
    steps = y.shape[0]
    Ts = model.Ts if model.Ts else 1.0
    return SimulationResult(
        t=np.arange(steps) * Ts, y=y, u=u, du=du, ysp=ysp, w=w, X=X, records=records,
        statuses=getattr(ctl, "statuses", None), row_labels=list(getattr(ctl, "row_labels", [])),
        d=d, dd=dd, gain=gains, solve_time_s=np.asarray(times, dtype=float), timing=timing,
        method=method, plant=truth.description,
        scalars=frozenset(n for n, width in ctl.records if width == 1)
        - frozenset(getattr(ctl, "vector_records", ())))
