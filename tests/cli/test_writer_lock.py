"""One writer per output folder: every command that writes ``--out`` refuses a second writer.

``qpsteer._outlock.writer_lock``: a POSIX record lock on ``OUT/qpsteer.lock`` (a sweep's is
``OUT/sweep.lock``, tests/sweep/test_sweep_resume.py), held by ``qpsteer.cli.main`` for the whole
command from its ``--out`` check, and by ``run_campaign`` and ``run_single`` as library calls.
Before it, two ``qpsteer reproduce --out X`` started together both ran, both exited 0, and their
files interleaved in X.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

import qpsteer
from qpsteer import campaign, cli
from qpsteer._outlock import OUT_LOCK, writer_lock
from qpsteer.cli.common import EXIT_OK, EXIT_USAGE
from qpsteer.errors import OutputLockedError, QpsteerError, SweepLockedError

_HOLDER = r"""
import sys
from qpsteer._outlock import writer_lock
with writer_lock(sys.argv[1]):
    print("locked", flush=True)
    sys.stdin.read()  # hold the lock until the test closes stdin
"""


@pytest.fixture
def holder(tmp_path: Path):
    """A process holding ``tmp_path / "out"``'s writer lock until the test ends."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        yield out, proc
    finally:
        proc.communicate(input="", timeout=60)


#: Every command that writes ``--out``, at its cheapest (each would write files into OUT).
COMMANDS = {
    "reproduce": ["reproduce", "--laws", "sr", "--maneuvers", "x_axis", "--no-ikp"],
    "run": ["run", "x_axis", "--law", "sr"],
    "compare": ["compare", "x_axis", "--laws", "sr,mp"],
    "atlas": ["atlas", "--directions", "20"],
    "slew": ["slew", "slew_60deg", "--laws", "sr"],
    "codegen": ["codegen", "--law", "sr", "--array", "pyramid"],
    "sweep": ["sweep", "paper_small"],
    "optimize": ["optimize", "x_axis", "--samples", "20", "--laws", "sr"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_refuses_a_folder_another_process_writes(command, holder, capsys) -> None:
    out, proc = holder
    before = sorted(p.name for p in out.iterdir())
    assert before == [OUT_LOCK]
    rc = cli.main([*COMMANDS[command], "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert rc == EXIT_USAGE, err[-2000:]
    assert f"{out} is being written by another command (process {proc.pid})" in err
    assert sorted(p.name for p in out.iterdir()) == before  # nothing written


def test_report_refuses_the_folder_it_would_write_into(holder, capsys) -> None:
    out, proc = holder
    assert cli.main(["report", str(out), "-q"]) == EXIT_USAGE
    assert f"another command (process {proc.pid})" in capsys.readouterr().err
    assert not (out / "report.html").exists()


def test_run_campaign_as_a_library_call_refuses_it_too(holder) -> None:
    out, proc = holder
    plan = campaign.plan_runs([qpsteer.load_maneuver("x_axis")], ["sr"], ikp=False)
    with pytest.raises(OutputLockedError, match=f"process {proc.pid}") as info:
        campaign.run_campaign(plan, out, figures=False, report=False)
    assert isinstance(info.value, QpsteerError) and isinstance(info.value, RuntimeError)
    with pytest.raises(OutputLockedError):
        campaign.run_single(plan.runs[0], out, figures=False, report=False)
    assert sorted(p.name for p in out.iterdir()) == [OUT_LOCK]


def test_the_folder_is_free_again_when_the_command_ends(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    argv = [*COMMANDS["run"], "--out", str(out), "-q", "--no-figures", "--no-report"]
    assert cli.main(argv) == EXIT_OK
    assert not (out / OUT_LOCK).exists()  # a results folder holds results only
    assert cli.main(argv) == EXIT_OK, capsys.readouterr().err  # the first one let go of it
    with writer_lock(out) as root:  # and so did this process
        assert (root / OUT_LOCK).read_text().split() == [str(os.getpid()), "command"]


def test_a_killed_writer_leaves_no_lock_behind(tmp_path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
    proc.kill()
    proc.wait(timeout=60)
    with writer_lock(out) as root:
        assert (root / OUT_LOCK).read_text().split() == [str(os.getpid()), "command"]


def test_another_thread_of_this_process_is_refused_the_same_thread_may_nest(tmp_path) -> None:
    out = tmp_path / "out"
    errors: list[BaseException] = []

    def second() -> None:
        try:
            with writer_lock(out):
                pass
        except BaseException as exc:  # handed to the test thread
            errors.append(exc)

    with writer_lock(out):
        with writer_lock(out):  # a command holding its --out calls run_campaign into it
            pass
        thread = threading.Thread(target=second)
        thread.start()
        thread.join(timeout=60)
        assert len(errors) == 1 and isinstance(errors[0], OutputLockedError)
        assert "another command of this process" in str(errors[0])
        plan = campaign.plan_runs([qpsteer.load_maneuver("x_axis")], ["sr"], ikp=False)
        result = campaign.run_campaign(plan, out, figures=False, report=False)  # nested: allowed
        assert [r.status for r in result.runs] == ["success"]
    with writer_lock(out):  # the nested calls let go: the lock is free after the outer one
        pass


def test_a_sweeps_lock_is_its_own_error_and_does_not_nest(tmp_path) -> None:
    from qpsteer.sweep import table

    assert issubclass(SweepLockedError, OutputLockedError)
    with table.writer_lock(tmp_path), pytest.raises(SweepLockedError, match="another sweep of this process"):
        with table.writer_lock(tmp_path):
            pass
    with table.writer_lock(tmp_path), writer_lock(tmp_path):  # two lock files: a sweep and a command
        assert {p.name for p in tmp_path.iterdir()} == {table.LOCK, OUT_LOCK}


def test_a_bad_out_is_a_named_error_before_any_lock(tmp_path) -> None:
    from qpsteer.errors import InputTypeError

    with pytest.raises(InputTypeError), writer_lock(3.5):  # type: ignore[arg-type]
        pass


_CONTENDER = r"""
import os, sys
from qpsteer._outlock import writer_lock
from qpsteer.errors import OutputLockedError
out, rounds = sys.argv[1], int(sys.argv[2])
held = refused = 0
while held < rounds:
    try:
        with writer_lock(out):
            # inside: no other process may be; O_EXCL fails if one is
            fd = os.open(os.path.join(out, "inside"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            os.close(fd)
            os.unlink(os.path.join(out, "inside"))
            held += 1
    except OutputLockedError:
        refused += 1
print(held, refused)
"""


def test_writers_that_remove_the_lock_file_still_exclude_each_other(tmp_path) -> None:
    # Each writer removes its lock file as it lets go; one that opened that file just before must
    # not hold the lock of a file no longer at the path while a third locks the new one.
    out = tmp_path / "out"
    out.mkdir()
    procs = [
        subprocess.Popen([sys.executable, "-c", _CONTENDER, str(out), "300"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
        for _ in range(3)
    ]  # fmt: skip
    results = [p.communicate(timeout=600) for p in procs]
    for p, (stdout, stderr) in zip(procs, results, strict=True):
        assert p.returncode == 0, stderr[-2000:]  # FileExistsError: two writers were inside at once
        assert int(stdout.split()[0]) == 300
    assert sorted(x.name for x in out.iterdir()) == []
