r"""Compiled kernels: C built with the system compiler on first use, cached, optional.

Two kernels: the batched laws' damped step (``damped.c``, below) and the attitude loop's rigid
plant (``plant.c``: :func:`plant_kernel`, the RK4 of :meth:`qpsteer.attitude.plant.Plant.rk4` with
the Python code's operations in the same order and the same libm ``cos``, ``sin`` and ``sqrt`` that
Python's math module calls, so every step gives Python's bits; without it the plant runs in Python).

``law.rates_batch`` of ``mp``, ``sr``, ``null`` and ``sr+null`` (the paper's four laws, and the
``null:normalized`` variants) runs :func:`damped_kernel`, a C loop over the states (``damped.c``
next to this file), when one is available, and the numpy path of
:class:`qpsteer.model.kinematics_batch.BatchState` otherwise. The C performs the numpy path's operations
in the same order, in IEEE double arithmetic without fused multiply-add, and calls no
transcendental function: it takes the cosines and sines of the gimbal angles from numpy
(:func:`qpsteer.model.kinematics_batch.trig`, as the numpy path does), computes the powers of eq. (5) as
products, and calls only ``sqrt`` (correctly rounded on every CPU) and ``fmin`` (exact) of libm.
So each row is bitwise the numpy row on any CPU, whatever SIMD code numpy's functions run (the
tests check it, and that the kernel calls nothing else). It runs without the GIL (numpy's cos and
sin too), so the rows split over threads scale with the cores. :attr:`qpsteer.laws.StepBatch.kernel`
says which path ran.

The kernel is compiled once per source, compiler and flags into :func:`cache_dir` (named by their
hash), then loaded from there by every process, a Dask worker's included. Without a C compiler, or
if the build fails, the batched laws use numpy and :func:`status` says why; nothing is raised.

Environment:
    ``QPSTEER_NATIVE=0`` (or ``false``, ``no``, ``off``): never build or load the kernel (the same as
    setting :data:`ENABLED` to False).
    ``QPSTEER_CACHE``: the cache folder (default ``$XDG_CACHE_HOME/qpsteer`` or ``~/.cache/qpsteer``;
    the system temporary folder when that is not writable).
    ``CC``: the C compiler (default the first of ``cc``, ``gcc``, ``clang``).
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import stat
import sys
import tempfile
import threading
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from qpsteer._cc import CFLAGS, SHARED_FLAGS, build_verified, find_compiler
from qpsteer.errors import CompileError, ShapeError
from qpsteer.model.kinematics_batch import trig

__all__ = [
    "ENABLED",
    "KERNEL_VERSION",
    "LIBM_CALLS",
    "PLANT_LIBM_CALLS",
    "PLANT_SOURCE",
    "PLANT_VERSION",
    "DampedKernel",
    "DampedOutputs",
    "PlantKernel",
    "available",
    "cache_dir",
    "damped_kernel",
    "load_library",
    "plant_kernel",
    "reset",
    "status",
]

#: The ABI version of ``damped.c`` this module calls (``qpsteer_native_version()`` must return it).
KERNEL_VERSION = 2
#: The functions of libm that ``damped.c`` and ``steer_core.h`` may call: each gives the same bits on
#: every CPU and in numpy (``sqrt`` is correctly rounded by IEEE 754, ``fmin`` returns one of its arguments).
#: ``tests/native/test_native.py`` fails if the source or the built library calls any other.
LIBM_CALLS = ("sqrt", "fmin")
#: Rows whose cosines and sines numpy takes at once before the kernel runs on them: the temporary
#: (rows, n) arrays stay small whatever N is (measured: as fast as one pass over all the rows).
TRIG_BLOCK = 8192
#: Whether the batched laws may use the compiled kernel (from ``QPSTEER_NATIVE``; set it to False
#: to force the numpy path, for instance to compare the two).
ENABLED: bool = os.environ.get("QPSTEER_NATIVE", "").strip().lower() not in ("0", "false", "no", "off")
SOURCE = Path(__file__).with_name("damped.c")
#: The one C form of the kinematics and schedules, shared with the generated flight C
#: (:mod:`qpsteer.codegen.qp_sources` copies it beside the law's sources).
CORE_HEADER = Path(__file__).with_name("steer_core.h")
#: Every file the kernel is built from (their bytes name the cached library).
SOURCES = (SOURCE, CORE_HEADER)

_P, _D, _I, _L = ctypes.c_void_p, ctypes.c_double, ctypes.c_int, ctypes.c_long
_ARGTYPES: list[Any] = [_L, _I, _P, _P, _D, _D, _D, _P, _P, _P, _I, _D, _D, _D, _I, _D, _D, _D, *([_P] * 8)]


class DampedKernel:
    """The loaded ``qpsteer_damped_batch`` of ``damped.c``: the damped step over a range of rows.

    Attributes:
        path: The shared library.
        maxn: The most CMGs the kernel takes.
    """

    def __init__(self, path: Path) -> None:
        lib = ctypes.CDLL(str(path))
        version = int(lib.qpsteer_native_version())
        if version != KERNEL_VERSION:
            raise OSError(f"{path} is kernel version {version}, expected {KERNEL_VERSION}")
        self.path = path
        self.maxn = int(lib.qpsteer_native_maxn())
        self._fn = lib.qpsteer_damped_batch
        self._fn.argtypes = _ARGTYPES
        self._fn.restype = None
        self._lib = lib

    @staticmethod
    def outputs(N: int, n: int) -> DampedOutputs:
        """Fresh outputs for N states of n CMGs: the float fields are views of one buffer.

        One buffer instead of seven arrays: numpy asks Linux for huge pages (madvise) for an allocation
        of 4 MiB and more (N above ~30,000 for n = 4), which saves most of the page faults of fresh
        output memory (measured: a quarter of the time of a batch of 100,000 states).
        """
        buffer = np.empty((3 * n + 6) * N)
        views, start = [], 0
        for w in (n, n, n, 1, 1, 1, 3):
            part = buffer[start * N : (start + w) * N]
            views.append(part.reshape(N, w) if w > 1 else part)
            start += w
        td, pa, nu, m, k, lam, err = views
        return DampedOutputs(buffer, td, pa, nu, m, k, lam, err, np.empty(N, dtype=np.uint8))

    def prepare(
        self,
        geometry: tuple[np.ndarray, np.ndarray, float, float, float],
        theta: np.ndarray,
        hdot: np.ndarray,
        schedule: tuple[int, float, float, float],
        null: tuple[int, float, float, float],
        out: DampedOutputs,
    ) -> Callable[[range], None]:
        r"""A function that evaluates a range of rows into ``out`` (the GIL is released meanwhile).

        Ranges of one batch may run at once on several threads; the arrays must outlive the calls.
        Each call takes the cosines and sines of its rows' angles from numpy
        (:func:`~qpsteer.model.kinematics_batch.trig`) and passes them to the kernel.

        Args:
            geometry: ``(R, T, h_ref^3, h_ref^2, PINV_SVD_SWITCH h_ref^3)``, R and T C-contiguous (3, n).
            theta: Gimbal angles, C-contiguous float (N, n), rad.
            hdot: Requests, C-contiguous float (N, 3), N m.
            schedule: ``(0, 0, 0, 0)`` for k = 0, or ``(1, k0, k_max, m_cr)`` for the SR schedule.
            null: ``(mode, lam_max, m_low, M_FLOOR)``, mode 0 (none), 1 (lambda n / h_ref^3) or 2
                (lambda n / m).
            out: From :meth:`outputs` (N, n), written in place.

        Raises:
            ShapeError: ``out`` or ``hdot`` is not for the N states of ``theta``.
        """
        N, n = theta.shape
        if out.theta_dot.shape != (N, n) or hdot.shape != (N, 3):
            raise ShapeError(
                f"outputs {out.theta_dot.shape} and hdot {hdot.shape} do not match theta {theta.shape}"
            )
        R, T, scale3, h2, svd_thr = geometry
        row = 8 * n  # bytes per (N, n) row
        base = out.buffer.ctypes.data
        m = base + 3 * row * N
        return _Prepared(
            fn=self._fn, n=n, row=row, head=(R.ctypes.data, T.ctypes.data, scale3, h2, svd_thr),
            theta=theta, hdot=hdot.ctypes.data, flags=(*schedule, *null),
            outs=(base, base + row * N, base + 2 * row * N, m, m + 8 * N, m + 16 * N, m + 24 * N),
            redo=out.redo.ctypes.data, arrays=(R, T, theta, hdot, out),
        )  # fmt: skip


@dataclass(frozen=True)
class _Prepared:
    """:meth:`DampedKernel.prepare`'s function: one batch's addresses, and its arrays (kept alive)."""

    fn: Any
    n: int
    row: int
    head: tuple[Any, ...]
    theta: np.ndarray
    hdot: int
    flags: tuple[Any, ...]
    outs: tuple[int, ...]
    redo: int
    arrays: tuple[Any, ...]  # the memory behind the addresses

    def __call__(self, rows: range) -> None:
        """Evaluate the rows ``rows`` (a range within the batch), :data:`TRIG_BLOCK` rows at a time."""
        row = self.row
        td, pa, nu, m, k, lam, err = self.outs
        for a in range(rows.start, rows.stop, TRIG_BLOCK):
            b = min(a + TRIG_BLOCK, rows.stop)
            c, s = trig(self.theta[a:b])
            self.fn(
                b - a, self.n, *self.head, c.ctypes.data, s.ctypes.data, self.hdot + a * 24, *self.flags,
                td + a * row, pa + a * row, nu + a * row, m + a * 8, k + a * 8, lam + a * 8, err + a * 24,
                self.redo + a,
            )  # fmt: skip


class DampedOutputs(NamedTuple):
    """The kernel's outputs for N states: one float ``buffer`` and its views, and ``redo``."""

    buffer: np.ndarray
    theta_dot: np.ndarray
    particular: np.ndarray
    null: np.ndarray
    m: np.ndarray
    k: np.ndarray
    lam: np.ndarray
    torque_error: np.ndarray
    redo: np.ndarray


_LOCK = threading.Lock()
_STATE: dict[str, object] = {}


def _new_lock_after_fork() -> None:
    """In a forked child the lock may have been held by a parent thread that does not exist there."""
    global _LOCK
    _LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_new_lock_after_fork)


def cache_dir() -> Path:
    """The folder of the compiled kernels (``native/`` under the cache).

    The cache is ``QPSTEER_CACHE``, else ``$XDG_CACHE_HOME/qpsteer``, else ``~/.cache/qpsteer``.
    """
    env = os.environ.get("QPSTEER_CACHE", "").strip()
    if env:
        return Path(env).expanduser() / "native"
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "qpsteer" / "native"


def _inputs(cc: str) -> str:
    """The SHA-256 of what the kernel is built from: the sources, the compiler, the flags, the platform."""
    digest = hashlib.sha256(json.dumps([cc, CFLAGS, SHARED_FLAGS, sys.platform, KERNEL_VERSION]).encode())
    for path in SOURCES:
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _library_name(cc: str) -> str:
    """``libqpsteer_damped-<hash>.so``, the hash of the source, the compiler, the flags and the platform."""
    return f"libqpsteer_damped-{_inputs(cc)[:16]}.so"


def _private_folder(folder: Path) -> None:
    """Create ``folder`` (mode 0700) if needed; refuse one that another user could write to.

    A library loaded from a folder that others can write is code they chose: the temporary
    folder's ``qpsteer-<uid>`` (a predictable name) and a shared ``QPSTEER_CACHE`` are checked,
    and so is every parent folder (writable by others only with the sticky bit, as ``/tmp``).

    Raises:
        OSError: The folder cannot be created, is not a folder, is not owned by this user, or is
            writable by its group or by others.
    """
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    for parent in folder.resolve().parents:  # whoever can rename a parent can replace the folder
        pst = parent.stat()
        sticky = bool(pst.st_mode & stat.S_ISVTX)  # /tmp: others may not rename what is ours
        if pst.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not sticky:
            raise OSError(f"{parent}, a parent of {folder}, is writable by its group or by others")
        if hasattr(os, "getuid") and pst.st_uid not in (0, os.getuid()) and not sticky:
            raise OSError(f"{parent}, a parent of {folder}, belongs to another user (uid {pst.st_uid})")
    st = folder.stat()
    if not stat.S_ISDIR(st.st_mode):
        raise OSError(f"{folder} is not a folder")
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise OSError(f"{folder} belongs to another user (uid {st.st_uid}): not loading code from it")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise OSError(f"{folder} is writable by its group or by others: not loading code from it")


def _load() -> DampedKernel:
    """Load the cached kernel, building it first if needed (in the cache, else in the temporary folder).

    Raises:
        CompileError: No compiler, or every build failed.
        OSError: A built library could not be loaded.
    """
    cc = find_compiler()
    return load_library([SOURCE], _inputs(cc), _library_name(cc), DampedKernel, cc)


def load_library(
    sources: Sequence[Path], inputs: str, name: str, factory: Callable[[Path], Any], cc: str,
    include: Sequence[Path] = (),
) -> Any:  # fmt: skip
    """``factory(library)`` of ``sources`` built (verified by ``inputs``) as ``name`` in the cache, else /tmp.

    The library is built only into a private folder (:func:`_private_folder`) and loaded only when
    its manifest says it was built from ``inputs`` (the kernels here, and the compiled frame of
    :class:`qpsteer.codegen.frame.NativeQPSteering`).

    Raises:
        CompileError: Every build failed (each folder's reason in the message).
    """
    folders = [
        cache_dir(),
        Path(tempfile.gettempdir()) / f"qpsteer-{os.getuid() if hasattr(os, 'getuid') else 0}",
    ]
    errors: list[str] = []
    for folder in folders:
        lib = folder / name
        try:
            _private_folder(folder)
            # only a library whose bytes are those built from these sources is loaded (one cut
            # short by a full disk passes dlopen's checks and dies of SIGBUS when called)
            build_verified(cc, sources, lib, inputs, include=include)
            try:
                return factory(lib)
            except (OSError, AttributeError):  # verified but unloadable (a missing symbol): rebuild
                lib.unlink(missing_ok=True)
                build_verified(cc, sources, lib, inputs, include=include)
                return factory(lib)
        except (OSError, AttributeError, CompileError) as exc:
            errors.append(f"{folder}: {exc}")
    names = ", ".join(s.name for s in sources)
    raise CompileError(f"could not build the native kernel {names}: " + "; ".join(errors))


def damped_kernel() -> DampedKernel | None:
    """The compiled damped-step kernel, built and loaded on the first call; None if unavailable.

    Unavailable means :data:`ENABLED` is False, or no C compiler was found, or the build or the load
    failed (:func:`status` says which). A failure is remembered: :func:`reset` tries again.
    """
    return _kernel("kernel", "error", _load, "the batched laws use numpy")  # type: ignore[no-any-return]


def _kernel(key: str, error_key: str, load: Callable[[], Any], fallback: str) -> Any:
    """The kernel ``_STATE[key]``, loaded once by ``load``; a failure remembered in ``_STATE[error_key]``.

    A failure while a compiler exists is worth one warning, saying what runs instead (``fallback``).
    """
    if not ENABLED:
        return None
    kernel = _STATE.get(key)
    if kernel is not None or error_key in _STATE:
        return kernel
    with _LOCK:
        if key not in _STATE and error_key not in _STATE:
            try:
                _STATE[key] = load()
            except (OSError, CompileError) as exc:
                _STATE[error_key] = str(exc)
                if find_compiler_quietly() is not None:  # a compiler but no kernel: say it once
                    warnings.warn(
                        f"qpsteer's native kernel could not be built or loaded; {fallback} "
                        f"(same results, slower): {exc}",
                        RuntimeWarning,
                        stacklevel=4,
                    )
        return _STATE.get(key)


#: The ABI version of ``plant.c`` (``qpsteer_plant_version()`` must return it).
PLANT_VERSION = 2
#: The rigid plant's RK4 (:meth:`qpsteer.attitude.plant.Plant.rk4`) in C.
PLANT_SOURCE = Path(__file__).with_name("plant.c")
#: The functions of libm that ``plant.c`` may call: those Python's ``math.cos``, ``math.sin`` and
#: ``math.sqrt`` call, so the kernel's bits are the Python plant's (``tests/native/test_plant_kernel.py``).
PLANT_LIBM_CALLS = ("cos", "sin", "sqrt")


class PlantKernel:
    """The loaded ``qpsteer_plant_rk4`` of ``plant.c``: the rigid plant's RK4 steps, Python's bits.

    Attributes:
        path: The shared library.
        maxn: The most CMGs it takes.
    """

    def __init__(self, path: Path) -> None:
        lib = ctypes.CDLL(str(path))
        version = int(lib.qpsteer_plant_version())
        if version != PLANT_VERSION:
            raise OSError(f"{path} is plant kernel version {version}, expected {PLANT_VERSION}")
        self.path = path
        self.maxn = int(lib.qpsteer_plant_maxn())
        fn = lib.qpsteer_plant_rk4
        fn.argtypes = [_I, _P, _P, _P, _P, _P, _I, _D, _I, _D, _P, _D, _I, _P]
        fn.restype = _I
        self.rk4 = fn
        rows = lib.qpsteer_plant_rk4_rows
        rows.argtypes = [_I, _I, _P, _P, _P, _P, _P, _I, _D, _I, _D, _P, _D, _I, _P, _P]
        rows.restype = None
        #: ``qpsteer_plant_rk4_rows``: the same steps on many states (count first, then rk4's arguments
        #: with u and y as rows, and an int per row for its return value).
        self.rk4_rows = rows
        self._lib = lib


def _plant_inputs(cc: str) -> str:
    digest = hashlib.sha256(json.dumps([cc, CFLAGS, SHARED_FLAGS, sys.platform, PLANT_VERSION]).encode())
    digest.update(PLANT_SOURCE.read_bytes())
    return digest.hexdigest()


def plant_kernel() -> PlantKernel | None:
    """The compiled plant kernel, built and loaded on first use; None if unavailable (see damped_kernel).

    Without it :class:`~qpsteer.attitude.plant.Plant` integrates in Python (the same bits, slower).
    """

    def load() -> PlantKernel:
        cc = find_compiler()
        inputs = _plant_inputs(cc)
        return load_library([PLANT_SOURCE], inputs, f"libqpsteer_plant-{inputs[:16]}.so", PlantKernel, cc)  # type: ignore[no-any-return]

    return _kernel("plant", "plant_error", load, "the attitude loop integrates in Python")  # type: ignore[no-any-return]


def find_compiler_quietly() -> str | None:
    """The C compiler, or None without one (no compiler is not worth a warning: numpy is the path)."""
    try:
        return find_compiler()
    except CompileError:
        return None


def available() -> bool:
    """Whether the batched laws run the compiled kernel (building it now if needed)."""
    return damped_kernel() is not None


def status() -> str:
    """One line: the loaded kernel's path, or why the batched laws use numpy."""
    kernel = damped_kernel()
    if kernel is not None:
        return f"native kernel loaded: {kernel.path}"
    if not ENABLED:
        return "native kernel disabled (QPSTEER_NATIVE=0 or qpsteer.native.ENABLED = False): numpy"
    return f"native kernel unavailable, numpy is used: {_STATE.get('error', 'unknown')}"


def reset() -> None:
    """Forget the loaded kernel or the remembered failure (the next batched call loads again)."""
    with _LOCK:
        _STATE.clear()
