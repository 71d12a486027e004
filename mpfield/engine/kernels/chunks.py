"""Contiguous chunks of cells of about equal work: how the step's per-cell kernels share the cells
among threads.

A per-cell kernel of the step (:func:`mpfield.engine.kernels.fields.prepare`, the RHS kernels, the
Heun stages, the overlaps) ranges over ``nt`` chunks, chunk t the cells ``bounds[t]:bounds[t + 1]``,
as a ``prange`` over the chunks: with one chunk per thread numba's static schedule (the OpenMP and
workqueue layers) gives each thread one chunk, so the bounds, not an even split of the cells by
count, decide how the work is shared (another schedule changes only the speed). Equal counts
are not equal work: boxes differ in size, and a cell takes the overlaps only with cells j > i, so in
the lattice's order the first half of the cells has about twice the second half's share (942 edges
against 486 in the fluid paper system; there the overlaps took 148 us on two threads with equal
counts and 120 us with these bounds, against 240 us on one). Every cell's result depends on its own
inputs alone, so the bounds change the time, never a result.
"""

import numpy as np
from numba import njit

# rows of :func:`step_bounds`'s output
CHUNK_SITES, CHUNK_PAIRS = 0, 1
N_CHUNK_KINDS = 2


@njit(cache=True)
def split_weights(weights, out):
    """out[0 .. nt] (nt = out.size - 1): the bounds of nt contiguous chunks of the cells with about
    equal sums of ``weights``: chunk t ends before the first cell whose middle lies past t/nt of
    the total, so each chunk's sum is within one cell's weight of its share. out[0] = 0, out[nt] = n."""
    n = weights.shape[0]
    nt = out.shape[0] - 1
    total = 0.0
    for i in range(n):
        total += weights[i]
    out[0] = 0
    i = 0
    run = 0.0
    for t in range(1, nt):
        goal = total * t / nt
        while i < n and run + 0.5 * weights[i] < goal:
            run += weights[i]
            i += 1
        out[t] = i
    out[nt] = n


@njit(cache=True)
def step_bounds(shape, start, nbr, pairs, out):
    """The bounds of a step's two kinds of pass (rows of ``out``, (2, nt + 1) int64):

    - CHUNK_SITES, the passes over each box (b(phi), the right-hand side, the Heun stages): 64 + sx sy
      for a box of sx x sy sites. The RHS of one cell of the fluid paper system, timed cell by cell,
      fits 6.5 ns a site plus 0.6 us a cell (about 90 sites' worth; 64 is of that order and keeps a
      removed cell's 0 x 0 box from weighing nothing), within the 9 % scatter of the timings; the
      extended box and the partners' overlaps explain no more of it.
    - CHUNK_PAIRS, the overlaps: 1 + the edges to cells j > i (a tile bound each) + 3 per neighbour
      pair (i, j) of ``pairs`` (its exact sum).

    shape : (n, 2) int64; start, nbr : the interaction edges (CSR); pairs : (M, 2) int64 the
    neighbour pairs (i < j) of the last step."""
    n = shape.shape[0]
    w = np.empty((N_CHUNK_KINDS, n))
    for i in range(n):
        w[CHUNK_SITES, i] = 64.0 + float(shape[i, 0] * shape[i, 1])
        w[CHUNK_PAIRS, i] = 1.0
        for k in range(start[i], start[i + 1]):
            if nbr[k] > i:
                w[CHUNK_PAIRS, i] += 1.0
    for q in range(pairs.shape[0]):
        w[CHUNK_PAIRS, pairs[q, 0]] += 3.0
    for r in range(N_CHUNK_KINDS):
        split_weights(w[r], out[r])


def even_bounds(n: int, nt: int | None = None) -> np.ndarray:
    """Bounds of ``nt`` chunks of equal cell counts (``nt`` defaults to the threads numba runs now, at
    most n): for calls outside the step, which have no weights to share by."""
    if nt is None:
        import numba
        nt = numba.get_num_threads()
    nt = max(1, min(int(nt), max(int(n), 1)))
    return np.array([t * n // nt for t in range(nt + 1)], np.int64)
