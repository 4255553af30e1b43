"""Analyses of dual-model loops: exact poles (ch. 4), controllability / observability (sec. 2.5);
robustness, constrained stability later."""

from workbench.analysis.controllability import (
    CtrbSummary,
    Staircase,
    SteadyStateControllability,
    controllability_report,
    ctrb,
    ctrb_summary,
    ctrbf_default_tol,
    numerical_rank,
    obsv,
    staircase,
    steady_state_controllable,
)
from workbench.analysis.poles import (
    KrylovBasis,
    PoleResult,
    closed_loop_poles,
    controllable_basis,
    krylov_basis,
    minimal_poles,
    verdict,
)

__all__ = [
    "CtrbSummary",
    "KrylovBasis",
    "PoleResult",
    "Staircase",
    "SteadyStateControllability",
    "closed_loop_poles",
    "controllability_report",
    "controllable_basis",
    "ctrb",
    "ctrb_summary",
    "ctrbf_default_tol",
    "krylov_basis",
    "minimal_poles",
    "numerical_rank",
    "obsv",
    "staircase",
    "steady_state_controllable",
    "verdict",
]
