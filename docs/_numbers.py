"""The numbers the documentation quotes, regenerated from runs: ``python docs/_numbers.py [--check]``.

A page quotes a result between two comments, the first naming the generator and its arguments::

    <!-- generated: reproduce x_axis=mp,sr xy_axis=null -->
    | maneuver | law | ... |
    <!-- end generated -->

Without ``--check`` every such block of README.md and docs/*.md is rewritten from its run
(``--only G,G``: the blocks of those generators); with
``--check`` nothing is written, and the exit status is 1 (with a diff on stdout) when a page no
longer says what the code prints. ``tests/test_docs_numbers.py`` runs the check, so a change to a
law that moves a quoted number fails the suite until the page is regenerated.

Generators (:data:`GENERATORS`):

``reproduce [method=sampled] MANEUVER=LAW,LAW,...``
    Rows of ``summary.md`` (:func:`qpsteer.report.summary_table`) for those runs, exactly as
    ``qpsteer reproduce`` writes them (the problem files' parameters, the continuous method unless
    ``method=`` says otherwise; ``ikp`` is the offline IKP).
``sensitivity TABLE [robust]``
    A table of ``examples/paper_sensitivity.py`` (``fig5_conventions``, ``fig6_integrators``,
    ``fig7_forms``); ``robust`` leaves out the rows set by the last bits of the arithmetic (they
    differ between machines, and the page says so in words).
``slew PROBLEM [LAW,LAW,...]``
    Rows of ``slew_summary.md`` (:func:`qpsteer.attitude.summary.attitude_table`) for the attitude
    problem under those laws (default: every law that applies), as ``qpsteer slew`` writes them.
``laws``
    The table of registered laws and the arrays each applies to, as ``qpsteer laws`` knows them.
``closed-open PROBLEM LAW,LAW,...``
    Each law on an attitude problem in closed loop and, open loop, on the same array and request
    (``qpsteer.simulate(..., method="sampled")`` at the control interval): status, min m, final h.
``offline MANEUVER``
    ``optimize_summary.md``'s comparison of the global IKP with the local laws
    (:func:`qpsteer.offline.optimize_maneuver`), without its compute-time column (a machine figure).
``codegen-agreement``
    The canon laws' CasADi step functions (gsr, o-dsr, sda, lg, sr+lg) against the Python laws:
    the largest relative difference on each state set of ``tests/codegen_agreement.py`` (machine
    figures: round-off), and whether each is within the tolerance the tests hold.
``pointwise MANEUVER``
    The branch jumps of the pointwise IKP along the maneuver's momentum path
    (:func:`qpsteer.offline.solve_pointwise_ikp`, ``tests/measures.py``'s run): when, the angle step,
    the rate it implies and m on either side.
``atlas ARRAY [ARRAY ...]``
    The singular-surface atlas's counts for ``--array`` specs (``pyramid``, ``cone:6,beta_deg=60``):
    sign sets, states and states per kind (the timings are the benchmark's).
``sweep SPEC``
    The "every metric" table of a sweep's ``summary.md`` (:func:`qpsteer.sweep.run_sweep`, no
    figures); values below 1e-6 (round-off) print as ``< 1e-6``.
``mpc MANEUVER ...``
    ``qp-mpc`` against ``qp-sr+null`` on the maneuvers (sampled at their dt): status, min m and peak
    rate to two decimals (OSQP solves the plan to 1e-5), time above the limit, torque error.
``valk PROBLEM``
    The published features of Valk et al.'s figure against qpsteer's run of ``PROBLEM``, per law
    (:func:`qpsteer.attitude.valk.feature_rows`).
``valk-inertia PROBLEM``
    The same run with the gimbal and wheel inertias on and off: what the inertias change.
``ikp-bench SAMPLES ... [repeat=R]``
    ``benchmarks/bench_ikp.py``'s tables: the IKP against the sample count, and the block Hessian
    against CasADi's. Its timing columns are headed "this machine" (:data:`MACHINE`): ``--check``
    compares every other column and masks those, which hold the last run's timings.
``codegen-bench``
    ``benchmarks/bench_codegen.py``'s tables: the generated C step of each law against its Python
    step, and the goals (timing columns headed "this machine"; builds every folder, about 12 s;
    ``--check`` generates them without building or timing any, ``codegen-bench 0``).
``codegen-qp-bench [REPEAT] [RANDOM]``
    ``benchmarks/bench_codegen_qp.py``'s tables: the generated C QP step (cold and warm-started
    active set) against the Python law and OSQP's own generated solver, on the x_axis and corner
    samples and random states: times ("this machine"), the largest difference and the iterations.
``attitude-bench``
    ``benchmarks/bench_attitude.py``'s tables: each law's closed loop on the shipped problems, and
    closed / open loop on the slew (timing columns headed "this machine").
``laws-bench STEPS REPEAT``
    ``benchmarks/bench_laws.py``'s tables: each closed-form law's step, and the simulator against
    the law's own cost (timing columns headed "this machine").
``qp-bench STEPS REPEAT``
    ``benchmarks/bench_qp.py``'s tables: the QP law per backend against the closed-form step, and
    the target ratios (their timing columns headed "this machine", as ``ikp-bench``'s).
Numbers inside sentences are *facts*, one value between two comments on one line::

    the null law's min m is <!-- fact: run x_axis null min_m .3g -->0.583<!-- /fact -->

Fact generators (:data:`FACTS`):

``run MANEUVER LAW QUANTITY[@A:B] FORMAT [method=sampled]``
    One quantity of the run ``qpsteer reproduce`` makes (``ikp``: its offline IKP;
    :data:`RUN_QUANTITIES`: a key of :meth:`qpsteer.Trajectory.summary`, or one of the
    trajectory's peaks), over the samples with
    A <= t <= B when ``@A:B`` is given, written with the Python format ``FORMAT`` (``.3g``,
    ``.2f``; ``s`` for a status, ``code`` for it as inline code). ``t_Q>V`` is the first sample
    time at which quantity Q exceeds V.
``slew PROBLEM LAW[,LAW...]|* FIELD FORMAT``
    A field of the ``slew_summary.md`` row of the law on the attitude problem, as ``qpsteer slew``
    flies it (:func:`qpsteer.attitude.summary.attitude_summary`); over several laws (``*``: every
    law that applies) the range ``low-high`` of its finite values, or with ``max:FIELD`` /
    ``min:FIELD`` their largest or smallest.
``measure NAME [ARG ...] FORMAT``
    A quantity the tests bound, measured by ``tests/measures.py`` (its ``MEASURES``: momentum
    drift, the PD's step response, the servo lag, open-loop ends, ...); one argument may list
    values (``null,sr+null``), the fact is then their range.
``sweep SPEC LAW[,LAW...] STAT FORMAT``
    A statistic of a sweep's cases (:func:`qpsteer.sweep.run`, no files) for a law: ``median:C``,
    ``min:C``, ``max:C`` of column C, ``share:C<V`` (per cent of the directions with C < V),
    either with ``|elev<E`` or ``|elev>E`` (directions within, or beyond, E deg of the x-y plane),
    or ``at:x:C`` / ``at:xy:C`` (the direction nearest to X or XY); over several laws, the range.

``batch-bench SIZES LOOP REPEAT``
    ``benchmarks/bench_batch.py``'s table: each law's ``rates_batch`` at the batch sizes against
    its per-call loop, with the box-active share of the QP laws (timing columns "this machine").
``simulate-batch-bench SIZES LOOP_RUNS [REPEAT]``
    ``benchmarks/bench_simulate_batch.py``'s tables: ``simulate_batch`` over N runs against a loop of
    ``simulate`` (timed on ``LOOP_RUNS`` of them), and whether every timed run equals its batched run;
    then ``simulate_batch`` against a hand-written numpy lockstep loop of the same outputs at the
    largest N (medians of ``REPEAT``, default 3), and whether the outputs are equal.
``sweep-bench DIRECTIONS BATCH_SIZES``
    ``benchmarks/bench_sweep.py``'s tables: a ``sr+null`` sweep in one process, on a 2-worker pool and
    on a 2-worker LocalCluster, then in one process per batch size (timing columns "this machine";
    every column but the first is one, so ``--check`` runs none: ``sweep-bench K SIZES no``).
``atlas-bench DIRECTIONS REPEAT``
    ``benchmarks/bench_atlas.py``'s tables: ``singular_surfaces`` per array, and ``write_atlas``
    (timing columns "this machine").
``reproduce-bench REPEAT``, ``import-bench REPEAT``, ``report-bench SPEC REPEAT``
    ``benchmarks/bench_reproduce.py``'s, ``bench_import.py``'s and ``bench_report.py``'s tables: the
    main job against its own computation, start-up against ``import numpy, scipy.linalg``, a sweep's
    report against its PNG figures (every number a timing: the check measures nothing and compares
    the rows, :data:`CHECK_ARGS`).
``load-bench STEPS BUSY``
    ``benchmarks/bench_load.py``'s table: ``qp-sr+null``'s fallbacks and step times on every flight
    backend with BUSY (comma-separated counts) CPU-bound processes beside it, with the flight
    budget and without one (every measured column "this machine": the check compares the rows).
``codegen-hand-bench REPEAT ROUNDS``
    ``benchmarks/bench_codegen.py``'s hand table: the generated ``sr+null`` against the hand-written C
    of the same formulas (their checksums must agree; timings only otherwise).
``sweep-outputs-bench SPEC REPEAT``
    ``benchmarks/bench_sweep.py``'s ``--paper-2000`` table: the whole sweep (table, summaries,
    figures, report) against its cases alone (timings only: the check compares the rows).
``mpc-bench MANEUVERS HORIZONS``
    ``benchmarks/bench_mpc.py``'s tables without the slew: each maneuver under the IKP, ``qp-mpc``
    and the local laws (results, and step times "this machine"), and ``qp-mpc`` against its horizon.
``notebook NAME TAG``
    The Markdown that the cell tagged ``TAG`` of ``examples/NAME.ipynb`` displays, the notebook
    executed at full size up to that cell in a kernel of this interpreter
    (``solver_comparison step-set``: the step set and where its rate box is active).
``worst-step-bench STATES REPEAT``
    ``benchmarks/bench_worst_step.py``'s table: every backend's QP step on fuzz states (timings,
    fallbacks and steps over budget, which depend on the load through the time limit, are "this
    machine").
``basilisk-bench [laws=L,L] [repeats=R] [seconds=S]``, ``basilisk-native-bench native=LAW ...``
    ``benchmarks/bench_basilisk.py``'s tables: a module's ``UpdateState`` against ``law.rates``, and
    CPU time per simulated second in Basilisk against qpsteer's plant; the second also builds LAW as
    a C++ module and times it in Basilisk's chain. They need the ``basilisk`` (the second
    ``basilisk-native``) extra, as the ``basilisk`` block does.
``basilisk PROBLEM LAW,LAW,...``
    The laws flown in Basilisk (:func:`qpsteer.basilisk.run_problem`, matched rotors;
    ``vscmgVelocitySteering`` is Basilisk's own module) against qpsteer's plant. Needs the
    ``basilisk`` extra: without it the block is left as it is (:data:`NEEDS`), and
    ``tests/test_basilisk.py`` checks it in Basilisk's environment.
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: A table column whose header says this holds the machine's timings: the check compares every
#: other column (the results, the same on any machine) and leaves these cells to the last run.
MACHINE = "this machine"

#: A fact: one value between two comments on one line.
_FACT = re.compile(r"(<!-- fact: (?P<args>[^\n]*?) -->)(?P<body>[^<\n]*)(<!-- /fact -->)")
_BLOCK = re.compile(r"(<!-- generated: (?P<args>[^>]*?) -->\n)(?P<body>.*?)(<!-- end generated -->)", re.S)


def reproduce(*args: str) -> list[str]:
    """``summary.md`` rows of the runs ``MANEUVER=LAW,LAW`` (in the order given)."""
    import qpsteer
    from qpsteer.campaign import IKP, execute, plan_runs
    from qpsteer.report import summary_table

    rows = []
    method = "continuous"
    for arg in args:
        maneuver, _, names = arg.partition("=")
        if maneuver == "method":
            method = names
            continue
        man = qpsteer.load_maneuver(maneuver)
        wanted = names.split(",")
        plan = plan_runs([man], [n for n in wanted if n != IKP], ikp=IKP in wanted, ikp_maneuvers=[maneuver])
        if plan.left_out or plan.skipped:
            raise SystemExit(f"reproduce {arg}: cannot run {plan.left_out or plan.skipped}")
        by_name = {p.law_name: p for p in plan.runs}
        rows += [execute(by_name[name], method).row() for name in wanted]
    return summary_table(rows)


def _script(path: Path) -> Any:
    """A script of the repository (an example, a benchmark) imported as a module, its main not run."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def sensitivity(table: str, *options: str) -> list[str]:
    """A table of ``examples/paper_sensitivity.py`` at full size."""
    module = _script(ROOT / "examples" / "paper_sensitivity.py")
    tables = {"fig5_conventions", "fig6_integrators", "fig7_forms"}
    if table not in tables:
        raise SystemExit(f"sensitivity: unknown table {table!r}; valid: {', '.join(sorted(tables))}")
    kwargs = {"robust": True} if "robust" in options else {}
    lines: list[str] = getattr(module, table)(**kwargs)
    return lines


def slew(problem_name: str, names: str = "") -> list[str]:
    """``slew_summary.md`` rows of an attitude problem under the laws ``names`` (comma-separated)."""
    from qpsteer.attitude.problem import load_attitude_problem
    from qpsteer.attitude.summary import attitude_table, error_row
    from qpsteer.cli.slew import plan_slew

    problem = load_attitude_problem(problem_name)
    plan = plan_slew(problem, names.split(",") if names else None)
    rows = []
    for name, _ in plan.laws:
        try:
            rows.append(_flown(problem_name, name))
        except _NotFlown as exc:
            rows.append(error_row(problem.name, name, problem.rate_limit, str(exc)))
    return attitude_table(rows)


def law_table() -> list[str]:
    """The registered laws: name, description, the arrays each is defined on."""
    from qpsteer import laws

    lines = ["| law | what it is | applies to |", "|---|---|---|"]
    for name in laws.available():
        lines.append(f"| `{name}` | {laws.DESCRIPTIONS.get(name, '')} | {laws.applies_to(name)} |")
    return lines


def _status(status: str, t_final: float) -> str:
    return status if status == "success" else f"{status} at t = {t_final:.3g} s"


def _vector(h: Any) -> str:
    return "[" + ", ".join("0" if abs(v) < 0.005 else f"{v:.2f}" for v in h) + "]"


def closed_open(problem_name: str, names: str) -> list[str]:
    """Closed loop against open loop on an attitude problem's array and request, per law."""
    import numpy as np

    import qpsteer
    from qpsteer.attitude.problem import load_attitude_problem, run_problem

    problem = load_attitude_problem(problem_name)
    scale = float(problem.array.h_ref) ** 3
    lines = [
        "| law | closed loop | min m | final h (N m s) | open loop | min m | final h (N m s) |",
        "|---|---|---:|---|---|---:|---|",
    ]
    for law in names.split(","):
        cl = run_problem(problem, law)
        ol = qpsteer.simulate(
            problem.array, problem.law(law), problem.maneuver.hdot(0.0), problem.t_end,
            dt=problem.control_dt, method="sampled",
        )  # fmt: skip
        cells = []
        for run in (cl, ol):
            cells += [
                _status(run.status, float(run.t[-1])),
                f"{float(np.min(run.m)) / scale:.3g}",
                _vector(run.h[-1]),
            ]
        lines.append(f"| {law} | " + " | ".join(cells) + " |")
    return lines


#: Below this a torque error is round-off or solver tolerance: its digits differ between machines.
_ROUND_OFF = 1e-6


def offline(maneuver_name: str) -> list[str]:
    """The IKP-against-local-laws table of ``optimize_summary.md``, without the compute time.

    Torque errors below :data:`_ROUND_OFF` print as ``< 1e-6`` (their digits are the machine's).
    """
    import tempfile

    import qpsteer
    from qpsteer.offline import optimize_maneuver
    from qpsteer.report import optimize_table

    with tempfile.TemporaryDirectory() as tmp:
        rows = optimize_maneuver(qpsteer.load_maneuver(maneuver_name), tmp, figure=False)
    return optimize_table(rows, compute_time=False, round_off=_ROUND_OFF)


def sweep(spec_name: str) -> list[str]:
    """The per-law table of a sweep's ``summary.md``, round-off written as ``< 1e-6``."""
    import tempfile

    from qpsteer.sweep import load_spec, table

    # the case table the sweep facts use (one run of the sweep per check), summarised as run_sweep does
    with tempfile.TemporaryDirectory() as tmp:
        table.write_summary(Path(tmp), load_spec(spec_name), _swept(spec_name))
        text = (Path(tmp) / "summary.md").read_text(encoding="utf-8")
    metrics = text.split("## Every metric", 1)[1].splitlines()
    rows = [line for line in metrics if line.startswith("|")]

    def cell(match: re.Match[str]) -> str:
        return "< 1e-6" if 0.0 < abs(float(match.group(0))) < _ROUND_OFF else match.group(0)

    return [re.sub(r"-?\d+(\.\d+)?e[-+]\d+", cell, row) for row in rows]


def mpc(*maneuvers: str) -> list[str]:
    """``qp-mpc`` beside ``qp-sr+null`` on each maneuver: the figures of issue 31's targets."""
    import numpy as np

    import qpsteer
    from qpsteer import laws

    lines = [
        "| maneuver | law | status | min m | peak rate (rad/s) | time > limit (s) | torque error (N m s) |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for name in maneuvers:
        man = qpsteer.load_maneuver(name)
        for law in ("qp-mpc", "qp-sr+null"):
            traj = qpsteer.simulate(man.array, laws.get(law, **man.params_for(law)), man, method="sampled")
            rates = np.max(np.abs(traj.theta_dot[:-1]), axis=1)
            above = float(np.sum(rates > man.rate_limit + 1e-9) * man.dt)
            error = float(np.sum(np.linalg.norm(traj.torque_error[:-1], axis=1)) * man.dt)
            shown = "< 1e-6" if error < _ROUND_OFF else f"{error:.2g}"
            lines.append(
                f"| {name} | {law} | {traj.status} | {np.min(traj.m):.2f} | {np.max(rates):.2f} "
                f"| {above:.2f} "
                f"| {shown} |"
            )
    return lines


def codegen_agreement() -> list[str]:
    """The canon laws' CasADi step functions against the Python laws (``tests/codegen_agreement.py``)."""
    rows: list[str] = _facts.tests_module("codegen_agreement").agreement_rows()
    return rows


def pointwise(maneuver: str) -> list[str]:
    """The pointwise IKP's branch jumps along a maneuver, one row each."""
    run = _facts._measures().pointwise_run(maneuver)
    lines = [
        "| t (s) = h_x (N m s) | angle step (rad) | implied rate (rad/s) | m before -> after |",
        "|---:|---:|---:|---|",
    ]
    for jump in run.jumps:
        lines.append(
            f"| {jump['t']:.2f} | {jump['step']:.2g} | {jump['rate']:.3g} "
            f"| {jump['m_before']:.3f} -> {jump['m_after']:.3f} |"
        )
    return lines


def atlas(*targets: str) -> list[str]:
    """The atlas's counts per kind over 20,000 directions, one row per ``--array`` value or file."""
    from qpsteer.maneuvers import load_array
    from qpsteer.model.atlas import KINDS, singular_surfaces

    lines = [
        "| array | sign sets | states | " + " | ".join(KINDS) + " |",
        "|---|---:|---:|" + "---:|" * len(KINDS),
    ]
    for target in targets:
        array, where = load_array(target)
        surfaces = singular_surfaces(array)
        counts = " | ".join(f"{v:,}" for v in surfaces.counts().values())
        lines.append(f"| `{where}` | {2**array.n} | {len(surfaces):,} | {counts} |")
    return lines


def valk(problem_name: str) -> list[str]:
    """The published features of ``problem_name`` against its runs (``qpsteer.attitude.valk.PUBLISHED``)."""
    from qpsteer.attitude.problem import load_attitude_problem, run_problem
    from qpsteer.attitude.valk import PUBLISHED, feature_rows

    problem = load_attitude_problem(problem_name)
    lines = [
        "| problem | law | feature | paper (± reading) | qpsteer | within the reading |",
        "|---|---|---|---:|---:|---|",
    ]
    for law in PUBLISHED[problem_name]:
        lines += feature_rows(problem_name, law, run_problem(problem, law), float(problem.array.h_ref))
    return lines


def valk_inertia(problem_name: str) -> list[str]:
    """Each published law on ``problem_name`` with the CMG inertias on and off, side by side."""
    import numpy as np

    from qpsteer.attitude.problem import load_attitude_problem, run_problem
    from qpsteer.attitude.valk import PUBLISHED, manipulability, moment_along

    problem = load_attitude_problem(problem_name)
    h0 = float(problem.array.h_ref)
    lines = [
        "| law | moment at t = 0, on / off (N m) | largest moment difference (N m, at t) "
        "| largest gimbal-angle difference (rad) | largest δ_man difference | momentum residual, on / off |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for law in PUBLISHED[problem_name]:
        on, off = run_problem(problem, law), run_problem(problem.without_cmg_inertia(), law)
        dm = np.linalg.norm(on.torque - off.torque, axis=1)
        i = int(np.argmax(dm))
        lines.append(
            f"| {law} | {moment_along(on)[0]:.3g} / {moment_along(off)[0]:.3g} "
            f"| {dm[i]:.3g} at {on.t[i]:.3g} s "
            f"| {np.max(np.abs(on.theta - off.theta)):.2g} "
            f"| {np.max(np.abs(manipulability(on, h0) - manipulability(off, h0))):.2g} "
            f"| {on.momentum_residual():.1e} / {off.momentum_residual():.1e} |"
        )
    return lines


def basilisk(problem_name: str, names: str) -> list[str]:
    """The ``basilisk`` block: each law in Basilisk, and how far its run is from qpsteer's plant's."""
    import numpy as np

    from qpsteer.attitude.problem import load_attitude_problem, run_problem
    from qpsteer.attitude.quaternion import error_angle
    from qpsteer.basilisk import VELOCITY_STEERING
    from qpsteer.basilisk import run_problem as run_in_basilisk

    problem = load_attitude_problem(problem_name)
    scale = float(problem.array.h_ref) ** 3
    lines = [
        "| law | status in Basilisk | peak command, rad/s | min m / h0^3 | final error, deg "
        "| largest attitude difference from qpsteer's plant, deg | largest gimbal-angle difference, rad "
        "| Basilisk's momentum drift |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for name in names.split(","):
        theirs = run_in_basilisk(problem, name)
        status = _status(theirs.status, float(theirs.t[-1]))
        row = (
            f"| `{name}` | {status} | {np.max(np.abs(theirs.theta_dot_cmd)):.3g} "
            f"| {np.min(theirs.m) / scale:.3g} | {np.degrees(theirs.error_angle[-1]):.3f} "
        )
        if name == VELOCITY_STEERING:
            row += "| - | - "
        else:
            ours = run_problem(problem, name)
            n = min(len(ours.t), len(theirs.t))
            angle = float(np.max(error_angle(theirs.q[:n], ours.q[:n])))
            row += f"| {np.degrees(angle):.3f} | {np.max(np.abs(theirs.theta[:n] - ours.theta[:n])):.3f} "
        drift = theirs.momentum_residual()
        lines.append(row + ("| < 1e-9 |" if drift < 1e-9 else f"| {drift:.1e} |"))
    return lines


#: Generators that need an optional extra, and the module that says it is installed: without it
#: their blocks are left as they are.
NEEDS = {"basilisk": "Basilisk", "basilisk-bench": "Basilisk", "basilisk-native-bench": "bsk_sdk"}


def ikp_bench(*args: str) -> list[str]:
    """``benchmarks/bench_ikp.py``'s two tables for the sample counts given (``repeat=R``: median of R)."""
    repeat = 1
    samples = []
    for arg in args:
        if arg.startswith("repeat="):
            repeat = int(arg.split("=", 1)[1])
        else:
            samples.append(int(arg))
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_ikp.py").tables(samples, repeat)
    return lines


def codegen_bench(repeat: str = "2000") -> list[str]:
    """``benchmarks/bench_codegen.py``'s tables: each generated C law's step against Python's, the goals.

    ``repeat``: C calls per state (0: nothing built or timed, the check's cheaper arguments).
    """
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_codegen.py").tables(repeat=int(repeat))
    return lines


def attitude_bench() -> list[str]:
    """``benchmarks/bench_attitude.py``'s tables: every law's closed loop, and closed / open loop."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_attitude.py").tables()
    return lines


def laws_bench(steps: str = "300", repeat: str = "5") -> list[str]:
    """``benchmarks/bench_laws.py``'s per-law and simulator tables (not its simulated-seconds table)."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_laws.py").tables(int(steps), int(repeat), False)
    return lines


def qp_bench(steps: str = "300", repeat: str = "5") -> list[str]:
    """``benchmarks/bench_qp.py``'s two tables: the per-step costs and the target ratios."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_qp.py").tables(int(steps), int(repeat))
    return lines


def batch_bench(sizes: str = "1000,10000,100000", loop: str = "1000", repeat: str = "3") -> list[str]:
    """``benchmarks/bench_batch.py``'s table: every law batched against its per-call loop."""
    bench = _script(ROOT / "benchmarks" / "bench_batch.py")
    lines: list[str] = bench.tables(tuple(int(n) for n in sizes.split(",")), int(loop), int(repeat))
    return lines


def simulate_batch_bench(
    sizes: str = "100,1000,10000", loop_runs: str = "200", repeat: str = "3"
) -> list[str]:
    """``benchmarks/bench_simulate_batch.py``'s tables: ``simulate_batch`` against loops of runs."""
    bench = _script(ROOT / "benchmarks" / "bench_simulate_batch.py")
    lines: list[str] = bench.tables(tuple(int(n) for n in sizes.split(",")), int(loop_runs), int(repeat))
    return lines


def sweep_bench(
    directions: str = "10000", batch_sizes: str = "500,2000,5000", measure: str = "yes"
) -> list[str]:
    """``benchmarks/bench_sweep.py``'s tables: sweep cases per second per execution and batch size.

    ``measure``: ``no`` runs nothing (every column but the first is a timing; the check's arguments).
    """
    bench = _script(ROOT / "benchmarks" / "bench_sweep.py")
    sizes = tuple(int(n) for n in batch_sizes.split(","))
    lines: list[str] = bench.tables(int(directions), workers=2, batch_sizes=sizes, measure=measure != "no")
    return lines


def sweep_outputs_bench(spec: str = "paper_2000", repeat: str = "3") -> list[str]:
    """``benchmarks/bench_sweep.py``'s ``--paper-2000`` table: a sweep with its files against its cases."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_sweep.py").outputs_table(spec, int(repeat))
    return lines


def codegen_hand_bench(repeat: str = "2000", rounds: str = "7") -> list[str]:
    """``benchmarks/bench_codegen.py``'s hand table: the generated ``sr+null`` against hand-written C."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_codegen.py").hand_table(int(repeat), int(rounds))
    return lines


def atlas_bench(directions: str = "20000", repeat: str = "5") -> list[str]:
    """``benchmarks/bench_atlas.py``'s tables: the atlas's time per array, and writing its files."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_atlas.py").tables(int(directions), int(repeat))
    return lines


def basilisk_bench(*options: str) -> list[str]:
    """``benchmarks/bench_basilisk.py``'s tables (``laws=``, ``repeats=``, ``seconds=``; ``native=LAW``)."""
    settings = dict(option.partition("=")[::2] for option in options)
    unknown = sorted(set(settings) - {"laws", "repeats", "seconds", "native"})
    if unknown:
        valid = "laws, repeats, seconds, native"
        raise SystemExit(f"basilisk-bench: unknown option(s) {', '.join(unknown)}; valid: {valid}")
    bench = _script(ROOT / "benchmarks" / "bench_basilisk.py")
    names = settings["laws"].split(",") if "laws" in settings else None
    repeats, seconds = int(settings.get("repeats", 3000)), float(settings.get("seconds", 4.0))
    lines: list[str] = bench.tables(names, repeats, seconds, settings.get("native"))
    return lines


def worst_step_bench(states: str = "2000", repeat: str = "3") -> list[str]:
    """``benchmarks/bench_worst_step.py``'s table: the QP law's worst step per backend on fuzz states."""
    bench = _script(ROOT / "benchmarks" / "bench_worst_step.py")
    lines: list[str] = bench.tables(int(states), repeat=int(repeat))
    return lines


def notebook(name: str, tag: str) -> list[str]:
    """The Markdown a notebook's cell tagged ``tag`` displays, the notebook executed at full size.

    The kernel is this interpreter's (a kernelspec written to a temporary ``JUPYTER_PATH`` entry, as
    ``tests/test_notebooks.py`` does), so the run is the environment's, not another ``python3``'s.
    """
    import os
    import tempfile

    import nbclient
    import nbformat
    from ipykernel.kernelspec import install

    path = ROOT / "examples" / f"{name}.ipynb"
    nb = nbformat.read(path, as_version=4)
    cells = [c for c in nb.cells if c.cell_type == "code" and tag in c.get("metadata", {}).get("tags", [])]
    if len(cells) != 1:
        raise SystemExit(f"notebook {name}: {len(cells)} cells tagged {tag!r} (one expected)")
    nb.cells = nb.cells[: nb.cells.index(cells[0]) + 1]  # the cells after it cannot change its output
    old = {key: os.environ.get(key) for key in ("JUPYTER_PATH", "QPSTEER_NOTEBOOK_SIZE")}
    with tempfile.TemporaryDirectory() as prefix:
        install(kernel_name="qpsteer-docs", display_name=f"qpsteer docs ({sys.executable})", prefix=prefix)
        os.environ["JUPYTER_PATH"] = os.pathsep.join(
            filter(None, [f"{prefix}/share/jupyter", old["JUPYTER_PATH"]])
        )
        os.environ["QPSTEER_NOTEBOOK_SIZE"] = "full"
        try:
            client = nbclient.NotebookClient(
                nb,
                kernel_name="qpsteer-docs",
                timeout=600,
                resources={"metadata": {"path": str(path.parent)}},
            )
            client.execute()
        finally:
            for key, value in old.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value
    text = "".join(out.get("data", {}).get("text/markdown", "") for out in cells[0].outputs if "data" in out)
    return text.strip("\n").splitlines()


def codegen_qp_bench(repeat: str = "5", random: str = "300") -> list[str]:
    """``benchmarks/bench_codegen_qp.py``'s tables: the generated C QP law, the Python law, OSQP's C."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_codegen_qp.py").tables(int(repeat), int(random))
    return lines


def reproduce_bench(repeat: str = "3") -> list[str]:
    """``benchmarks/bench_reproduce.py``'s table: ``qpsteer reproduce`` against its own computation."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_reproduce.py").tables(int(repeat))
    return lines


def load_bench(steps: str = "3000", busy: str = "0,1,2,4") -> list[str]:
    """``benchmarks/bench_load.py``'s table: a QP law's fallbacks and step times beside busy processes."""
    bench = _script(ROOT / "benchmarks" / "bench_load.py")
    lines: list[str] = bench.tables(int(steps), tuple(int(b) for b in busy.split(",")))
    return lines


def import_bench(repeat: str = "15") -> list[str]:
    """``benchmarks/bench_import.py``'s table: start-up against ``import numpy, scipy.linalg``."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_import.py").tables(int(repeat))
    return lines


def report_bench(spec: str = "paper_2000", repeat: str = "5") -> list[str]:
    """``benchmarks/bench_report.py``'s tables: a sweep's ``report.html`` written and drawn in Chromium."""
    lines: list[str] = _script(ROOT / "benchmarks" / "bench_report.py").tables(spec, int(repeat))
    return lines


def mpc_bench(maneuvers: str = "x_axis", horizons: str = "0.4,0.8,1.0,1.2,1.6,2.0") -> list[str]:
    """``benchmarks/bench_mpc.py``'s tables: qp-mpc beside the IKP and local laws, and its horizon."""
    bench = _script(ROOT / "benchmarks" / "bench_mpc.py")
    lines: list[str] = bench.tables(maneuvers.split(","), [float(h) for h in horizons.split(",")], False)
    return lines


_facts = _script(Path(__file__).resolve().parent / "_facts.py")
#: Fact generator name -> function of the fact's arguments (``docs/_facts.py``).
FACTS: dict[str, Callable[..., str]] = _facts.FACTS
run_fact, slew_fact, sweep_fact = _facts.run_fact, _facts.slew_fact, _facts.sweep_fact
_reproduced, _flown, _swept, _NotFlown = _facts._reproduced, _facts._flown, _facts._swept, _facts._NotFlown


def _masked_lines(lines: list[str]) -> list[str]:
    """Table rows with the cells of columns headed "this machine" replaced by ``*``."""
    out: list[str] = []
    columns: set[int] | None = None
    for line in lines:
        if not line.startswith("|"):
            columns = None
            out.append(line)
            continue
        cells = line.strip().strip("|").split("|")
        if columns is None:  # the header
            columns = {i for i, cell in enumerate(cells) if MACHINE in cell}
            out.append(line)
        elif set(line) <= set("|-: "):  # the separator
            out.append(line)
        else:
            out.append("|" + "|".join(" * " if i in columns else c for i, c in enumerate(cells)) + "|")
    return out


def masked(text: str) -> str:
    """The page with every generated block's machine figures (:data:`MACHINE` columns) masked."""

    def mask(match: re.Match[str]) -> str:
        return match.group(1) + "\n".join(_masked_lines(match.group("body").split("\n"))) + match.group(4)

    return _BLOCK.sub(mask, text)


def _available(name: str) -> bool:
    import importlib.util

    module = NEEDS.get(name)
    return module is None or importlib.util.find_spec(module) is not None


#: Generator name -> function of the block's arguments, returning the block's lines.
GENERATORS: dict[str, Callable[..., list[str]]] = {
    "reproduce": reproduce,
    "sensitivity": sensitivity,
    "slew": slew,
    "laws": law_table,
    "closed-open": closed_open,
    "offline": offline,
    "pointwise": pointwise,
    "codegen-agreement": codegen_agreement,
    "atlas": atlas,
    "sweep": sweep,
    "mpc": mpc,
    "valk": valk,
    "valk-inertia": valk_inertia,
    "basilisk": basilisk,
    "ikp-bench": ikp_bench,
    "qp-bench": qp_bench,
    "laws-bench": laws_bench,
    "attitude-bench": attitude_bench,
    "codegen-bench": codegen_bench,
    "codegen-qp-bench": codegen_qp_bench,
    "batch-bench": batch_bench,
    "simulate-batch-bench": simulate_batch_bench,
    "sweep-bench": sweep_bench,
    "sweep-outputs-bench": sweep_outputs_bench,
    "codegen-hand-bench": codegen_hand_bench,
    "atlas-bench": atlas_bench,
    "worst-step-bench": worst_step_bench,
    "notebook": notebook,
    "reproduce-bench": reproduce_bench,
    "import-bench": import_bench,
    "load-bench": load_bench,
    "report-bench": report_bench,
    "mpc-bench": mpc_bench,
    "basilisk-bench": basilisk_bench,
    "basilisk-native-bench": basilisk_bench,
}


def _fewer_repeats(position: int, value: str = "1") -> Callable[[list[str]], list[str]]:
    def cheaper(args: list[str]) -> list[str]:
        return [value if i == position else arg for i, arg in enumerate(args)]

    return cheaper


def _basilisk_repeats(args: list[str]) -> list[str]:
    return ["repeats=50" if arg.startswith("repeats=") else arg for arg in args]


#: Generator -> the arguments ``--check`` regenerates its block with: fewer timed repetitions (or
#: fewer timed states), which change only the columns the check masks ("this machine"), so the
#: check costs a fraction of the benchmark. Writing a page always uses the block's own arguments.
CHECK_ARGS: dict[str, Callable[[list[str]], list[str]]] = {
    "batch-bench": lambda args: [args[0], "50", "1"],
    "simulate-batch-bench": _fewer_repeats(2),
    "worst-step-bench": lambda args: ["100", "1"],
    "atlas-bench": _fewer_repeats(1),
    "reproduce-bench": _fewer_repeats(0, "0"),
    "sweep-outputs-bench": _fewer_repeats(1, "0"),
    "codegen-hand-bench": lambda args: ["50", "1"],
    "import-bench": _fewer_repeats(0, "0"),
    "load-bench": _fewer_repeats(0, "0"),
    "report-bench": _fewer_repeats(1, "0"),
    "qp-bench": _fewer_repeats(1),
    "codegen-bench": lambda args: ["0"],
    "sweep-bench": lambda args: [*args[:2], "no"],
    "basilisk-bench": _basilisk_repeats,
    "basilisk-native-bench": _basilisk_repeats,
}


def blocks(text: str) -> list[tuple[str, list[str], str]]:
    """The generated blocks of a page: ``(generator, arguments, body)`` each."""
    found = []
    for match in _BLOCK.finditer(text):
        name, *args = match.group("args").split()
        if name not in GENERATORS:
            raise SystemExit(f"unknown generator {name!r}; valid: {', '.join(GENERATORS)}")
        found.append((name, args, match.group("body")))
    return found


def facts(text: str) -> list[tuple[str, list[str], str]]:
    """The facts of a page: ``(generator, arguments, text)`` each."""
    found = []
    for match in _FACT.finditer(text):
        name, *args = match.group("args").split()
        if name not in FACTS:
            raise SystemExit(f"unknown fact generator {name!r}; valid: {', '.join(FACTS)}")
        found.append((name, args, match.group("body")))
    return found


#: What each block printed when it was checked, by generator and arguments: a block checked again
#: in the same process (the same code) is not run again.
_CHECKED: dict[tuple[str, ...], str] = {}


def regenerate(text: str, only: set[str] | None = None, checking: bool = False) -> str:
    """The page with every generated block rewritten from its run (``only``: these generators').

    ``checking``: with the cheaper arguments of :data:`CHECK_ARGS` (for a comparison of the
    unmasked columns only), each block run once per process (:data:`_CHECKED`).
    """

    def fill(match: re.Match[str]) -> str:
        name, *args = match.group("args").split()
        if (only is not None and name not in only) or not _available(name):
            return match.group(0)
        if checking and name in CHECK_ARGS:
            args = CHECK_ARGS[name](args)
        key = (name, *args)
        if checking and key in _CHECKED:
            body = _CHECKED[key]
        else:
            body = "\n".join(GENERATORS[name](*args)) + "\n"
        if checking:
            _CHECKED[key] = body
        return match.group(1) + body + match.group(4)

    def fill_fact(match: re.Match[str]) -> str:
        name, *args = match.group("args").split()
        if only is not None and name not in only:
            return match.group(0)
        return match.group(1) + FACTS[name](*args) + match.group(4)

    return _FACT.sub(fill_fact, _BLOCK.sub(fill, text))


def check(pages: list[Path] = PAGES, only: set[str] | None = None) -> list[str]:
    """The diff of every page whose generated blocks no longer match (empty: all match).

    ``only``: check the blocks of these generators only (the others are left as they are).
    """
    diffs: list[str] = []
    for page in pages:
        text = page.read_text(encoding="utf-8")
        if not _BLOCK.search(text) and not _FACT.search(text):
            continue
        old, new = masked(text), masked(regenerate(text, only, checking=True))
        if new != old:
            name = str(page.relative_to(ROOT)) if page.is_relative_to(ROOT) else page.name
            diffs += difflib.unified_diff(
                old.splitlines(), new.splitlines(), name, f"{name} (regenerated)", lineterm=""
            )
    return diffs


def main(argv: list[str] | None = None) -> int:
    """Rewrite (or ``--check``) the generated blocks of README.md and docs/*.md."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 with a diff on a mismatch"
    )
    parser.add_argument(
        "--only", default=None, metavar="LIST", help="comma-separated generators (default: every one)"
    )
    args = parser.parse_args(argv)
    only = None if args.only is None else {name.strip() for name in args.only.split(",") if name.strip()}
    unknown = sorted((only or set()) - set(GENERATORS) - set(FACTS))
    if unknown:
        valid = ", ".join([*GENERATORS, *FACTS])
        raise SystemExit(f"unknown generator(s) {', '.join(unknown)}; valid: {valid}")
    if args.check:
        diffs = check(only=only)
        print("\n".join(diffs) if diffs else "every generated block matches")
        return 1 if diffs else 0
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        new = regenerate(text, only)
        if new != text:
            page.write_text(new, encoding="utf-8")
            print(f"rewrote {page.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
