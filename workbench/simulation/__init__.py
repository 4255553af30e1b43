"""Layer 5: the one closed-loop simulator (:func:`simulate`) and its result."""

from workbench.simulation.loop import simulate
from workbench.simulation.results import SimulationResult

__all__ = ["SimulationResult", "simulate"]
