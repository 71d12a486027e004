"""Interacting box pairs and the geometric neighbour graph (MODEL §4).

Cells ``i != j`` are neighbours when ``n_ij = sum_x phi_i phi_j >= neighbours.overlap``. Only
pairs whose boxes interact (boxes within the adhesion halo of each other) are examined; the
candidate search bins box origins, so its cost is linear in the number of cells.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .kernels import boxmaps, fields, pairs as pair_kernels
from .kernels.chunks import even_bounds


@dataclass(frozen=True)
class Edges:
    """Directed interaction edges (i, j) in CSR order by i, with their periodic site maps.

    start : (n_cells + 1,) int64; nbr : (n_edges,) int64; xp, yp : (n_edges, MAX_PIECES, 3) int64;
    nxp, nyp : (n_edges,) int64 (see :func:`mpfield.engine.kernels.boxmaps.axis_pieces`).
    """
    start: np.ndarray
    nbr: np.ndarray
    xp: np.ndarray
    nxp: np.ndarray
    yp: np.ndarray
    nyp: np.ndarray

    @cached_property
    def src(self) -> np.ndarray:
        """(n_edges,) int64: cell i of each edge."""
        return np.repeat(np.arange(len(self.start) - 1), np.diff(self.start))

    def args(self):
        return self.start, self.nbr


def interaction_edges(origin: np.ndarray, shape: np.ndarray, halo: int, Lx: int, Ly: int) -> Edges:
    """All directed pairs whose boxes interact (i's box grown by ``halo`` meets j's box).

    origin, shape : (n_cells, 2) int64 box origins and sizes (sx, sy).
    """
    start, nbr, xp, nxp, yp, nyp = boxmaps.interaction_edges(
        np.ascontiguousarray(origin, dtype=np.int64), np.ascontiguousarray(shape, dtype=np.int64),
        halo, Lx, Ly)
    return Edges(start, nbr, xp, nxp, yp, nyp)


def _edge_overlaps(phi, shape, edges: Edges, halo: int, threshold: float, tables,
                   tables_filled=False, bounds=None) -> np.ndarray:
    """n_ij (or its bound below ``threshold``) of every directed edge with j > i, 0 for the others."""
    n, Mx, My = phi.shape
    if tables is None or tables.shape[1] < Mx + 1 or tables.shape[2] < My + 1:
        tables, tables_filled = np.empty((n, Mx + 1, My + 1)), False
    if not tables_filled:
        fields.square_tables(phi, shape, tables)
    out = np.empty(len(edges.nbr))
    if bounds is None:
        bounds = even_bounds(n)
    fields.pair_overlaps(phi, shape, tables, (edges.start, edges.nbr, edges.xp, edges.nxp, edges.yp,
                                              edges.nyp), halo, threshold, out, bounds)
    return out


def pair_overlaps(phi: np.ndarray, shape: np.ndarray, edges: Edges, halo: int, threshold: float = 0.0,
                  tables: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Overlaps n_ij of all interacting pairs i < j.

    With ``threshold > 0`` only pairs that may reach it are summed exactly; the others report an
    upper bound below the threshold (see :func:`mpfield.engine.kernels.fields.pair_overlaps`).

    Returns
    -------
    pairs : (n_pairs, 2) int64, i < j, sorted lexicographically.
    overlap : (n_pairs,) float64, sum_x phi_i phi_j [sites].
    """
    out = _edge_overlaps(phi, shape, edges, halo, threshold, tables)
    src = edges.src
    keep = edges.nbr > src
    pairs = np.stack([src[keep], edges.nbr[keep]], axis=1).astype(np.int64)
    return pairs, out[keep]


def neighbour_pairs(phi: np.ndarray, shape: np.ndarray, edges: Edges, halo: int, threshold: float,
                    tables: np.ndarray | None = None, tables_filled: bool = False,
                    bounds: np.ndarray | None = None) -> np.ndarray:
    """Geometric neighbour pairs (n_pairs, 2) int64, i < j, sorted: n_ij >= threshold.

    ``tables_filled``: ``tables`` already holds the summed-area tables of this phi
    (:func:`mpfield.engine.kernels.fields.prepare` made them); ``bounds``: the chunks of cells of the
    overlap kernel (default equal counts, one per thread)."""
    out = _edge_overlaps(phi, shape, edges, halo, threshold, tables, tables_filled, bounds)
    return pair_kernels.overlap_pairs(edges.start, edges.nbr, out, float(threshold))


def pair_keys(pairs: np.ndarray, n_cells: int) -> np.ndarray:
    """Sortable int64 key i * n_cells + j of each pair (i < j)."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return pairs[:, 0] * n_cells + pairs[:, 1]


def edge_omega(edges: Edges, pairs: np.ndarray, omega: np.ndarray, n_cells: int) -> np.ndarray:
    """omega_ij of each directed edge from a sorted pair list (0 for pairs not in the list).

    pairs : (M, 2) int64 sorted, i < j; omega : (M,) float64 -> (n_edges,) float64.
    """
    return pair_kernels.edge_values(edges.start, edges.nbr, np.ascontiguousarray(pairs, dtype=np.int64).reshape(-1, 2),
                                    np.ascontiguousarray(omega, dtype=np.float64), int(n_cells))
