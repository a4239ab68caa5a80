"""The rigid plant's RK4 in C (``qpsteer/native/plant.c``) against the Python plant, bit for bit.

``Plant.rk4`` runs the compiled kernel for the rigid plant (massless CMGs) with an ideal or first-order
servo and no external moment; it performs the Python code's operations in the same order, without
fused multiply-add, with the libm cos, sin and sqrt that Python's math module calls, so every step
gives the same bits. Held here on random states, servos and arrays, and on whole closed-loop runs.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest

import qpsteer
from qpsteer import native
from qpsteer.attitude.plant import Plant
from qpsteer.attitude.problem import load_attitude_problem, run_problem
from qpsteer.attitude.servo import ComputedTorqueServo, GimbalServo, IdealServo
from qpsteer.attitude.spacecraft import CMGInertia, Spacecraft
from qpsteer.errors import NonFiniteError

pytestmark = pytest.mark.skipif(native.plant_kernel() is None, reason=f"no plant kernel: {native.status()}")

J_B = np.array([[80.0, 1.5, -2.0], [1.5, 60.0, 0.5], [-2.0, 0.5, 45.0]])
ARRAYS = {
    "pyramid": qpsteer.pyramid(h0=10.0),
    "locked": qpsteer.pyramid(h0=10.0).with_locked([2], [0.7]),
    "cone6": qpsteer.cone(6, h0=5.0),
}
SERVOS = {
    "ideal": IdealServo(2.0),
    "first order": GimbalServo(40.0, 2.0),
    "acceleration limit": GimbalServo(40.0, 2.0, accel_limit=3.0),
    "computed torque": ComputedTorqueServo(25.0, 2.0),
}


@pytest.mark.parametrize("servo", SERVOS, ids=list(SERVOS))
@pytest.mark.parametrize("array", ARRAYS, ids=list(ARRAYS))
def test_the_kernel_s_steps_are_python_s_bits(array, servo) -> None:
    plant = Plant(Spacecraft(J_B, ARRAYS[array]), SERVOS[servo], None)
    assert plant.native
    n = plant.n
    rng = np.random.default_rng(11)
    for _ in range(60):
        q = rng.normal(size=4)
        x = np.concatenate(
            [q / np.linalg.norm(q), rng.normal(0, 0.05, 3), rng.uniform(-3, 3, n), rng.normal(0, 1, n)]
        )
        command = rng.uniform(-2.0, 2.0, n)
        got = plant.rk4(0.3, x, command, 0.001, 10)
        want = Plant.rk4(plant, 0.3, x, command, 0.001, 10)  # the Python code
        np.testing.assert_array_equal(got, want)
        assert not np.shares_memory(got, x)


def test_each_step_s_result_is_its_own_array() -> None:
    """The kernel writes into one buffer per plant: what a call returned is not overwritten by the next."""
    plant = Plant(Spacecraft(J_B, ARRAYS["pyramid"]), GimbalServo(), None)
    assert plant.native
    x = np.r_[1.0, np.zeros(6), 0.1, -0.2, 0.3, 0.0, np.zeros(4)]
    first = plant.rk4(0.0, x, np.full(4, 0.5), 0.001, 10)
    kept = first.copy()
    second = plant.rk4(0.01, first, np.full(4, -1.5), 0.001, 10)
    np.testing.assert_array_equal(first, kept)
    assert not np.shares_memory(first, second)
    assert not np.array_equal(first, second)


def test_whole_closed_loop_runs_are_python_s_bits(monkeypatch) -> None:
    problem = load_attitude_problem("slew_60deg")
    short = replace(problem, t_end=2.0)
    fast = run_problem(short, "sr+null")
    monkeypatch.setattr(Plant, "_setup_native", lambda self, array, servo: None)
    slow = run_problem(short, "sr+null")
    for key in ("q", "omega", "theta", "theta_dot", "torque", "h"):
        np.testing.assert_array_equal(getattr(fast, key), getattr(slow, key), err_msg=key)


def test_the_kernel_covers_only_what_it_computes() -> None:
    sc = Spacecraft(J_B, ARRAYS["pyramid"])
    assert not Plant(sc, GimbalServo(), lambda t: np.zeros(3)).native  # an external moment: Python

    class Odd(GimbalServo):
        def acceleration(self, command, theta_dot):
            return [2.0 * a for a in super().acceleration(command, theta_dot)]

    assert not Plant(sc, Odd(), None).native  # a servo of the caller's: its Python acceleration
    with_inertia = Spacecraft(J_B, ARRAYS["pyramid"], cmg_inertia=CMGInertia.valk())
    assert not Plant(with_inertia, GimbalServo(), None).native  # the multibody plant: Python


def test_a_degenerate_quaternion_fails_as_in_python() -> None:
    plant = Plant(Spacecraft(J_B, ARRAYS["pyramid"]), GimbalServo(), None)
    x = np.concatenate([np.zeros(4), np.zeros(3), np.zeros(4), np.zeros(4)])
    messages = []
    for rk4 in (plant.rk4, lambda *a: Plant.rk4(plant, *a)):
        with pytest.raises(NonFiniteError, match="the attitude quaternion has norm") as info:
            rk4(1.0, x, np.zeros(4), 0.001, 3)
        messages.append(str(info.value))
    assert messages[0] == messages[1] and "t = 1.001 s" in messages[0]
    assert math.isfinite(plant.rk4(0.0, np.r_[1.0, np.zeros(14)], np.zeros(4), 0.001, 2)[0])


@pytest.mark.skipif(shutil.which("nm") is None, reason="no nm (binutils)")
def test_the_kernel_calls_the_libm_functions_python_calls() -> None:
    """cos, sin and sqrt, as math.cos, math.sin and math.sqrt: not a merged sincos, nothing else of libm."""
    listed = subprocess.run(
        [str(shutil.which("nm")), "-D", "--undefined-only", str(native.plant_kernel().path)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert listed.returncode == 0, listed.stderr
    imported = {line.split()[-1].split("@")[0] for line in listed.stdout.splitlines() if line.strip()}
    maths = {"cos", "sin", "sqrt", "sincos", "tan", "exp", "log", "pow", "fma", "atan2", "hypot"}
    assert imported & maths == set(native.PLANT_LIBM_CALLS), sorted(imported & maths)
