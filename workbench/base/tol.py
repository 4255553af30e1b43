"""Tolerances: one named, documented constant per numerical concept (issue 15, item 5).

Every rank, marginality, tie or violation decision of the library uses one of these (or
a constant of the one module that owns a concept used nowhere else), never an inline
literal.  They are *relative* unless the name ends in ``_ATOL``: each is multiplied by
the scale stated in its docstring.  Changing a value here changes it everywhere the
concept is used; a value that must differ for a different matrix gets its own name
(the rank tolerances below), never a second definition under the same name.

This module imports nothing from the library (layer 0, like :mod:`workbench.base.errors`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "EPS", "BIG",
    "MARGINAL_TOL", "JORDAN_RTOL", "SAMPLE_RTOL",
    "VIOLATION_RTOL", "ACTIVE_RTOL", "PD_RTOL", "SAME_GAIN_RTOL",
    "TIE_RTOL", "METRIC_TIE_RTOL",
    "CONSTRAINT_RANK_RTOL", "SELECTION_RANK_RTOL", "PIVOT_RANK_RTOL", "STEADY_GAIN_RANK_RTOL",
    "LINEAR_MODE_RTOL", "OFFSET_FREE_RTOL",
]

# --------------------------------------------------------------------------- constants

EPS: float = float(np.finfo(float).eps)
"""Machine epsilon of float64 (``2.22e-16``): the unit of every rounding bound."""

BIG: float = 1e20
"""The "no bound" of a solver's bound vectors (CasADi / qpOASES read ``|b| >= 1e20`` as
infinite; ``inf`` itself is rejected by some plugins).  Not a tolerance."""

# ---------------------------------------------------------------- spectra (unit circle)

MARGINAL_TOL: float = 1e-8
"""Half-width of the band around ``|z| = 1`` called marginal: a pole (or a spectral
radius) with ``| |z| - 1 | <= MARGINAL_TOL`` is ``marginal``, above it ``unstable``, below it
``stable`` (:func:`workbench.base.spectra.verdict`).  A filter or loop is certified
stabilising only when its spectral radius is ``< 1 - MARGINAL_TOL``."""

JORDAN_RTOL: float = 1e-8
"""Relative rank tolerance of the Jordan-structure test on the unit circle.

A singular value of ``(A - z0 I)^k`` counts as zero when it is at most
``JORDAN_RTOL * max(1, ||A - z0 I||_2)^k``.  Rounding leaves ``~eps ||A||^k`` on an
exact null direction; a genuine gap (two distinct poles or a cluster that is not
an eigenvalue) leaves far more."""

# ------------------------------------------------------------------------- sampling

SAMPLE_RTOL: float = 1e-12
"""Relative rounding allowed when a dead time is divided by the sampling time: ``delay /
Ts`` within ``SAMPLE_RTOL`` of an integer ``d`` *is* ``d`` whole samples (``0.3 / 0.1``
gives ``2.9999999999999996``), and a fractional remainder ``<= SAMPLE_RTOL * Ts`` is
none (:func:`workbench.model.plants.dead_time_samples`)."""

# ------------------------------------------------------------ constraints and problems

VIOLATION_RTOL: float = 1e-9
"""Excess over a bound, relative to the bound's magnitude (the largest finite nonzero
``|lo|, |hi|`` of the channel), below which it is rounding, not a violation."""

ACTIVE_RTOL: float = 1e-7
"""A constraint row is active when its margin ``G dU - b`` is at most this times the
row's scale (``problem.row_scale``), so that active sets do not depend on units."""

PD_RTOL: float = 1e-10
"""A (normalised) QP Hessian is positive definite when ``lambda_min / lambda_max``
exceeds this."""

CONSTRAINT_RANK_RTOL: float = 1e-10
"""Rank of a set of constraint rows scaled to unit 2-norm: a singular value counts when
it exceeds this (the rows' own scale is 1:
:func:`workbench.analysis.constrained.independence_tol`)."""

SELECTION_RANK_RTOL: float = 1e-8
"""Rank of a square selection of row-normalised rows of the LP's active matrix (eq. 7.13):
full rank when ``sigma_min > SELECTION_RANK_RTOL * sigma_max`` (a selection this close
to singular gives a gain ``K^LP`` with no correct digits left at ``1e-8``)."""

PIVOT_RANK_RTOL: float = 1e-10
"""Rank of a pivoted QR factor: a pivot ``|R_ii|`` counts when it exceeds this times the
largest pivot (:mod:`workbench.analysis.softening`)."""

STEADY_GAIN_RANK_RTOL: float = 1e-8
"""Rank of a steady-state gain matrix (each column divided by its largest step
coefficient): a singular value counts above this times the largest."""

LINEAR_MODE_RTOL: float = 1e-9
"""A piecewise-affine mode ``u = F y + c`` is linear (its region holds the equilibrium)
when ``|c_i| <= LINEAR_MODE_RTOL (1 + |F_i|)`` (:mod:`workbench.analysis.certificate`)."""

OFFSET_FREE_RTOL: float = 1e-3
"""Final tracking error allowed by an offset-free check, relative to the largest setpoint
or disturbance (a simulation-length tolerance, not a rounding one)."""

# ------------------------------------------------------------------- equal and ties

SAME_GAIN_RTOL: float = 1e-10
"""Two candidate crossing gains ``g, g'`` are one candidate when ``|g - g'| <=
SAME_GAIN_RTOL (1 + |g|)``."""

TIE_RTOL: float = 1e-9
"""Two computed values of one quantity (spectral radii of two LP selections, two values
of a qualitative comparison) tie when they differ by at most this times
``max(1, |value|)``: far above their round-off (1e-13 .. 1e-11), far below any
difference a decision is about."""

METRIC_TIE_RTOL: float = 1e-6
"""Two closed-loop performance metrics (IAE, overshoot, ... of two simulations) tie when
they differ by at most this relative: the simulations' own integration error, not
round-off, sets it (:func:`workbench.analysis.performance.better`)."""
