"""Law names as the command line and the campaigns spell them: ``NAME``, ``NAME:VARIANT``, ``ikp``.

A law list (``qpsteer reproduce --laws``, ``qpsteer compare --laws``, ``qpsteer run --law``) names
registered laws (:func:`qpsteer.laws.available`), the offline IKP (:data:`IKP`), and variants of a
law, ``NAME:VARIANT`` (:data:`VARIANTS`), whose parameters are set over the problem file's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from qpsteer import laws
from qpsteer.errors import UnknownNameError, did_you_mean

__all__ = ["IKP", "VARIANTS", "check_law_names", "split_law_spec"]

#: The pseudo-law name of the offline inverse-kinematics (IKP) solution.
IKP = "ikp"
#: Law variants, spelt ``NAME:VARIANT`` in a law list (``null:normalized``): keyword parameters set
#: over the problem file's ``[laws.NAME]`` table. ``normalized`` is the null term ``lambda(m) n / m``
#: instead of eq. (5) as printed (:class:`~qpsteer.laws.NondirectionalNull`).
VARIANTS: dict[str, dict[str, Any]] = {"normalized": {"normalize": True}}


def split_law_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"NAME"`` or ``"NAME:VARIANT"`` as the registered name and the variant's parameters.

    >>> split_law_spec("sr+null:normalized")
    ('sr+null', {'normalize': True})

    Raises:
        UnknownNameError: The name is not registered, or the variant is unknown or does not apply to
            the law (it sets a parameter the law does not take).
    """
    name, sep, variant = spec.partition(":")
    valid = [*laws.available(), IKP]
    if name not in valid and name.lower() in valid:
        name = name.lower()  # law names are case-insensitive, as in qpsteer.laws.get
    if name not in valid:
        hint = did_you_mean(name, valid)
        raise UnknownNameError(f"unknown steering law {name!r}{hint}; valid: {', '.join(valid)}")
    if not sep:
        return name, {}
    params = VARIANTS.get(variant)
    if params is None:
        raise UnknownNameError(f"unknown law variant {variant!r} in {spec!r}; valid: {', '.join(VARIANTS)}")
    if name == IKP or not set(params) <= set(laws.parameters(name)):
        takes = [n for n in laws.available() if set(params) <= set(laws.parameters(n))]
        raise UnknownNameError(f"law {name!r} has no variant {variant!r}; it applies to: {', '.join(takes)}")
    return name, dict(params)


def check_law_names(names: Sequence[str]) -> None:
    """Raise :class:`~qpsteer.errors.UnknownNameError` for a name not registered and not :data:`IKP`.

    A name may carry a variant, ``NAME:VARIANT`` (:data:`VARIANTS`).
    """
    for name in names:
        split_law_spec(name)
