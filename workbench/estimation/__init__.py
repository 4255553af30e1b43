"""State estimation for the dual model: observers (sec. 2.7, ch. 5 sec. 5.4-5.5).

Gains ``K`` (``nx x ny``) of the two-stage observer of eq. 5.15,
``X*(k) = X^(k) + K (y(k) - H X^(k))``, the form :func:`workbench.simulation.loop.simulate`
runs for a gain matrix: :func:`dmc`, :func:`deadbeat` (eq. 5.21), :func:`beta`,
:func:`nfb`, :func:`lee_morari`, :func:`kalman` (eq. 5.16), :func:`integrator`,
by name through :func:`observer_gain`; exact observer poles from eq. 5.20
(:func:`observer_poles`), the noise vector of eq. 5.18 (:func:`noise_propagation`)
and :func:`observer_report` for ``workbench review``.
"""

from workbench.estimation.observers import (
    KINDS,
    STRUCTURAL_TOL,
    ObserverPoles,
    beta,
    characteristic_polynomial,
    deadbeat,
    dmc,
    error_dynamics,
    integrator,
    integrator_model,
    kalman,
    lee_morari,
    nfb,
    noise_propagation,
    observer_gain,
    observer_poles,
    observer_report,
    riccati,
)

__all__ = [
    "KINDS",
    "STRUCTURAL_TOL",
    "ObserverPoles",
    "beta",
    "characteristic_polynomial",
    "deadbeat",
    "dmc",
    "error_dynamics",
    "integrator",
    "integrator_model",
    "kalman",
    "lee_morari",
    "nfb",
    "noise_propagation",
    "observer_gain",
    "observer_poles",
    "observer_report",
    "riccati",
]
