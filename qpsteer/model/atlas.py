r"""The singular-surface atlas of an SGCMG array: every singular state, for directions on a sphere.

**Singular states.** A state is singular when the Jacobian :math:`J` (columns
:math:`g_i \times h_i`) has rank < 3, i.e. when a unit *singular direction* :math:`u` exists with
:math:`u^T J = 0`: no gimbal rate gives torque along :math:`u`. Since
:math:`u \cdot (g_i \times h_i) = h_i \cdot (u \times g_i)`, each rotor momentum :math:`h_i` (a
circle in the plane perpendicular to :math:`g_i`) is then at an extremum of its projection
:math:`u \cdot h_i`, i.e. parallel or antiparallel to the projection of :math:`u` on that plane:

.. math:: h_i = \epsilon_i\, h_{0,i}\, \frac{(g_i \times u) \times g_i}{|g_i \times u|},
   \qquad \epsilon_i = \pm 1,

so every direction :math:`u` and sign set :math:`\epsilon \in \{\pm 1\}^n` gives one singular state,
its momentum :math:`h = \sum_i h_i` (``points``) and gimbal angles
:math:`\theta_i = \operatorname{atan2}(h_i \cdot t_i, h_i \cdot r_i)` in the convention of
:mod:`qpsteer.model.array` (:math:`h_i = h_{0,i} (\cos\theta_i r_i + \sin\theta_i t_i)`), reached
exactly: ``array.momentum(theta)`` equals the point to round-off (Margulies and Aubrun, J. Astronaut.
Sci. 26(2), 1978; Bedrossian et al. 1990). The state :math:`(u, \epsilon)` is the same as
:math:`(-u, -\epsilon)`, so over a whole sphere of directions with all :math:`2^n` sign sets every
state appears twice; :meth:`SingularSurfaces.canonical` keeps each once (the sign sets with
:math:`\epsilon_1 = +1`).

**Degenerate directions.** Where :math:`u` is parallel to a gimbal axis (:math:`|g_i \times u| <`
``DIRECTION_TOL``) rotor ``i`` contributes nothing along :math:`u` at any angle and the formula has
no unique :math:`h_i`: :func:`singular_surfaces` skips such directions (their number is
``SingularSurfaces.skipped``), :func:`envelope` uses :math:`\theta_i = 0` for that rotor (any angle
gives the same projection, so the envelope magnitude is exact).

**Classification.** With all :math:`\epsilon_i` equal the state maximises (all :math:`+1`) or
minimises (all :math:`-1`, the maximum along :math:`-u`) :math:`u \cdot h` over all gimbal angles:
it lies on the momentum envelope, kind ``"external"``. Every other sign set is internal. Along a
null motion :math:`\theta + \delta\theta` (:math:`J \delta\theta = 0`), since
:math:`d^2 h_i / d\theta_i^2 = -h_i`,

.. math:: u \cdot \delta h = -\tfrac12\, \delta\theta^T P\, \delta\theta + O(|\delta\theta|^3),
   \qquad P = \operatorname{diag}(u \cdot h_i) = \operatorname{diag}(\epsilon_i h_{0,i} |g_i \times u|),

so a null motion that keeps :math:`h` constant must have :math:`\delta\theta^T P \delta\theta = 0`
on the null space of :math:`J`. With an orthonormal basis :math:`E` (n x (n - 2)) of that null space
(rank 2 at a singular state) the quadratic form is :math:`Q = E^T P E` (Kurokawa, J. Guid. Control
Dyn. 30(5), 2007, Sec. III; Valk et al., J. Guid. Control Dyn. 41(5), 2018, Sec. II):

- :math:`Q` definite (all eigenvalues of one sign, either sign): no null motion leaves the state:
  ``"elliptic"`` (for the external states :math:`Q` is always definite: :math:`P > 0` or
  :math:`P < 0`);
- :math:`Q` indefinite (eigenvalues of both signs): null motion through the state exists:
  ``"hyperbolic"``;
- :math:`Q` with an eigenvalue :math:`|\lambda| \le` ``DEGENERATE_TOL`` :math:`\cdot h_{ref}`, or
  :math:`J` of rank 1 (second singular value below the same tolerance): the second-order test
  says nothing: ``"degenerate"`` (the boundary between elliptic and hyperbolic patches; measure
  zero on the sphere of directions, and not seen on a Fibonacci sphere of the pyramid). External
  states are always ``"external"``.

Because :math:`J_\epsilon = J_+ \operatorname{diag}(\epsilon)` (:math:`J_+` the all-plus state for
the same :math:`u`), the null space is :math:`\operatorname{diag}(\epsilon) E_+` with :math:`E_+`
the null basis of :math:`J_+` (still orthonormal), :math:`Q_\epsilon = E_+^T
\operatorname{diag}(\epsilon_i h_{0,i} |g_i \times u|) E_+` and :math:`m = \sqrt{\det(J J^T)}` is
the same for every sign set: one 3 x n SVD per direction serves all :math:`2^n` sign sets, and
20,000 directions take about 0.5 s for the pyramid (320,000 states) and 3 to 4 s for a six-CMG
array (1.28 million states; ``benchmarks/bench_atlas.py``).

**Known cases.** For the 54.73 deg pyramid, :math:`u = +x`, :math:`\epsilon = (+1, -1, +1, +1)` gives
:math:`h = (2\cos\beta, 0, 0)`, :math:`P = \operatorname{diag}(\cos\beta, -1, \cos\beta, 1)` and, in
the (non-orthonormal) null basis :math:`(1, 0, -1, 0)`, :math:`(\cos\beta, 1, \cos\beta, -1)`, the form
:math:`\operatorname{diag}(2\cos\beta, 2\cos^3\beta)`: positive definite, elliptic (Bedrossian et al.,
Sec. III); :math:`u = +z`, :math:`\epsilon = (+1, -1, +1, -1)` gives :math:`h = 0` with
:math:`Q = \operatorname{diag}(\sin\beta, -\sin\beta)`: hyperbolic; and :math:`u = +z`,
:math:`\epsilon = (+1, +1, +1, -1)` gives :math:`Q = \operatorname{diag}(\sin\beta, 0)`: degenerate.
"""

from __future__ import annotations

import itertools
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from qpsteer._validate import FloatArray, real_array
from qpsteer.errors import NonFiniteError, ParameterError, ShapeError
from qpsteer.model.array import CMGArray, check_array

__all__ = [
    "DEGENERATE_TOL",
    "DIRECTION_TOL",
    "KINDS",
    "MAX_LATTICE",
    "MAX_STATES",
    "Envelope",
    "SingularSurfaces",
    "envelope",
    "fibonacci_sphere",
    "sign_sets",
    "singular_surfaces",
]

#: The kinds of singular state, in the order used for plots and counts.
KINDS = ("external", "elliptic", "hyperbolic", "degenerate")
#: A direction with ``|g_i x u|`` below this for some gimbal axis is degenerate (skipped).
DIRECTION_TOL = 1e-9
#: Relative tolerance (times ``h_ref``, N m s) below which an eigenvalue of Q counts as zero.
DEGENERATE_TOL = 1e-9
#: Most singular states (directions x sign sets) one call computes (memory: ~ (6n + 10) floats each).
MAX_STATES = 4_000_000
#: The most points :func:`fibonacci_sphere` makes (their array alone takes 2.4 GB).
MAX_LATTICE = 100_000_000
#: Directions handled per block (bounds the temporary arrays).
_BLOCK_STATES = 131_072


@dataclass(frozen=True, eq=False)
class SingularSurfaces:
    """The singular states of an array: one row per (direction, sign set).

    Attributes:
        array: The CMG array.
        points: Array momentum at each singular state, N m s, shape (M, 3).
        directions: The unit singular direction ``u`` of each state, shape (M, 3).
        signs: The sign set ``eps`` (+1 or -1 per CMG), shape (M, n), int8.
        theta: Gimbal angles of the state, rad, in (-pi, pi], shape (M, n).
        kind: ``"external"``, ``"elliptic"``, ``"hyperbolic"`` or ``"degenerate"``, shape (M,).
        m: The singularity measure ``sqrt(det(J J^T))`` at the state (0 to round-off), shape (M,).
        q_eigenvalues: Eigenvalues of ``Q = E^T P E`` in ascending order, N m s, shape (M, n - 2).
        skipped: How many directions were skipped as degenerate (parallel to a gimbal axis).
        label: A name for the array, used in figure titles.
    """

    array: CMGArray
    points: FloatArray
    directions: FloatArray
    signs: np.ndarray
    theta: FloatArray
    kind: np.ndarray
    m: FloatArray
    q_eigenvalues: FloatArray
    skipped: int = 0
    label: str = ""

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def internal(self) -> np.ndarray:
        """Boolean mask (M,) of the internal states (every kind but ``"external"``)."""
        return self.kind != "external"

    def counts(self) -> dict[str, int]:
        """Number of states of each kind, in the order of :data:`KINDS` (zeros included)."""
        return {k: int(np.count_nonzero(self.kind == k)) for k in KINDS}

    def subset(self, mask: Any) -> SingularSurfaces:
        """The states selected by a boolean mask or an index array over the M rows."""
        sel = np.asarray(mask)
        return SingularSurfaces(
            self.array,
            self.points[sel],
            self.directions[sel],
            self.signs[sel],
            self.theta[sel],
            self.kind[sel],
            self.m[sel],
            self.q_eigenvalues[sel],
            self.skipped,
            self.label,
        )

    def canonical(self) -> SingularSurfaces:
        """Each singular state once: the rows with ``eps_1 = +1`` (``(u, eps)`` is ``(-u, -eps)``)."""
        return self.subset(self.signs[:, 0] > 0)

    def as_dict(self) -> dict[str, np.ndarray]:
        """The arrays (and the array geometry) by name, as written to ``atlas.npz``.

        ``locked_momentum`` is the constant momentum of any locked (failed) rotors, N m s (zero
        without): ``points`` include it.
        """
        return {
            "points": self.points,
            "directions": self.directions,
            "signs": self.signs,
            "theta": self.theta,
            "kind": self.kind,
            "m": self.m,
            "q_eigenvalues": self.q_eigenvalues,
            "skipped": np.array(self.skipped),
            "gimbal_axes": np.asarray(self.array.gimbal_axes),
            "rotor_axes": np.asarray(self.array.rotor_axes),
            "h0": np.asarray(self.array.h0),
            "locked_momentum": np.asarray(self.array.locked_momentum, dtype=float),
            "label": np.array(self.label),
        }


class Envelope(NamedTuple):
    """The momentum envelope along given directions (the external singular surface)."""

    #: The envelope point along each direction, N m s, shape (K, 3).
    points: FloatArray
    #: Its projection on the (unit) direction, ``u . h``, the largest reachable, N m s, shape (K,).
    magnitudes: FloatArray
    #: Gimbal angles reaching it, rad, shape (K, n).
    theta: FloatArray
    #: The unit directions, shape (K, 3).
    directions: FloatArray


def fibonacci_sphere(n: int) -> FloatArray:
    r"""``n`` nearly uniform unit vectors on the sphere (the Fibonacci lattice), shape (n, 3).

    Point ``k`` has :math:`z_k = 1 - (2k + 1)/n` and azimuth :math:`k \pi (3 - \sqrt5)` (the golden
    angle); the poles themselves are never included.

    Raises:
        ParameterError: ``n`` is not an integer in 1..:data:`MAX_LATTICE` (bools and floats refused).
    """
    k = _count(n, "n")
    if k > MAX_LATTICE:  # (numpy's MemoryError, or minutes of swapping, otherwise)
        raise ParameterError(f"n must be <= MAX_LATTICE = {MAX_LATTICE:,} points (2.4 GB), got {k:,}")
    i = np.arange(k, dtype=float)
    z = 1.0 - (2.0 * i + 1.0) / k
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def sign_sets(n: int) -> np.ndarray:
    """All ``2**n`` sign sets of ``n`` CMGs, shape (2**n, n), int8; row 0 is all +1, the last all -1.

    Row ``s`` has ``eps_i = -1`` where bit ``n - 1 - i`` of ``s`` is set (lexicographic order).
    """
    k = _count(n, "n")
    return np.array(list(itertools.product((1, -1), repeat=k)), dtype=np.int8)


def singular_surfaces(
    array: CMGArray,
    n_directions: int = 20_000,
    *,
    directions: Any = None,
    signs: Any = None,
    label: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SingularSurfaces:
    """Every singular state for directions on a Fibonacci sphere (or given ones) and every sign set.

    Args:
        array: The CMG array (n >= 3).
        n_directions: Number of directions on the Fibonacci sphere (:func:`fibonacci_sphere`); an
            integer >= 1. Ignored when ``directions`` is given.
        directions: Explicit directions, shape (K, 3), any non-zero length (normalised here).
        signs: Sign sets to use, shape (S, n), entries +1 or -1; default all ``2**n``
            (:func:`sign_sets`).
        label: Name of the array for figure titles (default ``"<n>-CMG array"``).
        progress: Called with (directions done, directions in all) after each block of directions.

    Returns:
        The :class:`SingularSurfaces`, rows ordered direction-major (``k * S + s``), degenerate
        directions left out.

    Raises:
        InputTypeError: ``array`` is not a :class:`~qpsteer.model.array.CMGArray`, or ``directions`` or
            ``signs`` are not real numbers.
        ParameterError: ``n_directions`` is not an integer >= 1, a direction is the zero vector, a
            sign is not +1 or -1, or directions x sign sets exceeds :data:`MAX_STATES`.
        ShapeError: ``directions`` is not (K, 3) or ``signs`` not (S, n), with K, S >= 1.
        NonFiniteError: ``directions`` has NaN or inf.
    """
    arr = check_array(array)
    n = arr.n
    eps = sign_sets(n) if signs is None else _signs(signs, n)
    # the count checked before the lattice is built (99,999,999,999 directions: 2.4 TB)
    given = None if directions is None else _directions(directions)
    count = _count(n_directions, "n_directions") if given is None else given.shape[0]
    if count * eps.shape[0] > MAX_STATES:
        raise ParameterError(
            f"{count} directions x {eps.shape[0]} sign sets = {count * eps.shape[0]} "
            f"singular states exceeds MAX_STATES = {MAX_STATES}: use fewer directions or pass signs="
        )
    u_all = fibonacci_sphere(count) if given is None else given
    G = np.asarray(arr.gimbal_axes)
    cross = np.linalg.norm(np.cross(u_all[:, None, :], G[None, :, :]), axis=2)
    keep = np.min(cross, axis=1) >= DIRECTION_TOL
    u_all = u_all[keep]
    block = max(1, _BLOCK_STATES // eps.shape[0])
    parts = []
    for i in range(0, u_all.shape[0], block):
        parts.append(_block(arr, u_all[i : i + block], eps))
        if progress is not None:
            progress(min(i + block, u_all.shape[0]), u_all.shape[0])
    if not parts:  # every direction degenerate: an empty atlas
        parts = [
            (
                np.zeros((0, 3)),
                np.zeros((0, 3)),
                np.zeros((0, n)),
                np.zeros(0),
                np.zeros(0, dtype="<U10"),
                np.zeros((0, n - 2)),
            )
        ]
    cols = [np.concatenate([p[j] for p in parts]) for j in range(6)]
    points, dirs, theta, m, kind, q = cols
    return SingularSurfaces(
        array=arr,
        points=points,
        directions=dirs,
        signs=np.tile(eps, (u_all.shape[0], 1)),
        theta=theta,
        kind=kind,
        m=m,
        q_eigenvalues=q,
        skipped=int(np.count_nonzero(~keep)),
        label=label if label is not None else f"{n}-CMG array",
    )


def envelope(array: CMGArray, directions: Any) -> Envelope:
    r"""The momentum envelope: the largest momentum along each direction (all ``eps_i = +1``).

    Along a unit ``u`` it is :math:`\sum_i h_{0,i} |g_i \times u|`, reached with every rotor at the
    projection of ``u`` on its plane (``CMGArray.envelope_radius`` for one direction). A rotor whose
    gimbal axis is parallel to ``u`` contributes nothing at any angle; its angle is set to 0.

    Args:
        array: The CMG array.
        directions: Directions, shape (K, 3), any non-zero length (normalised here).

    Returns:
        :class:`Envelope` with ``points`` (K, 3), ``magnitudes`` (K,), ``theta`` (K, n) and the
        unit ``directions`` (K, 3).

    Raises:
        InputTypeError: ``array`` is not a CMGArray or ``directions`` not real numbers.
        ShapeError: ``directions`` is not of shape (K, 3) with K >= 1.
        NonFiniteError: ``directions`` has NaN or inf.
        ParameterError: A direction is the zero vector.
    """
    arr = check_array(array)
    u = _directions(directions)
    _, norm, c, s = _rotor_frames(arr, u)
    deg = norm < DIRECTION_TOL
    c = np.where(deg, 1.0, c)
    s = np.where(deg, 0.0, s)
    theta = np.arctan2(s, c)
    points = arr.momentum(theta)
    magnitudes = norm @ np.asarray(arr.h0) + u @ np.asarray(arr.locked_momentum)
    return Envelope(points, magnitudes, theta, u)


def _rotor_frames(arr: CMGArray, u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per direction and rotor: the unit extremal momentum direction w (K, n, 3), |g x u|, w . r, w . t."""
    G = np.asarray(arr.gimbal_axes)
    gxu = np.cross(G[None, :, :], u[:, None, :])
    # (g x u) x g: perpendicular to g to round-off even when u is nearly parallel to g.
    perp = np.cross(gxu, G[None, :, :])
    norm = np.linalg.norm(gxu, axis=2)
    w = perp / np.where(norm > 0.0, norm, 1.0)[:, :, None]
    w /= np.where(norm > 0.0, np.linalg.norm(w, axis=2), 1.0)[:, :, None]
    c = np.einsum("kij,ij->ki", w, np.asarray(arr.rotor_axes))
    s = np.einsum("kij,ij->ki", w, np.asarray(arr.torque_axes))
    return w, norm, c, s


def _block(
    arr: CMGArray, u: FloatArray, eps: np.ndarray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, np.ndarray, FloatArray]:
    """The singular states of one block of (non-degenerate) directions, rows direction-major."""
    K, S, n = u.shape[0], eps.shape[0], arr.n
    h0 = np.asarray(arr.h0)
    w, norm, c, s = _rotor_frames(arr, u)
    e = eps.astype(float)
    # Rotor momenta of the all-plus state, (K, n, 3); a sign set flips rotors.
    hw = w * h0[None, :, None]
    # Plus the constant momentum of locked rotors (CMGArray.with_locked), zero otherwise.
    points = np.einsum("si,kij->ksj", e, hw).reshape(K * S, 3) + np.asarray(arr.locked_momentum)
    theta = np.arctan2(e[None, :, :] * s[:, None, :], e[None, :, :] * c[:, None, :]).reshape(K * S, n)
    # The all-plus Jacobian J_+ (K, 3, n), columns g_i x h_i; J_eps = J_+ diag(eps).
    G = np.asarray(arr.gimbal_axes)
    jp = np.swapaxes(np.cross(G[None, :, :], hw), 1, 2)
    _, sv, vt = np.linalg.svd(jp)
    E = np.swapaxes(vt[:, 2:, :], 1, 2)  # (K, n, n - 2): null space of J_+ (rank 2)
    p = norm * h0[None, :]  # |u . h_i| = h0_i |g_i x u|
    lam = _q_eigenvalues(E, p, e)
    tol = DEGENERATE_TOL * arr.h_ref
    m_dir = np.prod(sv, axis=1)  # sqrt(det(J J^T)); accurate at m = 0, unlike the determinant
    m = np.repeat(m_dir, S)
    external = np.all(e == e[:, :1], axis=1)
    definite = (lam[:, 0] > tol) | (lam[:, -1] < -tol)
    indefinite = (lam[:, 0] < -tol) & (lam[:, -1] > tol)
    rank1 = np.repeat(sv[:, 1] <= tol, S)
    kind = np.where(definite, "elliptic", np.where(indefinite, "hyperbolic", "degenerate"))
    kind = np.where(rank1, "degenerate", kind)
    kind = np.where(np.tile(external, K), "external", kind).astype("<U10")
    return points, np.repeat(u, S, axis=0), theta, m, kind, lam


def _q_eigenvalues(E: FloatArray, p: FloatArray, e: FloatArray) -> FloatArray:
    """Ascending eigenvalues of ``Q = E^T diag(eps_i p_i) E`` for every direction and sign set, (K S, d).

    ``E`` (K, n, d) is the null basis per direction, ``p`` (K, n) the ``h0_i |g_i x u|``, ``e`` (S, n)
    the sign sets. When the sign sets come in complementary pairs (row ``S - 1 - s`` is minus row
    ``s``, as in :func:`sign_sets`), ``Q`` of the complement is ``-Q``: half the eigenproblems suffice.
    """
    K, n, d = E.shape
    S = e.shape[0]
    outer = (E[:, :, :, None] * E[:, :, None, :] * p[:, :, None, None]).reshape(K, n, d * d)
    paired = S % 2 == 0 and np.array_equal(e[::-1], -e)
    half = e[: S // 2] if paired else e
    Q = np.matmul(half[None, :, :], outer).reshape(K * half.shape[0], d, d)
    lam = _sym_eigvals(Q).reshape(K, half.shape[0], d)
    if paired:
        lam = np.concatenate([lam, -lam[:, ::-1, ::-1]], axis=1)
    return lam.reshape(K * S, d)


def _sym_eigvals(Q: FloatArray) -> FloatArray:
    """Ascending eigenvalues of a batch of symmetric matrices (closed form for 1 x 1 and 2 x 2)."""
    d = Q.shape[-1]
    if d == 1:
        return Q[:, 0, :].copy()
    if d == 2:
        a, b, c = Q[:, 0, 0], 0.5 * (Q[:, 0, 1] + Q[:, 1, 0]), Q[:, 1, 1]
        mid = 0.5 * (a + c)
        rad = np.hypot(0.5 * (a - c), b)
        return np.stack([mid - rad, mid + rad], axis=1)
    return np.asarray(np.linalg.eigvalsh(0.5 * (Q + np.swapaxes(Q, 1, 2))), dtype=np.float64)


def _count(value: Any, name: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{name} must be an integer >= 1, got {value!r} ({type(value).__name__})")
    k = int(value)
    if k < 1:
        raise ParameterError(f"{name} must be an integer >= 1, got {k}")
    return k


def _directions(value: Any) -> FloatArray:
    d = real_array(value, "directions", "shape (K, 3)")
    if d.ndim != 2 or d.shape[1] != 3 or d.shape[0] < 1:
        raise ShapeError(f"directions must have shape (K, 3) with K >= 1, got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise NonFiniteError("directions must be finite (no NaN or inf)")
    peak = np.max(np.abs(d), axis=1)
    zero = np.flatnonzero(peak == 0.0)
    if zero.size:
        raise ParameterError(f"directions[{zero[0]}] is the zero vector: a direction must be non-zero")
    scaled = d / peak[:, None]
    return scaled / np.linalg.norm(scaled, axis=1)[:, None]


def _signs(value: Any, n: int) -> np.ndarray:
    e = real_array(value, "signs", f"shape (S, {n}) of +1 and -1")
    if e.ndim != 2 or e.shape[1] != n or e.shape[0] < 1:
        raise ShapeError(f"signs must have shape (S, {n}) with S >= 1, got shape {e.shape}")
    if not np.all((e == 1.0) | (e == -1.0)):
        raise ParameterError("signs must hold only +1 and -1")
    return e.astype(np.int8)
