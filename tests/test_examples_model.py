"""The numpydoc ``Examples`` of base / model / identification / observers run as doctests,
and every public name of ``workbench`` defined in those modules has one."""

from __future__ import annotations

import doctest
import importlib

import pytest

import workbench as wb

MODULES = (
    "workbench.base.checks",
    "workbench.base.signals",
    "workbench.base.spectra",
    "workbench.model.plants",
    "workbench.model.dualmodel",
    "workbench.model.poles",
    "workbench.estimation.observers",
    "workbench.identification.arx",
    "workbench.identification.dmekf",
    "workbench.identification.lrpi",
    "workbench.identification.order",
    "workbench.identification.prbs",
    "workbench.identification.tail",
)


@pytest.mark.parametrize("module", MODULES)
def test_examples_run(module):
    result = doctest.testmod(importlib.import_module(module), raise_on_error=False,
                             optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, result


def test_every_public_name_of_these_modules_has_an_example():
    missing = [name for name, module in wb._API.items() if module in MODULES
               and "Examples\n" not in (getattr(wb, name).__doc__ or "")]
    assert not missing, missing
