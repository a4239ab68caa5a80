import math

import numpy as np
import pytest

import qpsteer
from qpsteer.errors import ParameterError, ProblemFileError, UnknownNameError
from qpsteer.maneuvers import PAPER_MANEUVERS, Maneuver, maneuver_path

BASE = """
name = "m"
t_end = 2.0
dt = 0.01
[array]
type = "pyramid"
[[segments]]
t_start = 0.0
t_end = 2.0
hdot = [1.0, 0.0, 0.0]
"""


def test_builtin_maneuvers():
    mans = qpsteer.builtin_maneuvers()
    assert tuple(mans) == PAPER_MANEUVERS
    x = mans["x_axis"]
    assert x.t_end == 3.0 and x.dt == 0.01
    np.testing.assert_array_equal(x.theta0, np.zeros(4))
    np.testing.assert_array_equal(x.hdot(1.0), [1.0, 0.0, 0.0])
    assert x.params_for("sr") == {"k0": 0.1, "k_max": 0.2, "m_cr": 1.0}
    assert x.params_for("null") == {"lam_max": 3.0, "normalize": False}
    xy = mans["xy_axis"]
    np.testing.assert_allclose(xy.hdot(0.5), [1 / math.sqrt(2), 1 / math.sqrt(2), 0.0])
    corner = mans["corner"]
    s = 1 / math.sqrt(2)
    np.testing.assert_allclose(corner.hdot(0.79), [s, s, 0], rtol=1e-15)
    np.testing.assert_allclose(corner.hdot(0.8), [-s, s, 0], rtol=1e-15)
    np.testing.assert_allclose(corner.hdot(3.0), [-s, s, 0], rtol=1e-15)
    assert corner.breakpoints() == [0.8]
    assert "reconstruction" in maneuver_path("corner").read_text().lower()
    old = qpsteer.load_maneuver("corner_x_then_y")
    np.testing.assert_array_equal(old.hdot(0.99), [1.0, 0, 0])
    np.testing.assert_array_equal(old.hdot(1.0), [0, 1.0, 0])
    assert old.breakpoints() == [1.0]


def test_every_builtin_law_param_is_accepted():
    # Every [laws.NAME] table of the shipped files builds its law with exactly those parameters.
    for man in qpsteer.builtin_maneuvers().values():
        assert set(man.law_params) <= set(qpsteer.laws.available())
        for name, params in man.law_params.items():
            law = qpsteer.laws.get(name, **params)
            given = {**law.params(), **(law.null.params() if getattr(law, "null", None) else {})}
            for key, value in params.items():
                assert given[key] == pytest.approx(value), (man.name, name, key)


def test_gap_between_segments_is_zero(tmp_path):
    text = BASE.replace("t_end = 2.0\nhdot", "t_end = 1.0\nhdot")
    p = tmp_path / "gap.toml"
    p.write_text(text)
    man = qpsteer.load_maneuver(p)
    np.testing.assert_array_equal(man.hdot(1.5), np.zeros(3))


def test_general_array(tmp_path):
    text = BASE.replace(
        'type = "pyramid"',
        'type = "general"\ngimbal_axes = [[0,0,1],[0,0,1],[1,0,0],[0,1,0]]\n'
        "rotor_axes = [[1,0,0],[0,1,0],[0,1,0],[0,0,1]]\nh0 = 2.0",
    )
    p = tmp_path / "g.toml"
    p.write_text(text)
    man = qpsteer.load_maneuver(p)
    np.testing.assert_allclose(man.array.h0, 2.0)


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda s: s.replace("t_end = 2.0\ndt", 't_end = "2"\ndt'), "'t_end'"),
        (lambda s: s.replace("dt = 0.01", "dt = -1.0"), "'dt'"),
        (lambda s: s.replace("hdot = [1.0, 0.0, 0.0]", "hdot = [1.0, 0.0]"), "'segments[0].hdot'"),
        (lambda s: s.replace("t_start = 0.0", "t_start = 3.0"), "'segments[0].t_end'"),
        (lambda s: s.replace('type = "pyramid"', 'type = "cube"'), "'array.type'"),
        (lambda s: s.replace('type = "pyramid"', 'type = "pyramid"\nbeta_deg = 95.0'), "array"),
        (lambda s: "colour = 3\n" + s, "'colour'"),
        (lambda s: s + "\ncolour = 3\n", "'segments[0].colour'"),
        (lambda s: s.replace('type = "pyramid"', 'type = "pyramid"\nskew = 3'), "'array.skew'"),
        (lambda s: s.replace("[[segments]]", "[[segmentz]]"), "'segmentz'"),
        (lambda s: s.replace("hdot = [1.0, 0.0, 0.0]", "direction = [0.0, 0.0, 0.0]"), "direction"),
        (lambda s: s + "\n[laws]\nsr = 3\n", "'laws.sr'"),
        (lambda s: s.replace("dt = 0.01", "dt = 0.01\ntheta0 = [0.0, 0.0]"), "'theta0'"),
        (lambda s: s + "\n[[[", "not valid TOML"),
    ],
)
def test_malformed_files_name_file_and_key(tmp_path, edit, key):
    p = tmp_path / "bad.toml"
    p.write_text(edit(BASE))
    with pytest.raises(ProblemFileError) as info:
        qpsteer.load_maneuver(p)
    msg = str(info.value)
    assert str(p) in msg
    assert key in msg
    assert isinstance(info.value, ValueError)


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(ProblemFileError, match="cannot read"):
        qpsteer.load_maneuver(tmp_path / "none.toml")
    with pytest.raises(UnknownNameError, match="x_axis"):
        qpsteer.load_maneuver("y_axis")


def test_constant_maneuver():
    man = Maneuver.constant([0, 0, 1.0], 2.0)
    np.testing.assert_array_equal(man.hdot(1.0), [0, 0, 1.0])
    assert man.array.n == 4 and man.breakpoints() == []


def test_rate_limit_key(tmp_path):
    p = tmp_path / "limit.toml"
    p.write_text("rate_limit = 1.5\n" + BASE)
    man = qpsteer.load_maneuver(p)
    assert man.rate_limit == 1.5
    # the QP laws' box comes from it; laws without a rate_limit parameter get nothing new
    assert man.params_for("qp-sr") == {"rate_limit": 1.5}
    assert man.params_for("qp-sr+null") == {"rate_limit": 1.5}
    assert man.params_for("sr") == {} and man.params_for("sr+null") == {}
    assert qpsteer.laws.get("qp-sr", **man.params_for("qp-sr")).params()["rate_limit"] == 1.5
    # a [laws.NAME] table that sets its own limit wins
    p.write_text("rate_limit = 1.5\n" + BASE + '\n[laws."qp-sr"]\nrate_limit = 1.8\n')
    assert qpsteer.load_maneuver(p).params_for("qp-sr") == {"rate_limit": 1.8}


def test_rate_limit_defaults_to_2_rad_s(tmp_path):
    p = tmp_path / "plain.toml"
    p.write_text(BASE)
    assert qpsteer.load_maneuver(p).rate_limit == 2.0
    for man in qpsteer.builtin_maneuvers().values():
        assert man.rate_limit == 2.0
        assert man.params_for("qp-sr")["rate_limit"] == 2.0
        assert "rate_limit" not in man.law_params.get("qp-sr", {})  # one fact, one place


@pytest.mark.parametrize("value", ["0.0", "-2.0", "inf", "nan", '"fast"', "true", "[2.0]"])
def test_bad_rate_limit_names_file_and_key(tmp_path, value):
    p = tmp_path / "bad.toml"
    p.write_text(f"rate_limit = {value}\n" + BASE)
    with pytest.raises(ProblemFileError) as info:
        qpsteer.load_maneuver(p)
    assert str(p) in str(info.value) and "'rate_limit'" in str(info.value)


def test_constant_maneuver_rate_limit():
    man = Maneuver.constant([1.0, 0, 0], 1.0, rate_limit=1.2)
    assert man.rate_limit == 1.2 and man.params_for("qp-sr") == {"rate_limit": 1.2}
    assert Maneuver.constant([1.0, 0, 0], 1.0).rate_limit == 2.0
    with pytest.raises(ParameterError):
        Maneuver.constant([1.0, 0, 0], 1.0, rate_limit=0.0)


def _with_array(table: str) -> str:
    return BASE.replace('type = "pyramid"', table)


@pytest.mark.parametrize(
    ("table", "expected"),
    [
        ('type = "pyramid"\nbeta_deg = 60.0\nh0 = 2.0', qpsteer.pyramid(60.0, 2.0)),
        ('type = "cone"\nn = 6\nbeta_deg = 60.0', qpsteer.cone(6, 60.0)),
        ('type = "cone"\nn = 5\nh0 = [1, 2, 3, 4, 5]', qpsteer.cone(5, 54.73, [1, 2, 3, 4, 5])),
        ('type = "roof"', qpsteer.roof(2)),
        ('type = "roof"\npairs = 3\nbeta_deg = 50.0\nh0 = 0.5', qpsteer.roof(3, 50.0, 0.5)),
        ('type = "box"\nh0 = 3.0', qpsteer.box(3.0)),
        (
            'type = "custom"\ngimbal_axes = [[0,0,1],[0,0,1],[1,0,0],[0,1,0]]\n'
            "rotor_axes = [[1,0,0],[0,1,0],[0,1,0],[0,0,1]]\nh0 = [1.0, 2.0, 3.0, 4.0]",
            qpsteer.custom([[0, 0, 1], [0, 0, 1], [1, 0, 0], [0, 1, 0]],
                           [[1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1]], [1.0, 2.0, 3.0, 4.0]),
        ),
    ],
)  # fmt: skip
def test_array_types(tmp_path, table, expected):
    p = tmp_path / "a.toml"
    p.write_text(_with_array(table))
    arr = qpsteer.load_maneuver(p).array
    for got, want in ((arr.gimbal_axes, expected.gimbal_axes), (arr.rotor_axes, expected.rotor_axes)):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(arr.h0, expected.h0)


def test_locked_array_in_a_problem_file(tmp_path):
    text = _with_array('type = "pyramid"\nlocked = [3]\nlocked_angles = [0.5]').replace(
        "dt = 0.01", "dt = 0.01\ntheta0 = [0.1, 0.2, 0.3]"
    )
    p = tmp_path / "l.toml"
    p.write_text(text)
    man = qpsteer.load_maneuver(p)
    assert man.array.n == 3 and man.array.locked == (3,)
    np.testing.assert_array_equal(man.theta0, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(man.array.expand(man.theta0), [0.1, 0.2, 0.3, 0.5])
    np.testing.assert_allclose(
        man.array.momentum(man.theta0), qpsteer.pyramid().momentum([0.1, 0.2, 0.3, 0.5]), atol=1e-15
    )


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ('type = "cone"', "'array.n'"),
        ('type = "cone"\nn = 6.0', "'array.n'"),
        ('type = "cone"\nn = true', "'array.n'"),
        ('type = "cone"\nn = 2', "n must be an int in 3..1000"),
        ('type = "cone"\nn = 9999999999999999999999', "n must be an int in 3..1000"),  # was a MemoryError
        ('type = "cone"\nn = 6\npairs = 2', "'array.pairs'"),
        ('type = "roof"\npairs = 4', "pairs must be an int 2 or 3"),
        ('type = "roof"\nn = 4', "'array.n'"),
        ('type = "box"\nbeta_deg = 80.0', "'array.beta_deg'"),
        ('type = "box"\nh0 = "1"', "'array.h0'"),
        ('type = "custom"\ngimbal_axes = [[0,0,1],[0,0,1],[1,0,0]]', "'array.rotor_axes'"),
        ('type = "pyramid"\nlocked = [3]', "'array.locked_angles'"),
        ('type = "pyramid"\nlocked_angles = [0.0]', "'array.locked'"),
        ('type = "pyramid"\nlocked = [1, 1]\nlocked_angles = [0.0, 0.0]', "'array.locked'"),
        ('type = "pyramid"\nlocked = [4]\nlocked_angles = [0.0]', "'array.locked'"),
        ('type = "pyramid"\nlocked = [0, 1]\nlocked_angles = [0.0, 0.0]', "'array.locked'"),
        ('type = "pyramid"\nlocked = [1.0]\nlocked_angles = [0.0]', "'array.locked'"),
        ('type = "pyramid"\nlocked = 1\nlocked_angles = [0.0]', "'array.locked'"),
        ('type = "pyramid"\nlocked = [1]\nlocked_angles = [0.0, 1.0]', "'array.locked_angles'"),
        ('type = "pyramid"\nlocked = [1]\nlocked_angles = [nan]', "'array.locked_angles'"),
        ('type = "pyramid"\nlocked = [1]\nlocked_angles = [0.0]\n[laws]', "'theta0'"),
    ],
)
def test_bad_array_tables_name_file_and_key(tmp_path, table, key):
    text = _with_array(table)
    if "[laws]" in table:  # a locked array given the whole array's theta0
        text = text.replace("[laws]\n", "").replace("dt = 0.01", "dt = 0.01\ntheta0 = [0.0, 0.0, 0.0, 0.0]")
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ProblemFileError) as info:
        qpsteer.load_maneuver(p)
    assert str(p) in str(info.value)
    assert key in str(info.value)


@pytest.mark.parametrize(
    ("name", "n", "builder"),
    [
        ("six_cmg_cone", 6, lambda: qpsteer.cone(6, 54.73)),
        ("roof", 4, lambda: qpsteer.roof(2, 45.0)),
        ("box", 4, qpsteer.box),
        ("x_axis_failed_cmg", 3, lambda: qpsteer.pyramid().with_locked([3], [0.0])),
    ],
)
def test_shipped_array_problems(name, n, builder):
    man = qpsteer.load_maneuver(name)
    want = builder()
    assert man.array.n == n
    np.testing.assert_array_equal(man.array.gimbal_axes, want.gimbal_axes)
    np.testing.assert_array_equal(man.array.locked_momentum, want.locked_momentum)
    assert man.theta0.shape == (n,)
    # Each starts from zero momentum at a nonsingular state, and its law tables build their laws.
    np.testing.assert_allclose(man.array.momentum(man.theta0), 0.0, atol=1e-15)
    assert man.array.state(man.theta0).m > 0.5
    for law, params in man.law_params.items():
        qpsteer.laws.get(law, **params).rates(man.array, man.theta0, man.hdot(0.0))
    assert "#" in maneuver_path(name).read_text()
