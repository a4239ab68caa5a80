"""Placeholder while the QP law moves here from qpsteer/qp.py (being rewritten)."""

from qpsteer.qp import QPSteering, make_qp_sr, make_qp_sr_null

__all__ = ["QPSteering", "make_qp_sr", "make_qp_sr_null"]
