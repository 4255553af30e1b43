"""Controller design on the dual model (thesis ch. 4; ch. 8 later)."""

from workbench.design.conditioning import (
    Decomposition,
    cond,
    cond_lam,
    cond_weighted,
    decompose,
    lam_for_cond,
    singular_values,
    variance_explained,
)
from workbench.design.matrices import Phi_p, dynamic_matrix, first_move_selector
from workbench.design.mpc import UnconstrainedMPC, steady_state_matrix, unconstrained

__all__ = [
    "Decomposition",
    "Phi_p",
    "UnconstrainedMPC",
    "cond",
    "cond_lam",
    "cond_weighted",
    "decompose",
    "dynamic_matrix",
    "first_move_selector",
    "lam_for_cond",
    "singular_values",
    "steady_state_matrix",
    "unconstrained",
    "variance_explained",
]
