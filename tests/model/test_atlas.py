"""The singular-surface atlas (qpsteer.model.atlas) and its figures (qpsteer.plots.atlas)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import elliptic_angles, six_cmg_array

import qpsteer
from qpsteer.errors import InputTypeError, NonFiniteError, ParameterError, ShapeError
from qpsteer.model.atlas import (
    KINDS,
    MAX_STATES,
    SingularSurfaces,
    envelope,
    fibonacci_sphere,
    sign_sets,
    singular_surfaces,
)
from qpsteer.model.singularity import singularity_measure
from qpsteer.plots.atlas import plot_atlas, plot_atlas_cuts, run_atlas, write_atlas

BETA = math.radians(54.73)
CB, SB = math.cos(BETA), math.sin(BETA)


@pytest.fixture(scope="module")
def pyr_atlas() -> SingularSurfaces:
    return singular_surfaces(qpsteer.pyramid(), n_directions=1500)


@pytest.fixture(scope="module")
def six_atlas() -> SingularSurfaces:
    return singular_surfaces(six_cmg_array(), n_directions=400)


def _row(surfaces: SingularSurfaces, signs) -> int:
    hits = np.flatnonzero(np.all(surfaces.signs == np.array(signs), axis=1))
    assert hits.size == 1
    return int(hits[0])


def test_elliptic_point_along_x(pyr):
    """h = (2 cos beta, 0, 0): u = +x, eps = (+1, -1, +1, +1) is the paper's elliptic singularity."""
    s = singular_surfaces(pyr, directions=[[1.0, 0.0, 0.0]])
    assert len(s) == 16 and s.skipped == 0
    i = _row(s, [1, -1, 1, 1])
    np.testing.assert_allclose(s.points[i], [2 * CB, 0.0, 0.0], atol=1e-14)
    assert s.kind[i] == "elliptic"
    assert np.all(s.q_eigenvalues[i] > 0)  # Q positive definite: u . h locally maximal on the null space
    # The state the steering-law tests reach by climbing h_x from zero angles is this one.
    th = elliptic_angles(pyr)
    np.testing.assert_allclose(pyr.momentum(th), s.points[i], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (s.theta[i] - th))), 0.0, atol=1e-6)
    np.testing.assert_allclose(s.theta[i], [-math.pi / 2, 0.0, math.pi / 2, 0.0], atol=1e-15)
    # The all-plus state is the envelope point 2 + 2 cos(beta) along X.
    j = _row(s, [1, 1, 1, 1])
    assert s.kind[j] == "external"
    np.testing.assert_allclose(s.points[j], [2 + 2 * CB, 0.0, 0.0], atol=1e-14)


def test_hyperbolic_and_degenerate_along_z(pyr):
    """u = +z: eps = (+,-,+,-) is a zero-momentum hyperbolic state; (+,+,+,-) has Q = diag(sb, 0)."""
    s = singular_surfaces(pyr, directions=[[0.0, 0.0, 2.0]])
    i = _row(s, [1, -1, 1, -1])
    np.testing.assert_allclose(s.points[i], 0.0, atol=1e-15)
    assert s.kind[i] == "hyperbolic"
    np.testing.assert_allclose(s.q_eigenvalues[i], [-SB, SB], atol=1e-12)
    j = _row(s, [1, 1, 1, -1])
    assert s.kind[j] == "degenerate"
    np.testing.assert_allclose(s.q_eigenvalues[j], [0.0, SB], atol=1e-12)


def test_fibonacci_atlas_has_every_kind(pyr_atlas):
    counts = pyr_atlas.counts()
    assert list(counts) == list(KINDS)
    assert len(pyr_atlas) == 1500 * 16
    assert counts["external"] == 2 * 1500  # all-plus and all-minus per direction
    assert counts["elliptic"] > 0 and counts["hyperbolic"] > 0
    # Hyperbolic states with (nearly) zero momentum exist, as for the pyramid at u = z.
    hyp = pyr_atlas.points[pyr_atlas.kind == "hyperbolic"]
    assert np.min(np.linalg.norm(hyp, axis=1)) < 0.1  # 1500 directions: the nearest is 0.054 N m s


def test_envelope_reaches_published_values(pyr, rng):
    env = envelope(pyr, [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -3.0], [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(env.magnitudes, [2 + 2 * CB, 4 * SB, 4 * SB, 2 + 2 * CB], rtol=0, atol=1e-12)
    np.testing.assert_allclose(env.points[0], [2 + 2 * CB, 0, 0], atol=1e-12)
    np.testing.assert_allclose(env.points[1], [0, 0, 4 * SB], atol=1e-12)
    np.testing.assert_allclose(env.points[2], [0, 0, -4 * SB], atol=1e-12)
    # Reached by its angles, and equal to CMGArray.envelope_radius along random directions.
    d = rng.normal(size=(50, 3))
    env = envelope(pyr, d)
    np.testing.assert_allclose(pyr.momentum(env.theta), env.points, atol=1e-12)
    np.testing.assert_allclose(np.einsum("kj,kj->k", env.points, env.directions), env.magnitudes, atol=1e-12)
    np.testing.assert_allclose(env.magnitudes, [pyr.envelope_radius(x) for x in d], rtol=1e-14)


def test_envelope_along_a_gimbal_axis(pyr):
    """u parallel to g_1: rotor 1 adds nothing at any angle; the envelope is still exact."""
    g1 = pyr.gimbal_axes[0]
    env = envelope(pyr, [g1])
    assert np.all(np.isfinite(env.theta))
    assert env.magnitudes[0] == pytest.approx(pyr.envelope_radius(g1), rel=1e-14)
    assert float(env.points[0] @ g1) == pytest.approx(env.magnitudes[0], rel=1e-14)
    # singular_surfaces skips that direction and says so.
    s = singular_surfaces(pyr, directions=[g1, [1.0, 0.0, 0.0]])
    assert s.skipped == 1 and len(s) == 16


@pytest.mark.parametrize("which", ["pyramid", "six"])
def test_every_state_is_singular_and_reached(which, pyr_atlas, six_atlas):
    s = pyr_atlas if which == "pyramid" else six_atlas
    arr = s.array
    np.testing.assert_allclose(arr.momentum(s.theta), s.points, rtol=0, atol=1e-13)
    J = arr.jacobian(s.theta)
    sigma_min = np.linalg.svd(J, compute_uv=False)[:, -1]
    assert np.max(sigma_min) < 1e-13
    assert np.max(s.m) < 1e-13
    if arr.n == 4:  # the library's measure (the cofactor norm) is accurate at m = 0
        assert np.max(singularity_measure(J)) < 1e-13
        for k in range(0, len(s), 2999):
            assert arr.state(s.theta[k]).m < 1e-13
    # u is the singular direction: u^T J = 0.
    assert np.max(np.abs(np.einsum("kj,kji->ki", s.directions, J))) < 1e-13


@pytest.mark.parametrize("which", ["pyramid", "six"])
def test_no_point_beyond_the_envelope(which, pyr_atlas, six_atlas):
    s = pyr_atlas if which == "pyramid" else six_atlas
    env = envelope(s.array, s.directions)
    proj = np.einsum("kj,kj->k", s.points, s.directions)
    assert np.all(proj <= env.magnitudes + 1e-12)
    ext = s.signs.min(axis=1) == 1  # all plus: on the envelope along u
    assert np.all(s.kind[ext] == "external")
    np.testing.assert_allclose(s.points[ext], env.points[ext], atol=1e-12)
    assert np.all(proj[~ext & (s.signs.max(axis=1) == 1)] < env.magnitudes[~ext & (s.signs.max(axis=1) == 1)])


def test_six_cmg_array(six_atlas):
    s = six_atlas
    assert sign_sets(6).shape == (64, 6)
    assert len(np.unique(s.signs, axis=0)) == 64
    assert len(s) == 400 * 64 and s.q_eigenvalues.shape == (len(s), 4)
    counts = s.counts()
    assert counts["external"] == 800 and counts["elliptic"] > 0 and counts["hyperbolic"] > 0


def _unequal_pyramid() -> qpsteer.CMGArray:
    pyr = qpsteer.pyramid()
    return qpsteer.CMGArray(pyr.gimbal_axes, pyr.rotor_axes, [1.0, 2.0, 0.5, 1.5])


def _three_cmgs() -> qpsteer.CMGArray:
    pyr = qpsteer.pyramid()
    return qpsteer.CMGArray(pyr.gimbal_axes[:3], pyr.rotor_axes[:3], 1.0)


@pytest.mark.parametrize("which", ["pyramid", "six", "unequal", "three"])
def test_classification_matches_direct_quadratic_form(which, pyr_atlas, six_atlas):
    """Q from J(theta), its SVD null basis and P = diag(u . h_i(theta)): the shortcut's eigenvalues."""
    if which == "unequal":
        s = singular_surfaces(_unequal_pyramid(), n_directions=500)
    elif which == "three":
        s = singular_surfaces(_three_cmgs(), n_directions=500)
    else:
        s = pyr_atlas if which == "pyramid" else six_atlas
    np.testing.assert_allclose(s.array.momentum(s.theta), s.points, rtol=0, atol=1e-13)
    arr = s.array
    idx = np.arange(0, len(s), 7)
    th, u = s.theta[idx], s.directions[idx]
    _, _, vt = np.linalg.svd(arr.jacobian(th))
    E = np.swapaxes(vt[:, 2:, :], 1, 2)
    P = np.einsum("kj,kji->ki", u, arr.rotor_momenta(th))
    Q = np.einsum("kia,ki,kib->kab", E, P, E)
    lam = np.linalg.eigvalsh(Q)
    np.testing.assert_allclose(lam, s.q_eigenvalues[idx], atol=1e-12)
    allsame = np.all(s.signs[idx] == s.signs[idx, :1], axis=1)
    definite = (lam[:, 0] > 1e-9) | (lam[:, -1] < -1e-9)
    indefinite = (lam[:, 0] < -1e-9) & (lam[:, -1] > 1e-9)
    expect = np.where(
        allsame, "external", np.where(definite, "elliptic", np.where(indefinite, "hyperbolic", "x"))
    )
    assert np.array_equal(expect, s.kind[idx])


def test_sign_convention_second_derivative(pyr_atlas, rng):
    """Along a null direction E y, d^2 (u . h) / ds^2 = -y^T Q y (finite differences)."""
    s = pyr_atlas
    arr = s.array
    for k in rng.choice(len(s), 40, replace=False):
        th, u = s.theta[k], s.directions[k]
        _, _, vt = np.linalg.svd(arr.jacobian(th))
        E = vt[2:].T
        y = rng.normal(size=2)
        y /= np.linalg.norm(y)
        P = np.diag(u @ arr.rotor_momenta(th))
        eps = 1e-4
        f = [float(u @ arr.momentum(th + c * eps * (E @ y))) for c in (-1.0, 0.0, 1.0)]
        fd = (f[0] - 2 * f[1] + f[2]) / eps**2
        assert fd == pytest.approx(-(y @ E.T @ P @ E @ y), abs=1e-6)
    # At the elliptic state every null direction lowers u . h: null motion cannot stay at constant h.
    e = singular_surfaces(arr, directions=[[1.0, 0, 0]], signs=[[1, -1, 1, 1]])
    th = e.theta[0]
    _, _, vt = np.linalg.svd(arr.jacobian(th))
    for a in np.linspace(0, np.pi, 13):
        step = 1e-3 * (vt[2:].T @ [math.cos(a), math.sin(a)])
        assert arr.momentum(th + step)[0] < e.points[0, 0] - 1e-8


def test_canonical_and_symmetry(pyr):
    s = singular_surfaces(pyr, directions=[[0.3, -0.2, 0.9], [-0.3, 0.2, -0.9]])
    # (u, eps) and (-u, -eps) are the same state.
    np.testing.assert_allclose(s.points[:16], s.points[16:][::-1], atol=1e-14)
    assert np.array_equal(s.kind[:16], s.kind[16:][::-1])
    c = s.canonical()
    assert len(c) == 16 and np.all(c.signs[:, 0] == 1)


def test_unpaired_sign_order_gives_same_eigenvalues(pyr, rng):
    d = fibonacci_sphere(60)
    ref = singular_surfaces(pyr, directions=d)
    perm = rng.permutation(16)
    s = singular_surfaces(pyr, directions=d, signs=sign_sets(4)[perm])
    np.testing.assert_allclose(
        s.q_eigenvalues.reshape(60, 16, 2), ref.q_eigenvalues.reshape(60, 16, 2)[:, perm]
    )
    assert np.array_equal(s.kind.reshape(60, 16), ref.kind.reshape(60, 16)[:, perm])


def test_fibonacci_sphere():
    d = fibonacci_sphere(1000)
    assert d.shape == (1000, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-15)
    assert np.linalg.norm(d.mean(axis=0)) < 1e-2
    assert fibonacci_sphere(1).shape == (1, 3)


@pytest.mark.parametrize("bad", [0, -5, 2.5, 10.0, "100", True, None])
def test_bad_n_directions(pyr, bad):
    with pytest.raises(ParameterError):
        singular_surfaces(pyr, n_directions=bad)


def test_bad_inputs(pyr):
    with pytest.raises(InputTypeError):
        singular_surfaces("pyramid")
    with pytest.raises(InputTypeError):
        envelope(np.eye(3), [[1.0, 0, 0]])
    for bad in ([1.0, 0.0, 0.0], np.zeros((0, 3)), np.ones((2, 4)), np.ones((2, 3, 1))):
        with pytest.raises(ShapeError):
            singular_surfaces(pyr, directions=bad)
        with pytest.raises(ShapeError):
            envelope(pyr, bad)
    for bad in ([[np.nan, 0, 1]], [[np.inf, 0, 0]]):
        with pytest.raises(NonFiniteError):
            singular_surfaces(pyr, directions=bad)
        with pytest.raises(NonFiniteError):
            envelope(pyr, bad)
    with pytest.raises(ParameterError, match="zero vector"):
        envelope(pyr, [[1.0, 0, 0], [0.0, 0.0, 0.0]])
    with pytest.raises(ParameterError, match="zero vector"):
        singular_surfaces(pyr, directions=[[0.0, 0.0, 0.0]])
    with pytest.raises(InputTypeError):
        envelope(pyr, [["x", 0, 0]])
    with pytest.raises(ParameterError):
        singular_surfaces(pyr, directions=[[1.0, 0, 0]], signs=[[1, 0, 1, 1]])
    with pytest.raises(ShapeError):
        singular_surfaces(pyr, directions=[[1.0, 0, 0]], signs=[[1, 1, 1]])
    with pytest.raises(ParameterError, match="MAX_STATES"):
        singular_surfaces(pyr, n_directions=MAX_STATES // 16 + 1)
    # checked before the lattice is built: this count was numpy's MemoryError (2.4 TB)
    with pytest.raises(ParameterError, match=r"99999999999 directions x 16 sign sets .* MAX_STATES"):
        singular_surfaces(pyr, n_directions=99_999_999_999)
    with pytest.raises(ParameterError, match="n_directions must be an integer >= 1"):
        singular_surfaces(pyr, n_directions=0)
    with pytest.raises(ParameterError):
        fibonacci_sphere(0)
    with pytest.raises(ParameterError, match="MAX_LATTICE = 100,000,000"):
        fibonacci_sphere(99_999_999_999)


def test_figures_are_labelled_and_check_their_input(pyr):
    s = singular_surfaces(pyr, n_directions=300, label="54.73 deg pyramid")
    fig = plot_atlas(s)
    assert len(fig.axes) == 4
    assert "54.73 deg pyramid" in fig.texts[0].get_text()
    labels = fig.axes[0].get_legend_handles_labels()[1]
    canon = s.canonical().counts()
    assert f"elliptic ({canon['elliptic']:,})" in labels and f"external ({canon['external']:,})" in labels
    assert fig.axes[0].get_xlabel() == "h_x (N m s)"
    cuts = plot_atlas_cuts(s)
    assert [ax.get_xlabel() for ax in cuts.axes[:3]] == ["h_x (N m s)", "h_x (N m s)", "h_y (N m s)"]
    with pytest.raises(ParameterError):
        plot_atlas("not an atlas")
    with pytest.raises(ParameterError):
        plot_atlas_cuts(s, tol=-1.0)


@pytest.mark.slow
def test_atlas_figures_are_legible(pyr):
    from legibility import overlaps

    for array in (pyr, pyr.with_locked([1], [0.4])):
        s = singular_surfaces(array, n_directions=300)
        assert overlaps(plot_atlas(s)) == []
        assert overlaps(plot_atlas_cuts(s)) == []


@pytest.mark.slow
def test_figures_and_files(tmp_path, pyr):
    s = singular_surfaces(pyr, n_directions=300, label="54.73 deg pyramid")
    written = write_atlas(s, tmp_path / "out", dpi=40)
    names = {p.name for p in written}
    assert {"atlas_3d.png", "atlas_cuts.png", "atlas.npz"} <= names
    for p in written:
        assert p.exists() and p.stat().st_size > 0
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(tmp_path / "out" / "atlas.npz") as data:
        np.testing.assert_array_equal(data["points"], s.points)
        np.testing.assert_array_equal(data["kind"], s.kind)
        assert data["signs"].shape == (len(s), 4)
    pdf = write_atlas(s, tmp_path / "pdf", fmt="pdf", dpi=40)
    assert all(p.stat().st_size > 0 for p in pdf)
    with pytest.raises(ParameterError):
        write_atlas(s, tmp_path, fmt="jpg")
    with pytest.raises(ParameterError):
        write_atlas(s, tmp_path, dpi=0)
    out = run_atlas(six_cmg_array(), tmp_path / "six", n_directions=100, dpi=30)
    assert (tmp_path / "six" / "atlas_3d.png").stat().st_size > 0 and len(out) >= 3


def test_the_atlas_file_is_an_npz_numpy_loads_as_written(tmp_path) -> None:
    from qpsteer.plots.atlas import _save_npz

    arrays = {
        "points": np.random.default_rng(0).standard_normal((500, 3)),
        "signs": np.ones((500, 4), dtype=np.int8),
        "kind": np.array(["elliptic", "hyperbolic"] * 250),
        "skipped": np.int64(3),
        "label": np.array("54.73 deg"),
    }
    path = _save_npz(tmp_path / "a.npz", arrays)
    with np.load(path) as data:
        assert sorted(data.files) == sorted(arrays)
        for name, value in arrays.items():
            assert data[name].dtype == np.asarray(value).dtype
            np.testing.assert_array_equal(data[name], value)
    with pytest.raises(ValueError, match="allow_pickle"):
        _save_npz(tmp_path / "b.npz", {"x": np.array([object()])})
