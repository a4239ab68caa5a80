"""The predictive law ``qp-mpc`` side by side with the IKP and the local laws, and its frontier.

Three tables, Markdown, in one run (so the ratios compare like with like):

1. the paper's X, XY and corner maneuvers: the offline global IKP (the yardstick), ``qp-mpc`` and
   the local laws ``qp-sr+null``, ``sr+null`` and ``sr`` (every law sampled at the maneuver's dt,
   as a flight loop runs them): status, min m, peak rate, time above the limit, the integrated
   torque error, and the per-step time (median and p99 over the run's steps, ms; the IKP: its one
   solve);
2. the 60 deg slew in the attitude loop (``slew_60deg``, the eigenaxis reference as the preview);
3. the frontier on X: horizon length (0.1 s intervals but the first) against min m, torque error
   and step time.

    .venv/bin/python benchmarks/bench_mpc.py
    .venv/bin/python benchmarks/bench_mpc.py --maneuvers x_axis --horizons 0.6,1.2 --no-slew
    .venv/bin/python benchmarks/bench_mpc.py --figure docs/img/mpc_x_axis.png

Timings are of this machine; ``qp-mpc``'s median / ``qp-sr+null``'s median is the ratio to read.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import qpsteer
from qpsteer import laws
from qpsteer.attitude.problem import load_attitude_problem, run_problem
from qpsteer.attitude.summary import attitude_summary
from qpsteer.offline import ikp_for_maneuver

LOCAL = ("qp-mpc", "qp-sr+null", "sr+null", "sr")


def _timed_run(man: qpsteer.Maneuver, name: str, **params: float) -> tuple[qpsteer.Trajectory, np.ndarray]:
    law = laws.get(name, **{**man.params_for(name), **params})
    times: list[float] = []
    step = law._step_at

    def timed(array, theta, hdot, t):  # type: ignore[no-untyped-def]
        start = time.perf_counter()
        out = step(array, theta, hdot, t)
        times.append(time.perf_counter() - start)
        return out

    law._step_at = timed  # type: ignore[method-assign]
    traj = qpsteer.simulate(man.array, law, man, method="sampled")
    return traj, 1e3 * np.array(times)


#: Timing columns are headed "this machine" (docs/_numbers.py masks them in its check).
TM = "(this machine)"
#: Torque errors below this (N m s) are round-off and print as "< 1e-6" (their digits vary by machine).
ROUND_OFF = 1e-6


def _error(value: float) -> str:
    return "< 1e-6" if value < ROUND_OFF else f"{value:.2g}"


def _row(label: str, status: str, m: np.ndarray, rates: np.ndarray, limit: float, dt: float, error: float,
         times: np.ndarray) -> str:  # fmt: skip
    above = float(np.sum(np.max(np.abs(rates), axis=1) > limit + 1e-9) * dt)
    timing = (
        f"{np.median(times):.3f} | {np.percentile(times, 99):.3f}"
        if times.size > 1
        else f"{times[0]:.0f} (one solve) | -"
    )
    peak = float(np.max(np.abs(rates)))
    return f"| {label} | {status} | {np.min(m):.3f} | {peak:.3f} | {above:.2f} | {_error(error)} | {timing} |"


def maneuvers(names: list[str]) -> list[str]:
    """Each maneuver under the IKP and the local laws: results, and the step times ("this machine")."""
    lines = [
        "| maneuver / method | status | min m | peak rate (rad/s) | time > limit (s) | torque error (N m s) "
        f"| step median (ms) {TM} | step p99 (ms) {TM} |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name in names:
        man = qpsteer.load_maneuver(name)
        start = time.perf_counter()
        ikp = ikp_for_maneuver(man)
        spent = 1e3 * (time.perf_counter() - start)
        error = float(np.sum(np.linalg.norm(np.diff(ikp.h, axis=0) - np.diff(ikp.h_ref, axis=0), axis=1)))
        lines.append(
            _row(
                f"{name} / ikp",
                ikp.status,
                ikp.m,
                ikp.theta_dot,
                man.rate_limit,
                man.dt,
                error,
                np.array([spent]),
            )
        )
        for law in LOCAL:
            traj, times = _timed_run(man, law)
            error = float(np.sum(np.linalg.norm(traj.torque_error[:-1], axis=1)) * man.dt)
            lines.append(
                _row(
                    f"{name} / {law}",
                    traj.status,
                    traj.m,
                    traj.theta_dot[:-1],
                    man.rate_limit,
                    man.dt,
                    error,
                    times,
                )
            )
    return lines


def slew() -> list[str]:
    """The laws on slew_60deg in the attitude loop (wall time "this machine")."""
    problem = load_attitude_problem("slew_60deg")
    lines = [
        "| slew_60deg / law | status | settling (s) | peak error (deg) | peak rate (rad/s) | min m / h0^3 "
        f"| law torque error (N m s) | wall s {TM} |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for law in LOCAL:
        start = time.perf_counter()
        traj = run_problem(problem, law)
        wall = time.perf_counter() - start
        row = attitude_summary(traj, problem.rate_limit, problem=problem.name, h_ref=problem.array.h_ref)
        settle = "-" if row["settling_time"] is None else f"{row['settling_time']:.1f}"
        lines.append(
            f"| {law} | {traj.status} | {settle} | {row['peak_error_deg']:.3g} "
            f"| {np.max(np.abs(traj.theta_dot)):.3g} | {np.min(traj.m) / problem.array.h_ref**3:.3g} "
            f"| {row['law_torque_error_integral']:.3g} | {wall:.2f} |"
        )
    return lines


def frontier(horizons: list[float]) -> list[str]:
    """qp-mpc on x_axis against its horizon (0.1 s intervals after the first)."""
    man = qpsteer.load_maneuver("x_axis")
    lines = [
        "| horizon (s) | intervals | min m | peak rate (rad/s) | torque error (N m s) "
        f"| step median (ms) {TM} | step p99 (ms) {TM} |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for horizon in horizons:
        steps = max(2, round(horizon / 0.1))
        traj, times = _timed_run(man, "qp-mpc", horizon=horizon, steps=steps)
        error = float(np.sum(np.linalg.norm(traj.torque_error[:-1], axis=1)) * man.dt)
        peak = float(np.max(np.abs(traj.theta_dot)))
        lines.append(
            f"| {horizon:g} | {steps} | {np.min(traj.m):.3f} | {peak:.3f} | {_error(error)} "
            f"| {np.median(times):.3f} | {np.percentile(times, 99):.3f} |"
        )
    return lines


def tables(names: list[str], horizons: list[float], with_slew: bool = True) -> list[str]:
    """The benchmark's tables as markdown lines."""
    lines = maneuvers(names)
    if with_slew:
        lines += ["", *slew()]
    return [*lines, "", *frontier(horizons)]


def figure(path: str) -> None:
    """The IKP, qp-mpc, qp-sr+null and sr+null on x_axis, overlaid (``docs/img/mpc_x_axis.png``)."""
    from qpsteer.plots import plot_offline_comparison

    man = qpsteer.load_maneuver("x_axis")
    runs = [ikp_for_maneuver(man).to_trajectory(man.array)]
    runs += [_timed_run(man, name)[0] for name in ("qp-mpc", "qp-sr+null", "sr+null")]
    title = "x_axis (local laws sampled at 10 ms; qp-mpc previews the maneuver)"
    plot_offline_comparison(runs, title, man.rate_limit).savefig(path, dpi=90)
    print(f"\nwrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--maneuvers", default="x_axis,xy_axis,corner", help="comma-separated maneuvers")
    parser.add_argument("--horizons", default="0.4,0.8,1.0,1.2,1.6,2.0", help="comma-separated horizons, s")
    parser.add_argument("--no-slew", action="store_true", help="leave out the attitude-loop slew")
    parser.add_argument("--figure", default=None, metavar="PATH", help="also draw the X overlay here")
    args = parser.parse_args()
    horizons = [float(h) for h in args.horizons.split(",")]
    print("\n".join(tables(args.maneuvers.split(","), horizons, not args.no_slew)))
    if args.figure:
        figure(args.figure)


if __name__ == "__main__":
    main()
