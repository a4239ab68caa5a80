"""The extended-Jacobian law, :mod:`qpsteer.laws.extended_jacobian`, under its offline name."""

from __future__ import annotations

from qpsteer.laws.extended_jacobian import ExtendedJacobian
from qpsteer.offline.pointwise import project_to_constraint

__all__ = ["ExtendedJacobian", "project_to_constraint"]
