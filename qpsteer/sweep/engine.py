"""Batches of sweep cases and where they run: this process, a process pool, or a Dask cluster.

A :class:`Batch` is one :func:`qpsteer.simulate_batch` call: cases of one law group (a law with
one parameter set), each a torque direction from an initial state. :func:`run_batch` computes it
and returns its rows as a :class:`pyarrow.Table` (the cases' inputs and the metrics of
:meth:`TrajectoryBatch.columns`). :func:`execute` runs batches

- in this process (``workers=1``),
- in a :class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` processes (the default, one
  per core), or
- as tasks on a ``dask.distributed`` cluster (``scheduler`` an address such as
  ``"tcp://10.0.0.1:8786"``, a :class:`distributed.Client`, or ``"local"`` for a
  :class:`distributed.LocalCluster` of ``workers`` single-threaded processes). The task is
  :func:`run_batch` with a picklable :class:`Batch`, so the workers need only qpsteer installed.

and hands each finished batch's table to a callback, in the order they finish.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from qpsteer._validate import FloatArray
from qpsteer.errors import ParameterError
from qpsteer.model.array import CMGArray
from qpsteer.sweep.cases import LawGroup, case_id
from qpsteer.sweep.spec import SweepSpec

__all__ = [
    "CONNECT_TIMEOUT",
    "DEFAULT_BATCH",
    "Batch",
    "case_histories",
    "case_numbers",
    "default_batch_size",
    "execute",
    "make_batches",
    "run_batch",
]

#: Most cases per batch by default: large enough for the batched laws' vectorisation, small enough
#: that a sweep gives each worker several batches (progress, resumption, balance).
DEFAULT_BATCH = 2000

#: Seconds to wait for a Dask scheduler given by address before giving up.
CONNECT_TIMEOUT = 30.0


@dataclass(frozen=True, eq=False)
class Batch:
    """One ``simulate_batch`` call: B cases of one law group (picklable, a Dask task's argument).

    It carries only its own cases' inputs, not the whole spec, so a task stays small however many
    directions the sweep has.

    Attributes:
        array: The CMG array.
        group: The law group.
        cases: Case numbers, shape (B,): case ``c`` is group ``c // (S K)``, initial state
            ``(c // K) % S`` and direction ``c % K`` (S states, K directions of the spec).
        state_index: Each case's initial-state index, shape (B,).
        direction_index: Each case's direction index, shape (B,).
        directions: Each case's unit torque direction, shape (B, 3).
        theta0: Each case's initial gimbal angles, rad, shape (B, n).
        torque: Magnitude of the request, N m.
        t_end: Duration, s.
        dt: Control interval, s.
        rate_limit: Gimbal rate limit, rad/s.
        m_threshold: Singular threshold of the reach metrics (None: ``simulate_batch``'s default).
    """

    array: CMGArray
    group: LawGroup
    cases: np.ndarray
    state_index: np.ndarray
    direction_index: np.ndarray
    directions: FloatArray
    theta0: FloatArray
    torque: float
    t_end: float
    dt: float
    rate_limit: float
    m_threshold: float | None


def default_batch_size(spec: SweepSpec, workers: int) -> int:
    """:data:`DEFAULT_BATCH`, or fewer so that one law group alone fills ``workers`` batches."""
    per_group = len(spec.theta0) * len(spec.directions)
    return max(1, min(DEFAULT_BATCH, math.ceil(per_group / max(1, workers))))


def make_batches(spec: SweepSpec, cases: np.ndarray, batch_size: int) -> list[Batch]:
    """The cases (sorted case numbers) split into batches of at most ``batch_size``, one group each."""
    k, s = len(spec.directions), len(spec.theta0)
    out: list[Batch] = []
    groups = cases // (k * s)
    for g in np.unique(groups):
        mine = cases[groups == g]
        for start in range(0, len(mine), batch_size):
            c = mine[start : start + batch_size]
            s_idx, d_idx = (c // k) % s, c % k
            batch = Batch(
                spec.array, spec.groups[int(g)], c, s_idx, d_idx, spec.directions[d_idx], spec.theta0[s_idx],
                spec.torque, spec.t_end, spec.dt, spec.rate_limit, spec.m_threshold,
            )  # fmt: skip
            out.append(batch)
    return out


def _inputs(batch: Batch) -> dict[str, Any]:
    group, n_cases, dirs = batch.group, len(batch.cases), batch.directions
    cols: dict[str, Any] = {
        "case": pa.array(batch.cases, pa.int64()),
        "case_id": [
            case_id(group.label, int(s), int(d)) for s, d in zip(batch.state_index, batch.direction_index)
        ],
        "law": [group.name] * n_cases,
        "group": [group.label] * n_cases,
        "params": [json.dumps(group.params, sort_keys=True)] * n_cases,
        "direction_index": pa.array(batch.direction_index, pa.int32()),
        "dir_x": dirs[:, 0],
        "dir_y": dirs[:, 1],
        "dir_z": dirs[:, 2],
        "theta0_index": pa.array(batch.state_index, pa.int32()),
    }
    for j in range(batch.array.n):
        cols[f"theta0_{j}"] = batch.theta0[:, j]
    return cols


def _simulate(batch: Batch, keep_steps: bool = False) -> Any:
    from qpsteer.sim.batch import simulate_batch

    kwargs: dict[str, Any] = {"rate_limit": batch.rate_limit}
    if batch.m_threshold is not None:
        kwargs["m_threshold"] = batch.m_threshold
    law = batch.group.make(batch.rate_limit)
    hdot: FloatArray = batch.torque * batch.directions
    return simulate_batch(
        batch.array, law, hdot, batch.t_end, batch.dt, batch.theta0, method="sampled",
        keep_steps=keep_steps, **kwargs,
    )  # fmt: skip


def simulate_cases(batch: Batch) -> dict[str, np.ndarray]:
    """The batch's :func:`qpsteer.simulate_batch` run: its ``TrajectoryBatch.columns()``."""
    result: dict[str, np.ndarray] = _simulate(batch).columns()
    return result


def case_numbers(spec: SweepSpec, ids: Sequence[str]) -> np.ndarray:
    """The case numbers of case ids (``"<group>/s<state>/d<direction>"``, as the table has them).

    Raises:
        UnknownNameError: An id names no case of the spec (the message suggests the likely one).
    """
    from qpsteer.errors import UnknownNameError, did_you_mean

    k, s = len(spec.directions), len(spec.theta0)
    labels = [g.label for g in spec.groups]
    out = []
    for text in ids:
        label, _, rest = str(text).rpartition("/s")
        state, _, direction = rest.partition("/d")
        try:
            g, si, di = labels.index(label), int(state), int(direction)
            if not (0 <= si < s and 0 <= di < k):
                raise ValueError
        except ValueError:
            example = case_id(labels[0], 0, 0)
            hint = did_you_mean(label, labels) if label not in labels else ""
            raise UnknownNameError(
                f"no case {text!r} in sweep {spec.name!r}{hint}: a case id is "
                f"<law group>/s<state>/d<direction> (e.g. {example!r}) with a law group of "
                f"{', '.join(labels)}, states 0..{s - 1}, "
                f"directions 0..{k - 1}"
            ) from None
        out.append((g * s + si) * k + di)
    return np.asarray(out, dtype=np.int64)


def case_histories(spec: SweepSpec, ids: Sequence[str]) -> list[dict[str, Any]]:
    """Re-run the cases ``ids`` as the sweep ran them, keeping their time series.

    The same :func:`qpsteer.simulate_batch` call as the sweep's (sampled, the spec's settings), on a
    batch of these cases alone: each case's metrics equal its row in the table to round-off (a batch
    of another size may take other vectorised paths through numpy, so not always to the last bit).
    Returns, per id in order, its row (the table's columns) and ``steps``: the series of
    :attr:`qpsteer.sim.TrajectoryBatch.SERIES`.

    Raises:
        UnknownNameError: An id names no case of the spec.
    """
    numbers = case_numbers(spec, ids)
    order = np.argsort(numbers, kind="stable")
    found: dict[int, dict[str, Any]] = {}
    for batch in make_batches(spec, numbers[order], DEFAULT_BATCH):
        result = _simulate(batch, keep_steps=True)
        inputs = {
            name: col.to_pylist() if isinstance(col, pa.Array) else list(col)
            for name, col in _inputs(batch).items()
        }
        cols = result.columns()
        for j, c in enumerate(batch.cases.tolist()):
            row = {name: col[j] for name, col in inputs.items()}
            row.update({name: col[j] for name, col in cols.items()})
            row = {name: v.item() if isinstance(v, np.generic) else v for name, v in row.items()}
            found[int(c)] = {"row": row, "steps": result.steps(j)}
    return [found[int(c)] for c in numbers]


def run_batch(batch: Batch) -> pa.Table:
    """Simulate one batch; its rows: the cases' inputs, then the metrics (one row per case)."""
    cols = _inputs(batch)
    for name, values in simulate_cases(batch).items():
        cols[name] = values
    return pa.table(cols)


def one_batch_thread() -> None:
    """In a worker process of a pool that already uses every core: batched laws on one thread each.

    (``qpsteer.laws.batch.WORKERS`` threads per process would put twice as many threads as cores
    on a 2-core machine.)
    """
    from qpsteer.laws import batch

    batch.WORKERS = 1


#: Seconds between a pool worker's checks that the sweep process that started it is still alive.
PARENT_CHECK = 0.5


def _exit_with_parent(parent: int) -> None:
    """End this pool worker when the process ``parent`` has ended (it was killed, SIGKILL included).

    An orphaned worker would otherwise wait for ever on the pool's queue, whose pipe its sibling
    workers keep open: a killed sweep left its workers running (and holding its terminal's output).
    """
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_CHECK)
        os._exit(1)

    threading.Thread(target=watch, name="qpsteer-parent-watch", daemon=True).start()


def _pool_worker(parent: int) -> None:
    """The initializer of a local pool's worker: one batch thread, and an end with the parent."""
    one_batch_thread()
    _exit_with_parent(parent)


def first_conversion() -> None:
    """Convert one numpy array with pyarrow in this process, before it forks a pool of workers.

    pyarrow imports pandas, when pandas is installed, the first time it converts a numpy array (a
    large import). Without this, each pool worker imported it on its first batch (the cores' time
    while the cases run) and this process once more when it assembled the table; a forked worker
    inherits it. Without pandas it imports nothing.
    """
    pa.array(np.zeros(1))


def _local(batches: Sequence[Batch], workers: int) -> Iterator[pa.Table]:
    if not batches:  # everything was already done: no pool to start
        return
    if workers == 1 or len(batches) == 1:
        for b in batches:
            yield run_batch(b)
        return
    first_conversion()  # once here, not once per worker
    with ProcessPoolExecutor(
        max_workers=min(workers, len(batches)), initializer=_pool_worker, initargs=(os.getpid(),)
    ) as pool:
        futures = [pool.submit(run_batch, b) for b in batches]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            for fut in futures:
                fut.cancel()


def _client(scheduler: Any, workers: int) -> tuple[Any, Callable[[], None]]:
    """A ``distributed.Client`` for ``scheduler`` and what closes what was opened here."""
    from distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        return scheduler, lambda: None
    if scheduler == "local":
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
            host="127.0.0.1",
        )  # fmt: skip
        client = Client(cluster)
        client.run(one_batch_thread)  # one thread per worker process: the cluster uses every core

        def close() -> None:
            client.close()
            cluster.close()

        return client, close
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ParameterError(f"scheduler must be None, 'local', an address or a Client, got {scheduler!r}")
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT)
    except OSError as exc:
        raise ParameterError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from exc
    return client, client.close


def _dask(batches: Sequence[Batch], scheduler: Any, workers: int) -> Iterator[pa.Table]:
    from distributed import as_completed as dask_completed

    client, close = _client(scheduler, workers)
    try:
        futures = [client.submit(run_batch, b, pure=False) for b in batches]
        try:
            for fut in dask_completed(futures):
                yield fut.result()
        finally:
            client.cancel(futures)
    finally:
        close()


def execute(
    batches: Sequence[Batch],
    on_done: Callable[[Batch, pa.Table], None],
    scheduler: Any = None,
    workers: int | None = None,
) -> None:
    """Run ``batches`` and call ``on_done(batch, table)`` for each as it finishes.

    Args:
        batches: The batches to run.
        on_done: Called in this process with each batch and its :func:`run_batch` table.
        scheduler: None (a local process pool), ``"local"`` (a new ``LocalCluster``), the address of
            a running Dask scheduler, or a ``distributed.Client``.
        workers: Processes of the local pool or the ``LocalCluster``; default ``os.cpu_count()``.

    Raises:
        ParameterError: ``workers`` is not an integer >= 1, or the scheduler cannot be reached.
    """
    n = (os.cpu_count() or 1) if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    if not batches:  # nothing to run: start neither a pool nor a cluster
        return
    by_cases = {int(b.cases[0]): b for b in batches}
    tables = _local(batches, n) if scheduler is None else _dask(batches, scheduler, n)
    for table in tables:
        first = table.column("case")[0].as_py()
        on_done(by_cases[first], table)
