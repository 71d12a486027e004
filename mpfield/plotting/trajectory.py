"""Figures and movie frames of one trajectory file: what ``mpfield plot`` and ``mpfield movie`` draw.

Each function takes an open trajectory (or its path) and turns it into what the drawing functions of
:mod:`~mpfield.plotting.snapshot`, :mod:`~mpfield.plotting.series` and :mod:`~mpfield.plotting.movie`
take: which cells to colour and the caption saying so (:func:`highlights`), which frame to draw
(:func:`pick_frame`, :func:`require_fields`, :func:`every_nth`), the cell count of a title (:func:`cell_count`); and
the whole figures (:func:`snapshot_of`, :func:`energy_of`) and movie frames (:func:`movie_frames`).
A bad choice (a frame without fields, a cell that does not exist) is a ConfigError naming the
``mpfield plot`` option (``--frame``, ``--track``) and what is allowed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.cells import central_cell, first_neighbours, pinned_pairs, removed_cells
from ..errors import ConfigError
from ..io.schema import STATUS_COMPLETE
from .snapshot import snapshot_figure, tissue_colours


def require_fields(tr, path) -> np.ndarray:
    """The frame indices with stored fields; a ConfigError naming ``output.fields_every`` when there
    are none."""
    ff = tr.field_frames
    if len(ff) == 0:
        if tr.n_frames == 0:
            why = tr.status if tr.run_state == "failed" else tr.run_state      # "failed: step 2 ...": as it is
            raise ConfigError(f"{path} has no frame yet (run {why}): no tissue to draw")
        raise ConfigError(f"{path} stores no fields, no tissue to draw: rerun the simulation with fields stored, "
                          f"e.g. --set output.fields_every=1 (a frame with fields every N frames)")
    return ff


def pick_frame(tr, frame, field_frames) -> int:
    """Frame index to draw: ``frame`` (negative counts from the end) or the last with fields."""
    if frame is None:
        return int(field_frames[-1])
    n = tr.n_frames
    k = frame + n if frame < 0 else frame
    if not 0 <= k < n:
        raise ConfigError(f"--frame {frame}: the trajectory has frames 0 .. {n - 1}")
    if k not in set(field_frames.tolist()):
        near = field_frames[np.argsort(np.abs(field_frames - k))[:3]]
        raise ConfigError(f"frame {k} has no stored fields (output.fields_every); nearest frames with fields: "
                          f"{', '.join(map(str, sorted(near.tolist())))}")
    return k


def every_nth(field_frames, every: int) -> np.ndarray:
    """Every ``every``-th of the frames with fields, and the last one always (``mpfield movie --every``)."""
    ff = np.asarray(field_frames)
    return np.unique(np.append(ff[::every], ff[-1]))


def highlights(tr, track=None):
    """Which cells to colour: ``(colours, track, caption)``; each cell has at most one colour.

    T1 demo (the config pins one pair, or two pairs with no cell in common): the first pinned pair
    red and the second blue (Movie S1). Other pins (e.g. the ring of the extrusion demo, junctions
    sharing cells) colour every pinned cell alike. A cell is tracked only when ``track`` is given if
    the config has pins; otherwise the tracked cell is ``track`` or, by default, the cell nearest
    the domain centre at t = 0, and its t = 0 neighbours are coloured. Cells extruded during the
    run have their own colour (they win over the others) and are named with their removal time.
    """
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
        raise ConfigError(f"--track {track}: the tissue has cells 0 .. {n - 1}")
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


def cell_count(alive_k) -> str:
    """``16 cells`` or, with removals, ``15 of 16 cells (1 extruded)``."""
    n, live = len(alive_k), int(np.sum(alive_k))
    return f"{n} cells" if live == n else f"{live} of {n} cells ({n - live} extruded)"


def snapshot_of(path, frame=None, track=None, labels=False):
    """The Fig. 2-style figure of trajectory ``path`` at ``frame`` (see :func:`snapshot_figure`)."""
    from ..analysis.report import analyse
    from ..io.trajectory import open_trajectory
    with open_trajectory(path) as tr:
        state = "" if tr.run_state == STATUS_COMPLETE else f" [{tr.run_state}]"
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
    from .series import energy_figure
    with open_trajectory(path) as tr:
        if tr.n_frames == 0:
            raise ConfigError(f"{path} has no frames yet, nothing to draw")
        parts = [tr]
        eq = tr.equilibration
        if eq is not None and eq.n_frames:
            parts.insert(0, eq)
        t = np.concatenate([p.time for p in parts])
        energy = {k: np.concatenate([p.energy[k] for p in parts]) for k in parts[-1].energy}
        area = np.concatenate([p.area for p in parts])
        alive = np.concatenate([p.alive for p in parts])
        R = tr.config.cells.R
        state = "" if tr.run_state == STATUS_COMPLETE else f" [{tr.run_state}]"
        return energy_figure(t, energy, area, alive, target_area=math.pi * R ** 2,
                             title=f"{Path(path).name}{state}: {tr.n_cells} cells")


def movie_frames(tr, frames, colours, track, caption, width=640):
    """Generator of RGB frames, one per index in ``frames`` (see :func:`tissue_frame`)."""
    from .movie import tissue_frame
    t, com, alive = tr.time, tr.com, tr.alive
    removals = not np.all(alive)
    for k in frames:
        k = int(k)
        gone, gone_at = removed_cells(com, alive, k)
        title = "; ".join(x for x in (cell_count(alive[k]) if removals else "", caption) if x)
        yield tissue_frame(tr.fields(k), tr.Lx, tr.Ly, time=float(t[k]), colours=colours,
                           path=com[:k + 1, track] if track is not None else None, title=title or None,
                           width=width, removed=gone_at, removed_cells=gone)


__all__ = ["highlights", "pick_frame", "require_fields", "every_nth", "cell_count", "snapshot_of", "energy_of",
           "movie_frames"]
