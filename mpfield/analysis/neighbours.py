"""Neighbour-change events ΔN_i(t) from the per-frame neighbour graph (MODEL §7).

The neighbour graph is stored as CSR over frames (STYLE H9, ``/neighbours/offsets`` and
``/neighbours/pairs``): frame ``f``'s pairs are ``pairs[offsets[f]:offsets[f+1]]``, each row
``(i, j)`` with ``i < j``. The graph is geometric only (pins are not neighbours, MODEL §4).
"""

from __future__ import annotations

import numpy as np

from ._util import check_array, check_compute_done

__all__ = ["neighbour_changes", "check_graph", "NeighbourChanges"]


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


def neighbour_changes(offsets, pairs, n_cells):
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

    Returns
    -------
    delta_n : (n_frames, n_cells) ndarray of int64
        ``ΔN_i`` after each frame [events]; row 0 is zero. ``delta_n.mean(axis=1)`` is the
        paper's ``⟨ΔN_i⟩(t)``.

    Notes
    -----
    Vectorised, no loop over frames: every pair is encoded as ``(frame · N + i) · N + j``; a pair
    of frame ``f ≥ 1`` is *gained* when the same pair is absent from frame ``f − 1`` and a pair of
    frame ``f − 1`` is *lost* when it is absent from frame ``f`` (membership by binary search in
    the sorted codes). Cost O(n_pairs log n_pairs).
    """
    n_cells = int(n_cells)
    offsets, pairs, frame, code, sorted_code = _check_graph(offsets, pairs, n_cells)
    n_frames = offsets.shape[0] - 1
    out = np.zeros((n_frames, n_cells), dtype=np.int64)
    if n_frames < 2 or pairs.shape[0] == 0:
        return out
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

    ev_frame = np.concatenate((frame[gained], frame[lost] + 1))
    ev_pairs = np.concatenate((pairs[gained], pairs[lost]))
    idx = np.concatenate((ev_frame * n_cells + ev_pairs[:, 0], ev_frame * n_cells + ev_pairs[:, 1]))
    events = np.bincount(idx, minlength=n_frames * n_cells).reshape(n_frames, n_cells)
    np.cumsum(events, axis=0, out=out)
    return out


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

    def compute(self, offsets, pairs):
        """offsets: (n_frames + 1,) int; pairs: (n_pairs, 2) int, i < j (CSR graph). Returns self."""
        self._delta_n = neighbour_changes(offsets, pairs, self.n_cells)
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
