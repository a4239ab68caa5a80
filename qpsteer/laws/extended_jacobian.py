r"""The extended-Jacobian steering law of eqs. (3)-(4) of Bedrossian et al., with CasADi derivatives.

For four CMGs (one degree of redundancy) one constraint :math:`c(\theta) = 0` resolves the
redundancy; with the paper's choice, eq. (7), the gimbals stay where m is stationary along the
fibre :math:`f^{-1}(h)`. Differentiating gives the square system

.. math:: \begin{bmatrix} J \\ Dc \end{bmatrix} \dot\theta = \begin{bmatrix} \dot h \\ -\kappa c \end{bmatrix}

with :math:`\kappa = 0` in the paper (eq. (4)). Here :math:`c = \nabla(m^2) \cdot n`, n the cofactor
null vector: it equals :math:`2 m\,(\nabla m \cdot n)`, so it has the zero set of eq. (7) wherever
:math:`m > 0`, and is smooth everywhere. :math:`Dc` comes from CasADi's automatic differentiation
of that expression (the third derivatives of f), built once per array geometry.

The law is exact (``exact = True``): where the extended Jacobian :math:`E = [J; Dc]` is singular it
has no solution. It then returns the finite truncated-SVD least-squares rates with
``singular = True``, and :func:`qpsteer.simulate` ends the run with ``status = "singular"``; in
practice the rates grow like :math:`1/\sigma_{min}(E)` on the approach and the simulator's
``max_rate`` check stops the run first. Neither path ever produces NaN.

The start must lie on :math:`c = 0`. For the pyramid at zero gimbal angles the gradient of m
vanishes altogether (a symmetric stationary point), so :math:`c(0) = 0`. Elsewhere use
:func:`qpsteer.offline.project_to_constraint` (the pointwise IKP: the nearest maximiser of m on
the same fibre), or
``correction > 0`` to pull c back to zero at rate :math:`\kappa` (then it is no longer the paper's
eq. (4) until c has decayed).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from qpsteer._validate import GAIN_MAX, FloatArray, check_request
from qpsteer.errors import ParameterError
from qpsteer.laws.protocol import SteeringLaw, Step
from qpsteer.model.array import CMGArray

if TYPE_CHECKING:
    from qpsteer.model.symbolic import SymbolicKinematics

__all__ = ["ExtendedJacobian"]


class ExtendedJacobian(SteeringLaw):
    r"""Extended-Jacobian law: solve :math:`[J; Dc]\,\dot\theta = [\dot h; -\kappa c]` (eq. (4)).

    Args:
        rcond: The extended Jacobian counts as singular when its smallest singular value is below
            ``rcond`` times its largest; in [0, 1).
        correction: Constraint-stabilisation gain :math:`\kappa`, 1/s (0: the paper's eq. (4)), at
            most :data:`~qpsteer._validate.GAIN_MAX` (1e12; a ``ParameterError`` beyond).

    Each :class:`~qpsteer.laws.Step` has ``null`` = the solution's component along the null space
    of J (the part the constraint chose), ``particular`` = the rest (so
    ``theta_dot == particular + null``), ``k = 0`` and
    ``extras = {"c": c(theta), "det_extended": det E, "sigma_min": ...}``. Four CMGs only.

    ``rates_batch`` loops over the states (one CasADi evaluation each; the law keeps no state
    between steps).
    """

    exact = True

    def __init__(self, rcond: float = 1e-9, correction: float = 0.0) -> None:
        for name, value in (("rcond", rcond), ("correction", correction)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(f"{name} must be a finite number >= 0, got {value!r}")
        if rcond >= 1.0:  # every singular value is below rcond times the largest: zero rates always
            raise ParameterError(
                f"rcond must be < 1 (a fraction of the largest singular value), got {rcond!r}"
            )
        if correction > GAIN_MAX:
            raise ParameterError(
                f"correction must be <= {GAIN_MAX:g} 1/s (the constraint term overflows beyond), "
                f"got {correction!r}"
            )
        self.rcond = float(rcond)
        self.correction = float(correction)
        self.name = "extended-jacobian"
        self._kin: SymbolicKinematics | None = None
        self._kin_array: CMGArray | None = None

    def __getstate__(self) -> dict[str, Any]:
        """The parameters only: the CasADi functions are rebuilt (or taken from the cache) on first use."""
        return {**self.__dict__, "_kin": None, "_kin_array": None}

    base_applies_to = "n = 4 CMGs (one constraint for one degree of redundancy)"

    def check_applies(self, array: CMGArray) -> None:
        """Raise ParameterError on an array of other than 4 CMGs (see :meth:`_kinematics`)."""
        super().check_applies(array)
        if array.n != 4:
            raise ParameterError(
                f"the extended-Jacobian law needs 4 CMGs (one constraint for one degree of "
                f"redundancy), got n = {array.n}"
            )

    def _kinematics(self, array: CMGArray) -> SymbolicKinematics:
        if self._kin_array is not array:
            self.check_applies(array)
            from qpsteer.model.symbolic import kinematics  # CasADi, imported on first use

            self._kin = kinematics(array)
            self._kin_array = array
        assert self._kin is not None
        return self._kin

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        # the request bound of every closed-form law: beyond it the solve overflows to inf and NaN
        check_request(hdot.tolist(), array.h_ref)
        kin = self._kinematics(array)
        assert kin.extended is not None
        J_dm, Dc_dm, c_dm, m2_dm = kin.extended(theta)
        J = np.asarray(J_dm).reshape(3, 4)
        c = float(c_dm)
        m = math.sqrt(max(float(m2_dm), 0.0))
        # On the normalised quantities: J / h_ref, and the constraint c = grad(m^2) . n, which is of
        # degree 9 in the rotor momentum, divided by h_ref^9. The solution is the same (rows scaled),
        # and so is the singularity test (rcond) for any rotor momentum: h_ref = 1 changes nothing.
        h = array.h_ref
        s9 = h**9
        E = np.vstack([J / h, np.asarray(Dc_dm).reshape(1, 4) / s9])
        rhs = np.append(hdot / h, -self.correction * c / s9)
        u, sv, vt = np.linalg.svd(E)
        singular = not (sv[-1] > self.rcond * sv[0])
        if singular:
            keep = sv > self.rcond * sv[0]
            coeff = np.where(keep, (u.T @ rhs) / np.where(keep, sv, 1.0), 0.0)
            rates = vt.T @ coeff
        else:
            rates = vt.T @ ((u.T @ rhs) / sv)
        # The null part is the rates' projection onto the null space of J (the part the constraint
        # chose); the particular part is the rest, so theta_dot == particular + null.
        null = np.array(array.state(theta).null_part(rates.tolist()))
        return Step(
            theta_dot=rates,
            particular=rates - null,
            null=null,
            m=m,
            k=0.0,
            torque_error=hdot - J @ rates,
            singular=singular,
            status="singular-extended-jacobian" if singular else "solved",
            extras={"c": c, "det_extended": float(np.prod(sv)), "sigma_min": float(sv[-1])},  # normalised
        )

    def params(self) -> dict[str, Any]:
        """The law's parameters."""
        return {"rcond": self.rcond, "correction": self.correction}
