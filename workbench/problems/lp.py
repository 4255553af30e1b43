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
