"""Cell boxes on the periodic lattice (MODEL §1): origins, centres, full-lattice <-> box maps.

Cell i's field lives on a ``B x B`` box at the unwrapped integer origin ``o_i``; box site
``(a, b)`` is global site ``((o_x + a) mod Lx, (o_y + b) mod Ly)``. Arrays are x-major.
"""

from __future__ import annotations

import numpy as np


def origin_for_centre(centre, B: int) -> np.ndarray:
    """Box origin that centres a B-box on ``centre``: the re-centring rule with shift 0.

    centre : (..., 2) float [sites] -> (..., 2) int64, ``floor(c - B/2 + 1/2)``.
    """
    return np.floor(np.asarray(centre, dtype=float) - B / 2 + 0.5).astype(np.int64)


def box_centres(phi: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Unwrapped centres of mass r_i = origin + sum_box x phi / sum_box phi (MODEL §7).

    phi : (n_cells, B, B) float64; origin : (n_cells, 2) int64 -> (n_cells, 2) float64 [sites].
    Summed in a fixed order (numpy pairwise sums of one cell at a time).
    """
    n, B, _ = phi.shape
    idx = np.arange(B, dtype=float)
    m0 = phi.sum(axis=(1, 2))
    mx = (phi.sum(axis=2) * idx).sum(axis=1)
    my = (phi.sum(axis=1) * idx).sum(axis=1)
    return origin + np.stack([mx / m0, my / m0], axis=1)


def to_lattice(phi: np.ndarray, origin: np.ndarray, Lx: int, Ly: int) -> np.ndarray:
    """Every cell's box scattered onto the full lattice: (n_cells, Lx, Ly) float64, zero off-box."""
    n, B, _ = phi.shape
    out = np.zeros((n, Lx, Ly))
    for i in range(n):
        gx = (origin[i, 0] + np.arange(B)) % Lx
        gy = (origin[i, 1] + np.arange(B)) % Ly
        out[i][np.ix_(gx, gy)] += phi[i]
    return out


def from_lattice(field: np.ndarray, origin: np.ndarray, B: int) -> np.ndarray:
    """Each cell's box cut out of its full-lattice field: (n_cells, Lx, Ly) -> (n_cells, B, B)."""
    n, Lx, Ly = field.shape
    out = np.empty((n, B, B))
    for i in range(n):
        gx = (origin[i, 0] + np.arange(B)) % Lx
        gy = (origin[i, 1] + np.arange(B)) % Ly
        out[i] = field[i][np.ix_(gx, gy)]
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


def border_mass_outside(field: np.ndarray, origin: np.ndarray, B: int) -> np.ndarray:
    """Largest |phi| of each cell outside its box (what cutting to the box would drop): (n_cells,)."""
    n, Lx, Ly = field.shape
    out = np.empty(n)
    for i in range(n):
        mask = np.ones((Lx, Ly), bool)
        gx = (origin[i, 0] + np.arange(B)) % Lx
        gy = (origin[i, 1] + np.arange(B)) % Ly
        mask[np.ix_(gx, gy)] = False
        out[i] = np.abs(field[i][mask]).max() if mask.any() else 0.0
    return out
