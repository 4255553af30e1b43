"""Chapter 7 claims (constrained MPC, sec. 7.4): Theorem 7.1 on MPC-LP.

``thm7.1``: "The output constrained MPC-LP system is closed loop stable if the
corresponding MPC-QP system is unconstrained stable."

What is checked
---------------
For every design tried, every full-rank selection of ``nM = sum(M)`` output
prediction rows (an LP vertex of output constraints, eq. 7.11) gives the loop
``Phi - theta K^LP`` with ``K^LP = C^T G_a^-1 Phi_p,a`` (eq. 7.13,
:func:`workbench.analysis.lp.lp_gain`); its exact spectral radius
(:func:`workbench.analysis.lp.selections`, the Krylov decomposition of
:func:`workbench.model.poles.closed_loop_poles`) is compared with the premise,
the exact radius of the unconstrained MPC-QP loop ``Phi - theta K_mpc``.  Two
readings of "the corresponding MPC-QP":

* ``lam0`` (primary): the QP with the same ``P``, ``M`` and ``lam = 0`` -- the
  setting of eq. 7.15 and of the proof;
* ``same_lam``: the QP with the case's own ``lam`` (``K^LP`` does not depend on
  ``lam``; only the premise changes).

Systems: the sec. 7.3.1 example (1/((s+1)(3s+1)(5s+1)), Ts = 1, n = 8, P = 8,
M = 3, lam = 0) and the sec. 7.3.2 / Fig. 7.1 plant (e^-0.06s/(s+1), Ts = 0.1,
n = 5, P = 5, M = 1, for which an LP vertex is a single active row) with a grid
of ``(P, M)``; the thesis systems of :func:`studies.claims.framework.thesis_systems`
on the same grid; and ``n_random`` seeded random plants
(:func:`studies.claims.framework.random_system`: stable for even, unstable for
odd index), each with two drawn ``(P, M, lam)``.

Why the proof fails
-------------------
Eq. 7.15 is an identity (checked in 40-digit arithmetic, evidence ``eq7_15``), so
``Phi - theta K^LP = (Phi - theta K_mpc) + theta C^T P_a G_b^T S^-1
(Phi_p,b - G_b G_a^-1 Phi_p,a)`` with ``S = I + G_b P_a G_b^T`` (the proof's second
line; its ``theta`` is missing in the OCR).  The proof then applies 7.14 -- the inactive
constraints, a componentwise inequality ``(Phi_p,b - G_b G_a^-1 Phi_p,a) X(k) <
const`` valid only where the vertex is optimal -- to this *state-feedback*
term and replaces it by a constant.  Premultiplying a componentwise inequality
by a matrix with entries of both signs does not preserve it, and even a valid
upper bound does not make a linear function of ``X(k)`` constant: the term
``theta (K_mpc - K^LP) X(k)`` is part of the closed-loop matrix, whose
eigenvalues (those of ``Phi - theta K^LP``, not of ``Phi - theta K_mpc``) decide
stability.

A structural family of counterexamples: in a SISO selection that contains the
first non-zero prediction row (``y(k+1)`` without dead time; that row of ``A`` is
``[S_1, 0, .., 0]``) the first move is fixed by that row alone,
``du(k) = (b - x_2(k)) / S_1``, whatever the other rows are.  That is one-step
output deadbeat control; it cancels the sampled plant's zeros, so it is unstable
whenever the sampled plant has a zero outside the unit circle
(:func:`workbench.analysis.lp.model_zeros`; both sec. 7.3 plants have one, and
for the Fig. 7.1 plant this vertex is the unstable ``y(k+1)`` structure the
thesis itself reports in sec. 7.3.2).  The random
systems also give unstable selections without that row.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from studies.cases import THIRD_ORDER
from studies.claims.framework import (
    Case,
    ClaimResult,
    claim,
    fmt,
    public,
    random_system,
    thesis_systems,
)
from workbench import design
from workbench.analysis import lp
from workbench.base.errors import WorkbenchError
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.model.poles import closed_loop_poles

__all__ = [
    "THESIS_GRID",
    "LAMS",
    "RANDOM_LAMS",
    "recheck_thm7_1",
]

THESIS_GRID: tuple[tuple[int, int], ...] = ((5, 1), (8, 2), (8, 3), (10, 3))
"""``(P, M)`` tried on every thesis system (plus each system's own setting)."""

LAMS: tuple[float, ...] = (0.0, 0.1, 1.0)
"""``lam`` of the ``same_lam`` premise on the thesis systems."""

RANDOM_LAMS: tuple[float, ...] = (0.0, 0.01, 0.1, 1.0)
"""``lam`` drawn for the random systems."""

RANDOM_P_MAX = 12
"""Largest prediction horizon drawn for the random systems (``P`` in ``M .. 12``)."""

def _category(poles: np.ndarray) -> str:
    rho = float(np.max(np.abs(poles))) if np.size(poles) else 0.0
    if rho < 1 - 1e-12:
        return "stable"
    return "marginal" if rho <= 1 + 1e-12 else "unstable"


def _grid(own: tuple[int, int] | None = None) -> tuple[tuple[int, int, tuple[float, ...]], ...]:
    pm = list(THESIS_GRID)
    if own is not None and own not in pm:
        pm.insert(0, own)
    return tuple((P, M, LAMS) for P, M in pm)


def _ch7_cases() -> list[Case]:
    """The two sec. 7.3 plants (case descriptions as in the thesis)."""
    third = THIRD_ORDER
    fig71 = plants.tf([1.0], [1.0, 1.0], delay=0.06, Ts=0.1)
    out = []
    for name, source, plant, n, own, doc in (
        ("sec7.3.1", "sec. 7.3.1 example (also the stated setting P = 8, M = 3, lam = 0)",
         third, 8, (8, 3),
         {"kind": "tf", "num": [1.0], "den": [15.0, 23.0, 9.0, 1.0], "delay": 0.0, "Ts": 1.0,
          "process": "1/((s+1)(3s+1)(5s+1))", "slow": "exact"}),
        ("sec7.3.2", "sec. 7.3.2 / Fig. 7.1 (M = 1, P = 5: a vertex is one active row)",
         fig71, 5, (5, 1),
         {"kind": "tf", "num": [1.0], "den": [1.0, 1.0], "delay": 0.06, "Ts": 0.1,
          "process": "e^(-0.06 s)/(s+1)", "slow": "exact",
          "note": "n not stated; exact model with n = 5"}),
    ):
        model = DualModel.exact(plant, n)
        poles = np.asarray(plant.discrete_poles(plant.Ts)[0], dtype=complex)
        out.append(Case(name, source, model, doc, _category(poles), A2=np.poly(poles).real,
                        settings=_grid(own)))
    return out


def _thesis_cases() -> list[Case]:
    out = _ch7_cases()
    for s in thesis_systems():
        out.append(Case(s.name, s.source, s.model, dict(s.plant), s.category,
                        A2=np.asarray(s.A2, float), settings=_grid()))
    return out


# ----------------------------------------------------------------------------- one design
def _evaluate(case: Case, P: int, M: int, lams: Sequence[float],
              exact: bool = True) -> dict[str, Any]:
    """Every output selection of one design and the premise for each ``lam``."""
    model = case.model
    try:
        ctrl0 = design.unconstrained(model, P, M, 0.0)
    except WorkbenchError as exc:
        return {"system": case.name, "P": P, "M": M, "skipped": str(exc)}
    sel = lp.selections(ctrl0)
    qp = {0.0: (sel.unconstrained_rho, sel.unconstrained_verdict)}
    for lam in lams:
        if lam not in qp:
            pr = closed_loop_poles(model, design.unconstrained(model, P, M, lam).K)
            qp[lam] = (pr.spectral_radius, pr.verdict)
    first = lp.first_move_rows(ctrl0)
    bad = [i for i, v in enumerate(sel.verdicts) if v != "stable"]
    beyond = [i for i in bad if not set(first) & set(int(j) for j in sel.combos[i])]
    w = sel.worst_index
    row: dict[str, Any] = {
        "system": case.name, "category": case.category, "n": model.n[0], "P": P, "M": M,
        "selections": len(sel), "rejected_singular": sel.rejected,
        "stable": sel.count("stable"), "marginal": sel.count("marginal"),
        "unstable": sel.count("unstable"),
        "max_rho": float(sel.rho[w]) if w is not None else None,
        "max_rho_naive": float(sel.rho_naive[w]) if w is not None else None,
        "worst": sel.selection_labels(w) if w is not None else [],
        "not_stable_without_first_move_row": len(beyond),
        "qp": {f"{lam:g}": {"rho": r, "verdict": v} for lam, (r, v) in qp.items()},
        "check_deviation": sel.check_deviation,
    }
    if w is not None:
        eq = lp.eq7_15_residual(ctrl0, [int(j) for j in sel.combos[w]], exact=exact)
        row["eq7_15_residual"] = eq.residual
        row["eq7_15_exact_residual"] = eq.exact_residual
        row["cond_Ga_worst"] = eq.cond
        row["lemma_printed_conformable"] = eq.lemma_printed_conformable
        row["lemma_printed_residual"] = eq.lemma_printed_residual
    if sum(ctrl0.P) == sum(ctrl0.M):
        K_all = lp.lp_gain(ctrl0, list(range(sum(ctrl0.P))))
        row["P_eq_M_residual"] = float(np.max(np.abs(K_all - ctrl0.K))
                                       / max(float(np.max(np.abs(ctrl0.K))), 1e-300))
    row["_sel"] = sel
    row["_ctrl"] = ctrl0
    row["_bad"] = bad
    row["_beyond"] = beyond
    row["_first"] = first
    return row


def _violations(row: Mapping[str, Any], lam: float) -> bool:
    key = f"{lam:g}"
    return ("skipped" not in row and row["qp"][key]["verdict"] == "stable"
            and bool(row["_bad"]))



# ----------------------------------------------------------------------------- counterexample
def _counterexample(case: Case, row: Mapping[str, Any], index: int | None = None,
                    lam: float = 0.0) -> dict[str, Any]:
    """Everything needed to re-run one violating selection (:func:`recheck_thm7_1`)."""
    sel: lp.LPSelections = row["_sel"]
    ctrl = row["_ctrl"]
    model = case.model
    if index is None:
        index = sel.worst_index
    rows = [int(j) for j in sel.combos[index]]
    K = lp.lp_gain(ctrl, rows)
    pr = closed_loop_poles(model, K)
    qp_ctrl = ctrl if lam == 0.0 else design.unconstrained(model, row["P"], row["M"], lam)
    pq = closed_loop_poles(model, qp_ctrl.K)
    eq = lp.eq7_15_residual(ctrl, rows)
    # the matrix the proof multiplies inequality 7.14 by: theta C^T P_a G_b^T S^-1
    A = ctrl.A
    rest = [i for i in range(A.shape[0]) if i not in rows]
    Ga, Gb = A[rows], A[rest]
    Pa = np.linalg.inv(Ga.T @ Ga)
    S = np.eye(len(rest)) + Gb @ Pa @ Gb.T
    Cm = design.first_move_selector(ctrl.M, model.nu)
    Mproof = model.theta @ Cm @ Pa @ Gb.T @ np.linalg.inv(S) if rest else np.zeros((model.nx, 0))
    corr = model.theta @ (ctrl.K - K)
    first = set(row["_first"])
    out: dict[str, Any] = {
        "system": case.name, "source": case.source, "category": case.category,
        "plant": case.plant,
        "model": {"n": model.n[0], "nx": model.nx, "r": model.r[0],
                  "theta": model.theta.ravel(), "A2": case.A2,
                  "note": "rebuild: DualModel.from_step(theta, n, r)"},
        "P": row["P"], "M": row["M"], "lam_lp": "any (K^LP does not depend on lam)",
        "lam_premise": lam,
        "rows": rows, "labels": sel.selection_labels(index),
        "contains_first_move_row": bool(first & set(rows)),
        "K_LP": K.ravel(),
        "rho_lp": pr.spectral_radius, "rho_lp_naive": pr.spectral_radius_naive,
        "dominant_pole_lp": pr.dominant, "verdict_lp": pr.verdict,
        "rho_qp": pq.spectral_radius, "rho_qp_naive": pq.spectral_radius_naive,
        "dominant_pole_qp": pq.dominant, "verdict_qp": pq.verdict,
        "eq7_15_residual": eq.residual, "eq7_15_exact_residual": eq.exact_residual,
        "proof": {
            "correction_term_norm_||theta(K_mpc - K_LP)||_2": float(np.linalg.norm(corr, 2)),
            "matrix_applied_to_7.14_min_entry": float(Mproof.min()) if Mproof.size else 0.0,
            "matrix_applied_to_7.14_max_entry": float(Mproof.max()) if Mproof.size else 0.0,
            "note": "theta C^T P_a G_b^T S^-1 has entries of both signs, so 7.14 (a "
                    "componentwise inequality) does not carry through it; and the term it "
                    "multiplies is linear in X(k), not a constant",
        },
        "rerun": "from studies.claims.ch7 import recheck_thm7_1; "
                 "recheck_thm7_1(counterexample)",
    }
    if out["contains_first_move_row"]:
        z = lp.model_zeros(model)
        out["sampled_plant_zeros"] = z
        out["max_abs_sampled_zero"] = float(np.max(np.abs(z))) if z.size else 0.0
        out["first_move_row_note"] = (
            "the selection contains the row involving du(k) alone, so du(k) = (b - x_2)/S_1: "
            "one-step output deadbeat, whose closed loop cancels the sampled plant's zeros "
            "(workbench.analysis.lp.model_zeros)")
    return out


def recheck_thm7_1(counterexample: Mapping[str, Any]) -> dict[str, Any]:
    """Re-run a ``thm7.1`` counterexample from its evidence alone.

    Rebuilds the dual model with ``DualModel.from_step(theta, n, r)`` (the stored
    ``theta`` holds ``S_1 .. S_(n+1)``, ``r`` the last row of ``Phi``), designs the
    unconstrained MPC with the stored ``P``, ``M`` and ``lam_premise``, forms
    ``K^LP`` of the stored rows (eq. 7.13) and recomputes both exact spectral
    radii.

    Parameters
    ----------
    counterexample : mapping
        ``evidence["counterexample"]`` of ``thm7.1`` (a ``results.json`` entry or the
        :class:`~studies.claims.framework.ClaimResult` evidence).

    Returns
    -------
    dict
        ``rho_lp``, ``rho_lp_naive``, ``rho_qp``, ``verdict_lp``, ``verdict_qp``,
        ``K_LP_deviation`` (from the stored gain) and ``violated`` (premise true,
        LP selection not stable).
    """
    if not isinstance(counterexample, Mapping):
        raise WorkbenchError(
            f"counterexample: expected a mapping (evidence['counterexample'] of thm7.1), got "
            f"{type(counterexample).__name__}")
    for key in ("model", "P", "M", "rows"):
        if key not in counterexample:
            raise WorkbenchError(f"counterexample: missing key {key!r}")
    mdl = counterexample["model"]
    try:
        n = int(mdl["n"])
        r = np.asarray(mdl["r"], dtype=float)
        theta = np.asarray(mdl["theta"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise WorkbenchError("counterexample.model: expected 'n', 'r' and 'theta'") from exc
    model = DualModel.from_step(theta, n, r)
    lam = float(counterexample.get("lam_premise", 0.0))
    P, M = counterexample["P"], counterexample["M"]
    ctrl0 = design.unconstrained(model, P, M, 0.0)
    ctrl = ctrl0 if lam == 0.0 else design.unconstrained(model, P, M, lam)
    K = lp.lp_gain(ctrl0, [int(i) for i in counterexample["rows"]])
    pr = closed_loop_poles(model, K)
    pq = closed_loop_poles(model, ctrl.K)
    dev = None
    if "K_LP" in counterexample:
        dev = float(np.max(np.abs(K.ravel() - np.asarray(counterexample["K_LP"], float))))
    return {
        "rho_lp": pr.spectral_radius, "rho_lp_naive": pr.spectral_radius_naive,
        "rho_qp": pq.spectral_radius, "verdict_lp": pr.verdict, "verdict_qp": pq.verdict,
        "K_LP_deviation": dev,
        "violated": pq.verdict == "stable" and pr.verdict != "stable",
    }


# ----------------------------------------------------------------------------- the claim
def _reading(rows: Sequence[Mapping[str, Any]], cases: Mapping[str, Case],
             lam_of) -> dict[str, Any]:
    done = [r for r in rows if "skipped" not in r]
    prem = [r for r in done if r["qp"][f"{lam_of(r):g}"]["verdict"] == "stable"]
    viol = [r for r in prem if r["_bad"]]
    return {
        "cases": len(done),
        "premise_true": len(prem),
        "violated": len(viol),
        "violated_stable_plants": sum(1 for r in viol if cases[r["system"]].category == "stable"),
        "violated_unstable_plants": sum(1 for r in viol
                                        if cases[r["system"]].category == "unstable"),
        "violated_beyond_first_move_row": sum(1 for r in viol if r["_beyond"]),
        "violating_systems": sorted({r["system"] for r in viol}),
        "max_rho_given_premise": max((r["max_rho"] for r in prem if r["max_rho"] is not None),
                                     default=None),
        "selections_given_premise": sum(r["selections"] for r in prem),
        "not_stable_selections_given_premise": sum(len(r["_bad"]) for r in prem),
    }



@claim(
    "thm7.1",
    source="sec. 7.4.2 (OCR lines ~3560-3600), Theorem 7.1, its proof and eq. 7.15",
    statement="The output constrained MPC-LP system is closed loop stable if the corresponding "
              "MPC-QP system is unconstrained stable.",
)
def _check_thm7_1(rng: np.random.Generator, n_random: int) -> ClaimResult:
    thesis = _thesis_cases()
    by_name: dict[str, Case] = {c.name: c for c in thesis}
    rows: list[dict[str, Any]] = []
    ch7 = {c.name for c in thesis[:2]}
    for c in thesis:
        for P, M, lams in c.settings:
            r = _evaluate(c, P, M, lams, exact=c.name in ch7)
            r["lam"] = 0.0
            rows.append(r)
    rand_rows: list[dict[str, Any]] = []
    rand_cats: dict[str, int] = {}
    for i in range(n_random):
        s = random_system(rng, i)
        c = Case(s.name, s.source, s.model, dict(s.plant), s.category,
                 A2=np.asarray(s.A2, float))
        by_name[c.name] = c
        rand_cats[c.category] = rand_cats.get(c.category, 0) + 1
        for _ in range(2):
            M = int(rng.integers(1, 4))
            P = int(rng.integers(M, RANDOM_P_MAX + 1))
            lam = float(RANDOM_LAMS[int(rng.integers(len(RANDOM_LAMS)))])
            r = _evaluate(c, P, M, (lam,), exact=False)
            r["lam"] = lam
            rand_rows.append(r)
    every = rows + rand_rows
    done = [r for r in every if "skipped" not in r]

    def lam0(_r):
        return 0.0

    def same(r):
        return r["lam"]

    thesis_lams = [(r, lam) for r in rows if "skipped" not in r for lam in LAMS]
    same_thesis = [r for r, lam in thesis_lams
                   if r["qp"][f"{lam:g}"]["verdict"] == "stable" and r["_bad"]]
    stats = {
        "lam0": {"thesis": _reading(rows, by_name, lam0),
                 "random": _reading(rand_rows, by_name, lam0)},
        "same_lam": {
            "thesis": {"cases": len(thesis_lams),
                       "premise_true": sum(1 for r, lam in thesis_lams
                                           if r["qp"][f"{lam:g}"]["verdict"] == "stable"),
                       "violated": len(same_thesis)},
            "random": _reading(rand_rows, by_name, same),
        },
    }
    eq_rows = [r for r in done if "eq7_15_residual" in r]
    eq_res = [r["eq7_15_residual"] for r in eq_rows]
    eq_ex = [r["eq7_15_exact_residual"] for r in eq_rows
             if r["eq7_15_exact_residual"] is not None]
    eq_bad = [public(r) for r in eq_rows if r["eq7_15_exact_residual"] is not None
              and r["eq7_15_exact_residual"] >= lp.EXACT_TOL]
    pm_res = [r["P_eq_M_residual"] for r in done if "P_eq_M_residual" in r]
    conf = [r for r in done if r.get("lemma_printed_conformable")]
    dev = max((r["check_deviation"] for r in done), default=0.0)
    own = next(r for r in rows if r["system"] == "sec7.3.1" and (r["P"], r["M"]) == (8, 3))
    fig = next(r for r in rows if r["system"] == "sec7.3.2" and (r["P"], r["M"]) == (5, 1))
    sel_all = lp.selections(own["_ctrl"], kind="all")
    evidence: dict[str, Any] = {
        "method": "every full-rank selection of sum(M) output prediction rows (one side per "
                  "row; rank test sigma_min/sigma_max of the row-normalised G_a > "
                  f"{lp.RANK_RTOL:g}); K^LP = C^T G_a^-1 Phi_p,a (eq. 7.13); exact spectral "
                  "radius of Phi - theta K^LP from the Krylov decomposition of "
                  "workbench.model.poles.closed_loop_poles (batched; worst selection "
                  "re-run through closed_loop_poles), naive eigvals beside; verdict stable "
                  "if rho < 1 - 1e-8",
        "readings": {
            "lam0": "premise: the unconstrained MPC-QP with the same P, M and lam = 0 (eq. "
                    "7.15 and the proof are for lam = 0) is stable",
            "same_lam": "premise: the unconstrained MPC-QP with the case's own lam is stable "
                        "(K^LP does not depend on lam)",
        },
        "violation": "premise true and at least one output selection not stable (unstable or "
                     "marginal)",
        "thesis_grid": {"P_M": [list(pm) for pm in THESIS_GRID], "lam": list(LAMS)},
        "random_draws": {"per_system": 2, "M": [1, 3], "P": f"M..{RANDOM_P_MAX}",
                         "lam": list(RANDOM_LAMS),
                         "systems": {"count": n_random, "by_stability": rand_cats}},
        "thesis_cases": [public(r) for r in rows],
        "random_cases_worst": public(max(
            (r for r in rand_rows if "skipped" not in r and r["max_rho"] is not None),
            key=lambda r: r["max_rho"])) if any(
            "skipped" not in r and r["max_rho"] is not None for r in rand_rows) else None,
        "skipped": [public(r) for r in every if "skipped" in r],
        "stats": stats,
        "sec7.3.1_example": {k: own[k] for k in ("selections", "stable", "marginal",
                                                 "unstable", "max_rho", "worst", "qp")},
        "sec7.3.1_all_kinds": {"summary": sel_all.summary(),
                               "by_composition": sel_all.details()["by_composition"],
                               "note": "square mixes of du, u, y equations on [X; u(k-1)]; "
                                       "the thesis says mixed vertices keep the result for an "
                                       "open-loop stable plant (proof omitted)"},
        "eq7_15": {"cases": len(eq_rows), "exact_cases": len(eq_ex),
                   "max_exact_residual": max(eq_ex, default=None),
                   "exact_arithmetic": f"mpmath, {lp.EXACT_DPS} digits, on the same "
                                       "double-precision A and Phi_p (the sec. 7.3 designs "
                                       "and every counterexample)",
                   "max_double_residual": max(eq_res, default=0.0),
                   "max_double_residual_cond_below_1e4": max(
                       (r["eq7_15_residual"] for r in eq_rows if r["cond_Ga_worst"] < 1e4),
                       default=0.0),
                   "holds": not eq_bad, "failures": eq_bad[:3],
                   "lemma_printed_conformable_cases": len(conf),
                   "lemma_printed_max_residual": max((r["lemma_printed_residual"] for r in conf),
                                                     default=None),
                   "note": "eq. 7.15 as printed is an identity (lam = 0, worst selection of "
                           "each case); the lemma above it (G_b, G_b^T swapped) is only "
                           "conformable when G_b is square and is then wrong"},
        "remark_P_eq_M": {"cases": len(pm_res), "max_residual": max(pm_res, default=None),
                          "note": "P = M: all rows active, K^LP = K_mpc (lam = 0)"},
        "max_check_deviation": dev,
        "check_deviation_note": "batched exact radius vs closed_loop_poles on the worst and "
                                "first selection of each design; deviations of ~1e-8..1e-7 "
                                "occur only where both radii are rounding residue of a "
                                "nilpotent (deadbeat) restriction, rho ~ 1e-7",
        "thesis_proof_error": (
            "The proof's second line is eq. 7.15 rearranged (as the OCR has it, without the "
            "theta in front of C^T P_a G_b^T S^-1 [..] X, an input-sized vector added to a "
            "state). It then applies 7.14, a componentwise "
            "inequality on (Phi_p,b - G_b G_a^-1 Phi_p,a) X(k) that holds only where the "
            "vertex is optimal, through the matrix theta C^T P_a G_b^T S^-1 (entries of both "
            "signs, so the inequality is not preserved) and replaces the state-dependent term "
            "by a constant. It is not constant: theta (K_mpc - K^LP) X(k) is part of the "
            "state-feedback matrix, and the eigenvalues of Phi - theta K^LP, not of "
            "Phi - theta K_mpc, decide stability."),
    }
    viol0 = [r for r in every if _violations(r, 0.0)]
    # (row, premise lam) in priority order: the thesis's own example, then any lam = 0
    # violation (thesis grid first), then the same-lam readings
    ordered = ([(own, 0.0)] if _violations(own, 0.0) else []) + [(r, 0.0) for r in viol0]
    ordered += [(r, lam) for r, lam in thesis_lams
                if r["qp"][f"{lam:g}"]["verdict"] == "stable" and r["_bad"]]
    ordered += [(r, r["lam"]) for r in rand_rows if _violations(r, r["lam"])]
    if not ordered:
        return ClaimResult("holds", f"no unstable output vertex in {len(done)} designs whose "
                           "unconstrained QP is stable", evidence)
    primary, plam = ordered[0]
    evidence["counterexample"] = _counterexample(by_name[primary["system"]], primary, lam=plam)
    if _violations(fig, 0.0):
        evidence["counterexample_fig7_1"] = _counterexample(by_name["sec7.3.2"], fig)
    rv = [r for r in rand_rows if _violations(r, 0.0)]
    if rv:
        w = max(rv, key=lambda r: r["max_rho"])
        evidence["counterexample_random_worst"] = _counterexample(by_name[w["system"]], w)
    beyond = [r for r in viol0 if r["_beyond"]]
    if beyond:
        b = beyond[0]
        k = max(b["_beyond"], key=lambda i: b["_sel"].rho[i])
        evidence["counterexample_without_first_move_row"] = _counterexample(
            by_name[b["system"]], b, index=k)
    cx = evidence["counterexample"]
    s0 = stats["lam0"]
    n_prem = s0["thesis"]["premise_true"] + s0["random"]["premise_true"]
    n_viol = s0["thesis"]["violated"] + s0["random"]["violated"]
    e715 = evidence["eq7_15"]
    eq_txt = (f"eq. 7.15 itself is an identity ({lp.EXACT_DPS}-digit residual <= "
              f"{e715['max_exact_residual']:.0e})"
              if e715["holds"] else f"eq. 7.15 misses in {len(eq_bad)} check(s)")
    fig_txt = ""
    if "counterexample_fig7_1" in evidence:
        f = evidence["counterexample_fig7_1"]
        fig_txt = (f"; the Fig. 7.1 plant too (y(k+1) vertex rho {fmt(f['rho_lp'])} vs QP "
                   f"{fmt(f['rho_qp'])})")
    head = (f"fails on the thesis's own sec. 7.3.1 example: QP rho {fmt(cx['rho_qp'])} but "
            f"{own['unstable']}/{own['selections']} output vertices unstable (max rho "
            f"{fmt(cx['rho_lp'])}, {' + '.join(cx['labels'])})"
            if primary is own else
            f"fails: {cx['system']} P = {cx['P']}, M = {cx['M']}: vertex "
            f"{' + '.join(cx['labels'])} rho {fmt(cx['rho_lp'])} vs QP rho "
            f"{fmt(cx['rho_qp'])}")
    summary = (f"{head}{fig_txt}; {n_viol}/{n_prem} designs with a stable QP (lam = 0) have a "
               f"vertex that is not stable ({s0['random']['violated']}/"
               f"{s0['random']['premise_true']} random); {eq_txt}, the proof's step through "
               f"7.14 is not")
    return ClaimResult("fails", summary, evidence)
