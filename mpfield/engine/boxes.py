"""Cell boxes on the periodic lattice (MODEL §1): origins, sizes, centres, full-lattice <-> box maps.

Cell i's field lives on a box of ``shape[i] = (sx, sy)`` sites at the unwrapped integer origin
``o_i``; box site ``(a, b)`` is global site ``((o_x + a) mod Lx, (o_y + b) mod Ly)``. The boxes of
all cells are stacked in a zero-padded buffer ``phi`` of shape ``(n_cells, Mx, My)`` (Mx, My at
least the largest sides), cell i owning the window ``phi[i, :sx, :sy]`` and 0 elsewhere. Arrays
are x-major.
"""

from __future__ import annotations

import numpy as np

from .kernels import fields


def origin_for_centre(centre, size) -> np.ndarray:
    """Box origin that centres a box of ``size`` (scalar or (..., 2)) on ``centre``: the
    re-centring rule with shift 0. centre : (..., 2) float [sites] -> (..., 2) int64,
    ``floor(c - size/2 + 1/2)``."""
    return np.floor(np.asarray(centre, dtype=float) - np.asarray(size) / 2 + 0.5).astype(np.int64)


def uniform_shape(n_cells: int, side: int) -> np.ndarray:
    """(n_cells, 2) int64 with every box ``side x side``."""
    return np.full((n_cells, 2), int(side), np.int64)


def moments(phi: np.ndarray, shape: np.ndarray) -> np.ndarray:
    """(n_cells, 4): sum phi, sum a phi, sum b phi, sum phi^2 over each window (fixed order)."""
    out = np.empty((phi.shape[0], 4))
    fields.box_moments(phi, np.ascontiguousarray(shape, dtype=np.int64), out)
    return out


def box_centres(phi: np.ndarray, origin: np.ndarray, shape: np.ndarray) -> np.ndarray:
    """Unwrapped centres of mass r_i = origin + sum_box x phi / sum_box phi (MODEL §7): (n_cells, 2);
    NaN for a cell with no mass (a removed cell's 0 x 0 box)."""
    m = moments(phi, shape)
    c = np.full((len(m), 2), np.nan)
    has = m[:, 0] != 0
    c[has] = m[has, 1:3] / m[has, :1]
    return origin + c


def box_areas(phi: np.ndarray, shape: np.ndarray) -> np.ndarray:
    """A_i = sum over the window of phi_i^2: (n_cells,) float64."""
    return moments(phi, shape)[:, 3]


def to_lattice(phi: np.ndarray, origin: np.ndarray, Lx: int, Ly: int, shape=None) -> np.ndarray:
    """Every cell's box scattered onto the full lattice: (n_cells, Lx, Ly) float64, zero off-box.

    ``shape`` (n_cells, 2) gives each window; None: the whole of each slice (fixed boxes, or a
    zero-padded buffer whose slices are no larger than the lattice).
    """
    n, Mx, My = phi.shape
    if shape is None:
        shape = np.tile(np.array([Mx, My], np.int64), (n, 1))
    out = np.zeros((n, Lx, Ly))
    for i in range(n):
        sx, sy = int(shape[i, 0]), int(shape[i, 1])
        gx = (origin[i, 0] + np.arange(sx)) % Lx
        gy = (origin[i, 1] + np.arange(sy)) % Ly
        out[i][np.ix_(gx, gy)] += phi[i, :sx, :sy]
    return out


def from_lattice(field: np.ndarray, origin: np.ndarray, shape, dims=None) -> np.ndarray:
    """Each cell's box cut out of its full-lattice field into a zero-padded buffer.

    field : (n_cells, Lx, Ly); shape : (n_cells, 2) or an int (square boxes); dims : (Mx, My) of
    the buffer (default: the largest sides) -> (n_cells, Mx, My) float64.
    """
    n, Lx, Ly = field.shape
    shape = uniform_shape(n, shape) if np.isscalar(shape) else np.asarray(shape, dtype=np.int64)
    Mx, My = dims if dims is not None else (int(shape[:, 0].max()), int(shape[:, 1].max()))
    out = np.zeros((n, Mx, My))
    for i in range(n):
        sx, sy = int(shape[i, 0]), int(shape[i, 1])
        gx = (origin[i, 0] + np.arange(sx)) % Lx
        gy = (origin[i, 1] + np.arange(sy)) % Ly
        out[i, :sx, :sy] = field[i][np.ix_(gx, gy)]
    return out


def circular_centres(field: np.ndarray) -> np.ndarray:
    """phi-weighted circular-mean centre of each cell on the periodic lattice.

    field : (n_cells, Lx, Ly) float64 -> (n_cells, 2) float64 in [0, L) per axis.
    """
    n, Lx, Ly = field.shape
    out = np.empty((n, 2))
    for axis, L in ((0, Lx), (1, Ly)):
        theta = 2 * np.pi * np.arange(L) / L
        w = field.sum(axis=2 - axis)  # (n, L): marginal along this axis
        c = np.arctan2(w @ np.sin(theta), w @ np.cos(theta))
        out[:, axis] = (c * L / (2 * np.pi)) % L
    return out


def border_mass_outside(field: np.ndarray, origin: np.ndarray, shape) -> np.ndarray:
    """Largest |phi| of each cell outside its box (what cutting to the box would drop): (n_cells,)."""
    n, Lx, Ly = field.shape
    shape = uniform_shape(n, shape) if np.isscalar(shape) else np.asarray(shape, dtype=np.int64)
    out = np.empty(n)
    for i in range(n):
        mask = np.ones((Lx, Ly), bool)
        gx = (origin[i, 0] + np.arange(shape[i, 0])) % Lx
        gy = (origin[i, 1] + np.arange(shape[i, 1])) % Ly
        mask[np.ix_(gx, gy)] = False
        out[i] = np.abs(field[i][mask]).max() if mask.any() else 0.0
    return out


def fit_boxes(field: np.ndarray, centres: np.ndarray, level: float, smin: int, step: int,
              limits) -> tuple[np.ndarray, np.ndarray]:
    """Adaptive boxes for full-lattice fields: per cell and axis, the smallest side on the grid
    ``smin + k step`` (at most ``limits``) that holds every site with |phi| > ``level`` plus one
    site beyond, centred on that extent (measured within one period around ``centres``).

    Returns origin (n_cells, 2) int64 (the image nearest ``centres``) and shape (n_cells, 2) int64.
    """
    n = field.shape[0]
    origin = np.zeros((n, 2), np.int64)
    shape = np.zeros((n, 2), np.int64)
    for axis in range(2):
        L = field.shape[1 + axis]
        marginal = np.abs(field).max(axis=2 - axis)          # (n, L)
        for i in range(n):
            start = int(np.floor(centres[i, axis])) - L // 2
            pos = start + np.arange(L)
            hit = np.flatnonzero(marginal[i, pos % L] > level)
            if len(hit) == 0:
                lo = hi = int(np.floor(centres[i, axis]))
            else:
                lo, hi = int(pos[hit[0]]), int(pos[hit[-1]])
            need = hi - lo + 3                                # one site beyond each end
            k = max(0, -(-(need - smin) // step))
            side = min(smin + k * step, int(limits[axis]))
            shape[i, axis] = side
            origin[i, axis] = lo - 1 - (side - need) // 2
    return origin, shape
