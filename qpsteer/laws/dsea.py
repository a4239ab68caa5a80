r"""Directional singularity escape and avoidance (DSEA) of Valk, Berry and Vallery.

L. Valk, A. Berry and H. Vallery, "Directional Singularity Escape and Avoidance for Single-Gimbal
Control Moment Gyroscopes", J. Guid. Control Dyn. 41(5), 2018, Sec. V with Algorithms 1 and 2
(and the authors' public MATLAB, ``matlab/cmgsteering/get_gamma_dot_c_DSEA.m``).

**Their symbols in ours.** Valk's :math:`A` (3 x n) has the unit torque axes
:math:`a_i = g_i \times \hat h_i` as columns and :math:`\mu` (``Mu``) is the rotor momentum, so
their moment is :math:`\tau = \mu A \dot\gamma`. qpsteer's Jacobian has columns
:math:`J_i = h_{0,i}\, g_i \times \hat h_i` with
:math:`\hat h_i = \cos\theta_i\, r_i + \sin\theta_i\, t_i`, so

.. math:: A = J / h_{ref}, \quad \mu = h_{ref}, \quad \tau_r = \dot h, \quad \dot\gamma = \dot\theta,
    \quad G = [g_i], \quad H = [\hat h_i],

with :math:`h_{ref}` the largest rotor momentum (``array.h_ref``; for equal rotors, which Valk
assumes, :math:`A` is exactly theirs; for unequal ones column i has length :math:`h_{0,i}/h_{ref}`).
Every parameter refers to the normalised request :math:`\tau = \dot h / h_{ref}` (1/s) and the
singular values of :math:`A`, so the published values hold for any rotor momentum: their
:math:`\tau_{ref,max} = 10` N m and :math:`\tau_{ref,min} = 10^{-3}` N m with
:math:`\mu = 0.02 \cdot 500 = 10` N m s are ``tauref_max = 1.0`` and ``tauref_min = 1e-4`` 1/s.

**The law.** With the SVD :math:`A = U \Sigma V^T`, :math:`\sigma_1 \ge \sigma_2 \ge \sigma_3 =
\sigma_m` and :math:`u_m, v_m` the weakest directions, only :math:`\sigma_m` is damped:

.. math::
    \alpha = \sigma_{min}^2 \exp\big(\beta (\sigma_{min}^2 - \sigma_m^2)\big), \qquad
    A^\circ = A^T (A A^T + \alpha u_m u_m^T)^{-1}
            = \sum_{j < m} \frac{v_j u_j^T}{\sigma_j} + \frac{\sigma_m}{\sigma_m^2 + \alpha} v_m u_m^T,

.. math:: \dot\theta = A^\circ \tau + (I - A^\circ A)\, \dot\theta_d,

and the torque error lies along :math:`u_m` only:

.. math:: \dot h - J \dot\theta = h_{ref} \frac{\alpha}{\sigma_m^2 + \alpha}
    \big(u_m^T \tau - \sigma_m v_m^T \dot\theta_d\big)\, u_m .

**The perturbation** :math:`\dot\theta_d` acts on the unsaturated gimbals,
:math:`\hat h_i^T \tau < 0`, and is zero when there are none or :math:`|\tau| < \tau_{ref,min}`:
:math:`\dot\theta_{d,i} = s_i\, d_i` with

.. math::
    d_i = d_0 \Big(\frac{|\tau|}{\tau_{ref,max}}\Big)^{k_\tau} \frac{(\hat h_i^T \tau)^2}
          {|\tau|^3 + \tau_{ref,min}^3} \big|(I - Z) U^T \tau\big|, \quad
    Z = \mathrm{diag}\, \frac{\sigma_j^2}{\sigma_j^2 + \kappa_j}, \quad
    \kappa_j = \sigma_{acc}^2 \exp\big(\beta (\sigma_{acc}^2 - \sigma_j^2)\big).

*Algorithm 1* picks the signs :math:`s_i = \pm 1` as if the array were at the reference-aligned
singularity nearest the current state, where gimbal i would produce torque along
:math:`f_i = (\tau \times g_i) / |\tau \times g_i|` (scaled by :math:`h_{0,i}/h_{ref}`) at the rate
:math:`\delta_i = d_0 (|\tau|/\tau_{ref,max})^{k_\tau} |\tau| (|\tau|^2 - (g_i^T \tau)^2) /
(|\tau|^3 + \tau_{ref,min}^3)`: :math:`\tilde s` minimises the escape error
:math:`c(s) = |\sum_i s_i \delta_i f_i|` over every sign combination (:math:`s` and :math:`-s` cost
the same, so the first unsaturated gimbal is held at +1; the first minimum in binary order wins, as
in their code). *Algorithm 2* (anti-chattering) keeps the previous signs when the set of unsaturated
gimbals is unchanged and :math:`|c(\tilde s) - c(s_{prev})| < \tau_{ref,min}`; otherwise it takes
:math:`\pm\tilde s`, whichever rate vector :math:`\pm \tilde s_i d_i` is closer to the previous
perturbation. The law is therefore stateful (``reset()`` forgets the previous signs).

**What the Step reports.** ``particular`` is :math:`A^\circ \tau` plus the part of the escape term
along :math:`v_m`, :math:`\tfrac{\alpha}{\sigma_m^2 + \alpha} v_m v_m^T \dot\theta_d` (it produces
torque); ``null`` is the projection of :math:`\dot\theta_d` on the null space of J
(:math:`J\, null = 0`); ``k`` is :math:`\alpha` (dimensionless, on :math:`A A^T`);
``extras = {"perturbation": theta_dot_d, "alpha": alpha, "sigma_m": sigma_m}``. ``singular`` says
that J is singular to working precision (:math:`\sigma_m < 10^{-12} \sigma_1`): DSEA still has
finite rates there (:math:`\alpha \ge \sigma_{min}^2 > 0`). Where even :math:`\sigma_2` vanishes
(rank 1, not reachable on a pyramid) the directions of zero :math:`\sigma_j` are dropped from
:math:`A^\circ` and ``fallback`` is True. With more than :data:`MAX_SEARCH_GIMBALS` unsaturated
gimbals the exhaustive search of Algorithm 1 is replaced by a greedy one (each sign in turn
minimising the partial sum), ``status = "greedy-directions"`` and ``fallback`` is True.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np

from qpsteer._validate import HDOT_MAX_RATIO, FloatArray, check_request
from qpsteer.errors import ParameterError
from qpsteer.laws.base import check_positive, finish_step
from qpsteer.laws.protocol import SteeringLaw, Step, StepBatch
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import SINGULAR_RCOND, ArrayState

__all__ = ["DSEA", "MAX_SEARCH_GIMBALS", "PERTURBATION_LOG10_MAX", "TAUREF_MIN_FLOOR"]

#: Algorithm 1 searches all 2^(k-1) sign combinations of up to this many unsaturated gimbals.
MAX_SEARCH_GIMBALS = 12
#: Largest accepted exponent ``beta * sigma**2`` of the schedules (exp(700) ~ 1e304 is finite).
_EXP_MAX = 700.0
#: Largest accepted ``sigma_min``, ``sigma_acc``: their squares stay finite.
_SIGMA_MAX = 1e150
#: Smallest accepted ``tauref_min``, 1/s: the cube of a request at it stays a normal number.
TAUREF_MIN_FLOOR = 1e-12
#: The perturbation's gain at the largest accepted request, ``d0 (HDOT_MAX_RATIO / tauref_max)^ktau``,
#: may reach ``10**PERTURBATION_LOG10_MAX`` rad/s (its squares in Algorithm 2's cost stay finite).
PERTURBATION_LOG10_MAX = 150.0


@lru_cache(maxsize=MAX_SEARCH_GIMBALS)
def _sign_table(k: int) -> FloatArray:
    """The 2^(k-1) sign combinations of k gimbals with the first at +1, in binary order (last = LSB)."""
    codes = np.arange(2 ** (k - 1))[:, None]
    shifts = np.arange(k - 2, -1, -1)[None, :]
    rest = 1.0 - 2.0 * ((codes >> shifts) & 1)
    table = np.hstack([np.ones((codes.shape[0], 1)), rest])
    table.setflags(write=False)
    return table


def _norm_of_sum(signs: list[float], torques: list[tuple[float, float, float]]) -> float:
    """``|sum_i signs_i torques_i|``."""
    x = sum([s * f[0] for s, f in zip(signs, torques)])
    y = sum([s * f[1] for s, f in zip(signs, torques)])
    z = sum([s * f[2] for s, f in zip(signs, torques)])
    return math.sqrt(x * x + y * y + z * z)


def _best_signs(torques: list[tuple[float, float, float]]) -> list[float]:
    """The signs (+-1 per unsaturated gimbal) whose signed torques sum to the smallest norm.

    Every sign pattern up to :data:`MAX_SEARCH_GIMBALS` gimbals (the first sign fixed: the sum and
    its negative have one norm); beyond that the greedy search of :func:`_greedy_signs`.
    """
    k = len(torques)
    if k > MAX_SEARCH_GIMBALS:
        return _greedy_signs(torques)
    if k == 1:
        return [1.0]
    table = _sign_table(k)
    sums = table @ np.array(torques)
    return table[int(np.argmin(np.einsum("ij,ij->i", sums, sums)))].tolist()


def _nearer_sign(tilde: list[float], magnitude: list[float], previous: tuple[float, ...]) -> list[float]:
    """``tilde`` or ``-tilde``: the signs whose rates ``s_i m_i`` are nearer the previous rates."""
    minus = sum([(s_i * m - p) ** 2 for s_i, m, p in zip(tilde, magnitude, previous)])
    plus = sum([(s_i * m + p) ** 2 for s_i, m, p in zip(tilde, magnitude, previous)])
    return tilde if minus < plus else [-s_i for s_i in tilde]


def _greedy_signs(torques: list[tuple[float, float, float]]) -> list[float]:
    """Signs chosen one gimbal at a time, each minimising the norm of the partial sum of ``torques``."""
    total = np.zeros(3)
    signs = []
    for f in torques:
        fa = np.array(f)
        signs.append(-1.0 if np.linalg.norm(total - fa) < np.linalg.norm(total + fa) else 1.0)
        total += signs[-1] * fa
    return signs


class DSEA(SteeringLaw):
    r"""Valk et al.'s directional singularity escape and avoidance (Sec. V, Algorithms 1 and 2).

    Args:
        d0: Perturbation gain :math:`d_0`, rad/s (Valk: 3).
        ktau: Exponent :math:`k_\tau` of the request-size factor (Valk: 0.5).
        tauref_max: Largest request :math:`\tau_{ref,max} / h_{ref}`, 1/s (Valk: 10 N m on
            10 N m s, 1.0).
        tauref_min: Request treated as zero, and the cost change Algorithm 2 ignores,
            :math:`\tau_{ref,min} / h_{ref}`, 1/s (Valk: 0.001 N m on 10 N m s, 1e-4).
        sigma_min: Singular value of :math:`A = J / h_{ref}` where the damping :math:`\alpha` equals
            :math:`\sigma_{min}^2` (Valk: 0.25).
        sigma_acc: Singular value of the perturbation's tracking filter :math:`Z` (Valk: 0.75).
        beta: Sharpness :math:`\beta` of both schedules (Valk: 10).

    Raises:
        ParameterError: A parameter that is not a finite number, ``d0`` or ``ktau`` or ``beta``
            below 0, another one not > 0, ``beta * max(sigma_min, sigma_acc)**2 > 700`` (the
            schedules would overflow), ``tauref_min`` below :data:`TAUREF_MIN_FLOOR` or above
            ``tauref_max``, or ``d0 (1e12 / tauref_max)**ktau`` above
            ``10**PERTURBATION_LOG10_MAX`` rad/s (the perturbation at the largest accepted request),
            or the factor ``(1e12 / tauref_max)**ktau`` alone above ``1e300`` (even with ``d0 = 0``).

    A request beyond ``max_i |hdot_i| <= 1e12 * max(h0)`` N m raises
    :class:`~qpsteer.errors.MagnitudeError`, as for the other closed-form laws.

    ``rates_batch`` loops over the states (Algorithm 1's sign search has no vectorised form here).
    The law being stateful, every row is evaluated from the same prior state (the signs and rates
    of the last :meth:`rates` call, or none after :meth:`reset`), so row i never changes row j,
    and the state is left as it was: row i equals ``rates`` called right after that prior state.
    """

    stateful = True

    def __init__(
        self,
        d0: float = 3.0,
        ktau: float = 0.5,
        tauref_max: float = 1.0,
        tauref_min: float = 1e-4,
        sigma_min: float = 0.25,
        sigma_acc: float = 0.75,
        beta: float = 10.0,
    ) -> None:
        self.d0 = check_positive(d0, "d0", allow_zero=True)
        self.ktau = check_positive(ktau, "ktau", allow_zero=True)
        self.tauref_max = check_positive(tauref_max, "tauref_max")
        self.tauref_min = check_positive(tauref_min, "tauref_min")
        self.sigma_min = check_positive(sigma_min, "sigma_min")
        self.sigma_acc = check_positive(sigma_acc, "sigma_acc")
        self.beta = check_positive(beta, "beta", allow_zero=True)
        sigma = max(self.sigma_min, self.sigma_acc)
        # alpha and kappa are sigma**2 exp(beta (sigma**2 - s**2)): finite while their logarithm is
        if sigma > _SIGMA_MAX or self.beta * sigma * sigma + max(0.0, 2.0 * math.log(sigma)) > _EXP_MAX:
            raise ParameterError(
                f"beta * max(sigma_min, sigma_acc)**2 (plus 2 ln of the larger one, if above 1) must be "
                f"<= {_EXP_MAX:g} (the schedules overflow), got beta={beta!r}, sigma_min={sigma_min!r}, "
                f"sigma_acc={sigma_acc!r}"
            )
        if self.tauref_min < TAUREF_MIN_FLOOR:
            raise ParameterError(
                f"tauref_min must be >= {TAUREF_MIN_FLOOR:g} 1/s (a request below it counts as zero; the "
                f"cube of a smaller one underflows), got {tauref_min!r}"
            )
        if self.tauref_min > self.tauref_max:
            raise ParameterError(
                "tauref_min (the request counted as zero) must be <= tauref_max (the largest reference "
                f"request), got tauref_min={tauref_min!r}, tauref_max={tauref_max!r}"
            )
        power = self.ktau * max(0.0, math.log10(HDOT_MAX_RATIO / self.tauref_max))
        if power > 2.0 * PERTURBATION_LOG10_MAX:  # the power itself, even with d0 = 0
            raise ParameterError(
                f"({HDOT_MAX_RATIO:g} / tauref_max)**ktau must be <= 1e{2 * PERTURBATION_LOG10_MAX:g} (the "
                "request-size factor at the largest request a law accepts would overflow), got "
                f"tauref_max={tauref_max!r}, ktau={ktau!r}"
            )
        if self.d0 > 0.0:
            if math.log10(self.d0) + power > PERTURBATION_LOG10_MAX:
                raise ParameterError(
                    f"d0 * ({HDOT_MAX_RATIO:g} / tauref_max)**ktau must be <= 1e{PERTURBATION_LOG10_MAX:g} "
                    "rad/s (the perturbation at the largest request a law accepts would overflow), got "
                    f"d0={d0!r}, tauref_max={tauref_max!r}, ktau={ktau!r}"
                )
        self.name = "dsea"
        self._signs: tuple[float, ...] | None = None
        self._previous: tuple[float, ...] | None = None

    def reset(self) -> None:
        """Forget the previous perturbation signs and rates (Algorithm 2's memory)."""
        self._signs = None
        self._previous = None

    def _step_batch(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        """Each row from the same prior state (Algorithm 2's memory), which is then restored."""
        prior = (self._signs, self._previous)
        steps = []
        try:
            for i in range(theta.shape[0]):
                self._signs, self._previous = prior
                steps.append(self._step(array, theta[i], np.ascontiguousarray(hdot[i]), t))
        finally:
            self._signs, self._previous = prior
        return StepBatch.from_steps(steps, array.n, vectorized=False)

    def alpha(self, sigma_m: float) -> float:
        r"""The damping :math:`\alpha = \sigma_{min}^2 \exp(\beta(\sigma_{min}^2 - \sigma_m^2))`."""
        s2 = self.sigma_min**2
        return s2 * math.exp(self.beta * (s2 - sigma_m * sigma_m))

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float = 0.0) -> Step:
        b = hdot.tolist()
        check_request(b, array.h_ref)
        state = ArrayState(array, theta)
        h_ref = array.h_ref
        tau = [x / h_ref for x in b]
        u_arr, sv_arr, vt_arr = np.linalg.svd(np.array(state.rows) / h_ref, full_matrices=False)
        u, sv, vt = u_arr.tolist(), sv_arr.tolist(), vt_arr.tolist()
        ut_tau = [u[0][j] * tau[0] + u[1][j] * tau[1] + u[2][j] * tau[2] for j in range(3)]
        if ut_tau[2] < 0.0:
            # The sign of (u_m, v_m) is free; Valk takes u_m . tau >= 0.
            ut_tau[2] = -ut_tau[2]
            vt[2] = [-x for x in vt[2]]
        sigma_m = sv[2]
        alpha = self.alpha(sigma_m)
        cutoff = SINGULAR_RCOND * sv[0]
        strong = [sv[0] > cutoff, sv[1] > cutoff]
        # A° tau = sum_j gain_j (u_j . tau) v_j; A° A = sum_j keep_j v_j v_j^T.
        gain = [1.0 / sv[j] if strong[j] else 0.0 for j in range(2)]
        gain.append(sigma_m / (sigma_m * sigma_m + alpha))
        keep_m = sigma_m * sigma_m / (sigma_m * sigma_m + alpha)
        d, greedy = self._perturbation(array, theta, tau, sv, ut_tau)
        # The escape term (I - A° A) d = P_N d + (1[sigma_m > cutoff] - keep_m) (v_m . d) v_m: the
        # projection P_N of d on the null space of J, and a part along v_m that produces torque.
        in_range = [1.0 if strong[0] else 0.0, 1.0 if strong[1] else 0.0, 1.0 if sigma_m > cutoff else 0.0]
        vt_d = [sum([a * x for a, x in zip(row, d)]) for row in vt]
        c_range = [in_range[j] * vt_d[j] for j in range(3)]
        c_part = [gain[j] * ut_tau[j] for j in range(3)]
        c_part[2] += (in_range[2] - keep_m) * vt_d[2]
        v0, v1, v2 = vt
        particular = [c_part[0] * a + c_part[1] * b_ + c_part[2] * c for a, b_, c in zip(v0, v1, v2)]
        null = [x - c_range[0] * a - c_range[1] * b_ - c_range[2] * c for x, a, b_, c in zip(d, v0, v1, v2)]
        return finish_step(
            state,
            hdot,
            particular,
            null,
            alpha,
            0.0,
            sigma_m <= cutoff,
            fallback=not (strong[0] and strong[1]) or greedy,
            status="greedy-directions" if greedy else "closed-form",
            extras={"perturbation": np.array(d), "alpha": alpha, "sigma_m": sigma_m},
        )

    def _perturbation(
        self, array: CMGArray, theta: FloatArray, tau: list[float], sv: list[float], ut_tau: list[float]
    ) -> tuple[list[float], bool]:
        """The perturbation rates of Algorithms 1 and 2 (rad/s, n floats) and whether the search was greedy.

        ``tau`` is the normalised request (1/s), ``sv`` the singular values of ``A = J / h_ref`` and
        ``ut_tau`` the components ``U^T tau``.
        """
        n = array.n
        zeros = [0.0] * n
        t0, t1, t2 = tau
        size = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        (R0, R1, R2), (T0, T1, T2) = array.float_rows
        h0 = array.h0.tolist()
        along = []
        for i, th in enumerate(theta.tolist()):
            c, s = math.cos(th), math.sin(th)
            along.append(
                ((R0[i] * c + T0[i] * s) * t0 + (R1[i] * c + T1[i] * s) * t1 + (R2[i] * c + T2[i] * s) * t2)
                / h0[i]
            )
        unsaturated = [i for i in range(n) if along[i] < 0.0]
        previous_signs = self._signs if self._signs is not None and len(self._signs) == n else tuple(zeros)
        previous = self._previous if self._previous is not None and len(self._previous) == n else tuple(zeros)
        if size < self.tauref_min or not unsaturated:
            self._signs, self._previous = tuple(zeros), tuple(zeros)
            return zeros, False
        common = self.d0 * (size / self.tauref_max) ** self.ktau / (size**3 + self.tauref_min**3)
        acc2 = self.sigma_acc**2
        tracking2 = 0.0
        for sj, cj in zip(sv, ut_tau):
            kappa = acc2 * math.exp(self.beta * (acc2 - sj * sj))
            tracking2 += (kappa / (sj * sj + kappa) * cj) ** 2  # (1 - z_j) (u_j . tau)
        scale = common * math.sqrt(tracking2)
        magnitude = zeros.copy()
        # At the nearest reference-aligned singularity gimbal i would give the torque delta_i f_i.
        gimbals = array.gimbal_axes.tolist()
        torques = []
        for i in unsaturated:
            magnitude[i] = scale * along[i] * along[i]
            g0, g1, g2 = gimbals[i]
            f = (t1 * g2 - t2 * g1, t2 * g0 - t0 * g2, t0 * g1 - t1 * g0)  # tau x g_i
            length = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
            gt = g0 * t0 + g1 * t1 + g2 * t2
            delta = common * size * (size * size - gt * gt)
            w = delta * h0[i] / array.h_ref / length if length > 0.0 else 0.0
            torques.append((w * f[0], w * f[1], w * f[2]))
        greedy = len(unsaturated) > MAX_SEARCH_GIMBALS
        best = _best_signs(torques)
        cost_new = _norm_of_sum(best, torques)
        cost_prev = _norm_of_sum([previous_signs[i] for i in unsaturated], torques)
        same_set = [i for i in range(n) if previous_signs[i] != 0.0] == unsaturated
        tilde = zeros.copy()
        for i, s_i in zip(unsaturated, best):
            tilde[i] = s_i
        if same_set and abs(cost_new - cost_prev) < self.tauref_min:
            signs = list(previous_signs)
        else:
            signs = _nearer_sign(tilde, magnitude, previous)
        rates = [s_i * m for s_i, m in zip(signs, magnitude)]
        self._signs, self._previous = tuple(signs), tuple(rates)
        return rates, greedy

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {
            "d0": self.d0,
            "ktau": self.ktau,
            "tauref_max": self.tauref_max,
            "tauref_min": self.tauref_min,
            "sigma_min": self.sigma_min,
            "sigma_acc": self.sigma_acc,
            "beta": self.beta,
        }
