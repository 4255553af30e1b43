"""Render a ``workbench compare`` result: a self-contained HTML page and a text summary.

Input is the JSON-ready document of :func:`workbench.app.compare.compare` after
:func:`workbench.base.jsonify.to_json` (lists, numbers, ``"inf"`` strings).  The page
embeds one matplotlib figure (y, u, du of both controllers with the bounds, as a
``data:image/png;base64`` URI), the summary table and the definitions; nothing is
fetched from elsewhere.
"""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np

from workbench.app.report.html import escape as _e
from workbench.app.report.html import page, png_figure
from workbench.base.jsonify import format_value, from_json

__all__ = ["compare_figure", "render_compare_html", "render_compare_text", "summary_rows"]



_COLOURS = {"qp": "#1f5fa8", "lp": "#c0392b"}

QP_ONLY = "(an MPC-QP analysis)"
LP_ONLY = "(an MPC-LP analysis)"
"""Cells of a row that does not apply to that controller (not a missing value)."""


def _arr(v: Any) -> np.ndarray:
    """A per-step signal as ``(steps, channels)`` floats (``"inf"`` strings decoded)."""
    a = np.asarray(from_json(v), dtype=float)
    return a[:, None] if a.ndim == 1 else a


def _chan(v: Any, width: int) -> np.ndarray:
    a = np.atleast_1d(np.asarray(from_json(v), dtype=float))
    return np.full(width, a[0]) if a.size == 1 else a


def compare_figure(doc: dict[str, Any]) -> bytes:
    """PNG of y, u and du of both controllers against time, with setpoint and bounds.

    Parameters
    ----------
    doc : dict
        JSON-ready compare document.

    Returns
    -------
    bytes
        The PNG image.
    """
    import matplotlib.pyplot as plt  # workbench.app.report selected Agg on import

    t = np.asarray(from_json(doc["t"]), dtype=float)
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 7.6), sharex=True)
    panels = (("y", "output y (true plant)"), ("u", "input u"), ("du", "move du"))
    for ax, (key, title) in zip(axes, panels, strict=True):
        for name in ("qp", "lp"):
            x = _arr(doc[name][key])
            for c in range(x.shape[1]):
                lab = f"{name.upper()}" + (f" {key}{c + 1}" if x.shape[1] > 1 else "")
                style = dict(color=_COLOURS[name], lw=1.4 if name == "qp" else 1.1,
                             ls="-" if c == 0 else ":")
                if key == "y":
                    ax.plot(t, x[:, c], label=lab, **style)
                else:
                    ax.step(t, x[:, c], where="post", label=lab, **style)
        if key == "y":
            sp = _arr(doc["setpoint"])
            for c in range(sp.shape[1]):
                ax.step(t, sp[:, c], where="post", color="0.35", lw=0.9, ls="--",
                        label="setpoint" if c == 0 else None)
        b = doc["bounds"][key]
        width = _arr(doc["qp"][key]).shape[1]
        lo, hi = _chan(b["lo"], width), _chan(b["hi"], width)
        drawn = False
        for v in np.concatenate([lo, hi]):
            if np.isfinite(v):
                ax.axhline(v, color="k", lw=0.8, ls="-.", alpha=0.6,
                           label=None if drawn else "bound")
                drawn = True
        ax.set_ylabel(key)
        ax.set_title(title, fontsize=9, loc="left")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", ncol=2)
    axes[-1].set_xlabel("time")
    fig.suptitle("MPC-QP vs MPC-LP", fontsize=11)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _fmt(v: Any) -> str:
    if v is None:
        return "none"
    if isinstance(v, dict) and set(v) >= {"stable", "marginal", "unstable"}:
        return f"{v['stable']} stable, {v['marginal']} marginal, {v['unstable']} unstable"
    if isinstance(v, list):
        return ", ".join(_fmt(x) for x in v)
    return format_value(v)


_METRIC_LABELS = {
    "ise": "ise", "overshoot": "overshoot (fraction of the setpoint change)",
    "settling_time": "settling time (2 % band)", "input_tv": "input total variation",
    "tail_mean_abs_du": "mean |du| over the last half", "time_at_bound": "time at a du / u bound",
    "chattering": "input chatters after the output settled",
}


def _metric_rows(metrics: dict) -> list[tuple[str, str, str]]:
    """One row per measure of summary.metrics: both values, the better named, a missing value
    shown with its reason."""
    rows = []
    for key, label in _METRIC_LABELS.items():
        m = metrics.get(key)
        if not m:
            continue

        def cell(name: str, m=m, key=key) -> str:
            v = m.get(name)
            if v is None:
                return f"none: {m.get('reason') or 'not defined'}"
            text = ("yes" if v else "no") if key == "chattering" else format_value(v)
            if m.get("better") == name:
                text += " (better)"
            return text
        lab = label + (" (tie)" if m.get("better") == "tie" else "")
        rows.append((lab, cell("qp"), cell("lp")))
    return rows


def summary_rows(doc: dict[str, Any]) -> list[tuple[str, str, str]]:
    """``(quantity, QP, LP)`` rows of the summary table."""
    q, p, s = doc["qp"], doc["lp"], doc["summary"]
    rows = [
        ("solver plugin", q.get("plugin"), p.get("plugin")),
        ("iae", q["iae"], p["iae"]),
    ]
    rows += _metric_rows(s.get("metrics") or {})
    rows += [
        ("max_violation", q["max_violation"], p["max_violation"]),
        ("worst violated signal", q["violation"]["worst"], p["violation"]["worst"]),
        ("mean solve time per step [s]", q["solve_time"]["mean"], p["solve_time"]["mean"]),
        ("max solve time per step [s]", q["solve_time"]["max"], p["solve_time"]["max"]),
        ("steps optimal / softened / infeasible / failed",
         "/".join(str(q["status_counts"][k]) for k in ("optimal", "softened", "infeasible",
                                                       "failed")),
         "/".join(str(p["status_counts"][k]) for k in ("optimal", "softened", "infeasible",
                                                       "failed"))),
        ("distinct non-empty active sets visited", q["active"]["distinct_sets"],
         p["active"]["distinct_sets"]),
    ]
    unc = s["qp"]["unconstrained"]
    lp = s["lp"]
    wl = s.get("whole_loop") or {}
    if wl.get("status") == "done":
        rows.append(("whole loop (true plant + observer + MPC), spectral radius",
                     f"{_fmt(wl['spectral_radius'])} ({wl['verdict']})",
                     f"{_fmt(wl['spectral_radius'])} ({wl['verdict']})"))
    elif wl:
        rows.append(("whole loop (true plant + observer + MPC)",
                     f"not decided: {wl.get('reason')}", f"not decided: {wl.get('reason')}"))
    rows.append(("unconstrained spectral radius (exact, controller on its model)",
                 f"{_fmt(unc['spectral_radius'])} ({unc.get('model_verdict', unc['verdict'])})",
                 _fmt(lp.get("unconstrained_rho"))))
    if unc.get("verdict") is None and unc.get("verdict_reason"):
        rows.append(("unconstrained design", unc["verdict_reason"], QP_ONLY))
    con = s["qp"]["constrained"]
    if con.get("status") == "done":
        rows.append(("full-rank active structures (two-sided)", _fmt(con["counts"]), QP_ONLY))
        rows.append(("full-rank active sets (one-sided)", _fmt(con["counts_one_sided"]), QP_ONLY))
        real = con["realizable"]
        if real.get("counts") is not None:
            rows.append((f"realizable one-sided sets ({real['space']} space, {real['status']})",
                         f"{real['realizable']} of {real['checked']}: "
                         f"{_fmt(real['counts'])}", QP_ONLY))
        else:
            rows.append(("realizable one-sided sets", f"skipped: {real.get('reason')}", QP_ONLY))
        if con.get("visited"):
            v = con["visited"]
            rows.append(("active sets the QP loop visited",
                         f"{v['distinct_nonempty_sets']} ({v['degenerate']} degenerate): "
                         f"{_fmt(v['verdicts'])}", QP_ONLY))
    else:
        rows.append(("active-set enumeration", f"skipped: {con.get('reason')}", QP_ONLY))
    rows += _graph_rows(con.get("graph"))
    if lp.get("status") == "done":
        counts = {k: lp[k] for k in ("stable", "marginal", "unstable")}
        rows.append(("LP vertex selections", LP_ONLY,
                     f"{lp['selections']}: {_fmt(counts)}; worst {_fmt(lp['worst'])} "
                     f"rho {_fmt(lp['max_rho'])}"))
    else:
        rows.append(("LP vertex selections", LP_ONLY, f"skipped: {lp.get('reason')}"))
    label = "stability verdict (realizable sets / selections)"
    if "verdict_reason" in con:
        label = ("stability verdict, whole loop first (on the model alone: "
                 f"{_fmt(con.get('model_verdict'))} / "
                 f"{_fmt(lp.get('model_verdict', lp.get('verdict')))})")
    rows.append((label, _verdict_cell(con), _verdict_cell(lp)))
    return [(a, _fmt(b) if not isinstance(b, str) else b,
             _fmt(c) if not isinstance(c, str) else c) for a, b, c in rows]


def _graph_rows(g: dict | None) -> list[tuple[str, str, str]]:
    """Rows of the region graph (``summary.qp.constrained.graph``, the review's
    ``constrained_stability`` basis); a skipped or missing exploration shows its reason."""
    label = "critical regions explored as a graph"
    if g is None:
        return [(label, "not computed: no region graph in this compare.json", QP_ONLY)]
    if g.get("status") == "skipped":
        return [(label, f"skipped: {g.get('reason')}", QP_ONLY)]
    n = g["counts"]
    where = (f"{g['space']} space, {g['setpoint']} setpoint, box {_fmt(g['box'])}; "
             f"{g['status']}, budget {g.get('lp_budget')} LPs")
    cell = (f"{g['regions']} regions ({g['sets']} active sets): {n['stable']} stable, "
            f"{n['marginal']} marginal, {n['unstable']} unstable")
    if g["status"] == "partial":
        cell += f"; partial: {g.get('reason')}"
    return [(f"{label} ({where})", cell, QP_ONLY),
            ("switched loop (region graph)", g.get("switched_loop") or "not stated", QP_ONLY),
            ("constrained_stability (as in review)",
             f"{g['check']['status']}" if g.get("check") else "not decided", QP_ONLY)]


def _verdict_cell(part: dict) -> str:
    """A stability verdict, or why there is none (never a bare '-')."""
    v = part.get("verdict")
    if v is not None:
        return str(v)
    real = part.get("realizable") or {}
    why = (part.get("verdict_reason") or part.get("reason") or real.get("reason")
           or ("realizability " + str(real.get("status"))
               if real.get("status") not in (None, "done") else None)
           or "no verdict was computed")
    return f"not decided: {why}"


def render_compare_html(doc: dict[str, Any], title: str | None = None) -> str:
    """Self-contained HTML page of a compare document (figure embedded as base64 PNG).

    Parameters
    ----------
    doc : dict
        JSON-ready compare document.
    title : str, optional
        Page title (default: from ``doc["source"]``).

    Returns
    -------
    str
    """
    title = title or f"MPC-QP vs MPC-LP: {doc.get('source', 'PLANT.toml')}"
    tr = doc["summary"]["tracking"]
    rows = "".join(
        f"<tr><td>{_e(a)}</td><td class=\"num\">{_e(b)}</td><td class=\"num\">{_e(c)}</td></tr>"
        for a, b, c in summary_rows(doc))
    settings = "".join(f"<tr><th>{_e(k)}</th><td>{_e(_fmt(v))}</td></tr>"
                       for k, v in doc.get("settings", {}).items())
    defs = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>"
                   for k, v in doc.get("definitions", {}).items())
    summary_json = json.dumps(doc["summary"], indent=2, allow_nan=False, ensure_ascii=False)
    return page(title, [
        f"<h1>{_e(title)}</h1>\n"
        f"<p class=\"meta\">One MPCSpec, the same dual model, the same true plant; "
        f"runtime {_e(_fmt(doc.get('runtime_s')))} s.</p>\n"
        f"<p><strong>{_e(tr['detail'])}</strong></p>\n"
        + (f"<p class=\"meta\">{_e(tr['metrics_detail'])}</p>\n" if tr.get("metrics_detail")
           else "")
        +
        "<h2>Trajectories</h2>\n"
        + png_figure(compare_figure(doc), "y, u, du of MPC-QP and MPC-LP",
                     "Solid blue: MPC-QP; red: MPC-LP; dashed grey: setpoint; dash-dot "
                     "black: bounds.", full=True) + "\n"
        "<h2>Summary</h2>\n"
        f"<table><tr><th>quantity</th><th>MPC-QP</th><th>MPC-LP</th></tr>{rows}</table>\n"
        "<h2>Settings</h2>\n"
        f"<table>{settings}</table>\n"
        "<h2>Definitions</h2>\n"
        f"<table>{defs}</table>\n"
        "<details><summary>summary as JSON</summary>"
        f"<pre>{_e(summary_json)}</pre></details>"
    ])


def render_compare_text(doc: dict[str, Any]) -> str:
    """Plain-text summary of a compare document (the table of :func:`summary_rows`)."""
    rows = summary_rows(doc)
    short = [r for r in rows if len(r[1]) <= 24 and len(r[2]) <= 24]
    w0 = max(len(r[0]) for r in rows)
    lines = ["size guard: " + g["reason"] + (f" -> {g['advice']}" if g.get("advice") else "")
             for g in doc.get("size_guard") or [] if g.get("decision") == "skip"]
    lines.append(f"{'quantity'.ljust(w0)}  {'MPC-QP'.ljust(24)}  MPC-LP")
    for a, b, c in rows:
        if (a, b, c) in short:
            lines.append(f"{a.ljust(w0)}  {b.ljust(24)}  {c}")
        else:
            lines.append(f"{a}:")
            if b != LP_ONLY:
                lines.append(f"    MPC-QP: {b}")
            if c != QP_ONLY:
                lines.append(f"    MPC-LP: {c}")
    lines.append("")
    tr = doc["summary"]["tracking"]
    lines.append(tr["detail"])
    if tr.get("metrics_detail"):
        lines.append("better on each: " + tr["metrics_detail"])
    return "\n".join(lines) + "\n"
