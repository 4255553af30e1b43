"""Studies of a written report, read back so that a partial run can be merged into it.

``results.json`` is the published schema and is lossy on purpose (no printed thesis
text, no table cells).  Beside it the writer keeps ``records.json``: every study's
complete records, values tagged so that they come back with their Python / numpy
types (``complex``, ``inf``, ``numpy.float64``, arrays, tuples).  A study read back
with :func:`load_studies` renders byte for byte as it did when it was computed, so a
report updated with ``workbench report --only ID`` equals a full run.

Machine-dependent facts (runtimes) are not in either file: they go to the report's
``runtimes.json``, which is not committed (:data:`RUNTIMES`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from workbench.app.report.records import Item, Study, Table
from workbench.base.errors import WorkbenchError

__all__ = ["RECORDS", "RUNTIMES", "encode", "decode", "study_record", "study_from_record",
           "load_studies", "load_runtimes", "records_text", "runtimes_text"]

#: File of the full study records inside a report directory.
RECORDS = "records.json"
#: File of the per-study runtimes (machine-dependent; ignored by git).
RUNTIMES = "runtimes.json"
_FORMAT = 1


def encode(value: Any) -> Any:
    """A JSON-safe, type-tagged form of ``value`` (:func:`decode` inverts it).

    Raises
    ------
    WorkbenchError
        For a type it cannot store (the report would not survive a merge).
    """
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.generic):
        return {"$np": value.dtype.str, "v": encode(value.item())}
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else {"$float": repr(value)}
    if isinstance(value, complex):
        return {"$complex": [encode(value.real), encode(value.imag)]}
    if isinstance(value, np.ndarray):
        return {"$ndarray": value.dtype.str, "shape": list(value.shape),
                "data": [encode(v) for v in value.ravel().tolist()]}
    if isinstance(value, tuple):
        return {"$tuple": [encode(v) for v in value]}
    if isinstance(value, list):
        return [encode(v) for v in value]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise WorkbenchError(f"records: dict keys must be strings; got {list(value)[:3]}")
        if any(k.startswith("$") for k in value):
            return {"$dict": {k: encode(v) for k, v in value.items()}}
        return {k: encode(v) for k, v in value.items()}
    raise WorkbenchError(f"records: cannot store a value of type {type(value).__name__}")


def decode(value: Any) -> Any:
    """Inverse of :func:`encode`."""
    if isinstance(value, list):
        return [decode(v) for v in value]
    if not isinstance(value, dict):
        return value
    if "$np" in value:
        return np.dtype(value["$np"]).type(decode(value["v"]))
    if "$float" in value:
        return float(value["$float"])
    if "$complex" in value:
        re, im = value["$complex"]
        return complex(decode(re), decode(im))
    if "$ndarray" in value:
        data = [decode(v) for v in value["data"]]
        return np.array(data, dtype=np.dtype(value["$ndarray"])).reshape(value["shape"])
    if "$tuple" in value:
        return tuple(decode(v) for v in value["$tuple"])
    if "$dict" in value:
        return {k: decode(v) for k, v in value["$dict"].items()}
    return {k: decode(v) for k, v in value.items()}


def study_record(st: Study) -> dict[str, Any]:
    """Everything the report renders of ``st`` (not its runtime, not its file bytes)."""
    return {
        "id": st.id, "title": st.title, "source": st.source,
        "items": [encode(vars(it)) for it in st.items],
        "tables": [encode(vars(t)) for t in st.tables],
        "figures": list(st.figures),
        "log": list(st.paragraphs),
        "files": sorted(st.artifacts),
    }


def study_from_record(rec: dict[str, Any], root: Path) -> Study:
    """Rebuild a :class:`Study` from its record; file contents are read from ``root``."""
    st = Study(rec["id"], rec["title"], rec["source"])
    for raw in rec["items"]:
        it = Item(**decode(raw))
        st.items.append(it)
        st._ids.add(it.id)
    st.tables = [Table(**decode(raw)) for raw in rec["tables"]]
    st.figures = list(rec["figures"])
    st.paragraphs = list(rec["log"])
    for rel in rec["files"]:
        try:
            st.artifacts[rel] = (root / rel).read_bytes()
        except OSError as exc:
            raise WorkbenchError(f"{root}: study {st.id} lists {rel}, which cannot be read "
                                 f"({exc.strerror})") from None
    return st


def records_text(studies: list[Study]) -> str:
    """The ``records.json`` document of ``studies`` (deterministic text)."""
    doc = {"format": _FORMAT, "studies": [study_record(st) for st in studies]}
    return json.dumps(doc, indent=1, allow_nan=False, ensure_ascii=False) + "\n"


def runtimes_text(runtimes: dict[str, float | None]) -> str:
    """The ``runtimes.json`` document: ``{"studies": {id: seconds}}``."""
    doc = {"studies": {k: runtimes[k] for k in sorted(runtimes)}}
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"


def load_studies(root: str | Path) -> list[Study] | None:
    """The studies of the report in ``root``; ``None`` when ``root`` holds no report.

    Raises
    ------
    WorkbenchError
        ``root`` holds a ``results.json`` but no readable ``records.json`` (a report
        written before records were kept: merging into it would lose its studies).
    """
    root = Path(root)
    path = root / RECORDS
    if not path.is_file():
        if (root / "results.json").exists():
            raise WorkbenchError(
                f"--out: {root} holds a report without {RECORDS} (written by an older "
                f"workbench), so --only cannot update it in place; run a full "
                f"'workbench report --out {root}' once, or choose another --out")
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if doc.get("format") != _FORMAT:
            raise ValueError(f"format {doc.get('format')!r}, expected {_FORMAT}")
        studies = [study_from_record(rec, root) for rec in doc["studies"]]
    except WorkbenchError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise WorkbenchError(f"--out: {path} cannot be read back ({exc}); run a full "
                             f"'workbench report' or choose another --out") from None
    runtimes = load_runtimes(root)
    for st in studies:
        st.runtime_s = runtimes.get(st.id)
    return studies


def load_runtimes(root: str | Path) -> dict[str, float | None]:
    """``runtimes.json`` of the report in ``root`` (empty when missing or unreadable)."""
    try:
        doc = json.loads((Path(root) / RUNTIMES).read_text(encoding="utf-8"))
        return {str(k): v for k, v in dict(doc["studies"]).items()}
    except (OSError, ValueError, KeyError, TypeError):
        return {}
