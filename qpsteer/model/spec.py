"""An array as data: the ``[array]`` table of a problem file, and its one-line form ``--array SPEC``.

:func:`parse_array` reads the table (``type`` pyramid, cone, roof, box or custom, its keys, and
``locked`` / ``locked_angles`` for failed gimbals); :func:`parse_array_spec` reads the same table
written on one line (:data:`ARRAY_SPEC_HELP`, the syntax every command's ``--array`` takes).
:func:`qpsteer.maneuvers.load_array` resolves a command's array argument (a spec, or a problem
file's array).
"""

from __future__ import annotations

from typing import Any

from qpsteer._problem_reader import Reader
from qpsteer.errors import ProblemFileError, QpsteerError
from qpsteer.model.array import CMGArray, pyramid
from qpsteer.model.builders import box, cone, custom, roof

__all__ = ["ARRAY_SPEC_HELP", "ARRAY_TYPES", "SPEC_TYPES", "parse_array", "parse_array_spec"]


#: The keys of each ``[array]`` type besides ``type``, ``locked`` and ``locked_angles``.
_ARRAY_KEYS = {
    "pyramid": {"beta_deg", "h0"},
    "cone": {"n", "beta_deg", "h0"},
    "roof": {"pairs", "beta_deg", "h0"},
    "box": {"h0"},
    "custom": {"gimbal_axes", "rotor_axes", "h0"},
    "general": {"gimbal_axes", "rotor_axes", "h0"},
}


#: Every ``[array]`` type a problem file may name.
ARRAY_TYPES = tuple(_ARRAY_KEYS)
#: The types a one-line spec may name (custom axes need a file).
SPEC_TYPES = tuple(sorted(k for k in _ARRAY_KEYS if k not in ("custom", "general")))


def parse_array(arr_t: Reader) -> CMGArray:
    """The ``[array]`` table as a :class:`CMGArray` (with its locked gimbals, if any).

    Shared by every problem-file format that names an array (attitude problems, sweep specs).

    Raises:
        ProblemFileError: A key is unknown, missing or malformed; the message names the file and the key.
    """
    kind = arr_t.string("type", "pyramid")
    if kind not in _ARRAY_KEYS:
        raise arr_t.fail("type", "one of 'pyramid', 'cone', 'roof', 'box', 'custom' ('general')", kind)
    arr_t.only(_ARRAY_KEYS[kind] | {"type", "locked", "locked_angles"})
    try:
        if kind == "pyramid":
            array = pyramid(arr_t.number("beta_deg", 54.73), arr_t.number("h0", 1.0, positive=True))
        elif kind == "cone":
            array = cone(
                arr_t.integer("n"), arr_t.number("beta_deg", 54.73), arr_t.scalar_or_vector("h0", 1.0)
            )
        elif kind == "roof":
            beta = arr_t.number("beta_deg") if "beta_deg" in arr_t.data else None
            array = roof(arr_t.integer("pairs", 2), beta, arr_t.scalar_or_vector("h0", 1.0))
        elif kind == "box":
            array = box(arr_t.scalar_or_vector("h0", 1.0))
        else:
            h0 = arr_t.scalar_or_vector("h0", 1.0)
            array = custom(arr_t.matrix("gimbal_axes"), arr_t.matrix("rotor_axes"), h0)
    except ProblemFileError:
        raise
    except QpsteerError as exc:
        raise ProblemFileError(f"{arr_t.path}: table 'array' (type {kind!r}): {exc}") from exc
    if "locked" not in arr_t.data and "locked_angles" not in arr_t.data:
        return array
    if "locked" not in arr_t.data:
        raise arr_t.fail("locked", "an array of CMG indices with locked_angles (missing)")
    locked = arr_t.integers("locked")
    angles = arr_t.vector("locked_angles", len(locked))
    try:
        return array.with_locked(locked, angles)
    except QpsteerError as exc:
        raise arr_t.fail("locked", f"distinct CMG indices leaving >= 3 free ({exc})", locked) from exc


#: The one syntax of an array on the command line (``--array``), for every command's help.
ARRAY_SPEC_HELP = (
    "an array: TYPE[:COUNT][,KEY=VALUE...] with TYPE pyramid, cone, roof or box and the keys of a "
    "problem file's [array] table (beta_deg, h0, locked, locked_angles; '/' between list entries), "
    "e.g. cone:6,locked=5,h0=10 (COUNT is a cone's n or a roof's pairs; a locked gimbal is at 0 rad "
    "unless locked_angles says otherwise; indices 0-based); or a file with an [array] table"
)

#: ``TYPE:COUNT`` sets this key of the type.
_SPEC_COUNT = {"cone": "n", "roof": "pairs"}
#: Keys whose values are integers in a spec.
_SPEC_INTEGERS = {"n", "pairs", "locked"}
#: Keys whose values are lists (``a/b/c``) in a spec.
_SPEC_LISTS = {"locked", "locked_angles"}


def _spec_value(source: str, key: str, text: str) -> Any:
    """One spec value: an integer, a number, or (``/``-separated, or for a list key) a list of them."""
    parts = text.split("/")
    try:
        values: list[Any] = [int(v) if key in _SPEC_INTEGERS else float(v) for v in parts]
    except ValueError:
        kind = "integers" if key in _SPEC_INTEGERS else "numbers"
        raise ProblemFileError(
            f"{source}: key {key!r}: expected {kind} ('/' between entries), got {text!r}"
        ) from None
    return values if key in _SPEC_LISTS or len(values) > 1 else values[0]


def parse_array_spec(text: str, source: str = "--array") -> CMGArray:
    """An array from its one-line spec (:data:`ARRAY_SPEC_HELP`): ``"cone:6,locked=5,h0=10"``.

    The spec is the ``[array]`` table of a problem file written on one line, and is read by the
    same code (:func:`parse_array`): ``TYPE[:COUNT]`` then ``KEY=VALUE`` pairs; list entries are
    separated by ``/`` (``locked=4/5``); ``locked_angles`` defaults to 0 rad for each locked gimbal.
    Custom arrays (axes) need a file.

    Raises:
        ProblemFileError: A type, key or value that is not valid; the message says what is.
    """
    if not isinstance(text, str) or not text.strip():
        raise ProblemFileError(f"{source}: expected an array spec such as 'cone:6,locked=5', got {text!r}")
    head, *pairs = [part.strip() for part in text.split(",")]
    kind, _, count = head.partition(":")
    kind = kind.strip().lower()
    spec_types = SPEC_TYPES
    if kind not in spec_types:
        hint = " (custom axes need an array file)" if kind in ("custom", "general") else ""
        raise ProblemFileError(f"{source}: unknown array type {kind!r}{hint}; valid: {', '.join(spec_types)}")
    data: dict[str, Any] = {"type": kind}
    if count:
        if kind not in _SPEC_COUNT:
            raise ProblemFileError(f"{source}: {kind!r} takes no ':COUNT' (only {', '.join(_SPEC_COUNT)} do)")
        data[_SPEC_COUNT[kind]] = _spec_value(source, _SPEC_COUNT[kind], count.strip())
    for pair in pairs:
        key, eq, value = (x.strip() for x in pair.partition("="))
        if not eq or not key:
            raise ProblemFileError(f"{source}: expected KEY=VALUE after the type, got {pair!r}")
        if key in data:  # (a TOML table refuses a key given twice too; the last one used to win)
            raise ProblemFileError(f"{source}: key {key!r} given twice in {text!r}: give it once")
        data[key] = _spec_value(source, key, value)
    if "locked" in data and "locked_angles" not in data:
        data["locked_angles"] = [0.0] * len(data["locked"])
    return parse_array(Reader(source, data, "array."))
