r"""Sweep specs: ``problems/sweeps/*.toml`` loaded into :class:`SweepSpec`.

A sweep spec names the array, the laws and their parameter grids, the torque directions, the
initial gimbal states and the constant request's magnitude and duration::

    name = "paper_small"
    description = "The paper's four laws over about 50 torque directions."
    torque = 1.0           # N m, magnitude of the constant request along each direction
    t_end = 3.0            # s
    dt = 0.01              # s, control interval (the sampled method)
    rate_limit = 2.0       # rad/s, optional (default 2.0)
    m_threshold = 0.05     # optional: m / h_ref^3 below it counts as singular (reach metrics)

    [array]                # the problem files' [array] table (qpsteer.maneuvers)
    type = "pyramid"

    [directions]
    kind = "fibonacci"     # "fibonacci" (count), "hemisphere" (count), "list" (vectors)
    count = 48
    extra = [[1, 0, 0], [1, 1, 0]]   # optional, appended (normalised): here X and XY

    [initial]
    kind = "zero"          # "zero", "random" (count, seed), "list" (angles: rows of n rad)

    [laws.mp]              # one table per registered law name; an empty table: the defaults
    [laws."sr+null"]
    k0 = [0.05, 0.1]       # a list is a grid: the law runs once per value (product over keys)
    lam_max = 3.0          # a scalar is fixed

A parameter whose value is itself a list (``weights``) is given as a list of lists, one per grid
value. ``kind = "hemisphere"`` needs a half-turn symmetry of the array
(:func:`~qpsteer.sweep.cases.array_symmetry`), initial states it maps to themselves and laws that
commute with it (:func:`~qpsteer.sweep.cases.check_equivariant`); the map figures then show each run
at both of its directions. Any violation raises :class:`~qpsteer.errors.ProblemFileError` naming the
file and the key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from qpsteer import laws
from qpsteer._problem_reader import Reader, finite, parse_toml, read_toml, shipped_files
from qpsteer._validate import FloatArray, check_request, unit_vector
from qpsteer.errors import ProblemFileError, QpsteerError
from qpsteer.maneuvers import MAX_SAMPLES, parse_array
from qpsteer.model.array import CMGArray
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT
from qpsteer.sweep.cases import (
    LawGroup,
    Symmetry,
    array_symmetry,
    check_equivariant,
    fibonacci_directions,
    hemisphere_directions,
    random_states,
)

__all__ = ["MAX_CASES", "SweepSpec", "load_spec", "loads_spec", "shipped_specs"]

#: Most cases one spec may define (laws x parameter sets x states x directions).
MAX_CASES = 10_000_000

_TOP_KEYS = {
    "name", "description", "note", "torque", "t_end", "dt", "rate_limit", "m_threshold", "array",
    "laws", "directions", "initial",
}  # fmt: skip


@dataclass(frozen=True, eq=False)
class SweepSpec:
    """A sweep: every law group from every initial state along every direction.

    Attributes:
        name: Short identifier (the file stem by default).
        array: The CMG array.
        groups: The law groups (a law with one parameter set each), in spec order.
        directions: Unit torque directions, shape (K, 3).
        theta0: Initial gimbal states, rad, shape (S, n).
        torque: Magnitude of the constant request, N m.
        t_end: Duration of each run, s.
        dt: Control interval of the sampled method, s.
        rate_limit: Gimbal rate limit, rad/s.
        m_threshold: m below this counts as singular (None: ``simulate_batch``'s default).
        symmetry: For a hemisphere of directions, the symmetry mapping it onto the other half.
        description: What the sweep shows.
        source: The file it was loaded from, if any.
        left_out: The spec's law groups that do not apply to the array, with why
            (:func:`qpsteer.laws.applies`: the nondirectional null motion on an array without four
            free CMGs); they are not among ``groups`` and run no case.
    """

    name: str
    array: CMGArray
    groups: tuple[LawGroup, ...]
    directions: FloatArray
    theta0: FloatArray
    torque: float
    t_end: float
    dt: float
    rate_limit: float = DEFAULT_RATE_LIMIT
    m_threshold: float | None = None
    symmetry: Symmetry | None = None
    description: str = ""
    source: Path | None = None
    left_out: tuple[tuple[LawGroup, str], ...] = ()

    @property
    def n_cases(self) -> int:
        """Number of cases: groups x initial states x directions."""
        return len(self.groups) * len(self.theta0) * len(self.directions)

    def with_array(self, array: CMGArray) -> SweepSpec:
        """The same sweep on another array (``--array``): its law groups re-checked against it.

        Raises:
            ProblemFileError: The spec's directions are a hemisphere (tied to its array's symmetry),
                its initial states are not zero and do not fit the array, or no law group applies.
        """
        if self.symmetry is not None:
            raise ProblemFileError(
                f"sweep {self.name!r}: a hemisphere of directions is tied to its array's symmetry; "
                "use kind = 'fibonacci' to sweep another array"
            )
        theta0 = self.theta0
        if theta0.shape[1] != array.n:
            if np.any(theta0 != 0.0):
                raise ProblemFileError(
                    f"sweep {self.name!r}: its initial states have {theta0.shape[1]} gimbal angles, the "
                    f"array given has {array.n}; write them for it in a spec"
                )
            theta0 = np.zeros((len(theta0), array.n))
        groups, left = applicable_groups(
            [*self.groups, *(g for g, _ in self.left_out)], array, self.rate_limit
        )
        if not groups:
            raise ProblemFileError(
                f"sweep {self.name!r}: no law group applies to the array given{_reasons(left)}"
            )
        return replace(self, array=array, theta0=theta0, groups=groups, left_out=left)

    def fingerprint(self) -> str:
        """SHA-256 of everything that defines the cases (not the name or the description)."""
        h = hashlib.sha256()
        arr = self.array.parent or self.array
        for a in (
            arr.gimbal_axes,
            arr.rotor_axes,
            arr.h0,
            self.array.locked_angles,
            self.directions,
            self.theta0,
        ):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        settings = {
            "locked": list(self.array.locked),
            "groups": [[g.name, g.params] for g in self.groups],
            "numbers": [self.torque, self.t_end, self.dt, self.rate_limit, self.m_threshold],
        }
        h.update(json.dumps(settings, sort_keys=True).encode())
        return h.hexdigest()


def _grid(path: str, name: str, table: Any, top: Reader) -> list[LawGroup]:
    if not isinstance(table, dict):
        raise top.fail(f"laws.{name}", "a table of parameters (lists are grids)", table)
    known = laws.parameters(name)
    keys = sorted(table)
    values: list[list[Any]] = []
    for key in keys:
        if key not in known:
            raise ProblemFileError(
                f"{path}: key 'laws.{name}.{key}': expected one of the parameters of {name!r}: "
                f"{', '.join(known) or '(none)'} (unknown key)"
            )
        v = table[key]
        v = v if isinstance(v, list) else [v]
        if not v:
            raise ProblemFileError(f"{path}: key 'laws.{name}.{key}': expected a value or a non-empty list")
        for item in v:  # TOML dates, times and tables are no law parameter (and no JSON for the label)
            if isinstance(item, (dict, list)) or not isinstance(item, (bool, int, float, str)):
                raise ProblemFileError(
                    f"{path}: key 'laws.{name}.{key}': expected a number, a bool, a string or a list of "
                    f"them, got {type(item).__name__} {item!r}"
                )
        values.append(v)
    groups = [LawGroup(name, dict(zip(keys, combo))) for combo in itertools.product(*values)]
    for g in groups:
        try:
            g.make(DEFAULT_RATE_LIMIT)
        except QpsteerError as exc:
            raise ProblemFileError(f"{path}: key 'laws.{name}' ({g.label}): {exc}") from exc
    return groups


def _laws(path: str, top: Reader) -> tuple[LawGroup, ...]:
    table = top.data.get("laws")
    if not isinstance(table, dict) or not table:
        raise top.fail("laws", "a table of [laws.NAME] tables, at least one", table)
    known = laws.available()
    groups: list[LawGroup] = []
    for name, params in table.items():
        if name not in known:
            raise top.fail(f"laws.{name}", f"a registered law name ({', '.join(known)}) (unknown law)")
        groups += _grid(path, name, params, top)
    labels = [g.label for g in groups]
    for label in labels:
        if labels.count(label) > 1:
            raise top.fail("laws", f"distinct law groups (law {label!r} twice)")
    return tuple(groups)


def applicable_groups(
    groups: Any, array: CMGArray, rate_limit: float
) -> tuple[tuple[LawGroup, ...], tuple[tuple[LawGroup, str], ...]]:
    """``groups`` split into those that apply to ``array`` and those left out, with why."""
    keep: list[LawGroup] = []
    left: list[tuple[LawGroup, str]] = []
    for g in groups:
        why = laws.applies(g.make(rate_limit), array)
        if why is None:
            keep.append(g)
        else:
            left.append((g, why))
    return tuple(keep), tuple(left)


def _reasons(left: tuple[tuple[LawGroup, str], ...]) -> str:
    return "".join(f"; {g.label!r}: {why}" for g, why in left)


def _rows(r: Reader, key: str, width: int) -> FloatArray:
    v = r.data.get(key)
    if not isinstance(v, list) or not v or not all(isinstance(row, list) and len(row) == width for row in v):
        raise r.fail(key, f"a non-empty array of rows of {width} numbers", v)
    if not all(finite(x) for row in v for x in row):
        raise r.fail(key, f"rows of {width} finite numbers", v)
    return np.array(v, dtype=float)


def _unit_rows(r: Reader, key: str) -> FloatArray:
    rows = _rows(r, key, 3)
    out = np.empty_like(rows)
    for i, row in enumerate(rows):
        d, norm = unit_vector(row)
        if norm == 0:
            raise r.fail(f"{key}[{i}]", "a non-zero vector", row.tolist())
        out[i] = d
    return out


def _directions(r: Reader, array: CMGArray) -> tuple[FloatArray, Symmetry | None]:
    kind = r.string("kind", "fibonacci")
    allowed = {"fibonacci": {"count"}, "hemisphere": {"count"}, "list": {"vectors"}}
    if kind not in allowed:
        raise r.fail("kind", "one of 'fibonacci', 'hemisphere', 'list'", kind)
    r.only(allowed[kind] | {"kind", "extra"})
    symmetry = None
    if kind == "list":
        dirs = _unit_rows(r, "vectors")
    else:
        count = r.integer("count")
        if not 1 <= count <= MAX_CASES:
            raise r.fail("count", f"an integer in 1..{MAX_CASES:,}", count)
        if kind == "fibonacci":
            dirs = fibonacci_directions(count)
        else:
            symmetry = array_symmetry(array)
            if symmetry is None:
                raise r.fail("kind", "'fibonacci' or 'list': this array has no half-turn symmetry", kind)
            dirs = hemisphere_directions(count, symmetry)
    if "extra" in r.data:
        extra = _unit_rows(r, "extra")
        if symmetry is not None and np.any(extra @ symmetry.normal < 0):
            raise r.fail("extra", f"directions in the hemisphere d . w >= 0, w = {symmetry.normal.tolist()}")
        dirs = np.concatenate([dirs, extra])
    return dirs, symmetry


def _initial(r: Reader, n: int) -> FloatArray:
    kind = r.string("kind", "zero")
    allowed = {"zero": set(), "random": {"count", "seed"}, "list": {"angles"}}
    if kind not in allowed:
        raise r.fail("kind", "one of 'zero', 'random', 'list'", kind)
    r.only(allowed[kind] | {"kind"})
    if kind == "zero":
        return np.zeros((1, n))
    if kind == "list":
        return _rows(r, "angles", n)
    count = r.integer("count")
    if not 1 <= count <= 100_000:
        raise r.fail("count", "an integer in 1..100,000", count)
    seed = r.integer("seed", 0)
    if not 0 <= seed < 2**64:  # numpy's generator takes a non-negative integer below 2^64
        raise r.fail("seed", "an integer in 0..2^64 - 1", seed)
    return random_states(count, n, seed)


def _parse(path: str, data: dict[str, Any], default_name: str) -> SweepSpec:
    top = Reader(path, data)
    top.only(_TOP_KEYS)
    t_end = top.number("t_end", positive=True)
    dt = top.number("dt", 0.01, positive=True)
    if dt > t_end or t_end / dt > MAX_SAMPLES:
        raise top.fail("dt", f"a number <= t_end = {t_end} with t_end / dt <= {MAX_SAMPLES:,}", dt)
    array = parse_array(top.table("array"))
    torque = top.number("torque", 1.0, positive=True)
    try:
        check_request([torque, 0.0, 0.0], array.h_ref)
    except QpsteerError as exc:
        raise top.fail("torque", f"a magnitude within the closed-form laws' range ({exc})") from None
    m_threshold = top.number("m_threshold", positive=True) if "m_threshold" in data else None
    rate_limit = top.number("rate_limit", DEFAULT_RATE_LIMIT, positive=True)
    groups, left_out = applicable_groups(_laws(path, top), array, rate_limit)
    if not groups:
        raise top.fail("laws", f"at least one law that applies to the array{_reasons(left_out)}")
    directions, symmetry = _directions(top.table("directions"), array)
    init = top.table("initial", required=False)
    theta0 = _initial(init, array.n)
    if symmetry is not None:
        _check_symmetric(top, init, array, symmetry, theta0, groups)
    spec = SweepSpec(
        name=top.string("name", default_name),
        array=array,
        groups=groups,
        directions=directions,
        theta0=theta0,
        torque=torque,
        t_end=t_end,
        dt=dt,
        rate_limit=rate_limit,
        m_threshold=m_threshold,
        symmetry=symmetry,
        description=top.string("description", ""),
        source=Path(path) if Path(path).exists() else None,
        left_out=left_out,
    )
    if spec.n_cases > MAX_CASES:
        raise top.fail("directions", f"at most {MAX_CASES:,} cases in all, got {spec.n_cases:,}")
    return spec


def _check_symmetric(
    top: Reader,
    init: Reader,
    array: CMGArray,
    sym: Symmetry,
    theta0: FloatArray,
    groups: tuple[LawGroup, ...],
) -> None:
    if not np.allclose(sym.apply_theta(theta0), theta0, atol=1e-12):
        raise init.fail("kind", f"initial states the hemisphere's gimbal permutation {sym.permutation} keeps")
    for g in groups:
        if not check_equivariant(g.make(DEFAULT_RATE_LIMIT), array, sym):
            raise top.fail(
                "directions.kind", f"'fibonacci': law {g.label!r} does not commute with the array's half turn"
            )


def load_spec(path: str | Path) -> SweepSpec:
    """Load a sweep spec (TOML) into a :class:`SweepSpec`.

    Args:
        path: A file path, or the name of a shipped spec (``"paper_small"``: ``problems/sweeps/``).

    Raises:
        ProblemFileError: The file is missing, not valid TOML, or a key is missing or malformed; the
            message names the file and the key.
        InputTypeError: ``path`` is neither a str nor a Path.
    """
    hint = f"; shipped specs: {', '.join(shipped_specs())}"
    data, p = read_toml(path, _shipped, "sweep spec", hint)
    return _parse(str(p), data, p.stem)


def _shipped(name: str) -> Path:
    """The shipped spec ``name``, or ``name`` as a path (whose reading then fails, listing the specs)."""
    return next((p for p in shipped_files("sweeps") if p.stem == name), Path(name))


def shipped_specs() -> list[str]:
    """The names of the specs shipped in ``problems/sweeps/`` (``"paper_small"``, ...)."""
    return sorted(p.stem for p in shipped_files("sweeps"))


def loads_spec(text: str, path: str = "<string>", name: str = "sweep") -> SweepSpec:
    """Parse sweep-spec ``text`` (TOML) into a :class:`SweepSpec`; ``path`` names it in messages.

    Raises:
        ProblemFileError: Not valid TOML, or a key is missing or malformed.
    """
    return _parse(path, parse_toml(text, path), name)
