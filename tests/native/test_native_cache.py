"""The native kernel's cache: only a library built from these sources is loaded, else it is rebuilt."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from qpsteer import native
from qpsteer._cc import MANIFEST_SUFFIX, compile_shared, find_compiler, verified
from qpsteer.errors import CompileError

try:
    find_compiler()
    HAS_CC = True
except CompileError:
    HAS_CC = False
needs_cc = pytest.mark.skipif(not HAS_CC, reason="no C compiler")


@pytest.fixture(autouse=True)
def _fresh(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):
    monkeypatch.setenv("QPSTEER_CACHE", str(tmp_path / "cache"))
    native.reset()
    yield
    native.reset()


def _library() -> Path:
    kernel = native.damped_kernel()
    assert kernel is not None, native.status()
    return kernel.path


def _works() -> None:
    kernel = native.damped_kernel()
    assert kernel is not None and kernel.maxn >= 4, native.status()


@needs_cc
def test_the_built_library_has_its_manifest() -> None:
    lib = _library()
    assert lib.with_name(lib.name + MANIFEST_SUFFIX).is_file()
    assert verified(lib, native._inputs(find_compiler()))


_LOAD = """
import sys
from qpsteer import native
kernel = native.damped_kernel()
print(kernel.path if kernel is not None else "none: " + native.status())
"""


def _load_elsewhere(cache: Path) -> str:
    """The kernel's path as a fresh process loads it from ``cache`` (this one has it mapped)."""
    env = {**os.environ, "QPSTEER_CACHE": str(cache)}
    done = subprocess.run([sys.executable, "-c", _LOAD], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]  # a SIGBUS would be -7 (a hang detector timeout)
    return done.stdout.strip()


@needs_cc
def test_a_library_cut_short_is_rebuilt_not_loaded(tmp_path: Path) -> None:
    """Half a library passes dlopen's header checks and dies of SIGBUS when called: never loaded."""
    cache = tmp_path / "cache"
    lib = Path(_load_elsewhere(cache))
    whole = lib.read_bytes()
    lib.write_bytes(whole[: len(whole) // 2])
    assert _load_elsewhere(cache) == str(lib)
    assert len(lib.read_bytes()) == len(whole)  # rebuilt


@needs_cc
def test_a_library_without_its_manifest_or_with_another_is_rebuilt(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    lib = Path(_load_elsewhere(cache))
    manifest = lib.with_name(lib.name + MANIFEST_SUFFIX)
    # a library with the right name built from other C (a missing symbol): not what was built here
    other = tmp_path / "other.c"
    other.write_text("int qpsteer_native_version(void) { return 2; }\n")
    compile_shared(find_compiler(), [other], lib)
    assert _load_elsewhere(cache) == str(lib)
    assert verified(lib, native._inputs(find_compiler()))
    manifest.unlink()
    assert _load_elsewhere(cache) == str(lib) and manifest.is_file()


@needs_cc
@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX permissions")
def test_a_cache_under_a_folder_others_can_write_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)  # writable by others, no sticky bit: they could swap the cache folder
    monkeypatch.setenv("QPSTEER_CACHE", str(shared / "mine"))
    native.reset()
    with pytest.raises(OSError, match=r"a parent of .* is writable by its group or by others"):
        native._private_folder(shared / "mine" / "native")
    _works()  # the temporary folder is used instead
    assert "shared" not in str(native.damped_kernel().path)
    shared.chmod(0o777 | stat.S_ISVTX)  # with the sticky bit (as /tmp) it is fine
    native._private_folder(shared / "mine" / "native")


def test_no_compiler_falls_back_to_numpy_without_a_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    import warnings

    monkeypatch.setattr(native, "find_compiler", lambda: (_ for _ in ()).throw(CompileError("no cc")))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert native.damped_kernel() is None
    assert "numpy" in native.status()


@needs_cc
def test_a_build_that_fails_warns_and_falls_back(monkeypatch: pytest.MonkeyPatch) -> None:
    import qpsteer

    def broken(*args, **kwargs):
        raise CompileError("the compiler failed")

    monkeypatch.setattr(native, "build_verified", broken)
    with pytest.warns(RuntimeWarning, match="the batched laws use numpy"):
        assert native.damped_kernel() is None
    law = qpsteer.laws.get("sr")
    out = law.rates_batch(qpsteer.pyramid(), np.zeros((3, 4)), [1.0, 0.0, 0.0])
    assert np.isfinite(out.theta_dot).all()


def _sources(folder: Path, bodies: list[str]) -> list[Path]:
    paths = []
    for i, body in enumerate(bodies):
        path = folder / f"part{i}.c"
        path.write_text(body, encoding="utf-8")
        paths.append(path)
    return paths


def test_many_sources_are_compiled_in_parallel_and_linked_into_one_library(tmp_path: Path) -> None:
    """Three sources (more than one compiler run takes): objects, then one library with all of them."""
    import ctypes

    parts = [f"double qp_part{i}(double x) {{ return x * {i + 2}.0; }}\n" for i in range(3)]
    lib = compile_shared(find_compiler(), _sources(tmp_path, parts), tmp_path / "build" / "libparts.so")
    loaded = ctypes.CDLL(str(lib))
    for i in range(3):
        fn = getattr(loaded, f"qp_part{i}")
        fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
        assert fn(1.5) == 1.5 * (i + 2)
    assert sorted(p.name for p in (tmp_path / "build").iterdir()) == ["libparts.so"]  # no objects left


def test_one_broken_source_of_many_is_a_compile_error_naming_it_and_leaves_nothing(tmp_path: Path) -> None:
    parts = ["double a(double x) { return x; }\n", "double b(double x) { return x +; }\n", "int c;\n"]
    build = tmp_path / "build"
    with pytest.raises(CompileError, match=r"part1\.c"):
        compile_shared(find_compiler(), _sources(tmp_path, parts), build / "libparts.so")
    assert list(build.iterdir()) == []  # neither the library, its temporary file nor the objects
