"""The docs site's hooks (``docs/_hooks.py``): docstring math renders as math, roles as code."""

from __future__ import annotations

import importlib.util

import pytest
from conftest import ROOT


def _hooks():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "_hooks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


hooks = _hooks()


def test_math_becomes_mathml_at_build_time() -> None:
    """Docstring math (``:math:`w_i```, ``.. math::``) and the pages' arithmatex become MathML."""
    html = (
        "<p>.. math::\n    P = J^T W J\n    \\qquad D = I</p>\n"
        "<p>weights :math:<code>w_i</code> and :func:<code>~qpsteer.qp.sr_terms</code></p>\n"
        '<p>with <span class="arithmatex">\\(x &lt; 2\\)</span></p>\n'
        '<div class="arithmatex">\\[\\min_x \\tfrac12 x^T P x\\]</div>'
    )
    out = hooks.on_page_content(html, None, None, None)
    assert out.count('<math xmlns="http://www.w3.org/1998/Math/MathML" display="block">') == 2
    assert out.count('display="inline"') == 2
    assert "<msup><mi>J</mi><mi>T</mi></msup>" in out and "<msub><mi>w</mi><mi>i</mi></msub>" in out
    assert "<mo>&#x0003C;</mo>" in out  # the escaped < is a less-than sign, not markup
    assert "<code>qpsteer.qp.sr_terms</code>" in out
    assert "arithmatex" not in out and ":math:" not in out and ":func:" not in out


def test_math_that_cannot_be_converted_names_the_page() -> None:
    class Page:
        class file:
            src_uri = "laws.md"

    with pytest.raises(ValueError, match=r"laws.md: cannot render the math 'x\^' as MathML"):
        hooks.on_page_content('<span class="arithmatex">\\(x^\\)</span>', Page, None, None)
    with pytest.raises(ValueError, match=r"laws.md: cannot render .* unknown \\unknowncmd$"):
        hooks.on_page_content('<span class="arithmatex">\\(\\unknowncmd x\\)</span>', Page, None, None)


def test_the_site_loads_no_script_from_elsewhere() -> None:
    """The site works offline: no CDN script (the math is MathML), nothing fetched at view time."""
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert "extra_javascript" not in text and "http" not in text
    assert "mathjax" not in (ROOT / "docs" / "_hooks.py").read_text(encoding="utf-8").lower()


def test_the_readme_links_become_site_links() -> None:
    class Page:
        class file:
            src_uri = "index.md"

    md = "[Laws](docs/laws.md) and [a file](problems/x_axis.toml)"
    out = hooks.on_page_markdown(md, Page, None, None)
    assert out == "[Laws](laws.md) and a file (`problems/x_axis.toml`)"
