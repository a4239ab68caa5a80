"""The paper's Figs. 2-7, one test class per figure: what its text says, checked on our runs.

The null term is eq. (5) as printed, lambda(m) n with |n| = m (the default, ``normalize=False``);
the last class checks the numbers the X-axis runs had with the normalized term lambda(m) n / m, the
form qpsteer used before (README, "Reproducing the paper"). Only what is robust is asserted: the
completion of the Fig. 5 run depends on the exact symmetry of its trajectory (see the sensitivity
test), and the height of the Fig. 6 spike on the integrator, so neither is pinned.
"""

import math

import numpy as np
import pytest
from conftest import ROOT

import qpsteer
from qpsteer import laws
from qpsteer.model.singularity import singular_direction

BETA = math.radians(54.73)
H_ELLIPTIC = 2 * math.cos(BETA)  # the elliptic singular point along X, h_x = 1.155
S2 = 1 / math.sqrt(2)
LIMIT = 2.0  # the paper's gimbal-rate limit, rad/s


def _run(maneuver: str, law: str, normalize: bool | None = None, **kw):
    man = qpsteer.load_maneuver(maneuver)
    params = {} if normalize is None else {"normalize": normalize}
    traj = qpsteer.simulate(man.array, laws.get(law, **params), man, **kw)
    for name in ("theta", "theta_dot", "h", "m", "torque_error"):
        assert np.all(np.isfinite(getattr(traj, name))), name
    return man, traj


def _window(traj, a: float, b: float) -> np.ndarray:
    return (traj.t >= a - 1e-9) & (traj.t <= b + 1e-9)


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    c = abs(float(u @ v)) / (np.linalg.norm(u) * np.linalg.norm(v))
    return math.degrees(math.acos(min(1.0, c)))


@pytest.fixture(scope="module")
def fig2():
    return _run("x_axis", "null")[1]


@pytest.fixture(scope="module")
def fig3():
    return _run("x_axis", "sr")[1]


@pytest.fixture(scope="module")
def fig5():
    return _run("xy_axis", "null")


@pytest.fixture(scope="module")
def fig4():
    return _run("x_axis", "sr+null")[1]


class TestFig2NullX:
    """Fig. 2: the null law avoids the elliptic singularity, with rates over the 2 rad/s limit."""

    def test_singularity_avoided(self, fig2):
        assert fig2.status == "success"
        assert fig2.m.min() > 0.3  # "m remains nonzero for the entire simulation"
        np.testing.assert_allclose(fig2.h[-1], [3.0, 0.0, 0.0], atol=1e-6)  # past h_x = 1.155

    def test_rates_violate_the_limit_largely_from_null_motion(self, fig2):
        assert fig2.max_rate.max() > LIMIT
        assert fig2.time_above(LIMIT) > 0.5
        # "a large fraction of the rates are due to null motion"
        assert np.abs(fig2.theta_dot_null).max() > 0.5 * fig2.max_rate.max()

    def test_torque_projection_positive_early(self, fig2):
        # "for t < 0.5 s ... the torque projection was positive, which would tend to increase m"
        early = _window(fig2, 0.01, 0.49)
        assert np.all(fig2.torque_projection[early] > 0)


class TestFig3SRX:
    """Fig. 3: the SR inverse alone is trapped at the elliptic singularity, with finite rates."""

    def test_trapped_at_the_elliptic_singularity(self, fig3):
        assert fig3.status == "success"  # the SR matrix stays invertible: rates are computed
        assert fig3.h[-1, 0] == pytest.approx(H_ELLIPTIC, abs=0.01)
        assert fig3.m.min() < 0.05

    def test_rates_decrease_near_the_singular_state(self, fig3):
        assert fig3.max_rate.max() < LIMIT
        late = fig3.t > 2.0
        assert fig3.max_rate[late].max() < 0.5 * fig3.max_rate.max()

    def test_torque_error_is_along_the_request(self, fig3):
        # "All SR-resultant torque error ... was in the commanded direction"
        assert np.abs(fig3.torque_error[:, 0]).max() > 0.5
        assert np.abs(fig3.torque_error[:, 1:]).max() < 1e-6


class TestFig4SRNullX:
    """Fig. 4: SR + null avoids the singularity, with less torque error than SR alone."""

    def test_avoids_it(self, fig4):
        assert fig4.status == "success"
        assert fig4.m.min() > 0.3
        assert fig4.h[-1, 0] > H_ELLIPTIC + 1.0

    def test_less_torque_error_than_sr(self, fig3, fig4):
        assert fig4.integrated_torque_error() < 0.5 * fig3.integrated_torque_error()


class TestFig5NullXY:
    """Fig. 5: the null law meets a singular state at about t = 0.8 s with well-behaved rates."""

    def test_singular_near_0_8_s_orthogonal_to_the_request(self, fig5):
        man, traj = fig5
        early = traj.t < 1.2
        i = int(np.argmin(np.where(early, traj.m, np.inf)))
        assert traj.m[i] < 0.01
        assert 0.75 <= traj.t[i] <= 0.85
        d = singular_direction(man.array.jacobian(traj.theta[i]))
        assert _angle_deg(d, traj.hdot[i]) > 89.9

    def test_rates_well_behaved_up_to_it(self, fig5):
        _, traj = fig5
        before = traj.t < 0.8
        assert traj.max_rate[before].max() < LIMIT

    def test_trajectory_keeps_its_symmetry_through_the_singular_state(self, fig5):
        _, traj = fig5
        through = traj.t <= 0.9
        assert np.abs(traj.theta[through, 0] + traj.theta[through, 3]).max() < 1e-9
        assert np.abs(traj.theta[through, 1] + traj.theta[through, 2]).max() < 1e-9

    def test_the_singular_passage_amplifies_asymmetry(self):
        # Why the completion of this run is fragile (README): an antisymmetric perturbation of the
        # initial angles grows by orders of magnitude as the run passes the singular state.
        eps = 1e-10
        _, traj = _run("xy_axis", "null", theta0=[eps, 0.0, 0.0, 0.0])
        asym = np.abs(traj.theta[:, 0] + traj.theta[:, 3]) + np.abs(traj.theta[:, 1] + traj.theta[:, 2])
        before = asym[_window(traj, 0.6, 0.7)].max()
        after = asym[_window(traj, 0.85, 1.0)].max()
        assert before < 100 * eps
        assert after > 1e3 * before

    def test_normalized_term_meets_a_singular_state_earlier(self):
        _, traj = _run("xy_axis", "null", normalize=True)
        early = traj.t < 0.7
        i = int(np.argmin(np.where(early, traj.m, np.inf)))
        assert traj.m[i] < 0.02
        assert 0.4 <= traj.t[i] <= 0.55
        assert traj.status != "success" or traj.max_rate.max() > LIMIT


@pytest.mark.parametrize("method", ["continuous", "sampled"])
class TestFig6NullCorner:
    """Fig. 6: the null law "becomes singular just at the switch time", rates jumping over 6 rad/s."""

    def test_singular_at_the_switch_with_a_rate_jump(self, method):
        man, traj = _run("corner", "null", method=method)
        assert man.breakpoints() == [0.8]
        near = _window(traj, 0.7, 0.8)
        i = int(np.argmin(np.where(near, traj.m, np.inf)))
        assert traj.m[i] < 0.01
        assert 0.75 <= traj.t[i] <= 0.8
        assert traj.max_rate[traj.t < 0.79].max() < LIMIT
        jump = _window(traj, 0.8, 0.85)
        assert traj.max_rate[jump].max() > 6.0

    def test_request_turns_into_the_singular_direction(self, method):
        man, traj = _run("corner", "null", method=method)
        i = int(np.argmin(np.where(traj.t < 0.8 - 1e-9, traj.m, np.inf)))
        d = singular_direction(man.array.jacobian(traj.theta[i]))
        assert _angle_deg(d, np.array([S2, S2, 0.0])) > 89.0  # orthogonal to the first leg
        assert _angle_deg(d, man.hdot(0.9)) < 25.0  # "nearly aligned" with the second


@pytest.mark.parametrize("method", ["continuous", "sampled"])
def test_fig7_sr_null_corner_stays_under_the_limit_with_torque_error(method):
    # Fig. 7: "even though the system still becomes singular, finite gimbal rates are generated",
    # "less than 2 rad/s", "with substantial torque error occurring during the singular period".
    _, traj = _run("corner", "sr+null", method=method)
    assert traj.status == "success"
    near = _window(traj, 0.7, 1.0)
    assert traj.m[near].min() < 0.05
    assert traj.max_rate.max() < LIMIT
    err = np.linalg.norm(traj.torque_error, axis=1)
    singular_period = err[_window(traj, 0.8, 1.2)].max()
    assert singular_period > 0.3
    assert singular_period > 5 * err[traj.t < 0.7].max()


def test_fig6_7_reduction_of_the_peak_rate():
    # "a substantial reduction in maximum gimbal rates from over 6 rad/s ... to less than 2 rad/s"
    _, null = _run("corner", "null", max_rate=1e4)
    _, sr_null = _run("corner", "sr+null")
    assert null.max_rate.max() > 3 * LIMIT > 3 * sr_null.max_rate.max()


class TestNormalizedXNumbers:
    """The X-axis numbers qpsteer published with lambda(m) n / m (before the printed form was the default)."""

    def test_null(self):
        _, traj = _run("x_axis", "null", normalize=True)
        s = traj.summary()
        assert s["status"] == "success"
        assert s["min_m"] == pytest.approx(0.511, abs=1e-3)
        assert s["t_min_m"] == pytest.approx(1.12, abs=1e-9)
        assert s["max_rate"] == pytest.approx(3.058, abs=1e-3)
        assert s["time_above_limit"] == pytest.approx(1.28, abs=0.011)

    def test_sr_null(self):
        _, traj = _run("x_axis", "sr+null", normalize=True)
        s = traj.summary()
        assert s["status"] == "success"
        assert s["min_m"] == pytest.approx(0.709, abs=1e-3)
        assert s["max_rate"] == pytest.approx(2.634, abs=1e-3)
        assert s["torque_error_integral"] == pytest.approx(0.168, abs=1e-3)
        np.testing.assert_allclose(s["h_final_x"], 2.858, atol=1e-3)


@pytest.mark.slow
def test_sensitivity_script_prints_its_tables():
    import subprocess
    import sys

    script = ROOT / "examples" / "paper_sensitivity.py"
    out = subprocess.run(
        [sys.executable, str(script), "--quick"], capture_output=True, text=True, timeout=300, check=True
    ).stdout
    assert out.count("\n### Fig.") == 4
    rows = [line for line in out.splitlines() if line.startswith("| lambda n (printed) | + | pyramid |")]
    assert rows and all("| success | 3.000 | 0.0025 at 0.78 s |" in r for r in rows)
