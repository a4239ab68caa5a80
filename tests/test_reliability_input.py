"""Input validation of issues 14 and 16: one test per finding, each failing on the code before the fix.

Offline entry points (14.5), magnitudes (14.6, 16.5), raw tracebacks (16.8), silent coercions
(16.9), problem files (16.10) and the command line (16.11).
"""

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import six_cmg_array

import qpsteer
from qpsteer import cli, laws
from qpsteer._validate import H0_MAX, HDOT_MAX_RATIO, check_indices
from qpsteer.errors import (
    GeometryError,
    InputTypeError,
    MagnitudeError,
    NonFiniteError,
    ParameterError,
    ProblemFileError,
    QpsteerError,
    ShapeError,
    SolverError,
    UnknownKeywordError,
)
from qpsteer.maneuvers import MAX_SAMPLES, Maneuver, loads_maneuver
from qpsteer.model.singularity import (
    null_projection,
    singular_direction,
    singularity_measure,
    torque_projection,
)

CLOSED_FORM = ("mp", "sr", "null", "sr+null")
#: The pyramid's elliptic singular state along X (m = 0 to round-off).
SINGULAR = np.array([math.pi / 2, 0.0, -math.pi / 2, 0.0])
PROBLEM = """\
t_end = 1.0
dt = 0.01

[array]
type = "pyramid"

[[segments]]
t_start = 0.0
t_end = 1.0
{segment}
"""


def _problem(segment: str = "hdot = [1.0, 0.0, 0.0]", extra: str = "") -> str:
    return PROBLEM.format(segment=segment) + extra


def _six_cmg_text(h0_line: str = "") -> str:
    """A problem file on the six-CMG array of conftest.py (``h0_line`` added to its array table)."""
    arr = six_cmg_array()
    table = (
        f'type = "general"\ngimbal_axes = {arr.gimbal_axes.tolist()}\n'
        f"rotor_axes = {arr.rotor_axes.tolist()}\n{h0_line}"
    )
    text = _problem().replace('type = "pyramid"', table)
    return text.replace("t_end = 1.0\ndt", f"theta0 = {[0.0] * 6}\nt_end = 1.0\ndt")


def _path(n: int = 5) -> np.ndarray:
    return np.linspace([0.0, 0.0, 0.0], [0.2, 0.0, 0.0], n)


# --- 14.5: the offline entry points validate their input up front -------------------------------


@pytest.mark.parametrize(
    ("h_path", "error"),
    [
        ([["a", "b", "c"]] * 3, InputTypeError),
        ([[0.0, 0.0, 0.0], [1.0, 0.0]], ShapeError),
        ([[0.0, 0.0, 0.0], [True, 0.0, 0.0]], InputTypeError),
        ([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]], NonFiniteError),
    ],
)
def test_solve_ikp_rejects_bad_paths_with_named_errors(h_path, error):
    from qpsteer.offline import solve_ikp, solve_pointwise_ikp

    with pytest.raises(error, match="h_path"):
        solve_ikp(qpsteer.pyramid(), h_path, 0.1)
    with pytest.raises(error, match="h_path"):
        solve_pointwise_ikp(qpsteer.pyramid(), h_path, 0.1)


def test_offline_entry_points_reject_a_missing_array_or_maneuver(tmp_path):
    from qpsteer.offline import ikp_for_maneuver, optimize_maneuver, project_to_constraint, solve_ikp

    with pytest.raises(InputTypeError, match="CMGArray"):
        solve_ikp(None, _path(), 0.1)
    with pytest.raises(InputTypeError, match="CMGArray"):
        project_to_constraint(None, np.zeros(4))
    with pytest.raises(InputTypeError, match="Maneuver"):
        ikp_for_maneuver("x_axis")
    with pytest.raises(InputTypeError, match="Maneuver"):
        optimize_maneuver(None, tmp_path)
    man = Maneuver.constant([0.1, 0.0, 0.0], 0.1, dt=0.05)
    with pytest.raises(UnknownKeywordError, match="rate_limt"):
        ikp_for_maneuver(man, rate_limt=1.0)
    with pytest.raises(ParameterError, match="out_dir"):
        optimize_maneuver(man, "")
    with pytest.raises(ParameterError, match="warm_start"):
        ikp_for_maneuver(man, warm_start=5)
    with pytest.raises(ParameterError, match="n_samples"):
        ikp_for_maneuver(man, n_samples=True)


def test_a_maneuver_with_dt_beyond_t_end_is_rejected_when_built():
    # It used to be built and then divide by zero in ikp_for_maneuver.
    with pytest.raises(ParameterError, match="dt must be <= t_end"):
        Maneuver.constant([0.1, 0.0, 0.0], 0.05, dt=0.1)


@pytest.mark.parametrize(
    ("options", "named"),
    [
        ({"bogus_opt": 1}, "bogus_opt"),
        ({"tol": -1.0}, "tol"),
        ({"max_iter": "ten"}, "max_iter"),
        ({"max_iter": True}, "max_iter"),
        ({"tol": math.nan}, "tol"),
        ({3: 1.0}, "3"),
    ],
)
def test_invalid_solver_options_get_a_named_error_listing_the_problem(options, named):
    from qpsteer.offline import solve_ikp

    with pytest.raises(ParameterError, match="solver_options") as info:
        solve_ikp(qpsteer.pyramid(), _path(), 0.1, initial_guess="zeros", solver_options=options)
    assert named in str(info.value)
    assert "solved()" not in str(info.value)


def test_solver_options_must_be_a_mapping():
    from qpsteer.offline import solve_ikp

    with pytest.raises(InputTypeError, match="solver_options"):
        solve_ikp(qpsteer.pyramid(), _path(), 0.1, initial_guess="zeros", solver_options=[("tol", 1e-6)])


def test_a_failed_solve_is_a_status_on_the_result():
    from qpsteer.offline import solve_ikp

    with pytest.raises(SolverError) as info:
        solve_ikp(qpsteer.pyramid(), _path(), 0.1, initial_guess="zeros", solver_options={"max_iter": 1})
    assert info.value.status == "Maximum_Iterations_Exceeded"
    assert info.value.result is not None and not info.value.result.success
    assert np.all(np.isfinite(info.value.result.theta))


def test_offline_guesses_and_scalars_are_checked():
    from qpsteer.offline import solve_ikp, solve_pointwise_ikp

    arr = qpsteer.pyramid()
    with pytest.raises(InputTypeError, match="initial_guess"):
        solve_ikp(arr, _path(), 0.1, initial_guess={"theta": 0})
    with pytest.raises(ParameterError, match="dt"):
        solve_pointwise_ikp(arr, _path(), "0.1")
    with pytest.raises(ParameterError, match="tol"):
        solve_pointwise_ikp(arr, _path(), 0.1, tol=-1.0)
    with pytest.raises(ParameterError, match="dt"):
        solve_ikp(arr, _path(), True)
    with pytest.raises(ParameterError, match="check_envelope"):
        solve_ikp(arr, _path(), 0.1, check_envelope="yes")


# --- 14.6 / 16.5: magnitudes -----------------------------------------------------------------------


@pytest.mark.parametrize("name", CLOSED_FORM)
def test_closed_form_laws_reject_requests_beyond_the_documented_range(name, pyr):
    law = laws.get(name)
    for theta, hdot in (
        (np.zeros(4), [1e300, 0.0, 0.0]),
        (SINGULAR + 1e-9, [1e299, 1e299, 1e299]),
        (np.zeros(4), [0.0, -1.01 * HDOT_MAX_RATIO, 0.0]),
    ):
        with pytest.raises(MagnitudeError, match="hdot"):
            law.rates(pyr, theta, hdot)


@pytest.mark.parametrize("name", CLOSED_FORM)
@pytest.mark.parametrize("h0", [1e-12, 1.0, 1e12])
def test_closed_form_laws_are_finite_at_both_ends_of_the_range(name, h0):
    arr = qpsteer.pyramid(h0=h0)
    law = laws.get(name)
    top = HDOT_MAX_RATIO * h0
    for theta in (np.zeros(4), SINGULAR, SINGULAR + 1e-9, SINGULAR + 1e-4):
        for hdot in ([top, -top, top], [1e-300, 0.0, 1e-300], [0.0, 0.0, 0.0]):
            step = law.rates(arr, theta, hdot)
            assert np.all(np.isfinite(step.theta_dot)), (theta, hdot)
            assert np.all(np.isfinite(step.torque_error)), (theta, hdot)
            # The error is never larger than the request plus the round-off of J theta_dot.
            round_off = 1e-14 * h0 * float(np.sum(np.abs(step.theta_dot)))
            assert np.max(np.abs(step.torque_error)) <= 2.0 * np.max(np.abs(hdot)) + round_off


@pytest.mark.parametrize("hdot", [[1e-300, -2e-300, 3e-300], [1e11, -2e11, 3e11]])
def test_the_pseudoinverse_keeps_a_relative_torque_error_at_both_ends(hdot, pyr):
    theta = np.array([0.1, 0.2, -0.3, 0.4])
    step = laws.get("mp").rates(pyr, theta, hdot)
    assert np.max(np.abs(step.torque_error)) <= 1e-12 * np.max(np.abs(hdot))
    # With null motion the error is the round-off of J times the (unit-scale) null rates.
    step = laws.get("null").rates(pyr, theta, hdot)
    assert np.max(np.abs(step.torque_error)) <= 1e-12 * np.max(np.abs(hdot)) + 1e-14 * np.sum(
        np.abs(step.null)
    )


def test_a_huge_momentum_path_is_reported_outside_the_envelope():
    from qpsteer.errors import InfeasibleProblemError
    from qpsteer.offline import solve_ikp

    with pytest.raises(InfeasibleProblemError) as info:
        solve_ikp(qpsteer.pyramid(), [[0.0, 0.0, 0.0], [1e308, 1e308, 0.0]], 0.1)
    assert info.value.status == "Outside_Envelope" and "3.266" in str(info.value)


def test_rotor_momentum_outside_the_documented_range_is_rejected():
    for h0 in (1e103, 1.01 * H0_MAX, 1e-13):
        with pytest.raises(MagnitudeError, match="h0"):
            qpsteer.pyramid(h0=h0)
    with pytest.raises(MagnitudeError, match="J entries"):
        singularity_measure(np.full((3, 4), 1e200))


def test_a_huge_direction_in_a_problem_file_is_normalised_without_overflow():
    man = loads_maneuver(_problem("direction = [1e308, 1e308, 0.0]\nmagnitude = 2.0"))
    np.testing.assert_allclose(man.segments[0].hdot, [math.sqrt(2.0), math.sqrt(2.0), 0.0], rtol=1e-15)
    tiny = loads_maneuver(_problem("direction = [0.0, 5e-324, 0.0]"))
    np.testing.assert_array_equal(tiny.segments[0].hdot, [0.0, 1.0, 0.0])


def test_envelope_radius_of_a_huge_direction_is_that_of_its_unit_vector(pyr):
    assert pyr.envelope_radius([1e300, 1e300, 0.0]) == pytest.approx(pyr.envelope_radius([1.0, 1.0, 0.0]))
    assert pyr.envelope_radius([1e300, 1e300, 0.0]) == pytest.approx(3.2661, abs=1e-4)


def test_a_problem_file_request_beyond_the_range_is_rejected_at_load_time():
    with pytest.raises(ProblemFileError, match=r"segments\[0\]\.hdot"):
        loads_maneuver(_problem("hdot = [1e300, 0.0, 0.0]"))
    with pytest.raises(ProblemFileError, match=r"segments\[0\]\.magnitude"):
        loads_maneuver(_problem("direction = [1.0, 0.0, 0.0]\nmagnitude = 1e200"))


# --- 16.8: raw tracebacks become named errors ------------------------------------------------------


def test_a_non_utf8_problem_file_names_the_file(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(_problem().encode("utf-8") + b'\ndescription = "caf\xe9"\n')
    with pytest.raises(ProblemFileError, match="UTF-8") as info:
        qpsteer.load_maneuver(path)
    assert str(path) in str(info.value)


def test_a_deeply_nested_problem_file_is_a_problem_file_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text(_problem() + "note = " + "[" * 5000 + "]" * 5000 + "\n", encoding="utf-8")
    with pytest.raises(ProblemFileError, match="nested too deeply") as info:
        qpsteer.load_maneuver(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("h0", ['"one"', "{ a = 1 }", "[1.0, true, 1.0]"])
def test_a_general_array_h0_that_is_not_numbers_names_the_key(h0):
    with pytest.raises(ProblemFileError, match=r"key 'array\.h0'"):
        loads_maneuver(_six_cmg_text(f"h0 = {h0}"))


@pytest.mark.parametrize(
    ("axes", "error"),
    [
        ([["1", "0", "0"]] * 4, InputTypeError),
        ([[1.0, 0.0, 0.0], [0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], ShapeError),
        ([[1.0, 0.0, 0.0]] * 3 + [[True, False, False]], InputTypeError),
        (None, InputTypeError),
    ],
)
def test_string_or_ragged_axes_are_named_errors(axes, error, pyr):
    with pytest.raises(error, match="gimbal_axes"):
        qpsteer.CMGArray(axes, pyr.rotor_axes)


@pytest.mark.parametrize("name", [*CLOSED_FORM, "qp-sr"])
def test_rates_without_an_array_is_a_named_error(name):
    with pytest.raises(InputTypeError, match="CMGArray"):
        laws.get(name).rates(None, np.zeros(4), [1.0, 0.0, 0.0])


def test_singularity_functions_reject_a_nan_jacobian(pyr):
    J = np.full((3, 4), np.nan)
    with pytest.raises(NonFiniteError, match="J"):
        singular_direction(J)
    with pytest.raises(NonFiniteError, match="J"):
        singularity_measure(J)
    J0 = pyr.jacobian(np.zeros(4))
    with pytest.raises(ShapeError, match="grad_m"):
        null_projection(np.zeros(3), J0)
    with pytest.raises(ShapeError, match="particular"):
        torque_projection(np.zeros(4), np.zeros(3))
    with pytest.raises(NonFiniteError, match="grad_m"):
        torque_projection([np.nan, 0.0, 0.0, 0.0], np.zeros(4))


# --- 16.9: silent coercions are refused ------------------------------------------------------------

BAD_ANGLES = [
    ["0.1", "0.2", "0.3", "0.4"],
    [True, False, True, False],
    [0.5, True, 0.0, 0.0],
    np.array([1, 2, 3, 4], dtype="datetime64[s]"),
    np.zeros(4) + 0j,
    [None, 0.0, 0.0, 0.0],
]


@pytest.mark.parametrize(
    "theta", BAD_ANGLES, ids=["str", "bool", "mixed-bool", "datetime", "complex", "none"]
)
def test_angles_that_are_not_real_numbers_are_refused(theta, pyr):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the ComplexWarning of np.asarray(z, dtype=float) included
        for call in (
            lambda: laws.get("sr+null").rates(pyr, theta, [1.0, 0.0, 0.0]),
            lambda: pyr.state(theta),
            lambda: pyr.momentum(theta),
        ):
            with pytest.raises(InputTypeError, match="theta"):
                call()


@pytest.mark.parametrize("hdot", [["1", "0", "0"], [True, 0.0, 0.0], np.ones(3) * 1j])
def test_torques_that_are_not_real_numbers_are_refused(hdot, pyr):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InputTypeError, match="hdot"):
            laws.get("mp").rates(pyr, np.zeros(4), hdot)
        with pytest.raises(InputTypeError, match="hdot"):
            Maneuver.constant(hdot, 1.0)


def test_scalar_parameters_accept_numpy_numbers_and_refuse_bools_and_strings():
    arr = qpsteer.pyramid(np.float32(54.73), h0=np.int64(2))
    assert arr.h_ref == 2.0
    for bad in ({"h0": "1"}, {"h0": True}, {"beta_deg": True}, {"beta_deg": "54.73"}):
        with pytest.raises(GeometryError):
            qpsteer.pyramid(**bad)
    assert laws.get("sr", k0=np.float32(0.25)).k0 == pytest.approx(0.25)
    for bad in ("0.1", True):
        with pytest.raises(ParameterError, match="k0"):
            laws.get("sr", k0=bad)
    with pytest.raises(ParameterError, match="lam_max"):
        laws.get("null", lam_max="3")
    with pytest.raises(ParameterError, match="t_end"):
        Maneuver.constant([1.0, 0.0, 0.0], True)
    man = Maneuver.constant([1.0, 0.0, 0.0], np.float32(1.0), dt=np.float64(0.5), rate_limit=np.float32(1.5))
    assert (man.t_end, man.dt) == (1.0, 0.5)


def test_solve_ikp_accepts_a_numpy_dt():
    from qpsteer.offline import solve_ikp

    res = solve_ikp(qpsteer.pyramid(), _path(), np.float32(0.1), theta0=np.zeros(4))
    assert res.success and res.dt == pytest.approx(0.1)
    with pytest.raises(InputTypeError, match="CMGArray"):
        res.to_trajectory(None)
    with pytest.raises(ShapeError, match="6 CMGs"):
        res.to_trajectory(six_cmg_array())


def test_locked_indices_helper_refuses_non_integers():
    assert check_indices([2, np.int64(0), 2], "locked", 4) == (0, 2)
    for bad in ([1.5], [1.0], [True], "1", 3, [4], [-1]):
        with pytest.raises(ParameterError, match="locked"):
            check_indices(bad, "locked", 4)


# --- 16.10: problem files name unknown law tables and refuse huge grids ---------------------------


def test_a_misspelled_law_table_names_the_file_and_the_key(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text(_problem(extra='\n[laws."qp_sr"]\nk0 = 0.1\n'), encoding="utf-8")
    with pytest.raises(ProblemFileError, match=r"key 'laws\.qp_sr'") as info:
        qpsteer.load_maneuver(path)
    assert str(path) in str(info.value) and "qp-sr" in str(info.value)


def test_a_grid_beyond_max_samples_is_rejected_at_load_time():
    text = _problem().replace("dt = 0.01", f"dt = {1.0 / (MAX_SAMPLES * 2)}")
    with pytest.raises(ProblemFileError, match="MAX_SAMPLES"):
        loads_maneuver(text)
    with pytest.raises(ParameterError, match="MAX_SAMPLES"):
        Maneuver.constant([1.0, 0.0, 0.0], 1e300)


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + _problem().encode("utf-8"))
    man = qpsteer.load_maneuver(path)
    assert man.t_end == 1.0 and man.segments[0].hdot.tolist() == [1.0, 0.0, 0.0]


# --- 16.11 and 16.8: the command line -------------------------------------------------------------


def _six_cmg_problem(tmp_path: Path) -> Path:
    path = tmp_path / "six.toml"
    path.write_text(_six_cmg_text(), encoding="utf-8")
    return path


def test_cli_bad_input_that_a_law_rejects_exits_2(tmp_path, capsys):
    # The null law needs four CMGs: it used to fail inside the run (exit 1).
    problem = _six_cmg_problem(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["run", str(problem), "--law", "null", "--out", str(out), "--dpi", "10"]) == 2
    err = capsys.readouterr().err
    assert "qpsteer: error:" in err and "4 CMGs" in err and "Traceback" not in err
    assert not out.exists() or not list(out.iterdir())


@pytest.mark.parametrize("dpi", ["0", "-5", "20000", "ten"])
def test_cli_dpi_out_of_range_exits_2(dpi, tmp_path, capsys):
    assert cli.main(["run", "x_axis", "--law", "mp", "--out", str(tmp_path), "--dpi", dpi]) == 2
    assert "--dpi" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("timeout", ["nan", "inf", "-1"])
def test_cli_timeout_must_be_finite(timeout, tmp_path, capsys):
    assert cli.main(["run", "x_axis", "--law", "mp", "--out", str(tmp_path), "--timeout", timeout]) == 2
    assert "--timeout" in capsys.readouterr().err


def test_cli_empty_out_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "x_axis", "--law", "mp", "--out", "", "--dpi", "10"]) == 2
    assert "--out" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_cli_a_selection_with_no_runs_says_so_and_exits_2(tmp_path, capsys):
    argv = ["reproduce", "--laws", "ikp", "--maneuvers", "corner", "--out", str(tmp_path)]
    assert cli.main(argv) == 2
    assert "0 runs" in capsys.readouterr().err


def test_cli_an_output_directory_that_cannot_be_written_exits_2(tmp_path, monkeypatch, capsys):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "summary.csv"))

    monkeypatch.setattr("qpsteer.campaign.write_summary", refuse)
    assert cli.main(["run", "x_axis", "--law", "mp", "--out", str(tmp_path), "--dpi", "10"]) == 2
    err = capsys.readouterr().err
    assert "cannot write" in err and "Permission denied" in err and "Traceback" not in err


def test_cli_a_read_only_output_directory_exits_2_before_running(tmp_path, monkeypatch, capsys):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    ran = []
    monkeypatch.setattr("qpsteer.cli.common.tempfile.TemporaryFile", refuse)
    monkeypatch.setattr("qpsteer.cli.run_single", lambda *a, **k: ran.append(1))
    assert cli.main(["run", "x_axis", "--law", "mp", "--out", str(tmp_path)]) == 2
    assert "cannot write to output directory" in capsys.readouterr().err and not ran


def test_every_new_error_is_a_qpsteer_error_and_a_builtin():
    assert issubclass(InputTypeError, QpsteerError) and issubclass(InputTypeError, TypeError)
    assert issubclass(InputTypeError, ValueError)  # a ShapeError, as the old non-numeric error was
    assert issubclass(MagnitudeError, QpsteerError) and issubclass(MagnitudeError, ValueError)


def test_finite_angles_near_the_float_maximum_are_finite():
    # The finiteness checks summed the entries: 2 x 9e307 overflowed to inf (a NonFiniteError for
    # finite input from as_vector, an overflow RuntimeWarning from CMGArray.momentum).
    arr = qpsteer.pyramid()
    theta = [0.0, 0.0, 8.988465674311579e307, 8.98846567431158e307]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        h = arr.momentum(theta)
        step = qpsteer.laws.get("sr").rates(arr, theta, [0.1, 0.0, 0.0])
    assert np.all(np.isfinite(h)) and np.all(np.isfinite(step.theta_dot))
