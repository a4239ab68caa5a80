"""Tests of qpsteer.offline: CasADi kinematics, global and pointwise IKP, extended-Jacobian law."""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

import measures  # the measurements docs/offline.md quotes
import numpy as np
import pytest
from conftest import ROOT

import qpsteer
from qpsteer import laws, load_maneuver, simulate
from qpsteer.errors import (
    InfeasibleProblemError,
    SolverError,
    SolverUnavailableError,
    UnknownKeywordError,
    UnknownNameError,
)
from qpsteer.laws import ExtendedJacobian
from qpsteer.model.singularity import measure_gradient, null_projection, null_vector, singularity_measure
from qpsteer.offline import (
    OfflineResult,
    ikp_for_maneuver,
    kinematics,
    momentum_path,
    project_to_constraint,
    solve_ikp,
    solve_pointwise_ikp,
)
from qpsteer.offline.ikp import INFEASIBLE_STATUSES

PAPER_LAWS = ("mp", "sr", "null", "sr+null")


def _random_array(n: int, seed: int) -> qpsteer.CMGArray:
    rng = np.random.default_rng(seed)
    g = rng.normal(size=(n, 3))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    r = np.cross(g, rng.normal(size=(n, 3)))
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    return qpsteer.CMGArray(g, r, rng.uniform(0.5, 2.0, n))


@pytest.fixture(scope="module")
def x_axis() -> qpsteer.Maneuver:
    return load_maneuver("x_axis")


# --- symbolic kinematics -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "array", [qpsteer.pyramid(), qpsteer.pyramid(30.0, 2.0), _random_array(4, 1), _random_array(5, 2)],
    ids=["pyramid", "pyramid30", "general4", "general5"],
)  # fmt: skip
def test_symbolic_kinematics_match_cmgarray(array: qpsteer.CMGArray) -> None:
    kin = kinematics(array)
    rng = np.random.default_rng(7)
    for th in rng.uniform(-np.pi, np.pi, size=(20, array.n)):
        J = array.jacobian(th)
        np.testing.assert_allclose(kin.momentum_np(th), array.momentum(th), atol=1e-12)
        np.testing.assert_allclose(kin.jacobian_np(th), J, atol=1e-12)
        assert kin.m_np(th) == pytest.approx(singularity_measure(J), rel=1e-9, abs=1e-12)
        if array.n == 4:
            np.testing.assert_allclose(kin.null_np(th), null_vector(J), atol=1e-12)
            # c = grad(m^2) . n = 2 m (grad m . n), eq. (7)
            expected = 2 * kin.m_np(th) * null_projection(measure_gradient(array, th), J)
            assert kin.c_np(th) == pytest.approx(expected, rel=1e-8, abs=1e-10)
    assert (kin.null is None) == (array.n != 4)


def test_kinematics_built_once_per_geometry() -> None:
    assert kinematics(qpsteer.pyramid()) is kinematics(qpsteer.pyramid())
    assert kinematics(qpsteer.pyramid(50.0)) is not kinematics(qpsteer.pyramid())


def test_import_qpsteer_does_not_import_casadi() -> None:
    code = "import sys, qpsteer; sys.exit(1 if 'casadi' in sys.modules else 0)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


# --- global IKP ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ikp61(x_axis: qpsteer.Maneuver) -> OfflineResult:
    return ikp_for_maneuver(x_axis, n_samples=61)


def test_ikp_satisfies_its_constraints(ikp61: OfflineResult, x_axis: qpsteer.Maneuver) -> None:
    r = ikp61
    assert r.success and r.status == "Solve_Succeeded"
    assert r.theta.shape == (61, 4) and r.t.shape == (61,) and r.h.shape == (61, 3)
    _, h_ref, dt = momentum_path(x_axis, 61)
    h = x_axis.array.momentum(r.theta)
    assert np.max(np.abs(h - h_ref)) < 1e-6
    assert r.constraint_violation == pytest.approx(np.max(np.abs(h - h_ref)), abs=1e-12)
    np.testing.assert_array_equal(r.theta[0], x_axis.theta0)
    assert np.max(np.abs(np.diff(r.theta, axis=0))) / dt <= 2.0 + 1e-9
    assert r.max_rate <= 2.0 + 1e-9
    assert r.h_ref[-1, 0] == pytest.approx(3.0)
    assert r.iterations > 0 and r.solve_time > 0


def test_ikp_beats_the_best_local_law(ikp61: OfflineResult, x_axis: qpsteer.Maneuver) -> None:
    best = max(
        simulate(x_axis.array, laws.get(n, **x_axis.params_for(n)), x_axis).m.min() for n in PAPER_LAWS
    )
    assert ikp61.min_m > best
    # ... with exact momentum all the way to h_x = 3 and within the rate limit, where the local laws
    # either stop (mp), lose torque (sr, sr+null) or exceed the rate limit (null, sr+null).
    assert ikp61.h[-1, 0] == pytest.approx(3.0, abs=1e-6)


def test_ikp_to_trajectory(ikp61: OfflineResult, x_axis: qpsteer.Maneuver) -> None:
    traj = ikp61.to_trajectory(x_axis.array)
    s = traj.summary()
    assert s["law"] == "ikp" and s["status"] == "success" and s["maneuver"] == "x_axis"
    assert s["min_m"] == pytest.approx(ikp61.min_m)
    assert s["max_rate"] <= 2.0 + 1e-9 and s["time_above_limit"] == 0.0
    assert s["max_torque_error"] < 1e-4
    np.testing.assert_allclose(traj.theta_dot_particular + traj.theta_dot_null, traj.theta_dot, atol=1e-12)
    J = x_axis.array.jacobian(traj.theta)
    assert np.max(np.abs(np.einsum("kij,kj->ki", J, traj.theta_dot_null))) < 1e-9
    for name in traj._ARRAYS:
        assert np.all(np.isfinite(np.asarray(getattr(traj, name), dtype=float))), name


def test_ikp_outside_envelope_is_reported_with_status() -> None:
    arr = qpsteer.pyramid()
    t = np.linspace(0.0, 3.3, 31)  # envelope along X: 2 + 2 cos(beta) = 3.155
    h = np.column_stack([t, 0 * t, 0 * t])
    with pytest.raises(InfeasibleProblemError) as exc:
        solve_ikp(arr, h, 0.11, theta0=np.zeros(4))
    assert exc.value.status == "Outside_Envelope"
    # Without the pre-check IPOPT itself reports the infeasibility, with its best iterate.
    with pytest.raises(InfeasibleProblemError) as exc:
        solve_ikp(arr, h, 0.11, theta0=np.zeros(4), check_envelope=False)
    assert exc.value.status in INFEASIBLE_STATUSES
    assert isinstance(exc.value.result, OfflineResult) and exc.value.result.constraint_violation > 1e-3


def test_ikp_rate_limit_too_small_is_reported_with_status_and_best_iterate() -> None:
    # |hdot| <= sum_i h0_i |theta_dot_i| = 4 * 0.2 = 0.8 N m < the 1 N m the path needs.
    arr = qpsteer.pyramid()
    t = np.linspace(0.0, 1.0, 31)
    h = np.column_stack([t, 0 * t, 0 * t])
    with pytest.raises(InfeasibleProblemError) as exc:
        solve_ikp(arr, h, 1.0 / 30, theta0=np.zeros(4), rate_limit=0.2)
    err = exc.value
    assert isinstance(err, SolverError) and err.status in INFEASIBLE_STATUSES
    assert err.status in str(err)
    best = err.result
    assert isinstance(best, OfflineResult) and not best.success and best.status == err.status
    assert best.theta.shape == (31, 4) and np.all(np.isfinite(best.theta))
    assert best.constraint_violation > 1e-3


def test_ikp_from_zero_angles_fails_where_the_warm_start_succeeds(x_axis: qpsteer.Maneuver) -> None:
    with pytest.raises(SolverError) as exc:
        ikp_for_maneuver(x_axis, warm_start="zeros", n_samples=61)
    assert exc.value.status != "Solve_Succeeded"
    assert isinstance(exc.value.result, OfflineResult) and exc.value.result.maneuver == "x_axis"


def test_ikp_argument_errors() -> None:
    arr = qpsteer.pyramid()
    h = np.zeros((5, 3))
    with pytest.raises(UnknownNameError):
        solve_ikp(arr, h, 0.1, objective="fastest")
    with pytest.raises(InfeasibleProblemError) as exc:
        solve_ikp(arr, h + np.array([0.5, 0.0, 0.0]), 0.1, theta0=np.zeros(4))
    assert exc.value.status == "Inconsistent_Theta0"


def test_ikp_barrier_objective_and_free_start() -> None:
    arr = qpsteer.pyramid()
    t = np.linspace(0.0, 1.0, 21)
    h = np.column_stack([0 * t, t, 0 * t])
    r = solve_ikp(arr, h, 0.05, objective="barrier", initial_guess="null")
    assert r.success and r.constraint_violation < 1e-6 and r.max_rate <= 2.0 + 1e-9


# --- pointwise IKP -------------------------------------------------------------------------------


def test_pointwise_ikp_follows_the_path_and_reports_branch_jumps(x_axis: qpsteer.Maneuver) -> None:
    _, h, dt = momentum_path(x_axis)
    r = solve_pointwise_ikp(x_axis.array, h, dt, theta0=x_axis.theta0)
    assert r.success and r.constraint_violation < 1e-8
    assert np.max(r.residual) < 1e-9  # the n + 3 Lagrange stationarity conditions (docs/offline.md)
    assert measures.pointwise("x_axis", "max_residual") == np.max(r.residual)
    assert r.jumps, "the continuation along x_axis changes branch"
    steps = np.max(np.abs(np.diff(r.theta, axis=0)), axis=1)
    for j in r.jumps:
        assert steps[j["index"] - 1] == pytest.approx(j["step"]) and j["step"] > r.jump_tol
        assert j["rate"] > 2.0  # not flyable at the 2 rad/s limit
    assert sum(steps > r.jump_tol) == len(r.jumps)
    off = r.as_offline()
    assert off.method == "pointwise" and off.max_rate > 2.0


def test_project_to_constraint() -> None:
    arr = qpsteer.pyramid()
    th0 = np.array([0.3, -0.2, 0.5, 0.1])
    kin = kinematics(arr)
    assert abs(kin.c_np(th0)) > 1e-3
    p = project_to_constraint(arr, th0)
    assert abs(kin.c_np(p)) < 1e-8
    np.testing.assert_allclose(arr.momentum(p), arr.momentum(th0), atol=1e-9)


# --- extended Jacobian ---------------------------------------------------------------------------


def test_extended_jacobian_registered() -> None:
    law = laws.get("extended-jacobian", rcond=1e-8)
    assert isinstance(law, ExtendedJacobian) and law.name == "extended-jacobian" and law.exact
    with pytest.raises(UnknownKeywordError):
        laws.get("extended-jacobian", k0=0.1)


def test_extended_jacobian_keeps_the_constraint_and_the_torque() -> None:
    arr = qpsteer.pyramid()
    law = ExtendedJacobian()
    kin = kinematics(arr)
    assert kin.c_np(np.zeros(4)) == 0.0  # the pyramid's zero angles lie on c = 0 (grad m = 0)
    th0 = project_to_constraint(arr, np.array([0.3, -0.2, 0.5, 0.1]))
    traj = simulate(arr, law, [0.0, 1.0, 0.0], t_end=1.0, theta0=th0)
    assert traj.status == "success"
    assert max(abs(kin.c_np(th)) for th in traj.theta) < 1e-8
    assert np.max(np.abs(traj.torque_error)) < 1e-9
    np.testing.assert_allclose(traj.h[-1] - traj.h[0], [0.0, 1.0, 0.0], atol=1e-7)


def test_extended_jacobian_stops_cleanly_at_a_singular_extended_jacobian(x_axis: qpsteer.Maneuver) -> None:
    law = laws.get("extended-jacobian")
    # Exactly singular: the elliptic singularity (-pi/2, 0, pi/2, 0) with the request along X.
    step = law.rates(x_axis.array, [-np.pi / 2, 0.0, np.pi / 2, 0.0], [1.0, 0.0, 0.0])
    assert step.singular and np.all(np.isfinite(step.theta_dot))
    assert np.linalg.norm(step.torque_error) > 0.5 and step.extras["sigma_min"] < 1e-12
    # Along x_axis (by symmetry it follows the pseudoinverse's path) it reaches that state.
    for method in ("continuous", "sampled"):
        traj = simulate(x_axis.array, law, x_axis, method=method)
        assert traj.status == "singular", traj.message
        assert traj.t[-1] > 1.0
        assert traj.t[-1] < 2.0
        for name in traj._ARRAYS:
            assert np.all(np.isfinite(np.asarray(getattr(traj, name), dtype=float))), name
        last = law.rates(x_axis.array, traj.theta[-1], [1.0, 0.0, 0.0])
        assert last.extras["sigma_min"] < 0.05 and traj.m[-1] < 0.05
    # the pseudoinverse's path, to round-off (docs/offline.md says "better than 1e-10 rad")
    assert measures.path_gap("x_axis", "extended-jacobian", "mp") < 1e-10


def test_extended_jacobian_needs_four_cmgs() -> None:
    with pytest.raises(qpsteer.errors.ParameterError):
        ExtendedJacobian().rates(_random_array(5, 3), np.zeros(5), [1.0, 0.0, 0.0])


# --- script and comparison -----------------------------------------------------------------------


@pytest.mark.slow
def test_example_script_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "offline"
    argv = ["offline_trajectory.py", "--problem", "x_axis", "--out", str(out), "--samples", "31",
            "--laws", "mp,sr+null,no-such-module-law", "--quiet"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(UnknownNameError):  # an unknown law name is an error, not skipped
        runpy.run_path(str(ROOT / "examples" / "offline_trajectory.py"), run_name="__main__")
    argv[argv.index("--laws") + 1] = "mp,sr+null"
    with pytest.raises(SystemExit) as exc:
        runpy.run_path(str(ROOT / "examples" / "offline_trajectory.py"), run_name="__main__")
    assert exc.value.code == 0
    for name in ("optimize_summary.md", "optimize_summary.csv", "optimize_x_axis.png", "ikp_x_axis.csv"):
        assert (out / name).stat().st_size > 0, name
    md = (out / "optimize_summary.md").read_text()
    assert "| ikp | success |" in md and "extended-jacobian" in md and "pointwise-ikp" in md
    assert "higher than the best local law" in md
    assert "optimize_summary.md" in capsys.readouterr().out


def test_optimize_skips_a_law_whose_solver_is_missing(
    register_law, tmp_path: Path, x_axis: qpsteer.Maneuver, monkeypatch: pytest.MonkeyPatch
) -> None:
    from qpsteer.offline import compare

    def missing(**params: object) -> object:
        raise SolverUnavailableError("QP solver 'gurobi' is not installed; installed: osqp")

    register_law("qp-gurobi", missing)
    msgs: list[str] = []
    rows = compare.optimize_maneuver(
        x_axis, tmp_path, laws=["sr", "qp-gurobi"], progress=msgs.append, n_samples=31,
        extended_jacobian=False, pointwise=False, figure=False,
    )  # fmt: skip
    assert [r["method"] for r in rows] == ["ikp", "sr"]
    md = (tmp_path / "optimize_summary.md").read_text()
    assert "Law 'qp-gurobi' skipped" in md and "gurobi" in md and msgs


def test_optimize_does_not_hide_a_bug_in_a_law(
    register_law, tmp_path: Path, x_axis: qpsteer.Maneuver, monkeypatch: pytest.MonkeyPatch
) -> None:
    from qpsteer.offline import compare

    def buggy(**params: object) -> object:
        raise AttributeError("'NoneType' object has no attribute 'rates'")

    register_law("buggy", buggy)
    with pytest.raises(AttributeError):
        compare.optimize_maneuver(
            x_axis, tmp_path, laws=["buggy"], n_samples=31, extended_jacobian=False, pointwise=False,
            figure=False,
        )  # fmt: skip


def test_offline_names_stay_importable() -> None:
    from qpsteer import offline, plots, report
    from qpsteer.offline import compare, ikp, result, warm_start

    assert ikp.OfflineResult is offline.OfflineResult is result.OfflineResult
    assert ikp.warm_start_guess is warm_start.warm_start_guess
    assert ikp.DEFAULT_WARM_STARTS is warm_start.DEFAULT_WARM_STARTS == ("sr+null", "sr+lg", "sr", "null")
    for name in ("solve_ikp", "ikp_for_maneuver", "momentum_path", "OBJECTIVES", "DEFAULT_IPOPT_OPTIONS"):
        assert hasattr(ikp, name) and name in ikp.__all__
    assert compare.DEFAULT_LAWS is laws.COMPARISON_LAWS
    assert compare.write_figure is plots.write_figure
    assert compare.TABLE_COLUMNS is report.OPTIMIZE_FIELDS
    assert compare.compare_table is report.optimize_markdown


def test_warm_starts_stop_at_the_first_success_and_at_a_precheck_failure() -> None:
    from qpsteer.offline.warm_start import solve_in_turn

    calls: list[str | None] = []
    good = object()

    def solve(start: str | None) -> OfflineResult:
        calls.append(start)
        if start == "a":
            raise SolverError("failed from a", status="Infeasible_Problem_Detected")
        return good  # type: ignore[return-value]

    assert solve_in_turn(("a", "b", "c"), solve) == (good, "b") and calls == ["a", "b"]

    def outside(start: str | None) -> OfflineResult:
        calls.append(start)
        raise InfeasibleProblemError("outside", status="Outside_Envelope")

    calls.clear()
    with pytest.raises(InfeasibleProblemError):
        solve_in_turn(("a", "b"), outside)
    assert calls == ["a"]
    with pytest.raises(qpsteer.errors.ParameterError):
        solve_in_turn((), solve)


def test_ikp_for_maneuver_uses_the_maneuver_rate_limit(x_axis: qpsteer.Maneuver) -> None:
    import dataclasses

    fast = dataclasses.replace(x_axis, rate_limit=2.5)
    res = ikp_for_maneuver(fast, n_samples=31)
    assert res.rate_limit == 2.5
    assert ikp_for_maneuver(fast, n_samples=31, rate_limit=2.2).rate_limit == 2.2


def test_ikp_trajectory_works_with_the_core_plots(ikp61: OfflineResult, x_axis: qpsteer.Maneuver) -> None:
    from qpsteer import plots

    traj = ikp61.to_trajectory(x_axis.array)
    fig = plots.plot_trajectory(traj)
    assert len(fig.axes) == 8 and fig._suptitle.get_text().startswith("ikp")
    # The momentum panel draws the plan's momentum, which meets the request: 3 N m s along X at 3 s.
    (h_ax,) = [ax for ax in fig.axes if ax.get_ylabel().startswith("momentum h")]
    h = {ln.get_label(): np.asarray(ln.get_ydata()) for ln in h_ax.get_lines()}
    np.testing.assert_allclose(h["h_x"], traj.h[:, 0], rtol=0, atol=1e-12)
    assert h["h_x"][-1] == pytest.approx(3.0, abs=1e-6)


def test_warm_starts_are_tried_in_turn() -> None:
    # From the sr trajectory (trapped at the elliptic singularity) IPOPT reports local infeasibility
    # on x_axis; the list goes on to the next local law and solves.
    man = qpsteer.load_maneuver("x_axis")
    with pytest.raises(SolverError) as info:
        ikp_for_maneuver(man, warm_start="sr", n_samples=61)
    assert "Infeasible" in info.value.status
    res = ikp_for_maneuver(man, warm_start=("sr", "null"), n_samples=61)
    assert res.success and res.info["warm_start"] == "null"
    assert res.constraint_violation < 1e-6
    assert res.max_rate <= 2.0 + 1e-6


def test_outside_envelope_is_not_retried() -> None:
    man = qpsteer.Maneuver.constant([2.0, 0.0, 0.0], 2.0, dt=0.05)  # h_x reaches 4 > 3.155
    with pytest.raises(InfeasibleProblemError) as info:
        ikp_for_maneuver(man, warm_start=("sr+null", "sr"))
    assert info.value.status == "Outside_Envelope"
