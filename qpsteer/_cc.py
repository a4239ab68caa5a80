"""The system C compiler (:func:`find_compiler`, :func:`compile_shared`), for codegen and the native kernel.

Every build uses :data:`CFLAGS`: optimised, C99, and no contraction of ``a * b + c`` into a fused
multiply-add, so compiled C rounds as the Python (numpy) arithmetic does.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from qpsteer.errors import CompileError

__all__ = [
    "BUILD_TIMEOUT", "CFLAGS", "MANIFEST_SUFFIX", "SHARED_FLAGS", "build_verified", "compile_shared",
    "find_compiler", "verified", "write_manifest",
]  # fmt: skip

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


#: Up to this many sources are compiled in one compiler run (more: in parallel, then linked).
_ONE_RUN = 2


def compile_shared(
    cc: str, sources: Sequence[Path], lib: Path, include: Sequence[Path] = (), timeout: float = BUILD_TIMEOUT
) -> Path:
    """Compile ``sources`` with :data:`CFLAGS` into the shared library ``lib``, written atomically.

    The library is written to a temporary file next to ``lib`` and renamed over it, so a concurrent
    build of the same sources (another thread or process) never sees half a file. Many sources (a
    failover folder has two per variant) are compiled to objects, one compiler process each and
    as many at once as there are cores, then linked; one or two (a law's folder, the native
    kernels) in one compiler run.

    Raises:
        CompileError: The compiler could not run, timed out or failed (its output is in the message).
    """
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=lib.parent)
    os.close(fd)
    includes = [arg for folder in include for arg in ("-I", str(folder))]
    try:
        if len(sources) <= _ONE_RUN:
            _run(
                [cc, *CFLAGS, *SHARED_FLAGS, *includes, *(str(s) for s in sources), "-o", tmp, "-lm"], timeout
            )
        else:
            with tempfile.TemporaryDirectory(dir=lib.parent) as objects:
                outs = [str(Path(objects) / f"{i}_{Path(src).stem}.o") for i, src in enumerate(sources)]
                compiles = [
                    [cc, *CFLAGS, "-fPIC", *includes, "-c", str(src), "-o", out]
                    for src, out in zip(sources, outs, strict=True)
                ]
                with ThreadPoolExecutor(max_workers=min(len(compiles), os.cpu_count() or 1)) as pool:
                    list(pool.map(lambda cmd: _run(cmd, timeout), compiles))
                _run([cc, *CFLAGS, *SHARED_FLAGS, *outs, "-o", tmp, "-lm"], timeout)
    except CompileError:
        Path(tmp).unlink(missing_ok=True)
        raise
    os.replace(tmp, lib)
    return lib


def _run(cmd: list[str], timeout: float) -> None:
    """One compiler run; :class:`~qpsteer.errors.CompileError` with its output if it fails."""
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CompileError(f"could not run {shlex.join(cmd)}: {exc}") from exc
    if done.returncode != 0:
        raise CompileError(f"{shlex.join(cmd)} failed (exit {done.returncode}):\n{done.stderr.strip()}")


#: The manifest beside a built library: ``<library>.sha256``, JSON with the SHA-256 of the
#: library's bytes and of what it was built from.
MANIFEST_SUFFIX = ".sha256"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_manifest(lib: Path, inputs: str) -> None:
    """Record that ``lib`` was built from ``inputs`` (a digest of the sources, compiler and flags).

    Written after the library, through a temporary name and a rename.
    """
    manifest = lib.with_name(lib.name + MANIFEST_SUFFIX)
    tmp = manifest.with_name(f".{manifest.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"library": _sha256(lib), "inputs": inputs}) + "\n", encoding="utf-8")
    os.replace(tmp, manifest)


def verified(lib: Path, inputs: str) -> bool:
    """Whether ``lib`` is the library this process (or another) built from ``inputs``, byte for byte.

    False for a library without its manifest, one cut short or changed after it was built (a full
    disk, an interrupted copy, a planted file), or one built from other inputs: load only a
    verified library, and build again otherwise.
    """
    manifest = lib.with_name(lib.name + MANIFEST_SUFFIX)
    try:
        recorded = json.loads(manifest.read_text(encoding="utf-8"))
        return (
            isinstance(recorded, dict)
            and recorded.get("inputs") == inputs
            and recorded.get("library") == _sha256(lib)
        )
    except (OSError, ValueError):
        return False


def build_verified(
    cc: str, sources: Sequence[Path], lib: Path, inputs: str, include: Sequence[Path] = (),
    timeout: float = BUILD_TIMEOUT,
) -> Path:  # fmt: skip
    """``lib`` if it is verified for ``inputs`` (:func:`verified`), else compiled again, with its manifest.

    Raises:
        CompileError: The compiler could not run or failed.
    """
    if lib.is_file() and verified(lib, inputs):
        return lib
    compile_shared(cc, sources, lib, include=include, timeout=timeout)
    write_manifest(lib, inputs)
    return lib
