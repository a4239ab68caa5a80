"""Defects a fuzz of the whole library found, each reproduced, and the fuzz drivers that found them.

Laws: the extended Jacobian without a request bound (inf and NaN out), masked arrays as inputs (a raw
TypeError), the gradient null motion on an array with no null space (round-off that differs between
the per-step and batched forms). Simulators: a user-written law's invalid Step stored, absurd time
grids (a raw math error). Sweep specs: values that are raw tracebacks. Sweep tables that do not hold
exactly the spec's cases. The fuzz drivers run small here and 20 times larger under
``QPSTEER_FUZZ=slow`` (``tests/conftest.py``).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY_SWEEP, fuzz_examples

import qpsteer
import qpsteer.codegen
import qpsteer.report
import qpsteer.sweep
from qpsteer import laws
from qpsteer.errors import (
    InfeasibleError,
    InputTypeError,
    MagnitudeError,
    NonFiniteError,
    ParameterError,
    ProblemFileError,
    QpsteerError,
    ShapeError,
    StepError,
    SweepIncompleteError,
)
from qpsteer.laws.protocol import SteeringLaw, check_step
from qpsteer.model.atlas import singular_surfaces
from qpsteer.plots.atlas import write_atlas
from qpsteer.sweep import table
from qpsteer.sweep.spec import loads_spec

PYRAMID = qpsteer.pyramid()


# ---- laws -------------------------------------------------------------------------------------


def test_the_extended_jacobian_refuses_a_request_beyond_the_range() -> None:
    law = laws.get("extended-jacobian")
    theta = np.array([-1.7132, -1.1513, 1.8684, 1.1074])
    with pytest.raises(MagnitudeError):
        law.rates(PYRAMID, theta, [1.7e308, 3.0e307, 1.45e308])
    with pytest.raises(MagnitudeError):
        law.rates(PYRAMID, theta, [2e12, 0.0, 0.0])  # the closed-form laws' bound, 1e12 h_ref
    assert np.isfinite(law.rates(PYRAMID, theta, [1e11, 0.0, 0.0]).theta_dot).all()


@pytest.mark.parametrize("name", ["mp", "sr", "sr+null", "qp-sr", "dsea", "extended-jacobian"])
def test_a_masked_array_is_refused_or_taken_as_its_data(name: str) -> None:
    law = laws.get(name)
    masked = np.ma.masked_array(np.zeros(4), mask=[0, 1, 0, 0])
    with pytest.raises(InputTypeError, match="masked array with 1 masked entries"):
        law.rates(PYRAMID, masked, [1.0, 0.0, 0.0])
    with pytest.raises(InputTypeError, match="masked"):
        law.rates(PYRAMID, np.zeros(4), np.ma.masked_array([1.0, 0.0, 0.0], mask=[0, 0, 1]))
    law.reset()
    plain = law.rates(PYRAMID, np.ma.masked_array(np.full(4, 0.1), mask=False), [1.0, 0.0, 0.0])
    law.reset()
    assert np.array_equal(plain.theta_dot, law.rates(PYRAMID, np.full(4, 0.1), [1.0, 0.0, 0.0]).theta_dot)


@pytest.mark.parametrize("name", ["lg", "sr+lg"])
def test_gradient_null_motion_is_exactly_zero_without_a_null_space(name: str) -> None:
    array = PYRAMID.with_locked([3], [0.0])
    rng = np.random.default_rng(7)
    theta, hdot = rng.uniform(-2, 2, (50, 3)), rng.standard_normal((50, 3))
    law = laws.get(name)
    batch = law.rates_batch(array, theta, hdot)
    assert not np.any(batch.null)  # not round-off: zero
    for i in range(50):
        step = law.rates(array, theta[i], hdot[i])
        assert not np.any(step.null)
        np.testing.assert_allclose(step.theta_dot, batch.theta_dot[i], rtol=1e-12, atol=1e-14)


def test_simulate_batch_equals_simulate_for_lg_on_a_failed_pyramid() -> None:
    """The fuzz's symptom: 0.013 rad apart after 1.5 s near singular states; now the same law."""
    array = PYRAMID.with_locked([3], [0.0])
    hdot = np.array([[0.4, -0.2, 0.3]])
    one = qpsteer.simulate(array, "lg", hdot[0], 1.5, 0.01, np.zeros(3), method="sampled")
    many = qpsteer.simulate_batch(array, laws.get("lg"), hdot, 1.5, 0.01, np.zeros((1, 3)))
    np.testing.assert_allclose(many.final_theta[0], one.theta[-1], atol=1e-9)


# ---- simulators -------------------------------------------------------------------------------


class _UserLaw(SteeringLaw):
    """A user-written law that returns ``fault(step)`` from the step ``after`` on."""

    name = "user"

    def __init__(self, fault, after: int = 0) -> None:
        self.fault, self.after, self.calls = fault, after, 0

    def _step(self, array, theta, hdot):
        self.calls += 1
        step = laws.get("sr")._step(array, theta, hdot)
        return self.fault(step) if self.calls > self.after else step


FAULTS = {
    "m inf": lambda s: dataclasses.replace(s, m=float("inf")),
    "torque_error nan": lambda s: dataclasses.replace(s, torque_error=np.array([np.nan, 0.0, 0.0])),
    "theta_dot too short": lambda s: dataclasses.replace(s, theta_dot=s.theta_dot[:3]),
    "theta_dot a list": lambda s: dataclasses.replace(s, theta_dot=s.theta_dot.tolist()),
    "None": lambda s: None,
    "k a string": lambda s: dataclasses.replace(s, k="0"),
}


@pytest.mark.parametrize("fault", list(FAULTS), ids=list(FAULTS))
@pytest.mark.parametrize("method", ["sampled", "continuous"])
def test_a_user_laws_invalid_step_is_a_named_error_never_stored(fault: str, method: str) -> None:
    with pytest.raises(StepError, match="law 'user' returned"):
        qpsteer.simulate(PYRAMID, _UserLaw(FAULTS[fault]), [1.0, 0.0, 0.0], 0.2, 0.01, method=method)
    # after t = 0 the run ends "failed" with what it had, none of it NaN or inf
    traj = qpsteer.simulate(
        PYRAMID, _UserLaw(FAULTS[fault], after=5), [1.0, 0.0, 0.0], 0.2, 0.01, method=method
    )
    assert traj.status == "failed" and "StepError" in traj.message
    for series in (traj.theta, traj.theta_dot, traj.m, traj.torque_error, traj.k):
        assert np.isfinite(series).all()


def test_check_step_passes_a_valid_step_through() -> None:
    step = laws.get("sr+null").rates(PYRAMID, np.zeros(4), [1.0, 0.0, 0.0])
    assert check_step(step, 4, "sr+null") is step
    with pytest.raises(StepError, match="particular is ndarray"):
        check_step(dataclasses.replace(step, particular=np.zeros(5)), 4, "x")


def test_an_absurd_grid_ends_failed_not_in_a_math_error() -> None:
    traj = qpsteer.simulate(PYRAMID, "mp", [3, 0, 0], t_end=1e308, dt=1e307, method="sampled")
    assert traj.status == "failed" and "turns a gimbal by more than" in traj.message
    assert np.isfinite(traj.theta).all()


def test_an_attitude_step_too_small_for_its_control_interval_is_a_parameter_error() -> None:
    from qpsteer.attitude.problem import load_attitude_problem, run_problem

    problem = load_attitude_problem("valk_x_clipped")
    with pytest.raises(ParameterError, match="is more than MAX_STEPS"):
        run_problem(dataclasses.replace(problem, dt=5e-324), laws.get("sr"))


# ---- sweep specs and tables -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (('[initial]\nkind = "zero"', '[initial]\nkind = "random"\ncount = 2\nseed = -1'), "initial.seed"),
        (
            (
                '[initial]\nkind = "zero"',
                '[initial]\nkind = "random"\ncount = 2\nseed = 18446744073709551616',
            ),
            "initial.seed",
        ),
        (("[laws.mp]", "[laws.mp]\n[laws.sr]\nk0 = 1979-05-27T07:32:00Z"), "laws.sr.k0"),
        (("[laws.mp]", "[laws.mp]\n[laws.sr]\nk0 = 07:32:00"), "laws.sr.k0"),
        (("[laws.mp]", "[laws.mp]\n[laws.sr]\nk0 = {a = 1}"), "laws.sr.k0"),
    ],
)
def test_spec_values_that_were_raw_tracebacks_are_named(edit: tuple[str, str], key: str) -> None:
    text = TINY_SWEEP.replace(*edit)
    assert text != TINY_SWEEP
    with pytest.raises(ProblemFileError, match=f"key '{key}'"):
        loads_spec(text, "spec.toml")


def test_a_table_without_every_case_is_not_written(tmp_path: Path) -> None:
    spec = loads_spec(TINY_SWEEP, "tiny.toml", "tiny")
    qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, batch_size=6, progress=False, figures=False)
    chunks = sorted((tmp_path / "chunks").glob("part-*.parquet"))
    chunks[1].unlink()  # as if a chunk were lost after the cases were counted
    (tmp_path / table.TABLE).unlink()
    with pytest.raises(SweepIncompleteError, match=r"holds 18 of the spec's 24 cases \(6 missing"):
        table.assemble(tmp_path, spec)
    assert not (tmp_path / table.TABLE).exists()
    again = qpsteer.sweep.run_sweep(
        spec, out=tmp_path, workers=1, batch_size=6, progress=False, figures=False
    )
    assert again.computed == 6 and again.table.column("case").to_pylist() == list(range(24))


def test_a_chunk_with_cases_outside_the_spec_is_recomputed(tmp_path: Path) -> None:
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    spec = loads_spec(TINY_SWEEP, "tiny.toml", "tiny")
    qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, batch_size=6, progress=False, figures=False)
    path = sorted((tmp_path / "chunks").glob("part-*.parquet"))[-1]
    rows = pq.read_table(path)
    shifted = rows.set_column(0, "case", pc.add(rows.column("case"), 100))
    pq.write_table(shifted, path)  # the metadata is kept, the name still says cases 18..23
    warnings: list[str] = []
    done = table.done_cases(tmp_path, spec, warnings.append)
    assert len(done) == 18 and any("its cases are computed again" in w for w in warnings)


# ---- the fuzz drivers -------------------------------------------------------------------------


def _fuzz_requests(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """``count`` finite requests from 1e-3 N m to the float maximum (|entry| <= 1.7e308 < 1.797e308:
    a normal deviate times 1e308 could overflow to inf, which is not a request)."""
    scales = 10.0 ** rng.uniform(-3, 308, count)
    requests = [rng.uniform(-1.7, 1.7, 3) * s for s in scales]
    assert all(np.isfinite(r).all() for r in requests)
    return requests


@pytest.mark.parametrize("name", laws.available())
def test_fuzz_every_law_returns_finite_rates_or_a_named_error(name: str) -> None:
    """Random states and requests up to the float maximum: finite rates, or MagnitudeError."""
    count = fuzz_examples(25)
    rng = np.random.default_rng(zlib.crc32(name.encode()))  # the same states in every process
    law = laws.get(name)
    for hdot in _fuzz_requests(rng, count):
        theta = rng.uniform(-np.pi, np.pi, 4)
        try:
            step = law.rates(PYRAMID, theta, hdot)
        except MagnitudeError:
            assert np.max(np.abs(hdot)) > 1e12 * PYRAMID.h_ref
            continue
        check_step(step, 4, name)  # every field finite, the right shapes
        law.reset()


def test_fuzz_odd_array_types_are_refused_with_a_named_error() -> None:
    law = laws.get("sr")
    odd = [
        np.ma.masked_array(np.zeros(4), mask=[1, 0, 0, 0]),
        np.zeros(4, dtype=complex),
        np.array(["0"] * 4),
        np.zeros(4, dtype="datetime64[s]"),
    ]
    for theta in odd:
        with pytest.raises((InputTypeError, ValueError)) as info:
            law.rates(PYRAMID, theta, [1.0, 0.0, 0.0])
        assert type(info.value).__module__ == "qpsteer.errors", type(info.value)


#: Values each law parameter is fuzzed with: wrong types, non-finite, signs, and magnitudes at the
#: ends of the float range (1e308 found DSEA's NaN rates and o-DSR's LinAlgError).
_ODD_PARAMETERS = [None, "x", float("nan"), float("inf"), -1.0, 0.0, 1e308, 1e-320, True, [], complex(1, 1)]


@pytest.mark.filterwarnings("error::RuntimeWarning")  # no overflow inside the law either
@pytest.mark.parametrize("name", laws.available())
def test_fuzz_every_law_parameter_is_refused_by_name_or_gives_finite_rates(name: str) -> None:
    """Each parameter set to each odd value: a named error when the law is built, or finite rates."""
    states = [
        (np.zeros(4), np.array([0.3, 0.2, 0.1])),
        (np.array([0.5, -1.0, 2.0, 0.1]), np.array([1.0, 0.0, 0.0])),
        (np.array([-np.pi / 2, 0.0, np.pi / 2, 0.0]), np.array([2.0, 0.0, 0.0])),
    ]
    for key in laws.parameters(name):
        for value in _ODD_PARAMETERS:
            try:
                law = laws.get(name, **{key: value})
            except QpsteerError:
                continue
            for theta, hdot in states:
                try:
                    step = law.rates(PYRAMID, theta, hdot)
                except QpsteerError:
                    continue
                check_step(step, 4, f"{name}({key}={value!r})")  # every field finite, the right shapes


@pytest.mark.parametrize(
    "write",
    [
        lambda out: qpsteer.simulate(PYRAMID, "sr", [1.0, 0.0, 0.0], t_end=0.02).to_csv(out),
        lambda out: qpsteer.simulate(PYRAMID, "sr", [1.0, 0.0, 0.0], t_end=0.02).to_npz(out),
        lambda out: qpsteer.simulate_batch(PYRAMID, "sr", np.ones((2, 3)), t_end=0.02).to_npz(out),
        lambda out: qpsteer.sweep.run_sweep(loads_spec(TINY_SWEEP, "tiny.toml"), out=out, progress=False),
        lambda out: qpsteer.codegen.generate(laws.get("sr"), PYRAMID, out),
        lambda out: write_atlas(singular_surfaces(PYRAMID, 20), out),
        lambda out: qpsteer.report.output_dir(out),
    ],
    ids=["to_csv", "to_npz", "batch.to_npz", "run_sweep", "codegen.generate", "write_atlas", "output_dir"],
)
def test_a_path_that_is_no_path_is_a_named_error(write, tmp_path: Path, monkeypatch) -> None:
    # Path(3) raised a bare TypeError ("expected str, bytes or os.PathLike object, not int")
    monkeypatch.chdir(tmp_path)  # an empty path would have written here
    for bad in (3, float("nan"), ["out"]):
        with pytest.raises(InputTypeError, match=r"must be a path \(a str or a pathlib\.Path\)"):
            write(bad)
    with pytest.raises(ParameterError, match="must be a non-empty path"):
        write("")
    assert not any(tmp_path.iterdir())


# ---- integrator tolerances --------------------------------------------------------------------


@pytest.mark.parametrize("atol", [1e-320, 1e-200, 1e-101])
def test_an_absolute_tolerance_below_the_floor_is_refused(atol: float) -> None:
    # Before: the run ended "failed" ("Required step size is less than spacing") with numpy's
    # overflow warnings from scipy's error norm, which divides by atol and squares the quotients.
    from qpsteer._validate import ATOL_MIN

    with pytest.raises(ParameterError, match=f"atol must be at least {ATOL_MIN:g} rad"):
        qpsteer.simulate(PYRAMID, "sr", [0.5, 0.0, 0.0], 0.2, atol=atol)
    from measures import valk_spacecraft

    from qpsteer.attitude import MomentReference, simulate_attitude

    with pytest.raises(ParameterError, match="atol must be at least"):
        simulate_attitude(
            valk_spacecraft(), "sr", MomentReference([-1.0, 0.0, 0.0]), 0.1, method="RK45", atol=atol
        )


@pytest.mark.parametrize("rtol", [1e-320, 1e-16, 2.2e-14])
def test_a_relative_tolerance_below_scipys_floor_is_refused(rtol: float) -> None:
    # Before: scipy raised it to 100 eps with a UserWarning from inside solve_ivp.
    with pytest.raises(ParameterError, match=r"rtol must be at least 2\.22e-14"):
        qpsteer.simulate(PYRAMID, "sr", [0.5, 0.0, 0.0], 0.2, rtol=rtol)


def test_the_tolerance_floors_themselves_run_cleanly() -> None:
    from qpsteer._validate import ATOL_MIN, RTOL_MIN

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        traj = qpsteer.simulate(PYRAMID, "sr", [0.5, 0.0, 0.0], 0.2, rtol=RTOL_MIN, atol=ATOL_MIN)
    assert traj.success and np.all(np.isfinite(traj.theta))


#: Odd values for a numeric keyword: zero, negative, denormal, huge, non-finite, bool, string, None,
#: a numpy float32, an int beyond 2**64, a list, a tiny positive.
_ODD_NUMBERS = [0, -1, 1e-320, 1e308, math.nan, math.inf, -math.inf, True, "1", None, np.float32(0.5), 2**70,
                [1.0], 1e-9]  # fmt: skip


def _finite_or_named(call, *args, **kwargs) -> None:
    try:
        out = call(*args, **kwargs)
    except QpsteerError:
        return
    for name in ("theta", "theta_dot", "h", "final_theta", "final_h"):
        value = getattr(out, name, None)
        if value is not None:
            assert np.all(np.isfinite(value)), name


@pytest.mark.parametrize(
    "target", ["simulate sampled", "simulate continuous", "simulate_batch"], ids=lambda t: t.replace(" ", "-")
)
@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.filterwarnings("error::UserWarning")
def test_fuzz_the_simulators_numeric_keywords(target: str) -> None:
    # The driver that found the tolerance floors above: each keyword set to each odd value gives a
    # named error or finite samples, without a warning from numpy or scipy.
    keywords = {
        "simulate sampled": ["t_end", "dt", "max_rate"],
        "simulate continuous": ["t_end", "dt", "max_rate", "rtol", "atol"],
        "simulate_batch": ["t_end", "dt", "rate_limit", "m_threshold", "max_rate"],
    }[target]
    for key in keywords:
        for value in _ODD_NUMBERS:
            kw = {"t_end": 0.2, "dt": 0.01, key: value}
            if target == "simulate_batch":
                hdots = np.array([[0.5, 0.0, 0.0], [0.0, 0.3, 0.0]])
                _finite_or_named(qpsteer.simulate_batch, PYRAMID, "sr", hdots, **kw)
            else:
                method = target.split()[1]
                _finite_or_named(qpsteer.simulate, PYRAMID, "sr", [0.5, 0.0, 0.0], method=method, **kw)


# ---- the attitude loop ------------------------------------------------------------------------


def _valk():
    from measures import valk_spacecraft

    return valk_spacecraft()


@pytest.mark.parametrize("inertia", [[1e308] * 3, np.diag([1e13, 1.0, 1.0]), [1e-320] * 3, [1.0, 1.0, 1e-10]])
@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_a_body_inertia_outside_its_range_is_refused(inertia) -> None:
    # Before: 1e308 overflowed in numpy (J + J^T); 1e-320 passed, with an infinite inverse.
    from qpsteer.attitude import Spacecraft

    with pytest.raises(ParameterError, match=r"principal moments must lie in \[1e-09, 1e\+12\] kg m\^2"):
        Spacecraft(inertia, PYRAMID)


@pytest.mark.parametrize(
    "field", ["gimbal_spin", "gimbal_transverse", "gimbal_axis", "wheel_spin", "wheel_transverse"]
)
def test_a_cmg_inertia_above_the_range_is_refused(field: str) -> None:
    # Before: 1e308 gave a trajectory of inf and NaN torques, "success".
    from qpsteer.attitude import CMGInertia

    with pytest.raises(ParameterError, match=f"{field} must be at most 1e\\+12 kg m\\^2"):
        CMGInertia(**{field: 1e308})
    CMGInertia(**{field: 1e12})  # the bound itself is valid


@pytest.mark.parametrize("method", ["rk4", "RK45"])
def test_a_gimbal_that_overflows_within_a_step_ends_the_run_failed(method: str) -> None:
    # A gimbal inertia of 1e-320 kg m^2 under the torque-loop servo: its acceleration overflows
    # within the first step. Before: math.cos raised a bare "math domain error" out of simulate_attitude.
    from qpsteer.attitude import CMGInertia, MomentReference, Spacecraft, simulate_attitude

    sc = _valk()
    body = Spacecraft(sc.inertia, sc.array, CMGInertia(wheel_transverse=1e-320))
    traj = simulate_attitude(body, "sr", MomentReference([-1.0, 0.0, 0.0]), 0.05, method=method)
    assert traj.status == "failed" and "the plant's state became non-finite within the step" in traj.message
    assert np.all(np.isfinite(traj.theta)) and np.all(np.isfinite(traj.torque))


def test_an_external_moments_own_value_error_is_not_renamed() -> None:
    from qpsteer.attitude import MomentReference, simulate_attitude

    def moment(t: float):
        if t > 0.02:
            raise ValueError("the user's own error")
        return [0.0, 0.0, 0.0]

    try:
        traj = simulate_attitude(
            _valk(), "sr", MomentReference([-1.0, 0.0, 0.0]), 0.05, external_moment=moment
        )
    except QpsteerError as exc:  # as a named error, with the user's exception as its cause
        assert "the user's own error" in str(exc) or "the user's own error" in str(exc.__cause__)
    except ValueError as exc:
        assert str(exc) == "the user's own error"
    else:
        assert "non-finite" not in traj.message


#: Each keyword of simulate_attitude and each constructor argument of its parts, set to each odd value.
_ATTITUDE_KEYWORDS = [
    "t_end",
    "control_dt",
    "dt",
    "max_rate",
    "q0",
    "omega0",
    "theta0",
    "theta_dot0",
    "method",
]
_ODD_VALUES = [*_ODD_NUMBERS, [math.nan] * 3, [1e308] * 3, [[1.0, 2.0], [3.0]]]


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_fuzz_the_attitude_loops_inputs() -> None:
    from qpsteer.attitude import (
        CMGInertia,
        ComputedTorqueServo,
        GimbalServo,
        MomentReference,
        QuaternionPD,
        Spacecraft,
        simulate_attitude,
    )

    sc = _valk()
    base = {"t_end": 0.05, "control_dt": 0.01, "dt": 0.001}
    checked = 0

    def run(body=sc, controller=None, **kw):
        nonlocal checked
        checked += 1
        try:
            out = simulate_attitude(
                body, "sr", controller or MomentReference([-1.0, 0.0, 0.0]), **{**base, **kw}
            )
        except QpsteerError:
            return
        for name in ("q", "omega", "theta", "theta_dot", "h", "torque", "error_angle"):
            assert np.all(np.isfinite(getattr(out, name))), name

    for key in _ATTITUDE_KEYWORDS:
        for value in _ODD_VALUES:
            run(**{key: value})
    parts = {
        QuaternionPD: ["kp", "kv", "q_ref", "max_moment", "bias"],
        GimbalServo: ["bandwidth", "rate_limit", "accel_limit"],
        ComputedTorqueServo: ["bandwidth", "rate_limit", "accel_limit"],
        CMGInertia: ["gimbal_spin", "gimbal_transverse", "gimbal_axis", "wheel_spin", "wheel_transverse"],
    }
    for cls, keys in parts.items():
        for key in keys:
            for value in _ODD_VALUES:
                try:
                    part = cls(**{key: value})
                    body = Spacecraft(sc.inertia, sc.array, part) if cls is CMGInertia else sc
                except QpsteerError:
                    continue
                if cls is QuaternionPD:
                    run(controller=part)
                elif cls is CMGInertia:
                    run(body=body, servo=ComputedTorqueServo())
                else:
                    run(servo=part)
    assert checked > 200


# ---- results files read back (qpsteer report, Trajectory.from_npz) ----------------------------


@pytest.fixture(scope="module")
def trajectory_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("traj") / "x_axis_sr.npz"
    qpsteer.simulate(PYRAMID, "sr", [0.5, 0.0, 0.0], 0.3).to_npz(path)
    return path


def _edited(path: Path, out: Path, **changes) -> Path:
    data = dict(np.load(path, allow_pickle=False))
    data.update(changes)
    np.savez(out, **{k: v for k, v in data.items() if v is not None})
    return out


@pytest.mark.parametrize(
    "damage",
    ["truncated", "not a zip", "pickled", "no theta", "theta 1-D", "m too short", "t empty", "t of strings"],
)
def test_a_damaged_trajectory_file_is_a_named_error(
    damage: str, trajectory_file: Path, tmp_path: Path
) -> None:
    # Before: zipfile's BadZipFile, numpy's pickle ValueError or a KeyError escaped from_npz (and
    # `qpsteer report`), and a theta of the wrong shape gave a report of garbage.
    out = tmp_path / "bad.npz"
    if damage == "truncated":
        out.write_bytes(trajectory_file.read_bytes()[:300])
    elif damage == "not a zip":
        out.write_text("hello")
    elif damage == "pickled":
        np.savez(out, **dict(np.load(trajectory_file)), extra=np.array([{"a": 1}], dtype=object))
    else:
        n = int(np.load(trajectory_file)["t"].size)
        changes = {
            "no theta": {"theta": None},
            "theta 1-D": {"theta": np.zeros(3)},
            "m too short": {"m": np.zeros(n - 1)},
            "t empty": {"t": np.zeros(0)},
            "t of strings": {"t": np.array(["a"] * n)},
        }[damage]
        _edited(trajectory_file, out, **changes)
    with pytest.raises(ParameterError, match=str(out)):
        qpsteer.Trajectory.from_npz(out)


def test_a_trajectory_file_reads_back_whole(trajectory_file: Path) -> None:
    traj = qpsteer.Trajectory.from_npz(trajectory_file)
    assert traj.success and traj.theta.shape == (traj.t.size, 4)


def test_fuzz_truncated_and_flipped_trajectory_files(trajectory_file: Path, tmp_path: Path) -> None:
    # Every cut and every flipped byte gives a Trajectory or a ParameterError, nothing else.
    data = trajectory_file.read_bytes()
    rng = np.random.default_rng(5)
    out = tmp_path / "fuzz.npz"
    for i in range(fuzz_examples(40)):
        blob = bytearray(data[: int(rng.integers(0, len(data)))] if i % 2 else data)
        if i % 2 == 0:
            for at in rng.integers(0, len(blob), size=3):
                blob[at] ^= 0xFF
        out.write_bytes(bytes(blob))
        try:
            qpsteer.Trajectory.from_npz(out)
        except ParameterError:
            pass


@pytest.mark.parametrize("damage", ["truncated", "no kind"])
def test_a_damaged_atlas_file_is_a_named_error_in_the_report(damage: str, tmp_path: Path, capsys) -> None:
    from qpsteer import cli

    folder = tmp_path / "atlas"
    assert (
        cli.main(["atlas", "--directions", "20", "--out", str(folder), "-q", "--no-report", "--dpi", "20"])
        == 0
    )
    if damage == "truncated":
        (folder / "atlas.npz").write_bytes((folder / "atlas.npz").read_bytes()[:400])
    else:
        np.savez(folder / "atlas.npz", points=np.zeros((3, 3)))
    assert cli.main(["report", str(folder), "-q"]) == 2
    err = capsys.readouterr().err
    assert "atlas.npz" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "damage", ["truncated table", "other table", "table missing a column", "bad manifest", "list manifest"]
)
def test_a_damaged_sweep_folder_is_a_named_error_in_the_report(damage: str, tmp_path: Path, capsys) -> None:
    # Before: pyarrow's ArrowInvalid or KeyError, or json's JSONDecodeError, escaped `qpsteer report`.
    import pyarrow as pa
    import pyarrow.parquet as pq

    from qpsteer import cli

    folder = tmp_path / "sweep"
    spec = loads_spec(TINY_SWEEP, "tiny.toml", "tiny")
    qpsteer.sweep.run_sweep(spec, out=folder, workers=1, progress=False, figures=False, report=False)
    table = folder / "sweep.parquet"
    if damage == "truncated table":
        table.write_bytes(table.read_bytes()[:400])
    elif damage == "other table":
        pq.write_table(pa.table({"x": [1, 2]}), table)
    elif damage == "table missing a column":
        pq.write_table(pq.read_table(table).drop(["group"]), table)
    else:
        (folder / "sweep.json").write_text("{bad" if damage == "bad manifest" else "[1, 2]")
    spec_file = tmp_path / "tiny.toml"
    spec_file.write_text(TINY_SWEEP)
    rc = cli.main(["report", str(folder), "-q", "--spec", str(spec_file)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert ("sweep.parquet" in err) if "table" in damage else ("sweep.json" in err)


# ---- the offline problem's size ---------------------------------------------------------------


def test_an_offline_problem_beyond_max_ikp_samples_is_refused_before_memory_runs_out(capsys) -> None:
    # Before: `qpsteer optimize x_axis --samples 1000000000` allocated the momentum path (24 GB)
    # and the kernel killed the process.
    from qpsteer import cli
    from qpsteer.maneuvers import MAX_IKP_SAMPLES
    from qpsteer.offline.ikp import check_path, momentum_path

    man = qpsteer.builtin_maneuvers()["x_axis"]
    for n in (MAX_IKP_SAMPLES + 1, 10**9):
        with pytest.raises(ParameterError, match="MAX_IKP_SAMPLES = 100,000"):
            momentum_path(man, n)
    assert momentum_path(man, 3)[1].shape == (3, 3)
    with pytest.raises(ParameterError, match="at most MAX_IKP_SAMPLES"):
        check_path(np.zeros((MAX_IKP_SAMPLES + 1, 3)), 0.01)
    assert cli.main(["optimize", "x_axis", "--samples", "1000000000", "--out", "unused", "-q"]) == 2
    assert "--samples must be an integer from 2 to 100,000" in capsys.readouterr().err


# ---- a backend called directly (qpsteer.qp.make_backend(name).solve) ---------------------------

_I4 = np.eye(4)
#: Problems ``Backend.solve`` must refuse by name before any solver sees them.
_REFUSED = {
    "P of the wrong shape": ((np.eye(3), np.ones(4), -np.ones(4), np.ones(4)), ShapeError),
    "no variables": ((np.zeros((0, 0)), np.zeros(0), np.zeros(0), np.zeros(0)), ShapeError),
    "NaN in P": ((_I4 * np.nan, np.ones(4), -np.ones(4), np.ones(4)), NonFiniteError),
    "NaN in q": ((_I4, np.full(4, np.nan), -np.ones(4), np.ones(4)), NonFiniteError),
    "inf in q": ((_I4, np.full(4, np.inf), -np.ones(4), np.ones(4)), NonFiniteError),
    "lb > ub": ((_I4, np.ones(4), np.ones(4), -np.ones(4)), InfeasibleError),
    "strings": (([["a"] * 4] * 4, np.ones(4), -np.ones(4), np.ones(4)), InputTypeError),
}
#: Odd problems it must solve or report as failed, with finite rates when it says it solved.
_ODD = {
    "lists": (_I4.tolist(), [1.0] * 4, [-1.0] * 4, [1.0] * 4),
    "ints": (np.eye(4, dtype=int), np.ones(4, dtype=int), -np.ones(4, dtype=int), np.ones(4, dtype=int)),
    "not symmetric": (np.triu(np.ones((4, 4))) + _I4, np.ones(4), -np.ones(4), np.ones(4)),
    "indefinite": (-_I4, np.ones(4), -np.ones(4), np.ones(4)),
    "no bounds": (_I4, np.ones(4), np.full(4, -np.inf), np.full(4, np.inf)),
    "huge": (_I4 * 1e300, np.ones(4) * 1e300, -np.ones(4), np.ones(4)),
    "tiny": (_I4 * 1e-300, np.ones(4), -np.ones(4), np.ones(4)),
    "zero width": (_I4, np.ones(4), np.zeros(4), np.zeros(4)),
}


@pytest.mark.filterwarnings("ignore:OSQP exited with status")  # qpsolvers' warning for "indefinite"
@pytest.mark.filterwarnings("ignore:Clarabel.rs terminated")
@pytest.mark.parametrize("solver", qpsteer.qp.available_solvers())
def test_a_backend_called_directly_checks_its_problem(solver: str) -> None:
    # Before: PIQP (through qpsolvers) crashed the process with a segmentation fault on a P of
    # the wrong shape; the others raised IndexError, AttributeError on lists, DAQP's buffer
    # ValueError on ints, OSQPException, or said "solved" with NaN rates.
    from qpsteer.qp import make_backend

    for name, (args, error) in _REFUSED.items():
        with pytest.raises(error):
            make_backend(solver).solve(*args)
            pytest.fail(f"{solver} took a problem with {name}")
    for name, args in _ODD.items():
        result = make_backend(solver).solve(*args)
        if result.success:
            assert np.asarray(result.x).shape == (4,) and np.all(np.isfinite(result.x)), name
    with pytest.raises(ShapeError, match="x0"):
        make_backend(solver).solve(_I4, np.ones(4), -np.ones(4), np.ones(4), x0=[0.0, 0.0])
