"""The report's **Sweeps** section: the ranking, a reach map per law, and the case behind a point.

Per law group, an equal-area (Mollweide) map of the torque directions, each coloured by the reach
before either stop (the median over the initial states, as the PNG maps), hovering with the
direction, the reach before the first singular state, before the rate limit, and before either,
and the stop. A click on a point shows that direction's worst case over the initial states: its
row, and its time history when the report recorded it (the worst :data:`RECORDED` cases of each
group and the paper's directions), or else the command that re-runs it
(``qpsteer sweep SPEC --case ID``). Failed CMGs' gimbal axes and the paper's X and XY directions
are marked.
"""

from __future__ import annotations

import html
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from qpsteer.htmlreport.page import Section, rounded, table_html
from qpsteer.htmlreport.runs import history
from qpsteer.model.array import describe_array, failure_note
from qpsteer.sweep.cases import PAPER_DIRECTIONS
from qpsteer.sweep.mapcells import median_per_direction
from qpsteer.sweep.mollweide import mollweide
from qpsteer.sweep.spec import SweepSpec
from qpsteer.sweep.table import SATURATION, ranking_rows

__all__ = ["RECORDED", "mollweide", "sweeps_section"]

#: Cases of each law group whose time history the report records (the lowest reach).
RECORDED = 6
#: Samples kept of a recorded history (evenly strided).
_SAMPLES = 300
_STOPS = ("full run", "rate limit first", "singular (internal)", "singular (saturation)")


def _column(table: pa.Table, name: str) -> np.ndarray:
    return table.column(name).to_numpy(zero_copy_only=False)


def _stop_codes(spec: SweepSpec, table: pa.Table) -> np.ndarray:
    from qpsteer.sim.batch_metrics import DEFAULT_M_THRESHOLD

    cut = (spec.m_threshold if spec.m_threshold is not None else DEFAULT_M_THRESHOLD) * spec.array.h_ref**3
    sing = _column(table, "reach_singular").astype(float)
    rate = _column(table, "reach_rate").astype(float)
    met = _column(table, "min_m").astype(float) < cut
    over = _column(table, "max_rate").astype(float) > spec.rate_limit
    codes = np.zeros(len(sing), dtype=int)
    codes[over & (~met | (rate <= sing))] = 1
    singular = met & (~over | (sing < rate))
    codes[singular] = np.where(sing[singular] >= SATURATION, 3, 2)
    return codes


def _recorded_ids(spec: SweepSpec, table: pa.Table) -> list[str]:
    """The worst cases of each group and the paper's directions (first initial state)."""
    groups = np.asarray(table.column("group").to_pylist(), dtype=object)
    ids = np.asarray(table.column("case_id").to_pylist(), dtype=object)
    reach = np.minimum(_column(table, "reach_singular"), _column(table, "reach_rate")).astype(float)
    d_idx = _column(table, "direction_index").astype(int)
    s_idx = _column(table, "theta0_index").astype(int)
    paper = [int(np.argmax(spec.directions @ np.asarray(v))) for v in PAPER_DIRECTIONS.values()]
    chosen: list[str] = []
    for label in dict.fromkeys(groups.tolist()):
        mine = np.flatnonzero(groups == label)
        worst = mine[np.argsort(reach[mine], kind="stable")[:RECORDED]]
        near = [i for i in mine if d_idx[i] in paper and s_idx[i] == 0]
        chosen += [str(ids[i]) for i in [*worst.tolist(), *near] if str(ids[i]) not in chosen]
    return chosen


def _history(entry: dict[str, Any], limit: float) -> dict[str, Any]:
    s = entry["steps"]
    return {**history(s["t"], s["theta_dot"], s["h"], s["m"], s["torque_error"], _SAMPLES), "limit": limit}


def _ranking_table(spec: SweepSpec, table: pa.Table) -> str:
    """The ranking of ``summary.md`` as an HTML table."""
    pct = lambda v: f"{100.0 * v:.0f} %"  # noqa: E731
    headers = [
        "rank", "law", "reach: median", "5th pct", "worst", "below half", "internal / saturation stops",
        f"peak rate (limit {spec.rate_limit:g}) rad/s", "over limit", "torque error median (worst) N m s",
    ]  # fmt: skip
    cells = [
        [
            r["rank"], r["group"], f"{r['reach_median']:.3f}", f"{r['reach_p5']:.3f}",
            f"{r['reach_worst']:.3f}", pct(r["below_half"]),
            f"{r['internal_stops']} / {r['saturation_stops']}", f"{r['peak_rate']:.2f}", pct(r["over_limit"]),
            f"{r['torque_error_median']:.3g} ({r['torque_error_worst']:.3g})",
        ]
        for r in ranking_rows(spec, table)
    ]  # fmt: skip
    return table_html(headers, cells, cls="ranking")


def _worst_cases(
    mine: np.ndarray,
    d_idx: np.ndarray,
    k: int,
    ids: np.ndarray,
    codes: np.ndarray,
    metrics: dict[str, Any],
    either: np.ndarray,
) -> dict[str, list[Any]]:
    """Per direction, the map's worst case over the initial states among the cases ``mine``, by column.

    The worst case is the lowest reach before either stop. Each column (``id``, ``stop``, ``min_m``,
    ``max_rate``, ``torque_error``, ``either``) has ``k`` entries, None where a direction has no such
    case: a column per field, not a record per direction, so the page does not repeat the field
    names ``k`` times.
    """
    idx = np.flatnonzero(mine)
    order = idx[np.lexsort((either[idx], d_idx[idx]))]
    first = np.unique(d_idx[order], return_index=True)
    worst = np.full(k, -1)
    worst[first[0]] = order[first[1]]
    found = worst >= 0
    w = worst[found]
    columns: dict[str, list[Any]] = {
        "id": ids[w].tolist(),
        "stop": [_STOPS[c] for c in codes[w].tolist()],
        "min_m": rounded(metrics["min_m"][w], 4),
        "max_rate": rounded(metrics["max_rate"][w], 4),
        "torque_error": rounded(metrics["torque_error_integral"][w], 4),
        "either": rounded(either[w], 4),
    }
    if bool(found.all()):
        return columns
    at = np.flatnonzero(found).tolist()
    out: dict[str, list[Any]] = {}
    for name, values in columns.items():
        full: list[Any] = [None] * k
        for d, v in zip(at, values):
            full[d] = v
        out[name] = full
    return out


def _marks(spec: SweepSpec) -> list[dict[str, Any]]:
    """The map's labelled points: the paper's directions, and each failed CMG's gimbal axis (both ends)."""
    marks = []
    for name, v in PAPER_DIRECTIONS.items():
        mx, my = mollweide(np.asarray([v]))
        marks.append({"name": name, "x": float(mx[0]), "y": float(my[0])})
    if spec.array.locked and spec.array.parent is not None:
        for i in spec.array.locked:
            g = np.asarray(spec.array.parent.gimbal_axes[i], dtype=float)
            mx, my = mollweide(np.stack([g, -g]))
            name = f"CMG {i + 1} axis (failed)"
            marks += [{"name": name, "x": float(a), "y": float(b)} for a, b in zip(mx, my)]
    return marks


def sweeps_section(spec: SweepSpec, table: pa.Table, source: str | Path | None = None) -> Section:
    """The Sweeps section of a sweep's table (``sweep.parquet``, or :func:`qpsteer.sweep.run`'s result).

    Args:
        spec: The sweep.
        table: Its rows.
        source: The arguments that name the spec in the page's re-run command, shell-quoted
            (default: the spec's file or name; add ``--array SPEC`` when the sweep had one).
    """
    from qpsteer.sweep.engine import case_histories

    note = failure_note(spec.array)
    where = describe_array(spec.array) + (f"; {note}" if note else "")
    spec_arg = str(source) if source else shlex.quote(str(spec.source or spec.name))
    rank_table = _ranking_table(spec, table)
    groups = np.asarray(table.column("group").to_pylist(), dtype=object)
    d_idx = _column(table, "direction_index").astype(int)
    sing = _column(table, "reach_singular").astype(float)
    rate = _column(table, "reach_rate").astype(float)
    either = np.minimum(sing, rate)
    codes = _stop_codes(spec, table)
    ids = np.asarray(table.column("case_id").to_pylist(), dtype=object)
    metrics = {c: _column(table, c).astype(float) for c in ("min_m", "max_rate", "torque_error_integral")}
    recorded = _recorded_ids(spec, table)
    histories = {
        cid: _history(entry, spec.rate_limit) for cid, entry in zip(recorded, case_histories(spec, recorded))
    }
    dirs = spec.directions
    mirror = spec.symmetry is not None
    all_dirs = np.concatenate([dirs, dirs @ spec.symmetry.rotation.T]) if mirror and spec.symmetry else dirs
    x, y = mollweide(all_dirs)
    maps = []
    k = len(dirs)
    reps = 2 if mirror else 1
    xs, ys, dir_t = rounded(x, 5), rounded(y, 5), rounded(np.tile(dirs, (reps, 1)).T, 3)
    for label in dict.fromkeys(groups.tolist()):
        mine = groups == label
        # the medians over the initial states, as the PNG maps take them (one source)
        med = {
            name: median_per_direction(d_idx[mine], values[mine], k)
            for name, values in (("either", either), ("sing", sing), ("rate", rate))
        }
        cases = _worst_cases(mine, d_idx, k, ids, codes, metrics, either)
        stops = [c if c is not None else "" for c in cases["stop"]]
        maps.append(
            {
                "group": label,
                "either": rounded(np.tile(med["either"], reps), 4),
                "sing": rounded(np.tile(med["sing"], reps), 4),
                "rate": rounded(np.tile(med["rate"], reps), 4),
                "stop": stops * reps,
                "cases": cases,
            }
        )
    options = "".join(f'<option value="{i}">{html.escape(m["group"])}</option>' for i, m in enumerate(maps))
    body = (
        f'<p class="array">{html.escape(spec.name)}: {html.escape(where)}; {len(dirs)} directions x '
        f"{len(spec.theta0)} initial states x {len(maps)} laws, {spec.torque:g} N m for {spec.t_end:g} s, "
        f"rate limit {spec.rate_limit:g} rad/s{' (mirrored by the array symmetry)' if mirror else ''}.</p>\n"
        f"<h3>Ranking</h3>\n{rank_table}\n"
        f'<h3>Reach over the torque directions</h3>\n<div class="controls">law <select id="map-law">{options}'
        '</select> <label><input type="checkbox" id="map-all"> all laws side by side</label></div>\n'
        '<p class="hint">Colour: reach before either stop, as a fraction of the envelope in that direction '
        "(median over the initial states). Hover a point for the direction and its reaches; click it for "
        "its worst case.</p>\n"
        '<div class="plot map" id="sweep-map"></div>\n'
        '<div id="sweep-case" class="detail" hidden><h3 id="sweep-case-title"></h3>'
        '<div id="sweep-case-info"></div><div class="plot" id="sweep-case-plot"></div></div>'
    )
    data = {
        # the points' places and directions, the same for every law: once, not once per map
        "x": xs,
        "y": ys,
        "dir": dir_t,
        "directions": k,
        "maps": maps,
        "marks": _marks(spec),
        "histories": histories,
        "command": f"qpsteer sweep {spec_arg} --case ",
        "limit": spec.rate_limit,
    }
    return Section("sweeps", "Sweeps", body, data)
