"""The text review (workbench.app.review.text): verdict line first, one line per check, a
compact summary, at most MAX_LINES lines; advice tied to the cause."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from workbench.app.review import review, review_file
from workbench.app.review.text import MAX_LINES, render_review, verdict_line
from workbench.base.jsonify import to_json

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))


@pytest.fixture(scope="module")
def docs() -> dict[str, dict]:
    return {p.name: json.loads(json.dumps(to_json(review_file(p)), allow_nan=False))
            for p in EXAMPLES}


@pytest.mark.parametrize("name", [p.name for p in EXAMPLES])
def test_default_text_is_short_and_starts_with_the_verdict(docs, name):
    doc = docs[name]
    text = render_review(doc)
    lines = text.splitlines()
    assert len(lines) <= MAX_LINES
    n = {s: sum(c["status"] == s for c in doc["checks"]) for s in ("fail", "warn", "pass",
                                                                  "skipped")}
    assert lines[0] == verdict_line(doc)
    assert lines[0].startswith(doc["verdict"]["status"].upper() + ": "
                               + f"{n['fail']} fail, {n['warn']} warn, {n['pass']} pass, "
                                 f"{n['skipped']} skipped")
    body = lines[lines.index("checks:") + 1:]
    for chk in doc["checks"]:        # every check on one line, in order, with its advice
        line = next(ln for ln in body if ln.startswith(f"  [{chk['status']}] {chk['id']}"))
        if chk.get("advice"):
            assert line.endswith(f"-> {chk['advice']}")
    assert "summary:" in lines
    full = render_review(doc, verbose=True)
    assert len(full.splitlines()) > len(lines) and full.startswith(text.split("\n(full")[0])


def test_a_large_document_stays_within_the_limit():
    """P = 800: hundreds of decomposition rows and a thousand poles stay out of the text."""
    doc = {"checks": [{"id": f"c{i}", "status": "pass", "detail": "x " * 200}
                      for i in range(24)],
           "verdict": {"status": "pass", "reason": "every decided check passes"},
           "plant": {"kind": "tf", "ny": 1, "nu": 1, "Ts": 1.0, "dcgain": 1.0, "delay": 0},
           "model": {"n": 200, "d": 0, "nx": 201, "slow": "exact"},
           "controller": {"P": 800, "M": 5, "lam": 0.1,
                          "horizon": {"note": 'P = 800 counted after the dead time '
                                              '(horizon_from = "dead_time"): predicts '
                                              'y(k+1) .. y(k+800) (no dead time)'}},
           "analyses": {"conditioning": {"cond": 3.0, "recommended_M": 370,
                                         "decomposition": [{"M": m} for m in range(799)]},
                        "poles": {"spectral_radius": 0.9, "spectral_radius_naive": 0.9,
                                  "verdict": "stable",
                                  "exact": [{"re": 0.0, "im": 0.0}] * 1000}}}
    text = render_review(doc)
    assert len(text.splitlines()) <= MAX_LINES
    assert "predicts y(k+1) .. y(k+800)" in text
    assert max(len(ln) for ln in text.splitlines()) < 200


UNSTABLE = {"plant": {"kind": "tf", "num": [1.0], "den": [10.0, -1.0], "Ts": 1.0},
            "model": {"n": 20}, "controller": {"P": 10, "M": 2, "lam": 0.1},
            "observer": {"kind": "dmc"}}


def test_a_failing_dmc_observer_is_not_advised_to_use_dmc():
    doc = review(UNSTABLE, source="unstable.toml")
    obs = next(c for c in doc["checks"] if c["id"] == "observer_stability")
    assert obs["status"] in ("fail", "warn")
    assert "dmc, " not in obs["advice"] and "deadbeat" in obs["advice"]
    assert "unstable or integrating plant" in obs["advice"]


def test_not_decided_mimo_checks_say_how_to_get_them_decided(monkeypatch):
    from workbench.analysis import regions

    # A small work budget: the region graph stops early (the check is then either
    # "unstable sets found" or not decided); the LP vertex selections are never decided.
    monkeypatch.setattr(regions, "LP_BUDGET", 200)
    data = tomllib.loads((ROOT / "examples" / "woodberry.toml").read_text())
    data["constraints"] = {"u": [-0.2, 0.2], "y": [-1.2, 1.2]}
    doc = review(data, source="woodberry.toml")
    for chk in doc["checks"]:
        if chk["detail"].startswith("not decided"):
            assert chk["status"] == "skipped", chk["id"]
            assert chk["advice"], chk["id"]
            assert "raise lam" not in chk["advice"] and "y(k+1)" not in chk["advice"]
    ids = {c["id"] for c in doc["checks"] if c["status"] == "skipped"}
    assert "lp_stability" in ids
    con = next(c for c in doc["checks"] if c["id"] == "constrained_stability")
    assert con["status"] == "skipped" or (con["status"] == "warn" and "unstable" in con["detail"]
                                          and "partial" in con["detail"])
    assert "not decided" in doc["verdict"]["reason"]


def test_simulation_figure_title_names_mismatch_only_when_given():
    from workbench.app.report.review_page import simulation_title

    assert "[mismatch]" not in simulation_title({"plant": "true plant"}, None)
    t = simulation_title({"plant": "true plant"}, {"gain": 0.2, "delay": 1})
    assert "[mismatch]: gain 0.2, +1 samples dead time" in t


def test_pole_table_groups_repeated_poles_and_plant_section(docs):
    from workbench.app.report.review_page import pole_groups, render_review_html

    doc = docs["woodberry.toml"]
    exact = doc["analyses"]["poles"]["exact"]
    rows = pole_groups(exact)
    assert sum(m for _, m, _ in rows) == len(exact)
    zeros = [m for v, m, _ in rows if v in ("0", "0.0")]
    assert zeros and zeros[0] > 1 and len(rows) < len(exact)
    html = render_review_html({"source": "woodberry.toml", **doc})
    assert '<section id="plant">' in html and "e^(-7 s)" in html
    assert "(12.8) / (16.7 s + 1)" in html
