"""Without Basilisk: ``import qpsteer`` never imports it, ``import qpsteer.basilisk`` names the extra."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from qpsteer.errors import OptionalDependencyError


def test_importing_qpsteer_does_not_import_basilisk():
    code = "import qpsteer, qpsteer.laws, qpsteer.attitude, sys; print('Basilisk' in sys.modules)"
    assert (
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.strip()
        == "False"
    )


def test_without_basilisk_importing_the_module_says_how_to_install_it(monkeypatch):
    for name in [m for m in sys.modules if m == "Basilisk" or m.startswith("Basilisk.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "Basilisk", None)  # an import of it fails
    for name in [m for m in sys.modules if m.startswith("qpsteer.basilisk")]:
        monkeypatch.delitem(sys.modules, name)
    with pytest.raises(OptionalDependencyError, match=r"qpsteer\[basilisk\]") as info:
        importlib.import_module("qpsteer.basilisk")
    assert isinstance(info.value, ImportError)


def test_without_basilisk_slew_on_basilisk_exits_2_naming_the_extra(monkeypatch, tmp_path, capsys):
    from qpsteer.cli import main

    for name in [
        m for m in sys.modules if m == "Basilisk" or m.startswith(("Basilisk.", "qpsteer.basilisk"))
    ]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "Basilisk", None)
    assert main(["slew", "slew_60deg", "--law", "sr", "--engine", "basilisk", "--out", str(tmp_path)]) == 2
    assert "qpsteer[basilisk]" in capsys.readouterr().err
    assert not (tmp_path / "slew_summary.md").exists()
