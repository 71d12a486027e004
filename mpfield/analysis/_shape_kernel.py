"""The marching-squares kernel of :mod:`mpfield.analysis.shape` (numba).

Kept apart so that ``import mpfield.analysis`` loads no numba: :func:`mpfield.analysis.shape.box_perimeter_area`
imports this module on its first call. Functions on plain arrays, no module state.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["boxes_perimeter_area"]


@njit(cache=True)
def _at(phi, i, sx, sy, a, b):
    """phi[i, a, b] inside cell i's window, 0 outside it (the ring of zeros)."""
    if a < 0 or b < 0 or a >= sx or b >= sy:
        return 0.0
    return phi[i, a, b]


@njit(cache=True)
def _corner_cut(l1, l2):
    """Area and hypotenuse of the right triangle with legs l1, l2 at a square's corner."""
    return 0.5 * l1 * l2, math.sqrt(l1 * l1 + l2 * l2)


@njit(cache=True)
def boxes_perimeter_area(phi, shape, level, perimeter, area):
    """Marching squares over each cell's box window (see :mod:`mpfield.analysis.shape`).

    phi (n, Mx, My) float64; shape (n, 2) int64 windows (sx <= Mx, sy <= My); level float;
    writes perimeter (n,) and area (n,) float64 [sites, sites²].
    """
    # corners of the unit square, counter-clockwise: (0,0), (1,0), (1,1), (0,1)
    cx = np.array([0.0, 1.0, 1.0, 0.0])
    cy = np.array([0.0, 0.0, 1.0, 1.0])
    v = np.empty(4)
    t = np.empty(4)            # crossing on edge k (corner k -> k+1), as a fraction from corner k
    px = np.empty(8)
    py = np.empty(8)
    for i in range(phi.shape[0]):
        sx, sy = shape[i, 0], shape[i, 1]
        per = 0.0
        ar = 0.0
        for a in range(-1, sx):
            for b in range(-1, sy):
                v[0] = _at(phi, i, sx, sy, a, b)
                v[1] = _at(phi, i, sx, sy, a + 1, b)
                v[2] = _at(phi, i, sx, sy, a + 1, b + 1)
                v[3] = _at(phi, i, sx, sy, a, b + 1)
                n_up = 0
                for k in range(4):
                    if v[k] > level:
                        n_up += 1
                if n_up == 0:
                    continue
                if n_up == 4:
                    ar += 1.0
                    continue
                n_cross = 0
                for k in range(4):
                    k1 = (k + 1) % 4
                    if (v[k] > level) != (v[k1] > level):
                        t[k] = (level - v[k]) / (v[k1] - v[k])
                        n_cross += 1
                    else:
                        t[k] = -1.0
                saddle = n_up == 2 and (v[0] > level) == (v[2] > level)
                if saddle:
                    joined = 0.25 * (v[0] + v[1] + v[2] + v[3]) > level
                    # the contour cuts off the corners below the level (upper corners joined) or
                    # the corners above it (upper corners separate); legs t[k] and 1 - t[k-1]
                    cut = 0.0
                    for k in range(4):
                        if (v[k] > level) != joined:
                            c_area, c_len = _corner_cut(t[k], 1.0 - t[(k + 3) % 4])
                            cut += c_area
                            per += c_len
                    ar += (1.0 - cut) if joined else cut
                    continue
                # one connected region: walk the square's boundary counter-clockwise, keeping the
                # corners above the level and the crossings; two crossings = one segment
                m = 0
                q0x = q0y = q1x = q1y = 0.0
                seen = 0
                for k in range(4):
                    if v[k] > level:
                        px[m] = cx[k]
                        py[m] = cy[k]
                        m += 1
                    if t[k] >= 0.0:
                        k1 = (k + 1) % 4
                        x = cx[k] + t[k] * (cx[k1] - cx[k])
                        y = cy[k] + t[k] * (cy[k1] - cy[k])
                        px[m] = x
                        py[m] = y
                        m += 1
                        if seen == 0:
                            q0x, q0y = x, y
                        else:
                            q1x, q1y = x, y
                        seen += 1
                per += math.sqrt((q1x - q0x) ** 2 + (q1y - q0y) ** 2)
                s = 0.0
                for j in range(m):
                    j1 = (j + 1) % m
                    s += px[j] * py[j1] - px[j1] * py[j]
                ar += 0.5 * s
        perimeter[i] = per
        area[i] = ar
