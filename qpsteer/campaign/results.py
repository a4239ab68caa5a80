"""What a campaign plans and what it returns, re-exported by :mod:`qpsteer.campaign`.

:class:`PlannedRun` and :class:`Plan` (from :func:`qpsteer.campaign.plan_runs`), :class:`RunResult`
(one run's outcome) and :class:`CampaignResult` (from :func:`qpsteer.campaign.run_campaign`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qpsteer import laws
from qpsteer._names import safe_name
from qpsteer.maneuvers import Maneuver
from qpsteer.report import summary_row
from qpsteer.sim.simulator import Trajectory

__all__ = ["CampaignResult", "Plan", "PlannedRun", "RunResult"]


@dataclass(frozen=True)
class PlannedRun:
    """One run to make: a maneuver under a constructed law, or the offline IKP (``law`` None)."""

    maneuver: Maneuver
    law_name: str
    law: laws.SteeringLaw | None


@dataclass
class Plan:
    """The runs of a campaign, in order, and the laws left out.

    Attributes:
        runs: The runs to make.
        skipped: Law name -> why it cannot be constructed (its solver is not installed).
        left_out: ``(maneuver, law, why)`` of the laws that do not apply to a maneuver's array (the
            nondirectional null motion on an array without four free CMGs):
            :func:`qpsteer.laws.applies`.
    """

    runs: list[PlannedRun]
    skipped: dict[str, str] = field(default_factory=dict)
    left_out: list[tuple[str, str, str]] = field(default_factory=list)


@dataclass
class RunResult:
    """How one run went: its trajectory, or the error that prevented one.

    Attributes:
        maneuver: The maneuver name.
        law: The law name (:data:`IKP` for the offline solution).
        method: The integration method asked for.
        rate_limit: The maneuver's gimbal rate limit, rad/s, the run is scored and drawn against.
        trajectory: The run, or None when it raised or timed out.
        error: What prevented a trajectory, or what failed after it (drawing the figure).
        figure: The figure's file name, relative to the output directory ("" if none).
        wall_time: Wall time of the run (simulation or IKP solve), s.
    """

    maneuver: str
    law: str
    method: str
    rate_limit: float
    trajectory: Trajectory | None = None
    error: str = ""
    figure: str = ""
    wall_time: float = 0.0

    @property
    def status(self) -> str:
        """The trajectory's status (``success``, ``singular``, ``failed``), or ``error``."""
        return self.trajectory.status if self.trajectory is not None else "error"

    @property
    def failed(self) -> bool:
        """It raised, failed or lost its figure (``singular`` is a result, as ``mp`` on x_axis)."""
        return bool(self.error) or self.status not in ("success", "singular")

    @property
    def outcome(self) -> str:
        """The run's progress-line ending: ``success``, ``singular at t = ... s``, ``error: ...``."""
        if self.trajectory is None:
            return f"error: {self.error}"
        if self.trajectory.status == "success":
            return "success"
        return f"{self.trajectory.status} at t = {self.trajectory.t[-1]:.4g} s"

    @property
    def stem(self) -> str:
        """The run's output file stem, ``<maneuver>_<law>`` through :func:`safe_name`."""
        return f"{safe_name(self.maneuver)}_{safe_name(self.law)}"

    def row(self) -> dict[str, Any]:
        """The run's ``summary.csv`` row (:func:`qpsteer.report.summary_row`)."""
        return summary_row(
            self.maneuver, self.law, self.method, self.trajectory, self.rate_limit,
            figure=self.figure, error=self.error,
        )  # fmt: skip


@dataclass
class CampaignResult:
    """The outcome of :func:`run_campaign`.

    Attributes:
        runs: One result per planned run, in order.
        notes: The notes written to ``summary.md`` (skipped laws).
        overviews: The overview figure file names, one per maneuver with a trajectory.
        elapsed: Wall time of the whole campaign, s.
        out: The output directory.
    """

    runs: list[RunResult]
    notes: list[str]
    overviews: list[str]
    elapsed: float
    out: Path

    @property
    def failed(self) -> list[RunResult]:
        """The runs that count as failed (:attr:`RunResult.failed`)."""
        return [r for r in self.runs if r.failed]
