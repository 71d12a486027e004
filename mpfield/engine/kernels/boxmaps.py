"""Box-pair geometry on the periodic lattice: which boxes interact and how their sites map.

Every cell has a box of its own ``shape[i] = (sx, sy)`` at an unwrapped integer origin. For the
adhesion stencil, cell i's box is extended by a halo ``h`` on every side (size ``s + 2h``, origin
``o_i - h``). For a directed
pair (i, j) the sites of i's extended box that lie in j's box form, per axis, at most
``MAX_PIECES`` intervals ``[lo, hi)`` with a constant offset: extended index ``a`` of i is
index ``a + off`` of j's box. Precomputing these pieces once per step replaces integer ``%`` in
the stencil loops.
"""

import numpy as np
from numba import njit

from . import MAX_PIECES


@njit(cache=True)
def axis_pieces(oi_ext, size_ext, oj, size_j, L, out):
    """Intervals of i's (extended) box interval that overlap j's box interval on a periodic axis.

    Parameters
    ----------
    oi_ext, size_ext : int
        Unwrapped origin and length of i's (extended) interval.
    oj, size_j : int
        Unwrapped origin and length of j's box interval.
    L : int
        Period of the axis.
    out : (MAX_PIECES, 3) int64
        Filled with rows ``(lo, hi, off)``: for ``lo <= a < hi``, site ``a`` of i's interval is
        site ``a + off`` of j's.

    Returns
    -------
    n : int
        Number of pieces written.
    """
    t = (oi_ext - oj) % L
    n = 0
    m = 0
    while m * L - t < size_ext:
        lo = max(0, m * L - t)
        hi = min(size_ext, m * L - t + size_j)
        if lo < hi:
            out[n, 0] = lo
            out[n, 1] = hi
            out[n, 2] = t - m * L
            n += 1
        m += 1
    return n


@njit(cache=True)
def _bin_index(o, L, nb):
    return ((o % L) * nb) // L


@njit(cache=True)
def interaction_edges(origin, shape, h, Lx, Ly):
    """Directed pairs (i, j), i != j, whose boxes interact through the halo, in CSR order.

    Two cells interact when i's box extended by ``h`` overlaps j's box (symmetric). A removed cell
    (box 0 x 0) has no edges and is no cell's partner. Origins are
    binned on a grid of bins at least as wide as the largest extended box, so only neighbouring
    bins are examined and the cost is linear in the number of cells (all pairs are checked when
    the domain holds fewer than three bins along an axis).

    Parameters
    ----------
    origin, shape : (n_cells, 2) int64, unwrapped box origins and box sizes (sx, sy).
    h : int, the adhesion halo.
    Lx, Ly : int, lattice size.

    Returns
    -------
    start : (n_cells + 1,) int64, edges of cell i are ``start[i]:start[i+1]``, sorted by j.
    nbr : (n_edges,) int64, partner j of each edge.
    xp, nxp : (n_edges, MAX_PIECES, 3) int64 x-axis pieces (see :func:`axis_pieces`) and (n_edges,) int64
        their number; yp, nyp : the same along y. (The order of ``Partners`` and ``fields.pair_overlaps``.)
    """
    n = origin.shape[0]
    wx = 1
    wy = 1
    for i in range(n):
        wx = max(wx, shape[i, 0] + 2 * h)
        wy = max(wy, shape[i, 1] + 2 * h)
    nbx = max(1, Lx // wx)
    nby = max(1, Ly // wy)
    # counting sort of cells into bins
    nbins = nbx * nby
    count = np.zeros(nbins + 1, np.int64)
    cb = np.empty(n, np.int64)
    for i in range(n):
        b = _bin_index(origin[i, 0], Lx, nbx) * nby + _bin_index(origin[i, 1], Ly, nby)
        cb[i] = b
        count[b + 1] += 1
    for b in range(nbins):
        count[b + 1] += count[b]
    members = np.empty(n, np.int64)
    fill = count[:-1].copy()
    for i in range(n):
        members[fill[cb[i]]] = i
        fill[cb[i]] += 1

    tmpx = np.empty((MAX_PIECES, 3), np.int64)
    tmpy = np.empty((MAX_PIECES, 3), np.int64)
    cap = 48 * n + 16
    nbr = np.empty(cap, np.int64)
    xp = np.empty((cap, MAX_PIECES, 3), np.int64)
    yp = np.empty((cap, MAX_PIECES, 3), np.int64)
    nxp = np.empty(cap, np.int64)
    nyp = np.empty(cap, np.int64)
    start = np.zeros(n + 1, np.int64)
    flag = np.zeros(n, np.bool_)
    cand = np.empty(n, np.int64)
    e = 0
    for i in range(n):
        if shape[i, 0] == 0:      # a removed cell (a 0 x 0 box) interacts with nothing
            start[i + 1] = e
            continue
        bx = cb[i] // nby
        by = cb[i] % nby
        # gather candidate cells from neighbouring bins (each bin once)
        nc = 0
        for dxb in range(-1 if nbx >= 3 else 0, 2 if nbx >= 3 else nbx):
            for dyb in range(-1 if nby >= 3 else 0, 2 if nby >= 3 else nby):
                if nbx >= 3:
                    qx = (bx + dxb) % nbx
                else:
                    qx = dxb
                if nby >= 3:
                    qy = (by + dyb) % nby
                else:
                    qy = dyb
                q = qx * nby + qy
                for k in range(count[q], count[q + 1]):
                    j = members[k]
                    if j != i and not flag[j] and shape[j, 0] > 0:
                        flag[j] = True
                        cand[nc] = j
                        nc += 1
        for k in range(nc):
            flag[cand[k]] = False
        for k in range(1, nc):      # insertion sort: a handful of candidates (np.sort: 4 s more compile)
            j = cand[k]
            m = k
            while m > 0 and cand[m - 1] > j:
                cand[m] = cand[m - 1]
                m -= 1
            cand[m] = j
        for k in range(nc):
            j = cand[k]
            mx = axis_pieces(origin[i, 0] - h, shape[i, 0] + 2 * h, origin[j, 0], shape[j, 0], Lx, tmpx)
            if mx == 0:
                continue
            my = axis_pieces(origin[i, 1] - h, shape[i, 1] + 2 * h, origin[j, 1], shape[j, 1], Ly, tmpy)
            if my == 0:
                continue
            if e == cap:  # grow
                cap2 = 2 * cap
                nbr2 = np.empty(cap2, np.int64)
                xp2 = np.empty((cap2, MAX_PIECES, 3), np.int64)
                yp2 = np.empty((cap2, MAX_PIECES, 3), np.int64)
                nxp2 = np.empty(cap2, np.int64)
                nyp2 = np.empty(cap2, np.int64)
                nbr2[:cap] = nbr
                xp2[:cap] = xp
                yp2[:cap] = yp
                nxp2[:cap] = nxp
                nyp2[:cap] = nyp
                nbr, xp, yp, nxp, nyp, cap = nbr2, xp2, yp2, nxp2, nyp2, cap2
            nbr[e] = j
            xp[e] = tmpx
            yp[e] = tmpy
            nxp[e] = mx
            nyp[e] = my
            e += 1
        start[i + 1] = e
    return start, nbr[:e].copy(), xp[:e].copy(), nxp[:e].copy(), yp[:e].copy(), nyp[:e].copy()
