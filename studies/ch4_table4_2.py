"""Table 4.2 (p. 64), the printed K_mpc^T (p. 65) and Fig. 4.3: Wood & Berry column.

Case: 2x2 Wood & Berry model, Ts = 2.5 min, P = 20 per output, M moves per input,
exact dual model per output row (n = 20, A2 = product of the row's first-order
denominators), output 2's states start after its one-sample dead time (eq. 2.15).
REPRODUCTION.md: the conventions behind cond, %VE and the poles of Table 4.2 could
not be identified; the printed gain is approached under these settings.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from scipy.optimize import brentq

from studies.cases import WOOD_BERRY as PLANT
from workbench import design
from workbench.analysis import closed_loop_poles
from workbench.analysis.response import settling_index
from workbench.model.dualmodel import DualModel

ID = "ch4.table4_2"
TITLE = "Selection of control parameters for the Wood & Berry column"
SOURCE = "Table 4.2 (p. 64), K_mpc^T (p. 65), Fig. 4.3 (p. 64)"

P, n = 20, 20
#: Table 4.2 as printed: cond(A), % VE, dominant closed-loop pole (lam = 0).
PUBLISHED = {
    1: dict(cond="1.0", ve="84.23", pole="0.9719"),
    2: dict(cond="28.23", ve="88.32", pole="0.9850"),
    3: dict(cond="127.90", ve="89.45", pole="0.9827"),
    5: dict(cond="302.52", ve="91.02", pole="0.9819"),
    8: dict(cond="451.73", ve="92.52", pole="0.9816"),
}
PUBLISHED_LAM100 = dict(cond="152.47", pole="0.9846")  # M = 8, lam = 100, gamma_s = 0
PUBLISHED_SETTLING = 40  # "the maximum number of steps to reach steady state is 40"

#: K_mpc^T printed on p. 65 (M = 8, lam = 0), columns = inputs (R_f, V_b), rows = states.
#: Block 1 (output X_d): 21 rows.  Block 2 (X_b): the OCR inserts one garbage row after
#: row 4 ("0 rpsn n / 00196") and drops the last row; the 20 legible rows are kept here.
K_T_BLOCK1 = [
    (0, 0), (0.8227, 0.0183), (0.0622, -0.0279), (0.0044, 0.0231), (-0.0794, -0.0042),
    (0.1273, -0.0209), (-0.1092, 0.0379), (0.0487, -0.0341), (-0.0034, -0.0011),
    (-0.0102, 0.0075), (-0.0075, 0.0057), (-0.0051, 0.0041), (-0.0031, 0.0028),
    (-0.0013, 0.0017), (0.0003, 0.0008), (0.0017, -0.0000), (0.0029, -0.0007),
    (0.0040, -0.0013), (0.0050, -0.0017), (0.0058, -0.0022), (0.0065, -0.0025),
]
K_T_BLOCK2 = [
    (0, 0), (-0.0419, -0.3791), (-0.0015, -0.0155), (0.0515, 0.0031), (-0.0831, 0.0136),
    (0.0700, -0.0255), (-0.0186, 0.0251), (-0.0586, -0.0096), (0.0993, -0.0152),
    (-0.0132, 0.0069), (-0.0107, 0.0054), (-0.0085, 0.0041), (-0.0066, 0.0028),
    (-0.0051, 0.0018), (-0.0037, 0.0008), (-0.0026, -0.0001), (-0.0017, -0.0009),
    (-0.0009, -0.0016), (-0.0002, -0.0022), (0.0004, -0.0028),
]
PUBLISHED_FULL_COND = "inf"  # P = M = 20, "perfect control" row of Table 4.2


def run(study) -> None:
    model = DualModel.exact(PLANT, n=n, delay="auto")
    S = model.step(P)
    A_a = design.dynamic_matrix(S, P, P)
    unexplained = ("Table 4.2's conventions (which matrix, which %VE, which pole) could not be "
                   "identified; computed with A columns grouped per input, rows per output, "
                   f"output 2 shifted by d = {model.d[1]} (eq. 2.15)")
    unshifted = DualModel.exact(PLANT, n=n, delay=0)
    A_0 = design.dynamic_matrix(unshifted.step(P), P, P)
    study.compare(f"{ID}.full.cond", PUBLISHED_FULL_COND, design.cond(A_a),
                  quantity="cond(A_a), P = M = 20", params={"P": P, "M": P},
                  if_differs="unspecified-in-thesis",
                  note=f"with output 2 shifted by its d = {model.d[1]} sample dead time (eq. "
                       "2.15) A_a is regular; the thesis's inf is the reading without the shift "
                       f"(ch4.table4_2.full.cond_unshifted: rank {np.linalg.matrix_rank(A_0)} of "
                       f"{A_0.shape[0]}, the y2(k+1) row is zero); the thesis does not say "
                       "which it used")
    study.compare(f"{ID}.full.cond_unshifted", PUBLISHED_FULL_COND, design.cond(A_0),
                  quantity="cond(A_a), P = M = 20, output 2 not shifted", params={"P": P, "M": P},
                  role="reading",
                  note=f"rank {np.linalg.matrix_rank(A_0)} of {A_0.shape[0]}: the row of "
                       "y2(k+1) is zero (7.5 min dead time > Ts)")
    z = _slow_zero()
    open_loop = max(float(np.exp(-PLANT.Ts * ch.den[1] / ch.den[0]))   # exp(-Ts / tau)
                    for row in PLANT.channels for ch in row)
    pole_note = (f"the computed dominant pole (0.902-0.905) sits at exp(Ts z) = "
                 f"{np.exp(PLANT.Ts * z):.4f}, z = {z:.5f} the slow transmission zero of det "
                 f"G(s), which the law (nearly) cancels; the printed 0.97-0.985 are slower than "
                 f"every open-loop pole (at most {open_loop:.4f}). ")
    rows = []
    for M, pub in PUBLISHED.items():
        A = design.dynamic_matrix(S, P, M)
        poles = closed_loop_poles(model, design.unconstrained(model, P, M).K)
        params = {"P": P, "M": M, "lam": 0.0}
        c, ve = design.cond(A), 100 * design.variance_explained(A_a, A)
        if M == 1:
            norms = np.linalg.norm(A, axis=0)
            cosine = float(A[:, 0] @ A[:, 1] / (norms[0] * norms[1]))
            study.compare(
                f"{ID}.M{M}.cond", pub["cond"], c, quantity="cond(A)", params=params,
                if_differs="thesis-error",
                note="the printed 1.0 is the SISO statement 'M = 1 gives cond(A) = 1' (one "
                     "column) carried into a two-input table: with M = 1 A has two columns, "
                     f"of norm {norms[0]:.1f} and {norms[1]:.1f} with cosine {cosine:.3f}, so "
                     f"cond(A) = {c:.2f} (single channels: table4_2_single_channel)")
        else:
            study.compare(f"{ID}.M{M}.cond", pub["cond"], c, quantity="cond(A)",
                          params=params, if_differs="unexplained", note=unexplained)
        study.compare(f"{ID}.M{M}.ve", pub["ve"], ve, quantity="variance explained (%)",
                      params=params, if_differs="unexplained", note=unexplained)
        study.compare(f"{ID}.M{M}.pole", pub["pole"], poles.dominant,
                      quantity="dominant closed-loop pole (exact)", params=params,
                      if_differs="unexplained",
                      note=f"{pole_note}naive eigvals {poles.dominant_naive.real:.4f}; "
                           f"{unexplained}",
                      pole=True)
        rows.append([M, 0.0, c, ve, poles.dominant])
    A8 = design.dynamic_matrix(S, P, 8)
    ctrl = design.unconstrained(model, P, 8, lam=100.0)
    pole = closed_loop_poles(model, ctrl.K).dominant
    params = {"P": P, "M": 8, "lam": 100.0}
    c410, cw = design.cond_lam(A8, 100.0), design.cond_weighted(A8, 100.0)
    study.compare(f"{ID}.M8_lam100.cond", PUBLISHED_LAM100["cond"], c410,
                  quantity="Cond(A, lam) = ((S_max^2 + lam) / (S_min^2 + lam))^(1/2), eq. 4.10",
                  params=params, if_differs="unexplained",
                  note="eq. 4.10, the measure of the same kind as the cond(A) of the lam = 0 "
                       f"rows; the squared measure cond(A^T A + lam I) is {cw:.2f} "
                       f"(ch4.table4_2.M8_lam100.cond_squared); {unexplained}")
    study.compare(f"{ID}.M8_lam100.cond_squared", PUBLISHED_LAM100["cond"], cw,
                  quantity="cond(A^T A + lam I) (a squared measure)", params=params,
                  if_differs="unexplained", role="reading",
                  note="second reading: the normal-equation matrix, whose condition is the "
                       "square of eq. 4.10's at lam = 0, so it is not comparable with the "
                       "cond(A) rows")
    study.compare(f"{ID}.M8_lam100.pole", PUBLISHED_LAM100["pole"], pole,
                  quantity="dominant closed-loop pole (exact)", params=params,
                  if_differs="unexplained", note=pole_note + unexplained, pole=True)
    rows.append([8, 100.0, c410, "", pole])
    study.table("table4_2", ["M", "lam", "cond", "VE %", "dominant pole"], rows,
                title="Table 4.2 recomputed (cond is cond(A) for lam = 0, "
                      "Cond(A, lam) of eq. 4.10 for lam = 100)")
    _single_channel_reading(study, S)
    _kmpc(study, model)
    _figure_4_3(study)


def _single_channel_reading(study, S) -> None:
    """Evidence: cond = 1.0 at M = 1 is what one SISO channel gives, not the 2x2 matrix."""
    names = ["g11", "g12", "g21", "g22"]
    rows = []
    for k, (j, l) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        s = S[:, j, l]
        A_a = design.dynamic_matrix(s, P, P)
        conds = [design.cond(design.dynamic_matrix(s, P, M)) for M in PUBLISHED]
        ves = [100 * design.variance_explained(A_a, design.dynamic_matrix(s, P, M))
               for M in PUBLISHED]
        rows.append([names[k], *conds, *ves])
    columns = ["channel", *[f"cond M={M}" for M in PUBLISHED],
               *[f"VE% M={M}" for M in PUBLISHED]]
    study.table("table4_2_single_channel", columns, rows,
                title="Single-channel reading (each SISO channel alone, P = 20): the printed "
                      "cond 1.0 at M = 1 appears, the other printed rows do not")


def _kmpc(study, model) -> None:
    K_T = design.unconstrained(model, P, 8).K.T
    blk1, blk2 = model.blocks
    printed = np.array(K_T_BLOCK1 + K_T_BLOCK2)
    computed = np.vstack([K_T[blk1], K_T[blk2][: len(K_T_BLOCK2)]])
    diff = computed - printed
    rms = float(np.sqrt(np.mean(diff**2)))
    worst = np.unravel_index(np.argmax(np.abs(diff)), diff.shape)
    study.new("ch4.kmpc_woodberry.rms", rms,
                  quantity="RMS(K_mpc^T computed - printed)", params={"P": P, "M": 8, "lam": 0.0},
                  note="not a printed number (the thesis prints the matrix, compared entry by "
                       f"entry in the table kmpc_woodberry); over {printed.size} legible "
                       "entries; largest difference "
                       f"{diff[worst]:+.4f} at state {worst[0]}, input {worst[1] + 1}; "
                       f"max |K| = {np.max(np.abs(printed)):.4f}")
    study.table("kmpc_woodberry", ["state", "printed R_f", "printed V_b", "computed R_f",
                                   "computed V_b"],
                [[i, *printed[i], *computed[i]] for i in range(printed.shape[0])],
                title="K_mpc^T, M = 8, lam = 0 (block 2 row 20 is missing in the OCR)")


def _slow_zero() -> float:
    """The real transmission zero of det G(s) between the slowest pole and 0 (Wood & Berry).

    ``det G(s) = g11 g22 - g12 g21`` with ``g = k e^(-d s) / (tau s + 1)`` per channel,
    evaluated from the channels' printed gains, time constants and dead times.
    """
    def g(ch, x):
        return ch.num[0] / (ch.den[0] * x + ch.den[1]) * np.exp(-ch.delay * x)

    (g11, g12), (g21, g22) = PLANT.channels

    def det(x):
        return g(g11, x) * g(g22, x) - g(g12, x) * g(g21, x)

    slowest = -min(ch.den[1] / ch.den[0] for row in PLANT.channels for ch in row)
    xs = np.linspace(slowest * 0.999, -1e-6, 400)
    vals = det(xs)
    k = int(np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[-1])
    return float(brentq(det, xs[k], xs[k + 1], xtol=1e-14))


def _figure_4_3(study) -> None:
    N = 60
    S = PLANT.step(N)
    gains = PLANT.dcgain()
    settle = max(settling_index(S[:, i, j], final=gains[i, j], band=0.01)
                 for i in range(2) for j in range(2))
    study.qualitative(f"{ID}.fig4_3.settling", passed=settle <= PUBLISHED_SETTLING + 1,
                      quantity="samples for the slowest channel to stay within 1 % of its gain",
                      params={"Ts": 2.5, "band": 0.01},
                      note=f"thesis: 40 steps; computed {settle}")
    fig, axes = plt.subplots(2, 2, figsize=(7.5, 5.0), sharex=True)
    k = np.arange(1, N + 1)
    names = [["R_f -> X_d", "V_b -> X_d"], ["R_f -> X_b", "V_b -> X_b"]]
    for i in range(2):
        for j in range(2):
            ax = axes[i, j]
            ax.plot(k, S[:, i, j], "k.-", ms=2, lw=1)
            ax.axhline(gains[i, j], color="0.6", ls="--", lw=0.8)
            ax.set_title(names[i][j], fontsize=9)
    for ax in axes[1]:
        ax.set_xlabel("sample (Ts = 2.5 min)")
    fig.suptitle("Fig. 4.3: step responses of the Wood & Berry column")
    fig.tight_layout()
    study.figure("fig4_3", fig)
