"""Sweeps: steering laws judged over the whole momentum space, locally or on a Dask cluster.

A sweep runs every law group (a law with one parameter set) of a spec from every initial gimbal
state along every torque direction, in batches of :func:`qpsteer.simulate_batch` calls, and
tabulates the metrics of each case::

    import qpsteer.sweep

    table = qpsteer.sweep.run("paper_small", out="results/sweep")  # a pyarrow.Table, one row a case
    table = qpsteer.sweep.run("problems/sweeps/paper_2000.toml", scheduler="tcp://head:8786")

Modules: :mod:`~qpsteer.sweep.spec` (the TOML spec, :class:`SweepSpec`), :mod:`~qpsteer.sweep.cases`
(directions, initial states, the array's symmetry, case ids), :mod:`~qpsteer.sweep.engine` (batches;
a process pool or Dask), :mod:`~qpsteer.sweep.table` (Parquet chunks, resumption, summaries),
:mod:`~qpsteer.sweep.figures` (maps and comparisons), :mod:`~qpsteer.sweep.mapcells` (a map's
cells and pixels: each cell's nearest direction), :mod:`~qpsteer.sweep.runner` (:func:`run`),
:mod:`~qpsteer.cli.sweep` (``qpsteer sweep``).
"""

from __future__ import annotations

from qpsteer.sweep.runner import SweepRun, run, run_sweep
from qpsteer.sweep.spec import SweepSpec, load_spec, loads_spec

__all__ = ["SweepRun", "SweepSpec", "load_spec", "loads_spec", "run", "run_sweep"]
