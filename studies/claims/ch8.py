"""Chapter 8 claims (fractional control horizon, secs. 8.3.2, 8.3.3, 8.5.2).

The alpha-controller ``K^alpha = K^0 + alpha (K^1 - K^0)`` (eq. 8.7 with the sign
corrected, REPRODUCTION.md; :mod:`workbench.design.fractional`) gives the loop
``Phi - theta K^alpha``, affine in ``alpha``.  Exact spectral radii come from
:attr:`workbench.design.fractional.FractionalMPC.family` (fixed poles exact from
structure, a small moving part; cross-checked against
:func:`workbench.analysis.fractional.spectral_radius`, i.e. :func:`closed_loop_poles`,
at ``alpha = 0, 0.5, 1``) on a grid of 51 alphas, and the exact unit-circle
crossings from :func:`workbench.analysis.fractional.alpha_max_exact` (Stein QEP, no
grid).  A counterexample is re-verified with :func:`closed_loop_poles`.

Claims
------
``lemma8.1``  adjacent horizons M, M + 1 (same P, lam): stable for all alpha in
    [0, 1] iff stable at both ends.  The "only if" is trivial; the "if" is checked.
    The proof takes ``||Phi - theta K||_2 < 1`` from stability, which is false in
    general (the evidence counts the stable ends whose 2-norm is >= 1).
``lemma8.1_ext``  the extension of sec. 8.2.2 / 8.5.2: any two stable designs
    (different P, M, lam; :func:`~workbench.design.fractional.between`).
``lemma8.2``  ``alpha_max = (1 - ||Phi - theta K^0||_2) / ||theta (K^1 - K^0)||_2`` is
    a valid (sufficient) bound: stable on ``[0, alpha_max]``; compared with the
    exact limit; the bound is empty when ``||Phi - theta K^0||_2 >= 1`` although
    ``rho < 1``, and the verdict is ``vacuous`` when that is so in every premise case
    (stable at m, unstable at m + 1): true, but never informative where it is meant.
``lemma8.3``  robust stability: with the eq. 6.1 loop (DMC observer for stable
    plants, deadbeat otherwise) under a relative gain error ``Delta k``, robust at
    both ends over the common gain range ``[0.99 max(dn0, dn1), 0.99 min(up0,
    up1)]`` (exact gain margins, capped at ``[-0.99, 10]``) should imply robust for
    every alpha; checked with exact margins over 11 (random) / 21 (thesis) alphas
    (:func:`~workbench.analysis.fractional.robust_alpha`), a violation verified by
    the exact radius at a ``Delta k`` inside the range.
``lemma8.4``  ``SR^alpha <= SR^1 + alpha (SR^0 - SR^1)``.  Reading: ``SR^0`` and
    ``SR^1`` are the radii of the M (alpha = 0) and M + 1 (alpha = 1) controllers
    (so the thesis's example, fast ``p = 0.2`` = ``SR^1``, slow ``p = 0.9`` =
    ``SR^0``).  As printed the right side is ``SR^1`` at alpha = 0 and ``SR^0`` at
    alpha = 1, i.e. the ends are swapped (the proof swaps them in its fourth line);
    the inequality then fails at alpha = 0 whenever ``SR^0 > SR^1``.  The intended
    (convex) reading ``SR^alpha <= (1 - alpha) SR^0 + alpha SR^1`` is checked too.

Cases.  The Table 4.1 process (sec. 8.4, exact n = P = 20, lam = 0) with the pairs
M = 1/2, 2/3, 19/20 (stable / unstable: the Lemma 8.2 pair of
``studies/ch8_fractional.py``) and the sec. 8.4 controllers M = 1 and 3; every
system of :func:`studies.claims.framework.thesis_systems` with (P, M, lam) = (10,
1, 0), (10, 2, 0.1), (6, 1, 1) and two any-two pairs; three *fixed search cases*
(plants found by a seeded random search, stored by their coefficients, so the
verdict does not depend on ``n_random``; evidence ``fixed_cases``); and
``n_random`` seeded random systems (:func:`~studies.claims.framework.random_system`,
slow order 1-6, n <= 12, stable for even / unstable for odd index) with two drawn
adjacent pairs (M in 1..4, P in M+1..M+6, lam in {0, 1e-4, 1e-3, 0.01, 0.1, 1}) and
two drawn any-two pairs (P in 1..12, M in 1..min(P, 4)).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from studies.cases import TABLE_4_1_PROCESS
from studies.claims.framework import (
    Case,
    ClaimResult,
    fmt,
    model_doc,
    public,
    random_system,
    rebuild_model,
    split_claim,
    thesis_systems,
)
from workbench import design
from workbench.analysis import fractional
from workbench.analysis.loops import gain_family
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import format_value
from workbench.design import fractional as fx
from workbench.model import plants
from workbench.model.dualmodel import DualModel

__all__ = [
    "ALPHAS",
    "FIXED_CASES",
    "recheck_lemma8_1",
    "recheck_lemma8_1_ext",
    "recheck_lemma8_2",
    "recheck_lemma8_3",
    "recheck_lemma8_4",
]

ALPHAS = np.linspace(0.0, 1.0, 51)
"""Alpha grid of the exact radius curves (both ends included; 0.5 is on it)."""

ROBUST_ALPHAS_RANDOM = np.linspace(0.0, 1.0, 11)
ROBUST_ALPHAS_THESIS = np.linspace(0.0, 1.0, 21)
GAIN_CAP = (-0.99, 10.0)
"""The common gain range of Lemma 8.3 is capped to this interval of ``Delta k``."""

SHRINK = 0.99
"""The common range is the ends' margins times this (both ends strictly robust on it)."""

COMPARE_TOL = 1e-9
"""A radius exceeds a bound when it does so by more than this (relative to max(1, bound))."""

RANDOM_N_MAX = 12
RANDOM_ORDERS: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
RANDOM_LAMS: tuple[float, ...] = (0.0, 1e-4, 1e-3, 0.01, 0.1, 1.0)

_TABLE41 = (TABLE_4_1_PROCESS.num.tolist(), TABLE_4_1_PROCESS.den.tolist())  # studies/cases.py

#: Fixed search cases: ``(name, note, num, den, n, pairs)`` with pairs ``((P0, M0, lam0),
#: (P1, M1, lam1), kind)``; coefficients exactly as drawn (A2 on a 1/64-grid of poles).
FIXED_CASES: tuple[tuple[str, str, list[float], list[float], int, tuple], ...] = (
    ("search.adjacent.stable",
     "stable 5th-order plant from a seeded search of 13254 adjacent pairs (numpy seed 2024, "
     "index 1376; 5 counterexamples found)",
     [0.0, 0.4284, 0.221, 1.5471, 1.3774, 1.0745],
     [1.0, -2.125, 0.728515625, 1.251007080078125, -1.0802446007728577, 0.23786857724189758],
     7, (((4, 1, 1e-4), (4, 2, 1e-4), "adjacent"),)),
    ("search.adjacent.unstable",
     "unstable 5th-order plant from a seeded search of 1912 adjacent pairs (numpy seed 11, "
     "index 859; 3 counterexamples found)",
     [0.0, 0.248, 0.2757, 0.8386, 0.8104, 0.2616],
     [1.0, -3.140625, 3.871337890625, -2.4346885681152344, 0.8231658935546875,
      -0.12577890418469906],
     6, (((4, 1, 0.01), (4, 2, 0.01), "adjacent"),)),
    ("search.any_two.stable",
     "stable 6th-order plant from a seeded search of any-two pairs (numpy seed 77, index "
     "2864)",
     [0.0, -0.7159, -1.0895, -0.5204, 0.3173, -0.2615, 0.0565],
     [1.0, -3.671875, 5.438720703125, -4.146442413330078, 1.7147586345672607,
      -0.36676780320703983, 0.032238345011137426],
     10, (((7, 3, 0.0), (9, 1, 0.001), "any_two"),)),
)


# =======================================================================================
# cases
# =======================================================================================


def _category(poles) -> str:
    rho = float(np.max(np.abs(poles))) if np.size(poles) else 0.0
    if rho < 1 - 1e-12:
        return "stable"
    return "marginal" if rho <= 1 + 1e-12 else "unstable"


@functools.lru_cache(maxsize=1)
def _thesis_cases() -> tuple[Case, ...]:
    num, den = _TABLE41
    t41 = TABLE_4_1_PROCESS
    out = [Case("sec8.table4.1", "secs. 8.2-8.4, Table 4.1 process (n = P = 20, lam = 0)",
                DualModel.exact(t41, 20),
                {"process": "(0.0014 q^-1 + 0.0054 q^-2)/(1 - 1.94 q^-1 + 0.9527 q^-2)",
                 "num_q^-1": num, "den_q^-1": den, "Ts": 1.0},
                _category(np.roots(den)),
                pairs=(((20, 1, 0.0), (20, 2, 0.0), "adjacent"),
                       ((20, 2, 0.0), (20, 3, 0.0), "adjacent"),
                       ((20, 19, 0.0), (20, 20, 0.0), "adjacent"),
                       ((20, 1, 0.0), (20, 3, 0.0), "m_to_n")), group="thesis")]
    for s in thesis_systems():
        out.append(Case(s.name, s.source, s.model, dict(s.plant), s.category,
                        pairs=(((10, 1, 0.0), (10, 2, 0.0), "adjacent"),
                               ((10, 2, 0.1), (10, 3, 0.1), "adjacent"),
                               ((6, 1, 1.0), (6, 2, 1.0), "adjacent"),
                               ((10, 1, 0.1), (6, 2, 0.0), "any_two"),
                               ((10, 2, 1.0), (15, 1, 0.0), "any_two")), group="thesis"))
    for name, note, num, den, n, pairs in FIXED_CASES:
        plant = plants.dtf(num, den, Ts=1.0)
        model = DualModel.from_plant(plant, n, slow={"A2": den})
        out.append(Case(name, "fixed search case: " + note, model,
                        {"process": "discrete TF", "num_q^-1": num, "den_q^-1": den, "Ts": 1.0},
                        _category(np.roots(den)), pairs=pairs, group="fixed"))
    return tuple(out)


def _n_thesis() -> int:
    return len(_thesis_cases())


def _draw_lam(rng: np.random.Generator) -> float:
    return float(RANDOM_LAMS[int(rng.integers(len(RANDOM_LAMS)))])


def _random_case(rng: np.random.Generator, index: int) -> Case:
    s = random_system(rng, index, orders=RANDOM_ORDERS, n_max=RANDOM_N_MAX)
    pairs = []
    for _ in range(2):
        M = int(rng.integers(1, 5))
        P = int(rng.integers(M + 1, M + 7))
        lam = _draw_lam(rng)
        pairs.append(((P, M, lam), (P, M + 1, lam), "adjacent"))
    for _ in range(2):
        ends = []
        for _ in range(2):
            P = int(rng.integers(1, 13))
            ends.append((P, int(rng.integers(1, min(P, 4) + 1)), _draw_lam(rng)))
        pairs.append((ends[0], ends[1], "any_two"))
    return Case(s.name, s.source, s.model, dict(s.plant), s.category, pairs=tuple(pairs),
                group="random")


def _case(kind: str, index: int, rng: np.random.Generator) -> Case:
    return _thesis_cases()[index] if kind == "thesis" else _random_case(rng, index)


_DESIGNS: dict[tuple, tuple[DualModel, Any]] = {}
"""Unconstrained designs of :func:`_fr` by ``(id(model), P, M, lam)`` (the model kept to
check the id), so that the overlapping pairs of one system -- ``(M, M + 1)`` and
``(M + 1, M + 2)``, the pairs of the "any two" menu -- solve each design once."""

_DESIGNS_MAX = 256
"""Designs remembered per process (the memo is emptied when full)."""


def _design(model: DualModel, P, M, lam=0.0):
    """``design.unconstrained(model, P, M, lam)``, remembered (:data:`_DESIGNS`); the same
    inputs give the same design, shared read-only by the pairs that use it."""
    key = (id(model), _hkey(P), _hkey(M), _hkey(lam))
    hit = _DESIGNS.get(key)
    if hit is None or hit[0] is not model:
        if len(_DESIGNS) >= _DESIGNS_MAX:
            _DESIGNS.clear()
        hit = _DESIGNS[key] = (model, design.unconstrained(model, P, M, lam))
    return hit[1]


def _hkey(x) -> Any:
    """A hashable key of a horizon, weight or design tuple (numbers, or sequences of them),
    the type of each number included (``1`` and ``1.0`` are different keys)."""
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, (list, tuple)):
        return ("seq",) + tuple(_hkey(v) for v in x)
    return (type(x).__name__, x)


_FRS: dict[tuple, tuple[DualModel, fx.FractionalMPC]] = {}
"""Alpha-controllers of :func:`_fr` by ``(id(model), d0, d1)`` (the model kept to check
the id): the claims of this chapter analyse the same thesis pairs, and an alpha-controller
keeps what it has computed (poles per alpha, its family)."""


def _fr(model: DualModel, d0, d1) -> fx.FractionalMPC:
    """The alpha-controller of a pair: eq. 8.6 for adjacent horizons, else between()
    (remembered, :data:`_FRS`; the designs through :func:`_design`)."""
    key = (id(model), _hkey(d0), _hkey(d1))
    hit = _FRS.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    (P0, M0, l0), (P1, M1, l1) = d0, d1
    if P0 == P1 and l0 == l1 and M1 == M0 + 1:
        fr = fx.fractional(model, P0, M0, lam=l0, design=_design)
    else:
        fr = fx.between(_design(model, P0, M0, l0), _design(model, P1, M1, l1))
    if len(_FRS) >= _DESIGNS_MAX:
        _FRS.clear()
    _FRS[key] = (model, fr)
    return fr


def _fn(claim_id: str) -> str:
    return claim_id.replace(".", "_")



# =======================================================================================
# one pair: exact radius curve and crossings
# =======================================================================================


def _norm2(X: np.ndarray) -> float:
    return float(np.linalg.norm(X, 2))


def _analyse(case: Case, d0, d1, kind: str, crossings: bool = True) -> dict[str, Any]:
    """Exact radius curve of one pair (``_fr`` kept under ``"_fr"``)."""
    doc: dict[str, Any] = {"system": case.name, "group": case.group, "category": case.category,
                           "kind": kind, "P0": d0[0], "M0": d0[1], "lam0": d0[2],
                           "P1": d1[0], "M1": d1[1], "lam1": d1[2]}
    try:
        fr = _fr(case.model, d0, d1)
    except WorkbenchError as exc:
        return {**doc, "skipped": str(exc)}
    fam = fr.family
    r = fam.spectral_radii(ALPHAS)
    lib = [fractional.spectral_radius(fr, a) for a in (0.0, 0.5, 1.0)]
    doc.update(
        rho0=float(r[0]), rho1=float(r[-1]), rho_max=float(r.max()),
        alpha_at_max=float(ALPHAS[int(np.argmax(r))]), co_dim=int(fam.co_dim),
        family_vs_closed_loop_poles=float(max(abs(a - b) for a, b in
                                              zip(lib, (r[0], r[ALPHAS.size // 2], r[-1]),
                                                  strict=True))),
        norm0=_norm2(fr.loop_matrix(0.0)), norm1=_norm2(fr.loop_matrix(1.0)),
    )
    doc["_fr"], doc["_r"] = fr, r
    if crossings and r[0] < 1.0:
        am = fractional.alpha_max_exact(fr)
        doc["alpha_max_exact"] = {"alpha_max": am.alpha_max, "limited_by": am.limited_by,
                                  "crossings_in_0_1": [c for c in am.crossings if 0 < c <= 1],
                                  "verified": am.verified}
    return doc



def _pair_doc(case: Case, doc: Mapping[str, Any]) -> dict[str, Any]:
    """Everything needed to rebuild a pair (for counterexamples)."""
    return {"system": case.name, "source": case.source, "category": case.category,
            "plant": case.plant, "model": model_doc(case.model),
            **{k: doc[k] for k in ("kind", "P0", "M0", "lam0", "P1", "M1", "lam1")}}


def _rebuild_pair(cx: Mapping[str, Any]) -> fx.FractionalMPC:
    if not isinstance(cx, Mapping):
        raise WorkbenchError(f"counterexample: expected a mapping, got {type(cx).__name__}")
    for key in ("model", "P0", "M0", "lam0", "P1", "M1", "lam1"):
        if key not in cx:
            raise WorkbenchError(f"counterexample: missing key {key!r}")
    model = rebuild_model(cx["model"])
    return _fr(model, (int(cx["P0"]), int(cx["M0"]), float(cx["lam0"])),
               (int(cx["P1"]), int(cx["M1"]), float(cx["lam1"])))


def _unstable_alpha(doc: Mapping[str, Any]) -> float | None:
    """An alpha in (0, 1) with an unstable loop, if the pair has one (both ends stable)."""
    r = doc["_r"]
    if r.max() >= 1.0:
        return float(ALPHAS[int(np.argmax(r))])
    am = doc.get("alpha_max_exact")
    if am and am["limited_by"] == "crossing":
        cr = sorted(am["crossings_in_0_1"])
        hi = cr[1] if len(cr) > 1 else 1.0
        return 0.5 * (cr[0] + hi)
    return None


def _stability_cx(claim_id: str, case: Case, doc: Mapping[str, Any],
                  alpha: float) -> dict[str, Any] | None:
    fr = doc["_fr"]
    rho = fractional.spectral_radius(fr, alpha)   # closed_loop_poles, independent of the family
    if rho < 1.0:
        return None
    am = doc.get("alpha_max_exact", {})
    return {
        "claim": claim_id, **_pair_doc(case, doc), "alpha": alpha,
        "rho0": fractional.spectral_radius(fr, 0.0), "rho1": fractional.spectral_radius(fr, 1.0),
        "rho_alpha": rho, "crossings_in_0_1": am.get("crossings_in_0_1"),
        "norm0": doc["norm0"], "norm1": doc["norm1"],
        "note": "K^alpha = K^0 + alpha (K^1 - K^0); radii exact (closed_loop_poles)",
        "rerun": f"from studies.claims.ch8 import recheck_{_fn(claim_id)}; "
                 f"recheck_{_fn(claim_id)}(counterexample)",
    }


def recheck_lemma8_1(counterexample: Mapping[str, Any]) -> dict[str, Any]:
    """Re-run a ``lemma8.1`` (or ``lemma8.1_ext``) counterexample from its JSON.

    Rebuilds the model (``DualModel.from_step(theta, n, r)``) and both designs,
    forms ``K^alpha`` and recomputes the exact radii at ``alpha = 0``, ``1`` and the
    stored ``alpha`` (:func:`workbench.analysis.fractional.spectral_radius`).

    Returns
    -------
    dict
        ``rho0``, ``rho1``, ``rho_alpha``, ``crossings`` (exact, in ``(0, 1]``) and
        ``violated`` (both ends stable, ``rho_alpha >= 1``).
    """
    fr = _rebuild_pair(counterexample)
    a = float(counterexample["alpha"])
    r0, r1, ra = (fractional.spectral_radius(fr, x) for x in (0.0, 1.0, a))
    am = fractional.alpha_max_exact(fr)
    return {"rho0": r0, "rho1": r1, "rho_alpha": ra,
            "crossings": [c for c in am.crossings if 0 < c <= 1],
            "violated": r0 < 1.0 and r1 < 1.0 and ra >= 1.0}


recheck_lemma8_1_ext = recheck_lemma8_1
"""Re-run a ``lemma8.1_ext`` counterexample (same as :func:`recheck_lemma8_1`)."""


# =======================================================================================
# Lemma 8.1 and its extension
# =======================================================================================


def _unit_stability(kinds: tuple[str, ...], claim_id: str):
    def unit(kind: str, index: int, rng: np.random.Generator) -> dict[str, Any]:
        case = _case(kind, index, rng)
        rows, cx = [], None
        for d0, d1, pk in case.pairs:
            if pk not in kinds:
                continue
            doc = _analyse(case, d0, d1, pk)
            if "skipped" not in doc:
                doc["both_ends_stable"] = bool(doc["rho0"] < 1.0 and doc["rho1"] < 1.0)
                doc["stable_all_alpha"] = None
                if doc["both_ends_stable"]:
                    a = _unstable_alpha(doc)
                    doc["stable_all_alpha"] = a is None
                    if a is not None:
                        c = _stability_cx(claim_id, case, doc, a)
                        doc["unstable_alpha"] = a
                        if c is None:   # the family saw instability, closed_loop_poles did not
                            doc["stable_all_alpha"] = None
                            doc["disagreement"] = True
                        elif cx is None:
                            cx = c
            rows.append(public(doc))
        return {"system": case.name, "group": case.group, "category": case.category,
                "pairs": rows, "counterexample": cx}

    return unit


def _pairs(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    return [p for r in records for p in r["pairs"] if "skipped" not in p]


def _stability_stats(pairs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    prem = [p for p in pairs if p.get("both_ends_stable")]
    bad = [p for p in prem if p.get("stable_all_alpha") is False]
    return {
        "pairs": len(pairs), "both_ends_stable": len(prem),
        "unstable_for_some_alpha": len(bad),
        "undecided_disagreements": sum(1 for p in prem if p.get("disagreement")),
        "stable_ends_with_2norm_ge_1": sum(1 for p in prem if p["norm0"] >= 1 or p["norm1"] >= 1),
        "violating_systems": sorted({p["system"] for p in bad}),
    }


def _combine_stability(claim_id: str, reading: str, thesis, rand, n_random) -> ClaimResult:
    th = [r for r in thesis if r["group"] == "thesis"]
    fixed = [r for r in thesis if r["group"] == "fixed"]
    stats = {"thesis": _stability_stats(_pairs(th)), "fixed_cases": _stability_stats(_pairs(fixed)),
             "random": _stability_stats(_pairs(rand))}
    # thesis systems first, then the fixed search cases (independent of n_random), then random
    cxs = [r["counterexample"] for r in [*th, *fixed, *rand] if r["counterexample"] is not None]
    allp = _pairs([*thesis, *rand])
    dev = max((p["family_vs_closed_loop_poles"] for p in allp), default=None)
    evidence: dict[str, Any] = {
        "reading": reading,
        "method": "exact radius of Phi - theta K^alpha on 51 alphas (affine family, fixed poles "
                  "exact) and the exact crossings of alpha_max_exact (Stein QEP); a "
                  "counterexample alpha is re-checked with closed_loop_poles",
        "stats": stats,
        "family_vs_closed_loop_poles_max_deviation": dev,
        "proof_error": "the proof takes ||Phi - theta K||_2 < 1 from stability; the 2-norm of "
                       "these non-normal loops is far above their spectral radius (count: "
                       "stable_ends_with_2norm_ge_1), and the triangle inequality for the norm "
                       "says nothing about the spectral radius",
        "fixed_cases": [{"system": c[0], "note": c[1]} for c in FIXED_CASES],
        "thesis_pairs": _pairs(th),
        "random_systems": len(rand),
    }
    total = sum(s["unstable_for_some_alpha"] for s in stats.values())
    prem = sum(s["both_ends_stable"] for s in stats.values())
    if cxs:
        cx = cxs[0]
        evidence["counterexample"] = cx
        if len(cxs) > 1:
            evidence["more_counterexamples"] = cxs[1:4]
        return ClaimResult(
            "fails",
            f"{cx['system']} ({cx['category']} plant) P/M/lam {cx['P0']}/{cx['M0']}/"
            f"{cx['lam0']:g} -> {cx['P1']}/{cx['M1']}/{cx['lam1']:g}: rho {fmt(cx['rho0'])} and "
            f"{fmt(cx['rho1'])} at the ends, {fmt(cx['rho_alpha'])} at alpha = "
            f"{fmt(cx['alpha'])}; {total}/{prem} pairs with stable ends (thesis "
            f"{stats['thesis']['unstable_for_some_alpha']}/{stats['thesis']['both_ends_stable']}, "
            f"fixed search cases {stats['fixed_cases']['unstable_for_some_alpha']}/"
            f"{stats['fixed_cases']['both_ends_stable']}, random "
            f"{stats['random']['unstable_for_some_alpha']}/{stats['random']['both_ends_stable']}) "
            f"are unstable for some alpha", evidence)
    return ClaimResult("holds", f"all {prem} pairs with stable ends are stable on [0, 1] "
                       "(the proof's 2-norm step is still invalid)", evidence)


@split_claim(
    "lemma8.1",
    source="sec. 8.3.2 (OCR lines ~3938-3956), Lemma 8.1 and its proof",
    statement="The closed-loop MPC system with fractional horizon M + alpha is stable for all "
              "alpha in [0, 1] if and only if the MPC systems are stable with (integer) control "
              "horizon M and M + 1.",
    thesis=_n_thesis, unit=_unit_stability(("adjacent",), "lemma8.1"), chunk=20,
)
def _combine_lemma8_1(thesis, rand, n_random) -> ClaimResult:
    return _combine_stability(
        "lemma8.1", "adjacent horizons M, M + 1 with the same P and lam (eq. 8.6); 'if' "
        "direction (the 'only if' is trivial: alpha = 0, 1 are in [0, 1])", thesis, rand,
        n_random)


@split_claim(
    "lemma8.1_ext",
    source="sec. 8.2.2 (OCR line ~3903, remark after eq. 8.6: 'all the stability results ... "
           "would still hold') and the end of sec. 8.5.2 (~4157-4159: any two stable "
           "controllers)",
    statement="The alpha-controller between any two stable controllers (control horizons m and "
              "n, or MPC structures with totally different tuning parameters, or any linear "
              "controllers) is stable for all alpha in [0, 1].",
    thesis=_n_thesis, unit=_unit_stability(("any_two", "m_to_n"), "lemma8.1_ext"), chunk=20,
)
def _combine_lemma8_1_ext(thesis, rand, n_random) -> ClaimResult:
    return _combine_stability(
        "lemma8.1_ext", "any two unconstrained MPC designs on the same model (different P, M, "
        "lam; between()), and horizons m -> n > m + 1; non-MPC linear controllers are not "
        "tried (a counterexample among MPC designs already decides)", thesis, rand, n_random)


# =======================================================================================
# Lemma 8.2: the alpha_max formula
# =======================================================================================

ALPHA_UPPER = 1e3
"""Range searched for the exact stability limit (extrapolation beyond alpha = 1 included)."""


def _unit_lemma8_2(kind: str, index: int, rng: np.random.Generator) -> dict[str, Any]:
    case = _case(kind, index, rng)
    rows, cx = [], None
    for d0, d1, pk in case.pairs:
        if pk != "adjacent":
            continue
        doc = _analyse(case, d0, d1, pk, crossings=False)
        if "skipped" in doc or doc["rho0"] >= 1.0:
            rows.append(public(doc))
            continue
        fr = doc["_fr"]
        fb = fractional.alpha_max_formula(fr)
        fm = fractional.alpha_max_formula(fr, basis="moving")
        ex = fractional.alpha_max_exact(fr, upper=ALPHA_UPPER)
        doc["premise_unstable_at_m+1"] = bool(doc["rho1"] >= 1.0)
        doc["formula"] = {"alpha_max": fb.alpha_max, "applies": fb.applies, "norm0": fb.norm0,
                          "norm_dK": fb.norm_dK,
                          "printed_value": (1.0 - fb.norm0) / fb.norm_dK if fb.norm_dK else None}
        doc["formula_moving_basis"] = {"alpha_max": fm.alpha_max, "applies": fm.applies}
        doc["exact"] = {"alpha_max": ex.alpha_max, "limited_by": ex.limited_by,
                        "verified": ex.verified}
        crossing = ex.limited_by == "crossing"
        if fm.applies and fm.alpha_max is not None and fm.alpha_max > 0:
            am = min(fm.alpha_max, ALPHA_UPPER)
            gm = np.linspace(0.0, am * (1 - 1e-6), 21)      # [0, alpha_max): rho <= 1 at the end
            rm = max(fr.family.spectral_radius(float(a)) for a in gm)
            doc["max_rho_on_0_alpha_moving"] = rm
            doc["moving_over_exact"] = fm.alpha_max / ex.alpha_max if crossing else None
            doc["moving_tight"] = bool(crossing and abs(ex.alpha_max - fm.alpha_max)
                                       <= 1e-9 * max(1.0, ex.alpha_max))
            doc["moving_violated"] = bool(rm >= 1.0 or (crossing and ex.alpha_max
                                                        < fm.alpha_max * (1 - 1e-9)))
        if fb.applies and fb.alpha_max is not None and fb.alpha_max > 0:
            af = fb.alpha_max
            grid = np.linspace(0.0, min(af, ALPHA_UPPER) * (1 - 1e-6), 21)
            rg = [fr.family.spectral_radius(float(a)) for a in grid]
            doc["max_rho_on_0_alpha_formula"] = max(rg)
            doc["formula_over_exact"] = af / ex.alpha_max if crossing else None
            bad = (crossing and ex.alpha_max < af * (1 - 1e-9)) or max(rg) >= 1.0
            doc["violated"] = bool(bad)
            if bad and cx is None:
                a = float(grid[int(np.argmax(rg))]) if max(rg) >= 1.0 else \
                    0.5 * (ex.alpha_max + af)
                cx = {"claim": "lemma8.2", **_pair_doc(case, doc), "alpha": a,
                      "alpha_max_formula": af, "alpha_max_exact": ex.alpha_max,
                      "rho_alpha": fractional.spectral_radius(fr, a),
                      "rerun": "from studies.claims.ch8 import recheck_lemma8_2; "
                               "recheck_lemma8_2(counterexample)"}
        rows.append(public(doc))
    return {"system": case.name, "group": case.group, "category": case.category,
            "pairs": rows, "counterexample": cx}


@split_claim(
    "lemma8.2",
    source="sec. 8.3.2 (OCR lines ~3958-3982), Lemma 8.2 and its proof",
    statement="If the MPC system is stable for M = m but unstable for M = m + 1, then there "
              "exists an upper bound alpha_max such that the MPC system is stable for all "
              "M = m + alpha, alpha in [0, alpha_max]; a sufficient condition gives alpha_max = "
              "(1 - ||Phi - theta K^0||_2) / ||theta (K^1 - K^0)||_2.",
    thesis=_n_thesis, unit=_unit_lemma8_2, chunk=20,
)
def _combine_lemma8_2(thesis, rand, n_random) -> ClaimResult:
    allp = [p for p in _pairs([*thesis, *rand]) if "formula" in p]
    prem = [p for p in allp if p["premise_unstable_at_m+1"]]
    applies = [p for p in allp if p["formula"]["applies"]]
    vac = [p for p in allp if not p["formula"]["applies"]]
    mov = [p for p in allp if p["formula_moving_basis"]["applies"]]
    ratios = sorted(p["formula_over_exact"] for p in applies
                    if p.get("formula_over_exact") is not None)
    cxs = [r["counterexample"] for r in [*thesis, *rand] if r["counterexample"] is not None]
    own = next((p for p in allp if p["system"] == "sec8.table4.1" and p["M0"] == 19), None)
    mv = sorted(p["moving_over_exact"] for p in mov if p.get("moving_over_exact") is not None)
    mv_bad = [p for p in mov if p.get("moving_violated")]
    mv_tight = sum(1 for p in mov if p.get("moving_tight"))
    n0 = [p["formula"]["norm0"] for p in allp]
    evidence: dict[str, Any] = {
        "method": "alpha_max_formula (full state, the thesis's formula) and basis='moving' (the "
                  "same inequality on the part of the loop alpha moves; an extension); exact "
                  "limit by alpha_max_exact (Stein QEP, alpha up to 1e3); stability on "
                  "[0, alpha_max_formula] by 21 exact radii and the exact crossing",
        "pairs_stable_at_m": len(allp),
        "premise_stable_m_unstable_m+1": len(prem),
        "formula_applies_(norm0_lt_1)": len(applies),
        "formula_vacuous_(norm0_ge_1_while_rho0_lt_1)": len(vac),
        "moving_basis_applies": len(mov),
        "premise_cases": prem[:10],
        "formula_over_exact": {"count": len(ratios), "min": ratios[0] if ratios else None,
                               "median": ratios[len(ratios) // 2] if ratios else None,
                               "max": ratios[-1] if ratios else None},
        "norm0_=_||Phi_-_theta_K0||_2": {"min": min(n0, default=None),
                                          "max": max(n0, default=None)},
        "moving_basis": {"applies": len(mov), "violations": len(mv_bad),
                         "tight_(alpha_max_=_exact_limit)": mv_tight,
                         "alpha_over_exact": {"min": mv[0] if mv else None,
                                              "median": mv[len(mv) // 2] if mv else None,
                                              "max": mv[-1] if mv else None},
                         "note": "the same triangle inequality on the orthonormal basis of the "
                                 "part of the loop alpha moves (the other poles are fixed): an "
                                 "extension of the formula, valid when the fixed poles are "
                                 "inside the circle"},
        "why_valid": "rho(A0 + alpha A1) <= ||A0 + alpha A1||_2 <= ||A0||_2 + alpha ||A1||_2 < 1 "
                     "for alpha < (1 - ||A0||_2) / ||A1||_2: the proof is correct; it gives a "
                     "positive bound only when ||A0||_2 < 1, and at alpha = alpha_max itself "
                     "only rho <= 1 (the printed closed interval [0, alpha_max] should be "
                     "half-open: where the bound is tight the loop is marginal there, see "
                     "moving_basis.tight); checked on [0, alpha_max) capped at "
                     f"{ALPHA_UPPER:g}; ratios to the exact limit only where a crossing exists",
        "violations": len(cxs),
        "sec8_pair_M19_M20": own,
        "random_systems": len(rand),
    }
    if cxs:
        evidence["counterexample"] = cxs[0]
        return ClaimResult("fails", f"{cxs[0]['system']}: unstable at alpha = "
                           f"{fmt(cxs[0]['alpha'])} < alpha_max formula "
                           f"{fmt(cxs[0]['alpha_max_formula'])}", evidence)
    if mv_bad:
        evidence["moving_basis_counterexample"] = {k: v for k, v in mv_bad[0].items()}
    pv = sum(1 for p in prem if not p["formula"]["applies"])
    informative = len(prem) - pv
    # the lemma is about its premise cases (stable at m, unstable at m + 1): the bound is
    # informative there only where ||Phi - theta K0||_2 < 1 gives a positive alpha_max
    evidence["vacuity"] = {
        "cases": len(prem), "informative": informative,
        "what": "premise cases (stable at M = m, unstable at m + 1) where the printed "
                "alpha_max = (1 - ||Phi - theta K0||_2) / ||theta (K1 - K0)||_2 is positive",
        "outside_the_premise": f"positive in {len(applies)}/{len(allp)} pairs stable at m",
        "own_case_M19_M20": None if own is None else {
            "printed_formula": own["formula"].get("printed_value"),
            "exact_alpha_max": (own.get("exact") or {}).get("alpha_max")},
    }
    applied = (f"positive in {len(applies)}/{len(allp)} pairs stable at m, none of them a "
               f"premise case (alpha_max/exact {fmt(ratios[0])}..{fmt(ratios[-1])})"
               if ratios and not informative else
               f"informative in {informative}/{len(prem)} premise cases" if informative else
               "never positive")
    own_ex = None if own is None else (own.get("exact") or {}).get("alpha_max")
    own_txt = ("" if own_ex is None or own["formula"].get("printed_value") is None else
               f"; on the thesis's M = 19 -> 20 the formula is "
               f"{fmt(own['formula']['printed_value'])}, the exact alpha_max {fmt(own_ex)}")
    return ClaimResult(
        "holds" if informative else "vacuous",
        f"true (rho <= ||.||_2, the proof is right) but the bound is positive in "
        f"{informative}/{len(prem)} premise cases (stable at m, unstable at m + 1): "
        f"||Phi - theta K0||_2 >= 1 although rho < 1 in {len(vac)}/{len(allp)} pairs stable "
        f"at m (min {fmt(min(n0))}); {applied}{own_txt}; the same bound on the moving part "
        f"applies in {len(mov)}/{len(allp)} with {len(mv_bad) or 'no'} "
        f"violation{'s' if len(mv_bad) != 1 else ''}"
        + (f" (alpha/exact {fmt(mv[0])}..{fmt(mv[-1])}, tight in {mv_tight})" if mv else ""),
        evidence)


def recheck_lemma8_2(counterexample: Mapping[str, Any]) -> dict[str, Any]:
    """Re-run a ``lemma8.2`` counterexample: formula, exact limit and the radius at ``alpha``.

    Returns
    -------
    dict
        ``alpha_max_formula``, ``alpha_max_exact``, ``rho_alpha`` and ``violated``
        (``alpha`` below the formula's bound, loop not stable).
    """
    fr = _rebuild_pair(counterexample)
    a = float(counterexample["alpha"])
    fb = fractional.alpha_max_formula(fr)
    ex = fractional.alpha_max_exact(fr, upper=ALPHA_UPPER)
    ra = fractional.spectral_radius(fr, a)
    return {"alpha_max_formula": fb.alpha_max, "alpha_max_exact": ex.alpha_max, "rho_alpha": ra,
            "violated": bool(fb.applies and fb.alpha_max is not None and a <= fb.alpha_max
                             and ra >= 1.0)}


# =======================================================================================
# Lemma 8.3: robust stability
# =======================================================================================


def _observer_for(category: str) -> str:
    return "dmc" if category == "stable" else "deadbeat"


def _robust_range(up0, dn0, up1, dn1) -> tuple[float, float]:
    hi = SHRINK * min(up0, up1, GAIN_CAP[1])
    lo = SHRINK * max(dn0, dn1, GAIN_CAP[0])
    return lo, hi


def _gain_rhos(fr: fx.FractionalMPC, alpha: float, L: str, dks) -> list[float]:
    """Exact spectral radii of the alpha-controller's gain family at each ``dk`` (the
    family is split once per alpha, :func:`~workbench.analysis.loops.gain_family`)."""
    fam = gain_family(fr.as_mpc(alpha), L)
    return [fam.spectral_radius(dk) for dk in dks]


def _gain_rho(fr: fx.FractionalMPC, alpha: float, L: str, dk: float) -> float:
    return _gain_rhos(fr, alpha, L, [dk])[0]


def _unit_lemma8_3(kind: str, index: int, rng: np.random.Generator) -> dict[str, Any]:
    case = _case(kind, index, rng)
    L = _observer_for(case.category)
    alphas = ROBUST_ALPHAS_THESIS if kind == "thesis" else ROBUST_ALPHAS_RANDOM
    rows, cx, pure = [], None, None
    done = 0
    for d0, d1, pk in case.pairs:
        if pk != "adjacent" or (kind == "random" and done):
            continue
        doc = _analyse(case, d0, d1, pk, crossings=False)
        if "skipped" in doc or doc["rho0"] >= 1.0 or doc["rho1"] >= 1.0:
            rows.append({**public(doc), "robust_skipped": "an end is not nominally stable"})
            continue
        done += 1
        fr = doc["_fr"]
        ra = fractional.robust_alpha(fr, [0.0], alphas=alphas, L=L)
        up, dn = ra.gain_margin_up, ra.gain_margin_down
        lo, hi = _robust_range(up[0], dn[0], up[-1], dn[-1])
        doc.update(observer=L, gain_range=[lo, hi], alphas=alphas,
                   gain_margin_up=up, gain_margin_down=dn)
        bad = [i for i in range(alphas.size) if up[i] <= hi or dn[i] >= lo]
        doc["not_robust_alphas"] = [float(alphas[i]) for i in bad]
        doc["nominally_unstable_alphas"] = [float(alphas[i]) for i in bad
                                            if up[i] == 0.0 or dn[i] == 0.0]
        for i in bad:
            a = float(alphas[i])
            side = 1.0 if up[i] <= hi else -1.0
            m, edge = (up[i], hi) if side > 0 else (dn[i], lo)
            # inside the range beyond this alpha's margin: take the most unstable trial
            trial = [m + f * (edge - m) for f in (1e-3, 0.01, 0.1, 0.5, 1.0)]
            rhos = _gain_rhos(fr, a, L, trial)
            k = int(np.argmax(rhos))
            for dk, rho in ((trial[k], rhos[k]),):
                if rho >= 1.0 and lo <= dk <= hi:
                    c = {"claim": "lemma8.3", **_pair_doc(case, doc), "observer": L,
                         "gain_range": [lo, hi], "alpha": a, "delta_k": dk, "rho": rho,
                         "margins_end0": [float(dn[0]), float(up[0])],
                         "margins_end1": [float(dn[-1]), float(up[-1])],
                         "margins_alpha": [float(dn[i]), float(up[i])],
                         "nominally_stable_at_alpha": bool(up[i] > 0 and dn[i] < 0),
                         "note": "eq. 6.1 loop with true plant (1 + delta_k) x model; both ends "
                                 "are stable for every delta_k in gain_range",
                         "rerun": "from studies.claims.ch8 import recheck_lemma8_3; "
                                  "recheck_lemma8_3(counterexample)"}
                    if cx is None:
                        cx = c
                    if pure is None and c["nominally_stable_at_alpha"]:
                        pure = c
                    break
        rows.append(public(doc))
    return {"system": case.name, "group": case.group, "category": case.category,
            "pairs": rows, "counterexample": cx, "pure": pure}


@split_claim(
    "lemma8.3",
    source="sec. 8.3.3 (OCR line ~3992), Lemma 8.3 (stated without proof)",
    statement="The closed-loop MPC system with fractional horizon M + alpha is robust stable for "
              "all alpha in [0, 1] if and only if the MPC systems are robust stable with "
              "(integer) control horizons M and M + 1.",
    thesis=_n_thesis, unit=_unit_lemma8_3, chunk=20,
)
def _combine_lemma8_3(thesis, rand, n_random) -> ClaimResult:
    recs = [*thesis, *rand]
    allp = [p for p in _pairs(recs) if "gain_range" in p]
    bad = [p for p in allp if p["not_robust_alphas"]]
    pure_pairs = [p for p in bad if len(p["nominally_unstable_alphas"]) <
                  len(p["not_robust_alphas"])]
    cxs = [r["counterexample"] for r in recs if r["counterexample"] is not None]
    pures = [r["pure"] for r in recs if r["pure"] is not None]
    evidence: dict[str, Any] = {
        "reading": "robust stability = stable for every relative gain error Delta k in a gain "
                   "range (sec. 6.2.3; true plant (1 + Delta k) x model) in the eq. 6.1 loop "
                   "(DMC observer for stable plants, deadbeat otherwise); the range is the ends' "
                   f"common one, {SHRINK} x [max(dn0, dn1), min(up0, up1)] capped to "
                   f"{list(GAIN_CAP)}, so both ends are robust by construction",
        "method": "exact gain margins of each alpha-controller (robust_alpha: Stein QEP) on "
                  "11 (random) / 21 (thesis) alphas; a violation is verified by the exact radius "
                  "of the eq. 6.1 loop at a Delta k inside the range",
        "pairs_with_stable_ends": len(allp),
        "pairs_not_robust_for_some_alpha": len(bad),
        "of_which_nominally_stable_but_not_robust": len(pure_pairs),
        "by_group": {g: {"pairs": sum(1 for p in allp if p["group"] == g),
                         "not_robust": sum(1 for p in bad if p["group"] == g)}
                     for g in ("thesis", "fixed", "random")},
        "thesis_pairs": [p for p in _pairs(thesis) if p["group"] == "thesis"],
        "random_systems": len(rand),
    }
    if cxs:
        cx = pures[0] if pures else cxs[0]
        evidence["counterexample"] = cx
        if pures and cxs[0] is not cx:
            evidence["nominal_instability_counterexample"] = cxs[0]
        return ClaimResult(
            "fails",
            f"{cx['system']} P/M/lam {cx['P0']}/{cx['M0']}/{cx['lam0']:g} (M + 1 = {cx['M1']}): "
            f"both ends stable for Delta k in [{fmt(cx['gain_range'][0])}, "
            f"{fmt(cx['gain_range'][1])}], alpha = {fmt(cx['alpha'])} unstable at Delta k = "
            f"{fmt(cx['delta_k'])} (rho {format_value(cx['rho'], digits=7)}); {len(bad)}/"
            f"{len(allp)} pairs not "
            f"robust for some alpha ({len(pure_pairs)} while nominally stable)", evidence)
    return ClaimResult("holds", f"every alpha-controller of {len(allp)} pairs is robust on the "
                       "ends' common gain range", evidence)


def recheck_lemma8_3(counterexample: Mapping[str, Any]) -> dict[str, Any]:
    """Re-run a ``lemma8.3`` counterexample: both ends over the gain range, alpha at delta_k.

    Returns
    -------
    dict
        Exact gain margins of both ends, ``rho`` of the alpha-controller's eq. 6.1 loop at
        ``delta_k`` and ``violated`` (ends robust on the range, ``rho >= 1`` inside it).
    """
    fr = _rebuild_pair(counterexample)
    L = str(counterexample["observer"])
    lo, hi = (float(x) for x in counterexample["gain_range"])
    a, dk = float(counterexample["alpha"]), float(counterexample["delta_k"])
    ra = fractional.robust_alpha(fr, [0.0], alphas=[0.0, 1.0], L=L)
    ends_ok = bool(np.all(ra.gain_margin_up > hi) and np.all(ra.gain_margin_down < lo))
    rho = _gain_rho(fr, a, L, dk)
    return {"margins_up": ra.gain_margin_up, "margins_down": ra.gain_margin_down,
            "ends_robust_on_range": ends_ok, "rho": rho,
            "violated": ends_ok and lo <= dk <= hi and rho >= 1.0}


# =======================================================================================
# Lemma 8.4: SR^alpha <= SR^1 + alpha (SR^0 - SR^1)
# =======================================================================================


def _unit_lemma8_4(kind: str, index: int, rng: np.random.Generator) -> dict[str, Any]:
    case = _case(kind, index, rng)
    rows = []
    best: dict[str, Any] = {}
    for j, (d0, d1, pk) in enumerate(case.pairs):
        if pk == "m_to_n":
            continue
        doc = _analyse(case, d0, d1, pk, crossings=False)
        if "skipped" in doc:
            rows.append(public(doc))
            continue
        r = doc["_r"]
        s0, s1 = r[0], r[-1]
        printed = s1 + ALPHAS * (s0 - s1)          # the lemma as printed
        convex = (1 - ALPHAS) * s0 + ALPHAS * s1   # ends matched to K^alpha
        for name, rhs in (("printed", printed), ("convex", convex)):
            margin = r - rhs
            tol = COMPARE_TOL * np.maximum(1.0, rhs)
            i = int(np.argmax(margin))
            doc[f"{name}_violations"] = int(np.sum(margin > tol))
            doc[f"{name}_worst"] = {"alpha": float(ALPHAS[i]), "SR_alpha": float(r[i]),
                                    "rhs": float(rhs[i]), "margin": float(margin[i])}
            interior = margin[1:-1] > tol[1:-1]
            doc[f"{name}_interior_violations"] = int(np.sum(interior))
            if margin[i] > tol[i]:
                key = (name, j)                      # one candidate per reading and pair
                cur = best.get(key)
                if cur is None:
                    fr = doc["_fr"]
                    a = float(ALPHAS[i])
                    sa = fractional.spectral_radius(fr, a)
                    e0 = fractional.spectral_radius(fr, 0.0)
                    e1 = fractional.spectral_radius(fr, 1.0)
                    rhs_x = e1 + a * (e0 - e1) if name == "printed" else (1 - a) * e0 + a * e1
                    if sa - rhs_x > COMPARE_TOL * max(1.0, rhs_x):
                        best[key] = {"claim": "lemma8.4", "reading": name,
                                     **_pair_doc(case, doc), "alpha": a, "SR0": e0, "SR1": e1,
                                     "SR_alpha": sa, "rhs": rhs_x, "margin": sa - rhs_x,
                                     "rhs_printed_SR1+alpha(SR0-SR1)": e1 + a * (e0 - e1),
                                     "rhs_convex_(1-alpha)SR0+alpha*SR1": (1 - a) * e0 + a * e1,
                                     "rerun": "from studies.claims.ch8 import "
                                              "recheck_lemma8_4; recheck_lemma8_4(counterexample)"}
        # the proof's quantity: the 2-norm (the triangle inequality makes it convex in alpha)
        fr = doc["_fr"]
        na = np.array([_norm2(fr.loop_matrix(float(a))) for a in (0.0, 0.5, 1.0)])
        doc["norm_reading_margin_at_0.5"] = float(na[1] - 0.5 * (na[0] + na[2]))
        rows.append(public(doc))
    return {"system": case.name, "group": case.group, "category": case.category,
            "pairs": rows, "best": {f"{k[0]}.{k[1]}": v for k, v in best.items()}}


@split_claim(
    "lemma8.4",
    source="sec. 8.5.2 (OCR lines ~4128-4154), Lemma 8.4, its proof and example",
    statement="If SR^alpha is the spectral radius of the closed-loop MPC system with fractional "
              "horizon M + alpha, then SR^alpha <= SR^1 + alpha (SR^0 - SR^1), alpha in [0, 1].",
    thesis=_n_thesis, unit=_unit_lemma8_4, chunk=20,
)
def _combine_lemma8_4(thesis, rand, n_random) -> ClaimResult:
    recs = [*thesis, *rand]
    allp = _pairs(recs)

    def stats(name: str, pk: str, group: str | None = None) -> dict[str, Any]:
        ps = [p for p in allp if p["kind"] == pk and (group is None or p["group"] == group)]
        return {"pairs": len(ps),
                "violating_pairs": sum(1 for p in ps if p[f"{name}_violations"]),
                "interior_violating_pairs": sum(1 for p in ps if p[f"{name}_interior_violations"]),
                "worst_margin": max((p[f"{name}_worst"]["margin"] for p in ps), default=None)}

    st = {name: {pk: {"all": stats(name, pk), "thesis": stats(name, pk, "thesis"),
                      "random": stats(name, pk, "random")}
                 for pk in ("adjacent", "any_two")} for name in ("printed", "convex")}

    def pick(name: str) -> dict[str, Any] | None:
        # prefer: both ends stable, a clear margin, adjacent horizons, a thesis system, margin
        rank = {"thesis": 2, "fixed": 1, "random": 0}
        cands = [(c, r["group"]) for r in recs for c in r["best"].values()
                 if c["reading"] == name]
        if not cands:
            return None
        return max(cands, key=lambda cg: (cg[0]["SR0"] < 1 and cg[0]["SR1"] < 1,
                                          cg[0]["margin"] >= 1e-3, cg[0]["kind"] == "adjacent",
                                          rank[cg[1]], cg[0]["system"] == "sec8.table4.1",
                                          cg[0]["margin"]))[0]

    cx_p, cx_c = pick("printed"), pick("convex")
    norm_viol = sum(1 for p in allp if p["norm_reading_margin_at_0.5"] > 1e-12)
    evidence: dict[str, Any] = {
        "reading": "K^alpha = K^0 + alpha (K^1 - K^0) (eq. 8.7 corrected); SR^0, SR^1 the exact "
                   "radii of the M (alpha = 0) and M + 1 (alpha = 1) controllers. 'printed': "
                   "SR^alpha <= SR^1 + alpha (SR^0 - SR^1) (ends swapped: at alpha = 0 it "
                   "demands SR^0 <= SR^1); 'convex': SR^alpha <= (1 - alpha) SR^0 + alpha SR^1, "
                   "what the proof's triangle step aims at (its fourth line swaps SR^0 and SR^1; "
                   "it also writes Phi - K theta for Phi - theta K)",
        "method": "exact radii on 51 alphas (affine family), the violating alpha re-checked "
                  "with closed_loop_poles",
        "stats": st,
        "norm_reading": {"reading": "SR read as ||Phi - theta K^alpha||_2 (the proof's "
                                    "quantity): convex in alpha by the triangle inequality",
                         "violations_at_alpha_0.5": norm_viol, "pairs": len(allp)},
        "thesis_example": "fast controller p = 0.2 (SR^1), slow p = 0.9 (SR^0), alpha = 0.5: "
                          "'dominant pole around 0.55' -- the midpoint, symmetric in the two "
                          "readings",
        "random_systems": len(rand),
    }
    if cx_p is None and cx_c is None:
        return ClaimResult("holds", f"no violation in {len(allp)} pairs (both readings)",
                           evidence)
    if cx_c is not None:
        evidence["counterexample"] = cx_c
        if cx_p is not None:
            evidence["printed_reading_counterexample"] = cx_p
        a = st["convex"]["adjacent"]["all"]
        summary = (f"fails in the convex reading: {cx_c['system']} M {cx_c['M0']} -> "
                   f"{cx_c['M1']} alpha = {fmt(cx_c['alpha'])}: SR^alpha = "
                   f"{fmt(cx_c['SR_alpha'])} > (1-alpha) SR^0 + alpha SR^1 = "
                   f"{fmt(cx_c['rhs'])} ({a['violating_pairs']}/{a['pairs']} adjacent pairs)")
        if cx_p is not None:
            summary += (f"; as printed already at the ends: {cx_p['system']} alpha = "
                        f"{fmt(cx_p['alpha'])}: SR^alpha = {fmt(cx_p['SR_alpha'])} > "
                        f"{fmt(cx_p['rhs'])}")
        return ClaimResult("fails", summary, evidence)
    evidence["counterexample"] = cx_p
    evidence["correction"] = ("with the ends matched to K^alpha: SR^alpha <= (1 - alpha) SR^0 + "
                              "alpha SR^1")
    return ClaimResult("holds-with-correction", f"printed ends swapped ({cx_p['system']}); the "
                       "convex reading holds in all pairs", evidence)


def recheck_lemma8_4(counterexample: Mapping[str, Any]) -> dict[str, Any]:
    """Re-run a ``lemma8.4`` counterexample: the three exact radii and both right-hand sides.

    Returns
    -------
    dict
        ``SR0``, ``SR1``, ``SR_alpha``, ``rhs_printed``, ``rhs_convex`` and
        ``violated`` (in the counterexample's ``reading``).
    """
    fr = _rebuild_pair(counterexample)
    a = float(counterexample["alpha"])
    s0, s1, sa = (fractional.spectral_radius(fr, x) for x in (0.0, 1.0, a))
    rp, rc = s1 + a * (s0 - s1), (1 - a) * s0 + a * s1
    rhs = rp if counterexample.get("reading") == "printed" else rc
    return {"SR0": s0, "SR1": s1, "SR_alpha": sa, "rhs_printed": rp, "rhs_convex": rc,
            "violated": sa - rhs > COMPARE_TOL * max(1.0, rhs)}
