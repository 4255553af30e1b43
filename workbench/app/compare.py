"""``workbench compare PLANT.toml``: MPC-QP against MPC-LP on a user's plant (thesis ch. 7).

From one validated PLANT.toml (schema: :mod:`workbench.app.review`; the optional
``[qp]`` and ``[lp]`` tables choose the solver plugins and the LP's 1-norm
weights ``psi``) this module builds ONE :class:`~workbench.problems.MPCSpec`
(horizons and weights of ``[controller]``, hard bounds of ``[constraints]``)
and, on the same dual model (eq. 2.13), both the MPC-QP of eq. 7.2
(:class:`~workbench.problems.MPCQP`) and the MPC-LP of sec. 7.4
(:class:`~workbench.problems.MPCLP`).  Each is run in closed loop
(:func:`workbench.simulation.simulate`) against the true plant of ``[plant]``
with the ``[mismatch]``, the ``[observer]`` and the ``[simulation]`` signals:

* the trajectories come from the compiled CasADi loop (``method="compiled"``);
* the per-step solve times come from a second run of the same equations as a
  Python loop (``method="python"``) through the *same* CasADi solver object,
  timed with ``time.perf_counter`` around the conic solver call of each step
  (``solve_time_s``; the whole ``solve_p`` call, with its residual-based status
  check, is ``solve_time.solve_p_s``); the two runs' trajectories are compared
  and the difference is reported.

Definitions (also written into the JSON under ``definitions``):

``iae``
    ``sum_k sum_i |y_i(k) - ysp_i(k)| * Ts`` over the simulated steps
    ``k = 0 .. steps-1`` and the outputs, with ``y`` the true plant output
    (disturbance included); ``iae_per_output`` keeps the outputs apart.
``max_violation``
    The worst excess over the ``[constraints]`` bounds, over every step, of
    the *applied* move ``du(k)`` and input ``u(k)`` (against the bounds of the
    first horizon step, the ones the applied move was constrained by) and of
    the *true plant* output ``y(k)`` (against the bound of the first
    prediction ``y(k|k-1)``); ``0`` when every bound holds.  The predicted
    margins ``G dU - b`` of eq. 7.2 are reported separately (active sets).

The ``summary`` holds the stability verdicts: for the QP, the exact spectral
radius of the unconstrained loop and the active-set analysis of sec. 7.3
(:func:`workbench.analysis.constrained.constrained_analysis`, the same function
``workbench review`` uses for ``analyses.constrained``); for the LP, the selection analysis of
:func:`workbench.analysis.lp.selections` (:func:`workbench.analysis.lp.lp_analysis`); and which
controller tracked better (lower ``iae``).  Those verdicts are of the controller on
its model; ``summary.whole_loop`` is the loop both controllers actually run (true plant
+ observer + MPC under ``[mismatch]``, :func:`workbench.app.review.verdicts.whole_loop`).
When it is internally unstable, every ``verdict`` of the summary is ``"unstable"``
(the model-loop one is kept as ``model_verdict``, the reason as ``verdict_reason``):
no summary calls a loop stable that is not.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from workbench.analysis import constrained as cs
from workbench.analysis import lp as lpa
from workbench.analysis import performance as perf
from workbench.analysis import regions as rg
from workbench.app.build import (
    build_controller,
    build_model,
    build_mpc_spec,
    build_problems,
    certificate_setpoint,
    fit_slow,
    observer_for_simulation,
    spec_error,
)
from workbench.app.review.checks import check_constrained_graph
from workbench.app.review.guard import size_guard, skips
from workbench.app.review.verdicts import step_noise, whole_loop
from workbench.app.spec import Spec, as_spec, load_spec
from workbench.base import tol
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import as_dict
from workbench.design.mpc import RANK_RULE, UnconstrainedMPC
from workbench.estimation.observers import observer_report
from workbench.loop.plant import Mismatch
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles
from workbench.problems import ParametricProblem
from workbench.simulation import SimulationResult, simulate

__all__ = [
    "COMPARE_STAGES",
    "DEFINITIONS",
    "compare",
    "compare_file",
    "region_graph",
    "failed_steps",
    "strip_private",
]






DEFINITIONS = {
    "iae": "sum over steps k = 0..steps-1 and outputs i of |y_i(k) - ysp_i(k)| * Ts, y the "
           "true plant output (disturbance included)",
    "max_violation": "excess, in its signal's units, of the worst of the applied du(k), u(k) "
                     "over the bounds of the first horizon step and of the true plant y(k) "
                     "over the bound of the first prediction y(k|k-1), worst = largest excess "
                     "relative to the bound's magnitude (violation.relative); 0 when every "
                     f"bound holds (relative excess <= {tol.VIOLATION_RTOL:g} counts as rounding)",
    "active": "row of eq. 7.2 with predicted margin G dU - b <= "
              f"{tol.ACTIVE_RTOL:g} times the row's channel scale at a step whose "
              "status is optimal or softened",
    "solve_time_s": "per step: time.perf_counter() around the CasADi conic solver call of "
                    "each step, in a per-step Python loop (method='python') through the same "
                    "solver object; solve_time.solve_p_s adds the Python work of solve_p "
                    "(bounds, residual status check, objective) and compiled_per_step_s is the "
                    "compiled loop's wall time / steps",
    "trajectories": "compiled CasADi mapaccum loop (method='compiled')",
    "better": "the controller with the lower iae (relative difference below 1e-6: 'tie')",
    **perf.DEFINITIONS,
}


# --------------------------------------------------------------------------- constraint rows
# --------------------------------------------------------------------------- sec. 7.3 analysis
def region_graph(ctrl: UnconstrainedMPC, problem: ParametricProblem,
                 certify_at: Sequence[float] | None = None) -> dict:
    """The critical regions explored as a graph, as ``workbench review`` decides
    ``constrained_stability`` (issue 16 item 2).

    :func:`workbench.analysis.regions.problem_summary` on the hard rows of ``problem`` (the
    review's ``analyses.constrained.graph``: regions, active sets, ``counts`` by verdict,
    ``status`` done / partial with ``lp_budget``, ``space``, ``box``) plus ``check``: the
    review's ``constrained_stability`` check on it (its detail is the review's sentence) and
    ``switched_loop``: that check's statement on the switched loop (per-region Schur
    stability is necessary, not sufficient; with ``certify_at``, the setpoint of the
    review's :func:`~workbench.app.build.certificate_setpoint`, the ``certificate``
    of the switched loop decides it). A skipped exploration keeps its ``reason``.
    """

    g = strip_private(as_dict(rg.problem_summary(ctrl, problem, certify_at=certify_at)))
    if g["status"] != "skipped":
        chk = check_constrained_graph(g)
        g["check"] = chk
        g["switched_loop"] = rg.switched_loop(g.get("certificate"))
    return g


# --------------------------------------------------------------------------- closed loops
def _first_step(arr: np.ndarray, groups: Sequence[int]) -> np.ndarray:
    """Entry of the first horizon step of every channel."""
    starts = np.concatenate([[0], np.cumsum(groups)[:-1]]).astype(int)
    return np.asarray(arr, dtype=float)[starts]


def _bound_scale(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per channel: the largest finite nonzero ``|lo|, |hi|``, else the largest ``|x|``, else 1."""
    b = np.stack([np.where(np.isfinite(lo), np.abs(lo), 0.0),
                  np.where(np.isfinite(hi), np.abs(hi), 0.0)]).max(axis=0)
    with np.errstate(invalid="ignore"):
        xm = np.nanmax(np.where(np.isfinite(x), np.abs(x), 0.0), axis=0) if x.size \
            else np.zeros(b.shape)
    return np.where(b > 0, b, np.where(xm > 0, xm, 1.0))


def _violation(x: np.ndarray, lo: np.ndarray, hi: np.ndarray
               ) -> tuple[float, float, int | None]:
    """Worst excess over ``[lo, hi]`` (per channel): ``(absolute, relative, step)``.

    The worst is the largest excess relative to its channel's bound
    (:func:`_bound_scale`, `workbench.base.tol.VIOLATION_RTOL`); ``absolute`` is that excess in the
    channel's units.
    """
    if not np.all(np.isfinite(x)):
        bad = np.flatnonzero(~np.all(np.isfinite(x), axis=1))
        return math.inf, math.inf, int(bad[0])
    with np.errstate(invalid="ignore"):
        exc = np.maximum(np.maximum(lo[None, :] - x, x - hi[None, :]), 0.0)
    exc = np.where(np.isnan(exc), 0.0, exc)
    if not exc.size:
        return 0.0, 0.0, None
    rel = exc / _bound_scale(x, lo, hi)[None, :]
    k, j = np.unravel_index(int(np.argmax(rel)), rel.shape)
    r = float(rel[k, j])
    return float(exc[k, j]), r, (int(k) if r > 0 else None)


class _SolverTimer:
    """Stand-in for a problem's CasADi solver object that times each call of it.

    ``solve_p`` calls ``self.solver(**kw)`` once per step and then ``.stats()``;
    both go to the wrapped function, and ``times`` collects the wall time of the
    conic solve alone.
    """

    def __init__(self, fn) -> None:
        self.fn = fn
        self.times: list[float] = []

    def __call__(self, *args, **kw):
        t0 = time.perf_counter()
        out = self.fn(*args, **kw)
        self.times.append(time.perf_counter() - t0)
        return out

    def stats(self) -> dict:
        return self.fn.stats()


def _controller(problem: ParametricProblem, res: SimulationResult, timed: SimulationResult,
                siso: bool, Ts: float, solver_times: Sequence[float]) -> dict:
    """Per-controller results: trajectories, times, statuses, iae, violations, active sets."""
    rs = problem.spec

    def flat(a: np.ndarray):
        return a[:, 0] if siso else a

    with np.errstate(all="ignore"):
        err = np.abs(res.y - res.ysp)
        iae_out = np.sum(err, axis=0) * Ts
    iae_out = np.where(np.isfinite(iae_out), iae_out, math.inf)
    viol, rel, where = {}, {}, {}
    for key, x, lo, hi in (
        ("du", res.du, _first_step(rs.du_min, rs.M), _first_step(rs.du_max, rs.M)),
        ("u", res.u, _first_step(rs.u_min, rs.M), _first_step(rs.u_max, rs.M)),
        ("y", res.y, _first_step(rs.y_min, rs.P), _first_step(rs.y_max, rs.P)),
    ):
        viol[key], rel[key], where[key] = _violation(x, lo, hi)
    raw = max(rel.values())
    viol = {k: (v if rel[k] > tol.VIOLATION_RTOL else 0.0) for k, v in viol.items()}
    rel = {k: (v if v > tol.VIOLATION_RTOL else 0.0) for k, v in rel.items()}
    worst_key = max(rel, key=lambda k: rel[k])
    status = [str(s) for s in res.status]
    counts = {s: status.count(s) for s in ("optimal", "softened", "infeasible", "failed")}
    ok = np.isin(res.status, ("optimal", "softened"))
    rscale = getattr(problem, "row_scale", np.ones(res.margins.shape[1]))
    act = (res.margins <= tol.ACTIVE_RTOL * rscale[None, :]) & ok[:, None]
    labels = list(res.row_labels)
    per_step = [[labels[i] for i in np.flatnonzero(r)] for r in act]
    active_counts = {labels[i]: int(n) for i, n in enumerate(act.sum(axis=0)) if n}
    sets = {tuple(np.flatnonzero(r).tolist()) for r in act} - {()}
    times = np.asarray(solver_times, dtype=float)
    if times.size != res.y.shape[0]:  # a stepper that bypassed the solver object
        times = np.asarray(timed.solve_time_s, dtype=float)
    step_times = np.asarray(timed.solve_time_s, dtype=float)
    diff = {
        "u": float(np.max(np.abs(res.u - timed.u))) if res.u.size else 0.0,
        "y": float(np.max(np.abs(res.y - timed.y))) if res.y.size else 0.0,
        "status_equal": bool(np.array_equal(res.status, timed.status)),
    }
    out: dict[str, Any] = {
        "kind": problem.kind,
        "plugin": problem.plugin,
        "plugin_reason": getattr(problem, "plugin_reason", ""),
        "scales": {"u": getattr(problem, "scale_u", None), "y": getattr(problem, "scale_y", None),
                   "sources": getattr(problem, "scale_sources", None)},
        "y": flat(res.y),
        "u": flat(res.u),
        "du": flat(res.du),
        "solve_time_s": times,
        "status": status,
        "iae": float(np.sum(iae_out)),
        "iae_per_output": iae_out,
        "max_violation": float(viol[worst_key]),
        "violation": {
            "du": viol["du"], "u": viol["u"], "y": viol["y"],
            "relative": rel, "max_relative": float(rel[worst_key]),
            "worst": worst_key if rel[worst_key] > 0 else None,
            "step": where[worst_key] if rel[worst_key] > 0 else None,
            "raw": raw, "tol": tol.VIOLATION_RTOL,
            "rule": "relative to the bound's magnitude (VIOLATION_RTOL)",
        },
        "status_counts": counts,
        "solve_time": {
            "mean": float(np.mean(times)), "median": float(np.median(times)),
            "max": float(np.max(times)), "total": float(np.sum(times)),
            "method": "per-step: the CasADi conic solver call alone, in a method='python' "
                      "loop through the same solver object",
            "solve_p_s": step_times,
            "solve_p_mean": float(np.mean(step_times)),
            "compiled_wall_s": float(np.sum(res.solve_time_s)),
            "compiled_per_step_s": float(np.mean(res.solve_time_s)),
        },
        "active": {"tol": tol.ACTIVE_RTOL, "counts": active_counts, "per_step": per_step,
                   "distinct_sets": len(sets),
                   "steps_with_active": int(np.sum(act.any(axis=1)))},
        "python_vs_compiled": diff,
    }
    first = {key: (_first_step(getattr(rs, f"{key}_min"), rs.M),
                   _first_step(getattr(rs, f"{key}_max"), rs.M)) for key in ("du", "u")}
    with np.errstate(all="ignore"):
        measured = perf.measures(res.y, res.ysp, res.u, res.du, Ts, first)
    out["metrics"] = as_dict(measured)
    out["_measures"] = measured
    out["_sets"] = sets
    return out


def _metric_text(key: str, m: dict) -> str:
    """``"ise QP 1.2, LP 3.4: QP"`` for the tracking detail."""
    def v(x):
        if x is None:
            return "none"
        return ("yes" if x else "no") if key == "chattering" else f"{x:.4g}"
    text = f"{key} QP {v(m['qp'])}, LP {v(m['lp'])}"
    if m["better"] in ("qp", "lp"):
        text += f": {m['better'].upper()}"
    elif m["better"] == "tie":
        text += ": tie"
    else:
        text += f" ({m.get('reason')})"
    return text


def _metrics_summary(qp: dict, lp: dict) -> dict:
    """Per measure of :mod:`workbench.analysis.performance`: both values and the better."""
    return {key: as_dict(perf.better(qp["_measures"], lp["_measures"], key))
            for key in perf.METRICS}


def _tracking(qp: dict, lp: dict) -> dict:
    a, b = qp["iae"], lp["iae"]
    if math.isfinite(a) and math.isfinite(b) and abs(a - b) <= 1e-6 * max(abs(a), abs(b), 1e-300):
        better = "tie"
    elif a < b:
        better = "qp"
    else:
        better = "lp"
    detail = f"iae QP {a:.6g}, LP {b:.6g}"
    if better != "tie":
        detail += f": {better.upper()} tracked better"
    notes = []
    for name, c in (("QP", qp), ("LP", lp)):
        bad = c["status_counts"]["infeasible"] + c["status_counts"]["failed"]
        if bad:
            notes.append(f"{name} had {bad} infeasible/failed steps (input held)")
        if c["max_violation"] > 0:
            notes.append(f"{name} violated {c['violation']['worst']} by "
                         f"{c['max_violation']:.4g} ({c['violation']['max_relative']:.3g} "
                         "of the bound)")
    for name, c in (("QP", qp), ("LP", lp)):
        if c.get("metrics", {}).get("chattering", {}).get("flag"):
            notes.append(f"{name} input chatters after the output settled (mean |du| over the "
                         f"last half {c['metrics']['tail_mean_abs_du']:.3g})")
    if notes:
        detail += "; " + "; ".join(notes)
    out = {"better": better, "iae_qp": a, "iae_lp": b, "rule": DEFINITIONS["better"],
           "detail": detail}
    if "metrics" in qp and "metrics" in lp:
        per = _metrics_summary(qp, lp)
        out["per_metric"] = {k: m["better"] for k, m in per.items()}
        out["metrics_detail"] = "; ".join(_metric_text(k, m) for k, m in per.items())
    return out


def _visited(qp: dict, analysis: cs.ConstrainedAnalysis,
             rows: cs.ConstraintRows | None) -> dict | None:
    """The QP loop's own active sets against the enumeration and the realizable sets."""
    if rows is None or analysis.status != "done":
        return None
    en = analysis.enumeration
    real = analysis.realizable
    index = {}
    for k, eqs in enumerate(en.equations):
        index[tuple(eqs)] = k
    visited, unknown, in_real, verdicts = 0, 0, 0, {"stable": 0, "marginal": 0, "unstable": 0}
    deg_regions = real.degenerate_verdicts
    in_deg = 0
    for act in qp["_sets"]:
        if not act:
            continue
        visited += 1
        mapped = rows.from_problem_rows(act)
        eqs = tuple(sorted({r // 2 for r in mapped})) if mapped is not None else None
        if mapped is not None and mapped in deg_regions:
            in_deg += 1              # dependent rows, all tight: a degenerate region's closure
        if mapped is None or eqs not in index or len(eqs) != len(mapped):
            unknown += 1
            continue
        verdicts[en.verdicts[index[eqs]]] += 1
        if mapped in real.sets:
            in_real += 1
    return {
        "distinct_nonempty_sets": visited,
        "in_enumeration": visited - unknown,
        "degenerate": unknown,
        "in_degenerate_region": in_deg,
        "realizable": in_real if real.status == "done" else None,
        "verdicts": verdicts,
        "note": "active sets the QP loop visited (rows with predicted margin <= "
                f"{tol.ACTIVE_RTOL:g}); degenerate: linearly dependent or more than M rows; "
                "in_degenerate_region: of those, the tight rows of a realizable degenerate "
                "region (realizable.degenerate)",
    }


def strip_private(d: Any) -> Any:
    """Drop the private ``_``-prefixed keys (objects kept for cross-checks) from a result."""
    if isinstance(d, dict):
        return {k: strip_private(v) for k, v in d.items() if not str(k).startswith("_")}
    if isinstance(d, list):
        return [strip_private(v) for v in d]
    return d


def _observer_summary(spec: Spec, model: DualModel) -> dict | None:
    """The observer report (eq. 5.20 error poles) when it is defined, else None."""

    if any(model.d) or spec.observer["kind"] == "none":
        return None
    try:
        with np.errstate(all="ignore"):
            return as_dict(observer_report(model, spec.observer["kind"],
                                           **spec.observer["params"]))
    except WorkbenchError:
        return None


def _observer_radius(spec: Spec, model: DualModel) -> float | None:
    """Spectral radius of the observer's estimation error (eq. 5.20), if it is defined."""
    rep = _observer_summary(spec, model)
    rho = rep.get("spectral_radius") if rep else None
    return float(rho) if rho is not None else None


def _dominate_summary(summary: dict, observer_rho: float | None) -> None:
    """An internally unstable whole loop makes the summary verdicts ``"unstable"``.

    The whole loop is built with the QP's unconstrained gain, so it decides the QP's
    verdicts; the LP's (another control law) only when the observer's estimation
    error is itself unstable, which no control law repairs.
    """
    wl = summary["whole_loop"]
    if wl.get("status") != "done" or wl["verdict"] != "unstable":
        return
    reason = (f"the whole loop (true plant + observer + MPC) is internally unstable: rho = "
              f"{wl['spectral_radius']:.4g} ({wl['method']})")
    parts = [summary["qp"]["unconstrained"], summary["qp"]["constrained"]]
    if observer_rho is not None and observer_rho > 1.0:
        parts.append(summary["lp"])
        lp_reason = (reason + f"; the observer's estimation error is unstable (rho = "
                     f"{observer_rho:.4g}, eq. 5.20) whatever the control law")
    else:
        summary["lp"]["verdict_note"] = ("the whole loop with the QP's unconstrained gain is "
                                         "unstable; the LP's own whole loop is not analysed")
        lp_reason = reason
    for part in parts:
        part["model_verdict"] = part.get("verdict")
        part["verdict"] = "unstable"
        part["verdict_reason"] = lp_reason if part is summary["lp"] else reason


COMPARE_STAGES = 5
"""Steps :func:`compare` reports to its ``progress``."""


def compare(spec: Spec | dict | str | os.PathLike | None = None, progress: Any = None, *,
            source: str | None = None, **parts: Any) -> dict:
    """MPC-QP vs MPC-LP on the design of ``spec`` (module docstring).

    Parameters
    ----------
    spec : Spec, dict, str or path, optional
        The PLANT.toml: a validated :class:`~workbench.app.spec.Spec`, a document parsed
        into a dict (named ``source`` in messages) or a path; or leave it out and give
        its parts as Python objects, as for :func:`workbench.app.review.review`
        (``plant=``, ``model=``, ``controller=``, ``constraints=``, ...:
        :meth:`~workbench.app.spec.Spec.from_parts`).  It needs ``[constraints]``.
    progress : Progress, optional
        Advanced :data:`COMPARE_STAGES` times.

    Returns
    -------
    dict
        ``qp`` and ``lp`` (each: ``y``, ``u``, ``du``, ``solve_time_s``,
        ``status`` lists per step, ``iae``, ``max_violation`` and extras),
        ``summary`` (stability verdicts and the better tracker), ``t``,
        ``setpoint``, ``disturbance``, ``bounds``, ``settings``, ``definitions``.
        Numpy values are left for :func:`workbench.base.jsonify.to_json`.

    Raises
    ------
    WorkbenchError
        Bad input (the message names the file or argument and the field), or a design
        too large for the constrained loops (the size guard's reason).

    Examples
    --------
    >>> import workbench as wb
    >>> doc = wb.compare(plant=wb.tf([1.0], [1.0, 1.0], Ts=0.3), model={"n": 8},
    ...                  controller={"P": 8, "M": 1, "lam": 0.1},
    ...                  constraints={"du": (-0.5, 0.5)}, simulation={"steps": 30})
    >>> doc["summary"]["tracking"]["better"] in ("qp", "lp", "tie")
    True
    >>> doc["qp"]["status_counts"]["optimal"], doc["summary"]["max_violation"]
    (30, {'qp': 0.0, 'lp': 0.0})
    """
    spec = as_spec(spec, source=source, **parts)

    def tick(note: str) -> None:
        if progress is not None:
            progress.advance(1, note)

    t0 = time.perf_counter()
    fit = fit_slow(spec)
    model = build_model(spec, fit)
    ctrl = build_controller(spec, model)
    guard = size_guard(spec, model, ctrl)       # sizes only, before the work starts
    skipped = skips(guard)
    if "constrained" in skipped:  # the constrained loops are what compare is
        g = skipped["constrained"]
        raise WorkbenchError(f"{spec.source}: workbench compare not run: {g['reason']}; "
                             f"{g['advice']}")
    mspec = build_mpc_spec(spec, ctrl)
    qp_pb, lp_pb = build_problems(spec, model, mspec)
    tick("MPC-QP loop")
    sim = spec.simulation or {"steps": 60, "setpoint": 1.0, "disturbance": 0.0}
    mm = spec.mismatch or {"gain": 0.0, "delay": 0}
    observer = observer_for_simulation(spec, model)
    noise = step_noise(spec.plant.S, model.n[0]) if spec.kind == "step" else None
    noisy = bool(noise and noise.get("noisy"))
    kw = dict(setpoint=sim["setpoint"], disturbance=sim["disturbance"],
              mismatch=Mismatch(mm["gain"], mm["delay"]), observer=observer)
    truth = None if noisy else spec.plant
    Ts = float(model.Ts) if model.Ts else 1.0
    rows = cs.constraint_set(qp_pb)
    results = {}
    first = None
    for name, pb in (("qp", qp_pb), ("lp", lp_pb)):
        try:
            with np.errstate(all="ignore"):
                res = simulate(pb, truth, sim["steps"], method="compiled", **kw)
                timer = _SolverTimer(pb.solver)
                pb.solver = timer
                try:
                    timed = simulate(pb, truth, sim["steps"], method="python", **kw)
                finally:
                    pb.solver = timer.fn
        except WorkbenchError as exc:
            raise spec_error(spec, exc) from exc
        first = res if first is None else first
        results[name] = _controller(pb, res, timed, spec.siso, Ts, timer.times)
        tick("MPC-LP loop" if name == "qp" else "active sets (sec. 7.3)")
    sec73 = cs.constrained_analysis(ctrl, qp_pb, rows=rows, lp_budget=rg.LP_BUDGET)
    analysis = as_dict(sec73)
    analysis["graph"] = region_graph(ctrl, qp_pb,
                                     certify_at=certificate_setpoint(spec, model.ny))
    tick("MPC-LP vertices, whole loop")
    visited = _visited(results["qp"], sec73, rows)
    if visited is not None:
        analysis["visited"] = visited
    lp_sum = as_dict(lpa.lp_analysis(ctrl))
    pr = closed_loop_poles(model, ctrl.K)

    def flat(a: np.ndarray):
        return a[:, 0] if spec.siso else a

    rs = qp_pb.spec
    bounds = {}
    for key, groups in (("du", rs.M), ("u", rs.M), ("y", rs.P)):
        lo, hi = getattr(rs, f"{key}_min"), getattr(rs, f"{key}_max")
        lo1, hi1 = _first_step(lo, groups), _first_step(hi, groups)
        bounds[key] = {"lo": lo1[0] if spec.siso else lo1, "hi": hi1[0] if spec.siso else hi1,
                       "horizon_lo": lo, "horizon_hi": hi}
    summary = {
        "qp": {
            "unconstrained": {"spectral_radius": pr.spectral_radius, "verdict": pr.verdict,
                              "dominant": pr.dominant,
                              "spectral_radius_naive": pr.spectral_radius_naive},
            "constrained": analysis,
        },
        "lp": lp_sum,
        "tracking": _tracking(results["qp"], results["lp"]),
        "metrics": _metrics_summary(results["qp"], results["lp"]),
        "solve_time_mean_s": {"qp": results["qp"]["solve_time"]["mean"],
                              "lp": results["lp"]["solve_time"]["mean"]},
        "max_violation": {"qp": results["qp"]["max_violation"],
                          "lp": results["lp"]["max_violation"]},
        "whole_loop": ({"status": "skipped", "reason": skipped["whole_loop"]["reason"],
                        "advice": skipped["whole_loop"]["advice"]}
                       if "whole_loop" in skipped else
                       whole_loop(spec, ctrl, _observer_summary(spec, model),
                                  model_is_plant=noisy)),
    }
    if noise is not None:
        summary["step_noise"] = noise
    summary["design_rank"] = {"numerical_rank": ctrl.numerical_rank, "columns": int(sum(ctrl.M)),
                              "rank_rtol": ctrl.rank_rtol, "rule": RANK_RULE,
                              "solve": ctrl.solve, "rank_deficient": ctrl.rank_deficient}
    if ctrl.rank_deficient and ctrl.solve == "exact":
        unc = summary["qp"]["unconstrained"]
        unc["model_verdict"], unc["verdict"] = unc["verdict"], None
        unc["verdict_reason"] = ("not meaningful: the unconstrained design is rank deficient "
                                 f"(numerical rank {ctrl.numerical_rank} < {sum(ctrl.M)} at "
                                 f"rtol {ctrl.rank_rtol:.3g}, {RANK_RULE}): give lam > 0 or "
                                 "solve = 'pinv'")
    _dominate_summary(summary, _observer_radius(spec, model))
    tick("done")
    doc = {
        "source": spec.source,
        "t": first.t,
        "setpoint": flat(first.ysp),
        "disturbance": flat(first.w),
        "bounds": bounds,
        "settings": {
            "plant": ("the dual model of [model] (noisy step data are not replayed as "
                      "plant dynamics: summary.step_noise)" if noisy else "true plant of [plant]")
                     + (f" with gain mismatch {mm['gain']:g}" if mm["gain"] else "")
                     + (f", +{mm['delay']} samples dead time" if mm["delay"] else ""),
            "horizon": spec.horizon,
            "mismatch": mm, "observer": spec.observer["kind"], "steps": sim["steps"],
            "Ts": Ts, "P": list(rs.P) if not spec.siso else rs.P[0],
            "M": list(rs.M) if not spec.siso else rs.M[0], "lam": spec.lam,
            "gamma_y": spec.gamma_y, "psi": spec.lp["psi"] if spec.lp else 1.0,
            "qp_plugin": qp_pb.plugin, "lp_plugin": lp_pb.plugin,
            "model_n": model.n[0] if spec.siso else list(model.n),
            "note": "one MPCSpec for both controllers; the QP uses lam / gamma_y / gamma_s, "
                    "the LP psi; [controller].solve only affects the unconstrained gain",
        },
        "definitions": DEFINITIONS,
        "size_guard": guard,
        "qp": results["qp"],
        "lp": results["lp"],
        "summary": summary,
        "runtime_s": time.perf_counter() - t0,
    }
    return strip_private(doc)


def compare_file(path: str | os.PathLike, progress: Any = None) -> dict:
    """:func:`compare` on a PLANT.toml file (``"-"``: standard input), validated by
    :func:`workbench.app.spec.load_spec` as ``workbench review`` does.

    Raises
    ------
    WorkbenchError
        The file is missing or invalid; the message names the file and the field.
    """
    return compare(load_spec(path), progress=progress)


def failed_steps(doc: dict) -> dict[str, list[int]]:
    """Steps whose status is ``"failed"`` (the solver returned no usable point), per controller."""
    return {name: [k for k, s in enumerate(doc[name]["status"]) if s == "failed"]
            for name in ("qp", "lp")}

