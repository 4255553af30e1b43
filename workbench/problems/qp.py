"""Parametric MPC-QP (thesis eq. 7.2 with the weights of eq. 4.9).

    min_dU  (Y_sp - Phi_p X - A dU)^T Gamma_y (..) + dU^T Lambda dU
            + gamma_s (y_sp(inf) - Y_ss - A_s dU)^2
            [+ soft_y sum(s) + soft_y_sq s^T s]
    s.t.    the constraint sets of sec. 7.2 (output rows softened by ``s >= 0``)

With no active constraint the minimiser is the unconstrained law of eq. 4.3,
``C^T dU = -K_mpc X + R Y_sp``.  The default back-end is CasADi's ``daqp``
(dual active set, exact on small dense problems) when the Hessian is positive
definite, else ``qpoases`` (semidefinite Hessians, e.g. linear-only slack
weights or ``lam = 0`` with a rank-deficient ``A``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.design.unconstrained import steady_state_matrix
from workbench.problems.common import ParametricProblem

__all__ = ["MPCQP", "QP_PLUGINS"]

QP_PLUGINS = ("daqp", "qpoases", "osqp", "qrqp")


class MPCQP(ParametricProblem):
    """The MPC-QP of eq. 7.2 as a CasADi conic problem built once.

    Parameters
    ----------
    model : DualModel
    spec : MPCSpec
    plugin : {"daqp", "qpoases", "osqp", "qrqp"}
        CasADi conic plugin (default: ``"daqp"``, or ``"qpoases"`` for a
        semidefinite Hessian); the one used is ``self.plugin``.
    options : dict, optional
        Extra plugin options.
    """

    kind = "qp"
    default_plugin = "daqp"

    def _choose_plugin(self) -> str:
        """``daqp`` for a positive definite Hessian, else ``qpoases`` (handles semidefinite)."""
        ev = np.linalg.eigvalsh(self.H) if self.nz else np.ones(1)
        return "daqp" if ev[0] > 1e-10 * max(ev[-1], 1.0) else "qpoases"

    def _objective(self, dU, aux, Yp, X, Ysp):
        rs = self.spec
        e = Ysp - Yp
        J = ca.dot(e, ca.DM(rs.gamma_y) * e) + ca.dot(dU, ca.DM(rs.lam) * dU)
        if rs.gamma_s > 0:
            As = steady_state_matrix(self.model, rs.M)
            Yss = ca.vertcat(*[X[self.model.ss_index(j)] for j in range(self.ny)])
            last = np.cumsum(rs.P) - 1
            ysp_ss = ca.vertcat(*[Ysp[int(i)] for i in last])
            es = ysp_ss - Yss - ca.mtimes(ca.DM(As), dU)
            J = J + rs.gamma_s * ca.sumsqr(es)
        return J
