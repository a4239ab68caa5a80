"""Flight C that switches law when a CMG fails: every variant and the dispatcher against Python."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import qpsteer
from qpsteer import laws
from qpsteer.codegen import load
from qpsteer.codegen.build import find_compiler
from qpsteer.codegen.failover import generate_failover, load_failover
from qpsteer.errors import CompileError, ParameterError

casadi = pytest.importorskip("casadi")


def _cc() -> str | None:
    try:
        return find_compiler()
    except CompileError:
        return None


needs_cc = pytest.mark.skipif(_cc() is None, reason="no C compiler")


def _python(name: str, params: dict, array: qpsteer.CMGArray, failed: int, theta, hdot) -> np.ndarray:
    """The Python law on the array without CMG ``failed`` (stuck at its angle), as whole-array rates."""
    law = laws.get(name, **params)
    if failed < 0:
        return law.rates(array, theta, hdot).theta_dot
    free = [i for i in range(array.n) if i != failed]
    out = np.zeros(array.n)
    out[free] = law.rates(array.with_locked([failed], [theta[failed]]), theta[free], hdot).theta_dot
    return out


@needs_cc
@pytest.mark.parametrize(
    ("name", "params", "array"),
    [
        # seven C builds each: slow (test_a_failure_no_variant_covers_returns_unsupported builds one fast)
        pytest.param("qp-sr", {"rate_limit": 1.5}, qpsteer.cone(6, h0=10.0), marks=pytest.mark.slow),
        pytest.param("sr", {}, qpsteer.pyramid(), marks=pytest.mark.slow),
        pytest.param("sr+lg", {}, qpsteer.cone(5), marks=pytest.mark.slow),
    ],
)
def test_every_variant_and_the_dispatcher_are_the_python_law(name, params, array, tmp_path: Path) -> None:
    fo = generate_failover(laws.get(name, **params), array, tmp_path / "c")
    assert [v.failed for v in fo.variants] == [-1, *range(array.n)] and not fo.unsupported
    lib = load_failover(fo.out_dir)
    rng = np.random.default_rng(7)
    for variant in fo.variants:
        compiled = load(variant.folder)  # each variant is a whole generated folder
        for _ in range(25):
            theta = rng.uniform(-np.pi, np.pi, array.n)
            hdot = rng.normal(size=3) * array.h_ref * rng.choice([0.2, 2.0])
            status, rates, info = lib.rates(variant.failed, theta, hdot)
            expected = _python(name, params, array, variant.failed, theta, hdot)
            assert status >= 0 and info["failed"] == variant.failed
            np.testing.assert_allclose(rates, expected, rtol=1e-12, atol=1e-12 * array.h_ref)
            if variant.failed >= 0:
                assert rates[variant.failed] == 0.0
            # The dispatcher hands the variant exactly the free angles: its rates are the variant's own.
            free = [i for i in range(array.n) if i != variant.failed]
            # (generated with the CMG stuck at 0 rad: its angle does not enter the law)
            reduced = array if variant.failed < 0 else array.with_locked([variant.failed], [0.0])
            np.testing.assert_array_equal(compiled.rates(reduced, theta[free], hdot).theta_dot, rates[free])


@needs_cc
def test_a_failure_no_variant_covers_returns_unsupported(tmp_path: Path) -> None:
    fo = generate_failover(laws.get("sr+null"), qpsteer.pyramid(), tmp_path / "c")
    assert [v.failed for v in fo.variants] == [-1]
    assert set(fo.unsupported) == {0, 1, 2, 3} and all("4 CMGs" in w for w in fo.unsupported.values())
    lib = load_failover(fo.out_dir)
    status, rates, info = lib.rates(2, np.zeros(4), np.ones(3))
    assert status == -2 and not np.any(rates) and info["status"] == -2
    assert lib.rates(7, np.zeros(4), np.ones(3))[0] == -2  # an index out of range: no variant either
    status, rates, _ = lib.rates(-1, np.zeros(4), np.ones(3))
    np.testing.assert_allclose(
        rates, laws.get("sr+null").rates(qpsteer.pyramid(), np.zeros(4), np.ones(3)).theta_dot, atol=1e-12
    )


def test_a_law_that_does_not_apply_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="does not apply"):
        generate_failover(laws.get("sr+null"), qpsteer.cone(6), tmp_path)
    with pytest.raises(ParameterError, match="prefix"):
        generate_failover(laws.get("sr"), qpsteer.pyramid(), tmp_path, prefix="not a name")
