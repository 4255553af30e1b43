"""Tests of the ``workbench`` command line (workbench.app.cli.main), on fake studies."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.base.errors import SolverError, WorkbenchError

FAKE = "tests.fake_studies"


@pytest.fixture(autouse=True)
def fake_studies(monkeypatch):
    monkeypatch.setenv("WORKBENCH_STUDIES_PACKAGE", FAKE)
    monkeypatch.delenv("WORKBENCH_FAKE_BOOM", raising=False)
    monkeypatch.delenv("WORKBENCH_TRACEBACK", raising=False)


@pytest.fixture(autouse=True)
def fast_claims(monkeypatch):
    """``workbench report`` checks the thesis claims; one random system each keeps it quick."""
    from studies.claims import framework as claims

    monkeypatch.setattr(claims, "REPORT_RANDOM", 1)


#: claim results of this module's report runs, by (claim id, n_random, seed)
_CLAIM_MEMO: dict[tuple[str, int, int], object] = {}


@pytest.fixture
def memo_claims(monkeypatch):
    """Each claim is run once for all the report tests that use this fixture.

    These tests are about the report command's plumbing (files, --only, --quiet, a
    raising claim), not about the claims; a claim's result depends only on (id,
    n_random, seed) (same-seed tests in test_claims.py and test_claims_ch6 / _ch8.py), so
    a claim already run here is reused (a deep copy) and only the others are run, through
    the real ``run_claims`` with the executor the command asked for.
    ``test_report_process_executor`` runs two of them afresh in the process pool.
    """
    import copy

    from studies.claims import framework as claims

    real = claims.run_claims

    def run_claims(ids=None, n_random=claims.DEFAULT_RANDOM, seed=claims.DEFAULT_SEED,
                   **kw):
        wanted = [c.id for c in claims.select_claims(ids)]
        todo = [cid for cid in wanted if (cid, n_random, seed) not in _CLAIM_MEMO]
        if todo:
            for r in real(todo, n_random=n_random, seed=seed, **kw):
                _CLAIM_MEMO[(r.id, n_random, seed)] = r
        return [copy.deepcopy(_CLAIM_MEMO[(cid, n_random, seed)]) for cid in wanted]

    monkeypatch.setattr(claims, "run_claims", run_claims)


def _one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return lines[0]


# ----------------------------------------------------------------------------------------
# list / study
# ----------------------------------------------------------------------------------------


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == ["fake.alpha", "fake.beta", "fake.boom"]
    assert "Fake conditioning table" in out[0] and "(Table 0.1, p. 1)" in out[0]


def test_list_json(capsys):
    assert main(["list", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc[1] == {"id": "fake.beta", "title": "Fake stability claims",
                      "source": "Fig. 0.2, p. 2"}


def test_hidden_studies_package_option(capsys, monkeypatch, tmp_path):
    monkeypatch.delenv("WORKBENCH_STUDIES_PACKAGE")
    empty = tmp_path / "none"
    empty.mkdir()
    assert main(["--studies-package", str(empty), "list"]) == 0
    assert capsys.readouterr().out == ""
    assert main(["--studies-package", FAKE, "list"]) == 0
    assert "fake.alpha" in capsys.readouterr().out


@pytest.mark.parametrize("sid", ["fake.alpha", "fake.beta", "fake.boom"])
def test_study_json_is_one_document(capsys, sid):
    assert main(["study", sid, "--json"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)  # exactly one JSON document, nothing else
    assert doc["id"] == sid
    assert {"id", "title", "source", "runtime_s", "items", "figures"} <= set(doc)
    assert "noise" not in captured.out


def test_study_json_numbers(capsys):
    assert main(["study", "fake.beta", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    items = {i["id"]: i for i in doc["items"]}
    assert items["fake.beta.margin"]["computed"] == "inf"
    assert items["fake.beta.poles"]["computed"][0] == {"re": 0.5, "im": 0.1}
    assert items["fake.beta.missing"]["note"].startswith("unspecified-in-thesis: ")


def test_study_text(capsys):
    assert main(["study", "fake.alpha"]) == 0
    out = capsys.readouterr().out
    assert "fake.alpha.M2.cond" in out and "match" in out and "Table 0.1 recomputed" in out


def test_study_out_saves_files(capsys, tmp_path):
    assert main(["study", "fake.alpha", "--json", "--out", str(tmp_path)]) == 0
    json.loads(capsys.readouterr().out)
    assert (tmp_path / "figures" / "fig0_1.png").is_file()
    assert (tmp_path / "tables" / "table0_1.csv").is_file()


def test_study_unknown_id_exit_2(capsys):
    assert main(["study", "fake.nope", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    line = _one_line(captured.err)
    assert line.startswith("workbench: error: unknown study id") and "fake.alpha" in line


def test_study_failure_exit_1(capsys, monkeypatch):
    monkeypatch.setenv("WORKBENCH_FAKE_BOOM", "1")
    assert main(["study", "fake.boom", "--json"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "workbench: failed: study fake.boom raised" in captured.err


# ----------------------------------------------------------------------------------------
# report
# ----------------------------------------------------------------------------------------


def test_report_writes_everything(capsys, tmp_path, memo_claims):
    out = tmp_path / "reports"
    assert main(["report", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out.absolute())
    assert "fake.alpha: 2 match, 1 close, 1 differs, 1 new" in captured.err
    for rel in ["index.html", "REPORT.md", "results.json", "figures/fig0_1.png",
                "tables/table0_1.csv"]:
        assert (out / rel).is_file()
    doc = json.loads((out / "results.json").read_text())
    assert [s["id"] for s in doc["studies"]] == ["fake.alpha", "fake.beta", "fake.boom"]


def test_report_includes_claims(capsys, tmp_path, memo_claims):
    out = tmp_path / "reports"
    assert main(["report", "--out", str(out), "--only", "fake.beta"]) == 0
    err = capsys.readouterr().err
    assert "claims: eq5.20 holds-with-correction" in err and "lemma5.2 fails" in err
    doc = json.loads((out / "results.json").read_text())
    ids = [c["id"] for c in doc["claims"]]
    assert ids[:4] == ["eq5.20", "lemma5.1", "lemma5.2", "lemma5.2.dmc_deadbeat"]
    lemma = doc["claims"][2]
    assert lemma["verdict"] == "fails" and lemma["evidence"]["n_random"] == 1
    assert lemma["evidence"]["counterexample"]["system"] == "sec5.5.3"
    assert '<section id="claims">' in (out / "index.html").read_text()
    assert "## Claims" in (out / "REPORT.md").read_text()


def test_report_raising_claim_keeps_old_report(capsys, tmp_path, memo_claims, monkeypatch):
    from studies.claims import framework as claims

    def boom(rng, n):
        raise RuntimeError("claim exploded")

    claims.registered()  # import every claim module first: the copy holds them all
    monkeypatch.setattr(claims, "_REGISTRY", dict(claims._REGISTRY))
    claims.claim("lemma0.4", statement="s", source="p")(boom)
    out = tmp_path / "reports"
    out.mkdir()
    (out / "index.html").write_text("old")
    assert main(["report", "--out", str(out), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "workbench: failed: claim check lemma0.4 raised" in captured.err
    assert (out / "index.html").read_text() == "old"


def test_report_quiet_only(capsys, tmp_path, memo_claims):
    out = tmp_path / "reports"
    assert main(["report", "--out", str(out), "--only", "fake.beta, fake.boom", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "fake.beta:" not in captured.err
    doc = json.loads((out / "results.json").read_text())
    assert [s["id"] for s in doc["studies"]] == ["fake.beta", "fake.boom"]
    assert not (out / "figures" / "fig0_1.png").exists()


#: Claims :func:`test_report_process_executor` runs afresh in the process pool (two cheap
#: ones, one per worker); the others are reused from this module's earlier report runs.
POOL_CLAIMS = ("lemma5.1", "lemma5.2.dmc_deadbeat")


def test_report_process_executor(capsys, tmp_path, memo_claims):
    # the executor's plumbing for claims needs claims that really run in the pool, not
    # every claim a second time (the same-seed tests show a claim's result is the same in
    # any executor): forget POOL_CLAIMS' memo entries, so only they are run, with jobs=2
    for key in [k for k in _CLAIM_MEMO if k[0] in POOL_CLAIMS]:
        del _CLAIM_MEMO[key]
    out = tmp_path / "reports"
    assert main(["report", "--out", str(out), "--executor", "process", "--jobs", "2"]) == 0
    assert {k[0] for k in _CLAIM_MEMO} >= set(POOL_CLAIMS)
    doc = json.loads((out / "results.json").read_text())
    assert len(doc["studies"]) == 3
    assert "noise" not in capsys.readouterr().out


def test_report_failing_study_keeps_old_report(capsys, tmp_path, monkeypatch):
    out = tmp_path / "reports"
    out.mkdir()
    (out / "index.html").write_text("old")
    monkeypatch.setenv("WORKBENCH_FAKE_BOOM", "1")
    assert main(["report", "--out", str(out), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "fake.boom: FAILED" in captured.err
    assert "workbench: failed: study fake.boom raised" in captured.err
    assert (out / "index.html").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["reports"]


@pytest.mark.parametrize(
    "argv",
    [
        ["report", "--only", "fake.nope"],
        ["report", "--only", ","],
        ["report", "--jobs", "0"],
        ["report", "--jobs", "x"],
        ["report", "--executor", "threads"],
        ["report", "--scheduler", "tcp://127.0.0.1:1"],
        ["study"],
        ["frobnicate"],
        [],
    ],
)
def test_bad_input_exit_2(capsys, tmp_path, argv):
    if argv[:1] == ["report"]:
        argv = [*argv, "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "Traceback" not in captured.err
    assert not (tmp_path / "r").exists()


def test_report_dask_missing_exit_2(capsys, tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "dask.distributed", None)   # as if not installed
    assert main(["report", "--executor", "dask", "--out", str(tmp_path / "r")]) == 2
    assert "pip install -e '.[dask]'" in _one_line(capsys.readouterr().err)


def test_help_and_version(capsys):
    assert main(["--help"]) == 0
    assert main(["--version"]) == 0
    assert "workbench" in capsys.readouterr().out


# ----------------------------------------------------------------------------------------
# review (workbench.app.review is someone else's module: replaced by a fake here)
# ----------------------------------------------------------------------------------------

REVIEW_DOC = {
    "plant": {"Ts": 0.3, "step": np.array([0.259, 0.451])},
    "model": {"n": 8, "variant": "incremental", "r": [1.7408, -0.7408]},
    "controller": {"P": 8, "M": 1, "lam": 0.0, "K": np.array([0.0, 0.93])},
    "analyses": {
        "poles": {"exact": [0.1 + 0.2j], "naive": np.array([0.1 + 0j]), "spectral_radius": 0.1,
                  "verdict": "stable", "margin": float("inf")},
    },
    "checks": [{"id": "nominal_stability", "status": "pass", "detail": "rho = 0.1"}],
}


def _fake_review(monkeypatch, behaviour):
    import workbench.app.review

    def review_file(path: str, progress=None) -> dict:
        assert isinstance(path, str)
        print("solver chatter on stdout")
        if isinstance(behaviour, BaseException):
            raise behaviour
        return behaviour

    monkeypatch.setattr(workbench.app.review, "review_file", review_file)
    monkeypatch.setattr(workbench.app.review, "REVIEW_STAGES", 8)


@pytest.fixture
def plant_file(tmp_path) -> Path:
    path = tmp_path / "plant.toml"
    path.write_text('[plant]\nkind = "tf"\n')
    return path


def test_review_json(capsys, monkeypatch, plant_file, tmp_path):
    _fake_review(monkeypatch, REVIEW_DOC)
    out_dir = tmp_path / "out"
    assert main(["review", str(plant_file), "--json", "--out", str(out_dir)]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert doc["plant"]["step"] == [0.259, 0.451]
    assert doc["analyses"]["poles"]["exact"] == [{"re": 0.1, "im": 0.2}]
    assert doc["analyses"]["poles"]["margin"] == "inf"
    assert json.loads((out_dir / "review.json").read_text()) == doc
    assert sorted(p.name for p in out_dir.iterdir()) == ["review.html", "review.json"]


def test_review_text(capsys, monkeypatch, plant_file):
    _fake_review(monkeypatch, REVIEW_DOC)
    assert main(["review", str(plant_file), "--verbose"]) == 0
    out = capsys.readouterr().out
    assert out.index("plant:") < out.index("model:") < out.index("analyses:")
    assert "[pass] nominal_stability: rho = 0.1" in out
    assert "verdict: stable" in out and "0.1+0.2j" in out


def test_review_bad_input_exit_2(capsys, monkeypatch, plant_file):
    _fake_review(monkeypatch, WorkbenchError(f"{plant_file}: [plant] den: expected a list"))
    assert main(["review", str(plant_file), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    line = _one_line(captured.err.replace("solver chatter on stdout", "").strip())
    assert line == f"workbench: error: {plant_file}: [plant] den: expected a list"


@pytest.mark.parametrize(
    ("exc", "prefix"),
    [(SolverError("qp solver stalled", status="max_iter"), "SolverError: qp solver stalled"),
     (RuntimeError("worker died"), "RuntimeError: worker died"),
     (ZeroDivisionError("division by zero"), "ZeroDivisionError: division by zero")],
)
def test_review_failure_exit_1(capsys, monkeypatch, plant_file, exc, prefix):
    _fake_review(monkeypatch, exc)
    assert main(["review", str(plant_file), "--json"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "Traceback" not in captured.err
    assert f"workbench: failed: {prefix}" in captured.err


def test_review_missing_file_exit_2(capsys, monkeypatch, tmp_path):
    _fake_review(monkeypatch, REVIEW_DOC)
    assert main(["review", str(tmp_path / "missing.toml")]) == 2
    assert "no such file" in _one_line(capsys.readouterr().err)


# ----------------------------------------------------------------------------------------
# compare (real computation on examples/compare.toml)
# ----------------------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[1]
COMPARE_EXAMPLE = ROOT / "examples" / "compare.toml"


def test_compare_json_is_one_document(capsys):
    assert main(["compare", str(COMPARE_EXAMPLE), "--json"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)  # exactly one JSON document, nothing else on stdout
    for name in ("qp", "lp"):
        for key in ("y", "u", "du", "solve_time_s", "status"):
            assert len(doc[name][key]) == 60
        assert isinstance(doc[name]["iae"], float) and doc[name]["max_violation"] == 0.0
    assert "summary" in doc and doc["summary"]["tracking"]["better"] in ("qp", "lp", "tie")


def test_compare_out_writes_json_and_self_contained_html(capsys, tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", str(COMPARE_EXAMPLE), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "MPC-QP" in captured.out and "iae" in captured.out  # the text summary
    assert sorted(p.name for p in out.iterdir()) == ["compare.html", "compare.json"]
    doc = json.loads((out / "compare.json").read_text())
    assert set(doc) >= {"qp", "lp", "summary"}
    page = (out / "compare.html").read_text()
    assert page.count("data:image/png;base64,") == 1
    assert "http://" not in page and "https://" not in page and "<script" not in page
    assert "realizable one-sided sets" in page and "LP vertex selections" in page


@pytest.mark.parametrize(
    ("edit", "field"),
    [(("[controller]", "[controller]\nMM = 3"), "[controller].MM"),
     (("y = [-1.5, 1.5]", "y = [[-1.5, 1.5], [-1, 1]]"), "[constraints].y"),
     (('plugin = "daqp"', 'plugin = "cplex"'), "[qp].plugin"),
     (("psi = 1.0", "psi = [1, 2]"), "[lp].psi")],
)
def test_compare_bad_field_exit_2(capsys, tmp_path, edit, field):
    path = tmp_path / "bad.toml"
    text = COMPARE_EXAMPLE.read_text()
    assert edit[0] in text
    path.write_text(text.replace(*edit))
    out = tmp_path / "out"
    assert main(["compare", str(path), "--json", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    line = _one_line(captured.err)
    assert line.startswith(f"workbench: error: {path}: ") and field in line
    assert "Traceback" not in captured.err
    assert not out.exists()


def test_compare_missing_file_exit_2(capsys, tmp_path):
    assert main(["compare", str(tmp_path / "missing.toml")]) == 2
    assert "no such file" in _one_line(capsys.readouterr().err)


def test_compare_failed_solver_steps_exit_1(capsys, monkeypatch, tmp_path):
    """A step whose solver gave no usable point: the document is still printed, exit 1."""
    import workbench.app.compare as cmp

    real = cmp.compare_file

    def broken(path, progress=None):
        doc = real(path)
        doc["lp"]["status"][3] = "failed"
        return doc

    monkeypatch.setattr(cmp, "compare_file", broken)
    assert main(["compare", str(COMPARE_EXAMPLE), "--json"]) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["lp"]["status"][3] == "failed"
    assert "workbench: failed: solver returned no usable point" in captured.err
    assert "LP steps [3]" in captured.err and "Traceback" not in captured.err


def test_compare_unavailable_plugin_exit_1(capsys, monkeypatch):
    import workbench.app.compare as cmp

    def boom(*a, **k):
        raise SolverError("plugin: CasADi conic plugin 'daqp' is not available", "unavailable")

    monkeypatch.setattr(cmp, "build_problems", boom)
    assert main(["compare", str(COMPARE_EXAMPLE), "--json"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "workbench: failed: SolverError: plugin" in captured.err


# ----------------------------------------------------------------------------------------
# command-line edges: unwritable --out, a directory as PLANT.toml, a closed stdout, banners
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [
    ["report", "--only", "fake.alpha"],
    ["study", "fake.alpha"],
    ["review", str(COMPARE_EXAMPLE)],
    ["compare", str(COMPARE_EXAMPLE)],
])
def test_unwritable_out_is_bad_input_before_any_work(capsys, tmp_path, monkeypatch, command):
    """--out below a regular file: exit 2, one line naming the path, nothing was run."""
    import workbench.app.report.runner as runner

    def never(*a, **k):
        raise AssertionError("work started before --out was checked")

    monkeypatch.setattr(runner, "run_study", never)
    (tmp_path / "afile").write_text("x")
    out = tmp_path / "afile" / "reports"
    assert main([*command, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    line = _one_line(captured.err)
    assert line.startswith("workbench: error: --out: cannot write ") and str(out) in line
    assert "Traceback" not in captured.err and captured.out == ""


@pytest.mark.parametrize("command", ["review", "compare"])
def test_directory_as_plant_toml(capsys, tmp_path, command):
    assert main([command, str(tmp_path)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line == f"workbench: error: {tmp_path}: is a directory, expected a PLANT.toml file"
    assert main([command, str(tmp_path / "missing.toml")]) == 2
    assert _one_line(capsys.readouterr().err).endswith("missing.toml: no such file")


@pytest.mark.parametrize("args", [["list"], ["list", "--json"]])
def test_closed_stdout_is_not_an_error(args):
    """``workbench list | head -1``: the reader is gone before we write; no BrokenPipeError."""
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(ROOT), "WORKBENCH_STUDIES_PACKAGE": FAKE}
    r, w = os.pipe()
    os.close(r)                       # nobody will ever read stdout
    proc = subprocess.run([sys.executable, "-m", "workbench", *args], stdout=w,
                          stderr=subprocess.PIPE, env=env, cwd=ROOT, timeout=120)
    os.close(w)
    assert proc.stderr.decode() == ""
    assert proc.returncode == 141


def test_head_of_list_in_a_shell_pipeline():
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(ROOT), "WORKBENCH_STUDIES_PACKAGE": FAKE}
    cmd = f"{sys.executable} -m workbench list | head -1"
    proc = subprocess.run(["sh", "-c", cmd], capture_output=True, env=env, cwd=ROOT,
                          timeout=120)
    assert proc.stdout.decode().startswith("fake.alpha") and proc.stderr.decode() == ""


def test_qpoases_banner_never_printed(capfd):
    """qpOASES prints its licence on every construction; the workbench silences it."""
    from studies.cases import THIRD_ORDER
    from workbench.model.dualmodel import DualModel
    from workbench.problems import MPCQP, MPCSpec

    q = MPCQP(DualModel.exact(THIRD_ORDER, 8), MPCSpec(P=8, M=3, du_min=-0.5, du_max=0.5),
              plugin="qpoases")
    print("after")
    captured = capfd.readouterr()
    assert q.plugin == "qpoases"
    assert "qpOASES" not in captured.out + captured.err and captured.out == "after\n"


def test_c_stdout_silenced_keeps_what_came_before_and_after(capfd):
    import ctypes

    from workbench.base.quiet import c_stdout_silenced

    libc = ctypes.CDLL(None)
    print("before")
    with c_stdout_silenced():
        libc.printf(b"from C\n")
        print("from Python")
    libc.printf(b"C after\n")
    libc.fflush(None)
    print("after")
    assert capfd.readouterr().out == "before\nC after\nafter\n"


def test_only_refuses_a_report_it_cannot_merge_into(capsys, tmp_path, monkeypatch):
    """A report without records.json (an older workbench's): exit 2 before any work."""
    import workbench.app.report.runner as runner

    def never(*a, **k):
        raise AssertionError("studies ran although the report cannot be merged into")

    monkeypatch.setattr(runner, "run_study", never)
    out = tmp_path / "reports"
    out.mkdir()
    (out / "results.json").write_text('{"studies": []}')
    assert main(["report", "--only", "fake.alpha", "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f"workbench: error: --out: {out} holds a report without records.json")
    assert (out / "results.json").read_text() == '{"studies": []}'


def test_compare_with_qpoases_keeps_its_banner_off_stderr(capfd, tmp_path):
    doc = COMPARE_EXAMPLE.read_text().replace('plugin = "daqp"', 'plugin = "qpoases"')
    assert 'plugin = "qpoases"' in doc
    (tmp_path / "qp.toml").write_text(doc)
    assert main(["compare", str(tmp_path / "qp.toml"), "--json"]) == 0
    captured = capfd.readouterr()
    assert json.loads(captured.out)["qp"]["plugin"] == "qpoases"
    assert "qpOASES" not in captured.err and "Lesser General Public" not in captured.err
