"""The README's Python examples run: every fenced ```` ```python ```` block marked by a
``<!-- doctest -->`` line right above it is a doctest (ELLIPSIS, NORMALIZE_WHITESPACE),
run in fresh globals of its own (each block imports what it uses)."""

from __future__ import annotations

import doctest
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"

MARK = "<!-- doctest -->"
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
_FENCE = re.compile(r"^```python\s*$")


def marked_blocks(text: str) -> list[tuple[int, str]]:
    """``(line number of the first code line, code)`` of every marked python block.

    Raises ``ValueError`` for a mark not followed by a python fence, or an unclosed block
    (a mark that runs nothing would be a test that cannot fail).
    """
    lines = text.splitlines()
    out = []
    for i, line in enumerate(lines):
        if line.strip() != MARK:
            continue
        if i + 1 >= len(lines) or not _FENCE.match(lines[i + 1]):
            raise ValueError(f"README line {i + 1}: {MARK} is not followed by a ```python fence")
        end = next((j for j in range(i + 2, len(lines)) if lines[j].startswith("```")), None)
        if end is None:
            raise ValueError(f"README line {i + 2}: the ```python block is not closed")
        code = "\n".join(lines[i + 2:end]) + "\n"
        if ">>>" not in code:
            raise ValueError(f"README line {i + 2}: a {MARK} block without >>> examples")
        out.append((i + 3, code))
    return out


def run_block(code: str, name: str, lineno: int) -> doctest.TestResults:
    test = doctest.DocTestParser().get_doctest(code, {}, name, str(README), lineno)
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    runner.run(test)
    return runner.summarize(verbose=False)


BLOCKS = marked_blocks(README.read_text(encoding="utf-8"))


def test_the_readme_has_its_architecture_example():
    assert BLOCKS, f"README.md: no {MARK} python block"
    arch = README.read_text(encoding="utf-8").split("## Architecture", 1)[1].split("\n## ", 1)[0]
    assert MARK in arch, "the Architecture section has no doctested example"


@pytest.mark.parametrize("lineno, code", BLOCKS, ids=[f"line{n}" for n, _ in BLOCKS])
def test_readme_block_runs(lineno, code):
    result = run_block(code, f"README.md:{lineno}", lineno)
    assert result.attempted > 0 and result.failed == 0, result


def test_a_wrong_block_fails_and_a_bad_mark_is_refused():
    (n, code), = marked_blocks(f"text\n{MARK}\n```python\n>>> 1 + 1\n3\n```\n")
    assert run_block(code, "planted", n).failed == 1
    with pytest.raises(ValueError, match="not followed by a ```python fence"):
        marked_blocks(f"{MARK}\n\n```python\n>>> 1\n1\n```\n")
    with pytest.raises(ValueError, match="not closed"):
        marked_blocks(f"{MARK}\n```python\n>>> 1\n1\n")
    with pytest.raises(ValueError, match="without >>> examples"):
        marked_blocks(f"{MARK}\n```python\nx = 1\n```\n")
