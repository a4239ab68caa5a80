"""The result of a batched simulation: :class:`TrajectoryBatch`, N runs' outcomes and metrics.

:func:`qpsteer.simulate_batch` fills it. Every per-run array has a leading run axis of length N;
the per-step series are kept only when asked (``keep_steps=True``), so N runs cost O(N) memory
otherwise. :meth:`TrajectoryBatch.columns` is the flat table a sweep writes (one row per run).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from qpsteer._validate import FloatArray, as_path
from qpsteer.errors import ParameterError

__all__ = ["TrajectoryBatch"]


@dataclass(frozen=True, eq=False)
class TrajectoryBatch:
    """N simulated runs (:func:`qpsteer.simulate_batch`), each equal to one sampled :func:`qpsteer.simulate`.

    Per run (leading axis N):

    - ``status`` (N,) object: ``"success"``, ``"singular"`` or ``"failed"``, as
      :attr:`Trajectory.status <qpsteer.sim.trajectory.Trajectory>`; ``message`` (N,) object, what
      happened and when (the same text); ``error`` (N,) object, the exception that ended a
      ``"failed"`` run, else None.
    - ``min_m`` (N,), the smallest measure m = sqrt(det(J J^T)) over the samples (physical, as
      ``Trajectory.m``), and ``t_min_m`` (N,) s, its first time; ``max_rate`` (N,) rad/s, the
      largest ``|theta_dot_i|`` over the samples.
    - ``final_theta`` (N, n) rad and ``final_h`` (N, 3) N m s at the last sample, at ``t_final``
      (N,) s; ``final_momentum`` (N,) N m s, ``|final_h|``; ``n_samples`` (N,) int, the samples
      recorded.
    - ``reach_singular`` and ``reach_rate`` (N,): the momentum reached along the request before
      the first singular state (normalised measure below ``m_threshold``) and before the first
      rate-limit violation (``|theta_dot_i| > rate_limit``), as a fraction of the momentum
      envelope in that direction; :mod:`qpsteer.sim.batch_metrics` defines them exactly (for constant,
      callable and maneuver requests).
    - ``time_over_limit`` (N,) s, the time the largest rate spends above ``rate_limit``
      (sample-and-hold, :meth:`Trajectory.time_above <qpsteer.sim.trajectory.Trajectory.time_above>`);
      ``torque_error_integral`` (N,) N m s, the trapezoidal integral of ``|hdot - J theta_dot|``
      (:meth:`Trajectory.integrated_torque_error
      <qpsteer.sim.trajectory.Trajectory.integrated_torque_error>`).

    With ``keep_steps=True`` also the series ``t`` (N, S) s, ``theta`` (N, S, n) rad,
    ``theta_dot`` (N, S, n) rad/s, ``h`` (N, S, 3) N m s, ``m`` (N, S), ``hdot`` and
    ``torque_error`` (N, S, 3) N m, S the longest run's samples; a run with fewer samples repeats
    its last one (its own are the first ``n_samples[i]``: :meth:`steps`). They are None otherwise.

    Settings: ``law`` (its name), ``rate_limit`` (rad/s), ``m_threshold``, ``dt`` (s), ``t_end``
    (N,) s, ``vectorized`` (the law evaluated all live runs in one call), ``wall_time`` (s),
    ``kernel`` (what evaluated the law: ``"c"``, ``"numpy"`` or ``"loop"``, as
    :attr:`StepBatch.kernel <qpsteer.laws.StepBatch.kernel>`).
    """

    status: np.ndarray
    message: np.ndarray
    min_m: FloatArray
    t_min_m: FloatArray
    max_rate: FloatArray
    final_theta: FloatArray
    final_h: FloatArray
    t_final: FloatArray
    reach_singular: FloatArray
    reach_rate: FloatArray
    time_over_limit: FloatArray
    torque_error_integral: FloatArray
    final_momentum: FloatArray
    n_samples: np.ndarray
    error: np.ndarray
    law: str
    rate_limit: float
    m_threshold: float
    dt: float
    t_end: FloatArray
    vectorized: bool
    wall_time: float
    kernel: str = "numpy"
    t: FloatArray | None = None
    theta: FloatArray | None = None
    theta_dot: FloatArray | None = None
    h: FloatArray | None = None
    m: FloatArray | None = None
    hdot: FloatArray | None = None
    torque_error: FloatArray | None = None

    #: The numeric metric columns of :meth:`columns`.
    METRICS: ClassVar[tuple[str, ...]] = (
        "min_m", "t_min_m", "max_rate", "reach_singular", "reach_rate", "time_over_limit",
        "torque_error_integral", "final_momentum", "t_final",
    )  # fmt: skip
    #: The series kept with ``keep_steps=True``.
    SERIES: ClassVar[tuple[str, ...]] = ("t", "theta", "theta_dot", "h", "m", "hdot", "torque_error")

    def __len__(self) -> int:
        return int(self.status.shape[0])

    @property
    def success(self) -> np.ndarray:
        """True for the runs that reached ``t_end``, bool (N,)."""
        return np.asarray(self.status == "success", dtype=bool)

    def columns(self) -> dict[str, np.ndarray]:
        """One 1-D array (N,) per scalar column, in table order.

        ``status``, ``message``, ``min_m``, ``t_min_m``, ``max_rate``, ``reach_singular``,
        ``reach_rate``, ``time_over_limit``, ``torque_error_integral``, ``t_final``,
        ``final_h_x`` ... ``final_h_z``, ``final_momentum``, ``final_theta_0`` ...
        ``final_theta_{n-1}`` (rad).
        """
        cols: dict[str, np.ndarray] = {"status": self.status, "message": self.message}
        for name in (
            "min_m", "t_min_m", "max_rate", "reach_singular", "reach_rate", "time_over_limit",
            "torque_error_integral", "t_final",
        ):  # fmt: skip
            cols[name] = getattr(self, name)
        for j, axis in enumerate("xyz"):
            cols[f"final_h_{axis}"] = self.final_h[:, j]
        cols["final_momentum"] = self.final_momentum
        for j in range(self.final_theta.shape[1]):
            cols[f"final_theta_{j}"] = self.final_theta[:, j]
        return cols

    def run(self, i: int) -> dict[str, Any]:
        """Run ``i``'s columns as Python scalars (``str`` and ``float``)."""
        n = len(self)
        if not isinstance(i, (int, np.integer)) or isinstance(i, bool) or not -n <= int(i) < n:
            raise ParameterError(f"run index must be an integer in [-{n}, {n}), got {i!r}")
        row = {name: col[int(i)] for name, col in self.columns().items()}
        return {name: v.item() if isinstance(v, np.generic) else v for name, v in row.items()}

    def steps(self, i: int) -> dict[str, np.ndarray]:
        """Run ``i``'s own series (its first ``n_samples[i]`` samples), by :attr:`SERIES` name.

        Raises:
            ParameterError: The batch was simulated without ``keep_steps=True``, or a bad ``i``.
        """
        if self.t is None:
            raise ParameterError("the series were not kept: simulate with keep_steps=True")
        self.run(i)
        count = int(self.n_samples[i])
        return {name: np.asarray(getattr(self, name))[i, :count] for name in self.SERIES}

    def to_pandas(self) -> Any:
        """The runs as a :class:`pandas.DataFrame`, one row per run (the :meth:`columns`).

        Raises:
            OptionalDependencyError: pandas is not installed (an ImportError).
        """
        from qpsteer.sim.trajectory import pandas_module

        return pandas_module().DataFrame(self.columns())

    def to_npz(self, path: str | Path) -> Path:
        """Write the columns, ``final_theta``, ``final_h`` and any series to a compressed ``.npz``.

        Returns:
            The path.
        """
        p = as_path(path, "path")
        data: dict[str, Any] = {}
        for name, col in self.columns().items():
            data[name] = col.astype(str) if col.dtype == object else col
        data["final_theta"] = self.final_theta
        data["final_h"] = self.final_h
        data["n_samples"] = self.n_samples
        data["t_end"] = self.t_end
        data["law"] = np.asarray(self.law)
        for name in self.SERIES:
            value = getattr(self, name)
            if value is not None:
                data[name] = value
        np.savez_compressed(p, **data)
        return p
