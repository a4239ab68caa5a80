"""``qpsteer slew PROBLEM``: closed-loop attitude runs from the command line (:func:`register`).

``qpsteer slew PROBLEM --law NAME`` flies one law and writes its figure ``<problem>_<law>.<fmt>``,
its trajectory ``<problem>_<law>.csv`` and ``slew_summary.csv`` / ``slew_summary.md``;
``qpsteer slew PROBLEM --laws a,b,c`` flies several (``--laws all``, or neither option: every
registered law that applies, or the problem's ``compare`` list when it has one) and adds
``<problem>_comparison.<fmt>``. ``PROBLEM`` is an attitude problem file or a built-in name
(``valk_fig4``, ``valk_fig5``, ``slew_60deg``, ...).

Exit status: 0 every run completed (``success``, or ``singular``: a law reaching a state it cannot
leave, the pseudoinverse's result on ``valk_x_clipped``); 1 a run failed (status ``failed``, or it raised);
2 bad input, before any run: an unknown law, a malformed problem file (the message names the file
and the key), an option out of range, an output directory that cannot be written, or a law named
in ``--law`` / ``--laws`` that rejects the problem's first state. With every law (no list) such a
law is left out and listed with the reason, on stderr and in ``slew_summary.md``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qpsteer import laws
from qpsteer._problem_reader import shipped_files
from qpsteer.attitude.problem import AttitudeProblem, load_attitude_problem, run_problem
from qpsteer.attitude.summary import attitude_summary, error_row, write_attitude_summary
from qpsteer.attitude.trajectory import AttitudeTrajectory
from qpsteer.campaign import make_law, safe_name
from qpsteer.campaign.lawspec import IKP, check_law_names
from qpsteer.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    add_array_option,
    add_figure_options,
    array_option,
    log,
    progress_stream,
    split_list,
    writable_dir,
)
from qpsteer.errors import ParameterError, QpsteerError, SolverUnavailableError
from qpsteer.model.array import describe_array, failure_note

__all__ = ["ENGINES", "SlewPlan", "cmd_slew", "fly", "plan_slew", "register"]

_EPILOG = """\
exit status:
  0  every run completed ("success", or "singular": a law stopped at a state it cannot leave)
  1  a run failed (status "failed", or it raised)
  2  bad input, before any run: unknown law, malformed problem file, bad option, an output
     directory that cannot be written, or a listed law that rejects the problem's first state

output: <problem>_<law>.<fmt> (one per law, '+' spelt '_plus_'), <problem>_<law>.csv (--law),
<problem>_comparison.<fmt> (several laws), <problem>_published.<fmt> (Valk et al.'s runs: their panels),
slew_summary.csv, slew_summary.md (a second slew into
the same --out merges: other problems' and laws' rows are kept, the same problem and law replaced),
slew_notes.json (the notes of each problem).
"""


@dataclass
class SlewPlan:
    """The laws to fly on one problem: built and checked at the first state, or left out with a reason."""

    problem: AttitudeProblem
    laws: list[tuple[str, laws.SteeringLaw]] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)


def plan_slew(
    problem: AttitudeProblem, names: list[str] | None, engine_laws: tuple[str, ...] = ()
) -> SlewPlan:
    """Build every law in ``names`` (None: every registered law) and evaluate it at the first state.

    The first state is ``theta0`` with the law's closed-loop request at t = 0
    (``problem.maneuver.hdot(0)``). A law whose solver is missing, or that rejects that state with
    an input error (a :class:`~qpsteer.errors.QpsteerError` that is a ``ValueError`` or
    ``TypeError``: the nondirectional null motion on an array without four free CMGs), does not
    apply: with ``names`` given this is a :class:`~qpsteer.errors.ParameterError` (exit 2);
    without, the law is in ``skipped`` with the reason.

    Raises:
        UnknownNameError: A name is not registered.
        ParameterError: ``ikp`` was named (no closed-loop form), or a named law does not apply.

    ``engine_laws`` are laws of the engine rather than of qpsteer's registry (Basilisk's
    ``vscmgVelocitySteering``): flown only when named, planned with ``mp`` (the engine's own law
    replaces it in :func:`fly`).
    """
    explicit = names is not None
    chosen = list(names) if names is not None else laws.available()
    check_law_names([name for name in chosen if name not in engine_laws])
    if IKP in chosen:
        raise ParameterError(f"{IKP!r} is an offline optimum of a momentum path, not a closed-loop law")
    plan = SlewPlan(problem)
    for name in chosen:
        if name in engine_laws:
            plan.laws.append((name, make_law(problem.maneuver, "mp")))
            continue
        why = _rejects(problem, name)
        if not isinstance(why, str):
            reason = laws.applies(why, problem.array)
            why = why if reason is None else reason
        if isinstance(why, str):
            if explicit:
                raise ParameterError(f"law {name!r} does not apply to {problem.name!r}: {why}")
            plan.skipped[name] = why
        else:
            plan.laws.append((name, why))
    return plan


def _rejects(problem: AttitudeProblem, name: str) -> laws.SteeringLaw | str:
    """The law ``name`` built for ``problem``, or why it does not apply (see :func:`plan_slew`)."""
    try:
        law = make_law(problem.maneuver, name)
    except SolverUnavailableError as exc:
        return f"{type(exc).__name__}: {exc}"
    try:
        law.rates(problem.array, problem.theta0, problem.maneuver.hdot(0.0))
    except QpsteerError as exc:
        if isinstance(exc, (ValueError, TypeError)):
            return f"{type(exc).__name__}: {exc}"
    except Exception:  # not an input error: the run reports it, with its context
        pass
    finally:
        law.reset()
    return law


#: ``qpsteer slew --engine``: qpsteer's own plant, or Basilisk's spacecraft (the ``basilisk`` extra).
ENGINES = ("qpsteer", "basilisk")


def fly(
    problem: AttitudeProblem,
    name: str,
    law: laws.SteeringLaw,
    engine: str = "qpsteer",
    rotors: str = "matched",
) -> tuple[AttitudeTrajectory | None, str]:
    """One run; a law or controller error at t = 0 gives ``(None, message)`` instead of raising.

    ``engine="basilisk"`` flies it in Basilisk (:func:`qpsteer.basilisk.run_problem`, ``rotors``).
    """
    try:
        if engine == "basilisk":
            from qpsteer.basilisk import VELOCITY_STEERING
            from qpsteer.basilisk import run_problem as run_in_basilisk

            flown: Any = VELOCITY_STEERING if name == VELOCITY_STEERING else law  # Basilisk's own module
            return run_in_basilisk(problem, flown, rotors=rotors), ""
        return run_problem(problem, law), ""
    except (QpsteerError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return None, f"{type(exc).__name__}: {exc}"


def _published(
    problem: AttitudeProblem, trajs: list[AttitudeTrajectory], out: Path, args: argparse.Namespace
) -> list[str]:
    """For Valk et al.'s runs: their panels with the published features, and how many match (notes)."""
    from qpsteer.attitude.valk import PUBLISHED, measure

    known = PUBLISHED.get(problem.name, {})
    runs = {t.law: t for t in trajs if t.law in known}
    if not runs:
        return []
    from qpsteer.attitude.valk import plot_published
    from qpsteer.plots._layout import save_figure

    h0 = float(problem.array.h_ref)
    figure = out / f"{problem.name}_published.{args.format}"
    save_figure(plot_published(problem.name, runs, h0, problem.rate_limit), figure, args.dpi)
    notes = []
    for law, traj in runs.items():
        found = measure(problem.name, law, traj, h0)
        within = sum(abs(v - f.paper) <= f.reading for f, v in found)
        notes.append(f"`{law}`: {within} of {len(found)} published features within their reading accuracy")
    notes.append(f"the paper's panels: [{figure.name}]({figure.name})")
    return notes


def _names(args: argparse.Namespace, problem: AttitudeProblem) -> list[str] | None:
    """The laws asked for: ``--law``, ``--laws`` (``all``: None), else the problem's ``compare`` or None."""
    if args.law is not None:
        return [args.law]
    if args.laws is not None:
        return None if args.laws.strip() == "all" else split_list(args.laws, "laws")
    return list(problem.compare) or None


def cmd_slew(args: argparse.Namespace) -> int:
    """``qpsteer slew``: fly the laws, write the figures and the summary; the exit status."""
    problem = load_attitude_problem(args.problem)
    array = array_option(args)
    if array is not None:
        problem = problem.with_array(array)
    own: tuple[str, ...] = ()
    if args.engine == "basilisk":
        import qpsteer.basilisk  # noqa: F401 - without the extra: OptionalDependencyError, exit 2, before any run
        from qpsteer.basilisk import VELOCITY_STEERING, check_hub, rotor_model

        check_hub(rotor_model(problem, args.rotors, problem.dt)[1], repr(problem.name))
        own = (VELOCITY_STEERING,)  # --law vscmgVelocitySteering: Basilisk's own steering module
    plan = plan_slew(problem, _names(args, problem), own)
    for name, why in plan.skipped.items():
        log.info(f"note: law {name!r} does not apply to {problem.name}: {why}")
    if not plan.laws:
        raise ParameterError(f"nothing to run: no law applies to {problem.name!r}")
    out = writable_dir(args.out)
    rows: list[dict[str, Any]] = []
    trajs: list[AttitudeTrajectory] = []
    failed = 0
    h_ref, limit = problem.array.h_ref, problem.rate_limit
    for i, (name, law) in enumerate(plan.laws, start=1):
        stream = progress_stream(args)
        if stream is not None:
            stream.write(f"[{i}/{len(plan.laws)}] {problem.name} / {name} ... ")
            stream.flush()
        start = time.perf_counter()
        traj, error = fly(problem, name, law, args.engine, args.rotors)
        if traj is None:
            failed += 1
            rows.append(error_row(problem.name, name, limit, error))
            if stream is not None:
                stream.write("error\n")
            log.error(f"error: {problem.name} / {name}: {error}")
            continue
        stem = f"{problem.name}_{safe_name(name)}"
        figure = f"{stem}.{args.format}"
        from qpsteer.attitude.plots import plot_attitude  # matplotlib on first use, not for --help
        from qpsteer.plots._layout import save_figure

        fig = plot_attitude(traj, limit, h_ref=h_ref, t_end=problem.t_end, problem=problem.name)
        save_figure(fig, out / figure, args.dpi)
        if args.law is not None:
            traj.to_csv(out / f"{stem}.csv")
        if args.save_data:
            traj.to_npz(out / f"{stem}.npz")
        failed += traj.status == "failed"
        trajs.append(traj)
        rows.append(attitude_summary(traj, limit, problem=problem.name, h_ref=h_ref, figure=figure))
        if stream is not None:
            stream.write(f"{traj.status} ({time.perf_counter() - start:.2f} s)\n")
    notes = [f"law `{name}` does not apply: {why}" for name, why in plan.skipped.items()]
    failure = failure_note(problem.array)
    notes.insert(0, f"array: {describe_array(problem.array)}" + (f"; {failure}" if failure else ""))
    if args.engine == "basilisk":
        notes.insert(
            1,
            f"flown in Basilisk (qpsteer.basilisk.run_problem, {args.rotors} rotors): Basilisk is the plant",
        )
    if len(trajs) > 1:
        comparison = out / f"{problem.name}_comparison.{args.format}"
        from qpsteer.attitude.plots import plot_attitude_comparison
        from qpsteer.plots._layout import save_figure

        fig = plot_attitude_comparison(trajs, limit, h_ref=h_ref, t_end=problem.t_end, title=problem.name)
        save_figure(fig, comparison, args.dpi)
        notes.append(f"comparison figure: [{comparison.name}]({comparison.name})")
    notes += _published(problem, trajs, out, args)
    rows, notes, earlier = merge_summaries(out, problem.name, rows, notes)
    _, md = write_attitude_summary(out, rows, notes)
    kept = f" (with {earlier} earlier run(s) of other problems or laws kept)" if earlier else ""
    log.info(f"{len(rows) - earlier} runs, {failed} failed; wrote {Path(md)}{kept}")
    return EXIT_FAILED if failed else EXIT_OK


def _cell(text: str | None) -> Any:
    """A cell of ``slew_summary.csv`` back as it was written: a number, None (empty) or the text."""
    if text is None or text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


#: The notes of each problem in a slew folder, kept so that a second ``slew`` into it merges.
NOTES = "slew_notes.json"


def merge_summaries(
    out: Path, problem: str, rows: list[dict[str, Any]], notes: list[str]
) -> tuple[list[dict[str, Any]], list[str], int]:
    """This run's rows and notes merged with a summary already in ``out`` (a second ``slew`` there).

    An earlier row of another problem, or of a law not flown now, is kept; one of the same problem
    and law is replaced. The notes are kept per problem (``slew_notes.json``). Returns the rows, the
    notes and how many earlier rows were kept.
    """
    import csv
    import json

    earlier: list[dict[str, Any]] = []
    path = out / "slew_summary.csv"
    if path.exists():
        with path.open(newline="", encoding="utf-8") as fh:
            earlier = [
                {k: _cell(v) for k, v in r.items()}
                for r in csv.DictReader(fh)
                if not str(r.get("problem", "")).startswith("#")
            ]
    flown = {(r.get("problem"), r.get("law")) for r in rows}
    kept = [r for r in earlier if (r.get("problem"), r.get("law")) not in flown]
    by_problem: dict[str, list[str]] = {}
    notes_path = out / NOTES
    if notes_path.exists():
        try:
            by_problem = {str(k): list(v) for k, v in json.loads(notes_path.read_text()).items()}
        except (ValueError, AttributeError, TypeError):
            by_problem = {}
    by_problem[problem] = list(notes)
    notes_path.write_text(json.dumps(by_problem, indent=2) + "\n", encoding="utf-8")
    merged_notes = (
        notes
        if len(by_problem) == 1
        else [f"`{name}`: {note}" for name, items in by_problem.items() for note in items]
    )
    return kept + rows, merged_notes, len(kept)


def register(subparsers: Any) -> None:
    """Add the ``slew`` subcommand to the ``qpsteer`` parser's ``subparsers``."""
    p = subparsers.add_parser(
        "slew",
        help="closed-loop attitude runs: a spacecraft, its CMG array, servos and a controller",
        description="Fly PROBLEM (an attitude problem .toml or a built-in name: "
        + ", ".join(sorted(p.stem for p in shipped_files("attitude")))
        + ") in closed loop under one law (--law) or several (--laws; default: the problem's "
        "'compare' list, or every registered law that applies), and write one figure per law, "
        "slew_summary.csv and slew_summary.md (and, for several laws, a comparison figure) into --out.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("problem", metavar="PROBLEM", help="attitude problem .toml file or built-in name")
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--law",
        default=None,
        metavar="NAME",
        help="one law (see 'qpsteer laws'); --engine basilisk: also vscmgVelocitySteering (Basilisk's)",
    )
    which.add_argument(
        "--laws",
        default=None,
        metavar="LIST",
        help="comma-separated law names, or 'all' (the default, unless the problem lists its 'compare' laws)",
    )
    add_array_option(p, "the problem's CMG array (its body, servo and controller stay)")
    add_figure_options(p, "results/slew", report=False)
    p.add_argument("--save-data", action="store_true", help="also write each trajectory as .npz")
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="qpsteer",
        help="the plant: qpsteer's own (default) or Basilisk's spacecraft and VSCMG effector "
        "(pip install 'qpsteer[basilisk]'; docs/basilisk.md)",
    )
    p.add_argument(
        "--rotors",
        choices=("matched", "realistic"),
        default="matched",
        help="with --engine basilisk: the VSCMGs' inertias (qpsteer.basilisk.rotor_model; default matched)",
    )
    p.set_defaults(func=cmd_slew)
