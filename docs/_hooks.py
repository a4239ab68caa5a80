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
    """Links for the site: the README's ``docs/x.md`` are pages, the pages' ``../README.md`` is home,
    and links to the repository's own files (problems/, examples/, benchmarks/, qpsteer/) are text."""
    if page.file.src_uri == "index.md":
        markdown = re.sub(r"\]\(docs/", "](", markdown)
    markdown = re.sub(r"\]\(\.\./README\.md", "](index.md", markdown)
    prefix = "" if page.file.src_uri == "index.md" else r"\.\./"
    repo = rf"\[([^\]]*)\]\({prefix}((?:problems|examples|benchmarks|qpsteer|tests|\.ci)/[^)]*)\)"
    return re.sub(repo, r"\1 (`\2`)", markdown)
