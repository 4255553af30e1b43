"""DMPC Workbench: K. Z. Qi's Dual-Model Predictive Control (1997) as checkable software.

``import workbench as wb`` gives the names a user needs, flat (as python-control does);
each is loaded on first use, so ``import workbench`` itself is fast::

    >>> import workbench as wb
    >>> plant = wb.tf([1.0], [1.0, 1.0], Ts=0.3)            # 1/(s+1), sampled at 0.3
    >>> model = wb.DualModel.from_plant(plant, n=8, slow="exact")
    >>> ctrl = wb.unconstrained(model, P=8, M=1, lam=0.0)
    >>> wb.closed_loop_poles(model, ctrl.K).verdict
    'stable'

The layers underneath (README "Architecture") are, from the bottom: ``workbench.base``
(errors, signals, spectra), ``workbench.model`` (plants, the dual model),
``workbench.design`` / ``workbench.identification``, ``workbench.estimation`` /
``workbench.problems``, ``workbench.simulation`` / ``workbench.analysis``, and
``workbench.app`` (PLANT.toml, review, compare, report, the CLI).  Every name below lives
in exactly one of them; ``tests/test_layers.py`` keeps the imports pointing down.
"""

from __future__ import annotations

import importlib
from typing import Any

from workbench.base import __version__
from workbench.base.errors import SolverError, WorkbenchError

#: Name -> the module that defines it (the one implementation), for every name ``wb.X``
#: resolves.  The curated face is :data:`__all__`; the names below it are reachable too
#: (for the studies and the tests) but are not what a newcomer needs first.
_API: dict[str, str] = {
    # plants and models (workbench.model)
    **dict.fromkeys(["tf", "dtf", "mimo", "from_control", "as_plant", "Plant", "StepData"],
                    "workbench.model.plants"),
    **dict.fromkeys(["DualModel", "A2_from_poles", "r_from_A2"], "workbench.model.dualmodel"),
    # designs (workbench.design)
    **dict.fromkeys(["dynamic_matrix", "Phi_p"], "workbench.design.matrices"),
    **dict.fromkeys(["unconstrained", "UnconstrainedMPC"], "workbench.design.mpc"),
    **dict.fromkeys(["fractional", "between", "FractionalMPC"], "workbench.design.fractional"),
    **dict.fromkeys(["cond", "cond_lam", "lam_for_cond", "decompose"],
                    "workbench.design.conditioning"),
    **dict.fromkeys(["TunedAlpha", "gain_step"], "workbench.design.tuning"),
    **dict.fromkeys(["Controller", "Move"], "workbench.design.controller"),
    # identification from data
    **dict.fromkeys(["fit_tail", "suggest_n"], "workbench.identification.tail"),
    "prbs": "workbench.identification.excitation",
    "bls": "workbench.identification.arx",
    "lrpi": "workbench.identification.pseudo_inverse",
    "dmekf": "workbench.identification.ekf",
    "select_order": "workbench.identification.order",
    # observers and feedforward (workbench.estimation)
    **dict.fromkeys(["observer_gain", "dmc", "deadbeat", "kalman", "lee_morari",
                     "observer_poles", "error_dynamics"], "workbench.estimation.observers"),
    **dict.fromkeys(["with_disturbances", "dynamic_compensator", "steady_state_compensator",
                     "FeedforwardMPC"], "workbench.estimation.feedforward"),
    # constrained problems (workbench.problems)
    "MPCSpec": "workbench.problems.spec",
    "MPCQP": "workbench.problems.qp",
    "MPCLP": "workbench.problems.lp",
    "usl": "workbench.problems.usl",
    # the closed loop: true plant with mismatch (workbench.loop), the one simulator
    "Mismatch": "workbench.loop.plant",
    **dict.fromkeys(["build_loop", "LoopModel"], "workbench.loop.symbolic"),
    # simulation and signals
    "simulate": "workbench.simulation.loop",
    "SimulationResult": "workbench.simulation.results",
    "sequence": "workbench.base.signals",
    # analysis
    **dict.fromkeys(["sort_poles", "verdict", "PoleResult", "eig_condition"],
                    "workbench.base.spectra"),
    "closed_loop_poles": "workbench.model.poles",
    **dict.fromkeys(["observer_loop", "mismatch_loop"], "workbench.analysis.loops"),
    **dict.fromkeys(["gain_margins", "delay_margin", "robustness_report", "root_locus"],
                    "workbench.analysis.margins"),
    **dict.fromkeys(["nominal_loop", "robustness_bounds", "theorem_6_1_margin",
                     "corollary_6_2_bound", "perturbation_report", "stability_radius",
                     "sigma_max"],
                    "workbench.analysis.robustness"),
    **dict.fromkeys(["ctrb_summary", "staircase", "steady_state_controllable"],
                    "workbench.analysis.controllability"),
    "steady_state_report": "workbench.analysis.steady_state",
    **dict.fromkeys(["constraint_set", "constraint_rows", "enumerate_active_sets",
                     "critical_region"], "workbench.analysis.constrained"),
    "explore": "workbench.analysis.regions",
    "ExplicitMPC": "workbench.analysis.explicit",
    "certify": "workbench.analysis.certificate",
    # the tools over the library (workbench.app)
    **dict.fromkeys(["review", "review_file", "review_spec"], "workbench.app.review"),
    **dict.fromkeys(["compare", "compare_file"], "workbench.app.compare"),
    **dict.fromkeys(["load_spec", "Spec"], "workbench.app.spec"),
}

#: The curated face: what a user needs, in the order of a design session (issue 15 item 4,
#: REDESIGN.md sec. 4).  Every name has a numpydoc ``Examples`` section that runs as a doctest
#: (tests/test_doctests.py keeps the list of those still without one).
__all__ = [
    "WorkbenchError", "SolverError", "__version__",
    # plants and the dual model
    "tf", "dtf", "mimo", "StepData", "from_control", "as_plant", "Plant", "DualModel",
    # designs
    "unconstrained", "UnconstrainedMPC", "fractional", "between", "FractionalMPC",
    "dynamic_matrix", "cond",
    "TunedAlpha",
    # observers and feedforward
    "observer_gain", "dmc", "deadbeat", "kalman", "observer_poles",
    # TODO(issue 15, T1): "observer_spectrum" (promoted from the claims).
    "with_disturbances", "dynamic_compensator",
    "FeedforwardMPC",
    # identification from data
    "fit_tail", "dmekf", "prbs", "bls", "lrpi",
    # constrained problems
    "MPCSpec", "MPCQP", "MPCLP", "usl",
    # the loop and the one simulator
    "Controller", "Mismatch", "simulate", "SimulationResult",
    "build_loop", "LoopModel",
    # analysis
    "closed_loop_poles", "PoleResult", "observer_loop", "mismatch_loop", "gain_margins",
    "delay_margin", "robustness_bounds", "ctrb_summary",
    "stability_radius",
    "constraint_set", "enumerate_active_sets", "explore",
    # the tools: review and compare a design (PLANT.toml or Python objects)
    "review", "compare", "load_spec", "Spec",
]


def __getattr__(name: str) -> Any:
    """Load a public name on first use (PEP 562) and keep it."""
    try:
        module = _API[name]
    except KeyError:
        raise AttributeError(f"module 'workbench' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
