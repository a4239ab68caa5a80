"""qpsteer's generated C as a Basilisk C++ module (:mod:`qpsteer.basilisk.native`), built and flown.

Needs Basilisk and bsk-sdk (the ``basilisk-native`` extra), CMake and a C++ compiler; the two
builds take about a minute on 2 cores. CI runs this file in its Basilisk environment
(``.ci/run``, ``QPSTEER_REQUIRE_BASILISK=1``: missing pieces fail instead of skipping).
"""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

import qpsteer
from qpsteer import laws

if os.environ.get("QPSTEER_REQUIRE_BASILISK") == "1":  # CI's Basilisk environment: missing pieces fail
    import Basilisk  # noqa: F401
    import bsk_sdk  # noqa: F401
else:
    pytest.importorskip(
        "Basilisk", reason="Basilisk (pip install 'qpsteer[basilisk-native]') is not installed"
    )
    pytest.importorskip("bsk_sdk", reason="bsk-sdk (pip install 'qpsteer[basilisk-native]') is not installed")

from Basilisk.architecture import bskLogging
from basilisk_messages import subscribe_messages

from qpsteer.basilisk import CMGSteering
from qpsteer.basilisk.chain import fly_chain
from qpsteer.basilisk.native import build_steering, load_steering, native_steering_class
from qpsteer.basilisk.steering import HISTORY
from qpsteer.errors import LockedGimbalError, ParameterError, UnknownNameError

pytestmark = pytest.mark.slow
REQUIRED = os.environ.get("QPSTEER_REQUIRE_BASILISK") == "1"

ARRAY = qpsteer.pyramid(54.73, 10.0)
LOCKED = ARRAY.with_locked([2], [0.5])
THETA = np.array([0.1, 0.2, -0.3, 0.4])


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Two modules: ``sr`` with its single-failure variants, ``qp-sr`` on an array with a locked gimbal."""
    if shutil.which("cmake") is None and not REQUIRED:
        pytest.skip("CMake is not on the PATH")
    root = tmp_path_factory.mktemp("native")
    sr = build_steering("sr", ARRAY, root / "sr", module="qpsteerTestSr", failures="single")
    qp = build_steering("qp-sr", LOCKED, root / "qp", module="qpsteerTestQp")
    return {"sr": sr, "qp": qp}


def _step(module, tau, omega=(0.01, 0.02, -0.03), angles=THETA, nanos=0):
    keep = subscribe_messages(module, tau, omega, angles)
    module.UpdateState(nanos)
    assert keep
    return np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])


@pytest.mark.parametrize("gyroscopic", ["cancel", "none"])
@pytest.mark.parametrize("scale", [1.0, 40.0])  # 40 N m: clipped to 2 rad/s
def test_one_update_is_the_python_module_s_and_the_law_s(built, gyroscopic, scale):
    native = load_steering(built["sr"], gyroscopic=gyroscopic)
    python = CMGSteering(ARRAY, "sr", gyroscopic=gyroscopic)
    tau, omega = scale * np.array([1.0, -0.5, 0.2]), np.array([0.01, 0.02, -0.03])
    native.Reset(0)
    python.Reset(0)
    got, ref = _step(native, tau, omega), _step(python, tau, omega)
    hdot = -tau - (np.cross(omega, ARRAY.momentum(THETA)) if gyroscopic == "cancel" else 0.0)
    expected = np.clip(laws.get("sr").rates(ARRAY, THETA, hdot).theta_dot, -2.0, 2.0)
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-15)
    assert (np.max(np.abs(got)) == 2.0) == (scale > 1.0)
    step, law = native.last_step, python.last_step
    assert not step.failed and step.status == 0
    np.testing.assert_allclose([step.m, step.k], [law.m, law.k], rtol=1e-13)
    np.testing.assert_allclose(step.torque_error, law.torque_error, rtol=1e-12, atol=1e-14)


def test_a_chain_flies_the_python_module_s_trajectory(built):
    """Basilisk's own chain (nav, steering, servo, spacecraft): the native module flies CMGSteering's run."""
    runs = {}
    for name, module in (("python", CMGSteering(ARRAY, "sr")), ("native", load_steering(built["sr"]))):
        runs[name] = fly_chain(ARRAY, module, [4.0, -1.0, 0.5], 2.0, theta0=THETA, step=0.001)
    moved = np.max(np.abs(runs["python"]["gamma"][-1] - THETA))
    assert moved > 0.5  # the gimbals travel
    for key in ("sigma", "omega", "gamma", "gamma_dot", "command"):
        np.testing.assert_allclose(runs["native"][key], runs["python"][key], rtol=0, atol=1e-12, err_msg=key)


def test_a_qp_law_on_a_locked_array_flies_as_in_python(built):
    """qp-sr's generated C (exact active set) on an array with a locked gimbal, against the Python law."""
    native, python = load_steering(built["qp"]), CMGSteering(LOCKED, "qp-sr")
    angles = np.array([0.1, 0.2, 0.45, 0.4])  # the locked gimbal 0.05 rad from where it is held
    for scale in (1.0, 30.0):  # 30 N m: the box is active
        native.Reset(0)
        python.Reset(0)
        got = _step(native, scale * np.array([0.3, 0.1, -0.2]), angles=angles)
        ref = _step(python, scale * np.array([0.3, 0.1, -0.2]), angles=angles)
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-10)
        assert got[2] == pytest.approx(-10.0 * (0.45 - 0.5))  # the hold loop
    assert native.locked == {2: 0.5} and list(native.getFree()) == [0, 1, 3]
    run = fly_chain(LOCKED, load_steering(built["qp"]), [2.0, 1.0, 0.0], 1.0, theta0=[0.1, 0.2, 0.5, 0.4])
    ref = fly_chain(LOCKED, CMGSteering(LOCKED, "qp-sr"), [2.0, 1.0, 0.0], 1.0, theta0=[0.1, 0.2, 0.5, 0.4])
    np.testing.assert_allclose(run["gamma"], ref["gamma"], atol=1e-9)
    free = fly_chain(
        LOCKED, load_steering(built["qp"], hold_gain=0.0), [2.0, 1.0, 0.0], 1.0, theta0=[0.1, 0.2, 0.5, 0.4]
    )
    held, drift = abs(run["gamma"][-1, 2] - 0.5), abs(free["gamma"][-1, 2] - 0.5)
    # the hold loop pulls the locked gimbal back (measured 1.1e-4 rad at 1 s); 0 rad/s lets it drift (9e-4)
    assert held < 1e-3 and held < drift / 4


def test_lock_during_a_run_steers_the_others_as_the_python_module_does(built):
    native = load_steering(built["sr"], record=True)
    python = CMGSteering(ARRAY, "sr", record=True)
    for module in (native, python):
        module.Reset(0)
        module.lock(1, angle=0.25)
    tau = [0.3, 0.1, -0.2]
    np.testing.assert_allclose(_step(native, tau), _step(python, tau), rtol=1e-13, atol=1e-15)
    assert native.locked == {1: 0.25}
    with pytest.raises(LockedGimbalError, match="already locked"):
        native.lock(2)
    native.unlock(1)
    native.lock(3)  # where it is at the next step
    assert native.locked == {3: None}
    _step(native, tau, nanos=10_000_000)
    assert native.locked == {3: THETA[3]}
    with pytest.raises(LockedGimbalError, match="not locked"):
        native.unlock(1)
    with pytest.raises(LockedGimbalError, match=r"\[0, 4\)"):
        native.lock(7)
    hist = native.history()
    assert set(hist) == set(HISTORY) and hist["locked"].tolist() == [1, 1]
    np.testing.assert_allclose(hist["t"], [0.0, 0.01])


def test_a_module_without_variants_refuses_a_lock(built):
    module = load_steering(built["qp"])
    assert not module.canLock()
    with pytest.raises(LockedGimbalError, match='failures="single"'):
        module.lock(0)
    with pytest.raises(LockedGimbalError, match="locked in the array itself"):
        module.lock(2)


@pytest.mark.parametrize("on_error", ["hold", "zero", "raise"])
def test_a_refused_input_holds_zeros_or_raises(built, on_error):
    module = load_steering(built["sr"], on_error=on_error, record=True)
    module.Reset(0)
    first = _step(module, [1.0, 0.0, 0.0])
    bad = [float("nan"), 0.0, 0.0]
    if on_error == "raise":
        with pytest.raises(bskLogging.BasiliskError, match="refused its input"):
            _step(module, bad, nanos=10_000_000)
        return
    got = _step(module, bad, nanos=10_000_000)
    assert module.last_step.failed and module.last_step.status == -1
    np.testing.assert_array_equal(got, first if on_error == "hold" else np.zeros(4))
    hist = module.history()
    assert hist["failed"].tolist() == [False, True] and hist["m"][1] == 0.0 and np.all(np.isfinite(hist["m"]))


def test_bad_settings_are_named(built, tmp_path):
    module = load_steering(built["sr"])
    with pytest.raises(ParameterError, match="rate_limit must be a number > 0"):
        module.setRateLimit(0.0)
    with pytest.raises(UnknownNameError, match="gyroscopic must be one of cancel, none"):
        module.setGyroscopic("cancle")
    with pytest.raises(UnknownNameError, match="on_error must be one of hold, zero, raise"):
        load_steering(built["sr"], on_error="ignore")
    with pytest.raises(ParameterError, match="hold_gain"):
        load_steering(built["sr"], hold_gain=-1.0)
    with pytest.raises(ParameterError, match="holds no Basilisk module"):
        load_steering(tmp_path)
    with pytest.raises(ValueError, match="history has t, m, k"):
        module.getHistory("speed")
    assert module.getRateLimit() == 2.0 and module.getGyroscopic() == "cancel"
    assert load_steering(built["sr"], rate_limit=None).getRateLimit() == float("inf")


def test_a_second_module_of_the_same_name_is_refused(built, tmp_path):
    other = build_steering("mp", ARRAY, tmp_path / "mp", module="qpsteerTestSr")
    with pytest.raises(ParameterError, match="already loaded"):
        native_steering_class(other)


def test_the_cost_table_of_the_module_is_what_the_benchmark_prints():
    """docs/basilisk.md's C++ cost block: its rows regenerate (the benchmark builds its own module)."""
    from conftest import docs_numbers

    if shutil.which("cmake") is None and not REQUIRED:
        pytest.skip("CMake is not on the PATH")
    numbers = docs_numbers()
    diffs = numbers.check(only={"basilisk-native-bench"})
    hint = "run python docs/_numbers.py --only basilisk-native-bench with qpsteer[basilisk-native]:\n"
    assert not diffs, hint + "\n".join(diffs)
