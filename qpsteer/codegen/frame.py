r"""The QP law with its step around the solver compiled: :class:`NativeQPSteering`.

A box-active step of :class:`~qpsteer.laws.QPSteering` is mostly Python around the solver: the
kinematics, the SR schedule, the null preference, the closed form, the normalised QP, then the KKT
check or the active-set refinement, the rates' null part and the torque error (``benchmarks/
bench_qp.py``: compare the "backend only" rows with the law's). :class:`NativeQPSteering` runs those
parts as C, the generated QP law's own functions (:mod:`qpsteer.codegen.qp_sources`, the sources
a ``qpsteer codegen`` folder holds, plus ``c/qp_frame.c``, which splits the step around an outside
solver), and keeps the rest of the Python law: the backend (OSQP's persistent workspace, DAQP, any
qpsolvers backend) with its warm start, its step budget and its cold retry, the fallback, the
statuses. Every step equals the Python law's bit for bit, on every backend (the tests compare every
field of every step of the paper's maneuvers and of random states); only the solver's wall time
(``Step.solve_time``) differs.

**When the C runs.** The frame covers what :func:`qpsteer.codegen.qp_sources.check_qp` generates: one
rate limit for every gimbal, no ``weights``, ``gimbal_weights``, ``accel_limit``, ``bounds``,
``locked`` or ``hold``, no null preference or the nondirectional one, ``m_cr >=``
:data:`~qpsteer.model.kinematics.PINV_SVD_SWITCH`, on an array of four CMGs (:data:`FRAME_N`; the
pyramid, the box, a roof of two pairs). Other laws are refused at construction
(:class:`~qpsteer.errors.ParameterError`); on an array the frame does not cover (six CMGs) the
step is the Python law's, and :meth:`~NativeQPSteering.native` says why.

**Compilation.** The frame of a law on an array is compiled once, on the first step on that array or
by :meth:`~NativeQPSteering.prepare` (call it before a control loop starts: the build takes about a
second), into the native cache (:func:`qpsteer.native.cache_dir`), named by the hash of its
sources, compiler and flags, and reused by every later process. Without a C compiler, with
``QPSTEER_NATIVE=0``, or if the build fails, the law steps in Python (the same rates) and
:meth:`~NativeQPSteering.native` says why; nothing is raised.
"""

from __future__ import annotations

import ctypes
import tempfile
import threading
import time
import warnings
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from qpsteer._cc import find_compiler
from qpsteer.codegen.build import inputs_digest
from qpsteer.errors import CompileError, ParameterError
from qpsteer.laws.protocol import Step
from qpsteer.laws.qp import BOX_INACTIVE, QPSteering
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import ArrayState
from qpsteer.qp.scaling import ScaledQP

__all__ = ["FRAME_N", "FRAME_PREFIX", "NativeQPSteering"]

#: The C prefix of a frame's functions.
FRAME_PREFIX = "qpframe_"
#: The frame's template (``qpsteer/codegen/c``), compiled beside the generated QP law's sources.
FRAME_TEMPLATE = "qp_frame.c"
#: The number of CMGs the frame covers: there the generated C repeats the Python law's every operation
#: (at other n the step's null part is computed otherwise, so the rates agree but not every field).
FRAME_N = 4
#: How many arrays' frames one law keeps (the least recently built is dropped beyond).
MAX_FRAMES = 8

_X = 5  # the layout of the frame's output vector (c/qp_frame.c)


class _Frame:
    """One compiled frame: the library's two calls, its workspace and its buffers (one per law and array)."""

    def __init__(self, library: Path, n: int) -> None:
        lib = ctypes.CDLL(str(library))
        p = FRAME_PREFIX
        size = getattr(lib, f"{p}frame_size")
        size.restype, size.argtypes = ctypes.c_size_t, []
        count = getattr(lib, f"{p}frame_out")
        count.restype, count.argtypes = ctypes.c_int, []
        self._lib = lib  # keeps the library loaded
        self._ws = np.zeros(int(size()) // 8 + 1)  # the caller-owned qp_frame, 8-byte aligned
        self.out = np.zeros(int(count()))
        self._theta, self._hdot, self._y = np.zeros(n), np.zeros(3), np.zeros(n)
        setup = getattr(lib, f"{p}frame_setup")
        setup.restype, setup.argtypes = ctypes.c_int, [ctypes.c_void_p] * 4
        finish = getattr(lib, f"{p}frame_finish")
        finish.restype = ctypes.c_int
        finish.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p]
        ws, out = self._ws.ctypes.data, self.out.ctypes.data
        th, hd, y = self._theta.ctypes.data, self._hdot.ctypes.data, self._y.ctypes.data
        self._setup_args = (ws, th, hd, out)
        self._setup, self._finish = setup, finish
        self._finish_ws, self._finish_y, self._out = ws, y, out
        self.n = n

    def setup(self, theta: np.ndarray, hdot: np.ndarray) -> int:
        self._theta[:] = theta
        self._hdot[:] = hdot
        return int(self._setup(*self._setup_args))

    def finish(self, y: list[float], refine: bool) -> int:
        self._y[:] = y
        return int(self._finish(self._finish_ws, self._finish_y, int(refine), self._out))


def _load_frame(law: QPSteering, array: CMGArray) -> _Frame:
    """The compiled frame of ``law`` on ``array``, built into the native cache if not there.

    Raises:
        CompileError: No compiler, or the build failed (:func:`qpsteer.native.load_library`).
    """
    from qpsteer.codegen.generate import generate
    from qpsteer.native import load_library

    cc = find_compiler()
    with tempfile.TemporaryDirectory(prefix="qpframe-") as tmp:
        folder = Path(tmp)
        gen = generate(law, array, folder, prefix=FRAME_PREFIX)
        text = resources.files("qpsteer.codegen").joinpath("c").joinpath(FRAME_TEMPLATE).read_text()
        frame = f"{FRAME_PREFIX}qp_frame.c"
        (folder / frame).write_text(text.replace("@PREFIX@", FRAME_PREFIX), encoding="utf-8")
        sources = [*gen.sources, frame]
        headers = sorted(p.name for p in folder.glob("*.h"))
        inputs = inputs_digest(cc, folder, sources, headers)
        name = f"libqpframe-{inputs[:16]}.so"
        paths = [folder / s for s in sources]
        return load_library(paths, inputs, name, lambda lib: _Frame(lib, array.n), cc, include=[folder])  # type: ignore[no-any-return]


class NativeQPSteering(QPSteering):
    """:class:`~qpsteer.laws.QPSteering` with the step around its solver compiled (module docstring).

    Takes :class:`~qpsteer.laws.QPSteering`'s arguments and gives its rates, bit for bit.

    Raises:
        ParameterError: As :class:`~qpsteer.laws.QPSteering`, and for a parameter the frame does not
            cover: ``weights``, ``gimbal_weights``, ``accel_limit``, ``bounds``, ``locked``, ``hold``,
            a null preference other than :class:`~qpsteer.laws.NondirectionalNull`, ``m_cr`` below
            :data:`~qpsteer.model.kinematics.PINV_SVD_SWITCH`.

    Example:
        >>> import qpsteer
        >>> from qpsteer.codegen.frame import NativeQPSteering
        >>> from qpsteer.laws import NondirectionalNull
        >>> law = NativeQPSteering(null=NondirectionalNull(), solver="daqp")
        >>> why = law.prepare(qpsteer.pyramid())  # None: compiled (or cached)
        >>> step = law.rates(qpsteer.pyramid(), [0.3, -0.2, 0.1, 0.4], [0.0, 0.9, 0.0])
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        from qpsteer.codegen.qp_sources import check_qp_law

        check_qp_law(self)  # the parameters the generated C law has (one rate limit, ...)
        self._frames: dict[int, tuple[CMGArray, _Frame | None, str | None]] = {}
        self._frames_lock = threading.Lock()

    # ---- the frames -------------------------------------------------------------------------

    def native(self, array: CMGArray) -> str | None:
        """None when this law's steps on ``array`` run the compiled frame, else why they run in Python.

        Builds the frame if it was not built yet (:meth:`prepare`).
        """
        return self._frame_entry(array)[2]

    def prepare(self, array: CMGArray) -> str | None:
        """Compile (or load from the cache) the frame for ``array`` now; None, or why it is not used."""
        return self.native(array)

    def _frame_entry(self, array: CMGArray) -> tuple[CMGArray, _Frame | None, str | None]:
        entry = self._frames.get(id(array))
        if entry is not None and entry[0] is array:
            return entry
        with self._frames_lock:
            entry = self._frames.get(id(array))
            if entry is not None and entry[0] is array:
                return entry
            frame, why = self._build(array)
            if len(self._frames) >= MAX_FRAMES:
                self._frames.pop(next(iter(self._frames)))
            entry = (array, frame, why)
            self._frames[id(array)] = entry
            return entry

    def _build(self, array: CMGArray) -> tuple[_Frame | None, str | None]:
        from qpsteer import native
        from qpsteer.codegen.qp_sources import check_qp

        if not native.ENABLED:
            return None, "the native code is switched off (QPSTEER_NATIVE=0)"
        if array.n != FRAME_N:
            return None, (
                f"the frame covers arrays of {FRAME_N} CMGs (the array has {array.n}): only there does the "
                "generated C repeat every number of the Python law, the null part included"
            )
        try:
            check_qp(self, array)
        except ParameterError as exc:
            return None, f"not covered by the frame: {exc}"
        try:
            return _load_frame(self, array), None
        except (CompileError, OSError) as exc:
            why = f"the frame could not be built: {exc}"
            warnings.warn(
                f"{self.name}: {why}; stepping in Python (the same rates)", RuntimeWarning, stacklevel=4
            )
            return None, why

    # ---- the step ---------------------------------------------------------------------------

    def _step_exclusive(self, array: CMGArray, theta: np.ndarray, hdot: np.ndarray) -> Step:
        frame = self._frame_entry(array)[1]
        if frame is None:
            return super()._step_exclusive(array, theta, hdot)
        n = array.n
        _, _, lbl, ubl = self._box(n)
        kind = frame.setup(theta, hdot)
        out = frame.out
        if kind == 0:  # the closed form lies in the box
            flat = out[_X : _X + 3 * n + 3].copy()
            self._prev = flat[:n].tolist()
            return Step._fast(
                theta_dot=flat[:n], particular=flat[n : 2 * n], null=flat[2 * n : 3 * n],
                m=float(out[1]), k=float(out[2]), torque_error=flat[3 * n :], lam=float(out[3]),
                status=BOX_INACTIVE, bound_active=bool(out[4]), extras={"refine_iterations": 0},
            )  # fmt: skip
        closed = out[_X : _X + n].tolist()
        if kind == 2:  # nearly a linear program: the Python law's exact active set, no backend
            return self._box_step(self._setup(array, theta, hdot), closed)
        return self._framed_box_step(frame, array, theta, hdot, lbl, ubl)

    def _framed_box_step(
        self, frame: _Frame, array: CMGArray, theta: np.ndarray, hdot: np.ndarray, lbl: list[float],
        ubl: list[float],
    ) -> Step:  # fmt: skip
        """:meth:`QPSteering._box_step` on the frame's QP: the backend in Python, the rest in C."""
        n = array.n
        out = frame.out
        t0 = time.perf_counter()
        m, k_n, lam = out[1:4].tolist()
        p0 = _X + 3 * n + 3
        P = out[p0 : p0 + n * n].reshape(n, n)  # copies: the backend may keep them past the next step
        q = out[p0 + n * n : p0 + n * n + n]
        P, q = P.copy(), q.copy()
        d = self._d0
        sq = ScaledQP(P, q, list(range(n)), [0.0] * n, [d] * n, lbl, ubl, False, [], [], d)
        y, status, iters, ok = self._call_backend(sq)
        extras: dict[str, Any] = {"refine_iterations": 0}
        if ok:
            ok = frame.finish(y, self.refine) == 1
            if out[3]:  # the refinement ran
                extras = {"refine_iterations": int(out[1]), "refine_converged": bool(out[2])}
                if not self.refine:
                    status = f"{status} (refined: KKT check failed)"
                if not ok:
                    status = f"{status} (not optimal)"
        if not ok:  # the Python law's fallback; x_ref is still in out (finish writes it only on success)
            xr = out[_X + 2 * n : _X + 3 * n].tolist()
            return self._framed_fallback(
                array, theta, hdot, k_n, lam, xr, lbl, ubl, status, iters, extras, t0
            )
        solve_time = time.perf_counter() - t0
        flat = out[_X : _X + 3 * n + 3].copy()
        self._prev = flat[:n].tolist()
        return Step._fast(
            theta_dot=flat[:n], particular=flat[n : 2 * n], null=flat[2 * n : 3 * n], m=m, k=k_n,
            torque_error=flat[3 * n :], lam=lam, status=status, iterations=iters, solve_time=solve_time,
            bound_active=bool(out[4]), extras=extras,
        )  # fmt: skip

    def _framed_fallback(
        self, array: CMGArray, theta: np.ndarray, hdot: np.ndarray, k_n: float, lam: float,
        xr: list[float], lbl: list[float], ubl: list[float], status: str, iters: int,
        extras: dict[str, Any], t0: float,
    ) -> Step:  # fmt: skip
        """The step whose solver failed: :meth:`QPSteering._fallback`, ending as ``_box_step`` does."""
        from qpsteer.laws.base import finish_step

        state = ArrayState(array, theta)
        k = k_n * array.h_ref**2
        xl = self._fallback(state, hdot, k, xr, lbl, ubl)
        inside = self._d0 - max(map(abs, xl))
        solve_time = time.perf_counter() - t0
        null = state.null_part(xl)
        part = [v - w for v, w in zip(xl, null)]
        self._prev = xl
        return finish_step(
            state, hdot, part, null, k_n, lam, False, total=xl, fallback=True, status=status,
            iterations=iters, solve_time=solve_time, bound_active=inside <= self._active_tol, extras=extras,
        )  # fmt: skip

    # ---- copies -----------------------------------------------------------------------------

    def __getstate__(self) -> dict[str, Any]:
        """As :class:`~qpsteer.laws.QPSteering`'s, without the frames (a copy builds or loads its own)."""
        state = super().__getstate__()
        state.pop("_frames", None)
        state.pop("_frames_lock", None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        self._frames = {}
        self._frames_lock = threading.Lock()
