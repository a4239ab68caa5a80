"""A generated folder is code: only what was built from its own sources is loaded, names are checked."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import qpsteer
from qpsteer._cc import MANIFEST_SUFFIX, compile_shared, find_compiler
from qpsteer.codegen import generate
from qpsteer.codegen.build import build_shared, read_metadata
from qpsteer.codegen.load import load
from qpsteer.errors import CompileError, ParameterError

pytest.importorskip("casadi")
try:
    find_compiler()
    HAS_CC = True
except CompileError:
    HAS_CC = False
needs_cc = pytest.mark.skipif(not HAS_CC, reason="no C compiler")


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    out = tmp_path / "law"
    generate(qpsteer.laws.get("sr"), qpsteer.pyramid(), out, prefix="t_")
    return out


def _meta(folder: Path) -> dict:
    return json.loads((folder / "t_law.json").read_text())


def _write_meta(folder: Path, meta: dict) -> None:
    (folder / "t_law.json").write_text(json.dumps(meta))


@needs_cc
def test_a_planted_library_is_rebuilt_not_loaded(folder: Path, tmp_path: Path) -> None:
    """A folder handed over with a library in build/ that its sources did not make: compiled again."""
    lib = build_shared(folder)
    evil = tmp_path / "evil.c"
    evil.write_text("int t_rates(void) { return -99; }\nvoid t_reset(void) {}\n")
    lib.unlink()
    lib.with_name(lib.name + MANIFEST_SUFFIX).unlink()
    compile_shared(find_compiler(), [evil], lib)  # same name, other code, no manifest
    law = load(folder)
    step = law.rates(qpsteer.pyramid(), np.zeros(4), [1.0, 0.0, 0.0])
    ref = qpsteer.laws.get("sr").rates(qpsteer.pyramid(), np.zeros(4), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(step.theta_dot, ref.theta_dot, atol=1e-12)  # the folder's own law ran
    # a library changed after it was built (its manifest's digest no longer matches): rebuilt too
    # (written beside it and renamed over it: this process has the library mapped, and changing a
    # mapped library in place would crash it at exit)
    changed = lib.with_name("changed.so")
    changed.write_bytes(lib.read_bytes()[:-16] + b"\0" * 16)
    changed.replace(lib)
    assert build_shared(folder) == lib and lib.with_name(lib.name + MANIFEST_SUFFIX).is_file()


@pytest.mark.parametrize("source", ["../evil.c", "/etc/passwd", "sub/../../x.c", ""])
def test_sources_outside_the_folder_are_refused(folder: Path, source: str) -> None:
    meta = _meta(folder)
    meta["sources"] = [*meta["sources"], source]
    _write_meta(folder, meta)
    with pytest.raises(ParameterError, match="sources"):
        read_metadata(folder)


@pytest.mark.parametrize("prefix", ["../../X", "a b", "", 3])
def test_a_prefix_that_is_no_c_identifier_is_refused(folder: Path, prefix: object) -> None:
    meta = _meta(folder)
    meta["prefix"] = prefix
    _write_meta(folder, meta)
    with pytest.raises(ParameterError, match="prefix"):
        read_metadata(folder)


def test_a_damaged_law_json_is_named(folder: Path) -> None:
    (folder / "t_law.json").write_text('{"law": "sr", "prefix": ')
    with pytest.raises(ParameterError, match=r"t_law\.json is not a law\.json qpsteer wrote"):
        read_metadata(folder)
    meta = {"law": "sr", "prefix": "t_"}
    _write_meta(folder, meta)
    with pytest.raises(ParameterError, match="key 'n' must be of type int"):
        read_metadata(folder)


@pytest.mark.parametrize("name", ['sr"); system("x', "a\nb", "x */ y", "$(rm)", "%s%n", ""])
def test_a_law_name_that_could_become_code_is_refused(tmp_path: Path, name: str) -> None:
    law = qpsteer.laws.get("sr")
    law.name = name
    with pytest.raises(ParameterError, match="the law's name is written into the C"):
        generate(law, qpsteer.pyramid(), tmp_path / "x")
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("name", ["sr+null", "null:normalized", "qp-sr+lg", "sr(k0=0.05)"])
def test_the_names_qpsteer_gives_are_accepted(tmp_path: Path, name: str) -> None:
    law = qpsteer.laws.get("sr")
    law.name = name
    generate(law, qpsteer.pyramid(), tmp_path / "x")
    assert read_metadata(tmp_path / "x")["law"] == name
