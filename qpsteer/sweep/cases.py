r"""The cases of a sweep: torque directions, initial gimbal states, law groups and stable case ids.

A sweep runs every law group (a law with one set of parameters) from every initial state along
every torque direction. Directions are unit vectors, shape (K, 3):

- :func:`fibonacci_directions`: ``count`` nearly uniform points
  (:func:`qpsteer.model.atlas.fibonacci_sphere`);
- a list given in the spec (normalised);
- :func:`hemisphere_directions`: half of a Fibonacci sphere of ``2 count`` points, the half on one
  side of a plane that a rotation symmetry of the array (:func:`array_symmetry`) maps to the other.

The symmetry is a half turn ``Q = 2 a a^T - I`` about an axis ``a`` and a permutation ``p`` of the
gimbals with ``Q g_i = g_p(i)`` and ``Q r_i = r_p(i)`` (gimbal and rotor axes; then also
``Q t_i = t_p(i)``), so ``h(P theta) = Q h(theta)`` with ``(P theta)_p(i) = theta_i``. A law that
commutes with it (``rates(P theta, Q hdot) = P rates(theta, hdot)``, checked by
:func:`check_equivariant`) gives from a state ``theta0 = P theta0`` the same run along ``Q d`` as
along ``d``: the run along ``d`` stands for both.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qpsteer import laws
from qpsteer._validate import FloatArray
from qpsteer.errors import InputTypeError
from qpsteer.model.array import CMGArray
from qpsteer.model.atlas import fibonacci_sphere

__all__ = [
    "PAPER_DIRECTIONS",
    "LawGroup",
    "Symmetry",
    "array_symmetry",
    "case_id",
    "check_equivariant",
    "fibonacci_directions",
    "group_label",
    "hemisphere_directions",
    "random_states",
]

#: The paper's constant-torque directions, marked on the maps: X (x_axis) and XY (xy_axis).
PAPER_DIRECTIONS = {"X": (1.0, 0.0, 0.0), "XY": (1.0 / np.sqrt(2.0), 1.0 / np.sqrt(2.0), 0.0)}

#: Tolerance of the symmetry's axis matches (unit vectors) and of the equivariance check (rad/s).
_SYM_TOL = 1e-9


@dataclass(frozen=True)
class Symmetry:
    """A half-turn symmetry of an array.

    Attributes:
        rotation: ``Q``, a proper rotation, shape (3, 3).
        permutation: ``p``: gimbal ``i`` goes to gimbal ``p[i]``, shape (n,).
        normal: The unit vector ``w`` with ``Q w = -w`` that splits the sphere: the hemisphere is
            ``d . w >= 0``, shape (3,).
    """

    rotation: FloatArray
    permutation: tuple[int, ...]
    normal: FloatArray

    def apply_theta(self, theta: FloatArray) -> FloatArray:
        """``P theta`` for states of shape (..., n): ``(P theta)[..., p[i]] = theta[..., i]``."""
        out = np.empty_like(theta)
        out[..., list(self.permutation)] = theta
        return out


@dataclass(frozen=True)
class LawGroup:
    """One law with one parameter set: a registry ``name`` and its keyword ``params``.

    ``label`` names the group in the tables and figures (``"sr+null"``, ``"sr(k0=0.05)"``).
    """

    name: str
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check the parameters: JSON values, as a spec file writes them.

        Numpy scalars and arrays become Python numbers and lists. The parameters are written to the
        table's ``params`` column and the group's label as JSON, and sent to the worker processes
        pickled: a value that is neither would fail there, in another process.

        Raises:
            InputTypeError: ``name`` is not a string, ``params`` not a dict with string keys, or a
                parameter is not a number, bool, string, None, or a list or table of them.
        """
        if not isinstance(self.name, str):
            raise InputTypeError(f"a law group's name must be a law name (a string), got {self.name!r}")
        if not isinstance(self.params, dict):
            raise InputTypeError(
                f"law group {self.name!r}: params must be a dict of parameter names and values, "
                f"got {type(self.params).__name__}"
            )
        plain = {}
        for key, value in self.params.items():
            if not isinstance(key, str):
                raise InputTypeError(f"law group {self.name!r}: parameter names must be strings, got {key!r}")
            plain[key] = _json_value(value, f"law group {self.name!r}: parameter {key!r}")
        object.__setattr__(self, "params", plain)

    @property
    def label(self) -> str:
        """The group's name in tables: ``name`` or ``name(key=value,...)`` for the spec's parameters."""
        return group_label(self.name, self.params)

    def make(self, rate_limit: float) -> laws.SteeringLaw:
        """A fresh law instance; a law that takes ``rate_limit`` gets the sweep's unless set here."""
        params = dict(self.params)
        if "rate_limit" in laws.parameters(self.name) and "rate_limit" not in params:
            params["rate_limit"] = rate_limit
        return laws.get(self.name, **params)


def _json_value(value: Any, where: str) -> Any:
    """``value`` as a JSON value (numpy scalars and arrays as Python numbers and lists), or raise."""
    if value is None or type(value) in (bool, int, float, str):
        return value
    if isinstance(value, (np.bool_, np.integer, np.floating)):
        return value.item()
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        return value.tolist()
    if type(value) in (list, tuple):
        return [_json_value(v, where) for v in value]
    if type(value) is dict and all(isinstance(k, str) for k in value):
        return {k: _json_value(v, f"{where}[{k!r}]") for k, v in value.items()}
    raise InputTypeError(
        f"{where} is {type(value).__name__} {value!r}; a law group's parameters are JSON values, as a "
        "spec file writes them: numbers, bools, strings, None, and lists or tables of them"
    )


def group_label(name: str, params: dict[str, Any]) -> str:
    """``name`` or ``name(k=v,...)`` with the parameters sorted by key and written as JSON."""
    if not params:
        return name
    inner = ",".join(f"{k}={json.dumps(params[k], separators=(',', ':'))}" for k in sorted(params))
    return f"{name}({inner})"


def case_id(label: str, state: int, direction: int) -> str:
    """The stable id of a case: ``"<label>/s<state>/d<direction>"`` (0-based indices)."""
    return f"{label}/s{state:03d}/d{direction:05d}"


def fibonacci_directions(count: int) -> FloatArray:
    """``count`` unit directions of the Fibonacci sphere, shape (count, 3)."""
    return fibonacci_sphere(count)


def _half_turn(axis: FloatArray) -> FloatArray:
    a = axis / np.linalg.norm(axis)
    return 2.0 * np.outer(a, a) - np.eye(3)


def _match(q: FloatArray, array: CMGArray) -> tuple[int, ...] | None:
    """The permutation ``p`` with ``Q g_i = g_p(i)``, ``Q r_i = r_p(i)``, or None."""
    g, r = array.gimbal_axes, array.rotor_axes
    qg, qr = g @ q.T, r @ q.T
    perm: list[int] = []
    for i in range(array.n):
        hits = [
            j
            for j in range(array.n)
            if np.allclose(qg[i], g[j], atol=_SYM_TOL)
            and np.allclose(qr[i], r[j], atol=_SYM_TOL)
            and array.h0[i] == array.h0[j]
        ]
        if len(hits) != 1:
            return None
        perm.append(hits[0])
    if len(set(perm)) != array.n or not np.allclose(q @ array.locked_momentum, array.locked_momentum):
        return None
    return tuple(perm)


def array_symmetry(array: CMGArray) -> Symmetry | None:
    """A half-turn symmetry of ``array`` (see the module), or None if it has none.

    The candidate axes are the coordinate axes, the gimbal axes and the sums and differences of two
    gimbal axes (a half turn swapping two gimbals has its axis along their sum); the first that maps
    the array onto itself is used, and ``w`` is the unit vector perpendicular to it closest to X.
    """
    g = array.gimbal_axes
    candidates = [*np.eye(3), *g]
    for i, j in itertools.combinations(range(array.n), 2):
        candidates += [g[i] + g[j], g[i] - g[j]]
    for axis in candidates:
        if np.linalg.norm(axis) < 1e-6:
            continue
        a = axis / np.linalg.norm(axis)
        q = _half_turn(a)
        perm = _match(q, array)
        if perm is None or perm == tuple(range(array.n)):
            continue
        for ref in np.eye(3):
            w = ref - (ref @ a) * a
            if np.linalg.norm(w) > 1e-6:
                return Symmetry(q, perm, w / np.linalg.norm(w))
    return None


def hemisphere_directions(count: int, symmetry: Symmetry) -> FloatArray:
    """The half ``d . w >= 0`` of a Fibonacci sphere of ``2 count`` points, about ``count`` directions."""
    d = fibonacci_sphere(2 * count)
    return d[d @ symmetry.normal >= 0.0]


def random_states(count: int, n: int, seed: int) -> FloatArray:
    """``count`` gimbal states uniform in ``[-pi, pi)^n`` from ``numpy.random.default_rng(seed)``, rad."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, size=(count, n))


def check_equivariant(law: laws.SteeringLaw, array: CMGArray, symmetry: Symmetry) -> bool:
    """Whether ``law`` commutes with ``symmetry`` at a few random states and requests (see the module).

    Compares ``rates(P theta, Q hdot, t)`` with ``P rates(theta, hdot, t)`` (fresh law copies for
    each call, so a stateful law starts from the same state) to 1e-9 rad/s.
    """
    import copy

    rng = np.random.default_rng(12345)
    for _ in range(4):
        theta = np.asarray(rng.uniform(-np.pi, np.pi, size=array.n), dtype=float)
        hdot = rng.normal(size=3)
        t = float(rng.uniform(0.0, 3.0))
        a = copy.deepcopy(law).rates(array, theta, hdot, t).theta_dot
        b = (
            copy.deepcopy(law)
            .rates(array, symmetry.apply_theta(theta), symmetry.rotation @ hdot, t)
            .theta_dot
        )
        if not np.allclose(symmetry.apply_theta(a), b, atol=_SYM_TOL, rtol=1e-9):
            return False
    return True
