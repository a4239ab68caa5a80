"""Trajectories in the ecosystem: success, from_npz, to_pandas (pandas optional)."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

import qpsteer
from qpsteer.errors import OptionalDependencyError, ParameterError


@pytest.fixture(scope="module")
def traj() -> qpsteer.Trajectory:
    man = qpsteer.maneuvers.load_maneuver("x_axis_failed_cmg")
    return qpsteer.simulate(man.array, "sr", man, t_end=0.5, method="sampled")


def test_npz_round_trip(traj: qpsteer.Trajectory, tmp_path) -> None:
    back = qpsteer.Trajectory.from_npz(traj.to_npz(tmp_path / "run.npz"))
    for name in traj._ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    assert (back.status, back.message, back.law, back.method) == (traj.status, traj.message, "sr", "sampled")
    assert back.t_end == traj.t_end and back.success is traj.success is True
    assert back.meta["locked"] == [3] and back.meta["free"] == [0, 1, 2]
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ParameterError, match="not a trajectory"):
        qpsteer.Trajectory.from_npz(tmp_path / "other.npz")


def test_to_pandas_without_pandas_says_so(traj: qpsteer.Trajectory, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas then raises ImportError
    with pytest.raises(OptionalDependencyError, match="pip install pandas"):
        traj.to_pandas()
    with pytest.raises(ImportError):
        traj.to_pandas()


def test_to_pandas_builds_the_frame_from_the_columns(traj: qpsteer.Trajectory, monkeypatch) -> None:
    """With a stand-in pandas: the frame is built from columns() and indexed by t."""
    calls = {}

    class Frame:
        def __init__(self, data):
            calls["data"] = data
            self.attrs = {}

        def set_index(self, name):
            calls["index"] = name
            return self

    monkeypatch.setitem(sys.modules, "pandas", types.SimpleNamespace(DataFrame=Frame))
    frame = traj.to_pandas()
    assert calls["index"] == "t" and set(calls["data"]) == set(traj.columns())
    assert frame.attrs["status"] == "success" and frame.attrs["law"] == "sr"


def test_to_pandas_with_pandas(traj: qpsteer.Trajectory) -> None:
    pd = pytest.importorskip("pandas")
    frame = traj.to_pandas()
    assert isinstance(frame, pd.DataFrame) and len(frame) == len(traj.t)
    np.testing.assert_array_equal(frame["theta_1"].to_numpy(), traj.theta[:, 0])


def test_a_batch_to_pandas_is_its_columns() -> None:
    pandas = pytest.importorskip("pandas")
    from qpsteer.sim.batch import simulate_batch

    batch = simulate_batch(qpsteer.pyramid(), "sr+null", [[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]], 1.0)
    frame = batch.to_pandas()
    columns = batch.columns()
    assert isinstance(frame, pandas.DataFrame) and list(frame.columns) == list(columns)
    assert len(frame) == 2
    for name, values in columns.items():
        assert frame[name].tolist() == list(values), name
