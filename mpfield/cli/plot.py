"""``mpfield plot`` and ``mpfield movie``: click commands over :mod:`mpfield.plotting` (STYLE H10).

Registered on the ``mpfield`` group in :mod:`mpfield.cli`; wrapped with
``cli_errors``. Importing this module does not import matplotlib; the commands do, when they run.
The helpers here turn a trajectory into the arrays the plotting functions take (which cells to
colour, which frame to draw); the drawing itself is in :mod:`~mpfield.plotting.snapshot` and
:mod:`~mpfield.plotting.movie`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click
import numpy as np

from ..config import parse_override
from ._common import check_writable, cli_errors, fail

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")
SWEEP_KINDS = ("heatmap", "lines", "msd")
FILE_KINDS = ("snapshot", "energy")




def _need_matplotlib(what: str):
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        fail(f"mpfield {what} needs matplotlib: pip install 'mpfield[plot]'", 2)


# ---- trajectory -> arrays ---------------------------------------------------------------------
def require_fields(tr, path) -> np.ndarray:
    """The frame indices with stored fields; exit 2 with one line when there are none."""
    ff = tr.field_frames
    if len(ff) == 0:
        fail(f"{path} stores no fields, no tissue to draw: rerun the simulation with fields stored, "
              f"e.g. --set output.fields_every=1 (a frame with fields every N frames)", 2)
    return ff


def pinned_pairs(cfg) -> list[tuple[int, int]]:
    """Distinct pairs of the config's ``[[adhesion.pins]]``, in order of first appearance."""
    out = []
    for p in cfg.adhesion.pins:
        if p.pair not in out:
            out.append(p.pair)
    return out


def central_cell(com0, Lx, Ly) -> int:
    """Index of the cell whose centre (com0: (n_cells, 2)) is nearest the domain centre (a removed
    cell, NaN centre, is never chosen)."""
    L = np.array([Lx, Ly], dtype=float)
    d = np.mod(np.asarray(com0, dtype=float), L) - L / 2
    r2 = (d ** 2).sum(axis=1)
    return int(np.argmin(np.where(np.isfinite(r2), r2, np.inf)))


def highlights(tr, track=None):
    """Which cells to colour: ``(colours, track, caption)``; each cell has at most one colour.

    T1 demo (the config pins one pair, or two pairs with no cell in common): the first pinned pair
    red and the second blue (Movie S1). Other pins (e.g. the ring of the extrusion demo, junctions
    sharing cells) colour every pinned cell alike. A cell is tracked only when ``track`` is given if
    the config has pins; otherwise the tracked cell is ``track`` or, by default, the cell nearest
    the domain centre at t = 0, and its t = 0 neighbours are coloured. Cells extruded during the
    run have their own colour (they win over the others) and are named with their removal time.
    """
    from ..plotting.snapshot import tissue_colours
    n = tr.n_cells
    pins = pinned_pairs(tr.config)
    ex = tr.extrusions
    extruded = [int(c) for c in ex.cell]
    quartet = len(pins) <= 2 and not (len(pins) == 2 and set(pins[0]) & set(pins[1]))
    red = [c for c in pins[0] if c not in extruded] if pins and quartet else []
    blue = [c for c in pins[1] if c not in extruded] if len(pins) > 1 and quartet else []
    ring = [] if quartet else sorted({c for p in pins for c in p} - set(extruded))
    if track is None and not pins:
        track = central_cell(tr.com[0] if tr.n_frames else np.zeros((n, 2)), tr.Lx, tr.Ly)
    if track is not None and not 0 <= track < n:
        fail(f"--track {track}: the tissue has cells 0 .. {n - 1}", 2)
    neighbours, at = [], 0
    if track is not None:
        neighbours, at = first_neighbours(tr, track)
    taken = set(red) | set(blue) | set(ring) | set(extruded)
    neighbours = [c for c in neighbours if c not in taken and c != track]
    colours = tissue_colours(n, track=track, neighbours=neighbours, red=red, blue=blue, pinned=ring,
                             extruded=extruded)
    bits = []
    if red:
        bits.append(f"red: {_cells(red)}")
    if blue:
        bits.append(f"blue: {_cells(blue)}")
    if ring:
        bits.append(f"light blue: pinned {_cells(ring)}")
    if track is not None and track not in extruded:
        when = "t = 0" if at == 0 else f"frame {at}, the first in which it has any"
        bits.append(f"tracked: cell {track} (+ {len(neighbours)} neighbours at {when})")
    if extruded:
        bits.append("purple / ×: " + ", ".join(f"cell {c} extruded at t = {t:.6g}"
                                              for c, t in zip(extruded, ex.time)))
    return colours, track, "; ".join(bits)


def _cells(cells) -> str:
    return ("cell " if len(cells) == 1 else "cells ") + ", ".join(map(str, cells))


def first_neighbours(tr, cell):
    """Neighbours of ``cell`` at t = 0, or (when it has none yet, e.g. a tissue not yet confluent)
    in the first frame where it has some: ``(sorted list, frame)``."""
    g = tr.neighbour_graph
    for k in range(len(g.offsets) - 1):
        pairs, _ = g[k]
        pairs = np.asarray(pairs).reshape(-1, 2)
        nb = set(pairs[pairs[:, 0] == cell, 1].tolist()) | set(pairs[pairs[:, 1] == cell, 0].tolist())
        if nb:
            return sorted(nb), k
    return [], 0


def removed_cells(com, alive, k):
    """Cells removed by frame ``k`` and where each was last (its last finite centre): ``(cells, (m, 2))``."""
    alive = np.asarray(alive, bool)
    gone = np.flatnonzero(~alive[k])
    last = np.empty((len(gone), 2))
    for n, i in enumerate(gone):
        seen = np.flatnonzero(alive[:k + 1, i])
        last[n] = com[seen[-1], i] if len(seen) else np.nan
    return gone, last


def cell_count(alive_k) -> str:
    """``16 cells`` or, with removals, ``15 of 16 cells (1 extruded)``."""
    n, live = len(alive_k), int(np.sum(alive_k))
    return f"{n} cells" if live == n else f"{live} of {n} cells ({n - live} extruded)"


def pick_frame(tr, frame, field_frames) -> int:
    """Frame index to draw: ``frame`` (negative counts from the end) or the last with fields."""
    if frame is None:
        return int(field_frames[-1])
    n = tr.n_frames
    k = frame + n if frame < 0 else frame
    if not 0 <= k < n:
        fail(f"--frame {frame}: the trajectory has frames 0 .. {n - 1}", 2)
    if k not in set(field_frames.tolist()):
        near = field_frames[np.argsort(np.abs(field_frames - k))[:3]]
        fail(f"frame {k} has no stored fields (output.fields_every); nearest frames with fields: "
              f"{', '.join(map(str, sorted(near.tolist())))}", 2)
    return k


# ---- plot ---------------------------------------------------------------------------------------
def _sweep_figure(kind, sweep_dir, at):
    """The sweep figure ``kind`` of ``sweep_dir`` at the selection ``at``; a bad selection or a sweep
    with nothing to draw is one line and exit 2."""
    try:
        from ..plotting import sweep
    except ImportError as e:
        fail(f"--kind {kind} needs mpfield.plotting.sweep, which is not available ({e})", 2)
    fn = {"heatmap": sweep.heatmaps, "lines": sweep.lines, "msd": sweep.msd_curves}[kind]
    try:
        return fn(sweep_dir, at)
    except ValueError as e:          # ConfigError (a bad --at) and "nothing to plot"
        fail(e, 2)


def sweep_figure_name(kind, at) -> str:
    """Default file name of a sweep figure (``msd_tau1000.png``: see plotting.sweep.figure_name)."""
    from ..plotting.sweep import figure_name
    return figure_name(kind, at)


def parse_at(items) -> dict:
    """``--at KEY=VALUE`` items as a dict; a key given twice is refused."""
    out = {}
    for item in items:
        k, v = parse_override(item, "--at")
        if k in out:
            fail(f"--at {k} is given twice ({out[k]!r} and {v!r}): each key selects one value", 2)
        out[k] = v
    return out


def snapshot_of(path, frame=None, track=None, labels=False):
    """The Fig. 2-style figure of trajectory ``path`` at ``frame`` (see :func:`snapshot_figure`)."""
    from ..analysis.report import analyse
    from ..io.trajectory import open_trajectory
    from ..plotting.snapshot import snapshot_figure
    with open_trajectory(path) as tr:
        state = "" if tr.run_state == "complete" else f" [{tr.run_state}]"
        try:
            a = analyse(tr, n_boot=0, shape=False)      # the figure draws MSD and dN only
        except ValueError:
            a = None
        if len(tr.field_frames) == 0 and frame is None and a is not None:
            # no fields (sweep configs: fields_every = 0): the MSD and neighbour-change panels need none
            return snapshot_figure(None, tr.Lx, tr.Ly, a,
                                   title=f"{Path(path).name}{state}: {tr.n_frames} frames, no stored fields")
        ff = require_fields(tr, path)
        k = pick_frame(tr, frame, ff)
        colours, track, caption = highlights(tr, track)
        t = tr.time
        com = tr.com
        alive = tr.alive
        gone, gone_at = removed_cells(com, alive, k)
        head = f"{Path(path).name}{state}: frame {k}, {cell_count(alive[k])}"
        return snapshot_figure(tr.fields(k), tr.Lx, tr.Ly, a, time=float(t[k]), colours=colours,
                               path=com[:k + 1, track] if track is not None else None, labels=labels,
                               com=com[k], removed=gone_at, removed_cells=gone,
                               title=head + (f"\n{caption}" if caption else ""))


def energy_of(path):
    """The energy figure of trajectory ``path`` (see :func:`mpfield.plotting.series.energy_figure`),
    with the equilibration frames when the file stores them."""
    import math
    from ..io.trajectory import open_trajectory
    from ..plotting.series import energy_figure
    with open_trajectory(path) as tr:
        if tr.n_frames == 0:
            fail(f"{path} has no frames yet, nothing to draw", 2)
        parts = [tr]
        eq = tr.equilibration
        if eq is not None and eq.n_frames:
            parts.insert(0, eq)
        t = np.concatenate([p.time for p in parts])
        energy = {k: np.concatenate([p.energy[k] for p in parts]) for k in parts[-1].energy}
        area = np.concatenate([p.area for p in parts])
        alive = np.concatenate([p.alive for p in parts])
        R = tr.config.cells.R
        state = "" if tr.run_state == "complete" else f" [{tr.run_state}]"
        return energy_figure(t, energy, area, alive, target_area=math.pi * R ** 2,
                             title=f"{Path(path).name}{state}: {tr.n_cells} cells")


@click.command()
@click.argument("path", metavar="OUT.h5|SWEEP_DIR", type=click.Path(path_type=Path))
@click.option("--kind", type=click.Choice(FILE_KINDS + SWEEP_KINDS), default="snapshot", show_default=True,
              help="snapshot: a trajectory (Fig. 2 style); energy: a trajectory's free-energy terms, areas "
                   "and living cells against t; heatmap / lines / msd: a sweep directory")
@click.option("--frame", type=int, help="frame to draw (default: the last with fields; negative counts from the end)")
@click.option("--track", type=int, metavar="CELL",
              help="cell to colour with its t = 0 neighbours (default: the most central; none for a T1 demo)")
@click.option("--at", "at", multiple=True, metavar="KEY=VALUE",
              help="sweep kinds: pin a swept key to one of its grid values (repeatable); msd draws one line "
                   "per value of the keys left free")
@click.option("--labels", is_flag=True, help="write each cell's index at its centre")
@click.option("-o", "--out", type=click.Path(path_type=Path),
              help="figure file, .png / .pdf / .svg (default: <OUT>.png, <OUT>_energy.png, or "
                   "<SWEEP_DIR>/<kind>[_<key><value>...].png named after --at)")
@cli_errors
def plot(path, kind, frame, track, at, labels, out):
    """Figure of a trajectory (snapshot + MSD + neighbour changes) or of a sweep directory."""
    _need_matplotlib("plot")
    if not path.exists():
        raise FileNotFoundError(f"no such file or directory: {path}")
    if out is not None and out.suffix.lower() not in FIGURE_SUFFIXES:
        fail(f"-o {out}: the figure format must be one of {', '.join(FIGURE_SUFFIXES)}", 2)
    if out is not None:
        check_writable(out, "-o")
    sel = parse_at(at)
    if kind in FILE_KINDS:
        if path.is_dir():
            fail(f"{path} is a directory: --kind heatmap, lines or msd take a sweep directory", 2)
        if sel:
            fail(f"--at selects a point of a sweep: it applies to --kind heatmap, lines and msd on a sweep "
                 f"directory, not to the trajectory {path}", 2)
        if kind == "energy":
            for name, value in (("--frame", frame), ("--track", track), ("--labels", labels or None)):
                if value is not None:
                    fail(f"{name} applies to --kind snapshot, not to --kind energy (every frame is drawn)", 2)
            fig, out = energy_of(path), out or path.with_name(path.stem + "_energy.png")
        else:
            fig, out = snapshot_of(path, frame, track, labels), out or path.with_suffix(".png")
    else:
        if not path.is_dir():
            fail(f"--kind {kind} takes a sweep directory, {path} is a file", 2)
        for name, value in (("--frame", frame), ("--track", track), ("--labels", labels or None)):
            if value is not None:
                fail(f"{name} applies to a trajectory (--kind snapshot), not to --kind {kind}", 2)
        fig = _sweep_figure(kind, path, sel)
        out = out or path / sweep_figure_name(kind, sel)
    fig.savefig(out, dpi=150)
    click.echo(f"wrote {out}", err=True)


# ---- movie --------------------------------------------------------------------------------------
def movie_frames(tr, frames, colours, track, caption, width=640):
    """Generator of RGB frames, one per index in ``frames`` (see :func:`tissue_frame`)."""
    from ..plotting.movie import tissue_frame
    t, com, alive = tr.time, tr.com, tr.alive
    removals = not np.all(alive)
    for k in frames:
        k = int(k)
        gone, gone_at = removed_cells(com, alive, k)
        title = "; ".join(x for x in (cell_count(alive[k]) if removals else "", caption) if x)
        yield tissue_frame(tr.fields(k), tr.Lx, tr.Ly, time=float(t[k]), colours=colours,
                           path=com[:k + 1, track] if track is not None else None, title=title or None,
                           width=width, removed=gone_at, removed_cells=gone)


@click.command()
@click.argument("path", metavar="OUT.h5", type=click.Path(path_type=Path))
@click.option("-o", "--out", type=click.Path(path_type=Path), help="movie file, .mp4 or .gif (default: <OUT>.mp4)")
@click.option("--fps", type=float, default=10.0, show_default=True, help="frames per second")
@click.option("--track", type=int, metavar="CELL",
              help="cell to colour with its t = 0 neighbours (default: the most central; none for a T1 demo)")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              help="use every N-th stored field frame (the last one always): shorter, smaller movies")
@click.option("--width", type=click.IntRange(min=16), default=640, show_default=True,
              help="frame width in pixels (rounded to a multiple of 16)")
@cli_errors
def movie(path, out, fps, track, every, width):
    """Movie of a trajectory: one frame per stored field frame (or every N-th: --every), with the time stamp."""
    _need_matplotlib("movie")
    from tqdm import tqdm
    from ..io.trajectory import open_trajectory
    from ..plotting.movie import MOVIE_SUFFIXES, write_movie
    if path.is_dir():
        fail(f"{path} is a directory: mpfield movie takes one trajectory, e.g. {path / 'runs' / '<id>' / 'out.h5'}", 2)
    out = out or path.with_suffix(".mp4")
    if out.suffix.lower() not in MOVIE_SUFFIXES:
        fail(f"-o {out}: the movie format must be one of {', '.join(MOVIE_SUFFIXES)}", 2)
    with open_trajectory(path) as tr:
        ff = require_fields(tr, path)
        ff = np.unique(np.append(ff[::every], ff[-1]))
        colours, track, caption = highlights(tr, track)
        with tqdm(total=len(ff), unit="frame", file=sys.stderr, disable=None) as bar:
            n = write_movie(out, movie_frames(tr, ff, colours, track, caption, width), fps,
                            on_frame=bar.update)
    click.echo(f"wrote {out} ({n} frames)", err=True)
