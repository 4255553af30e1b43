"""The thesis studies: one module per thesis table / figure.

A study module defines four names::

    ID = "ch4.table4_1"                       # lower-case id (see DESIGN.md)
    TITLE = "Dynamic matrix conditioning using reduced control horizon"
    SOURCE = "Table 4.1, p. 58"               # where the thesis prints it
    def run(study): ...                       # records into a workbench.app.report.Study

Every module of this package (subpackages included) that defines ``ID`` is a study;
modules without ``ID`` and modules whose name starts with ``_`` (shared helpers) are
ignored.  :func:`discover` and :func:`get` are the registry
(:mod:`workbench.app.report.registry`); ``WORKBENCH_STUDIES_PACKAGE`` points it at
another package (tests use ``tests.fake_studies``).
"""

from __future__ import annotations

from workbench.app.report.registry import (
    DEFAULT_PACKAGE,
    ENV_PACKAGE,
    discover,
    get,
    resolve_package,
)

__all__ = ["discover", "get", "resolve_package", "DEFAULT_PACKAGE", "ENV_PACKAGE"]
