"""A generated C law as a :class:`~qpsteer.laws.SteeringLaw`: :func:`load` (software in the loop).

``load(out_dir)`` builds the folder's shared library (or reuses it, :func:`build_shared`), binds
``<prefix>rates`` and ``<prefix>reset`` with ctypes and returns a :class:`CompiledLaw`: its
``rates``, ``rates_batch`` and the simulator's ``_step_at`` call the C, so
``qpsteer.simulate(array, load(out_dir), maneuver)`` runs the flight code in the loop.

The C is fixed to the array it was generated for: a step on an array of other geometry raises
:class:`~qpsteer.errors.GeometryError`. Inputs are checked as for the Python laws (the same
errors, the same request range) before the C sees them.
"""

from __future__ import annotations

import ctypes
import threading
from pathlib import Path
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_path, check_request
from qpsteer.codegen.build import build_shared, read_metadata
from qpsteer.codegen.generate import geometry_digest
from qpsteer.errors import GeometryError, NonFiniteError
from qpsteer.laws.protocol import SteeringLaw, Step
from qpsteer.model.array import CMGArray

__all__ = ["CompiledLaw", "load"]

#: ``info.status`` of the C interface, as the :class:`Step` status of a QP law (0: see :func:`_qp_status`).
_QP_STATUS = {1: "singular", 2: "fallback"}

#: ``Step.status`` of a C QP step whose box was active (the C's exact active set, no backend).
C_ACTIVE_SET = "exact (C active set)"


def _qp_status(status: int, iterations: int) -> str:
    """The Step status of a C QP step: the Python law's box-inactive status when no QP was solved."""
    if status == 0:
        from qpsteer.laws.qp import BOX_INACTIVE

        return BOX_INACTIVE if iterations == 0 else C_ACTIVE_SET
    return _QP_STATUS.get(status, str(status))


class CompiledLaw(SteeringLaw):
    """The steering law of a generated C folder, called through ctypes (build with :func:`load`).

    Attributes:
        out_dir: The generated folder.
        library: The shared library in use.
        meta: The folder's ``law.json`` (law name and repr, n, prefix, geometry digest, sources).
    """

    def __init__(self, out_dir: str | Path, compiler: str | None = None) -> None:
        self.out_dir = as_path(out_dir, "out_dir").resolve()
        self.meta = read_metadata(self.out_dir)
        self.name = str(self.meta["law"])
        self.n = int(self.meta["n"])  # type: ignore[call-overload]
        self.stateful = bool(self.meta["stateful"])
        self._closed_form = bool(self.meta["closed_form"])
        self._compiler = compiler
        self.library = build_shared(self.out_dir, compiler)
        self._mutex = threading.Lock()
        self._array: CMGArray | None = None
        prefix = str(self.meta["prefix"])
        self._lib = ctypes.CDLL(str(self.library))
        self._rates = getattr(self._lib, f"{prefix}rates")
        self._rates.argtypes = [
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_double,
            ctypes.c_void_p,
            ctypes.c_void_p,
        ]
        self._rates.restype = ctypes.c_int
        self._reset = getattr(self._lib, f"{prefix}reset")
        self._reset.argtypes = []
        self._reset.restype = None

    def _check_array(self, array: CMGArray) -> None:
        if array.n != self.n or geometry_digest(array) != self.meta["geometry"]:
            raise GeometryError(
                f"the C law in {self.out_dir} was generated for another array ({self.n} CMGs, geometry "
                f"{str(self.meta['geometry'])[:12]}...); generate it for this one"
            )
        self._array = array

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        return self._step_at(array, theta, hdot, 0.0)

    def _step_at(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> Step:
        if array is not self._array:
            self._check_array(array)
        check_request(hdot.tolist(), array.h_ref)
        n = self.n
        th = np.ascontiguousarray(theta, dtype=float)
        hd = np.ascontiguousarray(hdot, dtype=float)
        # theta_dot (n), then the info struct: particular, null (n each), torque_error (3), m, k,
        # lam, and five ints in the room of three doubles (the struct's size, padding included).
        buf = np.zeros(3 * n + 9)
        addr = buf.ctypes.data
        if self._closed_form:  # reentrant C: no lock
            status = self._rates(th.ctypes.data, hd.ctypes.data, t, addr, addr + 8 * n)
        else:
            with self._mutex:
                status = self._rates(th.ctypes.data, hd.ctypes.data, t, addr, addr + 8 * n)
        if status < 0:
            raise NonFiniteError(f"the C law {self.name!r} refused its input (status {status})")
        singular, fallback, _, iterations, bound = buf[3 * n + 6 :].view(np.int32)[:5].tolist()
        return Step._fast(
            theta_dot=buf[:n],
            particular=buf[n : 2 * n],
            null=buf[2 * n : 3 * n],
            m=float(buf[3 * n + 3]),
            k=float(buf[3 * n + 4]),
            torque_error=buf[3 * n : 3 * n + 3],
            singular=bool(singular),
            lam=float(buf[3 * n + 5]),
            fallback=bool(fallback),
            status="closed-form" if self._closed_form else _qp_status(status, iterations),
            iterations=int(iterations),
            bound_active=bool(bound),
        )

    def reset(self) -> None:
        """Call the C ``<prefix>reset()`` (forget the warm start of a QP law)."""
        with self._mutex:
            self._reset()

    def params(self) -> dict[str, Any]:
        """The generated folder and the law it was generated from."""
        return {"out_dir": str(self.out_dir), "law": self.meta["law_repr"]}

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickle as the folder: the copy loads the same (cached) library."""
        return (load, (self.out_dir, self._compiler))


def load(out_dir: str | Path, compiler: str | None = None) -> CompiledLaw:
    """The generated C law in ``out_dir`` as a steering law (its library built or reused).

    Args:
        out_dir: A folder written by :func:`qpsteer.codegen.generate`.
        compiler: The C compiler (default: ``$CC``, ``cc``, ``gcc`` or ``clang``).

    Returns:
        A :class:`CompiledLaw` whose ``exact`` and ``timed`` are those of the generated law.

    Raises:
        ParameterError: ``out_dir`` holds no generated law.
        CompileError: No compiler, or the build failed.
    """
    meta = read_metadata(out_dir)
    cls = type("CompiledLaw", (CompiledLaw,), {"exact": bool(meta["exact"]), "timed": bool(meta["timed"])})
    law: CompiledLaw = cls(out_dir, compiler)
    return law
