r"""A steering law as a Basilisk C++ module: :func:`generate_basilisk` writes its folder.

The folder holds the generated law (``law/``: a :func:`~qpsteer.codegen.generate` folder, or a
:func:`~qpsteer.codegen.failover.generate_failover` folder with ``failures="single"``), the whole
array's momentum as CasADi's C (from :func:`qpsteer.model.symbolic.momentum_expr`, for the
``gyroscopic="cancel"`` request), the module ``<module>.h``/``.cpp`` and its SWIG interface
``<module>.i``, a ``CMakeLists.txt`` for the ``bsk-sdk`` package and ``basilisk.json`` (what was
generated, read by :func:`qpsteer.basilisk.native.load_steering`)::

    out/
      law/                  the generated C law (prefix <module>_)
      <module>_momentum.c/.h
      <module>.h, <module>.cpp, <module>.i, CMakeLists.txt, basilisk.json

The module is the C form of :class:`qpsteer.basilisk.CMGSteering`: the same messages, settings
(rate limit, ``gyroscopic``, ``on_error``, hold gain), locks and diagnostics. Writing the folder
needs CasADi only; building it (:func:`qpsteer.basilisk.native.build_steering`) needs Basilisk,
``bsk-sdk``, CMake and a C++ compiler.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from qpsteer.codegen.generate import _render, generate
from qpsteer.errors import ParameterError
from qpsteer.laws.protocol import SteeringLaw
from qpsteer.model.array import CMGArray, check_array

__all__ = ["BASILISK_METADATA", "FAILURES", "MODULE_NAME", "BasiliskModule", "generate_basilisk"]

#: The metadata file of a module folder.
BASILISK_METADATA = "basilisk.json"
#: ``generate_basilisk(failures=...)``: the law alone, or with one variant per single failure (lock).
FAILURES = ("none", "single")
#: A module name: a Python module and a C identifier (its class is the name capitalised).
MODULE_NAME = re.compile(r"[a-z][A-Za-z0-9]{0,39}\Z")
#: Basilisk's payload arrays have this many entries (``MAX_EFF_CNT``).
_MAX_VSCMG = 36
_INFINITY = "std::numeric_limits<double>::infinity()"


@dataclass(frozen=True)
class BasiliskModule:
    """What :func:`generate_basilisk` wrote.

    Attributes:
        out_dir: The folder.
        module: The Python module name (``qpsteerSteering``); ``class_name`` its class.
        class_name: The C++ class (the module name capitalised).
        law: The law's name.
        n_total: The VSCMGs of the whole array (Basilisk's numbering).
        free: The ones the array steers (its locked ones excluded).
        failures: ``"none"`` or ``"single"`` (:data:`FAILURES`).
    """

    out_dir: Path
    module: str
    class_name: str
    law: str
    n_total: int
    free: tuple[int, ...]
    failures: str


def _whole(array: CMGArray) -> CMGArray:
    return array.parent if array.parent is not None else array


def generate_basilisk(
    law: SteeringLaw,
    array: CMGArray,
    out_dir: str | Path,
    module: str = "qpsteerSteering",
    failures: str = "none",
    rate_limit: float = 2.0,
) -> BasiliskModule:
    """Write ``law`` on ``array`` as a Basilisk C++ module folder in ``out_dir`` (see the module).

    Args:
        law: A law :func:`~qpsteer.codegen.generate` can write (closed-form or QP).
        array: The array in Basilisk's order; a ``with_locked`` array steers its free gimbals and
            the module holds its locked ones at their angles.
        out_dir: The folder (created; a module folder there is replaced).
        module: The module's name, a lower-camel-case identifier (``MODULE_NAME``): modules with
            different names can be loaded in one process, two with the same name cannot.
        failures: ``"single"`` also writes one variant per single failure, so ``lock(j)`` can fail
            a gimbal during a run (the law of the others steers them).
        rate_limit: The module's default rate limit, rad/s (``setRateLimit`` changes it).

    Returns:
        A :class:`BasiliskModule`.

    Raises:
        ParameterError: A bad module name, ``failures`` or ``rate_limit``, more than 36 CMGs, or
            what :func:`~qpsteer.codegen.generate` raises for the law.
    """
    from qpsteer import __version__

    whole = _check(array, module, failures, rate_limit)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    law_dir = out / "law"
    if law_dir.exists():
        shutil.rmtree(law_dir)
    c_sources, include_dirs, law_values = _law(law, array, law_dir, f"{module}_", failures)
    sizes = _momentum(whole, out, module)
    c_sources.append(f"{module}_momentum.c")
    class_name = module[0].upper() + module[1:]
    free = [int(i) for i in array.free]
    locked = [int(i) for i in array.locked]
    values = {
        "MODULE": module,
        "CLASS": class_name,
        "GUARD": f"{module.upper()}_H",
        "LAW": law.name,
        "VERSION": __version__,
        "N_TOTAL": str(whole.n),
        "N_FREE": str(len(free)),
        "FREE": ", ".join(map(str, free)),
        "N_LOCKED": str(len(locked)),
        "LOCKED": ", ".join(map(str, locked)) or "0",
        "LOCKED_ANGLES": ", ".join(repr(float(a)) for a in array.locked_angles) or "0.0",
        "CAN_LOCK": "true" if failures == "single" else "false",
        "RATE_LIMIT": _INFINITY if math.isinf(rate_limit) else repr(float(rate_limit)),
        **law_values,
        "C_SOURCES": " ".join(c_sources),
        "INCLUDE_DIRS": " ".join(f"${{CMAKE_CURRENT_SOURCE_DIR}}/{d}" for d in include_dirs),
        **sizes,
    }
    _render("basilisk_module.h", out / f"{module}.h", values)
    _render("basilisk_module.cpp", out / f"{module}.cpp", values)
    _render("basilisk_module.i", out / f"{module}.i", values)
    _render("basilisk_CMakeLists.txt", out / "CMakeLists.txt", values)
    meta = {
        "module": module,
        "class": class_name,
        "law": law.name,
        "law_repr": repr(law),
        "n_total": whole.n,
        "free": free,
        "locked": locked,
        "locked_angles": [float(a) for a in array.locked_angles],
        "failures": failures,
        "rate_limit": float(rate_limit),
        "qpsteer": __version__,
    }
    (out / BASILISK_METADATA).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return BasiliskModule(out, module, class_name, law.name, whole.n, tuple(free), failures)


def _check(array: CMGArray, module: str, failures: str, rate_limit: float) -> CMGArray:
    """The whole array, after :func:`generate_basilisk`'s checks of its arguments."""
    check_array(array)
    if not isinstance(module, str) or not MODULE_NAME.match(module):
        raise ParameterError(
            f"module must be a lower-camel-case identifier of at most 40 letters and digits (as "
            f"Basilisk's module names, e.g. 'qpsteerSteering'), got {module!r}"
        )
    if failures not in FAILURES:
        raise ParameterError(f"failures must be one of {', '.join(FAILURES)}, got {failures!r}")
    if not isinstance(rate_limit, (int, float)) or isinstance(rate_limit, bool) or not rate_limit > 0:
        raise ParameterError(f"rate_limit must be a number > 0 rad/s (inf: none), got {rate_limit!r}")
    whole = _whole(array)
    if whole.n > _MAX_VSCMG:
        raise ParameterError(
            f"Basilisk's messages carry at most {_MAX_VSCMG} VSCMGs; the array has {whole.n}"
        )
    return whole


def _law(
    law: SteeringLaw, array: CMGArray, law_dir: Path, prefix: str, failures: str
) -> tuple[list[str], list[str], dict[str, str]]:
    """Generate the law into ``law_dir``: its C sources, include folders and the module's call of it."""
    if failures == "single":
        from qpsteer.codegen.failover import generate_failover

        fo = generate_failover(law, array, law_dir, prefix=prefix)
        return (
            [f"law/{s}" for s in fo.sources],
            ["law", *(f"law/{v.folder.name}" for v in fo.variants)],
            {
                "LAW_INCLUDE": f'#include "law/{prefix}failover.h"',
                "INFO_TYPE": f"{prefix}failover_info",
                "LAW_CALL": f"return {prefix}rates_failover(failed, theta, hdot, t, rates, info)",
                "LAW_RESET": f"{prefix}reset_failover()",
            },
        )
    gen = generate(law, array, law_dir, prefix=prefix)
    return (
        [f"law/{s}" for s in gen.sources],
        ["law"],
        {
            "LAW_INCLUDE": f'#include "law/{prefix}steer.h"',
            "INFO_TYPE": f"{prefix}info",
            "LAW_CALL": f"(void)failed; return {prefix}rates(theta, hdot, t, rates, info)",
            "LAW_RESET": f"{prefix}reset()",
        },
    )


def _momentum(whole: CMGArray, out: Path, module: str) -> dict[str, str]:
    """CasADi's C of the whole array's momentum ``<module>_momentum``; returns its work sizes."""
    import casadi as ca

    from qpsteer.model.symbolic import momentum_expr

    theta = ca.SX.sym("theta", whole.n)
    f = ca.Function(f"{module}_momentum", [theta], [momentum_expr(whole, theta)], ["theta"], ["h"])
    cg = ca.CodeGenerator(f"{module}_momentum.c", {"with_header": True, "prefix": f"{module}_momentum_"})
    cg.add(f)
    cg.generate(str(out) + "/")
    return {
        "MOM_SZ_ARG": str(f.sz_arg()),
        "MOM_SZ_RES": str(f.sz_res()),
        "MOM_SZ_IW": str(f.sz_iw()),
        "MOM_SZ_W": str(f.sz_w()),
    }
