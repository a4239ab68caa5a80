"""qpsteer.campaign: planning, running and saving a grid of maneuvers x laws (without the CLI)."""

import io
import time

import pytest

import qpsteer
from qpsteer import campaign
from qpsteer.errors import UnknownNameError


@pytest.fixture
def short() -> qpsteer.Maneuver:
    return qpsteer.Maneuver.constant([0.0, 1.0, 0.0], 0.5, dt=0.05, name="short", rate_limit=1.5)


def test_plan_skips_only_a_missing_solver(extra_laws, short):
    x_axis = qpsteer.load_maneuver("x_axis")
    plan = campaign.plan_runs([short, x_axis], ["mp", "no-solver", "qp-sr", campaign.IKP])
    assert [(p.maneuver.name, p.law_name) for p in plan.runs] == [
        ("short", "mp"), ("short", "qp-sr"), ("x_axis", "mp"), ("x_axis", "qp-sr"), ("x_axis", "ikp"),
    ]  # fmt: skip
    assert list(plan.skipped) == ["no-solver"] and "gurobi" in plan.skipped["no-solver"]
    assert plan.runs[1].law.params()["rate_limit"] == 1.5  # the maneuver's limit is the QP box
    assert plan.runs[-1].law is None
    assert all(p.law_name != "ikp" for p in campaign.plan_runs([x_axis], ["mp"], ikp=False).runs)
    with pytest.raises(UnknownNameError, match=r"'nope'.*sr\+null"):
        campaign.plan_runs([short], ["mp", "nope"])


def test_plan_does_not_hide_a_bug(register_law, monkeypatch, short):
    def buggy_factory():
        raise AttributeError("'NoneType' object has no attribute 'rates'")

    register_law("attr-bug", buggy_factory)
    with pytest.raises(AttributeError):
        campaign.plan_runs([short], ["attr-bug"])


def test_time_limit():
    with pytest.raises(campaign.RunTimeoutError, match=r"0\.05 s"), campaign.time_limit(0.05):
        time.sleep(1.0)
    with campaign.time_limit(0.0):
        time.sleep(0.01)


def test_execute_turns_every_outcome_into_a_result(extra_laws, short):
    ok = campaign.execute(campaign.PlannedRun(short, "sr", qpsteer.laws.get("sr")))
    assert ok.status == "success" and not ok.failed and ok.outcome == "success"
    assert ok.rate_limit == 1.5 and ok.trajectory is not None and ok.trajectory.law == "sr"
    assert ok.row()["time_above_limit"] == pytest.approx(ok.trajectory.time_above(1.5))
    bug = campaign.execute(campaign.PlannedRun(short, "buggy", qpsteer.laws.get("buggy")))
    assert bug.status == "error" and bug.failed and "unexpected RuntimeError" in bug.error
    assert bug.row()["status"] == "error" and "bug in the test law" in bug.row()["message"]
    slow = campaign.execute(campaign.PlannedRun(short, "slow", qpsteer.laws.get("slow")), timeout=0.2)
    assert slow.status == "error" and "RunTimeoutError" in slow.error and "--timeout" in slow.error


@pytest.mark.slow
def test_save_run_draws_the_maneuver_limit(tmp_path, short, monkeypatch):
    from qpsteer import plots

    seen = []
    real = plots.plot_trajectory
    monkeypatch.setattr(
        plots,
        "plot_trajectory",
        lambda traj, rate_limit=2.0, **kw: seen.append(rate_limit) or real(traj, rate_limit, **kw),
    )
    result = campaign.execute(campaign.PlannedRun(short, "sr+null", qpsteer.laws.get("sr+null")))
    campaign.save_run(result, tmp_path, dpi=30, data_dir=tmp_path, trajectory_csv=True)
    assert seen == [1.5]
    assert result.figure == "short_sr_plus_null.png"
    for name in ("short_sr_plus_null.png", "short_sr_plus_null.csv", "short_sr_plus_null.npz"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.slow
def test_run_campaign(tmp_path, short, extra_laws):
    plan = campaign.plan_runs([short], ["mp", "sr", "no-solver", "buggy"])
    stream = io.StringIO()
    result = campaign.run_campaign(plan, tmp_path / "out", dpi=30, stream=stream, save_data=True)
    assert [r.law for r in result.runs] == ["mp", "sr", "buggy"]
    assert [r.law for r in result.failed] == ["buggy"]
    assert result.overviews == ["short_overview.png"]
    assert result.notes and "`no-solver` skipped" in result.notes[0]
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("[1/3] short / mp ... success") and "error: unexpected" in lines[2]
    for name in (
        "short_mp.png",
        "short_sr.png",
        "short_overview.png",
        "summary.csv",
        "summary.md",
        "data/short_sr.npz",
    ):
        assert (tmp_path / "out" / name).stat().st_size > 0, name
    assert "rate limit 1.5 rad/s" in (tmp_path / "out" / "summary.md").read_text(encoding="utf-8")
    with pytest.raises(UnknownNameError):
        campaign.run_campaign(plan, tmp_path / "out", method="euler")


def test_safe_name():
    assert campaign.safe_name("qp-sr+null") == "qp-sr_plus_null"


def test_law_variants():
    assert campaign.split_law_spec("sr+null") == ("sr+null", {})
    assert campaign.split_law_spec("qp-sr+null:normalized") == ("qp-sr+null", {"normalize": True})
    with pytest.raises(UnknownNameError, match=r"variant 'nope'.*normalized"):
        campaign.split_law_spec("null:nope")
    with pytest.raises(UnknownNameError, match=r"'sr' has no variant 'normalized'.*null"):
        campaign.split_law_spec("sr:normalized")
    with pytest.raises(UnknownNameError, match="unknown steering law 'nul'"):
        campaign.check_law_names(["mp", "nul:normalized"])
    man = qpsteer.load_maneuver("xy_axis")
    plain, normalized = (campaign.make_law(man, n) for n in ("null", "null:normalized"))
    assert plain.null.normalize is False and normalized.null.normalize is True
    assert normalized.name == "null:normalized" and normalized.null.lam_max == 3.0  # the file's lam_max
    assert campaign.safe_name(normalized.name) == "null_normalized"
    assert "null:normalized" in campaign.REPRODUCE_LAWS


@pytest.mark.slow
def test_variant_run_is_named_and_drawn(tmp_path):
    man = qpsteer.Maneuver.constant([0.0, 1.0, 0.0], 0.3, dt=0.05, name="short")
    plan = campaign.plan_runs([man], ["sr+null", "sr+null:normalized"], ikp=False)
    result = campaign.run_campaign(plan, tmp_path)
    assert [r.law for r in result.runs] == ["sr+null", "sr+null:normalized"]
    assert [r.figure for r in result.runs] == ["short_sr_plus_null.png", "short_sr_plus_null_normalized.png"]
    assert (tmp_path / "short_sr_plus_null_normalized.png").stat().st_size > 0
    a, b = (r.trajectory for r in result.runs)
    assert a.law == "sr+null" and b.law == "sr+null:normalized"
    assert abs(a.theta[-1] - b.theta[-1]).max() > 1e-6  # the two forms differ
    assert "sr+null:normalized" in (tmp_path / "summary.md").read_text()


def test_problem_file_law_table_sets_the_null_form(tmp_path):
    from qpsteer.errors import ParameterError

    text = qpsteer.maneuvers.maneuver_path("xy_axis").read_text()
    assert "normalize = false" in text
    path = tmp_path / "xy_normalized.toml"
    path.write_text(text.replace("normalize = false", "normalize = true"))
    man = qpsteer.load_maneuver(path)
    assert campaign.make_law(man, "null").null.normalize is True
    assert campaign.make_law(man, "sr+null").null.normalize is True
    assert campaign.make_law(man, "qp-sr+null").null.normalize is True
    path.write_text(text.replace("normalize = false", 'normalize = "yes"', 1))
    with pytest.raises(ParameterError, match="normalize"):
        campaign.make_law(qpsteer.load_maneuver(path), "null")


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_draw_figures_draws_each_in_order_and_names_a_failure(tmp_path, short, workers):
    """In worker processes (2) or here (1): every figure written, a bad one named, the order kept."""
    traj = qpsteer.simulate(short.array, "sr", short)
    jobs = [("run", (traj, 1.5), str(tmp_path / f"run{i}.png"), 20) for i in range(7)]
    jobs.insert(3, ("run", (None, 1.5), str(tmp_path / "bad.png"), 20))  # not a trajectory
    jobs.append(("overview", ([traj, traj], 1.5, "two"), str(tmp_path / "overview.png"), 20))
    errors = campaign.draw_figures(jobs, workers=workers)
    assert len(errors) == 9 and errors[3].startswith("figure failed: ")
    assert [e for i, e in enumerate(errors) if i != 3] == [""] * 8
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"run{i}.png" for i in range(7)] + ["overview.png"]
    )
