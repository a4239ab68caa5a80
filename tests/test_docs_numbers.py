"""The results the docs quote are what the code prints now (``docs/_numbers.py``)."""

from __future__ import annotations

import importlib.util
import re
import shutil
from pathlib import Path

import pytest
from conftest import ROOT, docs_numbers

numbers = docs_numbers()


def test_the_pages_have_generated_blocks_with_known_generators() -> None:
    found = {}
    for page in numbers.PAGES:
        for name, args, body in numbers.blocks(page.read_text(encoding="utf-8")):
            found.setdefault(name, []).append(page.name)
            assert body.strip(), f"{page.name}: the block '{name} {' '.join(args)}' is empty: regenerate it"
    # paper.md's reproduce excerpt, laws.md's canon runs and its law list, valk.md's comparisons,
    # attitude.md's closed/open-loop table, offline.md's IKP table, atlas.md's counts, batch.md's sweep,
    # and every benchmark table the pages quote
    assert sorted(found) == [
        "atlas", "atlas-bench", "attitude-bench", "basilisk", "basilisk-bench", "basilisk-native-bench",
        "batch-bench", "closed-open", "codegen-agreement", "codegen-bench", "codegen-hand-bench",
        "codegen-qp-bench", "ikp-bench", "import-bench", "laws", "laws-bench", "load-bench", "mpc",
        "mpc-bench", "notebook", "offline", "pointwise", "qp-bench", "report-bench",
        "reproduce", "reproduce-bench", "sensitivity", "simulate-batch-bench", "slew", "sweep",
        "sweep-bench", "sweep-outputs-bench", "valk", "valk-inertia", "worst-step-bench",
    ]  # fmt: skip
    assert {"paper.md", "laws.md"} <= set(found["reproduce"])


def test_machine_figures_are_masked_and_results_are_not() -> None:
    """Columns headed "this machine" are timings: the check masks them and compares the rest."""
    page = (
        "<!-- generated: ikp-bench 50 -->\n| n | solve (s, this machine) | iterations |\n|---:|---:|---:|\n"
        "| 50 | 0.024 | 30 |\n<!-- end generated -->\n"
    )
    assert numbers.masked(page) == numbers.masked(page.replace("0.024", "0.031"))
    assert numbers.masked(page) != numbers.masked(page.replace("| 30 |", "| 31 |"))
    assert "| 50 | * | 30 |" in numbers.masked(page)


@pytest.mark.slow  # regenerates the docs' every block or fact: the full suite's
def test_every_generated_block_matches_what_the_code_prints() -> None:
    """The open-loop blocks (a few seconds of runs); the closed-loop ones below."""
    fast = [
        "reproduce",
        "sensitivity",
        "laws",
        "reproduce-bench",
        "import-bench",
        "report-bench",
        "load-bench",
    ]
    diffs = numbers.check(only={*fast, "sweep-outputs-bench"})
    assert not diffs, (
        "the docs no longer say what the code prints; run python docs/_numbers.py:\n" + "\n".join(diffs)
    )


@pytest.mark.slow
def test_every_offline_atlas_and_sweep_block_matches_what_the_code_prints() -> None:
    """The IKP tables, the atlas's counts and the paper_2000 sweep (a few seconds each)."""
    diffs = numbers.check(
        only={
            "offline",
            "pointwise",
            "codegen-agreement",
            "ikp-bench",
            "qp-bench",
            "laws-bench",
            "atlas",
            "atlas-bench",
            "sweep",
            "mpc",
            "mpc-bench",
        }
    )
    assert not diffs, (
        "the docs no longer say what the code prints; run python docs/_numbers.py:\n" + "\n".join(diffs)
    )


@pytest.mark.slow
def test_every_batched_benchmark_block_matches_what_the_code_prints() -> None:
    """batch.md's three benchmark tables and the worst QP step's (about 40 s): labels, kernels, checks."""
    diffs = numbers.check(only={"batch-bench", "simulate-batch-bench", "sweep-bench", "worst-step-bench"})
    assert not diffs, (
        "run python docs/_numbers.py --only batch-bench,simulate-batch-bench,sweep-bench:\n"
        + "\n".join(diffs)
    )


@pytest.mark.slow
def test_every_closed_loop_block_matches_what_the_code_prints() -> None:
    """The ``slew`` and ``valk`` blocks and the ``slew`` facts: closed-loop runs at full settings."""
    diffs = numbers.check(only={"slew", "valk", "valk-inertia", "closed-open", "attitude-bench", "measure"})
    hint = "the docs no longer say what qpsteer slew prints; run python docs/_numbers.py:\n"
    assert not diffs, hint + "\n".join(diffs)


def test_a_changed_number_is_found(tmp_path: Path) -> None:
    """The check can fail: a page whose quoted rate differs by one digit gives a diff naming it."""
    text = (ROOT / "docs" / "paper.md").read_text(encoding="utf-8")
    row = next(line for line in text.splitlines() if line.startswith("| x_axis | null | success |"))
    wrong = row.replace("| 2.93 |", "| 2.94 |")
    assert wrong != row
    # the generated block that holds the row, alone on a page (the rest of paper.md is checked above)
    start = text.rindex("<!-- generated:", 0, text.index(row))
    end = text.index("<!-- end generated -->", start) + len("<!-- end generated -->")
    page = tmp_path / "paper.md"
    page.write_text(text[start:end].replace(row, wrong) + "\n", encoding="utf-8")
    diff = numbers.check([page])
    assert f"-{wrong}" in diff and f"+{row}" in diff


@pytest.mark.slow  # regenerates the docs' every block or fact: the full suite's
def test_the_facts_in_sentences_are_what_the_runs_give() -> None:
    """Numbers inside sentences (``<!-- fact: run ... -->``): the open-loop runs they quote."""
    found = []
    for page in numbers.PAGES:
        text = page.read_text(encoding="utf-8")
        facts = numbers.facts(text)
        assert text.count("<!-- fact:") == len(facts), f"{page.name}: a fact that does not parse"
        found += facts
    # slew (closed loop), measure and sweep facts are checked with their blocks, below
    assert len(found) >= 160 and {name for name, _, _ in found} == {"run", "slew", "sweep", "measure"}
    assert all(body.strip() for _, _, body in found)
    diffs = numbers.check(only={"run"})
    assert not diffs, (
        "a sentence no longer says what the run gives; run python docs/_numbers.py:\n" + "\n".join(diffs)
    )


def test_no_fact_shows_as_text_on_the_site() -> None:
    """A fact inside inline code would render its comment literally: every page renders without one."""
    markdown = pytest.importorskip("markdown")
    for page in numbers.PAGES:
        # a fenced block shows its facts as they are written (an example; its value is still checked)
        text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
        html = markdown.markdown(text, extensions=["tables", "pymdownx.superfences"])
        assert "&lt;!-- fact" not in html and "&lt;!-- /fact" not in html, page.name
    wrong = markdown.markdown("ends `<!-- fact: run x_axis mp status s -->singular<!-- /fact -->`")
    assert "&lt;!-- fact" in wrong  # what the test finds


def test_a_changed_fact_is_found(tmp_path: Path) -> None:
    """The fact check can fail: Fig. 2's quoted peak rate one digit off gives a diff naming it."""
    fact = "<!-- fact: run x_axis null max_rate .3g -->"
    text = (ROOT / "docs" / "paper.md").read_text(encoding="utf-8")
    assert f"{fact}2.93<!-- /fact -->" in text
    page = tmp_path / "paper.md"
    page.write_text(text.replace(f"{fact}2.93<", f"{fact}2.94<"), encoding="utf-8")
    diff = "\n".join(numbers.check([page], only={"run"}))
    assert f"{fact}2.94<" in diff and f"{fact}2.93<" in diff


def test_fact_quantities_follow_the_trajectory() -> None:
    """Windows, crossings and reductions of the ``run`` fact, against the trajectory itself."""
    import numpy as np

    traj = numbers._reproduced("x_axis", "null", "continuous")
    assert numbers.run_fact("x_axis", "null", "max_rate", ".6g") == format(float(traj.max_rate.max()), ".6g")
    early = traj.t <= 0.5 + 1e-9
    assert numbers.run_fact("x_axis", "null", "max_rate@0:0.5", ".6g") == format(
        float(traj.max_rate[early].max()), ".6g"
    )
    i = int(np.argmin(traj.m))
    assert numbers.run_fact("x_axis", "null", "t_min_m", ".6g") == format(float(traj.t[i]), ".6g")
    first = float(traj.t[np.flatnonzero(traj.h[:, 0] > 1.0)[0]])
    assert numbers.run_fact("x_axis", "null", "t_h_x>1.0", ".6g") == format(first, ".6g")
    assert numbers.run_fact("x_axis", "null", "status", "s") == traj.status
    at_box = traj.max_rate >= 2.0 * (1.0 - 1e-3)
    first = int(np.argmax(at_box))
    assert at_box.any() and not at_box[first:].all()
    end = float(traj.t[first + int(np.argmin(at_box[first:]))])
    assert numbers.run_fact("x_axis", "null", "box_until", ".6g") == format(end, ".6g")


@pytest.mark.slow  # regenerates the docs' every block or fact: the full suite's
def test_sweep_fact_statistics_follow_the_case_table() -> None:
    """``share``, bands, ``at:`` and reductions of the ``sweep`` fact, against the table itself."""
    import numpy as np

    table = numbers._swept("paper_2000")
    mine = table.filter(np.asarray(table.column("group").to_pylist()) == "sr")
    reach = mine.column("reach_singular").to_numpy()
    u = np.column_stack([mine.column(f"dir_{c}").to_numpy() for c in "xyz"])
    share = 100 * np.mean(reach < 0.5)
    assert numbers.sweep_fact("paper_2000", "sr", "share:reach_singular<0.5", ".6g") == format(share, ".6g")
    low = np.abs(u[:, 2]) < np.sin(np.radians(15))
    band = 100 * np.mean(reach[low] < 0.5)
    got = numbers.sweep_fact("paper_2000", "sr", "share:reach_singular<0.5|elev<15", ".6g")
    assert got == format(band, ".6g")
    at_x = reach[int(np.argmax(u[:, 0]))]
    assert numbers.sweep_fact("paper_2000", "sr", "at:x:reach_singular", ".6g") == format(at_x, ".6g")
    both = [np.median(table.filter(np.asarray(table.column("group").to_pylist()) == g).column("max_rate"))
            for g in ("mp", "sr")]  # fmt: skip
    expected = f"{min(both):.3g}-{max(both):.3g}"
    assert numbers.sweep_fact("paper_2000", "mp,sr", "median:max_rate", ".3g") == expected
    from qpsteer.sweep import load_spec
    from qpsteer.sweep.table import ranking_rows

    row = next(r for r in ranking_rows(load_spec("paper_2000"), table) if r["group"] == "sr")
    assert numbers.sweep_fact("paper_2000", "sr", "ranking:reach_p5", ".6g") == format(row["reach_p5"], ".6g")
    stops = numbers.sweep_fact("paper_2000", "sr", "ranking:internal_stops", ".0f")
    assert stops == str(row["internal_stops"])
    with pytest.raises(SystemExit, match="unknown ranking field 'reach_p6'; valid: cases, reach_median"):
        numbers.sweep_fact("paper_2000", "sr", "ranking:reach_p6", ".3g")
    with pytest.raises(SystemExit, match="unknown statistic 'mean:max_rate'"):
        numbers.sweep_fact("paper_2000", "sr", "mean:max_rate", ".3g")
    with pytest.raises(SystemExit, match="no cases of law 'sr-null'; valid: mp, null"):
        numbers.sweep_fact("paper_2000", "sr-null", "median:max_rate", ".3g")


def test_measure_facts_are_the_measures_the_tests_bound() -> None:
    """The ``measure`` fact formats ``tests/measures.py``'s value; a listed argument gives a range."""
    import measures

    assert numbers.FACTS["measure"]("pd", "inertia", "7", "3", "wn", ".6g") == format(
        measures.pd("inertia", "7", "3", "wn"), ".6g"
    )
    assert numbers.FACTS["measure"]("pd", "inertia", "7", "3", "wn", ".6g") == format((7 / 2) ** 0.5, ".6g")
    both = sorted(measures.pd(form, "7", "3", "zeta") for form in ("mrp", "inertia"))
    got = numbers.FACTS["measure"]("pd", "mrp,inertia", "7", "3", "zeta", ".3g")
    assert got == f"{both[0]:.3g}-{both[1]:.3g}"
    with pytest.raises(SystemExit, match=r"unknown quantity 'half_tme' \(did you mean 'half_time'\?\)"):
        numbers.FACTS["measure"]("half_tme", "mrp", ".3g")
    with pytest.raises(SystemExit, match="no format"):
        numbers.FACTS["measure"]("energy_work_residual")
    settings = sorted(measures.pd("inertia", kp, "3", "wn") for kp in ("7", "8"))
    assert numbers.FACTS["measure"]("pd", "inertia", "7,8", "3", "wn", ".4g") == "-".join(
        format(v, ".4g") for v in settings
    )
    with pytest.raises(SystemExit, match="at most one argument may list values"):
        numbers.FACTS["measure"]("pd", "mrp,inertia", "7,8", "3", "wn", ".3g")


def test_slew_fact_reductions() -> None:
    with pytest.raises(SystemExit, match="unknown reduction 'mean'"):
        numbers.slew_fact("valk_x_clipped", "mp,sr", "mean:min_m", ".3g")


def test_an_unknown_fact_quantity_or_option_is_named() -> None:
    with pytest.raises(SystemExit, match=r"unknown quantity 'max_rat'; valid: .*max_rate"):
        numbers.run_fact("x_axis", "null", "max_rat", ".3g")
    with pytest.raises(SystemExit, match="unknown option 'methd=sampled'; valid: method="):
        numbers.run_fact("x_axis", "null", "max_rate", ".3g", "methd=sampled")
    with pytest.raises(SystemExit, match="unknown fact generator 'rn'; valid: run"):
        numbers.facts("<!-- fact: rn x_axis null min_m .3g -->1<!-- /fact -->")


def test_an_unknown_generator_is_named() -> None:
    valid = "reproduce, sensitivity, slew, laws, closed-open, offline, pointwise, codegen-agreement, atlas"
    with pytest.raises(SystemExit, match=f"unknown generator 'reproduc'; valid: {valid}"):
        numbers.blocks("<!-- generated: reproduc x_axis=mp -->\n<!-- end generated -->")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("make") is None or shutil.which("cc") is None, reason="no make or cc")
def test_the_generated_c_cost_block_matches_what_the_code_prints() -> None:
    """docs/codegen.md's cost tables: every generated folder built, and the QP laws' (about 20 s)."""
    diffs = numbers.check(only={"codegen-bench", "codegen-hand-bench", "codegen-qp-bench"})
    assert not diffs, "run python docs/_numbers.py --only codegen-bench,codegen-qp-bench:\n" + "\n".join(
        diffs
    )


def test_every_benchmark_imports() -> None:
    """A benchmark that no longer imports (a name moved) fails here, not the day someone runs it."""
    for path in sorted((ROOT / "benchmarks").glob("bench_*.py")):
        if path.stem == "bench_basilisk" and importlib.util.find_spec("Basilisk") is None:
            continue  # the basilisk extra's own environment imports it (tests/test_basilisk.py)
        module = numbers._script(path)
        assert callable(getattr(module, "main", None)), f"{path.name} has no main()"
