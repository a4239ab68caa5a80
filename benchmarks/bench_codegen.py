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
headed "this machine").
"""

from __future__ import annotations

import argparse
import platform
import re
import subprocess
import tempfile
import time
from pathlib import Path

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


def c_times(folder: Path, states: Path, repeat: int) -> tuple[float, float]:
    """(median, p99) nanoseconds per C step, from the folder's ``bench``."""
    subprocess.run(["make", "-s", "bench"], cwd=folder, check=True, capture_output=True)
    out = subprocess.run(
        ["./bench", str(states), str(repeat)], cwd=folder, check=True, capture_output=True, text=True
    )
    m = re.search(r"median_ns (\S+) p99_ns (\S+)", out.stdout)
    if m is None:
        raise RuntimeError(f"unexpected bench output: {out.stdout!r}")
    return float(m.group(1)), float(m.group(2))


def tables(
    laws: tuple[str, ...] = LAWS, repeat: int = 2000, py_repeat: int = 20, keep: str | None = None
) -> list[str]:
    """The cost table and the goals table (columns headed "this machine" are timings)."""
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
    for name in laws:
        law = qpsteer.laws.get(name, **man.params_for(name))
        folder = root / name.replace("+", "_")
        try:
            generate(law, array, folder, theta0=man.theta0)
        except QpsteerError as exc:
            lines.append(f"| {name} | not generated: {exc} | | | | | |")
            continue
        c_med, c_p99 = c_times(folder, states, repeat)
        py = python_times(law, array, thetas, hdots, py_repeat)
        via = python_times(load(folder), array, thetas, hdots, py_repeat)
        ratio = np.median(py) * 1e3 / c_med
        results[name] = (c_med, ratio, registered(law))
        lines.append(
            f"| {name} | {c_med:.0f} | {c_p99:.0f} | {np.median(py):.1f} | {np.percentile(py, 99):.1f} | "
            f"{ratio:.0f}x | {np.median(via):.1f} |"
        )
    lines += ["", f"| law | goal | met {tm} |", "|---|---|---|"]
    for name, (c_med, ratio, closed) in results.items():
        if closed:
            ok = ratio >= 20 and c_med < 1000
            lines.append(f"| {name} | >= 20x faster than Python, under 1 us | {'yes' if ok else 'no'} |")
        else:
            lines.append(f"| {name} | >= 5x faster than Python | {'yes' if ratio >= 5 else 'no'} |")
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


if __name__ == "__main__":
    main()
