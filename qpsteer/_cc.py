"""The system C compiler (:func:`find_compiler`, :func:`compile_shared`), for codegen and the native kernel.

Every build uses :data:`CFLAGS`: optimised, C99, and no contraction of ``a * b + c`` into a fused
multiply-add, so compiled C rounds as the Python (numpy) arithmetic does.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

from qpsteer.errors import CompileError

__all__ = ["BUILD_TIMEOUT", "CFLAGS", "SHARED_FLAGS", "compile_shared", "find_compiler"]

#: Flags of every build: optimised, C99, and no contraction of a * b + c into a fused multiply-add.
CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off")
#: Added for a shared library.
SHARED_FLAGS = ("-fPIC", "-shared")
#: Seconds a compiler run may take before :class:`~qpsteer.errors.CompileError`.
BUILD_TIMEOUT = 300.0


def find_compiler() -> str:
    """The C compiler to use: ``$CC`` if set, else the first of ``cc``, ``gcc``, ``clang`` on the PATH.

    Raises:
        CompileError: None is found.
    """
    env = os.environ.get("CC", "").strip()
    candidates = [shlex.split(env)[0]] if env else []
    for name in (*candidates, "cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    raise CompileError("no C compiler found: set CC or install cc, gcc or clang")


def compile_shared(
    cc: str, sources: Sequence[Path], lib: Path, include: Sequence[Path] = (), timeout: float = BUILD_TIMEOUT
) -> Path:
    """Compile ``sources`` with :data:`CFLAGS` into the shared library ``lib``, written atomically.

    The library is written to a temporary file next to ``lib`` and renamed over it, so a concurrent
    build of the same sources (another thread or process) never sees half a file.

    Raises:
        CompileError: The compiler could not run, timed out or failed (its output is in the message).
    """
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=lib.parent)
    os.close(fd)
    includes = [arg for folder in include for arg in ("-I", str(folder))]
    cmd = [cc, *CFLAGS, *SHARED_FLAGS, *includes, *(str(s) for s in sources), "-o", tmp, "-lm"]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        Path(tmp).unlink(missing_ok=True)
        raise CompileError(f"could not run {shlex.join(cmd)}: {exc}") from exc
    if done.returncode != 0:
        Path(tmp).unlink(missing_ok=True)
        raise CompileError(f"{shlex.join(cmd)} failed (exit {done.returncode}):\n{done.stderr.strip()}")
    os.replace(tmp, lib)
    return lib
