"""Every registered law on the arrays people fly: a pyramid, a six-CMG cone, a roof, a locked pyramid.

Issue 10: each law either returns finite rates that meet the request away from singular states (or
says by its flags why not), or refuses the array with a named error saying why (the nondirectional
null motion needs exactly one degree of redundancy). Also: the locked rotors' momentum is part of
every model that forms the momentum (numpy, CasADi, the atlas).
"""

import numpy as np
import pytest

import qpsteer
from qpsteer import laws
from qpsteer.errors import ParameterError, QpsteerError

ARRAYS = {
    "pyramid": qpsteer.pyramid(),
    "cone6": qpsteer.cone(6),
    "roof3": qpsteer.roof(3),
    "pyramid, CMG 4 failed at 0.3 rad": qpsteer.pyramid().with_locked([3], [0.3]),
}
#: Laws built only for one degree of redundancy (n = 4): the cofactor null vector, or the extended
#: Jacobian's one constraint.
N4_ONLY = {"null", "sr+null", "qp-sr+null", "extended-jacobian"}


def _states(array, count=5, m_min=1.2):
    """``count`` random gimbal states with normalised m >= m_min (no SR damping there), or fewer."""
    rng = np.random.default_rng(7)
    out = []
    for _ in range(400):
        theta = rng.uniform(-np.pi, np.pi, array.n)
        if array.state(theta).m / array.h_ref**3 >= m_min:
            out.append(theta)
            if len(out) == count:
                break
    return out


@pytest.mark.parametrize("name", laws.available())
@pytest.mark.parametrize("array_name", list(ARRAYS))
def test_every_law_runs_on_every_array_or_says_why(name, array_name):
    array = ARRAYS[array_name]
    law = laws.get(name)
    hdot = np.array([0.3, -0.2, 0.1])
    if name in N4_ONLY and array.n != 4:
        with pytest.raises(ParameterError, match="4 CMGs"):
            law.rates(array, np.zeros(array.n), hdot)
        return
    rng = np.random.default_rng(3)
    for i in range(5):  # any state: finite rates, a torque error that is what it says
        theta = rng.uniform(-np.pi, np.pi, array.n)
        step = law.rates(array, theta, hdot, t=0.1 * i)
        assert step.theta_dot.shape == (array.n,)
        assert np.all(np.isfinite(step.theta_dot)) and np.all(np.isfinite(step.torque_error))
        np.testing.assert_allclose(
            step.torque_error, hdot - array.jacobian(theta) @ step.theta_dot, atol=1e-9
        )
    # Far from singular states (normalised m >= 1.2: the SR schedule's k is 0 there, GSR's and DSEA's
    # damping is tiny) every law meets a modest request. A three-gimbal array never gets there.
    for theta in _states(array):
        law.reset()  # unrelated states: a stateful law's state belongs to one trajectory
        step = law.rates(array, theta, hdot)
        bound = 0.01 * np.linalg.norm(hdot)
        if name == "sda":  # SDA damps the weakest direction always: |error| <= lam / (s3^2 + lam) |hdot|
            s3 = np.linalg.svd(array.jacobian(theta) / array.h_ref, compute_uv=False)[-1]
            lam = law.params()["lam"]
            bound = lam / (s3**2 + lam) * np.linalg.norm(hdot) * (1 + 1e-9)
        assert np.linalg.norm(step.torque_error) <= bound, (name, theta)


@pytest.mark.parametrize("name", sorted(set(laws.available()) - N4_ONLY))
def test_every_law_steers_a_pyramid_with_a_failed_cmg(name):
    # No redundancy left: three free gimbals. Every law still steers an x_axis request from zero
    # angles and reports how the run ended (the elliptic state along X survives the failure).
    array = qpsteer.pyramid().with_locked([3], [0.0])
    law = laws.get(name)
    method = "sampled" if law.stateful else "continuous"
    traj = qpsteer.simulate(array, law, [1.0, 0.0, 0.0], 1.0, method=method)
    assert traj.status in ("success", "singular")
    assert np.all(np.isfinite(traj.theta)) and np.all(np.isfinite(traj.h))
    np.testing.assert_allclose(traj.h[0], array.momentum(np.zeros(3)), atol=1e-12)
    assert traj.h[-1, 0] > traj.h[0, 0] + 0.5  # it moved the momentum along the request


def test_null_laws_on_a_locked_pyramid_say_why_and_point_at_lg():
    array = qpsteer.pyramid().with_locked([0], [0.0])
    with pytest.raises(ParameterError, match="lg"):
        laws.get("null").rates(array, np.zeros(3), [0.1, 0.0, 0.0])
    step = laws.get("lg").rates(array, np.zeros(3), [0.1, 0.0, 0.0])
    np.testing.assert_allclose(step.null, 0.0, atol=1e-15)  # no null space with 3 gimbals


def test_locked_momentum_enters_the_casadi_model_and_the_atlas():
    from qpsteer.model.symbolic import geometry_key, kinematics

    full = qpsteer.pyramid()
    locked = full.with_locked([3], [0.3])
    theta = np.array([0.1, -0.4, 0.7])
    np.testing.assert_allclose(np.asarray(kinematics(locked).momentum(theta)).ravel(), locked.momentum(theta))
    np.testing.assert_allclose(locked.momentum(theta), full.momentum(np.r_[theta, 0.3]), atol=1e-15)
    three = qpsteer.custom(locked.gimbal_axes, locked.rotor_axes, locked.h0)  # same axes, nothing locked
    assert geometry_key(three) != geometry_key(locked)

    surfaces = qpsteer.model.singularity.singular_surfaces(locked, 300)
    np.testing.assert_allclose(locked.momentum(surfaces.theta), surfaces.points, atol=1e-12)
    u = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    env = qpsteer.model.singularity.envelope(locked, u)
    np.testing.assert_allclose(env.magnitudes, np.einsum("ij,ij->i", env.points, u), atol=1e-12)
    for d, r in zip(u, env.magnitudes):
        assert r == pytest.approx(locked.envelope_radius(d), abs=1e-12)


def test_named_error_for_too_few_free_gimbals():
    with pytest.raises(QpsteerError):
        qpsteer.pyramid().with_locked([0, 1], [0.0, 0.0])


@pytest.mark.slow
def test_figures_and_summaries_show_the_locked_cmgs(tmp_path):
    from qpsteer import campaign

    man = qpsteer.load_maneuver("x_axis_failed_cmg")
    assert man.array.locked == (3,)
    plan = campaign.plan_runs([man], ["sr"], ikp=False)
    result = campaign.run_campaign(plan, tmp_path)
    traj = result.runs[0].trajectory
    assert traj is not None and traj.meta["locked"] == [3] and traj.meta["free"] == [0, 1, 2]
    assert traj.meta["locked_angles"] == [0.0]
    note = "CMG 4 locked at 0 rad (failed); steering CMGs 1, 2, 3"
    assert note in (tmp_path / "summary.md").read_text()
    from qpsteer.plots import plot_trajectory

    fig = plot_trajectory(traj)
    assert note in fig._supxlabel.get_text()
    plain = qpsteer.simulate(qpsteer.pyramid(), "sr", [1.0, 0.0, 0.0], 0.1)
    assert "locked" not in plain.meta


# qp-mpc's QP has a condition number near 1e7 (its torque weight against its rate weight) and OSQP
# solves it to 1e-5: its normalisation is tested on the QP itself (tests/laws/test_mpc.py).
@pytest.mark.parametrize("name", [n for n in laws.available() if n != "qp-mpc"])
def test_ten_times_the_rotor_momentum_moves_as_the_unit_array(name):
    # Issue 10: every law's parameters refer to J / h_ref, so an array with ten times the rotor
    # momentum under a ten times larger request has the unit array's rates and trajectory (to round-off,
    # amplified near singular states by the conditioning of the solve).
    params: dict = {}
    unit, big = qpsteer.pyramid(h0=1.0), qpsteer.pyramid(h0=10.0)
    rng = np.random.default_rng(11)
    for _ in range(20):
        theta, hdot = rng.uniform(-3, 3, 4), rng.normal(size=3)
        a = laws.get(name, **params).rates(unit, theta, hdot, t=0.7).theta_dot
        b = laws.get(name, **params).rates(big, theta, 10.0 * hdot, t=0.7).theta_dot
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-12 * np.abs(a).max())
    law = laws.get(name, **params)
    method = "sampled" if law.stateful else "continuous"
    # Not from zero angles: there the pyramid's two smallest singular values are equal, so DSEA's
    # weakest direction (and with it its rates) is decided by round-off, differently at each scale.
    theta0 = [0.1, 0.2, -0.3, 0.4]
    ta = qpsteer.simulate(unit, laws.get(name, **params), [1.0, 0.5, 0.0], 1.0, theta0=theta0, method=method)
    tb = qpsteer.simulate(big, laws.get(name, **params), [10.0, 5.0, 0.0], 1.0, theta0=theta0, method=method)
    assert ta.status == tb.status and ta.t.shape == tb.t.shape
    np.testing.assert_allclose(tb.theta, ta.theta, atol=1e-8)
    np.testing.assert_allclose(tb.h, 10.0 * ta.h, atol=1e-7)
