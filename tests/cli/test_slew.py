"""The rest-to-rest slew, the attitude summary, the figures and ``qpsteer slew``.

The slew runs at a coarser plant step than its file (RK4 at dt = 10 ms = control_dt instead of
1 ms: the servo's 40 1/s pole gives bandwidth x dt = 0.4, well inside RK4's stability region);
measured on the full file, settling time, peak error and peak rates agree to the digits the README
quotes. The CLI tests use copies of the problem files cut to a fraction of a second.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from qpsteer import cli, laws
from qpsteer.attitude import plots as attitude_plots
from qpsteer.attitude.plots import plot_attitude, plot_attitude_comparison
from qpsteer.attitude.problem import attitude_problem_path, load_attitude_problem, run_problem
from qpsteer.attitude.summary import (
    ATTITUDE_FIELDS,
    attitude_summary,
    settling_time,
    target_error_deg,
    write_attitude_summary,
)
from qpsteer.attitude.trajectory import AttitudeTrajectory
from qpsteer.cli import slew as slew_module
from qpsteer.cli.slew import plan_slew, register
from qpsteer.errors import InputTypeError, ParameterError
from qpsteer.laws.pseudoinverse import PseudoInverse


@pytest.fixture(scope="module")
def slew():
    return dataclasses.replace(load_attitude_problem("slew_60deg"), dt=0.01)


@pytest.fixture(scope="module")
def slew_runs(slew):
    return {law: run_problem(slew, law) for law in ("sr+null", "qp-sr")}


def _angle_deg(q: np.ndarray, p: np.ndarray) -> float:
    """The rotation angle between unit quaternions p and q (scalar first), deg.

    2 atan2(|vec(p* q)|, |p . q|), written out (well conditioned near zero, unlike acos).
    """
    vec = p[0] * q[1:] - q[0] * p[1:] - np.cross(p[1:], q[1:])
    return math.degrees(2.0 * math.atan2(float(np.linalg.norm(vec)), abs(float(p @ q))))


@pytest.mark.parametrize("law", ["sr+null", "qp-sr"])
def test_slew_completes_within_the_gimbal_rate_limit(slew, slew_runs, law):
    traj = slew_runs[law]
    row = attitude_summary(traj, slew.rate_limit, h_ref=slew.array.h_ref)
    assert traj.status == "success"
    # the final attitude is the 60 deg rotation about the diagonal, to 0.1 deg (independent quaternion)
    e = np.ones(3) / math.sqrt(3.0)
    target = np.concatenate([[math.cos(math.pi / 6)], math.sin(math.pi / 6) * e])
    final_deg = _angle_deg(traj.q[-1], target)
    assert final_deg < 0.1
    assert row["final_error_deg"] == pytest.approx(final_deg, abs=1e-9)
    assert row["settling_time"] is not None and row["settling_time"] < slew.t_end - 1.0
    # from the settling time on every sample is within 0.1 deg of the target
    after = traj.t >= row["settling_time"]
    angles = [_angle_deg(q, target) for q in traj.q[after]]
    assert max(angles) <= 0.1
    # commanded rates never exceed the 2 rad/s limit, so the servo never clips
    assert np.max(np.abs(traj.theta_dot_cmd)) <= slew.rate_limit
    assert row["time_above_limit"] == 0.0
    # the array stays inside its envelope with margin; momentum exchange only (no external moment)
    peak = traj.h[np.argmax(np.linalg.norm(traj.h, axis=1))]
    assert np.linalg.norm(peak) < 0.6 * slew.array.envelope_radius(peak)
    # RK4 at 10 ms conserves the inertial momentum to its truncation error, about 1e-7 relative
    # (at the file's 1 ms, 1e-11: README); the law and servo only exchange momentum internally.
    assert traj.momentum_residual() < 1e-6
    np.testing.assert_allclose(traj.omega[-1], 0.0, atol=1e-3)


def _synthetic(t: np.ndarray, angle: np.ndarray, has_reference: bool = True) -> AttitudeTrajectory:
    """A run rotating about z by ``angle`` (rad) against the identity reference; 1 N m of moment error."""
    n = len(t)
    q = np.stack([np.cos(angle / 2), 0 * t, 0 * t, np.sin(angle / 2)], axis=1)
    zeros3, zeros4 = np.zeros((n, 3)), np.zeros((n, 4))
    ref = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    cmd = np.tile([1.0, 0.0, 0.0], (n, 1))
    rates = np.zeros((n, 4))
    rates[: n // 2, 0] = 3.0  # above a 2 rad/s limit for the first half of the samples
    return AttitudeTrajectory(
        t=t, q=q, q_ref=ref, error_angle=np.abs(angle), omega=zeros3, torque_cmd=cmd, torque=zeros3,
        theta=zeros4, theta_dot_cmd=rates, theta_dot=np.clip(rates, -2, 2), theta_dot_null=0 * rates,
        h=zeros3, hdot=zeros3, bound_active=np.zeros(n, bool), iterations=np.zeros(n, np.int64),
        m=1.0 + t, k=0 * t, lam=0 * t, torque_error=zeros3, singular=np.zeros(n, bool),
        fallback=np.zeros(n, bool), step_status=np.array(["ok"] * n), inertia=np.eye(3),
        law="test", meta={"has_reference": has_reference, "problem": "synthetic"},
    )  # fmt: skip


def test_summary_against_closed_forms(tmp_path: Path):
    t = np.linspace(0.0, 10.0, 1001)
    angle = np.radians(5.0) * np.exp(-t)  # 5 deg decaying at 1/s: within 0.1 deg from ln(50) s
    traj = _synthetic(t, angle)
    row = attitude_summary(traj, 2.0, h_ref=2.0)
    assert row["settling_time"] == pytest.approx(math.log(50.0), abs=0.011)
    assert row["peak_error_deg"] == pytest.approx(5.0)
    assert row["final_error_deg"] == pytest.approx(5.0 * math.exp(-10.0), rel=1e-6)
    assert row["torque_error_integral"] == pytest.approx(10.0)  # 1 N m for 10 s
    assert row["time_above_limit"] == pytest.approx(5.0)  # the first 500 held intervals of 10 ms
    assert (row["peak_rate_cmd"], row["peak_rate"]) == (3.0, 2.0)
    assert row["min_m_normalized"] == pytest.approx(1.0 / 8.0)
    np.testing.assert_allclose(target_error_deg(traj), np.degrees(angle), atol=1e-9)
    never = _synthetic(t, np.radians(5.0) + 0 * t)
    assert settling_time(never) is None
    assert settling_time(_synthetic(t, angle, has_reference=False)) is None
    stopped = _synthetic(t, angle)
    stopped.status = "singular"  # an early end: its last reference is not the target
    assert settling_time(stopped) is None and attitude_summary(stopped, 2.0)["settling_time"] is None
    csv_path, md_path = write_attitude_summary(tmp_path, [row, attitude_summary(never, 2.0)])
    header, _, second = csv_path.read_text().splitlines()[:3]
    assert header.split(",") == list(ATTITUDE_FIELDS)
    assert ",," in second  # the unsettled run's settling time is an empty cell, not NaN
    assert "nan" not in csv_path.read_text().lower() and "| - |" in md_path.read_text()
    with pytest.raises(InputTypeError):
        attitude_summary("run", 2.0)  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        attitude_summary(traj, float("nan"))


def test_figures(slew, slew_runs, tmp_path: Path):
    import qpsteer.plots

    traj = slew_runs["sr+null"]
    fig = qpsteer.plots.plot_attitude(traj, slew.rate_limit, h_ref=slew.array.h_ref, t_end=slew.t_end)
    texts = " ".join(t.get_text() for ax in fig.axes for t in (ax.title, ax.xaxis.label, ax.yaxis.label))
    for unit in ("(deg)", "(deg/s)", "(N m)", "(rad/s)", "(N m s)", "time t (s)"):
        assert unit in texts
    assert "sr+null" in fig._suptitle.get_text() and "slew_60deg" in fig._suptitle.get_text()
    gimbal_ax = next(ax for ax in fig.axes if ax.get_ylabel() == "gimbal rate (rad/s)")
    limits = [ln for ln in gimbal_ax.get_lines() if set(ln.get_ydata()) in ({2.0}, {-2.0})]
    assert len(limits) == 2  # the +-2 rad/s limit is drawn
    comp = plot_attitude_comparison(list(slew_runs.values()), 2.0, h_ref=10.0, title="slew_60deg")
    legend = [t.get_text() for t in comp.legends[0].get_texts()]
    assert legend == ["sr+null: success", "qp-sr: success"]
    rate_ax = next(ax for ax in comp.axes if ax.get_ylabel() == "max |θ̇_cmd| (rad/s)")
    assert [t.get_text() for t in rate_ax.get_legend().get_texts()] == ["2 rad/s limit"]
    assert "2 steering laws" in comp._suptitle.get_text()
    comp.savefig(tmp_path / "two.png", dpi=10)
    assert (tmp_path / "two.png").stat().st_size > 0
    with pytest.raises(InputTypeError):
        plot_attitude("run")  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        plot_attitude_comparison([])


@pytest.fixture(scope="module")
def early_and_failed():
    """A run that ends singular early (valk_x_clipped under mp), one on a cone with a failed CMG (sr+lg)."""
    valk = dataclasses.replace(load_attitude_problem("valk_x_clipped"), dt=0.01)
    cone = load_attitude_problem("slew_cone6_failed")
    cone = dataclasses.replace(cone, dt=0.01, t_end=2.0)
    return (valk, run_problem(valk, "mp")), (cone, run_problem(cone, "sr+lg"))


@pytest.mark.slow
def test_attitude_figures_are_legible(slew, slew_runs, early_and_failed):
    """The fixed layouts fit every kind of run: no text cut, covered or over another panel."""
    from legibility import overlaps

    import qpsteer.plots

    (valk, singular), (cone, failed) = early_and_failed
    assert singular.status == "singular" and "\n" in qpsteer.attitude.plots.attitude_title(failed)
    cases = [(slew, slew_runs["sr+null"]), (slew, slew_runs["qp-sr"]), (valk, singular), (cone, failed)]
    for problem, traj in cases:
        fig = qpsteer.plots.plot_attitude(
            traj, problem.rate_limit, h_ref=problem.array.h_ref, t_end=problem.t_end
        )
        assert fig.get_layout_engine() is None  # the fixed layout: nothing measured per drawing
        assert overlaps(fig) == [], traj.law
    runs = [slew_runs["sr+null"], slew_runs["qp-sr"], singular]
    for n_runs in (1, 3, 5, 9):
        laws = [dataclasses.replace(runs[i % 3], law=f"law number {i}") for i in range(n_runs)]
        comp = plot_attitude_comparison(laws, 2.0, h_ref=10.0, title="slew_60deg")
        assert comp.get_layout_engine() is None
        assert overlaps(comp) == [], n_runs
        assert len(comp.legends[0].get_texts()) == n_runs


def test_a_law_that_retraces_another_stays_visible(slew_runs):
    """In the comparison each law is narrower than the one before and has its own dash (issue 26)."""
    same = [dataclasses.replace(slew_runs["sr+null"], law=name) for name in ("a", "b", "c")]
    comp = plot_attitude_comparison(same, 2.0, h_ref=10.0)
    lines = [ln for ln in comp.axes[0].get_lines() if not ln.get_label().startswith("_")]
    widths = [ln.get_linewidth() for ln in lines]
    assert widths == sorted(widths, reverse=True) and widths[0] > widths[-1]
    assert len({str(ln._unscaled_dash_pattern) for ln in lines}) == 3  # solid, dashed, dotted


# -- the command line ----------------------------------------------------------------------------


@pytest.fixture
def slew_cli(monkeypatch):
    monkeypatch.setattr(cli, "PLUGINS", (slew_module,))
    return cli.main


@pytest.fixture
def cheap_figures(monkeypatch):
    """Stand-ins for the two figures (drawing them takes most of a short run's time):
    for the tests of which laws run and what the summary says; the figures have their own tests."""
    from matplotlib.figure import Figure

    def tiny(*args, **kwargs):
        return Figure(figsize=(1, 1))

    monkeypatch.setattr(attitude_plots, "plot_attitude", tiny)
    monkeypatch.setattr(attitude_plots, "plot_attitude_comparison", tiny)


def _short(tmp_path: Path, name: str, t_end: str, extra: tuple[tuple[str, str], ...] = ()) -> Path:
    text = attitude_problem_path(name).read_text(encoding="utf-8")
    old_t = next(line for line in text.splitlines() if line.startswith("t_end = "))
    text = text.replace(old_t, f"t_end = {t_end}").replace("dt = 0.001 ", "dt = 0.01 ")
    for old, new in extra:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / f"{name}_short.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_help_and_register(slew_cli, capsys):
    assert slew_cli(["slew", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--laws" in out and "exit status" in out
    import argparse

    sub = argparse.ArgumentParser().add_subparsers()
    register(sub)
    assert "slew" in sub.choices


@pytest.mark.slow
def test_one_law_writes_where_out_says(slew_cli, tmp_path: Path, capsys):
    problem = _short(tmp_path, "valk_x_clipped", "0.3")
    out = tmp_path / "deep" / "out"
    assert slew_cli(["slew", str(problem), "--law", "sr+null", "--out", str(out), "--dpi", "20"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "slew_notes.json", "slew_summary.csv", "slew_summary.md", "valk_x_clipped_sr_plus_null.csv",
        "valk_x_clipped_sr_plus_null.png",
    ]  # fmt: skip
    row = (out / "slew_summary.csv").read_text().splitlines()[1]
    assert row.startswith("valk_x_clipped,sr+null,success,0.3")
    assert slew_cli(["slew", str(problem), "--law", "mp", "--out", str(out), "--format", "pdf"]) == 0
    assert (out / "valk_x_clipped_mp.pdf").read_bytes().startswith(b"%PDF")


def test_every_law_that_applies_and_the_ones_that_do_not(slew_cli, cheap_figures, tmp_path: Path, capsys):
    locked = (
        ("h0 = 10.0  ", "locked = [3]\nlocked_angles = [0.0]\nh0 = 10.0  "),
        ("theta0 = [0.0, 0.0, 0.0, 0.0]", "theta0 = [0.0, 0.0, 0.0]"),
    )
    problem = _short(tmp_path, "slew_60deg", "0.1", locked)
    out = tmp_path / "all"
    assert slew_cli(["slew", str(problem), "--out", str(out), "--dpi", "10"]) == 0
    err = capsys.readouterr().err
    plan = plan_slew(load_attitude_problem(problem), None)
    # eq. (5) and the extended Jacobian need exactly one degree of redundancy: four free CMGs
    assert set(plan.skipped) == {"null", "sr+null", "qp-sr+null", "extended-jacobian"}
    assert all("needs" in why and "4 CMGs" in why for why in plan.skipped.values())
    flown = [name for name, _ in plan.laws]
    assert sorted(flown + list(plan.skipped)) == sorted(laws.available())
    md = (out / "slew_summary.md").read_text()
    for name, why in plan.skipped.items():
        assert f"law '{name}' does not apply" in err and f"law `{name}` does not apply: {why}" in md
    for name in flown:
        assert f"| slew_60deg | {name} |" in md
    assert (out / "slew_60deg_comparison.png").exists()
    # naming a law that does not apply is bad input, before any run
    assert slew_cli(["slew", str(problem), "--laws", "mp,null", "--out", str(tmp_path / "x")]) == 2
    assert "does not apply" in capsys.readouterr().err and not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--law", "sr-null"], "unknown steering law 'sr-null'"),
        (["--law", "ikp"], "offline optimum"),
        (["--law", "mp", "--laws", "sr"], "not allowed with"),
        (["--laws", ","], "at least one name"),
        (["--dpi", "5"], "10..600"),
        (["--out", ""], "empty string"),
    ],
)
def test_bad_options_exit_2(slew_cli, tmp_path: Path, capsys, argv, needle):
    problem = _short(tmp_path, "valk_x_clipped", "0.1")
    assert slew_cli(["slew", str(problem), *argv]) == 2
    assert needle in capsys.readouterr().err


def test_malformed_problem_exits_2_naming_the_key(slew_cli, tmp_path: Path, capsys):
    problem = _short(tmp_path, "valk_x_clipped", "0.1", (("bandwidth = 40.0 ", "bandwidth = -40.0 "),))
    assert slew_cli(["slew", str(problem), "--law", "mp", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "qpsteer: error:" in err and "'servo.bandwidth'" in err and problem.name in err
    assert "Traceback" not in err and not (tmp_path / "o").exists()
    assert slew_cli(["slew", "no_such_problem", "--law", "mp"]) == 2


def test_unwritable_out_exits_2(slew_cli, tmp_path: Path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    problem = _short(tmp_path, "valk_x_clipped", "0.1")
    assert slew_cli(["slew", str(problem), "--law", "mp", "--out", str(blocker / "sub")]) == 2
    assert "cannot create output directory" in capsys.readouterr().err


class _FailsLater(PseudoInverse):
    """The pseudoinverse, raising an ArithmeticError from t = 0.05 s on."""

    def rates(self, array, theta, hdot, t=0.0):  # type: ignore[override]
        if t >= 0.05:
            raise ArithmeticError("overflow in the test law")
        return super().rates(array, theta, hdot, t)


def test_a_failed_run_exits_1(register_law, slew_cli, cheap_figures, tmp_path: Path, capsys, monkeypatch):
    register_law("fails-later", _FailsLater)
    problem = _short(tmp_path, "valk_x_clipped", "0.2")
    out = tmp_path / "f"
    assert slew_cli(["slew", str(problem), "--laws", "mp,fails-later", "--out", str(out), "--dpi", "10"]) == 1
    assert "1 failed" in capsys.readouterr().err
    md = (out / "slew_summary.md").read_text()
    assert "fails-later** (failed)" in md and "overflow in the test law" in md
