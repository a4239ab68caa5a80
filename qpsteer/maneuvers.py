"""Torque profiles (maneuvers) as data: ``problems/*.toml`` loaded into :class:`Maneuver`.

A problem file names the array, the initial gimbal angles, the output interval ``dt``, the final
time ``t_end``, the gimbal rate limit, the torque request as piecewise-constant segments, and the law
parameters::

    name = "x_axis"
    description = "Constant unit torque along +X through the elliptic singularity."
    t_end = 3.0            # s
    dt = 0.01              # s, output / control interval
    theta0 = [0.0, 0.0, 0.0, 0.0]   # rad
    rate_limit = 2.0       # rad/s, optional (default 2.0)

    [array]
    type = "pyramid"       # or "cone", "roof", "box", "custom" (below)
    beta_deg = 54.73
    h0 = 1.0               # N m s

    [[segments]]
    t_start = 0.0          # s
    t_end = 3.0            # s
    hdot = [1.0, 0.0, 0.0] # N m; or direction = [...] and magnitude = ... (normalised)

    [laws.sr]              # keyword parameters per registered law name
    k0 = 0.1

Top-level keys: ``name``, ``description``, ``note``, ``t_end``, ``dt``, ``theta0``, ``rate_limit``,
``array``, ``segments``, ``laws``. Between segments (and after the last one) the request is zero.

The ``[array]`` table names the builder (:mod:`qpsteer.model.builders`) and its parameters; each type takes
only its own keys:

==========  ==========================================================================================
``type``    keys
==========  ==========================================================================================
pyramid     ``beta_deg`` (default 54.73), ``h0`` (a number, default 1.0): :func:`~qpsteer.pyramid`
cone        ``n`` (an integer >= 3, required), ``beta_deg`` (default 54.73), ``h0``: :func:`~qpsteer.cone`
roof        ``pairs`` (2 or 3, default 2), ``beta_deg`` (default: orthogonal gimbal axes), ``h0``:
            :func:`~qpsteer.roof`
box         ``h0``: :func:`~qpsteer.box`
custom      ``gimbal_axes``, ``rotor_axes`` (n rows [x, y, z]), ``h0``: :func:`~qpsteer.custom`;
            ``general`` is the same type under its older name
==========  ==========================================================================================

``h0`` (N m s) is one number or, except for the pyramid, one number per CMG. Every type also takes
``locked = [i, ...]`` (0-based CMG indices of the whole array) with ``locked_angles = [...]`` (rad,
one per index): those gimbals are failed, fixed at those angles, and the maneuver's array is
``array.with_locked(locked, locked_angles)`` (:meth:`~qpsteer.CMGArray.with_locked`). ``theta0``
then holds the **free** gimbals' initial angles only (``n - len(locked)`` of them, in the order of
the whole array with the locked ones left out), and :attr:`Maneuver.theta0` is that vector too:
``Maneuver.array.expand(theta0)`` gives the whole array's.

The file is UTF-8 (a byte-order mark is allowed). ``[laws.NAME]`` tables must name registered laws
(:func:`qpsteer.laws.available`); ``t_end / dt`` may not exceed :data:`MAX_SAMPLES` samples; a
segment's request is bounded as for the closed-form laws (``max |hdot_i| <= 1e12 * max(h0)`` N m) and
``direction`` is normalised by its largest component first, so ``[1e308, 1e308, 0]`` is the XY
diagonal. Any violation raises :class:`~qpsteer.errors.ProblemFileError` naming the file, the key
and what was expected.

``rate_limit`` is the hardware gimbal rate limit, rad/s (a finite number > 0). The figures draw it,
the summaries measure ``time_above_limit`` against it, and a law whose factory takes a
``rate_limit`` parameter (the QP laws' box) receives it from :meth:`Maneuver.params_for` unless its
``[laws.NAME]`` table sets its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer import laws
from qpsteer._problem_reader import Reader, parse_toml, read_toml, shipped_path
from qpsteer._validate import FloatArray, as_vector, check_request, real_number, unit_vector
from qpsteer.errors import ParameterError, ProblemFileError, QpsteerError
from qpsteer.model.array import CMGArray, check_array, pyramid
from qpsteer.model.spec import ARRAY_SPEC_HELP, ARRAY_TYPES, SPEC_TYPES, parse_array, parse_array_spec
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT

__all__ = [
    "MAX_SAMPLES",
    "PAPER_MANEUVERS",
    "Maneuver",
    "Segment",
    "builtin_maneuvers",
    "check_grid",
    "load_maneuver",
    "loads_maneuver",
    "maneuver_path",
    "ARRAY_SPEC_HELP",
    "load_array",
    "parse_array",
    "parse_array_spec",
    "parse_maneuver",
]


#: Largest output grid a maneuver may ask for, ``t_end / dt`` samples: a longer request is refused
#: instead of exhausting memory. A simulated run holds about 2.3 kB per sample at its peak (measured,
#: sampled method, 4 CMGs), so this bound is about 2.3 GB; split a longer run into pieces.
MAX_SAMPLES = 1_000_000
#: Largest number of samples of an offline inverse-kinematics problem (``qpsteer.offline``): its
#: NLP holds about 30 kB per sample at IPOPT's peak (measured, 2,000 samples of x_axis, 4 CMGs), so
#: this bound is about 3 GB; 10^9 samples had the process killed for its memory.
MAX_IKP_SAMPLES = 100_000


@dataclass(frozen=True)
class Segment:
    """A constant torque request ``hdot`` (N m, shape (3,)) over ``t_start <= t < t_end`` (s)."""

    t_start: float
    t_end: float
    hdot: FloatArray


@dataclass(frozen=True)
class Maneuver:
    """A torque profile with the array and settings it is run on.

    Attributes:
        name: Short identifier (the file stem for built-in problems).
        array: The CMG array (for failed gimbals, a :meth:`~qpsteer.CMGArray.with_locked` array).
        theta0: Initial gimbal angles, rad, shape (array.n,): for a locked array the free gimbals'
            angles only (``array.expand(theta0)`` is the whole array's).
        t_end: Final time, s.
        dt: Output (continuous method) or control (sampled method) interval, s.
        segments: Piecewise-constant torque requests, in time order, not overlapping.
        law_params: Keyword parameters per registered law name, from the ``[laws.NAME]`` tables.
        description: What the maneuver tests.
        source: The file it was loaded from, if any.
        rate_limit: Gimbal rate limit, rad/s, > 0: the limit drawn in the figures, the threshold of
            the summaries' ``time_above_limit`` and the default box of laws that take one.
    """

    name: str
    array: CMGArray
    theta0: FloatArray
    t_end: float
    dt: float
    segments: tuple[Segment, ...]
    law_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    description: str = ""
    source: Path | None = None
    rate_limit: float = DEFAULT_RATE_LIMIT

    def __post_init__(self) -> None:
        check_array(self.array)
        if not _positive_number(self.rate_limit):
            raise ParameterError(f"rate_limit must be a finite number > 0 rad/s, got {self.rate_limit!r}")
        check_grid(self.t_end, self.dt, ParameterError)

    def hdot(self, t: float) -> FloatArray:
        """Requested momentum rate at time ``t`` (s), N m, shape (3,)."""
        for seg in self.segments:
            if seg.t_start <= t < seg.t_end:
                return seg.hdot
        last = self.segments[-1] if self.segments else None
        if last is not None and t == last.t_end == self.t_end:
            return last.hdot
        return np.zeros(3)

    def breakpoints(self) -> list[float]:
        """Times in ``(0, t_end)`` where the request jumps (integrate across them separately)."""
        pts = {s.t_start for s in self.segments} | {s.t_end for s in self.segments}
        return sorted(p for p in pts if 0.0 < p < self.t_end)

    def params_for(self, law: str) -> dict[str, Any]:
        """Keyword parameters for the law registered as ``law``: its ``[laws.NAME]`` table.

        A law whose factory takes a ``rate_limit`` parameter also gets ``rate_limit =``
        :attr:`rate_limit` (rad/s) unless its table sets one, so the QP laws' box is the problem's
        limit.
        """
        params = dict(self.law_params.get(law, {}))
        if "rate_limit" not in params and law in laws.available() and "rate_limit" in laws.parameters(law):
            params["rate_limit"] = self.rate_limit
        return params

    def with_array(self, array: CMGArray) -> Maneuver:
        """The same maneuver on another array (``--array``): its request, times and law parameters.

        ``theta0`` is kept when it has the new array's size; a maneuver that starts from zero angles
        starts from zero on the new array too.

        Raises:
            ParameterError: ``theta0`` is not zero and does not fit the new array.
        """
        check_array(array)
        theta0 = self.theta0
        if theta0.shape != (array.n,):
            if np.any(theta0 != 0.0):
                raise ParameterError(
                    f"maneuver {self.name!r} starts from theta0 = {theta0.tolist()} rad ({theta0.size} "
                    f"gimbals); the array given has {array.n}: write theta0 for it in a problem file"
                )
            theta0 = np.zeros(array.n)
            theta0.setflags(write=False)
        return replace(self, array=array, theta0=theta0)

    @classmethod
    def constant(
        cls,
        hdot: ArrayLike,
        t_end: float,
        array: CMGArray | None = None,
        theta0: ArrayLike | None = None,
        dt: float = 0.01,
        name: str = "constant",
        *,
        rate_limit: float = DEFAULT_RATE_LIMIT,
    ) -> Maneuver:
        """A constant request ``hdot`` (N m, shape (3,)) from 0 to ``t_end`` (s).

        Args:
            hdot: Requested momentum rate, N m, shape (3,).
            t_end: Final time, s.
            array: The CMG array; default :func:`~qpsteer.pyramid`.
            theta0: Initial gimbal angles, rad, shape (n,); default zeros.
            dt: Output / control interval, s.
            name: The maneuver's name.
            rate_limit: Gimbal rate limit, rad/s (see :attr:`rate_limit`).
        """
        arr = check_array(array) if array is not None else pyramid()
        th = np.zeros(arr.n) if theta0 is None else as_vector(theta0, arr.n, "theta0", " rad")
        t1, step = check_grid(t_end, dt, ParameterError)
        request = as_vector(hdot, 3, "hdot", " N m")
        check_request(request.tolist(), arr.h_ref)
        seg = Segment(0.0, t1, request)
        return cls(name, arr, th, t1, step, (seg,), rate_limit=rate_limit)


def _positive_number(value: Any) -> bool:
    try:
        return real_number(value, "value") > 0
    except ParameterError:
        return False


def check_grid(t_end: Any, dt: Any, error: type[QpsteerError] = ParameterError) -> tuple[float, float]:
    """``t_end`` and ``dt`` (s) as floats: finite numbers > 0, ``dt <= t_end``, at most MAX_SAMPLES samples.

    Python and numpy numbers are accepted, bools and strings are not.

    Raises:
        error: The first rule broken (``ParameterError`` unless the caller names another).
    """
    t1 = real_number(t_end, "t_end", error, "s")
    step = real_number(dt, "dt", error, "s")
    if t1 <= 0 or step <= 0:
        raise error(f"t_end and dt must be > 0 s, got t_end = {t_end!r}, dt = {dt!r}")
    if step > t1:
        raise error(f"dt must be <= t_end = {t1:g} s, got dt = {step:g} s")
    samples = t1 / step
    if samples > MAX_SAMPLES:
        raise error(
            f"t_end / dt = {samples:.4g} samples exceeds MAX_SAMPLES = {MAX_SAMPLES:,}: "
            f"use a larger dt or a shorter t_end"
        )
    return t1, step


_TOP_KEYS = {
    "name", "description", "note", "t_end", "dt", "theta0", "rate_limit", "array", "segments", "laws",
}  # fmt: skip


def load_array(target: str | Path) -> tuple[CMGArray, str]:
    """The array a command names, and where it came from in words.

    ``target`` is an array spec (:func:`parse_array_spec`), or a file with an ``[array]`` table: a
    problem file, an attitude problem, a sweep spec or a file of that table alone, or the name of a
    shipped one (``x_axis``, ``slew_60deg``, ``paper_small``).

    Raises:
        ProblemFileError: A spec or an ``[array]`` table that is not valid, or a file without one.
        UnknownNameError: Neither a spec, nor a file, nor a shipped name.
    """
    text = str(target)
    head = text.split(",")[0].partition(":")[0].strip().lower()
    spelled = text.strip().lower() != head  # "cone:6", "box,h0=2": a spec even where a file is named so
    if not Path(text).exists() and head in ARRAY_TYPES and (spelled or head not in _shipped_names()):
        return parse_array_spec(text), text
    data, path = read_toml(target, _any_shipped_path)
    arr = data.get("array")
    if not isinstance(arr, dict):
        raise ProblemFileError(f"{path}: no [array] table (a file that names an array needs one)")
    return parse_array(Reader(str(path), arr, "array.")), f"the array of {path.stem}"


def _shipped_names() -> set[str]:
    from qpsteer._problem_reader import shipped_files

    return {p.stem for folder in ("", "attitude", "sweeps") for p in shipped_files(folder)}


def _any_shipped_path(name: str) -> Path:
    """A shipped maneuver, attitude problem or sweep spec named ``name``."""
    from qpsteer._problem_reader import shipped_files
    from qpsteer.errors import UnknownNameError

    for folder in ("", "attitude", "sweeps"):
        for p in shipped_files(folder):
            if p.stem == name:
                return p
    valid = sorted(_shipped_names())
    raise UnknownNameError(
        f"{name!r} is neither an array spec (TYPE[:COUNT][,KEY=VALUE...], types "
        f"{', '.join(SPEC_TYPES)}), a file, nor a shipped "
        f"problem ({', '.join(valid)})"
    )


def parse_maneuver(path: str, data: dict[str, Any], default_name: str) -> Maneuver:
    """A parsed problem file (TOML table ``data``) as a :class:`Maneuver`; ``path`` names it in messages.

    Raises:
        ProblemFileError: A key is unknown, missing or malformed; the message names the file and the key.
    """
    top = Reader(path, data)
    top.only(_TOP_KEYS)
    name = top.string("name", default_name)
    t_end = top.number("t_end", positive=True)
    dt = top.number("dt", 0.01, positive=True)
    if dt > t_end:
        raise top.fail("dt", f"a number <= t_end = {t_end}", dt)
    if t_end / dt > MAX_SAMPLES:
        raise top.fail("dt", f"t_end / dt <= MAX_SAMPLES = {MAX_SAMPLES:,} samples (t_end = {t_end})", dt)
    rate_limit = top.number("rate_limit", DEFAULT_RATE_LIMIT, positive=True)
    array = parse_array(top.table("array"))
    theta0 = top.vector("theta0", array.n, default=np.zeros(array.n))
    raw_segments = data.get("segments")
    if not isinstance(raw_segments, list) or not raw_segments:
        raise top.fail("segments", "a non-empty array of [[segments]] tables", raw_segments)
    segments: list[Segment] = []
    for i, raw in enumerate(raw_segments):
        if not isinstance(raw, dict):
            raise top.fail(f"segments[{i}]", "a table", raw)
        seg = Reader(path, raw, f"segments[{i}].")
        seg.only({"t_start", "t_end", "hdot", "direction", "magnitude"})
        t0 = seg.number("t_start")
        t1 = seg.number("t_end")
        if not 0 <= t0 < t1 <= t_end:
            raise seg.fail("t_end", f"0 <= t_start < t_end <= {t_end} (t_start = {t0})", t1)
        if segments and t0 < segments[-1].t_end:
            raise seg.fail("t_start", f"a time >= the previous segment's end {segments[-1].t_end}", t0)
        if "hdot" in raw:
            hdot = seg.vector("hdot", 3)
        else:
            direction, norm = unit_vector(seg.vector("direction", 3))
            if norm == 0:
                raise seg.fail("direction", "a non-zero vector", raw["direction"])
            hdot = seg.number("magnitude", 1.0) * direction
        try:
            check_request(hdot.tolist(), array.h_ref)
        except QpsteerError as exc:
            key = "hdot" if "hdot" in raw else "magnitude"
            raise seg.fail(key, f"a request within the closed-form laws' range ({exc})") from None
        hdot.setflags(write=False)
        segments.append(Segment(t0, t1, hdot))
    laws_t = top.table("laws", required=False)
    law_params: dict[str, dict[str, Any]] = {}
    known = laws.available()
    for law, params in laws_t.data.items():
        if law not in known:
            raise laws_t.fail(law, f"a registered law name ({', '.join(known)}) (unknown law)")
        if not isinstance(params, dict):
            raise laws_t.fail(law, "a table of keyword parameters", params)
        law_params[law] = dict(params)
    theta0.setflags(write=False)
    return Maneuver(
        name=name,
        array=array,
        theta0=theta0,
        t_end=t_end,
        dt=dt,
        segments=tuple(segments),
        law_params=law_params,
        description=top.string("description", ""),
        source=Path(path) if Path(path).exists() else None,
        rate_limit=rate_limit,
    )


def load_maneuver(path: str | Path) -> Maneuver:
    """Load a problem file (TOML) into a :class:`Maneuver`.

    Args:
        path: A file path, or the name of a built-in problem (``"x_axis"``, ``"xy_axis"``,
            ``"corner"``; see :func:`builtin_maneuvers`).

    Raises:
        ProblemFileError: The file is missing, is not valid TOML, or a key is missing or malformed;
            the message names the file, the key and what was expected.
        UnknownNameError: ``path`` is neither a file nor a built-in problem name.
        InputTypeError: ``path`` is neither a str nor a Path.
    """
    data, p = read_toml(path, maneuver_path)
    return parse_maneuver(str(p), data, p.stem)


def loads_maneuver(text: str, path: str = "<string>", name: str = "problem") -> Maneuver:
    """Parse problem-file ``text`` (TOML) into a :class:`Maneuver`; ``path`` names it in messages.

    Raises:
        ProblemFileError: Not valid TOML, nested too deeply, or a key is missing or malformed.
    """
    return parse_maneuver(path, parse_toml(text, path), name)


def maneuver_path(name: str) -> Path:
    """Path of the built-in problem file ``name`` (``problems/NAME.toml``).

    Raises:
        UnknownNameError: No such file; the message lists the built-in names.
    """
    return shipped_path(name, "", "maneuver")


#: The paper's maneuvers, in the order of its figures.
PAPER_MANEUVERS = ("x_axis", "xy_axis", "corner")


def builtin_maneuvers() -> dict[str, Maneuver]:
    """The paper's three maneuvers, loaded from the shipped problem files, by name."""
    return {name: load_maneuver(maneuver_path(name)) for name in PAPER_MANEUVERS}
