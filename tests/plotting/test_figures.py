"""Issue 25: figures a researcher can trust, checked through the data they draw (Agg, no pyplot):
line labels and seed counts, tick positions, colour-bar limits, axis labels, legends that cover no
data, the marked extruded cell, the fit's warning, and the commands' one-line errors.

Sweeps are hand-built (tests/sweephelpers.py: manifest, synthetic trajectories, summary_mean.csv),
trajectories synthetic (tests/trajhelpers.py): no simulation runs here.
"""

from __future__ import annotations

import logging
import re

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from mpfield.analysis import power_law_fit  # noqa: E402
from mpfield.analysis.report import Analysis  # noqa: E402
from mpfield.plotting.trajectory import energy_of, highlights, snapshot_of  # noqa: E402
from mpfield.errors import ConfigError  # noqa: E402
from mpfield.io.trajectory import open_trajectory  # noqa: E402
from mpfield.plotting.snapshot import PALETTE, draw_tissue, msd_panel, power_law_doubt  # noqa: E402
from mpfield.plotting.sweep import MAX_LINES, figure_name, heatmaps, lines, msd_curves  # noqa: E402
from sweephelpers import synthetic_sweep  # noqa: E402
from trajhelpers import T1_PINS, invoke, synthetic_config, write_synthetic  # noqa: E402

RING = tuple(dict(cells=c, omega=5.0, start=0.0, end=200.0)
             for c in ([1, 2], [1, 4], [2, 6], [4, 9], [6, 10], [9, 10]))     # configs/extrusion_demo.toml


@pytest.fixture(scope="module")
def sw(tmp_path_factory):
    """2 tau x 2 sigma, seeds = [0]: the sweep of the issue's report."""
    return synthetic_sweep(tmp_path_factory.mktemp("sw") / "sw")


def legend_texts(ax):
    return [t.get_text() for t in ax.get_legend().texts]


def one_line_exit_2(r, *needles):
    lines_ = r.stderr.strip().splitlines()
    assert r.exit_code == 2 and len(lines_) == 1, r.output
    assert "Traceback" not in r.output
    for n in needles:
        assert n in lines_[0], lines_[0]


# ---- sweep --kind msd ---------------------------------------------------------------------------
def test_msd_draws_one_line_per_free_value_with_true_seed_counts(sw):
    # before: every run at sigma = 1.5 (two taus) was averaged into one line labelled "(2 seeds)"
    texts = legend_texts(msd_curves(sw, {"adhesion.sigma": 1.5}).axes[0])
    assert len(texts) == 2
    assert [re.search(r"tau\$ = (\S+),", t).group(1) for t in texts] == ["10", "1000"]
    assert all(t.endswith("(1 seed)") for t in texts)
    texts = legend_texts(msd_curves(sw, {}).axes[0])           # nothing pinned: each (tau, sigma)
    assert len(texts) == 4 and all("(1 seed)" in t and "tau" in t and "sigma" in t for t in texts)


def test_msd_lines_differ_and_average_only_their_seeds(tmp_path):
    d = synthetic_sweep(tmp_path / "s", seeds=(0, 1), incomplete=("sigma1.5_tau10.0_s1",))
    ax = msd_curves(d, {"adhesion.tau": 10.0}).axes[0]
    texts = legend_texts(ax)
    assert texts[0].endswith("(2 seeds)") and texts[1].endswith("(1 seed of 2)")
    y = [ln.get_ydata() for ln in ax.get_lines()]
    assert not np.allclose(y[0], y[1])


def test_msd_refuses_too_many_lines_naming_the_keys(tmp_path):
    d = synthetic_sweep(tmp_path / "big", taus=(10.0, 100.0, 1000.0), sigmas=(0.1, 0.5, 0.9, 1.3), runs=False)
    assert 12 > MAX_LINES
    with pytest.raises(ConfigError, match="adhesion.tau, adhesion.sigma.*pin all but one"):
        msd_curves(d, {})
    r = invoke("plot", d, "--kind", "msd")
    one_line_exit_2(r, "--at KEY=VALUE", "adhesion.tau")


def test_sweep_figures_are_named_after_the_selection(sw):
    assert figure_name("msd", {"adhesion.tau": 1000.0}) == "msd_tau1000.png"
    assert figure_name("msd", {"adhesion.tau": 10.0, "adhesion.sigma": 1.5}) == "msd_sigma1.5_tau10.png"
    assert figure_name("msd", {}) == "msd.png"
    for at in ("adhesion.tau=10", "adhesion.tau=1e3"):
        assert invoke("plot", sw, "--kind", "msd", "--at", at).exit_code == 0
    assert (sw / "msd_tau10.png").exists() and (sw / "msd_tau1000.png").exists()


@pytest.mark.parametrize("args, needles", [
    (["--kind", "msd", "--at", "adhesion.tau=100"], ["not a value of the grid", "10, 1000"]),
    (["--kind", "msd", "--at", "foo.bar=1"], ["not a swept key", "adhesion.tau, adhesion.sigma"]),
    (["--kind", "msd", "--at", "adhesion.tau"], ["--at 'adhesion.tau'", "KEY=VALUE"]),
    (["--kind", "lines", "--at", "adhesion.sigma=0.7"], ["not a value of the grid", "0.5, 1.5"]),
    (["--kind", "heatmap", "--at", "adhesion.tau=10"], ["heatmap draws every value"]),
    (["--kind", "lines", "--at", "adhesion.tau=10"], ["lines draws every value"]),
    (["--kind", "msd", "--at", "adhesion.tau=10", "--at", "adhesion.tau=1e3"], ["given twice"]),
    (["--kind", "lines", "--frame", "2"], ["--frame applies to a trajectory"]),
])
def test_bad_selections_are_one_line_exit_2(sw, tmp_path, args, needles):
    r = invoke("plot", sw, *args, "-o", tmp_path / "x.png")
    one_line_exit_2(r, *needles)
    assert not (tmp_path / "x.png").exists()


def test_at_is_honoured_by_lines_and_refused_by_snapshots(sw, tmp_path):
    fig = lines(sw, {"adhesion.sigma": 1.5})
    for ax in fig.axes:
        assert [c.get_label() for c in ax.containers] == [r"$\sigma$ = 1.5"]
    assert len(lines(sw).axes[0].containers) == 2
    p = write_synthetic(tmp_path / "run.h5", n_frames=3)
    one_line_exit_2(invoke("plot", p, "--at", "adhesion.tau=10"), "--at selects a point of a sweep")


# ---- heat maps ------------------------------------------------------------------------------------
def test_heatmap_cells_are_centred_on_ticks_at_the_grid_values(sw):
    fig = heatmaps(sw)
    ax = fig.axes[0]
    assert list(ax.get_xticks()) == [0, 1] and [t.get_text() for t in ax.get_xticklabels()] == ["10", "1000"]
    assert list(ax.get_yticks()) == [0, 1] and [t.get_text() for t in ax.get_yticklabels()] == ["0.5", "1.5"]
    mesh = ax.collections[0]
    corners = mesh.get_coordinates()                          # (ny + 1, nx + 1, 2) cell corners
    centres = (corners[:-1, :-1] + corners[1:, 1:]) / 2
    assert np.allclose(centres[..., 0], [[0, 1], [0, 1]]) and np.allclose(centres[..., 1], [[0, 0], [1, 1]])
    assert ax.get_xlabel() == r"$\tau$ [time]" and ax.get_ylabel() == r"$\sigma$ [energy]"


def test_count_maps_have_a_sequential_colour_bar_from_0(sw, tmp_path):
    fig = heatmaps(sw)                                         # dN_final and n_extruded are 0 everywhere
    titles = [ax.get_title() for ax in fig.axes]
    for name in ("Delta N_i", "cells extruded"):
        ax = fig.axes[next(i for i, t in enumerate(titles) if name in t)]
        norm = ax.collections[0].norm
        assert (norm.vmin, norm.vmax) == (0.0, 1.0)         # before: -0.1 .. 0.1
    d = synthetic_sweep(tmp_path / "dn", dn=lambda tau, sigma: 2.0 + sigma, runs=False)
    fig = heatmaps(d)
    norm = next(ax for ax in fig.axes if "Delta N_i" in ax.get_title()).collections[0].norm
    assert norm.vmin == 0.0 and norm.vmax == pytest.approx(3.5)


# ---- legends, units, mathtext, labels -------------------------------------------------------------
def _dense_points(ax):
    """Display coordinates of every line's vertices and of 20 points on each segment (not the
    dotted line marking the frame's time: an annotation)."""
    out = []
    for ln in ax.get_lines():
        if ln.get_gid() == "time-marker":
            continue
        xy = ln.get_transform().transform(np.asarray(ln.get_xydata(), float))
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        for a, b in zip(xy[:-1], xy[1:]) if ln.get_linestyle() not in ("None", "none", "", " ") else ():
            out.append(a + np.linspace(0, 1, 21)[:, None] * (b - a))
        out.append(xy)
    return np.concatenate(out) if out else np.zeros((0, 2))


def assert_legends_cover_no_data(fig):
    FigureCanvasAgg(fig).draw()
    r = fig.canvas.get_renderer()
    n = 0
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None:
            continue
        n += 1
        bb = leg.get_window_extent(r)
        p = _dense_points(ax)
        inside = (p[:, 0] > bb.x0) & (p[:, 0] < bb.x1) & (p[:, 1] > bb.y0) & (p[:, 1] < bb.y1)
        assert not inside.any(), f"legend of {ax.get_title() or ax.get_ylabel()!r} covers {inside.sum()} points"
    assert n


def test_legends_cover_no_data(sw, tmp_path):
    p = write_synthetic(tmp_path / "r.h5", n_frames=6, removed={5: 3})
    for fig in (snapshot_of(p, frame=4, track=0), msd_curves(sw, {}), lines(sw), energy_of(p)):
        assert_legends_cover_no_data(fig)


def test_axes_have_units_and_mathtext(tmp_path):
    p = write_synthetic(tmp_path / "r.h5", n_frames=6)
    fig = snapshot_of(p, track=0)
    tissue, msd, dn = fig.axes
    assert (tissue.get_xlabel(), tissue.get_ylabel()) == ("x [sites]", "y [sites]")
    assert msd.get_xlabel() == dn.get_xlabel() == "t [time]"
    assert msd.get_ylabel() == r"MSD [sites$^2$]"
    assert dn.get_ylabel().startswith(r"$\langle \Delta N_i\rangle$")
    fit = msd.get_lines()[1].get_label()
    assert re.match(r"^\$[0-9.e+-]+\\,t\^\{[0-9.]+\}\$", fit), fit       # before: "0.047 t^0.751"
    for ax in fig.axes:
        for text in (ax.get_xlabel(), ax.get_ylabel()):
            assert "_" not in text.replace(r"\Delta N_i", "") and "^" not in text.replace("$^2$", "")


def test_cell_labels_are_readable_and_inside_the_axes():
    # one cell centred on the corner (0.5, 0.5): its label must not be cut by the axes' edge
    Lx, Ly = 60, 52
    x, y = np.arange(Lx)[:, None], np.arange(Ly)[None, :]
    dx, dy = (x - 0.5 + Lx / 2) % Lx - Lx / 2, (y - 0.5 + Ly / 2) % Ly - Ly / 2
    field = 0.5 * (1 - np.tanh((np.hypot(dx, dy) - 8) / 1.0))[None]
    fig = Figure(figsize=(4, 3.5), dpi=100)
    ax = fig.add_axes((0.1, 0.1, 0.8, 0.8))
    draw_tissue(ax, field, Lx, Ly, labels=True, com=[[0.5, 0.5]])
    FigureCanvasAgg(fig).draw()
    r = fig.canvas.get_renderer()
    box = ax.get_window_extent(r)
    (label,) = ax.texts
    assert label.get_fontsize() >= 8                          # before: 6 pt
    bb = label.get_window_extent(r)
    assert box.x0 <= bb.x0 and bb.x1 <= box.x1 and box.y0 <= bb.y0 and bb.y1 <= box.y1


# ---- highlights ------------------------------------------------------------------------------------
def test_extrusion_demo_pins_colour_each_cell_once_and_the_extruded_cell_is_named(tmp_path):
    p = write_synthetic(tmp_path / "demo.h5", synthetic_config(pins=RING), n_frames=6, removed={5: 3})
    with open_trajectory(p) as tr:
        colours, track, caption = highlights(tr)
    # before: "red: cells 1, 2; blue: cells 1, 4" (cell 1 in both) and nothing on cell 5
    assert "red" not in caption and "blue: cells" not in caption
    assert {c for c, col in colours.items() if col == PALETTE["pinned"]} == {1, 2, 4, 6, 9, 10}
    assert colours[5] == PALETTE["extruded"] and "cell 5 extruded at t = 30" in caption
    for c in range(16):                                       # every cell named at most once
        assert len(re.findall(rf"(?<![0-9]){c}(?![0-9.])", caption.split("t = ")[0])) <= 1
    after = snapshot_of(p, frame=4)
    assert "5 extruded" in [t.get_text() for t in after.axes[0].texts]
    assert "cell 5 extruded at t = 30" in after._suptitle.get_text()
    before = snapshot_of(p, frame=2)                           # cell 5 still there, in its own colour
    fills = [c for c in before.axes[0].collections if hasattr(c, "get_facecolor") and len(c.get_facecolor())]
    from matplotlib.colors import to_rgba
    assert any(np.allclose(c.get_facecolor()[0], to_rgba(PALETTE["extruded"])) for c in fills)


def test_t1_quartet_keeps_red_and_blue(tmp_path):
    p = write_synthetic(tmp_path / "t1.h5", synthetic_config(pins=T1_PINS), n_frames=3)
    with open_trajectory(p) as tr:
        colours, _, caption = highlights(tr)
    assert "red: cells 9, 10" in caption and "blue: cells 5, 13" in caption and "pinned" not in caption


# ---- the power-law fit ------------------------------------------------------------------------------
def _analysis(t, msd):
    t = np.asarray(t, float)
    fit = power_law_fit(t - t[0], msd)
    n = len(t)
    return Analysis(t=t, msd=np.asarray(msd, float), msd_window=np.full(n, np.nan), mean_dn=np.zeros(n),
                    psi6=np.zeros(n), fit=fit, D_diff=None, meta={"msd_origin": "first"})


def test_a_non_monotonic_msd_is_flagged_not_a_power_law(caplog):
    t = np.arange(0, 110, 10.0)
    bumpy = np.array([0, 1.0, 3.0, 6.0, 4.0, 2.0, 1.5, 2.5, 3.0, 2.0, 2.2])     # rises, falls by 75 %
    a = _analysis(t, bumpy)
    assert power_law_doubt(t, bumpy, a.fit) is not None
    ax = Figure().add_subplot()
    with caplog.at_level(logging.WARNING, logger="mpfield"):
        msd_panel(ax, a)
    fit_line = ax.get_lines()[1]
    assert "not a power law" in fit_line.get_label() and fit_line.get_linestyle() == "--"
    assert any("not a power law" in r.getMessage() for r in caplog.records)
    # drawn only over the fitted range
    assert fit_line.get_xdata().min() == pytest.approx(a.fit.t_min)
    assert fit_line.get_xdata().max() == pytest.approx(a.fit.t_max)
    caplog.clear()
    clean = 0.3 * (t + 1e-9) ** 0.8
    ax = Figure().add_subplot()
    with caplog.at_level(logging.WARNING, logger="mpfield"):
        msd_panel(ax, _analysis(t, clean))
    assert "not a power law" not in ax.get_lines()[1].get_label() and not caplog.records


# ---- files without fields, energy, movie -------------------------------------------------------------
def test_plot_without_fields_draws_the_panels(tmp_path):
    p = write_synthetic(tmp_path / "bare.h5", n_frames=6, with_fields=False)
    r = invoke("plot", p)
    assert r.exit_code == 0, r.output                            # before: refused ("stores no fields")
    fig = snapshot_of(p)
    assert [ax.get_ylabel() for ax in fig.axes][0] == r"MSD [sites$^2$]" and len(fig.axes) == 2
    one_line_exit_2(invoke("plot", p, "--frame", "2"), "stores no fields")


def test_energy_kind_draws_terms_areas_and_living_cells(tmp_path):
    p = write_synthetic(tmp_path / "r.h5", n_frames=6, removed={5: 3})
    r = invoke("plot", p, "--kind", "energy")
    assert r.exit_code == 0, r.output and (tmp_path / "r_energy.png").exists()
    fig = energy_of(p)
    e, a, n = fig.axes
    assert {ln.get_label() for ln in e.get_lines()} >= {r"$F$ (total)", r"$F_\mathrm{adh}$"}
    assert e.get_ylabel() == "free energy [energy]" and n.get_xlabel() == "t [time]"
    mean = a.get_lines()[0].get_ydata()
    assert np.allclose(mean, 150.0 / (np.pi * 8.0 ** 2))       # synthetic areas 150, R = 8
    alive = n.get_lines()[0].get_ydata()
    assert list(alive) == [16, 16, 16, 15, 15, 15]
    one_line_exit_2(invoke("plot", p, "--kind", "energy", "--frame", "2"), "--frame applies to --kind snapshot")


def test_movie_of_a_sweep_directory_is_one_line(sw):
    one_line_exit_2(invoke("movie", sw), "is a directory", "one trajectory")
    for command in ("info", "analyse"):            # before: HDF5's errno text about a directory
        r = invoke(command, sw)
        one_line_exit_2(r, "is a directory, not a trajectory file")
        assert "errno" not in r.stderr
