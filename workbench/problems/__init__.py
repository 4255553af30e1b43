"""Constrained MPC problems (thesis ch. 7): CasADi symbolic QP / LP, cvxpy cross-check.

* :class:`MPCSpec` -- horizons, weights, hard / soft bounds (sec. 7.2, eq. 4.9);
* :class:`MPCQP` -- eq. 7.2 (quadratic objective), CasADi ``daqp`` / ``qpoases``;
* :class:`MPCLP` -- sec. 7.4 (1-norm objective), CasADi ``highs``;
* :class:`CvxProblem` -- the same data through cvxpy + Clarabel.

Each is a controller (``move``, :mod:`workbench.design.controller`): the closed
loop is :func:`workbench.simulation.simulate`.
"""

from workbench.problems.common import STATUSES, ParametricProblem, StepSolution, map_solver_status
from workbench.problems.crosscheck import CvxProblem, map_cvxpy_status
from workbench.problems.lp import LP_PLUGINS, MPCLP
from workbench.problems.qp import MPCQP, QP_PLUGINS
from workbench.problems.spec import MPCSpec, ResolvedSpec, broadcast_bound

__all__ = [
    "LP_PLUGINS",
    "QP_PLUGINS",
    "STATUSES",
    "CvxProblem",
    "MPCLP",
    "MPCQP",
    "MPCSpec",
    "ParametricProblem",
    "ResolvedSpec",
    "StepSolution",
    "broadcast_bound",
    "map_cvxpy_status",
    "map_solver_status",
]
