"""Analyses of dual-model loops.

Re-exported here: exact poles (:mod:`~workbench.model.poles`, ch. 4) and
controllability / observability (:mod:`~workbench.analysis.controllability`,
sec. 2.5).  Import the heavier modules directly:

* :mod:`workbench.analysis.loops` -- plant + observer + MPC loops, the eq. 6.1
  mismatch loop and its affine gain family;
* :mod:`workbench.analysis.margins` -- exact gain / delay margins, root loci (sec. 6.4);
* :mod:`workbench.analysis.robustness` -- perturbation bounds (sec. 6.3);
* :mod:`studies.claims.framework` -- the thesis's lemmas checked numerically;
* :mod:`workbench.analysis.response` -- step-response measures.
"""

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
from workbench.base.spectra import (
    KrylovBasis,
    PoleResult,
    controllable_basis,
    krylov_basis,
    minimal_poles,
    verdict,
)
from workbench.model.poles import closed_loop_poles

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
