"""The Basilisk module folder (:func:`qpsteer.codegen.basilisk.generate_basilisk`), without Basilisk.

Writing the folder needs CasADi only: what it holds, its generated momentum against the numpy
kinematics (compiled with the system C compiler), and its errors. Building and flying the module
need Basilisk and bsk-sdk: ``tests/test_basilisk_native.py`` (CI's Basilisk environment).
"""

from __future__ import annotations

import ctypes
import json
from pathlib import Path

import numpy as np
import pytest

import qpsteer
from qpsteer import laws
from qpsteer._cc import compile_shared
from qpsteer.codegen.basilisk import BASILISK_METADATA, generate_basilisk
from qpsteer.codegen.build import find_compiler
from qpsteer.errors import CompileError, ParameterError

ARRAY = qpsteer.pyramid(54.73, 10.0)


def _cc() -> str | None:
    try:
        return find_compiler()
    except CompileError:
        return None


@pytest.mark.parametrize("failures", ["none", "single"])
def test_the_folder_holds_the_law_the_module_and_its_build(failures, tmp_path: Path) -> None:
    locked = qpsteer.cone(6).with_locked([4], [0.3])
    got = generate_basilisk(laws.get("sr"), locked, tmp_path, module="qpsteerCone", failures=failures)
    names = {p.name for p in tmp_path.iterdir()}
    assert {"qpsteerCone.h", "qpsteerCone.cpp", "qpsteerCone.i", "CMakeLists.txt", BASILISK_METADATA} <= names
    assert {"qpsteerCone_momentum.c", "qpsteerCone_momentum.h", "law"} <= names
    meta = json.loads((tmp_path / BASILISK_METADATA).read_text())
    assert meta["free"] == [0, 1, 2, 3, 5] and meta["locked"] == [4] and meta["locked_angles"] == [0.3]
    assert got.class_name == "QpsteerCone" and got.n_total == 6 and got.free == (0, 1, 2, 3, 5)
    cpp = (tmp_path / "qpsteerCone.cpp").read_text()
    assert "@" not in cpp.replace("@brief", "")  # every template key filled
    assert ("rates_failover" in cpp) == (failures == "single")
    header = (tmp_path / "qpsteerCone.h").read_text()
    assert f"bool canLock() const {{ return {'true' if failures == 'single' else 'false'}; }}" in header
    cmake = (tmp_path / "CMakeLists.txt").read_text()
    assert "find_package(bsk-sdk CONFIG REQUIRED)" in cmake and "qpsteerCone_momentum.c" in cmake


@pytest.mark.skipif(_cc() is None, reason="no C compiler")
def test_the_generated_momentum_is_the_array_s(tmp_path: Path) -> None:
    """The module's ``omega x h`` uses CasADi's C of momentum_expr: equal to array.momentum."""
    array = qpsteer.cone(6).with_locked([4], [0.3])
    generate_basilisk(laws.get("sr"), array, tmp_path, module="qpsteerMomentum")
    lib = compile_shared(find_compiler(), [tmp_path / "qpsteerMomentum_momentum.c"], tmp_path / "libm.so")
    fn = ctypes.CDLL(str(lib)).qpsteerMomentum_momentum
    p = ctypes.POINTER(ctypes.c_double)
    whole = array.parent
    rng = np.random.default_rng(3)
    for _ in range(20):
        theta = rng.uniform(-np.pi, np.pi, whole.n)
        h = np.zeros(3)
        arg = (p * 2)(theta.ctypes.data_as(p))
        res = (p * 2)(h.ctypes.data_as(p))
        iw = (ctypes.c_longlong * 8)()
        w = (ctypes.c_double * 64)()
        assert fn(arg, res, iw, w, 0) == 0
        np.testing.assert_allclose(h, whole.momentum(theta), rtol=1e-14, atol=1e-13)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"module": "Bad-name"}, "lower-camel-case"),
        ({"module": "qpsteer_steering"}, "lower-camel-case"),
        ({"failures": "double"}, "failures must be one of none, single"),
        ({"rate_limit": 0.0}, "rate_limit must be a number > 0"),
    ],
)
def test_bad_arguments_are_named(kwargs, match, tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=match):
        generate_basilisk(laws.get("sr"), ARRAY, tmp_path, **kwargs)


def test_a_law_the_array_cannot_fly_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="4 CMGs"):
        generate_basilisk(laws.get("sr+null"), qpsteer.cone(6), tmp_path)


def test_the_command_line_writes_the_module(tmp_path: Path, capsys) -> None:
    from qpsteer import cli
    from qpsteer.cli.common import EXIT_OK

    out = tmp_path / "steer"
    argv = ["codegen", "--law", "sr", "--array", "cone:6,locked=5", "--basilisk", "--module", "qpsteerCli"]
    assert cli.main([*argv, "--failures", "single", "--out", str(out)]) == EXIT_OK
    assert "as the Basilisk module qpsteerCli (class QpsteerCli)" in capsys.readouterr().out
    meta = json.loads((out / BASILISK_METADATA).read_text())
    assert meta["free"] == [0, 1, 2, 3, 4] and meta["locked"] == [5] and meta["failures"] == "single"


def test_building_without_the_extra_names_it(tmp_path: Path, capsys) -> None:
    import importlib.util

    from qpsteer import cli
    from qpsteer.cli.common import EXIT_USAGE

    if importlib.util.find_spec("bsk_sdk") is not None and importlib.util.find_spec("Basilisk") is not None:
        pytest.skip("Basilisk and bsk-sdk are installed here (tests/test_basilisk_native.py builds)")
    argv = ["codegen", "--law", "sr", "--array", "pyramid", "--basilisk", "--build", "--out", str(tmp_path)]
    assert cli.main(argv) == EXIT_USAGE
    assert 'pip install "qpsteer[basilisk-native]"' in capsys.readouterr().err
    assert (tmp_path / BASILISK_METADATA).is_file()  # the folder is written
