"""The HTML report of a 2000-direction sweep: page size, time to write it, time to draw it in Chromium.

Usage: ``python benchmarks/bench_report.py [--spec paper_2000] [--repeat R] [--quiet]``. Runs the
sweep once (not timed), then R times: builds the Sweeps section and writes ``report.html``
(:func:`qpsteer.sweep.runner.run_sweep` does this after the figures), and loads the page in headless
Chromium (Playwright, the system's browser) until its plots are drawn (``body[data-ready]``), then
switches the map to every law side by side. Prints markdown: the page's size and the median and
p99 of each time, with the baseline measured in the same run: the sweep's PNG figures
(``qpsteer.sweep.figures.write_figures``), which the report sits beside.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip


def _stats(values: list[float]) -> tuple[float, float]:
    return statistics.median(values), float(np.percentile(values, 99))


def tables(spec_name: str = "paper_2000", repeat: int = 5, progress: bool = False) -> list[str]:
    """The benchmark's table as markdown lines (timings "this machine"; ``repeat=0``: rows only)."""
    import qpsteer.sweep as sweep
    from qpsteer.htmlreport import write_report
    from qpsteer.htmlreport.sweeps import sweeps_section
    from qpsteer.sweep.figures import write_figures

    spec = sweep.load_spec(spec_name)
    build: list[float] = []
    draw: list[float] = []
    draw_all: list[float] = []
    figures: list[float] = []
    size = float("nan")
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None  # type: ignore[assignment]
    if repeat:
        table = sweep.run(spec, progress=progress)
        folder = Path(tempfile.mkdtemp(prefix="bench_report_"))
        browser_ctx = sync_playwright() if (sync_playwright is not None and exe) else None
        p = browser_ctx.__enter__() if browser_ctx is not None else None
        browser = p.chromium.launch(executable_path=exe, args=FLAGS) if p is not None else None
        try:
            for _ in range(repeat):
                t0 = time.perf_counter()
                page_path = write_report(folder, [sweeps_section(spec, table)])
                build.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                write_figures(folder, spec, table)
                figures.append(time.perf_counter() - t0)
                if browser is not None:
                    page = browser.new_page(viewport={"width": 1400, "height": 1000})
                    t0 = time.perf_counter()
                    page.goto(page_path.as_uri())
                    page.wait_for_selector("body[data-ready=true]", timeout=120_000)
                    draw.append(time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    page.locator("#map-all").check()
                    n = 3 * len(spec.groups)
                    page.wait_for_function(f"document.getElementById('sweep-map').data.length === {n}")
                    draw_all.append(time.perf_counter() - t0)
                    page.close()
            size = page_path.stat().st_size / 1e6
        finally:
            if browser is not None:
                browser.close()
            if browser_ctx is not None:
                browser_ctx.__exit__(None, None, None)
            shutil.rmtree(folder, ignore_errors=True)
    tm = "(this machine)"
    what = f"{spec.name}: {len(spec.directions):,} directions x {len(spec.groups)} laws"
    lines = [
        f"| step ({what}) | median s {tm} | p99 s {tm} | / PNG figures {tm} |",
        "|---|---:|---:|---:|",
    ]
    rows = [
        ("the sweep's PNG figures (baseline)", figures),
        ("write `report.html` (the Sweeps section)", build),
        ("Chromium: load until drawn", draw),
        ("Chromium: every law side by side", draw_all),
    ]
    base = statistics.median(figures) if figures else float("nan")
    for name, values in rows:
        if not values:
            lines.append(f"| {name} | - | - | - |")
            continue
        med, p99 = _stats(values)
        lines.append(f"| {name} | {med:.3f} | {p99:.3f} | {med / base:.2f} |")
    lines += ["", f"| page | MB {tm} |", "|---|---:|", f"| `report.html` | {size:.2f} |"]
    return lines


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default="paper_2000", help="sweep spec (default: paper_2000)")
    parser.add_argument("--repeat", type=int, default=5, help="repetitions (default: 5)")
    parser.add_argument("-q", "--quiet", action="store_true", help="the table only")
    args = parser.parse_args(argv)
    print("\n".join(tables(args.spec, args.repeat, progress=not args.quiet)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
