r"""The nondirectional null-motion term of eq. (5) of Bedrossian et al.

.. math::
    \dot\theta_N = \lambda(m)\, n, \qquad
    \lambda(m) = \begin{cases} m^{6} & m \ge 1 \\ m^{-6} & m < 1 \end{cases},
    \quad \lambda \le \lambda_{max}

with :math:`n` the cofactor null vector, :math:`|n| = m`, both normalised (the cofactor of
:math:`J_n = J / h_{ref}`, :math:`n_n = n / h_{ref}^3`, :math:`m_n = m / h_{ref}^3`, so that
:math:`\lambda_{max} = 3` means the same on any rotor momentum; the rates are rad/s): eq. (5) as
the paper prints it, so the null rate has magnitude :math:`\lambda m` (:math:`m^7` above m = 1,
:math:`m^{-5}` below, until the cap).
With ``normalize=True`` the term is :math:`\lambda(m)\, n / m` instead (a unit null direction). The
printed form is the default because it is the one that reproduces the paper's Figs. 2-7 (README,
"Reproducing the paper"): the text's "the null vector must thus be normalized before it is used" is
read as the role of :math:`\lambda = m^{-6}`, which more than undoes :math:`|n| = m` near a singular
state. The direction is the cofactor's own sign: nondirectional, it is not chosen to increase m.
"""

from __future__ import annotations

from typing import Any, NoReturn

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.errors import ParameterError
from qpsteer.laws.base import check_positive
from qpsteer.laws.protocol import BatchedNull, NullMotion
from qpsteer.laws.schedules import null_gain, null_gain_batch, null_m_low
from qpsteer.model.kinematics import ArrayState
from qpsteer.model.kinematics_batch import BatchState

__all__ = ["M_FLOOR", "NondirectionalNull"]

#: Relative measure (times h0^3) below which the null direction is taken from the SVD of J.
M_FLOOR = 1e-6


class NondirectionalNull(NullMotion, BatchedNull):
    """Nondirectional null motion, eq. (5): ``lambda(m) n`` (or ``lambda(m) n / m``, ``normalize=True``).

    Args:
        lam_max: Cap on the gain lambda (the paper uses 3).
        normalize: False (default): eq. (5) as printed, ``lambda(m) n`` with ``|n| = m``.
            True: ``lambda(m) n / m``, the gain along the unit null vector.

    Within ``M_FLOOR * h0^3`` of a singular state (m below it) the cofactor vector's direction is
    dominated by round-off (``J n / m`` would be of order ``1e-16 / m``), so the unit null vector is
    taken from the SVD of J there (the right singular vector of the zero singular value, signed like
    the cofactor vector): the same direction to round-off, so the law stays continuous in m.

    Only defined for arrays with one degree of redundancy (n = 4), where the cofactor null vector
    exists; other arrays raise :class:`~qpsteer.errors.ParameterError` at the first step.

    Batched (:meth:`compute_batch`): the same formulas over N states, the SVD only at the states
    below ``M_FLOOR``.
    """

    applies_to = "n = 4 free CMGs (one degree of redundancy)"

    def check_applies(self, n: int) -> None:
        """Raise the ParameterError of an array without a cofactor null vector (n != 4)."""
        if n != 4:
            self._need_cofactor(n)

    def __init__(self, lam_max: float = 3.0, normalize: bool = False) -> None:
        self.lam_max = check_positive(lam_max, "lam_max")
        if not isinstance(normalize, (bool, np.bool_)):
            raise ParameterError(f"normalize must be True or False, got {normalize!r}")
        self.normalize = bool(normalize)
        #: The measure below which m^-6 > lam_max (the cap holds; m^-6 is not formed there).
        self.m_low = null_m_low(self.lam_max)

    @staticmethod
    def _need_cofactor(n: int) -> NoReturn:
        """Raise the ParameterError of an array without a cofactor null vector (n != 4)."""
        raise ParameterError(
            f"NondirectionalNull needs an array of 4 CMGs (one degree of redundancy), "
            f"got n = {n}; for other arrays use the local-gradient null motion "
            f'"lg", "sr+lg" or "qp-sr+lg" (GradientNull)'
        )

    def gain(self, m: float) -> float:
        """lambda(m): m^6 for m >= 1, m^-6 below, at most ``lam_max`` (:func:`~.schedules.null_gain`)."""
        return null_gain(m, self.lam_max, self.m_low)

    def gain_batch(self, m: FloatArray) -> FloatArray:
        """:meth:`gain` for measures m of any shape (:func:`~qpsteer.laws.schedules.null_gain_batch`)."""
        return np.asarray(null_gain_batch(m, self.lam_max, self.m_low), dtype=float)

    def compute(self, geometry: ArrayState) -> tuple[list[float], float]:
        """Null rates ``lambda(m) n`` (``lambda(m) n / m`` when normalized), rad/s, and lambda."""
        cof = geometry.cofactor
        if cof is None:
            self._need_cofactor(geometry.n)
        scale3 = geometry.scale3
        m = geometry.m / scale3
        lam = self.gain(m)
        if m <= M_FLOOR:
            v = np.linalg.svd(geometry.jacobian())[2][-1]
            if float(v @ cof) < 0.0:
                v = -v
            # The unit null vector v; the printed form is lambda n = lambda m v.
            return ((lam if self.normalize else lam * m) * v).tolist(), lam
        scale = lam / geometry.m if self.normalize else lam / scale3
        return [scale * c for c in cof], lam

    def compute_batch(self, state: BatchState) -> tuple[FloatArray, FloatArray]:
        """:meth:`compute` for N states: null rates (n, N), rad/s, and lambda (N,)."""
        cof = state.cofactor
        if cof is None:
            self._need_cofactor(state.n)
        scale3 = state.scale3
        m = state.m / scale3
        lam = self.gain_batch(m)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = lam / state.m if self.normalize else lam / scale3
        out = scale * cof
        low = np.flatnonzero(m <= M_FLOOR)
        if low.size:
            v = np.linalg.svd(state.jacobian(low))[2][:, -1, :]  # (M, 4)
            v = np.where((np.einsum("mi,im->m", v, cof[:, low]) < 0.0)[:, None], -v, v)
            gain = lam[low] if self.normalize else lam[low] * m[low]
            out[:, low] = (gain[:, None] * v).T
        return out, lam

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {"lam_max": self.lam_max, "normalize": self.normalize}

    def __repr__(self) -> str:
        return f"NondirectionalNull(lam_max={self.lam_max!r}, normalize={self.normalize!r})"
