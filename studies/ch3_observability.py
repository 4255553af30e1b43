"""Observability of the augmented dual model, sec. 3.4.1 (pp. 39-41).

Case: the Fig. 3.1 model (n = 8, nr = 1) of the sec. 3.6 process, linearised
about its true impulse coefficients h_1..h_9 and r = exp(-1/5) (the slowest
pole).  Published: "no matter what values are used in u(k), x_(n+1)(k) and r,
the maximum column rank of O is n + 2" (for a constant input; the thesis's
O is the time-invariant one).  With a time-varying (PRBS) input the linearisation
along the trajectory is full rank (REPRODUCTION.md).  Ranks use an explicit
relative singular-value tolerance.
"""

from __future__ import annotations

import numpy as np

from studies import ch3_case as case
from workbench.identification import augmented_observability, prbs

ID = "ch3.observability"
TITLE = "Observability of the augmented (state + parameter) dual model"
SOURCE = "Sec. 3.4.1 (pp. 39-41)"

N = 8
TOL = 1e-10
CHECK_TOLS = (1e-8, 1e-12)
N_RANGE = range(1, 13)
#: Extra rows for the PRBS case: a window of 2 dim samples may hold a single PRBS level
#: (each bit lasts HOLD samples), which is a constant input again.
PRBS_EXTRA_ROWS = 8 * case.HOLD


def _nominal(n: int):
    return case.PROCESS.impulse(n + 1), [case.SLOW_POLE]


def _u_prbs(rows: int) -> np.ndarray:
    return prbs(rows, amplitude=case.AMPLITUDE, hold=case.HOLD, seed=case.PRBS_SEED)


def _evidence(res, others) -> str:
    kept, dropped = res.gap
    alt = ", ".join(f"tol {t:g}: rank {o.rank}" for t, o in others)
    return (f"dim {res.dim}; relative singular values at the cut {kept:.3g} (kept) / "
            f"{dropped:.3g} (dropped); {alt}")


def run(study) -> None:
    h, r = _nominal(N)
    dim = 2 * (N + 1) + 1
    rows = 2 * dim
    params = {"n": N, "nr": 1, "h": "true h_1..h_9", "r": round(case.SLOW_POLE, 6),
              "rows": rows, "tol": TOL}
    const = augmented_observability(h, r, 1.0, X0="steady", rows=rows, tol=TOL)
    others = [(t, augmented_observability(h, r, 1.0, rows=rows, tol=t)) for t in CHECK_TOLS]
    study.compare("ch3.observability.rank_constant_u", str(N + 2), const.rank,
                  quantity="rank of the augmented observability matrix, constant input",
                  params={**params, "u": 1.0, "X0": "steady state"},
                  if_differs="unexplained", note=_evidence(const, others))
    prows = rows + PRBS_EXTRA_ROWS
    u = _u_prbs(prows)
    varying = augmented_observability(h, r, u, X0="steady", rows=prows, tol=TOL)
    others = [(t, augmented_observability(h, r, u, rows=prows, tol=t)) for t in CHECK_TOLS]
    study.new("ch3.observability.rank_prbs", varying.rank,
              quantity="rank of the augmented observability matrix, PRBS input "
                       "(linearised along the trajectory)",
              params={**params, "rows": prows,
                      "u": f"PRBS hold {case.HOLD}, seed {case.PRBS_SEED}",
                      "X0": "steady state for u(0)"},
              note=("full rank; " if varying.rank == dim else "") + _evidence(varying, others))
    transient = augmented_observability(h, r, 1.0, X0=np.zeros(N + 1), rows=rows, tol=TOL)
    study.new("ch3.observability.rank_constant_u_transient", transient.rank,
              quantity="rank, constant input along the transient from rest (X0 = 0)",
              params={**params, "u": 1.0, "X0": "0"},
              note="the thesis's O is time-invariant (x_(n+1) frozen); along a transient "
                   "x_(n+1)(k) varies, which separates r from h_(n+1): one more observable "
                   "direction. " + _evidence(transient, []))
    frozen = augmented_observability(h, r, 1.0, X0=np.linspace(-1, 1, N + 1), rows=rows,
                                     frozen=True, tol=TOL)
    study.new("ch3.observability.rank_constant_u_frozen", frozen.rank,
              quantity="rank of the time-invariant O at a non-equilibrium state (frozen "
                       "linearisation, as in the thesis's derivation)",
              params={**params, "u": 1.0, "X0": "linspace(-1, 1)"},
              note=_evidence(frozen, []))

    const_ok, prbs_ok, rows_tab = [], [], []
    for n in N_RANGE:
        hn, rn = _nominal(n)
        d = 2 * (n + 1) + 1
        c = augmented_observability(hn, rn, 1.0, rows=2 * d, tol=TOL)
        pr = 2 * d + PRBS_EXTRA_ROWS
        p = augmented_observability(hn, rn, _u_prbs(pr), rows=pr, tol=TOL)
        const_ok.append(c.rank == n + 2)
        prbs_ok.append(p.rank == d)
        rows_tab.append([n, d, c.rank, p.rank, c.gap[1], p.gap[0]])
    study.qualitative("ch3.observability.rank_constant_u.all_n", passed=bool(all(const_ok)),
                      quantity="rank = n + 2 for a constant input, n = 1..12",
                      params={"nr": 1, "tol": TOL},
                      note="ranks " + ", ".join(f"n={r_[0]}: {r_[2]}" for r_ in rows_tab))
    study.qualitative("ch3.observability.rank_prbs.all_n", passed=bool(all(prbs_ok)),
                      quantity="full rank 2(n + 1) + 1 with a PRBS input, n = 1..12",
                      params={"nr": 1, "tol": TOL, "rows": f"2 dim + {PRBS_EXTRA_ROWS}"},
                      note="ranks " + ", ".join(f"n={r_[0]}: {r_[3]}/{r_[1]}"
                                                for r_ in rows_tab))
    study.table("ch3_observability_rank", ["n", "dim", "rank constant u", "rank PRBS",
                                           "first dropped sv (constant)",
                                           "smallest sv (PRBS)"], rows_tab,
                title=f"Augmented observability rank (relative tolerance {TOL:g}; rows: "
                      f"2 dim for constant u, 2 dim + {PRBS_EXTRA_ROWS} for PRBS; true h and "
                      "r = exp(-1/5))")
