"""The generated C of the paper's closed-form laws, compiled: equal to the Python laws, in the loop.

Every folder is generated and built once per module (in parallel); the C is then held to the Python
law on 10,000 random states, on every sample of the paper's three maneuvers, near and at exactly
singular states (built from the singular-surface condition, not from the code), and in
``qpsteer.simulate``. The folder also builds alone, with its Makefile and with CMake, and its step
calls no allocator.
"""

from __future__ import annotations

import pickle
import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpsteer
from qpsteer.campaign import make_law
from qpsteer.codegen import generate, load
from qpsteer.codegen.build import build_shared
from qpsteer.errors import GeometryError, InputTypeError, MagnitudeError, NonFiniteError

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler (cc or gcc) on the PATH"
)

#: The laws built: the paper's four (test_codegen.py holds the expressions of eq. (5) normalised and
#: of the weighted SR inverse, from which the C is generated the same way, to the Python laws).
LAWS = ("mp", "sr", "null", "sr+null")
MANEUVERS = ("x_axis", "xy_axis", "corner")
FIELDS = ("theta_dot", "particular", "null")


def _python_law(key: str) -> qpsteer.laws.SteeringLaw:
    return make_law(qpsteer.load_maneuver("x_axis"), key)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Any, Any, Path]]:
    """key -> (Python law, loaded C law, folder), every folder built once, two at a time."""
    array = qpsteer.pyramid()
    root = tmp_path_factory.mktemp("codegen")
    folders = {}
    for i, key in enumerate(LAWS):
        folders[key] = root / f"law{i}"
        generate(_python_law(key), array, folders[key], prefix=f"law{i}_")
    with ThreadPoolExecutor(2) as pool:
        loaded = dict(zip(folders, pool.map(load, folders.values())))
    return {key: (_python_law(key), loaded[key], folders[key]) for key in LAWS}


def steps(law: Any, array: qpsteer.CMGArray, theta: np.ndarray, hdot: np.ndarray) -> dict[str, np.ndarray]:
    """Every field of ``law.rates`` at each row of ``theta``, ``hdot``, stacked."""
    out: dict[str, list[Any]] = {
        f: [] for f in (*FIELDS, "torque_error", "m", "k", "lam", "singular", "status")
    }
    for th, hd in zip(theta, hdot):
        step = law.rates(array, th, hd)
        for f, values in out.items():
            values.append(getattr(step, f))
    return {f: np.array(v) for f, v in out.items()}


def assert_same(c: dict[str, np.ndarray], p: dict[str, np.ndarray], hdot: np.ndarray, rtol: float) -> None:
    """The C steps ``c`` equal the Python steps ``p`` to ``rtol`` relative, field by field, per step."""
    scale = np.max([np.max(np.abs(p[f]), axis=1) for f in FIELDS], axis=0)
    scale = np.where(scale > 0, scale, 1.0)[:, None]
    for f in FIELDS:
        worst = np.max(np.abs(c[f] - p[f]) / scale)
        assert worst <= rtol, (f, worst)
    # hdot - J theta_dot: J's entries are at most h0 = 1, so |J delta| <= 4 |delta|.
    tscale = np.max(np.abs(hdot), axis=1, keepdims=True) + 4 * scale
    assert np.max(np.abs(c["torque_error"] - p["torque_error"]) / tscale) <= rtol
    for f in ("m", "k", "lam"):
        assert np.all(np.abs(c[f] - p[f]) <= rtol * np.abs(p[f])), f
    np.testing.assert_array_equal(c["singular"], p["singular"])
    assert set(c["status"]) == set(p["status"]) == {"closed-form"}
    assert np.all(np.isfinite(c["theta_dot"])) and np.all(np.isfinite(c["torque_error"]))


def singular_states(array: qpsteer.CMGArray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Exactly singular states: every torque axis t_i(theta) perpendicular to a random unit u.

    Gimbal i's rotor is turned onto +-(u projected on its gimbal plane), theta_i = atan2(e_i u . t_i,
    e_i u . r_i), so that u^T J = 0.
    """
    r0, g = array.rotor_axes, array.gimbal_axes
    t0 = np.cross(g, r0)
    out = []
    for _ in range(count):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        signs = rng.choice([-1.0, 1.0], array.n)
        th = np.array([np.arctan2(e * u @ t, e * u @ r) for e, r, t in zip(signs, r0, t0)])
        assert np.max(np.abs(u @ array.jacobian(th))) < 1e-14
        out.append(th)
    return np.array(out)


@pytest.mark.slow
@pytest.mark.parametrize("key", LAWS)
def test_random_states_equal_python(built: dict[str, Any], key: str) -> None:
    py, c, _ = built[key]
    array = qpsteer.pyramid()
    rng = np.random.default_rng(13)
    theta = rng.uniform(-np.pi, np.pi, (10_000, 4))
    theta[:1000] *= 4.0  # angles beyond one turn
    theta[1000:1100] = singular_states(array, 100, rng) + rng.normal(scale=1e-2, size=(100, 4))
    hdot = rng.normal(size=(10_000, 3)) * rng.choice([1e-3, 1.0, 10.0], (10_000, 1))
    assert_same(steps(c, array, theta, hdot), steps(py, array, theta, hdot), hdot, 1e-12)


@pytest.mark.parametrize("key", LAWS)
@pytest.mark.parametrize("maneuver", MANEUVERS)
def test_maneuver_states_equal_python(built: dict[str, Any], key: str, maneuver: str) -> None:
    _, c, _ = built[key]
    man = qpsteer.load_maneuver(maneuver)
    py = make_law(man, key)
    traj = qpsteer.simulate(man.array, py, man)
    assert len(traj.t) > 50
    hdot = np.array([man.hdot(float(t)) for t in traj.t])
    assert_same(steps(c, man.array, traj.theta, hdot), steps(py, man.array, traj.theta, hdot), hdot, 1e-12)


@pytest.mark.parametrize("key", LAWS)
def test_near_singular_states_equal_python(built: dict[str, Any], key: str) -> None:
    """Within 1e-6 to 1e-4 rad of exactly singular states, where J J^T is ill-conditioned."""
    py, c, _ = built[key]
    array = qpsteer.pyramid()
    rng = np.random.default_rng(5)
    theta = np.repeat(singular_states(array, 150, rng), 4, axis=0)
    step = rng.normal(size=theta.shape)
    theta += step / np.linalg.norm(step, axis=1, keepdims=True) * 10 ** rng.uniform(-6, -4, (len(theta), 1))
    hdot = rng.normal(size=(len(theta), 3))
    assert_same(steps(c, array, theta, hdot), steps(py, array, theta, hdot), hdot, 1e-6)


@pytest.mark.parametrize("key", LAWS)
def test_exactly_singular_states(built: dict[str, Any], key: str) -> None:
    """Finite rates, the singular flag of Python; for the exact laws the truncated-SVD rates.

    With null motion at m = 0 the null space is two-dimensional and the null direction is whichever
    the SVD returns (numpy's or the C's): only the particular part is compared there.
    """
    py, c, _ = built[key]
    array = qpsteer.pyramid()
    rng = np.random.default_rng(7)
    theta = singular_states(array, 100, rng)
    hdot = rng.normal(size=(len(theta), 3))
    cs, ps = steps(c, array, theta, hdot), steps(py, array, theta, hdot)
    assert np.all(cs["singular"] == (key in ("mp", "null")))
    if py.null is None:
        assert_same(cs, ps, hdot, 1e-6)
    else:
        np.testing.assert_array_equal(cs["singular"], ps["singular"])
        assert np.all(np.isfinite(cs["theta_dot"])) and np.all(np.isfinite(cs["torque_error"]))
        scale = np.max(np.abs(ps["particular"]), axis=1, keepdims=True)
        assert np.max(np.abs(cs["particular"] - ps["particular"]) / scale) <= 1e-6
        for th, null in zip(theta, cs["null"]):
            assert np.max(np.abs(array.jacobian(th) @ null)) < 1e-12


@pytest.mark.parametrize("key", LAWS)
def test_simulate_x_axis_with_c_in_the_loop(built: dict[str, Any], key: str) -> None:
    py, c, _ = built[key]
    man = qpsteer.load_maneuver("x_axis")
    tp = qpsteer.simulate(man.array, py, man)
    tc = qpsteer.simulate(man.array, c, man)
    assert tc.status == tp.status and tc.message == tp.message
    assert tc.t.shape == tp.t.shape
    np.testing.assert_allclose(tc.theta, tp.theta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tc.theta_dot, tp.theta_dot, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tc.m, tp.m, rtol=0, atol=1e-9)


def test_rates_batch_and_pickle(built: dict[str, Any]) -> None:
    py, c, _ = built["sr+null"]
    array = qpsteer.pyramid()
    rng = np.random.default_rng(2)
    theta, hdot = rng.uniform(-3, 3, (20, 4)), rng.normal(size=(20, 3))
    batch = c.rates_batch(array, theta, hdot)
    np.testing.assert_array_equal(batch.theta_dot, steps(c, array, theta, hdot)["theta_dot"])
    np.testing.assert_allclose(
        batch.theta_dot, steps(py, array, theta, hdot)["theta_dot"], rtol=0, atol=1e-12
    )
    copy = pickle.loads(pickle.dumps(c))
    assert copy.library == c.library and copy.exact == c.exact
    np.testing.assert_array_equal(
        copy.rates(array, theta[0], hdot[0]).theta_dot, c.rates(array, theta[0], hdot[0]).theta_dot
    )


def test_bad_input_named_errors(built: dict[str, Any]) -> None:
    _, c, _ = built["mp"]
    array = qpsteer.pyramid()
    with pytest.raises(NonFiniteError):
        c.rates(array, [0, 0, np.nan, 0], [1, 0, 0])
    with pytest.raises(MagnitudeError):
        c.rates(array, np.zeros(4), [1e13, 0, 0])
    with pytest.raises(InputTypeError):
        c.rates(array, np.zeros(4), ["1", 0, 0])
    with pytest.raises(GeometryError, match="another array"):
        c.rates(qpsteer.pyramid(beta_deg=60.0), np.zeros(4), [1, 0, 0])
    assert type(c).exact and not type(built["sr"][1]).exact


def test_c_refuses_non_finite_input(built: dict[str, Any]) -> None:
    """The C itself returns -1 and zero rates for NaN or inf (the ctypes layer checks first)."""
    c = built["sr"][1]
    theta = np.array([0.0, np.inf, 0.0, 0.0])
    hdot = np.array([1.0, 0.0, 0.0])
    buf = np.full(4 + 8 + 9, 7.0)
    addr = buf.ctypes.data
    assert c._rates(theta.ctypes.data, hdot.ctypes.data, 0.0, addr, addr + 32) == -1
    assert np.all(buf[: 4 + 8 + 6] == 0.0)


def test_library_is_cached_by_content(built: dict[str, Any]) -> None:
    _, c, folder = built["sr"]
    assert build_shared(folder) == c.library
    steer = next(folder.glob("*steer.c"))
    text = steer.read_text()
    steer.write_text(text + "\n/* edited */\n")
    try:
        assert build_shared(folder) != c.library
    finally:
        steer.write_text(text)


def _clean_copy(folder: Path, dest: Path) -> Path:
    shutil.copytree(folder, dest, ignore=shutil.ignore_patterns("build"))
    return dest


def _main_output(text: str) -> tuple[list[float], int]:
    rates = [float(x) for x in re.findall(r"theta_dot\[\d\] (\S+)", text)]
    return rates, int(re.search(r"status (-?\d+)", text).group(1))  # type: ignore[union-attr]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("make") is None, reason="no make on the PATH")
def test_makefile_builds_clean_copy_and_main_runs(built: dict[str, Any], tmp_path: Path) -> None:
    py, _, folder = built["null"]
    copy = _clean_copy(folder, tmp_path / "copy")
    subprocess.run(["make", "-s"], cwd=copy, check=True, capture_output=True, timeout=300)
    out = subprocess.run(["./main"], cwd=copy, check=True, capture_output=True, text=True, timeout=60).stdout
    rates, status = _main_output(out)
    expected = py.rates(qpsteer.pyramid(), np.zeros(4), [1.0, 0.0, 0.0]).theta_dot
    np.testing.assert_allclose(rates, expected, rtol=1e-15, atol=1e-15)
    assert status == 0
    states = np.concatenate([np.zeros((3, 4)), np.eye(3)], axis=1)
    states.tofile(copy / "states.bin")
    bench = subprocess.run(
        ["./bench", "states.bin", "5"], cwd=copy, check=True, capture_output=True, text=True
    )
    assert re.match(r"states 3 repeats 5 median_ns \S+ p99_ns \S+", bench.stdout)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cmake") is None, reason="no cmake on the PATH")
def test_cmake_builds_clean_copy(built: dict[str, Any], tmp_path: Path) -> None:
    py, _, folder = built["sr"]
    copy = _clean_copy(folder, tmp_path / "copy")
    run = {"check": True, "capture_output": True, "timeout": 300}
    subprocess.run(["cmake", "-S", str(copy), "-B", str(tmp_path / "b")], **run)  # type: ignore[call-overload]
    subprocess.run(["cmake", "--build", str(tmp_path / "b")], **run)  # type: ignore[call-overload]
    main = next(p for p in (tmp_path / "b").rglob("*main") if p.is_file())
    rates, status = _main_output(subprocess.run([str(main)], **run, text=True).stdout)  # type: ignore[call-overload]
    expected = py.rates(qpsteer.pyramid(), np.zeros(4), [1.0, 0.0, 0.0]).theta_dot
    np.testing.assert_allclose(rates, expected, rtol=1e-15, atol=1e-15)
    assert status == 0


#: What the compiled law may call: the C maths library and memset/memcpy, nothing else.
MATH = {"sin", "cos", "sincos", "sqrt", "fabs", "fmin", "fmax", "pow", "floor", "ceil", "memset", "memcpy"}


@pytest.mark.skipif(shutil.which("nm") is None, reason="no nm on the PATH")
@pytest.mark.parametrize("key", ["mp", "sr+null"])
def test_step_calls_no_allocator(built: dict[str, Any], key: str) -> None:
    """The built library's undefined symbols are libm's: no malloc, calloc, realloc, free, printf."""
    _, c, folder = built[key]
    listing = subprocess.run(
        ["nm", "-D", "--undefined-only", str(c.library)], check=True, capture_output=True, text=True
    )
    # Strong references only ("U"); the weak ones ("w": __cxa_finalize, __gmon_start__) come from crt.
    names = {
        line.split()[-1].split("@")[0] for line in listing.stdout.splitlines() if line.split()[:1] == ["U"]
    }
    assert names and names <= MATH, names - MATH
    for src in c.meta["sources"]:
        assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", (folder / src).read_text())
