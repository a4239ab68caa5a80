"""The CasADi kinematics, :mod:`qpsteer.symbolic`, under the name ``qpsteer.offline.symbolic``."""

from __future__ import annotations

from qpsteer.symbolic import SymbolicKinematics, geometry_key, kinematics, momentum_expr

__all__ = ["SymbolicKinematics", "geometry_key", "kinematics", "momentum_expr"]
