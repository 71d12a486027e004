"""Full-lattice fields and per-cell rows composed from a trajectory's stored arrays (plain NumPy).

What ``mpfield export`` writes, as pure functions of arrays (no file access, nothing from mpfield):

- :func:`compose_fields`: from one frame's per-cell boxes (``fields/phi``, ``fields/origin``,
  ``fields/shape``) the fields on the whole periodic lattice that a generic viewer can show:
  ``sum_phi`` = Σ_i φ_i, ``sum_phi2`` = Σ_i φ_i² and the cell-id map (the index of the cell with the
  largest φ where that φ exceeds ½, else −1).
- :func:`neighbour_counts`: per frame and cell, the number of geometric neighbours and ω summed
  over them, from the CSR neighbour graph.
- :func:`cell_rows`: the long table of one row per cell per frame (``CELL_COLUMNS``).

Lattice site ``(a, b)`` is the point ``(x, y) = (a, b)`` [sites]; arrays are x-major ``(Lx, Ly)``.
"""

from __future__ import annotations

import numpy as np

CELL_LEVEL = 0.5          # the cell-id map names a cell only where its phi exceeds this
NO_CELL = -1              # the cell-id map's value where no cell's phi exceeds CELL_LEVEL
CELL_COLUMNS = ("t", "step", "cell", "x", "y", "area", "alive", "n_neighbours", "shape_index")


def compose_fields(phi, origin, shape, Lx: int, Ly: int, alive=None):
    """One frame's box fields composed on the periodic lattice.

    Parameters
    ----------
    phi : (n_cells, Mx, My) array_like of float
        Box fields, x-major, zero-padded; cell i's box is ``phi[i, :sx, :sy]`` (as
        ``Trajectory.box_fields``); computed in float64.
    origin : (n_cells, 2) array_like of int
        Unwrapped box origins [sites]: box site ``(a, b)`` is lattice site
        ``((ox + a) mod Lx, (oy + b) mod Ly)``, so a box may wrap the periodic boundary.
    shape : (n_cells, 2) array_like of int
        Box sides ``(sx, sy)``, each at most the lattice side; a removed cell has a 0 x 0 box.
    Lx, Ly : int
        Lattice sides [sites].
    alive : (n_cells,) array_like of bool, optional
        Cells to leave out where False (a removed cell); default every cell with a box.

    Returns
    -------
    sum_phi, sum_phi2 : (Lx, Ly) float64
        Σ_i φ_i and Σ_i φ_i², cells added in index order [1].
    cell_id : (Lx, Ly) int32
        The index of the cell whose φ is largest where it exceeds ``CELL_LEVEL`` (the lowest index
        of equal values), else ``NO_CELL``.
    """
    phi = np.asarray(phi)
    origin = np.asarray(origin, dtype=np.int64)
    shape = np.asarray(shape, dtype=np.int64)
    n = phi.shape[0]
    if phi.ndim != 3 or origin.shape != (n, 2) or shape.shape != (n, 2):
        raise ValueError(f"phi (n_cells, Mx, My), origin and shape (n_cells, 2) expected, got {phi.shape}, "
                         f"{origin.shape}, {shape.shape}")
    if np.any(shape[:, 0] > min(Lx, phi.shape[1])) or np.any(shape[:, 1] > min(Ly, phi.shape[2])):
        raise ValueError(f"box sides must fit the buffer {phi.shape[1:]} and the lattice ({Lx}, {Ly})")
    keep = np.ones(n, bool) if alive is None else np.asarray(alive, bool)
    total = np.zeros((Lx, Ly))
    total2 = np.zeros((Lx, Ly))
    best = np.full((Lx, Ly), CELL_LEVEL)          # a cell wins a site only above the level ...
    cell_id = np.full((Lx, Ly), NO_CELL, np.int32)
    for i in range(n):
        sx, sy = int(shape[i, 0]), int(shape[i, 1])
        if not keep[i] or sx == 0 or sy == 0:
            continue
        box = np.asarray(phi[i, :sx, :sy], dtype=np.float64)
        at = np.ix_((origin[i, 0] + np.arange(sx)) % Lx, (origin[i, 1] + np.arange(sy)) % Ly)
        total[at] += box
        total2[at] += box * box
        win = box > best[at]                      # ... and above every earlier cell's phi there
        best[at] = np.where(win, box, best[at])
        cell_id[at] = np.where(win, np.int32(i), cell_id[at])
    return total, total2, cell_id


def neighbour_counts(offsets, pairs, omega, n_cells: int, frames=None):
    """Neighbour count and ω summed over the neighbours of every cell, per frame.

    offsets (n_frames + 1,) int, pairs (n_rows, 2) int, omega (n_rows,) float64 [energy]: the CSR
    neighbour graph (frame f's pairs are rows ``offsets[f]:offsets[f+1]``); frames: the frame
    indices wanted (default all). Returns n_neighbours (n, n_cells) int64 and omega_sum (n, n_cells)
    float64 [energy] (pairs added in row order), n = len(frames).
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    omega = np.asarray(omega, dtype=np.float64)
    frames = np.arange(len(offsets) - 1) if frames is None else np.asarray(frames, dtype=np.int64)
    count = np.zeros((len(frames), n_cells), np.int64)
    total = np.zeros((len(frames), n_cells))
    for r, f in enumerate(frames):
        p, w = pairs[offsets[f]:offsets[f + 1]], omega[offsets[f]:offsets[f + 1]]
        np.add.at(count[r], p.reshape(-1), 1)            # (i, j) of each row in turn: row order
        np.add.at(total[r], p.reshape(-1), np.repeat(w, 2))
    return count, total


class CellTable(dict):
    """The cell table: a dict of the :data:`CELL_COLUMNS`, each an (n_rows,) ndarray, in that order."""

    def to_pandas(self):
        """The same as a ``pandas.DataFrame`` (needs pandas, which mpfield does not require)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("CellTable.to_pandas needs pandas (pip install pandas); the table itself is "
                              "a dict of NumPy arrays") from None
        return pd.DataFrame(dict(self))

    def __repr__(self):
        n = len(next(iter(self.values()))) if self else 0
        return f"<CellTable: {n} rows x {len(self)} columns ({', '.join(self)})>"


def cell_rows(frames, time, step, com, area, alive, n_neighbours, shape_index=None) -> CellTable:
    """The long cell table: one row per cell per frame, frames in the order given, cells 0 .. N-1.

    frames (n,) int: the frame indices; time (F,) float64, step (F,) int, com (F, N, 2) float64
    (unwrapped), area (F, N) float64, alive (F, N) bool: the trajectory's datasets (indexed by
    ``frames``); n_neighbours (n, N) int: per selected frame; shape_index (n, N) float64 or None
    (NaN). Returns a :class:`CellTable` of the :data:`CELL_COLUMNS`, each an (n * N,) array: t float64, step
    int64, cell int64, x, y float64 (NaN for a removed cell), area float64, alive int8 (1 / 0),
    n_neighbours int64, shape_index float64 (NaN where the frame has no fields or the cell no
    contour).
    """
    frames = np.asarray(frames, dtype=np.int64)
    com = np.asarray(com)[frames]
    n, N = com.shape[:2]
    live = np.asarray(alive, bool)[frames]
    q = np.full((n, N), np.nan) if shape_index is None else np.asarray(shape_index, dtype=np.float64)
    x = np.where(live, com[..., 0], np.nan)
    y = np.where(live, com[..., 1], np.nan)
    return CellTable({"t": np.repeat(np.asarray(time, dtype=np.float64)[frames], N),
            "step": np.repeat(np.asarray(step, dtype=np.int64)[frames], N),
            "cell": np.tile(np.arange(N, dtype=np.int64), n),
            "x": x.reshape(-1), "y": y.reshape(-1),
            "area": np.asarray(area, dtype=np.float64)[frames].reshape(-1),
            "alive": live.astype(np.int8).reshape(-1),
            "n_neighbours": np.asarray(n_neighbours, dtype=np.int64).reshape(-1),
            "shape_index": q.reshape(n * N)})
