"""Identification of dual models from input/output data (thesis ch. 3).

Modules
-------
prbs
    Seeded PRBS excitation: maximum-length LFSR sequences or seeded random binary
    signals with a minimum hold (sec. 3.6).
data
    Open-loop records from a plant with exact ZOH sampling plus seeded noise, and the
    true dual-model states along a record.
arx
    Batch least squares (BLS) for ARX / DARMA models: parameters, covariance, implied
    step response.
lrpi
    Long-range predictive identification (Shook et al. 1991; sec. 3.3): multi-step
    prediction-error criterion up to ``N2``, ``scipy.optimize.least_squares``.
dmekf
    The dual-model extended Kalman filter (eqs. 3.1-3.8) with CasADi-generated
    Jacobians, Joseph-form update, optional stability projection, 95 % intervals.
observability
    Rank of the linearised augmented observability matrix (sec. 3.4).
order
    Model-order selection by the residual (sec. 3.5.3).

The tail fits of sec. 2.7 live in :mod:`workbench.identification.tail` (imported
on its own).
"""

from workbench.identification.arx import ARXModel, bls
from workbench.identification.data import IOData, free_response_states, simulate_io
from workbench.identification.ekf import DMEKFResult, Tuning, dmekf, functions, model_step
from workbench.identification.excitation import prbs
from workbench.identification.observability import ObservabilityResult, augmented_observability
from workbench.identification.order import OrderSelection, select_order
from workbench.identification.pseudo_inverse import lrpi

__all__ = [
    "prbs",
    "IOData",
    "simulate_io",
    "free_response_states",
    "ARXModel",
    "bls",
    "lrpi",
    "Tuning",
    "DMEKFResult",
    "dmekf",
    "functions",
    "model_step",
    "ObservabilityResult",
    "augmented_observability",
    "OrderSelection",
    "select_order",
]
