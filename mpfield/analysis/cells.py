"""Which cells of a tissue: the one nearest the domain centre, a cell's first neighbours, the cells
removed by a frame, the pinned pairs of a config. What a figure of a trajectory colours and marks
(:mod:`mpfield.plotting.trajectory`); plain NumPy on a trajectory's arrays."""

from __future__ import annotations

import numpy as np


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


def first_neighbours(tr, cell):
    """Neighbours of ``cell`` at t = 0, or (when it has none yet, e.g. a tissue not yet confluent)
    in the first frame where it has some: ``(sorted list, frame)``. ``tr``: an open trajectory (its
    ``neighbour_graph``)."""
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


__all__ = ["pinned_pairs", "central_cell", "first_neighbours", "removed_cells"]
