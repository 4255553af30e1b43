"""The HTML pages in a real browser: headless Chromium (Debian's ``chromium``) via Playwright.

Every page -- review.html (SISO with constraints, MIMO Wood & Berry), compare.html, the
report index (the committed one, and one rendered by the current code from the committed
``reports/records.json``, with every study's section) -- is loaded at 1024 and 1400 px:
no horizontal overflow (``document.scrollWidth <= innerWidth``, no table, figure, image or
pre block past the right edge), every image loads, nothing is logged as an error.

``.ci/run`` installs Chromium when it is missing and sets ``WORKBENCH_REQUIRE_BROWSER=1``:
then a browser that is missing or cannot be started *fails* the tests; elsewhere they skip.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = (shutil.which("chromium") or shutil.which("chromium-browser")
            or next((p for p in ("/usr/bin/chromium", "/usr/bin/chromium-browser")
                     if os.access(p, os.X_OK)), None))
REQUIRED = os.environ.get("WORKBENCH_REQUIRE_BROWSER") == "1"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
WIDTHS = (1024, 1400)


def _unavailable(reason: str) -> None:
    """Fail under WORKBENCH_REQUIRE_BROWSER=1, else skip."""
    if REQUIRED:
        pytest.fail(f"WORKBENCH_REQUIRE_BROWSER=1 but {reason}", pytrace=False)
    pytest.skip(reason)


def start_browser(p, executable: str | None):
    """Launch headless Chromium (``executable``); :func:`_unavailable` when it cannot start."""
    if executable is None:
        _unavailable("no chromium on PATH or in /usr/bin")
    try:
        return p.chromium.launch(executable_path=executable, args=ARGS)
    except Exception as exc:  # playwright raises its own Error types
        _unavailable(f"chromium ({executable}) could not be started: "
                     f"{' '.join(str(exc).split())[:300]}")


@pytest.fixture(scope="module")
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        _unavailable(f"playwright is not installed ({exc})")
    with sync_playwright() as p:
        b = start_browser(p, CHROMIUM)
        yield b
        b.close()


OVERFLOW_JS = """() => {
  const w = window.innerWidth;
  const past = [];
  for (const el of document.querySelectorAll('table, figure, img, pre')) {
    const r = el.getBoundingClientRect();
    if (r.width > 0 && r.right > w + 0.5) {
      past.push(el.tagName.toLowerCase() + ' right=' + Math.round(r.right));
    }
  }
  return {scrollWidth: document.documentElement.scrollWidth, innerWidth: w, past: past};
}"""


def open_page(browser, path: Path, width: int = 1400) -> dict:
    """Load a local page at ``width`` px; its section ids, image states, errors, overflow."""
    page = browser.new_page(viewport={"width": width, "height": 900})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("requestfailed", lambda r: errors.append(f"request failed: {r.url}"))
    page.goto(path.resolve().as_uri())
    page.wait_for_load_state("load")
    out = {
        "sections": page.eval_on_selector_all("section[id]", "els => els.map(e => e.id)"),
        "images": page.eval_on_selector_all(
            "img", "els => els.map(e => [e.alt, e.complete && e.naturalWidth > 0])"),
        "title": page.title(),
        "errors": errors,
        "overflow": page.evaluate(OVERFLOW_JS),
    }
    page.close()
    return out


def assert_fits(got: dict) -> None:
    ov = got["overflow"]
    assert ov["scrollWidth"] <= ov["innerWidth"], ov
    assert ov["past"] == [], ov


@pytest.fixture(scope="module")
def pages(tmp_path_factory) -> dict[str, Path]:
    """review.html (compare.toml, woodberry.toml), compare.html, and the report index
    rendered by the current code from the committed records."""
    from workbench.app.cli import main
    from workbench.app.report.render import render_html
    from workbench.app.report.stored import load_studies

    tmp = tmp_path_factory.mktemp("pages")
    out = {}
    for name in ("compare", "woodberry"):
        assert main(["review", str(ROOT / "examples" / f"{name}.toml"), "--quiet",
                     "--out", str(tmp / f"review-{name}")]) == 0
        out[f"review-{name}"] = tmp / f"review-{name}" / "review.html"
    assert main(["compare", str(ROOT / "examples" / "compare.toml"), "--quiet",
                 "--out", str(tmp / "compare")]) == 0
    out["compare"] = tmp / "compare" / "compare.html"
    studies = load_studies(ROOT / "reports")
    assert studies, "no committed report under reports/"
    index = tmp / "index.html"
    index.write_text(render_html(studies), encoding="utf-8")
    out["index"] = index
    return out


def test_report_index_has_every_study_and_loads_every_figure(browser):
    index = ROOT / "reports" / "index.html"
    results = json.loads((ROOT / "reports" / "results.json").read_text())
    got = open_page(browser, index)
    want = {s["id"] for s in results["studies"]}
    assert want <= set(got["sections"]), sorted(want - set(got["sections"]))
    n_fig = sum(len(s.get("figures", [])) for s in results["studies"])
    assert len(got["images"]) >= n_fig > 0
    assert all(ok for _, ok in got["images"]), [a for a, ok in got["images"] if not ok]
    assert got["errors"] == []


def test_a_broken_image_is_detected(browser, tmp_path):
    """The check can fail: a page with a missing figure is reported."""
    page = tmp_path / "broken.html"
    page.write_text('<html><body><section id="x"><img alt="gone" src="nope.png">'
                    "</section></body></html>")
    got = open_page(browser, page)
    assert got["sections"] == ["x"]
    assert got["images"] == [["gone", False]]
    assert any("nope.png" in e for e in got["errors"])


def test_an_overflowing_page_is_detected(browser, tmp_path):
    """The overflow check can fail: an unbreakable wide table is past the edge."""
    page = tmp_path / "wide.html"
    page.write_text("<html><body><table><tr><td style='white-space:nowrap'>"
                    + "x" * 400 + "</td></tr></table></body></html>")
    got = open_page(browser, page, width=1024)
    assert got["overflow"]["scrollWidth"] > 1024
    assert got["overflow"]["past"]


@pytest.mark.parametrize("width", WIDTHS)
@pytest.mark.parametrize("name", ["review-compare", "review-woodberry", "compare", "index"])
def test_every_page_fits_the_window(browser, pages, name, width):
    got = open_page(browser, pages[name], width=width)
    assert_fits(got)
    assert got["images"] and all(ok for _, ok in got["images"])
    assert got["errors"] == []
    if name.startswith("review"):
        assert {"checks", "plant", "design", "poles", "figures"} <= set(got["sections"])
    if name == "index":
        results = json.loads((ROOT / "reports" / "results.json").read_text())
        want = {s["id"] for s in results["studies"]}
        assert want <= set(got["sections"])


def test_browser_that_cannot_start_fails_when_required(monkeypatch):
    """WORKBENCH_REQUIRE_BROWSER=1 and a browser that does not start: a failure, not a skip."""
    import sys

    mod = sys.modules[__name__]
    monkeypatch.setattr(mod, "REQUIRED", True)

    class _Chromium:
        def launch(self, **kw):
            raise RuntimeError("cannot start")

    class _P:
        chromium = _Chromium()

    with pytest.raises(pytest.fail.Exception, match="could not be started"):
        start_browser(_P(), "/nonexistent/chromium")
    with pytest.raises(pytest.fail.Exception, match="no chromium"):
        start_browser(_P(), None)
    monkeypatch.setattr(mod, "REQUIRED", False)
    with pytest.raises(pytest.skip.Exception):
        start_browser(_P(), "/nonexistent/chromium")
