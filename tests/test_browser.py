"""The HTML pages in a real browser: headless Chromium (Debian's ``chromium``) via Playwright.

``.ci/run`` installs Chromium when it is missing and sets ``WORKBENCH_REQUIRE_BROWSER=1``,
so in CI a missing browser is a failure; elsewhere the tests skip without one.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
REQUIRED = os.environ.get("WORKBENCH_REQUIRE_BROWSER") == "1"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

if CHROMIUM is None:
    if REQUIRED:
        raise RuntimeError("WORKBENCH_REQUIRE_BROWSER=1 but no chromium on PATH")
    pytest.skip("no chromium on PATH", allow_module_level=True)

playwright = pytest.importorskip("playwright.sync_api") if not REQUIRED else \
    __import__("playwright.sync_api", fromlist=["sync_playwright"])


@pytest.fixture(scope="module")
def browser():
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def open_page(browser, path: Path) -> dict:
    """Load a local page; return its section ids, image load states and logged errors."""
    page = browser.new_page()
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
    }
    page.close()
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


@pytest.mark.parametrize("command, page_name", [("review", "review.html"),
                                                ("compare", "compare.html")])
def test_review_and_compare_pages(browser, tmp_path, command, page_name):
    from workbench.cli import main

    out = tmp_path / command
    assert main([command, str(ROOT / "examples" / "compare.toml"), "--out", str(out)]) == 0
    got = open_page(browser, out / page_name)
    if command == "review":
        assert {"checks", "design", "poles", "figures"} <= set(got["sections"])
        assert len(got["images"]) >= 2      # pole map + constrained QP/LP runs
    else:
        assert len(got["images"]) >= 1
    assert all(ok for _, ok in got["images"])
    assert got["errors"] == []
