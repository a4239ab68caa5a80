"""The report page: one HTML file, its data as JSON, plotly.js beside it (opens offline).

:func:`write_page` writes ``report.html`` into a folder, with ``plotly.min.js`` copied next to it
from the installed plotly package (once: a folder that has the same file keeps it). The page is
plain HTML with its data in one ``<script type="application/json">`` element and the code that draws
it (``report.js``, ``report.css`` of this package) inlined; plotly.js draws the figures (WebGL for
the large scatter plots). Nothing is fetched from the network.

Numbers are written rounded (:func:`rounded`), and non-finite values as ``null`` (JSON has no NaN).
"""

from __future__ import annotations

import html
import json
import math
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

import qpsteer
from qpsteer._validate import as_path
from qpsteer.errors import OptionalDependencyError

__all__ = ["PAGE", "PLOTLY_JS", "Section", "plotly_js_path", "rounded", "table_html", "write_page"]

#: The report's file name in its folder.
PAGE = "report.html"
#: plotly.js, copied beside the page.
PLOTLY_JS = "plotly.min.js"


@dataclass
class Section:
    """One part of the report: a heading, its HTML, and the data its code draws from.

    Attributes:
        key: ``"runs"``, ``"atlas"`` or ``"sweeps"``: the element id and the key of ``data``.
        title: The heading.
        body: The section's HTML (tables, plot containers).
        data: JSON-ready data for ``report.js`` (``DATA[key]``).
    """

    key: str
    title: str
    body: str
    data: dict[str, Any] = field(default_factory=dict)


def plotly_js_path() -> Path:
    """The installed plotly package's ``plotly.min.js``.

    Raises:
        OptionalDependencyError: plotly is not installed.
    """
    try:
        import plotly
    except ImportError as exc:  # pragma: no cover - plotly is a dependency
        raise OptionalDependencyError(
            "the HTML report needs plotly (pip install plotly); the PNG figures do not"
        ) from exc
    path = Path(plotly.__file__).parent / "package_data" / PLOTLY_JS
    if not path.is_file():  # pragma: no cover - a broken plotly installation
        raise OptionalDependencyError(f"plotly is installed but has no {PLOTLY_JS} at {path}")
    return path


def _round_one(v: float, digits: int) -> float | None:
    """``v`` to ``digits`` significant digits as its decimal string says (None if not finite)."""
    return float(f"{v:.{digits}g}") if math.isfinite(v) else None


def rounded(values: Any, digits: int = 5) -> Any:
    """``values`` (a number or array) as JSON-ready lists with ``digits`` significant digits; NaN -> None.

    Each number is ``float(f"{v:.{digits}g}")``, the double nearest to ``v`` written with ``digits``
    digits (so the page's JSON is short). Arrays are rounded in numpy: ``v`` scaled by a power of
    ten to ``digits`` integer digits, rounded to an integer and scaled back, each step exact or one
    correctly rounded operation; the few numbers where that could differ from the decimal string
    (within rounding error of a half, an exponent at a power of ten, beyond ``1e22``) are
    formatted one by one.
    """
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0:
        return _round_one(float(arr), digits)
    flat = arr.ravel()
    finite = np.isfinite(flat)
    out = np.where(finite, flat, 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        exponent = np.floor(np.log10(np.abs(out)))
        shift = np.where(out == 0.0, 0.0, digits - 1 - exponent)  # decimals kept
        ok = finite & (np.abs(shift) <= 22)
        shift = np.where(ok, shift, 0.0)
        power = 10.0 ** np.abs(shift)  # exact for |shift| <= 22
        scaled = np.where(shift >= 0, out * power, out / power)  # one rounding
        k = np.rint(scaled)
        near_half = np.abs(np.abs(scaled - k) - 0.5) <= 10.0**digits * 1e-15
        size = np.abs(k)
        ok &= ~near_half & ((size < 10.0**digits) & (size >= 10.0 ** (digits - 1)) | (out == 0.0))
        result = np.where(shift >= 0, k / power, k * power)  # one correctly rounded operation
    listed: list[Any] = result.tolist()
    for i in np.flatnonzero(~ok).tolist():
        listed[i] = _round_one(float(flat[i]), digits)
    if arr.ndim == 1:
        return listed
    return np.asarray(listed, dtype=object).reshape(arr.shape).tolist()


def table_html(
    headers: Sequence[str], rows: Sequence[Sequence[Any]], *, cls: str = "", row_attrs: Sequence[str] = ()
) -> str:
    """An HTML table; cells are escaped, ``row_attrs[i]`` is put in row i's ``<tr>`` as it is."""
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
    body = []
    for i, row in enumerate(rows):
        attrs = f" {row_attrs[i]}" if i < len(row_attrs) and row_attrs[i] else ""
        cells = "".join(f"<td>{html.escape(str(c))}</td>" for c in row)
        body.append(f"<tr{attrs}>{cells}</tr>")
    klass = f' class="{cls}"' if cls else ""
    return f"<table{klass}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _asset(name: str) -> str:
    return resources.files("qpsteer.htmlreport").joinpath(name).read_text(encoding="utf-8")


def write_page(out: str | Path, sections: Sequence[Section], title: str, subtitle: str = "") -> Path:
    """Write ``report.html`` (and ``plotly.min.js`` beside it) into ``out``; returns the page's path.

    Raises:
        OptionalDependencyError: plotly is not installed.
    """
    folder = as_path(out, "out")
    folder.mkdir(parents=True, exist_ok=True)
    source = plotly_js_path()
    target = folder / PLOTLY_JS
    if not target.is_file() or target.stat().st_size != source.stat().st_size:
        tmp = folder / f".{PLOTLY_JS}.tmp"
        shutil.copyfile(source, tmp)
        tmp.replace(target)
    data = {s.key: s.data for s in sections}
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    nav = " ".join(f'<a href="#{s.key}">{html.escape(s.title)}</a>' for s in sections)
    parts = "\n".join(
        f'<section id="{s.key}"><h2>{html.escape(s.title)}</h2>\n{s.body}\n</section>' for s in sections
    )
    page = f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title>
<style>
{_asset("report.css")}
</style>
<script src="{PLOTLY_JS}"></script>
</head>
<body>
<header>
<h1>{html.escape(title)}</h1>
<p class="subtitle">{html.escape(subtitle)} qpsteer {html.escape(qpsteer.__version__)}.</p>
<nav>{nav}</nav>
</header>
<main>
{parts}
</main>
<script id="report-data" type="application/json">{payload}</script>
<script>
{_asset("report.js")}
</script>
</body>
</html>
"""
    path = folder / PAGE
    tmp_page = folder / f".{PAGE}.tmp"
    tmp_page.write_text(page, encoding="utf-8")
    tmp_page.replace(path)
    return path
