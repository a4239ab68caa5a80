"""Typed reading of a parsed problem-file (TOML) table, with errors that name the file and the key."""

from __future__ import annotations

import sys
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_path, real_number
from qpsteer.errors import InputTypeError, ParameterError, ProblemFileError, UnknownNameError, did_you_mean

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["Reader", "finite", "parse_toml", "read_toml", "shipped_files", "shipped_path"]


class Reader:
    """Typed access to a parsed TOML table with errors that name the file and the key."""

    def __init__(self, path: str, data: dict[str, Any], prefix: str = "") -> None:
        self.path = path
        self.data = data
        self.prefix = prefix

    def fail(self, key: str, expected: str, got: Any = None) -> ProblemFileError:
        text = repr(got)
        got_txt = "" if got is None else f", got {text if len(text) <= 80 else text[:77] + '...'}"
        return ProblemFileError(f"{self.path}: key '{self.prefix}{key}': expected {expected}{got_txt}")

    def number(self, key: str, default: float | None = None, positive: bool = False) -> float:
        if key not in self.data:
            if default is None:
                raise self.fail(key, "a number (missing)")
            return default
        v = self.data[key]
        try:
            v = real_number(v, key)
        except ParameterError:
            raise self.fail(key, "a finite number", v) from None
        if positive and v <= 0:
            raise self.fail(key, "a number > 0", v)
        return float(v)

    def vector(self, key: str, size: int | None = None, default: Any = None) -> FloatArray:
        if key not in self.data:
            if default is None:
                raise self.fail(key, f"an array of {size or 'n'} numbers (missing)")
            return np.asarray(default, dtype=float)
        v = self.data[key]
        ok = isinstance(v, list) and all(finite(x) for x in v)
        if not ok or (size is not None and len(v) != size):
            raise self.fail(key, f"an array of {size or 'n'} finite numbers", v)
        return np.asarray(v, dtype=float)

    def matrix(self, key: str) -> FloatArray:
        v = self.data.get(key)
        if not isinstance(v, list) or not v or not all(isinstance(r, list) and len(r) == 3 for r in v):
            raise self.fail(key, "an array of [x, y, z] rows", v)
        if not all(finite(x) for row in v for x in row):
            raise self.fail(key, "finite numeric [x, y, z] rows", v)
        return np.asarray(v, dtype=float)

    def scalar_or_vector(self, key: str, default: float) -> float | FloatArray:
        v = self.data.get(key, default)
        if isinstance(v, list):
            if not v or not all(finite(x) for x in v):
                raise self.fail(key, "a finite number or an array of finite numbers", v)
            return np.asarray(v, dtype=float)
        if not finite(v):
            raise self.fail(key, "a finite number or an array of finite numbers", v)
        return float(v)

    def integer(self, key: str, default: int | None = None) -> int:
        if key not in self.data:
            if default is None:
                raise self.fail(key, "an integer (missing)")
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, "an integer", v)
        return v

    def integers(self, key: str) -> list[int]:
        v = self.data.get(key)
        if not isinstance(v, list) or not all(isinstance(x, int) and not isinstance(x, bool) for x in v):
            raise self.fail(key, "an array of integer CMG indices (0-based)", v)
        return v

    def string(self, key: str, default: str | None = None) -> str:
        v = self.data.get(key, default)
        if not isinstance(v, str):
            raise self.fail(key, "a string", v)
        return v

    def only(self, allowed: set[str]) -> None:
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            hint = did_you_mean(unknown[0], allowed)
            raise self.fail(unknown[0], f"one of the keys {', '.join(sorted(allowed))} (unknown key{hint})")

    def table(self, key: str, required: bool = True) -> Reader:
        v = self.data.get(key, None if required else {})
        if not isinstance(v, dict):
            raise self.fail(key, "a table", v)
        return Reader(self.path, v, f"{self.prefix}{key}.")


def finite(value: Any) -> bool:
    try:
        real_number(value, "value")
    except ParameterError:
        return False
    return True


def read_toml(
    path: str | Path, resolve_name: Callable[[str], Path], what: str = "problem file", hint: str = ""
) -> tuple[dict[str, Any], Path]:
    """Read and parse a problem file (TOML), or a built-in one by name.

    Args:
        path: A file path, or a name without a suffix that is not a file (then ``resolve_name(path)``
            gives the file).
        resolve_name: Maps a built-in name to its file (and raises ``UnknownNameError`` for an unknown
            name, if the caller wants that).
        what: What the file is, in messages (``"problem file"``, ``"sweep spec"``).
        hint: Appended to the message when the file cannot be read (the built-in names, say).

    Returns:
        The parsed table and the path of the file read.

    Raises:
        ProblemFileError: The file cannot be read, is not UTF-8 or is not valid TOML.
        InputTypeError: ``path`` is neither a str nor a Path.
    """
    p = as_path(path, "path")
    if not p.suffix and not p.exists():
        p = resolve_name(str(path))
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ProblemFileError(f"{p}: cannot read {what}: {exc.strerror or exc}{hint}") from exc
    except UnicodeDecodeError as exc:
        raise ProblemFileError(
            f"{p}: not UTF-8 text (byte {exc.start}: {exc.object[exc.start : exc.start + 1]!r}); "
            f"save the {what} as UTF-8"
        ) from exc
    return parse_toml(text, str(p)), p


def parse_toml(text: str, path: str) -> dict[str, Any]:
    """Parse problem-file ``text`` (TOML, a leading byte-order mark allowed); ``path`` names it in messages.

    Raises:
        ProblemFileError: Not valid TOML, or arrays or tables nested too deeply.
        InputTypeError: ``text`` is not a str.
    """
    if not isinstance(text, str):
        raise InputTypeError(f"text must be a str, got {type(text).__name__}")
    try:
        return tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise ProblemFileError(f"{path}: not valid TOML: {exc}") from exc
    except RecursionError:
        raise ProblemFileError(f"{path}: not valid TOML: arrays or tables nested too deeply") from None


def shipped_files(folder: str = "") -> list[Path]:
    """The ``.toml`` files shipped in ``qpsteer.problems`` (or its subfolder ``folder``), sorted by name."""
    root = resources.files("qpsteer.problems")
    if folder:
        root = root.joinpath(folder)
    return [Path(str(e)) for e in sorted(root.iterdir(), key=lambda e: e.name) if e.name.endswith(".toml")]


def shipped_path(name: str, folder: str, what: str) -> Path:
    """The shipped file ``problems/FOLDER/NAME.toml``; ``what`` names the kind in the error.

    Raises:
        UnknownNameError: No such file; the message lists the shipped names.
    """
    files = shipped_files(folder)
    for p in files:
        if p.stem == name:
            return p
    stems = [p.stem for p in files]
    raise UnknownNameError(
        f"unknown built-in {what} {name!r}{did_you_mean(name, stems)}; valid: {', '.join(stems)}"
    )
