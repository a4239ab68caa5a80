"""Build a generated C folder into a shared library with the system C compiler, cached by content.

:func:`find_compiler` looks for ``$CC``, then ``cc``, ``gcc`` and ``clang`` on the PATH.
:func:`build_shared` compiles the folder's law sources with ``-O2 -std=c99 -ffp-contract=off``
(no fused multiply-add, so the C rounds as the Python law does) into
``<out_dir>/build/lib<prefix>steer-<hash>.so``, where the hash covers every source and header, the
compiler and the flags: an unchanged folder is built once, and an edited one is rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from qpsteer._cc import BUILD_TIMEOUT, CFLAGS, SHARED_FLAGS, compile_shared, find_compiler
from qpsteer.errors import ParameterError

__all__ = ["CFLAGS", "BUILD_TIMEOUT", "build_shared", "find_compiler", "read_metadata"]


def read_metadata(out_dir: str | Path) -> dict[str, object]:
    """The ``<prefix>law.json`` of a generated folder.

    Raises:
        ParameterError: The folder holds no generated law (or more than one).
    """
    folder = Path(out_dir)
    found = sorted(folder.glob("*law.json")) if folder.is_dir() else []
    if len(found) != 1:
        what = "no" if not found else f"{len(found)}"
        raise ParameterError(
            f"{folder} holds {what} generated law (a *law.json written by qpsteer.codegen.generate)"
        )
    meta: dict[str, object] = json.loads(found[0].read_text())
    return meta


def build_shared(out_dir: str | Path, compiler: str | None = None) -> Path:
    """The shared library of the generated folder ``out_dir``, compiled if not cached.

    Args:
        out_dir: A folder written by :func:`qpsteer.codegen.generate`.
        compiler: The C compiler (default: :func:`find_compiler`).

    Returns:
        The path of the library (``out_dir/build/lib<prefix>steer-<hash>.so``).

    Raises:
        ParameterError: ``out_dir`` holds no generated law.
        CompileError: No compiler, or the compiler failed (its output is in the message).
    """
    folder = Path(out_dir).resolve()
    meta = read_metadata(folder)
    cc = compiler or find_compiler()
    sources = [str(s) for s in meta["sources"]]  # type: ignore[attr-defined]
    flags = [*CFLAGS, *SHARED_FLAGS]
    digest = hashlib.sha256()
    digest.update(json.dumps([cc, flags, sys.platform]).encode())
    for name in sorted({*sources, *(str(h) for h in meta["headers"])}):  # type: ignore[attr-defined]
        path = folder / name
        if not path.is_file():
            raise ParameterError(f"{folder} is missing {name}, listed in its law.json")
        digest.update(name.encode() + b"\0" + path.read_bytes())
    build = folder / "build"
    lib = build / f"lib{meta['prefix']}steer-{digest.hexdigest()[:16]}.so"
    if lib.is_file():
        return lib
    compile_shared(cc, [folder / src for src in sources], lib, include=[folder], timeout=BUILD_TIMEOUT)
    return lib
