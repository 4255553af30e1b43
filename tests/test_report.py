"""Tests of workbench.app.report: printed precision, status rule, records, registry, writer."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import workbench
from workbench.app.report import (
    REASONS,
    STATUSES,
    ReportError,
    Study,
    classify,
    parse_printed,
    registry,
    run_studies,
    write_report,
)
from workbench.app.report.records import STATUS_RANK
from workbench.base.errors import WorkbenchError
from workbench.base.jsonify import to_json

FAKE = "tests.fake_studies"
FAKE_DIR = str(Path(__file__).parent / "fake_studies")


def _status(thesis, computed, **kw) -> str:
    s = Study("t.study", "T", "p. 0")
    return s.compare("t.x", thesis, computed, **kw).status


# ----------------------------------------------------------------------------------------
# printed precision
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "value", "tol"),
    [
        ("41.97", 41.97, (0.005,)),
        ("1.0", 1.0, (0.05,)),
        ("41", 41, (0.5,)),
        ("-0.2593", -0.2593, (0.00005,)),
        ("7.44e14", 7.44e14, (0.005e14,)),
        ("7.44E+14", 7.44e14, (0.005e14,)),
        ("744e12", 7.44e14, (0.5e12,)),
        ("2.49 x 10^3", 2490.0, (5.0,)),
        ("1.5e-3", 1.5e-3, (0.05e-3,)),
        ("0.928+0.0973j", 0.928 + 0.0973j, (0.0005, 0.00005)),
        ("-0.2428+0.0073j", -0.2428 + 0.0073j, (0.00005, 0.00005)),
        ("0.8-0.01j", 0.8 - 0.01j, (0.05, 0.005)),
        ("1e-3+2.5e-4j", 1e-3 + 2.5e-4j, (0.5e-3, 0.05e-4)),
        ("(0.5+0.25j)", 0.5 + 0.25j, (0.05, 0.005)),
        ("0.5j", 0.5j, (0.05, 0.05)),
        (" 41.97 ", 41.97, (0.005,)),
        ("−0.5", -0.5, (0.05,)),
    ],
)
def test_parse_printed(text, value, tol):
    p = parse_printed(text)
    assert p.value == pytest.approx(value, rel=1e-15)
    assert p.tol == pytest.approx(tol, rel=1e-12)


@pytest.mark.parametrize(
    ("number", "tol"),
    [(41.97, (0.005,)), (41, (0.5,)), (1.0, (0.05,)), (0.928 + 0.0973j, (0.0005, 0.00005)),
     (np.float64(0.8008), (0.00005,)), (np.int64(3), (0.5,))],
)
def test_parse_printed_numbers_use_repr(number, tol):
    assert parse_printed(number).tol == pytest.approx(tol)


def test_parse_printed_integer_stays_int():
    assert isinstance(parse_printed("20").value, int)
    assert isinstance(parse_printed("20.0").value, float)


@pytest.mark.parametrize("text", ["inf", "Inf", "+inf", "∞"])
def test_parse_printed_inf(text):
    assert parse_printed(text).value == math.inf


def test_parse_printed_minus_inf():
    assert parse_printed("-inf").value == -math.inf


@pytest.mark.parametrize("bad", ["", "abc", "95.93%", "1..2", "0.5 0.3j", "nan", True, None, [1]])
def test_parse_printed_rejects(bad):
    with pytest.raises(WorkbenchError):
        parse_printed(bad)


# ----------------------------------------------------------------------------------------
# status rule
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("thesis", "computed", "status"),
    [
        ("41.97", 41.9712, "match"),
        ("41.97", 41.975, "match"),
        ("41.97", 41.965, "match"),
        ("41.97", 41.99, "close"),
        ("41.97", 41.97 * 1.0099, "close"),
        ("41.97", 41.97 * 1.0101, "differs"),
        ("41.97", 60, "differs"),
        ("0.928+0.0973j", 0.9281 + 0.09731j, "match"),
        ("0.928+0.0973j", 0.9281 + 0.0975j, "close"),
        ("0.928+0.0973j", 0.9281 - 0.0973j, "differs"),
        ("-0.2428+0.0073j", -0.2428 + 0.0073j, "match"),
        ("0.8008", 0.80079 + 0j, "match"),
        ("0.8008", 0.8008 + 0.001j, "close"),
        ("7.44e14", 7.4412e14, "match"),
        ("7.44e14", 7.5e14, "close"),
        ("7.44e14", 7.6e14, "differs"),
        ("0", 0.3, "match"),
        ("0.0", 0.04, "match"),
        ("0.000", 0.009, "close"),
        ("0.000", -0.009, "close"),
        ("0.000", 0.02, "differs"),
        ("inf", math.inf, "match"),
        ("inf", np.inf, "match"),
        ("-inf", -math.inf, "match"),
        ("inf", -math.inf, "differs"),
        ("inf", 1e300, "differs"),
        ("41.97", math.inf, "differs"),
        ("41.97", math.nan, "differs"),
        ("41.97", None, "differs"),
        ("41.97", np.float32(41.97), "match"),
        ("20", np.int64(20), "match"),
    ],
)
def test_status_rule(thesis, computed, status):
    assert _status(thesis, computed) == status


def test_differs_note_has_reason_prefix():
    s = Study("t.study", "T", "p. 0")
    it = s.compare("t.a", "41.97", 60, if_differs="numerical-artifact", note="naive eigvals")
    assert it.status == "differs"
    assert it.note == "numerical-artifact: naive eigvals"
    it = s.compare("t.b", "41.97", 60)
    assert it.note.startswith("unexplained: ")
    assert "60" in it.note and "41.97" in it.note
    it = s.compare("t.c", "41.97", None, if_differs="ocr", note="digit illegible")
    assert it.note == "ocr: digit illegible"
    assert it.computed is None
    it = s.compare("t.d", "41.97", None)
    assert it.note.startswith("unexplained: ") and "could not be computed" in it.note


def test_match_and_close_keep_note_as_is():
    s = Study("t.study", "T", "p. 0")
    assert s.compare("t.a", "41.97", 41.97, note="as printed").note == "as printed"
    assert s.compare("t.b", "41.97", 41.99, if_differs="ocr", note="n").note == "n"


def test_note_already_prefixed_is_not_doubled():
    s = Study("t.study", "T", "p. 0")
    it = s.compare("t.a", "1.0", 5.0, if_differs="ocr", note="ocr: a 7 read as 1")
    assert it.note == "ocr: a 7 read as 1"


@pytest.mark.parametrize("reason", REASONS)
def test_valid_reasons(reason):
    assert _status("1.0", 9.0, if_differs=reason) == "differs"


@pytest.mark.parametrize("bad", ["numerical", "", None, "OCR", "match"])
def test_invalid_reason_raises(bad):
    s = Study("t.study", "T", "p. 0")
    with pytest.raises(WorkbenchError, match="if_differs"):
        s.compare("t.a", "1.0", 1.0, if_differs=bad)


def test_duplicate_id_raises():
    s = Study("t.study", "T", "p. 0")
    s.compare("t.a", "1.0", 1.0)
    with pytest.raises(WorkbenchError, match="duplicate"):
        s.new("t.a", 2.0)
    with pytest.raises(WorkbenchError, match="duplicate"):
        s.qualitative("t.a", True)


@pytest.mark.parametrize("bad", ["Ch4.x", "", "a b", "a/b", "ch4.x!", 7, None])
def test_invalid_id_raises(bad):
    s = Study("t.study", "T", "p. 0")
    with pytest.raises(WorkbenchError, match="id"):
        s.compare(bad, "1.0", 1.0)


def test_ids_may_carry_thesis_parameters():
    s = Study("ch4.table4_1", "T", "p. 58")
    assert s.compare("ch4.table4_1.M2.cond", "41.97", 41.9712).status == "match"


@pytest.mark.parametrize("bad", ["41.97", [1.0], True, {"re": 1}])
def test_computed_must_be_a_number(bad):
    s = Study("t.study", "T", "p. 0")
    with pytest.raises(WorkbenchError, match="computed"):
        s.compare("t.a", "41.97", bad)


def test_compare_returns_item_fields():
    s = Study("t.study", "T", "p. 0")
    it = s.compare("t.a", "0.928+0.0973j", np.complex128(0.9281 + 0.09731j), quantity="pole",
                   params={"M": 1})
    assert (it.id, it.quantity, it.params, it.status) == ("t.a", "pole", {"M": 1}, "match")
    assert it.thesis == 0.928 + 0.0973j and it.thesis_text == "0.928+0.0973j"
    assert type(it.computed) is complex
    assert s.item("t.a") is it


def test_thesis_none_behaves_like_new():
    s = Study("t.study", "T", "p. 0")
    it = s.compare("t.a", None, 3.5, quantity="q")
    assert it.status == "new" and it.thesis is None and it.thesis_text is None


def test_new_and_qualitative():
    s = Study("t.study", "T", "p. 0")
    assert s.new("t.a", np.array([1.0, 2.0])).status == "new"
    assert s.new("t.b", None, if_missing="ocr").note.startswith("ocr: ")
    assert s.qualitative("t.c", True, note="ev").status == "qualitative-pass"
    assert s.qualitative("t.d", np.bool_(False)).status == "qualitative-fail"
    with pytest.raises(WorkbenchError):
        s.qualitative("t.e", "yes")
    assert s.counts()["new"] == 1 and s.counts()["differs"] == 1
    assert set(s.counts()) == set(STATUSES)


def test_classify_directly():
    assert classify(parse_printed("41.97"), 41.9712) == "match"


# -- properties ---------------------------------------------------------------------------

_texts = st.builds(
    lambda sign, ip, frac, exp: f"{sign}{ip}{'.' + frac if frac else ''}{exp}",
    st.sampled_from(["", "-"]),
    st.integers(0, 99999).map(str),
    st.text("0123456789", min_size=0, max_size=6),
    st.sampled_from(["", "", "e3", "e-4", "e14", "E+2"]),
)
_complex_texts = st.builds(lambda a, b, sign: f"{a}{sign}{b.lstrip('-')}j",
                           _texts, _texts, st.sampled_from(["+", "-"]))


@settings(max_examples=300, deadline=None)
@given(st.one_of(_texts, _complex_texts))
def test_property_exact_value_is_match(text):
    p = parse_printed(text)
    assert _status(text, p.value) == "match"


@settings(max_examples=400, deadline=None)
@given(
    st.one_of(_texts, _complex_texts),
    st.floats(-1.0, 1.0),
    st.floats(-1.0, 1.0),
    st.floats(-9.0, 0.0),
    st.floats(0.0, 4.0),
)
def test_property_status_monotone_in_error(text, er, ei, log_size, log_k):
    """Scaling the error up (by k >= 1) never improves the status."""
    p = parse_printed(text)
    scale = max(abs(complex(p.value)), max(p.tol)) * 10.0**log_size
    err = complex(er, ei) * scale if p.is_complex else er * scale
    base = p.value + err
    worse = p.value + 10.0**log_k * err
    s1, s2 = _status(text, base), _status(text, worse)
    assert STATUS_RANK[s2] >= STATUS_RANK[s1]


# ----------------------------------------------------------------------------------------
# tables, figures, pickling
# ----------------------------------------------------------------------------------------


def test_table_csv_and_validation(tmp_path):
    s = Study("t.study", "T", "p. 0", scratch=tmp_path)
    tab = s.table("tab1", ["M", "cond", "pole", "text"],
                  [[1, 0.1, 0.928 + 0.0973j, "a"], [2, np.float64(1 / 3), -0.5 - 0.25j, None]],
                  title="A table")
    assert tab.path == "tables/tab1.csv"
    text = (tmp_path / "tables" / "tab1.csv").read_text()
    assert text.splitlines() == [
        "M,cond,pole,text",
        "1,0.1,0.928+0.0973j,a",
        f"2,{1 / 3!r},-0.5-0.25j,",
    ]
    assert s.artifacts["tables/tab1.csv"] == text.encode()
    with pytest.raises(WorkbenchError, match="row 0"):
        s.table("tab2", ["a", "b"], [[1]])
    with pytest.raises(WorkbenchError, match="table name"):
        s.table("../evil", ["a"], [[1]])
    with pytest.raises(WorkbenchError):
        s.table("tab1", ["M"], [[1]])


def test_figure_saved_and_closed(tmp_path):
    s = Study("t.study", "T", "p. 0", scratch=tmp_path)
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1])
    rel = s.figure("fig0_1", fig)
    assert rel == "figures/fig0_1.png" and s.figures == [rel]
    data = (tmp_path / "figures" / "fig0_1.png").read_bytes()
    assert data.startswith(b"\x89PNG") and s.artifacts[rel] == data
    assert not plt.fignum_exists(fig.number)
    with pytest.raises(WorkbenchError, match="figure name"):
        s.figure("a/b", plt.figure())
    plt.close("all")


def test_study_is_picklable(tmp_path):
    s = Study("t.study", "T", "p. 0", scratch=tmp_path)
    s.compare("t.a", "1.5", 1.5)
    fig = plt.figure(figsize=(1, 1))
    s.figure("f", fig)
    s.log("hello")
    s2 = pickle.loads(pickle.dumps(s))
    assert s2.to_dict() == s.to_dict()
    assert s2.artifacts == s.artifacts
    with pytest.raises(WorkbenchError, match="duplicate"):
        s2.compare("t.a", "1.5", 1.5)


# ----------------------------------------------------------------------------------------
# registry
# ----------------------------------------------------------------------------------------


def test_discover_fake_package():
    reg = registry.discover(FAKE)
    assert list(reg) == ["fake.alpha", "fake.beta", "fake.boom"]


def test_discover_by_path_and_env(monkeypatch):
    assert list(registry.discover(FAKE_DIR)) == ["fake.alpha", "fake.beta", "fake.boom"]
    monkeypatch.setenv(registry.ENV_PACKAGE, FAKE)
    assert "fake.alpha" in registry.discover()


def test_studies_package_reexports_registry():
    import studies

    assert studies.discover is registry.discover and studies.get is registry.get


def test_discover_empty_package(tmp_path):
    pkg = tmp_path / "empty_studies"
    pkg.mkdir()
    (pkg / "__init__.py").write_text('"""Nothing here."""\n')
    assert registry.discover(str(pkg)) == {}
    with pytest.raises(WorkbenchError, match="no studies"):
        registry.get("ch4.table4_1", str(pkg))


def test_get_unknown_lists_known_ids():
    with pytest.raises(WorkbenchError, match="fake.alpha"):
        registry.get("ch9.nothing", FAKE)
    assert registry.get("fake.beta", FAKE).TITLE == "Fake stability claims"


def test_discover_rejects_incomplete_module(tmp_path):
    pkg = tmp_path / "bad_studies"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "half.py").write_text('ID = "bad.half"\nTITLE = "x"\n')
    with pytest.raises(WorkbenchError, match="SOURCE, run"):
        registry.discover(str(pkg))


def test_discover_unknown_package():
    with pytest.raises(WorkbenchError, match="cannot be imported"):
        registry.discover("tests.no_such_package")


# ----------------------------------------------------------------------------------------
# runner and writer
# ----------------------------------------------------------------------------------------

SCHEMA_STUDY_KEYS = {"id", "title", "source", "runtime_s", "items", "figures"}
SCHEMA_ITEM_KEYS = {"id", "quantity", "params", "thesis", "computed", "status", "note"}


def _leftovers(parent: Path, name: str) -> list[str]:
    return [p.name for p in parent.iterdir() if p.name.startswith(f".{name}.")]


def test_write_report_success(tmp_path):
    studies = run_studies(package=FAKE)
    assert [s.id for s in studies] == ["fake.alpha", "fake.beta", "fake.boom"]
    assert all(s.error is None and s.runtime_s is not None for s in studies)
    out = tmp_path / "reports"
    path = write_report(studies, out)
    assert path == out.absolute()
    for rel in ["index.html", "REPORT.md", "results.json", "figures/fig0_1.png",
                "tables/table0_1.csv"]:
        assert (out / rel).is_file(), rel
    doc = json.loads((out / "results.json").read_text())
    assert set(doc) == {"workbench_version", "studies", "claims"}
    assert doc["workbench_version"] == workbench.__version__ and doc["claims"] == []
    for sd in doc["studies"]:
        assert SCHEMA_STUDY_KEYS <= set(sd) <= SCHEMA_STUDY_KEYS | {"tables", "log"}
        for item in sd["items"]:
            assert set(item) == SCHEMA_ITEM_KEYS
            assert item["status"] in STATUSES
    alpha = doc["studies"][0]
    assert alpha["figures"] == ["figures/fig0_1.png"] and alpha["tables"] == ["table0_1"]
    pole = next(i for i in alpha["items"] if i["id"] == "fake.alpha.M1.pole")
    assert pole["thesis"] == {"re": 0.928, "im": 0.0973}
    beta = doc["studies"][1]
    margin = next(i for i in beta["items"] if i["id"] == "fake.beta.margin")
    assert margin["thesis"] == "inf" and margin["computed"] == "inf"
    html_text = (out / "index.html").read_text()
    for sd in doc["studies"]:
        for item in sd["items"]:
            assert item["id"] in html_text
    assert "data:image/png;base64," in html_text
    assert "<style>" in html_text and "Alpha ran to completion." in html_text
    md = (out / "REPORT.md").read_text()
    assert "![fig0_1](figures/fig0_1.png)" in md and "fake.beta.margin" in md
    assert _leftovers(tmp_path, "reports") == []


def test_write_report_replaces_old_directory(tmp_path):
    out = tmp_path / "reports"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    write_report(run_studies(["fake.beta"], package=FAKE), out)
    assert not (out / "stale.txt").exists()
    doc = json.loads((out / "results.json").read_text())
    assert [s["id"] for s in doc["studies"]] == ["fake.beta"]
    assert _leftovers(tmp_path, "reports") == []


def test_failed_study_leaves_old_report(tmp_path, monkeypatch):
    out = tmp_path / "reports"
    out.mkdir()
    (out / "index.html").write_text("old report")
    monkeypatch.setenv("WORKBENCH_FAKE_BOOM", "1")
    studies = run_studies(package=FAKE)
    boom = next(s for s in studies if s.id == "fake.boom")
    assert boom.error and "boom: the fake study failed on purpose" in boom.error
    with pytest.raises(ReportError, match="fake.boom"):
        write_report(studies, out)
    assert (out / "index.html").read_text() == "old report"
    assert sorted(p.name for p in out.iterdir()) == ["index.html"]
    assert _leftovers(tmp_path, "reports") == []


def test_failure_while_writing_leaves_old_report(tmp_path, monkeypatch):
    import workbench.app.report.writer as writer

    out = tmp_path / "reports"
    out.mkdir()
    (out / "index.html").write_text("old report")

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(writer, "render_html", broken)
    with pytest.raises(OSError, match="disk full"):
        write_report(run_studies(["fake.alpha"], package=FAKE), out)
    assert (out / "index.html").read_text() == "old report"
    assert _leftovers(tmp_path, "reports") == []


def test_only_and_patterns():
    assert [s.id for s in run_studies(["fake.b*"], package=FAKE)] == ["fake.beta", "fake.boom"]
    with pytest.raises(WorkbenchError, match="unknown study id"):
        run_studies(["fake.nope"], package=FAKE)


def test_duplicate_items_across_studies_rejected(tmp_path):
    a, b = Study("s.a", "A", "p"), Study("s.b", "B", "p")
    a.new("x.same", 1.0)
    b.new("x.same", 2.0)
    with pytest.raises(ReportError, match="x.same"):
        write_report([a, b], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_figure_collision_across_studies_rejected(tmp_path):
    a, b = Study("s.a", "A", "p", tmp_path / "a"), Study("s.b", "B", "p", tmp_path / "b")
    a.figure("fig1", plt.figure(figsize=(1, 1)))
    b.figure("fig1", plt.figure(figsize=(1, 1)))
    with pytest.raises(ReportError, match="fig1"):
        write_report([a, b], tmp_path / "out")


def test_empty_report(tmp_path):
    out = write_report([], tmp_path / "reports")
    doc = json.loads((out / "results.json").read_text())
    assert doc["studies"] == [] and (out / "figures").is_dir()


def test_process_executor_runs_studies():
    serial = run_studies(package=FAKE)
    proc = run_studies(package=FAKE, executor="process", jobs=2)
    items = [[i.to_dict() for i in s.items] for s in proc]
    assert to_json(items) == to_json([[i.to_dict() for i in s.items] for s in serial])
    assert proc[0].artifacts.keys() == serial[0].artifacts.keys()


def test_run_studies_keeps_scratch(tmp_path):
    (alpha,) = run_studies(["fake.alpha"], package=FAKE, scratch=tmp_path)
    assert (tmp_path / "fake.alpha" / "figures" / "fig0_1.png").is_file()
    assert alpha.scratch == tmp_path / "fake.alpha"


# ----------------------------------------------------------------------------------------
# claims in the report (studies.claims.framework)
# ----------------------------------------------------------------------------------------


def _fake_claims():
    from studies.claims.framework import ClaimResult

    ev = {"seed": 7, "n_random": 2}
    return [
        ClaimResult("holds", "fine everywhere", ev, id="lemma0.1", statement="A holds.",
                    source="sec. 0.1"),
        ClaimResult("fails", "SR 0.83 > 0.76", {**ev, "counterexample": {"beta": 0.2,
                    "SR": float("nan")}}, id="lemma0.2", statement="B <= C.", source="sec. 0.2"),
        ClaimResult("holds-with-correction", "degree off by one",
                    {**ev, "correction": "use lam^(n+1) | not lam^n"}, id="lemma0.3",
                    statement="D = E.", source="sec. 0.3"),
    ]


def test_write_report_with_claims(tmp_path):
    from workbench.app.report import render_claims_text
    from workbench.app.report.render import VERDICT_COLOURS

    out = write_report([], tmp_path / "reports", claims=_fake_claims())
    doc = json.loads((out / "results.json").read_text())
    assert [c["id"] for c in doc["claims"]] == ["lemma0.1", "lemma0.2", "lemma0.3"]
    for c in doc["claims"]:
        assert set(c) == {"id", "statement", "source", "verdict", "summary", "evidence"}
    assert doc["claims"][1]["evidence"]["counterexample"]["SR"] == "nan"
    html_text = (out / "index.html").read_text()
    assert '<section id="claims">' in html_text and "<h2>Claims</h2>" in html_text
    assert '<a href="#claims">3 claims</a>' in html_text
    for verdict in ("holds", "fails", "holds-with-correction"):
        assert f"background:{VERDICT_COLOURS[verdict][0]}" in html_text
    assert "SR 0.83 &gt; 0.76" in html_text and "Counterexample (re-runnable)" in html_text
    assert "workbench verify --seed 7 --random 2 --json" in html_text
    md = (out / "REPORT.md").read_text()
    assert "## Claims" in md and "| `lemma0.2` | sec. 0.2 | B <= C. | **fails** (false as" in md
    assert "- **vacuous**: true as printed, but never informative" in md
    assert "use lam^(n+1) \\| not lam^n" in md and '"beta": 0.2' in md
    text = render_claims_text(_fake_claims())
    assert text.splitlines()[0].startswith("verdicts: holds = true as printed")
    assert text.splitlines()[4].split()[:2] == ["lemma0.1", "holds"]


def test_report_without_claims_has_no_claims_section(tmp_path):
    out = write_report([], tmp_path / "reports")
    assert 'id="claims"' not in (out / "index.html").read_text()
    assert "## Claims" not in (out / "REPORT.md").read_text()


def test_raised_claim_refuses_report_and_keeps_old(tmp_path):
    from studies.claims.framework import ClaimResult

    out = tmp_path / "reports"
    out.mkdir()
    (out / "index.html").write_text("old report")
    bad = ClaimResult("inconclusive", "check raised: boom", {}, id="lemma0.9",
                      statement="s", source="p", error="Traceback ...")
    with pytest.raises(ReportError, match="lemma0.9"):
        write_report([], out, claims=[*_fake_claims(), bad])
    with pytest.raises(ReportError, match="appears twice"):
        write_report([], out, claims=[*_fake_claims(), _fake_claims()[0]])
    assert (out / "index.html").read_text() == "old report"
    assert _leftovers(tmp_path, "reports") == []


def test_report_claims_are_deterministic(tmp_path):
    """The claims section of the report is a function of the claim results alone.

    That two runs of a claim at one seed give identical results is tested per claim in
    the same-seed tests of test_claims.py (chapter 5) and test_claims_ch6.py / _ch8.py
    (chapters 6-8); here claims are run once and the report written from them and from an
    independent deep copy must be byte-identical, and writing must not change the results
    (a third write from the originals equals the first).

    The claims are the four cheapest real ones (about 2.5 s of CPU; all of them took 30 s),
    chosen to cover the evidence the writer serialises: chapters 5, 7 and 8, split and
    plain claims, the verdicts holds-with-correction and fails, nested dicts, lists and
    numpy scalars (the largest evidence, thm7.1's), run at the report's seed exactly as
    :func:`run_report_claims` runs them; plus the fake claims (a nan, verdict holds).
    """
    import copy

    from studies.claims.framework import REPORT_SEED, run_claims

    claims = [*run_claims(["eq5.20", "lemma5.1", "thm7.1", "lemma8.4"], n_random=1,
                          seed=REPORT_SEED), *_fake_claims()]
    assert {c.verdict for c in claims} >= {"holds", "holds-with-correction", "fails"}
    assert all(c.error is None for c in claims)
    fresh = copy.deepcopy(claims)
    a = write_report([], tmp_path / "a", claims=claims)
    b = write_report([], tmp_path / "b", claims=fresh)
    c = write_report([], tmp_path / "c", claims=claims)
    for name in ("results.json", "REPORT.md", "index.html"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
        assert (a / name).read_bytes() == (c / name).read_bytes(), name


def test_compact_json_round_trips_and_keeps_vectors_on_one_line():
    from workbench.app.report.render import compact_json

    doc = {"K": list(np.linspace(0, 1, 40)), "poles": [{"re": 0.5, "im": -0.1}] * 30,
           "nested": {"a": [[1, 2], [3, 4]], "b": "x" * 120}, "empty": {}}
    text = compact_json(doc)
    assert json.loads(text) == doc
    assert any(line.startswith(' "K": [0.0, ') and line.endswith("],")
               for line in text.splitlines())


# ----------------------------------------------------------------------------------------
# machine-independent report files; --only merges into the existing report
# ----------------------------------------------------------------------------------------


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


def test_two_runs_differ_only_in_the_ignored_runtimes(tmp_path):
    """Real studies (a table, three figures): the committed files are byte-identical."""
    ids = ["ch4.table4_1", "ch2.cases"]
    a = _files(write_report(run_studies(ids), tmp_path / "a"))
    b = _files(write_report(run_studies(ids), tmp_path / "b"))
    assert set(a) == set(b) and "figures/fig2_4.png" in a
    assert [k for k in a if a[k] != b[k]] in ([], ["runtimes.json"])
    assert a[".gitignore"].decode().splitlines()[-1] == "runtimes.json"
    doc = json.loads(a["results.json"])
    assert [s["runtime_s"] for s in doc["studies"]] == [None, None]
    times = json.loads(a["runtimes.json"])["studies"]
    assert set(times) == set(ids) and all(t >= 0 for t in times.values())
    for page in ("index.html", "REPORT.md"):
        assert b"runtime" not in a[page]
    assert b"Software" not in a["figures/fig2_4.png"]      # no matplotlib version inside


def test_only_merges_into_the_existing_report(tmp_path):
    full = _files(write_report(run_studies(package=FAKE), tmp_path / "full"))
    out = tmp_path / "reports"
    write_report(run_studies(package=FAKE), out)
    write_report(run_studies(["fake.beta"], package=FAKE), out, merge=True)
    merged = _files(out)
    assert set(merged) == set(full)
    assert [k for k in full if full[k] != merged[k]] in ([], ["runtimes.json"])
    assert set(json.loads(merged["runtimes.json"])["studies"]) == {
        "fake.alpha", "fake.beta", "fake.boom"}
    assert _leftovers(tmp_path, "reports") == []
    # without merge, the studies given are the whole report (the old behaviour)
    write_report(run_studies(["fake.beta"], package=FAKE), out)
    assert [s["id"] for s in json.loads((out / "results.json").read_text())["studies"]] == [
        "fake.beta"]


def test_merge_replaces_by_id_and_keeps_the_rest(tmp_path):
    out = tmp_path / "reports"
    a, b = Study("s.a", "A", "p"), Study("s.b", "B", "p")
    a.new("s.a.v", 1.0)
    b.new("s.b.v", 2.0)
    write_report([a, b], out)
    b2 = Study("s.b", "B", "p")
    b2.new("s.b.v", 3.0)
    c = Study("s.c", "C", "p")
    c.new("s.c.v", 4.0)
    write_report([c, b2], out, merge=True)
    doc = json.loads((out / "results.json").read_text())
    assert [(s["id"], s["items"][0]["computed"]) for s in doc["studies"]] == [
        ("s.a", 1.0), ("s.b", 3.0), ("s.c", 4.0)]
    clash = Study("s.d", "D", "p")
    clash.new("s.a.v", 5.0)                  # an item id the kept study s.a already has
    with pytest.raises(ReportError, match="s.a.v"):
        write_report([clash], out, merge=True)
    assert len(json.loads((out / "results.json").read_text())["studies"]) == 3


def test_merge_refuses_a_report_it_cannot_read_back(tmp_path):
    out = tmp_path / "reports"
    write_report(run_studies(["fake.beta"], package=FAKE), out)
    (out / "records.json").unlink()          # a report of an older workbench
    with pytest.raises(WorkbenchError, match="without records.json"):
        write_report(run_studies(["fake.alpha"], package=FAKE), out, merge=True)
    assert (out / "results.json").is_file()
    (out / "records.json").write_text("{not json")
    with pytest.raises(WorkbenchError, match="records.json cannot be read back"):
        write_report(run_studies(["fake.alpha"], package=FAKE), out, merge=True)
    fresh = tmp_path / "fresh"
    fresh.mkdir()                            # an empty directory is simply a new report
    write_report(run_studies(["fake.alpha"], package=FAKE), fresh, merge=True)
    assert (fresh / "records.json").is_file()


def test_records_round_trip_values_with_their_types():
    from workbench.app.report.stored import decode, encode

    values = [None, True, 3, -0.0, 1.5, math.inf, -math.inf, 2 + 3j, complex(math.inf, 1),
              np.float64(0.1), np.int64(7), np.complex128(1 - 2j), np.bool_(True),
              np.array([[1.0, 2.0], [3.0, math.inf]]), np.array([1 + 1j]), (1, "a"),
              {"$np": "looks like a tag", "k": [1, (2,)]}, "text"]
    for v in values:
        text = json.dumps(encode(v), allow_nan=False)
        back = decode(json.loads(text))
        assert type(back) is type(v), v
        if isinstance(v, np.ndarray):
            assert back.dtype == v.dtype and np.array_equal(back, v)
        else:
            assert back == v and repr(back) == repr(v)
    nan = decode(json.loads(json.dumps(encode(math.nan))))
    assert isinstance(nan, float) and math.isnan(nan)
    with pytest.raises(WorkbenchError, match="cannot store a value of type object"):
        encode(object())


def test_report_lock_is_released_and_removed(tmp_path):
    from workbench.app.report.dirlock import lock_path, locked

    out = tmp_path / "reports"
    with locked(out) as path:
        assert path == lock_path(out) == tmp_path / ".reports.lock" and path.exists()
    assert not path.exists()
    with locked(out):                        # taken again at once: nothing was left held
        pass
