"""Per-cell field kernels: adhesion field b(phi), neighbour sums, chemical potential, RHS, energy.

All arrays are x-major. ``phi`` is ``(n_cells, B, B)``; the field is zero outside its box, so
stencils see 0 beyond the border. Work arrays on the extended box (halo ``h = 2n+1``) are
``(n_cells, Be, Be)`` with ``Be = B + 2h``; extended index ``a`` is box index ``a - h``.
Every loop over cells is a ``prange``; each iteration writes only its own cell's slices and sums
in a fixed serial order, so results do not depend on the number of threads.
"""

import math

import numpy as np
from numba import njit, prange

from . import AREA0, CAP, FORM, GAMMA, HALO, J0, KAPPA, LAM, MU, NSMOOTH, VELOCITY, XI


@njit(cache=True, inline="always")
def adhesion_b(p, form, c):
    """b(phi) of MODEL §2: regularised (0), squared (1) or linear (2)."""
    if form == 0:
        if p <= 0.0:
            return 0.0
        if p <= 1.0:
            return p * p
        e = p - 1.0
        if e <= c:
            return 1.0 + 2.0 * e - e * e / c
        return 1.0 + c
    if form == 1:
        return p * p
    return p


@njit(cache=True, inline="always")
def adhesion_db(p, form, c):
    """b'(phi), continuous for every form."""
    if form == 0:
        if p <= 0.0:
            return 0.0
        if p <= 1.0:
            return 2.0 * p
        e = p - 1.0
        if e <= c:
            return 2.0 - 2.0 * e / c
        return 0.0
    if form == 1:
        return 2.0 * p
    return 1.0


@njit(cache=True, parallel=True)
def prepare(phi, params, u, area):
    """u = b(phi) on every box and A_i = sum phi_i^2 (serial sum per cell).

    phi, u : (n_cells, B, B) float64; area : (n_cells,) float64.
    """
    n, B, _ = phi.shape
    form = int(params[FORM])
    c = params[CAP]
    for i in prange(n):
        s = 0.0
        for a in range(B):
            for b in range(B):
                p = phi[i, a, b]
                s += p * p
                u[i, a, b] = adhesion_b(p, form, c)
        area[i] = s


@njit(cache=True)
def _gather(i, phi, u, start, nbr, eomega, xp, nxp, yp, nyp, h, P2, Y):
    """P2_i = sum_{j != i} phi_j^2 on i's box; Y_i = sum_j omega_ij b(phi_j) on i's extended box.

    Returns True when some omega of cell i is nonzero (Y_i is needed).
    """
    B = phi.shape[1]
    Be = Y.shape[1]
    for a in range(B):
        for b in range(B):
            P2[i, a, b] = 0.0
    need_y = False
    for k in range(start[i], start[i + 1]):
        if eomega[k] != 0.0:
            need_y = True
    if need_y:
        for a in range(Be):
            for b in range(Be):
                Y[i, a, b] = 0.0
    for k in range(start[i], start[i + 1]):
        j = nbr[k]
        w = eomega[k]
        for px in range(nxp[k]):
            a0 = xp[k, px, 0]
            a1 = xp[k, px, 1]
            oa = xp[k, px, 2]
            for py in range(nyp[k]):
                b0 = yp[k, py, 0]
                b1 = yp[k, py, 1]
                ob = yp[k, py, 2]
                if w != 0.0:
                    for a in range(a0, a1):
                        for b in range(b0, b1):
                            Y[i, a, b] += w * u[j, a + oa, b + ob]
                # inner part: i's own box
                ia0 = max(a0, h)
                ia1 = min(a1, h + B)
                ib0 = max(b0, h)
                ib1 = min(b1, h + B)
                for a in range(ia0, ia1):
                    for b in range(ib0, ib1):
                        q = phi[j, a + oa, b + ob]
                        P2[i, a - h, b - h] += q * q
    return need_y


@njit(cache=True)
def _smooth_lap_smooth(i, n, Y, T):
    """T_i <- S^n L S^n Y_i, valid on the inner box [h, Be - h) with h = 2n + 1 (Y_i is clobbered)."""
    Be = Y.shape[1]
    for k in range(1, n + 1):
        for a in range(k, Be - k):
            for b in range(k - 1, Be - k + 1):
                T[i, a, b] = 0.25 * (Y[i, a - 1, b] + 2.0 * Y[i, a, b] + Y[i, a + 1, b])
        for a in range(k, Be - k):
            for b in range(k, Be - k):
                Y[i, a, b] = 0.25 * (T[i, a, b - 1] + 2.0 * T[i, a, b] + T[i, a, b + 1])
    m = n + 1
    for a in range(m, Be - m):
        for b in range(m, Be - m):
            T[i, a, b] = (Y[i, a - 1, b] + Y[i, a + 1, b] + Y[i, a, b - 1] + Y[i, a, b + 1]
                          - 4.0 * Y[i, a, b])
    for k in range(n + 2, 2 * n + 2):
        for a in range(k, Be - k):
            for b in range(k - 1, Be - k + 1):
                Y[i, a, b] = 0.25 * (T[i, a - 1, b] + 2.0 * T[i, a, b] + T[i, a + 1, b])
        for a in range(k, Be - k):
            for b in range(k, Be - k):
                T[i, a, b] = 0.25 * (Y[i, a, b - 1] + 2.0 * Y[i, a, b] + Y[i, a, b + 1])


@njit(cache=True)
def _interactions(i, phi, u, start, nbr, eomega, xp, nxp, yp, nyp, params, P2, Y, T):
    """Fill P2_i and, when needed, T_i = S^n L S^n Y_i. Returns whether T_i holds the adhesion."""
    h = int(params[HALO])
    need_y = _gather(i, phi, u, start, nbr, eomega, xp, nxp, yp, nyp, h, P2, Y)
    if need_y:
        _smooth_lap_smooth(i, int(params[NSMOOTH]), Y, T)
    return need_y


@njit(cache=True)
def _mu_cell(i, phi, area, params, P2, T, need_y, mu):
    """mu_i on cell i's box (MODEL §3); T_i holds S^n L S^n Y_i when need_y."""
    n, B, _ = phi.shape
    gamma = params[GAMMA]
    lam = params[LAM]
    a0 = params[AREA0]
    form = int(params[FORM])
    c = params[CAP]
    h = int(params[HALO])
    c_bulk = gamma / lam * 8.0
    c_lap = 2.0 * gamma * lam
    c_area = 4.0 * params[MU] / a0 * (1.0 - area[i] / a0)
    c_rep = 4.0 * params[KAPPA] / lam
    c_adh = 2.0 * lam
    for a in range(B):
        for b in range(B):
            p = phi[i, a, b]
            lap = -4.0 * p
            if a > 0:
                lap += phi[i, a - 1, b]
            if a < B - 1:
                lap += phi[i, a + 1, b]
            if b > 0:
                lap += phi[i, a, b - 1]
            if b < B - 1:
                lap += phi[i, a, b + 1]
            m = (c_bulk * p * (1.0 - p) * (1.0 - 2.0 * p) - c_lap * lap - c_area * p
                 + c_rep * p * P2[i, a, b])
            if need_y:
                m -= c_adh * adhesion_db(p, form, c) * T[i, a + h, b + h]
            mu[i, a, b] = m


@njit(cache=True, inline="always")
def _grad(phi, i, a, b, B):
    """Central difference of phi_i at box site (a, b), zero outside the box."""
    xp = phi[i, a + 1, b] if a < B - 1 else 0.0
    xm = phi[i, a - 1, b] if a > 0 else 0.0
    yp = phi[i, a, b + 1] if b < B - 1 else 0.0
    ym = phi[i, a, b - 1] if b > 0 else 0.0
    return 0.5 * (xp - xm), 0.5 * (yp - ym)


@njit(cache=True, parallel=True)
def rhs(phi, u, area, start, nbr, eomega, xp, nxp, yp, nyp, params, P2, Y, T, mu, out):
    """RHS = -J0 mu - v . grad phi for every cell (MODEL §3), plus mu itself.

    Parameters
    ----------
    phi, u : (n_cells, B, B) float64, fields and b(phi) (from :func:`prepare`).
    area : (n_cells,) float64, A_i.
    start, nbr, eomega, xp, nxp, yp, nyp : directed interaction edges (CSR by cell, see
        ``boxmaps.interaction_edges``) and omega_ij of each edge (0 if (i, j) not in P_i).
    params : (N_PARAMS,) float64.
    P2, mu, out : (n_cells, B, B) float64 work / outputs; Y, T : (n_cells, Be, Be) work.
    """
    n, B, _ = phi.shape
    J0v = params[J0]
    inv_xi = 1.0 / params[XI]
    cell_mode = int(params[VELOCITY]) == 1
    for i in prange(n):
        need_y = _interactions(i, phi, u, start, nbr, eomega, xp, nxp, yp, nyp, params, P2, Y, T)
        _mu_cell(i, phi, area, params, P2, T, need_y, mu)
        if cell_mode:
            vx = 0.0
            vy = 0.0
            for a in range(B):
                for b in range(B):
                    gx, gy = _grad(phi, i, a, b, B)
                    vx += mu[i, a, b] * gx
                    vy += mu[i, a, b] * gy
            vx *= inv_xi
            vy *= inv_xi
            for a in range(B):
                for b in range(B):
                    gx, gy = _grad(phi, i, a, b, B)
                    out[i, a, b] = -J0v * mu[i, a, b] - (vx * gx + vy * gy)
        else:
            for a in range(B):
                for b in range(B):
                    gx, gy = _grad(phi, i, a, b, B)
                    m = mu[i, a, b]
                    out[i, a, b] = -J0v * m - m * (gx * gx + gy * gy) * inv_xi


@njit(cache=True, parallel=True)
def chemical_potential(phi, u, area, start, nbr, eomega, xp, nxp, yp, nyp, params, P2, Y, T, mu):
    """mu_i = dF/dphi_i on every box (MODEL §3); arguments as in :func:`rhs`."""
    n = phi.shape[0]
    for i in prange(n):
        need_y = _interactions(i, phi, u, start, nbr, eomega, xp, nxp, yp, nyp, params, P2, Y, T)
        _mu_cell(i, phi, area, params, P2, T, need_y, mu)


@njit(cache=True, parallel=True)
def energy_terms(phi, u, area, start, nbr, eomega, xp, nxp, yp, nyp, params, P2, Y, T, out):
    """Per-cell free-energy terms (MODEL §2) into out (n_cells, 4): ch, area, rep, adh.

    F_CH counts every lattice bond touching the box (forward differences with phi = 0 outside);
    F_rep_i = (kappa/lam) sum phi_i^2 P2_i (ordered pairs); F_adh_i = -lam sum u_i S^nLS^n Y_i,
    which equals lam sum_j omega_ij sum_x D(S^n u_i).D(S^n u_j) by summation by parts.
    """
    n, B, _ = phi.shape
    gamma = params[GAMMA]
    lam = params[LAM]
    a0 = params[AREA0]
    h = int(params[HALO])
    for i in prange(n):
        need_y = _interactions(i, phi, u, start, nbr, eomega, xp, nxp, yp, nyp, params, P2, Y, T)
        bulk = 0.0
        grad = 0.0
        rep = 0.0
        adh = 0.0
        for a in range(-1, B):
            for b in range(-1, B):
                p = phi[i, a, b] if (a >= 0 and b >= 0) else 0.0
                if b >= 0:
                    px = phi[i, a + 1, b] if a + 1 < B else 0.0
                    grad += (px - p) * (px - p)
                if a >= 0:
                    py = phi[i, a, b + 1] if b + 1 < B else 0.0
                    grad += (py - p) * (py - p)
                if a >= 0 and b >= 0:
                    bulk += 4.0 * p * p * (1.0 - p) * (1.0 - p)
                    rep += p * p * P2[i, a, b]
                    if need_y:
                        adh += u[i, a, b] * T[i, a + h, b + h]
        out[i, 0] = gamma / lam * (bulk + lam * lam * grad)
        d = 1.0 - area[i] / a0
        out[i, 1] = params[MU] * d * d
        out[i, 2] = params[KAPPA] / lam * rep
        out[i, 3] = -lam * adh


@njit(cache=True, parallel=True)
def pair_overlaps(phi, start, nbr, xp, nxp, yp, nyp, h, out):
    """n_ij = sum_x phi_i phi_j for every directed edge with j > i (others set to 0).

    out : (n_edges,) float64.
    """
    n, B, _ = phi.shape
    for i in prange(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            s = 0.0
            if j > i:
                for px in range(nxp[k]):
                    a0 = max(xp[k, px, 0], h)
                    a1 = min(xp[k, px, 1], h + B)
                    oa = xp[k, px, 2]
                    for py in range(nyp[k]):
                        b0 = max(yp[k, py, 0], h)
                        b1 = min(yp[k, py, 1], h + B)
                        ob = yp[k, py, 2]
                        for a in range(a0, a1):
                            for b in range(b0, b1):
                                s += phi[i, a - h, b - h] * phi[j, a + oa, b + ob]
            out[k] = s


@njit(cache=True, parallel=True)
def heun_predict(phi, k1, w, dt, out):
    """out = phi + dt k1 + w (w may be an empty array: no noise)."""
    n, B, _ = phi.shape
    noise = w.shape[0] == n
    for i in prange(n):
        for a in range(B):
            for b in range(B):
                v = phi[i, a, b] + dt * k1[i, a, b]
                if noise:
                    v += w[i, a, b]
                out[i, a, b] = v


@njit(cache=True, parallel=True)
def heun_correct(phi, k1, k2, w, dt):
    """phi <- phi + dt (k1 + k2)/2 + w, in place."""
    n, B, _ = phi.shape
    noise = w.shape[0] == n
    half = 0.5 * dt
    for i in prange(n):
        for a in range(B):
            for b in range(B):
                v = phi[i, a, b] + half * (k1[i, a, b] + k2[i, a, b])
                if noise:
                    v += w[i, a, b]
                phi[i, a, b] = v


@njit(cache=True, parallel=True)
def interface_noise(phi, zeta, amp, out):
    """out = amp g(phi) zeta with g = 4 c (1 - c), c = clip(phi, 0, 1) (MODEL §3)."""
    n, B, _ = phi.shape
    for i in prange(n):
        for a in range(B):
            for b in range(B):
                c = min(max(phi[i, a, b], 0.0), 1.0)
                out[i, a, b] = amp * 4.0 * c * (1.0 - c) * zeta[i, a, b]


@njit(cache=True, inline="always")
def _shift_axis0(f, i, s, B):
    if s > 0:
        for a in range(B):
            for b in range(B):
                f[i, a, b] = f[i, a + s, b] if a + s < B else 0.0
    elif s < 0:
        for a in range(B - 1, -1, -1):
            for b in range(B):
                f[i, a, b] = f[i, a + s, b] if a + s >= 0 else 0.0


@njit(cache=True, inline="always")
def _shift_axis1(f, i, s, B):
    if s > 0:
        for a in range(B):
            for b in range(B):
                f[i, a, b] = f[i, a, b + s] if b + s < B else 0.0
    elif s < 0:
        for a in range(B):
            for b in range(B - 1, -1, -1):
                f[i, a, b] = f[i, a, b + s] if b + s >= 0 else 0.0


@njit(cache=True, parallel=True)
def recentre(phi, shift, diag):
    """Re-centre every box on its cell's centre of mass by whole-site shifts (MODEL §5 step 5).

    Per axis, with ``c`` the phi-weighted centre in box coordinates, the box moves by
    ``s = floor(c - B/2 + 1/2)`` sites (values move, new sites are 0). The caller adds ``shift``
    to the origins. Afterwards ``diag[i]`` = (nonfinite count, min, max, area, border max,
    sum phi, centre x, centre y) of the shifted box, centre in box coordinates.

    phi : (n_cells, B, B) float64, modified in place; shift : (n_cells, 2) int64 out;
    diag : (n_cells, 8) float64 out.
    """
    n, B, _ = phi.shape
    for i in prange(n):
        m0 = 0.0
        mx = 0.0
        my = 0.0
        bad = 0
        for a in range(B):
            for b in range(B):
                p = phi[i, a, b]
                if not math.isfinite(p):
                    bad += 1
                m0 += p
                mx += a * p
                my += b * p
        sx = 0
        sy = 0
        if bad == 0 and m0 > 0.0:
            sx = int(math.floor(mx / m0 - B / 2 + 0.5))
            sy = int(math.floor(my / m0 - B / 2 + 0.5))
            sx = max(-B, min(B, sx))
            sy = max(-B, min(B, sy))
            _shift_axis0(phi, i, sx, B)
            _shift_axis1(phi, i, sy, B)
        shift[i, 0] = sx
        shift[i, 1] = sy
        lo = np.inf
        hi = -np.inf
        ar = 0.0
        edge = 0.0
        m0 = 0.0
        mx = 0.0
        my = 0.0
        for a in range(B):
            for b in range(B):
                p = phi[i, a, b]
                lo = min(lo, p)
                hi = max(hi, p)
                ar += p * p
                m0 += p
                mx += a * p
                my += b * p
                if a == 0 or b == 0 or a == B - 1 or b == B - 1:
                    edge = max(edge, p)
        diag[i, 0] = bad
        diag[i, 1] = lo
        diag[i, 2] = hi
        diag[i, 3] = ar
        diag[i, 4] = edge
        diag[i, 5] = m0
        diag[i, 6] = mx / m0 if m0 != 0.0 else np.nan
        diag[i, 7] = my / m0 if m0 != 0.0 else np.nan
