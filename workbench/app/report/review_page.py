"""Render a ``workbench review`` document as a self-contained HTML page.

Input is the JSON-ready review document (:func:`workbench.app.review.review_file`
after :func:`workbench.base.jsonify.to_json`).  The page has the checklist first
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

from workbench.app.report.compare_page import compare_figure
from workbench.app.report.html import badge, escape, kv_table, page, png_figure, table
from workbench.base.jsonify import format_value, from_json
from workbench.base.roots import single_linkage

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

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10.0, 4.4),
                                  gridspec_kw={"width_ratios": [1, 1.3]})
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
    mag = np.sort(np.abs(ex))[::-1]
    ax2.plot(np.arange(1, mag.size + 1), mag, "o", mfc="none", color="#1f5fa8", ms=4)
    ax2.axhline(1.0, color="k", lw=0.8, ls="--")
    ax2.set_xlabel("pole, by decreasing |z|")
    ax2.set_ylabel("|z| (exact)")
    ax2.set_title("exact pole magnitudes", fontsize=9)
    ax2.grid(alpha=0.3)
    return _png(fig)


def _simulation(sim: dict, mismatch: dict | None = None) -> bytes:
    import matplotlib.pyplot as plt

    t = np.asarray(from_json(sim["t"]), dtype=float)
    fig, axes = plt.subplots(2, 1, figsize=(10.0, 5.0), sharex=True)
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
    axes[0].set_title(simulation_title(sim, mismatch), fontsize=9)
    axes[-1].set_xlabel("time")
    return _png(fig)


def simulation_title(sim: dict, mismatch: dict | None) -> str:
    """Title of the unconstrained-run figure: what it ran against, and the [mismatch] only
    when the document has one (with its values)."""
    noisy = "noisy" in str(sim.get("plant", ""))
    head = ("unconstrained closed loop against the dual model (noisy step data)" if noisy
            else "unconstrained closed loop against the true plant")
    if mismatch:
        parts = []
        if mismatch.get("gain"):
            parts.append(f"gain {format_value(mismatch['gain'])}")
        if mismatch.get("delay"):
            parts.append(f"+{mismatch['delay']} samples dead time")
        head += f" ([mismatch]: {', '.join(parts) if parts else 'none'})"
    return head


def _fractional(fr: dict) -> bytes:
    import matplotlib.pyplot as plt

    a = np.asarray(from_json(fr["alpha"]), dtype=float)
    r = np.asarray(from_json(fr["spectral_radius"]), dtype=float)
    fig, ax = plt.subplots(figsize=(10.0, 3.8))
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
                     f"Unconstrained MPC against {against}.{warning}",
                     _simulation(sim, an.get("mismatch"))))
    if "constrained_simulation" in an:
        figs.append(("constrained MPC-QP and MPC-LP", "Constrained MPC-QP (blue) and MPC-LP "
                     f"(red) against the true plant; bounds dash-dot.{warning}",
                     compare_figure(an["constrained_simulation"])))
    if "fractional" in an:
        figs.append(("fractional horizon", "Exact spectral radius along alpha.",
                     _fractional(an["fractional"])))
    return figs


POLE_GROUP_RTOL = 1e-8
"""Exact poles within this relative distance (``|a - b| / max(1, |a|)``,
:func:`workbench.base.roots.single_linkage`) are one row of the pole table with their
multiplicity.  A display rule only: the verdicts use the poles themselves."""


def pole_groups(exact: Any) -> list[tuple[str, int, str]]:
    """``(value, multiplicity, |z|)`` rows of the exact poles, grouped (:data:`POLE_GROUP_RTOL`),
    largest |z| first."""

    z = _complex(exact)
    if not z.size:
        return []
    rows = []
    for g in single_linkage(z, POLE_GROUP_RTOL):
        v = complex(np.mean(z[list(g)]))
        # parts within the grouping tolerance of 0 are shown as 0 (display only)
        v = complex(0.0 if abs(v.real) <= POLE_GROUP_RTOL else v.real,
                    0.0 if abs(v.imag) <= POLE_GROUP_RTOL else v.imag)
        rows.append((abs(v), -v.imag, v, len(g)))
    rows.sort(key=lambda r: (-r[0], r[1]))
    return [(format_value(v if v.imag else v.real), m, format_value(a)) for a, _, v, m in rows]


def _poly(c: Any, var: str) -> str:
    """Coefficients (descending powers of ``var``; ``q^-1``: ascending powers) as text."""
    c = [float(x) for x in np.atleast_1d(np.asarray(from_json(c), dtype=float))]
    n = len(c) - 1
    terms = []
    for i, a in enumerate(c):
        if a == 0:
            continue
        p = i if var == "q^-1" else n - i
        mono = "" if p == 0 else (var if p == 1 else
                                  (f"q^-{p}" if var == "q^-1" else f"{var}^{p}"))
        coef = format_value(abs(a))
        body = coef if not mono else (mono if coef == "1" else f"{coef} {mono}")
        terms.append(("- " if a < 0 else "+ ") + body)
    if not terms:
        return "0"
    text = " ".join(terms)
    return text[2:] if text.startswith("+ ") else "-" + text[1:]


def transfer_function(num: Any, den: Any, delay: Any, kind: str) -> str:
    """One channel as text: ``num(s) / den(s) e^(-delay s)`` or in ``q^-1``."""
    var = "s" if kind == "tf" else "q^-1"
    text = f"({_poly(num, var)}) / ({_poly(den, var)})"
    d = from_json(delay)
    if d:
        text += f" e^(-{format_value(d)} s)" if kind == "tf" else f" q^-{d}"
    return text


def plant_section(plant: dict) -> str:
    """The plant: transfer functions, DC gain, dead times, sampling interval."""
    if not plant:
        return ""
    kind = plant.get("kind")
    rows = {"kind": kind, "Ts": _cell(plant.get("Ts")),
            "outputs x inputs": f"{plant.get('ny', 1)} x {plant.get('nu', 1)}"}
    parts = ['<section id="plant"><h2>Plant</h2>']
    if kind in ("tf", "dtf") and "num" in plant:
        rows["transfer function"] = transfer_function(plant["num"], plant["den"],
                                                      plant.get("delay", 0), kind)
        unit = "time units" if kind == "tf" else "samples"
        rows["dead time"] = f"{_cell(plant.get('delay', 0))} {unit}"
    elif kind == "step":
        step = from_json(plant.get("step")) or []
        rows["step data"] = f"{len(step)} coefficients S_1 .. S_N (measured)"
    rows["DC gain G(1)"] = _cell(plant.get("dcgain"))
    if plant.get("discrete_poles") is not None:
        rows["discrete poles (per channel)" if kind == "mimo" else "discrete poles"] = \
            _cell(plant["discrete_poles"])
    parts.append(kv_table(rows))
    if kind == "mimo" and "num" in plant:
        ck = plant.get("channel_kind", "tf")
        num, den = from_json(plant["num"]), from_json(plant["den"])
        delay = from_json(plant.get("delay", 0))
        ny, nu = len(num), len(num[0])
        grid = []
        for i in range(ny):
            row = [f"y{i + 1}"]
            for j in range(nu):
                d = delay[i][j] if isinstance(delay, list) else delay
                row.append(transfer_function(num[i][j], den[i][j], d, ck))
            grid.append(row)
        parts.append("<h3>Channels (input j to output i"
                     + (", dead times in time units" if ck == "tf" else ", dead times in "
                        "samples") + ")</h3>")
        parts.append(table(["", *(f"u{j + 1}" for j in range(nu))], grid))
    parts.append("</section>")
    return "\n".join(parts)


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
    pole_rows = pole_groups(poles.get("exact", []))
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
        plant_section(doc.get("plant") or {}),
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
        f"<p class=\"meta\">{sum(int(m) for _, m, _ in pole_rows)} exact poles in "
        f"{len(pole_rows)} distinct values (equal within {POLE_GROUP_RTOL:g} relative), by "
        "decreasing |z|.</p>",
        table(["exact pole", "multiplicity", "|z|"], pole_rows), "</section>",
        '<section id="figures"><h2>Figures</h2>',
    ]
    body += [png_figure(png, alt, cap, full=True) for alt, cap, png in review_figures(doc)]
    body.append("</section>")
    text = json.dumps(doc, indent=1, allow_nan=False, ensure_ascii=False)
    body.append(f'<section id="document"><h2>Review document</h2><details><summary>JSON '
                f"({len(text) // 1024} kB)</summary><pre>{escape(text)}</pre></details></section>")
    return page(title, body)
