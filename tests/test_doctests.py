"""Every public name of ``import workbench as wb`` has a numpydoc ``Examples`` section that
runs as a doctest (issue 15 item 4).

The examples are found with :mod:`doctest` on the defining object itself (its docstring,
not its members': a class's methods document themselves), run in the globals of the
defining module, with ``ELLIPSIS`` and ``NORMALIZE_WHITESPACE``.  ``MISSING`` lists the
names still without an Examples section: it may only shrink (a name that has gained one
fails :func:`test_missing_is_not_stale` until it is deleted here), and it is empty when
issue 15 is done.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import re

import pytest

import workbench as wb

#: Public names still without an Examples section (may only shrink).
MISSING: frozenset[str] = frozenset()

#: Names that are not objects with a docstring of their own, and why.
NO_DOCSTRING = {"__version__": "a version string"}

EXAMPLES = re.compile(r"^[ \t]*Examples[ \t]*\n[ \t]*-{8,}[ \t]*$", re.MULTILINE)
"""A numpydoc ``Examples`` section header (the title underlined by dashes)."""

FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE

NAMES = [n for n in wb.__all__ if n not in NO_DOCSTRING]


def _has_examples(obj: object) -> bool:
    return bool(EXAMPLES.search(inspect.getdoc(obj) or ""))


def _home(name: str, obj: object):
    """The module that defines ``obj`` (``wb._API`` or the object's own ``__module__``)."""
    return importlib.import_module(wb._API.get(name) or obj.__module__)


def test_missing_lists_only_public_names():
    assert not MISSING - set(NAMES), sorted(MISSING - set(NAMES))


def test_missing_is_not_stale():
    stale = sorted(n for n in MISSING if _has_examples(getattr(wb, n)))
    assert not stale, f"these names have an Examples section now: delete them from MISSING: {stale}"


@pytest.mark.parametrize("name", NAMES)
def test_public_name_has_examples(name):
    if name in MISSING:
        pytest.skip("listed in MISSING (no Examples section yet)")
    assert _has_examples(getattr(wb, name)), (
        f"wb.{name}: its docstring has no numpydoc Examples section")


@pytest.mark.parametrize("name", sorted(set(NAMES) - MISSING))
def test_examples_run(name):
    obj = getattr(wb, name)
    home = _home(name, obj)
    tests = doctest.DocTestFinder(recurse=False, exclude_empty=True).find(
        obj, f"wb.{name}", module=home, globs=dict(vars(home)))
    examples = [t for t in tests if t.examples]
    assert examples, f"wb.{name}: the Examples section holds no >>> example"
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for t in examples:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"wb.{name}: {result.failed} of {result.attempted} examples failed"


def test_a_planted_failure_is_caught():
    """The harness fails on an example whose output is wrong (not a test that cannot fail)."""
    def planted():
        """Examples
        --------
        >>> 1 + 1
        3
        """
    assert _has_examples(planted)
    (t,) = doctest.DocTestFinder(recurse=False).find(planted, "planted", globs={})
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    runner.run(t, out=lambda s: None)
    assert runner.summarize(verbose=False).failed == 1


def _library_modules() -> list[str]:
    """Every module of ``workbench`` (the CLI entry ``__main__`` aside)."""
    return sorted(m.name for m in pkgutil.walk_packages(wb.__path__, "workbench.")
                  if not m.name.endswith("__main__"))


@pytest.mark.parametrize("module", _library_modules())
def test_module_examples_run(module):
    """Examples on names outside ``__all__`` (helpers such as ``base.checks.integer``) run too."""
    result = doctest.testmod(importlib.import_module(module), optionflags=FLAGS,
                             raise_on_error=False, report=False)
    assert result.failed == 0, f"{module}: {result.failed} of {result.attempted} examples failed"
