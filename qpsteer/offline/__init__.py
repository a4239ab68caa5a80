"""Offline steering with CasADi: the global and pointwise IKP, and the extended-Jacobian law.

``import qpsteer.offline`` needs CasADi (``import qpsteer`` does not):

- :func:`solve_ikp`, :func:`ikp_for_maneuver`, :class:`OfflineResult`: the global inverse
  kinematic problem over a whole momentum path, with exact momentum and a rate limit (IPOPT);
- :func:`solve_pointwise_ikp`, :class:`PointwiseResult`: the paper's Lagrange-multiplier IKP
  (maximise m subject to ``f(theta) = h``) per sample, by continuation, with its branch jumps;
- :func:`project_to_constraint`: the nearest maximiser of m on a momentum level set (the
  extended-Jacobian law, :class:`qpsteer.laws.ExtendedJacobian`, starts there);
- :func:`optimize_maneuver`: the offline plan against the local laws (figures and tables);
- :func:`kinematics`: the array kinematics as CasADi functions, from a CMGArray's geometry.
"""

from __future__ import annotations

from qpsteer.model.symbolic import SymbolicKinematics, kinematics
from qpsteer.offline.compare import optimize_maneuver
from qpsteer.offline.ikp import OfflineResult, ikp_for_maneuver, momentum_path, solve_ikp
from qpsteer.offline.pointwise import PointwiseResult, project_to_constraint, solve_pointwise_ikp

__all__ = [
    "OfflineResult",
    "PointwiseResult",
    "SymbolicKinematics",
    "ikp_for_maneuver",
    "kinematics",
    "momentum_path",
    "optimize_maneuver",
    "project_to_constraint",
    "solve_ikp",
    "solve_pointwise_ikp",
]
