"""Which laws apply to which arrays: applies, applies_to, comparison_laws (issue: any array end to end)."""

from __future__ import annotations

import numpy as np
import pytest

import qpsteer
from qpsteer import laws

CONE = qpsteer.cone(6)
FAILED_CONE = qpsteer.cone(6, h0=10.0).with_locked([5], [0.0])
FAILED_PYRAMID = qpsteer.pyramid().with_locked([3], [0.0])
NEEDS_FOUR = {"null", "sr+null", "qp-sr+null", "extended-jacobian"}


@pytest.mark.parametrize("array", [qpsteer.pyramid(), CONE, FAILED_CONE, FAILED_PYRAMID, qpsteer.roof(3)])
def test_applies_says_which_laws_an_array_can_run(array: qpsteer.CMGArray) -> None:
    for name in laws.available():
        why = laws.applies(name, array)
        if array.n == 4:
            assert why is None, (name, why)
        elif name in NEEDS_FOUR:
            assert why is not None and "4" in why, name
        else:
            assert why is None, (name, why)


@pytest.mark.parametrize("array", [CONE, FAILED_CONE, FAILED_PYRAMID])
def test_a_law_that_applies_steers_and_one_that_does_not_raises_the_same_reason(
    array: qpsteer.CMGArray,
) -> None:
    rng = np.random.default_rng(1)
    theta, hdot = rng.uniform(-1, 1, array.n), rng.normal(size=3)
    for name in laws.available():
        law = laws.get(name)
        why = laws.applies(law, array)
        if why is None:
            step = law.rates(array, theta, hdot)
            assert np.all(np.isfinite(step.theta_dot)), name
        else:
            with pytest.raises(qpsteer.errors.ParameterError) as err:
                law.rates(array, theta, hdot)
            assert str(err.value) == why, name


def test_applies_to_is_what_qpsteer_laws_prints() -> None:
    assert laws.applies_to("sr") == "any array"
    assert "4 free CMGs" in laws.applies_to("sr+null")
    assert "4 CMGs" in laws.applies_to("extended-jacobian")
    assert laws.applies_to("qp-sr+lg").startswith("any array")


def test_the_qp_law_with_locked_asks_about_its_free_gimbals() -> None:
    """qp-sr+null with locked=[5] on a 5-CMG... array: four free gimbals, so it applies."""
    five = qpsteer.cone(5)
    assert laws.applies(laws.get("qp-sr+null", locked=[4]), five) is None
    assert laws.applies(laws.get("qp-sr+null"), five) is not None


def test_comparison_laws_swap_in_the_gradient_twins() -> None:
    assert laws.comparison_laws(qpsteer.pyramid()) == list(laws.COMPARISON_LAWS)
    got = laws.comparison_laws(FAILED_CONE)
    assert got == ["mp", "sr", "lg", "sr+lg", "qp-sr", "qp-sr+lg"]
    assert all(laws.applies(n, FAILED_CONE) is None for n in got)
