"""Hexatic bond-orientational order ψ6 of the cell centres (MODEL §7).

``ψ6_j = (1/N_j) Σ_{k ∈ N_j} exp(6 i θ_kj)`` with ``N_j`` the neighbours of cell ``j`` in the
geometric neighbour graph and ``θ_kj`` the angle, measured counter-clockwise from the +x axis, of
the minimum-image separation ``d_kj = r_k − r_j`` on the periodic ``Lx × Ly`` domain: the bond
from cell ``j`` to its neighbour ``k``. This is the convention of ``freud.order.Hexatic``
(bond from the query point to the neighbour, angle to (1, 0)); because ``6(θ + π) ≡ 6θ`` the
direction of the bond does not change ψ6 anyway. The global order is ``|ψ6| = |⟨ψ6_j⟩_j|``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._util import check_array, check_compute_done
from .neighbours import check_alive, check_graph

__all__ = ["hexatic", "minimum_image", "HexaticResult", "Hexatic"]


class HexaticResult(NamedTuple):
    """What :func:`hexatic` returns; unpacks as ``order, psi6 = hexatic(...)``."""

    order: np.ndarray
    """(n_frames,) float64: global hexatic order ``|ψ6|(t) = |mean_j ψ6_j|`` [dimensionless]."""
    psi6: np.ndarray
    """(n_frames, n_cells) complex128: per-cell ``ψ6_j(t)`` [dimensionless]."""


def minimum_image(d, Lx, Ly):
    """Minimum-image separation vectors on the periodic ``Lx × Ly`` domain.

    Parameters
    ----------
    d : (..., 2) array_like of float
        Separations ``(dx, dy)`` [sites], any number of periods apart.
    Lx, Ly : float
        Domain size [sites].

    Returns
    -------
    d_mi : (..., 2) ndarray of float64
        ``d − L · round(d / L)`` per axis, each component in ``[−L/2, L/2]``.
    """
    d = np.array(d, dtype=np.float64)
    L = np.array([Lx, Ly], dtype=np.float64)
    d -= L * np.round(d / L)
    return d


def hexatic(com, offsets, pairs, Lx, Ly, alive=None):
    """Per-cell and global hexatic order of every frame.

    Parameters
    ----------
    com : (n_frames, n_cells, 2) array_like of float
        Centres of mass ``r_i(t)`` [sites], wrapped or unwrapped (only minimum-image
        separations are used).
    offsets : (n_frames + 1,) array_like of int
        CSR frame boundaries of the neighbour graph: frame ``f``'s pairs are
        ``pairs[offsets[f]:offsets[f+1]]``.
    pairs : (n_pairs, 2) array_like of int
        Neighbouring cells ``(i, j)``, ``i < j``; each pair contributes a bond to both cells.
    Lx, Ly : float
        Periodic domain size [sites].
    alive : (n_frames, n_cells) array_like of bool, optional
        Cells in the tissue per frame (False from a cell's removal on; its ``com`` may then be NaN
        and it must be in no pair). The mean is then over the living cells of each frame, and a
        removed cell's ``ψ6_j`` is 0. Default: every cell alive (``com`` must be finite).

    Returns
    -------
    result : HexaticResult
        ``order`` (n_frames,) float64, ``|ψ6|(t) = |(1/n_alive) Σ_{j alive} ψ6_j|`` (0 in a frame
        without a living cell), and ``psi6`` (n_frames, n_cells) complex128, ``ψ6_j(t)``
        [dimensionless].

    Notes
    -----
    - Angles use the minimum-image separation ``r_k − r_j`` (see the module docstring), which is
      the true bond only if neighbours are closer than half the domain along each axis.
    - A cell with no neighbours in a frame gets ``ψ6_j = 0`` and still counts in the mean over
      ``n_cells`` (the mean is over all cells, as in MODEL §7); in a confluent tissue every cell
      has neighbours. A frame without any pair has ``|ψ6| = 0``.
    - Coincident neighbour centres (zero separation) give ``θ = atan2(0, 0) = 0``.
    - Vectorised over all pairs of all frames at once (``np.bincount``), no loop over frames.
    """
    r = check_array(com, shape=(None, None, 2), dtype=np.float64, name="com", finite=alive is None)
    n_frames, n_cells, _ = r.shape
    Lx, Ly = float(Lx), float(Ly)
    if not (Lx > 0 and Ly > 0 and np.isfinite(Lx) and np.isfinite(Ly)):
        raise ValueError(f"Lx and Ly must be finite and > 0, got Lx={Lx!r}, Ly={Ly!r}")
    offsets, pairs, frame = check_graph(offsets, pairs, n_cells)
    if offsets.shape[0] - 1 != n_frames:
        raise ValueError(f"offsets describes {offsets.shape[0] - 1} frames but com has {n_frames}")
    live = check_alive(alive, n_frames, n_cells, pairs, frame)
    if alive is not None:
        if not np.all(np.isfinite(r[live])):
            raise ValueError("com contains NaN or infinite values for living cells")
        r = np.where(live[..., None], r, 0.0)
    i, j = pairs[:, 0], pairs[:, 1]
    d = minimum_image(r[frame, j] - r[frame, i], Lx, Ly)          # bond i -> j
    z = np.exp(6j * np.arctan2(d[:, 1], d[:, 0]))                  # = bond j -> i for k = 6
    idx = np.concatenate((frame * n_cells + i, frame * n_cells + j))
    size = n_frames * n_cells
    count = np.bincount(idx, minlength=size)
    zz = np.concatenate((z, z))
    total = np.bincount(idx, weights=zz.real, minlength=size) + 1j * np.bincount(
        idx, weights=zz.imag, minlength=size)
    psi6 = np.zeros(size, dtype=np.complex128)
    has = count > 0
    psi6[has] = total[has] / count[has]
    psi6 = psi6.reshape(n_frames, n_cells)
    n_live = live.sum(axis=1)
    order = np.zeros(n_frames)
    ok = n_live > 0
    order[ok] = np.abs(psi6[ok].sum(axis=1) / n_live[ok])   # the sum runs over living cells: others are 0
    return HexaticResult(order=order, psi6=psi6)


class Hexatic:
    """Compute object for :func:`hexatic` (STYLE H7).

    Parameters
    ----------
    Lx, Ly : float
        Periodic domain size [sites].
    """

    def __init__(self, Lx, Ly):
        Lx, Ly = float(Lx), float(Ly)
        if not (Lx > 0 and Ly > 0 and np.isfinite(Lx) and np.isfinite(Ly)):
            raise ValueError(f"Lx and Ly must be finite and > 0, got Lx={Lx!r}, Ly={Ly!r}")
        self.Lx, self.Ly = Lx, Ly
        self._result = None

    def compute(self, com, offsets, pairs, alive=None):
        """com: (n_frames, n_cells, 2) float [sites]; offsets, pairs: CSR graph; alive:
        (n_frames, n_cells) bool, optional (see :func:`hexatic`). Returns self."""
        self._result = hexatic(com, offsets, pairs, self.Lx, self.Ly, alive)
        return self

    @property
    def order(self):
        """(n_frames,) float64: ``|ψ6|(t)`` [dimensionless]."""
        return check_compute_done(self._result, "Hexatic", "order").order

    @property
    def psi6(self):
        """(n_frames, n_cells) complex128: per-cell ``ψ6_j(t)`` [dimensionless]."""
        return check_compute_done(self._result, "Hexatic", "psi6").psi6

    def __repr__(self):
        return f"Hexatic(Lx={self.Lx!r}, Ly={self.Ly!r})"
