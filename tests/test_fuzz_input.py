"""Fuzzing the public entry points with bad input: a named QpsteerError or a finite result, never a raw error.

Covers the array builders (pyramid, CMGArray), ``array.state`` and ``momentum``, the closed-form laws
(``laws.get(name).rates``), problem files (from text and from bytes on disk), the singularity
functions and the offline ``solve_ikp`` on small paths. Fixed seeds in CI (the "ci" profile of
conftest.py), 20 times the examples under ``QPSTEER_FUZZ=slow``.
"""

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from conftest import fuzz_examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpsteer
from qpsteer import laws
from qpsteer._validate import H0_MAX, H0_MIN, HDOT_MAX_RATIO
from qpsteer.errors import QpsteerError
from qpsteer.maneuvers import load_maneuver, loads_maneuver
from qpsteer.model.singularity import (
    measure_gradient,
    null_projection,
    null_vector,
    singular_direction,
    singularity_measure,
    torque_projection,
)

CLOSED_FORM = ("mp", "sr", "null", "sr+null")

# Scalars a user might pass where a number is expected, good and bad.
finite = st.floats(allow_nan=False, allow_infinity=False)
any_float = st.floats(allow_nan=True, allow_infinity=True)
scalars = st.one_of(
    any_float,
    st.integers(min_value=-(10**400), max_value=10**400),
    st.booleans(),
    st.none(),
    st.text(alphabet="0123456789.e-+naif ", max_size=6),
    st.complex_numbers(max_magnitude=10.0),
    st.floats(width=32).map(np.float32),
    st.integers(-5, 5).map(np.int64),
    st.just(np.datetime64("2026-12-13")),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
)


def vectors(size: int) -> st.SearchStrategy[Any]:
    """Anything shaped roughly like a vector of ``size`` entries: lists, ragged nests, numpy arrays."""
    lists = st.lists(scalars, min_size=max(size - 1, 0), max_size=size + 1)
    good = st.lists(st.floats(-10.0, 10.0), min_size=size, max_size=size)
    arrays = st.sampled_from(
        ["float64", "float32", "int64", "bool", "complex128", "U3", "datetime64[s]", "object"]
    ).map(lambda dt: np.ones(size).astype(dt) if dt != "datetime64[s]" else np.arange(size).astype(dt))
    ragged = st.lists(
        st.one_of(st.floats(-1, 1), st.lists(st.floats(-1, 1), max_size=2)), min_size=size, max_size=size
    )
    return st.one_of(good, good, lists, arrays, ragged, scalars)


def outcome(call: Callable[[], Any]) -> Any:
    """``call()``, or None when it raised a QpsteerError; any other exception or warning fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return call()
        except QpsteerError:
            return None


def _assert_finite(*arrays: Any) -> None:
    for a in arrays:
        assert np.all(np.isfinite(np.asarray(a, dtype=float))), a


FUZZ = settings(max_examples=fuzz_examples(800), suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.slow
@FUZZ
@given(beta=scalars, h0=st.one_of(scalars, st.floats(H0_MIN, H0_MAX)))
def test_fuzz_pyramid(beta, h0):
    arr = outcome(lambda: qpsteer.pyramid(beta, h0))
    if arr is not None:
        _assert_finite(arr.R, arr.T)
        assert H0_MIN <= arr.h_ref <= H0_MAX


@pytest.mark.slow
@FUZZ
@given(gimbal=st.one_of(vectors(3), st.lists(vectors(3), min_size=3, max_size=5)), h0=scalars)
def test_fuzz_cmg_array(gimbal, h0):
    rotor = qpsteer.pyramid().rotor_axes
    arr = outcome(lambda: qpsteer.CMGArray(gimbal, rotor, h0))
    if arr is not None:
        _assert_finite(arr.gimbal_axes, arr.h0)


@pytest.mark.slow
@FUZZ
@given(theta=vectors(4))
def test_fuzz_array_state_and_momentum(theta):
    arr = qpsteer.pyramid()
    state = outcome(lambda: arr.state(theta))
    if state is not None:
        _assert_finite(state.jacobian(), [state.m], state.null_vector())
    h = outcome(lambda: arr.momentum(theta))
    if h is not None:
        _assert_finite(h)


hdot_values = st.one_of(
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=3, max_size=3),
    st.tuples(st.floats(-300, 13), st.lists(st.floats(-1, 1), min_size=3, max_size=3)).map(
        lambda p: [10.0 ** p[0] * x for x in p[1]]
    ),
    vectors(3),
)
near_singular = st.tuples(
    st.sampled_from(
        [[math.pi / 2, 0.0, -math.pi / 2, 0.0], [0.0, 0.0, 0.0, 0.0], [-math.pi / 2, math.pi / 2] * 2]
    ),
    st.floats(-17, 0),
    st.lists(st.floats(-1, 1), min_size=4, max_size=4),
).map(lambda p: np.array(p[0]) + 10.0 ** p[1] * np.array(p[2]))


@pytest.mark.slow
@FUZZ
@given(
    name=st.sampled_from(CLOSED_FORM),
    h0=st.floats(H0_MIN, H0_MAX),
    theta=st.one_of(near_singular, st.lists(st.floats(-10, 10), min_size=4, max_size=4), vectors(4)),
    hdot=hdot_values,
)
def test_fuzz_closed_form_laws(name, h0, theta, hdot):
    arr = qpsteer.pyramid(h0=h0)
    step = outcome(lambda: laws.get(name).rates(arr, theta, hdot))
    if step is not None:
        _assert_finite(
            step.theta_dot, step.particular, step.null, step.torque_error, [step.m, step.k, step.lam]
        )
        request = np.asarray(hdot, dtype=float)
        assert np.max(np.abs(request)) <= HDOT_MAX_RATIO * h0


@pytest.mark.slow
@FUZZ
@given(params=st.dictionaries(st.sampled_from(["k0", "k_max", "m_cr", "lam_max"]), scalars, max_size=2))
def test_fuzz_law_parameters(params):
    name = "sr+null" if "lam_max" not in params else "null"
    params = {k: v for k, v in params.items() if name == "sr+null" or k == "lam_max"}
    law = outcome(lambda: laws.get(name, **params))
    if law is not None:
        step = law.rates(qpsteer.pyramid(), np.zeros(4), [1.0, 0.0, 0.0])
        _assert_finite(step.theta_dot)


TEMPLATE = """\
t_end = {t_end}
dt = {dt}
theta0 = {theta0}
rate_limit = {rate_limit}

[array]
type = "pyramid"
beta_deg = {beta}
h0 = {h0}

[[segments]]
t_start = 0.0
t_end = {seg_end}
{request}

[laws.{law}]
k0 = {k0}
"""
toml_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda v: repr(v).replace("inf", "inf").replace("nan", "nan")
    ),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.sampled_from(
        ['"one"', "true", "{ a = 1 }", "[1, 2]", "[]", "1e308", "-0.0", '"1"', "1979-05-27", "[[1], [2]]"]
    ),
)


@pytest.mark.slow
@FUZZ
@given(
    fields=st.fixed_dictionaries(
        {
            "t_end": toml_values,
            "dt": toml_values,
            "theta0": st.one_of(toml_values, st.just("[0.0, 0.0, 0.0, 0.0]")),
            "rate_limit": toml_values,
            "beta": st.one_of(toml_values, st.just("54.73")),
            "h0": toml_values,
            "seg_end": toml_values,
            "request": st.one_of(
                toml_values.map(lambda v: f"hdot = [{v}, 0.0, 0.0]"),
                st.tuples(toml_values, toml_values).map(
                    lambda p: f"direction = [{p[0]}, {p[0]}, 0]\nmagnitude = {p[1]}"
                ),
            ),
            "law": st.sampled_from(["sr", '"qp-sr"', '"qp_sr"', "nope", '"sr+null"']),
            "k0": toml_values,
        }
    )
)
def test_fuzz_problem_text(fields):
    man = outcome(lambda: loads_maneuver(TEMPLATE.format(**fields)))
    if man is not None:
        assert 0 < man.dt <= man.t_end and math.isfinite(man.t_end)
        for seg in man.segments:
            _assert_finite(seg.hdot)
            assert np.max(np.abs(seg.hdot)) <= HDOT_MAX_RATIO * man.array.h_ref


@settings(
    max_examples=fuzz_examples(60),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    data=st.binary(max_size=200),
    prefix=st.sampled_from([b"", b"\xef\xbb\xbf", b"t_end = 1.0\n", b"\xff\xfe"]),
)
def test_fuzz_problem_bytes(tmp_path, data, prefix):
    path = tmp_path / "fuzz.toml"
    path.write_bytes(prefix + data)
    outcome(lambda: load_maneuver(path))


jacobians = st.one_of(
    st.tuples(st.integers(1, 4), st.integers(1, 6), st.floats(-320, 300), st.integers(0, 2**32 - 1)).map(
        lambda p: np.random.default_rng(p[3]).standard_normal((p[0], p[1])) * 10.0 ** p[2]
    ),
    st.lists(vectors(4), min_size=2, max_size=4),
    vectors(4),
    st.just(np.full((3, 4), np.nan)),
)


@pytest.mark.slow
@FUZZ
@given(J=jacobians, grad=vectors(4))
def test_fuzz_singularity_functions(J, grad):
    for fn in (singularity_measure, null_vector, singular_direction):
        value = outcome(lambda fn=fn: fn(J))
        if value is not None:
            _assert_finite(value)
    value = outcome(lambda: null_projection(grad, J))
    if value is not None:
        _assert_finite([value])
    value = outcome(lambda: torque_projection(grad, J))
    if value is not None:
        _assert_finite([value])


@pytest.mark.slow
@FUZZ
@given(
    theta=st.one_of(vectors(4), st.lists(st.lists(st.floats(-10, 10), min_size=4, max_size=4), max_size=3))
)
def test_fuzz_measure_gradient(theta):
    value = outcome(lambda: measure_gradient(qpsteer.pyramid(), theta))
    if value is not None:
        _assert_finite(value)


ikp_paths = st.one_of(
    st.integers(2, 4).map(lambda n: np.linspace([0.0, 0.0, 0.0], [0.2, 0.1, 0.0], n)),
    st.lists(vectors(3), min_size=1, max_size=3),
    vectors(3),
)
ipopt_options = st.one_of(
    st.none(),
    st.dictionaries(
        st.sampled_from(["tol", "max_iter", "ipopt.print_level", "bogus", "mu_strategy"]),
        st.one_of(scalars, st.sampled_from(["adaptive", "monotone", "yes"])),
        max_size=2,
    ),
)


@settings(max_examples=fuzz_examples(60), suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(path=ikp_paths, dt=st.one_of(st.just(0.1), scalars), options=ipopt_options)
def test_fuzz_solve_ikp(path, dt, options):
    pytest.importorskip("casadi")
    from qpsteer.offline import solve_ikp

    res = outcome(
        lambda: solve_ikp(qpsteer.pyramid(), path, dt, initial_guess="zeros", solver_options=options)
    )
    if res is not None:
        assert res.success
        _assert_finite(res.theta, res.theta_dot, res.m)
