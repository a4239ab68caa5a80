"""The one array syntax of the command line (--array SPEC) and load_array."""

from __future__ import annotations

import numpy as np
import pytest

import qpsteer
from qpsteer.errors import ParameterError, ProblemFileError, UnknownNameError
from qpsteer.maneuvers import load_array, load_maneuver, parse_array_spec


def _same(a: qpsteer.CMGArray, b: qpsteer.CMGArray) -> bool:
    whole_a, whole_b = a.parent or a, b.parent or b
    return (
        np.array_equal(whole_a.gimbal_axes, whole_b.gimbal_axes)
        and np.array_equal(whole_a.h0, whole_b.h0)
        and a.locked == b.locked
        and np.array_equal(a.locked_angles, b.locked_angles)
    )


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("pyramid", qpsteer.pyramid()),
        ("pyramid,beta_deg=60,h0=2", qpsteer.pyramid(60.0, 2.0)),
        ("cone:6", qpsteer.cone(6)),
        ("cone:6,locked=5,h0=10", qpsteer.cone(6, h0=10.0).with_locked([5], [0.0])),
        ("cone:6,locked=4/5,locked_angles=0/0.5", qpsteer.cone(6).with_locked([4, 5], [0.0, 0.5])),
        ("roof:3", qpsteer.roof(3)),
        ("box,h0=2", qpsteer.box(2.0)),
        ("cone:5,h0=1/1/1/2/2", qpsteer.cone(5, h0=[1, 1, 1, 2, 2])),
    ],
)
def test_a_spec_is_the_array_table_on_one_line(spec: str, expected: qpsteer.CMGArray) -> None:
    assert _same(parse_array_spec(spec), expected)
    assert _same(load_array(spec)[0], expected)


@pytest.mark.parametrize(
    ("spec", "says"),
    [
        ("hexagon", "unknown array type 'hexagon'; valid: box, cone, pyramid, roof"),
        ("custom", "custom axes need an array file"),
        ("cone:x", "expected integers"),
        ("cone:6,foo=1", "unknown key"),
        ("pyramid:4", "takes no ':COUNT'"),
        ("cone:6,locked", "expected KEY=VALUE"),
        ("cone:6,locked=9", "locked"),
        ("", "expected an array spec"),
        ("pyramid,locked=0,locked=1", "key 'locked' given twice"),  # the last one used to win
        ("pyramid,h0=1,h0=2", "key 'h0' given twice"),
        ("cone:6,n=8", "key 'n' given twice"),
        ("box,type=cone", "key 'type' given twice"),
    ],
)
def test_a_bad_spec_says_what_is_valid(spec: str, says: str) -> None:
    with pytest.raises(ProblemFileError, match=says.replace("(", r"\(").replace(")", r"\)")):
        parse_array_spec(spec)


def test_load_array_reads_any_file_with_an_array_table(tmp_path) -> None:
    assert _same(load_array("x_axis_failed_cmg")[0], load_maneuver("x_axis_failed_cmg").array)
    assert load_array("slew_60deg")[0].h_ref == 10.0  # an attitude problem
    assert load_array("paper_small")[0].n == 4  # a sweep spec
    alone = tmp_path / "a.toml"
    alone.write_text('[array]\ntype = "cone"\nn = 6\nlocked = [5]\nlocked_angles = [0.0]\n', encoding="utf-8")
    assert _same(load_array(alone)[0], qpsteer.cone(6).with_locked([5], [0.0]))
    empty = tmp_path / "b.toml"
    empty.write_text('name = "x"\n', encoding="utf-8")
    with pytest.raises(ProblemFileError, match=r"no \[array\] table"):
        load_array(empty)
    with pytest.raises(UnknownNameError, match="neither an array spec"):
        load_array("nosuch")


def test_a_maneuver_moves_to_another_array() -> None:
    man = load_maneuver("x_axis")
    cone = man.with_array(qpsteer.cone(6))
    assert cone.array.n == 6 and cone.theta0.shape == (6,) and not np.any(cone.theta0)
    np.testing.assert_array_equal(cone.hdot(1.0), man.hdot(1.0))
    assert cone.rate_limit == man.rate_limit and cone.t_end == man.t_end
    moved = qpsteer.Maneuver.constant([1, 0, 0], 1.0, theta0=[0.1, 0, 0, 0])
    with pytest.raises(ParameterError, match="theta0"):
        moved.with_array(qpsteer.cone(6))


def test_describe_array_names_the_array_and_its_failure() -> None:
    from qpsteer.model.array import describe_array, failure_note

    failed = qpsteer.cone(6, h0=10.0).with_locked([5], [0.0])
    assert describe_array(failed) == "6-CMG cone, skew 54.73 deg, h0 = 10 N m s"
    assert failure_note(failed) == "CMG 6 locked at 0 rad (failed); steering CMGs 1, 2, 3, 4, 5"
    assert (
        describe_array(qpsteer.pyramid()) == "54.73 deg pyramid, h0 = 1 N m s"
        and failure_note(qpsteer.pyramid()) == ""
    )
    assert describe_array(qpsteer.box()).startswith("box array")
