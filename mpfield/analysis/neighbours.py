"""Neighbour-change events ΔN_i(t) from the per-frame neighbour graph (MODEL §7).

The neighbour graph is stored as CSR over frames (STYLE H9, ``/neighbours/offsets`` and
``/neighbours/pairs``): frame ``f``'s pairs are ``pairs[offsets[f]:offsets[f+1]]``, each row
``(i, j)`` with ``i < j``. The graph is geometric only (pins are not neighbours, MODEL §4).

Removed (extruded) cells: given the per-frame ``alive`` mask, a neighbour lost because it was removed
between two frames is not a neighbour change of the cell that kept its place; those losses are counted
apart (:func:`removal_changes`). Contacts that the remaining cells make or break afterwards, closing the
gap, are ordinary neighbour changes.
"""

from __future__ import annotations

import numpy as np

from ._util import check_array, check_compute_done

__all__ = ["neighbour_changes", "removal_changes", "check_graph", "check_alive", "NeighbourChanges"]


def check_graph(offsets, pairs, n_cells):
    """Validate a CSR neighbour graph and return it as int64 arrays.

    Parameters
    ----------
    offsets : (n_frames + 1,) array_like of int
        Frame boundaries into ``pairs``: non-decreasing, ``offsets[0] = 0``,
        ``offsets[-1] = n_pairs``.
    pairs : (n_pairs, 2) array_like of int
        Neighbouring cells ``(i, j)``, ``0 <= i < j < n_cells``, no pair twice in one frame.
    n_cells : int
        Number of cells.

    Returns
    -------
    offsets : (n_frames + 1,) ndarray of int64
    pairs : (n_pairs, 2) ndarray of int64
    frame : (n_pairs,) ndarray of int64
        Frame index of each row of ``pairs``.

    Raises
    ------
    ValueError
        Any of the conditions above violated (the message says which).
    """
    return _check_graph(offsets, pairs, n_cells)[:3]


def _check_graph(offsets, pairs, n_cells):
    """check_graph, plus the pair codes (frame * N + i) * N + j unsorted and sorted."""
    n_cells = int(n_cells)
    if n_cells < 1:
        raise ValueError(f"n_cells must be >= 1, got {n_cells}")
    offsets = check_array(offsets, ndim=1, dtype=np.int64, name="offsets")
    pairs = check_array(pairs, shape=(None, 2), dtype=np.int64, name="pairs")
    if offsets.shape[0] < 1 or offsets[0] != 0:
        raise ValueError("offsets must start with 0 (shape (n_frames + 1,))")
    if np.any(np.diff(offsets) < 0):
        raise ValueError("offsets must be non-decreasing")
    if offsets[-1] != pairs.shape[0]:
        raise ValueError(f"offsets[-1] = {offsets[-1]} must equal the number of pairs {pairs.shape[0]}")
    if pairs.shape[0]:
        if not np.all(pairs[:, 0] < pairs[:, 1]):
            bad = int(np.argmax(pairs[:, 0] >= pairs[:, 1]))
            raise ValueError(f"pairs must have i < j; row {bad} is {tuple(pairs[bad])}")
        if pairs.min() < 0 or pairs.max() >= n_cells:
            raise ValueError(f"pairs must index cells in [0, {n_cells}), got range "
                             f"[{pairs.min()}, {pairs.max()}]")
    n_frames = offsets.shape[0] - 1
    frame = np.repeat(np.arange(n_frames, dtype=np.int64), np.diff(offsets))
    per_frame = np.int64(n_cells) * n_cells
    if (n_frames + 1) * float(per_frame) >= np.iinfo(np.int64).max:
        raise ValueError("too many frames x cells^2 to encode pairs in int64")
    code = frame * per_frame + pairs[:, 0] * n_cells + pairs[:, 1]
    sorted_code = np.sort(code)
    same = sorted_code[1:] == sorted_code[:-1]
    if np.any(same):
        f, rest = divmod(int(sorted_code[1:][same][0]), int(per_frame))
        raise ValueError(f"pair {divmod(rest, n_cells)} appears twice in frame {f}")
    return offsets, pairs, frame, code, sorted_code


def check_alive(alive, n_frames, n_cells, pairs=None, frame=None):
    """Validate a per-frame alive mask: (n_frames, n_cells) bool (None: every cell alive, returned as such).

    With ``pairs`` and their ``frame`` indices (from :func:`check_graph`), every pair must join two
    living cells. Raises ValueError otherwise.
    """
    if alive is None:
        return np.ones((n_frames, n_cells), bool)
    a = check_array(alive, shape=(n_frames, n_cells), name="alive")
    if a.dtype.kind not in "biu":
        raise TypeError(f"alive must be a boolean (or 0/1) array, got dtype {a.dtype}")
    a = a.astype(bool)
    if pairs is not None and len(pairs) and not np.all(a[frame, pairs[:, 0]] & a[frame, pairs[:, 1]]):
        k = int(np.argmin(a[frame, pairs[:, 0]] & a[frame, pairs[:, 1]]))
        raise ValueError(f"pair {tuple(int(x) for x in pairs[k])} of frame {int(frame[k])} names a removed cell")
    return a


def neighbour_changes(offsets, pairs, n_cells, alive=None):
    """Cumulative neighbour-change count ``ΔN_i(t)`` of every cell (MODEL §7).

    For each frame after the first, ``ΔN_i += |N_i(t) △ N_i(t − dt_out)|``: the number of
    neighbours cell ``i`` gained plus the number it lost since the previous frame. A T1 transition
    (pair a–b loses contact, c–d gains it) adds 1 to each of a, b, c, d.

    Parameters
    ----------
    offsets : (n_frames + 1,) array_like of int
        CSR frame boundaries: frame ``f``'s pairs are ``pairs[offsets[f]:offsets[f+1]]``.
    pairs : (n_pairs, 2) array_like of int
        Neighbouring cells ``(i, j)`` with ``0 <= i < j < n_cells``, each at most once per frame
        (any order within a frame).
    n_cells : int
        Number of cells ``N``.
    alive : (n_frames, n_cells) array_like of bool, optional
        Which cells are in the tissue in each frame (a removed cell is False from its removal on).
        A pair lost because one of its cells was removed is then not counted (see
        :func:`removal_changes`). Default: every cell alive in every frame.

    Returns
    -------
    delta_n : (n_frames, n_cells) ndarray of int64
        ``ΔN_i`` after each frame [events]; row 0 is zero. ``delta_n.mean(axis=1)`` is the
        paper's ``⟨ΔN_i⟩(t)`` (with removals: average over the cells alive in each frame).

    Notes
    -----
    Vectorised, no loop over frames: every pair is encoded as ``(frame · N + i) · N + j``; a pair
    of frame ``f ≥ 1`` is *gained* when the same pair is absent from frame ``f − 1`` and a pair of
    frame ``f − 1`` is *lost* when it is absent from frame ``f`` (membership by binary search in
    the sorted codes). Cost O(n_pairs log n_pairs).
    """
    return _changes(offsets, pairs, n_cells, alive)[0]


def removal_changes(offsets, pairs, n_cells, alive):
    """Cumulative count of the neighbours each cell lost to removals (extrusions), per frame.

    A pair ``(i, j)`` of frame ``f - 1`` absent from frame ``f`` because ``i`` or ``j`` was removed
    in between (alive in ``f - 1``, not in ``f``) adds 1 to both cells here, and nothing to
    :func:`neighbour_changes` with the same ``alive``. Arguments as there; returns
    (n_frames, n_cells) int64, row 0 zero (the removed cell's own count is meaningless afterwards).
    """
    return _changes(offsets, pairs, n_cells, alive)[1]


def _changes(offsets, pairs, n_cells, alive):
    """(ΔN_i without removal-caused losses, removal-caused losses), both cumulative (F, N) int64."""
    n_cells = int(n_cells)
    offsets, pairs, frame, code, sorted_code = _check_graph(offsets, pairs, n_cells)
    n_frames = offsets.shape[0] - 1
    alive_m = check_alive(alive, n_frames, n_cells, pairs, frame) if alive is not None else None
    out = np.zeros((n_frames, n_cells), dtype=np.int64)
    removed = np.zeros((n_frames, n_cells), dtype=np.int64)
    if n_frames < 2 or pairs.shape[0] == 0:
        return out, removed
    per_frame = np.int64(n_cells) * n_cells

    def present(c):
        k = np.searchsorted(sorted_code, c)
        k = np.minimum(k, sorted_code.shape[0] - 1)
        return sorted_code[k] == c

    # gained at frame f: in f (f >= 1), not in f - 1
    cand = frame >= 1
    gained = cand.copy()
    gained[cand] = ~present(code[cand] - per_frame)
    # lost at frame f + 1: in f (f <= n_frames - 2), not in f + 1
    cand = frame <= n_frames - 2
    lost = cand.copy()
    lost[cand] = ~present(code[cand] + per_frame)
    # lost because one of the two was removed before the next frame: counted apart
    by_removal = np.zeros_like(lost)
    if alive_m is not None:
        nxt = np.minimum(frame + 1, n_frames - 1)
        by_removal = lost & ~(alive_m[nxt, pairs[:, 0]] & alive_m[nxt, pairs[:, 1]])
        lost &= ~by_removal

    def cumulative(ev_frame, ev_pairs, into):
        idx = np.concatenate((ev_frame * n_cells + ev_pairs[:, 0], ev_frame * n_cells + ev_pairs[:, 1]))
        events = np.bincount(idx, minlength=n_frames * n_cells).reshape(n_frames, n_cells)
        np.cumsum(events, axis=0, out=into)

    cumulative(np.concatenate((frame[gained], frame[lost] + 1)), np.concatenate((pairs[gained], pairs[lost])), out)
    cumulative(frame[by_removal] + 1, pairs[by_removal], removed)
    return out, removed


class NeighbourChanges:
    """Compute object for :func:`neighbour_changes` (STYLE H7).

    Parameters
    ----------
    n_cells : int
        Number of cells ``N``.
    """

    def __init__(self, n_cells):
        n_cells = int(n_cells)
        if n_cells < 1:
            raise ValueError(f"n_cells must be >= 1, got {n_cells}")
        self.n_cells = n_cells
        self._delta_n = None

    def compute(self, offsets, pairs, alive=None):
        """offsets: (n_frames + 1,) int; pairs: (n_pairs, 2) int, i < j (CSR graph); alive:
        (n_frames, n_cells) bool, optional (see :func:`neighbour_changes`). Returns self."""
        self._delta_n = neighbour_changes(offsets, pairs, self.n_cells, alive)
        return self

    @property
    def delta_n(self):
        """(n_frames, n_cells) int64: cumulative ``ΔN_i(t)`` [events]."""
        return check_compute_done(self._delta_n, "NeighbourChanges", "delta_n")

    @property
    def mean(self):
        """(n_frames,) float64: ``⟨ΔN_i⟩(t)``, the mean over cells [events]."""
        return self.delta_n.mean(axis=1)

    def __repr__(self):
        return f"NeighbourChanges(n_cells={self.n_cells!r})"
