"""The switched-loop certificate in the review (issue 16 item 4): ``analyses.constrained.
graph.certificate`` on the sec. 7.3.1 loop (P = 8, M = 1, du and u bounds), schema-valid,
its verdict one of certificate.VERDICTS, the constrained_stability check reporting it, and
the schema rejecting a certificate that says what is not proved."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jsonschema
import pytest

from workbench.analysis import certificate as ct
from workbench.app.review import review
from workbench.app.review.text import render_review
from workbench.base.jsonify import to_json

ROOT = Path(__file__).resolve().parents[1]

THESIS = {"plant": {"kind": "tf", "num": [1.0], "den": [15.0, 23.0, 9.0, 1.0], "Ts": 1.0},
          "model": {"n": 8, "slow": "exact"}, "controller": {"P": 8, "M": 1, "lam": 0.0},
          "simulation": {"steps": 40, "setpoint": 1.0},
          "constraints": {"du": [-0.5, 0.5], "u": [-2.0, 2.0]}}


@pytest.fixture(scope="module")
def doc():
    return json.loads(json.dumps(to_json(review(copy.deepcopy(THESIS))), allow_nan=False))


def _validator():
    schema = json.loads((ROOT / "docs/schemas/review.schema.json").read_text())
    return jsonschema.Draft202012Validator(schema)


def test_review_certificate_field_is_schema_valid_and_reported_in_the_check(doc):
    _validator().validate(doc)
    cert = doc["analyses"]["constrained"]["graph"]["certificate"]
    assert cert["verdict"] in ct.VERDICTS
    assert cert["setpoint"] == [1.0]
    # the honest outcome on this loop (tests/test_certificate.py: check and sampled decrease)
    assert cert["verdict"] == ct.VERDICTS[0] and cert["kind"] == "cqlf"
    assert cert["check"]["accepted"] and cert["check"]["max_eig_decrease"] < 0
    chk = next(c for c in doc["checks"] if c["id"] == "constrained_stability")
    # 2 marginal regions (du held at a bound) warn; the certificate is reported beside
    # them but does not set the status (not yet invariant under a change of units:
    # tests/test_review_units_mimo.py)
    assert doc["analyses"]["constrained"]["graph"]["counts"]["marginal"] == 2
    assert chk["status"] == "warn"
    assert ct.VERDICTS[0] in chk["detail"] and "independent eigenvalue check" in chk["detail"]
    assert " stable" not in chk["detail"].split("switched loop:")[1]
    assert "switched loop: " + ct.VERDICTS[0] in render_review(doc)


def test_schema_rejects_a_certificate_that_overclaims(doc):
    v = _validator()
    for edit in ({"verdict": "stable"}, {"kind": "common"},
                 {"check": {"accepted": False, "blocks": 6}},     # certified but rejected
                 {"verdict": ct.VERDICTS[1]}):                     # not certified, kind cqlf
        bad = copy.deepcopy(doc)
        bad["analyses"]["constrained"]["graph"]["certificate"].update(edit)
        assert list(v.iter_errors(bad)), edit
