"""State-space realizations of a plant at a sampling time: the true plant that loops,
simulators and tuned loops close (dead time as shift states, step data as an FIR).

The implementation is in :mod:`workbench.model.plants` (so that
:meth:`~workbench.model.plants.Plant.realization` can use it without an import
cycle); this module keeps the names importable from here.
"""

from __future__ import annotations

from workbench.model.plants import delay_line, plant_poles, plant_ss, realization

__all__ = [
    "delay_line",
    "plant_poles",
    "plant_ss",
    "realization",
]
