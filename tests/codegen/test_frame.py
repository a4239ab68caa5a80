"""The QP law with its step around the solver compiled (``qpsteer.codegen.frame.NativeQPSteering``).

Every step must equal :class:`~qpsteer.laws.QPSteering`'s bit for bit, in every field but the
solver's wall time, on every backend: the rates, their particular and null parts, the torque error,
m, k, lambda, the status, the iterations, the flags and the refinement's extras.
"""

from __future__ import annotations

import copy
import pickle
import shutil
import threading

import numpy as np
import pytest

import qpsteer
from qpsteer.codegen import frame as frame_module
from qpsteer.codegen.frame import FRAME_N, NativeQPSteering
from qpsteer.errors import CompileError, ParameterError
from qpsteer.laws import GradientNull, NondirectionalNull, QPSteering
from qpsteer.laws.qp import BOX_INACTIVE, LINEAR_LIMIT
from qpsteer.qp import available_solvers

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler on PATH"
)

PYRAMID = qpsteer.pyramid()
VECTORS = ("theta_dot", "particular", "null", "torque_error")
SCALARS = ("m", "k", "lam", "singular", "fallback", "status", "iterations", "bound_active", "extras")


def assert_same_step(a, b, where: str = "") -> None:
    """Every field but ``solve_time`` equal, the arrays bit for bit."""
    for name in VECTORS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{name} {where}")
    for name in SCALARS:
        assert getattr(a, name) == getattr(b, name), (
            f"{name} {where}: {getattr(a, name)!r} != {getattr(b, name)!r}"
        )


def states(array, count: int, seed: int):
    """Random gimbal angles and requests from 1e-12 to 1e11 h_ref N m (the moderate range and both sides).

    At 1e11 the QP is nearly a linear program (the law's own exact active set, no backend).
    """
    rng = np.random.default_rng(seed)
    scales = [1e-12, 1e-5, 0.1, 1.0, 3.0, 10.0, 1e4, 1e11]
    return [
        (rng.uniform(-np.pi, np.pi, array.n), rng.normal(size=3) * array.h_ref * scales[i % len(scales)])
        for i in range(count)
    ]


def maneuver_states():
    """The (theta, hdot) of the paper's three maneuvers under the sampled QP law (the box active on part)."""
    out = []
    for name in ("x_axis", "xy_axis", "corner"):
        man = qpsteer.builtin_maneuvers()[name]
        traj = qpsteer.simulate(man.array, QPSteering(null=NondirectionalNull()), man, method="sampled")
        out += [(np.array(t), np.array(h)) for t, h in zip(traj.theta[::3], traj.hdot[::3], strict=True)]
    return out


@pytest.fixture(scope="module")
def cases():
    return maneuver_states() + states(PYRAMID, 300, 7)


@pytest.mark.parametrize("solver", available_solvers())
@pytest.mark.parametrize("null", [NondirectionalNull(), None], ids=["qp-sr+null", "qp-sr"])
def test_every_step_equals_the_python_laws(solver, null, cases) -> None:
    python, native = QPSteering(null=null, solver=solver), NativeQPSteering(null=null, solver=solver)
    assert native.prepare(PYRAMID) is None
    statuses = set()
    for i, (theta, hdot) in enumerate(cases):
        a, b = python.rates(PYRAMID, theta, hdot), native.rates(PYRAMID, theta, hdot)
        assert_same_step(a, b, f"state {i}")
        statuses.add(a.status)
    assert BOX_INACTIVE in statuses and LINEAR_LIMIT in statuses and len(statuses) > 2  # every branch ran


ARRAYS = {"box": qpsteer.box(h0=2.0), "roof": qpsteer.roof(), "pyramid-30deg": qpsteer.pyramid(30.0, 7.0)}


@pytest.mark.parametrize("array", ARRAYS.values(), ids=ARRAYS.keys())
def test_other_four_cmg_arrays_and_rate_limits(array) -> None:
    for law in (
        dict(null=NondirectionalNull(), rate_limit=0.7, k0=0.05),
        dict(rate_limit=3.0, solver="daqp"),
    ):
        python, native = QPSteering(**law), NativeQPSteering(**law)
        assert native.native(array) is None
        for i, (theta, hdot) in enumerate(states(array, 150, 11)):
            assert_same_step(python.rates(array, theta, hdot), native.rates(array, theta, hdot), f"{law} {i}")


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
def test_a_sampled_simulation_equals_the_python_laws(solver) -> None:
    # Warm starts carry from step to step (OSQP's workspace, the previous rates): the same series.
    man = qpsteer.builtin_maneuvers()["xy_axis"]
    a = qpsteer.simulate(
        man.array, QPSteering(null=NondirectionalNull(), solver=solver), man, method="sampled"
    )
    b = qpsteer.simulate(man.array, NativeQPSteering(null=NondirectionalNull(), solver=solver), man,
                         method="sampled")  # fmt: skip
    for name in ("theta", "theta_dot", "theta_dot_particular", "theta_dot_null", "h", "m"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.fallback, b.fallback)
    assert a.status == b.status and a.message == b.message


def test_failed_solves_take_the_same_fallback() -> None:
    # One OSQP iteration: most box-active solves fail, are retried cold, and fall back.
    settings = dict(null=NondirectionalNull(), max_iter=1, refine=False)
    python, native = QPSteering(**settings), NativeQPSteering(**settings)
    fallbacks = refined = 0
    for i, (theta, hdot) in enumerate(maneuver_states()):
        a, b = python.rates(PYRAMID, theta, hdot), native.rates(PYRAMID, theta, hdot)
        assert_same_step(a, b, f"state {i}")
        fallbacks += a.fallback
        refined += "refined: KKT check failed" in a.status
    assert fallbacks > 0 or refined > 0


def test_an_array_of_other_than_four_cmgs_steps_in_python() -> None:
    cone = qpsteer.cone(6)
    law = NativeQPSteering(rate_limit=1.5)
    why = law.native(cone)
    assert why is not None and f"arrays of {FRAME_N} CMGs (the array has 6)" in why
    python = QPSteering(rate_limit=1.5)
    for theta, hdot in states(cone, 40, 3):
        assert_same_step(python.rates(cone, theta, hdot), law.rates(cone, theta, hdot))
    assert law.native(PYRAMID) is None  # the same law compiles for the pyramid


@pytest.mark.parametrize(
    "kwargs",
    [dict(weights=[1.0, 2.0, 3.0]), dict(gimbal_weights=[1, 2, 3, 4]), dict(accel_limit=5.0),
     dict(bounds=([-1] * 4, [1] * 4)), dict(locked=[1]), dict(hold=[0]), dict(null=GradientNull()),
     dict(m_cr=1e-12)],
    ids=lambda kw: next(iter(kw)),
)  # fmt: skip
def test_what_the_frame_does_not_cover_is_refused_by_name(kwargs) -> None:
    name = next(iter(kwargs))
    with pytest.raises(ParameterError, match=name if name not in ("null",) else "null preference"):
        NativeQPSteering(**kwargs)


def test_without_the_native_code_it_steps_in_python(monkeypatch, cases) -> None:
    from qpsteer import native

    monkeypatch.setattr(native, "ENABLED", False)
    law = NativeQPSteering(null=NondirectionalNull())
    assert "QPSTEER_NATIVE=0" in law.native(PYRAMID)
    python = QPSteering(null=NondirectionalNull())
    for theta, hdot in cases[:60]:
        assert_same_step(python.rates(PYRAMID, theta, hdot), law.rates(PYRAMID, theta, hdot))


def test_without_a_compiler_it_warns_once_and_steps_in_python(monkeypatch, cases) -> None:
    def no_compiler() -> str:
        raise CompileError("no C compiler found (tried cc, gcc, clang)")

    monkeypatch.setattr(frame_module, "find_compiler", no_compiler)
    law = NativeQPSteering(null=NondirectionalNull())
    python = QPSteering(null=NondirectionalNull())
    with pytest.warns(RuntimeWarning, match="the frame could not be built: no C compiler"):
        step = law.rates(PYRAMID, *cases[0])
    assert_same_step(python.rates(PYRAMID, *cases[0]), step)
    assert "no C compiler" in law.native(PYRAMID)  # remembered: no second build, no second warning


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copy_builds_its_own_frame_and_gives_the_same_rates(how, cases) -> None:
    law = NativeQPSteering(null=NondirectionalNull(), solver="daqp")
    law.rates(PYRAMID, *cases[0])
    clone = pickle.loads(pickle.dumps(law)) if how == "pickle" else copy.deepcopy(law)
    assert clone._frames == {} or clone._frames is not law._frames
    for theta, hdot in cases[:80]:
        assert_same_step(law.rates(PYRAMID, theta, hdot), clone.rates(PYRAMID, theta, hdot))
    assert clone.native(PYRAMID) is None


def test_laws_in_threads_keep_their_own_workspaces(cases) -> None:
    # Each instance owns its frame's workspace: four laws stepping at once give their lone rates.
    reference = QPSteering(null=NondirectionalNull(), solver="daqp")
    want = [reference.rates(PYRAMID, t, h) for t, h in cases]
    laws = [NativeQPSteering(null=NondirectionalNull(), solver="daqp") for _ in range(4)]
    for law in laws:
        law.prepare(PYRAMID)
    got: list[list] = [[] for _ in laws]

    def run(i: int) -> None:
        got[i] = [laws[i].rates(PYRAMID, t, h) for t, h in cases]

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(laws))]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=600)
    for steps in got:
        assert len(steps) == len(want)
        for a, b in zip(want, steps, strict=True):
            assert_same_step(a, b)


def test_the_frame_is_compiled_once_and_cached(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("QPSTEER_CACHE", str(tmp_path))
    first = NativeQPSteering(null=NondirectionalNull())
    assert first.prepare(PYRAMID) is None
    libraries = list((tmp_path / "native").glob("libqpframe-*.so"))
    assert len(libraries) == 1
    built = libraries[0].stat().st_mtime_ns
    second = NativeQPSteering(null=NondirectionalNull())  # another instance, the same law: the same library
    assert second.prepare(PYRAMID) is None
    assert libraries[0].stat().st_mtime_ns == built
    assert NativeQPSteering(rate_limit=1.0).prepare(PYRAMID) is None  # another law: another library
    assert len(list((tmp_path / "native").glob("libqpframe-*.so"))) == 2
