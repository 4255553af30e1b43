"""Render a ``workbench review`` document as a self-contained HTML page.

Input is the JSON-ready review document (:func:`workbench.review.review_file`
after :func:`workbench.jsonify.to_json`).  The page has the checklist first
(pass / warn / fail / skipped -- not decided, with the reason --, the detail and, for
every non-pass, one line on what to do), then the design, the closed-loop pole map (exact
beside naive), the simulations and, when present, the constrained MPC-QP / MPC-LP runs and the
fractional-horizon radius curve; the whole document is in a collapsible JSON
block at the end.  Figures are embedded PNGs; nothing is fetched.
"""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np

from workbench.jsonify import format_value, from_json
from workbench.report.html import badge, escape, kv_table, page, png_figure, table

__all__ = ["CHECK_COLOURS", "render_review_html", "review_figures"]

CHECK_COLOURS = {
    "pass": ("#d7f0dc", "#1e6b34"),
    "warn": ("#fff1c2", "#7a5a00"),
    "fail": ("#f9d3d3", "#8a1c1c"),
    "skipped": ("#e4e7eb", "#3d4752"),
}
"""Background / text colour of each check status."""


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def _complex(v: Any) -> np.ndarray:
    return np.asarray(from_json(v), dtype=complex).ravel()


def _pole_map(poles: dict) -> bytes:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.6, 4.4))
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8)
    nv, ex = _complex(poles["naive"]), _complex(poles["exact"])
    ax.plot(nv.real, nv.imag, "x", color="#c0392b", ms=6, label="naive eigvals")
    ax.plot(ex.real, ex.imag, "o", mfc="none", color="#1f5fa8", ms=8, label="exact")
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title("closed-loop poles of Phi - theta K_mpc", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return _png(fig)


def _simulation(sim: dict) -> bytes:
    import matplotlib.pyplot as plt

    t = np.asarray(from_json(sim["t"]), dtype=float)
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.0), sharex=True)
    for ax, key in zip(axes, ("y", "u"), strict=True):
        x = np.asarray(from_json(sim[key]), dtype=float)
        x = x[:, None] if x.ndim == 1 else x
        for c in range(x.shape[1]):
            ax.step(t, x[:, c], where="post", lw=1.2, label=f"{key}{c + 1}")
        if key == "y":
            sp = np.asarray(from_json(sim["setpoint"]), dtype=float)
            sp = sp[:, None] if sp.ndim == 1 else sp
            for c in range(sp.shape[1]):
                ax.step(t, sp[:, c], where="post", color="0.4", ls="--", lw=0.8)
        ax.set_ylabel(key)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title("unconstrained closed loop against the true plant (with [mismatch])",
                      fontsize=9)
    axes[-1].set_xlabel("time")
    return _png(fig)


def _fractional(fr: dict) -> bytes:
    import matplotlib.pyplot as plt

    a = np.asarray(from_json(fr["alpha"]), dtype=float)
    r = np.asarray(from_json(fr["spectral_radius"]), dtype=float)
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    ax.plot(a, r, "o-", ms=3, lw=1.2)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    am = from_json(fr.get("alpha_max_exact"))
    if am is not None and np.isfinite(am) and am <= a[-1]:
        ax.axvline(am, color="#c0392b", lw=0.9, ls=":", label=f"exact alpha_max {am:.4g}")
        ax.legend(fontsize=7)
    ax.set_xlabel("alpha")
    ax.set_ylabel("exact spectral radius")
    ax.set_title("fractional horizon: K0 + alpha (K1 - K0)", fontsize=9)
    ax.grid(alpha=0.3)
    return _png(fig)


def review_figures(doc: dict[str, Any]) -> list[tuple[str, str, bytes]]:
    """``(alt, caption, png)`` for every figure the page shows."""
    from workbench.report.compare_page import compare_figure

    an = doc.get("analyses", {})
    figs = []
    if {"exact", "naive"} <= set(an.get("poles", {})):
        figs.append(("pole map", "Exact closed-loop poles (circles) and numpy eigvals "
                     "(crosses).", _pole_map(an["poles"])))
    wl = an.get("whole_loop") or {}
    warning = (f" Not a verdict: the whole loop is internally unstable (rho = "
               f"{wl['spectral_radius']:.4g}); a run this short need not show the divergence."
               if wl.get("verdict") == "unstable" else "")
    sim = an.get("simulation")
    if sim and sim.get("status") != "skipped":
        against = ("the dual model (noisy step data are not replayed)"
                   if "noisy" in str(sim.get("plant", "")) else "the true plant")
        figs.append(("unconstrained simulation",
                     f"Unconstrained MPC against {against}.{warning}", _simulation(sim)))
    if "constrained_simulation" in an:
        figs.append(("constrained MPC-QP and MPC-LP", "Constrained MPC-QP (blue) and MPC-LP "
                     f"(red) against the true plant; bounds dash-dot.{warning}",
                     compare_figure(an["constrained_simulation"])))
    if "fractional" in an:
        figs.append(("fractional horizon", "Exact spectral radius along alpha.",
                     _fractional(an["fractional"])))
    return figs


def _cell(v: Any) -> str:
    return format_value(from_json(v)) if not isinstance(v, str) else v


def render_review_html(doc: dict[str, Any], title: str | None = None) -> str:
    """Self-contained HTML page of a review document (module docstring).

    Parameters
    ----------
    doc : dict
        JSON-ready review document.
    title : str, optional
        Page title (default: from ``doc["source"]``).

    Returns
    -------
    str
    """
    title = title or f"Design review: {doc.get('source', 'PLANT.toml')}"
    checks = doc.get("checks", [])
    counts = {s: sum(1 for c in checks if isinstance(c, dict) and c.get("status") == s)
              for s in (*CHECK_COLOURS, "skipped")}
    overall = doc.get("verdict") or {}
    rows = [[escape(c.get("id", "?")), badge(str(c.get("status", "?")), CHECK_COLOURS),
             escape(c.get("detail", "")), escape(c.get("advice", ""))]
            for c in checks if isinstance(c, dict)]
    ctrl = doc.get("controller", {})
    model = doc.get("model", {})
    poles = doc.get("analyses", {}).get("poles", {})
    pole_rows = [[format_value(p)] for p in from_json(poles.get("exact", []))][:40]
    body = [
        f"<h1>{escape(title)}</h1>",
        (f'<p class="verdict">Overall verdict: '
         f'{badge(str(overall["status"]), CHECK_COLOURS)} {escape(str(overall["reason"]))}'
         "</p>" if overall.get("status") else ""),
        f'<p class="meta">{counts["pass"]} pass, {counts["warn"]} warn, {counts["fail"]} fail, '
        f'{counts["skipped"]} skipped (not decided). '
        "Poles are exact (orthonormal Krylov split, explicit tolerance); numpy eigvals are "
        "shown beside them.</p>",
        '<section id="checks"><h2>Checklist</h2>',
        table(["check", "status", "detail", "what to do"], rows, raw=True), "</section>",
        '<section id="design"><h2>Design</h2>',
        "<h3>Model</h3>", kv_table({k: _cell(v) for k, v in model.items()
                                    if k in ("n", "variant", "d", "nx", "slow", "slow_poles")}),
        "<h3>Controller</h3>", kv_table({k: _cell(v) for k, v in ctrl.items()
                                         if k in ("P", "M", "lam", "gamma_y", "gamma_s", "K",
                                                  "solve", "rank", "numerical_rank",
                                                  "rank_rtol")}),
        "</section>",
        '<section id="poles"><h2>Closed-loop poles</h2>',
        kv_table({label: _cell(poles[key]) for label, key in (
            ("spectral radius (exact)", "spectral_radius"),
            ("spectral radius (naive)", "spectral_radius_naive"), ("verdict", "verdict"),
            ("Krylov tolerance", "krylov_tol")) if key in poles}),
        table(["exact pole"], pole_rows), "</section>",
        '<section id="figures"><h2>Figures</h2>',
    ]
    body += [png_figure(png, alt, cap) for alt, cap, png in review_figures(doc)]
    body.append("</section>")
    text = json.dumps(doc, indent=1, allow_nan=False, ensure_ascii=False)
    body.append(f'<section id="document"><h2>Review document</h2><details><summary>JSON '
                f"({len(text) // 1024} kB)</summary><pre>{escape(text)}</pre></details></section>")
    return page(title, body)
