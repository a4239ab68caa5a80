"""A sweep's output folder: a rerun of a finished sweep, a sweep killed and rerun, two writers at once.

Each run ends with every case exactly once in ``sweep.parquet``; a second writer is refused before it
writes anything. The killed runs are real processes (``python -m qpsteer sweep``) stopped by SIGINT
SIGTERM and SIGKILL part way through; timeouts here only detect a hang, nothing is timed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import TINY_SWEEP

import qpsteer.cli
import qpsteer.sweep
from qpsteer.cli import sweep as sweep_cli
from qpsteer.errors import SweepLockedError, SweepMismatchError
from qpsteer.sweep import table
from qpsteer.sweep.spec import loads_spec

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and record locks")

#: The shared tiny sweep without its two extra directions: 2 laws x 10 directions, 20 cases.
TINY = TINY_SWEEP.replace("extra = [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]\n", "")

#: Long enough that a run is certainly stopped part way: 2 laws x 120 directions, 30 s each,
#: in batches of 6 cases (40 batches).
LONG = TINY.replace("t_end = 1.0", "t_end = 30.0").replace("count = 10", "count = 120")
LONG_CASES = 240


def _cases(out: Path) -> list[int]:
    return pq.read_table(out / table.TABLE, columns=["case"]).column("case").to_pylist()


@pytest.fixture()
def cli(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(qpsteer.cli, "PLUGINS", (sweep_cli,))
    return qpsteer.cli.main


@pytest.mark.slow
def test_a_rerun_of_a_finished_sweep_says_so_and_rewrites_the_outputs(cli, tmp_path, capsys) -> None:
    """The issue's crash: a rerun with nothing to do built a process pool of 0 workers (exit 1)."""
    spec, out = tmp_path / "tiny.toml", tmp_path / "out"
    spec.write_text(TINY)
    argv = ["sweep", str(spec), "--out", str(out), "--workers", "2", "--format", "svg", "--dpi", "40"]
    assert cli(argv) == 0
    assert "20 cases computed" in capsys.readouterr().err
    for name in ("sweep.parquet", "summary.md", "summary.csv", "compare.svg", "map_mp.svg"):
        (out / name).unlink()
    assert cli(argv) == 0
    err = capsys.readouterr().err
    assert "all 20 cases were already done" in err and "brought up to date" in err
    assert "Traceback" not in err
    for name in ("sweep.parquet", "summary.md", "summary.csv", "compare.svg", "map_mp.svg"):
        assert (out / name).stat().st_size > 0, name
    assert _cases(out) == list(range(20))


def test_the_default_pool_with_nothing_to_do_starts_no_workers(tmp_path) -> None:
    spec = loads_spec(TINY, "tiny.toml", "tiny")
    qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, progress=False, figures=False)
    again = qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=4, progress=False, figures=False)
    assert (again.computed, again.resumed, again.table.num_rows) == (0, 20, 20)


class _Sweep:
    """``python -m qpsteer sweep SPEC --out OUT`` in a process of its own, its stderr in a file.

    (A file, not a pipe: a test must not wait on what a killed run's processes hold open.)
    """

    def __init__(self, spec: Path, out: Path, log: Path, batch_size: int | None = 6) -> None:
        """Start the sweep; small batches (the default, 6 cases) write chunks soon and often."""
        argv = [sys.executable, "-m", "qpsteer", "sweep", str(spec), "--out", str(out), "--workers", "2"]
        if batch_size is not None:
            argv += ["--batch-size", str(batch_size)]
        self.log, self.out = log, out
        with log.open("w") as err:
            self.proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err)

    def wait(self, timeout: float = 600.0) -> tuple[int, str]:
        rc = self.proc.wait(timeout=timeout)  # a hang detector, not a measurement
        return rc, self.log.read_text()

    def wait_for_chunks(self, count: int = 1, timeout: float = 300.0) -> None:
        """Wait until OUT holds ``count`` finished chunks (the run is then part way through)."""
        for _ in range(int(timeout / 0.02)):  # a hang detector (a count of polls), not a measurement
            if len(list((self.out / "chunks").glob("part-*.parquet"))) >= count:
                return
            assert self.proc.poll() is None, f"the sweep ended early: {self.log.read_text()[-2000:]}"
            time.sleep(0.02)
        pytest.fail("no chunk was written (hang)")


def _processes_writing(out: Path) -> list[int]:
    """The processes whose command line names ``out`` (a sweep and its pool workers); Linux only."""
    found = []
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            if str(out).encode() in (proc / "cmdline").read_bytes():
                found.append(int(proc.name))
        except OSError:
            continue
    return found


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=["SIGINT", "SIGTERM", "SIGKILL"]
)
def test_a_killed_sweep_reruns_to_every_case_exactly_once(tmp_path, sig) -> None:
    spec, out = tmp_path / "long.toml", tmp_path / "out"
    spec.write_text(LONG)
    run = _Sweep(spec, out, tmp_path / "first.log")
    run.wait_for_chunks()
    run.proc.send_signal(sig)
    if sig == signal.SIGINT:
        # A Ctrl-C that lands while the process is inside a native call can be absorbed there (seen
        # once in a run of the whole suite under load: the sweep ran to its end). An absorbed one
        # shows as chunks still being written; a handled one writes none (the pool only finishes the
        # batches it runs, which takes its time under load). Press again only after an absorbed one.
        def chunks() -> int:
            return len(list((out / "chunks").glob("part-*.parquet")))

        seen = chunks()
        for _ in range(300):  # a count of polls: a hang detector, not a measurement
            try:
                run.proc.wait(timeout=1.0)
                break
            except subprocess.TimeoutExpired:
                if chunks() >= seen + 2:
                    run.proc.send_signal(sig)
                    seen = chunks()
    rc, err = run.wait()
    if sig == signal.SIGINT:
        assert rc == 130 and "interrupted" in err, err[-2000:]
    elif sig == signal.SIGTERM:  # a job scheduler's stop: as Ctrl-C, the lock released, chunks kept
        assert rc == 143 and "terminated (SIGTERM)" in err, err[-2000:]
    else:
        assert rc == -signal.SIGKILL
    if Path("/proc/self/cmdline").exists():  # the pool's workers end with the sweep, killed or not
        for _ in range(1200):  # up to about 60 s of polls: a hang detector, not a measurement
            if not _processes_writing(out):
                break
            time.sleep(0.05)
        assert _processes_writing(out) == [], "orphaned pool workers"
    kept = len(list((out / "chunks").glob("part-*.parquet")))
    assert kept >= 1 and kept < LONG_CASES // 6  # stopped part way through
    # the rerun in the default batches: which cases are done is read from the chunks, not their sizes
    rc, err = _Sweep(spec, out, tmp_path / "rerun.log", batch_size=None).wait()
    assert rc == 0, err[-2000:]
    resumed = int(err.split(" found in ")[0].rsplit("(", 1)[1])
    assert 6 <= resumed < LONG_CASES and f"{LONG_CASES - resumed} cases computed" in err
    assert _cases(out) == list(range(LONG_CASES))  # every case, exactly once
    assert list((out / "chunks").glob("*.tmp")) == []


_HOLDER = r"""
import sys
from qpsteer.sweep import table
with table.writer_lock(sys.argv[1]):
    print("locked", flush=True)
    sys.stdin.read()  # hold the lock until the test closes stdin
"""


def _holder(out: Path) -> subprocess.Popen[str]:
    argv = [sys.executable, "-c", _HOLDER, str(out)]
    return subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def test_a_second_writer_is_refused_before_it_writes(tmp_path, cli, capsys) -> None:
    spec = loads_spec(TINY, "tiny.toml", "tiny")
    holder = _holder(tmp_path)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        with pytest.raises(SweepLockedError, match=f"another sweep \\(process {holder.pid}\\)"):
            qpsteer.sweep.run(spec, out=tmp_path, workers=1, progress=False)
        assert not (tmp_path / table.MANIFEST).exists() and not list((tmp_path / "chunks").glob("*"))
        toml = tmp_path.parent / f"{tmp_path.name}.toml"
        toml.write_text(TINY)
        assert cli(["sweep", str(toml), "--out", str(tmp_path), "--workers", "1"]) == 2
        assert "is being written by another sweep" in capsys.readouterr().err
    finally:
        holder.communicate(input="", timeout=60)
    # The holder has ended (its lock with it): the folder is free again.
    done = qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, progress=False, figures=False)
    assert done.computed == 20 and _cases(tmp_path) == list(range(20))


def test_a_killed_writer_leaves_no_lock_behind(tmp_path) -> None:
    holder = _holder(tmp_path)
    assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
    holder.kill()
    holder.wait(timeout=60)
    with table.writer_lock(tmp_path) as root:
        assert (root / table.LOCK).read_text().split() == [str(os.getpid()), "sweep"]


def test_two_writers_in_one_process_are_refused_too(tmp_path) -> None:
    with table.writer_lock(tmp_path), pytest.raises(SweepLockedError, match="this process"):
        qpsteer.sweep.run(loads_spec(TINY, "tiny.toml", "tiny"), out=tmp_path, workers=1, progress=False)


@pytest.mark.slow
def test_two_sweeps_started_into_one_folder_at_once(tmp_path) -> None:
    """One runs to the end, the other is refused (exit 2) and writes nothing; every case once."""
    spec, out = tmp_path / "long.toml", tmp_path / "out"
    spec.write_text(LONG)
    first = _Sweep(spec, out, tmp_path / "first.log")
    first.wait_for_chunks()
    rc, err = _Sweep(spec, out, tmp_path / "second.log").wait()
    assert rc == 2 and f"another sweep (process {first.proc.pid})" in err, err[-2000:]
    rc, err = first.wait()
    assert rc == 0, err[-2000:]
    assert _cases(out) == list(range(LONG_CASES))


def _damage_column(path: Path, column: str) -> None:
    """Overwrite the start of ``column``'s data in the chunk at ``path`` (its page header)."""
    meta = pq.ParquetFile(path).metadata.row_group(0)
    names = [meta.column(i).path_in_schema for i in range(meta.num_columns)]
    chunk = meta.column(names.index(column))
    start = chunk.dictionary_page_offset or chunk.data_page_offset
    data = bytearray(path.read_bytes())
    data[start : start + 16] = b"\xff" * 16
    path.write_bytes(bytes(data))


def test_damaged_and_misnamed_chunks_are_computed_again(tmp_path) -> None:
    spec = loads_spec(TINY, "tiny.toml", "tiny")
    qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, batch_size=5, progress=False, figures=False)
    chunks = sorted((tmp_path / "chunks").glob("part-*.parquet"))
    # The reliability campaign's case: the case column reads, another column does not.
    _damage_column(chunks[0], "max_rate")
    assert pq.read_table(chunks[0], columns=["case"]).num_rows == 5
    with pytest.raises(Exception):  # noqa: B017 - pyarrow's own error: the chunk is damaged
        pq.read_table(chunks[0])
    # A chunk copied under another batch's name: it does not hold the cases its name says.
    first, count = (int(x) for x in chunks[1].stem.split("-")[1:])
    (chunks[1].parent / f"part-{first + 100:09d}-{count:06d}.parquet").write_bytes(chunks[1].read_bytes())
    (tmp_path / "chunks" / "part-000000007-000003.tmp").write_bytes(b"half a chunk")
    warnings: list[str] = []
    done = table.done_cases(tmp_path, spec, warnings.append)
    assert len(warnings) == 2 and all("removing chunk" in w for w in warnings), warnings
    assert "cannot be read whole" in warnings[0] and "not the 5 distinct cases from 105" in warnings[1]
    assert len(done) == 15 and not list((tmp_path / "chunks").glob("*.tmp"))
    again = qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, batch_size=5, progress=False)
    assert again.computed == 5 and _cases(tmp_path) == list(range(20))


def test_overlapping_chunks_count_each_case_once(tmp_path, capsys) -> None:
    """Chunks of another run of the same spec (another batch size) copied in: no case weighs double."""
    spec = loads_spec(TINY, "tiny.toml", "tiny")
    a, b = tmp_path / "a", tmp_path / "b"
    qpsteer.sweep.run_sweep(spec, out=a, workers=1, batch_size=5, progress=False, figures=False)
    qpsteer.sweep.run_sweep(spec, out=b, workers=1, batch_size=4, progress=False, figures=False)
    copied = b / "chunks" / "part-000000004-000004.parquet"  # cases 4-7, across two of a's chunks
    (a / "chunks" / copied.name).write_bytes(copied.read_bytes())
    again = qpsteer.sweep.run_sweep(spec, out=a, workers=1, progress=False, figures=False)
    assert again.computed == 0 and _cases(a) == list(range(20)) and again.table.num_rows == 20
    assert "4 rows of" in capsys.readouterr().err


@pytest.mark.parametrize("damage", ["cut short", "not an object", "empty"])
def test_a_damaged_manifest_beside_this_sweeps_chunks_is_written_again(damage, tmp_path, capsys) -> None:
    # Before: a sweep.json that could not be read made the folder "another sweep ('?')": the
    # finished chunks could not be resumed.
    spec = loads_spec(TINY, "tiny.toml", "tiny")
    qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, progress=False, figures=False, report=False)
    chunks = sorted((tmp_path / "chunks").glob("part-*.parquet"))
    assert len(chunks) >= 1
    chunks[0].unlink()  # one batch still to compute
    manifest = tmp_path / table.MANIFEST
    text = manifest.read_text()
    manifest.write_text({"cut short": text[:20], "not an object": "[1, 2]", "empty": ""}[damage])
    done = qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, progress=False, figures=False, report=False)
    assert "could not be read; written again" in capsys.readouterr().err
    assert 0 < done.computed < spec.n_cases  # the other chunks were kept
    assert _cases(tmp_path) == list(range(spec.n_cases))
    assert json.loads(manifest.read_text())["fingerprint"] == spec.fingerprint()


def test_a_damaged_manifest_beside_another_sweeps_chunks_is_refused(tmp_path) -> None:
    other = loads_spec(TINY.replace("torque = 1.0", "torque = 0.5"), "other.toml", "other")
    qpsteer.sweep.run_sweep(other, out=tmp_path, workers=1, progress=False, figures=False, report=False)
    (tmp_path / table.MANIFEST).write_text("{bad")
    spec = loads_spec(TINY, "tiny.toml", "tiny")
    with pytest.raises(
        SweepMismatchError, match=r"cannot be read \(damaged\?\) and .* holds chunks of another sweep"
    ):
        qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, progress=False, figures=False, report=False)
