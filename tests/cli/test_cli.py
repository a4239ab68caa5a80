"""The qpsteer command line: in-process through main(argv), plus the installed entry points."""

import csv
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import qpsteer
from qpsteer import campaign, cli

X_AXIS_SINGULAR_T = 2 * math.cos(math.radians(54.73))  # h_x at the elliptic singularity, 1.155 s


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _summary(law: str, maneuver: str = "x_axis") -> dict:
    man = qpsteer.load_maneuver(maneuver)
    return qpsteer.simulate(man.array, qpsteer.laws.get(law, **man.params_for(law)), man).summary()


def test_help_and_version(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for word in ("reproduce", "run", "optimize", "laws", "exit status", "_plus_"):
        assert word in out
    for sub in ("reproduce", "run", "optimize", "laws"):
        assert cli.main([sub, "--help"]) == 0
    sub_help = capsys.readouterr().out
    for option in ("--no-ikp", "--laws", "--maneuvers", "--method", "--format", "--law", "--samples"):
        assert option in sub_help
    assert cli.main(["--version"]) == 0
    assert qpsteer.__version__ in capsys.readouterr().out


def test_no_command_is_a_usage_error(capsys):
    assert cli.main([]) == 2
    assert "usage" in capsys.readouterr().err


def test_laws_lists_the_registry(capsys):
    assert cli.main(["laws"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert names[: len(qpsteer.laws.available())] == qpsteer.laws.available()
    assert "ikp" in names


def test_safe_name():
    assert campaign.safe_name("sr+null") == "sr_plus_null"
    assert campaign.safe_name("qp-sr+null") == "qp-sr_plus_null"
    assert campaign.safe_name("x_axis") == "x_axis"
    assert campaign.safe_name("a/b c") == "a_b_c"


@pytest.mark.slow
def test_run_writes_figure_trajectory_and_summary(tmp_path, capsys):
    out = tmp_path / "res"
    assert cli.main(["run", "x_axis", "--law", "sr", "--out", str(out), "--dpi", "40"]) == 0
    for name in ("x_axis_sr.png", "x_axis_sr.csv", "summary.csv", "summary.md"):
        assert (out / name).stat().st_size > 0, name
    err = capsys.readouterr().err
    assert "[1/1] x_axis / sr ... success" in err
    (row,) = _rows(out / "summary.csv")
    assert row["status"] == "success" and row["law"] == "sr" and row["maneuver"] == "x_axis"
    assert row["figure"] == "x_axis_sr.png"
    assert float(row["t_final"]) == pytest.approx(3.0)
    traj = np.genfromtxt(out / "x_axis_sr.csv", delimiter=",", names=True, skip_header=1)
    assert traj["t"][-1] == pytest.approx(3.0) and traj.size == 301
    assert "| x_axis | sr | success |" in (out / "summary.md").read_text(encoding="utf-8")


@pytest.mark.slow
def test_run_singular_exits_3(tmp_path):
    assert cli.main(["run", "x_axis", "--law", "mp", "--out", str(tmp_path), "--dpi", "40"]) == 3
    (row,) = _rows(tmp_path / "summary.csv")
    assert row["status"] == "singular"


@pytest.mark.slow
def test_run_failed_exits_1(tmp_path, extra_laws, capsys):
    assert cli.main(["run", "x_axis", "--law", "broken", "--out", str(tmp_path), "--dpi", "40"]) == 1
    (row,) = _rows(tmp_path / "summary.csv")
    assert row["status"] == "failed"
    assert (tmp_path / "x_axis_broken.png").exists()  # the part that ran is still drawn
    assert "failed" in capsys.readouterr().err


def test_run_unknown_law_exits_2_with_valid_names(tmp_path, capsys):
    assert cli.main(["run", "x_axis", "--law", "sr-null", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qpsteer: error:")
    assert "'sr-null'" in err
    for name in ("mp", "sr", "null", "sr+null", "qp-sr"):
        assert name in err
    assert "Traceback" not in err
    assert not list(tmp_path.iterdir())


def test_run_unavailable_law_exits_2(tmp_path, extra_laws, capsys):
    assert cli.main(["run", "x_axis", "--law", "no-solver", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "qpsteer: error:" in err and "not available" in err and "gurobi" in err


def test_law_with_a_bug_is_not_skipped(register_law, tmp_path, monkeypatch, capsys):
    # Only SolverUnavailableError means "skip"; an AttributeError in a law factory is a bug.
    def buggy_factory(**params):
        raise AttributeError("'NoneType' object has no attribute 'rates'")

    register_law("attr-bug", buggy_factory)
    argv = ["reproduce", "--maneuvers", "x_axis", "--laws", "attr-bug,mp", "--no-ikp", "--out", str(tmp_path)]
    with pytest.raises(AttributeError):
        cli.main(argv)
    assert "skipping" not in capsys.readouterr().err


def test_public_names_and_one_law_list():
    assert cli.DEFAULT_LAWS is qpsteer.campaign.REPRODUCE_LAWS
    assert cli.DEFAULT_LAWS[: len(qpsteer.laws.COMPARISON_LAWS)] == qpsteer.laws.COMPARISON_LAWS
    assert issubclass(campaign.RunTimeoutError, TimeoutError)
    assert (cli.EXIT_OK, cli.EXIT_FAILED, cli.EXIT_USAGE, cli.EXIT_SINGULAR) == (0, 1, 2, 3)
    assert callable(cli.build_parser) and callable(cli.main)


def test_laws_check_reports_a_missing_solver(extra_laws, capsys):
    assert cli.main(["laws", "--check"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("no-solver"))
    assert "[unavailable:" in line and "gurobi" in line


def test_import_cli_does_not_import_casadi():
    code = "import sys, qpsteer.cli; sys.exit(1 if 'casadi' in sys.modules else 0)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


RATE_LIMIT_15 = """\
name = "x_axis_15"
description = "x_axis with a 1.5 rad/s gimbal rate limit"
t_end = 3.0
dt = 0.01
rate_limit = 1.5

[array]
type = "pyramid"

[[segments]]
t_start = 0.0
t_end = 3.0
hdot = [1.0, 0.0, 0.0]

[laws."sr+null"]
k0 = 0.1
k_max = 0.2
m_cr = 1.0
lam_max = 3.0

[laws."qp-sr+null"]
k0 = 0.1
k_max = 0.2
m_cr = 1.0
"""


@pytest.mark.slow
def test_problem_rate_limit_scores_draws_and_boxes_every_run(tmp_path, monkeypatch):
    # The problem file's rate_limit (1.5 rad/s), not a hard-coded 2 rad/s, is the summary's
    # threshold, the figures' limit line and the QP law's box.
    from qpsteer import plots

    problem = tmp_path / "x_axis_15.toml"
    problem.write_text(RATE_LIMIT_15, encoding="utf-8")
    drawn: dict[str, float] = {}
    real_trajectory, real_comparison = plots.plot_trajectory, plots.plot_comparison

    def spy_trajectory(traj, rate_limit=2.0, **kw):
        drawn[traj.law] = rate_limit
        return real_trajectory(traj, rate_limit=rate_limit, **kw)

    def spy_comparison(trajs, rate_limit=2.0, **kw):
        drawn["overview"] = rate_limit
        return real_comparison(trajs, rate_limit=rate_limit, **kw)

    monkeypatch.setattr(plots, "plot_trajectory", spy_trajectory)
    monkeypatch.setattr(plots, "plot_comparison", spy_comparison)
    out = tmp_path / "out"
    argv = ["reproduce", "--maneuvers", str(problem), "--laws", "sr+null,qp-sr+null", "--no-ikp"]
    assert cli.main([*argv, "--out", str(out), "--dpi", "30"]) == 0
    assert drawn == {"sr+null": 1.5, "qp-sr+null": 1.5, "overview": 1.5}
    rows = {r["law"]: r for r in _rows(out / "summary.csv")}
    man = qpsteer.load_maneuver(problem)
    sr_null = qpsteer.simulate(man.array, qpsteer.laws.get("sr+null", **man.params_for("sr+null")), man)
    assert sr_null.time_above(1.5) > sr_null.time_above(2.0) + 0.5  # the two limits differ here
    assert float(rows["sr+null"]["time_above_limit"]) == pytest.approx(sr_null.time_above(1.5))
    assert float(rows["sr+null"]["rate_limit"]) == 1.5
    # the QP law's box is +-1.5 rad/s: it never exceeds it (and sr+null does, up to 2.6 rad/s)
    assert float(rows["qp-sr+null"]["max_rate"]) <= 1.5 + 1e-9
    assert float(rows["qp-sr+null"]["max_rate"]) == pytest.approx(1.5, abs=1e-6)
    assert float(rows["qp-sr+null"]["time_above_limit"]) == 0.0
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert "rate limit 1.5 rad/s" in md and "time > 1.5 rad/s (s)" in md


@pytest.mark.parametrize(
    ("text", "key"),
    [
        (
            't_end = "three"\n[array]\n[[segments]]\nt_start = 0.0\nt_end = 1.0\nhdot = [1.0, 0.0, 0.0]\n',
            "t_end",
        ),
        ("t_end = 3.0\n[array]\n", "segments"),
        (
            "t_end = 3.0\n[array]\n[[segments]]\nt_start = 0.0\nt_end = 1.0\nhdot = [1.0, 0.0]\n",
            "segments[0].hdot",
        ),
        ("t_end = 3.0\nspeling = 1\n", "speling"),
        ("t_end = = 3\n", "TOML"),
    ],
)
def test_run_malformed_problem_exits_2_naming_the_key(tmp_path, capsys, text, key):
    problem = tmp_path / "bad.toml"
    problem.write_text(text, encoding="utf-8")
    assert cli.main(["run", str(problem), "--law", "sr", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qpsteer: error:") and "Traceback" not in err
    assert key in err and "bad.toml" in err


def test_run_missing_problem_exits_2(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path / "nope.toml"), "--law", "sr"]) == 2
    assert "nope.toml" in capsys.readouterr().err
    assert cli.main(["run", "no_such_maneuver", "--law", "sr"]) == 2
    err = capsys.readouterr().err
    assert "x_axis" in err  # the valid built-in names


def test_bad_options_exit_2(tmp_path, capsys):
    assert cli.main(["run", "x_axis", "--law", "sr", "--method", "euler"]) == 2
    assert "euler" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("", encoding="utf-8")
    assert cli.main(["run", "x_axis", "--law", "sr", "--out", str(blocker / "sub")]) == 2
    assert "cannot create output directory" in capsys.readouterr().err
    assert cli.main(["reproduce", "--laws", "mp,nope", "--out", str(tmp_path)]) == 2
    assert "'nope'" in capsys.readouterr().err
    assert cli.main(["reproduce", "--maneuvers", "x_axis,nowhere", "--out", str(tmp_path)]) == 2
    assert "nowhere" in capsys.readouterr().err


@pytest.mark.slow
def test_reproduce_writes_figures_and_a_summary_that_matches(tmp_path, capsys):
    out = tmp_path / "results"
    argv = ["reproduce", "--maneuvers", "x_axis", "--laws", "mp,sr,sr+null", "--no-ikp"]
    assert cli.main([*argv, "--out", str(out), "--dpi", "40", "--save-data"]) == 0
    expected = [
        "x_axis_mp.png", "x_axis_sr.png", "x_axis_sr_plus_null.png", "x_axis_overview.png",
        "summary.csv", "summary.md", "data/x_axis_mp.npz", "data/x_axis_sr_plus_null.npz",
    ]  # fmt: skip
    for name in expected:
        assert (out / name).stat().st_size > 0, name
    err = capsys.readouterr().err
    assert "[1/3] x_axis / mp ... singular at t = 1.155 s" in err
    assert "[3/3] x_axis / sr+null ... success" in err
    rows = {r["law"]: r for r in _rows(out / "summary.csv")}
    assert list(rows) == ["mp", "sr", "sr+null"]
    mp = rows["mp"]
    assert mp["status"] == "singular"
    assert float(mp["t_final"]) == pytest.approx(X_AXIS_SINGULAR_T, abs=0.01)
    assert float(mp["h_final_x"]) == pytest.approx(X_AXIS_SINGULAR_T, abs=0.01)
    for law, row in rows.items():
        fresh = _summary(law)
        assert row["status"] == fresh["status"]
        for key in ("t_final", "min_m", "t_min_m", "max_rate", "time_above_limit", "torque_error_integral"):
            assert float(row[key]) == pytest.approx(fresh[key], rel=1e-6, abs=1e-9), (law, key)
        assert int(row["fallbacks"]) == fresh["fallbacks"]
    assert rows["sr"]["status"] == "success" and float(rows["sr"]["torque_error_integral"]) > 0.5
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert "| x_axis | mp | singular at t = 1.155 s |" in md
    assert "x_axis_overview.png" in md and "x_axis_sr_plus_null.png" in md
    data = np.load(out / "data" / "x_axis_mp.npz")
    assert str(data["status"]) == "singular"


@pytest.mark.slow
def test_reproduce_failed_run_exits_1_and_keeps_going(tmp_path, extra_laws, capsys):
    argv = ["reproduce", "--maneuvers", "x_axis", "--laws", "broken,buggy,no-solver,mp", "--no-ikp"]
    assert cli.main([*argv, "--out", str(tmp_path), "--dpi", "30"]) == 1
    err = capsys.readouterr().err
    assert "warning: skipping law 'no-solver'" in err
    assert "Traceback" not in err
    rows = {r["law"]: r for r in _rows(tmp_path / "summary.csv")}
    assert rows["broken"]["status"] == "failed"
    assert rows["buggy"]["status"] == "error" and "bug in the test law" in rows["buggy"]["message"]
    assert rows["mp"]["status"] == "singular"
    assert "no-solver" not in rows
    assert "`no-solver` skipped" in (tmp_path / "summary.md").read_text(encoding="utf-8")
    assert (tmp_path / "x_axis_mp.png").exists()


@pytest.mark.slow
def test_timeout_stops_a_stuck_run(tmp_path, extra_laws, capsys):
    argv = ["reproduce", "--maneuvers", "x_axis", "--laws", "slow,mp", "--no-ikp", "--timeout", "0.5"]
    assert cli.main([*argv, "--out", str(tmp_path), "--dpi", "30"]) == 1
    rows = {r["law"]: r for r in _rows(tmp_path / "summary.csv")}
    assert rows["slow"]["status"] == "error" and "--timeout" in rows["slow"]["message"]
    assert rows["mp"]["status"] == "singular"
    assert "timeout" in capsys.readouterr().err
    argv = ["run", "x_axis", "--law", "slow", "--timeout", "0.3", "--out", str(tmp_path / "run")]
    assert cli.main(argv) == 1


@pytest.mark.slow
def test_reproduce_skipping_an_unavailable_law_still_succeeds(tmp_path, extra_laws, capsys):
    argv = ["reproduce", "--maneuvers", "x_axis", "--laws", "no-solver,mp", "--no-ikp", "--format", "svg"]
    assert cli.main([*argv, "--out", str(tmp_path)]) == 0
    assert (tmp_path / "x_axis_mp.svg").exists() and (tmp_path / "x_axis_overview.svg").exists()
    assert "skipping law 'no-solver'" in capsys.readouterr().err


def test_optimize_bad_problem_exits_2(tmp_path, capsys):
    assert cli.main(["optimize", str(tmp_path / "missing.toml"), "--out", str(tmp_path)]) == 2
    assert "missing.toml" in capsys.readouterr().err


@pytest.mark.slow
def test_python_dash_m_and_entry_point():
    proc = subprocess.run(
        [sys.executable, "-m", "qpsteer", "--help"], capture_output=True, text=True, timeout=60, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert "reproduce" in proc.stdout and "exit status" in proc.stdout
    script = Path(sys.executable).with_name("qpsteer")
    exe = str(script) if script.exists() else shutil.which("qpsteer")
    assert exe is not None, "the qpsteer console script is not installed (pip install -e .)"
    proc = subprocess.run([exe, "run", "x_axis", "--law", "nope"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.startswith("qpsteer: error: unknown steering law 'nope'")
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_optimize_delegates_to_offline(tmp_path, capsys):
    assert cli.main(["optimize", "x_axis", "--out", str(tmp_path), "--samples", "31"]) == 0
    assert (tmp_path / "optimize_summary.md").exists()
    out = capsys.readouterr().out
    assert "ikp" in out and "status=success" in out
    assert cli.main(["optimize", "x_axis", "--out", str(tmp_path), "--samples", "1"]) == 2


@pytest.mark.slow
def test_atlas_writes_figures_and_data(tmp_path, capsys):
    out = tmp_path / "atlas"
    assert cli.main(["atlas", "--directions", "300", "--out", str(out)]) == cli.EXIT_OK
    printed = capsys.readouterr().out.split()
    names = sorted(Path(p).name for p in printed)
    assert names == ["atlas.npz", "atlas_3d.png", "atlas_cuts.png", "report.html"]
    assert all((out / n).stat().st_size > 0 for n in names)
    data = np.load(out / "atlas.npz")
    assert set(np.unique(data["kind"])) >= {"external", "elliptic", "hyperbolic"}
    assert cli.main(["atlas", "xy_axis", "--directions", "100", "--format", "svg", "--out", str(out)]) == 0
    assert (out / "atlas_3d.svg").stat().st_size > 0
    assert cli.main(["atlas", "--directions", "0", "--out", str(out)]) == cli.EXIT_USAGE
    capsys.readouterr()
    huge = tmp_path / "huge"  # refused before its folder is made (it was numpy's MemoryError)
    assert cli.main(["atlas", "--directions", "99999999999", "--out", str(huge)]) == cli.EXIT_USAGE
    assert "use at most 250000 directions" in capsys.readouterr().err and not huge.exists()
    assert cli.main(["atlas", "nosuch", "--out", str(out)]) == cli.EXIT_USAGE
    assert "'nosuch' is neither an array spec" in capsys.readouterr().err
    # An array spec, or a file holding only an [array] table, names the array (one syntax for every command).
    spec = ["--array", "cone:6,locked=5,h0=10", "--directions", "100", "--format", "svg"]
    assert cli.main(["atlas", *spec, "--out", str(out / "cone")]) == 0
    assert "CMG 6 locked at 0 rad (failed)" in capsys.readouterr().err
    alone = tmp_path / "array.toml"
    alone.write_text('[array]\ntype = "cone"\nn = 6\n', encoding="utf-8")
    assert cli.main(["atlas", str(alone), "--directions", "100", "--out", str(out / "file")]) == 0
    assert "6-CMG cone, skew 54.73 deg, h0 = 1 N m s" in capsys.readouterr().err


@pytest.mark.slow
def test_compare_runs_any_set_of_laws_on_one_problem(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "xy_axis", "--laws", "mp,null:normalized", "--out", str(out)]
    assert cli.main(argv) == cli.EXIT_OK
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["law"] for r in rows] == ["mp", "null:normalized"]
    assert {r["maneuver"] for r in rows} == {"xy_axis"}
    for name in ("xy_axis_mp.png", "xy_axis_null_normalized.png", "xy_axis_overview.png", "summary.md"):
        assert (out / name).stat().st_size > 0
    assert cli.main(["compare", "xy_axis", "--laws", "nosuch", "--out", str(out)]) == cli.EXIT_USAGE
    assert "unknown steering law 'nosuch'" in capsys.readouterr().err


def test_no_figures_writes_the_summaries_data_and_report_without_a_figure(tmp_path, capsys):
    """compare and run with --no-figures: the same summary rows, no image file, no figure named."""
    out = tmp_path / "cmp"
    argv = ["compare", "xy_axis", "--laws", "mp,sr", "--out", str(out), "--no-figures", "--save-data"]
    assert cli.main(argv) == cli.EXIT_OK
    rows = _rows(out / "summary.csv")
    assert [r["law"] for r in rows] == ["mp", "sr"] and [r["figure"] for r in rows] == ["", ""]
    assert not list(out.glob("*.png"))
    for name in ("summary.md", "report.html", "data/xy_axis_mp.npz", "data/xy_axis_sr.npz"):
        assert (out / name).stat().st_size > 0, name
    assert "overview" not in (out / "summary.md").read_text(encoding="utf-8")
    one = tmp_path / "one"
    assert cli.main(["run", "x_axis", "--law", "sr", "--out", str(one), "--no-figures"]) == cli.EXIT_OK
    assert not list(one.glob("*.png")) and (one / "x_axis_sr.csv").stat().st_size > 0
    assert _rows(one / "summary.csv")[0]["status"] == "success"
    assert "--no-figures" in _help(capsys, "reproduce") and "--no-figures" in _help(capsys, "sweep")


def _help(capsys, command: str) -> str:
    capsys.readouterr()
    assert cli.main([command, "--help"]) == cli.EXIT_OK
    return capsys.readouterr().out


def test_compare_default_leaves_out_stateful_laws_under_the_continuous_method(register_law, monkeypatch):
    stateful = qpsteer.laws.get("qp-sr", accel_limit=10.0, dt=0.01)
    assert stateful.stateful
    register_law("stateful-test", lambda: stateful)
    names, left = cli._compare_laws("continuous")
    assert "stateful-test" in left and "stateful-test" not in names and "sr+null" in names
    names, left = cli._compare_laws("sampled")
    assert "stateful-test" in names and not left


def test_python_dash_m_runs_the_cli_in_process(monkeypatch, capsys):
    import runpy

    monkeypatch.setattr(sys, "argv", ["qpsteer", "--version"])
    with pytest.raises(SystemExit) as done:
        runpy.run_module("qpsteer", run_name="__main__", alter_sys=True)
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"qpsteer {qpsteer.__version__}"


def threading_code() -> object:
    """A code object of a function the hook calls (starting its thread)."""
    import threading

    return threading.Thread.start.__code__


def test_a_signal_handled_inside_the_hook_stays_pending_and_is_sent_again() -> None:
    """The race a loaded machine hit: the re-sent signal's handler ran inside the unraisable hook.

    There a raise is ignored too, so the handler leaves the signal pending, and the sender sends it
    again until a handler raises it outside the hook. Inside is told by the interrupted frames:
    the hook's own (at any of its bytecodes, the first and the last too) or one it called.
    """
    import signal
    import types

    from qpsteer.cli import _Resender, _Terminated

    seen: list[object] = []
    resender = _Resender(seen.append)
    in_hook = types.SimpleNamespace(f_code=_Resender.hook.__code__, f_back=None)
    called_from_it = types.SimpleNamespace(f_code=threading_code(), f_back=in_hook)
    for frame in (in_hook, called_from_it):
        resender.pending = None
        resender.raise_for(signal.SIGTERM, _Terminated, frame)  # inside the hook: no raise, still pending
        assert resender.pending == signal.SIGTERM
    outside = types.SimpleNamespace(
        f_code=test_a_signal_handled_inside_the_hook_stays_pending_and_is_sent_again.__code__, f_back=None
    )
    with pytest.raises(_Terminated):
        resender.raise_for(signal.SIGTERM, _Terminated, outside)
    assert resender.pending is None  # raised where it propagates: nothing more to send
    other = types.SimpleNamespace(exc_value=ValueError("a finalizer's own error"))
    resender.hook(other)
    assert seen == [other] and resender.thread is None  # any other unraisable: the previous hook
    resender.done.set()


def test_a_signal_swallowed_by_a_finalizer_still_stops_the_command() -> None:
    """SIGTERM or Ctrl-C landing in a __del__ (a ParquetWriter's, seen in CI) is raised again outside it."""
    import os
    import signal

    from qpsteer.cli import _terminate_as_interrupt, _Terminated

    class Finalized:
        def __init__(self, sig: int) -> None:
            self.sig = sig

        def __del__(self) -> None:
            os.kill(os.getpid(), self.sig)
            for _ in range(1000):  # bytecodes: the handler runs here, inside the finalizer
                pass

    import time

    # Ctrl-C as in a terminal: Python's own handler, which the command replaces while it runs. A
    # suite started as a background job of a script inherits Ctrl-C ignored, and the command then
    # leaves it ignored (test_an_ignored_ctrl_c_stays_ignored).
    ctrl_c = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        for sig, exc in ((signal.SIGTERM, _Terminated), (signal.SIGINT, KeyboardInterrupt)):
            with pytest.raises(exc), _terminate_as_interrupt():
                obj = Finalized(sig)
                del obj  # the finalizer swallows the first raise; the re-sent signal raises below
                for _ in range(2000):  # a hang detector (10 s), not a measurement: it ends at the signal
                    time.sleep(0.005)
    finally:
        signal.signal(signal.SIGINT, ctrl_c)


def test_an_ignored_ctrl_c_stays_ignored() -> None:
    """A command started with Ctrl-C ignored (a background job of a script) keeps it ignored."""
    import signal

    from qpsteer.cli import _terminate_as_interrupt

    ctrl_c = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with _terminate_as_interrupt():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL  # SIGTERM is still handled
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, ctrl_c)
