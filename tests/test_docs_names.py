"""Every name the README and docs/ import or name (``qpsteer.x.y``) exists where they say it is."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
from pathlib import Path

import pytest
from conftest import ROOT

from qpsteer.errors import OptionalDependencyError

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _top_level_names(module: str) -> set[str] | None:
    """The names a module's source defines at its top level, read without importing it."""
    try:
        spec = importlib.util.find_spec(module)
        origin = None if spec is None else spec.origin
    except OptionalDependencyError:  # a submodule of an optional package: its file in the repository
        path = ROOT.joinpath(*module.split("."))
        origin = str(path.with_suffix(".py")) if path.with_suffix(".py").is_file() else None
    if origin is None or not origin.endswith(".py"):
        return None
    tree = ast.parse(Path(origin).read_text(encoding="utf-8"))
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("qpsteer"):
            names |= {alias.asname or alias.name for alias in node.names}  # a package's re-exports
    return names


def _optional_parent(parts: list[str]) -> bool:
    """Whether importing the parent package of ``parts`` already fails for a missing extra."""
    try:
        importlib.import_module(".".join(parts[:-1]))
    except OptionalDependencyError:
        return True
    except ImportError:
        return False
    return False


def _resolves(dotted: str) -> bool:
    """Whether ``dotted`` is a module, or an attribute path from the longest module it starts with.

    A module that needs an optional extra which is not installed (``qpsteer.basilisk`` without
    Basilisk) is read as source: its top-level names count.
    """
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except OptionalDependencyError:
            if _optional_parent(parts[:i]):  # the optional package is further up: its module's source
                names = _top_level_names(".".join(parts[:i]))
                if names is None:
                    continue
                return len(parts) == i or (len(parts) == i + 1 and parts[i] in names)
            names = _top_level_names(".".join(parts[:i]))
            return names is not None and (len(parts) == i or (len(parts) == i + 1 and parts[i] in names))
        except ImportError:
            continue
        for name in parts[i:]:
            if not hasattr(obj, name):
                return False
            obj = getattr(obj, name)
        return True
    return False


def _names(text: str) -> list[str]:
    names = []
    for m in re.finditer(r"^\s*from (qpsteer[\w.]*) import ([\w, ()]+)", text, re.M):
        names += [f"{m.group(1)}.{name}" for name in re.findall(r"\w+", m.group(2))]
    names += [m.group(1) for m in re.finditer(r"^\s*import (qpsteer[\w.]*)", text, re.M)]
    names += [m.group(1) for m in re.finditer(r"`(qpsteer(?:\.[A-Za-z_]\w*)+)", text)]
    return sorted(set(names))


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_name_a_page_uses_exists(page):
    names = _names(page.read_text(encoding="utf-8"))
    assert names, f"{page.name} names nothing of qpsteer"
    missing = [n for n in names if not _resolves(n)]
    assert missing == [], f"{page.name}: {missing}"


def test_a_missing_name_is_found():
    assert not _resolves("qpsteer.laws.base.Geometry") and not _resolves("qpsteer.no_such_module")
    assert _resolves("qpsteer.laws.QPSteering") and _resolves("qpsteer.model.kinematics.ArrayState")
    # an optional module (Basilisk's) is checked with or without its extra
    assert _resolves("qpsteer.basilisk.CMGSteering") and not _resolves("qpsteer.basilisk.NoSuchName")


def _anchors(page: Path) -> set[str]:
    """The anchors of a page's headings (GitHub's: lower case, punctuation dropped, spaces to '-')."""
    found = set()
    for line in page.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^#{1,6} (.*)", line)
        if m:
            found.add(re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-"))
    return found


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_link_of_a_page_leads_somewhere(page):
    """Relative links name files that exist, and their #anchors headings that exist."""
    bad = []
    for m in re.finditer(r"\[[^\]]*\]\(([^)\s]*)\)", page.read_text(encoding="utf-8")):
        target = m.group(1)
        if target.startswith(("http:", "https:", "mailto:")):
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists() or (anchor and dest.suffix == ".md" and anchor not in _anchors(dest)):
            bad.append(target)
    assert bad == [], f"{page.name}: {bad}"


def test_the_site_lists_every_page() -> None:
    """mkdocs.yml's nav holds every page of docs/ (the README is the home page, index.md)."""
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    listed = set(re.findall(r":\s*([\w\-]+\.md)\s*$", text, re.M))
    pages = {p.name for p in (ROOT / "docs").glob("*.md")}
    assert pages - listed == set() and listed - pages == {"index.md"}
