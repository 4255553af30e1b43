"""Render study records as results.json, a self-contained HTML page, Markdown and text."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from workbench.app.report.html import badge, page, png_figure
from workbench.app.report.html import escape as _e
from workbench.app.report.records import (
    REASON_MEANINGS,
    STATUS_RULE,
    STATUSES,
    VERDICT_MEANINGS,
    Item,
    Study,
    Table,
)
from workbench.base import __version__
from workbench.base.jsonify import format_value, to_json

__all__ = [
    "VERDICT_COLOURS",
    "claim_counts",
    "claim_dicts",
    "compact_json",
    "render_claims_text",
    "results_document",
    "status_counts",
    "render_html",
    "render_markdown",
    "render_text",
    "format_params",
]

_STATUS_COLOURS = {
    "match": ("#d7f0dc", "#1e6b34"),
    "close": ("#fff1c2", "#7a5a00"),
    "differs": ("#f9d3d3", "#8a1c1c"),
    "qualitative-pass": ("#d5ecf5", "#15566e"),
    "qualitative-fail": ("#f3c9e0", "#7d1650"),
    "new": ("#e6e6ec", "#3c3c4a"),
}

VERDICT_COLOURS = {
    "holds": ("#d7f0dc", "#1e6b34"),
    "holds-with-correction": ("#fff1c2", "#7a5a00"),
    "vacuous": ("#ece3f5", "#4b2a6b"),
    "fails": ("#f9d3d3", "#8a1c1c"),
    "inconclusive": ("#e6e6ec", "#3c3c4a"),
}
"""Background / text colour of each claim verdict in the HTML report."""




def format_params(params: Mapping[str, Any]) -> str:
    """``{"P": 20, "M": 2}`` -> ``"P=20, M=2"`` (numbers to ~6 significant digits)."""
    return ", ".join(f"{k}={format_value(v)}" for k, v in params.items())


def status_counts(studies: Sequence[Study], role: str = "printed") -> dict[str, int]:
    """Items per status over all studies (every status of :data:`STATUSES` present).

    ``role`` as in :meth:`Study.counts`: by default each printed number once.
    """
    out = dict.fromkeys(STATUSES, 0)
    for st in studies:
        for status, n in st.counts(role).items():
            out[status] = out.get(status, 0) + n
    return out


def _views_line(studies: Sequence[Study]) -> str:
    """The items the headline does not count (second readings, expanded grids)."""
    parts = []
    for role, what in (("reading", "second readings of printed numbers counted above"),
                       ("expanded", "expanded-grid items (printed ranges evaluated on a grid: "
                                    "new evidence, not printed numbers)")):
        c = status_counts(studies, role)
        n = sum(c.values())
        if n:
            parts.append(f"{n} {what}: " + ", ".join(f"{v} {s}" for s, v in c.items() if v))
    return "; ".join(parts)


def _role_text(it: Item) -> str:
    role = getattr(it, "role", "printed")
    return "" if role == "printed" else f" ({role})"


def _role_html(it: Item) -> str:
    t = _role_text(it)
    return f"<br><small>{_e(t.strip())}</small>" if t else ""


def _reasons_line() -> str:
    return "; ".join(f"{r}: {m}" for r, m in REASON_MEANINGS.items())


def claim_dicts(claims: Sequence[Any] | None) -> list[dict[str, Any]]:
    """Claim results as ``results.json`` entries (JSON-safe dicts).

    Parameters
    ----------
    claims : sequence of ClaimResult or mapping, optional
        :class:`studies.claims.framework.ClaimResult` objects (anything with
        ``to_dict()``) or their dicts.

    Returns
    -------
    list of dict
        ``{"id", "statement", "source", "verdict", "summary", "evidence"}`` each.
    """
    out = []
    for c in claims or ():
        d = c.to_dict() if hasattr(c, "to_dict") else dict(c)
        out.append(to_json(d))
    return out


def results_document(studies: Sequence[Study], claims: Sequence[Any] | None = None
                     ) -> dict[str, Any]:
    """The ``results.json`` document (DESIGN.md schema), already JSON-safe.

    Parameters
    ----------
    studies : sequence of Study
    claims : sequence of ClaimResult or mapping, optional
        Checked thesis claims (:func:`studies.claims.framework.run_claims`).

    Returns
    -------
    dict
        ``{"workbench_version": ..., "studies": [...], "claims": [...]}`` passed through
        :func:`workbench.base.jsonify.to_json`.  Every study's ``runtime_s`` is ``null``:
        wall times depend on the machine and go to the report's ``runtimes.json``.
    """

    return to_json(
        {
            "workbench_version": __version__,
            "studies": [{**st.to_dict(), "runtime_s": None} for st in studies],
            "claims": claim_dicts(claims),
        }
    )


def _thesis_cell(item: Item) -> str:
    return item.thesis_text if item.thesis_text is not None else ""


def _computed_cell(item: Item) -> str:
    if item.status.startswith("qualitative"):
        return "yes" if item.computed else "no"
    return format_value(item.computed)


# ----------------------------------------------------------------------------------------
# HTML
# ----------------------------------------------------------------------------------------


def _status_html(status: str) -> str:
    return badge(status, _STATUS_COLOURS)


def _is_numeric_text(text: str) -> bool:
    t = text.replace("e", "").replace("j", "").replace("+", "").replace("-", "").replace(".", "")
    return bool(t) and t.isdigit()


def _table_html(table: Table) -> str:
    parts = []
    if table.title:
        parts.append(f"<h3>{_e(table.title)}</h3>")
    parts.append(f'<p class="meta">Table <code>{_e(table.name)}</code> '
                 f'(<code>{_e(table.path)}</code>)</p>')
    parts.append("<table><thead><tr>")
    parts.extend(f"<th>{_e(c)}</th>" for c in table.columns)
    parts.append("</tr></thead><tbody>")
    for row in table.rows:
        parts.append("<tr>")
        for v in row:
            text = format_value(v)
            cls = ' class="num"' if _is_numeric_text(text) else ""
            parts.append(f"<td{cls}>{_e(text)}</td>")
        parts.append("</tr>")
    parts.append("</tbody></table>")
    return "".join(parts)


def _summary_html(studies: Sequence[Study]) -> str:
    counts = status_counts(studies)
    total = sum(counts.values())
    parts = ["<h2>Summary</h2>", "<table><thead><tr><th>study</th><th>title</th><th>source</th>"]
    parts.extend(f"<th>{_status_html(s)}</th>" for s in STATUSES)
    parts.append("</tr></thead><tbody>")
    for st in studies:
        c = st.counts()
        parts.append(
            f'<tr><td class="id"><a href="#{_e(st.id)}">{_e(st.id)}</a></td>'
            f"<td>{_e(st.title)}</td><td>{_e(st.source)}</td>"
        )
        parts.extend(f'<td class="num">{c[s] or ""}</td>' for s in STATUSES)
        parts.append("</tr>")
    parts.append(f'<tr><th colspan="3">all studies ({total} items, each printed number '
                 'once)</th>')
    parts.extend(f'<th class="num">{counts[s]}</th>' for s in STATUSES)
    parts.append("</tr></tbody></table>")
    views = _views_line(studies)
    if views:
        parts.append(f'<p class="meta">Not counted above: {_e(views)}.</p>')
    return "".join(parts)


def _runtime(st: Study) -> str:
    return "" if st.runtime_s is None else f"{st.runtime_s:.2f} s"


def _study_html(st: Study, artifacts: Mapping[str, bytes]) -> str:
    parts = [
        f'<section id="{_e(st.id)}">',
        f"<h2>{_e(st.id)} &mdash; {_e(st.title)}</h2>",
        f'<p class="meta">Source: {_e(st.source)}</p>',
    ]
    if st.items:
        parts.append(
            "<table><thead><tr><th>item</th><th>quantity</th><th>params</th><th>thesis</th>"
            "<th>computed</th><th>status</th><th>note</th></tr></thead><tbody>"
        )
        for it in st.items:
            parts.append(
                f'<tr><td class="id">{_e(it.id)}</td><td>{_e(it.quantity)}</td>'
                f"<td>{_e(format_params(it.params))}</td>"
                f'<td class="num">{_e(_thesis_cell(it))}</td>'
                f'<td class="num">{_e(_computed_cell(it))}</td>'
                f"<td>{_status_html(it.status)}{_role_html(it)}</td><td>{_e(it.note)}</td></tr>"
            )
        parts.append("</tbody></table>")
    for table in st.tables:
        parts.append(_table_html(table))
    for rel in st.figures:
        data = artifacts.get(rel)
        if data is None:
            data = st.artifacts.get(rel)
        name = rel.rsplit("/", 1)[-1]
        if data is None:
            parts.append(f"<p>(figure {_e(rel)} missing)</p>")
            continue
        parts.append(png_figure(data, name, rel))
    for para in st.paragraphs:
        parts.append(f'<p class="log">{_e(para)}</p>')
    parts.append("</section>")
    return "\n".join(parts)


def _verdict_html(verdict: str) -> str:
    return badge(verdict, VERDICT_COLOURS)


def _claims_meta(claims: Sequence[Mapping[str, Any]]) -> str:
    ev = claims[0].get("evidence", {}) if claims else {}
    seed, n = ev.get("seed"), ev.get("n_random")
    if seed is None:
        return ""
    return (f"seed {seed}, {n} seeded random systems per claim besides the thesis's own; "
            f"re-run with <code>workbench verify --seed {seed} --random {n} --json</code>")


def compact_json(obj: Any, indent: int = 0, width: int = 96) -> str:
    """Readable JSON: containers that fit on one line (e.g. gain vectors) stay on one line.

    Parameters
    ----------
    obj : Any
        A JSON-safe structure (see :func:`workbench.base.jsonify.to_json`).
    indent : int
        Current indentation (spaces).
    width : int
        Longest single-line rendering of a container.

    Returns
    -------
    str
        Valid JSON (``json.loads`` gives ``obj`` back).
    """
    flat = json.dumps(obj, allow_nan=False, ensure_ascii=False)
    if not isinstance(obj, dict | list) or len(flat) + indent <= width or not obj:
        return flat
    pad = " " * (indent + 1)
    if isinstance(obj, list):
        if all(not isinstance(v, dict | list) or (isinstance(v, dict) and set(v) == {"re", "im"})
               for v in obj):
            return flat  # a vector: one (long) line rather than one number per line
        inner = [pad + compact_json(v, indent + 1, width) for v in obj]
        return "[\n" + ",\n".join(inner) + "\n" + " " * indent + "]"
    inner = [f"{pad}{json.dumps(k, ensure_ascii=False)}: {compact_json(v, indent + 1, width)}"
             for k, v in obj.items()]
    return "{\n" + ",\n".join(inner) + "\n" + " " * indent + "}"


def _claim_details(c: Mapping[str, Any]) -> dict[str, Any]:
    ev = c.get("evidence", {})
    keys = ("correction", "vacuity", "counterexample")
    return {k: ev[k] for k in keys if k in ev}


def _claims_html(claims: Sequence[Mapping[str, Any]]) -> str:
    if not claims:
        return ""
    counts = ", ".join(f"{n} {v}" for v, n in claim_counts(claims).items() if n)
    parts = [
        '<section id="claims">', "<h2>Claims</h2>",
        f'<p class="meta">Lemmas and equations of the thesis checked numerically on its own '
        f"systems and on seeded random ones, with exact spectral radii ({_e(counts)}). "
        f"{_claims_meta(claims)}.</p><ul>"
        + "".join(f"<li>{_verdict_html(v)} {_e(m)}</li>" for v, m in VERDICT_MEANINGS.items())
        + "</ul>",
        "<table><thead><tr><th>claim</th><th>source</th><th>statement</th><th>verdict</th>"
        "<th>evidence</th></tr></thead><tbody>",
    ]
    for c in claims:
        parts.append(
            f'<tr><td class="id"><a href="#claim-{_e(c["id"])}">{_e(c["id"])}</a></td>'
            f'<td>{_e(c.get("source", ""))}</td><td>{_e(c.get("statement", ""))}</td>'
            f'<td>{_verdict_html(c["verdict"])}<br><small>'
            f'{_e(VERDICT_MEANINGS.get(c["verdict"], ""))}</small></td>'
            f'<td>{_e(c.get("summary", ""))}</td></tr>'
        )
    parts.append("</tbody></table>")
    for c in claims:
        parts.append(f'<h3 id="claim-{_e(c["id"])}">{_e(c["id"])} '
                     f'{_verdict_html(c["verdict"])}</h3>')
        parts.append(f'<p class="meta">{_e(c.get("source", ""))}: {_e(c.get("statement", ""))}'
                     "</p>")
        parts.append(f"<p><b>{_e(c['verdict'])}</b>: "
                     f"{_e(VERDICT_MEANINGS.get(c['verdict'], ''))}. {_e(c.get('summary', ''))}"
                     "</p>")
        details = _claim_details(c)
        if "correction" in details:
            parts.append(f"<p><b>Correction.</b> {_e(details['correction'])}</p>")
        if "vacuity" in details:
            parts.append(f"<p><b>Vacuity.</b> {_e(compact_json(details['vacuity']))}</p>")
        if "counterexample" in details:
            parts.append("<details open><summary>Counterexample (re-runnable)</summary><pre>"
                         f"{_e(compact_json(details['counterexample']))}</pre></details>")
        parts.append("<details><summary>Full evidence (JSON)</summary><pre>"
                     f"{_e(compact_json(c.get('evidence', {})))}</pre></details>")
    parts.append("</section>")
    return "\n".join(parts)


def claim_counts(claims: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """Claims per verdict (every verdict present, in the order of ``VERDICT_COLOURS``)."""
    out = dict.fromkeys(VERDICT_COLOURS, 0)
    for c in claims:
        out[c["verdict"]] = out.get(c["verdict"], 0) + 1
    return out


def render_html(studies: Sequence[Study], artifacts: Mapping[str, bytes] | None = None,
                claims: Sequence[Any] | None = None) -> str:
    """A self-contained HTML page: summary, then every study with items, tables, figures.

    Nothing on the page depends on the machine (no runtimes, no dates), so an
    unchanged tree regenerates it byte for byte.

    Parameters
    ----------
    studies : sequence of Study
    artifacts : mapping of str to bytes, optional
        Figure bytes by report-relative path; defaults to each study's own
        ``artifacts``.
    claims : sequence of ClaimResult or mapping, optional
        Checked thesis claims, rendered as a "Claims" section after the summary.

    Returns
    -------
    str
        The page (inline CSS, figures embedded as ``data:image/png;base64`` URIs).
    """

    artifacts = artifacts or {}
    cl = claim_dicts(claims)
    intro = (
        "<h1>DMPC Workbench report</h1>"
        f'<p class="meta">Dual-Model Predictive Control (K. Z. Qi, 1997), recomputed. '
        f"workbench {_e(__version__)} &middot; {len(studies)} studies"
        + (f' &middot; <a href="#claims">{len(cl)} claims</a>' if cl else "")
        + f". Status rule: {_e(STATUS_RULE)} <b>qualitative-pass/fail</b> a claim about "
        "a figure's shape, judged with a stated tolerance; <b>new</b> a quantity the thesis "
        f"does not print. Reasons of a differs: {_e(_reasons_line())}.</p>"
    )
    body = [intro, _summary_html(studies)]
    if cl:
        body.append(_claims_html(cl))
    body.extend(_study_html(st, artifacts) for st in studies)
    return page("DMPC Workbench report", body)


# ----------------------------------------------------------------------------------------
# Markdown
# ----------------------------------------------------------------------------------------


def _md(text: Any) -> str:
    s = str(text).replace("\\", "\\\\").replace("|", "\\|")
    return " ".join(s.splitlines())


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(_md(h) for h in header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines.extend("| " + " | ".join(_md(c) for c in row) + " |" for row in rows)
    return lines


def _claims_markdown(claims: Sequence[Mapping[str, Any]]) -> list[str]:
    if not claims:
        return []
    counts = ", ".join(f"{n} {v}" for v, n in claim_counts(claims).items() if n)
    meta = _claims_meta(claims).replace("<code>", "`").replace("</code>", "`")
    lines = ["", "## Claims", "",
             f"Lemmas and equations of the thesis checked numerically on its own systems and on "
             f"seeded random ones, with exact spectral radii ({counts}). {meta}.", "",
             "Verdicts:", ""]
    lines += [f"- **{v}**: {m}" for v, m in VERDICT_MEANINGS.items()] + [""]
    lines += _md_table(
        ["claim", "source", "statement", "verdict", "evidence"],
        [[f"`{c['id']}`", c.get("source", ""), c.get("statement", ""),
          f"**{c['verdict']}** ({VERDICT_MEANINGS.get(c['verdict'], '')})",
          c.get("summary", "")] for c in claims],
    )
    for c in claims:
        details = _claim_details(c)
        if not details:
            continue
        lines += ["", f"### {c['id']} — {c['verdict']}", "",
                  f"{c['verdict']}: {VERDICT_MEANINGS.get(c['verdict'], '')}.", ""]
        if "correction" in details:
            lines += [f"**Correction.** {_md(details['correction'])}", ""]
        if "vacuity" in details:
            lines += [f"**Vacuity.** {_md(json.dumps(details['vacuity']))}", ""]
        if "counterexample" in details:
            lines += ["Counterexample (re-runnable; full evidence in `results.json`):", "",
                      "```json", compact_json(details["counterexample"]), "```"]
    return lines


def render_markdown(studies: Sequence[Study], claims: Sequence[Any] | None = None) -> str:
    """The report in Markdown (figures linked as ``figures/<name>.png``).

    Parameters
    ----------
    studies : sequence of Study
    claims : sequence of ClaimResult or mapping, optional
        Checked thesis claims, rendered as a "Claims" section after the summary.

    Returns
    -------
    str
    """

    cl = claim_dicts(claims)
    counts = status_counts(studies)
    lines = [
        "# DMPC Workbench report",
        "",
        f"Dual-Model Predictive Control (K. Z. Qi, 1997), recomputed by workbench "
        f"{__version__}. {len(studies)} studies, {sum(counts.values())} items "
        "(each printed number once): "
        + ", ".join(f"{counts[s]} {s}" for s in STATUSES)
        + "." + (f" Not counted: {_views_line(studies)}." if _views_line(studies) else ""),
        "",
        f"Status rule: {STATUS_RULE} Reasons of a differs: {_reasons_line()}.",
        "",
        "## Summary",
        "",
    ]
    lines += _md_table(
        ["study", "title", "source", *STATUSES],
        [
            [f"[{st.id}](#{st.id.replace('.', '')})", st.title, st.source,
             *[str(st.counts()[s] or "") for s in STATUSES]]
            for st in studies
        ],
    )
    lines += _claims_markdown(cl)
    for st in studies:
        lines += ["", f"## {st.id}", "", f"**{_md(st.title)}** — source: {_md(st.source)}",
                  ""]
        if st.items:
            lines += _md_table(
                ["item", "quantity", "params", "thesis", "computed", "status", "note"],
                [
                    [f"`{it.id}`", it.quantity, format_params(it.params), _thesis_cell(it),
                     _computed_cell(it), f"**{it.status}**{_role_text(it)}", it.note]
                    for it in st.items
                ],
            )
        for table in st.tables:
            lines += ["", f"**{_md(table.title or table.name)}** (`{table.path}`)", ""]
            lines += _md_table(table.columns, [[format_value(v) for v in r] for r in table.rows])
        for rel in st.figures:
            name = rel.rsplit("/", 1)[-1].removesuffix(".png")
            lines += ["", f"![{name}]({rel})"]
        for para in st.paragraphs:
            lines += ["", para]
    lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------
# Plain text (terminal)
# ----------------------------------------------------------------------------------------


def _text_table(header: Sequence[str], rows: Sequence[Sequence[str]], max_width: int = 60) -> str:
    cells = [[str(h) for h in header]] + [[str(c) for c in r] for r in rows]
    cells = [[c if len(c) <= max_width else c[: max_width - 3] + "..." for c in r] for r in cells]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    out = []
    for k, r in enumerate(cells):
        out.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        if k == 0:
            out.append("  ".join("-" * w for w in widths))
    return "\n".join(out)


def render_text(study: Study) -> str:
    """A study as a terminal-friendly text block (items, tables, log, counts).

    Parameters
    ----------
    study : Study

    Returns
    -------
    str
    """
    lines = [f"{study.id} — {study.title}", f"source: {study.source}; runtime {_runtime(study)}",
             ""]
    if study.items:
        lines.append(
            _text_table(
                ["item", "quantity", "params", "thesis", "computed", "status", "note"],
                [
                    [it.id, it.quantity, format_params(it.params), _thesis_cell(it),
                     _computed_cell(it), it.status + _role_text(it), it.note]
                    for it in study.items
                ],
                max_width=200,
            )
        )
    for table in study.tables:
        lines += ["", table.title or table.name]
        lines.append(_text_table(table.columns,
                                 [[format_value(v) for v in r] for r in table.rows]))
    if study.figures:
        lines += ["", "figures: " + ", ".join(study.figures)]
    for para in study.paragraphs:
        lines += ["", para]
    counts = ", ".join(f"{n} {s}" for s, n in study.counts().items() if n)
    lines += ["", f"summary: {counts or 'no items'}"]
    return "\n".join(lines) + "\n"


def render_claims_text(claims: Sequence[Any]) -> str:
    """Claim results as a terminal table: id, verdict, one-line evidence summary.

    Parameters
    ----------
    claims : sequence of ClaimResult or mapping

    Returns
    -------
    str
    """
    cl = claim_dicts(claims)
    lines = ["verdicts: " + "; ".join(f"{v} = {VERDICT_MEANINGS[v]}" for v in
                                      dict.fromkeys(c["verdict"] for c in cl)
                                      if v in VERDICT_MEANINGS), ""]
    lines += [_text_table(["claim", "verdict", "meaning", "evidence"],
                          [[c["id"], c["verdict"], VERDICT_MEANINGS.get(c["verdict"], ""),
                            c.get("summary", "")] for c in cl],
                          max_width=400)]
    counts = ", ".join(f"{n} {v}" for v, n in claim_counts(cl).items() if n)
    lines += ["", f"summary: {counts or 'no claims'}"]
    meta = _claims_meta(cl).replace("<code>", "'").replace("</code>", "'")
    if meta:
        lines.append(meta)
    return "\n".join(lines) + "\n"
