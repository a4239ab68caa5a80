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


def on_page_content(html: str, page: Any, config: Any, files: Any) -> str:
    """The docstrings' reStructuredText math as math, and their cross-reference roles as code.

    mkdocstrings renders a docstring's ``:math:`x``` as the text ``:math:`` followed by code, and a
    ``.. math::`` directive as a paragraph: both become arithmatex spans and blocks (rendered by
    MathJax, as the pages' ``$...$``); ``:func:`name``` and its kin become ``name`` in code.
    """
    html = _MATH_BLOCK.sub(lambda m: f'<div class="arithmatex">\\[{m.group(1).strip()}\\]</div>', html)
    html = _MATH_ROLE.sub(lambda m: f'<span class="arithmatex">\\({m.group(1)}\\)</span>', html)
    return _XREF_ROLE.sub(r"<code>\1</code>", html)
