"""The IKP's Hessian of the Lagrangian (qpsteer.offline.ikp): the mapped block form against CasADi's own.

``solve_ikp`` hands IPOPT a Hessian assembled from one sample's block (mapped over the samples) and
the rate cost's constant band; here it is held equal to CasADi's exact Hessian of the same Opti
problem's Lagrangian, ``lam_f f + lam_g . g``, at random points and multipliers, for both
objectives, a fixed and a free first sample, and arrays of 4 and 6 CMGs.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import qpsteer
from qpsteer.model.symbolic import kinematics
from qpsteer.offline.ikp_problem import ikp_opti


@pytest.mark.parametrize("objective", ["maxmin", "barrier"])
@pytest.mark.parametrize("fixed_start", [True, False])
@pytest.mark.parametrize("array", [qpsteer.pyramid(), qpsteer.cone(6)], ids=["pyramid", "cone6"])
def test_the_block_hessian_is_casadi_s(objective, fixed_start, array) -> None:
    rng = np.random.default_rng(7)
    kin = kinematics(array)
    N, dt = 6, 0.05
    thetas = rng.uniform(-1.0, 1.0, (N, array.n))
    h = np.array([array.momentum(th) for th in thetas])
    th0 = thetas[0] if fixed_start else None
    opti, _, hess = ikp_opti(kin, h, dt, th0, thetas, 2.0, 0.3, 0.02, objective)
    x, lam_f = opti.x, ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", opti.g.shape[0])
    lagrangian = lam_f * opti.f + ca.dot(lam_g, opti.g)
    exact = ca.Function("exact", [x, lam_f, lam_g], [ca.triu(ca.hessian(lagrangian, x)[0])])
    assert hess.size1_out(0) == x.shape[0] and hess.size_in(3) == lam_g.shape
    for _ in range(5):
        xv = rng.uniform(-1.0, 1.0, x.shape[0])
        lf, lg = rng.uniform(0.1, 2.0), rng.normal(size=lam_g.shape[0])
        got = np.array(ca.DM(hess(xv, np.zeros(0), lf, lg)).full())
        want = np.array(exact(xv, lf, lg).full())
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11 * np.max(np.abs(want)))
        assert np.all(np.tril(got, -1) == 0.0)  # the upper triangle, as IPOPT's interface takes it


def test_both_hessians_take_ipopt_to_the_same_optimum() -> None:
    from qpsteer import load_maneuver
    from qpsteer.offline import ikp_for_maneuver

    man = load_maneuver("x_axis")
    blocks = ikp_for_maneuver(man, n_samples=40)
    reference = ikp_for_maneuver(man, n_samples=40, hessian="casadi")
    assert blocks.iterations == reference.iterations
    np.testing.assert_allclose(blocks.theta, reference.theta, atol=1e-8)
    assert blocks.min_m == pytest.approx(reference.min_m, rel=1e-9)


def test_an_unknown_hessian_is_named() -> None:
    from qpsteer import load_maneuver
    from qpsteer.errors import UnknownNameError
    from qpsteer.offline import ikp_for_maneuver

    with pytest.raises(UnknownNameError, match="hessian must be one of blocks, casadi"):
        ikp_for_maneuver(load_maneuver("x_axis"), n_samples=20, hessian="exact")
