"""The report's page and sections (qpsteer/htmlreport): what they hold, against the runs and tables."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import qpsteer
from qpsteer import cli
from qpsteer.errors import ParameterError, UnknownNameError
from qpsteer.htmlreport import PAGE, PLOTLY_JS, report_folder, write_report
from qpsteer.htmlreport.atlas import MAX_POINTS, atlas_section
from qpsteer.htmlreport.page import rounded
from qpsteer.htmlreport.runs import MAX_SAMPLES, runs_section
from qpsteer.htmlreport.sweeps import RECORDED, mollweide, sweeps_section
from qpsteer.sweep.engine import case_histories, case_numbers


def page_data(path: Path) -> dict:
    """The JSON the page draws from."""
    text = path.read_text(encoding="utf-8")
    payload = re.search(r'<script id="report-data" type="application/json">(.*?)</script>', text, re.S)
    assert payload is not None
    return json.loads(payload.group(1))


def _finite(obj: object) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    return True


def test_rounded_keeps_digits_and_writes_nan_as_null() -> None:
    assert rounded([1.23456789, float("nan"), float("inf"), -0.000123456]) == [
        1.2346,
        None,
        None,
        -0.00012346,
    ]
    assert rounded(np.arange(6.0).reshape(2, 3), 3) == [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]
    assert rounded(float("nan")) is None


@pytest.mark.parametrize("digits", [3, 4, 5, 9])
def test_rounded_arrays_are_the_decimal_strings_numbers(digits: int) -> None:
    """The numpy rounding gives float(f"{v:.{digits}g}") for every number, halves and powers of ten too."""
    rng = np.random.default_rng(digits)
    vals = np.concatenate(
        [
            rng.standard_normal(20000) * 10.0 ** rng.integers(-30, 30, 20000),
            rng.integers(-(10**6), 10**6, 20000) / 10.0 ** rng.integers(0, 8, 20000),  # many halves
            10.0 ** np.arange(-25, 25),
            -(10.0 ** np.arange(-25, 25)),
            [0.0, -0.0, np.nan, np.inf, -np.inf, 1.23455, 0.000125, 2.5, 12345.5, 99999.5, 1e300, 5e-324],
        ]
    )
    expected = [float(f"{v:.{digits}g}") if math.isfinite(v) else None for v in vals.tolist()]
    got = rounded(vals, digits)
    assert [None if x is None else (x, math.copysign(1.0, x)) for x in got] == [
        None if x is None else (x, math.copysign(1.0, x)) for x in expected
    ]
    assert rounded(vals.reshape(2, -1), digits) == [got[: len(got) // 2], got[len(got) // 2 :]]


def test_runs_section_holds_every_run_and_its_summary(report_runs, tmp_path: Path) -> None:
    section = runs_section(report_runs)
    page = write_report(tmp_path, [section])
    assert page.name == PAGE and (tmp_path / PLOTLY_JS).stat().st_size > 1_000_000
    data = page_data(page)["runs"]
    assert [r["law"] for r in data["runs"]] == [t.law for t, _ in report_runs]
    assert [m["name"] for m in data["maneuvers"]] == ["x_axis", "xy_axis"]
    assert data["maneuvers"][0]["runs"] == [0, 1, 2]
    for (traj, limit), r in zip(report_runs, data["runs"]):
        s = traj.summary(limit)
        assert len(r["t"]) == min(len(traj.t), MAX_SAMPLES) and r["t"][-1] == pytest.approx(traj.t[-1])
        assert max(r["max_rate"]) == pytest.approx(s["max_rate"], rel=1e-3)
        assert min(r["m"]) == pytest.approx(s["min_m"], rel=1e-3, abs=1e-4)
        assert len(r["rates"]) == 4 and len(r["h"]) == 3
    assert _finite(data)
    # the table: one clickable row per run, mp's early end and sr+null's excess marked
    html = page.read_text(encoding="utf-8")
    assert html.count('<tr class="run') == len(report_runs)
    assert "singular at t = 1.155 s" in html and "2.85 / 2 (over)" in html


def test_a_long_run_is_strided_to_max_samples() -> None:
    long = qpsteer.simulate(qpsteer.pyramid(), qpsteer.laws.get("sr"), [1.0, 0, 0], 3.0, dt=0.001)
    long.law, long.maneuver = "sr", "fine"
    (r,) = runs_section([(long, 2.0)]).data["runs"]
    assert len(r["t"]) == MAX_SAMPLES and r["t"][0] == 0.0 and r["t"][-1] == pytest.approx(3.0)


def test_atlas_section_counts_decimates_and_marks_the_failed_cmg(failed_atlas, tmp_path: Path) -> None:
    data = atlas_section(failed_atlas).data
    states = failed_atlas.canonical()
    assert {t["kind"]: t["count"] for t in data["traces"]} == {k: v for k, v in states.counts().items() if v}
    for t in data["traces"]:
        assert len(t["xyz"]) == 3 and len(t["xyz"][0]) == min(t["count"], MAX_POINTS)
    locked = failed_atlas.array.locked_momentum
    assert np.linalg.norm(locked) > 0.1 and data["locked"] == pytest.approx(list(locked), abs=1e-4)
    assert "CMG 4" in data["locked_text"] and "CMG 4 locked" in data["title"]
    assert data["start"] == pytest.approx(list(failed_atlas.array.momentum(np.zeros(3))), abs=1e-4)
    assert data["reach"] >= np.max(np.linalg.norm(states.points, axis=1))


def test_mollweide_is_the_equal_area_projection() -> None:
    d = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 0, -1.0], [-1.0, 1e-12, 0], [0, 1.0, 0]])
    x, y = mollweide(d)
    np.testing.assert_allclose(x, [0, 0, 0, 2 * math.sqrt(2), math.sqrt(2)], atol=1e-6)
    np.testing.assert_allclose(y, [0, math.sqrt(2), -math.sqrt(2), 0, 0], atol=1e-6)
    # equal area: a band of latitude holds the share of the sphere's area it covers on the map
    rng = np.random.default_rng(0)
    u = rng.standard_normal((20000, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    _, yy = mollweide(u)
    share_sphere = np.mean(u[:, 2] > 0.5)
    assert np.mean(yy > mollweide(np.array([[math.sqrt(0.75), 0, 0.5]]))[1][0]) == pytest.approx(share_sphere)


def test_case_histories_are_the_sweeps_own_runs(small_sweep) -> None:
    spec, table, _ = small_sweep
    ids = [table.column("case_id")[i].as_py() for i in (0, 37, 119)]
    for cid, entry in zip(ids, case_histories(spec, ids)):
        row = table.filter(table.column("case_id").to_numpy(zero_copy_only=False) == cid).to_pylist()[0]
        for key in ("reach_singular", "reach_rate", "max_rate", "min_m", "torque_error_integral"):
            # the same batched call on a smaller batch: equal to round-off
            assert entry["row"][key] == pytest.approx(row[key], rel=1e-9, abs=1e-12), key
        assert entry["steps"]["t"][-1] == pytest.approx(row["t_final"])
    with pytest.raises(UnknownNameError, match=r"no case 'sr/s009/d00001'.*states 0\.\.1"):
        case_numbers(spec, ["sr/s009/d00001"])
    with pytest.raises(UnknownNameError, match="did you mean 'qp-sr'"):
        case_numbers(spec, ["qp-rs/s000/d00001"])


def test_sweeps_section_ranks_maps_and_records_the_worst_cases(small_sweep) -> None:
    spec, table, _ = small_sweep
    section = sweeps_section(spec, table)
    data = section.data
    assert [m["group"] for m in data["maps"]] == ["sr", "qp-sr"]
    reach = np.minimum(table.column("reach_singular").to_numpy(), table.column("reach_rate").to_numpy())
    groups = np.asarray(table.column("group").to_pylist())
    k = len(spec.directions)
    assert len(data["x"]) == len(data["y"]) == k == data["directions"]  # once for every map
    assert [len(v) for v in data["dir"]] == [k] * 3
    all_ids = np.asarray(table.column("case_id").to_pylist())
    for m in data["maps"]:
        assert {"x", "y", "dir"}.isdisjoint(m)
        cases = m["cases"]  # a column per field, an entry per direction
        assert set(cases) == {"id", "stop", "min_m", "max_rate", "torque_error", "either"}
        assert all(len(v) == k for v in cases.values())
        mine = groups == m["group"]
        worst = np.argsort(reach[mine], kind="stable")[:RECORDED]
        assert set(all_ids[mine][worst]) <= set(data["histories"])  # the worst cases are recorded
        # each point's case is its direction's worst over the initial states
        for d in range(k):
            at = np.flatnonzero(mine & (table.column("direction_index").to_numpy() == d))
            assert cases["either"][d] == pytest.approx(reach[at].min(), rel=1e-3, abs=1e-4)
            assert cases["id"][d] == all_ids[at[np.argmin(reach[at])]]
            assert m["stop"][d] == cases["stop"][d]
    assert "CMG 4 axis (failed)" in [mark["name"] for mark in data["marks"]]
    assert data["command"].startswith("qpsteer sweep ") and data["command"].endswith(" --case ")
    assert "ranking" in section.body and _finite(data)


def test_a_direction_without_cases_has_none_in_every_column(small_sweep) -> None:
    """A table that lacks a law's cases along one direction: that direction's entries are None."""
    import pyarrow.compute as pc

    spec, table, _ = small_sweep
    gone = pc.and_(pc.equal(table.column("group"), "sr"), pc.equal(table.column("direction_index"), 1))
    data = sweeps_section(spec, table.filter(pc.invert(gone))).data
    sr, qp = data["maps"]
    assert all(column[1] is None for column in sr["cases"].values()) and sr["stop"][1] == ""
    assert sr["either"][1] is None  # the map's median: no value there either
    assert all(column[0] is not None for column in sr["cases"].values())  # the others keep theirs
    assert all(v is not None for column in qp["cases"].values() for v in column)


def test_the_commands_write_the_report(tmp_path: Path, capsys) -> None:
    assert cli.main(["run", "x_axis", "--law", "sr", "--out", str(tmp_path / "run"), "-q"]) == 0
    data = page_data(tmp_path / "run" / PAGE)
    assert [r["law"] for r in data["runs"]["runs"]] == ["sr"]
    assert (
        cli.main(["run", "x_axis", "--law", "sr", "--out", str(tmp_path / "none"), "-q", "--no-report"]) == 0
    )
    assert not (tmp_path / "none" / PAGE).exists()
    assert cli.main(["atlas", "pyramid", "--directions", "300", "--out", str(tmp_path / "atlas"), "-q"]) == 0
    assert "atlas" in page_data(tmp_path / "atlas" / PAGE)


def test_report_folder_rebuilds_the_page_from_the_files(small_sweep, tmp_path: Path, capsys) -> None:
    out = tmp_path / "rep"
    assert (
        cli.main(["run", "x_axis", "--law", "sr", "--out", str(out), "--save-data", "-q", "--no-report"]) == 0
    )
    assert cli.main(["report", str(out), "-q"]) == 0
    assert capsys.readouterr().out.strip() == str(out / PAGE)
    assert [r["law"] for r in page_data(out / PAGE)["runs"]["runs"]] == ["sr"]
    # a sweep folder names its spec in sweep.json only when it came from a file: give it here
    _, _, folder = small_sweep
    with pytest.raises(ParameterError, match=r"names spec 'failed_small', which cannot be loaded.*--spec"):
        report_folder(folder, tmp_path / "sweep")
    with pytest.raises(ParameterError, match="does not match the sweep"):
        report_folder(folder, tmp_path / "sweep", spec="paper_small")


def test_report_of_a_folder_without_results_says_what_it_needs(tmp_path: Path, capsys) -> None:
    assert cli.main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "holds no results to report" in err and "summary.csv with data/*.npz" in err
    assert cli.main(["run", "x_axis", "--law", "sr", "--out", str(tmp_path / "r"), "-q", "--no-report"]) == 0
    assert cli.main(["report", str(tmp_path / "r")]) == 2
    assert "rerun the command with --save-data" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="at least one section"):
        write_report(tmp_path, [])


def test_sweep_case_reruns_one_case(tmp_path: Path, capsys) -> None:
    out = tmp_path / "case"
    assert cli.main(["sweep", "paper_small", "--case", "sr+null/s000/d00003", "--out", str(out), "-q"]) == 0
    printed = dict(line.split(": ", 1) for line in capsys.readouterr().out.splitlines())
    assert float(printed["reach_singular"]) == pytest.approx(0.8720424120048106, rel=1e-12)
    assert {p.name for p in out.iterdir()} >= {
        "case_sr_null_s000_d00003.png",
        "case_sr_null_s000_d00003.csv",
        PAGE,
    }
    assert cli.main(["sweep", "paper_small", "--case", "sr+nul/s000/d00003", "--out", str(out)]) == 2
    assert "did you mean 'sr+null'" in capsys.readouterr().err


def test_inverse_mollweide_undoes_the_map() -> None:
    from qpsteer.sweep.mollweide import X_MAX, Y_MAX, inverse_mollweide

    rng = np.random.default_rng(1)
    u = rng.standard_normal((5000, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    lon, lat, inside = inverse_mollweide(*mollweide(u))
    assert inside.all()
    back = np.column_stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    np.testing.assert_allclose(back, u, atol=1e-9)
    lon, lat, inside = inverse_mollweide(
        np.array([0.0, X_MAX, 0.9 * X_MAX]), np.array([1.01 * Y_MAX, 0.0, 0.7])
    )
    assert inside.tolist() == [False, True, False] and np.isnan(lon[[0, 2]]).all()
    assert lon[1] == pytest.approx(math.pi) and lat[1] == 0.0
