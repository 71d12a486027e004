"""``mpfield plot`` and :mod:`mpfield.plotting.snapshot` (issue 4, items 3 and 5).

Figures are written with Agg (plain ``Figure`` objects, no pyplot) and checked to be not blank:
many distinct colours, and the highlight colours present where cells are coloured.
"""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

pytest.importorskip("matplotlib")
import imageio.v3 as iio  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from mpfield.analysis import analyse  # noqa: E402
from mpfield.io.trajectory import open_trajectory  # noqa: E402
from mpfield.analysis.cells import central_cell  # noqa: E402
from mpfield.plotting.trajectory import highlights  # noqa: E402
from mpfield.plotting.snapshot import PALETTE, draw_tissue, snapshot_figure, tissue_colours  # noqa: E402
from trajhelpers import T1_PINS, invoke, synthetic_config, write_synthetic  # noqa: E402




def rgb(path):
    im = iio.imread(path)
    return im[..., :3].astype(int)


def has_colour(im, colour, tol=12, min_pixels=50):
    """At least min_pixels pixels within tol (per channel, 0-255) of a matplotlib colour."""
    ref = np.array(to_rgb(colour)) * 255
    return int(np.all(np.abs(im - ref) <= tol, axis=-1).sum()) >= min_pixels


def n_colours(im):
    return len(np.unique(im.reshape(-1, 3), axis=0))


def test_plot_writes_a_png_that_is_not_blank(quick, tmp_path):
    out = tmp_path / "fig.png"
    r = invoke("plot", quick, "-o", out)
    assert r.exit_code == 0, r.output
    im = rgb(out)
    assert im.shape[0] > 300 and im.shape[1] > 600          # snapshot + two panels
    assert im.std() > 20                                     # not one flat colour
    assert n_colours(im) > 50                                # lines, fills, text, antialiasing
    assert has_colour(im, PALETTE["track"])                  # the tracked cell is filled
    assert has_colour(im, PALETTE["neighbour"])              # and its first neighbours
    assert has_colour(im, PALETTE["cell"])


@pytest.mark.parametrize("suffix", [".svg", ".pdf"])
def test_plot_vector_formats(quick, tmp_path, suffix):
    out = tmp_path / f"fig{suffix}"
    r = invoke("plot", quick, "-o", out, "--frame", 0, "--track", 3, "--labels")
    assert r.exit_code == 0, r.output
    head = out.read_bytes()[:200]
    assert (b"<svg" in out.read_bytes()[:2000]) if suffix == ".svg" else head.startswith(b"%PDF")


def test_plot_default_output_beside_input(tmp_path):
    p = write_synthetic(tmp_path / "run.h5", n_frames=3)
    r = invoke("plot", p)
    assert r.exit_code == 0, r.output
    assert (tmp_path / "run.png").stat().st_size > 10_000


@pytest.mark.parametrize("args, needle", [
    (["-o", "fig.jpg"], "must be one of"),
    (["--frame", "99"], "frames 0 .. 5"),
    (["--track", "16"], "cells 0 .. 15"),
    (["--kind", "heatmap"], "takes a sweep directory"),
])
def test_plot_usage_errors_exit_2_one_line(tmp_path, args, needle):
    p = write_synthetic(tmp_path / "run.h5", n_frames=6)
    args = [str(tmp_path / a) if a.endswith(".jpg") else a for a in args]
    r = invoke("plot", p, *args)
    assert r.exit_code == 2, r.output
    assert len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr


def test_plot_frame_without_fields(tmp_path):
    p = write_synthetic(tmp_path / "run.h5", n_frames=5, fields_every=2)
    assert invoke("plot", p, "--frame", 2, "-o", tmp_path / "a.png").exit_code == 0
    r = invoke("plot", p, "--frame", 1, "-o", tmp_path / "b.png")
    assert r.exit_code == 2 and "frame 1 has no stored fields" in r.stderr and "0, 2" in r.stderr


@pytest.mark.parametrize("command", ["plot", "movie"])
def test_a_run_that_failed_before_its_first_frame_is_told_so(tmp_path, command):
    """No frame at all: the one line says so and why the run ended, not that fields_every should be set."""
    p = write_synthetic(tmp_path / "f.h5", n_frames=0, status="failed: step 2 (t = -8): cell 0 blew up")
    r = invoke(command, p, "-o", tmp_path / ("x.png" if command == "plot" else "x.gif"))
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "has no frame yet (run failed: step 2 (t = -8): cell 0 blew up)" in lines[0], lines
    assert "fields_every" not in lines[0] and not list(tmp_path.glob("x.*"))


@pytest.mark.parametrize("command", ["plot --frame 2", "movie"])
def test_no_fields_exit_2_one_line(tmp_path, command):
    # plot without --frame draws the MSD and neighbour-change panels (tests/plotting/test_figures.py)
    p = write_synthetic(tmp_path / "bare.h5", n_frames=4, with_fields=False)
    r = invoke(*command.split()[:1], p, *command.split()[1:],
               "-o", tmp_path / ("x.png" if command.startswith("plot") else "x.gif"))
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "stores no fields" in lines[0] and "output.fields_every" in lines[0]
    assert not list(tmp_path.glob("x.*"))


def test_t1_demo_colours_the_red_and_blue_pairs(tmp_path):
    p = write_synthetic(tmp_path / "t1.h5", synthetic_config(pins=T1_PINS), n_frames=3)
    with open_trajectory(p) as tr:
        colours, track, caption = highlights(tr)
    # pins: (9, 10) twice, then (5, 13): red is the first pinned pair, blue the second distinct one
    assert colours == {9: PALETTE["red"], 10: PALETTE["red"], 5: PALETTE["blue"], 13: PALETTE["blue"]}
    assert track is None and "red: cells 9, 10" in caption and "blue: cells 5, 13" in caption
    out = tmp_path / "t1.png"
    assert invoke("plot", p, "-o", out).exit_code == 0
    im = rgb(out)
    assert has_colour(im, PALETTE["red"]) and has_colour(im, PALETTE["blue"])
    assert not has_colour(im, PALETTE["track"])


def test_default_track_is_the_central_cell(tmp_path):
    p = write_synthetic(tmp_path / "run.h5", n_frames=2)
    with open_trajectory(p) as tr:
        com0 = tr.com[0]
        colours, track, _ = highlights(tr)
        pairs, _ = tr.neighbours(0)
    assert track == central_cell(com0, 60, 52)
    nb = {int(j) for i, j in pairs if i == track} | {int(i) for i, j in pairs if j == track}
    assert len(nb) == 6                                       # hexagonal lattice
    assert colours == {track: PALETTE["track"], **{c: PALETTE["neighbour"] for c in nb}}


def render(fig):
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].astype(int)


@pytest.mark.parametrize("centre", [(30.0, 26.0), (0.5, 0.5), (59.0, 26.0), (30.0, 51.5)])
def test_draw_tissue_wraps_cells_across_the_boundary(centre):
    # One disc of radius 10 on a 60 x 52 periodic lattice, centred in the middle, at a corner and
    # at the edges: the filled area must be the disc's area wherever it sits (the pieces of a
    # wrapped cell add up). Tolerance 3 %: pixel discretisation of the contour (~1 px of ~40 px radius).
    Lx, Ly, R = 60, 52, 10.0
    x = np.arange(Lx)[:, None]
    y = np.arange(Ly)[None, :]
    dx = (x - centre[0] + Lx / 2) % Lx - Lx / 2
    dy = (y - centre[1] + Ly / 2) % Ly - Ly / 2
    field = 0.5 * (1 - np.tanh((np.hypot(dx, dy) - R) / 1.0))[None]
    fig = Figure(figsize=(6.0, 5.2), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    draw_tissue(ax, field, Lx, Ly, colours={0: "#ff0000"}, linewidth=0.0)
    ax.set_axis_off()
    im = render(fig)
    red = np.all(np.abs(im - [255, 0, 0]) <= 60, axis=-1).mean()
    assert red == pytest.approx(np.pi * R**2 / (Lx * Ly), rel=0.03)


def test_snapshot_figure_api(tmp_path):
    p = write_synthetic(tmp_path / "run.h5", n_frames=4)
    with open_trajectory(p) as tr:
        a = analyse(tr)
        fields = tr.fields(3)
    fig = snapshot_figure(fields, 60, 52, a, time=30.0, colours=tissue_colours(16, track=0, neighbours=[1]))
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    assert len(snapshot_figure(fields, 60, 52).axes) == 1      # snapshot only, without analysis
    with pytest.raises(ValueError, match="shape"):
        snapshot_figure(fields[:, :10], 60, 52)
    with pytest.raises(ValueError, match="out of range"):
        tissue_colours(16, track=16)


def test_sweep_kinds_dispatch_to_plotting_sweep(tmp_path, monkeypatch):
    # the sweep module is written elsewhere; check only the wiring with a stand-in
    calls = []

    def fig(name):
        def f(*args):
            calls.append((name, args))
            return Figure()
        return f

    fake = types.ModuleType("mpfield.plotting.sweep")
    fake.heatmaps, fake.lines, fake.msd_curves = fig("heatmaps"), fig("lines"), fig("msd_curves")
    fake.figure_name = lambda kind, at: f"{kind}.png"
    monkeypatch.setitem(sys.modules, "mpfield.plotting.sweep", fake)
    import mpfield.plotting
    monkeypatch.setattr(mpfield.plotting, "sweep", fake, raising=False)
    d = tmp_path / "sweep"
    d.mkdir()
    for kind in ("heatmap", "lines"):
        r = invoke("plot", d, "--kind", kind)
        assert r.exit_code == 0, r.output
        assert (d / f"{kind}.png").exists()
    r = invoke("plot", d, "--kind", "msd", "--at", "adhesion.sigma=1.1", "--at", "adhesion.tau=100",
               "-o", tmp_path / "m.svg")
    assert r.exit_code == 0, r.output
    assert calls == [("heatmaps", (d, {})), ("lines", (d, {})),
                     ("msd_curves", (d, {"adhesion.sigma": 1.1, "adhesion.tau": 100}))]
    r = invoke("plot", d)
    assert r.exit_code == 2 and "is a directory" in r.stderr


def test_removed_cells_are_drawn_as_gone_with_the_count_in_the_title(tmp_path):
    """A frame after a removal: the removed cell is not drawn (its field is 0) but marked by a grey
    x where it was last; the title gives the frame's count; the neighbour-change panel shows the
    neighbours lost to the removal apart."""
    from mpfield.analysis.cells import removed_cells
    from mpfield.plotting.trajectory import cell_count, snapshot_of
    p = write_synthetic(tmp_path / "r.h5", n_frames=6, removed={5: 3})
    fig = snapshot_of(p, frame=4, track=0)
    assert "frame 4, 15 of 16 cells (1 extruded)" in fig._suptitle.get_text()
    assert "frame 2, 16 cells" in snapshot_of(p, frame=2, track=0)._suptitle.get_text()
    with open_trajectory(p) as tr:
        gone, where = removed_cells(tr.com, tr.alive, 4)
        assert gone.tolist() == [5] and np.array_equal(where[0], tr.com[2, 5])     # its last centre
        assert cell_count(tr.alive[4]) == "15 of 16 cells (1 extruded)"
        a = analyse(tr, n_boot=0)
        fields, com = tr.fields(4), tr.com[4]
    assert not fields[5].any()
    out = tmp_path / "r.png"
    FigureCanvasAgg(fig).print_png(str(out))
    assert has_colour(rgb(out), PALETTE["removed"], tol=20, min_pixels=5)
    dn_lines = [ln.get_label() for ln in fig.axes[2].get_lines()]
    assert "neighbours lost to removals" in dn_lines and "(15 cells alive at the end)" in \
        fig.axes[1].get_lines()[0].get_label()
    # labels skip the removed cell (no centre), the drawing does not fail on its NaN centre
    draw_tissue(Figure().add_subplot(), fields, 60, 52, labels=True, com=com, removed=where)
    assert a.meta["n_cells_msd"] == 15
    r = invoke("plot", p, "-o", tmp_path / "cli.png", "--frame", 5)
    assert r.exit_code == 0, r.output
