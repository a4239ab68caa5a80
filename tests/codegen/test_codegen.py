"""qpsteer.codegen without a compiler: the CasADi step functions, the generated folder, the CLI.

The step functions of :mod:`qpsteer.codegen.paper_expressions` are what the C is generated from;
here they are evaluated by CasADi and held to the Python laws (the compiled C is held to them in
tests/codegen/test_codegen_build.py). The Jacobi SVD is checked against numpy's SVD.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpsteer
from qpsteer.cli import codegen as codegen_cli
from qpsteer.cli.common import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from qpsteer.codegen import generate
from qpsteer.codegen.build import find_compiler, read_metadata
from qpsteer.codegen.builders import law_function, registered
from qpsteer.codegen.expressions import OUTPUTS
from qpsteer.errors import CodegenUnavailableError, CompileError, ParameterError, QpsteerError

casadi = pytest.importorskip("casadi")

#: (registered name, parameters): the paper's laws and their variants.
VARIANTS = [
    ("mp", {}),
    ("sr", {}),
    ("sr", {"weights": (1.0, 2.0, 0.5, 1.0)}),
    ("sr", {"m_cr": 0.0, "k0": 0.0}),  # k = 0 everywhere: the SR law takes the SVD branch too
    ("null", {}),
    ("null", {"normalize": True, "lam_max": 2.0}),
    ("sr+null", {}),
    ("sr+null", {"normalize": True, "k0": 0.05, "k_max": 0.3, "m_cr": 0.8}),
]


def evaluate(f: Any, theta: np.ndarray, hdot: np.ndarray) -> dict[str, Any]:
    out = f(theta, hdot, 0.0)
    return {name: np.asarray(v, dtype=float).ravel() for name, v in zip(OUTPUTS, out)}


def assert_close(out: dict[str, Any], step: Any, hdot: np.ndarray, rtol: float) -> None:
    scale = max(float(np.max(np.abs(getattr(step, f)))) for f in ("theta_dot", "particular", "null")) or 1.0
    for f in ("theta_dot", "particular", "null"):
        np.testing.assert_allclose(out[f], getattr(step, f), rtol=0, atol=rtol * scale, err_msg=f)
    np.testing.assert_allclose(
        out["torque_error"], step.torque_error, rtol=0, atol=rtol * (np.max(np.abs(hdot)) + 4 * scale)
    )
    for f in ("m", "k", "lam"):
        assert abs(out[f][0] - getattr(step, f)) <= rtol * abs(getattr(step, f)), f
    assert bool(out["singular"][0]) == step.singular


def singular_state(array: qpsteer.CMGArray, u: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """Every torque axis perpendicular to u: each rotor turned onto +-(u in its gimbal plane)."""
    t0 = np.cross(array.gimbal_axes, array.rotor_axes)
    return np.array([np.arctan2(e * u @ t, e * u @ r) for e, r, t in zip(signs, array.rotor_axes, t0)])


@pytest.mark.parametrize(("name", "params"), VARIANTS)
def test_expression_equals_python_law(name: str, params: dict[str, Any]) -> None:
    law = qpsteer.laws.get(name, **params)
    array = qpsteer.pyramid()
    f = law_function(law, array)
    rng = np.random.default_rng(3)
    for _ in range(300):
        th, hd = rng.uniform(-np.pi, np.pi, 4), rng.normal(size=3)
        assert_close(evaluate(f, th, hd), law.rates(array, th, hd), hd, 1e-12)
    for _ in range(60):  # near singular states (1e-6 to 1e-4 rad away) and exactly singular ones
        u = rng.normal(size=3)
        th0 = singular_state(array, u / np.linalg.norm(u), rng.choice([-1.0, 1.0], 4))
        d = rng.normal(size=4)
        th = th0 + d / np.linalg.norm(d) * 10 ** rng.uniform(-6, -4)
        hd = rng.normal(size=3)
        assert_close(evaluate(f, th, hd), law.rates(array, th, hd), hd, 1e-6)
        out, step = evaluate(f, th0, hd), law.rates(array, th0, hd)
        assert all(np.all(np.isfinite(v)) for v in out.values())
        assert bool(out["singular"][0]) == step.singular
        np.testing.assert_allclose(
            out["particular"], step.particular, rtol=0, atol=1e-6 * np.max(np.abs(step.particular))
        )


def test_expression_on_other_arrays() -> None:
    """Any array: a larger rotor momentum (the normalisation by h_ref), a 6-CMG cone, a failed gimbal."""
    rng = np.random.default_rng(4)
    cases = [
        (qpsteer.pyramid(h0=10.0), ["mp", "sr", "null", "sr+null"]),
        (qpsteer.cone(6), ["mp", "sr"]),
        (qpsteer.pyramid().with_locked([3], [0.0]), ["mp", "sr"]),
    ]
    for array, names in cases:
        for name in names:
            law = qpsteer.laws.get(name)
            f = law_function(law, array)
            for _ in range(100):
                th, hd = rng.uniform(-np.pi, np.pi, array.n), rng.normal(size=3)
                assert_close(evaluate(f, th, hd), law.rates(array, th, hd), hd, 1e-12)


def test_null_motion_needs_four_cmgs() -> None:
    with pytest.raises(ParameterError, match="4 CMGs"):
        law_function(qpsteer.laws.get("null"), qpsteer.cone(6))


def test_jacobi_svd_equals_numpy() -> None:
    from qpsteer.codegen.paper_expressions import jacobi_svd

    J = casadi.SX.sym("J", 3, 5)
    w, v = jacobi_svd([[J[i, j] for j in range(5)] for i in range(3)])
    f = casadi.Function(
        "svd",
        [J],
        [casadi.vertcat(*[casadi.horzcat(*r) for r in w]), casadi.vertcat(*[casadi.horzcat(*c) for c in v])],
    )
    rng = np.random.default_rng(8)
    for scale in (1.0, 1e-8, 0.0):
        for _ in range(50):
            A = rng.normal(size=(3, 5))
            A[2] = A[0] + scale * A[2]  # nearly (or exactly) rank 2
            W, V = (np.asarray(x) for x in f(A))
            sv = np.sort(np.linalg.norm(W, axis=1))[::-1]
            np.testing.assert_allclose(sv, np.linalg.svd(A, compute_uv=False), rtol=0, atol=1e-14 * sv[0])
            np.testing.assert_allclose(V @ V.T, np.eye(3), atol=1e-14)  # V orthogonal, J^T V = W^T
            np.testing.assert_allclose(A.T @ V.T, W.T, atol=1e-14 * sv[0])


def test_registered_laws(tmp_path: Path) -> None:
    assert all(registered(qpsteer.laws.get(name, **params)) for name, params in VARIANTS)
    assert not registered(qpsteer.laws.get("dsea"))
    out = tmp_path / "unused"
    with pytest.raises(ParameterError, match="no C generator"):
        generate(qpsteer.laws.get("dsea"), qpsteer.pyramid(), out)
    # Refused before the folder is made (it was made first, and left empty in the working directory).
    assert not out.exists()
    with pytest.raises(ParameterError, match="hold"):
        generate(qpsteer.laws.get("qp-sr", hold=[0]), qpsteer.pyramid(), out)
    assert not out.exists()


def test_generate_writes_the_folder(tmp_path: Path) -> None:
    law = qpsteer.laws.get("sr+null")
    gen = generate(law, qpsteer.pyramid(), tmp_path / "out", prefix="fc_", theta0=[0.1, 0, 0, 0])
    names = {p.name for p in gen.files}
    expected = {"fc_steer.h", "fc_steer.c", "fc_casadi.c", "fc_casadi.h", "main.c", "bench.c", "Makefile",
                "CMakeLists.txt", "fc_law.json"}  # fmt: skip
    assert names == expected and all(p.is_file() for p in gen.files)
    header = (tmp_path / "out" / "fc_steer.h").read_text()
    assert "#define FC_N 4" in header
    assert (
        "int fc_rates(const double theta[FC_N], const double hdot[3], double t, double theta_dot[FC_N],"
        in header
    )
    fields = ["particular[FC_N]", "null[FC_N]", "torque_error[3]", "m;", "k;", "lam;", "singular;",
              "fallback;", "status;", "iterations;", "bound_active;"]  # fmt: skip
    positions = [header.index(f) for f in fields]
    assert positions == sorted(positions)  # the agreed struct order
    assert "void fc_reset(void);" in header
    assert "{0.1, 0.0, 0.0, 0.0}" in (tmp_path / "out" / "main.c").read_text()
    for p in gen.files:
        assert not re.search(r"@[A-Z0-9_]+@", p.read_text()), p  # every placeholder filled
    meta = read_metadata(tmp_path / "out")
    assert meta["law"] == "sr+null" and meta["n"] == 4 and meta["sources"] == ["fc_casadi.c", "fc_steer.c"]
    for src in ("fc_casadi.c", "fc_steer.c"):
        text = (tmp_path / "out" / src).read_text()
        assert "malloc" not in text and "calloc" not in text and "free(" not in text


@pytest.mark.parametrize("prefix", ["", "1abc", "a-b", "x" * 40, 3])
def test_bad_prefix(prefix: Any, tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="prefix"):
        generate(qpsteer.laws.get("mp"), qpsteer.pyramid(), tmp_path, prefix=prefix)


def test_qp_law_without_qp_sources(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "qpsteer.codegen.qp_sources", None)
    with pytest.raises(CodegenUnavailableError, match="cannot be generated"):
        generate(qpsteer.laws.get("qp-sr"), qpsteer.pyramid(), tmp_path)
    assert issubclass(CodegenUnavailableError, NotImplementedError)


def test_no_compiler(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(CompileError, match="no C compiler"):
        find_compiler()
    assert issubclass(CompileError, RuntimeError) and issubclass(CompileError, QpsteerError)


def test_read_metadata_of_empty_folder(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="no generated law"):
        read_metadata(tmp_path)


@pytest.fixture
def run(monkeypatch: pytest.MonkeyPatch) -> Any:
    """``qpsteer.cli.main`` with the codegen plugin registered."""
    from qpsteer import cli

    monkeypatch.setattr(cli, "PLUGINS", (codegen_cli,))
    return cli.main


def test_cli_writes_folder(run: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        run(["codegen", "--law", "null:normalized", "--array", "pyramid", "--out", str(tmp_path / "a")])
        == EXIT_OK
    )
    assert read_metadata(tmp_path / "a")["law"] == "null:normalized"
    assert "wrote null:normalized (4 CMGs)" in capsys.readouterr().out
    assert (
        run(
            ["codegen", "--law", "sr", "--problem", "x_axis", "--out", str(tmp_path / "b"), "--prefix", "xa_"]
        )
        == EXIT_OK
    )
    assert (tmp_path / "b" / "xa_steer.h").is_file()


@pytest.mark.parametrize(
    "argv",
    [
        ["codegen", "--law", "nope", "--array", "pyramid", "--out", "x"],
        ["codegen", "--law", "dsea", "--array", "pyramid", "--out", "x"],
        ["codegen", "--law", "ikp", "--array", "pyramid", "--out", "x"],
        ["codegen", "--law", "mp", "--out", "x"],
        ["codegen", "--law", "mp", "--out", "x"],  # neither --problem nor --array
        ["codegen", "--law", "mp", "--array", "cube", "--out", "x"],
        ["codegen", "--law", "mp", "--array", "pyramid", "--out", "x", "--prefix", "9x"],
        ["codegen", "--law", "mp", "--problem", "no_such_problem", "--out", "x"],
    ],
)
def test_cli_usage_errors(run: Any, argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert run(argv) == EXIT_USAGE


def test_cli_help(run: Any, capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["codegen", "--help"]) == EXIT_OK
    text = capsys.readouterr().out
    assert "--law" in text and "--problem" in text and "exit status" in text


def test_one_law_per_folder(tmp_path: Path) -> None:
    generate(qpsteer.laws.get("mp"), qpsteer.pyramid(), tmp_path, prefix="a_")
    generate(qpsteer.laws.get("sr"), qpsteer.pyramid(), tmp_path, prefix="a_")  # the same prefix: replaced
    assert read_metadata(tmp_path)["law"] == "sr"
    with pytest.raises(ParameterError, match="one law per folder"):
        generate(qpsteer.laws.get("mp"), qpsteer.pyramid(), tmp_path, prefix="b_")


def test_cli_build_without_compiler(run: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert (
        run(["codegen", "--law", "mp", "--array", "pyramid", "--out", str(tmp_path / "o"), "--build"])
        == EXIT_FAILED
    )
    assert (tmp_path / "o" / "qpsteer_steer.h").is_file()
