"""The failed six-CMG cone through every command, from files a user writes and the array spec."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from conftest import ROOT

from qpsteer import cli
from qpsteer.cli.common import EXIT_OK, EXIT_USAGE

CONE = str(ROOT / "problems" / "cone6_failed.toml")


def _short(tmp_path: Path, t_end: str = "0.4") -> str:
    text = Path(CONE).read_text().replace("t_end = 3.0", f"t_end = {t_end}").replace("t_end = 3.0\nhdot", "")
    text = text.replace(
        "[[segments]]\nt_start = 0.0\nt_end = 3.0", f"[[segments]]\nt_start = 0.0\nt_end = {t_end}"
    )
    path = tmp_path / "cone6_failed.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_compare_leaves_out_the_laws_that_do_not_apply(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cmp"
    argv = [
        "compare",
        _short(tmp_path),
        "--method",
        "sampled",
        "--laws",
        "sr,sr+null,qp-sr+lg",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == EXIT_OK
    err = capsys.readouterr().err
    assert "law 'sr+null' does not apply to cone6_failed; left out" in err
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["law"] for r in rows] == ["sr", "qp-sr+lg"]
    md = (out / "summary.md").read_text()
    assert "law `sr+null` left out on `cone6_failed`" in md and "CMG 6 locked at 0 rad (failed)" in md
    # only laws that do not apply: nothing to run, and why
    assert cli.main(["compare", _short(tmp_path), "--laws", "null", "--out", str(out)]) == EXIT_USAGE
    assert "nothing to run" in capsys.readouterr().err


def test_run_and_compare_take_the_array_spec(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    argv = [
        "run",
        "x_axis",
        "--law",
        "qp-sr+lg",
        "--array",
        "cone:6,locked=5,h0=10",
        "--method",
        "sampled",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == EXIT_OK
    (row,) = list(csv.DictReader((out / "summary.csv").open()))
    assert row["law"] == "qp-sr+lg" and float(row["max_rate"]) <= 2.0 + 1e-9
    assert cli.main(["run", "x_axis", "--law", "null", "--array", "cone:6", "--out", str(out)]) == EXIT_USAGE
    assert "does not apply" in capsys.readouterr().err
    assert cli.main(["run", "x_axis", "--law", "sr", "--array", "hexagon", "--out", str(out)]) == EXIT_USAGE
    assert "'hexagon' is neither an array spec" in capsys.readouterr().err


def test_laws_says_which_apply_to_an_array(capsys) -> None:
    assert cli.main(["laws", "--array", "cone:6,locked=5"]) == EXIT_OK
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert lines["sr+null"].endswith("[does not apply]") and lines["qp-sr+lg"].endswith("[applies]")
    assert "arrays: n = 4 free CMGs" in lines["null"]


def test_sweep_takes_the_array_spec(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "s.toml"
    from conftest import TINY_SWEEP

    spec.write_text(TINY_SWEEP.replace("count = 10", "count = 4"), encoding="utf-8")
    out = tmp_path / "sw"
    assert (
        cli.main(["sweep", str(spec), "--array", "cone:6,locked=5", "--workers", "1", "--out", str(out)])
        == EXIT_OK
    )
    assert "law 'sr+null' does not apply to the array; left out" in capsys.readouterr().err
    md = (out / "summary.md").read_text()
    assert "| 1 | mp |" in md and "CMG 6 locked" in md
    assert (out / "map_mp.png").is_file()
    bare = tmp_path / "bare"
    argv = ["sweep", str(spec), "--workers", "1", "--out", str(bare), "--no-figures", "--no-report"]
    assert cli.main(argv) == EXIT_OK
    assert not list(bare.glob("*.png")) and (bare / "summary.md").is_file()


@pytest.mark.slow
def test_optimize_defaults_to_the_laws_that_apply_and_takes_them(tmp_path: Path, capsys) -> None:
    out = tmp_path / "opt"
    assert cli.main(["optimize", _short(tmp_path, "1.0"), "--out", str(out)]) == EXIT_OK
    rows = list(csv.DictReader((out / "optimize_summary.csv").open()))
    methods = [r["method"] for r in rows]
    assert methods == ["ikp", "pointwise-ikp", "mp", "sr", "lg", "sr+lg", "qp-sr", "qp-sr+lg"]
    assert "warm start sr+lg" in rows[0]["note"]
    md = (out / "optimize_summary.md").read_text()
    assert "extended-jacobian" in md and "does not apply" in md
    argv = ["optimize", _short(tmp_path, "1.0"), "--laws", "qp-sr", "--warm-start", "sr", "--out", str(out)]
    assert cli.main(argv) == EXIT_OK
    rows = list(csv.DictReader((out / "optimize_summary.csv").open()))
    assert [r["method"] for r in rows][2:] == ["qp-sr"] and "warm start sr" in rows[0]["note"]
    bad = ["optimize", _short(tmp_path, "1.0"), "--warm-start", "sr+null", "--out", str(out)]
    assert cli.main(bad) == EXIT_USAGE and "warm start 'sr+null' does not apply" in capsys.readouterr().err


@pytest.mark.slow
def test_slew_on_the_failed_cone_and_a_second_slew_merges(tmp_path: Path, capsys, monkeypatch) -> None:
    text = (
        (ROOT / "problems/attitude/slew_cone6_failed.toml").read_text().replace("t_end = 20.0", "t_end = 0.3")
    )
    problem = tmp_path / "slew_cone6_failed.toml"
    problem.write_text(text, encoding="utf-8")
    from matplotlib.figure import Figure

    from qpsteer.attitude import plots as attitude_plots

    def tiny(*args, **kwargs):  # the figures have their own tests; drawing them costs time
        return Figure(figsize=(1, 1))

    monkeypatch.setattr(attitude_plots, "plot_attitude", tiny)
    monkeypatch.setattr(attitude_plots, "plot_attitude_comparison", tiny)
    out = tmp_path / "slew"
    assert cli.main(["slew", str(problem), "--laws", "sr,qp-sr+lg", "--out", str(out)]) == EXIT_OK
    assert (
        cli.main(["slew", str(problem), "--laws", "sr+null", "--out", str(out)]) == EXIT_USAGE
    )  # named: refused
    valk = (ROOT / "problems/attitude/valk_x_clipped.toml").read_text().replace("t_end = 3.0", "t_end = 0.3")
    (tmp_path / "valk_x_clipped.toml").write_text(valk, encoding="utf-8")
    assert (
        cli.main(["slew", str(tmp_path / "valk_x_clipped.toml"), "--laws", "sr", "--out", str(out)])
        == EXIT_OK
    )
    rows = list(csv.DictReader((out / "slew_summary.csv").open()))
    assert [(r["problem"], r["law"]) for r in rows] == [
        ("slew_cone6_failed", "sr"), ("slew_cone6_failed", "qp-sr+lg"), ("valk_x_clipped", "sr"),
    ]  # fmt: skip
    md = (out / "slew_summary.md").read_text()
    assert "`slew_cone6_failed`: array: 6-CMG cone" in md and "CMG 6 locked at 0 rad (failed)" in md
    assert set(json.loads((out / "slew_notes.json").read_text())) == {"slew_cone6_failed", "valk_x_clipped"}
    # the same problem and law again replaces its row
    assert (
        cli.main(["slew", str(tmp_path / "valk_x_clipped.toml"), "--laws", "sr", "--out", str(out)])
        == EXIT_OK
    )
    assert len(list(csv.DictReader((out / "slew_summary.csv").open()))) == 3


@pytest.mark.slow
def test_codegen_takes_the_attitude_problem_and_the_failures(tmp_path: Path, capsys) -> None:
    problem = str(ROOT / "problems/attitude/slew_cone6_failed.toml")
    assert (
        cli.main(["codegen", "--law", "qp-sr", "--problem", problem, "--out", str(tmp_path / "a")]) == EXIT_OK
    )
    meta = json.loads((tmp_path / "a" / "qpsteer_law.json").read_text())
    assert meta["n"] == 5 and meta["law"] == "qp-sr"
    argv = [
        "codegen",
        "--law",
        "qp-sr",
        "--array",
        "cone:6,h0=10",
        "--failures",
        "single",
        "--out",
        str(tmp_path / "b"),
    ]
    assert cli.main(argv) == EXIT_OK
    meta = json.loads((tmp_path / "b" / "qpsteer_failover.json").read_text())
    assert [v["failed"] for v in meta["variants"]] == [-1, 0, 1, 2, 3, 4, 5]
    assert (
        cli.main(["codegen", "--law", "qp-sr+null", "--array", "cone:6", "--out", str(tmp_path / "c")])
        == EXIT_USAGE
    )
    assert "does not apply" in capsys.readouterr().err
