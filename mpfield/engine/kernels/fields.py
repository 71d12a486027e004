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


@njit(cache=True, parallel=True)
def scatter_squares(phi, origin, Lx, Ly, out):
    """out(x) = sum_j phi_j(x)^2 on the full lattice (Lx, Ly), cells added in index order.

    Parallel over lattice rows x: each row is written by one thread only, so the sum order (cell
    order) does not depend on the number of threads. phi : (n_cells, B, B); origin : (n_cells, 2).
    """
    n, B, _ = phi.shape
    for x in prange(Lx):
        for y in range(Ly):
            out[x, y] = 0.0
        for i in range(n):
            a = (x - origin[i, 0]) % Lx
            if a >= B:
                continue
            oy = origin[i, 1] % Ly
            n1 = min(B, Ly - oy)
            for b in range(n1):
                q = phi[i, a, b]
                out[x, oy + b] += q * q
            for b in range(n1, B):
                q = phi[i, a, b]
                out[x, b - n1] += q * q


@njit(cache=True)
def _others_squared(i, phi, origin, sum2, P2):
    """P2_i = sum_{j != i} phi_j^2 on cell i's box, from the lattice sum of squares."""
    B = phi.shape[1]
    Lx, Ly = sum2.shape
    ox = origin[i, 0] % Lx
    oy = origin[i, 1] % Ly
    n1 = min(B, Ly - oy)
    for a in range(B):
        gx = (ox + a) % Lx
        for b in range(n1):
            q = phi[i, a, b]
            P2[i, a, b] = sum2[gx, oy + b] - q * q
        for b in range(n1, B):
            q = phi[i, a, b]
            P2[i, a, b] = sum2[gx, b - n1] - q * q


@njit(cache=True)
def _gather_y(i, u, pstart, pnbr, pomega, xp, nxp, yp, nyp, Y):
    """Y_i = sum_{j in P_i} omega_ij b(phi_j) on cell i's extended box. False if P_i is empty."""
    if pstart[i + 1] == pstart[i]:
        return False
    Be = Y.shape[1]
    for a in range(Be):
        for b in range(Be):
            Y[i, a, b] = 0.0
    for k in range(pstart[i], pstart[i + 1]):
        j = pnbr[k]
        w = pomega[k]
        for px in range(nxp[k]):
            a0 = xp[k, px, 0]
            a1 = xp[k, px, 1]
            oa = xp[k, px, 2]
            for py in range(nyp[k]):
                b0 = yp[k, py, 0]
                b1 = yp[k, py, 1]
                ob = yp[k, py, 2]
                for a in range(a0, a1):
                    for b in range(b0, b1):
                        Y[i, a, b] += w * u[j, a + oa, b + ob]
    return True


@njit(cache=True)
def _smooth_lap_smooth(i, n, Y, T):
    """T_i <- S^n L S^n Y_i, exact on the inner box [h, Be - h) with h = 2n + 1 (Y_i is clobbered).

    Every pass is computed on [1, Be - 1) (constant loop starts vectorise); the values in the
    outer ring that each pass leaves stale only reach sites outside the inner box.
    """
    Be = Y.shape[1]
    for k in range(n):
        for a in range(1, Be - 1):
            for b in range(Be):
                T[i, a, b] = 0.25 * (Y[i, a - 1, b] + 2.0 * Y[i, a, b] + Y[i, a + 1, b])
        for a in range(Be):
            for b in range(1, Be - 1):
                Y[i, a, b] = 0.25 * (T[i, a, b - 1] + 2.0 * T[i, a, b] + T[i, a, b + 1])
    for a in range(1, Be - 1):
        for b in range(1, Be - 1):
            T[i, a, b] = (Y[i, a - 1, b] + Y[i, a + 1, b] + Y[i, a, b - 1] + Y[i, a, b + 1]
                          - 4.0 * Y[i, a, b])
    for k in range(n):
        for a in range(1, Be - 1):
            for b in range(Be):
                Y[i, a, b] = 0.25 * (T[i, a - 1, b] + 2.0 * T[i, a, b] + T[i, a + 1, b])
        for a in range(Be):
            for b in range(1, Be - 1):
                T[i, a, b] = 0.25 * (Y[i, a, b - 1] + 2.0 * Y[i, a, b] + Y[i, a, b + 1])


@njit(cache=True)
def _interactions(i, phi, u, origin, sum2, pstart, pnbr, pomega, xp, nxp, yp, nyp, params, P2, Y, T, pad):
    """Per cell: padded copy of phi_i, P2_i, and T_i = S^n L S^n Y_i when P_i is not empty."""
    B = phi.shape[1]
    for a in range(B):
        for b in range(B):
            pad[i, a + 1, b + 1] = phi[i, a, b]
    _others_squared(i, phi, origin, sum2, P2)
    need_y = _gather_y(i, u, pstart, pnbr, pomega, xp, nxp, yp, nyp, Y)
    if need_y:
        _smooth_lap_smooth(i, int(params[NSMOOTH]), Y, T)
    return need_y


@njit(cache=True)
def _mu_cell(i, pad, area, params, P2, T, need_y, mu):
    """mu_i on cell i's box (MODEL §3) from the zero-padded field; T_i holds S^nLS^n Y_i if need_y."""
    B = mu.shape[1]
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
            p = pad[i, a + 1, b + 1]
            lap = (pad[i, a, b + 1] + pad[i, a + 2, b + 1] + pad[i, a + 1, b] + pad[i, a + 1, b + 2]
                   - 4.0 * p)
            mu[i, a, b] = (c_bulk * p * (1.0 - p) * (1.0 - 2.0 * p) - c_lap * lap - c_area * p
                           + c_rep * p * P2[i, a, b])
    if need_y:
        for a in range(B):
            for b in range(B):
                p = pad[i, a + 1, b + 1]
                mu[i, a, b] -= c_adh * adhesion_db(p, form, c) * T[i, a + h, b + h]


@njit(cache=True, parallel=True)
def rhs(phi, u, area, origin, sum2, pedges, params, work, mu, out):
    """RHS = -J0 mu - v . grad phi for every cell (MODEL §3), plus mu itself.

    Parameters
    ----------
    phi, u : (n_cells, B, B) float64, fields and b(phi) (from :func:`prepare`).
    area : (n_cells,) float64, A_i.  origin : (n_cells, 2) int64.
    sum2 : (Lx, Ly) float64, sum_j phi_j^2 (from :func:`scatter_squares`).
    pedges : tuple (start, nbr, omega, xp, nxp, yp, nyp) of the adhesion partner edges (CSR by
        cell, omega_ij != 0; see ``boxmaps.interaction_edges``).
    params : (N_PARAMS,) float64.
    work : tuple (P2, Y, T, pad) of work arrays (n_cells, B, B), (n_cells, Be, Be) x 2,
        (n_cells, B + 2, B + 2) whose outer ring stays 0.
    mu, out : (n_cells, B, B) float64 outputs.
    """
    n, B, _ = phi.shape
    pstart, pnbr, pomega, xp, nxp, yp, nyp = pedges
    P2, Y, T, pad = work
    J0v = params[J0]
    inv_xi = 1.0 / params[XI]
    cell_mode = int(params[VELOCITY]) == 1
    for i in prange(n):
        need_y = _interactions(i, phi, u, origin, sum2, pstart, pnbr, pomega, xp, nxp, yp, nyp,
                               params, P2, Y, T, pad)
        _mu_cell(i, pad, area, params, P2, T, need_y, mu)
        if cell_mode:
            vx = 0.0
            vy = 0.0
            for a in range(B):
                for b in range(B):
                    gx = 0.5 * (pad[i, a + 2, b + 1] - pad[i, a, b + 1])
                    gy = 0.5 * (pad[i, a + 1, b + 2] - pad[i, a + 1, b])
                    vx += mu[i, a, b] * gx
                    vy += mu[i, a, b] * gy
            vx *= inv_xi
            vy *= inv_xi
            for a in range(B):
                for b in range(B):
                    gx = 0.5 * (pad[i, a + 2, b + 1] - pad[i, a, b + 1])
                    gy = 0.5 * (pad[i, a + 1, b + 2] - pad[i, a + 1, b])
                    out[i, a, b] = -J0v * mu[i, a, b] - (vx * gx + vy * gy)
        else:
            for a in range(B):
                for b in range(B):
                    gx = 0.5 * (pad[i, a + 2, b + 1] - pad[i, a, b + 1])
                    gy = 0.5 * (pad[i, a + 1, b + 2] - pad[i, a + 1, b])
                    m = mu[i, a, b]
                    out[i, a, b] = -J0v * m - m * (gx * gx + gy * gy) * inv_xi


@njit(cache=True, parallel=True)
def chemical_potential(phi, u, area, origin, sum2, pedges, params, work, mu):
    """mu_i = dF/dphi_i on every box (MODEL §3); arguments as in :func:`rhs`."""
    n = phi.shape[0]
    pstart, pnbr, pomega, xp, nxp, yp, nyp = pedges
    P2, Y, T, pad = work
    for i in prange(n):
        need_y = _interactions(i, phi, u, origin, sum2, pstart, pnbr, pomega, xp, nxp, yp, nyp,
                               params, P2, Y, T, pad)
        _mu_cell(i, pad, area, params, P2, T, need_y, mu)


@njit(cache=True, parallel=True)
def energy_terms(phi, u, area, origin, sum2, pedges, params, work, out):
    """Per-cell free-energy terms (MODEL §2) into out (n_cells, 4): ch, area, rep, adh.

    F_CH counts every lattice bond touching the box (forward differences with phi = 0 outside);
    F_rep_i = (kappa/lam) sum phi_i^2 P2_i (ordered pairs); F_adh_i = -lam sum u_i S^nLS^n Y_i,
    which equals lam sum_j omega_ij sum_x D(S^n u_i).D(S^n u_j) by summation by parts.
    Arguments as in :func:`rhs`.
    """
    n, B, _ = phi.shape
    pstart, pnbr, pomega, xp, nxp, yp, nyp = pedges
    P2, Y, T, pad = work
    gamma = params[GAMMA]
    lam = params[LAM]
    a0 = params[AREA0]
    h = int(params[HALO])
    for i in prange(n):
        need_y = _interactions(i, phi, u, origin, sum2, pstart, pnbr, pomega, xp, nxp, yp, nyp,
                               params, P2, Y, T, pad)
        bulk = 0.0
        grad = 0.0
        rep = 0.0
        adh = 0.0
        # bonds (x, x + e) with x on the box or one site before it: padded indices 0..B
        for a in range(B + 1):
            for b in range(B + 1):
                p = pad[i, a, b]
                if b >= 1:
                    d = pad[i, a + 1, b] - p
                    grad += d * d
                if a >= 1:
                    d = pad[i, a, b + 1] - p
                    grad += d * d
        for a in range(B):
            for b in range(B):
                p = phi[i, a, b]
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
def square_tables(phi, out):
    """Summed-area tables of phi_i^2: out[i, a, b] = sum_{a' < a, b' < b} phi_i[a', b']^2.

    phi : (n_cells, B, B) float64; out : (n_cells, B + 1, B + 1) float64.
    """
    n, B, _ = phi.shape
    for i in prange(n):
        for b in range(B + 1):
            out[i, 0, b] = 0.0
        for a in range(B):
            out[i, a + 1, 0] = 0.0
            row = 0.0
            for b in range(B):
                q = phi[i, a, b]
                row += q * q
                out[i, a + 1, b + 1] = out[i, a, b + 1] + row


@njit(cache=True, inline="always")
def _rect(tab, i, a0, a1, b0, b1):
    return tab[i, a1, b1] - tab[i, a0, b1] - tab[i, a1, b0] + tab[i, a0, b0]


@njit(cache=True, inline="always")
def _inner_piece(pieces, k, p, h, B):
    """Piece p of edge k clipped from i's extended box to i's own box: (lo, hi, offset)."""
    return max(pieces[k, p, 0], h), min(pieces[k, p, 1], h + B), pieces[k, p, 2]


@njit(cache=True, parallel=True)
def pair_overlaps(phi, tables, start, nbr, xp, nxp, yp, nyp, h, threshold, out):
    """n_ij = sum_x phi_i phi_j for every directed edge with j > i (others set to 0).

    A pair is summed exactly only when the Cauchy-Schwarz bound sum_t sqrt(sum_t phi_i^2 sum_t phi_j^2)
    over 8 x 8 tiles t of the box intersection reaches ``threshold``; otherwise
    ``out`` holds that bound (< threshold; the decision is exact up to the round-off of the
    summed-area tables, ~1e-13 of a cell's area, far below the margin of any real junction).
    tables : summed-area tables from :func:`square_tables`; out : (n_edges,) float64.
    """
    n, B, _ = phi.shape
    for i in prange(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            out[k] = 0.0
            if j <= i:
                continue
            # Cauchy-Schwarz per 8 x 8 tile of the intersection: n_ij <= sum_tiles sqrt(S_i S_j)
            bound = 0.0
            for px in range(nxp[k]):
                a0, a1, oa = _inner_piece(xp, k, px, h, B)
                for py in range(nyp[k]):
                    b0, b1, ob = _inner_piece(yp, k, py, h, B)
                    for ta in range(a0, a1, 8):
                        tb_a1 = min(ta + 8, a1)
                        for tb in range(b0, b1, 8):
                            tb_b1 = min(tb + 8, b1)
                            si = _rect(tables, i, ta - h, tb_a1 - h, tb - h, tb_b1 - h)
                            sj = _rect(tables, j, ta + oa, tb_a1 + oa, tb + ob, tb_b1 + ob)
                            bound += math.sqrt(max(si, 0.0) * max(sj, 0.0))
            if bound < threshold * (1.0 - 1e-9):
                out[k] = bound
                continue
            s = 0.0
            for px in range(nxp[k]):
                a0, a1, oa = _inner_piece(xp, k, px, h, B)
                for py in range(nyp[k]):
                    b0, b1, ob = _inner_piece(yp, k, py, h, B)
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


@njit(cache=True)
def _box_stats(phi, i, diag):
    """One pass over box i: diag[i] = (nonfinite count, min, max, area, border max, sum phi,
    centre x, centre y), centre in box coordinates."""
    B = phi.shape[1]
    bad = 0
    lo = np.inf
    hi = -np.inf
    ar = 0.0
    edge = 0.0
    m0 = 0.0
    mx = 0.0
    my = 0.0
    for a in range(B):
        ra = 0.0
        for b in range(B):
            p = phi[i, a, b]
            lo = min(lo, p)
            hi = max(hi, p)
            ar += p * p
            ra += p
            my += b * p
        m0 += ra
        mx += a * ra
    for a in range(B):
        edge = max(edge, phi[i, a, 0], phi[i, a, B - 1])
    for b in range(B):
        edge = max(edge, phi[i, 0, b], phi[i, B - 1, b])
    if not (math.isfinite(ar) and math.isfinite(m0) and math.isfinite(mx) and math.isfinite(my)):
        for a in range(B):
            for b in range(B):
                if not math.isfinite(phi[i, a, b]):
                    bad += 1
    diag[i, 0] = bad
    diag[i, 1] = lo
    diag[i, 2] = hi
    diag[i, 3] = ar
    diag[i, 4] = edge
    diag[i, 5] = m0
    diag[i, 6] = mx / m0 if m0 != 0.0 else np.nan
    diag[i, 7] = my / m0 if m0 != 0.0 else np.nan


@njit(cache=True, parallel=True)
def recentre(phi, shift, diag):
    """Re-centre every box on its cell's centre of mass by whole-site shifts (MODEL §5 step 5).

    Per axis, with ``c`` the phi-weighted centre in box coordinates, the box moves by
    ``s = floor(c - B/2 + 1/2)`` sites (values move, new sites are 0). The caller adds ``shift``
    to the origins. Afterwards ``diag[i]`` holds the statistics of the shifted box (see
    :func:`_box_stats`).

    phi : (n_cells, B, B) float64, modified in place; shift : (n_cells, 2) int64 out;
    diag : (n_cells, 8) float64 out.
    """
    n, B, _ = phi.shape
    for i in prange(n):
        _box_stats(phi, i, diag)
        sx = 0
        sy = 0
        if diag[i, 0] == 0 and diag[i, 5] > 0.0:
            sx = int(math.floor(diag[i, 6] - B / 2 + 0.5))
            sy = int(math.floor(diag[i, 7] - B / 2 + 0.5))
            sx = max(-B, min(B, sx))
            sy = max(-B, min(B, sy))
        shift[i, 0] = sx
        shift[i, 1] = sy
        if sx != 0 or sy != 0:
            edge_before = diag[i, 4]   # values on the old border may be shifted out: check them too
            _shift_axis0(phi, i, sx, B)
            _shift_axis1(phi, i, sy, B)
            _box_stats(phi, i, diag)
            diag[i, 4] = max(diag[i, 4], edge_before)
