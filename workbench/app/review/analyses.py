"""The analyses of ``workbench review``: model, controller, conditioning, poles, simulation.

Input is a validated :class:`~workbench.app.spec.Spec`; output is the review
dictionary described in :mod:`workbench.app.review` (numpy values and complex numbers
are left for :func:`workbench.base.jsonify.to_json`).  The review itself is
:data:`REGISTRY` at the end of this module: stages of (analysis, check, advice) entries
that :func:`workbench.app.review.registry.evaluate` runs in order; a new check is one
:class:`~workbench.app.review.registry.Entry` there.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from workbench.analysis import constrained as cs
from workbench.analysis import fractional
from workbench.analysis import regions as rg
from workbench.analysis import softening as sf
from workbench.analysis.controllability import controllability_report
from workbench.analysis.extended import design_poles
from workbench.analysis.lp import lp_analysis
from workbench.analysis.margins import CIRCLE_TOL, robustness_report
from workbench.analysis.mimo_margins import mimo_robustness_report
from workbench.analysis.robustness import perturbation_report
from workbench.analysis.steady_state import steady_state_report
from workbench.app import build
from workbench.app import compare as cmp
from workbench.app.build import build_controller, build_model, fit_slow, observer_for_simulation
from workbench.app.review import verdicts as vd
from workbench.app.review.checks import (
    check_constrained_graph,
    constrained_extras,
    constrained_found,
    format_rows,
)
from workbench.app.review.checks import format_number as _g
from workbench.app.review.guard import (
    CONSTRAINED_MAX_WORK,
    PERTURBATION_MAX_DIM,
    ROBUSTNESS_MAX_DIM,
    SIZE_GUARD,
    STEADY_STATE_MAX_DIM,
    WHOLE_LOOP_MAX_DIM,
    size_guard,
    skips,
)
from workbench.app.review.registry import (
    Entry,
    Review,
    Stage,
    advice_tables,
    evaluate,
    skipped_record,
    skipped_record_with_advice,
)
from workbench.app.spec import Spec, lib_call, show
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import as_dict, to_json
from workbench.base.spectra import verdict
from workbench.base.tol import OFFSET_FREE_RTOL, PD_RTOL, VIOLATION_RTOL
from workbench.design import (
    cond,
    cond_lam,
    cond_weighted,
    decompose,
    dynamic_matrix,
    lam_for_cond,
    steady_state_matrix,
    tuning,
    unconstrained,
    variance_explained,
)
from workbench.design import fractional as fx
from workbench.design.mpc import UnconstrainedMPC, input_scales, undelayed_design
from workbench.estimation.feedforward import feedforward_report
from workbench.estimation.observers import observer_gain, observer_report
from workbench.loop.plant import Mismatch
from workbench.model.dualmodel import DualModel, last_row_roots
from workbench.problems import MPCQP
from workbench.problems.usl import USL_STATUSES, usl
from workbench.simulation import simulate

__all__ = [
    "run",
    "ADVICE",
    "COND_LIMIT",
    "GAIN_MARGIN_MIN",
    "DELAY_MARGIN_MIN",
    "NAIVE_TOL",
    "size_guard",
    "SIZE_GUARD",
    "CONSTRAINED_MAX_WORK",
    "PERTURBATION_MAX_DIM",
    "ROBUSTNESS_MAX_DIM",
    "STEADY_STATE_MAX_DIM",
    "WHOLE_LOOP_MAX_DIM",
]

COND_LIMIT = 100.0
"""Condition number above which the conditioning check warns (sec. 4.4)."""

NAIVE_TOL = 1e-6
"""Naive and exact spectral radii differing by more than this raise a warning."""



GAIN_MARGIN_MIN = 0.5
"""Relative gain error (both directions) the loop should tolerate before the check warns."""

DELAY_MARGIN_MIN = 1
"""Extra samples of dead time the loop should tolerate before the check warns."""

CONSTRAINTS_NOTE = (
    "the unconstrained design (eqs. 4.3-4.9) ignores these constraints; the constrained "
    "MPC-QP's active-set stability is under analyses.constrained (sec. 7.3) and "
    "'workbench compare' simulates the constrained MPC-QP and MPC-LP"
)


def _slow_poles(r: np.ndarray, known=None) -> tuple[np.ndarray, np.ndarray]:
    """``A2`` and its roots from the last-row coefficients (``A2 Delta = 1 - r_1 q^-1 - ..``).

    The roots are the model's structural ones (:func:`workbench.model.dualmodel.last_row_roots`:
    the builder's exact slow poles, else repeated roots as cluster means) less the
    ``1`` of ``Delta``."""
    a2_delta = np.concatenate([[1.0], -np.asarray(r, dtype=float)])
    A2, _ = np.polydiv(a2_delta, [1.0, -1.0])
    A2 = np.atleast_1d(A2)
    if A2.size <= 1:
        return A2, np.zeros(0, dtype=complex)
    roots = list(last_row_roots(r, "incremental", known))
    roots.pop(int(np.argmin([abs(z - 1.0) for z in roots])))  # the Delta factor
    return A2, np.array(roots, dtype=complex)


# --------------------------------------------------------------------------- analyses
def conditioning(spec: Spec, model: DualModel, ctrl: UnconstrainedMPC) -> dict:
    """Sec. 4.4: cond(A), the full matrix A_a, variance explained, decomposition, eqs. 4.10-4.11.

    ``cond`` and ``cond_full`` are the thesis's numbers in the units given.  The check
    judges the problem actually solved, made unit-free (issue 19): the rows of ``A``
    weighted by ``Gamma_y^1/2`` (output units enter the solved problem only through
    ``gamma_y``) and each input's columns divided by their RMS 2-norm
    (:func:`workbench.design.mpc.input_scales`; the move weights ``lam_j`` by
    the square of that scale).  ``cond_normalised`` is that matrix's condition number,
    ``effective_cond`` the square root of the condition number of the normalised
    ``A^T Gamma_y A + Lambda + gamma_s A_s^T A_s`` (eq. 4.9), which for one input and
    ``gamma_y = 1`` is eq. 4.10, ``cond_lam_eq410``.  Variance explained and the
    decomposition (sec. 4.4.1) use the same normalised step coefficients;
    ``lam_for_cond_100`` is eq. 4.11 on the normalised matrix, mapped back per input
    (``lam_j = lam_n scale_j^2``; one number for SISO).
    """
    Ps = list(ctrl.P)
    Ms = list(ctrl.M)
    S = model.step(max(Ps))
    A = ctrl.A
    Pmin = min(Ps)
    A_a = dynamic_matrix(S, Ps, Pmin)
    out: dict[str, Any] = {"cond": cond(A), "cond_full": cond(A_a)}
    # the unit-free problem: rows by Gamma_y^1/2, each input's columns by its scale
    gy = np.asarray(ctrl.gamma_y, dtype=float)
    Wy = np.sqrt(gy)[:, None] * A
    col = input_scales(Wy, Ms)
    e = col[np.concatenate([[0], np.cumsum(Ms)[:-1]]).astype(int)]   # one per input
    A_n = Wy / col[None, :]
    po = np.concatenate([[0], np.cumsum(Ps)]).astype(int)
    w_out = np.array([math.sqrt(float(np.mean(gy[po[i]:po[i + 1]]))) for i in range(len(Ps))])
    S_arr = np.asarray(S, dtype=float)
    if S_arr.ndim == 1:
        S_n = S_arr * (w_out[0] / e[0])
    else:
        S_n = S_arr * w_out[None, :, None] / e[None, None, :]
    A_a_n = dynamic_matrix(S_n, Ps, Pmin)
    out["cond_normalised"] = cond(A_n)
    out["input_scale"] = [float(x) for x in e]
    try:
        out["ve"] = variance_explained(A_a_n, dynamic_matrix(S_n, Ps, Ms))
    except WorkbenchError:
        out["ve"] = None
    if Pmin >= 2:
        dec = decompose(S_n, Ps, cond_max=COND_LIMIT, search="bracket")  # O(log P) SVDs
        out["recommended_M"] = dec.M
        out["decomposition"] = dec.rows
        out["decomposition_thresholds"] = {"ve_min": dec.ve_min, "cond_max": dec.cond_max}
    else:
        out["recommended_M"] = 1
        out["decomposition"] = []
    lam_v = np.asarray(ctrl.lam, dtype=float)
    uniform = bool(np.all(lam_v == lam_v[0]))
    out["cond_lam_eq410"] = cond_lam(A, float(lam_v[0])) if uniform else None
    A_s = steady_state_matrix(model, ctrl.M) if ctrl.gamma_s > 0 else None
    out["cond_weighted"] = cond_weighted(A, lam_v, ctrl.gamma_y, ctrl.gamma_s, A_s)
    cw_n = cond_weighted(A / col[None, :], lam_v / col ** 2, gy, ctrl.gamma_s,
                         None if A_s is None else A_s / col[None, :])
    lam_n = lam_for_cond(COND_LIMIT, A=A_n)
    out["lam_for_cond_100"] = (float(lam_n * e[0] ** 2) if model.nu == 1
                               else [float(lam_n * x ** 2) for x in e])
    out["effective_cond"] = math.sqrt(cw_n)
    out["shape"] = list(A.shape)
    out["weighted"] = bool(np.any(lam_v > 0) or np.any(ctrl.gamma_y != 1) or ctrl.gamma_s > 0)
    out["rule"] = ("Gamma_y^1/2 A with each input's columns divided by their RMS norm "
                   "(lam_j by its square): the problem solved, in units-free form")
    return out


def poles(model: DualModel, ctrl: UnconstrainedMPC) -> dict:
    """Exact closed-loop poles of ``Phi - theta K_mpc`` (eq. 4.6) beside the naive eigvals.

    Exact to the digits shown: :func:`workbench.analysis.extended.design_poles` recomputes
    them in extended precision when the double-precision error bound is too large."""
    pr = design_poles(ctrl)
    return {
        "exact": pr.exact,
        "naive": pr.naive,
        "controllable": pr.controllable,
        "uncontrollable": pr.uncontrollable,
        "open_loop": model.open_loop_poles(),
        "dominant": pr.dominant,
        "dominant_naive": pr.dominant_naive,
        "spectral_radius": pr.spectral_radius,
        "spectral_radius_naive": pr.spectral_radius_naive,
        "controllable_dim": pr.controllable_dim,
        "krylov_tol": pr.tol,
        "marginal_tol": pr.marginal_tol,
        "verdict": pr.verdict,
        "verdict_naive": verdict(pr.spectral_radius_naive, pr.marginal_tol),
        "stability": pr.stability.to_dict(),
        "error_bound": pr.error_bound,
        "precision": pr.precision,
    }


def _observer(spec: Spec, model: DualModel) -> dict:
    """Ch. 5: the observer gain of eq. 5.15 with its exact poles (eq. 5.20)."""
    ob = spec.observer
    keys = ("kind", *ob["params"])
    out = as_dict(lib_call(spec.source, "observer", keys, observer_report, model, ob["kind"],
                           **ob["params"]))
    if any(model.d):  # observers.* design on the d shift states of deadtime.undelayed
        out["dead_time_shift"] = list(model.d)
        out["states"] = ("the d = " + str(list(model.d)) + " dead-time shift as shift states "
                         "in front of each block (workbench.model.deadtime.undelayed): the "
                         "gain acts on Ym(k|k) .. Ym(k+d+n|k)")
    if ob.get("ignored"):
        out["ignored"] = ob["ignored"]
        out["note"] = f"ignored for kind = {ob['kind']!r}: {', '.join(ob['ignored'])}"
    return out


def _robustness(spec: Spec, model: DualModel, ctrl: UnconstrainedMPC,
                skip: dict | None = None) -> dict:
    """Ch. 6: perturbation bounds (Thms 6.1, 6.2) and exact gain / delay margins
    (``skip``: the size guard's skipped analyses, :func:`size_guard`).

    SISO: :func:`~workbench.analysis.margins.robustness_report`; MIMO: per input channel,
    simultaneous and common-delay margins
    (:func:`~workbench.analysis.mimo_margins.mimo_robustness_report`).  A dead-time shift
    ``d > 0`` is analysed as shift states (:mod:`workbench.model.deadtime`).
    """
    if model.steady_state:
        return {"status": "skipped",
                "reason": "the ch. 6 margins are computed on models without the steady-state "
                          "state of eq. 2.14 (whose pole at 1 no observer moves)"}
    L = observer_gain(model, spec.observer["kind"], **spec.observer["params"])
    if not spec.siso:
        if spec.kind == "step":
            return {"status": "skipped", "observer": spec.observer["kind"],
                    "reason": "exact margins need the plant's transfer functions"}
        with np.errstate(all="ignore"):
            out = lib_call(spec.source, "observer", ("kind",), mimo_robustness_report, ctrl,
                           spec.plant, L)
        out["observer"] = spec.observer["kind"]
        return out
    with np.errstate(all="ignore"):
        if spec.kind == "step":
            out = {"margins": "not-available",
                   "note": "exact margins need the plant's transfer function; step data give "
                           "the perturbation bounds only"}
        else:
            out = lib_call(spec.source, "observer", ("kind",), robustness_report, ctrl,
                           spec.plant, L)
        g = (skip or {}).get("perturbation_bounds")
        out["perturbation"] = {"status": "skipped", "reason": g["reason"],
                               "advice": g["advice"]} if g else \
            lib_call(spec.source, "observer", ("kind",), perturbation_report,
                     undelayed_design(ctrl), L)
    out["observer"] = spec.observer["kind"]
    return out


def _simulation(spec: Spec, ctrl: UnconstrainedMPC, on_model: bool = False
                ) -> tuple[dict, Any]:
    """The unconstrained loop against ``[plant]`` (``on_model``: against the dual model
    itself, for noisy step data that must not be replayed as plant dynamics)."""
    sim = spec.simulation or {"steps": 60, "setpoint": 1.0, "disturbance": 0.0}
    mm = spec.mismatch or {"gain": 0.0, "delay": 0}
    with np.errstate(all="ignore"):
        res = lib_call(
            spec.source, "simulation", ("steps", "setpoint", "disturbance"), simulate,
            ctrl, None if on_model else spec.plant, sim["steps"],
            setpoint=sim["setpoint"],
            disturbance=sim["disturbance"], mismatch=Mismatch(mm["gain"], mm["delay"]),
            observer=observer_for_simulation(spec, ctrl.model), method="python",
        )
        err = res.ysp - res.y
    def f(a):
        return a[:, 0] if spec.siso else a

    def v(a):
        return a[0] if spec.siso else a

    out = {
        "steps": sim["steps"],
        "source": "[simulation]" if spec.simulation else "default run (steps = 60, "
                                                         "setpoint = 1) for [mismatch]",
        "plant": ("the dual model of [model] (its fitted slow tail): the step data are noisy "
                  "(analyses.step_noise), a replay would feed the noise back as dynamics"
                  if on_model else "exact plant of [plant]"),
        "observer": spec.observer["kind"],
        "mismatch": {"gain": mm["gain"], "delay": mm["delay"]},
        "t": res.t,
        "y": f(res.y),
        "u": f(res.u),
        "du": f(res.du),
        "setpoint": f(res.ysp),
        "disturbance": f(res.w),
        "iae": v(res.iae),
        "final_error": v(err[-1]),
    }
    return out, res




def _constraint_violation(bounds: dict, x: np.ndarray) -> tuple[float, float] | None:
    """``(absolute, relative)`` worst violation of the ``pair`` bounds by ``x``; relative to
    each channel's largest finite ``|bound|``."""
    if bounds["form"] != "pair":
        return None
    lo = np.asarray(bounds["lo"], dtype=float)
    hi = np.asarray(bounds["hi"], dtype=float)
    if not np.all(np.isfinite(x)):
        return float("inf"), float("inf")
    with np.errstate(all="ignore"):
        viol = np.maximum(np.maximum(lo - x, x - hi), 0.0)
        scale = np.maximum(np.where(np.isfinite(lo), np.abs(lo), 0.0),
                           np.where(np.isfinite(hi), np.abs(hi), 0.0))
        scale = np.where(scale > 0, scale, 1.0)
        rel = viol / scale
    if not viol.size:
        return 0.0, 0.0
    return float(np.max(viol)), float(np.max(rel))


# --------------------------------------------------------------------------- checks
def _check_stability(p: dict) -> dict:
    status = {"stable": "pass", "marginal": "warn", "unstable": "fail"}[p["verdict"]]
    detail = (f"rho = {_g(p['spectral_radius'])} (exact), {_g(p['spectral_radius_naive'])} "
              f"(naive eigvals); dominant pole {_g(p['dominant'])}; verdict {p['verdict']}")
    if "stability" in p and p["verdict"] != "stable":
        detail += f" ({p['stability']['reason']})"
    if p.get("error_bound"):
        detail += f"; exact values to +-{_g(p['error_bound'])} ({p['precision']})"
    if p["verdict"] == "unstable":
        detail += " (the nominal loop Phi - theta K_mpc is unstable)"
    return {"id": "nominal_stability", "status": status, "detail": detail}


def _check_conditioning(c: dict) -> dict:
    eff = c["effective_cond"]
    ok = eff is not None and eff <= COND_LIMIT
    detail = f"cond(A) = {_g(c['cond'])}"
    if len(c.get("input_scale", [])) > 1:
        detail += (f" in the units given; the problem solved (Gamma_y^1/2 A, each input's "
                   f"columns by their RMS norm) {_g(c['cond_normalised'])}")
    if c["weighted"] and eff is not None:
        detail += f", with the weights {_g(eff)}"
    detail += f" (limit {_g(COND_LIMIT)})"
    if not ok:
        lam = c["lam_for_cond_100"]
        lam_s = (_g(lam) if not isinstance(lam, list)
                 else "[" + ", ".join(_g(x) for x in lam) + "] per input")
        detail += (f"; the decomposition (sec. 4.4.1) recommends M = {c['recommended_M']}, "
                   f"or lam >= {lam_s} (eq. 4.11) reaches cond 100")
    return {"id": "conditioning", "status": "pass" if ok else "warn", "detail": detail}


def _check_naive(p: dict, model: DualModel) -> dict:
    rho, naive = p["spectral_radius"], p["spectral_radius_naive"]
    diff = abs(naive - rho)
    if diff <= NAIVE_TOL:
        return {"id": "naive_vs_exact", "status": "pass",
                "detail": f"naive eigvals and exact poles agree on rho (|diff| = {diff:.2g})"}
    m = max(model.n) + 1
    detail = (f"numpy.linalg.eigvals(Phi - theta K) gives rho = {naive:.8g}, the exact poles "
              f"{rho:.8g} (|diff| = {diff:.2g}): the dual model's nilpotent shift block (size "
              f"up to n + 1 = {m}) makes eigvals report spurious poles of modulus ~eps^(1/m); "
              "use 'exact'")
    if p["verdict_naive"] != p["verdict"]:
        detail += f" (the naive verdict would wrongly be {p['verdict_naive']})"
    return {"id": "naive_vs_exact", "status": "warn", "detail": detail}


def output_scales(res) -> np.ndarray:
    """Per-output scale of the offset checks (issue 19: units of one output do not change
    another's verdict): output ``i``'s largest ``|setpoint|`` or ``|disturbance|`` over the
    run, else (nothing applied to it) its largest ``|y|`` (the interaction it sees), else 1
    (never excited).  Covariant with each output's units."""
    ysp, w, y = (np.abs(np.atleast_2d(np.asarray(a, dtype=float))) for a in (res.ysp, res.w,
                                                                            res.y))
    s = np.maximum(np.max(ysp, axis=0), np.max(w, axis=0))
    resp = np.max(np.where(np.isfinite(y), y, 0.0), axis=0)
    s = np.where(s > 0, s, resp)
    return np.where(s > 0, s, 1.0)


def _check_offset(res, sim: dict) -> dict:
    """``offset_free``: the final error of each output relative to its own scale
    (:func:`output_scales`) at most `workbench.base.tol.OFFSET_FREE_RTOL`;
    SISO: ``|e| <= OFFSET_FREE_RTOL * max(|y_sp|, |w|)`` as printed."""
    err = res.ysp - res.y
    steps = err.shape[0]
    if not np.all(np.isfinite(err)):
        return {"id": "offset_free", "status": "fail",
                "detail": "the simulated output is not finite (the loop diverges)"}
    scale = float(max(np.max(np.abs(res.ysp)), np.max(np.abs(res.w))))
    if scale == 0.0:
        return {"id": "offset_free", "status": "pass",
                "detail": "no setpoint change or disturbance in the simulation"}
    rel = np.abs(np.atleast_2d(err)) / output_scales(res)[None, :]
    final_rel = float(np.max(rel[-1]))
    if rel.shape[1] == 1:
        final, tol = float(np.max(np.abs(err[-1]))), OFFSET_FREE_RTOL * scale
        what = f"final error {final:.3g}"
    else:
        final, tol = final_rel, OFFSET_FREE_RTOL
        what = f"final error {final:.3g} (largest per output, relative to its scale)"
    mm = sim["mismatch"]
    ctx = f"after {steps} steps (observer {sim['observer']}"
    ctx += f", gain mismatch {_g(mm['gain'])}, delay mismatch {mm['delay']})"
    if final_rel <= OFFSET_FREE_RTOL:
        return {"id": "offset_free", "status": "pass",
                "detail": f"{what} <= {tol:.3g} {ctx}"}
    k = max(1, steps // 4)
    grows = steps >= 4 and np.max(rel[-k:]) > np.max(rel[:k])
    if grows:
        return {"id": "offset_free", "status": "fail",
                "detail": f"the simulated error grows (final {final:.3g}) {ctx}: the loop "
                          "looks unstable"}
    return {"id": "offset_free", "status": "warn",
            "detail": f"{what} > {tol:.3g} {ctx}: not settled, or not offset-free"}


def _check_constraints(constraints: dict, res) -> dict | None:
    signals = {"du": res.du, "u": res.u, "y": res.y}
    parts, worst, skipped = [], 0.0, []
    for key, b in constraints.items():
        vr = _constraint_violation(b, signals[key])
        if vr is None:
            skipped.append(key)
            continue
        v, rel = vr
        worst = max(worst, rel)
        parts.append(f"{key} by {_g(v)}" if rel > VIOLATION_RTOL else f"{key} respected")
    if not parts:
        return None
    status = "pass" if worst <= VIOLATION_RTOL else "warn"
    detail = "unconstrained simulation: " + ", ".join(parts)
    if skipped:
        detail += f" (per-step bounds of {', '.join(skipped)} not checked)"
    if status == "warn":
        detail += f"; {CONSTRAINTS_NOTE}"
    return {"id": "constraints_in_simulation", "status": status, "detail": detail}


def _constrained(spec: Spec, model: DualModel, ctrl: UnconstrainedMPC) -> tuple[dict | None,
                                                                                  dict]:
    """Ch. 7: ``analyses.constrained`` (with [constraints]) and ``analyses.lp``.

    The same functions as ``workbench compare``'s summary
    (:func:`workbench.analysis.constrained.constrained_analysis`,
    :func:`workbench.analysis.lp.lp_analysis`).
    """

    con = None
    if spec.constraints:
        con = as_dict(cs.constrained_analysis(ctrl, _review_qp(spec, model, ctrl),
                                              lp_budget=rg.LP_BUDGET))
    return con, as_dict(lp_analysis(ctrl))


def _review_qp(spec: Spec, model: DualModel, ctrl: UnconstrainedMPC):
    """The constrained MPC-QP of ``spec`` (as ``workbench compare`` builds it), the problem
    the review's ch. 7 analyses and its constrained simulation work on."""

    mspec = build.build_mpc_spec(spec, ctrl)
    try:
        rs = mspec.resolve(model)
    except WorkbenchError as exc:
        raise build.spec_error(spec, exc) from exc
    return MPCQP(model, rs, plugin=(spec.qp or {}).get("plugin"))


def _check_constrained(c: dict) -> dict:
    """``constrained_stability``: every realizable active set of the MPC-QP stable?

    Decided on the graph exploration of the critical regions (``c["graph"]``,
    :mod:`workbench.analysis.regions`) when it is there and not skipped; else on the
    enumeration's realizability LPs."""
    cid = "constrained_stability"
    g = c.get("graph")
    if g is not None and g["status"] != "skipped":
        return check_constrained_graph(g)
    if c["status"] != "done":
        out = {"id": cid, "status": "skipped",
               "detail": f"not decided: the active-set enumeration was skipped ({c['reason']})"}
        if "gamma_s" in c["reason"]:
            out["advice"] = "to have it decided, set [controller].gamma_s = 0"
        elif "no finite bound" in c["reason"]:
            out["advice"] = "nothing to decide: give a finite bound in [constraints]"
        return out
    r = c["realizable"]
    where = f"{r['space']} parameter space, {r['setpoint']} setpoint, box {_g(r['box'])}"
    if r["status"] == "skipped":
        return {"id": cid, "status": "skipped",
                "detail": f"not decided: {c['full_rank_one_sided']} one-sided structures "
                          f"enumerated ({c['counts_one_sided']}), realizability skipped "
                          f"({r['reason']})"}
    n = r["counts"]
    head = (f"{r['realizable']} of {r['checked']} one-sided active sets are realizable "
            f"({where}): {n['stable']} stable, {n['marginal']} marginal, {n['unstable']} "
            "unstable")
    head += constrained_extras(r, "of them degenerate regions")
    found = constrained_found(cid, head, n)
    if found is not None:
        return found
    if r["status"] == "partial":
        return {"id": cid, "status": "skipped",
                "detail": "not decided: " + head + "; not all sets checked",
                "advice": "to have it decided, bound fewer predictions or shorten M or P so "
                          "that every one-sided set fits the work budget of "
                          f"{r.get('lp_budget')} critical-region LPs"}
    return {"id": cid, "status": "pass", "detail": head}


def _check_lp(s: dict) -> dict:
    """``lp_stability``: every full-rank MPC-LP vertex selection stable?"""
    cid = "lp_stability"
    if s["status"] != "done":
        return {"id": cid, "status": "skipped", "detail": f"not decided: {s['reason']}"}
    head = (f"{s['selections']} MPC-LP vertex selections ({s['kind']} rows, eq. 7.13): "
            f"{s['stable']} stable, {s['marginal']} marginal, {s['unstable']} unstable")
    if s["selections"] and s["max_rho"] is not None:
        head += f"; worst {format_rows(s['worst'])} rho = {_g(s['max_rho'])}"
    if s["unstable"]:
        return {"id": cid, "status": "warn",
                "detail": head + ". An MPC-LP that settles on such a vertex diverges: simulate "
                                 "it with 'workbench compare', or change P, M or [lp].psi"}
    if s["marginal"]:
        return {"id": cid, "status": "warn",
                "detail": head + ". Marginal vertices (|z| = 1) do not decay; check in closed "
                                 "loop with 'workbench compare'"}
    if not s["selections"]:
        return {"id": cid, "status": "skipped",
                "detail": "not decided: " + head + "; no full-rank vertex",
                "advice": "no vertex selection of sum(M) prediction rows has full rank: the "
                          "MPC-LP's feedback cannot be classified; run 'workbench compare'"}
    return {"id": cid, "status": "pass", "detail": head}


def _hessian(spec: Spec, model: DualModel, ctrl: UnconstrainedMPC) -> dict:
    """The MPC-QP Hessian of eq. 7.2 (weights of eq. 4.9) that the solver sees.

    Built by :class:`workbench.problems.MPCQP` (one implementation); positive
    definite when the smallest eigenvalue of the *normalised* Hessian (moves divided
    by their input's scale, :func:`workbench.problems.common.channel_scales`, so the
    decision does not depend on units) exceeds `workbench.base.tol.PD_RTOL` times the largest
    (``numpy.linalg.eigvalsh`` of the symmetric matrix).
    """

    mspec = build.build_mpc_spec(spec, ctrl)
    try:
        qp = MPCQP(model, mspec.resolve(model), plugin=(spec.qp or {}).get("plugin"))
    except WorkbenchError as exc:
        raise build.spec_error(spec, exc) from exc
    H = qp.H[:qp.nM, :qp.nM]
    ev = np.linalg.eigvalsh(0.5 * (H + H.T))
    Hn = qp.Hs[:qp.nM, :qp.nM]              # the normalised Hessian the solver sees
    evn = np.linalg.eigvalsh(0.5 * (Hn + Hn.T))
    pd = bool(evn[0] > PD_RTOL * max(evn[-1], 0.0))
    return {"size": int(H.shape[0]), "eig_min": float(ev[0]), "eig_max": float(ev[-1]),
            "cond": float(ev[-1] / ev[0]) if ev[0] > 0 else float("inf"),
            "normalised_cond": float(evn[-1] / evn[0]) if evn[0] > 0 else float("inf"),
            "positive_definite": pd, "rtol": PD_RTOL, "plugin": qp.plugin,
            "plugin_reason": qp.plugin_reason,
            "symmetric_error": float(np.max(np.abs(H - H.T))) if H.size else 0.0}


def _check_hessian(h: dict) -> dict:
    detail = (f"QP Hessian ({h['size']} x {h['size']}): eigenvalues {_g(h['eig_min'])} .. "
              f"{_g(h['eig_max'])}, cond {_g(h['cond'])}")
    if "normalised_cond" in h:
        detail += f" (normalised by the input scales: cond {_g(h['normalised_cond'])})"
    detail += f"; solver {h['plugin']}"
    if str(h.get("plugin_reason", "")).startswith("fallback"):
        detail += f" ({h['plugin_reason']})"
    if h["positive_definite"]:
        return {"id": "qp_hessian", "status": "pass", "detail": "positive definite; " + detail}
    return {"id": "qp_hessian", "status": "warn",
            "detail": "only positive semidefinite (lambda_min <= "
                      f"{_g(h['rtol'])} lambda_max); " + detail}


def _check_observer(ob: dict) -> dict | None:
    if ob.get("status") == "skipped" or "verdict" not in ob:
        return None
    status = {"stable": "pass", "marginal": "warn", "unstable": "fail"}[ob["verdict"]]
    out = {"id": "observer_stability", "status": status,
           "detail": f"observer {ob['kind']}: estimation error poles rho = "
                     f"{_g(ob['spectral_radius'])} (exact, eq. 5.20), {ob['verdict']}"
                     + (f" ({ob['stability']['reason']})"
                        if "stability" in ob and ob["verdict"] != "stable" else "")}
    if status != "pass":
        out["advice"] = _observer_advice(ob["kind"])
    return out


def _observer_advice(kind: str) -> str:
    """What to do about an observer whose estimation error does not decay: never the same
    observer again (the advice names the cause: which poles the failing kind keeps)."""
    db = "[observer] kind = \"deadbeat\" (eq. 5.21: every error pole at 0)"
    if kind == "dmc":
        return ("the dmc observer (K = [1 .. 1]) keeps the model's slow poles as its error "
                "poles, so an unstable or integrating plant is not corrected: use " + db
                + ", or \"beta\" with beta < 1, or \"kalman\"")
    if kind == "none":
        return "without an observer the error keeps the model's poles: use " + db
    if kind == "deadbeat":
        return ("the deadbeat gain could not place the error poles at 0 (see "
                "analyses.observer): check the slow model [model].slow, or use \"kalman\"")
    if kind == "beta":
        return "lower [observer].beta toward 0 (beta = 0 is the deadbeat observer, eq. 5.21)"
    if kind == "nfb":
        return "lower [observer].beta toward 0, or use " + db
    if kind == "lee_morari":
        return "lower [observer].f / fb (0: deadbeat-like filtering), or use " + db
    return f"the {kind} observer's error does not decay: use " + db


def _mode_name(z) -> str:
    """Words for a fixed pole on the unit circle (as named by the margin lines)."""
    z = complex(z)
    if abs(z - 1.0) <= CIRCLE_TOL:
        return "the integrator at z = 1"
    if abs(z + 1.0) <= CIRCLE_TOL:
        return "the mode at z = -1"
    return f"the undamped mode at z = {_g(z.real)}+-{_g(abs(z.imag))}j"


def _apart(excluded) -> str:
    if not excluded:
        return ""
    return (", apart from " + " and ".join(_mode_name(z) for z in excluded)
            + f" (fixed on |z| = 1 within {_g(CIRCLE_TOL)}, simple: left out)")


def _interval(m: dict) -> str:
    return f"({_g(m['gain_margin_down'])}, {_g(m['gain_margin_up'])})"


def _skipped_robustness(reason: str) -> list[dict]:
    if "steady-state" in reason:
        advice = ("to have it decided, review the design without [model].steady_state (the "
                  "margins of that loop are computed exactly)")
    elif "transfer function" in reason:
        advice = ("to have it decided, give the plant as transfer functions (kind = \"tf\", "
                  "\"dtf\" or \"mimo\"), e.g. a model fitted to the step data")
    else:
        advice = None
    return [{"id": cid, "status": "skipped", "detail": f"not decided: {reason}"}
            | ({"advice": advice} if advice else {})
            for cid in ("robust_gain", "robust_delay")]


def _internal(rb: dict, excluded) -> dict:
    nom = rb["nominal"]
    rho = nom["spectral_radius"]
    rest = rb.get("rest_radius", rb.get("simultaneous", {}).get("rest_radius"))
    v = nom["verdict"]
    extra = ""
    circle = bool(excluded) and rest is not None and \
        rest < 1.0 - rb["tolerances"]["marginal_tol"]
    if circle:
        v = "marginal"  # decided by structure, not by how close rounding puts the pole to 1
        extra = (f"; {' and '.join(_mode_name(z) for z in excluded)} is a simple fixed pole "
                 f"on the circle, the rest has rho = {_g(rest)}")
    elif nom.get("reason") and v != "stable":
        extra = f" ({nom['reason']})"
    status = {"stable": "pass", "marginal": "warn", "unstable": "fail"}[v]
    out = {"id": "internal_stability", "status": status,
           "detail": f"whole loop (true plant + observer + MPC, {rb.get('route')} route): "
                     f"rho = {_g(rho)} (exact), {v}{extra}"}
    if circle:
        out["advice"] = ("an error along that mode never decays (no gain error moves it); if "
                         "it must, choose an observer that places it inside the circle (see "
                         "analyses.observer)")
    return out


def _check_robustness(rb: dict) -> list[dict]:
    """internal_stability, robust_gain, robust_delay (``skipped`` with the reason when the
    margins cannot be decided)."""
    if rb.get("status") == "skipped":
        return _skipped_robustness(rb.get("reason") or rb.get("note", "no reason given"))
    if rb.get("margins") == "not-available":
        return _skipped_robustness(rb.get("note", "no transfer function"))
    if "channels" in rb:
        return _check_robustness_mimo(rb)
    if "gain_margin_up" not in rb:
        return _skipped_robustness("the robustness analysis returned no margins")
    excluded = rb.get("excluded", [])
    out = [_internal(rb, excluded)]
    up, dn = rb["gain_margin_up"], rb["gain_margin_down"]
    ok = up >= GAIN_MARGIN_MIN and -dn >= GAIN_MARGIN_MIN
    detail = (f"exact gain margins: stable for Delta k in ({_g(dn)}, {_g(up)}){_apart(excluded)}"
              f" (wanted +-{_g(GAIN_MARGIN_MIN)})")
    if rb.get("defective"):
        detail += ("; a defective (Jordan block) fixed pole on the circle at "
                   + ", ".join(_g(z) for z in rb["defective"]) + ": unstable for every Delta k")
    out.append({"id": "robust_gain", "status": "pass" if ok else "warn", "detail": detail})
    dm = rb.get("delay_margin")
    apart = _apart(rb.get("delay_excluded", []))
    if dm is None:
        rest = rb.get("delay_rho_rest") or rb.get("delay_rho") or [float("nan")]
        out.append({"id": "robust_delay", "status": "warn",
                    "detail": f"no delay margin: the loop{apart} is not stable at Delta d = 0 "
                              f"(rho = {_g(rest[0])})"})
    else:
        lower = " (lower bound: checked up to " + str(rb.get("delay_checked")) + ")" \
            if rb.get("delay_margin_is_lower_bound") else ""
        out.append({"id": "robust_delay", "status": "pass" if dm >= DELAY_MARGIN_MIN else "warn",
                    "detail": f"exact delay margin {dm} extra samples{lower}{apart} (wanted >= "
                              f"{DELAY_MARGIN_MIN})"})
    return out


def _check_robustness_mimo(rb: dict) -> list[dict]:
    """MIMO lines: per input channel, all inputs together, a common extra delay."""
    ch, sim, dl = rb["channels"], rb["simultaneous"], rb["delay"]
    excluded = sim.get("excluded", [])
    out = [_internal(rb, excluded)]
    sim_done = sim.get("status") != "skipped"
    every = [*ch, sim] if sim_done else list(ch)
    ok = all(m["gain_margin_up"] >= GAIN_MARGIN_MIN and -m["gain_margin_down"] >= GAIN_MARGIN_MIN
             for m in every)
    per = ", ".join(f"u{j + 1} {_interval(m)}" for j, m in enumerate(ch))
    together = _interval(sim) if sim_done else f"not decided ({sim['reason']})"
    out.append({"id": "robust_gain", "status": "pass" if ok else "warn",
                "detail": f"exact gain margins per input channel (input j x (1 + Delta k_j), "
                          f"the others nominal): {per}; all inputs together {together}"
                          f"{_apart(excluded)} (wanted +-{_g(GAIN_MARGIN_MIN)})"})
    dm = dl["strict"]
    apart = _apart(dl.get("excluded", []))
    if dm is None:
        out.append({"id": "robust_delay", "status": "warn",
                    "detail": f"no delay margin: the loop{apart} is not stable at Delta d = 0 "
                              f"(rho = {_g(dl['rho_rest'][0])})"})
    else:
        lower = (f" (lower bound: eq. 6.1 represents a common delay up to {dl['representable']}"
                 " samples)") if dl["lower_bound"] else ""
        out.append({"id": "robust_delay", "status": "pass" if dm >= DELAY_MARGIN_MIN else "warn",
                    "detail": f"exact margin of a common extra delay on every input: {dm} extra "
                              f"samples{lower}{apart} (wanted >= {DELAY_MARGIN_MIN})"})
    return out


def _constrained_run(spec: Spec) -> dict:
    """Ch. 7: :func:`workbench.app.compare.compare` once -- the constrained MPC-QP and MPC-LP loops
    under the stated mismatch and observer, and the stability summaries of both."""

    doc = cmp.compare(spec)
    keep = ("y", "u", "du", "status", "iae", "max_violation", "violation", "status_counts",
            "plugin", "plugin_reason", "solve_time")
    sim = {name: {k: doc[name][k] for k in keep if k in doc[name]} for name in ("qp", "lp")}
    sim.update(t=doc["t"], setpoint=doc["setpoint"], disturbance=doc["disturbance"],
               bounds=doc["bounds"], settings=doc["settings"],
               tracking=doc["summary"]["tracking"], definitions=doc["definitions"])
    return {"constrained": doc["summary"]["qp"]["constrained"], "lp": doc["summary"]["lp"],
            "simulation": sim}


def _check_constrained_simulation(sim: dict) -> dict:
    q = sim["qp"]
    counts = q["status_counts"]
    bad = counts.get("infeasible", 0) + counts.get("failed", 0)
    detail = (f"constrained MPC-QP loop ({q.get('plugin')}): {counts.get('optimal', 0)} optimal, "
              f"{counts.get('softened', 0)} softened, {counts.get('infeasible', 0)} infeasible, "
              f"{counts.get('failed', 0)} failed steps; worst bound violation by the applied "
              f"input / true output {_g(q['max_violation'])}")
    rel = q.get("violation", {}).get("max_relative")
    if rel:
        detail += (f" on {q['violation']['worst']} ({_g(rel)} of the bound, tolerance "
                   f"{_g(q['violation']['tol'])} relative)")
    detail += f"; iae {_g(q['iae'])}"
    if str(q.get("plugin_reason", "")).startswith("fallback"):
        detail += f"; solver: {q['plugin_reason']}"
    if counts.get("failed", 0):
        return {"id": "constrained_simulation", "status": "fail", "detail": detail}
    if bad or q["max_violation"] > 0:
        return {"id": "constrained_simulation", "status": "warn", "detail": detail}
    return {"id": "constrained_simulation", "status": "pass", "detail": detail}


# ------------------------------------------------------------- steady state (issue 19)
NO_TUNING = ("no tuning can help: the limit is the plant's steady-state gain G(1), not the "
             "design (see analyses.steady_state)")


def _steady_state(spec: Spec, ctrl: UnconstrainedMPC, res=None) -> dict:
    """:func:`~workbench.analysis.steady_state.steady_state_report` on the plant's ``G(1)``
    and the distinct setpoints of the simulation (the last one held to the end)."""
    G1 = np.atleast_2d(np.asarray(spec.plant.dcgain(), dtype=float)).reshape(spec.ny, spec.nu)
    if not np.all(np.isfinite(G1)):
        return {"status": "skipped", "G1": G1,
                "reason": "an integrating channel (G(1) infinite): the steady state is not a "
                          "constant output"}
    sps: list[np.ndarray] = []
    if res is not None and np.all(np.isfinite(res.ysp)):
        for row in res.ysp:
            if not any(np.array_equal(row, q) for q in sps) and np.any(row != 0):
                sps.append(np.array(row, dtype=float))
    out = steady_state_report(ctrl, G1, sps)
    out["status"] = "done"
    return out


def _vec(v) -> str:
    return "[" + ", ".join(_g(float(x)) for x in np.ravel(v)) + "]"


def _check_steady_state(ss: dict) -> dict:
    """``steady_state_gain``: can the setpoints be reached at all (before any tuning)?"""
    if ss["status"] != "done":
        return {"id": "steady_state_gain", "status": "skipped",
                "detail": f"not decided: {ss['reason']}"} | (
                    {"advice": ss["advice"]} if ss.get("advice") else {})
    r, ny, nu = ss["rank"], ss["ny"], ss["nu"]
    detail = (f"G(1) ({ny} x {nu}) has rank {r} (normalised singular values "
              f"{_vec(ss['normalised_singular_values'])}, zero below {_g(ss['rank_rtol'])})")
    if ss["cond"] is not None:
        detail += f", cond {_g(ss['cond'])}"
    status, advice = "pass", None
    if 0 < r < nu:
        dirs = "; ".join(_vec(v) for v in ss["free_input_directions"])
        detail += (f"; the steady input is not unique: moving the inputs along {dirs} leaves "
                   "every steady output unchanged (the loop's steady u depends on lam, M and "
                   "the path)")
    if r < ny:
        dirs = "; ".join(_vec(w) for w in ss["unreachable_output_directions"])
        detail += (f"; structural: no constant input moves the outputs along {dirs} "
                   f"({ny - r} steady-state direction(s), a pole at 1 of the dual model that "
                   "no input controls)")
        if r == 0:
            status = "fail"
            detail += "; the DC gain is 0: no nonzero setpoint can be held"
        else:
            status = "warn"
        advice = NO_TUNING + "; choose setpoints in range(G(1)) or add an input"
    bad = []
    for c in ss["setpoints"]:
        lp = c["loop"]
        if lp["status"] != "done":
            bad.append(f"setpoint {_vec(c['setpoint'])}: the loop's steady state is not "
                       f"computed ({lp.get('reason')})")
            continue
        if c.get("ramp"):
            status = "fail"
            bad.append(f"setpoint {_vec(c['setpoint'])}: the input ramps without bound (steady "
                       f"move du = {_vec(lp['du'])} per sample, relative to the first move "
                       f"{_vec(lp['first_move'])} above {_g(ss['ramp_rtol'])})")
        elif not c["reachable"]:
            status = "fail" if status == "fail" else "warn"
            off = lp.get("offset")
            bad.append(f"setpoint {_vec(c['setpoint'])} is unreachable "
                       f"({_g(c['outside_fraction'])} of it outside range(G(1)), tolerance "
                       f"{_g(ss['reach_rtol'])}); the loop settles at y = {_vec(lp['y'])}, "
                       f"offset {_vec(off)}; weighted least-squares offset "
                       f"{_vec(c['least_squares']['offset'])}")
        else:
            bad.append(f"setpoint {_vec(c['setpoint'])} reachable")
    if bad:
        detail += "; " + "; ".join(bad)
    if status != "pass" and advice is None:
        advice = NO_TUNING
    out = {"id": "steady_state_gain", "status": status, "detail": detail}
    if advice and status != "pass":
        out["advice"] = advice
    return out


def _structural(checks: list[dict], pol: dict, ss: dict, res=None) -> list[dict]:
    """Name the structural steady-state direction(s) in the checks it explains (issue 19).

    * ``nominal_stability``: exact poles at 1 (``|p - 1| <= marginal_tol``) that no input
      excites (:func:`~workbench.analysis.steady_state.loop_poles_at_one`: residue at 1,
      relative, so the decision does not depend on units) and no more than
      ``ny - rank G(1)`` are the steady-state directions no input moves, not a marginal
      pole of the design; the verdict is then that of the other poles;
    * ``offset_free``: judged against the loop's own steady state (the reachable one) when a
      setpoint is unreachable, and a ramping input is reported as such;
    * no "detune" advice on a check the structure explains.
    """
    if ss.get("status") != "done" or ss["rank"] == ss["ny"]:
        return checks
    k_struct = ss["ny"] - ss["rank"]
    p1 = ss["poles_at_1"]
    at1 = 0 if p1["excited"] else int(p1["count"])  # an input excites it: not structural
    rho_o = rho_c = float(p1["rho_others"])
    tol = pol.get("marginal_tol", 1e-8)
    ramp = any(c.get("ramp") for c in ss["setpoints"])
    for i, c in enumerate(checks):
        if c["id"] == "nominal_stability":
            if c["status"] == "warn" and 0 < at1 <= k_struct and rho_o < 1.0 - tol:
                d = (f"rho = 1 only from {at1} structural pole(s) at 1: the steady-state "
                     f"direction(s) no input moves (G(1) rank {ss['rank']} < {ss['ny']} "
                     f"outputs), excited by no input (residue {_g(p1['residue_rel'])} "
                     f"relative), see steady_state_gain; the other poles: rho = {_g(rho_c)} "
                     "(eigvals outside the circle around 1), stable")
                if ramp:
                    checks[i] = {"id": c["id"], "status": "warn", "advice": NO_TUNING,
                                 "detail": d + "; but the input ramps (steady_state_gain)"}
                else:
                    checks[i] = {"id": c["id"], "status": "pass", "detail": d}
        elif c["id"] == "offset_free" and res is not None and ss["setpoints"]:
            checks[i] = _offset_structural(c, ss, res)
        elif c["status"] != "pass" and at1 and (
                c["id"] in _STRUCTURAL_IDS or "detune" in str(ADVICE.get(c["id"], ""))):
            checks[i] = {**c, "advice": NO_TUNING,
                         "detail": c["detail"] + f"; includes the {at1} structural pole(s) at 1 "
                                                 "of steady_state_gain, which no tuning moves"}
    return checks


_STRUCTURAL_IDS = ("internal_stability", "robust_gain", "robust_delay")
"""Checks of the whole loop whose marginal verdict a structural pole at 1 explains."""


def _offset_structural(c: dict, ss: dict, res) -> dict:
    """``offset_free`` against the reachable steady state of the last setpoint."""
    last = np.asarray(res.ysp[-1], dtype=float)
    case = next((q for q in ss["setpoints"] if np.array_equal(q["setpoint"], last)), None)
    if case is None or case["reachable"] or case["loop"]["status"] != "done":
        return c
    err = np.asarray(res.ysp[-1] - res.y[-1], dtype=float)
    sc = output_scales(res)
    tol = OFFSET_FREE_RTOL
    if case.get("ramp"):
        du = np.asarray(res.du[-1], dtype=float)
        u = np.asarray(res.u[-1], dtype=float)
        return {"id": "offset_free", "status": "fail", "advice": NO_TUNING,
                "detail": f"the input ramps: du = {_vec(du)} per sample at the end (the loop's "
                          f"steady move {_vec(case['loop']['du'])}), u = {_vec(u)} after "
                          f"{len(res.du)} steps; the setpoint {_vec(last)} cannot be held by a "
                          "constant input (steady_state_gain)"}
    dev = float(np.max(np.abs(err - case["loop"]["offset"]) / sc))   # relative per output
    if dev <= tol:
        return {"id": "offset_free", "status": "pass",
                "detail": f"settled at the reachable steady state: final error {_vec(err)} = "
                          f"the structural offset {_vec(case['loop']['offset'])} within "
                          f"{_g(tol)} of each output's scale (|diff| {_g(dev)} relative); the "
                          "setpoint is outside range(G(1)), "
                          "see steady_state_gain"}
    return {**c, "detail": c["detail"] + f"; the reachable steady state has offset "
                                          f"{_vec(case['loop']['offset'])} (|diff| {_g(dev)} "
                                          "relative to each output's scale)",
            "advice": "not at the reachable steady state: check the observer and the mismatch"}


def _fractional_pair(spec: Spec, model: DualModel, ctrl: UnconstrainedMPC):
    """The two bounding controllers of ``[fractional]`` as a FractionalMPC (eq. 8.7)."""

    f = spec.fractional
    P0 = ctrl.P[0]

    def design_(M, P, lam):
        return lib_call(spec.source, "fractional", ("M0", "M1", "P1", "lam0", "lam1"),
                        unconstrained, model, P, M, lam, gamma_y=spec.gamma_y)

    return fx.between(design_(f["M0"], P0, f["lam0"]), design_(f["M1"], f["P1"], f["lam1"]))


def _fractional(spec: Spec, fr) -> dict:
    """Ch. 8: the alpha-controller between the two controllers of ``[fractional]``.

    Gains ``K0 + alpha (K1 - K0)`` (eq. 8.7, sign corrected) and exact spectral
    radii on an alpha grid over ``[0, 1]``, Lemma 8.2's ``alpha_max`` and the
    exact one (unit-circle crossings of the affine family).
    """

    f = spec.fractional
    c0, c1 = fr.ctrl0, fr.ctrl1
    alphas = np.linspace(0.0, 1.0, f["alphas"])
    rho = np.asarray(fractional.radius_curve(fr, alphas), dtype=float)
    am = fractional.alpha_max_exact(fr)
    fb = fractional.alpha_max_formula(fr)
    return {
        "controller0": {"P": c0.P[0], "M": f["M0"], "lam": f["lam0"], "K": c0.K[0]},
        "controller1": {"P": f["P1"], "M": f["M1"], "lam": f["lam1"], "K": c1.K[0]},
        "alpha": alphas, "spectral_radius": rho,
        "gains": np.array([fr.gain(a)[0] for a in alphas]),
        "verdicts": [verdict(float(r)) for r in rho],
        "alpha_max_exact": am.alpha_max, "alpha_max_limited_by": am.limited_by,
        "alpha_max_verified": am.verified,
        "alpha_max_formula": fb.alpha_max, "formula_norm0": fb.norm0,
        "formula_note": fb.note,
        "method": "exact poles (closed_loop_poles) per alpha; alpha_max from the unit-circle "
                  "crossings of Phi - theta (K0 + alpha dK), verified either side",
    }


def _usl(spec: Spec, model: DualModel, fr) -> dict:
    """Sec. 8.4: the USL algorithm between the ``[fractional]`` controllers with the hard
    bounds of ``[constraints]``, in closed loop under ``[mismatch]`` (one CasADi loop)."""

    kw = {}
    for key in ("du", "u", "y"):
        b = spec.constraints.get(key)
        if b is None:
            continue
        if b["form"] != "pair":
            return {"status": "skipped", "reason": f"[constraints].{key}: the USL algorithm "
                    "takes one [lo, hi] pair per signal (per-step bounds are not supported)"}
        kw[key] = (float(b["lo"]), float(b["hi"]))
    sim = spec.simulation or {"steps": 60, "setpoint": 1.0, "disturbance": 0.0}
    mm = spec.mismatch or {"gain": 0.0, "delay": 0}
    ctl = lib_call(spec.source, "constraints", tuple(kw), usl, fr, **kw)
    with np.errstate(all="ignore"):
        res = lib_call(spec.source, "simulation", ("steps", "setpoint", "disturbance"),
                       simulate, ctl, spec.plant, sim["steps"], setpoint=sim["setpoint"],
                       disturbance=sim["disturbance"],
                       mismatch=Mismatch(mm["gain"], mm["delay"]),
                       observer=observer_for_simulation(spec, model))
    return {"status": "done", "alpha": res.alpha, "y": res.y[:, 0], "u": res.u[:, 0],
            "du": res.du[:, 0], "step_status": list(res.status),
            "status_counts": {k: int(np.sum(res.status == k)) for k in USL_STATUSES},
            "alpha_min": float(np.min(res.alpha)), "ise": float(res.ise[0]),
            "bounds": kw, "method": "sec. 8.4 Steps 1-5 every sample, one CasADi mapaccum"}


def _check_usl(u: dict) -> dict | None:
    if u.get("status") != "done":
        return None
    c = u["status_counts"]
    bad = c["assumption2-failed"] + c["no-feasible-alpha"]
    detail = (f"USL (sec. 8.4): {c['fast']} steps at alpha = 1, {c['limited']} limited, {bad} "
              f"with no feasible alpha (fell back to alpha = 0); alpha_min "
              f"{_g(u['alpha_min'])}, ISE {_g(u['ise'])}")
    return {"id": "usl_feasible", "status": "pass" if bad == 0 else "warn", "detail": detail}


def _dynamic_tuning(spec: Spec, model: DualModel, fr) -> dict:
    """Sec. 8.5.1: the alpha-controller tuned on line by eq. 8.8 (``[fractional].eta``).

    The true plant of ``[plant]`` has its nominal gain for the first half of the run
    and ``1 + [mismatch].gain`` times it from then on (the thesis's experiment: a gain
    change part-way); the tuned loop is run beside the two fixed bounding controllers
    (alpha = 0, 1), each as one CasADi loop (:class:`workbench.design.tuning.TunedAlpha`).
    """

    if spec.kind == "step" or any(model.d):
        return {"status": "skipped", "reason": "dynamic tuning needs a transfer-function plant "
                "and a model whose states start at Ym(k|k) (d = 0)"}
    f = spec.fractional
    sim = spec.simulation or {"steps": 60, "setpoint": 1.0, "disturbance": 0.0}
    mm = spec.mismatch or {"gain": 0.0, "delay": 0}
    steps, at = sim["steps"], sim["steps"] // 2
    gain = tuning.gain_step(steps, at, 0.0, mm["gain"])

    def run_(alpha):
        ctl = lib_call(spec.source, "fractional", ("eta", "window"), tuning.TunedAlpha, fr,
                       eta=f["eta"], window=f["window"], alpha=alpha)
        return lib_call(spec.source, "fractional", ("eta", "window"), simulate, ctl,
                        spec.plant, steps, setpoint=sim["setpoint"],
                        mismatch=Mismatch(gain=gain), disturbance=sim["disturbance"])

    with np.errstate(all="ignore"):
        tuned, slow, fast = run_(None), run_(0.0), run_(1.0)
    err = tuned.ysp[:, 0] - tuned.y[:, 0]
    return {"status": "done", "eta": f["eta"], "window": f["window"], "gain_change_at": at,
            "gain_after": 1.0 + mm["gain"], "alpha": tuned.alpha, "y": tuned.y[:, 0],
            "alpha_mean_after_change": float(np.mean(tuned.alpha[at:])),
            "ise": {"tuned": float(tuned.ise[0]), "alpha0": float(slow.ise[0]),
                    "alpha1": float(fast.ise[0])},
            "final_error": float(np.abs(err[-1])) if np.all(np.isfinite(err)) else float("inf"),
            "method": "eq. 8.8 on the model residual, DMC bias feedback, one CasADi loop"}


def _check_dynamic_tuning(dt: dict, spec: Spec) -> dict | None:
    if dt.get("status") != "done":
        return None
    sim = spec.simulation or {"setpoint": 1.0}
    scale = max(float(np.max(np.abs(np.atleast_1d(sim["setpoint"])))), 1.0)
    detail = (f"eq. 8.8 (eta = {_g(dt['eta'])}): mean alpha {_g(dt['alpha_mean_after_change'])} "
              f"after the gain change to x{_g(dt['gain_after'])} at k = {dt['gain_change_at']}; "
              f"ISE tuned {_g(dt['ise']['tuned'])}, alpha = 0 {_g(dt['ise']['alpha0'])}, "
              f"alpha = 1 {_g(dt['ise']['alpha1'])}; final error {_g(dt['final_error'])}")
    ok = dt["final_error"] <= OFFSET_FREE_RTOL * scale
    return {"id": "dynamic_tuning", "status": "pass" if ok else "warn", "detail": detail}


def _check_fractional(fr: dict) -> dict:
    rho = np.asarray(fr["spectral_radius"], dtype=float)
    worst = int(np.argmax(rho))
    detail = (f"alpha-controller M = {fr['controller0']['M']} -> {fr['controller1']['M']}: "
              f"max rho {_g(rho[worst])} at alpha = {_g(fr['alpha'][worst])}; exact alpha_max "
              f"{_g(fr['alpha_max_exact'])} ({fr['alpha_max_limited_by']}), Lemma 8.2 formula "
              + (_g(fr["alpha_max_formula"]) if fr["alpha_max_formula"] is not None else
                 f"gives no bound (||Phi - theta K0||_2 = {_g(fr['formula_norm0'])} >= 1)"))
    status = "pass" if np.all(rho < 1.0) else "warn"
    return {"id": "fractional_stability", "status": status, "detail": detail}


SOFTENING_MAX_SETS = 4095
"""Combinations of predictions the softening analysis enumerates (``P <= 12``); singles above."""


def _softening(spec: Spec, ctrl: UnconstrainedMPC) -> dict:
    """Sec. 7.5.4: the sufficient condition for output-constraint softening by weights.

    Exact spectral radius of ``Phi - theta K_mpc(psi_J = inf)`` for every single
    prediction ``j`` and, for ``P <= 12``, every combination ``J`` (eq. 7.19).
    """

    if not spec.siso or ctrl.gamma_s > 0:
        return {"status": "skipped", "reason": "SISO designs without gamma_s only"}
    nP = ctrl.A.shape[0]
    dead = [j + 1 for j in range(nP) if not np.any(ctrl.A[j])]
    if dead:
        # an accepted document (compare runs it): not an input error, an undecidable check
        rows = ", ".join(f"y(k+{j})" for j in dead[:8]) + (" .." if len(dead) > 8 else "")
        return {"status": "skipped", "zero_rows": dead,
                "reason": f"no move affects the predictions {rows} (zero rows of the dynamic "
                          f"matrix, eq. 4.1: the dead time is not shifted out, [model].delay = "
                          f"{show(spec.model_delay)}), so their psi -> inf limit (sec. 7.5.4) is "
                          f"not defined; give [model].delay = \"auto\" to decide it"}
    combos = 2**nP - 1 <= SOFTENING_MAX_SETS
    sc = lib_call(spec.source, "constraints", ("y",), sf.sufficient_condition, ctrl,
                  combinations=combos, psi_grid=None)
    worst = max(sc.sets if combos else sc.single, key=lambda r: r.rho)
    return {"status": "done", "single": sc.counts_single,
            "combinations": sc.counts_all if combos else None,
            "combinations_note": None if combos else
            f"2^{nP} - 1 combinations exceed {SOFTENING_MAX_SETS}: singles only",
            "satisfied": bool(sc.satisfied if combos else sc.satisfied_single),
            "worst": {"predictions": list(worst.predictions), "rho": worst.rho},
            "unstable_single": [r.predictions[0] for r in sc.single if r.verdict != "stable"],
            "unconstrained_rho": sc.unconstrained_rho,
            "method": "exact psi -> inf limits (two-level QR least squares), exact poles"}


def _check_softening(sf_: dict) -> dict | None:
    if sf_.get("status") == "skipped" and "zero_rows" in sf_:
        return {"id": "softening_sufficient", "status": "skipped", "detail": sf_["reason"]}
    if sf_.get("status") != "done":
        return None
    what = "every combination" if sf_["combinations"] is not None else "every single prediction"
    detail = (f"psi -> inf limits (sec. 7.5.4) over {what}: single {sf_['single']}"
              + (f", all {sf_['combinations']}" if sf_["combinations"] is not None else "")
              + "; worst {" + ", ".join(f"y(k+{j})" for j in sf_["worst"]["predictions"])
              + f"}} rho = {_g(sf_['worst']['rho'])}")
    if sf_["satisfied"]:
        return {"id": "softening_sufficient", "status": "pass", "detail": detail}
    return {"id": "softening_sufficient", "status": "warn",
            "detail": detail + f"; unstable when softening y(k+j), j in "
                               f"{sf_['unstable_single']}"}


# --------------------------------------------------------------------------- the review
def _start(spec: Spec) -> Review:
    """Build the model and controller of ``spec``, the size guard and the echo of the design
    (``plant``, ``model``, ``controller`` of the review dictionary)."""
    fit = fit_slow(spec)
    model = build_model(spec, fit)
    ctrl = build_controller(spec, model)

    def flat(per_output):
        return per_output[0] if spec.siso else list(per_output)

    N = max(max(ctrl.P), max(model.n[j] + model.d[j] + 1 for j in range(model.ny)))
    S = np.asarray(spec.plant.step(N, spec.Ts), dtype=float)
    plant = {"kind": spec.kind, "Ts": spec.Ts, "ny": spec.ny, "nu": spec.nu, **spec.plant_echo,
             "step": S, "dcgain": spec.plant.dcgain(),
             "discrete_poles": None if spec.kind == "step"
             else flat(spec.plant.discrete_poles(spec.Ts))}
    slow = [_slow_poles(r, model.slow_roots[j] if j < len(model.slow_roots) else None)
            for j, r in enumerate(model.r)]
    model_out = {
        "n": flat(model.n), "variant": "incremental", "r": flat(list(model.r)),
        "d": flat(list(model.d)), "delay": spec.model_delay, "nx": model.nx,
        "slow": spec.slow_echo, "A2": flat([a for a, _ in slow]),
        "slow_poles": flat([p for _, p in slow]), "steady_state": model.steady_state,
    }
    if fit is not None:
        model_out["fit"] = {**fit.to_dict(), "residual_rms": fit.rms, "poles": fit.poles}
    controller = {
        "horizon": spec.horizon,
        "P": flat(ctrl.P), "M": flat(ctrl.M), "lam": spec.lam, "gamma_y": spec.gamma_y,
        "gamma_s": spec.gamma_s, "K": ctrl.K[0] if spec.siso else ctrl.K,
        "R": ctrl.R[0] if spec.siso else ctrl.R, "solve": ctrl.solve, "rcond": ctrl.rcond,
        "rank": ctrl.numerical_rank, "rank_kept": ctrl.rank,
        "numerical_rank": ctrl.numerical_rank, "rank_rtol": ctrl.rank_rtol,
        "rank_rule": vd.RANK_RULE, "sigma_ratio": ctrl.sigma_ratio,
    }
    guard = size_guard(spec, model, ctrl)
    return Review(spec=spec, fit=fit, model=model, ctrl=ctrl, guard=guard, skipped=skips(guard),
                  head={"plant": plant, "model": model_out, "controller": controller})


# The entries' analyses and checks over the Review (r): thin adapters of the functions above.
def _simulation_entry(r: Review) -> dict:
    if r.ctrl.rank_deficient and r.ctrl.solve == "exact":
        return {"status": "skipped", "reason": vd.rank_skip_reason(r.ctrl)}
    sim, r.res = _simulation(r.spec, r.ctrl, on_model=r.noisy)
    return sim


def _check_offset_entry(r: Review) -> dict:
    if r.res is None:
        return {"id": "offset_free", "status": "skipped",
                "detail": "simulation " + vd.rank_skip_reason(r.ctrl)}
    return _check_offset(r.res, r.analyses["simulation"])


def _feedforward_entry(r: Review) -> dict:
    ff = r.spec.feedforward
    return {"disturbance": ff["echo"],
            **as_dict(lib_call(r.spec.source, "feedforward", ("N_FF", "gamma"),
                               feedforward_report, r.model, ff["plant"], r.spec.P, r.spec.M,
                               r.spec.lam, ff["N_FF"], ff["gamma"]))}


def _constrained_entry(r: Review) -> dict:
    # compare() explored the region graph (with the switched-loop certificate) on the same
    # MPC-QP: its analyses.constrained.graph is the review's, not explored twice.
    return r.once("constrained_run", lambda: _constrained_run(r.spec))


def _lp_entry(r: Review) -> dict:
    if r.spec.constraints:
        return _constrained_entry(r)["lp"]
    return _constrained(r.spec, r.model, r.ctrl)[1]


def _pair(r: Review):
    return r.once("fractional_pair", lambda: _fractional_pair(r.spec, r.model, r.ctrl))


def _whole_loop_guarded(r: Review, g: dict) -> dict:
    mm = r.spec.mismatch or {"gain": 0.0, "delay": 0}
    return {"observer": r.spec.observer["kind"],
            "mismatch": {"gain": mm["gain"], "delay": mm["delay"]},
            "status": "skipped", "reason": g["reason"], "advice": g["advice"]}


def _finish(r: Review, checks: list[dict]) -> tuple[list[dict], dict]:
    """The rules over the whole checklist: the structural steady-state directions name
    themselves (:func:`_structural`), then internal instability dominates
    (:func:`~workbench.app.review.verdicts.dominate`) and gives the overall verdict."""
    a = r.analyses
    checks = _structural(checks, a["poles"], a["steady_state"], r.res)
    rb = a["robustness"]
    sim = a.get("simulation")
    return vd.dominate(checks, a["whole_loop"], rb.get("nominal") if isinstance(rb, dict) else None,
                       sim.get("steps") if r.res is not None else None, OFFSET_FREE_RTOL,
                       a["observer"].get("verdict") == "unstable")


REGISTRY: tuple[Stage, ...] = (
    Stage("conditioning (sec. 4.4)", (
        Entry("conditioning", analysis=lambda r: conditioning(r.spec, r.model, r.ctrl)),
    )),
    Stage("exact poles", (
        Entry("poles", analysis=lambda r: poles(r.model, r.ctrl)),
    )),
    Stage("observer, QP Hessian, simulation", (
        Entry("observer", analysis=lambda r: _observer(r.spec, r.model)),
        Entry("controllability", analysis=lambda r: to_json(controllability_report(r.model))),
        Entry("design_rank", check=lambda r: vd.check_design_rank(r.ctrl)),
        Entry("nominal_stability", check=lambda r: _check_stability(r.analyses["poles"]),
              advice={"nominal_stability": "detune: lower M, raise lam or lengthen P "
                                           "(Chapter 4), and re-run"}),
        Entry("conditioning_check", check=lambda r: _check_conditioning(r.analyses["conditioning"]),
              advice={"conditioning": "use the recommended M of the decomposition (sec. 4.4.1) "
                                      "or the lam of eq. 4.11"}),
        Entry("naive_vs_exact", check=lambda r: _check_naive(r.analyses["poles"], r.model),
              advice={"naive_vs_exact": "trust the exact poles; do not judge this design by "
                                        "eigvals"}),
        Entry("step_noise", needs=("step_data",),
              analysis=lambda r: vd.step_noise(r.spec.plant.S, r.model.n[0]),
              check=lambda r: vd.check_step_noise(r.analyses["step_noise"]),
              checks=("step_data_noise",)),
        Entry("observer_stability", check=lambda r: _check_observer(r.analyses["observer"]),
              advice={"observer_stability": "choose an observer whose estimation error decays "
                                            "(eq. 5.20): [observer] kind = \"deadbeat\" places "
                                            "every error pole at 0"}),
        Entry("qp_hessian", analysis=lambda r: _hessian(r.spec, r.model, r.ctrl),
              check=lambda r: _check_hessian(r.analyses["qp_hessian"]),
              advice={"qp_hessian": "add a move weight lam > 0 (or shorten M): a semidefinite "
                                    "Hessian has no unique constrained move"}),
        Entry("constraints", needs=("constraints_table",),
              analysis=lambda r: {**r.spec.constraints, "enforced": False,
                                  "note": CONSTRAINTS_NOTE}),
        Entry("simulation", needs=("simulation",), analysis=_simulation_entry,
              check=_check_offset_entry,
              advice={"offset_free": "check the observer and the mismatch, or lengthen "
                                     "[simulation].steps if the loop is slow (internal "
                                     "instability is decided by the exact poles: "
                                     "internal_stability, analyses.whole_loop)"},
              skipped_advice={"offset_free": "to have it decided, make the design full rank "
                                             "first (lam > 0 or [controller].solve = \"pinv\", "
                                             "see design_rank) so the loop can be run"}),
        Entry("constraints_in_simulation", needs=("simulation", "constraints"),
              check=lambda r: None if r.res is None
              else _check_constraints(r.spec.constraints, r.res),
              advice={"constraints_in_simulation": "run 'workbench compare' (constrained "
                                                   "MPC-QP / MPC-LP) or relax the bounds"}),
        Entry("feedforward", needs=("feedforward",), analysis=_feedforward_entry),
    )),
    Stage("constrained MPC-QP / MPC-LP", (
        Entry("constrained", needs=("constraints",), guard="constrained",
              analysis=lambda r: _constrained_entry(r)["constrained"],
              check=lambda r: _check_constrained(r.analyses["constrained"]),
              guarded=skipped_record,
              advice={"constrained_stability": "check the visited sets with 'workbench "
                                               "compare', raise lam, shorten P or relax the "
                                               "output bounds"},
              skipped_advice={"constrained_stability": "to have it decided, make the "
                              "critical-region graph of sec. 7.3 smaller (its exploration "
                              "stops at a stated work budget of LPs): fewer moves (M), a "
                              "shorter P or fewer bounded predictions; meanwhile run "
                              "'workbench compare' to see the constrained loop"}),
        Entry("constrained_simulation", needs=("constraints",), guard="constrained",
              analysis=lambda r: _constrained_entry(r)["simulation"],
              check=lambda r: _check_constrained_simulation(r.analyses["constrained_simulation"]),
              advice={"constrained_simulation": "relax the bounds the loop hits, soften the "
                                                "output bounds, or detune; see "
                                                "analyses.constrained_simulation"}),
        Entry("lp", needs=("constraints_or_lp",), guard="constrained", analysis=_lp_entry,
              check=lambda r: _check_lp(r.analyses["lp"]),
              advice={"lp_stability": "avoid output rows whose vertex is unstable (usually "
                                      "y(k+1)): constraint window or softening (sec. 7.5)"},
              skipped_advice={"lp_stability": "to have it decided, make the C(sum(P), sum(M)) "
                              "vertex selections fewer (a shorter P or fewer moves M); "
                              "meanwhile run 'workbench compare' to see the MPC-LP in closed "
                              "loop"}),
        Entry("softening", needs=("output_bounds",), guard="constrained",
              analysis=lambda r: _softening(r.spec, r.ctrl),
              check=lambda r: _check_softening(r.analyses["softening"]),
              advice={"softening_sufficient": "do not soften (weight) the output bounds of "
                                              "these predictions; use a constraint window "
                                              "that skips them (sec. 7.5.1)"}),
    )),
    Stage("exact margins (ch. 6)", (
        Entry("robustness", guard="robustness", guarded=skipped_record_with_advice,
              analysis=lambda r: _robustness(r.spec, r.model, r.ctrl, r.skipped),
              check=lambda r: _check_robustness(r.analyses["robustness"]),
              advice={"internal_stability": "the observer or the true plant destabilises the "
                                            "loop: check analyses.observer and the plant's "
                                            "poles (an unstable plant needs an observer other "
                                            "than dmc)",
                      "robust_gain": "detune (lower M, raise lam) or use a fractional horizon "
                                     "alpha < 1 (Chapter 8) until both gain margins exceed the "
                                     "expected model error",
                      "robust_delay": "detune, or re-identify the dead time: one sample of "
                                      "error destabilises"},
              skipped_advice={"robust_gain": "see analyses.robustness for what the exact "
                                             "margins lacked",
                              "robust_delay": "see analyses.robustness for what the exact "
                                              "margins lacked"}),
        Entry("perturbation_bounds", guard="perturbation_bounds"),
    )),
    Stage("fractional horizon (ch. 8)", (
        Entry("fractional", needs=("fractional",),
              analysis=lambda r: _fractional(r.spec, _pair(r)),
              check=lambda r: _check_fractional(r.analyses["fractional"]),
              advice={"fractional_stability": "keep alpha below the exact alpha_max, or pick "
                                              "bounding controllers that are both stable"}),
        Entry("dynamic_tuning", needs=("eta",),
              analysis=lambda r: _dynamic_tuning(r.spec, r.model, _pair(r)),
              check=lambda r: _check_dynamic_tuning(r.analyses["dynamic_tuning"], r.spec),
              advice={"dynamic_tuning": "the tuned loop has not settled by the end of the run: "
                                        "lengthen [simulation].steps to tell slow from "
                                        "unstable; if it diverges, choose bounding controllers "
                                        "that are both stable under the mismatch (see "
                                        "analyses.fractional)"}),
        Entry("usl", needs=("fractional", "constraints"), guard="constrained", on_guard="drop",
              analysis=lambda r: _usl(r.spec, r.model, _pair(r)),
              check=lambda r: _check_usl(r.analyses["usl"]),
              advice={"usl_feasible": "Assumption 2 fails on those steps (even the slow "
                                      "controller violates a bound): relax the bounds or "
                                      "choose a slower bounding controller"}),
        Entry("mismatch", needs=("mismatch",),
              analysis=lambda r: {**r.spec.mismatch, "used_by": ["simulation", "offset_free"],
                                  "note": "the exact margins are under analyses.robustness"}),
    )),
    Stage("steady state, whole loop", (
        Entry("steady_state", guard="steady_state", guarded=skipped_record_with_advice,
              on_guard="check", lead=True,
              analysis=lambda r: _steady_state(r.spec, r.ctrl, r.res),
              check=lambda r: _check_steady_state(r.analyses["steady_state"]),
              checks=("steady_state_gain",)),
        Entry("whole_loop", guard="whole_loop", guarded=_whole_loop_guarded,
              analysis=lambda r: vd.whole_loop(r.spec, r.ctrl, r.analyses["observer"], r.noisy)),
    )),
)
"""The review, stage by stage: what runs when (``needs``), what judges it (``check``) and
what to do when it does not pass (``advice``).  Adding a check is adding an :class:`Entry`."""

REVIEW_STAGES = len(REGISTRY) + 1
"""Steps :func:`run` reports to its ``progress`` (``advance`` once per stage, and ``"done"``)."""

ADVICE, SKIPPED_ADVICE = advice_tables(REGISTRY)
"""One line per check on what to do when it warns or fails (the checklist's ``advice``),
and what to do to get a ``skipped`` (not decided) check decided -- both from the entries of
:data:`REGISTRY`; a check's own advice (tied to its reason) takes precedence."""


def run(spec: Spec, progress: Any = None) -> dict:
    """Build the model and controller of ``spec`` and run every available analysis
    (:data:`REGISTRY`, evaluated by :func:`workbench.app.review.registry.evaluate`).

    ``progress``: an object with ``advance(n, note)`` (:class:`workbench.app.progress.Progress`),
    advanced :data:`REVIEW_STAGES` times, naming the step that follows.
    """
    r = evaluate(REGISTRY, _start(spec), _finish, progress)
    return {**r.head, "size_guard": r.guard, "analyses": r.analyses, "checks": r.checks,
            "verdict": r.verdict}
