"""Registry of the thesis studies: one module per table / figure, discovered automatically.

A study module defines four names::

    ID = "ch4.table4_1"                       # lower-case id (see DESIGN.md)
    TITLE = "Dynamic matrix conditioning using reduced control horizon"
    SOURCE = "Table 4.1, p. 58"               # where the thesis prints it
    def run(study): ...                       # records into a workbench.app.report.Study

Any module of the package (subpackages included) that defines ``ID`` is a study;
modules without ``ID`` (shared helpers) and modules whose name starts with ``_`` are
ignored.  A module that defines ``ID``
but not all of ``TITLE``, ``SOURCE`` and ``run`` is an error.

The package scanned can be changed (tests use fake studies): pass ``package=`` as a
dotted module name (``"tests.fake_studies"``) or a directory path, or set the
environment variable ``WORKBENCH_STUDIES_PACKAGE``.

The functions are re-exported by ``studies`` (``studies.discover()``,
``studies.get(id)``); they live here so the runner does not depend on how the
``studies`` package itself was installed.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import pkgutil
import re
import sys
import types
from pathlib import Path

from workbench.base.errors import WorkbenchError

__all__ = ["discover", "get", "resolve_package", "DEFAULT_PACKAGE", "ENV_PACKAGE"]

#: Package scanned when nothing else is asked for.
DEFAULT_PACKAGE = "studies"
#: Environment variable naming another package (or directory) of studies.
ENV_PACKAGE = "WORKBENCH_STUDIES_PACKAGE"

_REQUIRED = ("ID", "TITLE", "SOURCE", "run")
_ID_RE = re.compile(r"^[a-z0-9][A-Za-z0-9_.+\-]*$")


def resolve_package(package: str | os.PathLike[str] | None = None) -> str:
    """The package to scan: ``package``, else ``$WORKBENCH_STUDIES_PACKAGE``, else ``studies``.

    Parameters
    ----------
    package : str or path-like or None
        Dotted module name or directory.

    Returns
    -------
    str
        The dotted name, or the directory as an absolute path.
    """
    if package is None:
        package = os.environ.get(ENV_PACKAGE) or DEFAULT_PACKAGE
    package = os.fspath(package)
    if _is_path(package):
        package = os.path.abspath(package)
    return package


def _is_path(package: str) -> bool:
    return "/" in package or os.sep in package or package.endswith(".py") or (
        Path(package).is_dir() and not package.isidentifier()
    )


def _import_directory(directory: Path) -> types.ModuleType:
    """Import a directory of study modules as a synthetic package."""
    directory = directory.resolve()
    if not directory.is_dir():
        raise WorkbenchError(f"studies package: {directory} is not a directory")
    digest = hashlib.sha1(str(directory).encode()).hexdigest()[:12]
    name = f"_workbench_studies_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    init = directory / "__init__.py"
    if init.is_file():
        spec = importlib.util.spec_from_file_location(
            name, init, submodule_search_locations=[str(directory)]
        )
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    else:
        module = types.ModuleType(name)
        module.__path__ = [str(directory)]
        sys.modules[name] = module
    return module


def _import_package(package: str) -> types.ModuleType:
    if _is_path(package):
        return _import_directory(Path(package))
    try:
        return importlib.import_module(package)
    except ModuleNotFoundError as exc:
        if exc.name and package.startswith(exc.name):
            raise WorkbenchError(f"studies package {package!r} cannot be imported") from exc
        raise


def discover(package: str | os.PathLike[str] | None = None) -> dict[str, types.ModuleType]:
    """Import every study module of a package.

    Parameters
    ----------
    package : str or path-like or None
        Dotted package name (default ``"studies"`` or ``$WORKBENCH_STUDIES_PACKAGE``)
        or a directory holding study modules.

    Returns
    -------
    dict of str to module
        Study modules by their ``ID``, sorted by ID.  Empty when the package holds
        no studies.

    Raises
    ------
    WorkbenchError
        If the package cannot be found, a module defines ``ID`` without ``TITLE``,
        ``SOURCE`` and ``run``, an ID is malformed, or two modules share an ID.
        Errors raised while importing a study module propagate (with a note naming
        the module).
    """
    pkg_name = resolve_package(package)
    pkg = _import_package(pkg_name)
    found: dict[str, types.ModuleType] = {}
    paths = list(getattr(pkg, "__path__", []))
    for info in pkgutil.walk_packages(paths, prefix=pkg.__name__ + "."):
        leaf = info.name.rsplit(".", 1)[-1]
        if leaf.startswith("_") or leaf in ("conftest",) or leaf.startswith("test_"):
            continue
        try:
            module = importlib.import_module(info.name)
        except Exception as exc:
            exc.add_note(f"(while importing study module {info.name})")
            raise
        if not hasattr(module, "ID"):
            continue
        missing = [n for n in _REQUIRED if not hasattr(module, n)]
        if missing:
            raise WorkbenchError(
                f"study module {info.name} defines ID but not {', '.join(missing)}"
            )
        sid = module.ID
        if not isinstance(sid, str) or not _ID_RE.match(sid):
            raise WorkbenchError(
                f"study module {info.name}: ID must be a lower-case id like 'ch4.table4_1'; "
                f"got {sid!r}"
            )
        if not callable(module.run):
            raise WorkbenchError(f"study module {info.name}: run must be a function")
        if sid in found:
            raise WorkbenchError(
                f"study ID {sid!r} is defined twice: {found[sid].__name__} and {info.name}"
            )
        found[sid] = module
    return dict(sorted(found.items()))


def get(id: str, package: str | os.PathLike[str] | None = None) -> types.ModuleType:
    """The study module with this ID.

    Parameters
    ----------
    id : str
        Study ID (``"ch4.table4_1"``).
    package : str or path-like or None
        As in :func:`discover`.

    Returns
    -------
    module

    Raises
    ------
    WorkbenchError
        If no study has this ID (the message lists the known ids).
    """
    registry = discover(package)
    if id not in registry:
        known = ", ".join(registry) if registry else "none (no studies are registered)"
        raise WorkbenchError(f"unknown study id {id!r}; known ids: {known}")
    return registry[id]
