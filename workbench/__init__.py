"""DMPC Workbench: K. Z. Qi's Dual-Model Predictive Control (1997) as checkable software."""

from workbench.base.errors import SolverError, WorkbenchError

__version__ = "0.1.0"
__all__ = ["WorkbenchError", "SolverError", "__version__"]
