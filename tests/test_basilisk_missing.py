"""Without Basilisk, :mod:`qpsteer.basilisk` says how to install it (an ImportError, named)."""

from __future__ import annotations

import sys

import pytest

import qpsteer
from qpsteer.errors import OptionalDependencyError


def test_without_basilisk_the_error_says_how_to_install_it(monkeypatch):
    from qpsteer import basilisk as qb

    monkeypatch.setitem(sys.modules, "Basilisk", None)  # an import of it fails
    monkeypatch.delitem(sys.modules, "Basilisk.architecture.messaging", raising=False)
    monkeypatch.delitem(sys.modules, "Basilisk.architecture", raising=False)
    with pytest.raises(OptionalDependencyError, match=r"qpsteer\[basilisk\]"):
        qb.vscmg_configs(qpsteer.pyramid())
