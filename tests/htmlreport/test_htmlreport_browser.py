"""The report in a real browser: headless Chromium driven by Playwright (the system's Chromium).

Each page the tests generate loads with no console error, draws its plots and rows, answers a click
(a table row, a map point: with the mouse, at the point's pixels), and leaves a screenshot for a
person to look at (in ``$QPSTEER_SCREENSHOTS`` if set, else the test's temporary folder).

Chromium: Debian's ``chromium`` package (``apt-get install chromium``), or any Chromium or Chrome
named by ``$QPSTEER_CHROMIUM``. Without one the tests skip and say so; ``.ci/run`` installs it and
sets ``QPSTEER_REQUIRE_BROWSER=1``, under which a missing browser fails instead.
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from qpsteer.htmlreport import write_report
from qpsteer.htmlreport.atlas import atlas_section
from qpsteer.htmlreport.runs import runs_section
from qpsteer.htmlreport.sweeps import sweeps_section

pytestmark = pytest.mark.slow

#: Chromium's flags on a machine with no network and no GPU (background connections refused).
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
HOW = (
    "install Chromium (Debian: apt-get install chromium) or set QPSTEER_CHROMIUM to a Chromium or "
    "Chrome executable; .ci/run installs it"
)


def _missing(why: str) -> None:
    if os.environ.get("QPSTEER_REQUIRE_BROWSER") == "1":
        pytest.fail(f"the browser tests must run here (QPSTEER_REQUIRE_BROWSER=1): {why}")
    pytest.skip(f"{why}: {HOW}")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("playwright is not installed (pip install -e '.[test]')")
    exe = os.environ.get("QPSTEER_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not exe:
        _missing("no Chromium found")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=FLAGS)
        yield b
        b.close()


class Page:
    """A loaded report page with the console errors it logged."""

    def __init__(self, browser: Any, path: Path) -> None:
        self.page = browser.new_page(viewport={"width": 1400, "height": 1000})
        self.errors: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"uncaught: {e}"))
        self.page.goto(path.as_uri())
        self.page.wait_for_selector("body[data-ready=true]", timeout=60_000)

    def plots(self) -> int:
        return int(self.page.locator(".js-plotly-plot").count())

    def traces(self, div: str) -> list[str]:
        return list(self.page.evaluate(f"document.getElementById('{div}').data.map(t => t.name || '')"))

    def screenshot(self, name: str, fallback: Path) -> Path:
        folder = Path(os.environ.get("QPSTEER_SCREENSHOTS") or fallback)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{name}.png"
        self.page.screenshot(path=str(path), full_page=True)
        assert path.stat().st_size > 10_000
        return path


def test_runs_page(browser: Any, report_runs: Any, tmp_path: Path) -> None:
    page = Page(browser, write_report(tmp_path, [runs_section(report_runs)]))
    assert page.plots() == 2  # one overlay per maneuver
    rows = page.page.locator("table.runs tr.run")
    assert rows.count() == len(report_runs)
    laws = list(dict.fromkeys(page.traces("overlay-0")))
    assert laws[:3] == ["mp", "sr", "sr+null"]
    assert any(name.startswith("limit 2") for name in laws)
    assert page.page.locator("#run-detail").is_hidden()
    rows.nth(2).click()  # x_axis / sr+null
    page.page.wait_for_selector("#run-detail-plot.js-plotly-plot")
    assert page.page.locator("#run-detail-title").inner_text() == "x_axis / sr+null: success"
    assert [n for n in page.traces("run-detail-plot") if n.startswith("gimbal")] == [
        f"gimbal {i}" for i in (1, 2, 3, 4)
    ]
    # the legend toggles a law in all four panels at once
    entry = page.page.locator("#overlay-0 g.traces").filter(
        has=page.page.locator("text.legendtext", has_text=re.compile("^mp$"))
    )
    entry.locator("rect.legendtoggle").click()  # plotly acts after its double-click delay
    page.page.wait_for_function(
        "document.getElementById('overlay-0').data.filter(t => t.name === 'mp')"
        ".every(t => t.visible === 'legendonly')"
    )
    visible = page.page.evaluate(
        "document.getElementById('overlay-0').data.filter(t => t.name === 'sr').map(t => t.visible)"
    )
    assert "legendonly" not in visible
    page.screenshot("report_runs", tmp_path)
    assert not page.errors, page.errors


def test_atlas_page(browser: Any, failed_atlas: Any, tmp_path: Path) -> None:
    section = atlas_section(failed_atlas)
    page = Page(browser, write_report(tmp_path, [section]))
    assert page.plots() == 2
    names = page.traces("atlas-3d")
    kinds = [f"{t['kind']} ({t['count']:,})" for t in section.data["traces"]]
    assert names[: len(kinds)] == kinds and len(kinds) >= 2
    assert "start state" in names and any("CMG 4 locked" in n for n in names)
    before = page.page.evaluate("document.getElementById('atlas-cut').layout.title.text")
    page.page.select_option("#cut-axis", "0")
    page.page.locator("#cut-offset").fill("0.5")
    page.page.locator("#cut-offset").dispatch_event("input")
    after = page.page.evaluate("document.getElementById('atlas-cut').layout.title.text")
    assert before == "Cut: h_z = 0.000 ± 0.03 N m s" and after.startswith("Cut: h_x = 0.5")
    page.screenshot("report_atlas", tmp_path)
    assert not page.errors, page.errors


def _click_point(page: Page, group: int, direction: int) -> None:
    """A real mouse click at the pixels of a map point (the first panel's)."""
    xy = page.page.evaluate(
        """([g, d]) => {
            const gd = document.getElementById('sweep-map'), L = gd._fullLayout;
            const s = DATA.sweeps, box = gd.getBoundingClientRect();
            return [box.left + L.xaxis._offset + L.xaxis.l2p(s.x[d]),
                    box.top + L.yaxis._offset + L.yaxis.l2p(s.y[d])];
        }""",
        [group, direction],
    )
    page.page.mouse.move(xy[0], xy[1])
    page.page.wait_for_timeout(300)
    page.page.mouse.click(xy[0], xy[1])


def test_sweep_page_click_shows_the_case(browser: Any, small_sweep: Any, tmp_path: Path) -> None:
    spec, table, _ = small_sweep
    section = sweeps_section(spec, table)
    page = Page(browser, write_report(tmp_path, [section]))
    assert page.plots() == 1
    assert page.page.locator("table.ranking tbody tr").count() == 2
    ids = section.data["maps"][0]["cases"]["id"]
    recorded = next(d for d, c in enumerate(ids) if c in section.data["histories"])
    missing = next(d for d, c in enumerate(ids) if c not in section.data["histories"])
    page.page.locator("#sweep-map").scroll_into_view_if_needed()

    _click_point(page, 0, recorded)
    page.page.wait_for_selector("#sweep-case-plot.js-plotly-plot", state="attached")
    assert page.page.locator("#sweep-case-title").inner_text() == f"case {ids[recorded]}"
    assert [n for n in page.traces("sweep-case-plot") if n.startswith("gimbal")] == [
        "gimbal 1",
        "gimbal 2",
        "gimbal 3",
    ]
    page.screenshot("report_sweep_case", tmp_path)

    page.page.locator("#sweep-map").scroll_into_view_if_needed()
    _click_point(page, 0, missing)
    title = f"case {ids[missing]}"
    page.page.wait_for_function(f"document.getElementById('sweep-case-title').textContent === '{title}'")
    command = page.page.locator("#sweep-case-info code.command").inner_text()
    assert command == section.data["command"] + ids[missing]
    # the other law, all laws side by side
    page.page.locator("#map-all").check()
    page.page.wait_for_function("document.getElementById('sweep-map').data.length === 6")
    page.screenshot("report_sweep", tmp_path)
    assert not page.errors, page.errors
