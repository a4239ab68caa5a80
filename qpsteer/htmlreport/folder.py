"""The report's sections from an output folder's files (``qpsteer report DIR``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from qpsteer.errors import ParameterError, QpsteerError
from qpsteer.htmlreport.page import Section

__all__ = ["sections_of", "sweep_spec_of"]


def _runs(folder: Path) -> Section | None:
    from qpsteer._names import safe_name
    from qpsteer.htmlreport.runs import runs_section
    from qpsteer.sim.simulator import Trajectory

    summary = folder / "summary.csv"
    if not summary.is_file():
        return None
    with summary.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows or "maneuver" not in rows[0]:
        return None  # a sweep's summary.csv (per law group), not a run summary
    runs = []
    for row in rows:
        stem = f"{safe_name(row['maneuver'])}_{safe_name(row['law'])}"
        for path in (folder / "data" / f"{stem}.npz", folder / f"{stem}.npz"):
            if path.is_file():
                traj = Trajectory.from_npz(path)
                traj.law, traj.maneuver = row["law"], row["maneuver"]
                runs.append((traj, float(row["rate_limit"] or 2.0)))
                break
    if not runs:
        raise ParameterError(
            f"{summary} lists {len(rows)} run(s) but {folder / 'data'} has none of their trajectories: "
            "rerun the command with --save-data (or open the report.html it wrote)"
        )
    return runs_section(runs)


def sweep_spec_of(folder: Path, spec: str | None = None, array: Any = None) -> Any:
    """The spec of the sweep in ``folder``, checked against the folder's fingerprint.

    ``spec`` (a file or shipped name), or the one its ``sweep.json`` names; on ``array`` if given.

    Raises:
        ParameterError: No spec is known, or the spec does not match the folder's cases.
    """
    from qpsteer.sweep.spec import load_spec
    from qpsteer.sweep.table import MANIFEST

    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise ParameterError(
            f"{folder / MANIFEST} cannot be read ({exc}): damaged? run the sweep again"
        ) from None
    if not isinstance(manifest, dict):
        raise ParameterError(
            f"{folder / MANIFEST} is not a sweep's manifest (a JSON object): run the sweep again"
        )
    name = spec or manifest.get("source") or manifest.get("name")
    if not name:
        raise ParameterError(f"{folder / MANIFEST} names no spec: pass --spec SPEC")
    try:
        loaded = load_spec(name)
    except QpsteerError as exc:
        if spec:
            raise
        raise ParameterError(
            f"{folder / MANIFEST} names spec {name!r}, which cannot be loaded ({exc}): pass --spec SPEC"
        ) from exc
    if array is not None:
        loaded = loaded.with_array(array)
    if loaded.fingerprint() != manifest.get("fingerprint"):
        raise ParameterError(
            f"spec {name!r} does not match the sweep in {folder} (another array, laws or settings): pass "
            "the spec it ran with as --spec SPEC, and --array SPEC if it had one"
        )
    return loaded


def sections_of(folder: Path, spec: str | None = None, array: Any = None) -> list[Section]:
    """Every section the folder has files for: runs, atlas, sweeps (in that order).

    Raises:
        ParameterError: The folder does not exist or holds none of those files.
    """
    from qpsteer.htmlreport.atlas import atlas_section_from_npz
    from qpsteer.htmlreport.sweeps import sweeps_section
    from qpsteer.sim.trajectory import read_npz
    from qpsteer.sweep.table import MANIFEST, TABLE

    if not folder.is_dir():
        raise ParameterError(f"{folder} is not a folder: give the --out folder of a qpsteer command")
    sections: list[Section] = []
    runs = _runs(folder)
    if runs is not None:
        sections.append(runs)
    if (folder / "atlas.npz").is_file():
        data = read_npz(folder / "atlas.npz", "an atlas", ("points", "kind", "signs"))
        sections.append(atlas_section_from_npz(data))
    if (folder / TABLE).is_file() and (folder / MANIFEST).is_file():
        import pyarrow.parquet as pq

        loaded = sweep_spec_of(folder, spec, array)
        try:
            table = pq.read_table(folder / TABLE)
        except (OSError, ValueError) as exc:  # pyarrow's ArrowInvalid is a ValueError
            raise ParameterError(
                f"{folder / TABLE} cannot be read ({type(exc).__name__}: {exc}): run the sweep into "
                f"{folder} again (its chunks rebuild the table)"
            ) from None
        again = f"run the sweep into {folder} again (its chunks rebuild the table)"
        if table.num_rows != loaded.n_cases:
            raise ParameterError(
                f"{folder / TABLE} holds {table.num_rows} rows, sweep {loaded.name!r} has "
                f"{loaded.n_cases} cases: {again}"
            )
        try:
            sections.append(sweeps_section(loaded, table))
        except KeyError as exc:  # pyarrow: 'Field "group" does not exist in schema'
            raise ParameterError(
                f"{folder / TABLE} is not the table of sweep {loaded.name!r} ({exc}): {again}"
            ) from None
    if not sections:
        raise ParameterError(
            f"{folder} holds no results to report: it needs summary.csv with data/*.npz (reproduce, "
            "compare or run with --save-data), atlas.npz (atlas) or sweep.parquet with sweep.json (sweep)"
        )
    return sections
