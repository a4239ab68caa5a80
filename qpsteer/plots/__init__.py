r"""Paper-style figures of simulated runs (Bedrossian et al., Figs. 2-7).

:func:`plot_trajectory` draws one run; :func:`plot_comparison` overlays several laws on one
maneuver; :func:`plot_offline_comparison` overlays the offline IKP and the local laws
(``qpsteer optimize``). Each builds a :class:`matplotlib.figure.Figure` directly (no ``pyplot``
state), so they work headless and in notebooks alike (a Jupyter cell displays a returned Figure)::

    import qpsteer
    from qpsteer.plots import plot_trajectory

    man = qpsteer.load_maneuver("x_axis")
    traj = qpsteer.simulate(man.array, qpsteer.laws.get("null", **man.params_for("null")), man)
    fig = plot_trajectory(traj, rate_limit=man.rate_limit)
    fig.savefig("x_axis_null.png", dpi=100)

Units: time s, gimbal rates rad/s, momentum N m s, torque N m. The singularity measure
:math:`m = \sqrt{\det(J J^T)}` and its gradient are in the library's units (``J`` in N m s/rad, so m
is dimensionless for unit rotor momentum ``h0 = 1 N m s``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from qpsteer.plots._layout import save_figure
from qpsteer.plots.comparison import plot_comparison, plot_offline_comparison
from qpsteer.plots.runs import plot_trajectory, trajectory_title
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT
from qpsteer.sim.simulator import Trajectory

__all__ = [
    "plot_attitude",
    "plot_comparison",
    "plot_offline_comparison",
    "plot_trajectory",
    "trajectory_title",
    "write_figure",
]


def write_figure(
    trajs: Sequence[Trajectory],
    path: str | Path,
    title: str,
    rate_limit: float = DEFAULT_RATE_LIMIT,
    dpi: int = 110,
) -> Path:
    """Save :func:`plot_offline_comparison` of ``trajs`` to ``path`` (format from its suffix).

    Args:
        trajs: The runs, IKP first.
        path: The image file.
        title: The maneuver name.
        rate_limit: Gimbal rate limit, rad/s.
        dpi: Resolution of raster formats.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    return save_figure(plot_offline_comparison(trajs, title, rate_limit), path, dpi)


def plot_attitude(traj: Any, rate_limit: float = DEFAULT_RATE_LIMIT, **kwargs: Any) -> Figure:
    """The closed-loop attitude figure, :func:`qpsteer.attitude.plots.plot_attitude` (imported on use)."""
    from qpsteer.attitude.plots import plot_attitude as draw

    return draw(traj, rate_limit, **kwargs)
