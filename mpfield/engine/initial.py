"""Initial tissues (MODEL §6): a hexagonal lattice of discs."""

from __future__ import annotations

import numpy as np

from ..geometry import disc_profile_array
from .boxes import origin_for_centre


def hexagonal_centres(nx: int, ny: int, Lx: float, Ly: float) -> np.ndarray:
    """Centres of cell (ix, iy) at ((ix + 1/2 + (iy mod 2)/2) Lx/nx, (iy + 1/2) Ly/ny), index iy*nx + ix.

    Returns (nx*ny, 2) float64 [sites].
    """
    iy, ix = np.divmod(np.arange(nx * ny), nx)
    x = (ix + 0.5 + 0.5 * (iy % 2)) * Lx / nx
    y = (iy + 0.5) * Ly / ny
    return np.stack([x, y], axis=1)


def disc_boxes(centres: np.ndarray, B: int, r0: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Square B x B boxes holding the discs :func:`~mpfield.geometry.disc_profile_array` of radius ``r0``
    and interface width ``lam`` [sites] centred on ``centres``.

    Returns phi (n_cells, B, B) float64 and origin (n_cells, 2) int64.
    """
    origin = origin_for_centre(centres, B)
    a = np.arange(B, dtype=float)
    phi = np.empty((len(centres), B, B))
    for i, (cx, cy) in enumerate(centres):
        dx = origin[i, 0] + a - cx
        dy = origin[i, 1] + a - cy
        r = np.sqrt(dx[:, None] ** 2 + dy[None, :] ** 2)
        phi[i] = disc_profile_array(r, r0, lam)
    return phi, origin


def hexagonal_tissue(cfg) -> tuple[np.ndarray, np.ndarray]:
    """The configured hexagonal tissue: phi (n_cells, B, B), origin (n_cells, 2), with B the
    initial box side (box.size, or for adaptive boxes the smallest that holds the disc)."""
    c = hexagonal_centres(cfg.cells.nx, cfg.cells.ny, cfg.domain.Lx, cfg.domain.Ly)
    return disc_boxes(c, cfg.initial_box_side, cfg.cells.init_radius, cfg.model.lam)
