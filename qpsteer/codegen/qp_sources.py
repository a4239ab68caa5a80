r"""The QP steering law (``"qp-sr"``, ``"qp-sr+null"``) as dependency-free C: :func:`emit_qp`.

The generated step ``<prefix>rates(theta, hdot, t, theta_dot, info)`` is
:meth:`qpsteer.laws.QPSteering.rates` for the box :math:`[-d, d]^n` (a uniform rate limit),
written out in C99 from the templates ``qpsteer/codegen/c/qp_*`` (:data:`TEMPLATES`): the same
kinematics, SR schedule, null preference, closed-form fast path (box inactive: no solver), normalisation
(:mod:`qpsteer.qp.scaling`), exact box-QP solution and fallback, operation for operation where the
Python path is written out, so the C rates equal the Python law's to rounding.

**The solver.** The Python law hands the normalised QP to a backend (OSQP by default) and then makes
its answer exact with the primal active-set refinement (:func:`qpsteer.qp.refine_active_set`):
the law's answer is the QP's exact minimiser, whichever backend found the active set. The C law
runs that same active-set method (:mod:`qpsteer.qp.active_set`; Cholesky of the free block, a
multiplier check, at most ``4 n + 10`` iterations) directly, started from the closed-form rates
clipped onto the box with the bounds they violate as its first working set, so it needs no
iterative solver in front of it: at n = 4 it ends after one to four 3 x 3 or smaller Cholesky
solves (``benchmarks/bench_codegen_qp.py``). OSQP's own generated solver (``OSQP.codegen(...,
parameters="matrices")``) was measured on the same QPs: about 11 us and 60 ADMM iterations per
warm-started step (p99 40-60 us, up to 875 iterations), and its "solved" answers are off by up to
2.8 rad/s before a refinement, against about 0.6 us for the whole box-active C step. Starting
from the previous step's rates instead (the OSQP-style warm start, ``-DQP_WARM_START=1``) costs
more iterations (mean 2.1 instead of 1.8, at most 7 instead of 4), so the generated law keeps no
state: ``<prefix>reset()`` is a no-op and the step is reentrant. A step that does not converge
takes the Python law's fallback (the closed-form SR rates scaled into the box,
``info.fallback = 1``, status 2). The Python law also falls back when its backend fails (an OSQP
iteration or time limit: its ``step_budget``, its ``max_iter``), which the C law, with no
backend, does not: the C rates are the Python law's whenever its backend succeeds, and the law's
``solver`` and solver settings are not part of the generated code.

**What is fixed at generation.** The array's geometry (the rotor and torque columns of every free
gimbal), ``h_ref``, the SR schedule (``k0``, ``k_max``, ``m_cr``), the null preference
(``lam_max``, ``normalize``) and the rate limit are C constants (exact: written with ``repr``).
Not generated (a :class:`~qpsteer.errors.ParameterError` says which): torque-error ``weights``,
``gimbal_weights``, ``accel_limit``, explicit ``bounds``, ``locked`` or ``hold`` gimbals, a rate limit that
differs between gimbals, ``m_cr`` below :data:`qpsteer.model.kinematics.PINV_SVD_SWITCH`.

**The step's fields.** ``info.iterations`` counts active-set iterations (0 when the box is
inactive), not the Python backend's iterations; ``info.status`` is 0 (solved, or the closed form
inside the box), 2 (fallback) or -1 (a NaN or inf in ``theta`` or ``hdot``: rates 0, every field
0). ``info.singular`` is always 0, as in the Python law. The workspace is on the stack, of a size
fixed at compile time (no allocation); the C calls only the C maths library and ``memcpy``/``memset``.

**Equality with the Python law.** At n = 4 the C repeats the Python law's arithmetic operation for
operation (IEEE doubles, no contraction into FMA: the generated Makefile and the tests build with
``-ffp-contract=off``; the same libm for cos, sin, pow, log and exp), and the rates agree bit for
bit in the tests. At n != 4 the Python law forms ``J^T J`` with numpy (its BLAS rounds
differently); along the null space of J the QP's curvature is only ``k + 1e-8``
(:data:`~qpsteer.qp.K_FLOOR`), so that rounding moves the Python rates by up to about 6e-8 rad/s,
and the C equals the Python law with the Gram matrix summed in plain floats.
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

from qpsteer.errors import ParameterError
from qpsteer.laws.null import M_FLOOR, NondirectionalNull
from qpsteer.laws.protocol import SteeringLaw
from qpsteer.laws.qp import QPSteering
from qpsteer.laws.schedules import null_m_low
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import PINV_SVD_SWITCH
from qpsteer.native import CORE_HEADER
from qpsteer.qp.active_set import box_scale
from qpsteer.qp.problem import K_FLOOR
from qpsteer.qp.scaling import uniform_width
from qpsteer.qp.tolerances import (
    FLUSH,
    HDOT_ZERO,
    KKT_EDGE,
    KKT_TOL,
    MODERATE_REQUEST,
    MULTIPLIER_RTOL,
    NEAR_BOUND,
    NEAR_LINEAR,
    QUAD_FLOOR,
    TINY_FACTOR,
    ZERO_WIDTH,
)

__all__ = [
    "TEMPLATES",
    "c_constants",
    "c_geometry",
    "check_qp",
    "emit_qp",
    "file_names",
    "include_dirs",
    "rate_width",
]

#: The C templates of the QP law (in ``qpsteer/codegen/c/``) and the names of the files they become.
TEMPLATES = {
    "qp_law.h": "{prefix}qp.h",
    "qp_kinematics.c": "{prefix}qp_kinematics.c",
    "qp_solve.c": "{prefix}qp_solve.c",
    "qp_law.c": "{prefix}qp.c",
}

_PREFIX = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


#: The name of the shared C kernels (:data:`qpsteer.native.CORE_HEADER`, copied verbatim).
CORE_NAME = "{prefix}steer_core.h"


def file_names(prefix: str) -> list[str]:
    """The files :func:`emit_qp` writes for ``prefix``: the two private headers and the three C sources."""
    return [CORE_NAME.format(prefix=prefix), *(name.format(prefix=prefix) for name in TEMPLATES.values())]


def check_qp_law(law: SteeringLaw) -> QPSteering:
    """The checks of :func:`check_qp` that need no array: the law's type and parameters.

    Raises:
        ParameterError: Not a :class:`~qpsteer.laws.QPSteering`, a parameter the generated law does
            not have (``weights``, ``gimbal_weights``, ``accel_limit``, ``bounds``, ``locked``,
            ``hold``), ``m_cr`` below :data:`~qpsteer.model.kinematics.PINV_SVD_SWITCH`, or a null
            preference other than the nondirectional one.
    """
    if not isinstance(law, QPSteering):
        raise ParameterError(f"emit_qp generates QPSteering laws, got {type(law).__name__}")
    unsupported = {
        "weights": law.weights is not None,
        "gimbal_weights": law.gimbal_weights is not None,
        "accel_limit": law.accel_limit is not None,
        "bounds": law.bounds is not None,
        "locked": bool(law.locked),
        "hold": bool(law.hold),
    }
    named = [name for name, present in unsupported.items() if present]
    if named:
        raise ParameterError(
            f"the generated QP law has the rate limit only; {law.name!r} sets {', '.join(named)}"
        )
    if law.m_cr < PINV_SVD_SWITCH:
        raise ParameterError(f"the generated QP law needs m_cr >= {PINV_SVD_SWITCH:g}, got {law.m_cr!r}")
    null = law.null
    if null is not None and type(null) is not NondirectionalNull:
        raise ParameterError(
            f"the generated QP law has no null preference (qp-sr) or the nondirectional one "
            f"(qp-sr+null), got {null!r}; on an array of other than 4 CMGs generate qp-sr (the box) "
            "or sr+lg (the gradient null motion, closed form)"
        )
    return law


def check_qp(law: SteeringLaw, array: CMGArray) -> QPSteering:
    """Check that ``law`` on ``array`` can be generated; return it as the QPSteering it is.

    Raises:
        ParameterError: Not a :class:`~qpsteer.laws.QPSteering`, or a parameter the generated law does
            not have (the message names it; see the module docstring; :func:`check_qp_law`), a rate
            limit that differs between gimbals, or the null preference on other than 4 CMGs.
    """
    law = check_qp_law(law)
    n = array.n
    d = rate_width(law, n)
    if d <= ZERO_WIDTH:
        raise ParameterError(
            f"the generated QP law needs one rate limit (> {ZERO_WIDTH:g} rad/s) for every gimbal, "
            f"got {law.rate_limit.tolist()}"
        )
    if law.null is not None and n != 4:
        raise ParameterError(f"the nondirectional null preference needs n = 4 CMGs, the array has {n}")
    return law


def rate_width(law: QPSteering, n: int) -> float:
    """The half-width d of the law's box [-d, d]^n (rad/s); 0 when the rate limit differs between gimbals."""
    lim = law.rate_limit
    limits = [float(lim)] * n if lim.ndim == 0 else [float(v) for v in lim.tolist()]
    if len(limits) != n:
        raise ParameterError(f"rate_limit has {len(limits)} entries, the array has {n} CMGs")
    return uniform_width([-v for v in limits], limits)


def _c(v: float) -> str:
    """A double as an exact C literal (``repr`` round-trips)."""
    return repr(float(v))


def c_geometry(array: CMGArray) -> str:
    """The array's rotor (R) and torque (T) columns as C arrays ``QP_R``, ``QP_T`` (3 x n, N m s)."""
    (R0, R1, R2), (T0, T1, T2) = array.float_rows

    def matrix(name: str, rows: tuple[list[float], ...]) -> str:
        body = ",\n    ".join("{" + ", ".join(_c(v) for v in row) + "}" for row in rows)
        return f"static const double {name}[3][QP_N] = {{\n    {body}\n}};"

    return "\n".join(
        [
            "/* The array: rotor (R) and torque (T) columns, N m s, rows x, y, z. */",
            matrix("QP_R", (R0, R1, R2)),
            matrix("QP_T", (T0, T1, T2)),
        ]
    )


def c_constants(law: SteeringLaw, array: CMGArray) -> str:
    """The law's constants as C macros: the rotor scale, schedule, null preference, box, tolerances.

    Raises:
        ParameterError: As :func:`check_qp`.
    """
    law = check_qp(law, array)
    d = rate_width(law, array.n)
    h_ref = array.h_ref
    null = law.null
    lam_max = null.lam_max if isinstance(null, NondirectionalNull) else 3.0
    scale = box_scale([-d] * array.n, [d] * array.n)
    lines = [
        f"#define QP_SCALE3 {_c(h_ref**3)} /* h_ref^3 */",
        f"#define QP_H2 {_c(h_ref**2)} /* h_ref^2 */",
        "/* The SR schedule and the null preference. */",
        f"#define QP_K0 {_c(law.k0)}",
        f"#define QP_K_MAX {_c(law.k_max)}",
        f"#define QP_M_CR {_c(law.m_cr)}",
        f"#define QP_HAS_NULL {int(null is not None)}",
        f"#define QP_LAM_MAX {_c(lam_max)}",
        f"#define QP_M_LOW {_c(null_m_low(lam_max))}",
        f"#define QP_NORMALIZE {int(isinstance(null, NondirectionalNull) and null.normalize)}",
        f"#define QP_M_FLOOR {_c(M_FLOOR)}",
        "/* The box [-QP_D, QP_D]^N, rad/s, and the tolerances of qpsteer.qp. */",
        f"#define QP_D {_c(d)}",
        f"#define QP_ACTIVE_TOL {_c(1e-9 * (1.0 + scale))}",
        f"#define QP_K_FLOOR {_c(K_FLOOR)}",
        f"#define QP_HDOT_ZERO {_c(HDOT_ZERO)}",
        f"#define QP_MODERATE_LOW {_c(MODERATE_REQUEST[0])}",
        f"#define QP_MODERATE_HIGH {_c(MODERATE_REQUEST[1])}",
        f"#define QP_NEAR_LINEAR {_c(NEAR_LINEAR)}",
        f"#define QP_QUAD_FLOOR {_c(QUAD_FLOOR)}",
        f"#define QP_FLUSH {_c(FLUSH)}",
        f"#define QP_KKT_TOL {_c(KKT_TOL)}",
        f"#define QP_KKT_EDGE {_c(KKT_EDGE)}",
        f"#define QP_NEAR_BOUND {_c(NEAR_BOUND)}",
        f"#define QP_MULTIPLIER_RTOL {_c(MULTIPLIER_RTOL)}",
        f"#define QP_TINY_FACTOR {_c(TINY_FACTOR)}",
        f"#define QP_REFINE_CAP {4 * array.n + 10}",
    ]
    return "\n".join(lines)


def emit_qp(law: SteeringLaw, array: CMGArray, out_dir: Path, prefix: str) -> list[Path]:
    """Write the C source of ``law`` on ``array`` into ``out_dir``; return the sources to compile.

    Writes ``<prefix>steer_core.h`` (the kinematics and schedules, :data:`qpsteer.native.CORE_HEADER`
    as it is, the C the native kernel is built from), ``<prefix>qp.h`` (the law's constants,
    workspace and shared functions), and the sources
    ``<prefix>qp_kinematics.c``, ``<prefix>qp_solve.c`` and ``<prefix>qp.c`` (:func:`file_names`); the
    last defines ``int <prefix>rates(const double theta[N], const double hdot[3], double t, double
    theta_dot[N], <prefix>info *info)`` and ``void <prefix>reset(void)``. They include
    ``<prefix>steer.h`` (written by the framework: ``#define <PREFIX>N``, the ``<prefix>info``
    struct, the prototypes), found through :func:`include_dirs`, and need only ``<math.h>`` and
    ``<string.h>`` (link with ``-lm``). Every function they export starts with ``prefix``.

    Args:
        law: A :class:`~qpsteer.laws.QPSteering` (``"qp-sr"``, ``"qp-sr+null"``) with a uniform rate
            limit (:func:`check_qp`).
        array: The CMG array (n gimbals; n = 4 with the null preference).
        out_dir: The folder to write into (created if missing).
        prefix: The C symbol prefix, e.g. ``"qpsteer_"`` (a C identifier).

    Returns:
        The three C sources to compile (paths in ``out_dir``).

    Raises:
        ParameterError: A law or parameter that is not generated (:func:`check_qp`), or a prefix that
            is not a C identifier.
    """
    if not isinstance(prefix, str) or not _PREFIX.fullmatch(prefix):
        raise ParameterError(f"prefix must be a C identifier (letters, digits, _), got {prefix!r}")
    values = {
        "@CONSTANTS@": c_constants(law, array),
        "@GEOMETRY@": c_geometry(array),
        "@PREFIX_UPPER@": prefix.upper(),
        "@PREFIX@": prefix,
        "@N@": str(array.n),
    }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    folder = resources.files("qpsteer.codegen").joinpath("c")
    # The kinematics and schedules: the native kernel's own C (one source for both C targets).
    core = out / CORE_NAME.format(prefix=prefix)
    core.write_bytes(CORE_HEADER.read_bytes())
    written = [core]
    for template, name in TEMPLATES.items():
        text = folder.joinpath(template).read_text(encoding="utf-8")
        for key, value in values.items():
            text = text.replace(key, value)
        path = out / name.format(prefix=prefix)
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return [p for p in written if p.suffix == ".c"]


def include_dirs(out_dir: Path) -> list[Path]:
    """The header folders the sources of :func:`emit_qp` need: ``out_dir`` (for ``<prefix>steer.h``)."""
    return [Path(out_dir)]
