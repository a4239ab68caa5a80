"""The ``qpsteer`` command line: reproduce the paper's figures, run one problem, optimise offline.

Subcommands (``qpsteer COMMAND --help`` for each):

``reproduce``
    The three maneuvers under the paper's four laws and the two rate-limited QP laws (plus the
    offline IKP on ``x_axis``): one figure per run, one overview per maneuver, ``summary.csv`` and
    ``summary.md``.
``run PROBLEM --law NAME``
    One problem file (or built-in name) under one law.
``optimize PROBLEM``
    The offline CasADi optimisation of :func:`qpsteer.offline.optimize_maneuver`.
``laws``
    The registered law names.

Errors in the input (an unknown law, a malformed problem file) print ``qpsteer: error: ...`` and
exit with status 2; see :data:`EPILOG` for the other exit codes.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import inspect
import math
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import qpsteer
from qpsteer import laws as _laws
from qpsteer.errors import ParameterError, QpsteerError, SolverError, UnknownNameError
from qpsteer.maneuvers import PAPER_MANEUVERS, Maneuver, load_maneuver
from qpsteer.simulate import METHODS, Trajectory, simulate

__all__ = [
    "DEFAULT_LAWS",
    "EXIT_FAILED",
    "EXIT_OK",
    "EXIT_SINGULAR",
    "EXIT_USAGE",
    "RunTimeoutError",
    "build_parser",
    "main",
    "safe_name",
]

#: Laws run by ``qpsteer reproduce`` by default: the paper's four, then the rate-limited QP laws.
DEFAULT_LAWS = ("mp", "sr", "null", "sr+null", "qp-sr", "qp-sr+null")
#: The pseudo-law name of the offline inverse-kinematics (IKP) solution.
IKP = "ikp"
#: The maneuver ``reproduce`` adds the IKP to.
IKP_MANEUVER = "x_axis"

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_SINGULAR = 3

RATE_LIMIT = 2.0
#: Default ``--timeout`` per run, s (a simulation should take well under a second).
DEFAULT_TIMEOUT = 120.0

EPILOG = """\
exit status:
  0  success. For 'reproduce': every run completed its simulation, with status "success" or
     "singular" (the pseudoinverse ending at the elliptic singularity on x_axis is the paper's
     result, not a failure). Laws that are not importable are skipped with a warning.
  1  a run failed: status "failed" (integrator or law failure, IKP solver failure), it raised,
     or it exceeded --timeout.
  2  bad input: unknown law, maneuver or method, malformed problem file, bad option.
  3  'run' only: the run ended early with status "singular".

output file names: <maneuver>_<law>.<fmt>, with '+' in a law name spelt '_plus_'
(x_axis_sr_plus_null.png); <maneuver>_overview.<fmt>; summary.csv; summary.md; data/*.npz.
"""

_LAW_DESCRIPTIONS = {
    "mp": "Moore-Penrose pseudoinverse",
    "sr": "singularity-robust (SR) inverse",
    "null": "pseudoinverse + nondirectional null motion, eq. (5)",
    "sr+null": "SR inverse + nondirectional null motion",
    "qp-sr": "SR inverse as a rate-limited QP (OSQP)",
    "qp-sr+null": "rate-limited QP with the null-motion preference",
    "extended-jacobian": "extended-Jacobian method (CasADi derivatives)",
}

#: ``summary.csv`` columns, in order.
SUMMARY_FIELDS = (
    "maneuver", "law", "method", "status", "t_final", "min_m", "t_min_m", "max_rate",
    "time_above_limit", "h_final_x", "h_final_y", "h_final_z", "torque_error_integral",
    "max_torque_error", "fallbacks", "wall_time", "figure", "message",
)  # fmt: skip

_UNAVAILABLE = (ImportError, AttributeError)  # SolverUnavailableError is an ImportError


def safe_name(name: str) -> str:
    """A law or maneuver name as a file-name part: ``'+'`` becomes ``'_plus_'``, odd characters ``'_'``.

    >>> safe_name("qp-sr+null")
    'qp-sr_plus_null'
    """
    return re.sub(r"[^A-Za-z0-9._-]", "_", name.replace("+", "_plus_"))


# ----------------------------------------------------------------------------------------------
# Progress and reporting


class _Progress:
    """One line per run on ``stream``; on a terminal, the line also shows the run's percentage."""

    def __init__(self, total: int, stream: TextIO) -> None:
        self.total = total
        self.stream = stream
        self.index = 0
        self.width = len(str(max(total, 1)))
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.prefix = ""
        self._last = -1

    def start(self, maneuver: str, law: str, note: str = "") -> None:
        self.index += 1
        self.prefix = f"[{self.index:>{self.width}}/{self.total}] {maneuver} / {law} ..."
        self._last = -1
        if note:
            self.stream.write(f"{self.prefix} {note}\n")
            self.stream.flush()
        elif self.tty:
            self.stream.write(self.prefix)
            self.stream.flush()

    def update(self, t: float, t_end: float) -> None:
        if not self.tty or t_end <= 0:
            return
        pct = int(100 * min(max(t / t_end, 0.0), 1.0))
        if pct != self._last:
            self._last = pct
            self.stream.write(f"\r{self.prefix} {pct:3d}%")
            self.stream.flush()

    def done(self, outcome: str, seconds: float) -> None:
        clear = "\r\033[K" if self.tty else ""
        self.stream.write(f"{clear}{self.prefix} {outcome} ({seconds:.2f} s)\n")
        self.stream.flush()


def _warn(message: str) -> None:
    sys.stderr.write(f"qpsteer: warning: {message}\n")
    sys.stderr.flush()


@dataclass
class _Run:
    """One row of the summary: a trajectory, or an error that prevented one."""

    maneuver: str
    law: str
    traj: Trajectory | None = None
    error: str = ""
    figure: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        return self.traj.status if self.traj is not None else "error"

    def row(self, method: str) -> dict[str, Any]:
        if self.traj is None:
            row: dict[str, Any] = dict.fromkeys(SUMMARY_FIELDS, "")
            row.update(
                maneuver=self.maneuver, law=self.law, method=method, status="error", message=self.error
            )
            return row
        row = self.traj.summary(rate_limit=RATE_LIMIT)
        row["maneuver"], row["law"] = self.maneuver, self.law
        row["figure"] = self.figure
        return {k: row.get(k, "") for k in SUMMARY_FIELDS}


def _fmt(value: Any, spec: str = ".3g") -> str:
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return format(value, spec)
    return str(value)


def write_summary(runs: Sequence[_Run], out: Path, method: str, notes: Sequence[str] = ()) -> None:
    """Write ``summary.csv`` and ``summary.md`` for ``runs`` into ``out``."""
    rows = [r.row(method) for r in runs]
    with (out / "summary.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(SUMMARY_FIELDS))
        w.writeheader()
        for row in rows:
            w.writerow(row)
    lines = [
        "# qpsteer summary",
        "",
        f"qpsteer {qpsteer.__version__}, integration method `{method}`, rate limit {RATE_LIMIT:g} rad/s. "
        "Units: time s, rates rad/s, momentum N m s, torque error integral N m s.",
        "",
        "| maneuver | law | status | min m | t(min m) (s) | max \\|rate\\| (rad/s) | "
        f"time > {RATE_LIMIT:g} rad/s (s) | final h (N m s) | ∫‖ΔT‖dt (N m s) | fallbacks |",
        "|---|---|---|---:|---:|---:|---:|---|---:|---:|",
    ]
    for run, row in zip(runs, rows, strict=True):
        if run.traj is None:
            lines.append(f"| {run.maneuver} | {run.law} | error (see below) | | | | | | | |")
            continue
        status = row["status"]
        if status != "success":
            status += f" at t = {row['t_final']:.4g} s"
        h = "[" + ", ".join(f"{round(row[f'h_final_{c}'], 3) + 0.0:.3f}" for c in "xyz") + "]"
        err = row["torque_error_integral"]
        lines.append(
            f"| {run.maneuver} | {run.law} | {status} | {_fmt(row['min_m'])} | {row['t_min_m']:.3f} | "
            f"{_fmt(row['max_rate'])} | {row['time_above_limit']:.2f} | {h} | "
            f"{_fmt(err) if err > 1e-9 else '0'} | {row['fallbacks']} |"
        )
    ended = [(r, row) for r, row in zip(runs, rows, strict=True) if row["status"] != "success"]
    if ended:
        lines += ["", "## Runs that did not reach the final time", ""]
        lines += [f"- **{r.maneuver} / {r.law}** ({row['status']}): {row['message']}" for r, row in ended]
    if notes:
        lines += ["", "## Notes", ""]
        lines += [f"- {n}" for n in notes]
    figures = [r.figure for r in runs if r.figure]
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"- [{f}]({f})" for f in figures]
    (out / "summary.md").write_text("\n".join(lines) + "\n", encoding="utf-8")


# ----------------------------------------------------------------------------------------------
# Running


def _load(problem: str) -> Maneuver:
    return load_maneuver(problem)


def _check_method(method: str) -> str:
    if method not in METHODS:
        raise UnknownNameError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    return method


def _split(text: str, what: str) -> list[str]:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise ParameterError(f"--{what} needs at least one name, got {text!r}")
    return items


def _check_law_names(names: Sequence[str], allow_ikp: bool = True) -> None:
    valid = [*_laws.available(), IKP] if allow_ikp else _laws.available()
    bad = [n for n in names if n not in valid]
    if bad:
        raise UnknownNameError(f"unknown steering law {bad[0]!r}; valid: {', '.join(valid)}")


def _make_law(man: Maneuver, name: str) -> _laws.SteeringLaw:
    """The law with the problem file's parameters (may raise ImportError while a module is missing)."""
    return _laws.get(name, **man.params_for(name))


def _offline(attr: str) -> Any:
    """``qpsteer.offline.<attr>`` (raises ImportError or AttributeError while it does not exist)."""
    return getattr(importlib.import_module("qpsteer.offline"), attr)


def _run_ikp(man: Maneuver, progress: _Progress | None) -> Trajectory:
    """The offline IKP as a Trajectory; a solver failure with a last iterate gives a failed one."""
    ikp_for_maneuver = _offline("ikp_for_maneuver")
    try:
        result = ikp_for_maneuver(man)
    except SolverError as exc:
        partial = getattr(exc, "result", None)
        if partial is not None and hasattr(partial, "to_trajectory"):
            traj: Trajectory = partial.to_trajectory(man.array)
            traj.status = "failed"
            traj.message = f"ikp: {exc}"
            return traj
        raise
    traj = result.to_trajectory(man.array)
    traj.maneuver = traj.maneuver or man.name
    traj.t_end = man.t_end
    return traj


def _figure(traj: Trajectory, path: Path, dpi: int) -> None:
    from qpsteer.plots import plot_trajectory

    fig = plot_trajectory(traj, rate_limit=RATE_LIMIT)
    fig.savefig(path, dpi=dpi)


def _outcome(run: _Run) -> str:
    if run.traj is None:
        return f"error: {run.error}"
    if run.traj.status == "success":
        return "success"
    return f"{run.traj.status} at t = {run.traj.t[-1]:.4g} s"


class RunTimeoutError(QpsteerError, TimeoutError):
    """A run took longer than ``--timeout`` seconds (reported as an error row, exit status 1)."""


@contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`RunTimeoutError` in the block after ``seconds`` (Unix main thread; else no limit)."""
    usable = (
        seconds > 0 and hasattr(signal, "SIGALRM") and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return

    def expire(signum: int, frame: Any) -> None:
        raise RunTimeoutError(f"stopped after the --timeout of {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def _execute(
    man: Maneuver,
    law_name: str,
    law: _laws.SteeringLaw | None,
    method: str,
    progress: _Progress,
    timeout: float = 0.0,
) -> _Run:
    run = _Run(man.name, law_name)
    try:
        with _time_limit(timeout):
            if law is None:
                run.traj = _run_ikp(man, progress)
            else:
                run.traj = simulate(man.array, law, man, method=method, progress=progress.update)
                run.traj.law = law_name
    except QpsteerError as exc:
        run.error = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # a bug in a law or solver: report it, keep going, exit 1
        run.error = f"unexpected {type(exc).__name__}: {exc}"
    return run


def _ensure_dir(path: str) -> Path:
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"cannot create output directory {out}: {exc.strerror or exc}") from exc
    return out


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``qpsteer reproduce``: every maneuver under every law; figures and the summary."""
    method = _check_method(args.method)
    law_names = _split(args.laws, "laws")
    _check_law_names(law_names)
    maneuvers = [_load(m) for m in _split(args.maneuvers, "maneuvers")]
    out = _ensure_dir(args.out)
    t_start = time.perf_counter()

    notes: list[str] = []
    plan: list[tuple[Maneuver, str, _laws.SteeringLaw | None]] = []
    skipped: dict[str, str] = {}
    for man in maneuvers:
        for name in law_names:
            if name == IKP:
                continue
            if name in skipped:
                continue
            try:
                plan.append((man, name, _make_law(man, name)))
            except _UNAVAILABLE as exc:
                skipped[name] = f"{type(exc).__name__}: {exc}"
    want_ikp = not args.no_ikp
    for man in maneuvers:
        if want_ikp and man.name == IKP_MANEUVER:
            try:
                _offline("ikp_for_maneuver")
            except _UNAVAILABLE as exc:
                skipped[IKP] = f"{type(exc).__name__}: {exc}"
            else:
                plan.append((man, IKP, None))
    for name, why in skipped.items():
        _warn(f"skipping law {name!r}: not available yet ({why})")
        notes.append(f"law `{name}` skipped: not available ({why})")
    plan = [p for p in plan if p[1] not in skipped]

    progress = _Progress(len(plan), sys.stderr)
    runs: list[_Run] = []
    data_dir = out / "data"
    if args.save_data:
        data_dir.mkdir(exist_ok=True)
    for man, name, law in plan:
        note = "running the offline IKP (CasADi/IPOPT), this takes a while" if law is None else ""
        progress.start(man.name, name, note)
        t0 = time.perf_counter()
        run = _execute(man, name, law, method, progress, args.timeout)
        if run.traj is not None:
            stem = f"{safe_name(man.name)}_{safe_name(name)}"
            run.figure = f"{stem}.{args.format}"
            try:
                _figure(run.traj, out / run.figure, args.dpi)
            except Exception as exc:  # a plotting bug must not lose the other runs
                run.figure = ""
                run.error = f"figure failed: {type(exc).__name__}: {exc}"
            if args.save_data:
                run.traj.to_npz(data_dir / f"{stem}.npz")
        progress.done(_outcome(run), time.perf_counter() - t0)
        runs.append(run)

    from qpsteer.plots import plot_comparison

    overview_runs: list[_Run] = []
    for man in maneuvers:
        trajs = [r.traj for r in runs if r.maneuver == man.name and r.traj is not None]
        if not trajs:
            continue
        name = f"{safe_name(man.name)}_overview.{args.format}"
        plot_comparison(trajs, rate_limit=RATE_LIMIT, title=f"{man.name} — law comparison").savefig(
            out / name, dpi=args.dpi
        )
        overview_runs.append(_Run(man.name, "overview", figure=name))
    write_summary(runs, out, method, notes)
    _append_overviews(out, [r.figure for r in overview_runs])

    failed = [r for r in runs if r.status not in ("success", "singular") or r.error]
    elapsed = time.perf_counter() - t_start
    sys.stderr.write(
        f"qpsteer: {len(runs)} runs in {elapsed:.1f} s, {len(failed)} failed; wrote {out}/summary.md\n"
    )
    for r in failed:
        sys.stderr.write(
            f"qpsteer: failed: {r.maneuver} / {r.law}: {r.error or (r.traj.message if r.traj else '')}\n"
        )
    return EXIT_FAILED if failed else EXIT_OK


def _append_overviews(out: Path, figures: Sequence[str]) -> None:
    if not figures:
        return
    md = out / "summary.md"
    text = md.read_text(encoding="utf-8")
    text += "\n## Overview figures\n\n" + "".join(f"- [{f}]({f})\n" for f in figures)
    md.write_text(text, encoding="utf-8")


def cmd_run(args: argparse.Namespace) -> int:
    """``qpsteer run``: one problem under one law."""
    method = _check_method(args.method)
    _check_law_names([args.law])
    man = _load(args.problem)
    law: _laws.SteeringLaw | None = None
    if args.law != IKP:
        try:
            law = _make_law(man, args.law)
        except QpsteerError:
            raise
        except _UNAVAILABLE as exc:
            raise ParameterError(f"law {args.law!r} is not available: {type(exc).__name__}: {exc}") from exc
    out = _ensure_dir(args.out)
    progress = _Progress(1, sys.stderr)
    progress.start(man.name, args.law, "running the offline IKP (CasADi/IPOPT)" if law is None else "")
    t0 = time.perf_counter()
    run = _execute(man, args.law, law, method, progress, args.timeout)
    if run.traj is not None:
        stem = f"{safe_name(man.name)}_{safe_name(args.law)}"
        run.figure = f"{stem}.{args.format}"
        _figure(run.traj, out / run.figure, args.dpi)
        run.traj.to_csv(out / f"{stem}.csv")
        if args.save_data:
            run.traj.to_npz(out / f"{stem}.npz")
    progress.done(_outcome(run), time.perf_counter() - t0)
    write_summary([run], out, method)
    if run.traj is None:
        sys.stderr.write(f"qpsteer: failed: {run.error}\n")
        return EXIT_FAILED
    sys.stderr.write(f"qpsteer: {run.traj.message}; wrote {out / run.figure}\n")
    if run.traj.status == "success":
        return EXIT_OK
    return EXIT_SINGULAR if run.traj.status == "singular" else EXIT_FAILED


def cmd_optimize(args: argparse.Namespace) -> int:
    """``qpsteer optimize``: the offline optimisation of one problem (qpsteer.offline)."""
    man = _load(args.problem)
    try:
        optimize_maneuver = _offline("optimize_maneuver")
    except _UNAVAILABLE as exc:
        raise ParameterError(f"the offline optimiser is not available: {type(exc).__name__}: {exc}") from exc
    out = _ensure_dir(args.out)
    kwargs: dict[str, Any] = {}
    if args.samples is not None:
        if args.samples < 2:
            raise ParameterError(f"--samples must be an integer >= 2, got {args.samples}")
        params = inspect.signature(optimize_maneuver).parameters
        key = next((k for k in ("n_samples", "samples") if k in params), None)
        if key is None and not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
            raise ParameterError("this version of qpsteer.offline.optimize_maneuver does not take --samples")
        kwargs[key or "n_samples"] = args.samples

    def report(*info: Any, **kw: Any) -> None:
        text = " ".join(str(i) for i in info)
        if kw:
            text += " " + " ".join(f"{k}={v}" for k, v in kw.items())
        sys.stderr.write(f"  ... {text}\n")
        sys.stderr.flush()

    sys.stderr.write(f"qpsteer: optimising {man.name} offline (CasADi/IPOPT), writing to {out}\n")
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = optimize_maneuver(man, out, progress=report, **kwargs)
    elapsed = time.perf_counter() - t0
    failed = 0
    for row in rows:
        status = str(row.get("status", "?"))
        failed += status not in ("success", "singular")
        shown = ", ".join(f"{k}={_fmt(v)}" for k, v in row.items() if k != "message")
        sys.stdout.write(f"{shown}\n")
    sys.stderr.write(f"qpsteer: {len(rows)} result(s) in {elapsed:.1f} s, {failed} failed; wrote {out}\n")
    return EXIT_FAILED if failed else EXIT_OK


def cmd_laws(args: argparse.Namespace) -> int:
    """``qpsteer laws``: the registered law names, one a line, with a description."""
    names = _laws.available()
    width = max(len(n) for n in [*names, IKP])
    for name in names:
        desc = _LAW_DESCRIPTIONS.get(name, "")
        if args.check:
            try:
                _laws.get(name)
            except _UNAVAILABLE as exc:
                desc += f"  [unavailable: {type(exc).__name__}: {exc}]"
            except QpsteerError as exc:
                desc += f"  [{type(exc).__name__}: {exc}]"
        sys.stdout.write(f"{name:<{width}}  {desc}\n".rstrip() + "\n")
    sys.stdout.write(f"{IKP:<{width}}  offline inverse-kinematics optimum (qpsteer.offline; run/reproduce)\n")
    return EXIT_OK


# ----------------------------------------------------------------------------------------------
# Argument parsing


class _Parser(argparse.ArgumentParser):
    """argparse, with the usage error message in the ``qpsteer: error:`` form."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"qpsteer: error: {message}\n")


def _add_output(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--out", default=default, metavar="DIR", help=f"output directory (default: {default})")
    p.add_argument(
        "--format", default="png", choices=("png", "pdf", "svg"), help="figure format (default: png)"
    )
    p.add_argument("--dpi", type=int, default=100, help="figure resolution for png (default: 100)")
    p.add_argument("--save-data", action="store_true", help="also write the trajectories as .npz")
    p.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT,
        metavar="S",
        help=f"stop a run that takes longer than S seconds and report it failed; 0: no limit "
        f"(default: {DEFAULT_TIMEOUT:g})",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``qpsteer`` command."""
    fmt = argparse.RawDescriptionHelpFormatter
    parser = _Parser(
        prog="qpsteer",
        description="Steering laws for redundant single-gimbal CMG arrays (Bedrossian et al.).",
        epilog=EPILOG,
        formatter_class=fmt,
    )
    parser.add_argument("--version", action="version", version=f"qpsteer {qpsteer.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    methods = sorted(set(METHODS.values()))
    p = sub.add_parser(
        "reproduce",
        help="the paper's maneuvers under every law: figures, summary.csv, summary.md",
        description="Run every maneuver under every law and write one figure per run "
        "(<maneuver>_<law>.png), one overview per maneuver (<maneuver>_overview.png), "
        "summary.csv and summary.md into --out. Progress goes to stderr, one line per run.",
        epilog=EPILOG,
        formatter_class=fmt,
    )
    _add_output(p, "results")
    p.add_argument(
        "--method", default="continuous", choices=methods, help="integration (default: continuous)"
    )
    p.add_argument(
        "--laws",
        default=",".join(DEFAULT_LAWS),
        metavar="LIST",
        help=f"comma-separated law names (default: {','.join(DEFAULT_LAWS)})",
    )
    p.add_argument(
        "--maneuvers",
        default=",".join(PAPER_MANEUVERS),
        metavar="LIST",
        help=f"comma-separated built-in names or .toml paths (default: {','.join(PAPER_MANEUVERS)})",
    )
    p.add_argument("--no-ikp", action="store_true", help=f"skip the offline IKP on {IKP_MANEUVER}")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "run",
        help="one problem under one law",
        description="Simulate PROBLEM (a .toml file or a built-in name: x_axis, xy_axis, corner) under "
        "one law with the problem file's law parameters; write <maneuver>_<law>.png, the trajectory "
        "<maneuver>_<law>.csv, summary.csv and summary.md into --out.",
        epilog=EPILOG,
        formatter_class=fmt,
    )
    p.add_argument("problem", metavar="PROBLEM", help="problem .toml file or built-in maneuver name")
    p.add_argument("--law", required=True, metavar="NAME", help="law name (see 'qpsteer laws')")
    _add_output(p, "results")
    p.add_argument(
        "--method", default="continuous", choices=methods, help="integration (default: continuous)"
    )
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "optimize",
        help="offline optimisation of one problem (CasADi/IPOPT)",
        description="Solve PROBLEM offline with qpsteer.offline.optimize_maneuver and write its "
        "results into --out.",
        epilog=EPILOG,
        formatter_class=fmt,
    )
    p.add_argument("problem", metavar="PROBLEM", help="problem .toml file or built-in maneuver name")
    p.add_argument("--out", default="results/offline", metavar="DIR", help="output directory")
    p.add_argument("--samples", type=int, default=None, metavar="N", help="number of time samples")
    p.set_defaults(func=cmd_optimize)

    p = sub.add_parser("laws", help="list the registered steering laws", formatter_class=fmt)
    p.add_argument("--check", action="store_true", help="also try to construct each law")
    p.set_defaults(func=cmd_laws)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``qpsteer`` command line; returns the exit status (see :data:`EPILOG`)."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(argv) if argv is not None else None)
    except SystemExit as exc:  # --help, --version, usage errors
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_USAGE)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return func(args)
    except QpsteerError as exc:
        sys.stderr.write(f"qpsteer: error: {exc}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        sys.stderr.write("qpsteer: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
