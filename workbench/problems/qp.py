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

from workbench.base.tol import PD_RTOL
from workbench.design.mpc import steady_state_matrix
from workbench.problems.common import ParametricProblem

__all__ = ["MPCQP", "QP_PLUGINS"]

QP_PLUGINS = ("daqp", "qpoases", "osqp", "qrqp")

# PD_RTOL (base.tol): the normalised Hessian counts as positive definite (daqp) when
# lambda_min / lambda_max exceeds it; else the qpoases fallback is used and reported.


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

    Examples
    --------
    One QP move for ``2 e^-s / (5 s + 1)`` (``Ts = 1``) from rest towards a unit
    setpoint, the moves within ``+-0.5`` and the input below ``0.6``:

    >>> import numpy as np, workbench as wb
    >>> model = wb.DualModel.from_plant(wb.tf([2.0], [5.0, 1.0], delay=1.0, Ts=1.0),
    ...                                 n=6, slow="exact")
    >>> qp = wb.MPCQP(model, wb.MPCSpec(P=8, M=2, lam=0.1, du_min=-0.5, du_max=0.5,
    ...                                 u_max=0.6))
    >>> x0 = np.zeros(model.nx)
    >>> sol = qp.solve(x0, 0.0, 1.0)                    # X(k), u(k-1), Y_sp
    >>> qp.plugin, sol.status, np.round(sol.dU, 6)
    ('daqp', 'optimal', array([0.5, 0.1]))
    >>> [qp.row_labels[i] for i in sol.active()]        # eq. 7.2 rows at their bound
    ['du[0]<=max', 'u[1]<=max']

    With no bound active the QP move is the unconstrained law of eq. 4.3:

    >>> loose = wb.MPCQP(model, wb.MPCSpec(P=8, M=2, lam=0.1, du_max=5.0))
    >>> ctrl = wb.unconstrained(model, P=8, M=2, lam=0.1)
    >>> du_qp, du_mpc = loose.solve(x0, 0.0, 1.0).du, ctrl.move(x0, 0.0, 1.0).du
    >>> round(float(du_qp[0]), 6), round(float(du_mpc[0]), 6)
    (1.599261, 1.599261)

    In closed loop (one CasADi function, the solver inside) the input never exceeds
    ``0.6`` and settles at ``1 / gain = 0.5``:

    >>> res = wb.simulate(qp, None, 30)
    >>> res.status[:3].tolist(), np.round(res.u[:4, 0], 4), round(float(res.y[-1, 0]), 4)
    (['optimal', 'optimal', 'optimal'], array([0.5, 0.6, 0.6, 0.6]), 1.0)
    """

    kind = "qp"
    default_plugin = "daqp"

    def _choose_plugin(self) -> tuple[str, str]:
        """``daqp`` for a positive definite Hessian, else ``qpoases`` (handles semidefinite).

        Decided on the *normalised* Hessian (:meth:`_build_scaling`), so the choice does
        not depend on units: ``lambda_min / lambda_max > PD_RTOL``.  The reason is kept
        as ``plugin_reason`` and reported (a fallback is never silent).
        """
        ev = np.linalg.eigvalsh(self.Hs) if self.nz else np.ones(1)
        ratio = float(ev[0] / ev[-1]) if ev[-1] > 0 else 0.0
        if ratio > PD_RTOL:
            return "daqp", (f"default: the normalised Hessian is positive definite "
                            f"(lambda_min / lambda_max = {ratio:.3g} > {PD_RTOL:g})")
        return "qpoases", (f"fallback from daqp: the normalised Hessian is semidefinite "
                           f"(lambda_min / lambda_max = {ratio:.3g} <= {PD_RTOL:g})")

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
