"""The canon laws' CasADi step functions against the Python laws: the states, the steps, the differences.

``tests/codegen/test_codegen_canon.py`` asserts the differences are within their tolerances, and
``docs/_numbers.py``'s ``codegen-agreement`` block prints the largest of them
(:func:`agreement_rows`), so the table in docs/codegen.md is what the tests measure.

The scales (the test module's docstring):

- the rates (``theta_dot``, ``particular``, ``null``) relative to ``max(|theta_dot|, |hdot| / h_ref)``
  (inf-norms);
- the torque error relative to ``|hdot| + h_ref |theta_dot|``, the two terms it is the difference of;
- m relative to itself (plus 1e-12 h_ref^3, the measure of an exactly singular state), k and lam
  relative to themselves; ``singular`` and o-DSR's ``fallback`` exactly.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

import qpsteer
from qpsteer.codegen.canon_expressions import canon_function
from qpsteer.laws import get

LAWS = ("gsr", "o-dsr", "sda", "lg", "sr+lg")
#: The exactly singular pyramid state: the elliptic singularity the x_axis maneuver runs into.
SINGULAR_THETA = np.array([-math.pi / 2, 0.0, math.pi / 2, 0.0])
MANEUVERS = ("x_axis", "xy_axis", "corner")
#: The tolerance of each state set (relative, on the scales above).
TOLERANCES = {"random": 1e-12, "maneuvers": 1e-12, "near_singular": 1e-6}

VECTORS = ("theta_dot", "particular", "null", "torque_error")
SCALARS = ("m", "k", "singular", "lam", "fallback")


def python_steps(law, array, theta, hdot, t):
    """The Python law's outputs at N states, as arrays keyed by CANON_OUTPUTS."""
    steps = [law.rates(array, theta[i], hdot[i], float(t[i])) for i in range(len(theta))]
    out = {name: np.array([getattr(s, name) for s in steps], dtype=float) for name in VECTORS}
    for name in SCALARS:
        out[name] = np.array([float(getattr(s, name)) for s in steps])
    return out


def casadi_steps(fn, theta, hdot, t):
    """The step function at N states through ``Function.map`` (one vectorised call)."""
    values = fn.map(len(theta))(theta.T, hdot.T, np.asarray(t, dtype=float)[None, :])
    return {name: np.array(v).T.squeeze() if name in SCALARS else np.array(v).T
            for name, v in zip(fn.name_out(), values)}  # fmt: skip


def relative_errors(got: dict[str, Any], want: dict[str, Any], hdot: Any, h_ref: float) -> dict[str, float]:
    """The largest relative difference of each output (on the module's scales), and the flags' mismatches.

    ``singular`` and ``fallback`` give the number of states where they differ; a non-finite output
    gives inf.
    """
    rate_scale = np.maximum(np.abs(want["theta_dot"]).max(axis=1), np.abs(hdot).max(axis=1) / h_ref)
    scales = {
        "theta_dot": rate_scale,
        "particular": rate_scale,
        "null": rate_scale,
        "torque_error": np.abs(hdot).max(axis=1) + h_ref * np.abs(want["theta_dot"]).max(axis=1),
    }
    out: dict[str, float] = {}
    for name, scale in scales.items():
        if not np.all(np.isfinite(got[name])):
            out[name] = math.inf
            continue
        out[name] = float((np.abs(got[name] - want[name]).max(axis=1) / scale).max())
    floors = {"m": 1e-12 * h_ref**3, "k": 0.0, "lam": 0.0}
    for name, floor in floors.items():
        err = np.abs(got[name] - want[name])
        scale = np.abs(want[name]) + floor
        out[name] = float(np.max(np.where(err > 0.0, err / np.where(scale > 0.0, scale, 1.0), 0.0)))
        if np.any((err > 0.0) & (scale == 0.0)):
            out[name] = math.inf
    for name in ("singular", "fallback"):
        if name in got:
            out[name] = float(np.count_nonzero(got[name] != want[name]))
    return out


def largest_error(errors: dict[str, float]) -> float:
    """The largest relative difference over the continuous outputs (not the flags' counts)."""
    return max(v for k, v in errors.items() if k not in ("singular", "fallback"))


def assert_match(got, want, hdot, h_ref, rtol):
    """Every output of ``got`` equals ``want`` to ``rtol`` on the module's scales; the flags exactly."""
    errors = relative_errors(got, want, hdot, h_ref)
    for name, err in errors.items():
        if name in ("singular", "fallback"):
            assert err == 0, f"{name} differs at {np.flatnonzero(got[name] != want[name])}"
        else:
            assert err <= rtol, f"{name}: relative error {err:.3g}"


def random_states(array, count, seed):
    """``count`` random gimbal states, requests (about h_ref N m) and times in [0, 20) s."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-math.pi, math.pi, (count, array.n))
    hdot = rng.normal(size=(count, 3)) * array.h_ref
    return theta, hdot, rng.uniform(0.0, 20.0, count)


def check_random(law, array, count, seed, rtol=1e-12):
    theta, hdot, t = random_states(array, count, seed)
    got = casadi_steps(canon_function(law, array), theta, hdot, t)
    assert_match(got, python_steps(law, array, theta, hdot, t), hdot, array.h_ref, rtol)


@functools.cache
def pyramid_reference(name):
    """10,000 random pyramid states and the Python law's steps there (shared by the CasADi and C tests)."""
    pyramid = qpsteer.pyramid()
    theta, hdot, t = random_states(pyramid, 10_000, seed=11)
    return theta, hdot, t, python_steps(get(name), pyramid, theta, hdot, t)


@functools.cache
def maneuver_run(maneuver, name):
    """A sampled run of the Python law on a paper maneuver: (array, law, trajectory, its steps)."""
    man = qpsteer.load_maneuver(maneuver)
    law = get(name, **man.params_for(name))
    traj = qpsteer.simulate(man.array, law, man, method="sampled")
    steps = {
        "theta_dot": traj.theta_dot, "particular": traj.theta_dot_particular, "null": traj.theta_dot_null,
        "torque_error": traj.torque_error, "m": traj.m, "k": traj.k, "lam": traj.lam,
        "singular": traj.singular.astype(float), "fallback": traj.fallback.astype(float),
    }  # fmt: skip
    return man.array, law, traj, steps


@functools.cache
def near_singular_reference(name):
    """States within 1e-4 rad of the exactly singular pyramid state (and at it), and the Python steps."""
    pyramid = qpsteer.pyramid()
    rng = np.random.default_rng(16)
    count = 1000
    size = 10.0 ** rng.uniform(-10.0, -4.0, count)
    step = rng.normal(size=(count, 4))
    theta = SINGULAR_THETA + step / np.abs(step).max(axis=1, keepdims=True) * size[:, None]
    theta[0:4] = SINGULAR_THETA
    hdot = rng.normal(size=(count, 3))
    hdot[1:4] = np.eye(3)  # x is the singular direction, blocked at the singular state
    t = rng.uniform(0.0, 20.0, count)
    return theta, hdot, t, python_steps(get(name), pyramid, theta, hdot, t)


def casadi_errors(name: str, states: str) -> float:
    """The largest relative difference of the CasADi step function from the Python law on a state set.

    ``states``: ``random`` (10,000 random pyramid states), ``maneuvers`` (every sampled step of the
    paper's three maneuvers) or ``near_singular`` (within 1e-4 rad of the exactly singular state).
    """
    if states == "maneuvers":
        worst = 0.0
        for maneuver in MANEUVERS:
            array, law, traj, want = maneuver_run(maneuver, name)
            got = casadi_steps(canon_function(law, array), traj.theta, traj.hdot, traj.t)
            worst = max(worst, largest_error(relative_errors(got, want, traj.hdot, array.h_ref)))
        return worst
    reference = {"random": pyramid_reference, "near_singular": near_singular_reference}[states]
    theta, hdot, t, want = reference(name)
    got = casadi_steps(canon_function(get(name), qpsteer.pyramid()), theta, hdot, t)
    return largest_error(relative_errors(got, want, hdot, 1.0))


def agreement_rows() -> list[str]:
    """docs/codegen.md's table: per law the largest difference on each state set, and the tolerances met."""
    tm = "(this machine)"
    lines = [
        f"| law | 10,000 random pyramid states {tm} | x_axis, xy_axis, corner (every sampled step) {tm} "
        f"| within 1e-4 rad of (-pi/2, 0, pi/2, 0) {tm} | within 1e-12 / 1e-12 / 1e-6 |",
        "|---|---:|---:|---:|---|",
    ]
    for name in LAWS:
        errors = {states: casadi_errors(name, states) for states in TOLERANCES}
        met = all(errors[s] <= tol for s, tol in TOLERANCES.items())
        cells = " | ".join(f"{errors[s]:.1e}" for s in TOLERANCES)
        lines.append(f"| `{name}` | {cells} | {'yes' if met else 'no'} |")
    return lines
