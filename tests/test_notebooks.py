"""The notebooks in examples/: stored without outputs, and executed at the small size without error.

Every ``examples/*.ipynb`` is executed with nbclient in a kernel of *this* interpreter (a kernelspec
written to a temporary directory, so a ``python3`` kernelspec elsewhere on the machine cannot pick a
different environment), with ``QPSTEER_NOTEBOOK_SIZE=small``. Any cell error fails the test.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, docs_numbers

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

EXAMPLES = ROOT / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))
KERNEL = "qpsteer-notebook-test"
CELL_TIMEOUT = 600  # s per cell; the small size takes seconds


def _read(path: Path) -> Any:
    return nbformat.read(path, as_version=4)


def _tagged(nb: Any, tag: str) -> list[Any]:
    return [c for c in nb.cells if c.cell_type == "code" and tag in c.get("metadata", {}).get("tags", [])]


def _tagged_source(nb: Any, needle: str) -> Any:
    """The first code cell whose output contains ``needle``."""
    return next(c for c in nb.cells if c.cell_type == "code" and needle in _text(c))


def _text(cell: Any) -> str:
    parts = []
    for out in cell.get("outputs", []):
        if out.output_type == "stream":
            parts.append(out.text)
        elif out.output_type in ("display_data", "execute_result"):
            data = out.get("data", {})
            parts.append(data.get("text/markdown", "") or data.get("text/plain", ""))
    return "".join(parts)


@pytest.fixture(scope="session")
def jupyter_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A JUPYTER_PATH entry holding a kernelspec that runs ``sys.executable -m ipykernel_launcher``."""
    from ipykernel.kernelspec import install

    prefix = tmp_path_factory.mktemp("jupyter")
    install(kernel_name=KERNEL, display_name=f"qpsteer tests ({sys.executable})", prefix=str(prefix))
    return prefix / "share" / "jupyter"


def test_there_are_notebooks() -> None:
    names = {p.name for p in NOTEBOOKS}
    assert {"solver_comparison.ipynb", "law_comparison.ipynb"} <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_stored_without_outputs(path: Path) -> None:
    nb = _read(path)
    nbformat.validate(nb)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"{path.name} cell {i} has stored outputs (strip them)"
            assert cell.execution_count is None, f"{path.name} cell {i} has an execution count"
    params = _tagged(nb, "parameters")
    assert params, f"{path.name} has no code cell tagged 'parameters'"
    assert "QPSTEER_NOTEBOOK_SIZE" in params[0].source
    first_code = next(c for c in nb.cells if c.cell_type == "code")
    assert first_code is params[0], f"{path.name}: the parameter cell must be the first code cell"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_executes_at_small_size(path: Path, jupyter_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("QPSTEER_NOTEBOOK_SIZE", "small")
    monkeypatch.setenv(
        "JUPYTER_PATH", os.pathsep.join(filter(None, [str(jupyter_dir), os.environ.get("JUPYTER_PATH")]))
    )
    nb = _read(path)
    # A last cell of the test's own: which environment did the kernel run in?
    nb.cells.append(nbformat.v4.new_code_cell("import sys\nprint(sys.prefix)"))
    client = nbclient.NotebookClient(
        nb,
        kernel_name=KERNEL,
        timeout=CELL_TIMEOUT,
        allow_errors=False,
        resources={"metadata": {"path": str(EXAMPLES)}},
    )
    client.execute()  # raises CellExecutionError on the first failing cell

    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    params = _tagged(nb, "parameters")[0]
    assert "size=small" in _text(params), "the parameter cell did not pick up QPSTEER_NOTEBOOK_SIZE=small"
    # The kernel ran in this environment (venv), not another python3 on the machine.
    kernel_prefix = _text(nb.cells.pop()).strip()
    assert Path(kernel_prefix).resolve() == Path(sys.prefix).resolve()
    figures = sum(
        "image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs
    )
    assert figures >= 1, f"{path.name} produced no figure"
    for tag in ("conclusion", "differences"):
        for cell in _tagged(nb, tag):
            assert _text(cell).strip(), f"{path.name}: the '{tag}' cell has no output"
    if path.name == "solver_comparison.ipynb":
        (conclusion,) = _tagged(nb, "conclusion")
        text = _text(conclusion)
        assert "Fastest exact backend" in text
        assert "Persistent OSQP workspace vs qpsolvers' one-shot OSQP" in text
        # what docs/notebooks.md states beyond its timings (which are a machine's, not checked)
        rows = re.search(
            r"(\d+) of (\d+) QP-law rows match the exact solution to 1e-06 rad/s with no fallback", text
        )
        assert rows and rows.group(1) == rows.group(2) and int(rows.group(1)) >= 2, text
        assert "Fallbacks or errors: none." in text
        far = re.search(
            r"\| random, far from singular \| \d+ \| [^|]* \| (\d+) \(",
            _text(_tagged_source(nb, "box active")),
        )
        assert far and int(far.group(1)) > 0, "the step set no longer exercises the box on far requests"
    if path.name == "law_comparison.ipynb":
        (diff,) = _tagged(nb, "differences")
        text = _text(diff)
        assert "xy_axis" in text and "corner" in text and "reconstruction" in text
        # docs/notebooks.md states these verdicts (the runs are the same at both sizes)
        lines = text.splitlines()
        for start, verdict in [
            ("- `mp` on x_axis", "**agrees**"),
            ("- Fig. 2, `null` ", "**agrees**"),
            ("- Fig. 3, `sr` ", "**agrees**"),
            ("- Fig. 4, `sr+null` ", "**agrees**"),
            ("- Fig. 5, `null` ", "**agrees**"),
            ("- Fig. 6, `null` ", "**agrees**"),
            ("- Fig. 7, `sr+null` on", "**agrees**"),
            ("- Fig. 5, `null:normalized`", "**differs**"),
            ("- Fig. 6, `null:normalized`", "**differs**"),
            ("- Fig. 7, `sr+null:normalized`", "**differs**"),
        ]:
            found = [x for x in lines if x.startswith(start)]
            assert len(found) == 1, f"no single line {start!r} in the notebook's list:\n{text}"
            (line,) = found
            assert verdict in line, f"docs/notebooks.md says {start!r} {verdict}; the notebook: {line}"
        assert "stay within 2 rad/s" in text
        assert "Offline IKP at 2 rad/s: solved for x_axis" in text and "not solved" not in text


@pytest.mark.slow
def test_the_step_set_quoted_in_the_docs_is_the_notebook_s() -> None:
    """docs/notebooks.md's step-set table: the notebook executed at full size (about 20 s)."""
    numbers = docs_numbers()
    diffs = numbers.check(only={"notebook"})
    assert not diffs, "run python docs/_numbers.py --only notebook:\n" + "\n".join(diffs)
