"""The README's "Which law" tables are what the sweeps it names print (rerun here)."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import ROOT

import qpsteer
from qpsteer.sweep import table as sweep_table
from qpsteer.sweep.spec import load_spec


@pytest.mark.slow
@pytest.mark.parametrize(("spec_name", "cases"), [("pyramid_laws", "2,020"), ("cone6_failed", "2,842")])
def test_the_readme_ranking_is_the_sweeps(spec_name: str, cases: str, tmp_path: Path) -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert f"qpsteer sweep {spec_name} --out" in readme and f"{cases} cases" in readme
    spec = load_spec(spec_name)
    assert f"{spec.n_cases:,}" == cases
    run = qpsteer.sweep.run_sweep(spec, out=tmp_path, progress=False, figures=False, workers=2)
    lines = sweep_table.ranking_lines(spec, sweep_table.ranking_rows(spec, run.table))
    missing = [line for line in lines if line not in readme]
    assert not missing, "README table differs from the sweep:\n" + "\n".join(missing)
