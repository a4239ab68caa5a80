"""qpsteer.sweep: the spec, the cases, the table against simulate_batch and simulate, resumption, CLI."""

from __future__ import annotations

import dataclasses
import json
import threading
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import ROOT, TINY_SWEEP

import qpsteer
import qpsteer.cli
import qpsteer.sweep
from qpsteer import laws
from qpsteer.cli import sweep as sweep_cli
from qpsteer.errors import InputTypeError, ProblemFileError, SweepMismatchError
from qpsteer.sim.batch import simulate_batch
from qpsteer.sim.trajectory_batch import TrajectoryBatch
from qpsteer.sweep import engine, table
from qpsteer.sweep.cases import LawGroup, array_symmetry, case_id, hemisphere_directions
from qpsteer.sweep.spec import load_spec, loads_spec

SPECS = ROOT / "problems" / "sweeps"
BETA = np.radians(54.73)

TINY = TINY_SWEEP


def tiny(text: str = TINY) -> qpsteer.sweep.SweepSpec:
    return loads_spec(text, "tiny.toml", "tiny")


@pytest.fixture(scope="module")
def paper_small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, qpsteer.sweep.SweepRun]:
    out = tmp_path_factory.mktemp("paper_small")
    return out, qpsteer.sweep.run_sweep("paper_small", out=out, workers=1, progress=False, figures=False)


# ----------------------------------------------------------------------------------------------
# The spec


@pytest.mark.parametrize("path", sorted(SPECS.glob("*.toml")), ids=lambda p: p.name)
def test_shipped_specs_load(path: Path) -> None:
    spec = load_spec(path)
    assert spec.n_cases == len(spec.groups) * len(spec.theta0) * len(spec.directions)
    np.testing.assert_allclose(np.linalg.norm(spec.directions, axis=1), 1.0, atol=1e-12)


def test_paper_small_is_the_paper_laws_over_50_directions_with_x_and_xy() -> None:
    spec = load_spec("paper_small")
    assert [g.label for g in spec.groups] == list(laws.PAPER_LAWS)
    assert spec.directions.shape == (50, 3) and spec.n_cases == 200
    np.testing.assert_allclose(spec.directions[-2], [1, 0, 0])
    np.testing.assert_allclose(spec.directions[-1], [2**-0.5, 2**-0.5, 0])
    np.testing.assert_array_equal(spec.theta0, np.zeros((1, 4)))
    paper_2000 = load_spec("paper_2000")
    assert [g.label for g in paper_2000.groups] == [*laws.PAPER_LAWS, "qp-sr"]
    assert len(paper_2000.directions) == 2000


def test_grid_is_the_product_of_the_parameter_lists_and_random_states_follow_the_seed() -> None:
    spec = load_spec("grid_random")
    grid = [g for g in spec.groups if g.name == "sr+null"]
    assert sorted((g.params["k0"], g.params["lam_max"]) for g in grid) == sorted(
        (k, lam) for k in (0.05, 0.1, 0.2) for lam in (1.0, 3.0)
    )
    assert len({g.label for g in spec.groups}) == len(spec.groups) == 7
    expected = np.random.default_rng(7).uniform(-np.pi, np.pi, size=(8, 4))
    np.testing.assert_array_equal(spec.theta0, expected)
    assert np.all((spec.theta0 >= -np.pi) & (spec.theta0 < np.pi))


def _replace(old: str, new: str) -> str:
    assert old in TINY
    return TINY.replace(old, new)


MALFORMED = [
    (_replace("t_end = 1.0\n", ""), "'t_end'"),
    (_replace('name = "tiny"', 'name = "tiny"\ncolour = 1'), "'colour'"),
    (_replace("[laws.mp]", "[laws.mpp]"), "'laws.mpp'"),
    (_replace("[laws.mp]", "[laws.mp]\nk0 = 0.1"), "'laws.mp.k0'"),
    (_replace('[laws."sr+null"]', '[laws."sr+null"]\nk0 = [0.1, -1.0]'), "'laws.sr+null'"),
    (_replace('[laws."sr+null"]', '[laws."sr+null"]\nk0 = [0.1, 0.1]'), "'laws'"),
    (_replace('[laws."sr+null"]', '[laws."sr+null"]\nk0 = []'), "'laws.sr+null.k0'"),
    (_replace('kind = "fibonacci"', 'kind = "spiral"'), "'directions.kind'"),
    (_replace("count = 10", "count = 0"), "'directions.count'"),
    (_replace("count = 10", "count = 1.5"), "'directions.count'"),
    (_replace("[1.0, 1.0, 0.0]]", "[0.0, 0.0, 0.0]]"), "'directions.extra[1]'"),
    (_replace("[1.0, 1.0, 0.0]]", "[1.0, 1.0]]"), "'directions.extra'"),
    (_replace('kind = "zero"', 'kind = "list"\nangles = [[0.0, 0.0, 0.0]]'), "'initial.angles'"),
    (_replace('kind = "zero"', 'kind = "random"\nseed = 1'), "'initial.count'"),
    (_replace('kind = "zero"', 'kind = "warm"'), "'initial.kind'"),
    (_replace('type = "pyramid"', 'type = "tetra"'), "'array.type'"),
    (_replace("torque = 1.0", "torque = -1.0"), "'torque'"),
    (_replace("dt = 0.01", "dt = 2.0"), "'dt'"),
    (TINY.split("[laws.mp]")[0], "'laws'"),
    (
        _replace('kind = "fibonacci"', 'kind = "hemisphere"').replace("[laws.mp]", "[laws.gsr]"),
        "'directions.kind'",
    ),
    (
        _replace('kind = "fibonacci"', 'kind = "hemisphere"').replace(
            'kind = "zero"', 'kind = "random"\ncount = 2'
        ),
        "'initial.kind'",
    ),
    (_replace("t_end = 1.0", "t_end = [1.0]"), "'t_end'"),
    ("t_end = ", "not valid TOML"),
]


@pytest.mark.parametrize(("text", "key"), MALFORMED, ids=[k for _, k in MALFORMED])
def test_malformed_spec_names_the_file_and_the_key(text: str, key: str) -> None:
    with pytest.raises(ProblemFileError) as exc:
        loads_spec(text, "bad_sweep.toml")
    assert isinstance(exc.value, ValueError)
    assert "bad_sweep.toml" in str(exc.value) and key in str(exc.value)


def test_missing_spec_file_is_a_problem_file_error(tmp_path: Path) -> None:
    with pytest.raises(ProblemFileError, match=r"no_such\.toml"):
        load_spec(tmp_path / "no_such.toml")
    with pytest.raises(ProblemFileError, match=r"shipped specs: .*paper_small"):
        load_spec("paper_smal")


class _Unpicklable(float):
    """A number JSON writes but pickle refuses (it could not reach a worker process)."""

    def __reduce__(self) -> object:
        raise TypeError("cannot pickle _Unpicklable")


@pytest.mark.parametrize(
    "value",
    [lambda: 0.05, threading.Lock(), _Unpicklable(0.05), {1: 0.05}, complex(0.05, 0.0)],
    ids=["function", "lock", "float-subclass", "int-keyed-table", "complex"],
)
def test_a_law_group_built_in_code_refuses_a_parameter_a_spec_file_could_not_hold(value: object) -> None:
    # Before the check, a sweep of such a group failed in a worker (pickling) or in the table's
    # JSON column, with each worker count failing differently; the float subclass ran on one worker.
    with pytest.raises(InputTypeError, match=r"law group 'sr': parameter 'k0' is .*JSON values") as exc:
        LawGroup("sr", {"k0": value})
    assert isinstance(exc.value, TypeError)
    with pytest.raises(InputTypeError, match="parameter names must be strings"):
        LawGroup("sr", {0: 0.05})  # type: ignore[dict-item]
    with pytest.raises(InputTypeError, match="a dict of parameter names"):
        LawGroup("sr", [("k0", 0.05)])  # type: ignore[arg-type]


def test_a_law_group_takes_numpy_numbers_as_the_numbers_a_spec_file_writes() -> None:
    group = LawGroup("sr", {"k0": np.float64(0.05), "k_max": np.float32(0.5), "x": np.arange(2)})
    assert group.params == {"k0": 0.05, "k_max": 0.5, "x": [0, 1]}
    assert [type(v) for v in group.params.values()] == [float, float, list]
    assert type(group.params["x"][0]) is int
    assert group.label == "sr(k0=0.05,k_max=0.5,x=[0,1])"
    spec = tiny()
    code = dataclasses.replace(spec, groups=(LawGroup("sr", {"k0": np.float64(0.05)}),))
    ran = qpsteer.sweep.run(code, workers=2, progress=False)  # pickled to two workers
    assert set(ran.column("group").to_pylist()) == {"sr(k0=0.05)"}
    assert ran.num_rows == len(spec.theta0) * len(spec.directions)


# ----------------------------------------------------------------------------------------------
# The cases: directions, the array's symmetry, case ids


def test_pyramid_half_turn_is_a_symmetry_of_its_axes() -> None:
    array = qpsteer.pyramid()
    sym = array_symmetry(array)
    assert sym is not None
    q, p = sym.rotation, sym.permutation
    np.testing.assert_allclose(q @ q, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(q), 1.0)
    for i in range(4):
        np.testing.assert_allclose(q @ array.gimbal_axes[i], array.gimbal_axes[p[i]], atol=1e-12)
        np.testing.assert_allclose(q @ array.rotor_axes[i], array.rotor_axes[p[i]], atol=1e-12)
    theta = np.array([0.3, -1.2, 2.0, 0.7])
    np.testing.assert_allclose(array.momentum(sym.apply_theta(theta)), q @ array.momentum(theta), atol=1e-12)
    dirs = hemisphere_directions(100, sym)
    assert np.all(dirs @ sym.normal >= 0) and 95 <= len(dirs) <= 105


def test_a_hemisphere_run_stands_for_its_mirror_image() -> None:
    """sr+null along d and along Q d from zero angles: the same metrics (the symmetry, simulated)."""
    array = qpsteer.pyramid()
    sym = array_symmetry(array)
    assert sym is not None
    d = hemisphere_directions(6, sym)
    hdot = np.concatenate([d, d @ sym.rotation.T])
    cols = simulate_batch(array, laws.get("sr+null"), hdot, 2.0, 0.01).columns()
    for name in ("min_m", "max_rate", "reach_singular", "reach_rate", "torque_error_integral"):
        np.testing.assert_allclose(cols[name][: len(d)], cols[name][len(d) :], rtol=1e-9, atol=1e-12)


def test_case_ids_are_unique_and_stable() -> None:
    spec = load_spec("grid_random")
    ids = {case_id(g.label, s, k) for g in spec.groups for s in range(len(spec.theta0)) for k in range(3)}
    assert len(ids) == len(spec.groups) * len(spec.theta0) * 3
    assert case_id("sr+null(k0=0.1)", 2, 17) == "sr+null(k0=0.1)/s002/d00017"


# ----------------------------------------------------------------------------------------------
# The table: inputs, metrics against simulate_batch and simulate


def test_table_has_one_row_per_case_with_its_inputs(paper_small: tuple[Path, qpsteer.sweep.SweepRun]) -> None:
    _, result = paper_small
    t, spec = result.table, load_spec("paper_small")
    assert t.num_rows == spec.n_cases and result.computed == spec.n_cases
    assert t.column("case").to_pylist() == list(range(spec.n_cases))
    assert len(set(t.column("case_id").to_pylist())) == spec.n_cases
    d_idx = t.column("direction_index").to_numpy()
    dirs = np.stack([t.column(c).to_numpy() for c in ("dir_x", "dir_y", "dir_z")], axis=1)
    np.testing.assert_array_equal(dirs, spec.directions[d_idx])
    assert t.column("law").to_pylist() == [g for g in laws.PAPER_LAWS for _ in range(50)]
    assert set(t.column("status").to_pylist()) <= {"success", "singular", "failed"}
    for name in TrajectoryBatch.METRICS:
        if name in t.column_names:
            assert np.all(np.isfinite(t.column(name).to_numpy()))


def _row(t, law: str, direction: int) -> dict:
    rows = [r for r in t.to_pylist() if r["law"] == law and r["direction_index"] == direction]
    assert len(rows) == 1
    return rows[0]


@pytest.mark.parametrize("law", laws.PAPER_LAWS)
def test_x_row_equals_simulate_batch_and_simulate(
    paper_small: tuple[Path, qpsteer.sweep.SweepRun], law: str
) -> None:
    row = _row(paper_small[1].table, law, 48)  # directions[48] is X
    array = qpsteer.pyramid()
    cols = simulate_batch(array, laws.get(law), [[1.0, 0.0, 0.0]], 3.0, 0.01, rate_limit=2.0).columns()
    for name, values in cols.items():
        if isinstance(row[name], str):
            assert row[name] == values[0], name
        else:
            assert row[name] == pytest.approx(float(values[0]), rel=1e-12, abs=1e-12), name
    traj = qpsteer.simulate(array, laws.get(law), [1.0, 0.0, 0.0], 3.0, 0.01, method="sampled")
    assert row["status"] == traj.status
    assert row["min_m"] == pytest.approx(float(traj.m.min()), rel=1e-12)
    np.testing.assert_allclose([row[f"final_h_{c}"] for c in "xyz"], traj.h[-1], atol=1e-12)
    assert row["max_rate"] == pytest.approx(float(np.abs(traj.theta_dot).max()), rel=1e-12)


def test_x_direction_known_values(paper_small: tuple[Path, qpsteer.sweep.SweepRun]) -> None:
    """The paper's x_axis (sampled): mp stops at the elliptic singular state h_x = 2 cos(beta), sr stays."""
    t = paper_small[1].table
    mp, sr, null = _row(t, "mp", 48), _row(t, "sr", 48), _row(t, "null", 48)
    assert mp["status"] == "singular"
    assert mp["final_h_x"] == pytest.approx(2 * np.cos(BETA), abs=0.01)
    assert sr["status"] == "success" and sr["final_h_x"] == pytest.approx(2 * np.cos(BETA), abs=0.01)
    envelope = 2 + 2 * np.cos(BETA)
    assert sr["reach_singular"] <= 2 * np.cos(BETA) / envelope + 0.01
    # Fig. 2: the null motion keeps m away from 0 and carries h_x past 2 cos(beta), above 2 rad/s.
    assert null["status"] == "success" and null["min_m"] > 0.3 and null["max_rate"] > 2.0
    assert null["final_h_x"] > 2 * np.cos(BETA) + 1.0


def test_summary_is_median_and_worst_per_law(paper_small: tuple[Path, qpsteer.sweep.SweepRun]) -> None:
    out, result = paper_small
    t = result.table
    groups = np.asarray(t.column("group").to_pylist())
    reach = t.column("reach_singular").to_numpy()
    rate = t.column("max_rate").to_numpy()
    rows = {r["group"]: r for r in table.summary_rows(t)}
    for law in laws.PAPER_LAWS:
        assert rows[law]["reach_singular_median"] == np.median(reach[groups == law])
        assert rows[law]["reach_singular_worst"] == reach[groups == law].min()
        assert rows[law]["max_rate_worst"] == rate[groups == law].max()
        assert rows[law]["cases"] == 50
    md = (out / "summary.md").read_text()
    assert all(f"| {law} | 50 |" in md for law in laws.PAPER_LAWS)
    assert (out / "summary.csv").read_text().splitlines()[0].startswith("group,cases,success,singular,failed")


def test_files_written_where_out_says(paper_small: tuple[Path, qpsteer.sweep.SweepRun]) -> None:
    out, result = paper_small
    names = {p.name for p in result.files}
    expected = {
        "sweep.parquet",
        "summary.csv",
        "ranking.csv",
        "summary.md",
        "report.html",  # the interactive page (plotly.min.js beside it, not listed: shared)
    }  # figures=False (the CLI test draws)
    assert names == expected and all((out / n).stat().st_size > 0 for n in names)
    assert pq.read_table(out / "sweep.parquet").equals(result.table)
    assert (
        json.loads((out / "sweep.json").read_text())["fingerprint"] == load_spec("paper_small").fingerprint()
    )


# ----------------------------------------------------------------------------------------------
# Resumption


@pytest.fixture()
def recorded(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The case numbers simulate_batch is called for (in this process: workers=1)."""
    seen: list[int] = []
    real = engine.simulate_cases

    def record(batch: engine.Batch) -> dict:
        seen.extend(int(c) for c in batch.cases)
        return real(batch)

    monkeypatch.setattr(engine, "simulate_cases", record)
    return seen


def test_rerun_computes_only_deleted_and_truncated_chunks(tmp_path: Path, recorded: list[int]) -> None:
    spec = tiny()
    one_shot = qpsteer.sweep.run(spec, workers=1, progress=False)
    recorded.clear()
    first = qpsteer.sweep.run_sweep(
        spec, out=tmp_path, workers=1, batch_size=5, progress=False, figures=False
    )
    assert sorted(recorded) == list(range(24)) and first.table.equals(one_shot)
    chunks = sorted((tmp_path / "chunks").glob("part-*.parquet"))
    assert len(chunks) == 6  # 2 laws x 12 cases, 5 a batch: 5 + 5 + 2 each
    lost = set(pq.read_table(chunks[1]).column("case").to_pylist())
    lost |= set(pq.read_table(chunks[4]).column("case").to_pylist())
    chunks[1].unlink()
    data = chunks[4].read_bytes()
    chunks[4].write_bytes(data[: len(data) // 2])
    recorded.clear()
    again = qpsteer.sweep.run_sweep(
        spec, out=tmp_path, workers=1, batch_size=5, progress=False, figures=False
    )
    assert (
        sorted(recorded) == sorted(lost) and again.computed == len(lost) and again.resumed == 24 - len(lost)
    )
    assert again.table.equals(one_shot)
    recorded.clear()
    assert qpsteer.sweep.run_sweep(spec, out=tmp_path, workers=1, progress=False, figures=False).computed == 0
    assert recorded == []


def test_interrupted_run_resumes_with_the_missing_cases(
    tmp_path: Path, recorded: list[int], monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = tiny()
    real = table.write_chunk
    written: list[int] = []

    def interrupt_after_two(root, sp, rows):
        if len(written) == 2:
            raise KeyboardInterrupt
        written.append(rows.num_rows)
        return real(root, sp, rows)

    monkeypatch.setattr(table, "write_chunk", interrupt_after_two)
    with pytest.raises(KeyboardInterrupt):
        qpsteer.sweep.run(spec, out=tmp_path, workers=1, batch_size=4, progress=False, figures=False)
    monkeypatch.setattr(table, "write_chunk", real)
    recorded.clear()
    result = qpsteer.sweep.run_sweep(
        spec, out=tmp_path, workers=1, batch_size=7, progress=False, figures=False
    )
    assert result.resumed == 8 and sorted(recorded) == list(range(8, 24))
    assert result.table.equals(qpsteer.sweep.run(spec, workers=1, progress=False))


def test_another_spec_into_the_same_out_is_refused(tmp_path: Path) -> None:
    qpsteer.sweep.run(tiny(), out=tmp_path, workers=1, progress=False, figures=False)
    other = tiny(TINY.replace("count = 10", "count = 11"))
    with pytest.raises(SweepMismatchError, match="another sweep"):
        qpsteer.sweep.run(other, out=tmp_path, workers=1, progress=False, figures=False)
    renamed = tiny(TINY.replace('name = "tiny"', 'name = "tiny2"\ndescription = "same cases"'))
    assert (
        qpsteer.sweep.run_sweep(renamed, out=tmp_path, workers=1, progress=False, figures=False).computed == 0
    )


def test_process_pool_equals_in_process_run() -> None:
    spec = tiny()
    local = qpsteer.sweep.run(spec, workers=1, progress=False)
    assert qpsteer.sweep.run(spec, workers=2, batch_size=5, progress=False).equals(local)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_bad_workers_and_batch_size(bad: object) -> None:
    with pytest.raises(qpsteer.errors.ParameterError, match="workers"):
        qpsteer.sweep.run(tiny(), workers=bad, progress=False)  # type: ignore[arg-type]
    with pytest.raises(qpsteer.errors.ParameterError, match="batch_size"):
        qpsteer.sweep.run(tiny(), batch_size=bad, progress=False)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------------------
# The command line


@pytest.fixture()
def cli(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(qpsteer.cli, "PLUGINS", (sweep_cli,))
    return qpsteer.cli.main


def test_cli_help(cli, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli(["sweep", "--help"]) == 0
    text = capsys.readouterr().out
    for option in ("--out", "--scheduler", "--workers", "--batch-size", "--format", "--dpi", "dask worker"):
        assert option in text


def test_cli_malformed_spec_exits_2(cli, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("count = 10", "count = -3"))
    assert cli(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "qpsteer: error:" in err and "bad.toml" in err and "'directions.count'" in err
    assert not (tmp_path / "out").exists()
    assert cli(["sweep", str(bad), "--workers", "0"]) == 2


@pytest.mark.slow
def test_cli_writes_where_out_says(cli, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    out = tmp_path / "deep" / "out"
    assert (
        cli(["sweep", str(spec), "--out", str(out), "--workers", "1", "--format", "svg", "--dpi", "50"]) == 0
    )
    assert pq.read_table(out / "sweep.parquet").num_rows == 24
    assert {p.name for p in out.glob("*.svg")} == {"map_mp.svg", "map_sr_plus_null.svg", "compare.svg"}
    assert "24 cases computed" in capsys.readouterr().err
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("count = 10", "count = 9"))
    assert cli(["sweep", str(other), "--out", str(out)]) == 2


def test_hemisphere_maps_draw_each_run_at_both_directions() -> None:
    from qpsteer.sweep.figures import _mapped

    spec = load_spec("hemisphere")
    assert spec.symmetry is not None
    values = np.arange(len(spec.directions), dtype=float)
    dirs, vals = _mapped(spec, values)
    k = len(spec.directions)
    np.testing.assert_allclose(dirs[k:], spec.directions * [-1.0, -1.0, 1.0], atol=1e-15)
    np.testing.assert_array_equal(vals, np.concatenate([values, values]))


FAILED_TINY = """
name = "failed_tiny"
torque = 10.0
t_end = 1.0
dt = 0.02
rate_limit = 1.5
[array]
type = "cone"
n = 6
h0 = 10.0
locked = [5]
locked_angles = [0.0]
[directions]
kind = "fibonacci"
count = 30
[initial]
kind = "zero"
[laws.sr]
[laws.gsr]
"""


@pytest.mark.slow
@pytest.mark.parametrize("text", [TINY, FAILED_TINY], ids=["pyramid", "failed cone"])
def test_sweep_figures_are_legible(text: str) -> None:
    """The maps' fixed layout fits the titles, the legend of internal stops and a failed CMG's marks."""
    from legibility import overlaps

    from qpsteer.sweep.figures import plot_law_comparison, plot_reach_map

    spec = tiny(text)
    result = qpsteer.sweep.run(spec, workers=1, progress=False)
    for group in dict.fromkeys(result.column("group").to_pylist()):
        fig = plot_reach_map(spec, result, group)
        assert fig.get_layout_engine() is None
        assert overlaps(fig) == [], group
    assert overlaps(plot_law_comparison(spec, result)) == []
    with pytest.raises(
        qpsteer.errors.UnknownNameError, match=r"no rows of law group 'sr\+nul'.*did you mean 'sr\+null'"
    ):
        plot_reach_map(tiny(), qpsteer.sweep.run(tiny(), workers=1, progress=False), "sr+nul")


_WORKERS_SEE = """
import os, sys, tempfile
import qpsteer.sweep
from qpsteer.sweep import engine, spec

before = engine.run_batch

def run_batch(batch):  # in a pool worker: what it had imported when its first batch came
    # one write of a whole line: the workers' lines do not interleave (a pipe keeps short writes whole)
    os.write(2, f"batch-start {os.getpid()} {'pandas' in sys.modules}\\n".encode())
    return before(batch)

engine.run_batch = run_batch
with tempfile.TemporaryDirectory() as out:
    qpsteer.sweep.run_sweep(spec.loads_spec(sys.argv[1]), out=out, workers=2, batch_size=6,
                            progress=False, figures=False, report=False)
print("main", "pandas" in sys.modules)
"""


def test_pool_workers_inherit_pyarrows_first_conversion() -> None:
    """pyarrow imports pandas at its first numpy conversion: once before the pool, not once per worker."""
    import importlib.util
    import subprocess
    import sys

    if importlib.util.find_spec("pandas") is None:
        pytest.skip("pandas is not installed: pyarrow's first conversion imports nothing")
    probe = "import sys, pyarrow as pa, numpy as np; pa.array(np.zeros(1)); print('pandas' in sys.modules)"
    premise = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert premise.stdout.strip() == "True"  # what engine.first_conversion does the work for
    run = subprocess.run(
        [sys.executable, "-c", _WORKERS_SEE, TINY], capture_output=True, text=True, check=False, timeout=300
    )
    assert run.returncode == 0, run.stderr
    seen = [line.split()[1:] for line in run.stderr.splitlines() if line.startswith("batch-start ")]
    assert len(seen) == 4, run.stderr  # 24 cases in batches of 6, over the pool's workers
    assert all(flag == "True" for _, flag in seen)  # imported before each worker's first batch
    assert run.stdout.strip() == "main True"


def test_the_comparisons_title_counts_its_cases_directions_and_states() -> None:
    from qpsteer.sweep.figures import plot_law_comparison

    spec = tiny()
    result = qpsteer.sweep.run(spec, workers=1, progress=False)
    title = plot_law_comparison(spec, result).texts[0].get_text()
    assert title == "Sweep tiny: 24 cases, 12 directions x 1 initial state per law"
