"""Plan a maneuver offline and compare it with the local laws: figures and a summary table.

:func:`optimize_maneuver` is what ``qpsteer optimize PROBLEM.toml`` and
``examples/offline_trajectory.py`` run: the global IKP, the pointwise IKP, the extended-Jacobian law
and the local laws on the same maneuver, one table row each.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from qpsteer import laws as registry
from qpsteer._validate import as_path, real_number
from qpsteer.errors import ParameterError, SolverError, SolverUnavailableError, UnknownNameError
from qpsteer.maneuvers import Maneuver
from qpsteer.offline.ikp import check_maneuver, ikp_for_maneuver, momentum_path
from qpsteer.offline.pointwise import solve_pointwise_ikp
from qpsteer.offline.result import OfflineResult
from qpsteer.offline.warm_start import DEFAULT_WARM_STARTS
from qpsteer.plots import write_figure
from qpsteer.report import OPTIMIZE_FIELDS, optimize_markdown, optimize_row, write_optimize_summary
from qpsteer.sim.simulator import Trajectory, simulate

__all__ = ["DEFAULT_LAWS", "TABLE_COLUMNS", "compare_table", "optimize_maneuver", "write_figure"]

#: The local laws compared by default: :data:`qpsteer.laws.COMPARISON_LAWS`.
DEFAULT_LAWS = registry.COMPARISON_LAWS

#: Columns of ``optimize_summary.csv`` (and keys of the returned rows):
#: :data:`qpsteer.report.OPTIMIZE_FIELDS`.
TABLE_COLUMNS = OPTIMIZE_FIELDS

#: The comparison as a markdown document: :func:`qpsteer.report.optimize_markdown`.
compare_table = optimize_markdown

ProgressFn = Callable[[str], None]


def _checked(
    maneuver: Maneuver, out_dir: Any, laws: Any, rate_limit: Any, extended_jacobian: bool
) -> tuple[float, list[str]]:
    """The rate limit (rad/s) and the law names of :func:`optimize_maneuver`, checked (its Raises)."""
    check_maneuver(maneuver)
    limit = (
        maneuver.rate_limit if rate_limit is None else real_number(rate_limit, "rate_limit", unit=" rad/s")
    )
    if limit <= 0:
        raise ParameterError(f"rate_limit must be a finite number > 0 rad/s, got {rate_limit!r}")
    as_path(out_dir, "out_dir")
    if laws is not None and (isinstance(laws, str) or not all(isinstance(x, str) for x in laws)):
        raise ParameterError(f"laws must be a sequence of registered law names, got {laws!r}")
    names = registry.comparison_laws(maneuver.array) if laws is None else list(laws)
    if extended_jacobian and "extended-jacobian" not in names:
        names.append("extended-jacobian")
    unknown = [name for name in names if name not in registry.available()]
    if unknown:
        valid = ", ".join(registry.available())
        raise UnknownNameError(f"unknown steering law(s) {', '.join(map(repr, unknown))}; valid: {valid}")
    return limit, names


def optimize_maneuver(
    maneuver: Maneuver,
    out_dir: str | Path,
    laws: Sequence[str] | None = None,
    progress: ProgressFn | None = None,
    *,
    n_samples: int | None = None,
    rate_limit: float | None = None,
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
        maneuver: The maneuver (its array, ``theta0``, ``dt``, rate limit and law parameters are
            used).
        out_dir: Output directory.
        laws: Registered local-law names (default :data:`DEFAULT_LAWS`, with each null-motion law
            that does not apply to the array replaced by its gradient twin:
            :func:`qpsteer.laws.comparison_laws`); a law that raises
            :class:`~qpsteer.errors.SolverUnavailableError` (its QP solver is not installed), or
            that does not apply to the array (:func:`qpsteer.laws.applies`: the nondirectional null
            motion without four free CMGs), is left out with a note.
        progress: Called with a short message before each stage.
        n_samples: IKP samples (default the maneuver's ``dt`` grid). The local laws always run on
            the maneuver's own ``dt``.
        rate_limit: Gimbal rate limit, rad/s (IKP constraint; the table's ``time_above_limit``;
            the figure's limit line); default ``maneuver.rate_limit``. The local laws take theirs
            from the maneuver (:meth:`~qpsteer.Maneuver.params_for`).
        warm_start: Local law(s) whose simulated trajectory is the IKP's initial guess, tried in
            turn (see :func:`~qpsteer.offline.ikp_for_maneuver`; the default leaves out those that
            do not apply to the array, a named one that does not apply is a ParameterError).
        extended_jacobian: Also run the ``"extended-jacobian"`` law.
        pointwise: Also run the pointwise IKP (its branch jumps appear as huge rates).
        figure: Write the figure.

    Returns:
        The table rows (dicts with the keys of :data:`TABLE_COLUMNS`), IKP first.

    Raises:
        InputTypeError: ``maneuver`` is not a Maneuver, or ``out_dir`` not a path (a str or a Path).
        ParameterError: ``out_dir`` is empty, ``rate_limit`` is not a finite number > 0, or
            ``laws`` is not a sequence of names.
        UnknownNameError: A name in ``laws`` is not registered (checked before any solve).
        SolverError: The IKP failed without an iterate to show (a failed solve with a best iterate
            is reported in the table instead).
    """
    limit, names = _checked(maneuver, out_dir, laws, rate_limit, extended_jacobian)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda message: None)
    rows: list[dict[str, Any]] = []
    trajs: list[Trajectory] = []
    notes: list[str] = []

    say(f"{maneuver.name}: solving the global IKP")
    try:
        ikp: OfflineResult = ikp_for_maneuver(
            maneuver, warm_start=warm_start, n_samples=n_samples, rate_limit=limit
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
    rows.append(optimize_row(ikp_traj, limit, ikp_note))
    trajs.append(ikp_traj)

    if pointwise:
        say(f"{maneuver.name}: solving the pointwise IKP")
        _, h, dt = momentum_path(maneuver, n_samples)
        try:
            pw = solve_pointwise_ikp(maneuver.array, h, dt, theta0=maneuver.theta0)
            jumps = ", ".join(f"t = {j['t']:.2f} s (h_x = {j['h'][0]:.2f})" for j in pw.jumps) or "none"
            pw_traj = pw.as_offline(limit).to_trajectory(maneuver.array, name="pointwise-ikp")
            pw_traj.wall_time = pw.solve_time
            pw_traj.maneuver = maneuver.name
            rows.append(optimize_row(pw_traj, limit, f"branch jumps at {jumps}"))
            trajs.append(pw_traj)
        except SolverError as exc:
            notes.append(f"The pointwise IKP failed: {exc}")

    for name in names:
        say(f"{maneuver.name}: simulating {name}")
        try:
            law = registry.get(name, **maneuver.params_for(name))
        except SolverUnavailableError as exc:
            notes.append(f"Law {name!r} skipped: {exc}")
            continue
        why = registry.applies(law, maneuver.array)
        if why is not None:
            notes.append(f"Law {name!r} left out: it does not apply ({why})")
            say(f"{maneuver.name}: {name} left out: {why}")
            continue
        traj = simulate(maneuver.array, law, maneuver)
        rows.append(optimize_row(traj, limit))
        trajs.append(traj)

    say(f"{maneuver.name}: writing the table and figure to {out}")
    write_optimize_summary(out, rows, maneuver, limit, notes, ikp)
    if figure:
        write_figure(trajs, out / f"optimize_{maneuver.name}.png", maneuver.name, limit)
    return rows
