"""The generated C QP law (``qpsteer.codegen.qp_sources``) against the Python QP law and the QP's mathematics.

Each case writes the law's C source with :func:`emit_qp`, a header with the agreed interface
(``<PREFIX>N``, ``<prefix>info``, the prototypes), compiles both with the system C compiler
(``-O2 -std=c99 -shared -fPIC``) and calls the step through ctypes.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpsteer
from qpsteer.codegen.qp_sources import emit_qp, include_dirs
from qpsteer.errors import ParameterError
from qpsteer.laws import QPSteering
from qpsteer.qp import solve_exact

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on PATH")

PREFIX = "qpt_"

#: The Python reference laws get a step budget no solve reaches: the generated law has no time limit
#: (its active-set method has an iteration cap), so a Python step that falls back because OSQP ran out
#: of time on a loaded machine is not a difference of the laws. The budget changes no other answer.
BUDGET = {"step_budget": 60.0}

#: Symbols the generated step may take from outside its own file: the C maths library and memcpy/memset.
ALLOWED_IMPORTS = {"cos", "sin", "sincos", "sqrt", "fmin", "log", "exp", "frexp", "ldexp", "memcpy", "memset"}


def header(n: int, prefix: str) -> str:
    """The agreed interface of ``<prefix>steer.h`` for n gimbals."""
    up = prefix.upper()
    return f"""#ifndef {up}STEER_H
#define {up}STEER_H
#define {up}N {n}
typedef struct {{
    double particular[{n}]; double null[{n}]; double torque_error[3]; double m; double k; double lam;
    int singular; int fallback; int status; int iterations; int bound_active;
}} {prefix}info;
int {prefix}rates(const double theta[{n}], const double hdot[3], double t, double theta_dot[{n}],
    {prefix}info *info);
void {prefix}reset(void);
#endif
"""


def info_type(n: int) -> type[ctypes.Structure]:
    """The ctypes image of ``<prefix>info`` for n gimbals."""
    d = ctypes.c_double
    fields = [("particular", d * n), ("null", d * n), ("torque_error", d * 3)]
    fields += [("m", d), ("k", d), ("lam", d)]
    fields += [
        (name, ctypes.c_int) for name in ("singular", "fallback", "status", "iterations", "bound_active")
    ]
    return type(f"Info{n}", (ctypes.Structure,), {"_fields_": fields})


class CLaw:
    """The compiled law: ``rates(theta, hdot, t) -> (status, theta_dot, info)`` and ``reset()``."""

    def __init__(self, lib_path: Path, n: int) -> None:
        self.lib = ctypes.CDLL(str(lib_path))
        self.n = n
        self.info_cls = info_type(n)
        self.lib.qpt_rates.restype = ctypes.c_int
        self.lib.qpt_reset.restype = None
        self.path = lib_path

    def rates(self, theta: Any, hdot: Any, t: float = 0.0) -> tuple[int, np.ndarray, Any]:
        n = self.n
        out = (ctypes.c_double * n)()
        info = self.info_cls()
        th = (ctypes.c_double * n)(*[float(v) for v in theta])
        hd = (ctypes.c_double * 3)(*[float(v) for v in hdot])
        status = self.lib.qpt_rates(th, hd, ctypes.c_double(t), out, ctypes.byref(info))
        return status, np.array(out[:]), info

    def reset(self) -> None:
        self.lib.qpt_reset()


def build(law: QPSteering, array: qpsteer.CMGArray, out: Path) -> CLaw:
    """Emit, compile (warnings are errors) and load ``law`` on ``array`` in the folder ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{PREFIX}steer.h").write_text(header(array.n, PREFIX))
    sources = emit_qp(law, array, out, PREFIX)
    lib = out / f"lib{PREFIX}qp.so"
    flags = [
        "-O2",
        "-std=c99",
        "-ffp-contract=off",
        "-Wall",
        "-Wextra",
        "-pedantic",
        "-Werror",
        "-shared",
        "-fPIC",
    ]
    incs = [f"-I{d}" for d in include_dirs(out)]
    assert CC is not None
    subprocess.run([CC, *flags, *incs, *map(str, sources), "-o", str(lib), "-lm"], check=True, timeout=120)
    return CLaw(lib, array.n)


@pytest.fixture(scope="module")
def compiled(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., CLaw]:
    """Build each (law, array, parameters) once per module: ``compiled(name, array, key, **params)``."""
    cache: dict[tuple[str, str, str], CLaw] = {}

    def get(name: str, array: qpsteer.CMGArray, key: str, **params: Any) -> CLaw:
        ident = (name, key, repr(sorted(params.items())))
        if ident not in cache:
            law = qpsteer.laws.get(name, **params)
            cache[ident] = build(law, array, tmp_path_factory.mktemp(f"qp{len(cache)}"))
        return cache[ident]

    return get


def random_states(n: int, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random angles and requests of sizes 0.1, 1 and 3 N m (the box active on about a third to a half)."""
    rng = np.random.default_rng(seed)
    sizes = rng.choice([0.1, 1.0, 3.0], size=count)
    return [(rng.uniform(-np.pi, np.pi, n), rng.normal(size=3) * s) for s in sizes]


def compare(
    c_law: CLaw, law: QPSteering, array: qpsteer.CMGArray, states: list[tuple[np.ndarray, np.ndarray]]
) -> tuple[int, int]:
    """Assert C == Python on every state; return (steps with a bound active, steps without)."""
    active = 0
    for i, (theta, hdot) in enumerate(states):
        step = law.rates(array, theta, hdot)
        status, rates, info = c_law.rates(theta, hdot, t=0.01 * i)
        where = f"state {i}: theta={theta.tolist()}, hdot={hdot.tolist()}, python status {step.status!r}"
        np.testing.assert_allclose(rates, step.theta_dot, rtol=0, atol=1e-8, err_msg=where)
        np.testing.assert_allclose(info.particular[:], step.particular, rtol=0, atol=1e-8, err_msg=where)
        np.testing.assert_allclose(info.null[:], step.null, rtol=0, atol=1e-8, err_msg=where)
        np.testing.assert_allclose(info.torque_error[:], step.torque_error, rtol=0, atol=1e-8, err_msg=where)
        assert math.isclose(info.m, step.m, rel_tol=1e-12, abs_tol=1e-300), where
        assert math.isclose(info.k, step.k, rel_tol=1e-12), where
        assert math.isclose(info.lam, step.lam, rel_tol=1e-12), where
        assert bool(info.fallback) == step.fallback, where
        assert bool(info.bound_active) == step.bound_active, where
        assert info.singular == int(step.singular) == 0, where
        assert status == info.status == (2 if step.fallback else 0), where
        active += step.bound_active
    return active, len(states) - active


@pytest.mark.slow
@pytest.mark.parametrize("name", ["qp-sr", "qp-sr+null"])
def test_random_states_pyramid(compiled: Callable[..., CLaw], name: str) -> None:
    array = qpsteer.pyramid()
    c_law = compiled(name, array, "pyramid")
    active, inactive = compare(
        c_law, qpsteer.laws.get(name, **BUDGET), array, random_states(4, 2500, seed=13)
    )
    assert active > 500 and inactive > 500  # both the box-active and the closed-form path are covered


@pytest.mark.slow
def test_other_parameters_and_rotors(compiled: Callable[..., CLaw]) -> None:
    """Unequal rotor momenta, the normalised null term, another schedule, cap and rate limit; n = 3."""
    array = qpsteer.cone(4, h0=[1.0, 2.0, 1.5, 0.5])
    params = {
        "rate_limit": [1.5] * 4,
        "k0": 0.05,
        "k_max": 0.3,
        "m_cr": 0.8,
        "lam_max": 2.0,
        "normalize": True,
    }
    c_law = compiled("qp-sr+null", array, "cone4-h0", **params)
    active, inactive = compare(
        c_law, qpsteer.laws.get("qp-sr+null", **params, **BUDGET), array, random_states(4, 400, 9)
    )
    assert active > 50 and inactive > 50
    three = qpsteer.cone(3)
    compare(
        compiled("qp-sr", three, "cone3"),
        qpsteer.laws.get("qp-sr", **BUDGET),
        three,
        random_states(3, 300, 10),
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    ("key", "make"), [("cone5", lambda: qpsteer.cone(5)), ("roof6", lambda: qpsteer.roof(3))]
)
def test_random_states_other_n(compiled: Callable[..., CLaw], key: str, make: Any) -> None:
    """n != 4: "qp-sr" equals the Python law, whose Gram matrix is summed in the C's order.

    With ``J.T @ J`` from a BLAS kernel (FMA) the Python rates moved by up to ~6e-8 rad/s along the
    null space, where the QP's curvature is only ``c = k + 1e-8``; ``qpsteer.qp.problem._gram`` sums
    it in plain floats, as the C does, so they agree to 1e-14.
    """
    array = make()
    c_law = compiled("qp-sr", array, key)
    active, inactive = compare(
        c_law, qpsteer.laws.get("qp-sr", **BUDGET), array, random_states(array.n, 800, seed=5)
    )
    assert active > 100 and inactive > 100


def test_requests_of_every_size(compiled: Callable[..., CLaw]) -> None:
    """Zero, tiny, huge and nearly-linear-program requests (LINEAR_LIMIT), and near-singular states."""
    array = qpsteer.pyramid()
    rng = np.random.default_rng(3)
    sizes = [0.0, 1e-120, 1e-50, 1e-4, 1e4, 1e6, 1e9, 1e12, 1e20, 1e300]
    states = [(rng.uniform(-np.pi, np.pi, 4), rng.normal(size=3) * s) for s in sizes for _ in range(30)]
    singular = np.array([-np.pi / 2, 0.0, np.pi / 2, 0.0])  # the elliptic singular state along x: m = 0
    assert array.state(singular).m < 1e-15
    states += [
        (singular + rng.normal(size=4) * e, rng.normal(size=3))
        for e in (0, 1e-12, 1e-8, 1e-4)
        for _ in range(30)
    ]
    for name in ("qp-sr", "qp-sr+null"):
        law = qpsteer.laws.get(name, **BUDGET)
        compare(compiled(name, array, "pyramid"), law, array, states)
        statuses = {law.rates(array, th, hd).status for th, hd in states}
        assert "nearly a linear program (exact active set)" in statuses  # that path is exercised


@pytest.mark.slow
@pytest.mark.parametrize("maneuver", ["x_axis", "corner"])
@pytest.mark.parametrize("name", ["qp-sr", "qp-sr+null"])
def test_paper_maneuver_states(compiled: Callable[..., CLaw], maneuver: str, name: str) -> None:
    """Every sample of the Python law's trajectory on the paper's maneuver, in order (the C warm-started)."""
    man = qpsteer.load_maneuver(maneuver)
    law = qpsteer.laws.get(name, **man.params_for(name), **BUDGET)
    traj = qpsteer.simulate(man.array, law, man, method="sampled")
    assert traj.status == "success"
    c_law = compiled(name, man.array, f"{maneuver}", **man.params_for(name))
    c_law.reset()
    states = [(th, man.hdot(float(t))) for t, th in zip(traj.t, traj.theta)]
    compare(c_law, law, man.array, states)


def test_exact_minimiser(compiled: Callable[..., CLaw]) -> None:
    """The C rates are the box QP's minimiser, by independent numpy transcriptions of the mathematics.

    With a bound active: :func:`qpsteer.qp.solve_exact` (every active set enumerated; at n = 4 the free
    block is at most 3 x 3 and well conditioned). Without: the closed form
    ``J^T (J J^T + c I)^-1 hdot + x_ref``, ``c = k + 1e-8`` (the 4 x 4 P has condition ~1/c there).
    """
    array = qpsteer.pyramid()
    counts = [0, 0]
    for name in ("qp-sr", "qp-sr+null"):
        law = qpsteer.laws.get(name)
        c_law = compiled(name, array, "pyramid")
        for theta, hdot in random_states(4, 150, seed=21):
            _, rates, info = c_law.rates(theta, hdot)
            state = array.state(theta)
            J = state.jacobian()
            if info.bound_active:
                reference = solve_exact(law.box_qp(array, theta, hdot))
            else:
                x_ref = np.zeros(4) if law.null is None else np.array(law.null.compute(state)[0])
                c = law.gain(state.m) + 1e-8
                reference = J.T @ np.linalg.solve(J @ J.T + c * np.eye(3), hdot) + x_ref
            counts[int(info.bound_active)] += 1
            np.testing.assert_allclose(rates, reference, rtol=0, atol=1e-8)
            assert np.all(np.abs(rates) <= 2.0)
            np.testing.assert_allclose(info.torque_error[:], hdot - J @ rates, rtol=0, atol=1e-12)
            np.testing.assert_allclose(J @ np.array(info.null[:]), 0.0, atol=1e-12)
    assert min(counts) > 50


def test_warm_start_does_not_change_the_answer(compiled: Callable[..., CLaw]) -> None:
    """The same state after any history (and after reset) gives the same rates."""
    array = qpsteer.pyramid()
    c_law = compiled("qp-sr+null", array, "pyramid")
    states = random_states(4, 200, seed=8)
    c_law.reset()
    first = [c_law.rates(th, hd)[1] for th, hd in states]
    again = [c_law.rates(th, hd)[1] for th, hd in reversed(states)][::-1]
    np.testing.assert_allclose(np.array(again), np.array(first), rtol=0, atol=1e-12)


def test_non_finite_input(compiled: Callable[..., CLaw]) -> None:
    """NaN or inf in theta or hdot: status -1, zero rates, every field zero."""
    array = qpsteer.pyramid()
    c_law = compiled("qp-sr", array, "pyramid")
    good_th, good_hd = np.zeros(4), np.array([1.0, 0.0, 0.0])
    for bad in (math.nan, math.inf, -math.inf):
        for theta, hdot in ((np.array([0.0, bad, 0.0, 0.0]), good_hd), (good_th, np.array([0.0, 0.0, bad]))):
            status, rates, info = c_law.rates(theta, hdot)
            assert status == info.status == -1
            assert np.all(rates == 0.0) and info.m == 0.0 and not info.fallback
    assert c_law.rates(good_th, good_hd)[0] == 0


def test_no_allocator_or_other_library(compiled: Callable[..., CLaw]) -> None:
    """The compiled law calls nothing but the C maths library and memcpy/memset (no malloc, no I/O)."""
    nm = shutil.which("nm")
    if nm is None:
        pytest.fail("nm (binutils) is needed to list the library's imports")
    array = qpsteer.pyramid()
    for name in ("qp-sr", "qp-sr+null"):
        lib = compiled(name, array, "pyramid").path
        out = subprocess.run(
            [nm, "-D", "--undefined-only", str(lib)], capture_output=True, text=True, check=True
        )
        imported = {line.split()[-1].split("@")[0] for line in out.stdout.splitlines() if line.strip()}
        imported = {s for s in imported if not s.startswith("_")}  # the C runtime's own (__cxa_finalize, ...)
        assert imported <= ALLOWED_IMPORTS, sorted(imported - ALLOWED_IMPORTS)


@pytest.mark.parametrize(
    "params",
    [
        {"weights": [1.0, 2.0, 3.0]},
        {"gimbal_weights": [1.0, 1.0, 2.0, 1.0]},
        {"accel_limit": 10.0},
        {"bounds": ([-1.0] * 4, [1.0] * 4)},
        {"locked": [1]},
        {"hold": [0]},  # was generated as if every gimbal were free: the C moved the held one
        {"rate_limit": [1.0, 2.0, 2.0, 2.0]},
        {"m_cr": 1e-4},
    ],
)
def test_unsupported_parameters_named(tmp_path: Path, params: dict[str, Any]) -> None:
    law = qpsteer.laws.get("qp-sr", **params)
    with pytest.raises(ParameterError):
        emit_qp(law, qpsteer.pyramid(), tmp_path, PREFIX)
    assert not list(tmp_path.iterdir())


def test_bad_law_array_or_prefix(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="QPSteering"):
        emit_qp(qpsteer.laws.get("sr"), qpsteer.pyramid(), tmp_path, PREFIX)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="n = 4"):
        emit_qp(qpsteer.laws.get("qp-sr+null"), qpsteer.cone(5), tmp_path, PREFIX)
    for prefix in ("1abc", "a-b", "", "x y"):
        with pytest.raises(ParameterError, match="C identifier"):
            emit_qp(qpsteer.laws.get("qp-sr"), qpsteer.pyramid(), tmp_path, prefix)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["qp-sr", "qp-sr+null"])
def test_generated_folder_in_the_loop(tmp_path: Path, name: str) -> None:
    """Through the framework (generate, load): the C law in ``simulate`` reproduces the Python x_axis run."""
    from qpsteer.codegen import generate, load

    man = qpsteer.load_maneuver("x_axis")
    params = man.params_for(name)
    generate(qpsteer.laws.get(name, **params), man.array, tmp_path / name)
    c_law = load(tmp_path / name)
    py = qpsteer.simulate(man.array, qpsteer.laws.get(name, **params, **BUDGET), man, method="sampled")
    sil = qpsteer.simulate(man.array, c_law, man, method="sampled")
    assert sil.status == py.status == "success"
    np.testing.assert_allclose(sil.theta, py.theta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sil.theta_dot, py.theta_dot, rtol=0, atol=1e-8)
    np.testing.assert_allclose(sil.torque_error, py.torque_error, rtol=0, atol=1e-8)


def test_loaded_law_reports_the_python_status(tmp_path: Path) -> None:
    """Through load: a box-inactive C step has the Python law's status, a box-active one the C's own."""
    from qpsteer.codegen import generate, load
    from qpsteer.codegen.load import C_ACTIVE_SET
    from qpsteer.laws.qp import BOX_INACTIVE

    array = qpsteer.pyramid()
    generate(qpsteer.laws.get("qp-sr"), array, tmp_path / "qp")
    c_law = load(tmp_path / "qp")
    py_law = qpsteer.laws.get("qp-sr", **BUDGET)
    small = c_law.rates(array, np.zeros(4), [0.1, 0.0, 0.0])
    assert small.status == py_law.rates(array, np.zeros(4), [0.1, 0.0, 0.0]).status == BOX_INACTIVE
    big = c_law.rates(array, np.zeros(4), [5.0, 1.0, 0.0])  # far beyond what 2 rad/s can deliver
    assert big.status == C_ACTIVE_SET and big.iterations > 0 and big.bound_active
    assert np.max(np.abs(big.theta_dot)) <= 2.0 + 1e-12


def test_the_flight_c_and_the_native_kernel_share_one_c_source(tmp_path: Path) -> None:
    """The generated law ships the native kernel's steer_core.h as it is, and neither C target
    writes the formulas it holds (the Gram sums, the cofactor minors, Cramer's adjugate, the
    schedules) a second time."""
    import re

    from qpsteer import native
    from qpsteer.codegen.qp_sources import file_names

    emit_qp(qpsteer.laws.get("qp-sr+null"), qpsteer.pyramid(), tmp_path, PREFIX)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(file_names(PREFIX))
    assert (tmp_path / f"{PREFIX}steer_core.h").read_bytes() == native.CORE_HEADER.read_bytes()
    formulas = re.compile(r"\bp01\s*=|\bc00\s*=|\bc22\s*=|k0\s*/|pow\s*\(|a00\s*=")
    for path in [native.SOURCE, *(p for p in tmp_path.iterdir() if p.suffix == ".c")]:
        code = re.sub(r"/\*.*?\*/", "", path.read_text(encoding="utf-8"), flags=re.S)
        assert not formulas.findall(code), (path.name, formulas.findall(code))
    core = native.CORE_HEADER.read_text(encoding="utf-8")
    for name in ("qps_gram", "qps_cofactor4", "qps_solve3", "qps_sr_gain", "qps_null_gain"):
        assert re.search(rf"static inline \w+ {name}\(", core), name
