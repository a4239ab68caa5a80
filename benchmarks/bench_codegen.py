"""Per-step cost of the generated C laws against the Python laws, in one run.

Usage: ``python benchmarks/bench_codegen.py [--repeat R] [--laws a,b,...] [--keep DIR]``.

For every law that :func:`qpsteer.codegen.generate` can write (the paper's four, the canon laws
with a registered expression, the QP laws when their C is available): the folder is generated,
built with its own Makefile (``-O2``), and its ``bench.c`` steps the states of a real x_axis
``sr+null`` run (301 samples, the request of each sample), R times each; the mean per state is one
sample, and the table gives the median and p99 over the states. The Python law's ``rates`` is
timed on the same states the same way (mean of R calls per state), and so is the C through ctypes
(:func:`qpsteer.codegen.load`, what ``simulate`` calls). Prints a markdown table and the goals:
a closed-form C step at least 20x faster than Python and under 1 us; a QP C step at least 5x
(:func:`tables`; the ``codegen-bench`` block of docs/codegen.md quotes it, its timing columns
headed "this machine"). Then the generated ``sr+null`` against the hand-written C of the same
formulas, ``benchmarks/c/hand_sr_null_pyramid.c`` (:func:`hand_table`, the ``codegen-hand-bench``
block; issue 29's target 1.3x).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import re
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

import qpsteer
from qpsteer.codegen import generate, load
from qpsteer.codegen.builders import registered
from qpsteer.errors import QpsteerError

#: The laws tried, in table order.
LAWS = ("mp", "sr", "null", "sr+null", "gsr", "o-dsr", "sda", "lg", "sr+lg", "qp-sr", "qp-sr+null")


def python_times(law: qpsteer.laws.SteeringLaw, array, thetas, hdots, repeat: int) -> np.ndarray:
    """Microseconds per ``law.rates`` call at each state: the mean of ``repeat`` calls."""
    out = []
    for th, hd in zip(thetas, hdots):
        t0 = time.perf_counter_ns()
        for _ in range(repeat):
            law.rates(array, th, hd)
        out.append((time.perf_counter_ns() - t0) / repeat / 1e3)
    return np.array(out)


def _generate(name: str, man: qpsteer.Maneuver, root: Path) -> tuple[Any, Path, str | None]:
    """``name``'s law and its folder for ``man`` under ``root``: ``(law, folder, None)`` or the error."""
    law = qpsteer.laws.get(name, **man.params_for(name))
    folder = root / name.replace("+", "_")
    try:
        generate(law, man.array, folder, theta0=man.theta0)
    except QpsteerError as exc:
        return law, folder, str(exc)
    return law, folder, None


def _build(folder: Path) -> Any:
    """Build ``folder``'s ``bench`` and load its library (the loaded law)."""
    subprocess.run(["make", "-s", "bench"], cwd=folder, check=True, capture_output=True)
    return load(folder)


def c_times(folder: Path, states: Path, repeat: int) -> tuple[float, float]:
    """(median, p99) nanoseconds per C step, from the folder's ``bench`` (built by :func:`_build`)."""
    out = subprocess.run(
        ["./bench", str(states), str(repeat)], cwd=folder, check=True, capture_output=True, text=True
    )
    m = re.search(r"median_ns (\S+) p99_ns (\S+)", out.stdout)
    if m is None:
        raise RuntimeError(f"unexpected bench output: {out.stdout!r}")
    return float(m.group(1)), float(m.group(2))


#: The hand-written C of sr+null on the pyramid, the generated law's baseline (:func:`hand_table`).
HAND = Path(__file__).resolve().parent / "c" / "hand_sr_null_pyramid.c"
#: Issue 29's target: the generated sr+null at most this multiple of the hand-written C.
HAND_TARGET = 1.3


def _bench(folder: Path, states: Path, repeat: int) -> tuple[float, float, str]:
    """(median ns, p99 ns, checksum) of one run of ``folder/bench`` on ``states``."""
    out = subprocess.run(
        ["./bench", str(states), str(repeat)], cwd=folder, check=True, capture_output=True, text=True
    ).stdout
    m = re.search(r"median_ns (\S+) p99_ns (\S+) checksum (\S+)", out)
    if m is None:
        raise RuntimeError(f"unexpected bench output: {out!r}")
    return float(m.group(1)), float(m.group(2)), m.group(3)


def hand_table(repeat: int = 2000, rounds: int = 7) -> list[str]:
    """The generated C ``sr+null`` against :data:`HAND` on x_axis's states, markdown lines.

    Both are built with the generated Makefile's flags (``-O2 -std=c99 -ffp-contract=off -fPIC``) around the
    same ``bench.c``, and run in turn ``rounds`` times; their checksums must be equal (the same
    numbers), else the hand C is not the same law and this raises.
    """
    man = qpsteer.load_maneuver("x_axis")
    law = qpsteer.laws.get("sr+null")  # the defaults, which the hand C hard-codes
    traj = qpsteer.simulate(man.array, law, man)
    hdots = np.array([man.hdot(float(t)) for t in traj.t])
    with tempfile.TemporaryDirectory(prefix="bench_codegen_hand_") as tmp:
        return _hand_runs(Path(tmp), law, man, traj, hdots, repeat, rounds)


def _hand_runs(
    root: Path,
    law: qpsteer.laws.SteeringLaw,
    man: qpsteer.Maneuver,
    traj: qpsteer.Trajectory,
    hdots: np.ndarray,
    repeat: int,
    rounds: int,
) -> list[str]:
    """:func:`hand_table` in the folder ``root``."""
    states = root / "states.bin"
    np.ascontiguousarray(np.concatenate([traj.theta, hdots], axis=1), dtype="<f8").tofile(states)
    generated, hand = root / "generated", root / "hand"
    generate(law, man.array, generated)
    subprocess.run(["make", "-s", "bench"], cwd=generated, check=True, capture_output=True)
    hand.mkdir()
    for name in ("bench.c", "qpsteer_steer.h"):
        (hand / name).write_bytes((generated / name).read_bytes())
    flags = ["-O2", "-std=c99", "-ffp-contract=off", "-fPIC"]
    subprocess.run(
        ["cc", *flags, "-I.", "-o", "bench", "bench.c", str(HAND), "-lm"],
        cwd=hand,
        check=True,
        capture_output=True,
    )
    runs: dict[str, list[tuple[float, float, str]]] = {"generated": [], "hand": []}
    for _ in range(rounds):
        for key, folder in (("generated", generated), ("hand", hand)):
            runs[key].append(_bench(folder, states, repeat))
    sums = {run[2] for results in runs.values() for run in results}
    if len(sums) != 1:
        raise RuntimeError(f"the hand C and the generated C differ: checksums {sorted(sums)}")
    med = {key: float(np.median([r[0] for r in results])) for key, results in runs.items()}
    tm = "(this machine)"
    lines = [
        f"| C step (`sr+null`, pyramid, {len(traj.t)} x_axis states) | median ns {tm} | p99 ns {tm} "
        f"| / hand-written {tm} | within {HAND_TARGET}x {tm} |",
        "|---|---:|---:|---:|---|",
    ]
    labels = {"generated": "generated (`qpsteer codegen`)", "hand": "hand-written (`benchmarks/c/`)"}
    for key, results in runs.items():
        p99 = float(np.median([r[1] for r in results]))
        ratio = med[key] / med["hand"]
        met = "yes" if ratio <= HAND_TARGET else "no"
        lines.append(f"| {labels[key]} | {med[key]:.0f} | {p99:.0f} | {ratio:.2f} | {met} |")
    return lines


def tables(
    laws: tuple[str, ...] = LAWS, repeat: int = 2000, py_repeat: int = 20, keep: str | None = None
) -> list[str]:
    """The cost table and the goals table (columns headed "this machine" are timings).

    ``repeat=0`` generates every folder but builds and times nothing: the timing columns read ``-``
    (what ``docs/_numbers.py --check`` compares: the laws, which generate, and their goals).
    """
    man = qpsteer.load_maneuver("x_axis")
    array = man.array
    traj = qpsteer.simulate(array, qpsteer.laws.get("sr+null", **man.params_for("sr+null")), man)
    thetas = traj.theta
    hdots = np.array([man.hdot(float(t)) for t in traj.t])
    root = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="bench_codegen_"))
    root.mkdir(parents=True, exist_ok=True)
    states = root / "states.bin"
    np.ascontiguousarray(np.concatenate([thetas, hdots], axis=1), dtype="<f8").tofile(states)
    tm = "(this machine)"
    lines = [
        f"| law ({len(thetas)} x_axis states) | C median ns {tm} | C p99 ns {tm} | Python median us {tm} "
        f"| Python p99 us {tm} | Python / C {tm} | C via ctypes us {tm} |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    results = {}
    # every folder generated, then built as many at once as there are cores, then timed in turn
    made = [_generate(name, man, root) for name in laws]
    if repeat == 0:
        loaded: list[Any] = [None] * len(made)
    else:
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            loaded = list(pool.map(lambda m: None if m[2] is not None else _build(m[1]), made))
    for name, (law, folder, error), compiled in zip(laws, made, loaded, strict=True):
        if error is not None:
            lines.append(f"| {name} | not generated: {error} | | | | | |")
            continue
        if repeat == 0:
            results[name] = (math.nan, math.nan, registered(law))
            lines.append(f"| {name} | - | - | - | - | - | - |")
            continue
        c_med, c_p99 = c_times(folder, states, repeat)
        py = python_times(law, array, thetas, hdots, py_repeat)
        via = python_times(compiled, array, thetas, hdots, py_repeat)
        ratio = np.median(py) * 1e3 / c_med
        results[name] = (c_med, ratio, registered(law))
        lines.append(
            f"| {name} | {c_med:.0f} | {c_p99:.0f} | {np.median(py):.1f} | {np.percentile(py, 99):.1f} | "
            f"{ratio:.0f}x | {np.median(via):.1f} |"
        )
    lines += ["", f"| law | goal | met {tm} |", "|---|---|---|"]
    for name, (c_med, ratio, closed) in results.items():
        if closed:
            ok = "-" if repeat == 0 else "yes" if ratio >= 20 and c_med < 1000 else "no"
            lines.append(f"| {name} | >= 20x faster than Python, under 1 us | {ok} |")
        else:
            ok = "-" if repeat == 0 else "yes" if ratio >= 5 else "no"
            lines.append(f"| {name} | >= 5x faster than Python | {ok} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2000, help="C calls per state (default 2000)")
    parser.add_argument("--py-repeat", type=int, default=20, help="Python calls per state (default 20)")
    parser.add_argument("--laws", default=",".join(LAWS), help="comma-separated law names")
    parser.add_argument(
        "--keep", default=None, metavar="DIR", help="write the folders here (default: a temp dir)"
    )
    args = parser.parse_args()
    print(f"# generated C vs Python; {platform.python_version()}, {platform.machine()}, "
          f"{platform.processor() or 'cpu'}\n")  # fmt: skip
    print("\n".join(tables(tuple(args.laws.split(",")), args.repeat, args.py_repeat, args.keep)))
    print()
    print("\n".join(hand_table(args.repeat)))


if __name__ == "__main__":
    main()
