"""Names as file-name parts: one rule for every file qpsteer writes (figures, summaries, reports)."""

from __future__ import annotations

import re

__all__ = ["safe_name"]


def safe_name(name: str) -> str:
    """A law or maneuver name as a file-name part: ``'+'`` becomes ``'_plus_'``, odd characters ``'_'``.

    >>> safe_name("qp-sr+null")
    'qp-sr_plus_null'
    """
    return re.sub(r"[^A-Za-z0-9._-]", "_", name.replace("+", "_plus_"))
