"""Exact gain margins (rank-one pencil) vs scan + bisection of the exact spectral radius to 1e-6.

Cases, each an :class:`~workbench.base.affine.AffineLoop` in the gain error ``Delta k``:

* Table 4.1 process (``studies.cases.TABLE_4_1_PROCESS``), exact model ``n = 20``,
  ``P = 20``, ``M = 2``, ``lam = 0``: eq. 6.1 loop, DMC observer;
* sec. 7.3.1 third-order process ``1/((s+1)(3s+1)(5s+1))``, ``Ts = 1``, exact
  model ``n = 8``, ``P = 8``, ``M = 3``, ``lam = 0``: eq. 6.1 loop, DMC observer;
* the plant of ``tests/test_review.py::test_fitted_slow_model_reports_A2_and_residual``
  (``1/(s^3 + 1.2 s^2 + 1.2 s + 0.2)``, ``Ts = 0.2``, ``n = 30``, ``A2`` fitted to
  ``S_31 .. S_120``, ``P = 10``, ``M = 1``), built by the review's own functions:
  the plant loop of ``workbench review`` (the model is not exact, ``route = "plant"``).

Timed, alternating in one process, ``REPEAT`` times each (median):

* ``exact``: :func:`workbench.analysis.margins.gain_margins` (all four margins and
  every crossing);
* ``bisect``: :func:`~workbench.analysis.margins.gain_margin_bisect` with
  ``xtol = 1e-6`` for the same four margins (strict / marginal rule, up / down):
  a 4001-point scan of ``AffineLoop.spectral_radius`` on ``[0, +-100]``, then bisection;
* ``lean bisect``: the same scan and bisection on a minimal spectral radius
  (LAPACK ``dgeev`` eigenvalues of ``B0 + g B1``, max with the fixed poles'
  radius), to show how much of the ratio is per-call overhead;
* ``stein``: the previous method (crossings from the ``2 m^2`` Stein quadratic
  eigenproblem, the rest as ``exact``), for ``co_dim <= 12`` (``--stein``: every
  case, timed once when ``co_dim > 12``; about 40 s for the fitted case);
  its ratio is ``stein / exact``.

Both results are checked to agree (strict margins to 1e-6, marginal to 1e-5).
Run by hand: ``.venv/bin/python benchmarks/bench_margins.py [--stein] [--build]``.  Prints
medians (ms) and ratios; target ``bisect / exact >= 10``.

``--build`` (alone: ``--build-only``) also prints the CPU time (``time.process_time``,
user + sys of this process, mean of ``BUILD_REPEAT``) of building the loops the margins
start from -- ``gain_family`` / ``plant_gain_family`` of the cases, ``mismatch_loop``,
``observer_loop`` -- and of the whole ``robustness_report`` (families, margins, delay
scan): the cost of deriving the matrices from the symbolic loop
(:mod:`workbench.loop.symbolic`) instead of assembling them in numpy.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
import tomllib

import numpy as np
import scipy.linalg.lapack

from studies.cases import TABLE_4_1_PROCESS, THIRD_ORDER
from workbench import design
from workbench.analysis import loops, margins
from workbench.analysis.loops import gain_family, plant_gain_family
from workbench.app.build import build_controller, build_model, fit_slow
from workbench.app.review import parse
from workbench.base.affine import AffineLoop
from workbench.estimation.observers import observer_gain
from workbench.model.dualmodel import DualModel

REPEAT = 25
XTOL = 1e-6
RULES = [(1.0, "strict"), (-1.0, "strict"), (1.0, "marginal"), (-1.0, "marginal")]

FITTED = """\
[plant]
kind = "tf"
num = [1.0]
den = [1.0, 1.2, 1.2, 0.2]
Ts = 0.2

[model]
n = 30
slow = {fit = 1, method = "oe", N = 120}

[controller]
P = 10
M = 1
"""


def fitted_family() -> AffineLoop:
    """The loop that ``robustness_report`` analyses for the fitted-slow review case."""
    spec = parse(tomllib.loads(FITTED), source="bench")
    model = build_model(spec, fit_slow(spec))
    ctrl = build_controller(spec, model)
    L = observer_gain(model, spec.observer["kind"], **spec.observer["params"])
    plant = spec.plant
    return plant_gain_family(ctrl, plant, L, plant._resolve_Ts(model.Ts))


def cases() -> dict[str, AffineLoop]:
    m41 = DualModel.exact(TABLE_4_1_PROCESS, n=20)
    m73 = DualModel.exact(THIRD_ORDER, 8)
    return {
        "Table 4.1, n = 20": gain_family(design.unconstrained(m41, 20, 2), "dmc"),
        "sec. 7.3.1, n = 8": gain_family(design.unconstrained(m73, 8, 3, 0.0), "dmc"),
        "fitted, n = 30": fitted_family(),
    }


def exact(fam: AffineLoop) -> list[float]:
    gm = margins.gain_margins(fam)
    return [gm.gain_margin_up, gm.gain_margin_down, gm.gain_margin_up_marginal,
            gm.gain_margin_down_marginal]


def bisect(fam: AffineLoop) -> list[float]:
    return [margins.gain_margin_bisect(fam, s, rule=r, xtol=XTOL) for s, r in RULES]


def _lean_radius(fam: AffineLoop):
    fr = fam.fixed_radius()
    B0, B1 = fam.B0, fam.B1

    def rho(g: float) -> float:
        wr, wi, _, _, _ = scipy.linalg.lapack.dgeev(B0 + g * B1, compute_vl=0, compute_vr=0)
        return max(fr, float(np.max(np.hypot(wr, wi))))

    return rho


def lean_bisect(fam: AffineLoop, gain_max: float = 100.0, grid: int = 4001) -> list[float]:
    """``gain_margin_bisect``'s scan and bisection, on :func:`_lean_radius`."""
    rho, tol, out = _lean_radius(fam), fam.marginal_tol, []
    for sign, rule in RULES:
        def bad(g, rule=rule):
            r = rho(g)
            return r >= 1.0 if rule == "strict" else r > 1.0 + tol

        if bad(0.0):
            out.append(0.0)
            continue
        prev, res = 0.0, sign * math.inf
        for g in sign * np.linspace(0.0, gain_max, grid)[1:]:
            g = float(g)
            if bad(g):
                lo, hi = prev, g
                while abs(hi - lo) > XTOL * (1.0 + abs(hi)):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (lo, mid) if bad(mid) else (mid, hi)
                res = 0.5 * (lo + hi)
                break
            prev = g
        out.append(res)
    return out


def stein(fam: AffineLoop) -> list[float]:
    """The previous method: crossings from the Stein QEP, then the same verification,
    polish (eigenvector derivative) and interval checks as :func:`exact`."""
    cand, _ = margins._stein_gains(fam.B0, fam.B1)
    cross = margins._crossings_from(fam, cand, margins.VERIFY_TOL)
    gains = [0.0 if abs(c.gain) < 1e-12 else c.gain for c in cross]
    rho0 = fam.spectral_radius(0.0)
    up = margins._side_margin(fam, gains, 1.0, fam.marginal_tol, rho0)
    dn = margins._side_margin(fam, gains, -1.0, fam.marginal_tol, rho0)
    return [up[0], dn[0], up[1], dn[1]]


def _timed(fn, fam) -> float:
    t0 = time.perf_counter()
    fn(fam)
    return time.perf_counter() - t0


BUILD_REPEAT = 10


def build_cases() -> dict:
    """Loop constructions timed by ``--build`` (CPU)."""
    m41 = DualModel.exact(TABLE_4_1_PROCESS, n=20)
    m73 = DualModel.exact(THIRD_ORDER, 8)
    c41, c73 = design.unconstrained(m41, 20, 2), design.unconstrained(m73, 8, 3, 0.0)
    return {
        "gain_family 4.1 + 7.3.1": lambda: (gain_family(c41, "dmc"), gain_family(c73, "dmc")),
        "plant_gain_family fitted": fitted_family,
        "mismatch_loop (gain, delay)": lambda: (loops.mismatch_loop(c41, gain=0.3),
                                                loops.mismatch_loop(c73, gain=0.3, delay=1)),
        "observer_loop (gain, delay)": lambda: (
            loops.observer_loop(c41, TABLE_4_1_PROCESS, "dmc", gain=0.2),
            loops.observer_loop(c73, THIRD_ORDER, "dmc", delay=2)),
        "robustness_report 4.1": lambda: margins.robustness_report(c41, TABLE_4_1_PROCESS),
        "robustness_report 7.3.1": lambda: margins.robustness_report(c73, THIRD_ORDER),
    }


def build_main() -> None:
    print(f"{'construction':30s} {'CPU ms':>9s}")
    for name, fn in build_cases().items():
        fn()  # warm-up
        t0 = time.process_time()
        for _ in range(BUILD_REPEAT):
            fn()
        print(f"{name:30s} {(time.process_time() - t0) / BUILD_REPEAT * 1e3:9.2f}")
    print(f"CPU time (user + sys of this process), mean of {BUILD_REPEAT}")


def main() -> None:
    if "--build-only" in sys.argv[1:]:
        build_main()
        return
    if "--build" in sys.argv[1:]:
        build_main()
    all_stein = "--stein" in sys.argv[1:]
    print(f"{'case':18s} {'co_dim':>6s} {'route':>6s} {'exact ms':>9s} {'bisect ms':>10s} "
          f"{'ratio':>6s} {'lean ms':>8s} {'ratio':>6s} {'stein ms':>9s} {'ratio':>7s}")
    ok = True
    for name, fam in cases().items():
        run_stein = all_stein or fam.co_dim <= 12
        e, b, lb = exact(fam), bisect(fam), lean_bisect(fam)  # warm-up and agreement
        peers = [b, lb] + ([stein(fam)] if run_stein else [])
        for k, x in enumerate(e):
            tol = 1e-6 if k < 2 else 1e-5
            for w in (p[k] for p in peers):
                if not (x == w or abs(x - w) <= tol * (1.0 + abs(x))):
                    ok = False
                    print(f"  DISAGREE {name} margin {k}: exact {x!r} bisection {w!r}")
        te, tb, tl = [], [], []
        for _ in range(REPEAT):
            te.append(_timed(exact, fam))
            tb.append(_timed(bisect, fam))
            tl.append(_timed(lean_bisect, fam))
        me, mb, ml = (statistics.median(t) for t in (te, tb, tl))
        st = "skipped"
        sr = ""
        if run_stein:
            ts = statistics.median(_timed(stein, fam) for _ in range(REPEAT if fam.co_dim <= 12
                                                                      else 1))
            st, sr = f"{ts * 1e3:9.2f}", f"{ts / me:7.0f}"
        print(f"{name:18s} {fam.co_dim:6d} {fam.route:>6s} {me * 1e3:9.3f} {mb * 1e3:10.2f} "
              f"{mb / me:6.1f} {ml * 1e3:8.2f} {ml / me:6.1f} {st:>9s} {sr:>7s}")
        print(f"{'':18s} margins up/down strict {e[0]:.9g} / {e[1]:.9g}, "
              f"marginal {e[2]:.9g} / {e[3]:.9g}")
    print(f"medians of {REPEAT} alternating runs; ratio = peer / exact (target bisect / exact "
          f">= 10); margins {'agree' if ok else 'DISAGREE'} (strict 1e-6, marginal 1e-5)")
    if not ok:
        sys.exit(1)


if __name__ == "__main__":
    main()
