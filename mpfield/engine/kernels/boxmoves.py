"""Box statistics and box moves (MODEL §5 step 5): each box's health statistics, its re-centring
(fixed boxes) or per-side resizing (adaptive boxes) as a move plan, the move itself, and the window
moments behind centres and areas.

A move ``plan`` is (n_cells, 4) int64: sites added (> 0) or removed (< 0) on the -x, +x, -y, +y
sides of each box, the SIDE_* codes 0, 1, 2, 3 (also those of the D_EDGE_SIDE column). The
statistics go to ``diag`` (n_cells, N_DIAG) float64, one row per cell, columns D_* of
:mod:`mpfield.engine.kernels`. Buffer and windows as in :mod:`mpfield.engine.kernels.fields`: every
loop over cells is a ``prange`` whose iterations write only their own cell's rows and slices, summing
over the window in a fixed serial order, with the loop index cast to int64 before any use.
"""

import math

import numpy as np
from numba import njit, prange

from . import D_AREA, D_BAD, D_CX, D_CY, D_EDGE, D_EDGE_SIDE, D_MASS, D_MAX, D_MIN, SIDE_MINUS_X, SIDE_MINUS_Y


# ---- box statistics, re-centring and resizing (MODEL §5 step 5) -------------------------------
@njit(cache=True)
def _box_stats(phi, shape, i, diag):
    """One pass over box i: diag[i] = (nonfinite count, min, max, area, border max, sum phi, centre x,
    centre y, side of the border max: 0 -x, 1 +x, 2 -y, 3 +y), centre in box coordinates."""
    sx, sy = shape[i, 0], shape[i, 1]
    lo, hi, ar, m0, mx, my = np.inf, -np.inf, 0.0, 0.0, 0.0, 0.0     # see stats_site
    for a in range(sx):
        ra = 0.0
        for b in range(sy):
            lo, hi, ar, ra, my = stats_site(phi[i, a, b], b, lo, hi, ar, ra, my)
        m0 += ra
        mx += a * ra
    box_stats_tail(phi, shape, i, diag, lo, hi, ar, m0, mx, my)


@njit(cache=True, inline="always")
def stats_site(p, b, lo, hi, ar, ra, my):
    """One site's part of the box statistics (phi = p in column b): min, max, sum phi^2, the row's sum
    of phi, sum b phi; a row then adds ``m0 += ra; mx += a ra``."""
    return min(lo, p), max(hi, p), ar + p * p, ra + p, my + b * p


@njit(cache=True)
def box_stats_tail(phi, shape, i, diag, lo, hi, ar, m0, mx, my):
    """The rest of :func:`_box_stats` from the sums of its pass over the box (min, max, sum phi^2,
    sum phi, sum a phi, sum b phi, accumulated in its order): the border maximum, the non-finite
    count and diag[i] (the Heun corrector accumulates the same sums as it writes phi)."""
    sx, sy = shape[i, 0], shape[i, 1]
    bad = 0
    edge = -np.inf
    side = 0
    for s in range(4):
        e = _side_max(phi, shape, i, s, 1, False)
        if e > edge:
            edge = e
            side = s
    if not (math.isfinite(ar) and math.isfinite(m0) and math.isfinite(mx) and math.isfinite(my)):
        for a in range(sx):
            for b in range(sy):
                if not math.isfinite(phi[i, a, b]):
                    bad += 1
    diag[i, D_BAD] = bad
    diag[i, D_MIN] = lo
    diag[i, D_MAX] = hi
    diag[i, D_AREA] = ar
    diag[i, D_EDGE] = edge
    diag[i, D_MASS] = m0
    diag[i, D_CX] = mx / m0 if m0 != 0.0 else np.nan
    diag[i, D_CY] = my / m0 if m0 != 0.0 else np.nan
    diag[i, D_EDGE_SIDE] = side


@njit(cache=True)
def _side_max(phi, shape, i, side, rows, absolute):
    """Largest phi (or |phi|) over the ``rows`` outermost rows of one side of box i (0 -x, 1 +x, 2 -y, 3 +y)."""
    sx, sy = shape[i, 0], shape[i, 1]
    m = -np.inf
    if side < SIDE_MINUS_Y:             # -x or +x
        rows = min(rows, sx)
        for r in range(rows):
            a = r if side == SIDE_MINUS_X else sx - 1 - r
            for b in range(sy):
                p = abs(phi[i, a, b]) if absolute else phi[i, a, b]
                m = max(m, p)
    else:
        rows = min(rows, sy)
        for a in range(sx):
            for r in range(rows):
                b = r if side == SIDE_MINUS_Y else sy - 1 - r
                p = abs(phi[i, a, b]) if absolute else phi[i, a, b]
                m = max(m, p)
    return m


@njit(cache=True, parallel=True)
def recentre_plan(phi, shape, diag, plan, stats_ready):
    """Fixed boxes: the re-centring shift of every box (MODEL §5 step 5) as a move ``plan``.

    Per axis, with ``c`` the phi-weighted centre in box coordinates, the box moves by
    ``s = floor(c - B/2 + 1/2)`` sites: ``plan[i] = (-sx, sx, -sy, sy)`` (sites added on the -x, +x,
    -y, +y sides; see :func:`apply_plan`). ``diag[i]`` gets the statistics of the box before the move
    (``stats_ready``: it already has them, from :func:`mpfield.engine.kernels.fields.heun_correct`).
    """
    n = phi.shape[0]
    for ii in prange(n):
        i = np.int64(ii)
        if not stats_ready:
            _box_stats(phi, shape, i, diag)
        sx = 0
        sy = 0
        if shape[i, 0] > 0 and diag[i, D_BAD] == 0 and diag[i, D_MASS] > 0.0:
            Bx, By = shape[i, 0], shape[i, 1]
            sx = int(math.floor(diag[i, D_CX] - Bx / 2 + 0.5))
            sy = int(math.floor(diag[i, D_CY] - By / 2 + 0.5))
            sx = max(-Bx, min(Bx, sx))
            sy = max(-By, min(By, sy))
        plan[i, 0] = -sx
        plan[i, 1] = sx
        plan[i, 2] = -sy
        plan[i, 3] = sy


@njit(cache=True, parallel=True)
def adapt_plan(phi, shape, limits, thresholds, diag, plan, stats_ready):
    """Adaptive boxes: per side, grow or shrink by ``step`` sites (MODEL §5 step 5), as a move ``plan``.

    limits : BoxLimits (ints); thresholds : BoxThresholds (floats), both of :mod:`mpfield.engine.kernels`.
    A side whose border row has phi > grow moves out by step (new sites 0) unless the box would pass
    its max; a side whose step + 1 outermost rows all have |phi| <= shrink moves in by step (dropping
    only such values) unless the box would fall below min (then the side with the smaller band goes
    first; ties: the lower side). A box at its largest size that must grow on one side moves by step
    instead when the other side's step outermost rows hold at most grow (they are dropped). ``plan[i] = (d-x, d+x, d-y, d+y)``: sites added (> 0) or removed
    (< 0) on each side. ``diag[i]`` gets the statistics of the box before the move, with D_EDGE the
    largest border value over the sides that do not grow (what the leak check judges).
    A removed cell (box 0 x 0) keeps its 0 x 0 box. Returns the largest new (sx, sy) over the cells
    (to size the buffer). ``stats_ready`` as in :func:`recentre_plan`.
    """
    n = phi.shape[0]
    smin, step = limits.min_side, limits.step
    grow, shrink = thresholds.grow, thresholds.shrink
    need = np.zeros((n, 2), np.int64)
    for ii in prange(n):
        i = np.int64(ii)
        if not stats_ready:
            _box_stats(phi, shape, i, diag)
        if shape[i, 0] == 0:          # a removed cell: its box stays 0 x 0
            for k in range(4):
                plan[i, k] = 0
            continue
        edge = -np.inf
        eside = 0
        for ax in range(2):
            s = shape[i, ax]
            smax = limits.max_x if ax == 0 else limits.max_y
            lo, hi = 2 * ax, 2 * ax + 1
            d_lo = 0
            d_hi = 0
            if diag[i, D_BAD] == 0:
                b_lo = _side_max(phi, shape, i, lo, 1, False)
                b_hi = _side_max(phi, shape, i, hi, 1, False)
                g_lo = b_lo > grow
                g_hi = b_hi > grow
                k_lo = (not g_lo) and _side_max(phi, shape, i, lo, step + 1, True) <= shrink
                k_hi = (not g_hi) and _side_max(phi, shape, i, hi, step + 1, True) <= shrink
                if k_lo and k_hi and s - 2 * step < smin:
                    if _side_max(phi, shape, i, hi, step + 1, True) < _side_max(phi, shape, i, lo, step + 1, True):
                        k_lo = False
                    else:
                        k_hi = False
                if k_lo and s - step < smin:
                    k_lo = False
                if k_hi and s - step < smin:
                    k_hi = False
                s2 = s - step * (int(k_lo) + int(k_hi))
                if g_lo and g_hi and s2 + 2 * step > smax:
                    if b_hi > b_lo:
                        g_lo = False
                    else:
                        g_hi = False
                # at the largest size a box that must grow on one side moves instead, by dropping the
                # step outermost rows of the other side when they hold at most box.grow
                t_lo = False
                t_hi = False
                if g_lo and not g_hi and s2 + step > smax and not k_hi:
                    t_lo = _side_max(phi, shape, i, hi, step, True) <= grow
                if g_hi and not g_lo and s2 + step > smax and not k_lo:
                    t_hi = _side_max(phi, shape, i, lo, step, True) <= grow
                if g_lo and s2 + step > smax:
                    g_lo = False
                if g_hi and s2 + step > smax:
                    g_hi = False
                d_lo = step * (int(g_lo) - int(k_lo))
                d_hi = step * (int(g_hi) - int(k_hi))
                if t_lo:
                    d_lo = step
                    d_hi = -step
                    g_lo = True
                if t_hi:
                    d_lo = -step
                    d_hi = step
                    g_hi = True
                if not g_lo and b_lo > edge:
                    edge = b_lo
                    eside = lo
                if not g_hi and b_hi > edge:
                    edge = b_hi
                    eside = hi
            plan[i, lo] = d_lo
            plan[i, hi] = d_hi
            need[i, ax] = s + d_lo + d_hi
        if diag[i, D_BAD] == 0:
            diag[i, D_EDGE] = edge
            diag[i, D_EDGE_SIDE] = eside
    mx = 0
    my = 0
    for i in range(n):
        mx = max(mx, need[i, 0])
        my = max(my, need[i, 1])
    return mx, my


@njit(cache=True, inline="always")
def _move_axis0(f, i, d, s_old, s_new, ny):
    """Rows of slice i: new[a] = old[a - d] for a in [0, s_new) (0 off the old window); rows of the
    old window beyond s_new cleared."""
    if d > 0:
        for a in range(s_new - 1, -1, -1):
            src = a - d
            for b in range(ny):
                f[i, a, b] = f[i, src, b] if 0 <= src < s_old else 0.0
    else:
        for a in range(s_new):
            src = a - d
            for b in range(ny):
                f[i, a, b] = f[i, src, b] if 0 <= src < s_old else 0.0
    for a in range(s_new, s_old):
        for b in range(ny):
            f[i, a, b] = 0.0


@njit(cache=True, inline="always")
def _move_axis1(f, i, d, s_old, s_new, nx):
    """Columns of slice i, as :func:`_move_axis0` along y."""
    for a in range(nx):
        if d > 0:
            for b in range(s_new - 1, -1, -1):
                src = b - d
                f[i, a, b] = f[i, a, src] if 0 <= src < s_old else 0.0
        else:
            for b in range(s_new):
                src = b - d
                f[i, a, b] = f[i, a, src] if 0 <= src < s_old else 0.0
        for b in range(s_new, s_old):
            f[i, a, b] = 0.0


@njit(cache=True, parallel=True)
def apply_plan(phi, origin, shape, plan, diag):
    """Move every box by its ``plan`` (sites added on the -x, +x, -y, +y sides; negative: removed).

    Values move with their lattice sites, nothing is interpolated, new sites are 0 and dropped sites
    are cleared, so the buffer stays zero outside every window. ``origin`` and ``shape`` are updated
    in place (the caller has made the buffer large enough). Afterwards ``diag[i]`` holds the
    statistics of the moved box, with D_EDGE the larger of the border value before the move (as the
    plan left it) and after it. Returns the number of boxes that moved or changed size.
    """
    n = phi.shape[0]
    moved = np.zeros(n, np.int64)
    for ii in prange(n):
        i = np.int64(ii)
        dxl, dxh, dyl, dyh = plan[i, 0], plan[i, 1], plan[i, 2], plan[i, 3]
        if dxl == 0 and dxh == 0 and dyl == 0 and dyh == 0:
            continue
        moved[i] = 1
        sx, sy = shape[i, 0], shape[i, 1]
        nsx = sx + dxl + dxh
        nsy = sy + dyl + dyh
        edge_before = diag[i, D_EDGE]
        side_before = diag[i, D_EDGE_SIDE]
        _move_axis0(phi, i, dxl, sx, nsx, sy)
        _move_axis1(phi, i, dyl, sy, nsy, nsx)
        origin[i, 0] -= dxl
        origin[i, 1] -= dyl
        shape[i, 0] = nsx
        shape[i, 1] = nsy
        _box_stats(phi, shape, i, diag)
        if edge_before >= diag[i, D_EDGE]:
            diag[i, D_EDGE] = edge_before
            diag[i, D_EDGE_SIDE] = side_before
    total = 0
    for i in range(n):
        total += moved[i]
    return total


@njit(cache=True, parallel=True)
def box_moments(phi, shape, out):
    """Per cell, over its window: out[i] = (sum phi, sum a phi, sum b phi, sum phi^2), in a fixed order."""
    n = phi.shape[0]
    for ii in prange(n):
        i = np.int64(ii)
        m0 = 0.0
        mx = 0.0
        my = 0.0
        ar = 0.0
        for a in range(shape[i, 0]):
            ra = 0.0
            for b in range(shape[i, 1]):
                p = phi[i, a, b]
                ra += p
                my += b * p
                ar += p * p
            m0 += ra
            mx += a * ra
        out[i, 0] = m0
        out[i, 1] = mx
        out[i, 2] = my
        out[i, 3] = ar
