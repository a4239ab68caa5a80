"""Campaigns: a grid of maneuvers x laws run one by one, each into a :class:`RunResult`.

What ``qpsteer reproduce`` and ``qpsteer run`` do, as functions a notebook can call::

    import qpsteer
    from qpsteer import campaign

    plan = campaign.plan_runs([qpsteer.load_maneuver("x_axis")], ["sr", "sr+null"], ikp=False)
    result = campaign.run_campaign(plan, "results", timeout=60.0)
    [(r.law, r.status, r.figure) for r in result.runs]

:func:`plan_runs` builds the laws (skipping one whose solver is not installed); :func:`execute`
runs one under a time limit and turns any outcome into a :class:`RunResult`; :func:`save_run` draws
it; :func:`run_campaign` does that for a whole plan (its figures: :mod:`qpsteer.campaign.figures`)
and writes ``summary.csv`` and ``summary.md`` (:mod:`qpsteer.report`). Every run is scored and drawn
against its maneuver's :attr:`~qpsteer.Maneuver.rate_limit`. The offline IKP takes part as the
pseudo-law :data:`IKP` (CasADi is imported only when it runs).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from qpsteer import laws
from qpsteer._outlock import writer_lock
from qpsteer.campaign import figures as _figures
from qpsteer.campaign.figures import _draw, draw_figures, safe_name
from qpsteer.campaign.lawspec import IKP, VARIANTS, check_law_names, split_law_spec
from qpsteer.campaign.progress import Progress, RunTimeoutError, time_limit
from qpsteer.campaign.results import CampaignResult, Plan, PlannedRun, RunResult
from qpsteer.errors import ParameterError, QpsteerError, SolverError, SolverUnavailableError, UnknownNameError
from qpsteer.maneuvers import Maneuver
from qpsteer.model.array import locked_meta, locked_note
from qpsteer.report import output_dir, write_summary
from qpsteer.sim.simulator import METHODS, Trajectory, simulate

__all__ = [
    "DEFAULT_TIMEOUT", "IKP", "IKP_MANEUVER", "REPRODUCE_LAWS", "VARIANTS",
    "CampaignResult", "Plan", "PlannedRun", "Progress", "RunResult", "RunTimeoutError",
    "check_first_steps", "check_law_names", "draw_figures", "execute", "make_law", "plan_runs",
    "run_campaign", "run_ikp", "run_single", "safe_name", "save_run", "split_law_spec", "time_limit",
]  # fmt: skip

#: The maneuver :func:`plan_runs` adds the IKP to.
IKP_MANEUVER = "x_axis"
#: Default time limit per run, s (a simulation takes well under a second, the IKP a few).
DEFAULT_TIMEOUT = 120.0
#: What ``qpsteer reproduce`` runs by default: :data:`qpsteer.laws.COMPARISON_LAWS`, then the null law
#: with the normalized null term, to compare the two readings of eq. (5) on Figs. 2-6. (``sr+null:
#: normalized`` is left out: on ``corner`` the continuous integrator may stall in a sliding mode on
#: m = m_CR, where the SR schedule's k jumps, depending on the machine; docs/paper.md.)
REPRODUCE_LAWS = (*laws.COMPARISON_LAWS, "null:normalized")
_IKP_NOTE = "running the offline IKP (CasADi/IPOPT), this takes a while"
_IKP_NOTE_SINGLE = "running the offline IKP (CasADi/IPOPT)"


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise UnknownNameError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")


def make_law(maneuver: Maneuver, name: str) -> laws.SteeringLaw:
    """The law registered as ``name`` with the maneuver's parameters (:meth:`~qpsteer.Maneuver.params_for`).

    ``name`` may be ``NAME:VARIANT`` (:data:`VARIANTS`): the variant's parameters are set over the
    problem file's, and the law is named ``name``.

    Raises:
        UnknownNameError: ``name`` is not registered, or an unknown variant.
        SolverUnavailableError: The law's QP solver is not installed.
        QpsteerError: A problem-file parameter is out of range or unknown.
    """
    base, variant = split_law_spec(name)
    law = laws.get(base, **{**maneuver.params_for(base), **variant})
    law.name = name
    return law


def plan_runs(
    maneuvers: Sequence[Maneuver],
    law_names: Sequence[str],
    ikp: bool = True,
    ikp_maneuvers: Sequence[str] = (IKP_MANEUVER,),
) -> Plan:
    """Every maneuver under every law, with each law built from its problem file's parameters.

    Args:
        maneuvers: The maneuvers, in order.
        law_names: Registered law names; :data:`IKP` in the list is ignored (see ``ikp``).
        ikp: Add the offline IKP on the maneuvers named in ``ikp_maneuvers``, after the laws.
        ikp_maneuvers: The maneuver names the IKP runs on (default :data:`IKP_MANEUVER`).

    Returns:
        The plan; a law raising :class:`~qpsteer.errors.SolverUnavailableError` is in ``skipped``,
        and a law that does not apply to a maneuver's array (:func:`qpsteer.laws.applies`) is in
        ``left_out`` for that maneuver.

    Raises:
        UnknownNameError: A name is not registered (the message lists the valid ones).
        QpsteerError: A law rejects its problem-file parameters.
    """
    check_law_names(law_names)
    plan = Plan(runs=[])
    for man in maneuvers:
        for name in law_names:
            if name == IKP or name in plan.skipped:
                continue
            try:
                law = make_law(man, name)
            except SolverUnavailableError as exc:
                plan.skipped[name] = f"{type(exc).__name__}: {exc}"
                continue
            why = laws.applies(law, man.array)
            if why is None:
                plan.runs.append(PlannedRun(man, name, law))
            else:
                plan.left_out.append((man.name, name, why))
    plan.runs = [p for p in plan.runs if p.law_name not in plan.skipped]
    if ikp:
        plan.runs += [PlannedRun(man, IKP, None) for man in maneuvers if man.name in ikp_maneuvers]
    return plan


def check_first_steps(runs: Sequence[PlannedRun]) -> None:
    """Evaluate each law once at its problem's first state: an input error there is a usage error.

    A law that rejects the problem (a request beyond its range, an array it cannot steer) raises
    a :class:`~qpsteer.errors.QpsteerError` that is a ``ValueError`` or ``TypeError``: raised here
    as :class:`~qpsteer.errors.ParameterError` (the CLI's exit 2) instead of failing inside its run
    (exit 1). Any other exception is left for the run itself to report.

    Raises:
        ParameterError: A law rejects its problem's first state.
    """
    for planned in runs:
        law, man = planned.law, planned.maneuver
        if law is None:
            continue
        try:
            law.rates(man.array, man.theta0, man.hdot(0.0))
        except QpsteerError as exc:
            if isinstance(exc, (ValueError, TypeError)):
                raise ParameterError(
                    f"law {planned.law_name!r} rejects problem {man.name!r} at t = 0: "
                    f"{type(exc).__name__}: {exc}"
                ) from exc
        except Exception:  # not an input error: the run reports it, with its context
            pass
        finally:
            law.reset()


def run_ikp(maneuver: Maneuver) -> Trajectory:
    """The offline IKP of ``maneuver`` as a Trajectory; a failed solve gives its best iterate, ``"failed"``.

    Raises:
        SolverError: The IKP failed without an iterate (the path leaves the envelope).
    """
    from qpsteer.offline import OfflineResult, ikp_for_maneuver

    try:
        traj = ikp_for_maneuver(maneuver).to_trajectory(maneuver.array)
    except SolverError as exc:
        if not isinstance(exc.result, OfflineResult):
            raise
        traj = exc.result.to_trajectory(maneuver.array)
        traj.status = "failed"
        traj.message = f"ikp: {exc}"
    traj.maneuver = traj.maneuver or maneuver.name
    traj.t_end = maneuver.t_end
    return traj


def execute(
    planned: PlannedRun,
    method: str = "continuous",
    *,
    timeout: float = 0.0,
    progress: Progress | None = None,
) -> RunResult:
    """Run one planned run under a time limit; never raises for a failing law or solver.

    Args:
        planned: The run.
        method: Integration method (see :func:`qpsteer.simulate`); the IKP ignores it.
        timeout: Time limit, s (0: none); see :func:`time_limit`.
        progress: Receives the simulator's progress callbacks.

    Returns:
        A trajectory, or an error naming the exception ("unexpected ..." for a bug).
    """
    man = planned.maneuver
    result = RunResult(man.name, planned.law_name, method, man.rate_limit)
    t0 = time.perf_counter()
    try:
        with time_limit(timeout):
            if planned.law is None:
                result.trajectory = run_ikp(man)
            else:
                update = progress.update if progress is not None else None
                traj = simulate(man.array, planned.law, man, method=method, progress=update)
                traj.law = planned.law_name
                result.trajectory = traj
    except QpsteerError as exc:
        result.error = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # a bug in a law or solver: report it and go on with the other runs
        result.error = f"unexpected {type(exc).__name__}: {exc}"
    result.wall_time = time.perf_counter() - t0
    return result


def save_run(
    result: RunResult,
    out: Path,
    *,
    fmt: str = "png",
    dpi: int = 100,
    data_dir: Path | None = None,
    trajectory_csv: bool = False,
    draw: bool = True,
) -> None:
    """Write a run's figure ``<stem>.<fmt>`` into ``out`` and set ``result.figure``.

    A figure that cannot be drawn sets ``result.error`` instead of raising.

    Args:
        result: The run (nothing is written without a trajectory).
        out: Output directory.
        fmt: Figure format (``png``, ``pdf``, ``svg``).
        dpi: Figure resolution, for ``png``.
        data_dir: Also write the trajectory as ``<stem>.npz`` here.
        trajectory_csv: Also write the trajectory as ``<stem>.csv`` into ``out``.
        draw: Draw the figure (False: the caller draws it, :func:`draw_figures`).
    """
    traj = result.trajectory
    if traj is None:
        return
    if draw:
        name = f"{result.stem}.{fmt}"
        error = _draw(("run", (traj, result.rate_limit), str(out / name), dpi))
        if error:
            result.error = error
        else:
            result.figure = name
    if trajectory_csv:
        traj.to_csv(out / f"{result.stem}.csv")
    if data_dir is not None:
        traj.to_npz(data_dir / f"{result.stem}.npz")


def _run_and_save(
    planned: PlannedRun,
    folder: Path,
    progress: Progress,
    ikp_note: str,
    method: str,
    timeout: float,
    **save: Any,
) -> RunResult:
    """One run between its progress lines, saved with :func:`save_run` (``save``: its keywords)."""
    progress.start(planned.maneuver.name, planned.law_name, ikp_note if planned.law is None else "")
    t0 = time.perf_counter()
    result = execute(planned, method, timeout=timeout, progress=progress)
    save_run(result, folder, **save)
    progress.done(result.outcome, time.perf_counter() - t0)
    return result


def run_campaign(
    plan: Plan,
    out: str | Path,
    *,
    method: str = "continuous",
    fmt: str = "png",
    dpi: int = 100,
    save_data: bool = False,
    timeout: float = DEFAULT_TIMEOUT,
    stream: TextIO | None = None,
    report: bool = True,
    workers: int | None = None,
    figures: bool = True,
) -> CampaignResult:
    """Run a plan: one figure per run, one overview per maneuver, ``summary.csv`` and ``summary.md``.

    Args:
        plan: From :func:`plan_runs`.
        out: Output directory (created).
        method: Integration method.
        fmt: Figure format.
        dpi: Figure resolution, for ``png``.
        save_data: Also write each trajectory as ``data/<stem>.npz``.
        timeout: Time limit per run, s (0: none).
        stream: Where the progress lines go (None: nowhere).
        report: Also write ``report.html`` (:mod:`qpsteer.htmlreport`): the runs' table and time
            histories, interactive, offline.
        workers: Processes that draw the figures (default: the cores; 1 draws them here, after the
            runs). With more than one, each run's figure is drawn while the next runs compute.
        figures: Draw the figures (False: the summaries, data and report only; each run's
            ``figure`` stays ``""`` and the summary lists no overview).

    Raises:
        UnknownNameError: An unknown ``method``.
        ParameterError: ``out`` cannot be created.
        OutputLockedError: Another writer holds ``out`` (:mod:`qpsteer._outlock`); nothing was written.
    """
    _check_method(method)
    folder = output_dir(out)
    t_start = time.perf_counter()
    with writer_lock(folder):
        data_dir = folder / "data" if save_data else None
        if data_dir is not None:
            data_dir.mkdir(exist_ok=True)
        progress = Progress(len(plan.runs), stream)
        maneuvers = {p.maneuver.name: p.maneuver for p in plan.runs}
        runs: list[RunResult] = []
        drawn: list[RunResult | str] = []
        # each run's figure is drawn (in parallel where it pays) while the next runs are computed:
        # the figures are most of the command's time
        draw = figures
        expected = len(plan.runs) + len(maneuvers) if draw else 0
        with _figures.figure_stream(expected, workers) as drawing:
            for planned in plan.runs:
                result = _run_and_save(
                    planned, folder, progress, _IKP_NOTE, method, timeout, fmt=fmt, dpi=dpi,
                    data_dir=data_dir, draw=False,
                )  # fmt: skip
                runs.append(result)
                job = _figures.run_job(result, folder, fmt, dpi) if draw else None
                if job is not None:
                    drawing.submit(job)
                    drawn.append(result)
            for job, overview in _figures.overview_jobs(runs, maneuvers, folder, fmt, dpi) if draw else []:
                drawing.submit(job)
                drawn.append(overview)
            if drawn and stream is not None:
                stream.write(f"drawing {len(drawn)} figures ...\n")
                stream.flush()
            arrays = {n: m.array for n, m in maneuvers.items()}
            html = (lambda: _write_report(folder, runs, arrays)) if report else None
            overviews = _figures.record_figures(drawn, drawing.results(meanwhile=html), fmt)
        notes = _plan_notes(plan, maneuvers)
        write_summary(folder, [r.row() for r in runs], method, notes, overviews)
        return CampaignResult(runs, notes, overviews, time.perf_counter() - t_start, folder)


def _plan_notes(plan: Plan, maneuvers: dict[str, Any]) -> list[str]:
    """The summary's notes: laws skipped or left out, and locked gimbals."""
    notes = [f"law `{name}` skipped: {why}" for name, why in plan.skipped.items()]
    notes += [f"law `{law}` left out on `{man}`: {why}" for man, law, why in plan.left_out]
    notes += [
        f"maneuver `{name}`: {locked_note(locked_meta(man.array))}"
        for name, man in maneuvers.items()
        if man.array.locked
    ]
    return notes


def _write_report(folder: Path, runs: Sequence[RunResult], arrays: dict[str, Any]) -> None:
    """``report.html`` of the runs with a trajectory (:mod:`qpsteer.htmlreport`)."""
    from qpsteer.htmlreport import write_report
    from qpsteer.htmlreport.runs import runs_section

    pairs = []
    for r in runs:
        if r.trajectory is not None:
            r.trajectory.law, r.trajectory.maneuver = r.law, r.maneuver
            pairs.append((r.trajectory, r.rate_limit))
    if pairs:
        write_report(folder, [runs_section(pairs, arrays)])


def run_single(
    planned: PlannedRun,
    out: str | Path,
    *,
    method: str = "continuous",
    fmt: str = "png",
    dpi: int = 100,
    save_data: bool = False,
    timeout: float = DEFAULT_TIMEOUT,
    stream: TextIO | None = None,
    report: bool = True,
    figures: bool = True,
) -> RunResult:
    """One run (``qpsteer run``): its figure, its trajectory as CSV, ``summary.csv``, ``summary.md``.

    Arguments as for :func:`run_campaign`; ``save_data`` writes ``<stem>.npz`` next to the CSV.

    Raises:
        UnknownNameError: An unknown ``method``.
        ParameterError: ``out`` cannot be created.
        OutputLockedError: Another writer holds ``out`` (:mod:`qpsteer._outlock`); nothing was written.
    """
    _check_method(method)
    folder = output_dir(out)
    with writer_lock(folder):
        data_dir = folder if save_data else None
        progress = Progress(1, stream)
        result = _run_and_save(
            planned, folder, progress, _IKP_NOTE_SINGLE, method, timeout,
            fmt=fmt, dpi=dpi, data_dir=data_dir, trajectory_csv=True, draw=figures,
        )  # fmt: skip
        man = planned.maneuver
        notes = [f"maneuver `{man.name}`: {locked_note(locked_meta(man.array))}"] if man.array.locked else []
        write_summary(folder, [result.row()], method, notes)
        if report:
            _write_report(folder, [result], {man.name: man.array})
        return result
