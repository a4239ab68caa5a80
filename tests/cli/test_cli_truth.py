"""The command line tells the truth about itself: its own help, -q/-v, progress, what --check did."""

from __future__ import annotations

import pytest

from qpsteer import cli, laws
from qpsteer._problem_reader import shipped_files

COMMANDS = ["reproduce", "run", "compare", "optimize", "atlas", "laws", "sweep", "slew", "codegen"]


def _help(command: str, capsys) -> str:
    assert cli.main([command, "--help"]) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_its_own_help_and_quiet_verbose(command: str, capsys) -> None:
    text = _help(command, capsys)
    assert "-q, --quiet" in text and "-v, --verbose" in text
    assert "exit status:" in text
    if command != "reproduce":
        assert "For 'reproduce'" not in text  # not reproduce's epilog repeated


def test_run_help_lists_every_builtin_problem(capsys) -> None:
    text = " ".join(_help("run", capsys).split())
    for path in shipped_files(""):
        assert path.stem in text, path.stem


def test_quiet_prints_no_progress_and_verbose_is_accepted(tmp_path, capsys) -> None:
    out = str(tmp_path / "q")
    argv = ["run", "x_axis", "--law", "sr", "--method", "sampled", "--dpi", "20", "--out", out]
    assert cli.main([*argv, "-q"]) == 0
    assert capsys.readouterr().err == ""
    assert cli.main([*argv, "-v"]) == 0
    err = capsys.readouterr().err
    assert "[1/1] x_axis / sr" in err and "qpsteer: sr: reached t_end" in err
    assert cli.main(["run", "x_axis", "--law", "nosuch", "-q", "--out", out]) == cli.EXIT_USAGE
    assert "qpsteer: error: unknown steering law 'nosuch'" in capsys.readouterr().err  # errors still show


def test_laws_check_says_what_it_checked(capsys) -> None:
    assert cli.main(["laws", "--check"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith(f"checked {len(laws.available())} laws: each built with its default parameters;")


@pytest.mark.slow  # an end-to-end atlas run of the CLI
def test_atlas_shows_progress(tmp_path, capsys) -> None:
    assert cli.main(["atlas", "--directions", "3000", "--format", "svg", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "atlas:" in err and "direction" in err
    assert cli.main(["atlas", "--directions", "300", "-q", "--format", "svg", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().err == ""
