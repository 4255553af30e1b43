"""Analyses of dual-model loops: exact poles (ch. 4); robustness, constrained stability later."""

from workbench.analysis.poles import (
    PoleResult,
    closed_loop_poles,
    controllable_basis,
    minimal_poles,
    verdict,
)

__all__ = ["PoleResult", "closed_loop_poles", "controllable_basis", "minimal_poles", "verdict"]
