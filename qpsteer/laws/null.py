r"""The nondirectional null-motion term of eq. (5) of Bedrossian et al.

.. math::
    \dot\theta_N = \lambda(m)\, \frac{n}{m}, \qquad
    \lambda(m) = \begin{cases} m^{6} & m \ge 1 \\ m^{-6} & m < 1 \end{cases},
    \quad \lambda \le \lambda_{max}

with :math:`n` the cofactor null vector (:math:`|n| = m`, so :math:`n/m` is a unit vector). The
direction is the cofactor's own sign: nondirectional, it is not chosen to increase m.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpsteer.errors import ParameterError
from qpsteer.kinematics import ArrayState
from qpsteer.laws.base import NullMotion, check_positive

__all__ = ["M_FLOOR", "NondirectionalNull"]

#: Relative measure (times h0^3) below which the null direction is taken from the SVD of J.
M_FLOOR = 1e-6


class NondirectionalNull(NullMotion):
    """Nondirectional null motion, eq. (5): gain ``lambda(m)`` along the unit null vector ``n / m``.

    Args:
        lam_max: Cap on the gain lambda, rad/s (the paper uses 3).

    Within ``M_FLOOR * h0^3`` of a singular state (m below it) the cofactor vector's direction is
    dominated by round-off (``J n / m`` would be of order ``1e-16 / m``), so the unit null vector is
    taken from the SVD of J there (the right singular vector of the zero singular value, signed like
    the cofactor vector): the same direction to round-off, so the law stays continuous in m.

    Only defined for arrays with one degree of redundancy (n = 4), where the cofactor null vector
    exists; other arrays raise :class:`~qpsteer.errors.ParameterError` at the first step.
    """

    def __init__(self, lam_max: float = 3.0) -> None:
        self.lam_max = check_positive(lam_max, "lam_max")
        # m below this gives m^-6 > lam_max (and avoids overflow of m ** -6 near 0).
        self._m_low = self.lam_max ** (-1.0 / 6.0)

    def gain(self, m: float) -> float:
        """lambda(m): m^6 for m >= 1, m^-6 for m < 1, capped at ``lam_max``."""
        if m >= 1.0:
            lam = m**6
        elif m <= self._m_low:
            return self.lam_max
        else:
            lam = m**-6
        return min(lam, self.lam_max)

    def compute(self, geometry: ArrayState) -> tuple[list[float], float]:
        """Null rates ``lambda(m) n / m``, rad/s, and lambda."""
        cof = geometry.cofactor
        if cof is None:
            raise ParameterError(
                f"NondirectionalNull needs an array of 4 CMGs (one degree of redundancy), "
                f"got n = {geometry.n}"
            )
        lam = self.gain(geometry.m)
        m = geometry.m
        if m <= M_FLOOR * geometry.scale3:
            v = np.linalg.svd(geometry.jacobian())[2][-1]
            if float(v @ cof) < 0.0:
                v = -v
            return (lam * v).tolist(), lam
        scale = lam / m
        return [scale * c for c in cof], lam

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {"lam_max": self.lam_max}

    def __repr__(self) -> str:
        return f"NondirectionalNull(lam_max={self.lam_max!r})"
