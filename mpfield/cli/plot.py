"""``mpfield plot`` and ``mpfield movie``: click commands over :mod:`mpfield.plotting` (STYLE H10).

Registered on the ``mpfield`` group in :mod:`mpfield.cli`; wrapped with
``cli_errors``. Importing this module does not import matplotlib; the commands do, when they run.
The commands parse and check their options and call :mod:`mpfield.plotting.trajectory` (a
trajectory's figures and movie frames: which cells to colour, which frame to draw) and
:mod:`mpfield.plotting.sweep` (a sweep directory's figures).
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..config import parse_override
from ..io.sweep_layout import run_output
from ._common import check_writable, cli_errors, fail

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")
SWEEP_KINDS = ("heatmap", "lines", "msd")
FILE_KINDS = ("snapshot", "energy")


def _need_matplotlib(what: str):
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        fail(f"mpfield {what} needs matplotlib: pip install 'mpfield[plot]'", 2)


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
            from ..plotting.trajectory import energy_of
            fig, out = energy_of(path), out or path.with_name(path.stem + "_energy.png")
        else:
            from ..plotting.trajectory import snapshot_of
            fig, out = snapshot_of(path, frame, track, labels), out or path.with_suffix(".png")
    else:
        if not path.is_dir():
            fail(f"--kind {kind} takes a sweep directory, {path} is a file", 2)
        for name, value in (("--frame", frame), ("--track", track), ("--labels", labels or None)):
            if value is not None:
                fail(f"{name} applies to a trajectory (--kind snapshot), not to --kind {kind}", 2)
        fig = _sweep_figure(kind, path, sel)
        out = out or path / sweep_figure_name(kind, sel)
    from ..plotting._files import replaced_when_done
    with replaced_when_done(out) as tmp:                # a crash or Ctrl-C leaves no half-written PNG
        fig.savefig(tmp, dpi=150)
    click.echo(f"wrote {out}", err=True)


# ---- movie --------------------------------------------------------------------------------------
def _finite(param, value):
    import math
    if value is not None and not math.isfinite(value):
        raise click.BadParameter(f"{value} is not a finite number", param=param)
    return value


@click.command()
@click.argument("path", metavar="OUT.h5", type=click.Path(path_type=Path))
@click.option("-o", "--out", type=click.Path(path_type=Path), help="movie file, .mp4 or .gif (default: <OUT>.mp4)")
@click.option("--fps", type=click.FloatRange(min=0.0, min_open=True, max=1000.0), default=10.0, show_default=True,
              callback=lambda ctx, param, v: _finite(param, v), help="frames per second (0 < FPS <= 1000)")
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
    from ..plotting.trajectory import every_nth, highlights, movie_frames, require_fields
    if path.is_dir():
        fail(f"{path} is a directory: mpfield movie takes one trajectory, e.g. {run_output(path, '<id>')}", 2)
    out = out or path.with_suffix(".mp4")
    if out.suffix.lower() not in MOVIE_SUFFIXES:
        fail(f"-o {out}: the movie format must be one of {', '.join(MOVIE_SUFFIXES)}", 2)
    check_writable(out, "-o")
    with open_trajectory(path) as tr:
        ff = every_nth(require_fields(tr, path), every)
        colours, track, caption = highlights(tr, track)
        with tqdm(total=len(ff), unit="frame", file=sys.stderr, disable=None) as bar:
            n = write_movie(out, movie_frames(tr, ff, colours, track, caption, width), fps,
                            on_frame=bar.update)
    click.echo(f"wrote {out} ({n} frames)", err=True)
