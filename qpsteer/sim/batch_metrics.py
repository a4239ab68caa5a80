r"""The per-run metrics of a batched simulation, kept as running values (no per-step arrays).

:class:`RunningMetrics` is updated once per recorded sample of the live runs and reads nothing
back: N runs cost O(N) memory whatever the number of steps. Its figures equal those a
:class:`~qpsteer.sim.trajectory.Trajectory` of the same run gives (``min_m`` and ``t_min_m`` at the
first minimum, ``max_rate``, :meth:`~qpsteer.sim.trajectory.Trajectory.time_above`,
:meth:`~qpsteer.sim.trajectory.Trajectory.integrated_torque_error`), plus the two reach fractions.

**Reach.** At sample k the request direction is :math:`u_k` and the envelope along it
:math:`E(u_k)` (:func:`qpsteer.model.atlas.envelope`, N m s); the sample's reach is
:math:`r_k = (h_k \cdot u_k) / E(u_k)`, the momentum :math:`h_k` (N m s) along the request as a
fraction of the largest the array has in that direction. For a constant request
:math:`u_k = \dot h / |\dot h|` at every sample. For a request that varies (a callable, a
maneuver) :math:`u_k` is the direction of the momentum requested so far,
:math:`D_k = \sum_{j<k} w_j \dot h_j` (:math:`w_j` the step lengths, s), and of :math:`\dot h_k`
while :math:`D_k = 0` (at the first sample): for a constant request this is the same direction.
A sample with no direction (a zero request) or a zero envelope has no reach.

- ``reach_singular`` is the largest :math:`r_k` over the samples before the first singular one:
  the first whose normalised measure :math:`m_n = m / h_{ref}^3` is below ``m_threshold``, or at
  which the run ends ``"singular"``. The first sample always counts.
- ``reach_rate`` is the largest :math:`r_k` over the samples up to and including the first whose
  commanded rates exceed ``rate_limit`` (:math:`\max_i |\dot\theta_i| >` ``rate_limit``, rad/s):
  its state was reached with rates inside the limit; the violation is the step it then takes.

Either is 0.0 when no sample had a reach.
"""

from __future__ import annotations

import numpy as np

from qpsteer._rows import row_abs_max, row_norm
from qpsteer._validate import FloatArray
from qpsteer.model.array import CMGArray
from qpsteer.model.atlas import envelope

__all__ = ["DEFAULT_M_THRESHOLD", "RunningMetrics", "unit_rows"]

#: The normalised measure ``m_n = m / h_ref^3`` below which ``reach_singular`` counts a state as
#: singular: about 5 % of the unit pyramid's largest m (1.089, at theta = 0).
DEFAULT_M_THRESHOLD = 0.05


def unit_rows(v: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """Rows of ``v`` (K, 3) scaled to unit length, and which rows are non-zero (K,) bool.

    Rows are divided by their largest component first, so no norm overflows; zero rows stay zero.
    """
    peak = row_abs_max(v)
    ok = peak > 0.0
    scaled = v / np.where(ok, peak, 1.0)[:, None]
    norm = np.sqrt(np.einsum("ij,ij->i", scaled, scaled))
    return scaled / np.where(ok, norm, 1.0)[:, None], ok


class RunningMetrics:
    """Running metrics of N runs, updated sample by sample (see the module for the definitions).

    Args:
        array: The CMG array.
        n_runs: N.
        rate_limit: The rate limit, rad/s.
        m_threshold: The normalised measure below which a state counts as singular.
        directions: The constant request of every run, N m, shape (N, 3); None when the request
            varies (the direction is then that of the momentum requested so far).
    """

    def __init__(
        self,
        array: CMGArray,
        n_runs: int,
        rate_limit: float,
        m_threshold: float,
        directions: FloatArray | None,
    ) -> None:
        self.array = array
        self.rate_limit = rate_limit
        self.m_cut = m_threshold * array.h_ref**3
        self.min_m = np.full(n_runs, np.inf)
        self.t_min_m = np.zeros(n_runs)
        self.max_rate = np.zeros(n_runs)
        self.time_over_limit = np.zeros(n_runs)
        self.torque_error_integral = np.zeros(n_runs)
        self.reach_singular = np.full(n_runs, -np.inf)
        self.reach_rate = np.full(n_runs, -np.inf)
        self._hit_singular = np.zeros(n_runs, dtype=bool)
        self._hit_rate = np.zeros(n_runs, dtype=bool)
        self._count = np.zeros(n_runs, dtype=np.int64)
        self._prev_t = np.zeros(n_runs)
        self._prev_err = np.zeros(n_runs)
        self._prev_rate = np.zeros(n_runs)
        self._requested: FloatArray | None = None
        self._env = self._amplitude = self._phase = self._offset = np.zeros(0)
        if directions is None:
            self._requested = np.zeros((n_runs, 3))
        else:
            # h . u = sum_i a_i cos(theta_i) + b_i sin(theta_i) + h_L . u per run, a = R^T u and
            # b = T^T u: written sum_i rho_i cos(theta_i - phi_i) (rho = |(a, b)|, phi its angle), one
            # cosine per gimbal instead of a cosine and a sine (the trigonometry was 40 % of a batch).
            u, self._env = self._frames(directions)
            a, b = u @ array.R, u @ array.T
            self._amplitude, self._phase = np.hypot(a, b), np.arctan2(b, a)
            self._offset = u @ np.asarray(array.locked_momentum)

    def _frames(self, vectors: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Unit directions (K, 3) and the envelope along them (K,), N m s; 0 where undefined."""
        u, ok = unit_rows(vectors)
        env = np.zeros(len(u))
        if ok.any():
            env[ok] = envelope(self.array, u[ok]).magnitudes
        return u, env

    def _reach(self, sel: np.ndarray | slice, theta: FloatArray, hdot: FloatArray) -> FloatArray:
        """The reach of runs ``sel`` at angles ``theta`` (K, n) under ``hdot`` (K, 3); -inf if undefined."""
        if self._requested is not None:
            req = self._requested[sel]
            u, env = self._frames(np.where((req == 0.0).all(axis=1)[:, None], hdot, req))
            along = np.einsum("ij,ij->i", self.array.momentum(theta), u)
        else:
            env = self._env[sel]
            wave = np.cos(np.subtract(theta, self._phase[sel]))
            wave *= self._amplitude[sel]
            along = self._offset[sel] + wave[:, 0]
            for i in range(1, wave.shape[1]):
                along += wave[:, i]
        good = env > 0.0
        return np.where(good, along / np.where(good, env, 1.0), -np.inf)

    def record(
        self,
        idx: np.ndarray,
        t: float,
        theta: FloatArray,
        hdot: FloatArray,
        peak: FloatArray,
        m: FloatArray,
        torque_error: FloatArray,
        ends_singular: np.ndarray,
    ) -> None:
        """Add one sample of the runs ``idx`` (K,), all at time ``t`` (s).

        Args:
            idx: The runs' indices, int (K,), increasing.
            t: The sample time, s.
            theta: Gimbal angles, rad, (K, n).
            hdot: The request, N m, (K, 3).
            peak: The largest rate ``max_i |theta_dot_i|``, rad/s, (K,).
            m: The measure m (physical), (K,).
            torque_error: ``hdot - J theta_dot``, N m, (K, 3).
            ends_singular: The run ends ``"singular"`` at this sample, bool (K,).
        """
        sel: np.ndarray | slice = slice(None) if len(idx) == len(self.min_m) else idx
        err = row_norm(torque_error)
        later = self._count[sel] > 0
        width = np.where(later, t - self._prev_t[sel], 0.0)
        self.torque_error_integral[sel] += 0.5 * (err + self._prev_err[sel]) * width
        self.time_over_limit[sel] += np.where(self._prev_rate[sel] > self.rate_limit, width, 0.0)
        lower = m < self.min_m[sel]
        self.min_m[sel] = np.where(lower, m, self.min_m[sel])
        self.t_min_m[sel] = np.where(lower, t, self.t_min_m[sel])
        self.max_rate[sel] = np.maximum(self.max_rate[sel], peak)
        reach = self._reach(sel, theta, hdot)
        singular = (m < self.m_cut) | ends_singular
        counts = ~self._hit_singular[sel] & (~singular | ~later)
        self.reach_singular[sel] = np.where(
            counts, np.maximum(self.reach_singular[sel], reach), self.reach_singular[sel]
        )
        self._hit_singular[sel] |= singular
        self.reach_rate[sel] = np.where(
            self._hit_rate[sel], self.reach_rate[sel], np.maximum(self.reach_rate[sel], reach)
        )
        self._hit_rate[sel] |= peak > self.rate_limit
        self._count[sel] += 1
        self._prev_t[sel] = t
        self._prev_err[sel] = err
        self._prev_rate[sel] = peak

    def advance(self, idx: np.ndarray, width: FloatArray, hdot: FloatArray) -> None:
        """Runs ``idx`` hold ``hdot`` (K, 3), N m, for ``width`` (K,) s: the momentum requested grows."""
        if self._requested is not None:
            self._requested[idx] += width[:, None] * hdot

    def finish(self) -> dict[str, FloatArray]:
        """The metrics, (N,) each; reach 0.0 where no sample had one."""
        return {
            "min_m": np.where(np.isfinite(self.min_m), self.min_m, 0.0),
            "t_min_m": self.t_min_m,
            "max_rate": self.max_rate,
            "reach_singular": np.where(np.isfinite(self.reach_singular), self.reach_singular, 0.0),
            "reach_rate": np.where(np.isfinite(self.reach_rate), self.reach_rate, 0.0),
            "time_over_limit": self.time_over_limit,
            "torque_error_integral": self.torque_error_integral,
        }
