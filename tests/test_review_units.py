"""Issue 19: the whole review of one loop written in other units gets the same verdicts.

The loop of ``examples/compare.toml`` (sec. 7.3.1 plant, du / u / y bounds, a simulation),
on the shorter horizons :data:`HORIZONS` (P = 6, M = 2 instead of 8, 3: the review is a
quarter of the work -- 52 instead of 421 regions -- and still has stable, marginal and
unstable regions, realizable one-sided sets of each kind, warn statuses on the constrained
checks and the switched-loop certificate), is rewritten with the output in units ``c_y``
and the input in units ``c_u`` (``y' = c_y y``, ``u' = c_u u``): the plant gain becomes
``c_y / c_u`` times the original, the y bounds and setpoint ``c_y`` times, the u and du
bounds ``c_u`` times, and ``lam' = lam (c_y / c_u)^2`` keeps the objective of eq. 4.9 the
same loop. Every check status, the exact relative margins (unit-free by definition:
``Delta k``, samples) and the constrained-stability counts must be identical. The
reference is the base-unit review; the law (invariance) is independent of how any single
check is computed.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

from workbench.app.review import review

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "compare.toml"
#: (P, M) of the reviewed loop: the example's plant and bounds on shorter horizons.
HORIZONS = (6, 2)


def _scaled(doc: dict, cy: float, cu: float) -> dict:
    d = copy.deepcopy(doc)
    d.pop("lp", None)  # the MPC-LP 1-norm weights would need their own rescaling
    d["plant"]["num"] = [x * cy / cu for x in d["plant"]["num"]]
    c = d["constraints"]
    c["y"] = [x * cy for x in c["y"]]
    c["u"] = [x * cu for x in c["u"]]
    c["du"] = [x * cu for x in c["du"]]
    d["controller"]["lam"] = float(d["controller"].get("lam", 0.0)) * (cy / cu) ** 2 + 0.0
    d["controller"]["lam"] = max(d["controller"]["lam"], 0.0)
    d["simulation"]["setpoint"] = float(d["simulation"]["setpoint"]) * cy
    d["simulation"]["disturbance"] = float(d["simulation"].get("disturbance", 0.0)) * cy
    return d


def _summary(doc: dict) -> dict:
    r = review(doc, source="units.toml")
    rb = r["analyses"]["robustness"]
    con = r["analyses"].get("constrained") or {}
    return {
        "statuses": {c["id"]: c["status"] for c in r["checks"]},
        "margins": (rb["gain_margin_down"], rb["gain_margin_up"], rb["delay_margin"]),
        "counts": (con.get("counts"), con.get("counts_one_sided")),
        "realizable": {k: v for k, v in (con.get("realizable") or {}).items()
                       if k in ("status", "counts", "total", "stable", "marginal", "unstable")},
    }


@pytest.fixture(scope="module")
def base_doc() -> dict:
    with EXAMPLE.open("rb") as fh:
        doc = tomllib.load(fh)
    doc["controller"]["P"], doc["controller"]["M"] = HORIZONS
    return doc


@pytest.fixture(scope="module")
def base(base_doc) -> dict:
    return _summary(_scaled(base_doc, 1.0, 1.0))


@pytest.mark.parametrize("cy, cu", [(1e-6, 1.0), (1e6, 1.0), (1.0, 1e-6), (1.0, 1e6),
                                    (1e3, 1e-3)])
def test_review_of_the_same_loop_in_other_units_is_identical(base_doc, base, cy, cu):
    # the case exercises the constrained path (regions of every verdict, realizable sets)
    assert all(base["counts"][0][v] > 0 for v in ("stable", "marginal", "unstable"))
    assert all(base["realizable"]["counts"][v] > 0 for v in ("stable", "marginal", "unstable"))
    got = _summary(_scaled(base_doc, cy, cu))
    assert got["statuses"] == base["statuses"]
    for a, b in zip(got["margins"], base["margins"], strict=True):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12)
    assert got["counts"] == base["counts"]
    assert got["realizable"] == base["realizable"]
