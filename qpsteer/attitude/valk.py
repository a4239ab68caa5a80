r"""Valk, Berry and Vallery's published closed-loop figures, feature by feature, against qpsteer's runs.

Valk, L., Berry, A., Vallery, H., "Directional Singularity Escape and Avoidance for Single-Gimbal
Control Moment Gyroscopes", J. Guid. Control Dyn. 41(5), 2018, Figs. 4 and 5. The problem files
``valk_fig4`` and ``valk_fig5`` fly their runs with their code's parameters
(:mod:`qpsteer.attitude.problem`); :data:`PUBLISHED` holds what their figures show, read off the
published panels by eye, each with the accuracy of that reading; :func:`measure` takes the same
feature from a run and :func:`feature_rows` puts the two side by side.

The manipulability they plot is :math:`\delta_{man} = (m/n)^{m/2}\sqrt{\det(A A^T)}` with the
unit-rotor Jacobian :math:`A = J/h_0` and the output dimension m = 3 (their
``get_singularity_measures.m``): :func:`manipulability`, from the run's recorded
:math:`\sqrt{\det(J J^T)}`.

Two things that move these runs by their last bits (so the tests check the features that do not
depend on them):

- at zero gimbal angles two singular values of the pyramid's Jacobian are equal, so DSEA's first
  command depends on which singular vector the SVD returns (about 1e-4 rad/s);
- the Fig. 5 DSEA run sits on a knife edge: a 1e-9 rad start of gimbal 1 takes the mirror escape
  (gimbal 2 turns to +pi instead of -pi, gimbals 1 and 3 swap their end angles) with the same
  manipulability, moments and times. The sign is therefore compared as ``|theta_2|``.

Their MATLAB differs from qpsteer's model in one place on purpose: their ``get_N_dot.m`` (the MRP
kinematics derivative) has a wrong term, so their inertial momentum drifts by about 1.5e-2 N m s
over Fig. 5; qpsteer integrates the attitude as a quaternion, and the total momentum stays within
1e-9 of its scale (``AttitudeTrajectory.momentum_residual``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.attitude.trajectory import AttitudeTrajectory
from qpsteer.errors import UnknownNameError, did_you_mean

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "PUBLISHED", "Feature", "escape_time", "feature_rows", "manipulability", "measure", "moment_along",
    "plot_published",
]  # fmt: skip

#: Half the reference moment, N m: the delivered moment falls through it when the array saturates.
_HALF = 5.0


def manipulability(traj: AttitudeTrajectory, h0: float) -> FloatArray:
    r"""Valk et al.'s :math:`\delta_{man}(t) = (3/n)^{3/2} m / h_0^3`, (N,), from the run's ``m``."""
    n = traj.theta.shape[1]
    return (3.0 / n) ** 1.5 * traj.m / h0**3


def moment_along(traj: AttitudeTrajectory) -> FloatArray:
    """The moment the array delivers along the reference's direction, N m, (N,) (their M, signed).

    The array's output is minus the internal moment on the body (``traj.torque``); the direction is
    that of the first request.
    """
    direction = traj.hdot[0] / np.linalg.norm(traj.hdot[0])
    return -traj.torque @ direction


def _drop(traj: AttitudeTrajectory, h0: float) -> float:
    """The saturation drop: the first time from which the moment along the reference stays below half."""
    m = moment_along(traj)
    above = np.nonzero(m >= _HALF)[0]
    return float(traj.t[min(above[-1] + 1, len(traj.t) - 1)])


def _dip(traj: AttitudeTrajectory, h0: float, start: float, end: float) -> tuple[float, float]:
    """``(time, value)`` of the smallest delta_man in ``[start, end]`` s."""
    d = manipulability(traj, h0)
    inside = np.nonzero((traj.t >= start) & (traj.t <= end))[0]
    i = inside[int(np.argmin(d[inside]))]
    return float(traj.t[i]), float(d[i])


def _peak(traj: AttitudeTrajectory, h0: float, start: float, end: float) -> float:
    d = manipulability(traj, h0)
    inside = (traj.t >= start) & (traj.t <= end)
    return float(np.max(d[inside]))


def _burst(traj: AttitudeTrajectory) -> tuple[float, float]:
    """``(time, value)`` of the largest actual gimbal rate in the first second."""
    rates = np.max(np.abs(traj.theta_dot), axis=1)
    inside = np.nonzero(traj.t <= 1.0)[0]
    i = inside[int(np.argmax(rates[inside]))]
    return float(traj.t[i]), float(rates[i])


def escape_time(traj: AttitudeTrajectory, h0: float, below: float = 9.0) -> float:
    """From losing the reference at the singular state to delivering it again, s.

    How long the moment along the reference stays below ``below`` N m (default 9 N m: 90 % of the
    figures' 10 N m) between the burst and saturation.
    """
    m = moment_along(traj)
    t = traj.t
    under = np.nonzero((m < below) & (t > 0.5) & (t < _drop(traj, h0) - 0.5))[0]
    return float(t[under[-1]] - t[under[0]]) if under.size else 0.0


def _escape(traj: AttitudeTrajectory, h0: float) -> float:
    """The published escape feature: :func:`escape_time` below 90 % of the reference."""
    return escape_time(traj, h0)


@dataclass(frozen=True)
class Feature:
    """One feature of a published panel.

    Attributes:
        name: What it is (a phrase for the table).
        paper: The value read off the published figure.
        reading: The accuracy of that reading (+/-, same unit): the panel's resolution by eye.
        unit: Its unit (``"s"``, ``"rad/s"``, ``"rad"`` or ``""``).
        measure: The same feature of a run: ``(traj, h0) -> value``.
    """

    name: str
    paper: float
    reading: float
    unit: str
    measure: Callable[[AttitudeTrajectory, float], float]


def _dip_time(tr: AttitudeTrajectory, h0: float) -> float:
    return _dip(tr, h0, 0.5, 3.0)[0]


def _dip_value(tr: AttitudeTrajectory, h0: float) -> float:
    return _dip(tr, h0, 0.5, 3.0)[1]


def _late_dip(tr: AttitudeTrajectory, h0: float) -> float:
    return _dip(tr, h0, 4.0, 6.0)[1]


def _gimbal_2(tr: AttitudeTrajectory, h0: float) -> float:
    return abs(float(tr.theta[-1, 1]))


#: What Valk et al.'s Figs. 4 and 5 show, per problem and law: values read off the published
#: panels (the accuracy of each reading is its ``reading``).
PUBLISHED: dict[str, dict[str, tuple[Feature, ...]]] = {
    "valk_fig4": {
        "dsea": (
            Feature("time of the delta_man minimum", 1.60, 0.05, "s", _dip_time),
            Feature("delta_man maximum after it", 0.75, 0.02, "", lambda tr, h0: _peak(tr, h0, 1.6, 3.3)),
            Feature("saturation drop of the moment", 3.35, 0.05, "s", _drop),
        ),
    },
    "valk_fig5": {
        "dsea": (
            Feature("delta_man minimum", 0.07, 0.02, "", _dip_value),
            Feature("time of that minimum", 1.60, 0.05, "s", _dip_time),
            Feature(
                "delta_man peak before saturation", 0.91, 0.02, "", lambda tr, h0: _peak(tr, h0, 1.6, 3.8)
            ),
            Feature("saturation drop of the moment", 3.82, 0.05, "s", _drop),
            Feature("abs(gimbal 2) at the end (it turns to -pi)", np.pi, 0.1, "rad", _gimbal_2),
        ),
        "o-dsr": (
            Feature("burst: peak gimbal rate", 4.0, 0.2, "rad/s", lambda tr, h0: _burst(tr)[1]),
            Feature("time of the burst", 0.35, 0.05, "s", lambda tr, h0: _burst(tr)[0]),
            Feature("delta_man minimum at the singular state", 0.22, 0.02, "", _dip_value),
            Feature("escape: time from losing the moment to delivering it", 1.0, 0.2, "s", _escape),
            Feature("saturation drop of the moment", 3.95, 0.05, "s", _drop),
            Feature("delta_man minimum after saturation", 0.17, 0.02, "", _late_dip),
        ),
    },
}


def _features(problem: str, law: str) -> tuple[Feature, ...]:
    if problem not in PUBLISHED:
        hint = did_you_mean(problem, PUBLISHED)
        raise UnknownNameError(
            f"no published features for problem {problem!r}{hint}; valid: {', '.join(PUBLISHED)}"
        )
    laws = PUBLISHED[problem]
    if law not in laws:
        raise UnknownNameError(
            f"no published features for law {law!r} on {problem}; valid: {', '.join(laws)}"
        )
    return laws[law]


def measure(problem: str, law: str, traj: AttitudeTrajectory, h0: float) -> list[tuple[Feature, float]]:
    """Each published feature of ``problem`` under ``law`` with its value on ``traj`` (rotor momentum h0).

    Raises:
        UnknownNameError: No published features for that problem or law (the message lists them).
    """
    return [(f, float(f.measure(traj, h0))) for f in _features(problem, law)]


def feature_rows(problem: str, law: str, traj: AttitudeTrajectory, h0: float) -> list[str]:
    """Markdown rows ``| problem | law | feature | paper | qpsteer | within the reading |``."""
    rows = []
    for f, value in measure(problem, law, traj, h0):
        unit = f" {f.unit}" if f.unit else ""
        ok = "yes" if abs(value - f.paper) <= f.reading else "no"
        paper = "pi" if f.paper == np.pi else f"{f.paper:g}"
        rows.append(
            f"| {problem} | {law} | {f.name} | {paper} ± {f.reading:g}{unit} | {value:.3g}{unit} | {ok} |"
        )
    return rows


def plot_published(
    problem: str, trajs: dict[str, AttitudeTrajectory], h0: float, rate_limit: float = 2.0
) -> Figure:
    """Valk et al.'s panels (their Figs. 4 and 5) of qpsteer's runs, the published features marked.

    One column per law, four rows as in the paper: the moment the array delivers per body axis
    (N m, the reference dotted), delta_man, the gimbal angles (rad) and the gimbal rates (rad/s,
    Bedrossian et al.'s limit dashed red: Valk et al.'s servo has none). Each published feature is
    drawn where the paper has it: a time as a grey band of its reading accuracy, a value as a
    horizontal band, both labelled "paper".

    Args:
        problem: ``"valk_fig4"`` or ``"valk_fig5"`` (a key of :data:`PUBLISHED`).
        trajs: The runs by law name (the laws of :data:`PUBLISHED` for that problem).
        h0: The rotor momentum, N m s.
        rate_limit: The limit drawn on the rate panel, rad/s.

    Raises:
        UnknownNameError: No published features for ``problem`` or a law of ``trajs``.
    """
    from matplotlib.figure import Figure  # matplotlib on first use

    from qpsteer.plots._layout import (
        Margins,
        grid_kw,
        lift_titles_over_offsets,
        no_label_search,
        panel_title,
        room_for_title,
        title_at_top,
    )

    names = list(trajs)
    for law in names:
        _features(problem, law)
    fig = Figure(figsize=(max(9.0, 5.2 * len(names) + 0.6), 10.0))
    heading = (
        f"{problem}: Valk, Berry and Vallery (JGCD 2018) as their code flies it, by qpsteer\n"
        "grey bands: the features of the published figure, with the accuracy of their reading"
    )
    # a fixed layout (qpsteer.plots._layout): the title's two lines above, the time axis below
    margins = room_for_title(Margins(bottom=0.6, hgap=0.45), heading)
    grid = grid_kw(fig, 4, len(names), margins)
    axes = fig.subplots(4, len(names), sharex=True, squeeze=False, gridspec_kw=grid)
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
    for col, law in enumerate(names):
        tr = trajs[law]
        t = tr.t
        ax_m, ax_d, ax_g, ax_r = axes[:, col]
        reference = tr.hdot[0] + np.cross(tr.omega[0], tr.h[0])  # the array's output asked at rest
        for j, axis in enumerate("XYZ"):
            style = ("-", "--", "-.")[j]
            ax_m.plot(t, -tr.torque[:, j], color=colors[j], lw=1.6, ls=style, label=f"M_{axis}")
            ax_m.axhline(reference[j], color=colors[j], lw=0.9, ls=":")
        ax_m.set_ylabel("array moment M (N m)")
        panel_title(ax_m, f"{law}: moment delivered (dotted: reference)", fontsize=10)
        ax_m.legend(loc="best", fontsize=8, ncol=3)
        ax_d.plot(t, manipulability(tr, h0), color="k", lw=1.4)
        ax_d.set_ylim(-0.02, 1.02)
        ax_d.set_ylabel("δ_man (-)")
        panel_title(ax_d, "manipulability δ_man = (3/4)^1.5 √det(A Aᵀ)", fontsize=10)
        for i in range(tr.theta.shape[1]):
            ax_g.plot(t, tr.theta[:, i], color=colors[i], lw=1.4, label=f"θ_{i + 1}")
            ax_r.plot(t, tr.theta_dot[:, i], color=colors[i], lw=1.4, label=f"θ̇_{i + 1}")
        ax_g.set_ylabel("gimbal angle θ (rad)")
        ax_g.legend(loc="best", fontsize=8, ncol=2)
        ax_r.axhline(
            rate_limit, color="tab:red", ls="--", lw=1.0, label=f"±{rate_limit:g} rad/s (not in their servo)"
        )
        ax_r.axhline(-rate_limit, color="tab:red", ls="--", lw=1.0)
        ax_r.set_ylabel("gimbal rate θ̇ (rad/s)")
        ax_r.set_xlabel("time (s)")
        labelled: list[Any] = []
        for feature in _features(problem, law):
            target = {"s": None, "": ax_d, "rad/s": ax_r, "rad": ax_g}[feature.unit]
            value = "-pi" if feature.unit == "rad" else f"{feature.paper:.3g}"
            label = f"paper {value}{' ' + feature.unit if feature.unit else ''}"
            if feature.unit == "s" and "escape" not in feature.name:
                for ax in (ax_m, ax_d):
                    ax.axvspan(
                        feature.paper - feature.reading,
                        feature.paper + feature.reading,
                        color="0.6",
                        alpha=0.35,
                    )
                ax_d.text(
                    feature.paper,
                    0.98,
                    f" paper {feature.paper:g} s",
                    fontsize=7,
                    va="top",
                    rotation=90,
                    color="0.25",
                )
            elif target is not None:
                lo, hi = feature.paper - feature.reading, feature.paper + feature.reading
                if feature.unit == "rad":
                    lo, hi = -hi, -lo  # gimbal 2 turns to -pi in the paper
                target.axhspan(lo, hi, color="0.6", alpha=0.35)
                # bands of one panel may be close (two manipulabilities): labels above and below in turn
                below = labelled.count(target) % 2 == 1
                labelled.append(target)
                target.text(
                    0.99 * float(t[-1]), lo if below else hi, label, fontsize=8, ha="right",
                    va="top" if below else "bottom", color="0.2",
                )  # fmt: skip
        # headroom over the rates, their published band and its label: the legend's place
        low, high = ax_r.get_ylim()
        ax_r.set_ylim(low, high + 0.35 * (high - low))
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
            ax.set_xlim(0.0, float(t[-1]))
        for ax in axes[:-1, col]:  # the time axis is labelled on the bottom row only
            no_label_search(ax.xaxis)
        ax_r.legend(loc="upper left", fontsize=7, ncol=3)
    title_at_top(fig, heading, fontsize=12)
    lift_titles_over_offsets(fig)
    return fig
