"""Initial guesses for the global IKP: a local law simulated on the same momentum path.

IPOPT needs a good initial guess: started from zero gimbal angles it tends to follow the
pseudoinverse's path into the elliptic singularity. :func:`warm_start_guess` simulates a local law
on the path's torque and resamples its angles; :func:`resolve_initial_guess` resolves every form of
``solve_ikp(initial_guess=...)``; :func:`solve_in_turn` tries several warm starts until one solves
(:data:`DEFAULT_WARM_STARTS`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer import laws
from qpsteer._validate import FloatArray, real_array
from qpsteer.errors import InfeasibleProblemError, ParameterError, ShapeError, SolverError
from qpsteer.model.array import CMGArray
from qpsteer.offline.result import OfflineResult
from qpsteer.sim.simulator import Trajectory, simulate

__all__ = [
    "DEFAULT_WARM_STARTS",
    "PRECHECK_STATUSES",
    "resolve_initial_guess",
    "sample_times",
    "applicable_starts",
    "solve_in_turn",
    "warm_start_guess",
]

#: The local laws whose trajectories :func:`qpsteer.offline.ikp_for_maneuver` tries as initial
#: guesses, in order: the first whose trajectory IPOPT can repair wins (from ``sr``, trapped at the
#: elliptic singularity, it reports local infeasibility on x_axis; from ``sr+null`` it solves all three
#: paper maneuvers with the printed null term of eq. (5)). On an array where a law does not apply
#: (``sr+null`` and ``null`` need four free CMGs) it is left out (:func:`applicable_starts`), so a
#: failed six-CMG cone starts from ``sr+lg``, then ``sr``.
DEFAULT_WARM_STARTS = ("sr+null", "sr+lg", "sr", "null")


def applicable_starts(
    starts: str | Sequence[str | None] | None, array: Any, explicit: bool
) -> str | list[str | None] | None:
    """``starts`` without the laws that do not apply to ``array`` (:func:`qpsteer.laws.applies`).

    Raises:
        ParameterError: ``explicit`` (the caller named the warm starts) and one does not apply, or
            none is left.
    """
    from qpsteer import laws

    if starts is None or isinstance(starts, str):
        seq: list[str | None] = [starts]
    elif isinstance(starts, Sequence):
        seq = list(starts)
    else:
        return starts  # solve_in_turn names the error
    kept: list[str | None] = []
    for start in seq:
        if start is None or start == "zeros" or not isinstance(start, str) or start not in laws.available():
            kept.append(start)
            continue
        why = laws.applies(start, array)
        if why is None:
            kept.append(start)
        elif explicit:
            raise ParameterError(f"warm start {start!r} does not apply to the array: {why}")
    if not kept:
        raise ParameterError(f"no warm start of {seq!r} applies to the array")
    return kept if not isinstance(starts, str) and starts is not None else kept[0]


#: Statuses of the checks made before solving: no initial guess can help with these.
PRECHECK_STATUSES = ("Outside_Envelope", "Inconsistent_Theta0")


def sample_times(N: int, dt: float) -> FloatArray:
    """Sample times ``k dt``, k = 0 ... N - 1, s, shape (N,)."""
    return np.asarray(np.arange(N) * dt, dtype=np.float64)


def _resample(t_src: FloatArray, theta_src: FloatArray, t: FloatArray) -> FloatArray:
    """Linear interpolation per gimbal (held constant beyond the source's end)."""
    return np.column_stack([np.interp(t, t_src, theta_src[:, j]) for j in range(theta_src.shape[1])])


def warm_start_guess(
    array: CMGArray,
    h_path: FloatArray,
    dt: float,
    law: str,
    theta0: FloatArray | None = None,
    params: Mapping[str, Any] | None = None,
) -> tuple[FloatArray, Trajectory]:
    """Gimbal angles from simulating local law ``law`` on the torque of ``h_path``.

    The torque is the piecewise-constant ``(h[k+1] - h[k]) / dt``; the run uses the continuous
    method with output every ``dt``. A run that ends early (``"mp"`` at a singular state) is held
    at its last angles for the remaining samples.

    Args:
        array: The CMG array.
        h_path: Momentum samples, N m s, shape (N, 3), every ``dt``.
        dt: Sample interval, s.
        law: A registered law name.
        theta0: Initial gimbal angles, rad, shape (n,); default zeros.
        params: Keyword parameters of the law.

    Returns:
        The angles, rad, shape (N, n), and the simulated run.
    """
    N = h_path.shape[0]
    hdot = np.diff(h_path, axis=0) / dt
    t_end = (N - 1) * dt

    def request(t: float) -> FloatArray:
        return hdot[min(math.floor(t / dt + 1e-9), N - 2)]

    th0 = np.zeros(array.n) if theta0 is None else theta0
    traj = simulate(array, laws.get(law, **dict(params or {})), request, t_end=t_end, dt=dt, theta0=th0)
    return _resample(traj.t, traj.theta, sample_times(N, dt)), traj


def resolve_initial_guess(
    array: CMGArray,
    h: FloatArray,
    dt: float,
    th0: FloatArray | None,
    guess: ArrayLike | Trajectory | str | None,
    params: Mapping[str, Any] | None = None,
) -> tuple[FloatArray, str]:
    """The IKP's initial angles, rad, shape (N, n), from any form of ``initial_guess``, and a label.

    Args:
        array: The CMG array.
        h: Momentum samples, N m s, shape (N, 3).
        dt: Sample interval, s.
        th0: The fixed initial angles, rad, shape (n,), or None.
        guess: A registered law name (:func:`warm_start_guess`), a Trajectory (resampled), angles
            of shape (N, n) or (n,) (held), or None / ``"zeros"`` (zeros, or ``th0`` held).
        params: Keyword parameters of a warm-start law.

    Raises:
        InputTypeError: ``guess`` is neither a name, a Trajectory nor real numbers.
        ShapeError: Angles of the wrong shape or not finite.
        UnknownNameError: ``guess`` names no registered law.
    """
    N, n = h.shape[0], array.n
    if guess is None or (isinstance(guess, str) and guess == "zeros"):
        base = np.zeros((N, n)) if th0 is None else np.tile(th0, (N, 1))
        return base, "zeros" if th0 is None or not np.any(th0) else "theta0 held"
    if isinstance(guess, str):
        theta, _ = warm_start_guess(array, h, dt, guess, th0, params)
        return theta, f"law {guess}"
    if isinstance(guess, Trajectory):
        return _resample(guess.t, guess.theta, sample_times(N, dt)), f"trajectory {guess.law}"
    arr = real_array(guess, "initial_guess", f"a law name, a Trajectory, or angles ({N}, {n}) or ({n},) rad")
    if arr.shape == (n,) and np.all(np.isfinite(arr)):
        return np.tile(arr, (N, 1)), "constant angles"
    if arr.shape != (N, n) or not np.all(np.isfinite(arr)):
        raise ShapeError(
            f"initial_guess angles must be finite with shape ({N}, {n}) or ({n},), got {arr.shape}"
        )
    return arr, "given angles"


def solve_in_turn(
    starts: str | Sequence[str | None] | None,
    solve: Callable[[str | None], OfflineResult],
) -> tuple[OfflineResult, str | None]:
    """Call ``solve(start)`` for each warm start in turn until one succeeds.

    A failure of the checks made before solving (:data:`PRECHECK_STATUSES`: the path leaves the
    envelope, ``theta0`` does not give the first sample) is raised at once, since no initial guess
    can help with it.

    Args:
        starts: A warm start (law name, ``"zeros"`` or None) or a sequence of them.
        solve: Solves the IKP from one warm start; raises :class:`~qpsteer.errors.SolverError` on
            failure.

    Returns:
        The first successful result and the warm start that gave it.

    Raises:
        ParameterError: ``starts`` is an empty sequence, or not a name, None or a sequence of them.
        SolverError: Every warm start failed: the error of the last one.
    """
    if starts is None or isinstance(starts, str):
        tried: list[str | None] = [starts]
    elif isinstance(starts, Sequence) and all(s is None or isinstance(s, str) for s in starts):
        tried = list(starts)
    else:
        raise ParameterError(f"warm_start must be a law name, None or a sequence of them, got {starts!r}")
    if not tried:
        raise ParameterError("warm_start must name at least one law")
    for start in tried[:-1]:
        try:
            return solve(start), start
        except InfeasibleProblemError as exc:
            if exc.status in PRECHECK_STATUSES:
                raise
        except SolverError:
            pass  # the next warm start may solve
    return solve(tried[-1]), tried[-1]
