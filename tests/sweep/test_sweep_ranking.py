"""The sweep's answer to "which law": the ranking, laws left out, another array."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
from conftest import TINY_SWEEP

import qpsteer
from qpsteer.errors import ProblemFileError
from qpsteer.sweep import table as sweep_table
from qpsteer.sweep.spec import loads_spec

CONE = TINY_SWEEP.replace(
    '[array]\ntype = "pyramid"', '[array]\ntype = "cone"\nn = 6\nlocked = [5]\nlocked_angles = [0.0]'
)


def _table(groups: list[str], reach_s: list[float], reach_r: list[float], **extra: list[float]) -> pa.Table:
    n = len(groups)
    cols = {
        "case_id": [f"c{i}" for i in range(n)],
        "group": groups,
        "reach_singular": reach_s,
        "reach_rate": reach_r,
        "min_m": extra.get("min_m", [1.0] * n),
        "max_rate": extra.get("max_rate", [1.0] * n),
        "torque_error_integral": extra.get("err", [0.0] * n),
    }
    return pa.table(cols)


def test_the_ranking_is_by_the_reach_before_either_stop() -> None:
    spec = loads_spec(TINY_SWEEP)
    t = _table(
        ["a", "a", "b", "b", "c", "c"],
        reach_s=[0.9, 0.8, 0.95, 0.2, 0.7, 0.7],
        reach_r=[0.5, 0.8, 0.99, 0.99, 0.7, 0.7],
        max_rate=[3.0, 1.0, 1.0, 1.0, 1.0, 2.5],
    )
    rows = sweep_table.ranking_rows(spec, t)
    by = {r["group"]: r for r in rows}
    # reach = min(before singular, before the rate limit): a (0.5, 0.8), b (0.95, 0.2), c (0.7, 0.7)
    assert by["a"]["reach_median"] == pytest.approx(0.65) and by["a"]["reach_worst"] == 0.5
    assert by["b"]["reach_median"] == pytest.approx(0.575) and by["b"]["reach_worst"] == pytest.approx(0.2)
    assert [r["group"] for r in rows] == ["c", "a", "b"] and [r["rank"] for r in rows] == [1, 2, 3]
    assert by["a"]["peak_rate"] == 3.0 and by["a"]["over_limit"] == 0.5  # the spec's limit is 2 rad/s
    assert by["b"]["below_half"] == 0.5 and by["c"]["below_half"] == 0.0
    assert by["b"]["reach_worst_case"] == "c3"


def test_ties_go_to_the_5th_percentile_then_the_worst() -> None:
    spec = loads_spec(TINY_SWEEP)
    t = _table(["a", "a", "a", "b", "b", "b"], [0.5, 0.9, 0.9, 0.7, 0.9, 0.95], [1.0] * 6)
    rows = sweep_table.ranking_rows(spec, t)
    assert rows[0]["reach_median"] == rows[1]["reach_median"] == 0.9
    assert [r["group"] for r in rows] == ["b", "a"]


def test_singular_stops_are_told_apart_by_where_they_come() -> None:
    spec = loads_spec(TINY_SWEEP)
    cut = 0.05 * spec.array.h_ref**3
    t = _table(["a"] * 3, [0.4, 0.95, 0.95], [1.0] * 3, min_m=[cut / 2, cut / 2, 2 * cut])
    (row,) = sweep_table.ranking_rows(spec, t)
    assert (row["internal_stops"], row["saturation_stops"]) == (1, 1)


def test_laws_that_do_not_apply_are_left_out_and_said(tmp_path) -> None:
    spec = loads_spec(CONE)
    assert [g.label for g in spec.groups] == ["mp"]
    ((group, why),) = spec.left_out
    assert group.label == "sr+null" and "4 CMGs" in why
    run = qpsteer.sweep.run_sweep(spec, out=tmp_path, progress=False, figures=False)
    md = (tmp_path / "summary.md").read_text()
    assert md.index("## Which law: the ranking") < md.index("## Every metric")
    assert "law `sr+null` left out" in md and "CMG 6 locked at 0 rad (failed)" in md
    assert (tmp_path / "ranking.csv").read_text().splitlines()[0].startswith("group,cases,reach_median")
    assert len(run.table) == spec.n_cases == 12
    with pytest.raises(ProblemFileError, match="at least one law that applies"):
        loads_spec(CONE.replace("[laws.mp]\n", ""))


def test_a_spec_moves_to_another_array() -> None:
    spec = loads_spec(TINY_SWEEP)
    moved = spec.with_array(qpsteer.cone(6).with_locked([5], [0.0]))
    assert [g.label for g in moved.groups] == ["mp"] and moved.theta0.shape == (1, 5)
    back = moved.with_array(qpsteer.pyramid())
    assert [g.label for g in back.groups] == ["mp", "sr+null"] and not back.left_out
    assert np.array_equal(back.directions, spec.directions)
