r"""qpsteer's generated C as a Basilisk C++ module: :func:`build_steering` and :func:`load_steering`.

:class:`~qpsteer.basilisk.CMGSteering` runs the law in Python (about 2-3x the law's own cost per
call). For C speed the law is generated as C (:func:`qpsteer.codegen.generate`), wrapped in a C++
Basilisk module of the same messages, settings, locks and diagnostics
(:func:`qpsteer.codegen.basilisk.generate_basilisk`) and compiled with AVSLab's ``bsk-sdk`` package
(headers, runtime and CMake integration for extension authors; the ``basilisk-native`` extra), CMake
and a C++ compiler::

    folder = build_steering("sr+null", qpsteer.pyramid(54.73, 10.0), "build/steer", failures="single")
    steer = load_steering(folder, rate_limit=2.0)   # a Basilisk module: AddModelToTask(..., steer)

``qpsteer codegen --basilisk --build`` does the same from the command line. The build compiles
Basilisk's runtime sources into the module (about a minute on 2 cores; a second build of an
unchanged folder only relinks). **Building compiles the folder's C and C++, and loading runs it**:
review a folder you were handed before you load it.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qpsteer import laws as _laws
from qpsteer._validate import FloatArray, positive_number
from qpsteer.basilisk.steering import GYROSCOPIC, HISTORY, ON_ERROR, history_arrays
from qpsteer.codegen.basilisk import BASILISK_METADATA, generate_basilisk
from qpsteer.errors import (
    CompileError,
    LockedGimbalError,
    OptionalDependencyError,
    ParameterError,
    UnknownNameError,
)
from qpsteer.model.array import CMGArray

__all__ = ["BUILD_TIMEOUT", "NativeStep", "build_steering", "load_steering", "native_steering_class"]

#: Seconds CMake's configure and build may take before :class:`~qpsteer.errors.CompileError`.
BUILD_TIMEOUT = 1800.0


def _sdk_config_dir() -> str:
    try:
        import bsk_sdk
    except ImportError as exc:
        raise OptionalDependencyError(
            f'building a Basilisk C++ module needs bsk-sdk: pip install "qpsteer[basilisk-native]" ({exc})'
        ) from exc
    return str(bsk_sdk.cmake_config_dir())


def _run(cmd: list[str], cwd: Path, timeout: float, what: str) -> None:
    try:
        done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CompileError(f"could not run {' '.join(cmd)} ({what}): {exc}") from exc
    if done.returncode != 0:
        tail = "\n".join((done.stdout + done.stderr).strip().splitlines()[-40:])
        raise CompileError(f"{what} failed (exit {done.returncode}): {' '.join(cmd)}\n{tail}")


def build_steering(
    law: _laws.SteeringLaw | str | None,
    array: CMGArray | None,
    out_dir: str | Path,
    module: str = "qpsteerSteering",
    failures: str = "none",
    rate_limit: float = 2.0,
    jobs: int | None = None,
    timeout: float = BUILD_TIMEOUT,
) -> Path:
    """Generate (unless ``law`` is None) and build a Basilisk C++ module; returns its folder.

    Args:
        law: A law or registered name to generate into ``out_dir``
            (:func:`~qpsteer.codegen.basilisk.generate_basilisk`); None builds the folder as it is.
        array: The array (Basilisk's order); None with ``law=None``.
        out_dir: The module folder.
        module: The module's name (:func:`~qpsteer.codegen.basilisk.generate_basilisk`).
        failures: ``"single"``: with the single-failure variants (``lock`` during a run).
        rate_limit: The module's default rate limit, rad/s.
        jobs: Parallel compile jobs (default: the CPUs this process may use).
        timeout: Seconds each CMake step may take.

    Raises:
        OptionalDependencyError: ``bsk-sdk`` is not installed.
        CompileError: CMake or the compiler is missing or failed (the end of its output is in the message).
        ParameterError: As :func:`~qpsteer.codegen.basilisk.generate_basilisk`; a folder with no module.
    """
    folder = Path(out_dir).resolve()
    if law is not None:
        if array is None:
            raise ParameterError("build_steering needs the array the law is generated for")
        law = _laws.get(law) if isinstance(law, str) else law
        generate_basilisk(law, array, folder, module=module, failures=failures, rate_limit=rate_limit)
    _metadata(folder)
    sdk = _sdk_config_dir()
    cmake = shutil.which("cmake")
    if cmake is None:
        raise CompileError("building a Basilisk C++ module needs CMake (>= 3.18) on the PATH")
    generator = ["-G", "Ninja"] if shutil.which("ninja") else []
    if jobs is None:
        jobs = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    build = folder / "build"
    _run(
        [cmake, "-S", str(folder), "-B", str(build), *generator, f"-Dbsk-sdk_DIR={sdk}",
         f"-DPython3_EXECUTABLE={sys.executable}", "-DCMAKE_BUILD_TYPE=Release"],
        folder, timeout, "CMake's configure",
    )  # fmt: skip
    _run([cmake, "--build", str(build), "-j", str(jobs)], folder, timeout, "the build")
    return folder


def _metadata(folder: Path) -> dict[str, Any]:
    path = folder / BASILISK_METADATA
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ParameterError(
            f"{folder} holds no Basilisk module qpsteer wrote (its {BASILISK_METADATA}: {exc})"
        ) from exc
    if not isinstance(meta, dict) or not isinstance(meta.get("module"), str):
        raise ParameterError(f"{path} is not a module file qpsteer wrote: no module name")
    return meta


@dataclass(frozen=True)
class NativeStep:
    """A native module's last step (the fields of :class:`qpsteer.laws.Step` it has).

    Attributes:
        m, k, lam: The singularity measure, the weighting factor, the null-motion gain.
        singular, fallback: The law's flags.
        torque_error: ``hdot - J theta_dot``, N m, shape (3,).
        status: The generated law's status (0 ok, 1 singular, 2 fallback; negative: the step failed).
        failed: The step took the error path (``on_error``).
    """

    m: float
    k: float
    lam: float
    singular: bool
    fallback: bool
    torque_error: FloatArray
    status: int
    failed: bool


_CLASSES: dict[str, type] = {}


def native_steering_class(out_dir: str | Path) -> type:
    """The Python class of a built module folder (imported once per module name and process).

    Raises:
        ParameterError: No built module in the folder, or a module of the same name from another
            folder is already loaded (give each module its own name).
    """
    folder = Path(out_dir).resolve()
    meta = _metadata(folder)
    name = str(meta["module"])
    where = folder / "build" / "module"
    if not (where / f"{name}.py").is_file():
        raise ParameterError(f"{folder} has not been built: build_steering(None, None, {str(folder)!r})")
    loaded = sys.modules.get(name)
    if loaded is not None:
        if Path(str(loaded.__file__)).resolve().parent != where:
            raise ParameterError(
                f"a Basilisk module {name!r} from {Path(str(loaded.__file__)).parent} is already loaded: "
                "generate this one with another module name"
            )
        return _CLASSES[name]
    sys.path.insert(0, str(where))
    try:
        mod = importlib.import_module(name)
    finally:
        sys.path.remove(str(where))
    base = getattr(mod, str(meta["class"]))
    cls = type(f"Native{meta['class']}", (_Mixin, base), {})
    cls.meta = meta  # type: ignore[attr-defined]
    _CLASSES[name] = cls
    return cls


def load_steering(
    out_dir: str | Path,
    rate_limit: float | None = 2.0,
    gyroscopic: str = "cancel",
    on_error: str = "hold",
    hold_gain: float = 10.0,
    record: bool = False,
) -> Any:
    """A configured instance of the built module in ``out_dir``: a Basilisk module (C++).

    The arguments are :class:`~qpsteer.basilisk.CMGSteering`'s (``on_error="raise"`` logs a
    BSK_ERROR, which ends the run with a BasiliskError); the instance has its ``lock``, ``unlock``,
    ``locked``, ``last_step`` (a :class:`NativeStep`) and ``history()``, and the C++ setters.

    Raises:
        ParameterError: A bad setting, or what :func:`native_steering_class` raises.
        UnknownNameError: An unknown ``gyroscopic`` or ``on_error``.
    """
    _one_of(gyroscopic, GYROSCOPIC, "gyroscopic")
    _one_of(on_error, ON_ERROR, "on_error")
    limit = math.inf if rate_limit is None else positive_number(rate_limit, "rate_limit", "rad/s")
    gain = positive_number(hold_gain, "hold_gain", "1/s", allow_zero=True)
    module = native_steering_class(out_dir)()
    module.setRateLimit(limit)
    module.setGyroscopic(gyroscopic)
    module.setOnError(on_error)
    module.setHoldGain(gain)
    module.setRecord(bool(record))
    return module


def _one_of(value: Any, names: tuple[str, ...], what: str) -> None:
    if value not in names:
        raise UnknownNameError(f"{what} must be one of {', '.join(names)}, got {value!r}")


class _Mixin:
    """The Python side of a native module: qpsteer's errors and CMGSteering's accessors."""

    def setRateLimit(self, limit: float) -> None:
        """The rate limit, rad/s (> 0; ``math.inf``: none)."""
        if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit > 0:
            raise ParameterError(f"rate_limit must be a number > 0 rad/s (inf: none), got {limit!r}")
        super().setRateLimit(float(limit))  # type: ignore[misc]

    def setHoldGain(self, gain: float) -> None:
        """The position loop's gain of a held gimbal, 1/s (>= 0)."""
        super().setHoldGain(positive_number(gain, "hold_gain", "1/s", allow_zero=True))  # type: ignore[misc]

    def setGyroscopic(self, mode: str) -> None:
        """``"cancel"`` or ``"none"`` (:data:`~qpsteer.basilisk.GYROSCOPIC`)."""
        _one_of(mode, GYROSCOPIC, "gyroscopic")
        super().setGyroscopic(mode)  # type: ignore[misc]

    def setOnError(self, mode: str) -> None:
        """``"hold"``, ``"zero"`` or ``"raise"`` (:data:`~qpsteer.basilisk.ON_ERROR`)."""
        _one_of(mode, ON_ERROR, "on_error")
        super().setOnError(mode)  # type: ignore[misc]

    def lock(self, j: int, angle: float | None = None) -> None:
        """Gimbal ``j`` failed: hold it at ``angle`` (rad; None: where it is at the next step).

        Raises:
            LockedGimbalError: ``j`` is not a free gimbal of the array, another gimbal is locked
                already, or the module was generated without the single-failure variants.
            ParameterError: ``angle`` not a finite number.
        """
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)):
            raise LockedGimbalError(f"gimbal index must be an int, got {j!r}")
        if angle is not None and not (isinstance(angle, (int, float)) and math.isfinite(angle)):
            raise ParameterError(f"angle must be a finite number of rad, got {angle!r}")
        try:
            if angle is None:
                super().lockHere(int(j))  # type: ignore[misc]
            else:
                super().lock(int(j), float(angle))  # type: ignore[misc]
        except (IndexError, ValueError) as exc:
            raise LockedGimbalError(str(exc)) from None

    def unlock(self, j: int) -> None:
        """Return gimbal ``j`` to the law.

        Raises:
            LockedGimbalError: ``j`` is not locked during the run.
        """
        try:
            super().unlock(int(j))  # type: ignore[misc]
        except (IndexError, ValueError, TypeError) as exc:
            raise LockedGimbalError(str(exc)) from None

    @property
    def locked(self) -> dict[int, float | None]:
        """The held gimbals: index -> held angle, rad (None: at the next step)."""
        angles = [None if math.isnan(a) else float(a) for a in self.getLockedAngles()]  # type: ignore[attr-defined]
        return dict(zip((int(j) for j in self.getLocked()), angles))  # type: ignore[attr-defined]

    @property
    def last_step(self) -> NativeStep:
        """The last step's diagnostics."""
        return NativeStep(
            float(self.lastM), float(self.lastK), float(self.lastLambda),  # type: ignore[attr-defined]
            bool(self.lastSingular), bool(self.lastFallback),  # type: ignore[attr-defined]
            np.array(list(self.getLastTorqueError()), dtype=np.float64), int(self.lastStatus),  # type: ignore[attr-defined]
            bool(self.lastFailed),  # type: ignore[attr-defined]
        )  # fmt: skip

    def history(self) -> dict[str, FloatArray]:
        """The recorded steps (``record=True``), as :meth:`qpsteer.basilisk.CMGSteering.history`."""
        return history_arrays({name: list(self.getHistory(name)) for name in HISTORY})  # type: ignore[attr-defined]
