"""Per-step bookkeeping of the neighbour pairs as kernels (MODEL §4): the pairs from the overlaps,
omega carried from one step's pairs to the next, and omega of each directed interaction edge.

Pairs are sorted (M, 2) int64 arrays with i < j, ordered by the key i * n_cells + j. These do what
the NumPy versions did (sorted-key look-ups), with the same results, in one pass each.
"""

import numpy as np
from numba import njit

from . import D_AREA, D_BAD, D_EDGE, D_MAX, D_MIN


@njit(cache=True)
def overlap_pairs(start, nbr, overlap, threshold):
    """The edges (i, j), j > i, with overlap >= threshold, as sorted pairs (M, 2) int64."""
    n = start.shape[0] - 1
    m = 0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            if nbr[k] > i and overlap[k] >= threshold:
                m += 1
    out = np.empty((m, 2), np.int64)
    m = 0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            if nbr[k] > i and overlap[k] >= threshold:
                out[m, 0] = i
                out[m, 1] = nbr[k]
                m += 1
    return out


@njit(cache=True)
def carry_omega(old_pairs, old_omega, new_pairs, n_cells, mean):
    """omega of ``new_pairs``: the old value where the pair was there before, ``mean`` where it is new."""
    out = np.empty(new_pairs.shape[0])
    k = 0
    m = old_pairs.shape[0]
    for q in range(new_pairs.shape[0]):
        key = new_pairs[q, 0] * n_cells + new_pairs[q, 1]
        while k < m and old_pairs[k, 0] * n_cells + old_pairs[k, 1] < key:
            k += 1
        if k < m and old_pairs[k, 0] * n_cells + old_pairs[k, 1] == key:
            out[q] = old_omega[k]
        else:
            out[q] = mean
    return out


@njit(cache=True)
def edge_pair_index(start, nbr, pairs, n_cells):
    """For each directed edge (i, j), the index of the pair (min, max) in the sorted pair list, -1
    if absent.

    The pairs of each first index form one sorted block; each edge scans the block of its smaller
    cell (a few pairs) instead of searching the whole list."""
    n = start.shape[0] - 1
    out = np.full(nbr.shape[0], -1, np.int64)
    m = pairs.shape[0]
    if m == 0:
        return out
    first = np.zeros(n_cells + 1, np.int64)     # pairs[first[c]:first[c + 1]] have pairs[:, 0] == c
    for q in range(m):
        first[pairs[q, 0] + 1] += 1
    for c in range(n_cells):
        first[c + 1] += first[c]
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            a = min(i, j)
            b = max(i, j)
            for q in range(first[a], first[a + 1]):
                if pairs[q, 1] >= b:
                    if pairs[q, 1] == b:
                        out[k] = q
                    break
    return out


@njit(cache=True)
def values_at(index, values):
    """values[index[k]] for each k, 0 where index[k] < 0."""
    out = np.zeros(index.shape[0])
    for k in range(index.shape[0]):
        q = index[k]
        if q >= 0:
            out[k] = values[q]
    return out


@njit(cache=True)
def edge_values(start, nbr, pairs, values, n_cells):
    """values of each directed edge (i, j) from the sorted pair list (pair (min, max)); 0 if absent."""
    return values_at(edge_pair_index(start, nbr, pairs, n_cells), values)


@njit(cache=True)
def health_ok(diag, shape, area_lo, area_hi, leak):
    """The common case of the health checks (MODEL §5) in one pass: every living cell finite, phi in
    [-0.5, 1.5], area in [area_lo, area_hi] and its border at most ``leak``; removed cells (0 x 0
    boxes) skipped. False sends the caller to the checks that name the failure."""
    for i in range(diag.shape[0]):
        if shape[i, 0] == 0:
            if diag[i, D_BAD] != 0 or not (diag[i, D_MIN] >= -0.5 and diag[i, D_MAX] <= 1.5):
                return False
            continue
        if diag[i, D_BAD] != 0:
            return False
        if not (diag[i, D_MIN] >= -0.5 and diag[i, D_MAX] <= 1.5):
            return False
        if not (diag[i, D_AREA] >= area_lo and diag[i, D_AREA] <= area_hi):
            return False
        if not (diag[i, D_EDGE] <= leak):
            return False
    return True
