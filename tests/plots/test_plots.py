"""qpsteer.plots: the paper-style figures (rendered headless, inspected through the Figure API)."""

import dataclasses
import io
import math
from typing import Any

import matplotlib
import numpy as np
import pytest
from conftest import ROOT
from legibility import overlaps
from matplotlib.figure import Figure

import qpsteer
from qpsteer.errors import ParameterError, QpsteerError
from qpsteer.plots import plot_comparison, plot_trajectory, trajectory_title


def _simulate(law: str, maneuver: str = "x_axis") -> qpsteer.Trajectory:
    man = qpsteer.load_maneuver(maneuver)
    return qpsteer.simulate(man.array, qpsteer.laws.get(law, **man.params_for(law)), man)


@pytest.fixture(scope="module")
def sr_traj() -> qpsteer.Trajectory:
    return _simulate("sr")


@pytest.fixture(scope="module")
def mp_traj() -> qpsteer.Trajectory:
    return _simulate("mp")


def _truncate(traj: qpsteer.Trajectory, n: int) -> qpsteer.Trajectory:
    arrays = {name: np.asarray(getattr(traj, name))[:n].copy() for name in traj._ARRAYS}
    return dataclasses.replace(traj, **arrays, status="failed", message="truncated for the test")


def _render(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=40)
    data = buf.getvalue()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return data


def _axis_by_ylabel(fig: Figure, text: str):
    found = [ax for ax in fig.axes if text in ax.get_ylabel()]
    assert found, f"no axes with a y label containing {text!r}: {[a.get_ylabel() for a in fig.axes]}"
    return found[0]


def _hlines_at(ax, y: float) -> list:
    return [
        ln
        for ln in ax.get_lines()
        if len(ln.get_ydata()) == 2
        and np.allclose(ln.get_ydata(), y)
        and ln.get_xdata()[0] != ln.get_xdata()[1]
    ]


def _vlines_at(ax, x: float) -> list:
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2 and np.allclose(ln.get_xdata(), x)]


@pytest.mark.slow
def test_plot_trajectory_panels_have_units_and_rate_limit(sr_traj):
    fig = plot_trajectory(sr_traj)
    assert isinstance(fig, Figure)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert len(fig.axes) == 8
    for unit in ("(rad/s)", "(N m s)", "(N m)", "(1/s)"):
        assert any(unit in lab for lab in labels), (unit, labels)
    assert all(lab for lab in labels), "every panel has a y label"
    assert all(ax.get_xlabel() == "time t (s)" for ax in fig.axes[-2:])
    rate_ax = _axis_by_ylabel(fig, "max |θ̇| (rad/s)")
    limit = _hlines_at(rate_ax, 2.0)
    assert limit and limit[0].get_label() == "2 rad/s limit"
    assert limit[0].get_linestyle() == "--"
    legend = [t.get_text() for t in rate_ax.get_legend().get_texts()]
    assert "2 rad/s limit" in legend
    # solid total and dotted particular rate curves
    styles = {ln.get_label(): ln.get_linestyle() for ln in rate_ax.get_lines()}
    assert styles["total ‖θ̇‖∞"] == "-" and styles["particular ‖θ̇ₚ‖∞"] == ":"
    # a momentum curve per axis
    h_ax = _axis_by_ylabel(fig, "(N m s)")
    assert {ln.get_label() for ln in h_ax.get_lines()} >= {"h_x", "h_y", "h_z"}
    np.testing.assert_allclose(h_ax.get_lines()[0].get_ydata(), sr_traj.h[:, 0])
    title = fig._suptitle.get_text()
    assert "sr" in title and "x_axis" in title and "success" in title
    assert title == trajectory_title(sr_traj)
    # a successful run has no early-end marker
    assert not _vlines_at(fig.axes[0], float(sr_traj.t[-1]))
    _render(fig)


@pytest.mark.slow
def test_plot_trajectory_marks_early_end(mp_traj):
    assert mp_traj.status == "singular"
    t_last = float(mp_traj.t[-1])
    fig = plot_trajectory(mp_traj)
    title = fig._suptitle.get_text()
    assert "mp" in title and "x_axis" in title and "singular" in title
    assert f"{t_last:.4g}" in title
    for ax in fig.axes:
        assert _vlines_at(ax, t_last), ax.get_ylabel()
        assert ax.get_xlim()[1] == pytest.approx(3.0)  # the planned span, so the early end shows
    notes = [t.get_text() for t in fig.axes[0].texts]
    assert any("singular" in n and "ended" in n for n in notes), notes
    # the pseudoinverse's rates blow up: the rate axis turns logarithmic, the limit is still drawn
    rate_ax = _axis_by_ylabel(fig, "(rad/s)")
    assert rate_ax.get_yscale() == "log"
    assert _hlines_at(rate_ax, 2.0)
    _render(fig)


def test_plot_trajectory_options(sr_traj):
    fig = Figure()
    out = plot_trajectory(sr_traj, rate_limit=1.5, title="custom title", fig=fig)
    assert out is fig
    assert fig._suptitle.get_text() == "custom title"
    rate_ax = _axis_by_ylabel(fig, "(rad/s)")
    assert _hlines_at(rate_ax, 1.5)[0].get_label() == "1.5 rad/s limit"
    # drawing again into the same figure replaces, not stacks, the panels
    plot_trajectory(sr_traj, fig=fig)
    assert len(fig.axes) == 8


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2])
def test_plot_trajectory_short(mp_traj, n):
    short = _truncate(mp_traj, n)
    fig = plot_trajectory(short)
    assert "failed" in fig._suptitle.get_text()
    _render(fig)
    _render(plot_comparison([short, mp_traj]))


def test_plot_rejects_bad_input(sr_traj):
    with pytest.raises(ParameterError):
        plot_trajectory("not a trajectory")  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        plot_trajectory(sr_traj, rate_limit=-1.0)
    with pytest.raises(ParameterError):
        plot_trajectory(sr_traj, rate_limit=math.nan)
    with pytest.raises(QpsteerError):
        plot_comparison([])


def test_plot_comparison(sr_traj, mp_traj):
    null = _simulate("null")
    fig = plot_comparison([mp_traj, sr_traj, null])
    assert isinstance(fig, Figure)
    assert "x_axis" in fig._suptitle.get_text()
    labels = [ax.get_ylabel() for ax in fig.axes]
    for unit in ("(rad/s)", "(N m)", "(N m s)"):
        assert any(unit in lab for lab in labels), (unit, labels)
    rate_ax = _axis_by_ylabel(fig, "(rad/s)")
    assert _hlines_at(rate_ax, 2.0)[0].get_label() == "2 rad/s limit"
    legend_texts = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert any(t.startswith("mp (singular") for t in legend_texts), legend_texts
    assert "sr (success)" in legend_texts and "null (success)" in legend_texts
    # one m curve per law
    m_ax = _axis_by_ylabel(fig, "singularity measure")
    assert len([ln for ln in m_ax.get_lines() if ln.get_label() and not ln.get_label().startswith("_")]) == 3
    _render(fig)
    assert plot_comparison([sr_traj], title="one").get_suptitle() == "one"


@pytest.mark.slow
def test_plot_offline_comparison(sr_traj, mp_traj, tmp_path):
    from qpsteer.plots import plot_offline_comparison, write_figure

    ikp_like = dataclasses.replace(sr_traj, law="ikp")
    fig = plot_offline_comparison([ikp_like, mp_traj], "x_axis", rate_limit=1.5)
    assert "x_axis" in fig._suptitle.get_text() and "IKP" in fig._suptitle.get_text()
    rate_ax = _axis_by_ylabel(fig, "(rad/s)")
    limit = _hlines_at(rate_ax, 1.5)
    assert limit and limit[0].get_label() == "1.5 rad/s limit"
    # mp's rates near the singularity are clipped at five times the limit
    assert max(float(np.max(ln.get_ydata())) for ln in rate_ax.get_lines()) <= 7.5
    labels = [ax.get_ylabel() for ax in fig.axes if ax.get_visible()]
    assert "singularity measure m (-)" in labels and sum("(rad)" in lab for lab in labels) == 4
    assert all(ax.get_xlabel() == "time t (s)" for ax in fig.axes if ax.get_visible())
    assert overlaps(fig) == [] and fig.get_layout_engine() is None  # a fixed layout
    _render(fig)
    # a law that retraces another (qp-sr and sr) is narrower and dashed over it; the IKP is on top
    same = [ikp_like, sr_traj, dataclasses.replace(sr_traj, law="qp-sr")]
    ikp, first, second = plot_offline_comparison(same, "x_axis").axes[0].get_lines()[:3]
    assert ikp.get_zorder() > first.get_zorder() and first.get_linewidth() > second.get_linewidth()
    assert str(first._unscaled_dash_pattern) != str(second._unscaled_dash_pattern)
    # a failed array: five steered gimbals (three rows of panels) and a title of two lines
    cone = qpsteer.load_maneuver(str(ROOT / "problems" / "cone6_failed.toml"))
    law = qpsteer.laws.get("sr+lg", **cone.params_for("sr+lg"))
    run = qpsteer.simulate(cone.array, law, cone, t_end=0.5)
    failed = plot_offline_comparison([dataclasses.replace(run, law="ikp"), run], "cone6_failed")
    assert "CMG 6 locked" in failed._suptitle.get_text() and sum(ax.get_visible() for ax in failed.axes) == 7
    assert overlaps(failed) == []
    path = write_figure([ikp_like], tmp_path / "offline.png", "x_axis")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ParameterError):
        plot_offline_comparison([sr_traj], "x_axis", rate_limit=0.0)


# ----------------------------------------------------------------------------------------------
# Legibility: the fixed layouts fit runs of every kind (tests/legibility.py)


def test_the_legibility_check_finds_a_covered_text_a_cut_text_and_a_text_over_a_panel_or_legend():
    fig = Figure(figsize=(6.0, 3.0))
    left, right = fig.subplots(1, 2, gridspec_kw={"wspace": 0.5})
    left.set_title("a title")
    assert overlaps(fig) == []
    fig.text(0.25, 0.93, "covering the title", ha="center")
    fig.text(0.98, 0.5, "cut by the right edge")
    left.annotate("over the other panel", (0.5, 0.5), xytext=(1.6, 0.5), textcoords="axes fraction")
    found = overlaps(fig)
    assert any(
        "'covering the title' overlaps 'a title'" in p or "'a title' overlaps 'covering" in p for p in found
    )
    assert any("'cut by the right edge' is cut" in p for p in found), found
    assert any("'over the other panel' lies over the panel" in p for p in found), found
    right.plot([0.0, 1.0], [0.0, 1.0], label="a line")
    right.legend(loc="upper left")
    right.text(0.02, 0.98, "hidden", transform=right.transAxes, va="top", fontsize=6)
    assert any("'hidden' is under a legend" in p for p in overlaps(fig)), overlaps(fig)
    right.set_yticks(np.linspace(0.0, 1.0, 60))  # sixty labels in two inches
    assert any("overlaps" in p and "0." in p for p in overlaps(fig))


def _scaled_torque_error(traj: qpsteer.Trajectory, peak: float) -> qpsteer.Trajectory:
    """``traj`` with its torque error scaled to ``peak`` N m (the panel then has an offset text)."""
    err = np.asarray(traj.torque_error)
    return dataclasses.replace(traj, torque_error=err * (peak / float(np.max(np.abs(err)))))


@pytest.mark.slow
def test_run_figures_are_legible(sr_traj, mp_traj):
    null = _simulate("null", "corner")
    small_error = _scaled_torque_error(sr_traj, 3e-6)
    for traj in (sr_traj, mp_traj, null, small_error, _truncate(mp_traj, 1), _simulate("sr+null", "xy_axis")):
        fig = plot_trajectory(traj)
        assert fig.get_layout_engine() is None  # the fixed layout: nothing measured per drawing
        assert overlaps(fig) == [], trajectory_title(traj)
    long_title = plot_trajectory(sr_traj, title="a title " * 12)
    assert overlaps(long_title) == []


def test_log_axes_are_labelled_by_decade_as_plain_text(mp_traj):
    from qpsteer.plots._layout import decade_label

    assert [decade_label(v) for v in (1e-12, 1e-3, 1.0, 10.0, 1e300)] == [
        "10⁻¹²",
        "10⁻³",
        "10⁰",
        "10¹",
        "10³⁰⁰",
    ]
    assert [decade_label(v) for v in (3e-3, 0.0, -1.0, math.nan, math.inf)] == [""] * 5  # not a decade
    fig = plot_trajectory(mp_traj)  # its rate panel is logarithmic (mp's peak is 50 times the limit)
    fig.canvas.draw()
    labels = [t.get_text() for t in fig.axes[1].get_yticklabels() if t.get_text()]
    assert labels and all(text.startswith("10") and "$" not in text for text in labels)


def _png(fig: Figure) -> bytes:
    out = io.BytesIO()
    fig.savefig(out, dpi=30)
    return out.getvalue()


@pytest.mark.slow  # figure files (PNG bytes of many redrawn figures)
def test_a_reused_run_figure_is_pixel_for_pixel_a_new_one(sr_traj, mp_traj):
    """plot_trajectory(fig=a figure it drew) keeps the panels and their ticks, and nothing else: each
    run drawn into it, after runs of other kinds (a log rate axis, an offset text, an early end, a
    panel with nothing to show), gives the PNG bytes of a new Figure."""
    runs = [
        sr_traj,
        mp_traj,
        _scaled_torque_error(sr_traj, 3e-6),
        _truncate(mp_traj, 1),
        _simulate("null", "xy_axis"),
    ]
    fresh = [_png(plot_trajectory(traj)) for traj in runs]
    fig = plot_trajectory(runs[-1])
    for i in [0, 1, 2, 3, 4, 3, 2, 1, 0]:
        panels = fig.axes
        assert plot_trajectory(runs[i], fig=fig) is fig and fig.axes == panels  # reused, not rebuilt
        assert _png(fig) == fresh[i], trajectory_title(runs[i])
    other = Figure()
    other.subplots(1, 3)
    assert len(plot_trajectory(sr_traj, fig=other).axes) == 8  # any other figure is cleared
    fig.text(0.5, 0.5, "a note of the user's")  # changed since it was drawn: cleared, not reused
    assert plot_trajectory(runs[0], fig=fig).axes != panels and _png(fig) == fresh[0]


@pytest.mark.slow
@pytest.mark.parametrize("n_runs", [1, 4, 9])
def test_comparison_figures_are_legible_with_any_number_of_laws(sr_traj, mp_traj, n_runs):
    runs = [dataclasses.replace(sr_traj if i % 2 else mp_traj, law=f"law number {i}") for i in range(n_runs)]
    fig = plot_comparison(runs)
    assert overlaps(fig) == []
    assert sum(len(lg.get_texts()) for lg in fig.legends) == n_runs


def test_a_figure_stream_keeps_the_order_and_uses_workers_only_when_they_pay() -> None:
    """Jobs submitted one at a time come back in order, drawn by workers or here alike."""
    from qpsteer.plots.parallel import FIGURES_PER_WORKER, FigureStream

    jobs = [float(i * i) for i in range(2 * FIGURES_PER_WORKER)]
    for workers, parallel in ((2, True), (1, False)):
        called: list[str] = []
        with FigureStream(math.sqrt, len(jobs), workers) as stream:
            assert stream.parallel is parallel
            for job in jobs:
                stream.submit(job)
            got = stream.results(meanwhile=lambda called=called: called.append("report"))
        assert got == [float(i) for i in range(len(jobs))] and called == ["report"]
    with FigureStream(math.sqrt, FIGURES_PER_WORKER * 2 - 1, 2) as stream:
        assert not stream.parallel  # too few figures to pay for starting two workers
    with FigureStream(math.sqrt, 2, 2, per_worker=1) as stream:
        assert stream.parallel  # figures that each pay for a worker (the atlas's two)


#: A script that hands a figure pool what it cannot send: a function defined inside another, and
#: a job holding a lock, after good jobs. Each is refused with its error; the script then ends.
_UNSENDABLE = """
import math, threading
from qpsteer.errors import InputTypeError, SignatureError
from qpsteer.plots.parallel import FigureStream, map_figures

def main():
    def local(job):
        return job
    for workers in (1, 2):
        try:
            map_figures(local, [1.0, 2.0, 3.0, 4.0], workers, per_worker=1)
        except SignatureError as exc:
            print("fn refused:", workers, "top level of a module" in str(exc), flush=True)
    with FigureStream(math.sqrt, 4, 2, per_worker=1) as stream:
        assert stream.parallel
        stream.submit(4.0)
        try:
            stream.submit((9.0, threading.Lock()))
        except InputTypeError as exc:
            print("job refused:", "figure job 1" in str(exc), isinstance(exc, TypeError), flush=True)
        stream.submit(16.0)
        print("results:", stream.results(), flush=True)

main()
"""


def test_a_figure_pool_refuses_what_it_cannot_send_and_ends() -> None:
    """An unpicklable function or job is refused before the pool sees it (CPython's pool, handed
    one, could hang in its shutdown: the script runs in its own process, with a limit)."""
    import subprocess
    import sys

    try:
        out = subprocess.run(
            [sys.executable, "-c", _UNSENDABLE], cwd=ROOT, capture_output=True, text=True, timeout=300
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"a figure pool handed an unpicklable job did not end in 300 s: {exc.stdout!r}")
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == [
        "fn refused: 1 True",
        "fn refused: 2 True",
        "job refused: True True",
        "results: [2.0, 4.0]",
    ]


def _stream_in_a_daemon(jobs: list[float]) -> tuple[bool, list[float]]:
    from qpsteer.plots.parallel import FigureStream, map_figures

    with FigureStream(math.sqrt, len(jobs), 2, per_worker=1) as stream:
        parallel = stream.parallel
    return parallel, map_figures(math.sqrt, jobs, 2, per_worker=1)


def test_a_figure_stream_in_a_daemonic_process_draws_there() -> None:
    """A pool's worker may not start processes: the figures are drawn in it, not refused."""
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else None)
    with context.Pool(1) as pool:  # its worker is daemonic
        parallel, got = pool.apply(_stream_in_a_daemon, ([1.0, 4.0, 9.0],))
    assert parallel is False and got == [1.0, 2.0, 3.0]


class _NotToBePickled:
    """Shared data that fails if it is pickled: a forked worker must inherit it, not receive it."""

    def __init__(self, values: dict[str, float]) -> None:
        self.values = values

    def __reduce__(self) -> Any:
        raise TypeError("the shared value was pickled")


def _read_shared(key: str) -> float:
    from qpsteer.plots.parallel import shared

    return shared().values[key]


def test_shared_data_reaches_every_job_once_not_with_each_job() -> None:
    """``map_figures(shared=...)``: each job reads it by ``shared()``, in workers and here alike."""
    import multiprocessing

    from qpsteer.plots.parallel import map_figures, shared

    data = _NotToBePickled({"a": 1.0, "b": 2.0, "c": 3.0})
    jobs = ["c", "a", "b", "a"]
    assert map_figures(_read_shared, jobs, workers=1, shared=data) == [3.0, 1.0, 2.0, 1.0]  # here
    assert shared() is None  # restored after the jobs drawn here
    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("workers are spawned here: the shared value is sent to each worker once, pickled")
    # forked workers: the value is inherited (pickling it would raise), each job reads it
    assert map_figures(_read_shared, jobs, workers=2, per_worker=1, shared=data) == [3.0, 1.0, 2.0, 1.0]


def test_a_figure_stream_shuts_its_workers_down_when_the_caller_fails() -> None:
    from qpsteer.plots.parallel import FigureStream

    with pytest.raises(RuntimeError, match="a run failed"), FigureStream(math.sqrt, 8, 2) as stream:
        stream.submit(4.0)
        raise RuntimeError("a run failed")
    assert not stream.parallel  # closed: no pool left


def _idat_level(png: bytes) -> int:
    """The FLEVEL bits of a PNG's zlib stream (0: fastest, 2: zlib's default, 3: best)."""
    at = png.index(b"IDAT") + 4
    return png[at + 1] >> 6


def test_save_figure_writes_png_fast_with_the_same_pixels_and_other_formats_as_matplotlib(
    sr_traj: qpsteer.Trajectory, tmp_path
) -> None:
    from PIL import Image

    from qpsteer.plots._layout import PNG_COMPRESS_LEVEL, PNG_TEXT_HINTING, save_figure

    assert PNG_COMPRESS_LEVEL == 1 and PNG_TEXT_HINTING == "no_hinting"
    fig = plot_trajectory(sr_traj)
    before = matplotlib.rcParams["text.hinting"]
    path = save_figure(fig, tmp_path / "run.png", 40)
    assert path == tmp_path / "run.png"
    assert matplotlib.rcParams["text.hinting"] == before  # the setting is the file's, not global
    default, hinted = tmp_path / "default.png", tmp_path / "hinted.png"
    with matplotlib.rc_context({"text.hinting": "no_hinting"}):
        fig.savefig(default, dpi=40)
    fig.savefig(hinted, dpi=40)  # matplotlib's default hinting, outside the context
    fast, slow = path.read_bytes(), default.read_bytes()
    assert _idat_level(fast) == 0 and _idat_level(slow) == 2  # zlib level 1 against Pillow's 6
    with Image.open(path) as a, Image.open(default) as b, Image.open(hinted) as c:
        assert a.size == b.size and a.tobytes() == b.tobytes()  # lossless: the same pixels
        if before not in ("no_hinting", "none"):  # hinted text: other pixels, the same size
            assert a.size == c.size and a.tobytes() != c.tobytes()
    svg = save_figure(fig, tmp_path / "run.svg", 40)  # no Pillow settings for a vector format
    assert svg.read_text().lstrip().startswith("<?xml")


def test_no_label_search_leaves_the_pixels_as_matplotlibs_placement(
    sr_traj: qpsteer.Trajectory, tmp_path
) -> None:
    """The upper panels' x axes skip the label search (no label to place): the same figure."""
    from PIL import Image

    from qpsteer.plots._layout import save_figure

    ours = plot_trajectory(sr_traj)
    searched = plot_trajectory(sr_traj)
    fixed = [ax.xaxis for ax in searched.axes if not ax.xaxis._autolabelpos]
    assert len(fixed) == 6 and all(not axis.label.get_text() for axis in fixed)
    for axis in fixed:
        axis._autolabelpos = True  # matplotlib's own placement back (a private switch, test only)
    a, b = save_figure(ours, tmp_path / "a.png", 50), save_figure(searched, tmp_path / "b.png", 50)
    with Image.open(a) as x, Image.open(b) as y:
        assert x.size == y.size and x.tobytes() == y.tobytes()
