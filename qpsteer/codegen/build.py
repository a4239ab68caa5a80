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
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from qpsteer._cc import BUILD_TIMEOUT, CFLAGS, SHARED_FLAGS, build_verified, find_compiler
from qpsteer.errors import ParameterError

__all__ = [
    "BUILD_TIMEOUT", "CFLAGS", "PREFIX", "build_shared", "check_files", "find_compiler", "read_metadata",
]  # fmt: skip

#: A generated folder's ``prefix``: a C identifier of at most 31 characters (``qpsteer_``).
PREFIX = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,30}\Z")

#: What a ``law.json`` must hold, and of which type.
_FIELDS: dict[str, type | tuple[type, ...]] = {
    "law": str, "prefix": str, "n": int, "exact": bool, "timed": bool, "stateful": bool,
    "closed_form": bool, "geometry": str, "sources": list, "headers": list,
}  # fmt: skip


def check_files(folder: Path, names: Any, what: str, source: Path) -> list[str]:
    """``names`` if every one is a relative path to a file inside ``folder``, else ParameterError.

    A generated folder names its own files only: no absolute path, no ``..``, nothing that leads
    out of the folder (a ``law.json`` handed over with ``../evil.c`` would compile and load it).
    """
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise ParameterError(f"{source}: {what} must be a list of file names, got {names!r}")
    root = folder.resolve()
    for name in names:
        path = Path(name)
        inside = (root / path).resolve()
        if path.is_absolute() or ".." in path.parts or not inside.is_relative_to(root):
            raise ParameterError(
                f"{source}: {what} may name only files inside {folder} (a relative path without '..'), "
                f"got {name!r}"
            )
        if not inside.is_file():
            raise ParameterError(f"{folder} is missing {name}, listed in {source.name}")
    return list(names)


def read_metadata(out_dir: str | Path) -> dict[str, object]:
    """The ``<prefix>law.json`` of a generated folder, checked.

    Raises:
        ParameterError: The folder holds no generated law (or more than one), or its ``law.json`` is
            not valid JSON, lacks a key or has one of the wrong type, has a prefix that is not a C
            identifier, or names a file outside the folder or missing from it.
    """
    folder = Path(out_dir)
    found = sorted(folder.glob("*law.json")) if folder.is_dir() else []
    if len(found) != 1:
        what = "no" if not found else f"{len(found)}"
        raise ParameterError(
            f"{folder} holds {what} generated law (a *law.json written by qpsteer.codegen.generate)"
        )
    try:
        meta: Any = json.loads(found[0].read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ParameterError(f"{found[0]} is not a law.json qpsteer wrote: {exc}") from exc
    if not isinstance(meta, dict):
        raise ParameterError(f"{found[0]} is not a law.json qpsteer wrote: not a JSON object")
    for key, kind in _FIELDS.items():
        value = meta.get(key)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            kind_name = getattr(kind, "__name__", str(kind))
            raise ParameterError(f"{found[0]}: key {key!r} must be of type {kind_name}, got {value!r}")
    if not PREFIX.match(meta["prefix"]):
        raise ParameterError(
            f"{found[0]}: prefix must be a C identifier of at most 31 characters, got {meta['prefix']!r}"
        )
    check_files(folder, meta["sources"], "sources", found[0])
    check_files(folder, meta["headers"], "headers", found[0])
    return dict(meta)


def inputs_digest(cc: str, folder: Path, sources: Sequence[str], headers: Sequence[str]) -> str:
    """The SHA-256 of what a library is built from: compiler, flags, platform, every source and header."""
    digest = hashlib.sha256()
    digest.update(json.dumps([cc, [*CFLAGS, *SHARED_FLAGS], sys.platform]).encode())
    for name in sorted({*sources, *headers}):
        digest.update(name.encode() + b"\0" + (folder / name).read_bytes())
    return digest.hexdigest()


def build_shared(out_dir: str | Path, compiler: str | None = None) -> Path:
    """The shared library of the generated folder ``out_dir``, compiled if not cached.

    Args:
        out_dir: A folder written by :func:`qpsteer.codegen.generate`.
        compiler: The C compiler (default: :func:`find_compiler`).

    Returns:
        The path of the library (``out_dir/build/lib<prefix>steer-<hash>.so``).

    A library in ``build/`` is reused only when its manifest (``<library>.sha256``) says it was built
    from exactly these sources, compiler and flags and its bytes are the ones built; otherwise it
    is compiled again. **Building compiles the folder's C, and loading runs it**: review a folder you
    were handed before you load it.

    Raises:
        ParameterError: ``out_dir`` holds no generated law, or a malformed one (:func:`read_metadata`).
        CompileError: No compiler, or the compiler failed (its output is in the message).
    """
    folder = Path(out_dir).resolve()
    meta = read_metadata(folder)
    cc = compiler or find_compiler()
    sources = [str(s) for s in meta["sources"]]  # type: ignore[attr-defined]
    inputs = inputs_digest(cc, folder, sources, [str(h) for h in meta["headers"]])  # type: ignore[attr-defined]
    lib = folder / "build" / f"lib{meta['prefix']}steer-{inputs[:16]}.so"
    return build_verified(
        cc, [folder / s for s in sources], lib, inputs, include=[folder], timeout=BUILD_TIMEOUT
    )
