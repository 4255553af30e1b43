"""Result records of the thesis studies and the generated report (DESIGN.md, "reports/").

* :class:`Study` -- what a study's ``run(study)`` records into (``compare``, ``new``,
  ``qualitative``, ``table``, ``figure``, ``log``); see :mod:`workbench.app.report.records`.
* :func:`run_studies` -- run studies serially, in processes or on dask.
* :func:`run_report_claims` -- check the thesis's claims (fixed seed) for the report.
* :func:`write_report` -- write ``reports/`` atomically: index.html, REPORT.md,
  results.json (with the checked ``claims``), figures/*.png, tables/*.csv.

Importing this package selects matplotlib's non-interactive ``Agg`` backend unless
``MPLBACKEND`` is set or ``matplotlib.pyplot`` is already imported; figures are only
ever saved, never shown.
"""

from __future__ import annotations

from workbench.app.report.html import use_agg

use_agg()

from workbench.app.report.records import (  # noqa: E402
    REASONS,
    STATUSES,
    Item,
    Printed,
    Study,
    Table,
    classify,
    parse_printed,
    table_csv,
    validate_id,
)
from workbench.app.report.render import (  # noqa: E402
    claim_dicts,
    render_claims_text,
    render_html,
    render_markdown,
    render_text,
    results_document,
    status_counts,
)
from workbench.app.report.runner import (  # noqa: E402
    duplicate_item_ids,
    run_report_claims,
    run_studies,
    run_study,
    select_ids,
)
from workbench.app.report.writer import ReportError, write_report, write_text_atomic  # noqa: E402

__all__ = [
    "REASONS",
    "STATUSES",
    "Item",
    "Printed",
    "Study",
    "Table",
    "classify",
    "parse_printed",
    "table_csv",
    "validate_id",
    "claim_dicts",
    "render_claims_text",
    "render_html",
    "render_markdown",
    "render_text",
    "results_document",
    "status_counts",
    "duplicate_item_ids",
    "run_report_claims",
    "run_studies",
    "run_study",
    "select_ids",
    "ReportError",
    "write_report",
    "write_text_atomic",
]
