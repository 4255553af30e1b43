"""benchmarks/diff_docs.py: the comparison of recorded documents (key order optional)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("diff_docs", ROOT / "benchmarks" / "diff_docs.py")
dd = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(dd)


def test_key_order_is_a_difference_unless_ignored():
    a = {"x": 1, "y": {"p": [1.0, 2.0], "q": None}}
    b = {"y": {"q": None, "p": [1.0, 2.0]}, "x": 1}
    out: list[str] = []
    dd.diff_json(a, b, "", out)
    assert out == [": key order differs", ".y: key order differs"]
    out = []
    dd.diff_json(a, b, "", out, ignore_key_order=True)
    assert out == []
    out = []                     # values, key sets and list order still count
    dd.diff_json(a, {"y": {"p": [2.0, 1.0]}, "x": 1.0}, "", out, ignore_key_order=True)
    assert out == [".x: 1 != 1.0", ".y.p[0]: 1.0 != 2.0", ".y.p[1]: 2.0 != 1.0",
                   ".y.q: only in before"]


def test_diff_command_option(tmp_path, capsys):
    for name, doc in (("before", {"a": 1, "b": 2}), ("after", {"b": 2, "a": 1})):
        (tmp_path / name).mkdir()
        (tmp_path / name / "review_x.json").write_text(json.dumps(doc))
    assert dd.main(["diff", str(tmp_path / "before"), str(tmp_path / "after")]) == 1
    assert "key order differs" in capsys.readouterr().out
    assert dd.main(["diff", "--ignore-key-order", str(tmp_path / "before"),
                    str(tmp_path / "after")]) == 0


def test_text_in_another_line_order_passes_only_with_the_option(tmp_path):
    for name, text in (("before", "a: 1\nb: 2\n"), ("after", "b: 2\na: 1\n")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "review_x.verbose.txt").write_text(text)
    before, after = str(tmp_path / "before"), str(tmp_path / "after")
    assert dd.main(["diff", before, after]) == 1
    assert dd.main(["diff", "--ignore-key-order", before, after]) == 0
    (tmp_path / "after" / "review_x.verbose.txt").write_text("b: 2\na: 3\n")
    assert dd.main(["diff", "--ignore-key-order", before, after]) == 1
