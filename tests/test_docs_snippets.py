"""Every Python code block of the README and docs/ runs as written (in order, one namespace a page).

A ```python block is executed; a ```pycon block (``>>>`` prompts followed by the output they print)
is run as a doctest, so the output it shows is checked (``...`` matches anything, whitespace is
normalised).
"""

from __future__ import annotations

import doctest
import re
from pathlib import Path

import pytest
from conftest import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_BLOCK = re.compile(r"^```(python|pycon)\n(.*?)^```", flags=re.S | re.M)
_FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def blocks(page: Path) -> list[str]:
    """The ```python blocks of a page, in order."""
    return [code for kind, code in _BLOCK.findall(page.read_text(encoding="utf-8")) if kind == "python"]


def sessions(page: Path) -> list[str]:
    """The ```pycon blocks (interactive sessions with their output) of a page, in order."""
    return [code for kind, code in _BLOCK.findall(page.read_text(encoding="utf-8")) if kind == "pycon"]


def all_blocks(page: Path) -> list[tuple[str, str]]:
    """``(kind, code)`` of every python and pycon block of a page, in order."""
    return _BLOCK.findall(page.read_text(encoding="utf-8"))


def test_the_pages_have_python_blocks_that_compile() -> None:
    found = 0
    for page in PAGES:
        for i, code in enumerate(blocks(page)):
            compile(code, f"{page.name}[{i}]", "exec")
            found += 1
        for i, session in enumerate(sessions(page)):
            examples = doctest.DocTestParser().get_examples(session)
            assert examples, f"{page.name}: pycon block {i} has no >>> prompt"
            for example in examples:
                compile(example.source, f"{page.name}[pycon {i}]", "single")
                found += 1
    assert found >= 19  # the pages show this many today: a collector that finds none is broken


def test_the_readme_shows_checked_output() -> None:
    """The README's first step is a session: what it prints is compared, not only run."""
    (first, *_) = sessions(ROOT / "README.md")
    assert any(example.want for example in doctest.DocTestParser().get_examples(first))


def run_session(session: str, namespace: dict[str, object], name: str) -> str:
    """Run a pycon block as a doctest in ``namespace``; the failure report, or "" when it passes."""
    test = doctest.DocTestParser().get_doctest(session, namespace, name, name, 0)
    report: list[str] = []
    runner = doctest.DocTestRunner(optionflags=_FLAGS)
    runner.run(test, out=report.append, clear_globs=False)
    namespace.update(test.globs)  # the doctest ran in a copy: later blocks see its names
    return "".join(report)


def test_a_session_with_wrong_output_fails() -> None:
    assert run_session(">>> 1 + 1\n3\n", {}, "wrong") != ""
    assert run_session(">>> 1 + 1\n2\n", {}, "right") == ""


@pytest.mark.slow
@pytest.mark.parametrize("page", [p for p in PAGES if all_blocks(p)], ids=lambda p: p.name)
def test_every_block_runs(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # blocks write figures and folders where they run
    namespace: dict[str, object] = {"__name__": "__snippet__"}
    for i, (kind, code) in enumerate(all_blocks(page)):
        if kind == "pycon":
            report = run_session(code, namespace, f"{page.name} block {i}")
            assert not report, f"{page.name} block {i} does not print what it shows:\n{report}"
            continue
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
