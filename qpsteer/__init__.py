"""qpsteer: steering laws for redundant single-gimbal control moment gyroscope arrays.

The public API:

- :class:`CMGArray`, :func:`pyramid`: array geometry (``qpsteer.model.array``); ``array.state(theta)``
  is one state's kinematics, :class:`qpsteer.model.kinematics.ArrayState` (J, J J^T, m, null vector);
  ``array.with_locked(indices, angles)`` an array with failed gimbals; :func:`cone`, :func:`roof`,
  :func:`box`, :func:`custom`: the other arrays' builders (``qpsteer.model.builders``);
- ``qpsteer.model.singularity``: the measure m, null vector, gradient, singular direction (batched);
- ``qpsteer.laws``: the steering laws and their registry (``qpsteer.laws.get("sr+null")``), the
  rate-limited QP law among them;
- ``qpsteer.qp``: a generic box-QP toolkit (problem, limits, exact active set, solver backends);
- :func:`simulate`, :class:`Trajectory`: integrate a maneuver under a law (``qpsteer.simulate``);
- :class:`Maneuver`, :func:`load_maneuver`: the paper's maneuvers from ``problems/*.toml``;
- ``qpsteer.plots``: every figure; ``qpsteer.report``: the summary tables; ``qpsteer.campaign``:
  the runs behind ``qpsteer reproduce``; ``qpsteer.offline``: CasADi (imported only when used).
"""

from __future__ import annotations

from qpsteer import laws
from qpsteer.errors import QpsteerError
from qpsteer.maneuvers import Maneuver, builtin_maneuvers, load_maneuver
from qpsteer.model.array import CMGArray, pyramid
from qpsteer.model.builders import box, cone, custom, roof
from qpsteer.sim.batch import TrajectoryBatch, simulate_batch
from qpsteer.sim.simulator import Trajectory, simulate

__version__ = "0.1.0"

__all__ = [
    "CMGArray",
    "Maneuver",
    "QpsteerError",
    "Trajectory",
    "TrajectoryBatch",
    "__version__",
    "box",
    "builtin_maneuvers",
    "cone",
    "custom",
    "laws",
    "load_maneuver",
    "pyramid",
    "roof",
    "simulate",
    "simulate_batch",
]
