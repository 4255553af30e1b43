"""The formats (issue 14, items 1, 2, 4, 8): the PLANT.toml reference docs/PLANT.md
against the parser's declared keys, the JSON Schemas of review.json / compare.json /
results.json against real outputs, ``[controller].horizon_from`` against a textbook
DMC loop, one validation path for review, compare and the API, stdin, and every
example (examples/*.toml, examples/*.py) run in the suite."""

from __future__ import annotations

import contextlib
import copy
import io
import json
import re
import runpy
import sys
import tomllib
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from tests.documents import BASE
from tests.test_schema_validation import CASES
from workbench.app.build import build_controller, build_model
from workbench.app.cli import main
from workbench.app.spec import KEY_SETS, OBSERVERS, TABLES, load_spec, parse
from workbench.base.errors import WorkbenchError
from workbench.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "docs" / "PLANT.md"
SCHEMAS = ROOT / "docs" / "schemas"
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))
SCRIPTS = sorted((ROOT / "examples").glob("*.py"))


# --------------------------------------------------------------------------- the reference
def reference_key_sets(text: str) -> dict[str, list[str]]:
    """``<!-- keys: NAME -->`` followed by a Markdown table: NAME -> the first column's
    backquoted keys (header and separator rows skipped)."""
    out: dict[str, list[str]] = {}
    lines = text.splitlines()
    for i, line in enumerate(lines):
        m = re.fullmatch(r"<!-- keys: ([\w.]+) -->", line.strip())
        if not m:
            continue
        assert m.group(1) not in out, f"key table {m.group(1)} listed twice"
        rows = []
        for row in lines[i + 1:]:
            if not row.startswith("|"):
                break
            rows.append(row)
        assert len(rows) >= 3, f"key table {m.group(1)}: expected a header, a separator, rows"
        keys = []
        for row in rows[2:]:
            cell = row.split("|")[1].strip()
            km = re.fullmatch(r"`([^`]+)`", cell)
            assert km, f"key table {m.group(1)}: first cell {cell!r} is not a `key`"
            keys.append(km.group(1))
        out[m.group(1)] = keys
    return out


REF_KEYS = reference_key_sets(REFERENCE.read_text(encoding="utf-8"))


def test_reference_lists_exactly_the_keys_the_parser_accepts():
    """Fails when the parser accepts a key the reference does not list, or the reverse."""
    assert set(REF_KEYS) == set(KEY_SETS), (set(REF_KEYS) ^ set(KEY_SETS))
    for name, keys in KEY_SETS.items():
        assert len(REF_KEYS[name]) == len(set(REF_KEYS[name])), f"{name}: a key listed twice"
        assert set(REF_KEYS[name]) == set(keys), (name, set(REF_KEYS[name]) ^ set(keys))


def test_key_sets_cover_every_table_and_observer_kind():
    assert KEY_SETS["tables"] == TABLES
    assert {n.split(".")[0] for n in KEY_SETS if n != "tables"} == set(TABLES)
    every = {k for keys in OBSERVERS.values() for k in keys} | {"kind", "beta"}
    assert set(KEY_SETS["observer"]) == every


def test_the_key_test_catches_a_drift(monkeypatch):
    """The key test is not vacuous: a key the parser accepts but the reference omits is
    found (and the parser really reads its key sets from KEY_SETS)."""
    doc = tomllib.loads(BASE)
    doc["controller"]["lambda"] = 0.1
    with pytest.raises(WorkbenchError, match=r"\[controller\]\.lambda: unknown key"):
        parse(doc)
    monkeypatch.setitem(KEY_SETS, "controller", (*KEY_SETS["controller"], "lambda"))
    parse(doc)   # accepted now: the parser's key check is KEY_SETS
    assert set(REF_KEYS["controller"]) != set(KEY_SETS["controller"])


def reference_examples() -> list[str]:
    return re.findall(r"```toml\n(.*?)```", REFERENCE.read_text(encoding="utf-8"), re.S)


@pytest.mark.parametrize("text", reference_examples())
def test_reference_examples_parse(text):
    spec = parse(tomllib.loads(text), "PLANT.md")
    assert spec.horizon["note"].startswith("P = ")


def test_reference_is_reachable():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "docs/PLANT.md" in readme
    for name in ("review", "compare", "results"):
        assert f"docs/schemas/{name}.schema.json" in readme
    for command in ("review", "compare"):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert main([command, "--help"]) == 0
        text = " ".join(out.getvalue().split())
        assert "docs/PLANT.md" in text and f"docs/schemas/{command}.schema.json" in text


# --------------------------------------------------------------------------- P and the dead time
FOPDT = """\
[plant]
kind = "dtf"
num = [0, 0.3]
den = [1, -0.7]
delay = 8

[model]
n = 10

[controller]
P = {P}
M = 3
lam = 0.1
{extra}
"""
A, B, D = 0.7, 0.3, 8
"""The plant of FOPDT: y(k+1) = A y(k) + B u(k - D), so S_j = 0 for j <= D."""


def textbook_dmc(P: int, M: int, lam: float, steps: int, r: float, w: list[float],
                 N: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Textbook DMC (Cutler & Ramaker; P counted from k+1) on the plant above.

    Step coefficients ``S_j`` (``S_j = S_N`` beyond the model horizon ``N``); dynamic
    matrix ``G[i, l] = S_(i-l+1)``, i = 1..P, l = 1..M; free response
    ``f(k+i) = y(k) + sum_j (S_(i+j) - S_j) du(k-j)``; ``du(k)`` the first entry of
    ``(G'G + lam I)^-1 G' (r - f)``.  The measured output carries the disturbance ``w``.
    """
    S = np.array([0.0 if j <= D else B * (1 - A ** (j - D)) / (1 - A)
                  for j in range(N + P + 2)])

    def s(j: int) -> float:
        return S[min(j, N)]

    G = np.array([[s(i - l + 1) if i >= l else 0.0 for l in range(1, M + 1)]
                  for i in range(1, P + 1)])
    K = np.linalg.solve(G.T @ G + lam * np.eye(M), G.T)[0]
    past = np.zeros(N + 1)          # past[j] = du(k - j)
    x, u, ubuf = 0.0, 0.0, [0.0] * (D + 1)
    ys, us = [], []
    for k in range(steps):
        y = x + w[k]
        f = np.array([y + sum((s(i + j) - s(j)) * past[j] for j in range(1, N + 1))
                      for i in range(1, P + 1)])
        du = float(K @ (r - f))
        u += du
        ys.append(y)
        us.append(u)
        past[2:] = past[1:-1]
        past[1] = du
        ubuf.append(u)
        x = A * x + B * ubuf[-1 - D]
    return np.array(ys), np.array(us)


def _loop(text: str, steps: int, w: list[float]):
    spec = parse(tomllib.loads(text), "fopdt.toml")
    model = build_model(spec)
    ctrl = build_controller(spec, model)
    res = simulate(ctrl, spec.plant, steps, setpoint=1.0, disturbance=w)
    return spec, model, ctrl, res


def test_horizon_from_k1_is_textbook_dmc():
    """P = 20 counted from k+1 (horizon_from = "k+1") is the textbook DMC loop with P = 20,
    setpoint step and an unmeasured output step; the default convention is not."""
    steps, w = 50, [0.0] * 25 + [0.5] * 25
    yt, ut = textbook_dmc(20, 3, 0.1, steps, 1.0, w)
    spec, model, ctrl, res = _loop(FOPDT.format(P=20, extra='horizon_from = "k+1"'), steps, w)
    assert model.d == (D,) and spec.P == 20 - D
    scale = max(1.0, float(np.max(np.abs(ut))))
    np.testing.assert_allclose(res.y[:, 0], yt, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(res.u[:, 0], ut, rtol=0, atol=1e-10 * scale)
    # the default counts after the dead time: P = 20 there is textbook P = 28
    *_, res_dt = _loop(FOPDT.format(P=20, extra=""), steps, w)
    assert np.max(np.abs(res_dt.u[:, 0] - ut)) > 1e-3
    y28, u28 = textbook_dmc(28, 3, 0.1, steps, 1.0, w)
    np.testing.assert_allclose(res_dt.u[:, 0], u28, rtol=0, atol=1e-10 * scale)


def test_horizon_echo():
    spec = parse(tomllib.loads(FOPDT.format(P=25, extra="")), "f.toml")
    h = spec.horizon
    assert (h["from"], h["dead_time"], h["first"], h["last"]) == ("dead_time", 8, 9, 33)
    assert "predicts y(k+9) .. y(k+33): the dead time of 8 samples is skipped" in h["note"]
    spec = parse(tomllib.loads(FOPDT.format(P=25, extra='horizon_from = "k+1"')), "f.toml")
    h = spec.horizon
    assert (h["first"], h["last"], h["P_design"], spec.P) == (1, 25, 17, 17)
    assert "y(k+1) .. y(k+25)" in h["note"] and "P = 17" in h["note"]
    spec = parse(tomllib.loads(BASE), "b.toml")
    assert "predicts y(k+1) .. y(k+8) (no dead time)" in spec.horizon["note"]


def test_horizon_from_k1_drops_the_dead_time_entries():
    """Per-prediction weights and per-step output bounds are counted from k+1 too."""
    gy = [9.0] * D + [1.0 + 0.1 * j for j in range(12)]
    ybounds = [[-9, 9]] * D + [[-2 - j, 2 + j] for j in range(12)]
    extra = (f'horizon_from = "k+1"\ngamma_y = {json.dumps(gy)}\n\n[constraints]\n'
             f"y = {json.dumps(ybounds)}\n")
    spec = parse(tomllib.loads(FOPDT.format(P=20, extra=extra)), "f.toml")
    assert spec.P == 12 and spec.gamma_y == gy[D:]
    assert spec.constraints["y"]["lo"] == [b[0] for b in ybounds[D:]]
    ref = parse(tomllib.loads(FOPDT.format(P=12, extra=f"gamma_y = {json.dumps(gy[D:])}")))
    k1 = build_controller(spec, build_model(spec))
    dt = build_controller(ref, build_model(ref))
    np.testing.assert_allclose(k1.K, dt.K, rtol=1e-12, atol=0)


@pytest.mark.parametrize("P, M, field, fragment", [
    (8, 1, "[controller].P", "expected P > 8"),
    (10, 3, "[controller].M", "expected M <= 2"),
])
def test_horizon_from_k1_needs_predictions_after_the_dead_time(P, M, field, fragment):
    text = FOPDT.format(P=P, extra='horizon_from = "k+1"').replace("M = 3", f"M = {M}")
    with pytest.raises(WorkbenchError) as info:
        parse(tomllib.loads(text), "f.toml")
    assert str(info.value).startswith(f"f.toml: {field}: ") and fragment in str(info.value)


def test_horizon_from_is_validated():
    with pytest.raises(WorkbenchError, match=r"\[controller\]\.horizon_from: expected one of"):
        parse(tomllib.loads(FOPDT.format(P=20, extra='horizon_from = "k"')), "f.toml")


# --------------------------------------------------------------------------- CLI helpers
def run_cli(args: list[str], stdin: str | None = None) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    saved = sys.stdin
    if stdin is not None:
        sys.stdin = io.TextIOWrapper(io.BytesIO(stdin.encode("utf-8")), encoding="utf-8")
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(args)
    finally:
        sys.stdin = saved
    return code, out.getvalue(), err.getvalue()


def _error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("workbench: error:")]
    return lines[-1] if lines else ""


# --------------------------------------------------------------------------- one validation path
DEADBEAT_NONE = """\
[plant]
kind = "dtf"
num = [0, 0.3]
den = [1, -0.7]
delay = 3

[model]
n = 8
delay = "none"

[controller]
P = 8
M = 1
lam = 0.1

[observer]
kind = "deadbeat"

[constraints]
y = [-2.0, 2.0]
"""
"""The issue's file: deadbeat observer, ``delay = "none"``, output bounds (review used to
exit 2 naming a ``psi`` from the softening analysis; compare accepted it)."""

MALFORMED = [(c[0], c[1]) for c in CASES]


@pytest.mark.parametrize("name, text", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_review_compare_and_api_reject_alike(tmp_path, monkeypatch, name, text):
    """Every malformed variant of the suite: the same exit code 2 and the same one-line
    message from review, compare and the Python API (load_spec)."""
    monkeypatch.delenv("WORKBENCH_TRACEBACK", raising=False)
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(WorkbenchError) as info:
        load_spec(path)
    expected = f"workbench: error: {' '.join(str(info.value).split())}"
    for command in ("review", "compare"):
        code, _, err = run_cli([command, str(path)])
        assert code == 2, (command, err)
        assert _error_line(err) == expected, (command, err)


SMALL = {"woodberry.toml": [("n = 30 ", "n = 12 "), ("P = 20 ", "P = 10 "),
                            ("steps = 80", "steps = 30")]}
"""Small settings for the review of the examples whose full review costs more than a few
seconds of CPU (the MIMO exact margins of Wood & Berry: about 14 s); compare runs them as
they are."""


def _small(path: Path, tmp: Path) -> Path:
    text = path.read_text(encoding="utf-8")
    for old, new in SMALL.get(path.name, []):
        assert old in text, (path.name, old)
        text = text.replace(old, new, 1)
    if path.name not in SMALL:
        return path
    small = tmp / f"small_{path.name}"
    small.write_text(text, encoding="utf-8")
    return small


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """review --json and compare --json of every example and of the issue's file (once;
    the review of SMALL examples with their small settings)."""
    tmp = tmp_path_factory.mktemp("runs")
    docs = {p.name: p for p in EXAMPLES}
    extra = tmp / "deadbeat_none.toml"
    extra.write_text(DEADBEAT_NONE, encoding="utf-8")
    docs[extra.name] = extra
    out = {}
    for name, path in docs.items():
        out[name] = {"review": run_cli(["review", str(_small(path, tmp)), "--json"]),
                     "compare": run_cli(["compare", str(path), "--json"])}
    return out


def test_every_example_reviews_and_compares(runs):
    assert {p.name for p in EXAMPLES} <= set(runs)
    for name, r in runs.items():
        for command, (code, out, err) in r.items():
            assert code == 0, (name, command, err)
            json.loads(out)


def test_examples_with_bounds_decide_constrained_stability(runs):
    """Issue 16 item 5: the review of every example with [constraints] decides
    ``constrained_stability`` on the critical-region graph (explored to the end within its
    work budget, not skipped)."""
    bounded = [p.name for p in EXAMPLES
               if "constraints" in tomllib.loads(p.read_text(encoding="utf-8"))]
    assert {"woodberry.toml", "quadtank.toml"} <= set(bounded)
    for name in bounded:
        doc = json.loads(runs[name]["review"][1])
        check = next(c for c in doc["checks"] if c["id"] == "constrained_stability")
        assert check["status"] in ("pass", "warn", "fail"), (name, check["detail"])
        graph = doc["analyses"]["constrained"]["graph"]
        assert graph["status"] == "done" and graph["tested"] <= graph["lp_budget"], name


def test_review_and_compare_accept_alike(runs):
    """Documents one command accepts the other accepts too (the issue's file included)."""
    for name, r in runs.items():
        assert r["review"][0] == r["compare"][0], (name, r["review"][2], r["compare"][2])
    doc = json.loads(runs["deadbeat_none.toml"]["review"][1])
    soft = [c for c in doc["checks"] if c["id"] == "softening_sufficient"]
    assert soft and soft[0]["status"] == "skipped" and "y(k+1)" in soft[0]["detail"]


# --------------------------------------------------------------------------- JSON Schemas
def _validator(name: str) -> jsonschema.Draft202012Validator:
    schema = json.loads((SCHEMAS / f"{name}.schema.json").read_text(encoding="utf-8"))
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _errors(v: jsonschema.Draft202012Validator, doc) -> list[str]:
    return [f"{list(e.absolute_path)}: {e.message[:200]}" for e in v.iter_errors(doc)]


@pytest.mark.parametrize("command", ["review", "compare"])
def test_outputs_validate_against_their_schema(runs, command):
    v = _validator(command)
    for name, r in runs.items():
        doc = json.loads(r[command][1])
        assert not _errors(v, doc), (name, _errors(v, doc)[:5])


def test_committed_results_json_validates():
    v = _validator("results")
    doc = json.loads((ROOT / "reports" / "results.json").read_text(encoding="utf-8"))
    assert not _errors(v, doc), _errors(v, doc)[:5]


def test_results_schema_enums_are_the_report_vocabulary():
    """The results schema's enums are exactly the vocabulary of :mod:`workbench.app.report.records`
    (a verdict, status or role added there and not here fails)."""
    from workbench.app.report import records

    schema = json.loads((SCHEMAS / "results.schema.json").read_text(encoding="utf-8"))
    item = schema["properties"]["studies"]["items"]["properties"]["items"]["items"]
    assert item["properties"]["status"]["enum"] == list(records.STATUSES)
    assert item["properties"]["role"]["enum"] == list(records.ROLES)
    claim = schema["properties"]["claims"]["items"]["properties"]
    assert claim["verdict"]["enum"] == list(records.VERDICTS)


def test_schemas_reject_what_is_wrong(runs):
    """The schemas are not ``{}``: a wrong status, a missing key, a wrong type fail."""
    review = json.loads(runs["PLANT.toml"]["review"][1])
    compare = json.loads(runs["compare.toml"]["compare"][1])
    results = json.loads((ROOT / "reports" / "results.json").read_text(encoding="utf-8"))
    bad = []
    d = copy.deepcopy(review)
    d["checks"][0]["status"] = "ok"
    bad.append(("review", d))
    d = copy.deepcopy(review)
    del d["controller"]["horizon"]
    bad.append(("review", d))
    d = copy.deepcopy(review)
    d["verdict"]["status"] = "skipped"
    bad.append(("review", d))
    d = copy.deepcopy(compare)
    d["qp"]["status"][0] = "done"
    bad.append(("compare", d))
    d = copy.deepcopy(compare)
    d["summary"]["tracking"]["better"] = "both"
    bad.append(("compare", d))
    d = copy.deepcopy(results)
    d["studies"][0]["items"][0]["status"] = "matches"
    bad.append(("results", d))
    d = copy.deepcopy(results)
    d["claims"][0]["verdict"] = "true"
    bad.append(("results", d))
    d = copy.deepcopy(results)
    del d["studies"][0]["items"][0]["computed"]
    bad.append(("results", d))
    for name, doc in bad:
        assert _errors(_validator(name), doc), name


def test_review_json_echoes_the_horizon(runs):
    doc = json.loads(runs["woodberry.toml"]["review"][1])   # P = 10 (SMALL)
    h = doc["controller"]["horizon"]
    assert h["dead_time"] == [0, 1] and h["first"] == [1, 2] and h["last"] == [10, 11]
    assert doc["model"]["d"] == h["dead_time"]
    assert "y1(k+2) .. y1(k+11): the dead time of 1 sample is skipped" in h["note"]
    h = json.loads(runs["woodberry.toml"]["compare"][1])["settings"]["horizon"]   # P = 20
    assert h["first"] == [1, 2] and h["last"] == [20, 21]


# --------------------------------------------------------------------------- stdin
def _untimed(doc):
    """``doc`` without its wall-clock fields (every key naming a time)."""
    if isinstance(doc, dict):
        return {k: _untimed(v) for k, v in doc.items() if "time" not in k}
    if isinstance(doc, list):
        return [_untimed(v) for v in doc]
    return doc


@pytest.mark.parametrize("command", ["review", "compare"])
def test_stdin_gives_what_the_file_gives(tmp_path, command):
    text = BASE
    path = tmp_path / "base.toml"
    path.write_text(text, encoding="utf-8")
    code, out, err = run_cli([command, "-", "--json"], stdin=text)
    assert code == 0, err
    code, ref, err = run_cli([command, str(path), "--json"])
    assert code == 0, err
    got, want = _untimed(json.loads(out)), _untimed(json.loads(ref))
    if command == "compare":
        assert (got.pop("source"), want.pop("source")) == ("<stdin>", str(path))
    assert got == want


@pytest.mark.parametrize("command", ["review", "compare"])
def test_stdin_errors_name_stdin(command):
    code, _, err = run_cli([command, "-"], stdin=BASE.replace("P = 8\n", ""))
    assert code == 2
    assert _error_line(err) == "workbench: error: <stdin>: [controller].P: missing required key"
    code, _, err = run_cli([command, "-"], stdin="[plant\n")
    assert code == 2 and _error_line(err).startswith("workbench: error: <stdin>: TOML syntax")


# --------------------------------------------------------------------------- examples/*.py
@pytest.mark.parametrize("script", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_example_scripts_run(script, capsys, monkeypatch, tmp_path):
    """Every examples/*.py runs (on a small document when it takes a PLANT.toml)."""
    small = tmp_path / "small.toml"
    small.write_text(BASE, encoding="utf-8")
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(sys, "argv", [str(script), str(small)])
    with pytest.raises(SystemExit) as info:
        runpy.run_path(str(script), run_name="__main__")
    assert info.value.code == 0
    assert capsys.readouterr().out.strip()


def test_there_are_example_scripts():
    assert SCRIPTS


def test_horizon_from_k1_mimo_drops_each_outputs_own_dead_time():
    """Wood & Berry: d = [0, 1]; per-prediction weights and per-step bounds lose the
    dead-time entries of each output (none of y0, the first of y1)."""
    gy = [float(j) for j in range(40)]
    text = (ROOT / "examples" / "woodberry.toml").read_text(encoding="utf-8")
    text = text.replace("lam = 0.1", f'lam = 0.1\nhorizon_from = "k+1"\ngamma_y = {gy}', 1)
    data = tomllib.loads(text)
    data.setdefault("constraints", {})["y"] = [[-j - 1, j + 1] for j in range(20)]
    spec = parse(data, "wb.toml")
    assert spec.P == [20, 19] and spec.horizon["dead_time"] == [0, 1]
    assert spec.gamma_y == gy[:20] + gy[21:]
    y = spec.constraints["y"]
    assert y["form"] == "per_step_per_channel" and len(y["lo"]) == 20
    assert y["lo"][0] == [-1.0, -2.0] and y["hi"][18] == [19.0, 20.0]
