"""Run thesis studies (serially, in processes or on dask) and collect their records."""

from __future__ import annotations

import fnmatch
import functools
import importlib
import os
import tempfile
import time
import traceback
from collections.abc import Iterable
from pathlib import Path

from workbench.app.parallel import check_executor, map_tasks
from workbench.app.progress import Progress
from workbench.app.report.html import use_agg
from workbench.app.report.records import Study
from workbench.app.report.registry import discover, get, resolve_package
from workbench.base.errors import WorkbenchError

__all__ = ["select_ids", "run_study", "run_studies", "duplicate_item_ids", "run_report_claims"]


def select_ids(
    ids: Iterable[str] | None = None, package: str | os.PathLike[str] | None = None
) -> list[str]:
    """Resolve requested study ids against the registry.

    Parameters
    ----------
    ids : iterable of str, optional
        Study ids, or shell-style patterns (``"ch4.*"``); ``None`` selects every study.
    package : str or path-like, optional
        Studies package (see :func:`workbench.app.report.registry.discover`).

    Returns
    -------
    list of str
        Selected ids in registry (sorted) order, without repetitions.

    Raises
    ------
    WorkbenchError
        If an id (or pattern) matches no study; the message lists the known ids.
    """
    registry = discover(package)
    if ids is None:
        return list(registry)
    if isinstance(ids, str):
        ids = [ids]
    wanted: set[str] = set()
    for sid in ids:
        if any(ch in sid for ch in "*?["):
            hits = fnmatch.filter(registry, sid)
        else:
            hits = [sid] if sid in registry else []
        if not hits:
            known = ", ".join(registry) if registry else "none (no studies are registered)"
            raise WorkbenchError(f"unknown study id {sid!r}; known ids: {known}")
        wanted.update(hits)
    return [sid for sid in registry if sid in wanted]


def _run_in(study: Study, module: object) -> None:
    start = time.perf_counter()
    try:
        module.run(study)  # type: ignore[attr-defined]
    except Exception:
        study.error = traceback.format_exc()
    finally:
        study.runtime_s = round(time.perf_counter() - start, 3)
        import sys

        if "matplotlib.pyplot" in sys.modules:
            sys.modules["matplotlib.pyplot"].close("all")


def run_study(
    study_id: str,
    package: str | os.PathLike[str] | None = None,
    scratch: str | os.PathLike[str] | None = None,
) -> Study:
    """Run one study by id (in this process) and return its records.

    This is the task shipped to worker processes: it imports the study module where
    it runs.  Exceptions raised by the study's ``run`` are caught and recorded in
    ``Study.error`` (traceback text); the runtime is measured either way.

    Parameters
    ----------
    study_id : str
        The study's ``ID``.
    package : str or path-like, optional
        Studies package (see :func:`workbench.app.report.registry.discover`).
    scratch : str or path-like, optional
        Directory under which ``<study_id>/figures`` and ``<study_id>/tables`` are
        written and kept.  By default a temporary directory is used and removed
        afterwards (the Study keeps the file contents in ``artifacts``).

    Returns
    -------
    Study
    """

    use_agg()
    module = get(study_id, package)
    if scratch is not None:
        study = Study(module.ID, module.TITLE, module.SOURCE, Path(scratch) / module.ID)
        _run_in(study, module)
        return study
    with tempfile.TemporaryDirectory(prefix="workbench-study-") as tmp:
        study = Study(module.ID, module.TITLE, module.SOURCE, Path(tmp))
        _run_in(study, module)
        study.scratch = None
    return study


def run_studies(
    ids: Iterable[str] | None = None,
    executor: str = "serial",
    jobs: int | None = None,
    scheduler: str | None = None,
    package: str | os.PathLike[str] | None = None,
    scratch: str | os.PathLike[str] | None = None,
    quiet: bool = True,
) -> list[Study]:
    """Run the selected studies through :func:`workbench.app.parallel.map_tasks`.

    Parameters
    ----------
    ids : iterable of str, optional
        Study ids or patterns (see :func:`select_ids`); ``None`` runs every study.
    executor : {"serial", "process", "dask"}
        Where the studies run.
    jobs : int, optional
        Number of workers.
    scheduler : str, optional
        Dask scheduler address.
    package : str or path-like, optional
        Studies package; default ``"studies"`` (or ``$WORKBENCH_STUDIES_PACKAGE``).
        Passed to the workers by value, so it must resolve there too.
    scratch : str or path-like, optional
        Keep the per-study figure / table files under this directory (see
        :func:`run_study`).
    quiet : bool
        ``False`` draws a progress bar on stderr when it is a terminal
        (:mod:`workbench.app.progress`).

    Returns
    -------
    list of Study
        In registry (sorted id) order.  A study whose ``run`` raised has ``error``
        set; check it before writing a report.

    Raises
    ------
    WorkbenchError
        Unknown study id, or invalid executor arguments.
    """
    check_executor(executor, jobs, scheduler)
    pkg = resolve_package(package)
    selected = select_ids(ids, pkg)
    task = functools.partial(
        run_study, package=pkg, scratch=None if scratch is None else os.fspath(scratch)
    )
    with Progress(len(selected), "studies", quiet=quiet) as bar:
        return map_tasks(task, selected, executor=executor, jobs=jobs, scheduler=scheduler,
                         progress=bar)


def duplicate_item_ids(studies_: Iterable[Study]) -> list[str]:
    """Item ids recorded by more than one study (ids must be unique in a report).

    Parameters
    ----------
    studies_ : iterable of Study

    Returns
    -------
    list of str
        Messages ``"<item id> (in <study>, <study>)"``; empty when all ids are unique.
    """
    seen: dict[str, list[str]] = {}
    for st in studies_:
        for it in st.items:
            seen.setdefault(it.id, []).append(st.id)
    return [f"{iid} (in {', '.join(where)})" for iid, where in seen.items() if len(where) > 1]


def run_report_claims(n_random: int | None = None, seed: int | None = None,
                      executor: str = "serial", jobs: int | None = None,
                      scheduler: str | None = None) -> list:
    """Run every registered thesis claim for the report (fixed seed, modest size).

    Parameters
    ----------
    n_random : int, optional
        Random systems per claim; default
        :data:`studies.claims.framework.REPORT_RANDOM`.
    seed : int, optional
        Default :data:`studies.claims.framework.REPORT_SEED` (the report is
        deterministic).
    executor, jobs, scheduler
        As :func:`run_studies` (the results do not depend on them).

    Returns
    -------
    list of ClaimResult
        A result whose check raised has ``error`` set (:func:`write_report` refuses it).
    """
    claims = importlib.import_module("studies.claims.framework")

    return claims.run_claims(
        n_random=claims.REPORT_RANDOM if n_random is None else n_random,
        seed=claims.REPORT_SEED if seed is None else seed,
        executor=executor, jobs=jobs, scheduler=scheduler,
    )
