"""Processes the thesis uses in more than one study (the case descriptions only)."""

from workbench.identification.ekf import Tuning
from workbench.model import plants

#: Under-damped SISO process of sec. 4.4.1 (Table 4.1, Figs. 4.1, 4.2; later ch. 8).
TABLE_4_1_PROCESS = plants.dtf(num=[0.0, 0.0014, 0.0054], den=[1.0, -1.94, 0.9527], Ts=1.0)

#: First-order process 1/(s+1) sampled at Ts = 0.3 (ch. 6: sec. 6.3.4, Figs. 6.1-6.6, 6.9-6.11).
FIRST_ORDER_TS03 = plants.tf([1.0], [1.0, 1.0], Ts=0.3)

#: Wood & Berry distillation column, sec. 4.4.3 (Table 4.2, Fig. 4.3), Ts = 2.5 min as printed.
WOOD_BERRY = plants.mimo(
    [
        [plants.tf([12.8], [16.7, 1.0], delay=1.0), plants.tf([-18.9], [21.0, 1.0], delay=3.0)],
        [plants.tf([6.6], [10.9, 1.0], delay=7.0), plants.tf([-19.4], [14.4, 1.0], delay=3.0)],
    ],
    Ts=2.5,
)

#: Third-order process 1/((s+1)(3s+1)(5s+1)), Ts = 1 (secs. 2.5, 3.6, 5.3.2, 7.3.1).
THIRD_ORDER = plants.tf([1.0], [15.0, 23.0, 9.0, 1.0], Ts=1.0)

#: The thesis's DMEKF tuning (sec. 3.5.1, Fig. 3.1): P0 = diag(I_(n+1), 100 I_(n+1), 100) Var(y),
#: r(0) = 0.6, no process noise; R stands in for the slow model's output error (1e-3 Var(y)).
#: Written out in full so that a change of ``Tuning()``'s defaults does not move it.
THESIS_TUNING = Tuning(P0=(1.0, 100.0, 100.0), r0=0.6, R=None, R_rel=1e-3, Q_X=0.0, Q_h=0.0,
                       Q_r=0.0, joseph=True, project=False, r_max=1.0, X0="y0")
