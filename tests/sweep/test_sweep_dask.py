"""qpsteer.sweep on dask.distributed: a LocalCluster on loopback gives the local run's table."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

import qpsteer.sweep
from qpsteer.errors import ParameterError
from qpsteer.sweep import engine
from qpsteer.sweep.spec import loads_spec

distributed = pytest.importorskip("distributed")

SPEC = """
name = "dask_tiny"
torque = 1.0
t_end = 1.0
dt = 0.01
[array]
type = "pyramid"
[directions]
kind = "fibonacci"
count = 14
extra = [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]
[initial]
kind = "list"
angles = [[0.0, 0.0, 0.0, 0.0], [0.4, -0.2, 0.1, 0.3]]
[laws.sr]
[laws."sr+null"]
k0 = [0.05, 0.1]
"""


@pytest.fixture(scope="module")
def spec() -> qpsteer.sweep.SweepSpec:
    return loads_spec(SPEC, "dask_tiny.toml", "dask_tiny")


@pytest.fixture(scope="module")
def local_table(spec: qpsteer.sweep.SweepSpec):
    return qpsteer.sweep.run(spec, workers=1, progress=False)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=":0"
    ) as c:
        yield c


@pytest.mark.slow
def test_dask_client_run_equals_local_run(spec, local_table, cluster, tmp_path: Path) -> None:
    with distributed.Client(cluster) as client:
        table = qpsteer.sweep.run(
            spec, scheduler=client, out=tmp_path, batch_size=7, progress=False, figures=False
        )
        assert client.status == "running"  # a Client passed in is left open
    assert table.num_rows == spec.n_cases == 96
    assert table.equals(local_table)
    assert pq.read_table(tmp_path / "sweep.parquet").equals(local_table)
    assert len(list((tmp_path / "chunks").glob("part-*.parquet"))) == 3 * -(-32 // 7)


def test_scheduler_address_run_equals_local_run(spec, local_table, cluster) -> None:
    table = qpsteer.sweep.run(spec, scheduler=cluster.scheduler_address, batch_size=16, progress=False)
    assert table.equals(local_table)


@pytest.mark.slow
def test_scheduler_local_starts_and_closes_a_cluster(spec, local_table) -> None:
    table = qpsteer.sweep.run(spec, scheduler="local", workers=2, batch_size=32, progress=False)
    assert table.equals(local_table)


@pytest.mark.slow
@pytest.mark.parametrize("bad", ["", 3, "tcp://127.0.0.1:1"])
def test_bad_scheduler_is_a_parameter_error(spec, bad, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT", 2.0)
    with pytest.raises(ParameterError, match="scheduler"):
        qpsteer.sweep.run(spec, scheduler=bad, progress=False)
