"""Constrained closed-loop simulation as one CasADi function (thesis sec. 7.2).

The loop has three parts, all linear except the solver call:

* the **true plant**, a state space ``x_p(k+1) = A_p x_p(k) + B_p v(k)``,
  ``y(k) = C_p x_p(k) + w(k)`` (:class:`TruePlant`, :func:`true_plant`).  By
  default it is the controller's own dual model (``v = du``, the model's known
  dead time ``d`` as output delay, i.e. no mismatch); a
  :class:`~workbench.model.plants.Plant` is realised on the absolute input ``v = u``
  (:func:`workbench.model.realize.realization`: minimal ZOH, exact fractional
  dead time, MIMO stacked).  ``gain`` scales ``B_p`` by ``(1 + Delta k)`` and
  ``delay`` adds ``Delta d`` samples of input delay -- the mismatch of
  :func:`workbench.simulation.loop.simulate`, whose timing this loop follows;
* the **state estimate**, as in :mod:`workbench.simulation.loop`: ``"dmc"`` (open-loop
  model ``X_m`` plus the output bias on every prediction, the model's dead
  time handled by a buffer of past model outputs), ``"none"`` (open-loop
  model) or a gain matrix ``L`` (filter form ``X = X^- + L (y - H X^-)``,
  needs ``d = 0``);
* the **MPC problem** (:class:`~workbench.problems.qp.MPCQP` or
  :class:`~workbench.problems.lp.MPCLP`) solved at ``p = [X(k); u(k-1); Y_sp(k)]``
  (``Y_sp(k)``: the current setpoint repeated over the horizon, or with
  ``preview=True`` the known future setpoints).

One sample::

    y(k)      = C_p x_p(k) + w(k)
    X(k)      = estimate from y(k) and the model
    dU(k)     = argmin of the MPC problem at p(k);   du(k) = C^T dU(k)
    u(k)      = u(k-1) + du(k)
    x_p(k+1)  = A_p x_p(k) + B_p v(k)

:func:`step_function` builds this step (solver call included) as a CasADi
``Function`` of ``z = [x_p; X(k|k-1) or X_m(k); u(k-1); buffers]``;
:func:`compile_loop` unrolls it with ``mapaccum``; :func:`closed_loop` runs that
(``method="compiled"``) or the same equations in a per-step Python loop that
calls a solver object (``method="python"``, e.g. the cvxpy + Clarabel
cross-check).  The Python loop measures each solver call; the compiled loop
reports its wall time divided by the steps (``timing="amortized"``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.base.errors import WorkbenchError
from workbench.base.quiet import c_stdout_silenced
from workbench.base.signals import sequence
from workbench.model.plants import as_plant
from workbench.model.realize import realization
from workbench.problems.common import STATUSES, ParametricProblem

__all__ = [
    "ConstrainedResult",
    "TruePlant",
    "closed_loop",
    "compile_loop",
    "loop_function",
    "loop_signals",
    "python_loop",
    "step_function",
    "true_plant",
]


@dataclass(frozen=True)
class ConstrainedResult:
    """Closed-loop trajectories, one row per sample ``k = 0 .. steps-1``.

    Attributes
    ----------
    t : ndarray (steps,)
    y : ndarray (steps, ny)
        Measured (true plant) output, disturbance included.
    ysp, w : ndarray (steps, ny)
        Current setpoint and unmeasured output disturbance.
    u, du : ndarray (steps, nu)
    X : ndarray (steps, nx)
        State estimate the controller used at ``k``.
    status : ndarray of str (steps,)
        Per-step status (:data:`~workbench.problems.common.STATUSES`).
    margins : ndarray (steps, rows)
        ``G dU - b`` for the hard rows of eq. 7.2 at the estimate (``inf``:
        absent bound): the *predicted* constraint margins.
    row_labels : list of str
    solve_time_s : ndarray (steps,)
        Seconds per step: each solver call (``timing="per-step"``) or the
        compiled loop's wall time / steps (``timing="amortized"``).
    timing : str
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    du: np.ndarray
    ysp: np.ndarray
    X: np.ndarray
    status: np.ndarray
    margins: np.ndarray
    row_labels: list
    w: np.ndarray
    solve_time_s: np.ndarray
    timing: str

    def active(self, tol: float = 1e-7) -> np.ndarray:
        """Boolean ``(steps, rows)``: row active (margin <= tol) at each step."""
        return self.margins <= tol

    def active_sets(self, tol: float = 1e-7) -> list[tuple[int, ...]]:
        """Active row indices per step."""
        return [tuple(np.flatnonzero(r).tolist()) for r in self.active(tol)]

    @property
    def iae(self) -> np.ndarray:
        """``sum_k |ysp(k) - y(k)|`` per output (samples, as :mod:`workbench.simulation.loop`)."""
        return np.sum(np.abs(self.ysp - self.y), axis=0)


@dataclass(frozen=True)
class TruePlant:
    """True plant ``x(k+1) = A x + B v + B_d v_d``, ``y = C x``.

    ``v = du`` and ``v_d = dd`` (the dual model itself) or ``v = u`` and
    ``v_d = d`` (a realised plant); ``B_d`` has ``nd`` columns (measured
    disturbances, possibly none).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    input: str
    description: str
    Bd: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.A.shape[0]


def _input_delay(A, B, C, d: int):
    """Append ``d`` samples of input delay (``nu * d`` past-input states)."""
    if d == 0:
        return A, B, C
    n, nu = B.shape
    N = n + nu * d
    Az, Bz = np.zeros((N, N)), np.zeros((N, nu))
    Az[:n, :n] = A
    Az[:n, N - nu:] = B                      # the plant sees v(k - d)
    Bz[n:n + nu] = np.eye(nu)
    for i in range(1, d):
        Az[n + i * nu:n + (i + 1) * nu, n + (i - 1) * nu:n + i * nu] = np.eye(nu)
    return Az, Bz, np.hstack([C, np.zeros((C.shape[0], nu * d))])


def _output_delay(A, B, C, d):
    """Delay output ``i`` by ``d[i]`` samples (a buffer of past outputs per output)."""
    if not any(d):
        return A, B, C
    n = A.shape[0]
    ny = C.shape[0]
    N = n + sum(d)
    Az, Bz, Cz = np.zeros((N, N)), np.zeros((N, B.shape[1])), np.zeros((ny, N))
    Az[:n, :n], Bz[:n] = A, B
    o = n
    for i, di in enumerate(d):
        if di == 0:
            Cz[i, :n] = C[i]
            continue
        Az[o, :n] = C[i]                     # w_1(k+1) = C_i x(k)
        for m in range(1, di):
            Az[o + m, o + m - 1] = 1.0
        Cz[i, o + di - 1] = 1.0
        o += di
    return Az, Bz, Cz


def true_plant(problem: ParametricProblem, plant=None, gain: float = 0.0,
               delay: int = 0, disturbance_plant=None) -> TruePlant:
    """The true plant of :func:`closed_loop` (module docstring).

    Parameters
    ----------
    problem : MPCQP or MPCLP
    plant : Plant, optional
        Default: the controller's dual model (no structural mismatch).
    gain : float
        Relative gain error ``Delta k`` (``B_p`` times ``1 + gain``).
    delay : int
        Extra dead time ``Delta d`` in samples (on the manipulated inputs).
    disturbance_plant : Plant, optional
        True measured-disturbance channel ``d -> y`` (``ny x nd``), needed with
        a realised ``plant`` when the model has measured disturbances; with the
        default plant the model's own ``Gamma`` acts on ``dd``.
    """
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
        raise WorkbenchError(f"delay: expected a whole number of samples >= 0, got {delay!r}")
    if isinstance(gain, bool) or not isinstance(gain, (int, float, np.integer, np.floating)) \
            or not np.isfinite(gain):
        raise WorkbenchError(f"gain: expected a finite relative gain error, got {gain!r}")
    m = problem.model
    nd = problem.nd
    if plant is None:
        if disturbance_plant is not None:
            raise WorkbenchError("disturbance_plant: only with a realised plant (the default "
                                 "plant uses the model's Gamma)")
        Bfull = m.theta if not nd else np.hstack([m.theta, m.Gamma])
        A, Bfull, C = _output_delay(m.Phi, Bfull, m.H, list(m.d))
        kind, what = "du", "the controller's dual model"
    else:
        plant = as_plant(plant)
        if (plant.ny, plant.nu) != (m.ny, m.nu):
            raise WorkbenchError(
                f"plant: has {plant.ny}x{plant.nu} channels, the model {m.ny}x{m.nu}")
        if not m.Ts:
            raise WorkbenchError("plant: the model has no sampling interval Ts to realise it at")
        A, B, C = realization(plant, m.Ts)
        Bfull = B
        if nd:
            if disturbance_plant is None:
                raise WorkbenchError("disturbance_plant: the model has measured disturbances; "
                                     "give the true channel d -> y as a plant")
            dp = as_plant(disturbance_plant)
            if (dp.ny, dp.nu) != (m.ny, nd):
                raise WorkbenchError(f"disturbance_plant: expected {m.ny}x{nd} channels, "
                                     f"got {dp.ny}x{dp.nu}")
            Ad, Bd, Cd = realization(dp, m.Ts)
            n1, n2 = A.shape[0], Ad.shape[0]
            A = np.block([[A, np.zeros((n1, n2))], [np.zeros((n2, n1)), Ad]])
            Bfull = np.block([[B, np.zeros((n1, nd))], [np.zeros((n2, m.nu)), Bd]])
            C = np.hstack([C, Cd])
        kind, what = "u", repr(plant)
    B, Bd = Bfull[:, :m.nu] * (1.0 + float(gain)), Bfull[:, m.nu:]
    n0 = A.shape[0]
    A, B, C = _input_delay(A, B, C, int(delay))
    Bd = np.vstack([Bd, np.zeros((A.shape[0] - n0, nd))])
    desc = what + (f", gain x{1 + gain:g}" if gain else "") + (f", +{delay} samples" if delay
                                                              else "")
    return TruePlant(A=A, B=B, C=C, input=kind, description=desc, Bd=Bd)


def _observer(problem: ParametricProblem, observer):
    """``(mode, L)``: mode ``"dmc" | "none" | "gain"``."""
    m = problem.model
    if isinstance(observer, str):
        if observer not in ("dmc", "none"):
            raise WorkbenchError(
                f"observer: expected 'dmc', 'none' or a gain matrix, got {observer!r}")
        ones = np.zeros((m.nx, m.ny))
        for j, blk in enumerate(m.blocks):
            ones[blk, j] = 1.0
        return observer, ones
    L = np.asarray(observer, dtype=float)
    if L.size != m.nx * m.ny or not np.all(np.isfinite(L)):
        raise WorkbenchError(f"observer: expected a finite {m.nx} x {m.ny} gain matrix")
    if any(m.d):
        raise WorkbenchError("observer: a gain matrix needs a model without dead-time shift (d=0)")
    return "gain", L.reshape(m.nx, m.ny)


class _Layout:
    """Slices of the loop state ``z = [x_p; X(k|k-1) or X_m(k); u(k-1); buffers]``."""

    def __init__(self, problem: ParametricProblem, plant: TruePlant) -> None:
        m = problem.model
        sizes = [("xp", plant.n), ("X", m.nx), ("up", m.nu), ("buf", int(sum(m.d)))]
        self.slices, o = {}, 0
        for name, s in sizes:
            self.slices[name] = slice(o, o + s)
            o += s
        self.size = o
        self.d = list(m.d)

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]


def _estimate(problem, mode, L, lay, z, y, mtimes, cat):
    """``(X(k), base, buffers_next)``; the next prior is ``Phi base + theta du(k)``.

    Works on numpy and CasADi operands alike (``mtimes``, ``cat``).
    """
    m = problem.model
    prior = z[lay["X"]]                        # X(k|k-1), or the open-loop model X_m(k)
    if mode == "gain":
        X = prior + mtimes(L, y - mtimes(m.H, prior))
        return X, X, z[lay["buf"]]
    ym = mtimes(m.H, prior)                    # model output at k
    buf = z[lay["buf"]]
    yhat, new, o = [], [], 0
    for i, di in enumerate(lay.d):
        if di == 0:
            yhat.append(ym[i])
            continue
        b = buf[o:o + di]
        yhat.append(b[di - 1])               # H_i X_m(k - d_i)
        new += [ym[i]] + [b[j] for j in range(di - 1)]
        o += di
    X = prior if mode == "none" else prior + mtimes(L, y - cat(yhat))
    return X, prior, cat(new) if new else buf


def loop_function(problem: ParametricProblem, law, plant: TruePlant | None = None,
                  observer="dmc", name: str = "loop_step", sym=ca.MX) -> ca.Function:
    """One closed-loop sample with a pluggable control law, as a CasADi ``Function``.

    ``(z, ext) -> (z_next, out)`` with ``ext = [Y_sp(k); w(k); dD(k); dd(k); d(k)]``
    and ``out = [X(k); y(k); u(k); du(k); extra]``.  ``law(p)`` receives the
    symbolic parameter vector ``p = [X(k); u(k-1); Y_sp(k); dD(k)]`` of the
    problem and returns ``(dU, extra)``: the move vector (first moves applied,
    ``du = C^T dU``) and any per-step outputs to record.  The plant, the
    estimate and the model update are the module's (one implementation for the
    QP / LP loop, the USL loop of :mod:`workbench.problems.usl`, ...).

    Parameters
    ----------
    sym : casadi.MX or casadi.SX
        Symbol type (``MX`` when the law calls a solver object).
    """
    plant = true_plant(problem) if plant is None else plant
    mode, L = _observer(problem, observer)
    lay = _Layout(problem, plant)
    nP, ny = problem.nP, problem.ny

    def mt(A, x):
        return ca.mtimes(ca.DM(A), x)

    def cat(parts):
        return ca.vertcat(*parts)

    nD, nd = problem.nD, problem.nd
    z = sym.sym("z", lay.size)
    ext = sym.sym("ext", nP + ny + nD + 2 * nd)
    Ysp, w = ext[:nP], ext[nP:nP + ny]
    o = nP + ny
    dD, ddk, dk = ext[o:o + nD], ext[o + nD:o + nD + nd], ext[o + nD + nd:]
    xp, up = z[lay["xp"]], z[lay["up"]]
    y = mt(plant.C, xp) + w
    X, base, buf = _estimate(problem, mode, L, lay, z, y, mt, cat)
    dU, extra = law(ca.vertcat(X, up, Ysp, dD))
    du = mt(problem.C, dU)
    u = up + du
    m = problem.model
    xp_next = mt(plant.A, xp) + mt(plant.B, du if plant.input == "du" else u)
    Xn = mt(m.Phi, base) + mt(m.theta, du)
    if nd:
        xp_next = xp_next + mt(plant.Bd, ddk if plant.input == "du" else dk)
        Xn = Xn + mt(m.Gamma, ddk)
    z_next = ca.vertcat(xp_next, Xn, u, buf)
    out = ca.vertcat(X, y, u, du, extra)
    return ca.Function(name, [z, ext], [z_next, out], ["z", "ext"], ["z_next", "out"])


def python_loop(problem: ParametricProblem, law, truth: TruePlant, observer, z: np.ndarray,
                ext: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The equations of :func:`loop_function` as a per-step numpy loop.

    ``law(p) -> (dU, extra)`` on numpy arrays; ``ext`` is ``(steps, width)``.
    Returns ``out`` (``(width_out, steps)``, as the compiled loop) and the
    seconds spent in ``law`` per step.
    """
    mode, L = _observer(problem, observer)
    lay = _Layout(problem, truth)
    nP, ny, nD, nd = problem.nP, problem.ny, problem.nD, problem.nd
    m = problem.model

    def cat(parts):
        return np.array([float(v) for v in parts])

    cols, times = [], []
    for row in ext:
        Ysp, w = row[:nP], row[nP:nP + ny]
        o = nP + ny
        dD, ddk, dk = row[o:o + nD], row[o + nD:o + nD + nd], row[o + nD + nd:]
        xp, up = z[lay["xp"]], z[lay["up"]]
        y = truth.C @ xp + w
        X, base, buf = _estimate(problem, mode, L, lay, z, y, np.dot, cat)
        t0 = time.perf_counter()
        dU, extra = law(np.concatenate([X, up, Ysp, dD]))
        times.append(time.perf_counter() - t0)
        du = problem.C @ dU
        u = up + du
        cols.append(np.concatenate([X, y, u, du, np.asarray(extra, dtype=float).ravel()]))
        xp_next = truth.A @ xp + truth.B @ (du if truth.input == "du" else u)
        Xn = m.Phi @ base + m.theta @ du
        if nd:
            xp_next = xp_next + truth.Bd @ (ddk if truth.input == "du" else dk)
            Xn = Xn + m.Gamma @ ddk
        z = np.concatenate([xp_next, Xn, u, np.asarray(buf, dtype=float)])
    return np.array(cols).T, np.array(times)


def step_function(problem: ParametricProblem, plant: TruePlant | None = None,
                  observer="dmc") -> ca.Function:
    """One closed-loop MPC step (:func:`loop_function` with the problem's solver).

    ``out = [X(k); y(k); u(k); du(k); status_code; margins]``.
    """
    def law(p):
        x, code = problem.solve_sym(p)
        dU = x[:problem.nM]
        return dU, ca.vertcat(code, ca.mtimes(ca.DM(problem.G), dU) - problem.b_sym(p))

    return loop_function(problem, law, plant, observer, name="mpc_step")


def loop_signals(problem: ParametricProblem, steps: int, setpoint, disturbance, measured=None,
                 preview: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ysp, w, ext)``: setpoint and disturbance per step, and the ``ext`` rows of
    :func:`loop_function` (horizon setpoints, disturbance, measured-disturbance moves)."""
    ny = problem.ny
    ysp = sequence(setpoint, steps, ny, "setpoint")
    w = sequence(disturbance, steps, ny, "disturbance")
    Ysp = _setpoints(problem, ysp, bool(preview))
    d, dd, dD = _measured(problem, measured, steps, bool(preview))
    return ysp, w, np.hstack([Ysp, w, dD, dd, d])


def compile_loop(problem: ParametricProblem, steps: int, plant: TruePlant | None = None,
                 observer="dmc") -> ca.Function:
    """``mapaccum`` of :func:`step_function` over ``steps`` (cached on the problem)."""
    plant = true_plant(problem) if plant is None else plant
    cache = problem.__dict__.setdefault("_loops", {})
    okey = observer if isinstance(observer, str) else np.asarray(observer, float).tobytes()
    key = (steps, plant.A.tobytes(), plant.B.tobytes(), plant.C.tobytes(), plant.input, okey)
    if key not in cache:
        cache[key] = step_function(problem, plant, observer).mapaccum("mpc_loop", steps)
    return cache[key]


def _setpoints(problem: ParametricProblem, ysp: np.ndarray, preview: bool) -> np.ndarray:
    """``(steps, nP)``: the horizon setpoint vector used at each step."""
    steps = ysp.shape[0]
    cols = []
    for i, Pi in enumerate(problem.spec.P):
        if preview:
            idx = np.minimum(np.arange(steps)[:, None] + np.arange(1, Pi + 1)[None, :], steps - 1)
            cols.append(ysp[idx, i])
        else:
            cols.append(np.repeat(ysp[:, i:i + 1], Pi, axis=1))
    return np.hstack(cols)


def _measured(problem: ParametricProblem, measured, steps: int, preview: bool):
    """``(d, dd, dD)`` per step: values, moves and the problem's move profile."""
    nd, nD = problem.nd, problem.nD
    if measured is None:
        z = np.zeros((steps, nd))
        return z, z, np.zeros((steps, nD))
    if not nd:
        raise WorkbenchError("measured: the model has no measured disturbance (build it with "
                             "workbench.estimation.feedforward.with_disturbances)")
    d = sequence(measured, steps, nd, "measured")
    dd = np.diff(d, axis=0, prepend=np.zeros((1, nd)))
    Pd = max(problem.spec.P)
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


def _unpack(problem, out: np.ndarray, ysp, w, steps: int, times, timing) -> ConstrainedResult:
    nx, ny, nu = problem.nx, problem.ny, problem.nu
    i = 0
    parts = []
    for width in (nx, ny, nu, nu, 1):
        parts.append(out[i:i + width].T)
        i += width
    Xs, y, u, du, code = parts
    Ts = problem.model.Ts if problem.model.Ts else 1.0
    status = np.array([STATUSES[int(c)] for c in np.rint(code[:, 0])])
    return ConstrainedResult(
        t=np.arange(steps) * Ts, y=y, u=u, du=du, ysp=ysp, X=Xs, status=status,
        margins=out[i:].T, row_labels=list(problem.row_labels), w=w,
        solve_time_s=np.asarray(times, dtype=float), timing=timing,
    )


def _initial(problem, plant: TruePlant, lay: _Layout, x0, u0) -> np.ndarray:
    z = np.zeros(lay.size)
    nx, nu = problem.nx, problem.nu
    if x0 is not None:
        X0 = np.asarray(x0, dtype=float).ravel()
        if X0.size != nx or not np.all(np.isfinite(X0)):
            raise WorkbenchError(f"x0: expected {nx} finite states, got {X0.size}")
        if plant.input != "du" or any(problem.model.d):
            raise WorkbenchError("x0: an initial state needs the default plant (the dual "
                                 "model, d = 0): a real plant starts from rest")
        z[lay["xp"]] = X0
        z[lay["X"]] = X0
    if u0 is not None:
        U0 = np.asarray(u0, dtype=float).ravel()
        if U0.size != nu or not np.all(np.isfinite(U0)):
            raise WorkbenchError(f"u0: expected {nu} finite inputs, got {U0.size}")
        z[lay["up"]] = U0
    return z


def closed_loop(
    problem: ParametricProblem,
    steps: int,
    *,
    setpoint=1.0,
    disturbance=0.0,
    measured=None,
    plant=None,
    disturbance_plant=None,
    gain: float = 0.0,
    delay: int = 0,
    observer="dmc",
    preview: bool = False,
    method: str = "compiled",
    x0=None,
    u0=None,
    stepper=None,
) -> ConstrainedResult:
    """Simulate the constrained MPC loop (module docstring).

    Parameters
    ----------
    problem : MPCQP or MPCLP
    steps : int
    setpoint, disturbance : scalar, list per step or array (steps, ny)
        See :func:`workbench.base.signals.sequence`; ``disturbance`` is an
        unmeasured additive output disturbance ``w(k)``.
    measured : scalar, list per step or array (steps, nd), optional
        Measured disturbance ``d(k)`` (needs a model with ``Gamma``, eq. 5.1);
        its move ``dd(k) = d(k) - d(k-1)`` enters the problem's ``dD``
        (``[dd(k), 0, ..]``, or the future moves with ``preview=True``: the
        DMC feedforward of sec. 5.3) and the model update.
    plant : Plant, optional
        True plant (default: the controller's dual model).
    disturbance_plant : Plant, optional
        True channel ``d -> y`` for a realised ``plant`` (:func:`true_plant`).
    gain, delay : float, int
        Mismatch ``Delta k`` and ``Delta d`` (:func:`true_plant`).
    observer : {"dmc", "none"} or ndarray (nx, ny)
    preview : bool
        Use the future setpoints over the horizon (default: the current one).
    method : {"compiled", "python"}
        One CasADi ``mapaccum`` function, or a per-step Python loop.
    x0, u0 : array_like, optional
        Initial state (default plant only; the estimate starts there too) and
        past input ``u(-1)`` (default zero: at rest).
    stepper : object with ``solve_p(p) -> StepSolution``, optional
        Per-step solver for ``method="python"`` (default ``problem`` itself;
        e.g. a :class:`~workbench.problems.crosscheck.CvxProblem`).
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise WorkbenchError(f"steps: expected a positive integer, got {steps!r}")
    if method not in ("compiled", "python"):
        raise WorkbenchError(f"method: expected 'compiled' or 'python', got {method!r}")
    steps = int(steps)
    ysp, w, ext = loop_signals(problem, steps, setpoint, disturbance, measured, preview)
    truth = true_plant(problem, plant, gain, delay, disturbance_plant)
    lay = _Layout(problem, truth)
    z = _initial(problem, truth, lay, x0, u0)
    timing = "per-step"
    if method == "compiled":
        loop = compile_loop(problem, steps, truth, observer)
        t0 = time.perf_counter()
        try:
            with c_stdout_silenced():   # qpOASES prints its banner per solver memory
                _, out = loop(z, ext.T)
        except RuntimeError as exc:
            # a conic plugin threw inside the graph: rerun per step, where each throw is a
            # "failed" status of that step (never a traceback), and say so
            timing = f"per-step (the compiled loop raised: {str(exc).splitlines()[-1][-100:]})"
        else:
            wall = time.perf_counter() - t0
            return _unpack(problem, np.array(out, dtype=float), ysp, w, steps,
                           np.full(steps, wall / steps), "amortized")
    stepper = problem if stepper is None else stepper

    def law(p):
        sol = stepper.solve_p(p)
        return sol.dU, np.concatenate([[STATUSES.index(sol.status)], sol.margins])

    out, times = python_loop(problem, law, truth, observer, z, ext)
    return _unpack(problem, out, ysp, w, steps, times, timing)
