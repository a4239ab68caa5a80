"""Plan a maneuver offline and compare it with the local laws: figures and a summary table.

:func:`optimize_maneuver` is what ``qpsteer optimize PROBLEM.toml`` and
``examples/offline_trajectory.py`` run: the global IKP, the pointwise IKP, the extended-Jacobian law
and the local laws on the same maneuver, one table row each.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qpsteer.errors import SolverError, UnknownNameError
from qpsteer.maneuvers import Maneuver
from qpsteer.offline.ikp import DEFAULT_WARM_STARTS, OfflineResult, ikp_for_maneuver, maneuver_path
from qpsteer.simulate import Trajectory

__all__ = ["DEFAULT_LAWS", "TABLE_COLUMNS", "compare_table", "optimize_maneuver", "write_figure"]

#: The local laws compared by default (the QP laws only when ``qpsteer.qp`` is importable).
DEFAULT_LAWS = ("mp", "sr", "null", "sr+null", "qp-sr", "qp-sr+null")

#: Columns of ``optimize_summary.csv`` (and keys of the returned rows).
TABLE_COLUMNS = (
    "method", "status", "t_final", "min_m", "t_min_m", "max_rate", "time_above_limit",
    "max_torque_error", "torque_error_integral", "h_final_x", "h_final_y", "h_final_z",
    "compute_time", "note",
)  # fmt: skip

ProgressFn = Callable[[str], None]


def _row(traj: Trajectory, rate_limit: float, note: str = "") -> dict[str, Any]:
    s = traj.summary(rate_limit)
    row = {key: s.get(key) for key in TABLE_COLUMNS if key in s}
    row["method"] = traj.law
    row["compute_time"] = traj.wall_time
    row["note"] = note or s["message"]
    return {key: row.get(key, "") for key in TABLE_COLUMNS}


def _local_law(name: str, maneuver: Maneuver) -> Any:
    from qpsteer import laws

    return laws.get(name, **maneuver.params_for(name))


def optimize_maneuver(
    maneuver: Maneuver,
    out_dir: str | Path,
    laws: Sequence[str] | None = None,
    progress: ProgressFn | None = None,
    *,
    n_samples: int | None = None,
    rate_limit: float = 2.0,
    warm_start: str | Sequence[str] = DEFAULT_WARM_STARTS,
    extended_jacobian: bool = True,
    pointwise: bool = True,
    figure: bool = True,
) -> list[dict[str, Any]]:
    """Solve the global IKP for ``maneuver``, run the local laws on it, and write the comparison.

    Writes into ``out_dir`` (created if needed): ``optimize_summary.csv`` and
    ``optimize_summary.md`` (one row per method: min m, max rate, time above the rate limit, torque
    error, compute time), ``optimize_<name>.png`` (m, largest gimbal rate with the limit, gimbal
    angles, all methods overlaid) and ``ikp_<name>.csv`` (the IKP trajectory, one row per sample).

    Args:
        maneuver: The maneuver (its array, ``theta0``, ``dt`` and law parameters are used).
        out_dir: Output directory.
        laws: Registered local-law names (default :data:`DEFAULT_LAWS`); a law whose module cannot
            be imported (the QP laws before ``qpsteer.qp`` exists) is skipped with a note.
        progress: Called with a short message before each stage.
        n_samples: IKP samples (default the maneuver's ``dt`` grid). The local laws always run on
            the maneuver's own ``dt``.
        rate_limit: Gimbal rate limit, rad/s (IKP constraint; the table's ``time_above_limit``).
        warm_start: Local law(s) whose simulated trajectory is the IKP's initial guess, tried in
            turn (see :func:`~qpsteer.offline.ikp_for_maneuver`).
        extended_jacobian: Also run the ``"extended-jacobian"`` law.
        pointwise: Also run the pointwise IKP (its branch jumps appear as huge rates).
        figure: Write the figure.

    Returns:
        The table rows (dicts with the keys of :data:`TABLE_COLUMNS`), IKP first.

    Raises:
        UnknownNameError: A name in ``laws`` is not registered (checked before any solve).
        SolverError: The IKP failed without an iterate to show (a failed solve with a best iterate
            is reported in the table instead).
    """
    from qpsteer import laws as registry
    from qpsteer.simulate import simulate

    names = list(DEFAULT_LAWS if laws is None else laws)
    if extended_jacobian and "extended-jacobian" not in names:
        names.append("extended-jacobian")
    unknown = [name for name in names if name not in registry.available()]
    if unknown:
        valid = ", ".join(registry.available())
        raise UnknownNameError(f"unknown steering law(s) {', '.join(map(repr, unknown))}; valid: {valid}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda message: None)
    rows: list[dict[str, Any]] = []
    trajs: list[Trajectory] = []
    notes: list[str] = []

    say(f"{maneuver.name}: solving the global IKP")
    try:
        ikp: OfflineResult = ikp_for_maneuver(
            maneuver, warm_start=warm_start, n_samples=n_samples, rate_limit=rate_limit
        )
        ikp_note = (
            f"IPOPT {ikp.status}, {ikp.iterations} iterations, solve {ikp.solve_time:.2f} s, "
            f"constraint violation {ikp.constraint_violation:.1e} N m s, "
            f"warm start {ikp.info.get('warm_start')}"
        )
    except SolverError as exc:
        if not isinstance(exc.result, OfflineResult):
            raise
        ikp = exc.result
        ikp_note = f"FAILED: {exc.status}: best iterate shown"
        notes.append(f"The global IKP failed: {exc}")
    ikp_traj = ikp.to_trajectory(maneuver.array, name="ikp")
    ikp_traj.to_csv(out / f"ikp_{maneuver.name}.csv")
    rows.append(_row(ikp_traj, rate_limit, ikp_note))
    trajs.append(ikp_traj)

    if pointwise:
        from qpsteer.offline.pointwise import solve_pointwise_ikp

        say(f"{maneuver.name}: solving the pointwise IKP")
        _, h, dt = maneuver_path(maneuver, n_samples)
        try:
            pw = solve_pointwise_ikp(maneuver.array, h, dt, theta0=maneuver.theta0)
            jumps = ", ".join(f"t = {j['t']:.2f} s (h_x = {j['h'][0]:.2f})" for j in pw.jumps) or "none"
            pw_traj = pw.as_offline(rate_limit).to_trajectory(maneuver.array, name="pointwise-ikp")
            pw_traj.wall_time = pw.solve_time
            pw_traj.maneuver = maneuver.name
            rows.append(_row(pw_traj, rate_limit, f"branch jumps at {jumps}"))
            trajs.append(pw_traj)
        except SolverError as exc:
            notes.append(f"The pointwise IKP failed: {exc}")

    for name in names:
        say(f"{maneuver.name}: simulating {name}")
        try:
            law = _local_law(name, maneuver)
        except (ImportError, AttributeError) as exc:
            notes.append(f"Law {name!r} skipped: it is not available yet ({type(exc).__name__}: {exc}).")
            continue
        traj = simulate(maneuver.array, law, maneuver)
        rows.append(_row(traj, rate_limit))
        trajs.append(traj)

    say(f"{maneuver.name}: writing the table and figure to {out}")
    _write_csv(out / "optimize_summary.csv", rows)
    (out / "optimize_summary.md").write_text(
        compare_table(rows, maneuver, rate_limit, notes, ikp), encoding="utf-8"
    )
    if figure:
        write_figure(trajs, out / f"optimize_{maneuver.name}.png", maneuver.name, rate_limit)
    return rows


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(TABLE_COLUMNS))
        w.writeheader()
        for r in rows:
            w.writerow(r)


def _fmt(value: Any, digits: int = 4) -> str:
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.{digits}g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.1e}"
    return str(value)


def compare_table(
    rows: list[dict[str, Any]],
    maneuver: Maneuver,
    rate_limit: float = 2.0,
    notes: Sequence[str] = (),
    ikp: OfflineResult | None = None,
) -> str:
    """The comparison as a markdown document (what ``optimize_summary.md`` contains)."""
    head = (
        "| method | status | t final (s) | min m | max rate (rad/s) | time > limit (s) "
        "| max torque error (N m) | compute time (s) |"
    )
    lines = [
        f"# Offline IKP vs local laws: {maneuver.name}",
        "",
        maneuver.description,
        "",
        f"Rate limit {rate_limit:g} rad/s. Torque error: `hdot - J theta_dot` for the local laws; "
        "requested minus delivered mean torque per sample interval for the IKP rows (momentum exact "
        "at the samples). Compute time: wall time of the run (IKP: build, warm start and IPOPT).",
        "",
        head,
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['status']} | {_fmt(r['t_final'])} | {_fmt(r['min_m'])} "
            f"| {_fmt(r['max_rate'])} | {_fmt(r['time_above_limit'])} | {_fmt(r['max_torque_error'])} "
            f"| {_fmt(r['compute_time'], 3)} |"
        )
    local = [r for r in rows if r["method"] not in ("ikp", "pointwise-ikp")]
    if ikp is not None and local:
        best = max(local, key=lambda r: float(r["min_m"]))
        verdict = "higher" if ikp.min_m > float(best["min_m"]) else "NOT higher"
        lines += [
            "",
            f"Global IKP: min m = {ikp.min_m:.4f}, max rate = {ikp.max_rate:.4f} rad/s, constraint "
            f"violation = {ikp.constraint_violation:.1e} N m s, IPOPT {ikp.status} in "
            f"{ikp.iterations} iterations ({ikp.solve_time:.2f} s). That min m is {verdict} than the best "
            f"local law's ({best['method']}: {float(best['min_m']):.4f}).",
        ]
    lines += ["", "Notes:", ""] + [f"- {r['method']}: {r['note']}" for r in rows]
    lines += [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def write_figure(trajs: Sequence[Trajectory], path: str | Path, title: str, rate_limit: float = 2.0) -> Path:
    """m, largest gimbal rate (with the limit dashed) and gimbal angles vs time, methods overlaid."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 8), layout="constrained")
    axes = fig.subplots(2, 3)
    ax_m, ax_r = axes[0, 0], axes[0, 1]
    ang_axes = [axes[0, 2], axes[1, 0], axes[1, 1], axes[1, 2]]
    n = trajs[0].theta.shape[1] if trajs else 0
    for tr in trajs:
        style = {"lw": 2.2, "color": "k"} if tr.law == "ikp" else {"lw": 1.1}
        label = f"{tr.law} ({tr.status})"
        (line,) = ax_m.plot(tr.t, tr.m, label=label, **style)
        rate = np.clip(tr.max_rate, 0, 5 * rate_limit)
        ax_r.plot(tr.t, rate, color=line.get_color(), lw=style["lw"])
        for j in range(min(n, 4)):
            ang_axes[j].plot(tr.t, tr.theta[:, j], color=line.get_color(), lw=style["lw"])
    ax_r.axhline(rate_limit, ls="--", color="r", lw=1.2, label=f"limit {rate_limit:g} rad/s")
    ax_m.set(xlabel="t (s)", ylabel="m = sqrt(det(J J^T))", title="singularity measure")
    ax_r.set(
        xlabel="t (s)",
        ylabel="max |theta_dot| (rad/s)",
        title=f"largest gimbal rate (clipped at {5 * rate_limit:g})",
    )
    for j, ax in enumerate(ang_axes[:n]):
        ax.set(xlabel="t (s)", ylabel=f"theta_{j + 1} (rad)", title=f"gimbal {j + 1} angle")
    for ax in ang_axes[n:]:
        ax.set_visible(False)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    ax_m.legend(fontsize=7)
    ax_r.legend(fontsize=7)
    fig.suptitle(f"Maneuver {title}: global IKP (black) vs local laws")
    p = Path(path)
    fig.savefig(p, dpi=110)
    return p
