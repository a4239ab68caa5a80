"""``law.rates_batch``: every row equals ``law.rates`` on the same state, for every law and array.

The reference is the per-call path (``law.rates`` row by row), an independent code path in plain
Python floats; the batched kinematics are also held to :class:`~qpsteer.model.kinematics.ArrayState`.
States: random, the pyramid's elliptic singular state along X and its neighbourhood (1e-6 to
1e-3 rad), zero angles and the saturation singularity along X (every rotor's momentum aligned with
X as far as its gimbal allows: ``theta_i = atan2(X . T_i, X . R_i)``, where ``J^T X = 0``).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from conftest import ARRAYS, states

import qpsteer
from qpsteer.errors import MagnitudeError, ParameterError, ShapeError
from qpsteer.laws import NondirectionalNull, SRInverse
from qpsteer.laws.batch import CHUNK
from qpsteer.laws.protocol import NullMotion, StepBatch
from qpsteer.model.kinematics import ArrayState
from qpsteer.model.kinematics_batch import BatchState

RTOL = 1e-12


#: (registry name, parameters): the vectorised closed-form laws, some with non-default parameters.
LAWS = [
    ("mp", {}),
    ("sr", {}),
    ("sr", {"weights": (0.5, 1.0, 2.0, 1.0)}),
    ("null", {}),
    ("null", {"normalize": True}),
    ("sr+null", {}),
    ("gsr", {}),
    ("o-dsr", {}),
    ("o-dsr", {"weights": (0.001, 0.1, 0.1, 0.1)}),
    ("sda", {}),
    ("lg", {}),
    ("sr+lg", {}),
]


def assert_rows_equal(array, batch: StepBatch, steps, hdot: np.ndarray, exact_flags: bool = True) -> None:
    """Every field of every row of ``batch`` equals the per-call Step to RTOL (relative to the row's size)."""
    assert len(batch) == len(steps)
    for i, s in enumerate(steps):
        r = batch[i]
        scale = max(np.max(np.abs(s.theta_dot)), np.max(np.abs(s.particular)), np.max(np.abs(s.null)), 1e-300)
        for f in ("theta_dot", "particular", "null"):
            err = np.max(np.abs(getattr(r, f) - getattr(s, f)))
            assert err <= RTOL * scale, (i, f, getattr(r, f), getattr(s, f))
        e_scale = max(np.max(np.abs(hdot[i])), array.h_ref * scale, 1e-300)
        assert np.max(np.abs(r.torque_error - s.torque_error)) <= RTOL * e_scale, (
            i,
            r.torque_error,
            s.torque_error,
        )
        for f in ("m", "k", "lam"):
            assert abs(getattr(r, f) - getattr(s, f)) <= RTOL * abs(getattr(s, f)), (
                i,
                f,
                getattr(r, f),
                getattr(s, f),
            )
        if exact_flags:
            for f in ("singular", "fallback", "status", "iterations", "solve_time", "bound_active"):
                assert getattr(r, f) == getattr(s, f), (i, f, getattr(r, f), getattr(s, f))


@pytest.mark.parametrize("array_name", list(ARRAYS))
@pytest.mark.parametrize(("name", "params"), LAWS, ids=[f"{n}{p or ''}" for n, p in LAWS])
def test_rows_equal_rates(name, params, array_name):
    array = ARRAYS[array_name]
    rng = np.random.default_rng(7)
    if "weights" in params and array.n != 4:
        params = {**params, "weights": tuple(np.linspace(0.5, 2.0, array.n))}
    law = qpsteer.laws.get(name, **params)
    theta, hdot = states(array, rng)
    t = 0.37
    try:
        steps = [law.rates(array, theta[i], hdot[i], t) for i in range(len(theta))]
    except ParameterError:  # the law does not apply to this array: the batch says so too
        with pytest.raises(ParameterError):
            law.rates_batch(array, theta, hdot, t)
        return
    batch = law.rates_batch(array, theta, hdot, t)
    assert batch.vectorized
    assert all(np.all(np.isfinite(getattr(batch, f))) for f in ("theta_dot", "torque_error", "m", "k"))
    assert_rows_equal(array, batch, steps, hdot)


def test_singular_flag_at_the_elliptic_singularity():
    """mp at the exactly singular state: truncated SVD, flagged, and the request along X is not met."""
    array = qpsteer.pyramid()
    theta = np.array([[-math.pi / 2, 0.0, math.pi / 2, 0.0], [0.1, 0.2, 0.3, 0.4]])
    batch = qpsteer.laws.get("mp").rates_batch(array, theta, [1.0, 0.0, 0.0])
    assert batch.singular.tolist() == [True, False]
    assert abs(batch.torque_error[0, 0]) > 0.5
    assert np.max(np.abs(batch.torque_error[1])) < 1e-12


def test_one_request_for_every_state_and_chunks():
    """hdot (3,) is the same request for every row; more rows than one block (CHUNK) change nothing."""
    array = qpsteer.pyramid()
    rng = np.random.default_rng(3)
    theta = rng.uniform(-3, 3, (CHUNK + 300, 4))
    law = qpsteer.laws.get("sr+null")
    batch = law.rates_batch(array, theta, [0.3, -0.2, 0.9])
    rows = [0, 1, CHUNK - 1, CHUNK, CHUNK + 1, CHUNK + 299, 4000]
    steps = [law.rates(array, theta[i], [0.3, -0.2, 0.9]) for i in rows]
    sub = StepBatch(**{f: getattr(batch, f)[rows] for f in batch.field_names()})
    assert_rows_equal(array, sub, steps, np.tile([0.3, -0.2, 0.9], (len(rows), 1)))
    assert batch.theta_dot.flags.c_contiguous


@pytest.mark.parametrize("name", ["dsea", "extended-jacobian"])
def test_looping_laws(name):
    """dsea and the extended Jacobian loop over the rows (vectorized False) and equal rates."""
    array = qpsteer.pyramid()
    rng = np.random.default_rng(5)
    theta, hdot = rng.uniform(-2, 2, (6, 4)), rng.normal(size=(6, 3))
    law = qpsteer.laws.get(name)
    batch = law.rates_batch(array, theta, hdot)
    assert not batch.vectorized
    steps = []
    for i in range(6):
        law.reset()
        steps.append(law.rates(array, theta[i], hdot[i]))
    assert_rows_equal(array, batch, steps, hdot)


def test_dsea_rows_share_one_prior_state():
    """A stateful law: every row from the state the last rates() left, which the batch leaves as it was."""
    array = qpsteer.pyramid()
    rng = np.random.default_rng(11)
    law = qpsteer.laws.get("dsea")
    law.rates(array, [-math.pi / 2, 0.0, math.pi / 2, 0.0], [1.0, 0.0, 0.0])
    prior = copy.deepcopy(law)
    theta, hdot = rng.uniform(-2, 2, (8, 4)), rng.normal(size=(8, 3))
    theta[:4] = [-math.pi / 2, 0.0, math.pi / 2, 0.0]
    batch = law.rates_batch(array, theta, hdot)
    steps = [copy.deepcopy(prior).rates(array, theta[i], hdot[i]) for i in range(8)]
    assert_rows_equal(array, batch, steps, hdot)
    after, ref = law.rates(array, theta[5], hdot[5]), prior.rates(array, theta[5], hdot[5])
    np.testing.assert_array_equal(after.theta_dot, ref.theta_dot)


def test_user_null_motion_loops():
    """A NullMotion without a vectorised form: the law loops (and equals rates)."""

    class Half(NullMotion):
        def compute(self, state):
            return [0.5 * c for c in state.cofactor], 0.5

    array = qpsteer.pyramid()
    law = SRInverse(null=Half())
    theta = np.random.default_rng(2).uniform(-2, 2, (5, 4))
    batch = law.rates_batch(array, theta, [1.0, 0.0, 0.0])
    assert not batch.vectorized
    assert_rows_equal(
        array, batch, [law.rates(array, th, [1.0, 0.0, 0.0]) for th in theta], np.tile([1.0, 0, 0], (5, 1))
    )
    assert isinstance(NondirectionalNull(), NullMotion)


@pytest.mark.parametrize("name", ["mp", "sr+null", "gsr", "o-dsr", "sda", "sr+lg"])
def test_bad_inputs(name):
    """The batch rejects what rates rejects, with the same named errors."""
    array = qpsteer.pyramid()
    law = qpsteer.laws.get(name)
    theta = np.zeros((3, 4))
    with pytest.raises(MagnitudeError):
        law.rates_batch(array, theta, [[0.0, 0.0, 0.0], [2e12, 0.0, 0.0], [0.0, 0.0, 0.0]])
    with pytest.raises(ShapeError):
        law.rates_batch(array, np.zeros((3, 5)), [1.0, 0.0, 0.0])
    with pytest.raises(ShapeError):
        law.rates_batch(array, theta, np.zeros((2, 3)))


def test_weights_of_the_wrong_length():
    """Weights for another number of CMGs: the ShapeError of the per-call path."""
    array, theta = qpsteer.pyramid(), np.zeros((2, 4))
    for law in (SRInverse(weights=(1.0, 1.0, 1.0)), qpsteer.laws.get("o-dsr", weights=(1.0, 1.0, 1.0))):
        with pytest.raises(ShapeError):
            law.rates(array, theta[0], [1.0, 0.0, 0.0])
        with pytest.raises(ShapeError):
            law.rates_batch(array, theta, [1.0, 0.0, 0.0])


@pytest.mark.parametrize("array_name", list(ARRAYS))
def test_batch_state_equals_array_state(array_name):
    """BatchState: J, J J^T, m, the cofactor, the solves and the null projection of ArrayState, per row."""
    array = ARRAYS[array_name]
    rng = np.random.default_rng(13)
    theta, hdot = states(array, rng)
    bs = BatchState(array, theta)
    J = bs.jacobian()
    b = (hdot[:, 0], hdot[:, 1], hdot[:, 2])
    x_sr, sing_sr = bs.solve(b, 0.05)
    x_mp, sing_mp = bs.solve(b, 0.0)
    probe = rng.normal(size=(array.n, len(theta)))
    null = bs.null_part(probe)
    for i in range(len(theta)):
        st = ArrayState(array, theta[i])
        np.testing.assert_array_equal(J[i], st.jacobian())
        np.testing.assert_array_equal([bs.A[k][i] for k in range(6)], np.array(st.A)[np.triu_indices(3)])
        assert bs.m[i] == st.m
        if st.cofactor is not None:
            np.testing.assert_array_equal(bs.cofactor[:, i], st.cofactor)
        for x, sing, k in ((x_sr, sing_sr, 0.05), (x_mp, sing_mp, 0.0)):
            ref, ref_sing = st.solve(hdot[i].tolist(), k)
            assert np.max(np.abs(x[:, i] - ref)) <= RTOL * max(np.max(np.abs(ref)), 1e-300)
            assert sing[i] == ref_sing
        ref = st.null_part(probe[:, i].tolist())
        assert np.max(np.abs(null[:, i] - ref)) <= RTOL * np.max(np.abs(probe[:, i]))


def test_threads_change_no_number(monkeypatch):
    """The blocks on one thread or several: the same arrays, bit for bit."""
    import qpsteer.laws.batch as batch_module

    array = qpsteer.pyramid()
    theta = np.random.default_rng(6).uniform(-3, 3, (2 * CHUNK + 17, 4))
    law = qpsteer.laws.get("sr+null")
    monkeypatch.setattr(batch_module, "WORKERS", 2)
    two = law.rates_batch(array, theta, [0.0, 1.0, 0.5])
    monkeypatch.setattr(batch_module, "WORKERS", 1)
    one = law.rates_batch(array, theta, [0.0, 1.0, 0.5])
    for f in one.field_names():
        np.testing.assert_array_equal(getattr(one, f), getattr(two, f))
