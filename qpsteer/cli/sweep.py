"""``qpsteer sweep SPEC.toml --out DIR``: the command-line form of :func:`qpsteer.sweep.run`.

:func:`register` adds the subcommand to ``qpsteer``'s subparsers (listed in
:data:`qpsteer.cli.PLUGINS`). A malformed spec, a directory holding another sweep, a bad option or
an unreachable scheduler print ``qpsteer: error: ...`` and exit with status 2 before any case runs.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from typing import Any

from qpsteer.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    add_array_option,
    add_figure_options,
    array_option,
    log,
    progress_stream,
    writable_dir,
)
from qpsteer.sweep.runner import run_sweep
from qpsteer.sweep.spec import load_spec

__all__ = ["EPILOG", "cmd_sweep", "register"]

EPILOG = """\
exit status:
  0  every case ran; statuses "success" and "singular" are results, not failures.
  1  some case ended with status "failed" (the law or the integration failed).
  2  bad input: a malformed spec (the message names the file and the key), --out holding another
     sweep's results, --out being written by another sweep right now, a bad option, an unreachable
     --scheduler. Checked before any case runs.
  130  interrupted (Ctrl-C): the finished batches are kept; the same command resumes.
  143  terminated (SIGTERM, a job scheduler's stop): as Ctrl-C; the pool's workers end too.

output: DIR/sweep.parquet (one row per case), DIR/summary.csv and DIR/summary.md (median and
worst per law), DIR/map_<law>.<fmt> per law group, DIR/compare.<fmt>, DIR/chunks/ (one Parquet
file per finished batch: a rerun into DIR computes only the missing cases, and with none missing
rewrites the table, summaries and figures), DIR/sweep.json, DIR/sweep.lock and DIR/qpsteer.lock
(held while a sweep writes DIR: a second sweep or any other command is refused), DIR/report.html
with plotly.min.js (the ranking, a reach map per law, a click on a direction shows its worst case;
--no-report leaves it out).
--case ID: DIR/case_<ID>.<fmt>, .csv and report.html of that one case.

on a cluster: start 'dask scheduler' on one machine and 'dask worker tcp://HOST:8786' on each
of the others (each with qpsteer installed), then: qpsteer sweep SPEC --scheduler tcp://HOST:8786
"""


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def _source(args: argparse.Namespace) -> str:
    """The spec's arguments as the report's re-run command gives them."""
    text = shlex.quote(args.spec)
    return text + (f" --array {shlex.quote(args.array)}" if args.array is not None else "")


def cmd_case(spec: Any, args: argparse.Namespace) -> int:
    """``qpsteer sweep SPEC --case ID``: re-run one case, write its figure, CSV and report."""
    import numpy as np

    from qpsteer.htmlreport import write_report
    from qpsteer.htmlreport.runs import runs_section
    from qpsteer.plots import plot_trajectory
    from qpsteer.plots._layout import save_figure
    from qpsteer.sim.simulator import simulate
    from qpsteer.sweep.engine import case_histories, case_numbers

    (entry,) = case_histories(spec, [args.case])
    row = entry["row"]
    out = writable_dir(args.out, "sweep")
    number = int(case_numbers(spec, [args.case])[0])
    k, s = len(spec.directions), len(spec.theta0)
    group = spec.groups[number // (k * s)]
    direction, theta0 = spec.directions[number % k], spec.theta0[(number // k) % s]
    # the one run as a full Trajectory (per step, law.rates), for the paper-style figure and the CSV;
    # the metrics printed are the batched run's, the sweep's own (its row in the table)
    traj = simulate(
        spec.array, group.make(spec.rate_limit), spec.torque * np.asarray(direction), spec.t_end, spec.dt,
        theta0, method="sampled",
    )  # fmt: skip
    traj.law, traj.maneuver = group.label, f"{spec.name} case {row['case_id']}"
    stem = "case_" + "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in str(row["case_id"]))
    if args.figures:
        fig = plot_trajectory(traj, rate_limit=spec.rate_limit)
        save_figure(fig, out / f"{stem}.{args.format}", args.dpi)
    traj.to_csv(out / f"{stem}.csv")
    if args.report:
        write_report(out, [runs_section([(traj, spec.rate_limit)])])
    keys = ("status", "reach_singular", "reach_rate", "min_m", "max_rate", "torque_error_integral")
    sys.stdout.write("".join(f"{k}: {row[k]}\n" for k in keys))
    log.info(f"case {row['case_id']} re-run as the sweep ran it; wrote {out / stem}.{args.format}, .csv")
    return EXIT_FAILED if row["status"] == "failed" else EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    """``qpsteer sweep``: load the spec, run the missing cases, write the table, summaries, figures."""
    spec = load_spec(args.spec)
    array = array_option(args)
    if array is not None:
        spec = spec.with_array(array)
    if args.case is not None:
        return cmd_case(spec, args)
    for group, why in spec.left_out:
        log.info(f"note: law {group.label!r} does not apply to the array; left out: {why}")
    out = writable_dir(args.out, "sweep")
    scheduler: Any = args.scheduler
    where = "locally" if scheduler is None else f"on Dask ({scheduler})"
    log.info(
        f"sweep {spec.name}: {spec.n_cases} cases ({len(spec.groups)} law groups x "
        f"{len(spec.theta0)} states x {len(spec.directions)} directions) {where}, writing to {out}"
    )
    result = run_sweep(
        spec, scheduler, out, workers=args.workers, batch_size=args.batch_size,
        progress=progress_stream(args) is not None,
        fmt=args.format, dpi=args.dpi, report=args.report, report_source=_source(args), figures=args.figures,
    )  # fmt: skip
    failed = sum(s == "failed" for s in result.table.column("status").to_pylist())
    if result.computed == 0:
        log.info(
            f"all {result.resumed} cases were already done (found in {out / 'chunks'}): "
            f"table, summaries and figures brought up to date in {result.elapsed:.1f} s, {failed} "
            f"failed; wrote {out / 'summary.md'}"
        )
        return EXIT_FAILED if failed else EXIT_OK
    rate = result.computed / result.compute_time if result.compute_time > 0 else 0.0
    log.info(
        f"{result.computed} cases computed ({result.resumed} found in {out / 'chunks'}) in "
        f"{result.compute_time:.1f} s ({rate:.0f} cases/s; {result.elapsed:.1f} s with the table and "
        f"figures), {failed} failed; wrote {out / 'summary.md'}"
    )
    return EXIT_FAILED if failed else EXIT_OK


def register(subparsers: Any) -> None:
    """Add ``qpsteer sweep`` to ``subparsers`` (the ``add_subparsers`` object of ``qpsteer``)."""
    p = subparsers.add_parser(
        "sweep",
        help="many torque directions x initial states x laws: Parquet table, summaries, maps",
        description="Run the sweep SPEC (a .toml file, format in README 'Sweeps', or a shipped name: "
        "paper_small, paper_2000, grid_random, hemisphere): every law group of the spec from every "
        "initial state along every torque direction, in batches of qpsteer.simulate_batch calls, "
        "locally over the cores or on a Dask cluster. Progress (cases per second, time left) on stderr.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", metavar="SPEC", help="sweep spec .toml file or shipped spec name")
    add_array_option(p, "the spec's array")
    add_figure_options(p, "results/sweep", figures=True)
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="'local' (start a dask.distributed.LocalCluster) or the address of a running Dask "
        "scheduler, e.g. tcp://10.0.0.1:8786 (default: a local process pool)",
    )
    p.add_argument(
        "--workers", type=_positive, default=None, metavar="N",
        help="processes of the local pool or the LocalCluster (default: one per core)",
    )  # fmt: skip
    p.add_argument(
        "--batch-size", type=_positive, default=None, metavar="B",
        help="cases per simulate_batch call (default: up to 2000, fewer so each worker gets batches)",
    )  # fmt: skip
    p.add_argument(
        "--case", default=None, metavar="ID",
        help="re-run the one case ID (<law group>/s<state>/d<direction>, as the table and the report "
        "name it) as the sweep ran it: its figure, CSV and report into --out, its metrics on stdout",
    )  # fmt: skip
    p.set_defaults(func=cmd_sweep)
