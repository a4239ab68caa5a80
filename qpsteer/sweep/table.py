"""A sweep's output directory: Parquet chunks as batches finish, resumption, the table and summaries.

Layout of ``OUT``:

- ``sweep.lock``: held by the one sweep writing to ``OUT`` (:func:`writer_lock`, a POSIX record
  lock that the system releases when its process ends, however it ends). A second sweep started
  into ``OUT`` meanwhile raises :class:`~qpsteer.errors.SweepLockedError` before it writes anything.
- ``sweep.json``: the sweep's name, its :meth:`~qpsteer.sweep.spec.SweepSpec.fingerprint` and case
  count. A rerun into the same directory with another spec raises
  :class:`~qpsteer.errors.SweepMismatchError`; with the same spec it computes only the cases no
  chunk holds.
- ``chunks/part-<first case>-<cases>.parquet``: one per finished batch, written to a temporary
  name and renamed, with the fingerprint in its schema metadata. A chunk that cannot be read whole
  (a truncated or damaged file), or whose cases are not the ones its name says, is removed and its
  cases computed again; the temporary file of a run killed while writing is removed. A case held by
  two chunks (a chunk copied under another name) is counted once (:func:`assemble`).
- ``sweep.parquet``: every case, one row each, sorted by case number (see :func:`assemble`).
- ``summary.csv``, ``summary.md``: per law group the median and the worst of each metric.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from qpsteer._outlock import writer_lock as _writer_lock
from qpsteer._validate import as_path
from qpsteer.errors import SweepIncompleteError, SweepLockedError, SweepMismatchError
from qpsteer.model.array import describe_array, failure_note
from qpsteer.report import format_number, write_csv
from qpsteer.sweep.spec import SweepSpec

__all__ = [
    "LOCK",
    "MANIFEST",
    "RANKING",
    "RANKING_RULE",
    "SATURATION",
    "SUMMARY_METRICS",
    "TABLE",
    "assemble",
    "done_cases",
    "open_out",
    "ranking_rows",
    "sort_cases",
    "summary_rows",
    "write_chunk",
    "write_summary",
    "writer_lock",
]

LOCK = "sweep.lock"
MANIFEST = "sweep.json"
TABLE = "sweep.parquet"
_CHUNKS = "chunks"
_KEY = b"qpsteer.sweep.fingerprint"

#: The summarised metrics: column, heading of summary.md, and which end is worst (min or max).
SUMMARY_METRICS: tuple[tuple[str, str, str], ...] = (
    ("reach_singular", "reach before singular", "min"),
    ("reach_rate", "reach before rate limit", "min"),
    ("min_m", "min m", "min"),
    ("max_rate", "max rate rad/s", "max"),
    ("time_over_limit", "s over limit", "max"),
    ("torque_error_integral", "torque error N m s", "max"),
    ("t_final", "t final s", "min"),
)


#: The ranking file of a sweep folder, beside ``summary.csv``.
RANKING = "ranking.csv"

#: How :func:`ranking_rows` orders the law groups, as ``summary.md`` states it.
RANKING_RULE = (
    "Laws are ranked by the median reach before either stop (the momentum along the request before "
    "the first singular state or the first rate-limit violation, whichever comes first, as a fraction "
    "of the envelope in that direction), ties broken by the 5th percentile, then by the worst case."
)

#: A singular stop with a reach at least this fraction of the envelope counts as the saturation
#: (external) singular surface; below it, as an internal singular state the law met. A rule on the
#: reach, not a classification of the state: with the default threshold (m_n < 0.05) a run meets
#: the saturation surface from about 90 % of the envelope on (measured on the failed cone and the
#: pyramid), and the internal singular states of those arrays lie below 60 %.
SATURATION = 0.9


def ranking_rows(spec: SweepSpec, table: pa.Table) -> list[dict[str, Any]]:
    """The law groups ranked by their reach before either stop (:data:`RANKING_RULE`), best first.

    Per group: ``reach_median``, ``reach_p5``, ``reach_worst`` (and the case id that has it) of
    ``min(reach_singular, reach_rate)`` (the reach before the earlier of the two stops: each is the
    largest reach over a prefix of the run, so the smaller is the one over the shorter prefix),
    ``below_half`` (the share of cases below half the envelope), ``internal_stops`` and
    ``saturation_stops`` (cases whose first singular state, ``min m`` below the spec's threshold,
    came below or at :data:`SATURATION` of the envelope), ``peak_rate`` (the largest commanded
    rate of any case, rad/s), ``over_limit`` (the share of cases that exceed the rate limit) and
    the median and worst integrated torque error (N m s).
    """
    from qpsteer.sim.batch_metrics import DEFAULT_M_THRESHOLD

    groups = np.asarray(table.column("group").to_pylist(), dtype=object)
    ids = np.asarray(table.column("case_id").to_pylist(), dtype=object)
    col = {c: table.column(c).to_numpy().astype(float) for c in
           ("reach_singular", "reach_rate", "min_m", "max_rate", "torque_error_integral")}  # fmt: skip
    cut = (spec.m_threshold if spec.m_threshold is not None else DEFAULT_M_THRESHOLD) * spec.array.h_ref**3
    rows: list[dict[str, Any]] = []
    for label in dict.fromkeys(groups.tolist()):
        mask = groups == label
        reach = np.minimum(col["reach_singular"][mask], col["reach_rate"][mask])
        met = col["min_m"][mask] < cut
        saturated = met & (col["reach_singular"][mask] >= SATURATION)
        worst = int(np.argmin(reach))
        err = col["torque_error_integral"][mask]
        rows.append(
            {
                "group": label,
                "cases": int(mask.sum()),
                "reach_median": float(np.median(reach)),
                "reach_p5": float(np.percentile(reach, 5)),
                "reach_worst": float(reach[worst]),
                "reach_worst_case": str(ids[mask][worst]),
                "below_half": float(np.mean(reach < 0.5)),
                "internal_stops": int(np.sum(met & ~saturated)),
                "saturation_stops": int(np.sum(saturated)),
                "peak_rate": float(np.max(col["max_rate"][mask])),
                "over_limit": float(np.mean(col["max_rate"][mask] > spec.rate_limit)),
                "torque_error_median": float(np.median(err)),
                "torque_error_worst": float(np.max(err)),
            }
        )
    rows.sort(key=lambda r: (-r["reach_median"], -r["reach_p5"], -r["reach_worst"], r["group"]))
    for rank, r in enumerate(rows, start=1):
        r["rank"] = rank
    return rows


def ranking_lines(spec: SweepSpec, rows: list[dict[str, Any]]) -> list[str]:
    """The ranking as a markdown table (what ``summary.md`` leads with)."""
    pct = lambda v: f"{100.0 * v:.0f} %"  # noqa: E731
    lines = [
        "| rank | law | reach: median | 5th percentile | worst | below half | singular stops: "
        f"internal / saturation | peak rate rad/s (limit {format_number(spec.rate_limit)}) | over limit | "
        "torque error N m s: median (worst) |",
        "|---:|---|---:|---:|---:|---:|---|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['rank']} | {r['group']} | {r['reach_median']:.3f} | {r['reach_p5']:.3f} | "
            f"{r['reach_worst']:.3f} | {pct(r['below_half'])} | {r['internal_stops']} / "
            f"{r['saturation_stops']} | {format_number(r['peak_rate'])} | {pct(r['over_limit'])} | "
            f"{format_number(r['torque_error_median'])} ({format_number(r['torque_error_worst'])}) |"
        )
    return lines


@contextmanager
def writer_lock(out: str | Path) -> Iterator[Path]:
    """Hold the writer lock ``out/sweep.lock`` of the output directory ``out`` (created if needed).

    :func:`qpsteer._outlock.writer_lock` with the sweep's lock file and error.

    Yields:
        ``out`` as a Path.

    Raises:
        SweepLockedError: Another sweep holds it (the message names its process); nothing was written.
    """
    with _writer_lock(
        out, name=LOCK, what="sweep", error=SweepLockedError, reentrant=False, remove=False
    ) as root:
        yield root


def open_out(out: str | Path, spec: SweepSpec, warn: Callable[[str], None] | None = None) -> Path:
    """Create ``out`` (and its chunk directory) for ``spec``, or check it holds ``spec``'s sweep.

    A ``sweep.json`` that cannot be read (damaged, cut short) is written again when every chunk in
    ``out`` carries ``spec``'s fingerprint (their own record of the sweep they belong to), and
    ``warn`` says so: the finished chunks are kept and the sweep resumes.

    Raises:
        SweepMismatchError: ``out`` holds another spec's results (another fingerprint), or a
            damaged ``sweep.json`` beside chunks of another sweep.
    """
    root = as_path(out, "out")
    (root / _CHUNKS).mkdir(parents=True, exist_ok=True)
    manifest = root / MANIFEST
    mine = {"name": spec.name, "fingerprint": spec.fingerprint(), "cases": spec.n_cases}
    if spec.source is not None:
        mine["source"] = str(spec.source)  # for qpsteer report DIR
    if manifest.exists():
        try:
            theirs = json.loads(manifest.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            theirs = None
        if not isinstance(theirs, dict) and _chunks_are(root, spec.fingerprint()):
            manifest.write_text(json.dumps(mine, indent=2) + "\n", encoding="utf-8")
            if warn is not None:
                warn(f"{manifest} could not be read; written again (every chunk in {root} is this sweep's)")
            return root
        if not isinstance(theirs, dict) or theirs.get("fingerprint") != mine["fingerprint"]:
            if not isinstance(theirs, dict):
                raise SweepMismatchError(
                    f"{manifest} cannot be read (damaged?) and {root / _CHUNKS} holds chunks of another "
                    f"sweep: use another --out, or delete {root}"
                )
            raise SweepMismatchError(
                f"{root} holds the results of another sweep ({theirs.get('name', '?')!r}, {manifest}); "
                f"spec {spec.name!r} differs from it: use another --out, or delete {root}"
            )
    else:
        manifest.write_text(json.dumps(mine, indent=2) + "\n", encoding="utf-8")
    return root


def _chunks_are(root: Path, fingerprint: str) -> bool:
    """Whether every chunk in ``root`` that can be read carries ``fingerprint`` (True for none)."""
    for path in _chunks(root):
        try:
            meta = pq.read_schema(path).metadata or {}
        except (OSError, pa.ArrowException):
            continue  # unreadable: done_cases removes it and computes its cases again
        if meta.get(_KEY, b"").decode() != fingerprint:
            return False
    return True


def _chunks(root: Path) -> list[Path]:
    return sorted((root / _CHUNKS).glob("part-*.parquet"))


def _read(path: Path, fingerprint: str, columns: list[str] | None = None) -> pa.Table | None:
    """A chunk's table, or None when it cannot be read; raises on another sweep's chunk."""
    try:
        table = pq.read_table(path, columns=columns)
    except (OSError, pa.ArrowException):
        return None
    found = (table.schema.metadata or {}).get(_KEY, b"").decode()
    if found != fingerprint:
        raise SweepMismatchError(f"{path} belongs to another sweep (fingerprint {found[:12]!r})")
    return table


def _named_cases(path: Path) -> tuple[int, int] | None:
    """``(first case, count)`` from a chunk's name ``part-<first>-<count>.parquet``, or None."""
    parts = path.stem.split("-")
    if len(parts) != 3 or not (parts[1].isdigit() and parts[2].isdigit()):
        return None
    return int(parts[1]), int(parts[2])


def _problem(path: Path, table: pa.Table, n_cases: int) -> str | None:
    """Why the chunk at ``path`` cannot be trusted, or None when it holds the cases its name says."""
    named = _named_cases(path)
    if "case" not in table.column_names or named is None:
        return "is not a chunk of this sweep"
    cases = table.column("case").to_numpy()
    first, count = named
    if len(cases) != count or int(cases[0]) != first or len(np.unique(cases)) != count:
        return f"holds {len(cases)} rows, not the {count} distinct cases from {first} its name says"
    if int(cases.min()) < 0 or int(cases.max()) >= n_cases:
        return f"holds case numbers outside the spec's 0..{n_cases - 1}"
    return None


def done_cases(root: Path, spec: SweepSpec, warn: Callable[[str], None] | None = None) -> np.ndarray:
    """Sorted case numbers the chunks in ``root`` hold.

    Every chunk is read whole: one that cannot be, or that does not hold the cases its name says,
    is removed and ``warn`` says so (its cases are then computed again). The temporary files of
    chunks that a killed run was writing are removed. Call it with the writer lock held
    (:func:`writer_lock`).
    """
    fp = spec.fingerprint()
    for tmp in (root / _CHUNKS).glob("part-*.tmp"):
        tmp.unlink(missing_ok=True)
    parts: list[np.ndarray] = []
    for path in _chunks(root):
        table = _read(path, fp)
        problem = "cannot be read whole" if table is None else _problem(path, table, spec.n_cases)
        if table is not None and problem is None:
            parts.append(table.column("case").to_numpy())
            continue
        if warn is not None:
            warn(f"removing chunk {path}: it {problem} (its cases are computed again)")
        path.unlink()
    return np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)


def write_chunk(root: Path, spec: SweepSpec, table: pa.Table) -> Path:
    """Write one finished batch's rows as a chunk (temporary name, then an atomic rename)."""
    cases = table.column("case").to_numpy()
    path = root / _CHUNKS / f"part-{int(cases[0]):09d}-{len(cases):06d}.parquet"
    tmp = path.with_suffix(".tmp")
    meta = dict(table.schema.metadata or {})
    meta[_KEY] = spec.fingerprint().encode()
    pq.write_table(table.replace_schema_metadata(meta), tmp)
    os.replace(tmp, path)
    return path


def assemble(root: Path, spec: SweepSpec, warn: Callable[[str], None] | None = None) -> pa.Table:
    """Every case once, sorted by case number, written to ``root/sweep.parquet`` and returned.

    A case that two chunks hold (a chunk copied under another name) is taken from the first of them
    in name order, and ``warn`` says how many were.

    Raises:
        SweepIncompleteError: The chunks do not hold exactly the spec's cases (one missing, or a
            case number outside the spec): nothing is written.
    """
    fp = spec.fingerprint()
    tables = [t for t in (_read(p, fp) for p in _chunks(root)) if t is not None]
    if not tables:
        raise SweepIncompleteError(f"{root / _CHUNKS} holds none of the spec's {spec.n_cases} cases")
    table = pa.concat_tables(tables, promote_options="default")
    cases = table.column("case").to_numpy()
    _, first = np.unique(cases, return_index=True)
    if len(first) < len(cases):
        if warn is not None:
            repeated = len(cases) - len(first)
            warn(f"{repeated} rows of {root / _CHUNKS} repeat cases of other chunks: each case counted once")
        table = table.take(np.sort(first))
    table = sort_cases(table)
    cases = table.column("case").to_numpy()
    if len(cases) != spec.n_cases or (len(cases) and (cases[0] != 0 or cases[-1] != spec.n_cases - 1)):
        missing = np.setdiff1d(np.arange(spec.n_cases), cases)
        extra = np.setdiff1d(cases, np.arange(spec.n_cases))
        raise SweepIncompleteError(
            f"{root / _CHUNKS} holds {len(cases)} of the spec's {spec.n_cases} cases ({len(missing)} "
            f"missing, {len(extra)} outside it): {root / TABLE} not written; rerun the same command"
        )
    tmp = root / (TABLE + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, root / TABLE)
    return table


def sort_cases(table: pa.Table) -> pa.Table:
    """``table`` sorted by its ``case`` column, without the chunks' schema metadata."""
    return table.sort_by("case").replace_schema_metadata(None)


def summary_rows(table: pa.Table) -> list[dict[str, Any]]:
    """Per law group (in table order): cases, statuses, and the median and worst of each metric.

    The worst is the minimum or the maximum (:data:`SUMMARY_METRICS`); ``<metric>_worst_case`` is
    the id of a case that has it.
    """
    groups = table.column("group").to_pylist()
    status = np.asarray(table.column("status").to_pylist(), dtype=object)
    ids = np.asarray(table.column("case_id").to_pylist(), dtype=object)
    rows: list[dict[str, Any]] = []
    for label in dict.fromkeys(groups):
        mask = np.asarray(groups, dtype=object) == label
        row: dict[str, Any] = {"group": label, "cases": int(mask.sum())}
        for s in ("success", "singular", "failed"):
            row[s] = int(np.sum(status[mask] == s))
        for col, _, worst in SUMMARY_METRICS:
            if col not in table.column_names:
                continue
            v = table.column(col).to_numpy()[mask].astype(float)
            i = int(np.argmin(v) if worst == "min" else np.argmax(v))
            row[f"{col}_median"] = float(np.median(v))
            row[f"{col}_worst"] = float(v[i])
            row[f"{col}_worst_case"] = str(ids[mask][i])
        rows.append(row)
    return rows


def write_summary(root: Path, spec: SweepSpec, table: pa.Table) -> tuple[Path, ...]:
    """Write ``summary.csv``, ``ranking.csv`` and ``summary.md``; return their paths.

    ``summary.csv`` has every figure of :func:`summary_rows`, ``ranking.csv`` the rows of
    :func:`ranking_rows`; ``summary.md`` leads with the ranking, then per metric its median (worst).
    """
    rows = summary_rows(table)
    columns = list(rows[0]) if rows else ["group"]
    csv_path = write_csv(root / "summary.csv", columns, rows)
    ranked = ranking_rows(spec, table) if rows else []
    rank_path = write_csv(root / RANKING, list(ranked[0]) if ranked else ["group"], ranked)
    present = [(c, head) for c, head, _ in SUMMARY_METRICS if f"{c}_median" in columns]
    failure = failure_note(spec.array)
    lines = [
        f"# Sweep {spec.name}",
        "",
        spec.description,
        "",
        f"Array: {describe_array(spec.array)}" + (f"; {failure}" if failure else "") + ".",
        "",
        f"{spec.n_cases} cases: {len(spec.groups)} law groups x {len(spec.theta0)} initial states x "
        f"{len(spec.directions)} directions; {format_number(spec.torque)} N m for "
        f"{format_number(spec.t_end)} s, dt = {format_number(spec.dt)} s, rate limit "
        f"{format_number(spec.rate_limit)} rad/s.",
        "",
        "## Which law: the ranking",
        "",
        RANKING_RULE + f" A singular stop at {100 * SATURATION:.0f} % of the envelope or more is the "
        "saturation surface; below, an internal singular state.",
        "",
        *ranking_lines(spec, ranked),
        "",
    ]
    lines += [f"- law `{g.label}` left out: {why}" for g, why in spec.left_out]
    if spec.left_out:
        lines.append("")
    lines += [
        "## Every metric",
        "",
        "Reach: the momentum along the request before the first singular state (or the first "
        "rate-limit violation), as a fraction of the envelope in that direction. Each cell: median (worst).",
        "",
        "| law | cases | success / singular / failed | " + " | ".join(h for _, h in present) + " |",
        "|---|---:|---|" + "---:|" * len(present),
    ]
    for r in rows:
        cells = [f"{format_number(r[c + '_median'])} ({format_number(r[c + '_worst'])})" for c, _ in present]
        counts = f"{r['success']} / {r['singular']} / {r['failed']}"
        lines.append(f"| {r['group']} | {r['cases']} | {counts} | " + " | ".join(cells) + " |")
    md_path = root / "summary.md"
    md_path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return csv_path, rank_path, md_path
