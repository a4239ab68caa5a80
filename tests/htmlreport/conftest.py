"""Reports the htmlreport tests (and the browser tests) generate: runs, an atlas, a sweep."""

from __future__ import annotations

from pathlib import Path

import pytest

import qpsteer
from qpsteer.campaign import make_law
from qpsteer.model.atlas import singular_surfaces
from qpsteer.sweep.spec import loads_spec

#: A small sweep on a pyramid with CMG 4 failed: 2 laws x 30 directions x 2 initial states.
SWEEP = """
name = "failed_small"
torque = 1.0
t_end = 2.0
dt = 0.02
rate_limit = 2.0
[array]
type = "pyramid"
locked = [3]
locked_angles = [0.5]
[directions]
kind = "fibonacci"
count = 30
[initial]
kind = "random"
count = 2
seed = 3
[laws.sr]
[laws."qp-sr"]
"""


@pytest.fixture(scope="session")
def report_runs() -> list[tuple[qpsteer.Trajectory, float]]:
    """Three laws on x_axis and two on xy_axis (continuous method)."""
    out = []
    for name, laws in (("x_axis", ("mp", "sr", "sr+null")), ("xy_axis", ("null", "qp-sr+null"))):
        man = qpsteer.load_maneuver(name)
        for law in laws:
            traj = qpsteer.simulate(man.array, make_law(man, law), man)
            traj.law, traj.maneuver = law, name
            out.append((traj, man.rate_limit))
    return out


@pytest.fixture(scope="session")
def failed_atlas() -> object:
    """The atlas of the pyramid with CMG 4 locked at 0.5 rad (a non-zero locked momentum)."""
    return singular_surfaces(qpsteer.pyramid().with_locked([3], [0.5]), 800)


@pytest.fixture(scope="session")
def small_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, object, Path]:
    """The spec, its table and the sweep's output folder (report.html written by run_sweep)."""
    from qpsteer.sweep.runner import run_sweep

    spec = loads_spec(SWEEP, name="failed_small")
    out = tmp_path_factory.mktemp("sweep")
    result = run_sweep(spec, out=out, workers=1, progress=False, figures=False)
    return spec, result.table, out
