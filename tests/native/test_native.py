"""The compiled kernel of :mod:`qpsteer.native`: bitwise the numpy path, its fallbacks and its cache.

The kernel performs the numpy path's operations in the same order and computes no transcendental
function (it takes numpy's cosines and sines): every field of every row must be *equal* (not close)
to the numpy row on any CPU, on random, singular and near-singular states (rows the kernel hands
back to numpy included), for the laws it computes, on the arrays of ``test_rates_batch``; also with
numpy's functions one ulp off libm's, and the kernel may call no libm function but sqrt and fmin.
``test_rates_batch`` holds the same laws (now on the kernel) to ``law.rates`` at 1e-12.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading

import numpy as np
import pytest
from conftest import ARRAYS, states

import qpsteer
from qpsteer import native
from qpsteer._cc import find_compiler
from qpsteer.errors import CompileError, MagnitudeError
from qpsteer.laws import SRInverse, batch
from qpsteer.laws.batch_native import MIN_ROWS_PER_THREAD

try:
    find_compiler()
    HAVE_CC = True
except CompileError:
    HAVE_CC = False

needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler: the kernel cannot be built")

#: (law, parameters) the kernel computes: the paper's four laws and the normalized null motion.
NATIVE_LAWS = [
    ("mp", {}),
    ("sr", {}),
    ("sr", {"k0": 0.3, "k_max": 0.5, "m_cr": 1.5}),
    ("null", {}),
    ("null", {"normalize": True}),
    ("sr+null", {}),
    ("sr+null", {"normalize": True, "lam_max": 1.0}),
]


def numpy_batch(law, array, theta, hdot, t, monkeypatch):
    """The numpy path's StepBatch (the kernel disabled for this call)."""
    with monkeypatch.context() as m:
        m.setattr(native, "ENABLED", False)
        out = law.rates_batch(array, theta, hdot, t)
    assert out.kernel == "numpy"
    return out


def assert_identical(a, b) -> None:
    """Every per-state field of two StepBatches is equal, element for element (NaN nowhere)."""
    for f in a.field_names():
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and x.dtype == y.dtype, f
        assert np.array_equal(x, y), (f, np.flatnonzero(x != y)[:5])


#: Every elementwise transcendental function of numpy: one whose SIMD code may differ from libm's
#: (``np.power`` does in 5 % of its values on AVX-512; ``np.sin`` did in numpy 1.22-1.24).
TRANSCENDENTAL = (
    "sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "sinh", "cosh", "tanh", "arcsinh",
    "arccosh", "arctanh", "exp", "exp2", "expm1", "log", "log2", "log10", "log1p", "logaddexp",
    "power", "float_power", "cbrt", "hypot",
)  # fmt: skip
#: math.h functions and their float / long double forms, with the GNU extensions (sincos, exp10).
_MATH_H = (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh", "acosh",
    "atanh", "exp", "exp2", "expm1", "exp10", "log", "log2", "log10", "log1p", "logb", "pow", "cbrt",
    "hypot", "erf", "erfc", "tgamma", "lgamma", "sincos", "fma", "sqrt", "fmin", "fmax", "fabs",
    "floor", "ceil", "round", "trunc", "fmod", "remainder", "ldexp", "frexp", "modf", "nearbyint",
    "rint", "lrint", "llrint", "lround",
)  # fmt: skip
LIBM = {f"{name}{suffix}" for name in _MATH_H for suffix in ("", "f", "l")}


def _one_ulp_off(fn):
    """``fn`` with every float result moved up by one ulp: numpy as it could be on another CPU."""

    def shifted(*args, **kwargs):
        out = fn(*args, **kwargs)
        return np.nextafter(out, np.inf) if np.asarray(out).dtype.kind == "f" else out

    return shifted


def test_the_kernel_calls_no_libm_function_that_differs_by_cpu():
    """damped.c and steer_core.h call only LIBM_CALLS of libm (sqrt, fmin), include only math.h,
    stddef.h and the shared header."""
    import re

    source = "\n".join(path.read_text(encoding="utf-8") for path in native.SOURCES)
    code = re.sub(r"/\*.*?\*/", "", source, flags=re.S)  # comments may name functions
    called = set(re.findall(r"\b([A-Za-z_]\w*)\s*\(", code))
    assert called & LIBM == set(native.LIBM_CALLS), sorted(called & LIBM)
    assert set(re.findall(r"#include\s*<([^>]+)>", code)) == {"math.h", "stddef.h"}
    assert set(re.findall(r'#include\s*"([^"]+)"', code)) == {native.CORE_HEADER.name}


@needs_cc
@pytest.mark.skipif(shutil.which("nm") is None, reason="no nm (binutils): the source test holds")
def test_the_built_kernel_imports_no_libm_function_that_differs_by_cpu():
    """The library the compiler built imports no function of libm but LIBM_CALLS (nm's view of it)."""
    nm = str(shutil.which("nm"))
    lib = native.damped_kernel().path
    listed = subprocess.run([nm, "-D", "--undefined-only", str(lib)], capture_output=True, text=True)
    assert listed.returncode == 0, listed.stderr
    imported = {line.split()[-1].split("@")[0] for line in listed.stdout.splitlines() if line.strip()}
    assert imported & LIBM <= set(native.LIBM_CALLS), sorted(imported & LIBM)


@needs_cc
@pytest.mark.parametrize(("name", "params"), NATIVE_LAWS, ids=[f"{n}{p or ''}" for n, p in NATIVE_LAWS])
def test_bitwise_when_numpys_functions_are_not_libms(name, params, monkeypatch):
    """Every numpy transcendental one ulp off libm (a CPU whose SIMD code differs): still bitwise.

    The kernel takes numpy's cosines and sines and calls no other transcendental; the numpy path
    calls none but those: so the two paths agree whatever numpy's functions return.
    """
    array = qpsteer.pyramid()
    law = qpsteer.laws.get(name, **params)
    theta, hdot = states(array, np.random.default_rng(12))
    before = numpy_batch(law, array, theta, hdot, 0.0, monkeypatch)
    for fn in TRANSCENDENTAL:
        monkeypatch.setattr(np, fn, _one_ulp_off(getattr(np, fn)))
    slow = numpy_batch(law, array, theta, hdot, 0.0, monkeypatch)
    assert not np.array_equal(slow.theta_dot, before.theta_dot)  # the shifted functions were used
    fast = law.rates_batch(array, theta, hdot)
    assert fast.kernel == "c"
    assert_identical(fast, slow)


def _avx512_off() -> bool:
    asked = os.environ.get("NPY_DISABLE_CPU_FEATURES", "")
    return "X86_V4" in asked or "AVX512" in asked


@pytest.mark.skipif(not _avx512_off(), reason="only when CI switches numpy's AVX-512 dispatch off")
def test_numpys_avx512_dispatch_is_off_when_asked():
    """The CI run with NPY_DISABLE_CPU_FEATURES (.ci/run) really runs numpy's other code path."""
    core = getattr(np, "_core", None) or np.core  # numpy 2 and numpy 1
    features = core._multiarray_umath.__cpu_features__
    asked = os.environ["NPY_DISABLE_CPU_FEATURES"].replace(",", " ").split()
    assert asked and not any(features.get(f, False) for f in asked), asked


@pytest.fixture(autouse=True)
def _fresh_kernel():
    """Each test starts and ends with the default kernel state (the loaded kernel, if any)."""
    native.reset()
    yield
    native.reset()


@needs_cc
def test_available_with_a_compiler():
    assert native.available()
    assert native.status().startswith("native kernel loaded: ")
    assert native.damped_kernel().path.is_file()


@needs_cc
@pytest.mark.parametrize("array_name", list(ARRAYS))
@pytest.mark.parametrize(("name", "params"), NATIVE_LAWS, ids=[f"{n}{p or ''}" for n, p in NATIVE_LAWS])
def test_bitwise_equal_to_numpy(name, params, array_name, monkeypatch):
    array = ARRAYS[array_name]
    law = qpsteer.laws.get(name, **params)
    theta, hdot = states(array, np.random.default_rng(11))
    if "null" in name and array.n != 4:  # the nondirectional null motion needs 4 CMGs: numpy raises
        with pytest.raises(qpsteer.errors.ParameterError):
            law.rates_batch(array, theta, hdot, 0.2)
        return
    fast = law.rates_batch(array, theta, hdot, 0.2)
    assert fast.kernel == "c" and fast.vectorized
    assert_identical(fast, numpy_batch(law, array, theta, hdot, 0.2, monkeypatch))


@needs_cc
def test_singular_rows_go_back_to_numpy(monkeypatch):
    """mp at the elliptic singular state takes the truncated SVD: flagged singular, as numpy says."""
    array = qpsteer.pyramid()
    theta = np.random.default_rng(3).uniform(-np.pi, np.pi, (50, 4))
    theta[[4, 17]] = [-np.pi / 2, 0.0, np.pi / 2, 0.0]
    hdot = np.tile([1.0, 0.0, 0.0], (50, 1))
    for name in ("mp", "null", "sr+null"):
        law = qpsteer.laws.get(name)
        fast = law.rates_batch(array, theta, hdot)
        assert fast.kernel == "c"
        assert_identical(fast, numpy_batch(law, array, theta, hdot, 0.0, monkeypatch))
        assert np.all(np.isfinite(fast.theta_dot))
    assert list(np.flatnonzero(qpsteer.laws.get("mp").rates_batch(array, theta, hdot).singular)) == [4, 17]


@needs_cc
@pytest.mark.parametrize("workers", [1, 2, 3])
def test_threads_do_not_change_a_bit(workers, monkeypatch):
    """Rows split over threads (parts of MIN_ROWS_PER_THREAD and more) give the one-thread result."""
    array = qpsteer.pyramid()
    N = 3 * MIN_ROWS_PER_THREAD + 17
    rng = np.random.default_rng(5)
    theta, hdot = rng.uniform(-np.pi, np.pi, (N, 4)), rng.normal(size=(N, 3))
    law = qpsteer.laws.get("sr+null")
    monkeypatch.setattr(batch, "WORKERS", 1)
    one = law.rates_batch(array, theta, hdot)
    monkeypatch.setattr(batch, "WORKERS", workers)
    assert_identical(law.rates_batch(array, theta, hdot), one)


@needs_cc
def test_concurrent_callers(monkeypatch):
    """Four Python threads calling rates_batch at once each get their own exact result."""
    array = qpsteer.pyramid()
    law = qpsteer.laws.get("sr+null")
    rng = np.random.default_rng(9)
    inputs = [(rng.uniform(-np.pi, np.pi, (9000, 4)), rng.normal(size=(9000, 3))) for _ in range(4)]
    expected = [numpy_batch(law, array, th, hd, 0.0, monkeypatch) for th, hd in inputs]
    results: list = [None] * 4

    def work(i: int) -> None:
        for _ in range(3):
            results[i] = law.rates_batch(array, *inputs[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for got, want in zip(results, expected):
        assert got.kernel == "c"
        assert_identical(got, want)


@needs_cc
def test_strided_and_broadcast_inputs(monkeypatch):
    """Non-contiguous angles and a (3,) request give the rows of the contiguous call."""
    array = qpsteer.pyramid()
    law = qpsteer.laws.get("sr")
    big = np.random.default_rng(2).uniform(-np.pi, np.pi, (400, 8))
    theta = big[::2, 1::2]  # strided in both axes
    fast = law.rates_batch(array, theta, [0.3, -0.2, 0.5])
    assert fast.kernel == "c"
    want = numpy_batch(
        law, array, np.ascontiguousarray(theta), np.tile([0.3, -0.2, 0.5], (200, 1)), 0.0, monkeypatch
    )
    assert_identical(fast, want)
    assert fast.theta_dot.flags.c_contiguous


@needs_cc
def test_magnitude_error_on_the_kernel_path():
    theta = np.zeros((3, 4))
    hdot = np.array([[0.0, 0.0, 1.0], [2e12, 0.0, 0.0], [0.0, 1.0, 0.0]])
    with pytest.raises(MagnitudeError, match="2e\\+12"):
        qpsteer.laws.get("sr+null").rates_batch(qpsteer.pyramid(), theta, hdot)


def test_laws_the_kernel_does_not_compute_run_numpy():
    """Weights, an overridden schedule, another null term or another law: numpy (or a loop), and say so."""
    array = qpsteer.pyramid()
    theta = np.random.default_rng(4).uniform(-np.pi, np.pi, (20, 4))
    hdot = np.ones((20, 3))

    class Stiffer(SRInverse):
        def gain_batch(self, m):
            return super().gain_batch(m) * 2.0

        def gain(self, m):
            return super().gain(m) * 2.0

    cases = {
        "weighted sr": qpsteer.laws.get("sr", weights=(1.0, 2.0, 1.0, 2.0)),
        "subclass": Stiffer(),
        "sr+lg": qpsteer.laws.get("sr+lg"),
        "gsr": qpsteer.laws.get("gsr"),
        "qp-sr": qpsteer.laws.get("qp-sr"),
    }
    for label, law in cases.items():
        out = law.rates_batch(array, theta, hdot)
        assert out.kernel == "numpy", label
    assert qpsteer.laws.get("dsea").rates_batch(array, theta[:3], hdot[:3]).kernel == "loop"
    # the subclass's own schedule is the one used
    row = Stiffer().rates(array, theta[0], hdot[0])
    assert cases["subclass"].rates_batch(array, theta, hdot).k[0] == row.k


def test_disabled_uses_numpy(monkeypatch):
    monkeypatch.setattr(native, "ENABLED", False)
    assert native.damped_kernel() is None and not native.available()
    assert "disabled" in native.status()
    out = qpsteer.laws.get("sr+null").rates_batch(qpsteer.pyramid(), np.zeros((5, 4)), [1.0, 0.0, 0.0])
    assert out.kernel == "numpy" and np.all(np.isfinite(out.theta_dot))


@pytest.mark.slow
def test_environment_variable_disables():
    code = "import qpsteer.native as n; print(n.ENABLED, n.damped_kernel())"
    env = {**os.environ, "QPSTEER_NATIVE": "0"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "None"]


def test_no_compiler_falls_back_with_a_reason(monkeypatch, tmp_path):
    """A compiler that does not exist: numpy is used, nothing is raised, and status() says why."""
    monkeypatch.setenv("QPSTEER_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("PATH", str(tmp_path))  # no cc, gcc or clang either
    native.reset()
    assert native.damped_kernel() is None
    assert "unavailable" in native.status() and "no C compiler" in native.status()
    out = qpsteer.laws.get("mp").rates_batch(qpsteer.pyramid(), np.zeros((4, 4)), [0.0, 1.0, 0.0])
    assert out.kernel == "numpy"
    assert native.damped_kernel() is None  # the failure is remembered, not retried every call


@needs_cc
def test_a_failing_build_falls_back(monkeypatch, tmp_path):
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\necho 'fake compiler: refusing' >&2\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("QPSTEER_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    native.reset()
    with pytest.warns(RuntimeWarning, match="the batched laws use numpy"):  # a compiler that fails: said
        assert native.damped_kernel() is None
    assert "refusing" in native.status()


@needs_cc
def test_cache_is_reused_and_a_damaged_file_rebuilt(monkeypatch, tmp_path):
    monkeypatch.setenv("QPSTEER_CACHE", str(tmp_path))
    native.reset()
    first = native.damped_kernel()
    assert first is not None and first.path.parent == tmp_path / "native"
    stamp = first.path.stat().st_mtime_ns
    native.reset()
    again = native.damped_kernel()
    assert again.path == first.path and again.path.stat().st_mtime_ns == stamp  # loaded, not rebuilt
    native.reset()
    first.path.unlink()  # (a new file: overwriting the mapped library in place would crash this process)
    first.path.write_bytes(b"not a shared library")
    rebuilt = native.damped_kernel()
    assert rebuilt is not None and rebuilt.path == first.path
    out = qpsteer.laws.get("sr").rates_batch(qpsteer.pyramid(), np.zeros((3, 4)), [1.0, 2.0, 3.0])
    assert out.kernel == "c"


@needs_cc
def test_simulate_batch_equals_on_either_kernel(monkeypatch):
    """A batched simulation on the kernel equals the numpy one exactly (runs, metrics, final state)."""
    array = qpsteer.pyramid()
    d = np.random.default_rng(8).normal(size=(40, 3))
    hdot = d / np.linalg.norm(d, axis=1, keepdims=True)
    law = qpsteer.laws.get("sr+null")
    fast = qpsteer.simulate_batch(array, law, hdot, 1.5, dt=0.01)
    monkeypatch.setattr(native, "ENABLED", False)
    slow = qpsteer.simulate_batch(array, law, hdot, 1.5, dt=0.01)
    assert (fast.kernel, slow.kernel) == ("c", "numpy")
    for f in ("final_theta", "final_h", "min_m", "t_min_m", "max_rate"):
        assert np.array_equal(getattr(fast, f), getattr(slow, f)), f
    assert list(fast.status) == list(slow.status)


def _child_sum(q, law, array, theta, hdot) -> None:
    q.put(law.rates_batch(array, theta, hdot).theta_dot.tobytes())


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork is POSIX only")
@pytest.mark.parametrize("use_native", [True, False])
def test_forked_child_after_a_threaded_batch(use_native, monkeypatch):
    """A process forked after a threaded batch (a process pool's worker) computes, and does not hang.

    The parent's batch threads do not exist in the child: the child must start its own pool.
    """
    import multiprocessing

    monkeypatch.setattr(native, "ENABLED", use_native)
    monkeypatch.setattr(batch, "WORKERS", 2)
    array = qpsteer.pyramid()
    law = qpsteer.laws.get("sr+null")
    rng = np.random.default_rng(12)
    N = max(2 * batch.CHUNK, 4 * MIN_ROWS_PER_THREAD) + 5
    theta, hdot = rng.uniform(-np.pi, np.pi, (N, 4)), rng.normal(size=(N, 3))
    want = law.rates_batch(array, theta, hdot)  # the parent's pool threads now exist
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    child = ctx.Process(target=_child_sum, args=(q, law, array, theta, hdot))
    child.start()
    try:
        got = q.get(timeout=60)
    finally:
        child.join(10)
        if child.is_alive():
            child.kill()
    assert got == want.theta_dot.tobytes()


def test_module_command_in_process(capsys, monkeypatch):
    from qpsteer.native.__main__ import main

    assert main([]) == (0 if HAVE_CC else 1)
    assert "cache: " in capsys.readouterr().out
    monkeypatch.setattr(native, "ENABLED", False)
    assert main([]) == 1 and "disabled" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize(
    ("env", "code", "text"), [({}, 0, "loaded"), ({"QPSTEER_NATIVE": "0"}, 1, "disabled")]
)
def test_module_command(env, code, text):
    if code == 0 and not HAVE_CC:
        code, text = 1, "unavailable"
    done = subprocess.run(
        [sys.executable, "-m", "qpsteer.native"], env={**os.environ, **env}, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert done.returncode == code, done.stderr
    assert text in done.stdout and "cache: " in done.stdout


@needs_cc
@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX permissions")
def test_a_folder_others_can_write_is_refused(monkeypatch, tmp_path):
    """No library is loaded from (or built into) a cache folder that its group or others can write."""
    shared = tmp_path / "shared"
    (shared / "native").mkdir(parents=True)
    (shared / "native").chmod(0o777)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("QPSTEER_CACHE", str(shared))
    monkeypatch.setattr("tempfile.tempdir", str(tmp))
    native.reset()
    kernel = native.damped_kernel()  # the private temporary folder instead
    assert kernel is not None and kernel.path.parent == tmp / f"qpsteer-{os.getuid()}"
    assert not list((shared / "native").iterdir())
    assert (kernel.path.parent.stat().st_mode & 0o077) == 0
    native.reset()
    kernel.path.parent.chmod(0o777)  # now both are writable by others: numpy, and status says why
    with pytest.warns(RuntimeWarning, match="the batched laws use numpy"):
        assert native.damped_kernel() is None
    assert "writable by its group or by others" in native.status()
    kernel.path.parent.chmod(0o700)


@needs_cc
def test_prepare_checks_shapes():
    kernel = native.damped_kernel()
    theta, hdot = np.zeros((5, 4)), np.zeros((5, 3))
    geometry = (np.zeros((3, 4)), np.zeros((3, 4)), 1.0, 1.0, 1e-3)
    with pytest.raises(qpsteer.errors.ShapeError, match="do not match"):
        kernel.prepare(geometry, theta, hdot, (0, 0.0, 0.0, 0.0), (0, 0.0, 0.0, 1e-6), kernel.outputs(6, 4))
    with pytest.raises(ValueError):  # ShapeError is a ValueError too
        kernel.prepare(
            geometry, theta, hdot[:4], (0, 0.0, 0.0, 0.0), (0, 0.0, 0.0, 1e-6), kernel.outputs(5, 4)
        )
