"""Batched simulation against a loop of sampled single runs: runs per second and law steps per second.

Usage: ``python benchmarks/bench_simulate_batch.py [--quick] [--sizes 100,1000,10000] [--loop-runs 200]``.

For each law (``sr+null`` and the QP law ``qp-sr``) and each N, N constant unit torque requests on
a Fibonacci sphere, 3 s at dt = 0.01 s (301 samples) from theta = 0 on the unit pyramid:

- ``qpsteer.simulate_batch`` over all N runs (one ``law.rates_batch`` call per dt for the live runs);
- a Python loop of ``qpsteer.simulate(..., method="sampled")``, timed on the first
  ``min(N, --loop-runs)`` runs (its cost is linear in the runs, so its rates are per run);

and prints a markdown table: wall time, runs per second, law steps (evaluations) per second, the
speed-up, and whether every timed run of the loop equals its batched run (status and final angles
to 1e-12 rad). ``--quick`` runs N = 100 and 1,000 with a 50-run loop (about a minute).

A second table measures ``simulate_batch`` against :func:`hand_lockstep` on the same N runs: the
loop a user would write with numpy around the same ``law.rates_batch`` call, computing the same
per-run outputs (status, final angles, min m and when, max rate, the two reach fractions, time over
the rate limit, the integrated torque error). It is a measurement reference, not a second source of
the simulator: the table says whether its outputs equal ``simulate_batch``'s (1e-12), and the two
are timed in turn, ``--repeat`` times each (the median). The target (issue 29, item 5) is
``simulate_batch`` at most 1.0x the hand loop. The last two columns time the floor: the same
``rates_batch`` calls and the step of the angles with nothing else kept (:func:`law_calls_alone`).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import qpsteer
from qpsteer.model.atlas import envelope, fibonacci_sphere

LAWS = ("sr+null", "qp-sr")
T_END, DT = 3.0, 0.01
#: simulate_batch / hand_lockstep at most this (issue 29, item 5).
HAND_TARGET = 1.0


def bench(law: str, n_runs: int, loop_runs: int) -> dict[str, float | bool | str]:
    """One row: the batch over ``n_runs`` runs and the loop over the first ``loop_runs`` of them."""
    array = qpsteer.pyramid()
    hdots = fibonacci_sphere(n_runs)
    wall = time.perf_counter()
    batch = qpsteer.simulate_batch(array, law, hdots, T_END, DT)
    batch_wall = time.perf_counter() - wall
    count = min(n_runs, loop_runs)
    same = True
    steps = 0
    wall = time.perf_counter()
    trajs = [qpsteer.simulate(array, law, hdots[i], T_END, DT, method="sampled") for i in range(count)]
    loop_wall = time.perf_counter() - wall
    for i, traj in enumerate(trajs):
        steps += len(traj.t)
        same &= traj.status == batch.status[i]
        same &= bool(np.max(np.abs(traj.theta[-1] - batch.final_theta[i])) <= 1e-12)
    batch_steps = int(batch.n_samples.sum())
    return {
        "law": law,
        "N": n_runs,
        "batch_s": batch_wall,
        "batch_runs_per_s": n_runs / batch_wall,
        "batch_steps_per_s": batch_steps / batch_wall,
        "loop_runs": count,
        "loop_runs_per_s": count / loop_wall,
        "loop_steps_per_s": steps / loop_wall,
        "speedup": (n_runs / batch_wall) / (count / loop_wall),
        "vectorized": batch.vectorized,
        "equal": same,
    }


def hand_lockstep(
    array: qpsteer.CMGArray,
    law: qpsteer.laws.SteeringLaw,
    hdots: np.ndarray,
    t_end: float = T_END,
    dt: float = DT,
    rate_limit: float = 2.0,
    m_threshold: float = 0.05,
    max_rate: float = 100.0,
) -> dict[str, np.ndarray]:
    """N constant requests ``hdots`` (N, 3) from theta = 0, stepped in lockstep by plain numpy.

    ``t_end`` a multiple of ``dt``. The outputs are ``simulate_batch``'s for a law that is not
    ``exact`` (its stop rule: rates above ``max_rate`` end a run ``"singular"``).
    """
    n_runs, steps = len(hdots), round(t_end / dt) + 1
    theta = np.zeros((n_runs, array.n))
    final_theta = theta.copy()
    live = np.ones(n_runs, dtype=bool)
    status = np.full(n_runs, "success", dtype=object)
    u = hdots / np.linalg.norm(hdots, axis=1)[:, None]
    env = envelope(array, u).magnitudes
    m_cut = m_threshold * array.h_ref**3
    min_m, t_min_m, top = np.full(n_runs, np.inf), np.zeros(n_runs), np.zeros(n_runs)
    over, error_integral = np.zeros(n_runs), np.zeros(n_runs)
    prev_err, prev_peak = np.zeros(n_runs), np.zeros(n_runs)
    reach_s, reach_r = np.full(n_runs, -np.inf), np.full(n_runs, -np.inf)
    hit_s, hit_r = np.zeros(n_runs, dtype=bool), np.zeros(n_runs, dtype=bool)
    for k in range(steps):
        t = k * dt
        idx = np.flatnonzero(live)
        if idx.size == 0:
            break
        th = theta[idx]
        batch = law.rates_batch(array, th, hdots[idx], t)
        rates, m = batch.theta_dot, batch.m
        peak = np.abs(rates).max(axis=1)
        err = np.linalg.norm(batch.torque_error, axis=1)
        if k > 0:
            error_integral[idx] += 0.5 * (err + prev_err[idx]) * dt
            over[idx] += np.where(prev_peak[idx] > rate_limit, dt, 0.0)
        lower = m < min_m[idx]
        min_m[idx] = np.where(lower, m, min_m[idx])
        t_min_m[idx] = np.where(lower, t, t_min_m[idx])
        top[idx] = np.maximum(top[idx], peak)
        reach = np.einsum("ij,ij->i", array.momentum(th), u[idx]) / env[idx]
        stop = peak > max_rate
        counts = ~hit_s[idx] & (~((m < m_cut) | stop) | (k == 0))
        reach_s[idx] = np.where(counts, np.maximum(reach_s[idx], reach), reach_s[idx])
        hit_s[idx] |= (m < m_cut) | stop
        reach_r[idx] = np.where(hit_r[idx], reach_r[idx], np.maximum(reach_r[idx], reach))
        hit_r[idx] |= peak > rate_limit
        final_theta[idx] = th
        status[idx[stop]] = "singular"
        live[idx[stop]] = False
        prev_err[idx], prev_peak[idx] = err, peak
        go = ~stop
        theta[idx[go]] = th[go] + dt * rates[go]
    return {
        "status": status, "final_theta": final_theta, "min_m": min_m, "t_min_m": t_min_m,
        "max_rate": top, "reach_singular": np.where(np.isfinite(reach_s), reach_s, 0.0),
        "reach_rate": np.where(np.isfinite(reach_r), reach_r, 0.0), "time_over_limit": over,
        "torque_error_integral": error_integral,
    }  # fmt: skip


def law_calls_alone(array: qpsteer.CMGArray, law: qpsteer.laws.SteeringLaw, hdots: np.ndarray) -> np.ndarray:
    """The floor: the same ``law.rates_batch`` calls and the step of the angles, nothing else kept."""
    theta = np.zeros((len(hdots), array.n))
    steps = round(T_END / DT) + 1
    for k in range(steps):
        rates = law.rates_batch(array, theta, hdots, k * DT).theta_dot
        if k + 1 < steps:
            theta += DT * rates
    return theta


def _same(batch: qpsteer.TrajectoryBatch, hand: dict[str, np.ndarray]) -> bool:
    """Whether the hand loop's outputs are ``simulate_batch``'s: statuses equal, numbers to 1e-12."""
    if not np.array_equal(batch.status, hand["status"]):
        return False
    return all(
        np.allclose(getattr(batch, name), value, rtol=1e-12, atol=1e-12)
        for name, value in hand.items()
        if name != "status"
    )


def hand_table(n_runs: int = 10000, repeat: int = 5) -> list[str]:
    """``simulate_batch`` against :func:`hand_lockstep` on ``n_runs`` runs per law, medians of ``repeat``."""
    tm = "(this machine)"
    lines = [
        f"| law | N | simulate_batch s {tm} | hand loop s {tm} | ratio {tm} | target | met {tm} "
        f"| outputs equal | law calls alone s {tm} | simulate_batch / law calls {tm} |",
        "|---|---:|---:|---:|---:|---:|---|---|---:|---:|",
    ]
    array = qpsteer.pyramid()
    hdots = fibonacci_sphere(n_runs)
    for name in LAWS:
        law = qpsteer.laws.get(name)
        batched, handed, alone, same = [], [], [], True
        for _ in range(repeat):
            wall = time.perf_counter()
            law_calls_alone(array, law, hdots)
            alone.append(time.perf_counter() - wall)
            wall = time.perf_counter()
            batch = qpsteer.simulate_batch(array, law, hdots, T_END, DT)
            batched.append(time.perf_counter() - wall)
            wall = time.perf_counter()
            hand = hand_lockstep(array, law, hdots)
            handed.append(time.perf_counter() - wall)
            same &= _same(batch, hand)
        ratio = float(np.median(batched) / np.median(handed))
        lines.append(
            f"| `{name}` | {n_runs:,} | {np.median(batched):.2f} | {np.median(handed):.2f} | {ratio:.2f}x "
            f"| <= {HAND_TARGET:.1f}x | {'yes' if ratio <= HAND_TARGET else 'no'} | {same} "
            f"| {np.median(alone):.2f} | {np.median(batched) / np.median(alone):.2f}x |"
        )
    return lines


def tables(
    sizes: tuple[int, ...] = (100, 1000, 10000), loop_runs: int = 200, hand_repeat: int = 5
) -> list[str]:
    """The benchmark's two tables as markdown lines (columns headed "this machine" are timings)."""
    tm = "(this machine)"
    lines = [
        f"| law | N | batch wall s {tm} | batch runs/s {tm} | batch law steps/s {tm} | loop runs timed "
        f"| loop runs/s {tm} | loop law steps/s {tm} | speed-up {tm} | vectorised | runs equal |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    for law in LAWS:
        for n_runs in sizes:
            r = bench(law, n_runs, loop_runs)
            lines.append(
                f"| `{r['law']}` | {r['N']:,} | {r['batch_s']:.2f} | {r['batch_runs_per_s']:,.0f} "
                f"| {r['batch_steps_per_s']:,.0f} | {r['loop_runs']} | {r['loop_runs_per_s']:,.1f} "
                f"| {r['loop_steps_per_s']:,.0f} | {r['speedup']:.1f}x | {r['vectorized']} | {r['equal']} |"
            )
    return [*lines, "", *hand_table(max(sizes), hand_repeat)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 100, 1000 and a 50-run loop")
    parser.add_argument("--sizes", default="100,1000,10000", help="comma-separated N")
    parser.add_argument("--loop-runs", type=int, default=200, help="runs timed in the simulate() loop")
    parser.add_argument("--repeat", type=int, default=5, help="times the hand-loop table times each (median)")
    args = parser.parse_args()
    sizes = (100, 1000) if args.quick else tuple(int(s) for s in args.sizes.split(","))
    loop_runs = 50 if args.quick else args.loop_runs
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"numpy {np.__version__}; {T_END:g} s at dt = {DT:g} s ({int(T_END / DT) + 1} samples), unit pyramid"
    )
    print()
    print("\n".join(tables(sizes, loop_runs, args.repeat)))


if __name__ == "__main__":
    main()
