"""Controllability and observability of the dual model, sec. 2.5 (pp. 24-27).

Case (sec. 2.5.1): 1/((s+1)(3s+1)(5s+1)), Ts = 1.  The printed model is the
absolute-input variant (eq. 2.16) with the full third-order A(q^-1) in the last
row and theta = [h_1 .. h_12] (n = 11, 12 states); its last row is printed to 4
decimals, and det / cond / rank of C depend on that rounding (REPRODUCTION.md).
So C is evaluated for the exact model and for the printed one (row rounded; theta
at full precision, or also rounded -- both readings are recorded).  Sec. 2.5.2:
staircase (``ctrbf``-style) of the exact model, steady-state controllability of
the eq. 2.14 model, and the observability identity (eq. 2.17).
"""

from __future__ import annotations

import math

import numpy as np

from studies.cases import THIRD_ORDER
from workbench.analysis.controllability import (
    ctrb_summary,
    ctrbf_default_tol,
    numerical_rank,
    obsv,
    staircase,
    steady_state_controllable,
)
from workbench.model.dualmodel import DualModel

ID = "ch2.controllability"
TITLE = "Controllability of the dual-model states: conditioning, staircase, steady state"
SOURCE = "Sec. 2.5 (p. 24), 2.5.1 (pp. 25-26), 2.5.2 (pp. 26-27)"

PROCESS = THIRD_ORDER
N = 11  # 12 states

#: Sec. 2.5.1 (p. 25): the printed model.
PRINTED_LAST_ROW = ["0.2158", "-1.1514", "1.9031"]        # Phi[12, 10..12]
PRINTED_THETA = {1: "0.0077", 2: "0.0358", 3: "0.0629", 11: "0.0539", 12: "0.0465"}
#: Sec. 2.5.1 (p. 25): conditioning of C = [theta, Phi theta, .., Phi^11 theta].
PRINTED_C = dict(det="1.18e-65", cond="3.42e10", rank="12")
#: Extra explicit rank tolerances (absolute, on the singular values of C).
RANK_TOLS = {"1e-20": 1e-20, "1e-10": 1e-10, "1e-5": 1e-5}

#: Sec. 2.5.2 (p. 26): the controllable subsystem of the similarity transformation.
PRINTED_PHI_C = [["0.1397", "0.1617", "0.0000"],
                 ["-0.6184", "0.7701", "0.2028"],
                 ["0.1227", "-0.1979", "0.9934"]]
PRINTED_THETA_C = ["0.00", "0.00", "0.2330"]
PRINTED_EIG = ["0.3679", "0.7165", "0.8187"]
#: Staircase rank tolerance (absolute): REPRODUCTION.md, "about 1e-13".
STAIRCASE_TOL = 1e-13


def _models() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    exact = DualModel.from_plant(PROCESS, N, form="absolute")
    Phi_r = exact.Phi.copy()
    Phi_r[-1, -3:] = [float(v) for v in PRINTED_LAST_ROW]
    return {
        "exact": (exact.Phi, exact.theta),
        "rounded": (Phi_r, exact.theta),
        "rounded_theta": (Phi_r, np.round(exact.theta, 4)),
    }


READINGS = {
    "exact": "exact model (full-precision last row and theta)",
    "rounded": "printed last row (4 decimals), theta at full precision",
    "rounded_theta": "printed last row and theta both rounded to 4 decimals",
}
WHY = {
    "exact": ("numerical-artifact", "the exact model's C has rank 3 in exact arithmetic (its "
              "columns are windows of a 3rd-order impulse response); its 9 small singular values "
              "are rounding noise, so det and cond are noise; the printed values come from the "
              "4-decimal last row"),
    "rounded": ("unexplained", "printed last row (4 decimals), full-precision theta: the reading "
                "that reproduces the printed det, cond and rank"),
    "rounded_theta": ("unspecified-in-thesis", "alternative reading (theta also rounded to the "
                      "printed 4 decimals); rejected: it does not give the printed numbers"),
}


def run(study) -> None:
    models = _models()
    exact_Phi, exact_theta = models["exact"]
    _printed_model(study, exact_Phi, exact_theta)
    summaries = {}
    for name, (Phi, theta) in models.items():
        summaries[name] = s = ctrb_summary(Phi, theta)  # MATLAB rank default, recorded
        reason, why = WHY[name]
        params = {"model": READINGS[name], "n": N, "nx": 12}
        study.compare(f"ch2.ctrb.{name}.det", PRINTED_C["det"], s.det, quantity="det(C)",
                      params={**params, "method": "slogdet (LU)", "log10|det|": s.log10_abs_det},
                      if_differs=reason, note=_det_note(s, why, name == "rounded"))
        study.compare(f"ch2.ctrb.{name}.cond", PRINTED_C["cond"], s.cond,
                      quantity="cond(C), 2-norm", params=params, if_differs=reason, note=why)
        study.compare(f"ch2.ctrb.{name}.rank", PRINTED_C["rank"], s.rank, quantity="rank(C)",
                      params={**params, "tol": s.rank_tol, "tol_rule": s.rank_tol_rule},
                      if_differs=reason, note=f"sigma_min = {s.singular_values[-1]:.3g}; " + (
                          why if name != "rounded_theta" else "rank alone does not tell the "
                          "readings apart (det and cond do)"))
        if name != "rounded_theta":
            for label, tol in RANK_TOLS.items():
                study.new(f"ch2.ctrb.{name}.rank_tol{label}", numerical_rank(s.C, tol).rank,
                          quantity="rank(C) at an explicit tolerance",
                          params={**params, "tol": tol, "tol_rule": "explicit"})
    ex, ro = summaries["exact"], summaries["rounded"]
    study.qualitative(
        "ch2.ctrb.full_rank_claim", passed=ex.rank == 12,
        quantity="'excluding the time delay, the controllability matrix is full-rank' (p. 25)",
        params={"tol_rule": ex.rank_tol_rule},
        note=f"exact model: rank {ex.rank} (sigma_3 = {ex.singular_values[2]:.3g}, sigma_4 = "
             f"{ex.singular_values[3]:.3g} = rounding noise), consistent with the 3-dimensional "
             f"controllable part of sec. 2.5.2; the printed full rank 12 holds only for the "
             f"4-decimal last row (sigma_4 = {ro.singular_values[3]:.3g}, sigma_12 = "
             f"{ro.singular_values[-1]:.3g}), whose rounding breaks the 3rd-order recursion")
    study.table(
        "ch2_ctrb_singular_values", ["i"] + [f"sigma_i {k}" for k in summaries],
        [[i + 1] + [float(summaries[k].singular_values[i]) for k in summaries]
         for i in range(12)],
        title="Singular values of C = [theta, Phi theta, .., Phi^11 theta] (sec. 2.5.1); "
              + "; ".join(f"{k}: {v}" for k, v in READINGS.items()))
    study.log("Sec. 2.5.1 is reproduced by the printed last row (4 decimals) with theta at full "
              "precision; rounding theta too, or the exact model, does not give the printed "
              "det / cond / rank. The exact model's C has rank 3: the full rank is an artifact "
              "of the rounded row. Sec. 2.5.2 is reproduced by the staircase of the exact model "
              f"at the absolute Krylov tolerance {STAIRCASE_TOL:g}.")
    _staircase(study, *models["exact"], models["rounded"])
    _steady_state_and_observability(study)


def _det_note(s, why: str, digits: bool) -> str:
    if not digits:
        return f"det(C) = {s.det_text}; {why}"
    mant = abs(float(s.det_text.partition("e")[0]))
    return (f"det(C) = {s.det_text} (3 digits: rounded {mant:.2f}, truncated "
            f"{math.floor(mant * 100) / 100:.2f}); {why}")


def _printed_model(study, Phi: np.ndarray, theta: np.ndarray) -> None:
    for j, printed in enumerate(PRINTED_LAST_ROW):
        study.compare(f"ch2.ctrb.model.phi_last.{j + 1}", printed, Phi[-1, 9 + j],
                      quantity=f"Phi[12, {10 + j}] (coefficient of A(q^-1), exact)",
                      params={"form": "absolute (eq. 2.16)"})
    for i, printed in PRINTED_THETA.items():
        study.compare(f"ch2.ctrb.model.theta.{i}", printed, theta[i - 1, 0],
                      quantity=f"theta_{i} = h_{i} (exact ZOH impulse coefficient)",
                      params={"form": "absolute (eq. 2.16)"})


def _staircase(study, Phi, theta, rounded) -> None:
    st = staircase(Phi, theta, STAIRCASE_TOL)  # ctrbf layout: uncontrollable part first
    default = ctrbf_default_tol(Phi)
    params = {"model": READINGS["exact"], "tol": STAIRCASE_TOL, "order": st.order}
    res = st.residuals
    study.new("ch2.ctrbf.nc", st.nc, quantity="controllable dimension (Krylov staircase)",
              params=params, note=f"Krylov residuals {', '.join(f'{r:.3g}' for r in res)}: the "
              f"tolerance must fall between {res[-1]:.2g} and {res[-2]:.3g}")
    study.new("ch2.ctrbf.nc_default_tol", staircase(Phi, theta, default).nc,
              quantity="controllable dimension at ctrbf's default tolerance 12 ||Phi||_1 eps",
              params={**params, "tol": default},
              note="the default is below the 4th residual: nothing is split off")
    study.new("ch2.ctrbf.rounded.nc", staircase(*rounded, STAIRCASE_TOL).nc,
              quantity="controllable dimension of the printed (rounded-row) model",
              params={**params, "model": READINGS["rounded"]},
              note="the printed Phi_c needs the full-precision model")
    sign = ("sign convention: q_1 = +theta/||theta||, positive Arnoldi couplings (each new "
            "direction is its normalised Gram-Schmidt residual); rows in reversed Krylov order as "
            "ctrbf lists them; no +-1 similarity was needed to meet the printed signs")
    printed = np.array(PRINTED_PHI_C, dtype=float)
    study.compare("ch2.ctrbf.phi_c", "0.0000", float(np.max(np.abs(st.Phi_c - printed))),
                  quantity="max |Phi_c - printed Phi_c|", params=params, note=sign)
    for i in range(3):
        for j in range(3):
            study.compare(f"ch2.ctrbf.phi_c.{i + 1}{j + 1}", PRINTED_PHI_C[i][j],
                          st.Phi_c[i, j], quantity=f"Phi_c[{i + 1},{j + 1}]", params=params)
    tc = st.theta_c[:, 0]
    study.compare("ch2.ctrbf.theta_c", "0.0000",
                  float(np.max(np.abs(tc - np.array(PRINTED_THETA_C, dtype=float)))),
                  quantity="max |theta_c - printed theta_c|", params=params,
                  note=f"theta_c = ||theta|| e_3 = {np.linalg.norm(theta):.6f} e_3; {sign}")
    for i, printed_i in enumerate(PRINTED_THETA_C):
        study.compare(f"ch2.ctrbf.theta_c.{i + 1}", printed_i, tc[i],
                      quantity=f"theta_c[{i + 1}]", params=params)
    eig = np.sort(st.controllable_poles.real)
    imag = float(np.max(np.abs(st.controllable_poles.imag)))
    study.compare("ch2.ctrbf.eig", "0.0000",
                  float(np.max(np.abs(eig - np.array(PRINTED_EIG, dtype=float)))),
                  quantity="max |eig(Phi_c) - printed|", params=params,
                  note=f"max |imag| = {imag:.1g}")
    for i, printed_i in enumerate(PRINTED_EIG):
        study.compare(f"ch2.ctrbf.eig.{i + 1}", printed_i, eig[i],
                      quantity=f"eigenvalue {i + 1} of Phi_c (ascending)", params=params, pole=True)
    plant_poles = np.sort(PROCESS.discrete_poles()[0].real)
    gap = float(np.max(np.abs(eig - plant_poles)))
    study.qualitative("ch2.ctrbf.dominant_poles", passed=gap < 1e-10 and imag < 1e-10,
                      quantity="the three open-loop poles are controllable (sec. 2.5.2)",
                      params=params, note=f"eig(Phi_c) - (e^-1, e^-1/3, e^-1/5): max {gap:.2g}")
    orth = float(np.max(np.abs(st.T @ st.T.T - np.eye(st.nx))))
    zero = float(np.max(np.abs(st.Phi_zero)))
    tz = float(np.max(np.abs(st.theta_uc)))
    study.qualitative("ch2.ctrbf.structure", passed=max(orth, zero, tz) < 1e-12,
                      quantity="T orthogonal, Phi_bar = [[Phi_uc, 0], [Phi_21, Phi_c]], "
                               "theta_bar = [0; theta_c]",
                      params=params, note=f"max |T T^T - I| = {orth:.2g}, max |zero block| = "
                      f"{zero:.2g}, max |theta_uc| = {tz:.2g}")


def _steady_state_and_observability(study) -> None:
    ss_model = DualModel.from_plant(PROCESS, N, steady_state=True)  # eq. 2.14
    for by, expected in (("du", True), ("u", False)):
        r = steady_state_controllable(ss_model, by=by)
        study.qualitative(
            f"ch2.ss_ctrb.{by}", passed=r.controllable is expected,
            quantity=f"x_ss(k+1) = x_ss(k) + b {by}(k) is "
                     f"{'' if expected else 'not '}controllable by {by} (sec. 2.5.2)",
            params={"model": "eq. 2.14 (incremental) + steady-state state" if by == "du" else
                    "eq. 2.16 (absolute) + steady-state state", "nx": r.nx, "tol": r.tol},
            note=f"input coefficient b = {r.input_coefficient[0, 0]:g}; ||e_ss^T C|| = "
                 f"{r.row_norm[0]:.4g} (threshold {r.threshold:.2g}), rank {r.row_rank[0]}; "
                 f"distance of e_ss from the controllable subspace {r.distance[0]:.3g}")
    model = DualModel.from_plant(PROCESS, N, form="absolute")
    O = obsv(model.Phi, model.H)
    dev = float(np.max(np.abs(O - np.eye(model.nx))))
    study.qualitative("ch2.obsv.identity", passed=dev == 0.0,
                      quantity="[H; H Phi; ..; H Phi^n] = I_(n+1) (eq. 2.17)",
                      params={"model": READINGS["exact"], "nx": model.nx},
                      note=f"max |O - I| = {dev:g} (exact, no rounding)")
