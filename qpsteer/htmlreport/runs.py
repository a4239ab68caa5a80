"""The report's **Runs** section: a table of every run, and their time histories.

One row per run (maneuver, law, status, min m, peak rate against the limit, time above it, the
integrated torque error, fallbacks). Per maneuver, one figure overlays every law: m, the largest
gimbal rate with the limit drawn, the momentum magnitude and the torque-error magnitude against
time, one legend entry per law that toggles it in all four panels. A click on a row draws that run
alone below: every gimbal's rate with the limit, the momentum components, m and the torque error.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import Any

import numpy as np

from qpsteer.htmlreport.page import Section, rounded, table_html
from qpsteer.model.array import describe_array, failure_note
from qpsteer.report import format_number
from qpsteer.sim.simulator import Trajectory

__all__ = ["MAX_SAMPLES", "history", "runs_section"]

#: At most this many samples of a run are written (evenly strided, the last one kept).
MAX_SAMPLES = 600


def history(
    t: Any, theta_dot: Any, h: Any, m: Any, torque_error: Any, samples: int = MAX_SAMPLES
) -> dict[str, Any]:
    """A run's time series as the page draws them, strided to at most ``samples`` (the last kept).

    ``t`` (s), ``m``, ``max_rate`` and ``rates`` (per gimbal, rad/s), ``h`` (per axis) and ``h_norm``
    (N m s), ``torque_error`` (its magnitude, N m).
    """
    n = len(t)
    i = np.arange(n) if n <= samples else np.unique(np.linspace(0, n - 1, samples).round().astype(int))
    rates, hh = np.asarray(theta_dot)[i], np.asarray(h)[i]
    return {
        "t": rounded(np.asarray(t)[i], 9),
        "m": rounded(np.asarray(m)[i], 4),
        "max_rate": rounded(np.max(np.abs(rates), axis=1), 4),
        "rates": rounded(rates.T, 4),
        "h": rounded(hh.T, 4),
        "h_norm": rounded(np.linalg.norm(hh, axis=1), 4),
        "torque_error": rounded(np.linalg.norm(np.asarray(torque_error)[i], axis=1), 4),
    }


def runs_section(runs: Sequence[tuple[Trajectory, float]], arrays: dict[str, Any] | None = None) -> Section:
    """The Runs section of ``(trajectory, rate limit)`` pairs, in table order.

    Args:
        runs: Each run with the rate limit it is scored against (rad/s); the trajectory's
            ``maneuver`` and ``law`` name it.
        arrays: Maneuver name -> its :class:`~qpsteer.CMGArray`, to name the array and any failed
            CMG under the maneuver's heading.
    """
    rows, attrs, data_runs = [], [], []
    maneuvers: dict[str, dict[str, Any]] = {}
    for i, (traj, limit) in enumerate(runs):
        s = traj.summary(limit)
        status = s["status"] if s["status"] == "success" else f"{s['status']} at t = {s['t_final']:.4g} s"
        over = s["max_rate"] > limit * (1 + 1e-9)
        rows.append(
            [
                traj.maneuver,
                traj.law,
                status,
                format_number(s["min_m"]),
                f"{format_number(s['max_rate'])} / {limit:g}" + (" (over)" if over else ""),
                f"{s['time_above_limit']:.2f}",
                format_number(s["torque_error_integral"]) if s["torque_error_integral"] > 1e-9 else "0",
                int(s.get("fallbacks", 0) or 0),
            ]
        )
        klass = "run" + (" over" if over else "") + ("" if s["status"] == "success" else " ended")
        attrs.append(f'class="{klass}" data-run="{i}" tabindex="0"')
        data_runs.append(
            {
                "maneuver": traj.maneuver,
                "law": traj.law,
                "status": status,
                "limit": limit,
                **history(traj.t, traj.theta_dot, traj.h, traj.m, traj.torque_error),
            }
        )
        info = maneuvers.setdefault(traj.maneuver, {"runs": [], "limit": limit, "array": ""})
        info["runs"].append(i)
        if arrays and traj.maneuver in arrays and not info["array"]:
            array = arrays[traj.maneuver]
            note = failure_note(array)
            info["array"] = describe_array(array) + (f"; {note}" if note else "")
    table = table_html(
        [
            "maneuver", "law", "status", "min m", "peak |rate| / limit (rad/s)", "time > limit (s)",
            "∫|ΔT|dt (N m s)", "fallbacks",
        ],
        rows, cls="runs", row_attrs=attrs,
    )  # fmt: skip
    figures = "\n".join(
        f'<h3>{html.escape(name)}</h3><p class="array">{html.escape(info["array"])}</p>'
        f'<div class="plot overlay" id="overlay-{k}" data-maneuver="{html.escape(name)}"></div>'
        for k, (name, info) in enumerate(maneuvers.items())
    )
    body = (
        '<p class="hint">Click a row for that run alone (every gimbal rate with the limit, the momentum '
        "components); each maneuver's figure overlays its laws: click a law in the legend to hide it, "
        "double-click to show it alone; drag to zoom, double-click to zoom out.</p>\n"
        f"{table}\n"
        '<div id="run-detail" class="detail" hidden><h3 id="run-detail-title"></h3>'
        '<div class="plot" id="run-detail-plot"></div></div>\n'
        f"{figures}"
    )
    data = {
        "runs": data_runs,
        "maneuvers": [{"name": n, "runs": v["runs"], "limit": v["limit"]} for n, v in maneuvers.items()],
    }
    return Section("runs", "Runs", body, data)
