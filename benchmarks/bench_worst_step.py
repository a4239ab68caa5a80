"""Worst-case step time of the QP law per backend, over fuzz states (issue 15).

    python benchmarks/bench_worst_step.py [--states N] [--budget S] [--repeat R]

Every installed backend runs ``qp-sr+null`` (and ``qp-sr`` with weights on a third of the states)
on the same N states: random gimbal angles (up to 1e4 rad), torque requests from 1e-300 to 1e300
N m, rate limits of 1e-12, 1e-3, 2 and 100 rad/s, k0 of 0 and 0.1, with and without weights,
exactly singular states, the issue's HiGHS states, zero-width and near-empty boxes. One law per
parameter set (about 20), called in sequence as in a control loop (warm starts in use); each law's
first call, which sets up its workspace, is timed too. The sequence runs R times (after a
``reset``); a state's time is its fastest pass, so that the machine's other load does not count as
the law's cost (the slowest call of any pass is printed too). Prints a markdown table: median,
p99 and max microseconds per ``law.rates`` call, the number of fallbacks (first pass) and of
states whose step took longer than the step budget (the law's ``step_budget``, default 10 ms). A
law is built before its timer starts.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import qpsteer
from qpsteer import laws
from qpsteer.laws.qp.solve import FLIGHT_STEP_BUDGET
from qpsteer.qp import available_solvers
from qpsteer.qp.backends import UNSAFE_FOR_FLIGHT

warnings.filterwarnings("ignore")


#: The rate limits of the fuzz states, rad/s (a few values, so that one law serves many states).
LIMITS = (1e-12, 1e-3, 2.0, 100.0)


def fuzz_states(count: int, seed: int = 15) -> list[tuple[str, dict, np.ndarray, np.ndarray]]:
    """The fuzz states: (law name, parameters, theta, hdot)."""
    rng = np.random.default_rng(seed)
    fixed = [
        ("qp-sr+null", {"rate_limit": 0.001, "k0": 0.0, "k_max": 0.382, "m_cr": 1.0,
                        "weights": [0.178, 0.122, 0.095]},
         [2 * np.pi, np.pi, 2 * np.pi, np.pi], [0.229, 0, 0]),
        ("qp-sr+null", {"rate_limit": 0.001}, [1.3e5, -2.2e5, 0.7e5, 3.1e5], [1e-200, -3e-200, 2e-200]),
        ("qp-sr", {"bounds": (0.0, 1e-280)}, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5]),
        ("qp-sr+null", {"hold": [1, 3]}, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5]),
        ("qp-sr+null", {"k0": 0.0, "k_max": 1e-12}, [np.pi / 2, 0.0, -np.pi / 2, 0.0], [1.0, 0.0, 0.0]),
        ("qp-sr", {"rate_limit": 1e-12}, [-2.7283, -2.7075, 2.9951, 0.9142], [-1.2333, -0.9583, 1.6]),
    ]  # fmt: skip
    out = [(n, p, np.array(t, dtype=float), np.array(h, dtype=float)) for n, p, t, h in fixed]
    while len(out) < count:
        i = len(out)
        theta = rng.uniform(-1e4, 1e4, 4) if i % 4 == 0 else rng.uniform(-np.pi, np.pi, 4)
        exponent = int(rng.integers(-300, 300)) if i % 3 == 0 else int(rng.integers(-2, 2))
        hdot = rng.normal(size=3) * 10.0**exponent
        params: dict = {"rate_limit": float(rng.choice(LIMITS)) if i % 5 == 0 else 2.0}
        params["k0"] = float(rng.choice([0.0, 0.1]))
        if i % 3 == 1:
            params["weights"] = [0.178, 0.122, 0.095]
        out.append(("qp-sr" if i % 2 else "qp-sr+null", params, theta, hdot))
    return out[:count]


def tables(n_states: int = 2000, budget: float | None = FLIGHT_STEP_BUDGET, repeat: int = 3) -> list[str]:
    """The benchmark's table as markdown lines.

    The timings, and the fallbacks and steps over budget (they depend on the machine's load through
    the time limit), are in columns headed "this machine".
    """
    array = qpsteer.pyramid()
    states = fuzz_states(n_states)
    tm = "(this machine)"
    lines = [
        f"| backend | median us {tm} | p99 us {tm} | max us {tm} | max us, any pass {tm} | fallbacks {tm} "
        f"| over budget {tm} | flight |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for solver in available_solvers():
        cache: dict[tuple, laws.SteeringLaw] = {}
        passes = np.zeros((repeat, len(states)))
        fallbacks = 0
        for rep in range(repeat):
            for law in cache.values():
                law.reset()
            for i, (name, params, theta, hdot) in enumerate(states):
                key = (name, repr(sorted(params.items())))
                law = cache.get(key)
                if law is None:
                    law = cache[key] = laws.get(name, solver=solver, step_budget=budget, **params)
                t0 = time.perf_counter_ns()
                step = law.rates(array, theta, hdot)
                passes[rep, i] = time.perf_counter_ns() - t0
                fallbacks += step.fallback if rep == 0 else 0
                if not (np.all(np.isfinite(step.theta_dot)) and np.all(np.isfinite(step.torque_error))):
                    raise SystemExit(f"{solver}: non-finite step at {name} {params} {theta} {hdot}")
        t = passes.min(axis=0) / 1e3  # per state, the fastest pass: the step's cost, not the machine's load
        over = int(np.count_nonzero(t > (budget or np.inf) * 1e6))
        flight = "no" if solver in UNSAFE_FOR_FLIGHT else "yes"
        lines.append(
            f"| {solver} | {np.median(t):.1f} | {np.quantile(t, 0.99):.1f} | {t.max():.1f} "
            f"| {passes.max() / 1e3:.1f} | {fallbacks} | {over} | {flight} |"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=2000)
    parser.add_argument("--budget", type=float, default=FLIGHT_STEP_BUDGET)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    print(f"{args.states} fuzz states, step_budget = {args.budget * 1e3:g} ms\n")
    print("\n".join(tables(args.states, args.budget, args.repeat)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
