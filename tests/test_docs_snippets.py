"""Every Python code block of the README and docs/ runs as written (in order, one namespace a page)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_BLOCK = re.compile(r"^```python\n(.*?)^```", flags=re.S | re.M)


def blocks(page: Path) -> list[str]:
    """The ```python blocks of a page, in order."""
    return _BLOCK.findall(page.read_text(encoding="utf-8"))


def test_the_pages_have_python_blocks_that_compile() -> None:
    found = 0
    for page in PAGES:
        for i, code in enumerate(blocks(page)):
            compile(code, f"{page.name}[{i}]", "exec")
            found += 1
    assert found >= 19  # the pages show this many today: a collector that finds none is broken


@pytest.mark.slow
@pytest.mark.parametrize("page", [p for p in PAGES if blocks(p)], ids=lambda p: p.name)
def test_every_block_runs(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # blocks write figures and folders where they run
    namespace: dict[str, object] = {"__name__": "__snippet__"}
    for i, code in enumerate(blocks(page)):
        try:
            exec(compile(code, f"{page.name}[{i}]", "exec"), namespace)
        except Exception as exc:  # pragma: no cover - the failure message names the block
            pytest.fail(f"{page.name} block {i} fails as written: {type(exc).__name__}: {exc}\n{code}")


def test_the_quoted_error_is_what_the_command_prints(capsys) -> None:
    """docs/cli.md quotes the message and exit status of a misspelled law: they are the command's."""
    from qpsteer import cli

    text = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    block = text[text.index("$ qpsteer run x_axis --law sr-null") :].split("```")[0].splitlines()
    assert cli.main(["run", "x_axis", "--law", "sr-null"]) == int(block[3])
    assert capsys.readouterr().err.strip() == block[1]
