"""``StepBatch.extras``: each row's dict equals ``law.rates(...).extras`` (same keys, same values)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import states

import qpsteer
from qpsteer.laws import Step, StepBatch, batch
from qpsteer.laws.batch_extras import concat_extras, row_extras, set_rows, stack_extras

RTOL = 1e-12


def assert_extras_equal(got: dict, want: dict, where) -> None:
    assert list(got) == list(want), (where, list(got), list(want))
    for key, w in want.items():
        g = got[key]
        if isinstance(w, (bool, str)) or w is None:
            assert g == w, (where, key, g, w)
            continue
        g, w = np.asarray(g, dtype=float), np.asarray(w, dtype=float)
        assert g.shape == w.shape, (where, key)
        assert np.all(np.abs(g - w) <= RTOL * np.maximum(np.abs(w), 1e-300) + 1e-15), (where, key, g, w)


@pytest.mark.parametrize("name", ["o-dsr", "sda", "dsea", "extended-jacobian", "gsr", "mp", "sr+null", "lg"])
def test_rows_equal_rates_extras(name):
    array = qpsteer.pyramid()
    law = qpsteer.laws.get(name)
    theta, hdot = states(array, np.random.default_rng(21))
    if name in ("dsea", "extended-jacobian"):  # they loop: fewer rows
        theta, hdot = theta[::4], hdot[::4]
    t = 0.61
    out = law.rates_batch(array, theta, hdot, t)
    for i in range(len(theta)):
        law.reset()
        step = law.rates(array, theta[i], hdot[i], t)
        assert_extras_equal(out[i].extras, step.extras, (name, i))
    if name == "sda":
        assert out.extras["sigma"].shape == (len(theta), 3)
    if name == "o-dsr":
        assert out.extras["epsilon"].shape == (len(theta), 3)


def test_qp_extras_on_closed_form_rows():
    """qp-sr's box-inactive rows carry the per-call ``refine_iterations`` 0; the batched exact rows 0 too."""
    array = qpsteer.pyramid()
    law = qpsteer.laws.get("qp-sr")
    rng = np.random.default_rng(3)
    theta = rng.uniform(-np.pi, np.pi, (60, 4))
    hdot = rng.normal(size=(60, 3)) * 3.0
    out = law.rates_batch(array, theta, hdot)
    assert out.extras["refine_iterations"].dtype == np.int64
    assert np.all(out.extras["refine_iterations"] == 0)
    closed = np.flatnonzero(out.status == "closed-form (box inactive)")
    assert closed.size
    for i in closed:
        assert out[i].extras == law.rates(array, theta[i], hdot[i]).extras


def test_qp_extras_of_per_call_rows():
    """A request outside 1e-3..1e3 N m goes through the per-call step: its extras land in its row."""
    array = qpsteer.pyramid()
    law = qpsteer.laws.get("qp-sr")
    theta = np.zeros((4, 4))
    hdot = np.array([[0.1, 0.0, 0.0], [1e-5, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 2e-5]])
    out = law.rates_batch(array, theta, hdot)
    for i in range(4):
        want = law.rates(array, theta[i], hdot[i]).extras
        assert set(want) <= set(out[i].extras)
        for key, value in want.items():
            assert out[i].extras[key] == value, (i, key)


def test_blocks_keep_extras_in_order(monkeypatch):
    """Blocks of chunked (CHUNK rows each, on threads) concatenate extras in row order."""
    array = qpsteer.pyramid()
    law = qpsteer.laws.get("sda")
    rng = np.random.default_rng(4)
    theta, hdot = rng.uniform(-np.pi, np.pi, (250, 4)), rng.normal(size=(250, 3))
    whole = law.rates_batch(array, theta, hdot)
    monkeypatch.setattr(batch, "CHUNK", 64)
    monkeypatch.setattr(batch, "WORKERS", 2)
    blocks = law.rates_batch(array, theta, hdot)
    assert np.array_equal(blocks.extras["sigma"], whole.extras["sigma"])
    assert np.array_equal(blocks.theta_dot, whole.theta_dot)


def _step(**extras) -> Step:
    z = np.zeros(4)
    return Step(theta_dot=z, particular=z, null=z, m=1.0, k=0.0, torque_error=np.zeros(3), extras=extras)


def test_from_steps_mixed_keys_and_values():
    steps = [_step(a=1, v=(1.0, 2.0)), _step(a=2, v=(3.0, 4.0), flag=True), _step(a=3, v=[5.0])]
    out = StepBatch.from_steps(steps, 4)
    assert out.extras["a"].dtype.kind == "i" and list(out.extras["a"]) == [1, 2, 3]
    assert out.extras["v"].dtype == object  # ragged rows
    assert list(out.extras["flag"]) == [None, True, None]
    assert out[0].extras == {"a": 1, "v": (1.0, 2.0)}
    assert out[1].extras == {"a": 2, "v": (3.0, 4.0), "flag": True}
    assert out[2].extras == {"a": 3, "v": [5.0]}
    assert isinstance(out[0].extras["a"], int)


def test_concat_and_set_rows():
    a = stack_extras([{"x": 1.0, "y": 2}, {"x": 2.0, "y": 3}])
    b = stack_extras([{"x": 3.0}])
    merged = concat_extras([(2, a), (1, b)])
    assert merged["x"].dtype == float and list(merged["x"]) == [1.0, 2.0, 3.0]
    assert list(merged["y"]) == [2, 3, None]
    cols = {"n": np.zeros(4, dtype=np.int64)}
    set_rows(cols, 4, np.array([1, 3]), [{"n": 5}, {"n": 7, "ok": False}])
    assert cols["n"].dtype == np.int64 and list(cols["n"]) == [0, 5, 0, 7]
    assert list(cols["ok"]) == [None, None, None, False]
    assert row_extras(cols, 3) == {"n": 7, "ok": False}
    assert row_extras(cols, 0) == {"n": 0}
    set_rows(cols, 4, np.array([0]), [{"n": "text"}])  # another kind: the column becomes objects
    assert cols["n"].dtype == object and row_extras(cols, 0)["n"] == "text" and row_extras(cols, 1)["n"] == 5
