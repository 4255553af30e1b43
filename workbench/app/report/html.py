"""Shared pieces of the self-contained HTML pages (report, ``compare``, ``review``).

One stylesheet, one escaping rule, one way to embed a PNG (``data:`` URI, so a
page is a single file that loads without the network) and one page skeleton.
"""

from __future__ import annotations

import base64
import html
import os
import sys
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["CSS", "badge", "escape", "kv_table", "page", "png_figure", "table"]

CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto;
       max-width: 1200px; padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.7em; margin-bottom: 0.2em; overflow-wrap: anywhere; }
h2 { font-size: 1.3em; margin-top: 2.2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em;
     overflow-wrap: anywhere; }
h3 { font-size: 1.05em; margin-top: 1.4em; }
p, li, figcaption, summary { overflow-wrap: anywhere; }
table { border-collapse: collapse; margin: 0.6em 0 1em 0; font-size: 0.9em; max-width: 100%; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: left; vertical-align: top;
         overflow-wrap: anywhere; }
th { background: #f2f2f5; }
td.num { font-family: "SFMono-Regular", Consolas, monospace; text-align: right; }
td.id { font-family: "SFMono-Regular", Consolas, monospace; }
td.poles { font-family: "SFMono-Regular", Consolas, monospace; }
.status { font-weight: 600; white-space: nowrap; border-radius: 3px; padding: 0.05em 0.4em; }
.meta { color: #555; font-size: 0.92em; }
figure { margin: 1em 0; max-width: 100%; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; box-sizing: border-box; }
figure.full img { width: 100%; }
figcaption { color: #555; font-size: 0.9em; }
p.log { white-space: pre-wrap; }
pre { white-space: pre-wrap; overflow-wrap: anywhere; max-width: 100%; box-sizing: border-box; }
details { margin: 0.3em 0 0.8em 0; }
details pre { background: #f7f7f9; border: 1px solid #ddd; padding: 0.5em; font-size: 0.8em;
              max-height: 30em; overflow: auto; }
"""


def escape(text: Any) -> str:
    """HTML-escape ``str(text)`` (quotes included)."""
    return html.escape(str(text), quote=True)


def badge(text: str, colours: Mapping[str, tuple[str, str]]) -> str:
    """A coloured status label (``colours[text] = (background, foreground)``)."""
    bg, fg = colours.get(text, ("#eee", "#222"))
    return f'<span class="status" style="background:{bg};color:{fg}">{escape(text)}</span>'


def png_figure(data: bytes, alt: str, caption: str = "", full: bool = False) -> str:
    """``<figure>`` with the PNG embedded as a ``data:image/png;base64`` URI (``full``: drawn
    at the full column width; else at its own size, at most the column width)."""
    uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
    cap = f"<figcaption>{escape(caption)}</figcaption>" if caption else ""
    cls = ' class="full"' if full else ""
    return f'<figure{cls}><img alt="{escape(alt)}" src="{uri}">{cap}</figure>'


def table(header: Iterable[str], rows: Iterable[Iterable[Any]], raw: bool = False) -> str:
    """A table; cells are escaped unless ``raw`` (pre-rendered HTML)."""
    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{c if raw else escape(c)}</td>" for c in row) + "</tr>"
        for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def kv_table(pairs: Mapping[str, Any]) -> str:
    """Two-column ``key | value`` table."""
    body = "".join(f"<tr><th>{escape(k)}</th><td>{escape(v)}</td></tr>" for k, v in pairs.items())
    return f"<table>{body}</table>"


def page(title: str, body: Iterable[str]) -> str:
    """The document: doctype, UTF-8, viewport, the shared stylesheet, ``body`` parts."""
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        f"<title>{escape(title)}</title><style>{CSS}</style></head><body>\n"
        + "\n".join(body) + "\n</body></html>\n"
    )


def use_agg() -> None:
    """Select matplotlib's Agg backend unless the user chose one (MPLBACKEND / pyplot)."""
    if os.environ.get("MPLBACKEND") or "matplotlib.pyplot" in sys.modules:
        return
    import matplotlib

    matplotlib.use("Agg")

