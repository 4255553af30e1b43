"""Exact gain and delay margins of a MIMO design (thesis sec. 6.4 per input channel).

The eq. 6.1 loop (:func:`workbench.analysis.loops.gain_family`) with the true plant
``theta_t = theta (I + diag(Delta k))`` -- plant input ``j`` scaled by
``1 + Delta k_j`` -- is affine in each ``Delta k_j``:

    A = A0 + sum_j Delta k_j [theta_j; (I - L H) theta_j] [-K_j, K_j]

(``theta_j`` the ``j``-th column of ``theta``, ``K_j`` the ``j``-th row of ``K``).

* **Per channel** (input ``j`` scaled, the others nominal): a rank-one family, whose
  crossings come from the rank-one pencil of :func:`workbench.analysis.margins.gain_margins`.
* **Simultaneous** (every input by the same ``1 + Delta k``): the rank-``nu`` family
  ``A0 + Delta k U1 V1`` (the Stein quadratic eigenvalue problem of
  :mod:`workbench.analysis.margins`).
* **Common extra delay** ``Delta d`` on every input: the true plant is ``(Phi,
  theta_Delta_d)`` with each output block's prediction rows shifted down by ``Delta d``
  (sec. 6.2.4), exact while the shifted step data obey the model's slow tail (checked,
  relative :data:`EXACT_TOL`); the margin is the largest ``Delta d`` such that the loop
  is stable for every ``0 .. Delta d`` (strict and marginal rules), a lower bound when
  the representable range ends first.

The true plant is the model (the eq. 6.1 route): the report first checks that the
model's step response reproduces the plant's (every channel, relative
:data:`EXACT_TOL`) and otherwise says the margins cannot be decided on this route.
Fixed poles on the unit circle are excluded and named as in the SISO margins
(:func:`workbench.analysis.margins.circle_modes`).  A dead-time shift ``d > 0`` is
handled as shift states (:mod:`workbench.model.deadtime`).
"""

from __future__ import annotations

import numpy as np

from workbench.analysis import loops
from workbench.analysis.margins import (
    CIRCLE_TOL,
    JORDAN_TOL,
    VERIFY_TOL,
    delay_margins,
    gain_margins,
    radius_apart,
    upper_half,
)
from workbench.base.errors import WorkbenchError
from workbench.base.spectra import DEFAULT_TOL, MARGINAL_TOL, verdict
from workbench.design.mpc import UnconstrainedMPC, undelayed_design
from workbench.model.plants import as_plant

__all__ = ["EXACT_TOL", "mimo_robustness_report", "common_delay_margin", "model_is_exact"]

EXACT_TOL = 1e-9
"""Relative (per channel, to its largest step coefficient) mismatch of step data called exact."""


def model_is_exact(model, plant, Ts: float, extra: int = 100) -> bool:
    """Whether the ``d = 0`` model's step response equals the plant's on every channel."""
    N = model.nx + extra
    S_m = model.step(N)
    S_p = np.asarray(plant.step(N, Ts), dtype=float).reshape(N, model.ny, model.nu)
    # per channel, relative to that channel's largest step coefficient (unit-free)
    scale = np.max(np.abs(S_p), axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    return bool(np.max(np.abs(S_m - S_p) / scale[None]) <= EXACT_TOL)


def _shifted_theta(model, dd: int) -> np.ndarray | None:
    """``theta`` with every block's prediction rows shifted down by ``dd``; None if inexact."""
    th = model.theta.copy()
    for j in range(model.ny):
        rows = model.prediction_rows(j)
        pred = th[rows].copy()
        th[rows] = np.vstack([np.zeros((dd, model.nu)), pred])[: pred.shape[0]]
    N = model.nx + dd + 2
    got = np.zeros((N, model.ny, model.nu))
    v = th.copy()
    for i in range(N):
        got[i] = model.H @ v
        v = model.Phi @ v
    ref = np.concatenate([np.zeros((dd, model.ny, model.nu)), model.markov(N)])[:N]
    if np.max(np.abs(got - ref)) > EXACT_TOL * max(1.0, float(np.max(np.abs(ref)))):
        return None
    return th


def common_delay_margin(ctrl: UnconstrainedMPC, L="dmc", *, max_delay: int | None = None,
                        tol: float = DEFAULT_TOL, marginal_tol: float = MARGINAL_TOL) -> dict:
    """Integer margin of a common extra delay on every input (module docstring).

    Returns
    -------
    dict
        ``strict`` / ``marginal`` (``None``: the nominal loop fails the rule), ``rho``
        and ``rho_rest`` per delay, ``excluded`` (fixed circle poles left out),
        ``checked`` (largest delay evaluated), ``lower_bound`` (stable up to the last
        representable delay), ``representable`` (largest delay eq. 6.1 represents).
    """
    ctrl = undelayed_design(ctrl)
    model = ctrl.model
    if max_delay is None:
        max_delay = max(model.n) + 1
    nom = loops.nominal_parts(ctrl, L, tol)
    base = loops.eq61_parts(ctrl, L, 0, None, None, tol, nom)
    stack = np.vstack([np.eye(model.nx), nom["ILH"]])
    KK = base["V1"]
    rhos, rests = [], []
    excluded = None
    representable = 0
    for dd in range(int(max_delay) + 1):
        th = _shifted_theta(model, dd)
        if th is None:
            break
        representable = dd
        U0 = stack @ (th - model.theta)
        if np.any(U0):
            fam = loops.affine_family(nom["A_nom"], nom["exact"], U0, KK, U0[:, :0], KK[:0], tol,
                                marginal_tol, "eq6.1", model.Ts, scale=nom["scale"],
                                A_norm=nom["A_norm"])
        else:
            fam = loops.affine_family(nom["A_nom"], nom["exact"], base["U1"], KK, base["U1"][:, :0],
                                KK[:0], tol, marginal_tol, "eq6.1", model.Ts,
                                scale=nom["scale"], A_norm=nom["A_norm"])
        excluded, rho_rest = radius_apart(fam, excluded, 0.0)
        rho = fam.spectral_radius(0.0)
        rhos.append(rho)
        rests.append(rho_rest)
        if verdict(rho_rest, marginal_tol) == "unstable":
            break
    strict, marginal, lower = delay_margins(rests, marginal_tol)
    return {"strict": strict, "marginal": marginal, "rho": rhos, "rho_rest": rests,
            "excluded": list(upper_half(excluded if excluded is not None else ())),
            "checked": len(rhos) - 1, "lower_bound": lower, "representable": representable}


STEIN_MAX_DIM = 24
"""Work cap of the simultaneous (all inputs) gain margin: its gain direction has rank
``nu``, so the crossings come from the Stein QEP of size ``2 m^2`` on the moving part of
dimension ``m`` (dense QZ, ``O(m^6)`` work).  Beyond ``m = 24`` (a pencil of 1152) the
margin is ``skipped`` with this reason, identically on every machine."""


def mimo_robustness_report(
    ctrl: UnconstrainedMPC,
    plant,
    observer="dmc",
    *,
    tol: float = DEFAULT_TOL,
    marginal_tol: float = MARGINAL_TOL,
    verify_tol: float = VERIFY_TOL,
) -> dict:
    """Per-channel and simultaneous gain margins and the common-delay margin (module docstring).

    Returns
    -------
    dict
        ``status`` (``"done"`` or ``"skipped"`` with ``reason``), ``route``, ``nominal``,
        ``channels`` (per input: ``gain_margin_up`` / ``_down`` (strict) and their
        ``_marginal`` variants, ``crossings`` with their ``slope`` ``d pole / d Delta k_j``,
        ``dominant_slopes`` (the critical nominal poles and their slopes,
        :attr:`~workbench.analysis.margins.GainMargins.dominant_slopes`), ``excluded``,
        ``method``, ``co_dim``), ``simultaneous``
        (the same keys), ``delay`` (:func:`common_delay_margin`) and ``tolerances``.
    """
    if not isinstance(ctrl, UnconstrainedMPC):
        raise WorkbenchError(f"ctrl: expected an UnconstrainedMPC, got {type(ctrl).__name__}")
    shift = list(ctrl.model.d)
    ctrl = undelayed_design(ctrl)
    model = ctrl.model
    plant = as_plant(plant)
    Ts = plant._resolve_Ts(model.Ts)
    tols = {"krylov_tol": tol, "marginal_tol": marginal_tol, "verify_tol": verify_tol,
            "circle_tol": CIRCLE_TOL, "jordan_tol": JORDAN_TOL, "exact_tol": EXACT_TOL}
    if plant.ny != model.ny or plant.nu != model.nu or not model_is_exact(model, plant, Ts):
        return {"status": "skipped", "tolerances": tols,
                "reason": "the MIMO margins are computed on the eq. 6.1 loop (true plant = "
                          "model); this model does not reproduce the plant's step response "
                          f"(relative {EXACT_TOL:g}): raise n or use slow = \"exact\""}
    nom = loops.nominal_parts(ctrl, observer, tol)
    parts = loops.eq61_parts(ctrl, observer, 0, None, None, tol, nom)

    def margins_of(U1, V1) -> dict:
        fam = loops.affine_family(parts["A_nom"], parts["exact"], parts["U0"], parts["V0"], U1, V1,
                            tol, marginal_tol, "eq6.1", model.Ts, scale=parts["scale"],
                            A_norm=parts["A_norm"])
        gm = gain_margins(fam, marginal_tol=marginal_tol, verify_tol=verify_tol)
        return {"gain_margin_up": gm.gain_margin_up, "gain_margin_down": gm.gain_margin_down,
                "gain_margin_up_marginal": gm.gain_margin_up_marginal,
                "gain_margin_down_marginal": gm.gain_margin_down_marginal,
                "crossings": [{"gain": c.gain, "pole": c.pole, "slope": c.slope}
                              for c in gm.crossings],
                "dominant_slopes": [{"pole": p, "slope": d} for p, d in gm.dominant_slopes],
                "excluded": list(gm.excluded), "defective": list(gm.defective),
                "nominal_radius": gm.nominal_radius, "rest_radius": gm.rest_radius,
                "method": gm.method, "co_dim": gm.co_dim}

    U1, V1 = parts["U1"], parts["V1"]
    channels = [margins_of(U1[:, [j]], V1[[j]]) for j in range(model.nu)]
    fam = loops.affine_family(parts["A_nom"], parts["exact"], parts["U0"], parts["V0"], U1, V1,
                        tol, marginal_tol, "eq6.1", model.Ts, scale=parts["scale"],
                        A_norm=parts["A_norm"])
    if model.nu > 1 and fam.co_dim > STEIN_MAX_DIM:
        simultaneous = {"status": "skipped", "co_dim": fam.co_dim,
                        "nominal_radius": fam.spectral_radius(0.0),
                        "reason": f"the all-inputs gain direction has rank {model.nu}, so its "
                                  "crossings need the Stein QEP of size 2 m^2 on the moving "
                                  f"part (m = {fam.co_dim} > STEIN_MAX_DIM = {STEIN_MAX_DIM}: "
                                  f"{2 * fam.co_dim ** 2} > {2 * STEIN_MAX_DIM ** 2}, a work "
                                  "cap); the per-channel margins are exact"}
    else:
        simultaneous = margins_of(U1, V1)
    delay = common_delay_margin(ctrl, observer, tol=tol, marginal_tol=marginal_tol)
    return {
        "status": "done", "route": "eq6.1", "dead_time_shift": shift,
        "nominal": fam.stability(0.0).to_dict(),
        "channels": channels, "simultaneous": simultaneous, "delay": delay,
        "method": {
            "loop": "eq. 6.1 augmented loop, true plant = model with input j scaled by "
                    "(1 + Delta k_j)",
            "channel": "rank-one family per input (zeros of G(z) - G(1/z) pencil)",
            "simultaneous": "rank-nu family (Stein quadratic eigenvalue problem, or the "
                            "pencil when nu = 1)",
            "delay": "exact spectral radius per common extra delay (prediction rows shifted, "
                     "sec. 6.2.4)",
        },
        "tolerances": tols,
    }


