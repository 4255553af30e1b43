"""Parametric MPC-LP (thesis sec. 7.4): the 1-norm objective with the constraints of eq. 7.2.

    min_{dU, e}  psi^T e  [+ soft_y sum(s)]
    s.t.  -e <= Y_sp - Phi_p X - A dU <= e,   constraint sets of sec. 7.2

``e`` (one per prediction) are the auxiliary error bounds of the standard LP
form of ``|Y_sp - Phi_p X - A dU|``.  Back-end: CasADi's ``highs`` (simplex), so
the solution sits at a vertex (sec. 7.4, property 2).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.problems.common import ParametricProblem

__all__ = ["MPCLP", "LP_PLUGINS"]

LP_PLUGINS = ("highs",)


class MPCLP(ParametricProblem):
    """The MPC-LP of sec. 7.4 as a CasADi conic (LP) problem built once.

    Decision ``x = [dU; s; e]``.  The QP weights ``lam``, ``gamma_y`` and
    ``gamma_s`` are not used; ``psi`` weights the absolute errors.

    Examples
    --------
    For ``2 e^-s / (5 s + 1)`` (``Ts = 1``) two moves can make every prediction error
    after the dead time zero, so the 1-norm optimum is the deadbeat vertex
    (``du_1 = 1 / S_2``, the moves summing to ``1 / gain``); the one error left is
    ``y(k+1) = 0``:

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0),
    ...                                 n=6, slow="exact")
    >>> x0 = np.zeros(model.nx)
    >>> lp = wb.MPCLP(model, wb.MPCSpec(P=8, M=2))
    >>> sol = lp.solve(x0, 0.0, 1.0)
    >>> lp.plugin, sol.status, np.round(sol.dU, 4), round(sol.objective, 6)
    ('highs', 'optimal', array([ 2.7583, -2.2583]), 1.0)

    With ``|du| <= 0.5`` the first move sits at its bound and the second is the
    weighted median that minimises the remaining absolute errors:

    >>> lp = wb.MPCLP(model, wb.MPCSpec(P=8, M=2, du_min=-0.5, du_max=0.5))
    >>> sol = lp.solve(x0, 0.0, 1.0)
    >>> sol.status, np.round(sol.dU, 6), [lp.row_labels[i] for i in sol.active()]
    ('optimal', array([0.5     , 0.334028]), ['du[0]<=max'])
    """

    kind = "lp"
    default_plugin = "highs"

    def _aux(self):
        e = ca.SX.sym("e", self.nP)
        return e, np.zeros(self.nP), np.full(self.nP, np.inf)

    def _aux_scale(self, y_pred_scale):
        """The error bound ``e_i`` is in the units of its prediction."""
        return np.asarray(y_pred_scale, dtype=float)

    def _objective(self, dU, aux, Yp, X, Ysp):
        return ca.dot(ca.DM(self.spec.psi), aux)

    def _extra_rows(self, dU, aux, Yp, Ysp):
        r = Ysp - Yp
        rows = []
        for i in range(self.nP):
            rows.append((aux[i] - r[i], 0.0, np.inf))
            rows.append((aux[i] + r[i], 0.0, np.inf))
        return rows
