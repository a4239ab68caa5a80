"""``qpsteer.sweep.run``: a sweep spec to a table of cases, resumable, with its summary and figures.

>>> import pyarrow.compute as pc
>>> import qpsteer.sweep
>>> table = qpsteer.sweep.run("paper_small", out="results/sweep")       # doctest: +SKIP
>>> table.filter(pc.equal(table["group"], "sr+null"))["reach_singular"]  # doctest: +SKIP

With ``out``, finished batches are written as Parquet chunks as they come, and a rerun of the same
spec into the same ``out`` computes only the cases no chunk holds (:mod:`qpsteer.sweep.table`).
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from qpsteer.errors import InputTypeError, ParameterError
from qpsteer.sweep import engine, table
from qpsteer.sweep.spec import SweepSpec, load_spec

__all__ = ["SweepRun", "run", "run_sweep"]


@dataclass
class SweepRun:
    """What :func:`run_sweep` did: the table, the cases computed now, the files written, the times.

    Attributes:
        table: One row per case (see :func:`run`).
        computed: Number of cases computed by this call (0 when everything was already done).
        resumed: Number of cases found in the output directory's chunks.
        files: The files written (table, summaries, figures), empty without ``out``.
        elapsed: Wall time of the call, s.
        compute_time: Wall time of the batches alone (first submitted to last finished, the
            chunks' writing included), s.
    """

    table: pa.Table
    computed: int
    resumed: int
    files: list[Path]
    elapsed: float
    compute_time: float


def _spec(spec: SweepSpec | str | Path) -> SweepSpec:
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, (str, Path)):
        return load_spec(spec)
    raise InputTypeError(
        f"spec must be a SweepSpec, a path or a shipped spec name, got {type(spec).__name__}"
    )


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def run_sweep(
    spec: SweepSpec | str | Path,
    scheduler: Any = None,
    out: str | Path | None = None,
    *,
    workers: int | None = None,
    batch_size: int | None = None,
    progress: bool = True,
    figures: bool = True,
    fmt: str = "png",
    dpi: int = 100,
    report: bool = True,
    report_source: str | None = None,
) -> SweepRun:
    """:func:`run`, returning a :class:`SweepRun` (how many cases were computed, the files).

    With ``out`` and ``report``, ``report.html`` (:mod:`qpsteer.htmlreport`) is written there too:
    the ranking, a reach map per law and the worst cases' time histories; ``report_source`` is how
    its re-run command names the spec (default: its file or name).

    With ``out``, the call holds ``out``'s writer lock (:func:`qpsteer.sweep.table.writer_lock`)
    from before it reads the directory until the table, summaries and figures are written.
    """
    t0 = time.perf_counter()
    sp = _spec(spec)
    n_workers = (os.cpu_count() or 1) if workers is None else _positive_int(workers, "workers")
    size = (
        engine.default_batch_size(sp, n_workers)
        if batch_size is None
        else _positive_int(batch_size, "batch_size")
    )
    with table.writer_lock(out) if out is not None else nullcontext(None) as root:
        if root is not None:
            table.open_out(root, sp, _warn)
        done = table.done_cases(root, sp, _warn) if root is not None else np.zeros(0, dtype=np.int64)
        todo = np.setdiff1d(np.arange(sp.n_cases, dtype=np.int64), done)
        batches = engine.make_batches(sp, todo, size)
        kept: list[pa.Table] = []
        bar = _bar(sp, len(done), progress)

        def finished(batch: engine.Batch, rows: pa.Table) -> None:
            if root is not None:
                table.write_chunk(root, sp, rows)
            else:
                kept.append(rows)
            if bar is not None:
                bar.update(len(batch.cases))

        t_compute = time.perf_counter()
        try:
            engine.execute(batches, finished, scheduler=scheduler, workers=n_workers)
        finally:
            if bar is not None:
                bar.close()
        t_compute = time.perf_counter() - t_compute
        files: list[Path] = []
        if root is not None:
            result = table.assemble(root, sp, _warn)
            files.append(root / table.TABLE)
            files += table.write_summary(root, sp, result)
            reports: list[Path] = []

            def write_html() -> None:
                if report:
                    from qpsteer.htmlreport import write_report
                    from qpsteer.htmlreport.sweeps import sweeps_section

                    reports.append(write_report(root, [sweeps_section(sp, result, report_source)]))

            if figures:
                from qpsteer.sweep.figures import write_figures

                files += write_figures(root, sp, result, fmt, dpi, meanwhile=write_html)  # in parallel
            else:
                write_html()
            files += reports
        else:
            result = table.sort_cases(pa.concat_tables(kept, promote_options="default"))
    return SweepRun(result, len(todo), len(done), files, time.perf_counter() - t0, t_compute)


def run(
    spec: SweepSpec | str | Path,
    scheduler: Any = None,
    out: str | Path | None = None,
    *,
    workers: int | None = None,
    batch_size: int | None = None,
    progress: bool = True,
    figures: bool = True,
    fmt: str = "png",
    dpi: int = 100,
) -> pa.Table:
    """Run a sweep: every law group from every initial state along every torque direction.

    Args:
        spec: A :class:`~qpsteer.sweep.spec.SweepSpec`, a spec file path, or a shipped spec's name
            (``"paper_small"``, ``"paper_2000"``, ``"grid_random"``, ``"hemisphere"``).
        scheduler: None: a local pool of ``workers`` processes; ``"local"``: a new
            ``dask.distributed.LocalCluster`` of ``workers`` single-threaded workers; the address of a
            running Dask scheduler (``"tcp://host:8786"``) or a ``distributed.Client``: its cluster.
        out: Output directory (Parquet chunks, ``sweep.parquet``, ``summary.csv``, ``summary.md``,
            figures); resumed when it holds this spec's chunks. None: nothing is written.
        workers: Processes; default ``os.cpu_count()``. 1 runs in this process.
        batch_size: Cases per ``simulate_batch`` call; default
            :func:`~qpsteer.sweep.engine.default_batch_size`.
        progress: Show a progress bar (tqdm, on stderr) with cases per second and the time left.
        figures: With ``out``, also draw the maps and the comparison (:mod:`qpsteer.sweep.figures`).
        fmt: Figure format: ``"png"``, ``"pdf"`` or ``"svg"``.
        dpi: Resolution of png figures.

    Returns:
        A :class:`pyarrow.Table`, one row per case sorted by ``case``: ``case`` (number), ``case_id``
        (``"<group>/s<state>/d<direction>"``), ``law``, ``group`` (law and parameters), ``params``
        (JSON), ``direction_index``, ``dir_x``, ``dir_y``, ``dir_z`` (unit direction),
        ``theta0_index``, ``theta0_0..`` (rad), then the columns of ``TrajectoryBatch.columns()``
        (``status``, ``message``, ``min_m``, ``reach_singular``, ``reach_rate``, ``max_rate``, ...).

    Raises:
        ProblemFileError: A malformed spec file (the message names the file and the key).
        SweepMismatchError: ``out`` holds another spec's results.
        SweepLockedError: Another sweep is writing to ``out`` (it holds ``out/sweep.lock``).
        ParameterError: ``workers`` or ``batch_size`` is not an integer >= 1; the scheduler is
            unreachable.
    """
    return run_sweep(
        spec, scheduler, out, workers=workers, batch_size=batch_size, progress=progress,
        figures=figures, fmt=fmt, dpi=dpi,
    ).table  # fmt: skip


def _warn(message: str) -> None:
    sys.stderr.write(f"qpsteer: warning: {message}\n")


def _bar(spec: SweepSpec, done: int, progress: bool) -> Any:
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(
        total=spec.n_cases, initial=done, unit="case", desc=spec.name, file=sys.stderr,
        dynamic_ncols=True, smoothing=0.05,
    )  # fmt: skip
