"""Write the reports/ directory atomically (DESIGN.md, "reports/").

The new report is written into a fresh temporary directory beside ``out`` (same
parent, so renames are atomic), then swapped in: the old ``out`` is renamed to a
backup, the temporary directory is renamed to ``out``, and the backup is removed.
If anything fails before the swap completes, the old ``out`` is left as it was.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from workbench.errors import WorkbenchError
from workbench.report.records import Study
from workbench.report.render import (
    claim_dicts,
    render_html,
    render_markdown,
    results_document,
)
from workbench.report.runner import duplicate_item_ids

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
                 claims: Sequence[Any] | None = None) -> Path:
    """Write index.html, REPORT.md, results.json, figures/ and tables/ into ``out``, atomically.

    Parameters
    ----------
    studies : sequence of Study
        Studies that ran without error (see :func:`workbench.report.run_studies`).
    out : str or path-like
        Report directory; replaced as a whole (other files in it are not kept).
    claims : sequence of ClaimResult or mapping, optional
        Checked thesis claims (:func:`workbench.report.run_report_claims`): listed in
        results.json's ``claims`` and rendered as a "Claims" section.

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
        If ``out`` exists and is not a directory.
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
    files = _collect_artifacts(studies)
    claim_entries = _check_claims(claims)

    parent = out_path.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_path.name}.new-", dir=parent))
    try:
        _write_tree(tmp, studies, files, claim_entries)
        os.chmod(tmp, 0o755)
        if out_path.exists():
            backup = Path(tempfile.mkdtemp(prefix=f".{out_path.name}.old-", dir=parent))
            backup.rmdir()
            os.rename(out_path, backup)
            try:
                os.rename(tmp, out_path)
            except BaseException:
                os.rename(backup, out_path)
                raise
            shutil.rmtree(backup, ignore_errors=True)
        else:
            os.rename(tmp, out_path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_path
