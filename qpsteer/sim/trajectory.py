"""The result of a simulation: :class:`Trajectory`, one run's samples and its status.

:func:`qpsteer.simulate` fills it; the reports, the figures and the offline IKP read it. Every array
has one row per sample; the methods compute the per-run figures of ``summary.csv``.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpsteer._rows import row_abs_max, row_norm
from qpsteer._validate import FloatArray, as_path
from qpsteer.errors import ParameterError
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT

__all__ = ["BoolArray", "Trajectory", "pandas_module", "read_npz", "write_npz", "write_series_csv"]

#: The text fields a trajectory file keeps beside its arrays.
_TEXT = ("status", "message", "law", "maneuver", "method")


def pandas_module() -> Any:
    """pandas, imported on use (an optional dependency of ``to_pandas``).

    Raises:
        OptionalDependencyError: pandas is not installed.
    """
    try:
        import pandas
    except ImportError:
        from qpsteer.errors import OptionalDependencyError

        raise OptionalDependencyError("to_pandas needs pandas: pip install pandas") from None
    return pandas


#: A boolean array (the per-sample flags ``singular`` and ``fallback``).
BoolArray = NDArray[np.bool_]


@dataclass
class Trajectory:
    """A simulated run, sampled every ``dt`` (plus the final instant of a run that ended early).

    Arrays (N samples): ``t`` (N,) s; ``theta`` (N, n) rad; ``theta_dot``, ``theta_dot_particular``,
    ``theta_dot_null`` (N, n) rad/s; ``h`` (N, 3) N m s; ``hdot`` (N, 3) requested, N m; ``m`` (N,);
    ``k`` (N,); ``lam`` (N,); ``torque_error`` (N, 3) N m (``hdot - J theta_dot``);
    ``null_projection`` (N,) (``grad m . n``, cofactor n); ``torque_projection`` (N,)
    (``grad m . theta_dot_particular``); ``singular`` and ``fallback`` (N,) booleans.

    ``status`` is ``"success"``, ``"singular"`` (ended early at a state the law cannot leave) or
    ``"failed"`` (the integrator or the law failed); ``message`` says what happened and when.
    ``meta`` holds further figures of the run: for the continuous method ``integrator_evaluations``
    (right-hand-side calls of the integrator), ``integrator_steps`` and ``max_interval_evaluations``
    (the most law evaluations inside one output interval), and for a stalled run ``stalled_at``
    (the time, s, of the interval the integrator could not leave). ``error`` is the exception that ended a
    ``"failed"`` run, when one did (a torque-request callable's named error, its own exception as
    ``__cause__``; or the law's own: an ``ArithmeticError``, ``LinAlgError`` or qpsteer error),
    else None. The last sample is at ``t_end`` exactly when ``status`` is ``"success"``, and
    earlier otherwise.
    """

    t: FloatArray
    theta: FloatArray
    theta_dot: FloatArray
    theta_dot_particular: FloatArray
    theta_dot_null: FloatArray
    h: FloatArray
    hdot: FloatArray
    m: FloatArray
    k: FloatArray
    lam: FloatArray
    torque_error: FloatArray
    null_projection: FloatArray
    torque_projection: FloatArray
    singular: BoolArray
    fallback: BoolArray
    status: str
    message: str
    law: str = ""
    maneuver: str = ""
    method: str = "continuous"
    t_end: float = 0.0
    wall_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)
    error: BaseException | None = None

    _ARRAYS = (
        "t", "theta", "theta_dot", "theta_dot_particular", "theta_dot_null", "h", "hdot", "m", "k",
        "lam", "torque_error", "null_projection", "torque_projection", "singular", "fallback",
    )  # fmt: skip

    @property
    def success(self) -> bool:
        """True when the run reached ``t_end``."""
        return self.status == "success"

    @property
    def fallbacks(self) -> int:
        """Number of samples where the law fell back from its primary method (QP laws)."""
        return int(np.count_nonzero(self.fallback))

    @property
    def max_rate(self) -> FloatArray:
        """Largest gimbal rate magnitude at each sample, rad/s, shape (N,)."""
        return row_abs_max(self.theta_dot)

    @property
    def max_rate_particular(self) -> FloatArray:
        """Largest magnitude of the torque-producing part, rad/s, shape (N,)."""
        return row_abs_max(self.theta_dot_particular)

    def time_above(self, limit: float = 2.0) -> float:
        """Time, s, the largest gimbal rate spends above ``limit`` rad/s (sample-and-hold)."""
        if self.t.size < 2:
            return 0.0
        widths = np.diff(self.t)
        return float(np.sum(widths[self.max_rate[:-1] > limit]))

    def integrated_torque_error(self) -> float:
        """Integral of ``|torque_error|`` over the run, N m s (trapezoidal)."""
        err = row_norm(self.torque_error)
        if self.t.size < 2:
            return 0.0
        return float(np.sum(0.5 * (err[1:] + err[:-1]) * np.diff(self.t)))

    def summary(self, rate_limit: float = DEFAULT_RATE_LIMIT) -> dict[str, Any]:
        """The per-run figures of ``summary.csv``."""
        i = int(np.argmin(self.m))
        return {
            "maneuver": self.maneuver,
            "law": self.law,
            "method": self.method,
            "status": self.status,
            "t_final": float(self.t[-1]),
            "min_m": float(self.m[i]),
            "t_min_m": float(self.t[i]),
            "max_rate": float(np.max(self.max_rate)),
            "time_above_limit": self.time_above(rate_limit),
            "h_final_x": float(self.h[-1, 0]),
            "h_final_y": float(self.h[-1, 1]),
            "h_final_z": float(self.h[-1, 2]),
            "torque_error_integral": self.integrated_torque_error(),
            "max_torque_error": float(np.max(row_norm(self.torque_error))),
            "fallbacks": self.fallbacks,
            "wall_time": self.wall_time,
            "message": self.message,
        }

    def columns(self) -> dict[str, FloatArray]:
        """Flat columns (``theta_1`` ... ``h_z``) for tables and CSV."""
        cols: dict[str, FloatArray] = {}
        for name in self._ARRAYS:
            arr = np.asarray(getattr(self, name))
            if arr.ndim == 1:
                cols[name] = arr
            else:
                suffixes = "xyz" if arr.shape[1] == 3 and name in ("h", "hdot", "torque_error") else None
                for j in range(arr.shape[1]):
                    tag = suffixes[j] if suffixes else str(j + 1)
                    cols[f"{name}_{tag}"] = arr[:, j]
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write one row per sample (header = :meth:`columns` names); returns the path."""
        comment = f"law={self.law} maneuver={self.maneuver} method={self.method} status={self.status} "
        return write_series_csv(path, comment + f"message={self.message}", self.columns())

    def to_npz(self, path: str | Path) -> Path:
        """Write all arrays, the status and the run's settings to a compressed ``.npz``; returns the path.

        :meth:`from_npz` reads it back (``meta`` as JSON; ``error`` is not kept).
        """
        import json

        names = (*self._ARRAYS, *_TEXT, "t_end", "wall_time")
        data = {name: getattr(self, name) for name in names}
        data["meta_json"] = json.dumps(self.meta, default=str)
        return write_npz(path, data)

    @classmethod
    def from_npz(cls, path: str | Path) -> Trajectory:
        """The Trajectory :meth:`to_npz` wrote (also one written before ``t_end`` was kept).

        Raises:
            ParameterError: The file is missing, cannot be read whole (damaged or truncated), or is
                not a trajectory's ``.npz`` (an array is missing or of the wrong kind) (:func:`read_npz`).
        """
        import json

        data = read_npz(path, "a trajectory", (*cls._ARRAYS, "status"))
        _check_shapes(path, data)
        try:
            values: dict[str, Any] = {n: data[n] for n in cls._ARRAYS}
            values.update({n: str(data[n]) for n in _TEXT if n in data})
            values["t_end"] = float(data["t_end"]) if "t_end" in data else float(values["t"][-1])
            values["wall_time"] = float(data["wall_time"]) if "wall_time" in data else 0.0
            values["meta"] = json.loads(str(data["meta_json"])) if "meta_json" in data else {}
            for flag in ("singular", "fallback"):
                values[flag] = values[flag].astype(bool)
            return cls(**values)
        except (TypeError, ValueError, IndexError) as exc:  # arrays of the wrong kind or shape, bad JSON
            raise ParameterError(f"{path} is not a trajectory .npz: {type(exc).__name__}: {exc}") from None

    def to_pandas(self) -> Any:
        """The samples as a :class:`pandas.DataFrame` (the :meth:`columns`, indexed by ``t``).

        The run's ``status``, ``message``, ``law``, ``maneuver`` and ``method`` are in ``df.attrs``.

        Raises:
            OptionalDependencyError: pandas is not installed (an ImportError).
        """
        frame = pandas_module().DataFrame(self.columns()).set_index("t")
        frame.attrs.update({name: getattr(self, name) for name in _TEXT})
        return frame


def write_series_csv(path: str | Path, comment: str, columns: Mapping[str, NDArray[Any]]) -> Path:
    """Write sampled columns as CSV: a ``# comment`` line, a header of the column names, one row per sample.

    Args:
        path: The file to write (overwritten).
        comment: The text of the first line, after ``# `` (one line: the run's law, status, message).
        columns: Name -> values, each of shape (N,); the header lists the names in order.

    Returns:
        The path written.
    """
    p = as_path(path, "path")
    with p.open("w", newline="", encoding="utf-8") as fh:
        fh.write(f"# {comment}\n")
        w = csv.writer(fh)
        w.writerow(columns)
        for row in zip(*(np.asarray(c).tolist() for c in columns.values())):
            w.writerow(row)
    return p


def write_npz(path: str | Path, data: Mapping[str, Any]) -> Path:
    """Write ``data`` (name -> array, number or string) to a compressed ``.npz``; returns the path."""
    p = as_path(path, "path")
    arrays: dict[str, Any] = {name: np.asarray(value) for name, value in data.items()}
    np.savez_compressed(p, **arrays)
    return p


#: The columns of a trajectory file per sample: n (the gimbals) or 3 (a 3-vector); the others are (N,).
_WIDTHS = {"theta": "n", "theta_dot": "n", "theta_dot_particular": "n", "theta_dot_null": "n", "h": 3,
           "hdot": 3, "torque_error": 3}  # fmt: skip


def _check_shapes(path: str | Path, data: Mapping[str, NDArray[Any]]) -> None:
    """ParameterError unless every series of a trajectory file has one row per sample of ``t``."""
    t = data["t"]
    if t.ndim != 1 or t.size == 0 or t.dtype.kind != "f":
        raise ParameterError(f"{path} is not a trajectory .npz: t has shape {t.shape}, dtype {t.dtype}")
    theta = data["theta"]
    n = theta.shape[1] if theta.ndim == 2 and theta.shape[1] >= 1 else 0
    for name in ("theta", *Trajectory._ARRAYS):
        width = _WIDTHS.get(name)
        want: tuple[int, ...] = (t.size,) if width is None else (t.size, n if width == "n" else 3)
        value = data[name]
        if value.shape != want or value.dtype.kind not in "fb" or not n:
            raise ParameterError(
                f"{path} is not a trajectory .npz: {name} has shape {value.shape} ({value.dtype}), "
                f"expected {want if n else '(N, n) with n >= 1 gimbals'}"
            )


def read_npz(path: str | Path, what: str, required: Sequence[str] = ()) -> dict[str, NDArray[Any]]:
    """Every array of the ``.npz`` file at ``path``, loaded (no pickled objects).

    Args:
        path: The file.
        what: What it holds (``"a trajectory"``, ``"an atlas"``), for the message.
        required: The arrays it must hold.

    Raises:
        ParameterError: The file is missing, cannot be read whole (not a zip file, truncated, a
            member that does not decompress, a pickled object array), or lacks a required array;
            the message names the file.
    """
    import zipfile
    import zlib

    p = as_path(path, "path")
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {name: np.array(data[name]) for name in data.files}
    except FileNotFoundError:
        raise ParameterError(f"{p}: no such file ({what} .npz)") from None
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise ParameterError(
            f"{p} cannot be read as {what} .npz ({type(exc).__name__}: {exc}): damaged or truncated? "
            "write it again"
        ) from None
    missing = [name for name in required if name not in arrays]
    if missing:
        raise ParameterError(f"{p} is not {what} .npz (no {', '.join(missing)})")
    return arrays
