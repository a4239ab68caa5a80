"""Flight C from the steering laws: :func:`generate` a dependency-free C folder, :func:`load` it back.

``generate(law, array, out_dir, prefix="qpsteer_")`` writes the law's C sources, the header
``<prefix>steer.h``, ``main.c``, ``bench.c``, a Makefile and a CMakeLists.txt; ``load(out_dir)``
compiles them with the system C compiler and returns a :class:`~qpsteer.laws.SteeringLaw` that
calls the C. Importing this package imports neither CasADi nor a compiler; :func:`generate` imports
CasADi.

:class:`~qpsteer.codegen.frame.NativeQPSteering` is the QP law with the generated C doing the work
around its solver, step by step inside Python: the same rates as
:class:`~qpsteer.laws.QPSteering`, bit for bit, at a fraction of its cost per box-active step
(``benchmarks/bench_qp.py``).
"""

from __future__ import annotations

from qpsteer.codegen.build import build_shared, find_compiler
from qpsteer.codegen.frame import NativeQPSteering
from qpsteer.codegen.generate import Generated, generate
from qpsteer.codegen.load import CompiledLaw, load

__all__ = [
    "CompiledLaw",
    "Generated",
    "NativeQPSteering",
    "build_shared",
    "find_compiler",
    "generate",
    "load",
]
