"""MkDocs hooks: the README is the site's home page (one source), its links rewritten for the site."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def on_files(files: Any, config: Any) -> Any:
    """Add the README as ``index.md``."""
    from mkdocs.structure.files import File

    files.append(File.generated(config, "index.md", content=(ROOT / "README.md").read_text(encoding="utf-8")))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Links for the site: the README's ``docs/x.md`` are pages, ``../README.md`` is home.

    Links to the repository's own files (problems/, examples/, benchmarks/, qpsteer/) become text.
    """
    if page.file.src_uri == "index.md":
        markdown = re.sub(r"\]\(docs/", "](", markdown)
    markdown = re.sub(r"\]\(\.\./README\.md", "](index.md", markdown)
    prefix = "" if page.file.src_uri == "index.md" else r"\.\./"
    repo = rf"\[([^\]]*)\]\({prefix}((?:problems|examples|benchmarks|qpsteer|tests|\.ci)/[^)]*)\)"
    return re.sub(repo, r"\1 (`\2`)", markdown)


_MATH_ROLE = re.compile(r":math:<code>(.*?)</code>", re.S)
_MATH_BLOCK = re.compile(r"<p>\.\. math::\s*(.*?)</p>", re.S)
_XREF_ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc|obj):<code>~?(.*?)</code>")


#: What pymdownx.arithmatex (generic) makes of ``$x$`` and ``$$x$$``: TeX between \\( \\) or \\[ \\].
_ARITHMATEX = re.compile(r'<(span|div) class="arithmatex">\\(\(|\[)(.*?)\\(\)|\])</\1>', re.S)


#: A TeX command latex2mathml did not know, left in its output as an identifier or operator.
_UNKNOWN_COMMAND = re.compile(r"<m[ion]>(\\[A-Za-z]+)</m[ion]>")


def mathml(tex: str, display: bool, where: str = "") -> str:
    """TeX (HTML-escaped, as arithmatex leaves it) as MathML, which browsers render without a script.

    Raises:
        ValueError: TeX that latex2mathml cannot convert, naming the page.
    """
    import html as html_lib

    from latex2mathml.converter import convert

    try:
        out = str(convert(html_lib.unescape(tex).strip(), display="block" if display else "inline"))
    except Exception as exc:  # latex2mathml raises its own exceptions for malformed TeX
        raise ValueError(f"{where}: cannot render the math {tex!r} as MathML: {exc}") from exc
    unknown = _UNKNOWN_COMMAND.search(out)
    if unknown:  # latex2mathml writes a command it does not know as text
        raise ValueError(f"{where}: cannot render the math {tex!r} as MathML: unknown {unknown.group(1)}")
    return out


def on_page_content(html: str, page: Any, config: Any, files: Any) -> str:
    """Math as MathML, and the docstrings' cross-reference roles as code.

    mkdocstrings renders a docstring's ``:math:`x``` as the text ``:math:`` followed by code, and a
    ``.. math::`` directive as a paragraph: both become math, as the pages' ``$...$`` and
    ``$$...$$``. All of it is converted to MathML here, at build time (latex2mathml), so the site
    shows its math offline, with no script from a CDN. ``:func:`name``` and its kin become ``name``
    in code.
    """
    where = getattr(getattr(page, "file", None), "src_uri", "a page")
    html = _MATH_BLOCK.sub(lambda m: mathml(m.group(1), True, where), html)
    html = _MATH_ROLE.sub(lambda m: mathml(m.group(1), False, where), html)
    html = _ARITHMATEX.sub(lambda m: mathml(m.group(3), m.group(1) == "div", where), html)
    return _XREF_ROLE.sub(r"<code>\1</code>", html)
