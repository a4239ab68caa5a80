"""Mistakes get the best message: the likely name, the right place to look."""

from __future__ import annotations

import numpy as np
import pytest

import qpsteer
from qpsteer import cli, laws
from qpsteer.errors import (
    ParameterError,
    ProblemFileError,
    ShapeError,
    UnknownKeywordError,
    UnknownNameError,
    did_you_mean,
)
from qpsteer.maneuvers import loads_maneuver


def test_did_you_mean() -> None:
    assert did_you_mean("sr_null", laws.available()).startswith(" (did you mean 'sr+null'")
    assert did_you_mean("zzzz", laws.available()) == ""
    assert did_you_mean("RATE_LIMIT", ["rate_limit"]) == " (did you mean 'rate_limit'?)"


def test_a_misspelled_law_gets_the_likely_name_and_names_are_case_insensitive() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown steering law 'sr_null' \(did you mean 'sr\+null'"):
        laws.get("sr_null")
    assert laws.get("SR+Null").name == "sr+null" and laws.parameters("QP-SR")[0] == "rate_limit"


def test_a_misspelled_parameter_lists_the_laws_own_first() -> None:
    with pytest.raises(UnknownKeywordError) as err:
        laws.get("qp-sr", ratelimit=1.5)
    text = str(err.value)
    assert "did you mean 'rate_limit'" in text and "its parameters: rate_limit, k0" in text
    assert "eps_abs" not in text  # not the solver's 30 settings
    assert text.index("its parameters") < text.index("setting of its solver")
    with pytest.raises(UnknownKeywordError, match="did you mean 'k_max'"):
        laws.get("sr", kmax=0.3)
    laws.get("qp-sr", max_iter=50)  # a real solver setting still passes through


def test_a_misspelled_key_in_a_problem_file() -> None:
    text = (
        't_end = 1.0\nrate_limt = 2.0\n[array]\ntype = "pyramid"\n'
        "[[segments]]\nt_start = 0.0\nt_end = 1.0\nhdot = [1.0, 0.0, 0.0]\n"
    )
    with pytest.raises(ProblemFileError, match=r"unknown key \(did you mean 'rate_limit'\?\)"):
        loads_maneuver(text)


def test_many_states_to_rates_points_to_rates_batch() -> None:
    with pytest.raises(ShapeError, match="rates_batch"):
        laws.get("sr").rates(qpsteer.pyramid(), np.zeros((10, 4)), [1.0, 0.0, 0.0])


def test_out_naming_a_file_says_it_is_a_file(tmp_path, capsys) -> None:
    f = tmp_path / "results"
    f.write_text("not a folder")
    assert cli.main(["run", "x_axis", "--law", "sr", "--out", str(f)]) == cli.EXIT_USAGE
    assert "is a file" in capsys.readouterr().err
    from qpsteer.report import output_dir

    with pytest.raises(ParameterError, match="is a file"):
        output_dir(f)


def test_an_unknown_builtin_problem_gets_the_likely_name(capsys) -> None:
    with pytest.raises(UnknownNameError, match="did you mean 'x_axis'"):
        qpsteer.maneuvers.load_maneuver("x_axes")


def test_help_of_get_names_every_registered_law() -> None:
    """``help(qpsteer.laws.get)`` lists the names; a law registered without updating it fails here."""
    import re

    from qpsteer import laws

    names = laws.get.__doc__.split("are those of :func:`available`:")[1].split("(:data:`DESCRIPTIONS`")[0]
    listed = re.findall(r"``([a-z+-]+)``", names)
    assert listed == laws.available()
    assert set(laws.DESCRIPTIONS) == set(laws.available())
