"""The box-limited law with gradient null motion, qp-sr+lg, on any array."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_rates_split

import qpsteer
from qpsteer import laws
from qpsteer.laws import GradientNull, QPSteering
from qpsteer.qp import K_FLOOR, solve_exact

ARRAYS = {
    "pyramid": qpsteer.pyramid(),
    "cone6": qpsteer.cone(6, h0=10.0),
    "failed_cone": qpsteer.cone(6, h0=10.0).with_locked([5], [0.0]),
    "roof3": qpsteer.roof(3),
}


def test_registered_with_the_gradient_preference() -> None:
    law = laws.get("qp-sr+lg", rate_limit=1.5, gamma=0.5)
    assert isinstance(law, QPSteering) and isinstance(law.null, GradientNull)
    assert law.name == "qp-sr+lg" and law.null.gamma == 0.5 and float(law.rate_limit) == 1.5
    assert "qp-sr+lg" in laws.DESCRIPTIONS


#: The two arrays whose check takes seconds (six and eight gimbals' exact QPs) run in the full suite.
_SLOW_ARRAYS = ("cone6", "roof3")


@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n in _SLOW_ARRAYS else n for n in ARRAYS]
)
def test_rates_are_the_exact_qp_within_the_box(name: str) -> None:
    array = ARRAYS[name]
    law = laws.get("qp-sr+lg", rate_limit=1.5)
    rng = np.random.default_rng(2)
    active = 0
    for _ in range(60):
        theta = rng.uniform(-np.pi, np.pi, array.n)
        hdot = rng.normal(size=3) * array.h_ref * rng.choice([0.3, 3.0])
        step = law.rates(array, theta, hdot)
        assert np.max(np.abs(step.theta_dot)) <= 1.5 * (1 + 1e-9), step.status
        exact = solve_exact(law.box_qp(array, theta, hdot))
        np.testing.assert_allclose(step.theta_dot, exact, rtol=0, atol=1e-7 * (1 + np.max(np.abs(exact))))
        assert_rates_split(array.jacobian(theta), step, rtol=1e-7)
        active += step.bound_active
    assert 5 < active < 60  # both the closed form and the box were exercised


@pytest.mark.parametrize("name", ["cone6", "failed_cone"])
def test_inside_the_box_it_is_sr_plus_lg(name: str) -> None:
    """Box inactive: the QP's optimum is the closed-form SR inverse (k + floor) plus the gradient term."""
    array = ARRAYS[name]
    qp, closed = laws.get("qp-sr+lg", rate_limit=50.0), laws.get("sr+lg")
    rng = np.random.default_rng(3)
    for _ in range(40):
        theta, hdot = rng.uniform(-np.pi, np.pi, array.n), rng.normal(size=3) * array.h_ref * 0.2
        a, b = qp.rates(array, theta, hdot), closed.rates(array, theta, hdot)
        assert not a.bound_active
        np.testing.assert_allclose(a.null, b.null, rtol=0, atol=1e-12 * (1 + np.max(np.abs(b.null))))
        # The only difference is the QP's floor K_FLOOR h_ref^2 added to k h_ref^2: it moves the
        # particular part by at most that over sigma_min^2 (relative).
        sigma = np.linalg.svd(array.jacobian(theta), compute_uv=False)
        bound = K_FLOOR * array.h_ref**2 / sigma[-1] ** 2 * np.max(np.abs(b.particular))
        np.testing.assert_allclose(a.theta_dot, b.theta_dot, rtol=0, atol=2.0 * bound + 1e-13)


def test_the_preference_climbs_the_singularity_measure() -> None:
    """The null preference never lowers m to first order: grad m . null >= 0."""
    array = ARRAYS["failed_cone"]
    law = laws.get("qp-sr+lg", rate_limit=1.5)
    rng = np.random.default_rng(4)
    from qpsteer.model.singularity import measure_gradient

    for _ in range(40):
        theta = rng.uniform(-np.pi, np.pi, array.n)
        step = law.rates(array, theta, np.zeros(3))  # no request: the rates are the null preference
        assert float(measure_gradient(array, theta) @ step.theta_dot) >= -1e-12


def test_a_batch_equals_the_steps() -> None:
    array = ARRAYS["failed_cone"]
    law = laws.get("qp-sr+lg", rate_limit=1.5)
    rng = np.random.default_rng(5)
    theta = rng.uniform(-np.pi, np.pi, (50, array.n))
    hdot = rng.normal(size=(50, 3)) * 20.0
    batch = law.rates_batch(array, theta, hdot)
    for i in range(50):
        step = law.rates(array, theta[i], hdot[i])
        np.testing.assert_allclose(batch.theta_dot[i], step.theta_dot, rtol=0, atol=1e-7)
    assert np.max(np.abs(batch.theta_dot)) <= 1.5 * (1 + 1e-9)


def test_on_the_failed_cone_it_keeps_the_box_where_sr_plus_lg_leaves_it() -> None:
    """The -Y request of problems/cone6_failed.toml: sr+lg exceeds 1.5 rad/s, qp-sr+lg does not and
    still carries more momentum than qp-sr."""
    man = qpsteer.maneuvers.load_maneuver("cone6_failed")
    runs = {
        name: qpsteer.simulate(man.array, laws.get(name, **man.params_for(name)), man, method="sampled")
        for name in ("sr+lg", "qp-sr", "qp-sr+lg")
    }
    peak = {n: float(np.max(np.abs(r.theta_dot))) for n, r in runs.items()}
    reach = {n: float(-(r.h[-1] - r.h[0])[1]) for n, r in runs.items()}
    assert peak["sr+lg"] > 1.5 >= peak["qp-sr+lg"] - 1e-9 and peak["qp-sr"] <= 1.5 + 1e-9
    assert reach["qp-sr+lg"] > reach["qp-sr"] + 1.0  # N m s
