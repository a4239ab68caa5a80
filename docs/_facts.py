"""The facts of the documentation: numbers inside sentences, regenerated from runs.

A fact is one value between two comments on one line (``docs/_numbers.py`` finds, rewrites and
checks them; its docstring lists the generators and their arguments)::

    the null law's min m is <!-- fact: run x_axis null min_m .3g -->0.583<!-- /fact -->

:data:`FACTS` maps each generator to a function of the fact's arguments that returns its text.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any


@functools.cache
def _reproduced(maneuver: str, law: str, method: str) -> Any:
    """The trajectory of one run exactly as ``qpsteer reproduce`` makes it (cached per check)."""
    import qpsteer
    from qpsteer.campaign import execute, plan_runs

    if law == "ikp":  # the offline IKP, as reproduce runs it
        plan = plan_runs([qpsteer.load_maneuver(maneuver)], [], ikp=True, ikp_maneuvers=[maneuver])
    else:
        plan = plan_runs([qpsteer.load_maneuver(maneuver)], [law], ikp=False)
    if plan.left_out or plan.skipped or len(plan.runs) != 1:
        raise SystemExit(f"run {maneuver} {law}: cannot run it ({plan.left_out or plan.skipped})")
    result = execute(plan.runs[0], method)
    if result.trajectory is None:
        raise SystemExit(f"run {maneuver} {law}: {result.error}")
    return result.trajectory


def _angle_to_request(maneuver: str, traj: Any, final: bool = False) -> Any:
    """Per sample: the angle, deg, between the singular direction and the request (90 = orthogonal).

    ``final``: the angle to the last sample's request instead (the corner's second leg).
    """
    import numpy as np

    import qpsteer
    from qpsteer.model.singularity import singular_direction

    array = qpsteer.load_maneuver(maneuver).array
    out = []
    for theta, hdot in zip(traj.theta, traj.hdot, strict=True):
        hdot = traj.hdot[-1] if final else hdot
        u = singular_direction(array.jacobian(theta))
        c = abs(float(u @ hdot)) / (float(np.linalg.norm(u)) * float(np.linalg.norm(hdot)) or 1.0)
        out.append(np.degrees(np.arccos(min(1.0, c))))
    return np.asarray(out)


#: ``run`` fact quantities beyond :meth:`qpsteer.Trajectory.summary`'s keys: name -> (samples of
#: the trajectory, reduction). ``t_min_m`` is the time of the window's smallest m; ``box_until``
#: the end of the first stretch of samples whose largest rate is at the 2 rad/s limit (to 0.1 %).
RUN_QUANTITIES: dict[str, tuple[Callable[[Any], Any], str]] = {
    "min_m": (lambda traj: traj.m, "min"),
    "t_min_m": (lambda traj: traj.m, "argmin"),
    "max_rate": (lambda traj: traj.max_rate, "max"),
    "max_null_rate": (lambda traj: abs(traj.theta_dot_null).max(axis=1), "max"),
    "max_torque_error": (lambda traj: (traj.torque_error**2).sum(axis=1) ** 0.5, "max"),
    "max_off_axis_error": (lambda traj: abs(traj.torque_error[:, 1:]).max(axis=1), "max"),
    "angle_at_min_m": (lambda traj: traj.m, "angle"),
    "angle_to_final_request_at_min_m": (lambda traj: traj.m, "angle_final"),
    "m": (lambda traj: traj.m, "last"),
    "rate": (lambda traj: traj.max_rate, "last"),
    "h_x": (lambda traj: traj.h[:, 0], "last"),
    "box_until": (lambda traj: traj.max_rate, "box_until"),
}


def _formatted(value: Any, fmt: str) -> str:
    """A fact's text: ``format(value, fmt)``, or with ``fmt`` = ``code`` the value as inline code."""
    return f"`{value}`" if fmt == "code" else format(value, fmt)


def run_fact(maneuver: str, law: str, quantity: str, fmt: str, *options: str) -> str:
    """One quantity of a ``reproduce`` run, formatted (the ``run`` fact)."""
    import numpy as np

    method = "continuous"
    for option in options:
        key, _, value = option.partition("=")
        if key != "method":
            raise SystemExit(f"run: unknown option {option!r}; valid: method=continuous|sampled")
        method = value
    traj = _reproduced(maneuver, law, method)
    name, _, window = quantity.partition("@")
    if name.startswith("t_") and ">" in name:  # the first time a quantity passes a value
        field, _, level = name[2:].partition(">")
        if field not in RUN_QUANTITIES:
            raise SystemExit(
                f"run: unknown quantity {field!r} in {name!r}; valid: {', '.join(RUN_QUANTITIES)}"
            )
        passed = np.flatnonzero(np.asarray(RUN_QUANTITIES[field][0](traj)) > float(level))
        return _formatted(float(traj.t[passed[0]]) if passed.size else float("nan"), fmt)
    if not window:
        summary = traj.summary(rate_limit=2.0)
        if name in summary and name not in RUN_QUANTITIES:
            return _formatted(summary[name], fmt)
    if name not in RUN_QUANTITIES:
        valid = sorted({*RUN_QUANTITIES, *traj.summary(rate_limit=2.0)})
        raise SystemExit(f"run: unknown quantity {name!r}; valid: {', '.join(valid)}")
    samples, reduction = RUN_QUANTITIES[name]
    a, b = (float(v) for v in window.split(":")) if window else (-np.inf, np.inf)
    inside = (traj.t >= a - 1e-9) & (traj.t <= b + 1e-9)
    values = np.asarray(samples(traj))[inside]
    if reduction == "argmin":
        value = float(traj.t[inside][int(np.argmin(values))])
    elif reduction in ("angle", "angle_final"):
        angles = _angle_to_request(maneuver, traj, final=reduction == "angle_final")
        value = float(angles[inside][int(np.argmin(values))])
    elif reduction == "last":
        value = float(values[-1])
    elif reduction == "box_until":  # the end of the first stretch at the 2 rad/s limit, to 0.1 %
        at_box = values >= 2.0 * (1.0 - 1e-3)
        first = int(np.argmax(at_box))
        value = (
            float(traj.t[inside][first + int(np.argmin(at_box[first:]))])
            if not at_box[first:].all()
            else float(traj.t[inside][-1])
        )
    else:
        value = float(getattr(np, reduction)(values))
    return _formatted(value, fmt)


class _NotFlown(Exception):
    """A law that did not fly an attitude problem (its error row's message)."""


@functools.cache
def _flown(problem_name: str, law_name: str) -> dict[str, Any]:
    """The ``slew_summary.md`` row of one law on an attitude problem, as ``qpsteer slew`` flies it."""
    from qpsteer.attitude.problem import load_attitude_problem
    from qpsteer.attitude.summary import attitude_summary
    from qpsteer.cli.slew import fly, plan_slew

    problem = load_attitude_problem(problem_name)
    plan = plan_slew(problem, [law_name])
    ((name, law),) = plan.laws
    traj, error = fly(problem, name, law)
    if traj is None:
        raise _NotFlown(error)
    return attitude_summary(traj, problem.rate_limit, problem=problem.name, h_ref=problem.array.h_ref)


def slew_fact(problem_name: str, names: str, field: str, fmt: str) -> str:
    """One field of an attitude problem's summary row (the ``slew`` fact); over several laws, its range."""
    import math

    from qpsteer.attitude.problem import load_attitude_problem
    from qpsteer.cli.slew import plan_slew

    if names == "*":
        wanted = [name for name, _ in plan_slew(load_attitude_problem(problem_name), None).laws]
    else:
        wanted = names.split(",")
    try:
        rows = [_flown(problem_name, name) for name in wanted]
    except _NotFlown as exc:
        raise SystemExit(f"slew {problem_name} {names}: {exc}") from exc
    reduce, _, field = field.rpartition(":")
    if reduce not in ("", "max", "min"):
        raise SystemExit(f"slew: unknown reduction {reduce!r} in {reduce}:{field}; valid: max:, min:")
    if field not in rows[0]:
        raise SystemExit(f"slew: unknown field {field!r}; valid: {', '.join(rows[0])}")
    values = [row[field] for row in rows]
    if len(values) == 1 and not reduce:
        return _formatted(values[0], fmt)
    finite = [v for v in values if isinstance(v, float) and math.isfinite(v)]
    if not finite:
        raise SystemExit(f"slew {problem_name} {names} {field}: no finite value to give a range of")
    if reduce:
        return _formatted(max(finite) if reduce == "max" else min(finite), fmt)
    low, high = format(min(finite), fmt), format(max(finite), fmt)
    return low if low == high else f"{low}-{high}"


@functools.cache
def _swept(spec_name: str) -> Any:
    """The case table of a sweep (:func:`qpsteer.sweep.run`, no files), cached per check."""
    import qpsteer.sweep

    return qpsteer.sweep.run(qpsteer.sweep.load_spec(spec_name), progress=False)


#: Where ``at:DIR:COLUMN`` looks: the sweep direction nearest to each of these unit vectors.
SWEEP_DIRECTIONS = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "xy": (0.5**0.5, 0.5**0.5, 0.0)}


def _sweep_value(table: Any, group: str, stat: str) -> float:
    import numpy as np

    rows = table.filter(table.column("group").to_numpy(zero_copy_only=False) == group)
    if rows.num_rows == 0:
        valid = sorted(set(table.column("group").to_pylist()))
        raise SystemExit(f"sweep: no cases of law {group!r}; valid: {', '.join(valid)}")
    u = np.column_stack([rows.column(f"dir_{c}").to_numpy() for c in "xyz"])
    kind, _, rest = stat.partition(":")
    if kind == "at":
        where, _, column = rest.partition(":")
        if where not in SWEEP_DIRECTIONS:
            raise SystemExit(f"sweep: unknown direction {where!r}; valid: {', '.join(SWEEP_DIRECTIONS)}")
        i = int(np.argmax(u @ np.asarray(SWEEP_DIRECTIONS[where])))
        return float(rows.column(column).to_numpy()[i])
    column, _, band = rest.partition("|")
    keep = np.ones(rows.num_rows, dtype=bool)
    if band:  # |elev<E or |elev>E: directions within (beyond) E deg of the x-y plane
        elevation = np.degrees(np.arcsin(np.clip(np.abs(u[:, 2]), 0.0, 1.0)))
        level = float(band[5:])
        keep = elevation < level if band.startswith("elev<") else elevation > level
    if kind == "share":  # per cent of the directions with COLUMN < V
        name, _, level = column.partition("<")
        values = rows.column(name).to_numpy()[keep]
        return 100.0 * float(np.mean(values < float(level)))
    reductions = {"median": np.median, "min": np.min, "max": np.max}
    if kind not in reductions:
        valid = "median:, min:, max:, share:C<V, at:DIR:, ranking:FIELD"
        raise SystemExit(f"sweep: unknown statistic {stat!r}; valid: {valid}")
    return float(reductions[kind](rows.column(column).to_numpy()[keep]))


def _ranking_value(spec_name: str, group: str, key: str) -> float:
    """A field of a law's row of the sweep's ranking (:func:`qpsteer.sweep.table.ranking_rows`)."""
    import qpsteer.sweep
    from qpsteer.sweep.table import ranking_rows

    rows = {row["group"]: row for row in ranking_rows(qpsteer.sweep.load_spec(spec_name), _swept(spec_name))}
    if group not in rows:
        raise SystemExit(f"sweep: no cases of law {group!r}; valid: {', '.join(rows)}")
    if key not in rows[group] or key == "group":
        valid = ", ".join(k for k in rows[group] if k != "group")
        raise SystemExit(f"sweep: unknown ranking field {key!r}; valid: {valid}")
    return float(rows[group][key])


def sweep_fact(spec_name: str, groups: str, stat: str, fmt: str) -> str:
    """A statistic of a sweep's cases for a law (the ``sweep`` fact); over several laws, its range."""
    table = _swept(spec_name)
    kind, _, key = stat.partition(":")
    if kind == "ranking":
        values = [_ranking_value(spec_name, group, key) for group in groups.split(",")]
    else:
        values = [_sweep_value(table, group, stat) for group in groups.split(",")]
    low, high = format(min(values), fmt), format(max(values), fmt)
    return low if low == high else f"{low}-{high}"


@functools.cache
def tests_module(name: str) -> Any:
    """``tests/NAME.py`` (``measures``, ``codegen_agreement``): what the tests bound, for the pages.

    Loaded once per process. Under pytest it is the module the tests import (``import measures``),
    so a run a test has made (their runs are cached per process) is the run a fact quotes, not
    made again.
    """
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tests" / f"{name}.py"
    for loaded in (sys.modules.get(name), sys.modules.get(f"qpsteer_docs_{name}")):
        where = getattr(loaded, "__file__", None)
        if where is not None and Path(where).resolve() == path:
            return loaded
    spec = importlib.util.spec_from_file_location(f"qpsteer_docs_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses and functools.cache look the module up
    spec.loader.exec_module(module)
    return module


def _measures() -> Any:
    """``tests/measures.py``: the quantities the tests bound and the pages quote."""
    return tests_module("measures")


def measure_fact(name: str, *args: str) -> str:
    """One quantity of ``tests/measures.py`` (the ``measure`` fact): ``NAME [ARG ...] FMT``.

    One argument may list values (``null,sr+null``): the fact is then their range, ``low-high``.
    """
    import difflib

    if not args:
        raise SystemExit(f"measure {name}: no format (the last argument)")
    measures = _measures().MEASURES
    if name not in measures:
        near = difflib.get_close_matches(name, measures, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise SystemExit(f"measure: unknown quantity {name!r}{hint}; valid: {', '.join(measures)}")
    *values, fmt = args
    lists = [i for i, v in enumerate(values) if "," in v]
    if len(lists) > 1:
        raise SystemExit(f"measure {name}: at most one argument may list values, got {values}")
    if not lists:
        return _formatted(measures[name](*values), fmt)
    i = lists[0]  # a range over the listed values, as ``slew`` gives over several laws
    key, equals, listed = values[i].rpartition("=")  # KEY=A,B lists KEY=A and KEY=B
    items = [f"{key}{equals}{item}" for item in listed.split(",")]
    found = [measures[name](*values[:i], item, *values[i + 1 :]) for item in items]
    low, high = _formatted(min(found), fmt), _formatted(max(found), fmt)
    return low if low == high else f"{low}-{high}"


#: Fact generator name -> function of the fact's arguments, returning its text.
FACTS: dict[str, Callable[..., str]] = {
    "run": run_fact, "slew": slew_fact, "sweep": sweep_fact, "measure": measure_fact,
}  # fmt: skip
