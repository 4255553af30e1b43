"""Verdicts that override the others: a rank-deficient design, an internally unstable
whole loop, and noisy step data.

* :func:`check_design_rank` -- the stacked weighted matrix of eq. 4.9 must have full
  column rank (tolerance :data:`workbench.design.mpc.RANK_RULE`), else the
  gains ``K_mpc`` of eqs. 4.4-4.5 are amplified rounding and the design is a ``fail``;
* :func:`whole_loop` -- the spectral radius of the loop the simulation actually runs
  (true plant + observer + MPC, under ``[mismatch]``);
* :func:`dominate` -- an internally unstable whole loop turns every simulation that
  "passes" into a ``fail`` and says whether the run was long enough to show the
  divergence (:func:`steps_to_show`);
* :func:`step_noise` -- the noise level of measured step data (sec. 2.6), so that a
  noisy FIR is not replayed as plant dynamics.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from workbench.analysis.loops import observer_loop
from workbench.base.errors import WorkbenchError
from workbench.base.spectra import verdict
from workbench.base.tol import EPS
from workbench.design.mpc import RANK_RULE, UnconstrainedMPC
from workbench.estimation.observers import observer_gain
from workbench.identification.tail import fit_tail
from workbench.model.poles import closed_loop_poles

__all__ = ["NOISE_RTOL", "NOISE_MIN_POINTS", "NOISE_MAX_ORDER", "EPS",
           "check_design_rank", "check_step_noise",
           "dominate", "rank_skip_reason", "step_noise", "steps_to_show", "whole_loop"]

"""Unit roundoff: the level at which an unexcited unstable mode starts (rounding)."""

NOISE_RTOL = 1e-4
"""Step data are *noisy* when the noise estimate of their tail exceeds this fraction of
``max |S|``.  Replayed as plant dynamics, noise of relative size ``s`` moves the
simulated output by about ``s`` times the input travel; at ``1e-4`` that stays ten times
below the offset check's :data:`workbench.base.tol.OFFSET_FREE_RTOL` (``1e-3``)."""

NOISE_MIN_POINTS = 8
"""Fewest tail points (``S_{n+1} .. S_N``) the noise estimate uses; below it: skipped."""

NOISE_MAX_ORDER = 3
"""Highest slow-mode order fitted to the tail by the noise estimate (:func:`step_noise`)."""

#: Checks whose verdict comes from a closed-loop simulation.
SIMULATION_CHECKS = ("offset_free", "constraints_in_simulation", "constrained_simulation",
                     "dynamic_tuning", "usl_feasible")
#: Checks that call a loop of the controller on its model stable (poles / active sets).
MODEL_LOOP_CHECKS = ("constrained_stability", "lp_stability", "fractional_stability",
                     "softening_sufficient")
#: Checks of control laws other than K_mpc (MPC-LP, alpha-controllers of ch. 8): the
#: loop built with K_mpc decides them only when the observer error itself diverges.
OTHER_LAW_CHECKS = ("lp_stability", "fractional_stability", "dynamic_tuning", "usl_feasible")

#: Checks computed from the gains K_mpc (meaningless when design_rank fails).
GAIN_CHECKS = ("nominal_stability", "naive_vs_exact", "internal_stability", "robust_gain",
               "robust_delay")


def _g(x: float) -> str:
    return f"{x:.4g}"


# --------------------------------------------------------------------------- design rank
def check_design_rank(ctrl: UnconstrainedMPC) -> dict:
    """``design_rank``: full column rank of ``[Gamma_y^1/2 A; lam^1/2 I; gamma_s^1/2 A_s]``.

    ``fail`` when the numerical rank at :data:`RANK_RULE` is below ``sum(M)`` and the
    design solves it without truncation (``solve = "exact"``): ``A*`` of eq. 4.4 then
    divides by a singular value at rounding level.  A ``"pinv"`` design that truncates
    is the minimum-norm solution the user asked for: a pass that says so.
    """
    nM = int(sum(ctrl.M))
    r, rtol, ratio = ctrl.numerical_rank, ctrl.rank_rtol, ctrl.sigma_ratio
    if r is None or rtol is None:
        return {"id": "design_rank", "status": "skipped",
                "detail": "the design carries no rank decision (built outside "
                          "design.unconstrained)"}
    head = (f"stacked weighted matrix of eq. 4.9 ({nM} columns): numerical rank {r}, "
            f"sigma_min / sigma_max = {ratio:.3g}, tolerance rtol = {rtol:.3g} ({RANK_RULE})")
    if r >= nM:
        return {"id": "design_rank", "status": "pass", "detail": head + ": full rank"}
    if ctrl.solve == "pinv":
        return {"id": "design_rank", "status": "pass",
                "detail": head + f"; solve = 'pinv' keeps {ctrl.rank} singular values "
                                 f"(rcond {ctrl.rcond:.3g}): the minimum-norm moves"}
    kmax = float(np.max(np.abs(ctrl.K))) if ctrl.K.size else 0.0
    cond = 1.0 / ratio if ratio else float("inf")
    return {"id": "design_rank", "status": "fail",
            "detail": head + f": numerically rank deficient, and solve = 'exact' inverts "
                             "it without truncation, so K_mpc (max |K| = "
                             f"{kmax:.3g}) carries rounding amplified by up to "
                             f"sigma_max / sigma_min = {cond:.3g}: the double-precision gains, "
                             "their poles and any simulation with them are not meaningful",
            "advice": "give a move weight lam > 0 (the stacked matrix then has full rank), "
                      "or set [controller].solve = \"pinv\" (minimum-norm moves); for a "
                      "MIMO plant whose inputs act alike, also consider fewer inputs"}


def rank_skip_reason(ctrl: UnconstrainedMPC) -> str:
    """Why the simulation of a rank-deficient ``"exact"`` design is not run."""
    return (f"not run: the design is rank deficient (numerical rank {ctrl.numerical_rank} < "
            f"{sum(ctrl.M)} at rtol {ctrl.rank_rtol:.3g}, {RANK_RULE}; see design_rank), so "
            "its inputs would be rounding amplified by 1 / sigma_min")


# --------------------------------------------------------------------------- whole loop
def steps_to_show(rho: float, rtol: float) -> int | None:
    """Samples for an unexcited unstable mode to grow from rounding to ``rtol``.

    ``rho^k eps = rtol`` gives ``k = ln(rtol / eps) / ln(rho)`` (``None`` for
    ``rho <= 1``).  A run shorter than this cannot show the divergence.
    """
    if not (rho > 1.0) or not math.isfinite(rho):
        return None
    return int(math.ceil(math.log(rtol / EPS) / math.log(rho)))


def whole_loop(spec, ctrl: UnconstrainedMPC, observer_report: dict | None,
               model_is_plant: bool) -> dict:
    """The loop :func:`workbench.simulation.loop.simulate` runs: true plant + observer + MPC.

    ``model_is_plant`` (the simulation runs against the dual model itself): the
    separation principle gives the poles exactly as the controller poles of eq. 4.6
    and the observer's estimation-error poles of eq. 5.20 (mismatch, if any, excluded:
    then not decided).  Otherwise :func:`workbench.analysis.loops.observer_loop` on
    ``[plant]`` with the ``[mismatch]`` gain and delay (SISO).
    """

    mm = spec.mismatch or {"gain": 0.0, "delay": 0}
    kind = spec.observer["kind"]
    base: dict[str, Any] = {"observer": kind, "mismatch": {"gain": mm["gain"],
                                                           "delay": mm["delay"]}}
    if model_is_plant:
        if mm["gain"] or mm["delay"]:
            return {**base, "status": "skipped",
                    "reason": "the simulation runs against the dual model with a mismatch; "
                              "its loop is not the separation of controller and observer"}
        if not observer_report or "spectral_radius" not in observer_report:
            return {**base, "status": "skipped",
                    "reason": "no estimation-error poles for this observer"}
        pr = closed_loop_poles(ctrl.model, ctrl.K)
        rho = max(pr.spectral_radius, float(observer_report["spectral_radius"]))
        return {**base, "status": "done", "spectral_radius": rho,
                "verdict": verdict(rho, pr.marginal_tol), "marginal_tol": pr.marginal_tol,
                "method": "plant = dual model: controller poles (eq. 4.6) and observer "
                          "error poles (eq. 5.20), separation principle"}
    if not spec.siso:
        return {**base, "status": "skipped",
                "reason": "the whole-loop helper (analysis.loops.observer_loop) is SISO"}
    if kind in ("dmc", "none"):
        L = None if kind == "none" else "dmc"
    else:
        L = observer_gain(ctrl.model, kind, **spec.observer["params"])
    try:
        with np.errstate(all="ignore"):
            lp = observer_loop(ctrl, spec.plant, L, gain=mm["gain"], delay=mm["delay"])
    except WorkbenchError as exc:
        return {**base, "status": "skipped", "reason": f"not decided: {exc}"}
    rho = lp.spectral_radius
    if not math.isfinite(rho):
        return {**base, "status": "skipped", "reason": "the loop matrix is not finite"}
    return {**base, "status": "done", "spectral_radius": rho, "verdict": lp.verdict,
            "marginal_tol": lp.marginal_tol,
            "method": f"analysis.loops.observer_loop ({lp.method}): true plant of [plant] "
                      "(minimal ZOH realisation) + observer + MPC under [mismatch]"}


def _unstable_source(loop: dict | None, internal: dict | None) -> tuple[float, str] | None:
    """``(rho, where)`` of an internally unstable whole loop, or None.

    The simulated loop (``loop``, under ``[mismatch]``) decides when it was computed;
    the nominal ``internal_stability`` loop only when it was not.
    """
    if loop and loop.get("status") == "done":
        if loop["verdict"] == "unstable":
            return float(loop["spectral_radius"]), "analyses.whole_loop: " + loop["method"]
        return None
    if internal and internal.get("verdict") == "unstable":
        return (float(internal["spectral_radius"]),
                "internal_stability: true plant + observer + MPC at nominal conditions")
    return None


def dominate(checks: list[dict], loop: dict | None, internal: dict | None, steps: int | None,
             rtol: float, observer_unstable: bool = False) -> tuple[list[dict], dict]:
    """Internal instability overrides: no simulation passes, no model-loop analysis is
    called stable, when the whole loop is internally unstable.

    ``loop`` is :func:`whole_loop` (the simulated loop, under ``[mismatch]``),
    ``internal`` the ``nominal`` entry of the robustness analysis (``spectral_radius``,
    ``verdict``; the loop at nominal conditions), ``steps`` the simulated run length,
    ``observer_unstable`` whether the estimation error itself diverges (eq. 5.20): only
    then does the instability of the loop built with ``K_mpc`` decide the checks of
    other control laws (:data:`OTHER_LAW_CHECKS`: MPC-LP, alpha-controllers) too.
    Returns the amended checks and the overall ``verdict`` of the review
    (``status`` fail / warn / pass and its ``reason``).
    """
    rank_fail = any(c["id"] == "design_rank" and c["status"] == "fail" for c in checks)
    if rank_fail:
        for c in checks:
            if c["id"] in GAIN_CHECKS:
                c["detail"] += (" (not meaningful: computed from gains double precision "
                                "cannot resolve; the design is numerically rank deficient, "
                                "see design_rank)")
    src = _unstable_source(loop, internal)
    if src is not None:
        rho, where = src
        need = steps_to_show(rho, rtol) if math.isfinite(rho) else None
        head = (f"the whole loop is internally unstable (rho = {_g(rho)}, {where})")
        for c in checks:
            if c["id"] in OTHER_LAW_CHECKS and not observer_unstable:
                c["detail"] += (f" ({head} with K_mpc; this check's control law is "
                                "another, whose own whole loop is not analysed)")
            elif c["id"] in SIMULATION_CHECKS and c["status"] == "skipped":
                c["detail"] += f" ({head})"  # not run: nothing to overrule
            elif c["id"] in SIMULATION_CHECKS:
                if steps is not None and need is not None and steps < need:
                    why = (f"; this {steps}-step run is shorter than the ~{need} steps the "
                           f"unstable mode needs to grow from rounding (eps) to {rtol:g} "
                           f"(k ~ ln({rtol:g} / eps) / ln rho), so it cannot show the "
                           "divergence")
                else:
                    why = ("; the run does not show the divergence (the unstable mode is "
                           "not yet excited above rounding), but a longer run or any "
                           "disturbance will")
                if c["status"] != "fail":
                    c["status"] = "fail"
                    c["detail"] = f"not a pass: {head}{why}. The run: {c['detail']}"
                    c["advice"] = ("stabilise the whole loop first (see internal_stability / "
                                   "analyses.whole_loop): a stable observer for this plant, "
                                   "or detune")
                else:
                    c["detail"] += f" ({head})"
            elif c["id"] in MODEL_LOOP_CHECKS and c["status"] != "fail":
                c["status"] = "fail"
                c["detail"] = (f"{head}, so the constrained loop is too; the analysis below "
                               f"is of the controller on its model only: {c['detail']}")
                c["advice"] = "stabilise the whole loop first (see internal_stability)"
            elif c["id"] == "nominal_stability" and c["status"] != "fail":
                c["detail"] += (" (the controller on its model only; the whole loop is "
                                "internally unstable: see internal_stability)")
        return checks, {"status": "fail", "reason": head}
    if loop and loop.get("status") == "done" and loop["verdict"] == "stable":
        for c in checks:
            if c["id"] == "offset_free" and c["status"] == "fail" and "looks unstable" in \
                    c["detail"]:
                c["status"] = "warn"
                c["detail"] = c["detail"].replace(
                    "the loop looks unstable",
                    f"yet the whole loop is stable (rho = {_g(loop['spectral_radius'])}, "
                    "analyses.whole_loop): a slow transient or a late setpoint / disturbance "
                    "change, not instability")
    elif loop and loop.get("status") == "skipped":
        for c in checks:
            if c["id"] == "offset_free" and "looks unstable" in c["detail"]:
                c["detail"] += (f" (a simulation finding only: the whole loop's poles were not "
                                f"computed -- {loop['reason']})")
    worst = "pass"
    for c in checks:
        if c["status"] == "fail":
            return checks, {"status": "fail", "reason": f"{c['id']} fails"}
        if c["status"] == "warn":
            worst = "warn"
    reason = ("every decided check passes" if worst == "pass"
              else "no check fails; some warn")
    undecided = sum(c["status"] == "skipped" for c in checks)
    if undecided:
        reason += f" ({undecided} not decided: skipped)"
    return checks, {"status": worst, "reason": reason}


# --------------------------------------------------------------------------- step data
def step_noise(S: np.ndarray, n: int) -> dict:
    """Noise level of measured step data, from the tail ``S_{n+1} .. S_N`` (sec. 2.6).

    Rule: for each slow-mode order ``q = 1 .. NOISE_MAX_ORDER`` the tail supports,
    ``e_q`` is the output error of the order-``q`` equation-error fit
    (:func:`workbench.identification.tail.fit_tail`); its second differences remove
    the smooth model error that remains, and white noise of standard deviation
    ``sigma`` has ``var(Delta^2 e) = 6 sigma^2``.  The estimate is
    ``sigma = min_q rms(Delta^2 e_q) / sqrt(6)`` (the order that explains the clean
    tail leaves only the noise), and the data are noisy when
    ``sigma > NOISE_RTOL * max |S|``.
    """

    S = np.asarray(S, dtype=float).ravel()
    base = {"rule": f"sigma = min over orders q = 1..{NOISE_MAX_ORDER} of rms(Delta^2 e_q) / "
                    "sqrt(6), e_q the output error of the order-q tail fit; noisy when "
                    f"sigma > {NOISE_RTOL:g} max|S|", "rtol": NOISE_RTOL}
    tail = S.size - n
    if tail < NOISE_MIN_POINTS:
        return {**base, "status": "skipped",
                "reason": f"only {max(tail, 0)} tail points S_(n+1) .. S_N (need "
                          f">= {NOISE_MIN_POINTS})"}
    per_order: dict[int, float] = {}
    errors = []
    for q in range(1, NOISE_MAX_ORDER + 1):
        try:
            with np.errstate(all="ignore"):
                fit = fit_tail(S, n, q, "ee", S.size)
            d2 = np.diff(np.asarray(fit.residuals(), dtype=float), 2)
        except WorkbenchError as exc:
            errors.append(f"order {q}: {exc}")
            continue
        if d2.size and np.all(np.isfinite(d2)):
            per_order[q] = float(np.sqrt(np.mean(d2 ** 2)) / math.sqrt(6.0))
    if not per_order:
        return {**base, "status": "skipped",
                "reason": "no tail fit: " + "; ".join(errors)}
    q_best = min(per_order, key=per_order.__getitem__)
    sigma = per_order[q_best]
    scale = float(np.max(np.abs(S)))
    rel = sigma / scale if scale > 0 else 0.0
    return {**base, "status": "done", "sigma": sigma, "relative": rel, "scale": scale,
            "points": int(tail), "order": q_best,
            "per_order": [{"order": q, "sigma": v} for q, v in per_order.items()],
            "noisy": bool(rel > NOISE_RTOL)}


def check_step_noise(noise: dict) -> dict:
    """``step_data_noise``: pass (clean), warn (noisy: the simulation uses the model)."""
    if noise["status"] != "done":
        return {"id": "step_data_noise", "status": "skipped",
                "detail": f"noise level not estimated: {noise['reason']}"}
    head = (f"tail noise sigma = {noise['sigma']:.3g} ({100 * noise['relative']:.3g} % of "
            f"max|S|, {noise['points']} tail points, order-{noise['order']} fit; "
            f"{noise['rule']})")
    if not noise["noisy"]:
        return {"id": "step_data_noise", "status": "pass", "detail": head}
    return {"id": "step_data_noise", "status": "warn",
            "detail": "the step data are noisy: " + head + ". The simulation runs against the "
                      "dual model (its fitted slow tail), not the raw noisy FIR, which would "
                      "replay the noise as plant dynamics; the model's first n + 1 "
                      "coefficients still carry the noise",
            "advice": "average repeated step tests or fit the slow model ([model].slow = "
                      "{fit = 1}); judge offset and stability by the exact checks, not by a "
                      "replay of the noisy data"}
