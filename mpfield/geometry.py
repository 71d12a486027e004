"""The geometry of the initial tissue and of the boxes: one definition of each formula (MODEL §3, §6).

Lengths are in sites. The initial disc of radius ``r0`` and interface width ``lam`` is
phi(r) = 1/2 [1 - tanh((r - r0)/lam)]; :func:`disc_profile` evaluates it at one radius (``math.tanh``)
and :func:`disc_profile_array` on an array of radii (``np.tanh``): the same formula, kept as two
functions because the two tanh need not round alike, and every caller keeps the one it always used.
Box sides lie on the grid ``box_min + k step`` (k >= 0). Imports nothing from mpfield.
"""

from __future__ import annotations

import math

import numpy as np


def halo_width(n_smooth: int) -> int:
    """Halo width 2n+1 [sites] of the adhesion stencil S^n L S^n with n = ``n_smooth`` (MODEL §3)."""
    return 2 * n_smooth + 1


# ---- the initial disc (MODEL §6) ---------------------------------------------------------------
def disc_profile(r: float, r0: float, lam: float) -> float:
    """phi = 1/2 [1 - tanh((r - r0)/lam)] at one radius ``r`` [sites] (``math.tanh``)."""
    return 0.5 * (1.0 - math.tanh((r - r0) / lam))


def disc_profile_array(r: np.ndarray, r0: float, lam: float) -> np.ndarray:
    """phi = 1/2 [1 - tanh((r - r0)/lam)] at every radius of the array ``r`` [sites] (``np.tanh``)."""
    return 0.5 * (1.0 - np.tanh((r - r0) / lam))


def disc_radius_at(phi: float, r0: float, lam: float) -> float:
    """The radius [sites] where the disc has the value ``phi``: r0 + lam atanh(1 - 2 phi), the inverse of
    :func:`disc_profile`."""
    return r0 + lam * math.atanh(1.0 - 2.0 * phi)


def disc_area(r0: float, lam: float) -> float:
    """Area sum phi^2 [sites^2] of the initial disc (:func:`disc_profile`), as the integral of
    2 pi r phi^2 (within 1e-5 of the lattice sum for r0 = R/2 = 4, lam = 2)."""
    top = r0 + 20.0 * lam
    n = 4000
    h = top / n
    s = 0.0
    for k in range(n + 1):
        r = k * h
        p = disc_profile(r, r0, lam)
        s += (0.5 if k in (0, n) else 1.0) * r * p * p
    return 2.0 * math.pi * h * s


def disc_box_side(r0: float, lam: float, phi_border: float) -> int:
    """The smallest even box side [sites] whose border row, about side/2 - 1 from the disc's centre, lies
    where the disc is at or below ``phi_border``: 2 ceil(r + 1) with r = :func:`disc_radius_at`
    (``phi_border``) (side/2 - 3/2 at worst, as :func:`~mpfield.engine.boxes.origin_for_centre` rounds:
    then the border holds slightly more, e.g. 1.7e-5 against 2e-5 for R = 8, r0 = 4)."""
    r = disc_radius_at(phi_border, r0, lam)
    return 2 * math.ceil(r + 1)


# ---- the grid of box sides ---------------------------------------------------------------------
def largest_box_side(L: int, halo: int) -> int:
    """The largest box side [sites] along an axis of period ``L``: below the period and, with the
    adhesion halo on both sides, at most 2 L."""
    return min(L - 1, 2 * L - 2 * halo)


def grid_floor(top: int, box_min: int, step: int) -> int:
    """The largest side box_min + k step (k >= 0) at most ``top``; ``top`` itself when below box_min."""
    return box_min + max(0, (top - box_min)) // step * step if top >= box_min else top


def grid_ceil(need: float, box_min: int, step: int) -> int:
    """The smallest side box_min + k step (k >= 0) at least ``need``."""
    k = max(0, math.ceil((need - box_min) / step))
    return box_min + k * step
