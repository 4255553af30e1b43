"""Write the reports/ directory atomically (DESIGN.md, "reports/").

The new report is written into a fresh temporary directory beside ``out`` (same
parent, so renames are atomic), then swapped in with one ``renameat2(RENAME_EXCHANGE)``
(Linux), so that ``out`` names either the old or the new complete report at every
instant, even if the process is killed (SIGKILL) in between; the old copy is then
removed.  Where the exchange is not supported the old ``out`` is renamed to a backup
and the new one renamed into place; a run killed between the two renames leaves the
backup, which the next run puts back before anything else.

All of this happens under the report's lock (:mod:`workbench.app.report.dirlock`): a
second run on the same ``out`` waits, then (with ``merge=True``) merges its studies
into what the first one wrote.  With ``merge=True`` the studies given replace those
of the same id in the existing report and the others are kept (read back from its
``records.json``, :mod:`workbench.app.report.stored`); index, summary and results are
rebuilt over all of them.

Besides the published files a report holds ``records.json`` (the full study records
that make the merge possible, deterministic) and ``runtimes.json`` (per-study wall
times: machine-dependent, so the ``.gitignore`` written with every report keeps it
out of git).  Nothing else in the report depends on the machine or the clock.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from workbench.app.report.dirlock import locked
from workbench.app.report.records import Study
from workbench.app.report.render import claim_dicts, render_html, render_markdown, results_document
from workbench.app.report.runner import duplicate_item_ids
from workbench.app.report.stored import RUNTIMES, load_studies, records_text, runtimes_text
from workbench.base.errors import WorkbenchError

__all__ = ["ReportError", "write_report", "write_text_atomic"]


class ReportError(RuntimeError):
    """A report could not be written (a study failed, or its records are inconsistent)."""


def _umask_mode(mode: int = 0o666) -> int:
    """``mode`` filtered by the process umask (what ``open()`` would have created)."""
    mask = os.umask(0)
    os.umask(mask)
    return mode & ~mask


_FILE_MODE = _umask_mode()


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write a text file atomically (temporary file in the same directory + ``os.replace``).

    Parameters
    ----------
    path : str or path-like
        Destination; its directory is created if needed.
    text : str
        UTF-8 content.

    Returns
    -------
    Path
        The destination path.
    """
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.chmod(tmp, _FILE_MODE)        # mkstemp's 0600 would hide the page from others
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return dest


def _collect_artifacts(studies: Sequence[Study]) -> dict[str, bytes]:
    files: dict[str, bytes] = {}
    owner: dict[str, str] = {}
    for st in studies:
        for rel, data in st.artifacts.items():
            if rel in owner:
                raise ReportError(f"{rel} is produced by both {owner[rel]} and {st.id}")
            owner[rel] = st.id
            files[rel] = data
        for rel in st.figures:
            if rel not in st.artifacts:
                raise ReportError(f"study {st.id}: figure {rel} has no saved image")
    return files


#: The ``.gitignore`` written into every report: machine-dependent files stay untracked.
GITIGNORE = f"# written by workbench report: machine-dependent, not committed\n{RUNTIMES}\n"


def _write_tree(root: Path, studies: Sequence[Study], files: dict[str, bytes],
                claims: Sequence[dict[str, Any]]) -> None:
    (root / "figures").mkdir()
    (root / "tables").mkdir()
    for rel, data in files.items():
        dest = root / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(data)
    doc = results_document(studies, claims)
    (root / "results.json").write_text(
        json.dumps(doc, indent=2, allow_nan=False, ensure_ascii=False) + "\n", encoding="utf-8"
    )
    (root / "REPORT.md").write_text(render_markdown(studies, claims), encoding="utf-8")
    (root / "index.html").write_text(render_html(studies, files, claims), encoding="utf-8")
    (root / "records.json").write_text(records_text(list(studies)), encoding="utf-8")
    (root / RUNTIMES).write_text(runtimes_text({st.id: st.runtime_s for st in studies}),
                                 encoding="utf-8")
    (root / ".gitignore").write_text(GITIGNORE, encoding="utf-8")


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories atomically (``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (22, 38, 95):   # EINVAL, ENOSYS, EOPNOTSUPP: this filesystem cannot
        return False
    raise OSError(err, os.strerror(err), os.fspath(b))


def _swap_in(tmp: Path, out_path: Path) -> None:
    """Make ``tmp`` the report at ``out_path``; the old report is removed afterwards."""
    parent = out_path.parent
    if not out_path.exists():
        os.rename(tmp, out_path)
        return
    if _exchange(tmp, out_path):
        shutil.rmtree(tmp, ignore_errors=True)     # tmp now holds the old report
        return
    backup = Path(tempfile.mkdtemp(prefix=f".{out_path.name}.old-", dir=parent))
    backup.rmdir()
    os.rename(out_path, backup)
    try:
        os.rename(tmp, out_path)
    except BaseException:
        os.rename(backup, out_path)
        raise
    shutil.rmtree(backup, ignore_errors=True)


def _recover(out_path: Path) -> None:
    """Under the lock: undo what a killed run left (temporary copies, a moved-away report).

    A ``.<name>.old-*`` backup is the previous report only when ``out`` is missing (the
    run died between the two renames of the fallback swap): it is put back.  Every
    other ``.<name>.new-*`` / ``.<name>.old-*`` directory is debris and is removed.
    """
    parent = out_path.parent
    if not parent.is_dir():
        return
    prefix = f".{out_path.name}."
    debris = sorted(p for p in parent.iterdir()
                    if p.name.startswith((prefix + "new-", prefix + "old-")) and p.is_dir())
    if not out_path.exists():
        backups = [p for p in debris if p.name.startswith(prefix + "old-")]
        if backups:
            newest = max(backups, key=lambda p: p.stat().st_mtime)
            os.rename(newest, out_path)
            debris.remove(newest)
    for p in debris:
        shutil.rmtree(p, ignore_errors=True)


def _merged(old: Sequence[Study] | None, new: Sequence[Study]) -> list[Study]:
    """``new`` replacing the studies of the same id in ``old``; in id order."""
    by_id = {st.id: st for st in old or ()}
    by_id.update({st.id: st for st in new})
    return [by_id[k] for k in sorted(by_id)]


def _check_claims(claims: Sequence[Any] | None) -> list[dict[str, Any]]:
    """Claim entries for the report; a claim whose check raised, or a repeated id, is an error."""
    entries = claim_dicts(claims)
    failed = [c.get("id", "?") for c in entries if c.get("error")]
    if failed:
        raise ReportError(f"claim checks raised, report not written: {', '.join(failed)}")
    seen: set[str] = set()
    for c in entries:
        if c.get("id") in seen:
            raise ReportError(f"claim id {c.get('id')!r} appears twice")
        seen.add(c.get("id"))
    return entries


def write_report(studies: Sequence[Study], out: str | os.PathLike[str] = "reports",
                 claims: Sequence[Any] | None = None, merge: bool = False) -> Path:
    """Write index.html, REPORT.md, results.json, figures/ and tables/ into ``out``, atomically.

    Also ``records.json`` (full records, for merging), ``runtimes.json`` and a
    ``.gitignore`` naming it (see the module docstring).

    Parameters
    ----------
    studies : sequence of Study
        Studies that ran without error (see :func:`workbench.app.report.run_studies`).
    out : str or path-like
        Report directory; replaced as a whole (other files in it are not kept).
    claims : sequence of ClaimResult or mapping, optional
        Checked thesis claims (:func:`workbench.app.report.run_report_claims`): listed in
        results.json's ``claims`` and rendered as a "Claims" section.
    merge : bool
        Keep the studies of the existing report in ``out`` that ``studies`` does not
        name (``workbench report --only``); by default only ``studies`` are written.

    Returns
    -------
    Path
        The absolute path of the written report directory.

    Raises
    ------
    ReportError
        If a study has an ``error``, a claim check raised, two studies record the same
        item id or file, or a figure is missing; nothing is written and ``out`` is
        left untouched.
    WorkbenchError
        If ``out`` exists and is not a directory, or (``merge``) holds a report that
        cannot be read back.
    """
    out_path = Path(out).absolute()
    failed = [st.id for st in studies if st.error]
    if failed:
        raise ReportError(f"studies failed, report not written: {', '.join(failed)}")
    dups = duplicate_item_ids(studies)
    if dups:
        raise ReportError("item ids must be unique in a report; duplicated: " + "; ".join(dups))
    if out_path.exists() and not out_path.is_dir():
        raise WorkbenchError(f"out: {out_path} exists and is not a directory")
    _collect_artifacts(studies)
    claim_entries = _check_claims(claims)

    parent = out_path.parent
    parent.mkdir(parents=True, exist_ok=True)
    with locked(out_path):
        _recover(out_path)
        old = load_studies(out_path) if merge and out_path.is_dir() else None
        combined = _merged(old, studies)
        dups = duplicate_item_ids(combined)
        if dups:
            raise ReportError("item ids must be unique in a report; duplicated: "
                              + "; ".join(dups))
        files = _collect_artifacts(combined)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out_path.name}.new-", dir=parent))
        try:
            _write_tree(tmp, combined, files, claim_entries)
            os.chmod(tmp, 0o755)
            _swap_in(tmp, out_path)
        except BaseException:
            with contextlib.suppress(OSError):
                if tmp.exists():
                    shutil.rmtree(tmp, ignore_errors=True)
            raise
    return out_path
