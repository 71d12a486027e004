"""Cell boxes on the periodic lattice (MODEL §1): origins, sizes, centres, full-lattice <-> box maps,
and the rule that fits boxes to full-lattice fields (:func:`rebox`).

Cell i's field lives on a box of ``shape[i] = (sx, sy)`` sites at the unwrapped integer origin
``o_i``; box site ``(a, b)`` is global site ``((o_x + a) mod Lx, (o_y + b) mod Ly)``. The boxes of
all cells are stacked in a zero-padded buffer ``phi`` of shape ``(n_cells, Mx, My)`` (Mx, My at
least the largest sides), cell i owning the window ``phi[i, :sx, :sy]`` and 0 elsewhere. Arrays
are x-major.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..geometry import grid_ceil
from .kernels import boxmoves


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
    boxmoves.box_moments(phi, np.ascontiguousarray(shape, dtype=np.int64), out)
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
            side = min(grid_ceil(need, smin, step), int(limits[axis]))
            shape[i, axis] = side
            origin[i, axis] = lo - 1 - (side - need) // 2
    return origin, shape


def rebox(field: np.ndarray, centres: np.ndarray, origin: np.ndarray, removed: np.ndarray, box, limits,
          nearest_image: bool = False, key: str | None = None,
          source_shape: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-lattice fields cut into boxes for the box mode of ``box`` (the config's ``[box]``) around
    ``centres``: fixed ``box.size`` boxes centred on each cell (:func:`origin_for_centre`), or the
    adaptive boxes of :func:`fit_boxes` (level ``box.shrink``, grid ``box.min + k box.step``, at most
    ``limits``, the config's ``box_limits``). Values move unchanged, nothing is interpolated.

    field : (n_cells, Lx, Ly) float64; centres : (n_cells, 2) [sites]; origin : (n_cells, 2) int64,
    the previous origins; removed : (n_cells,) bool. A removed cell keeps its origin and a 0 x 0 box
    (its centre is not used). ``nearest_image``: each new origin is moved by whole periods to the
    image nearest the previous one.

    Raises, when a box would cut off |phi| above ``box.leak``: with ``key`` (the config key the
    fields come from) a ConfigError naming it, the cell, its new box and its ``source_shape`` box;
    without, a ValueError of ``Simulation.set_fields``.

    Returns phi (n_cells, Mx, My) float64 (the zero-padded box buffer), origin and shape
    (n_cells, 2) int64.
    """
    n, Lx, Ly = field.shape
    centres = np.where(removed[:, None], origin, centres)
    if box.auto:
        new_origin, new_shape = fit_boxes(field, centres, box.shrink, box.min, box.step, limits)
    else:
        new_shape = uniform_shape(n, box.size)
        new_origin = origin_for_centre(centres, box.size)
    if nearest_image:
        L = np.array([Lx, Ly])
        new_origin = new_origin + L * np.round((origin - new_origin) / L).astype(np.int64)
    new_origin[removed], new_shape[removed] = origin[removed], 0
    cut = border_mass_outside(field, new_origin, new_shape)
    if np.any(cut > box.leak):
        raise _leak_error(int(np.argmax(cut)), cut, new_shape, box, limits, key, source_shape)
    return from_lattice(field, new_origin, new_shape), new_origin, new_shape


def _leak_error(i, cut, shape, box, limits, key, source_shape) -> ValueError:
    """The error of :func:`rebox` for cell i, whose box cuts off |phi| = cut[i] > box.leak."""
    if key is None:
        return ValueError(f"set_fields: cell {i} has |phi| = {cut[i]:.3g} outside its {shape[i, 0]} x "
                          f"{shape[i, 1]} box (more than box.leak = {box.leak:g}); "
                          + (("raise box.max" if box.max is not None else "the domain allows no larger box")
                             if box.auto else "use a larger box.size or box.size = 'auto'"))
    src = f"{source_shape[i, 0]} x {source_shape[i, 1]}"
    new = f"{shape[i, 0]} x {shape[i, 1]}"
    lim = f"{limits[0]} x {limits[1]}"
    fix = ("use a larger box.size or box.size = 'auto'" if not box.auto else
           f"raise box.max (boxes reach at most {lim})" if box.max is not None else
           f"the domain allows boxes of at most {lim}")
    return ConfigError(f"{key} is invalid: cell {i}'s {new} box cuts off phi = {cut[i]:.3g} > box.leak = "
                       f"{box.leak:g} of its field (a {src} box in the source); {fix}")
