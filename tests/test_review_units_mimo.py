"""Issue 19, MIMO: each output and each input in its own units gets the same review.

A coupled 2 x 2 plant (first-order channels, du and u bounds per input, a simulation)
is rewritten with output ``i`` in units ``c_y[i]`` and input ``j`` in units ``c_u[j]``
(``y'_i = c_y[i] y_i``, ``u'_j = c_u[j] u_j``), independent powers of ten in
``10^-6 .. 10^6``: channel ``(i, j)``'s gain becomes ``c_y[i] / c_u[j]`` times the
original, output ``i``'s setpoint ``c_y[i]`` times, input ``j``'s bounds ``c_u[j]``
times, ``gamma_y[i]`` is divided by ``c_y[i]^2`` and ``lam[j]`` by ``c_u[j]^2`` -- the
objective of eq. 4.9 and so the loop are the same.  The law: every check status, the
Krylov dimension of the controllable part of ``Phi - theta K``, the exact relative gain
and delay margins (unit-free by definition) to a relative ``1e-9``, the conditioning
the check judges, and the constrained-stability, realizability and MPC-LP counts are
identical.  The reference is the base-unit review; the law is independent of how any
single check is computed.

Not compared: the dimension of the moving part of the eq. 6.1 gain families
(``analyses.robustness.channels[j].co_dim``).  For this plant it is not decided by
units but by rounding: the balanced matrices agree to 1e-16 across units, yet a random
1e-16 relative perturbation of the base-unit loop alone moves it between 26 and 34
(Krylov residuals of 1e-9.3 .. 1e-9.9 against the 1e-10 threshold); the margins it
gives agree to 1e-9 either way (asserted below).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from workbench.app.review import review

BASE = {
    "plant": {"kind": "mimo", "channel_kind": "tf", "Ts": 1.0,
              "num": [[[1.0], [0.5]], [[0.3], [0.8]]],
              "den": [[[4.0, 1.0], [3.0, 1.0]], [[5.0, 1.0], [2.0, 1.0]]]},
    "model": {"n": 10, "slow": "exact"},
    "controller": {"P": 8, "M": 1, "lam": [0.2, 0.1], "gamma_y": [1.0, 0.5]},
    "constraints": {"du": [[[-0.4, 0.4], [-0.3, 0.3]]], "u": [[[-2.0, 2.0], [-2.0, 2.0]]]},
    "simulation": {"steps": 30, "setpoint": [1.0, -0.5]},
}


def _scaled(cy, cu) -> dict:
    d = copy.deepcopy(BASE)
    p, c = d["plant"], d["controller"]
    p["num"] = [[[x * cy[i] / cu[j] for x in p["num"][i][j]] for j in range(2)]
                for i in range(2)]
    c["lam"] = [c["lam"][j] / cu[j] ** 2 for j in range(2)]
    c["gamma_y"] = [c["gamma_y"][i] / cy[i] ** 2 for i in range(2)]
    for key in ("du", "u"):
        d["constraints"][key] = [[[lo * cu[j], hi * cu[j]]
                                  for j, (lo, hi) in enumerate(step)]
                                 for step in d["constraints"][key]]
    d["simulation"]["setpoint"] = [v * cy[i] for i, v in enumerate(d["simulation"]["setpoint"])]
    return d


def _summary(doc: dict) -> dict:
    r = review(doc, source="units-mimo.toml")
    a = r["analyses"]
    rb = a["robustness"]
    con = a.get("constrained") or {}
    real = con.get("realizable") or {}
    lp = a.get("lp") or {}
    return {
        "statuses": {c["id"]: c["status"] for c in r["checks"]},
        "dims": a["poles"]["controllable_dim"],
        "margins": [x for ch in rb["channels"]
                    for x in (ch["gain_margin_down"], ch["gain_margin_up"])],
        "delay": (rb["delay"]["strict"], rb["delay"]["marginal"]),
        "cond": (a["conditioning"]["effective_cond"], a["conditioning"]["cond_normalised"]),
        "counts": (con.get("status"), con.get("counts"), con.get("counts_one_sided")),
        "realizable": (real.get("status"), real.get("counts")),
        "lp": (lp.get("status"), lp.get("stable"), lp.get("marginal"), lp.get("unstable")),
    }


@pytest.fixture(scope="module")
def base() -> dict:
    return _summary(_scaled([1.0, 1.0], [1.0, 1.0]))


def test_base_loop_is_decided(base):
    """The reference itself decides what the law compares (no skipped analysis)."""
    assert base["counts"][0] == "done" and base["realizable"][0] == "done"
    assert base["lp"][0] == "done"
    assert base["dims"] > 0
    assert all(np.isfinite(base["margins"]))


@settings(max_examples=2, deadline=None, derandomize=True)
@given(a=st.lists(st.integers(-6, 6), min_size=2, max_size=2),
       b=st.lists(st.integers(-6, 6), min_size=2, max_size=2))
@example(a=[6, -6], b=[-6, 6])
def test_review_with_each_channel_in_other_units_is_identical(base, a, b):
    got = _summary(_scaled([10.0 ** k for k in a], [10.0 ** k for k in b]))
    assert got["statuses"] == base["statuses"]
    assert got["dims"] == base["dims"]
    np.testing.assert_allclose(got["margins"], base["margins"], rtol=1e-9, atol=0)
    assert got["delay"] == base["delay"]
    np.testing.assert_allclose(got["cond"], base["cond"], rtol=1e-9)
    assert got["counts"] == base["counts"]
    assert got["realizable"] == base["realizable"]
    assert got["lp"] == base["lp"]
