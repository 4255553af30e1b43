"""State estimation for the dual model: observers (sec. 2.7 now; ch. 5 extends it).

Currently :func:`deadbeat` and :func:`dmc` gains for the filter-form observer
``X(k) = X(k|k-1) + L (y(k) - H X(k|k-1))`` used by :func:`workbench.simulate.simulate`.
Chapter 5 adds the beta, ``N_FB``, Kalman and Lee-Morari observers and the
feedforward gain ``K_FF`` here.
"""

from workbench.estimation.observers import deadbeat, dmc, error_dynamics

__all__ = ["deadbeat", "dmc", "error_dynamics"]
