"""A sweep's output directory: Parquet chunks as batches finish, resumption, the table and summaries.

Layout of ``OUT``:

- ``sweep.json``: the sweep's name, its :meth:`~qpsteer.sweep.spec.SweepSpec.fingerprint` and case
  count. A rerun into the same directory with another spec raises
  :class:`~qpsteer.errors.SweepMismatchError`; with the same spec it computes only the cases no
  chunk holds.
- ``chunks/part-<first case>-<cases>.parquet``: one per finished batch, written to a temporary
  name and renamed, with the fingerprint in its schema metadata. A chunk that cannot be read (a
  run killed while writing, a truncated file) is removed and its cases computed again.
- ``sweep.parquet``: every case, one row each, sorted by case number (see :func:`assemble`).
- ``summary.csv``, ``summary.md``: per law group the median and the worst of each metric.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from qpsteer.errors import SweepMismatchError
from qpsteer.report import format_number, write_csv
from qpsteer.sweep.spec import SweepSpec

__all__ = [
    "MANIFEST",
    "SUMMARY_METRICS",
    "TABLE",
    "assemble",
    "done_cases",
    "open_out",
    "sort_cases",
    "summary_rows",
    "write_chunk",
    "write_summary",
]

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


def open_out(out: str | Path, spec: SweepSpec) -> Path:
    """Create ``out`` (and its chunk directory) for ``spec``, or check it holds ``spec``'s sweep.

    Raises:
        SweepMismatchError: ``out`` holds another spec's results (another fingerprint).
    """
    root = Path(out)
    (root / _CHUNKS).mkdir(parents=True, exist_ok=True)
    manifest = root / MANIFEST
    mine = {"name": spec.name, "fingerprint": spec.fingerprint(), "cases": spec.n_cases}
    if manifest.exists():
        try:
            theirs = json.loads(manifest.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            theirs = {}
        if not isinstance(theirs, dict) or theirs.get("fingerprint") != mine["fingerprint"]:
            name = theirs.get("name", "?") if isinstance(theirs, dict) else "?"
            raise SweepMismatchError(
                f"{root} holds the results of another sweep ({name!r}, {manifest}); "
                f"spec {spec.name!r} differs from it: use another --out, or delete {root}"
            )
    else:
        manifest.write_text(json.dumps(mine, indent=2) + "\n", encoding="utf-8")
    return root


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


def done_cases(root: Path, spec: SweepSpec, warn: Callable[[str], None] | None = None) -> np.ndarray:
    """Sorted case numbers the chunks in ``root`` hold; unreadable chunks are removed (``warn`` says so)."""
    fp = spec.fingerprint()
    parts: list[np.ndarray] = []
    for path in _chunks(root):
        table = _read(path, fp, ["case"])
        if table is None:
            if warn is not None:
                warn(f"removing unreadable chunk {path} (its cases are computed again)")
            path.unlink()
            continue
        parts.append(table.column("case").to_numpy())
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


def assemble(root: Path, spec: SweepSpec) -> pa.Table:
    """Every chunk's rows sorted by case number, written to ``root/sweep.parquet`` and returned."""
    fp = spec.fingerprint()
    tables = [t for t in (_read(p, fp) for p in _chunks(root)) if t is not None]
    table = sort_cases(pa.concat_tables(tables, promote_options="default"))
    pq.write_table(table, root / TABLE)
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


def write_summary(root: Path, spec: SweepSpec, table: pa.Table) -> tuple[Path, Path]:
    """``summary.csv`` (every figure of :func:`summary_rows`) and ``summary.md`` (median (worst))."""
    rows = summary_rows(table)
    columns = list(rows[0]) if rows else ["group"]
    csv_path = write_csv(root / "summary.csv", columns, rows)
    present = [(c, head) for c, head, _ in SUMMARY_METRICS if f"{c}_median" in columns]
    lines = [
        f"# Sweep {spec.name}",
        "",
        spec.description,
        "",
        f"{spec.n_cases} cases: {len(spec.groups)} law groups x {len(spec.theta0)} initial states x "
        f"{len(spec.directions)} directions; {format_number(spec.torque)} N m for "
        f"{format_number(spec.t_end)} s, dt = {format_number(spec.dt)} s, rate limit "
        f"{format_number(spec.rate_limit)} rad/s. Reach: the momentum along the request before the "
        "first singular state (or the first rate-limit violation), as a fraction of the envelope in "
        "that direction. Each cell: median (worst).",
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
    return csv_path, md_path
