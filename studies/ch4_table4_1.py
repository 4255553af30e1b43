"""Table 4.1 (thesis p. 58) and Fig. 4.1 (p. 57): reduced control horizon conditioning.

Case: (0.0014 q^-1 + 0.0054 q^-2) / (1 - 1.94 q^-1 + 0.9527 q^-2), P = 20,
exact dual model with n = P (A(q^-1) Delta in the last row), lam = 0.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from studies.cases import TABLE_4_1_PROCESS as PROCESS
from workbench import design
from workbench.analysis import closed_loop_poles
from workbench.analysis.extended import design_poles
from workbench.analysis.response import settling_index
from workbench.model.dualmodel import DualModel

ID = "ch4.table4_1"
TITLE = "Dynamic matrix conditioning using reduced control horizon"
SOURCE = "Table 4.1 (p. 58), Fig. 4.1 (p. 57)"

P = 20
#: Table 4.1 as printed: cond(A), variance explained (%), dominant closed-loop pole.
PUBLISHED = {
    1: dict(cond="1", ve="95.93", pole="0.928+0.0973j"),
    2: dict(cond="41.97", ve="99.28", pole="0.8008"),
    3: dict(cond="668.81", ve="99.65", pole="0.2277"),
    4: dict(cond="2.49e3", ve="99.75", pole="-0.2428+0.0073j"),
    20: dict(cond="7.44e14", ve="100", pole="-0.2593"),
}
#: Sec. 4.4.1 text: "would require over 150 steps to reach the steady state".
PUBLISHED_SETTLING = 150


def _fmt(z: complex) -> str:
    return f"{z.real:.4f}{z.imag:+.4f}j" if abs(z.imag) > 5e-5 else f"{z.real:.4f}"


def run(study) -> None:
    model = DualModel.exact(PROCESS, n=P)
    S = model.step(P)[:, 0, 0]
    A_a = design.dynamic_matrix(S, P, P)
    rows = []
    for M, pub in PUBLISHED.items():
        A = design.dynamic_matrix(S, P, M)
        ctrl = design.unconstrained(model, P, M)
        poles = design_poles(ctrl)  # extended precision where double is not enough (M = 20)
        params = {"P": P, "M": M, "n": P, "lam": 0.0}
        study.compare(f"{ID}.M{M}.cond", pub["cond"], design.cond(A), quantity="cond(A)",
                      params=params, if_differs="unexplained")
        study.compare(f"{ID}.M{M}.ve", pub["ve"], 100 * design.variance_explained(A_a, A),
                      quantity="variance explained r (%)", params=params, if_differs="unexplained")
        exact, naive = poles.dominant, poles.dominant_naive
        row = [M, design.cond(A), 100 * design.variance_explained(A_a, A), exact, naive]
        truncated = None
        if M == P:
            pinv = design.unconstrained(model, P, M, solve="pinv")
            truncated = closed_loop_poles(model, pinv.K).dominant
            study.compare(
                f"{ID}.M{M}.pole_truncated", pub["pole"], truncated,
                quantity="dominant pole, rank-truncated pinv (rcond = 20 eps)",
                params={**params, "rank": pinv.rank}, if_differs="unexplained",
                note=f"pinv keeps rank {pinv.rank} of {M} (sigma_min below 20 eps sigma_max)",
                pole=True, role="reading",
            )
        why = _pole_note(M, poles, truncated)
        study.compare(f"{ID}.M{M}.pole", pub["pole"], exact,
                      quantity="dominant closed-loop pole (exact, Krylov)",
                      params={**params, "krylov_tol": poles.tol, "precision": poles.precision,
                              "error_bound": "< 1e-12" if poles.error_bound < 1e-12
                              else f"{poles.error_bound:.0e}"},
                      if_differs="numerical-artifact", note=why, pole=True)
        study.compare_artifact(
            f"{ID}.M{M}.pole_naive", pub["pole"], naive, exact,
            quantity="dominant pole, numpy eigvals of Phi - theta K",
            params=params, if_differs="numerical-artifact",
            note="eigvals of the full 21x21 loop; its small poles are rounding noise "
                 "of a nilpotent block, so their digits depend on the LAPACK build", pole=True,
            role="reading")
        rows.append(row + [truncated if truncated is not None else ""])
    study.table("table4_1", ["M", "cond(A)", "VE %", "pole exact", "pole naive eigvals",
                             "pole truncated pinv"], rows,
                title="Table 4.1 recomputed (P = 20, n = 20, lam = 0)")
    _figure_4_1(study)


def _pole_note(M: int, poles, truncated) -> str:
    small = [z for z in poles.exact if abs(z) < 1e-5]
    text = (f"exact poles {', '.join(_fmt(z) for z in poles.exact[:3])} ... "
            f"({len(small)} of {poles.exact.size} at 0 within 1e-5; controllable part "
            f"dim {poles.controllable_dim}); naive eigvals dominant "
            f"{_fmt(poles.dominant_naive)} (spectral radius {poles.spectral_radius_naive:.4f})")
    if truncated is not None:
        text += (f"; the exact inverse cancels the zero at -3.857 (unstable pole); the printed "
                 f"value is the rank-truncated pinv's {_fmt(truncated)}")
    return text


def _figure_4_1(study) -> None:
    N = 200
    S = PROCESS.step(N)
    gain = float(PROCESS.dcgain())
    ts = settling_index(S, final=gain, band=0.01)
    study.qualitative(
        f"{ID}.fig4_1.settling", passed=ts > PUBLISHED_SETTLING,
        quantity="samples to stay within 1 % of the gain",
        params={"band": 0.01}, note=f"thesis: over {PUBLISHED_SETTLING} steps; computed {ts} "
        f"samples (gain {gain:.4f}, peak {S.max():.4f} at k = {int(np.argmax(S)) + 1})")
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(np.arange(1, N + 1), S, "k-", lw=1.2, label="S_i (exact)")
    ax.axhline(gain, color="0.5", ls="--", lw=0.8, label=f"gain {gain:.3f}")
    ax.axvline(P, color="tab:red", ls=":", lw=0.8, label="P = 20")
    ax.set_xlabel("sample i")
    ax.set_ylabel("step response")
    ax.set_title("Fig. 4.1: step response of the under-damped process")
    ax.legend(loc="lower right")
    study.figure("fig4_1", fig)
