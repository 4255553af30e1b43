"""Special cases of the dual model, sec. 2.4 (pp. 19-23): the printed last-row formulas.

Each case's ``r`` coefficients are printed as formulas.  They are checked against
the definition ``A2 Delta = 1 - r_1 q^-1 - .. - r_nr q^-nr`` (eq. 2.13) and against
the defining behaviour: the model built with them extrapolates a step response
that contains exactly that slow mode.
"""

from __future__ import annotations

import numpy as np

from workbench.model import plants
from workbench.model.dualmodel import DualModel, r_from_A2

ID = "ch2.special_cases"
TITLE = "Special cases of the dual-model formulation: last-row coefficients"
SOURCE = "Sec. 2.4.1-2.4.7 (pp. 19-23)"

SIGMA, OMEGA, P_UNSTABLE = 0.8, 0.3, 1.2  # example values (the thesis gives formulas only)
#: The printed formulas, evaluated at the example values.
PRINTED = {
    "dmc": [1.0],                                   # r1 = 1 (sec. 2.4.1)
    "integrating": [2.0, -1.0],                     # r1 = 2, r2 = -1 (sec. 2.4.5)
    "unstable": [P_UNSTABLE + 1, -P_UNSTABLE],      # r1 = p + 1, r2 = -p (sec. 2.4.6)
    "lightly_damped": [3 * SIGMA, -(SIGMA**2 + OMEGA**2 + 2 * SIGMA), SIGMA**2 + OMEGA**2],
}
#: Sec. 2.4.2: r_i = Delta a_i = a_i - a_{i-1}, for A = 1 - 1.94 q^-1 + 0.9527 q^-2.
A_COMPANION = [1.0, -1.94, 0.9527]
PRINTED_COMPANION = list(np.diff(np.concatenate([A_COMPANION, [0.0]])))

CASES = {
    "dmc": [1.0],
    "integrating": [1.0, -1.0],
    "unstable": [1.0, -P_UNSTABLE],
    "lightly_damped": [1.0, -2 * SIGMA, SIGMA**2 + OMEGA**2],
}


def _extrapolates(A2: list[float], r: np.ndarray, n: int = 6, N: int = 40) -> float:
    """Max error of the model's step response beyond n for a plant B / (A2 Delta)-type mode."""
    plant = plants.dtf([0.0, 0.3, 0.1], A2)
    model = DualModel.from_step(plant.step(n + 1), n, r)
    return float(np.max(np.abs(model.step(N)[:, 0, 0] - plant.step(N))))


def run(study) -> None:
    for case, A2 in CASES.items():
        r = r_from_A2(A2)
        printed = np.array(PRINTED[case])
        agrees = printed.shape == r.shape and np.allclose(printed, r, rtol=0, atol=1e-12)
        err_printed = _extrapolates(A2, printed)
        fix = ""
        if not agrees and case == "lightly_damped":
            fix = ("; the printed r1 = 3 sigma should read 1 + 2 sigma (thesis-error, or an "
                   "OCR loss of '1 + 2')")
        study.qualitative(
            f"{ID}.{case}.r", passed=bool(agrees),
            quantity="printed r formula = coefficients of A2 Delta",
            params={"A2": A2},
            note=f"A2 Delta gives r = {np.round(r, 6).tolist()}, the printed formula "
                 f"{np.round(printed, 6).tolist()}; a model with the printed r extrapolates "
                 f"the mode's step response with max error {err_printed:.3g} "
                 f"(with A2 Delta: {_extrapolates(A2, r):.1g}){fix}",
        )
    r = r_from_A2(A_COMPANION)
    agrees = np.allclose(r, PRINTED_COMPANION)
    study.qualitative(
        f"{ID}.block_companion.r", passed=bool(agrees),
        quantity="r_i = a_i - a_{i-1} (sec. 2.4.2) vs the definition of r in eq. 2.13",
        params={"A": A_COMPANION},
        note=f"A Delta gives r = {np.round(r, 6).tolist()}; the printed rule gives "
             f"{np.round(PRINTED_COMPANION, 6).tolist()}"
             + ("" if agrees else ": the sign is lost, r_i = -(a_i - a_(i-1)) (thesis-error)"),
    )
