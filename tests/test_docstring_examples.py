"""The examples in qpsteer's docstrings (``>>>`` lines) print what they show: each is run as a doctest."""

from __future__ import annotations

import doctest
import importlib
import types

import pytest
from conftest import ROOT

_FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _modules_with_examples() -> list[str]:
    names = []
    for path in sorted((ROOT / "qpsteer").rglob("*.py")):
        if ">>> " in path.read_text(encoding="utf-8"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


MODULES = _modules_with_examples()


def test_modules_with_examples_are_found() -> None:
    assert "qpsteer.plots._layout" in MODULES and "qpsteer.qp.limits" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_every_docstring_example_prints_what_it_shows(name: str) -> None:
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=_FLAGS, report=False)
    assert result.attempted > 0, f"{name}: '>>> ' in its source but no example in its docstrings"
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} docstring examples differ"


def test_a_wrong_example_fails() -> None:
    module = types.ModuleType("wrong_example")
    module.__doc__ = ">>> 1 + 1\n3\n"
    assert doctest.testmod(module, optionflags=_FLAGS, report=False).failed == 1
