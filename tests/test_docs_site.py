"""The docs site's hooks (``docs/_hooks.py``): docstring math renders as math, roles as code."""

from __future__ import annotations

import importlib.util

from conftest import ROOT


def _hooks():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "_hooks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


hooks = _hooks()


def test_docstring_math_becomes_arithmatex() -> None:
    """What mkdocstrings makes of ``:math:`w_i``` and ``.. math::`` is handed to MathJax."""
    html = (
        "<p>.. math::\n    P = J^T W J\n    \\qquad D = I</p>\n"
        "<p>weights :math:<code>w_i</code> and :func:<code>~qpsteer.qp.sr_terms</code></p>"
    )
    out = hooks.on_page_content(html, None, None, None)
    assert '<div class="arithmatex">\\[P = J^T W J\n    \\qquad D = I\\]</div>' in out
    assert '<span class="arithmatex">\\(w_i\\)</span>' in out
    assert "<code>qpsteer.qp.sr_terms</code>" in out
    assert ":math:" not in out and ":func:" not in out


def test_the_readme_links_become_site_links() -> None:
    class Page:
        class file:
            src_uri = "index.md"

    md = "[Laws](docs/laws.md) and [a file](problems/x_axis.toml)"
    out = hooks.on_page_markdown(md, Page, None, None)
    assert out == "[Laws](laws.md) and a file (`problems/x_axis.toml`)"
