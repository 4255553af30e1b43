"""Sec. 6.4 (pp. 109-116): robustness by root loci -- gain and time-delay margins.

Case (sec. 6.4.1): process 1/(s+1), Ts = 0.3, exact dual model (slow mode
a = e^-0.3, last row from A2 Delta), n = 9 (theta = S_1..S_10 as in the sec. 6.3
example, sum S_i^2 = 5.7814; every n >= 1 gives the same loop poles apart from
extra poles at 0).  The closed loop is eq. 6.1 with the DMC observer L = [1..1]
(an IMC structure): workbench.analysis.loops.mismatch_loop, exact poles by the
Kalman split.  Gain margins are exact (unit-circle crossings, workbench.analysis.margins);
time-delay margins are the largest integer Delta d for which every smaller delay
keeps the loop stable, under the strict (|z| < 1) and the marginal
(|z| <= 1 + 1e-8) rule.

Reading of Tables 6.4 and 6.5 (OCR lines ~3086-3111, p. 114).  Both tables are
legible in the OCR: every printed row carries exactly five integers under the
intact column headers (P = 5 7 9 11 13; M = 1..5), so no cell is left
uncompared.  Some rows are printed once for a range of lam: Table 6.4 has the
rows "0.0", "0.25 <= lam <= 1.0", "1.25 <= lam <= 2.0", "2.25 <= lam <= 3.0";
Table 6.5 has single rows 0.0 .. 1.25, 2.75, 3.0, 3.25 and one range row
"1.5 <= lam <= 2.5".  A range row is read as holding for every lam of the grid
the tables use (step 0.25, the spacing of Table 6.5's single rows) inside the
range, bounds included: Table 6.4 becomes 13 rows (lam = 0, 0.25, .., 3) x 5 = 65
cells and Table 6.5 14 rows (lam = 0, .., 3.25) x 5 = 70 cells.  Those grid
points are evidence, not printed numbers: the report counts each printed cell once
(20 + 50; a range row is one cell, ``ch6.table6_4.lam0.25-1.P5``, whose value is
the grid's when it is the same on the whole range), the marginal rule as the cell and
the strict rule as a second reading (role ``reading``), and the grid points of range
rows as role ``expanded``.  The row
lam = 2.75 of Table 6.5 (4 4 5 4 4) is not monotone in M; it is compared as
printed.

Figures 6.7 / 6.8 print no numbers; their curves are recomputed (M = 1; P = 9 as
the text says for Fig. 6.8) and the text's conclusions about them are checked.
Figs. 6.9-6.14 are closed-loop step responses (workbench.simulation.loop, unit setpoint
step at k = 0, true plant (1 + Delta k) G or G delayed by Delta d samples).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from workbench import design
from workbench.analysis.loops import mismatch_loop
from workbench.analysis.margins import delay_margin, gain_margins
from workbench.app.report.records import TIE_RTOL, strictly_increasing, trend
from workbench.loop.plant import Mismatch
from workbench.model import plants
from workbench.model.dualmodel import DualModel
from workbench.simulation import simulate

ID = "ch6.rootlocus"
TITLE = "Robustness analysis using root loci: gain and time-delay margins"
SOURCE = "Sec. 6.4 (pp. 109-116), Figs. 6.7-6.14 (pp. 110-116), Tables 6.4-6.5 (p. 114)"

PROCESS = plants.tf([1.0], [1.0, 1.0], Ts=0.3)
N_MODEL = 9
OBSERVER = "dmc"
LAM_STEP = 0.25

#: Figs. 6.9-6.12 (pp. 112-113), Delta k = 10: printed verdicts.
DK10 = {
    "a": dict(lam=2.0, P=7, M=1, printed="stable", fig="fig6_9"),
    "b": dict(lam=2.0, P=9, M=1, printed="unstable", fig="fig6_10"),
    "c": dict(lam=2.0, P=9, M=2, printed="stable", fig="fig6_11"),
    "d": dict(lam=0.5, P=9, M=2, printed="unstable", fig="fig6_12"),
}
#: Figs. 6.13-6.14 (pp. 115-116), Delta d = 5, lam = 3, P = 10: printed verdicts per M.
DD5 = {1: dict(printed="unstable", fig="fig6_13"), 2: dict(printed="stable", fig="fig6_14")}
DD5_CASE = dict(lam=3.0, P=10, delay=5)
#: Sec. 6.4.1, example 3 (p. 111): "the true allowable gain mismatch can be up to 5.0".
GAIN_BOUND = dict(lam=0.0, P=8, M=1, printed="5.0")

#: Table 6.4 (p. 114), M = 1, as printed: (lam_low, lam_high) -> margins for P = 5 .. 13.
TABLE_6_4_P = (5, 7, 9, 11, 13)
TABLE_6_4 = {
    (0.0, 0.0): (3, 3, 4, 4, 4),
    (0.25, 1.0): (3, 3, 4, 4, 4),
    (1.25, 2.0): (3, 4, 4, 4, 4),
    (2.25, 3.0): (4, 4, 4, 4, 4),
}
#: Table 6.5 (p. 114), P = 10, as printed: (lam_low, lam_high) -> margins for M = 1 .. 5.
TABLE_6_5_M = (1, 2, 3, 4, 5)
TABLE_6_5_P = 10
TABLE_6_5 = {
    (0.0, 0.0): (4, 1, 1, 1, 1),
    (0.25, 0.25): (4, 2, 2, 2, 2),
    (0.5, 0.5): (4, 3, 3, 2, 2),
    (0.75, 0.75): (4, 3, 3, 3, 3),
    (1.0, 1.0): (4, 4, 3, 3, 3),
    (1.25, 1.25): (4, 4, 4, 3, 3),
    (1.5, 2.5): (4, 4, 4, 4, 4),
    (2.75, 2.75): (4, 4, 5, 4, 4),
    (3.0, 3.0): (4, 5, 5, 5, 5),
    (3.25, 3.25): (4, 5, 5, 5, 5),
}
FIG6_7_P = (5, 7, 9, 11, 13)
FIG6_8_M = (1, 2, 3, 4, 5)
FIG6_8_P = 9
FIG_LAM = (0.0, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
STEPS_DK, STEPS_DD = 30, 300


def expand(table) -> dict[float, tuple[int, ...]]:
    """Printed rows -> one row per lam of the 0.25 grid (the reading in the docstring)."""
    rows = {}
    for (lo, hi), values in table.items():
        for lam in np.arange(lo, hi + 1e-9, LAM_STEP):
            rows[round(float(lam), 4)] = values
    return rows


def run(study) -> None:
    model = DualModel.exact(PROCESS, N_MODEL)

    def ctrl(lam, P, M):
        return design.unconstrained(model, P, M, lam)

    _gain_bound(study, ctrl)
    _dk10(study, ctrl)
    _delay_table(study, "table6_4", TABLE_6_4, TABLE_6_4_P, "P",
                 lambda lam, P: ctrl(lam, P, 1), fixed={"M": 1})
    _delay_table(study, "table6_5", TABLE_6_5, TABLE_6_5_M, "M",
                 lambda lam, M: ctrl(lam, TABLE_6_5_P, M), fixed={"P": TABLE_6_5_P})
    _dd5(study, ctrl)
    _gain_figures(study, ctrl)


def _fmt(lam: float) -> str:
    return f"{lam:g}"


def _gain_bound(study, ctrl) -> None:
    c = GAIN_BOUND
    gm = gain_margins(ctrl(c["lam"], c["P"], c["M"]), OBSERVER)
    cross = next(x for x in gm.crossings if x.gain > 0)
    study.compare(
        f"ch6.gain_margin.lam{_fmt(c['lam'])}_P{c['P']}_M{c['M']}", c["printed"],
        gm.gain_margin_up_marginal, quantity="largest gain mismatch Delta k (exact crossings)",
        params={k: c[k] for k in ("lam", "P", "M")}, if_differs="read-off-figure",
        note=f"the thesis's 'can be up to 5.0' is read off Fig. 6.7 (the comparison with Fig. "
             f"6.1(d) in sec. 6.3.4), an approximate value; the pole leaves the unit circle at "
             f"z = {cross.pole.real:+.4f} for Delta k = {cross.gain:.6f} (strict and marginal "
             "rule agree; bisection cross-check in tests); on a step of 0.5 the first "
             "unstable value is 5.0")


def _dk10(study, ctrl) -> None:
    for key, c in DK10.items():
        k = ctrl(c["lam"], c["P"], c["M"])
        loop = mismatch_loop(k, OBSERVER, gain=10.0)
        params = {"lam": c["lam"], "P": c["P"], "M": c["M"], "Delta k": 10}
        study.new(f"ch6.dk10.{key}.rho", loop.spectral_radius,
                  quantity="spectral radius of the eq. 6.1 loop (exact)", params=params,
                  note=f"dominant pole {loop.dominant:.4f}; naive eigvals rho "
                       f"{loop.spectral_radius_naive:.6f}; moving part dim "
                       f"{loop.family.co_dim}")
        res = simulate(k, PROCESS, STEPS_DK, mismatch=Mismatch(gain=10.0), observer=OBSERVER,
                       method="python")
        _verdict_item(study, f"ch6.dk10.{key}.verdict", c["printed"], loop, params, res)
        _response_figure(study, c["fig"], res, loop,
                         f"Delta k = 10, lam = {c['lam']:g}, P = {c['P']}, M = {c['M']}")


def _dd5(study, ctrl) -> None:
    c = DD5_CASE
    for M, d in DD5.items():
        k = ctrl(c["lam"], c["P"], M)
        loop = mismatch_loop(k, OBSERVER, delay=c["delay"])
        params = {"lam": c["lam"], "P": c["P"], "M": M, "Delta d": c["delay"]}
        study.new(f"ch6.dd5.M{M}.rho", loop.spectral_radius,
                  quantity="spectral radius of the eq. 6.1 loop (exact)", params=params,
                  note=f"dominant pole {loop.dominant:.4f}; naive eigvals rho "
                       f"{loop.spectral_radius_naive:.6f}")
        res = simulate(k, PROCESS, STEPS_DD, mismatch=Mismatch(delay=c["delay"]),
                       observer=OBSERVER, method="python")
        _verdict_item(study, f"ch6.dd5.M{M}.verdict", d["printed"], loop, params, res)
        _response_figure(study, d["fig"], res, loop,
                         f"Delta d = 5, lam = {c['lam']:g}, P = {c['P']}, M = {M}")


def _verdict_item(study, id_, printed, loop, params, res) -> None:
    computed = loop.verdict
    tail = np.abs(res.y[-10:, 0] - 1.0).max()
    study.qualitative(
        id_, passed=computed == printed, quantity="closed-loop stability as printed",
        params=params,
        note=f"thesis: {printed}; exact rho = {loop.spectral_radius:.6f} ({computed}); "
             f"simulated max |y - 1| over the last 10 of {res.y.shape[0]} samples = {tail:.3g}")


def _response_figure(study, name, res, loop, case) -> None:
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    ax1.plot(res.t, res.y[:, 0], "k.-", ms=4, lw=0.9, label="y (samples)")
    ax1.axhline(1.0, color="0.5", ls="--", lw=0.8, label="setpoint")
    ax1.set_ylabel("output y")
    ax1.legend(loc="best", fontsize=8)
    ax2.step(res.t, res.u[:, 0], "tab:blue", where="post", lw=1.1)
    ax2.set_ylabel("input u")
    ax2.set_xlabel("time")
    num = name.removeprefix("fig").replace("_", ".")
    fig.suptitle(f"Fig. {num}: {case}\nexact spectral radius {loop.spectral_radius:.4f} "
                 f"({loop.verdict})", fontsize=10)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.86, bottom=0.1, hspace=0.12)
    study.figure(name, fig)


def _delay_table(study, name, table, columns, col, make, fixed) -> None:
    rows = expand(table)
    hits = {"marginal": 0, "strict": 0}
    closest = (np.inf, "")
    misses = {"marginal": [], "strict": []}
    out = []
    single = {lo for lo, hi in table if lo == hi}
    grid: dict[tuple[float, int], dict[str, int | None]] = {}
    for lam, printed in rows.items():
        row_m, row_s = [], []
        for value, pub in zip(columns, printed, strict=True):
            dm = delay_margin(make(lam, value), OBSERVER)
            base = f"ch6.{name}.lam{_fmt(lam)}.{col}{value}"
            params = {"lam": lam, col: value, **fixed}
            rho = ", ".join(f"{r:.6f}" for r in dm.rho)
            for d, r in enumerate(dm.rho):
                if 1e-9 < abs(r - 1.0) < closest[0]:
                    closest = (abs(r - 1.0), f"lam {lam:g} {col} {value}, Delta d = {d}: "
                                             f"rho = {r:.7f}")
            grid[(lam, value)] = {"marginal": dm.marginal, "strict": dm.strict}
            # a single-lam row is the printed cell (marginal rule counted, strict a second
            # reading); a range row's grid points are expanded evidence (its cell below)
            printed_row = lam in single
            for rule, got, suffix in (("marginal", dm.marginal, ""), ("strict", dm.strict,
                                                                     ".strict")):
                reason, why = "unexplained", ""
                if got != pub and dm.marginal == pub:
                    first = 0 if dm.strict is None else dm.strict + 1
                    reason = "unspecified-in-thesis"
                    why = (f"the loop with Delta d = {first} has its dominant pole on |z| = 1 "
                           f"(rho - 1 = {dm.rho[first] - 1:.1e}); the thesis counts it as "
                           "tolerated, its stability rule is not stated; ")
                role = ("expanded" if not printed_row else
                        "printed" if rule == "marginal" else "reading")
                item = study.compare(
                    base + suffix, str(pub), got,
                    quantity=f"largest tolerated delay mismatch Delta d (samples, {rule} rule)",
                    params=params, if_differs=reason, role=role,
                    note=f"{why}exact rho for Delta d = 0..{dm.checked}: {rho}")
                if item.status == "match":
                    hits[rule] += 1
                else:
                    misses[rule].append(f"lam {lam:g} {col} {value}")
            row_m.append(dm.marginal)
            row_s.append(dm.strict)
        out.append([lam, *printed, *row_m, *row_s])
    for (lo, hi), printed in table.items():
        if lo == hi:
            continue
        lams = [x for x in rows if lo - 1e-9 <= x <= hi + 1e-9]
        for value, pub in zip(columns, printed, strict=True):
            for rule, suffix in (("marginal", ""), ("strict", ".strict")):
                got = [grid[(x, value)][rule] for x in lams]
                off = [g for g in got if g != pub]
                val = off[0] if off else got[0]
                study.compare(
                    f"ch6.{name}.lam{_fmt(lo)}-{_fmt(hi)}.{col}{value}{suffix}", str(pub), val,
                    quantity=f"largest tolerated delay mismatch Delta d (samples, {rule} rule), "
                             f"printed cell {lo:g} <= lam <= {hi:g}",
                    params={"lam": f"{lo:g}..{hi:g}", col: value, **fixed},
                    role="printed" if rule == "marginal" else "reading",
                    note="the printed range row as one cell: the value on the 0.25 lam grid "
                         "inside the range is " + ", ".join(
                             f"{x:g}: {g}" for x, g in zip(lams, got, strict=True))
                         + ("" if not off else f"; {len(off)} of {len(lams)} grid points "
                            "differ from the printed value"))
    n = len(rows) * len(columns)
    for rule in ("marginal", "strict"):
        miss = misses[rule]
        study.new(f"ch6.{name}.matches.{rule}", hits[rule],
                  quantity=f"printed cells reproduced ({rule} rule), of {n}",
                  params={"cells": n},
                  note=f"{hits[rule]} of {n} cells" + (f"; differ: {', '.join(miss)}"
                                                       if miss else "")
                  + f"; closest to the circle off it: {closest[1]}")
    head = [f"{col}={v}" for v in columns]
    study.table(name, ["lam", *[f"thesis {h}" for h in head], *[f"marginal {h}" for h in head],
                       *[f"strict {h}" for h in head]], out,
                title=f"{name.replace('table', 'Table ').replace('_', '.')}: time-delay margin "
                      f"(samples), thesis (range rows expanded) vs exact, {fixed}")


def _gain_figures(study, ctrl) -> None:
    lam = np.array(FIG_LAM)
    km7 = {P: np.array([gain_margins(ctrl(x, P, 1), OBSERVER).gain_margin_up_marginal
                        for x in lam]) for P in FIG6_7_P}
    km8 = {M: np.array([gain_margins(ctrl(x, FIG6_8_P, M), OBSERVER).gain_margin_up_marginal
                        for x in lam]) for M in FIG6_8_M}
    _gain_plot(study, "fig6_7", lam, km7, "P", "M = 1")
    _gain_plot(study, "fig6_8", lam, km8, "M", f"P = {FIG6_8_P}")
    study.table("fig6_7_fig6_8_gain_bounds",
                ["lam", *[f"P={P} (M=1)" for P in FIG6_7_P],
                 *[f"M={M} (P={FIG6_8_P})" for M in FIG6_8_M]],
                [[x, *[km7[P][i] for P in FIG6_7_P], *[km8[M][i] for M in FIG6_8_M]]
                 for i, x in enumerate(lam)],
                title="Gain bounds Delta k (exact) behind Figs. 6.7 and 6.8")
    _claims(study, "fig6_7", lam, km7, "P", "increasing P")
    _claims(study, "fig6_8", lam, km8, "M", "decreasing M", reverse=True)


def _gain_plot(study, name, lam, km, key, fixed) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for v, y in km.items():
        ax.plot(lam, y, marker="o", ms=3, lw=1.1, label=f"{key} = {v}")
    ax.set_xlabel("control weighting lam")
    ax.set_ylabel("gain bound Delta k")
    num = name.removeprefix("fig").replace("_", ".")
    ax.set_title(f"Fig. {num}: effect of {key} and lam on the gain bound ({fixed})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.9, bottom=0.12)
    study.figure(name, fig)


def _claims(study, name, lam, km, key, better, reverse=False) -> None:
    """The sec. 6.4.1 conclusions about Figs. 6.7 / 6.8, checked on the computed curves."""
    keys = sorted(km)
    grows = all(strictly_increasing(km[v]) for v in keys)
    study.qualitative(f"ch6.{name}.lam", passed=grows,
                      quantity="robustness increases as lam increases",
                      note=f"gain bound strictly increasing in lam for every curve (steps "
                           f"within rtol {TIE_RTOL:g} are ties, not increases): "
                           + "; ".join(f"{key} = {v}: {km[v][0]:.3f} -> {km[v][-1]:.3f}"
                                       for v in keys))
    for end, label, sign in ((0, "small", 1), (-1, "large", -1)):
        vals = np.array([km[v][end] for v in keys])
        steps = trend(vals[::-1] if reverse else vals)  # in the order of "better"
        ok = all(s == sign for s in steps)
        ties = sum(s == 0 for s in steps)
        verb = "increases" if sign > 0 else "decreases"
        study.qualitative(
            f"ch6.{name}.{key}_{label}_lam", passed=ok,
            quantity=f"for {label} lam, {better} {verb} robustness",
            params={"lam": float(lam[end]), "tie_rtol": TIE_RTOL},
            note=f"gain bounds at lam = {lam[end]:g}: "
                 + ", ".join(f"{key} = {v}: {x:.3f}" for v, x in zip(keys, vals, strict=True))
                 + (f"; {ties} of {len(steps)} steps tie within rtol {TIE_RTOL:g} (a tie is "
                    f"neither an increase nor a decrease)" if ties else ""))
