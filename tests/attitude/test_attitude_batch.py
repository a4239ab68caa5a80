"""simulate_attitude_batch: N closed loops in lockstep, each run simulate_attitude's.

The reference is simulate_attitude run by run on the same inputs: the same statuses, messages and
stopping samples; the series to round-off (the batch's momenta and Jacobians are computed for all
runs at once, and the law's rates_batch agrees with rates to 1e-12 per step), or bit for bit where
the batch falls back to running the slews one after the other (a stateful law).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import qpsteer
from qpsteer import pyramid
from qpsteer.attitude import (
    EigenaxisSlew,
    GimbalServo,
    IdealServo,
    MomentReference,
    QuaternionPD,
    Spacecraft,
    quaternion,
    simulate_attitude,
    simulate_attitude_batch,
)
from qpsteer.attitude import batch as batch_module
from qpsteer.attitude.plant import Plant
from qpsteer.errors import InputTypeError, NonFiniteError, ParameterError, ShapeError, TorqueRequestError

SC = Spacecraft(np.diag([80.0, 90.0, 60.0]), pyramid(h0=2.0))
FIELDS = ("t", "q", "q_ref", "omega", "torque_cmd", "torque", "theta", "theta_dot", "h", "hdot",
          "theta_dot_cmd", "theta_dot_null", "m", "k", "lam", "torque_error", "error_angle")  # fmt: skip
FLAGS = ("singular", "fallback", "bound_active", "iterations", "step_status")


def slews(count: int, seed: int = 3) -> list[EigenaxisSlew]:
    rng = np.random.default_rng(seed)
    return [
        EigenaxisSlew(rng.normal(size=3), math.radians(rng.uniform(20, 120)), 0.06, 0.02)
        for _ in range(count)
    ]


def one_by_one(controllers, law, t_end, **kw):  # type: ignore[no-untyped-def]
    rows = {k: kw.pop(k) for k in ("q0", "theta0") if k in kw and np.ndim(kw[k]) == 2}
    return [
        simulate_attitude(SC, law, c, t_end, **kw, **{k: v[i] for k, v in rows.items()})
        for i, c in enumerate(controllers)
    ]


def assert_runs_match(batch, single, rtol: float | None, flags: bool = True) -> None:
    """Run by run: outcome and samples alike; the series equal (rtol None) or to rtol of their size."""
    assert len(batch) == len(single)
    for b, s in zip(batch, single, strict=True):
        assert (b.status, b.message, len(b.t)) == (s.status, s.message, len(s.t))
        assert b.law == s.law and b.controller == s.controller
        for f in FIELDS:
            got, want = getattr(b, f), getattr(s, f)
            if rtol is None:
                np.testing.assert_array_equal(got, want, err_msg=f)
            else:
                like = s.hdot if f == "torque_error" else want  # a round-off residual: hdot's size
                scale = max(float(np.max(np.abs(like))) if like.size else 0.0, 1e-300)
                np.testing.assert_allclose(got, want, rtol=0.0, atol=rtol * scale, err_msg=f)
        for f in FLAGS if flags else ("singular",):
            np.testing.assert_array_equal(getattr(b, f), getattr(s, f), err_msg=f)


@pytest.mark.parametrize("law", ["sr+null", "mp", "gsr"])
def test_each_run_is_simulate_attitude_s_run(law) -> None:
    """Vectorised laws (the compiled kernel, numpy): to 1e-10 of each series' size after 3 s."""
    controllers = slews(5)
    rng = np.random.default_rng(1)
    theta0 = rng.uniform(-1.0, 1.0, (5, 4))
    batch = simulate_attitude_batch(SC, law, controllers, 3.0, theta0=theta0)
    assert all(t.meta["batched"] and t.meta["batch_size"] == 5 for t in batch)
    assert_runs_match(batch, one_by_one(controllers, law, 3.0, theta0=theta0), rtol=1e-10)


def test_runs_that_stop_stop_where_they_stop_alone() -> None:
    """extended-jacobian (its batch loops over rates) stops some slews singular, at their samples."""
    controllers = slews(6, seed=1)
    batch = simulate_attitude_batch(SC, "extended-jacobian", controllers, 4.0)
    single = one_by_one(controllers, "extended-jacobian", 4.0)
    statuses = {t.status for t in single}
    assert statuses == {"singular", "success"}
    assert_runs_match(batch, single, rtol=1e-12)


def test_the_qp_law_s_rates_match_and_its_bookkeeping_is_the_batch_s() -> None:
    """qp-sr+null solves the batch with its batched active set: the same rates, its own iterations."""
    controllers = slews(3)
    batch = simulate_attitude_batch(SC, "qp-sr+null", controllers, 2.0)
    assert_runs_match(batch, one_by_one(controllers, "qp-sr+null", 2.0), rtol=1e-9, flags=False)


def test_an_ideal_servo_and_rows_of_initial_attitudes() -> None:
    controllers = [QuaternionPD(q_ref=quaternion.from_axis_angle([0, 0, 1], 0.3)) for _ in range(3)]
    q0 = np.array([quaternion.from_axis_angle([1, 0, 0], a) for a in (0.0, 0.2, -0.4)])
    kw = {"servo": IdealServo(), "q0": q0, "control_dt": 0.02, "dt": 0.005}
    batch = simulate_attitude_batch(SC, "sr", controllers, 2.0, **kw)
    assert_runs_match(batch, one_by_one(controllers, "sr", 2.0, **kw), rtol=1e-10)
    assert not np.allclose(batch[0].q[0], batch[2].q[0])


def test_a_stateful_law_runs_the_slews_one_after_the_other() -> None:
    controllers = slews(2)
    batch = simulate_attitude_batch(SC, "dsea", controllers, 1.0)
    assert [t.meta["batched"] for t in batch] == [False, False]
    assert_runs_match(batch, one_by_one(controllers, "dsea", 1.0), rtol=None)


class FailsAt(MomentReference):
    """A prescribed moment whose torque raises from ``t_fail`` on."""

    def __init__(self, moment, t_fail: float) -> None:  # type: ignore[no-untyped-def]
        super().__init__(moment)
        self.t_fail = t_fail

    def torque(self, t, q, omega, h, spacecraft):  # type: ignore[no-untyped-def]
        if t >= self.t_fail:
            raise TorqueRequestError(f"no moment at t = {t:g} s")
        return super().torque(t, q, omega, h, spacecraft)


def test_a_failing_controller_ends_its_run_only() -> None:
    controllers = [MomentReference([0.5, 0, 0]), FailsAt([0, 0.5, 0], 0.5), MomentReference([0, 0, -0.5])]
    batch = simulate_attitude_batch(SC, "sr+null", controllers, 1.0)
    single = one_by_one(controllers, "sr+null", 1.0)
    assert [t.status for t in batch] == ["success", "failed", "success"]
    assert isinstance(batch[1].error, TorqueRequestError)
    assert_runs_match(batch, single, rtol=1e-10)
    with pytest.raises(TorqueRequestError):  # at t = 0, as simulate_attitude: the inputs are wrong
        simulate_attitude_batch(SC, "sr+null", [ZERO_MOMENT, FailsAt([0, 0, 1], 0.0)], 1.0)


ZERO_MOMENT = MomentReference([0.0, 0.0, 0.0])


def test_progress_is_reported_to_the_end() -> None:
    seen: list[tuple[float, float]] = []
    simulate_attitude_batch(SC, "sr", slews(2), 1.0, progress=lambda t, end: seen.append((t, end)))
    assert 15 <= len(seen) <= 25
    assert seen[-1] == (1.0, 1.0)
    assert all(a <= b for (a, _), (b, _) in itertools.pairwise(seen))


def test_bad_input_is_named() -> None:
    with pytest.raises(InputTypeError, match=r"sequence of qpsteer\.attitude\.Controller"):
        simulate_attitude_batch(SC, "sr", ZERO_MOMENT, 1.0)
    with pytest.raises(ShapeError, match="at least one"):
        simulate_attitude_batch(SC, "sr", [], 1.0)
    with pytest.raises(InputTypeError, match=r"controllers\[1\]"):
        simulate_attitude_batch(SC, "sr", [ZERO_MOMENT, "sr"], 1.0)
    with pytest.raises(ShapeError, match=r"theta0 must have shape \(4,\) or \(2, 4\)"):
        simulate_attitude_batch(SC, "sr", [ZERO_MOMENT] * 2, 1.0, theta0=np.zeros((3, 4)))
    with pytest.raises(NonFiniteError, match=r"omega0\[1\]"):
        simulate_attitude_batch(SC, "sr", [ZERO_MOMENT] * 2, 1.0, omega0=[[0, 0, 0], [0, np.nan, 0]])
    with pytest.raises(ParameterError, match=r"q0\[0\] must be a unit quaternion"):
        simulate_attitude_batch(SC, "sr", [ZERO_MOMENT] * 2, 1.0, q0=[[2, 0, 0, 0], [1, 0, 0, 0]])
    with pytest.raises(ParameterError, match="progress must be callable"):
        simulate_attitude_batch(SC, "sr", [ZERO_MOMENT], 1.0, progress=3)


def test_a_batch_too_large_to_record_is_refused(monkeypatch) -> None:
    monkeypatch.setattr(batch_module, "MAX_BATCH_VALUES", 10_000)
    with pytest.raises(ParameterError, match="split the controllers into smaller batches"):
        simulate_attitude_batch(SC, "sr", [ZERO_MOMENT] * 3, 1.0)


def test_the_python_plant_steps_rows_as_the_kernel() -> None:
    """Plant.rk4_rows: the kernel's rows and Python's, bit for bit, and a failing row named."""
    native = Plant(SC, GimbalServo(), None)
    python = Plant(SC, GimbalServo(), None)
    python.native = False
    python.rk4 = lambda *a: Plant.rk4(python, *a)  # type: ignore[method-assign]
    assert native.native
    rng = np.random.default_rng(4)
    q = rng.normal(size=(5, 4))
    unit = q / np.linalg.norm(q, axis=1)[:, None]
    x = np.hstack([unit, rng.normal(0, 0.05, (5, 3)), rng.uniform(-3, 3, (5, 8))])
    x[3, :4] = 0.0  # a degenerate quaternion: this row fails, the others step on
    command = rng.uniform(-2, 2, (5, 4))
    (a, errors_a), (b, errors_b) = (p.rk4_rows(0.2, x, command, 0.001, 10) for p in (native, python))
    good = [0, 1, 2, 4]
    np.testing.assert_array_equal(a[good], b[good])
    for r in good:
        np.testing.assert_array_equal(a[r], Plant.rk4(python, 0.2, x[r], command[r], 0.001, 10))
    assert [e is None for e in errors_a] == [True, True, True, False, True]
    assert str(errors_a[3]) == str(errors_b[3]) and "t = 0.201 s" in str(errors_a[3])


def _states(count: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(count, 4))
    return (
        q / np.linalg.norm(q, axis=1)[:, None],
        rng.normal(0, 0.05, (count, 3)),
        rng.normal(0, 2, (count, 3)),
    )


@pytest.mark.parametrize("form", ["inertia", "mrp", "wie"])
@pytest.mark.parametrize("feedforward", [False, True])
def test_the_slews_moments_on_columns_are_each_slew_s_bits(form, feedforward) -> None:
    """EigenaxisSlew.torques: one PD over the rows, each row the slew's torque() to the bit, with full
    gains, errors past 90 degrees (the sign flip) and instants in every part of the profile."""
    rng = np.random.default_rng(9)
    count = 40
    gains = []
    for _ in range(2):
        a = rng.normal(size=(count, 3, 3))
        gains.append(a @ np.swapaxes(a, 1, 2) + np.eye(3))
    controllers = [
        EigenaxisSlew(rng.normal(size=3), rng.uniform(-2, 2), 0.05, 0.01, kp=gains[0][i], kv=gains[1][i],
                      q_start=quaternion.from_axis_angle(rng.normal(size=3), 1.0), t_start=rng.uniform(0, 3),
                      feedforward=feedforward, form=form)
        for i in range(count)
    ]  # fmt: skip
    q, omega, h = _states(count, 2)
    for t in (0.0, 2.0, 7.5, 30.0, 90.0):
        rows = EigenaxisSlew.torques(controllers, t, q, omega, h, SC)
        one = np.array([c.torque(t, q[i], omega[i], h[i], SC) for i, c in enumerate(controllers)])
        np.testing.assert_array_equal(rows, one)
    assert np.any(np.einsum("ij,ij->i", q, np.array([c.reference(30.0) for c in controllers])) < 0)


def test_the_pds_moments_on_columns_and_the_default_loop() -> None:
    q, omega, h = _states(12, 3)
    rng = np.random.default_rng(4)
    pds = [QuaternionPD(rng.uniform(1, 9), rng.uniform(1, 5), q_ref=quaternion.from_axis_angle([1, 2, 3], i))
           for i in range(12)]  # fmt: skip
    limited = [*pds[:6], QuaternionPD(bias=[0.1, 0, 0], max_moment=0.5), *pds[7:]]
    mixed = [*pds[:6], MomentReference([1, 2, 3]), *pds[7:]]
    for group in (pds, limited, mixed):
        rows = type(group[0]).torques(group, 0.5, q, omega, h, SC)
        one = np.array([c.torque(0.5, q[i], omega[i], h[i], SC) for i, c in enumerate(group)])
        np.testing.assert_array_equal(rows, one)
    assert np.linalg.norm(type(limited[0]).torques(limited, 0.5, q, omega, h, SC)[6]) <= 0.5 + 1e-15
    two = [MomentReference([1, 0, 0]), MomentReference([0, 2, 0], t_end=0.1)]
    moments = MomentReference.torques(two, 0.5, q[:2], omega[:2], h[:2], SC)
    np.testing.assert_array_equal(moments, [[1, 0, 0], [0, 0, 0]])


@pytest.mark.parametrize(
    "kw",
    [
        {"dt": 0.02},  # dt > control_dt
        {"t_end": 1.005},  # not a multiple of control_dt
        {"law": "sr-null"},  # unknown law: the name suggested
        {"method": "rk5"},
        {"q0": [2.0, 0.0, 0.0, 0.0]},
        {"theta0": [0.0, 0.0, np.inf, 0.0]},
        {"max_rate": -1.0},
        {"servo": "gimbal"},
    ],
    ids=lambda kw: next(iter(kw)),
)
def test_bad_arguments_raise_as_simulate_attitude_s(kw) -> None:
    """The batch checks its arguments as simulate_attitude does: the same error, the same message."""
    args = {"law": "sr", "t_end": 1.0, **kw}
    law, t_end = args.pop("law"), args.pop("t_end")
    with pytest.raises(Exception) as one:
        simulate_attitude(SC, law, ZERO_MOMENT, t_end, **args)
    with pytest.raises(type(one.value)) as many:
        simulate_attitude_batch(SC, law, [ZERO_MOMENT, ZERO_MOMENT], t_end, **args)
    assert str(many.value) == str(one.value)
    assert isinstance(one.value, qpsteer.errors.QpsteerError)
