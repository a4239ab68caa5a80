"""qpsteer.report: the summary rows, the number formatter, the CSV and Markdown writers."""

import csv
import math

import pytest

import qpsteer
from qpsteer import report


@pytest.fixture(scope="module")
def x_axis() -> qpsteer.Maneuver:
    return qpsteer.load_maneuver("x_axis")


@pytest.fixture(scope="module")
def runs(x_axis):
    out = {}
    for name in ("mp", "sr+null"):
        out[name] = qpsteer.simulate(x_axis.array, qpsteer.laws.get(name, **x_axis.params_for(name)), x_axis)
    return out


def _read(path):
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_format_number():
    assert report.format_number(0.70912) == "0.709"
    assert report.format_number(1.15474, 4) == "1.155"
    assert report.format_number(3.0e-7) == "3.0e-07"
    assert report.format_number(0.0) == "0"
    assert report.format_number(12) == "12"
    assert report.format_number("success") == "success"
    assert report.format_number(math.inf) == "inf" and report.format_number(math.nan) == "nan"


def test_write_csv_fills_missing_keys(tmp_path):
    path = report.write_csv(tmp_path / "t.csv", ("a", "b"), [{"a": 1.0}, {"a": 2, "b": "x"}])
    assert _read(path) == [{"a": "1.0", "b": ""}, {"a": "2", "b": "x"}]
    with pytest.raises(ValueError):
        report.write_csv(tmp_path / "u.csv", ("a",), [{"a": 1, "c": 2}])


def test_summary_row_measures_against_the_given_limit(runs):
    traj = runs["sr+null"]
    at_2 = report.summary_row("x_axis", "sr+null", "continuous", traj, 2.0)
    at_15 = report.summary_row("x_axis", "sr+null", "continuous", traj, 1.5)
    assert tuple(at_2) == report.SUMMARY_FIELDS
    assert at_2["time_above_limit"] == pytest.approx(traj.time_above(2.0))
    assert at_15["time_above_limit"] == pytest.approx(traj.time_above(1.5))
    assert at_15["time_above_limit"] > at_2["time_above_limit"] > 0
    assert at_15["rate_limit"] == 1.5
    error = report.summary_row("x_axis", "slow", "continuous", None, 2.0, error="RunTimeoutError: late")
    assert error["status"] == "error" and error["message"] == "RunTimeoutError: late"


def test_write_summary(tmp_path, runs):
    rows = [
        report.summary_row("x_axis", name, "continuous", traj, 1.5, figure=f"x_axis_{name}.png")
        for name, traj in runs.items()
    ]
    rows.append(report.summary_row("x_axis", "broken", "continuous", None, 1.5, error="boom"))
    csv_path, md_path = report.write_summary(
        tmp_path, rows, "continuous", ["a note"], ["x_axis_overview.png"]
    )
    assert [r["law"] for r in _read(csv_path)] == ["mp", "sr+null", "broken"]
    md = md_path.read_text(encoding="utf-8")
    assert "rate limit 1.5 rad/s" in md and "time > 1.5 rad/s (s)" in md
    assert "| x_axis | mp | singular at t = 1.155 s |" in md
    assert "| x_axis | broken | error (see below) |" in md and "**x_axis / broken** (error): boom" in md
    assert "- a note" in md
    assert "[x_axis_mp.png](x_axis_mp.png)" in md and "## Overview figures" in md


def test_summary_names_each_limit_when_maneuvers_differ(runs):
    rows = [
        report.summary_row("x_axis", "mp", "continuous", runs["mp"], 2.0),
        report.summary_row("slow_x", "mp", "continuous", runs["mp"], 1.5),
    ]
    md = report.summary_markdown(rows, "continuous")
    assert "rate limits x_axis 2 rad/s, slow_x 1.5 rad/s" in md and "time > limit (s)" in md


def test_optimize_rows_and_markdown(tmp_path, x_axis, runs):
    rows = [report.optimize_row(traj, 2.0) for traj in runs.values()]
    assert tuple(rows[0]) == report.OPTIMIZE_FIELDS and rows[0]["method"] == "mp"
    csv_path, md_path = report.write_optimize_summary(tmp_path, rows, x_axis, notes=["extra"])
    assert [r["method"] for r in _read(csv_path)] == ["mp", "sr+null"]
    md = md_path.read_text(encoding="utf-8")
    assert md.startswith("# Offline IKP vs local laws: x_axis") and "Rate limit 2 rad/s" in md
    assert "| mp | singular | 1.155 |" in md and "- extra" in md
