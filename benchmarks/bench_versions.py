"""This checkout against an earlier revision, side by side in one process: the per-step laws, the QP
law's two paths and the batched throughput.

Usage: ``python benchmarks/bench_versions.py [--rev REV] [--repeat R] [--quiet]``. The revision's
``qpsteer/`` (``git archive``) is copied into a temporary folder as the package ``qpsteer_base``
(its imports renamed), so both versions run in this one process, interleaved: the ratio
``this / base`` is measured under the same load, cache and CPU state. Prints markdown: per case the
median and p99 of each version (microseconds per call or per state) and the ratio of the medians
(below 1: this checkout is faster).

The per-step cases compare well in one process (the same code against itself: within 3 %). The
batched numpy path does not: its large temporaries make its time depend on the allocator's state
(glibc moves its mmap threshold as blocks are freed), and the same code against itself measured
0.8x to 1.7x; compare it in separate processes (``benchmarks/bench_batch.py``).

Cases: ``rates`` of sr, sr+null and qp-sr+null on the states of an x_axis run (box inactive and
box active kept apart for the QP law), and ``rates_batch`` of sr+null (native kernel and numpy)
and qp-sr+null on 20,000 random states.
"""

from __future__ import annotations

import argparse
import importlib
import io
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def load_base(rev: str, folder: Path) -> Any:
    """The package of ``rev`` as ``qpsteer_base`` (imports renamed), imported from ``folder``."""
    archive = ["git", "-C", str(ROOT), "archive", rev, "qpsteer", "problems"]
    data = subprocess.run(archive, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(folder, filter="data")
    src, dst = folder / "qpsteer", folder / "qpsteer_base"
    src.rename(dst)
    (folder / "problems").rename(dst / "problems")  # the package data, where pyproject maps it
    word = re.compile(r"\bqpsteer\b(?!-)")
    for path in dst.rglob("*.py"):
        path.write_text(word.sub("qpsteer_base", path.read_text(encoding="utf-8")), encoding="utf-8")
    sys.path.insert(0, str(folder))
    return importlib.import_module("qpsteer_base")


def states(pkg: Any, law: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (theta, hdot) of every sample of a sampled x_axis run of ``law``."""
    man = pkg.maneuvers.load_maneuver("x_axis")
    traj = pkg.simulate(man.array, law, man, method="sampled")
    return [(th, man.hdot(float(t))) for th, t in zip(traj.theta, traj.t)]


def time_calls(fn: Callable[[], Any], calls: int) -> float:
    """Seconds per call of ``fn`` over ``calls`` calls."""
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls


def cases(pkg: Any) -> dict[str, tuple[Callable[[], Any], int, int]]:
    """Name -> (one timed unit, calls per sample, items per call) for one version."""
    out: dict[str, tuple[Callable[[], Any], int, int]] = {}
    arr = pkg.pyramid()
    for name in ("sr", "sr+null"):
        law = pkg.laws.get(name)
        seq = states(pkg, name)
        out[f"rates {name} (us/step)"] = (
            lambda law=law, seq=seq: [law.rates(arr, th, h) for th, h in seq],
            1,
            len(seq),
        )
    qp = pkg.laws.get("qp-sr+null")
    seq = states(pkg, "qp-sr+null")
    inactive = [(th, h) for th, h in seq if qp.rates(arr, th, h).status.startswith("closed-form")]
    active = [(th, h) for th, h in seq if not qp.rates(arr, th, h).status.startswith("closed-form")]
    out["rates qp-sr+null, box inactive (us/step)"] = (
        lambda: [qp.rates(arr, th, h) for th, h in inactive],
        1,
        len(inactive),
    )
    out["rates qp-sr+null, box active (us/step)"] = (
        lambda: [qp.rates(arr, th, h) for th, h in active],
        1,
        len(active),
    )
    rng = np.random.default_rng(0)
    theta = rng.uniform(-np.pi, np.pi, (20000, 4))
    hdot = rng.normal(size=(20000, 3))
    srn = pkg.laws.get("sr+null")
    out["rates_batch sr+null, native (ns/state)"] = (lambda: srn.rates_batch(arr, theta, hdot), 5, 20000)

    def numpy_batch() -> Any:
        enabled = pkg.native.ENABLED
        pkg.native.ENABLED = False
        try:
            return srn.rates_batch(arr, theta, hdot)
        finally:
            pkg.native.ENABLED = enabled

    out["rates_batch sr+null, numpy (ns/state)"] = (numpy_batch, 5, 20000)
    qpb = pkg.laws.get("qp-sr+null")
    out["rates_batch qp-sr+null (ns/state)"] = (
        lambda: qpb.rates_batch(arr, theta[:5000], 3.0 * hdot[:5000]),
        3,
        5000,
    )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rev", default="HEAD~1", help="the revision to compare with (default HEAD~1)")
    parser.add_argument("--repeat", type=int, default=15, help="samples per case and version (default 15)")
    parser.add_argument("--quiet", action="store_true", help="print only the table")
    args = parser.parse_args(argv)
    import qpsteer

    with tempfile.TemporaryDirectory() as tmp:
        base = load_base(args.rev, Path(tmp))
        mine, theirs = cases(qpsteer), cases(base)
        results: dict[str, tuple[list[float], list[float]]] = {k: ([], []) for k in mine}
        for k in mine:  # warm up (native build, workspaces)
            mine[k][0](), theirs[k][0]()
        for r in range(args.repeat):
            for k in mine:
                for side, table in ((0, mine), (1, theirs)) if r % 2 == 0 else ((1, theirs), (0, mine)):
                    fn, calls, items = table[k]
                    results[k][side].append(time_calls(fn, calls) / items)
            if not args.quiet:
                print(f"sample {r + 1}/{args.repeat}", file=sys.stderr)
    unit = {"us": 1e6, "ns": 1e9}
    print(f"| case (this checkout vs {args.rev}) | this: median | p99 | base: median | p99 | this / base |")
    print("|---|---:|---:|---:|---:|---:|")
    for k, (a, b) in results.items():
        f = unit[k.rsplit("(", 1)[1][:2]]
        ma, mb = float(np.median(a)), float(np.median(b))
        pa, pb = float(np.percentile(a, 99)), float(np.percentile(b, 99))
        print(f"| {k} | {ma * f:.2f} | {pa * f:.2f} | {mb * f:.2f} | {pb * f:.2f} | {ma / mb:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
