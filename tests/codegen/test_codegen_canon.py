"""The CasADi step functions of the canon laws (gsr, o-dsr, sda, lg, sr+lg) against the Python laws.

Every output of the step function is compared with ``law.rates`` (or the law's own steps of a
sampled simulation) state by state:

- the rates (``theta_dot``, ``particular``, ``null``) relative to ``max(|theta_dot|, |hdot| / h_ref)``
  (inf-norms): the law's rates, or the rates of a unit request where the law shrinks the request
  below that (SDA held at an exactly singular state answers ``s3 / lam``, proportional to a singular
  value of 3e-11 that the rounding of J fixes only to 1e-5 of itself);
- the torque error relative to ``|hdot| + h_ref |theta_dot|``, the two terms it is the difference of;
- m relative to itself (plus 1e-12 h_ref^3, the measure of an exactly singular state), k and lam
  relative to themselves; ``singular`` and o-DSR's ``fallback`` exactly.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from codegen_agreement import (  # the comparisons docs/codegen.md's table prints
    LAWS,
    SINGULAR_THETA,
    assert_match,
    casadi_steps,
    check_random,
    maneuver_run,
    near_singular_reference,
    pyramid_reference,
    python_steps,
    random_states,
)

import qpsteer
from qpsteer.codegen import (
    find_compiler,
    generate,
    load,
)
from qpsteer.codegen.builders import law_function, registered
from qpsteer.codegen.canon_expressions import CANON_OUTPUTS, canon_function
from qpsteer.codegen.canon_linalg import JACOBI_SWEEPS, sym_eig3
from qpsteer.codegen.expressions import OUTPUTS
from qpsteer.errors import CompileError, ParameterError, ShapeError
from qpsteer.laws import GradientNull, OffDiagonalSR, SRInverse, get
from qpsteer.laws.gsr import dither_matrix, wie_lambda

VALK_WEIGHTS = (0.001, 0.1, 0.1, 0.1)


@pytest.mark.slow
@pytest.mark.parametrize("name", LAWS)
def test_random_states_pyramid(name):
    theta, hdot, t, want = pyramid_reference(name)
    got = casadi_steps(canon_function(get(name), qpsteer.pyramid()), theta, hdot, t)
    assert_match(got, want, hdot, 1.0, 1e-12)


def test_random_states_odsr_valk_weights():
    check_random(OffDiagonalSR(weights=VALK_WEIGHTS), qpsteer.pyramid(), 10_000, seed=12)


@pytest.mark.parametrize("name", LAWS)
def test_non_unit_rotor_momenta(name):
    check_random(get(name), qpsteer.cone(4, h0=[1.0, 2.0, 1.5, 0.5]), 1000, seed=13)


@pytest.mark.parametrize("name", LAWS)
def test_six_cmg_cone(name):
    check_random(get(name), qpsteer.cone(6), 1000, seed=14)


@pytest.mark.slow
def test_non_default_parameters():
    """The builders read the instance's parameters (a default-parameter graph would differ)."""
    pyramid = qpsteer.pyramid(h0=2.5)
    laws = [
        get("gsr", lam0=0.05, mu=3.0, eps0=0.2, omega=2.0, phases=(0.1, 0.2, 0.3)),
        get("o-dsr", lam0=0.05, mu=3.0, eps0=0.2, omega=2.0, weights=(0.5, 1.0, 2.0, 1.0)),
        get("sda", lam=0.2),
        get("lg", gamma=2.5),
        SRInverse(k0=0.02, k_max=0.05, m_cr=0.5, null=GradientNull(0.3)),
        SRInverse(null=GradientNull(), weights=(0.5, 1.0, 2.0, 1.0)),
    ]
    for seed, law in enumerate(laws):
        check_random(law, pyramid, 1000, seed=20 + seed)


@pytest.mark.parametrize("name", ("gsr", "o-dsr"))
def test_dither_time_is_an_input(name):
    """At several t the step equals the Python law's at that t, and E(t) moves the rates."""
    pyramid = qpsteer.pyramid()
    law = get(name)
    fn = canon_function(law, pyramid)
    theta, hdot, _ = random_states(pyramid, 50, seed=15)
    theta[:10] = SINGULAR_THETA + 1e-3 * theta[:10]  # near singular, where lambda E matters most
    rates = []
    for t in (0.0, 0.37, 1.0, 2.5, 1000.0):
        ts = np.full(len(theta), t)
        got = casadi_steps(fn, theta, hdot, ts)
        assert_match(got, python_steps(law, pyramid, theta, hdot, ts), hdot, 1.0, 1e-12)
        rates.append(got["theta_dot"])
    assert np.abs(rates[0][:10] - rates[1][:10]).max() > 1e-6


@pytest.mark.parametrize("maneuver", ("x_axis", "xy_axis", "corner"))
@pytest.mark.parametrize("name", LAWS)
def test_paper_maneuvers(maneuver, name):
    """Every step of a sampled run: the function at the run's states equals the law's own steps."""
    array, law, traj, want = maneuver_run(maneuver, name)
    assert len(traj.t) > 200  # lg reaches the elliptic singularity on x_axis at t = 2.31 s
    got = casadi_steps(canon_function(law, array), traj.theta, traj.hdot, traj.t)
    assert_match(got, want, traj.hdot, array.h_ref, 1e-12)


@pytest.mark.parametrize("name", LAWS)
def test_near_exact_singularity(name):
    """Within 1e-4 rad of the pyramid's exactly singular state, and at it: 1e-6, finite, flags equal."""
    theta, hdot, t, want = near_singular_reference(name)
    got = casadi_steps(canon_function(get(name), qpsteer.pyramid()), theta, hdot, t)
    assert_match(got, want, hdot, 1.0, 1e-6)
    # Only the exact law flags the exactly singular state (its truncated SVD drops sigma_3).
    assert np.all(got["singular"][:4] == (1.0 if name == "lg" else 0.0))


def odsr_fallback_states(law, pyramid):
    """Three states where J W J^T + V is singular, found by bisection on its determinant."""

    def det_m(theta):
        state = pyramid.state(theta)
        lam = wie_lambda(state.m / state.scale3, law.lam0, law.mu)
        J = state.jacobian()
        return np.linalg.det(
            J @ law.weight_matrix(4, lam) @ J.T + lam * dither_matrix(0.0, 0.01, math.pi / 2, law.phases)
        )

    rng = np.random.default_rng(17)
    roots = []
    while len(roots) < 3:
        a, b = rng.uniform(-math.pi, math.pi, (2, 4))
        if det_m(a) * det_m(b) >= 0:
            continue
        lo, hi = 0.0, 1.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if det_m(a + mid * (b - a)) * det_m(a) > 0 else (lo, mid)
        roots.append(a + lo * (b - a))
    return np.array(roots)


ODSR_INDEFINITE = {"weights": (1e-4,) * 4}  # W indefinite where lambda > 1e-4


def test_odsr_fallback_branch():
    """Where J W J^T + V is singular both fall back to GSR."""
    pyramid = qpsteer.pyramid()
    law = OffDiagonalSR(**ODSR_INDEFINITE)
    fn = canon_function(law, pyramid)
    hdot = np.array([1.0, 0.3, -0.2])
    theta = odsr_fallback_states(law, pyramid)
    hd = np.tile(hdot, (len(theta), 1))
    t = np.zeros(len(theta))
    want = python_steps(law, pyramid, theta, hd, t)
    assert want["fallback"].all()
    assert_match(casadi_steps(fn, theta, hd, t), want, hd, 1.0, 1e-12)


def test_registered_through_the_contract():
    """law_function finds the canon builders; the contract's signature plus the optional ``fallback``."""
    pyramid = qpsteer.pyramid()
    for name in LAWS:
        law = get(name)
        assert registered(law)
        fn = law_function(law, pyramid)
        assert fn.name_in() == ["theta", "hdot", "t"]
        assert tuple(fn.name_out()) == CANON_OUTPUTS
        assert [fn.size1_out(i) for i in range(len(CANON_OUTPUTS))] == [4, 4, 4, 1, 1, 3, 1, 1, 1]
    assert CANON_OUTPUTS == (*OUTPUTS, "fallback")


def test_unsupported_laws_and_bad_weights():
    pyramid = qpsteer.pyramid()
    with pytest.raises(ShapeError, match="weights has 3 entries"):
        canon_function(SRInverse(null=GradientNull(), weights=(1.0, 2.0, 1.0)), pyramid)
    with pytest.raises(ParameterError):
        canon_function(get("sr"), pyramid)
    with pytest.raises(ShapeError, match="weights has 3 entries"):
        canon_function(OffDiagonalSR(weights=(1.0, 1.0, 1.0)), pyramid)


def test_jacobi_eigen_decomposition():
    """sym_eig3 against the definition: A V = V diag(l), V orthonormal, values as numpy's eigvalsh.

    Half the matrices are random Gram matrices, half have a near-double eigenvalue (gap 1e-16..1e-1)
    and a small one (1e-16..1): the cases where Jacobi rotations are least well conditioned.
    """
    count = 4000
    rng = np.random.default_rng(18)
    B = rng.normal(size=(count, 3, 4))
    A = B @ B.transpose(0, 2, 1)
    Q = np.linalg.qr(rng.normal(size=(count, 3, 3)))[0]
    lam = np.stack(
        [np.ones(count), 1.0 + 10.0 ** rng.uniform(-16, -1, count), 10.0 ** rng.uniform(-16, 0, count)], 1
    )
    half = count // 2
    A[half:] = ((Q * lam[:, None, :]) @ Q.transpose(0, 2, 1))[half:]
    A = 0.5 * (A + A.transpose(0, 2, 1))
    M = ca.SX.sym("M", 3, 3)
    sym = tuple(tuple(M[min(i, j), max(i, j)] for j in range(3)) for i in range(3))
    scale = np.abs(A).max(axis=(1, 2))
    for sweeps, tol in ((4, 2e-15), (JACOBI_SWEEPS, 2e-15)):
        values, vectors = sym_eig3(sym, sweeps)
        fn = ca.Function("eig", [M], [ca.vertcat(*values), ca.horzcat(*[ca.vertcat(*v) for v in vectors])])
        got_l, got_v = fn.map(count)(np.concatenate(list(A), axis=1))
        L = np.array(got_l).T
        V = np.array(got_v).reshape(3, count, 3).transpose(1, 0, 2)
        residual = np.abs(A @ V - V * L[:, None, :]).max(axis=(1, 2)) / scale
        assert residual.max() < tol
        assert np.abs(V.transpose(0, 2, 1) @ V - np.eye(3)).max() < 4e-15
        assert (np.abs(np.sort(L, axis=1) - np.linalg.eigvalsh(A)).max(axis=1) / scale).max() < 1e-14


# -- The same laws generated as C, built and loaded (software in the loop) -------------------------


def _compiler_found():
    try:
        find_compiler()
    except CompileError:
        return False
    return True


needs_cc = pytest.mark.skipif(
    not _compiler_found(), reason="no C compiler ($CC, cc, gcc or clang) on the PATH"
)


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """``compiled(name)``: the law generated for the pyramid, built and loaded once per module."""
    built = {}

    def build(name):
        if name not in built:
            folder = tmp_path_factory.mktemp(name.replace("+", "_").replace("-", "_"))
            built[name] = load(generate(get(name), qpsteer.pyramid(), folder).out_dir)
        return built[name]

    return build


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("name", LAWS)
def test_c_random_states(compiled, name):
    theta, hdot, t, want = pyramid_reference(name)
    got = python_steps(compiled(name), qpsteer.pyramid(), theta, hdot, t)
    assert_match(got, want, hdot, 1.0, 1e-12)


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("maneuver", ("x_axis", "xy_axis", "corner"))
@pytest.mark.parametrize("name", LAWS)
def test_c_paper_maneuvers(compiled, maneuver, name):
    array, _, traj, want = maneuver_run(maneuver, name)
    got = python_steps(compiled(name), array, traj.theta, traj.hdot, traj.t)
    assert_match(got, want, traj.hdot, array.h_ref, 1e-12)


#: The laws whose C build takes a second or more run near the singularity in the full suite only
#: (gsr's and sda's builds stay in the quick loop: sda's also flies the loop below).
_SLOW_BUILDS = ("o-dsr", "lg", "sr+lg")


@needs_cc
@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n in _SLOW_BUILDS else n for n in LAWS]
)
def test_c_near_exact_singularity(compiled, name):
    theta, hdot, t, want = near_singular_reference(name)
    got = python_steps(compiled(name), qpsteer.pyramid(), theta, hdot, t)
    assert_match(got, want, hdot, 1.0, 1e-6)


@pytest.mark.slow
@needs_cc
def test_c_odsr_fallback_flag(tmp_path):
    """The C o-DSR reports its fallback to GSR in info->fallback (status 2), as the Python law does."""
    pyramid = qpsteer.pyramid()
    law = OffDiagonalSR(**ODSR_INDEFINITE)
    c_law = load(generate(law, pyramid, tmp_path).out_dir)
    theta = odsr_fallback_states(law, pyramid)
    regular = np.random.default_rng(3).uniform(-math.pi, math.pi, (20, 4))
    theta = np.vstack([theta, regular])
    hd = np.tile([1.0, 0.3, -0.2], (len(theta), 1))
    t = np.zeros(len(theta))
    want = python_steps(law, pyramid, theta, hd, t)
    got = python_steps(c_law, pyramid, theta, hd, t)
    assert want["fallback"][:3].all() and not want["fallback"].all()
    assert_match(got, want, hd, 1.0, 1e-12)


@needs_cc
@pytest.mark.parametrize("name", ("gsr", "sda"))
def test_c_law_in_the_loop(compiled, name):
    """simulate with the loaded C law reproduces the Python run of x_axis (GSR: t reaches the C)."""
    array, _, traj, _ = maneuver_run("x_axis", name)
    run = qpsteer.simulate(array, compiled(name), qpsteer.load_maneuver("x_axis"), method="sampled")
    assert run.status == traj.status
    assert np.abs(run.theta - traj.theta).max() <= 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", LAWS)
def test_careful_form_everywhere(name):
    """The careful form (SVD, eigenvalue and fallback branches) equals the law at every state too."""
    theta, hdot, t, want = pyramid_reference(name)
    got = casadi_steps(
        canon_function(get(name), qpsteer.pyramid(), careful=True), theta[:2000], hdot[:2000], t[:2000]
    )
    assert_match(got, {key: value[:2000] for key, value in want.items()}, hdot[:2000], 1.0, 1e-12)


def test_sda_near_equal_singular_values():
    """Where sigma_2 and sigma_3 nearly coincide (u3 ill-determined) the step switches to the Jacobi SVD.

    States where ``(l2 - l3) / l1`` of J J^T is in [1e-5, SDA_GAP): minima of the gap along random
    lines. Closer still, u3 (LAPACK's or any) is determined only to ``eps / gap``, and the law with it.
    """
    from scipy.optimize import minimize_scalar

    from qpsteer.codegen.canon_expressions import SDA_GAP

    pyramid = qpsteer.pyramid()

    def gap(theta):
        J = pyramid.jacobian(theta)
        lam = np.linalg.eigvalsh(J @ J.T)
        return (lam[1] - lam[0]) / lam[2]

    rng = np.random.default_rng(19)
    states = []
    while len(states) < 10:
        a, d = rng.uniform(-math.pi, math.pi, 4), rng.normal(size=4)
        best = minimize_scalar(lambda s, a=a, d=d: gap(a + s * d), bounds=(-1.0, 1.0), method="bounded")
        if 1e-5 <= gap(a + best.x * d) < SDA_GAP:
            states.append(a + best.x * d)
    theta = np.array(states)
    hdot = rng.normal(size=(len(theta), 3))
    t = np.zeros(len(theta))
    law = get("sda")
    assert_match(
        casadi_steps(canon_function(law, pyramid), theta, hdot, t),
        python_steps(law, pyramid, theta, hdot, t),
        hdot,
        1.0,
        1e-12,
    )


@pytest.mark.slow
@needs_cc
def test_c_six_cmg_cone(tmp_path):
    """n > 4 in C: lg's projection x - pinv(J) J x (the SVD from J J^T) on the 6-CMG cone."""
    cone = qpsteer.cone(6)
    law = get("lg")
    compiled_law = load(generate(law, cone, tmp_path).out_dir)
    theta, hdot, t = random_states(cone, 1000, seed=14)
    got = python_steps(compiled_law, cone, theta, hdot, t)
    assert_match(got, python_steps(law, cone, theta, hdot, t), hdot, cone.h_ref, 1e-12)


@pytest.mark.parametrize("weights", (None, (0.5, 1.0, 2.0, 1.0)))
def test_sr_lg_truncated_svd_branch(weights):
    """sr+lg with k0 = 0 takes the truncated SVD (of J, or of J W^(1/2)) near the singular state."""
    pyramid = qpsteer.pyramid()
    law = SRInverse(k0=0.0, null=GradientNull(), weights=weights)
    theta, hdot, t, _ = near_singular_reference("lg")
    want = python_steps(law, pyramid, theta, hdot, t)
    assert want["singular"][:4].all() and np.all(want["k"][4:] == 0.0)
    assert_match(casadi_steps(canon_function(law, pyramid), theta, hdot, t), want, hdot, 1.0, 1e-6)
