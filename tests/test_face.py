"""The flat API: ``import workbench as wb`` (workbench/__init__.py)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import subprocess
import sys

import workbench as wb


def test_every_public_name_resolves_to_its_one_definition():
    for name in wb.__all__:
        value = getattr(wb, name)
        module = wb._API.get(name)
        if module is not None:
            assert getattr(importlib.import_module(module), name) is value, name


def test_no_public_name_shadows_a_subpackage():
    packages = {m.name for m in pkgutil.iter_modules(wb.__path__)}
    assert packages >= {"base", "model", "design", "analysis", "app"}
    assert not packages & set(wb.__all__)


def test_no_submodule_is_shadowed_by_a_function():
    """``import workbench.design.mpc as m`` gives the module: no package re-exports a function
    under the name of one of its own modules (issue 15: ``design.unconstrained`` was both)."""
    shadowed = []
    for info in pkgutil.walk_packages(wb.__path__, "workbench."):
        if info.name.endswith("__main__"):
            continue
        parent, _, leaf = info.name.rpartition(".")
        module = importlib.import_module(info.name)
        if getattr(importlib.import_module(parent), leaf, module) is not module:
            shadowed.append(info.name)
    assert not shadowed, shadowed


def test_unknown_name_is_an_attribute_error():
    try:
        wb.no_such_thing  # noqa: B018
    except AttributeError as exc:
        assert "no_such_thing" in str(exc)
    else:
        raise AssertionError("wb.no_such_thing resolved")


def test_import_is_lazy():
    """``import workbench`` loads none of the heavy libraries (they load on first use)."""
    code = ("import sys, workbench; print(sorted(m for m in ('casadi', 'cvxpy', 'scipy', "
            "'control', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]", out


def test_the_module_docstring_example_runs():
    result = doctest.testmod(wb, raise_on_error=False, verbose=False)
    assert result.attempted >= 4 and result.failed == 0, result


def test_the_curated_face_is_a_subset_of_what_resolves():
    eager = {"WorkbenchError", "SolverError", "__version__"}
    assert len(wb.__all__) == len(set(wb.__all__))
    assert set(wb.__all__) <= set(wb._API) | eager, sorted(set(wb.__all__) - set(wb._API) - eager)
    for name, module in wb._API.items():           # the names beyond the face resolve too
        assert getattr(importlib.import_module(module), name) is getattr(wb, name), name
    assert {"review", "compare", "load_spec", "Spec", "DualModel", "tf"} <= set(wb.__all__)
