"""Per-cell field kernels: b(phi), lattice sums, chemical potential, RHS, energy, overlaps, and the
Heun stages and interface noise of a step.

The box statistics and box moves are in :mod:`mpfield.engine.kernels.boxmoves`.

All arrays are x-major. ``phi`` is the zero-padded buffer ``(n_cells, Mx, My)``; cell i's box is
the window ``[0, sx) x [0, sy)`` with ``(sx, sy) = shape[i]`` and the field is zero outside it, so
stencils see 0 beyond the border. Work arrays on the extended box (halo ``h = 2n+1``) hold cell i's
extended window ``[0, sx + 2h) x [0, sy + 2h)``; extended index ``a`` is box index ``a - h``.
Every per-step loop over cells is parallel (the per-frame ``energy_terms`` and
``chemical_potential`` are serial: a parallel region costs seconds of compile); each cell writes
only its own slices and sums over its own window in a fixed order (a chain over the sites, or, for
the overlaps n_ij, per column then over the columns), so results depend neither on the number of
threads nor on the size of the buffer. The step's kernels (:func:`prepare`, the RHS kernels
:func:`rhs_local` and :func:`rhs_cell` behind :func:`rhs`, :func:`pair_overlaps` and the Heun stages)
range over contiguous chunks of cells of about equal work, one per thread (``bounds``,
:mod:`mpfield.engine.kernels.chunks`); the RHS kernels give each chunk its own scratch (``Work.t*``),
which every cell overwrites before it reads it: the same independence, with a cell's
intermediates kept in one thread's cache. The other parallel kernels (the pressure reading's, the
noise) are a ``prange`` over the cells. Passes that write a field also make what the next pass needs
of it (b(phi), A_i, the summed-area tables, the box statistics), in the order the separate passes
used. A prange's loop index is cast to int64 (``i = np.int64(ii)``) before a helper sees it: numba
types a prange body with an int64 index and then again, after the parfor pass, with a uint64 one, so
every helper called with the bare index was compiled twice (the chunked kernels' cell index comes
from the int64 ``bounds``).
"""

import math

import numpy as np
from numba import njit, prange

from . import FORM_LINEAR, FORM_REGULARISED, FORM_SQUARED, VELOCITY_CELL
from .boxmoves import box_stats_tail, stats_site


# ---- adhesion field b(phi) ----------------------------------------------------------------------
@njit(cache=True, inline="always")
def adhesion_b(p, form, c):
    """b(phi) of MODEL §2: regularised, squared or linear (``form``, a FORM_* code)."""
    if form == FORM_REGULARISED:
        if p <= 0.0:
            return 0.0
        if p <= 1.0:
            return p * p
        e = p - 1.0
        if e <= c:
            return 1.0 + 2.0 * e - e * e / c
        return 1.0 + c
    if form == FORM_SQUARED:
        return p * p
    return p


@njit(cache=True, inline="always")
def adhesion_b_select(p, form, c):
    """b(phi) as :func:`adhesion_b`, its branches as selects (bitwise equal for every finite phi: each
    piece is the same expression; the loops over a row vectorise with it)."""
    if form == FORM_REGULARISED:
        e = p - 1.0
        r = 1.0 + 2.0 * e - e * e / c if e <= c else 1.0 + c
        r = p * p if p <= 1.0 else r
        return 0.0 if p <= 0.0 else r
    if form == FORM_SQUARED:
        return p * p
    return p


@njit(cache=True, inline="always")
def adhesion_db(p, form, c):
    """b'(phi), continuous for every form."""
    if form == FORM_REGULARISED:
        if p <= 0.0:
            return 0.0
        if p <= 1.0:
            return 2.0 * p
        e = p - 1.0
        if e <= c:
            return 2.0 - 2.0 * e / c
        return 0.0
    if form == FORM_SQUARED:
        return 2.0 * p
    return 1.0


# ---- the stencils, written once -----------------------------------------------------------------
# Each takes one cell's 2-D slice (``f[i]``): per-cell views keep the index arithmetic simple enough
# for LLVM to vectorise the inner loops (measured: the adhesion gather 2.4x faster than on the 3-D arrays;
# the gather itself now slices flat views, 0.84x the time of per-cell 2-D rows, while the smoothing passes
# measured 1.07x slower that way and keep their rows).
@njit(cache=True, inline="always")
def _smooth_x(src, dst, a0, a1, nb):
    """dst = 1/4 [1 2 1] along x of src on rows [a0, a1), columns [0, nb)."""
    for a in range(a0, a1):
        sm, s0, sp, d = src[a - 1], src[a], src[a + 1], dst[a]
        for b in range(nb):
            d[b] = 0.25 * (sm[b] + 2.0 * s0[b] + sp[b])


@njit(cache=True, inline="always")
def _smooth_y(src, dst, na, b0, b1):
    """dst = 1/4 [1 2 1] along y of src on rows [0, na), columns [b0, b1)."""
    for a in range(na):
        r, d = src[a], dst[a]
        for b in range(b0, b1):
            d[b] = 0.25 * (r[b - 1] + 2.0 * r[b] + r[b + 1])


@njit(cache=True, inline="always")
def _laplacian_at(f, a, b):
    """5-point Laplacian L f at (a, b) of a 2-D slice (the caller keeps (a, b) one site inside f)."""
    return f[a - 1, b] + f[a + 1, b] + f[a, b - 1] + f[a, b + 1] - 4.0 * f[a, b]


@njit(cache=True, inline="always")
def _grad_at(f, a, b):
    """Central-difference gradient (1/2 [f(x+e) - f(x-e)]) at (a, b) of a 2-D slice."""
    return 0.5 * (f[a + 1, b] - f[a - 1, b]), 0.5 * (f[a, b + 1] - f[a, b - 1])


# ---- lattice sums ------------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def prepare(phi, shape, params, u, area, tables, bounds):
    """u = b(phi) on every box and A_i = sum phi_i^2 (serial sum per cell); with ``tables`` of
    n_cells slices also the summed-area tables of phi^2 of :func:`square_tables`, in the same pass.

    phi, u : (n_cells, Mx, My) float64; shape : (n_cells, 2) int64; area : (n_cells,) float64;
    tables : (n_cells, Mx + 1, My + 1) float64, or (0, 1, 1): no tables; bounds : (nt + 1,) int64,
    the chunks of cells (:mod:`mpfield.engine.kernels.chunks`), as in every per-cell kernel of the step.
    """
    n = phi.shape[0]
    form = params.form
    c = params.cap
    with_tables = tables.shape[0] == n
    for tt in prange(bounds.shape[0] - 1):
        for i in range(bounds[tt], bounds[tt + 1]):
            s = 0.0
            f, ui = phi[i], u[i]
            sx, sy = shape[i, 0], shape[i, 1]
            if with_tables:
                tab = tables[i]
                for b in range(sy + 1):
                    tab[0, b] = 0.0
            for a in range(sx):
                fr, ur = f[a, 0:sy], ui[a, 0:sy]
                for b in range(sy):                  # vectorised: no chain
                    ur[b] = adhesion_b_select(fr[b], form, c)
                if with_tables:                      # the two chains side by side (each in its order)
                    t0, t1 = tab[a, 1:sy + 1], tab[a + 1, 1:sy + 1]
                    tab[a + 1, 0] = 0.0
                    row = 0.0
                    for b in range(sy):
                        q = fr[b]
                        s += q * q
                        row += q * q
                        t1[b] = t0[b] + row
                else:
                    for b in range(sy):
                        q = fr[b]
                        s += q * q
            area[i] = s


@njit(cache=True, parallel=True)
def scatter_sum(f, origin, shape, square, out):
    """out(x) = sum_j f_j(x) (or f_j(x)^2 when ``square``) on the full lattice ``out`` (Lx, Ly),
    cells added in index order: the lattice sum of phi^2, and the interaction pressure P.

    Parallel over lattice rows x: each row is written by one thread only, so the sum order (cell
    order) does not depend on the number of threads.
    """
    n = f.shape[0]
    Lx, Ly = out.shape
    ox = np.empty(n, np.int64)
    oy = np.empty(n, np.int64)
    for i in range(n):               # the wrapped origins once, not a modulo per row and cell
        ox[i] = origin[i, 0] % Lx
        oy[i] = origin[i, 1] % Ly
    for x in prange(Lx):
        row = out[x]
        row[:] = 0.0
        for i in range(n):
            a = x - ox[i]
            if a < 0:
                a += Lx
            if a >= shape[i, 0]:
                continue
            sy = shape[i, 1]
            o = oy[i]
            n1 = min(sy, Ly - o)
            f1, f2 = f[i, a, 0:n1], f[i, a, n1:sy]          # the window's row, before and after the wrap
            r1, r2 = row[o:o + n1], row[0:sy - n1]
            if square:
                for b in range(n1):
                    q = f1[b]
                    r1[b] += q * q
                for b in range(sy - n1):
                    q = f2[b]
                    r2[b] += q * q
            else:
                for b in range(n1):
                    r1[b] += f1[b]
                for b in range(sy - n1):
                    r2[b] += f2[b]


@njit(cache=True)
def _copy_and_others(i, phi, origin, shape, sum2, pad, P):
    """One pass over cell i's box: ``pad`` = phi_i with a zero ring round the window, and
    P = sum_{j != i} phi_j^2 from the lattice sum of squares (pad, P: 2-D arrays)."""
    sx, sy = shape[i, 0], shape[i, 1]
    Lx, Ly = sum2.shape
    ox = origin[i, 0] % Lx
    oy = origin[i, 1] % Ly
    n1 = min(sy, Ly - oy)
    f = phi[i]
    for a in range(sx):
        row = sum2[(ox + a) % Lx]
        fr, pr, Pr = f[a], pad[a + 1, 1:], P[a]
        lo = row[oy:]
        for b in range(n1):
            q = fr[b]
            pr[b] = q
            Pr[b] = lo[b] - q * q
        for b in range(n1, sy):
            q = fr[b]
            pr[b] = q
            Pr[b] = row[b - n1] - q * q
    pad[sx + 1, :sy + 2] = 0.0       # the ring: row 0 and column 0 are never written; clear the far side
    for a in range(sx + 2):
        pad[a, sy + 1] = 0.0


# ---- adhesion: Y_i and S^n L S^n Y_i on the extended box ----------------------------------------
@njit(cache=True)
def _gather_y(i, u, pe, ex, ey, Yi):
    """Yi = sum_{j in P_i} omega_ij b(phi_j) on cell i's extended window (ex, ey) (Yi a 2-D array),
    P_i the edges of cell i with omega_ij != 0 (in edge order). False if P_i is empty."""
    k0, k1 = pe.start[i], pe.start[i + 1]
    any_partner = False
    for k in range(k0, k1):
        if pe.omega[k] != 0.0:
            any_partner = True
    if not any_partner:
        return False
    for a in range(ex):
        Yi[a, :ey] = 0.0
    # the rows as 1-D slices of flat views (both arrays C-contiguous): 0.84x the time of 2-D row slices
    yf = Yi.reshape(Yi.size)
    uf = u.reshape(u.size)
    wy = Yi.shape[1]
    mx, my = u.shape[1], u.shape[2]
    for k in range(k0, k1):
        w = pe.omega[k]
        if w == 0.0:
            continue
        base = pe.nbr[k] * mx * my
        for px in range(pe.nxp[k]):
            a0 = pe.xp[k, px, 0]
            a1 = pe.xp[k, px, 1]
            oa = pe.xp[k, px, 2]
            for py in range(pe.nyp[k]):
                b0 = pe.yp[k, py, 0]
                b1 = pe.yp[k, py, 1]
                ob = pe.yp[k, py, 2]
                m = b1 - b0
                for a in range(a0, a1):
                    yo = a * wy + b0
                    uo = base + (a + oa) * my + b0 + ob
                    yr = yf[yo:yo + m]
                    ur = uf[uo:uo + m]
                    for t in range(m):
                        yr[t] += w * ur[t]
    return True


@njit(cache=True)
def _smooth_lap_smooth(n, ex, ey, Yi, Ti):
    """Ti <- S^n L S^n Yi (2-D arrays), exact on the inner window [h, ex - h) x [h, ey - h), h = 2n + 1.

    Yi is clobbered. Every pass is computed one site inside the extended window (constant loop
    starts vectorise); what each pass leaves stale in the outer ring moves one site inwards per pass
    along its axis, 2n + 1 = h sites in all, so it never reaches the inner window.
    """
    for k in range(n):
        _smooth_x(Yi, Ti, 1, ex - 1, ey)
        _smooth_y(Ti, Yi, ex, 1, ey - 1)
    m = ey - 2
    for a in range(1, ex - 1):
        up, dn, cm, c0, cp, d = Yi[a - 1, 1:], Yi[a + 1, 1:], Yi[a, :], Yi[a, 1:], Yi[a, 2:], Ti[a, 1:]
        for b in range(m):
            d[b] = up[b] + dn[b] + cm[b] + cp[b] - 4.0 * c0[b]
    for k in range(n):
        _smooth_x(Ti, Yi, 1, ex - 1, ey)
        _smooth_y(Yi, Ti, ex, 1, ey - 1)


@njit(cache=True)
def _interactions(i, phi, origin, shape, pe, params, u, sum2, pad, P2, Y, T):
    """Per cell: the zero-ringed copy ``pad`` of phi_i, P2_i, and T = S^n L S^n Y_i when P_i is not
    empty (pad, P2, Y, T: 2-D arrays, cell i's own slices or a thread's scratch)."""
    sx, sy = shape[i, 0], shape[i, 1]
    _copy_and_others(i, phi, origin, shape, sum2, pad, P2)
    h = params.halo
    need_y = _gather_y(i, u, pe, sx + 2 * h, sy + 2 * h, Y)
    if need_y:
        _smooth_lap_smooth(params.n_smooth, sx + 2 * h, sy + 2 * h, Y, T)
    return need_y


@njit(cache=True)
def _mu_cell(i, shape, params, area_i, pad, P2, T, mu, need_y):
    """mu_i on cell i's box (MODEL §3) into ``mu`` from the zero-ringed field ``pad``, P2_i and, if
    need_y, T = S^nLS^n Y_i (2-D arrays as in :func:`_interactions`); A_i = ``area_i``."""
    _mu_or_rhs(i, shape, params, area_i, pad, P2, T, mu, need_y, False, 0.0, 0.0)


@njit(cache=True, inline="always")
def _mu_or_rhs(i, shape, params, area_i, pad, P2, T, out, need_y, local_rhs, J0v, inv_xi):
    """mu_i into ``out`` (``local_rhs`` False) or, in the same pass, the "local" RHS
    -J0 mu_i - mu_i |grad phi_i|^2 / xi (True; mu itself is not stored). ``local_rhs`` is a constant
    at each call."""
    sx, sy = shape[i, 0], shape[i, 1]
    lam = params.lam
    a0 = params.area0
    form = params.form
    c = params.cap
    h = params.halo
    c_bulk = params.gamma / lam * 8.0
    c_lap = 2.0 * params.gamma * lam
    c_area = 4.0 * params.mu / a0 * (1.0 - area_i / a0)
    c_rep = 4.0 * params.kappa / lam
    c_adh = 2.0 * lam
    if not need_y:
        _mu_rows(pad, P2, T, out, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, False, FORM_LINEAR,
                 local_rhs, J0v, inv_xi)
    elif form == FORM_REGULARISED:
        _mu_rows(pad, P2, T, out, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, True, FORM_REGULARISED,
                 local_rhs, J0v, inv_xi)
    elif form == FORM_SQUARED:
        _mu_rows(pad, P2, T, out, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, True, FORM_SQUARED,
                 local_rhs, J0v, inv_xi)
    else:
        _mu_rows(pad, P2, T, out, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, True, FORM_LINEAR,
                 local_rhs, J0v, inv_xi)


@njit(cache=True, inline="always")
def _mu_or_rhs_value(m, up, dn, cm, cp, local_rhs, J0v, q_xi):
    """mu's value m, or with ``local_rhs`` the local RHS -m (J0v + |grad phi|^2 / xi) from the four
    neighbours of the site, |grad phi|^2 / xi = q_xi ((dn - up)^2 + (cp - cm)^2) with q_xi = 1/(4 xi)
    (``local_rhs`` a constant at each call)."""
    if local_rhs:
        gx = dn - up
        gy = cp - cm
        return -m * (J0v + q_xi * (gx * gx + gy * gy))
    return m


@njit(cache=True, inline="always")
def adhesion_db_constants(form, c_adh, c):
    """(k_lo, k_hi, k_slope) of :func:`adhesion_db_scaled` for the factor c_adh > 0 and the cap c."""
    if form == FORM_REGULARISED:
        k_slope = 2.0 * c_adh / c
        return 2.0 * c_adh, 2.0 * c_adh + k_slope, k_slope
    if form == FORM_SQUARED:
        return 2.0 * c_adh, 0.0, 0.0
    return 0.0, c_adh, 0.0


@njit(cache=True, inline="always")
def adhesion_db_scaled(p, form, k_lo, k_hi, k_slope):
    """c_adh b'(phi), the factor folded into the constants (:func:`adhesion_db_constants`): for the
    regularised form max(0, min(2 phi, 2 - 2 (phi - 1)/c)) scaled as max(0, min(k_lo phi, k_hi - k_slope
    phi)), a select with no division per site (mu's loop vectorises with it); 2 c_adh phi and c_adh for
    the squared and linear forms. Equal to c_adh :func:`adhesion_db` up to the rounding of the cap piece
    (exactly equal on the others)."""
    if form == FORM_REGULARISED:
        return max(0.0, min(k_lo * p, k_hi - k_slope * p))
    if form == FORM_SQUARED:
        return k_lo * p
    return k_hi


@njit(cache=True, inline="always")
def _mu_rows(pad, P2, T, out, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, need_y, form, local_rhs, J0v,
             inv_xi):
    """The loops of :func:`_mu_or_rhs`, one row at a time with 0-based inner indices (so LLVM drops
    the negative-index checks and vectorises them); ``need_y``, ``form`` and ``local_rhs`` are
    constants at each call. ``out`` gets mu's value m, or with ``local_rhs``
    -m (J0v + |grad phi|^2 inv_xi).

    Per site, mu = c_bulk phi (1 - phi)(1 - 2 phi) - c_lap L phi + phi (c_rep P2 - c_area)
    - c_adh b'(phi) T, the constants folded so that the loop has no division and fewer of them
    (measured: 0.94x the time of the RHS with the literal expression, benchmarks/RESULTS.md)."""
    q_xi = 0.25 * inv_xi
    k_lo, k_hi, k_slope = adhesion_db_constants(form, c_adh, c)
    for a in range(sx):
        up, dn = pad[a, 1:sy + 1], pad[a + 2, 1:sy + 1]
        cm, c0, cp = pad[a + 1, 0:sy], pad[a + 1, 1:sy + 1], pad[a + 1, 2:sy + 2]
        p2, mr = P2[a, 0:sy], out[a, 0:sy]
        if need_y:
            tr = T[a + h, h:h + sy]
            for b in range(sy):
                p = c0[b]
                u_, d_, l_, r_ = up[b], dn[b], cm[b], cp[b]
                lap = (u_ + d_) + (l_ + r_) - 4.0 * p
                m = (c_bulk * (p * (1.0 - p)) * (1.0 - 2.0 * p) - c_lap * lap + p * (c_rep * p2[b] - c_area)
                     - adhesion_db_scaled(p, form, k_lo, k_hi, k_slope) * tr[b])
                mr[b] = _mu_or_rhs_value(m, u_, d_, l_, r_, local_rhs, J0v, q_xi)
        else:
            for b in range(sy):
                p = c0[b]
                u_, d_, l_, r_ = up[b], dn[b], cm[b], cp[b]
                lap = (u_ + d_) + (l_ + r_) - 4.0 * p
                m = c_bulk * (p * (1.0 - p)) * (1.0 - 2.0 * p) - c_lap * lap + p * (c_rep * p2[b] - c_area)
                mr[b] = _mu_or_rhs_value(m, u_, d_, l_, r_, local_rhs, J0v, q_xi)


def rhs(phi, origin, shape, pe, params, work, out, bounds):
    """RHS = -J0 mu - v . grad phi for every cell (MODEL §3), readings "local" (:func:`rhs_local`) and
    "cell" (:func:`rhs_cell`): one kernel per reading, so that a run compiles only its own.

    The kernels take the cells in contiguous chunks (``bounds``), one per thread, each with its own scratch
    (``work.tpad``, ``tP2``, ``tY``, ``tT``, and ``tmu`` for "cell": the per-cell intermediates stay in
    one thread's cache instead of streaming through n_cells arrays); every cell's result is computed
    from its inputs alone, so it does not depend on the chunk, the thread or the thread count.

    Parameters
    ----------
    phi : (n_cells, Mx, My) float64 box fields; origin, shape : (n_cells, 2) int64.
    pe : Partners, the interaction edges with omega_ij (0: not an adhesion partner; see
        ``boxmaps.interaction_edges``).
    params : Params.  work : Work, with ``u``, ``area`` (:func:`prepare`) and ``sum2``
        (:func:`scatter_sum` of the squares) filled for this ``phi``.
    "pressure" is :func:`interaction_terms` + :func:`scatter_sum` + :func:`pressure_rhs`. The "cell"
    velocities go to ``work.vel``.
    out : (n_cells, Mx, My) float64, written on each window.
    bounds : (nt + 1,) int64, the chunks of cells, one per thread and at most one per scratch
        (:mod:`mpfield.engine.kernels.chunks`; passed in: a parallel kernel that asks numba for its
        thread count cannot be cached).
    """
    rhs_kernel(params.velocity)(phi, origin, shape, pe, params, work, out, bounds)


def rhs_kernel(velocity):
    """The RHS kernel of a velocity reading's code (``Params.velocity``; not "pressure"): :func:`rhs_cell`
    for "cell", else :func:`rhs_local`. The one place that choice is made (the warm-up asks it too)."""
    return rhs_cell if velocity == VELOCITY_CELL else rhs_local


@njit(cache=True, inline="always")
def _n_chunks(bounds, work):
    """The number of chunks of the RHS kernels, checked against their scratch (one per chunk)."""
    nt = bounds.shape[0] - 1
    if nt > work.tpad.shape[0]:
        raise ValueError("more chunks of cells than the RHS has scratch arrays")
    return nt


@njit(cache=True, parallel=True)
def rhs_local(phi, origin, shape, pe, params, work, out, bounds):
    """:func:`rhs` of the "local" reading: -J0 mu_i - mu_i |grad phi_i|^2 / xi, made in mu's pass."""
    J0v = params.J0
    inv_xi = 1.0 / params.xi
    nt = _n_chunks(bounds, work)
    for tt in prange(nt):
        t = np.int64(tt)
        pd, P2, Y, T = work.tpad[t], work.tP2[t], work.tY[t], work.tT[t]
        for i in range(bounds[t], bounds[t + 1]):
            need_y = _interactions(i, phi, origin, shape, pe, params, work.u, work.sum2, pd, P2, Y, T)
            _mu_or_rhs(i, shape, params, work.area[i], pd, P2, T, out[i], need_y, True, J0v, inv_xi)


@njit(cache=True, parallel=True)
def rhs_cell(phi, origin, shape, pe, params, work, out, bounds):
    """:func:`rhs` of the "cell" reading: the rigid velocity v_i = (1/xi) sum_x mu_i grad phi_i (into
    ``work.vel``), then -J0 mu_i - v_i . grad phi_i."""
    J0v = params.J0
    inv_xi = 1.0 / params.xi
    vel = work.vel
    nt = _n_chunks(bounds, work)
    for tt in prange(nt):
        t = np.int64(tt)
        pd, P2, Y, T, m_i = work.tpad[t], work.tP2[t], work.tY[t], work.tT[t], work.tmu[t]
        for i in range(bounds[t], bounds[t + 1]):
            _rhs_cell_velocity(i, phi, origin, shape, pe, params, work, pd, P2, Y, T, m_i, out[i], J0v,
                               inv_xi, vel)


@njit(cache=True, inline="always")
def _rhs_cell_velocity(i, phi, origin, shape, pe, params, work, pd, P2, Y, T, m_i, o_i, J0v, inv_xi, vel):
    """The "cell" RHS of cell i into o_i, with pad, P2, Y, T and mu in the given 2-D scratch arrays
    (inlined: the Work and Partners structs are not copied per cell)."""
    sx, sy = shape[i, 0], shape[i, 1]
    need_y = _interactions(i, phi, origin, shape, pe, params, work.u, work.sum2, pd, P2, Y, T)
    _mu_cell(i, shape, params, work.area[i], pd, P2, T, m_i, need_y)
    vx = 0.0
    vy = 0.0
    for a in range(sx):
        for b in range(sy):
            gx, gy = _grad_at(pd, a + 1, b + 1)
            vx += m_i[a, b] * gx
            vy += m_i[a, b] * gy
    vx *= inv_xi
    vy *= inv_xi
    vel[i, 0] = vx
    vel[i, 1] = vy
    for a in range(sx):
        for b in range(sy):
            gx, gy = _grad_at(pd, a + 1, b + 1)
            o_i[a, b] = -J0v * m_i[a, b] - (vx * gx + vy * gy)


@njit(cache=True, parallel=True)
def interaction_terms(phi, origin, shape, pe, params, work):
    """mu_i into ``work.mu`` and phi_i mu_i^int into ``work.pm`` on every box (MODEL §3, "pressure").

    mu^int is the interaction part of mu: (4 kappa/lam) phi_i sum_{j != i} phi_j^2
    - 2 lam b'(phi_i) S^n L S^n Y_i (the Cahn-Hilliard and area terms excluded; the squared and
    linear forms through their b and n). Arguments as in :func:`rhs`.
    """
    n = phi.shape[0]
    c_rep = 4.0 * params.kappa / params.lam
    c_adh = 2.0 * params.lam
    form = params.form
    c = params.cap
    h = params.halo
    for ii in prange(n):
        i = np.int64(ii)
        need_y = _interactions(i, phi, origin, shape, pe, params, work.u, work.sum2, work.pad[i],
                               work.P2[i], work.Y[i], work.T[i])
        _mu_cell(i, shape, params, work.area[i], work.pad[i], work.P2[i], work.T[i], work.mu[i], need_y)
        sx, sy = shape[i, 0], shape[i, 1]
        pad, P2, T, pm = work.pad[i], work.P2[i], work.T[i], work.pm[i]
        for a in range(sx):
            for b in range(sy):
                p = pad[a + 1, b + 1]
                pm[a, b] = p * c_rep * p * P2[a, b]
        if need_y:
            for a in range(sx):
                for b in range(sy):
                    p = pad[a + 1, b + 1]
                    pm[a, b] -= p * c_adh * adhesion_db(p, form, c) * T[a + h, b + h]


@njit(cache=True)
def _pressure_velocity(i, origin, shape, P, pd):
    """xi v_i = sum_x P(x) grad phi_i(x) over box i and the ring of sites just outside it (there
    grad phi_i is -/+ phi_i(border)/2 along the normal, 0 along the border), in a fixed order.
    pd : phi_i with a zero ring (``work.pad[i]``); P : (Lx, Ly) lattice pressure."""
    Lx, Ly = P.shape
    sx, sy = shape[i, 0], shape[i, 1]
    vx = 0.0
    vy = 0.0
    if sx == 0 or sy == 0:
        return vx, vy
    ox = origin[i, 0] % Lx
    oy = origin[i, 1] % Ly
    xm = (ox - 1) % Lx
    xp = (ox + sx) % Lx
    for b in range(sy):
        y = (oy + b) % Ly
        vx += P[xm, y] * (0.5 * pd[1, b + 1]) - P[xp, y] * (0.5 * pd[sx, b + 1])
    ym = (oy - 1) % Ly
    yp = (oy + sy) % Ly
    for a in range(sx):
        x = (ox + a) % Lx
        vy += P[x, ym] * (0.5 * pd[a + 1, 1]) - P[x, yp] * (0.5 * pd[a + 1, sy])
    n1 = min(sy, Ly - oy)
    for a in range(sx):
        row = P[(ox + a) % Lx]
        for b in range(sy):
            q = row[oy + b] if b < n1 else row[b - n1]
            gx, gy = _grad_at(pd, a + 1, b + 1)
            vx += q * gx
            vy += q * gy
    return vx, vy


@njit(cache=True, parallel=True)
def pressure_rhs(phi, origin, shape, params, work, out):
    """RHS = -J0 mu_i - v_i . grad phi_i with the rigid "pressure" velocity (MODEL §3)

        v_i = (1/xi) sum_x P(x) grad phi_i(x),   P = ``work.press`` (:func:`scatter_sum` of ``work.pm``)

    (:func:`_pressure_velocity`). ``work.mu`` and ``work.pad`` from :func:`interaction_terms`; the
    velocities go to ``work.vel``.
    """
    n = phi.shape[0]
    J0v = params.J0
    inv_xi = 1.0 / params.xi
    P, vel = work.press, work.vel
    for ii in prange(n):
        i = np.int64(ii)
        pd, m_i, o_i = work.pad[i], work.mu[i], out[i]
        wx, wy = _pressure_velocity(i, origin, shape, P, pd)
        vx = wx * inv_xi
        vy = wy * inv_xi
        vel[i, 0] = vx
        vel[i, 1] = vy
        for a in range(shape[i, 0]):
            for b in range(shape[i, 1]):
                gx, gy = _grad_at(pd, a + 1, b + 1)
                o_i[a, b] = -J0v * m_i[a, b] - (vx * gx + vy * gy)


@njit(cache=True)
def chemical_potential(phi, origin, shape, pe, params, work):
    """mu_i = dF/dphi_i on every box (MODEL §3) into ``work.mu``; arguments as in :func:`rhs`."""
    n = phi.shape[0]
    for ii in range(n):
        i = np.int64(ii)
        need_y = _interactions(i, phi, origin, shape, pe, params, work.u, work.sum2, work.pad[i],
                               work.P2[i], work.Y[i], work.T[i])
        _mu_cell(i, shape, params, work.area[i], work.pad[i], work.P2[i], work.T[i], work.mu[i], need_y)


@njit(cache=True)
def energy_terms(phi, origin, shape, pe, params, work, out):
    """Per-cell free-energy terms (MODEL §2) into out (n_cells, 4): ch, area, rep, adh.

    F_CH counts every lattice bond touching the box (forward differences with phi = 0 outside);
    F_rep_i = (kappa/lam) sum phi_i^2 P2_i (ordered pairs); F_adh_i = -lam sum u_i S^nLS^n Y_i,
    which equals lam sum_j omega_ij sum_x D(S^n u_i).D(S^n u_j) by summation by parts. A removed
    cell (box 0 x 0) contributes nothing. Arguments as in :func:`rhs`.
    """
    n = phi.shape[0]
    lam = params.lam
    a0 = params.area0
    h = params.halo
    for ii in range(n):
        i = np.int64(ii)
        sx, sy = shape[i, 0], shape[i, 1]
        if sx == 0:                  # a removed cell: no field, no term (not even mu (1 - 0)^2)
            for k in range(4):
                out[i, k] = 0.0
            continue
        need_y = _interactions(i, phi, origin, shape, pe, params, work.u, work.sum2, work.pad[i],
                               work.P2[i], work.Y[i], work.T[i])
        pad, P2, T, u, f = work.pad[i], work.P2[i], work.T[i], work.u[i], phi[i]
        bulk = 0.0
        grad = 0.0
        rep = 0.0
        adh = 0.0
        # bonds (x, x + e) with x on the box or one site before it: padded indices 0..s
        for a in range(sx + 1):
            for b in range(sy + 1):
                p = pad[a, b]
                if b >= 1:
                    d = pad[a + 1, b] - p
                    grad += d * d
                if a >= 1:
                    d = pad[a, b + 1] - p
                    grad += d * d
        for a in range(sx):
            for b in range(sy):
                p = f[a, b]
                bulk += 4.0 * p * p * (1.0 - p) * (1.0 - p)
                rep += p * p * P2[a, b]
                if need_y:
                    adh += u[a, b] * T[a + h, b + h]
        out[i, 0] = params.gamma / lam * (bulk + lam * lam * grad)
        d = 1.0 - work.area[i] / a0
        out[i, 1] = params.mu * d * d
        out[i, 2] = params.kappa / lam * rep
        out[i, 3] = -lam * adh


# ---- overlaps n_ij -----------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def square_tables(phi, shape, out):
    """Summed-area tables of phi_i^2 on each window: out[i, a, b] = sum_{a' < a, b' < b} phi_i[a', b']^2.

    out : (n_cells, Mx + 1, My + 1) float64 (written on [0, sx] x [0, sy]).
    """
    n = phi.shape[0]
    for ii in prange(n):
        i = np.int64(ii)
        sx, sy = shape[i, 0], shape[i, 1]
        for b in range(sy + 1):
            out[i, 0, b] = 0.0
        for a in range(sx):
            out[i, a + 1, 0] = 0.0
            row = 0.0
            for b in range(sy):
                q = phi[i, a, b]
                row += q * q
                out[i, a + 1, b + 1] = out[i, a, b + 1] + row


@njit(cache=True, inline="always")
def _rect(tab, i, a0, a1, b0, b1):
    return tab[i, a1, b1] - tab[i, a0, b1] - tab[i, a1, b0] + tab[i, a0, b0]


@njit(cache=True, inline="always")
def _inner_piece(pieces, k, p, h, s):
    """Piece p of edge k clipped from i's extended window to i's own box of side s: (lo, hi, offset)."""
    return max(pieces[k, p, 0], h), min(pieces[k, p, 1], h + s), pieces[k, p, 2]


@njit(cache=True, parallel=True)
def pair_overlaps(phi, shape, tables, edges, h, threshold, out, bounds):
    """n_ij = sum_x phi_i phi_j for every directed edge with j > i (others set to 0), summed in the
    order of :func:`_overlap_sum`.

    A pair is summed exactly only when the Cauchy-Schwarz bound sum_t sqrt(sum_t phi_i^2 sum_t phi_j^2)
    over 8 x 8 tiles t of the box intersection reaches ``threshold``; otherwise ``out`` holds that
    bound (< threshold; the decision is exact up to the round-off of the summed-area tables, ~1e-13
    of a cell's area, far below the margin of any real junction).
    edges : tuple (start, nbr, xp, nxp, yp, nyp) of the interaction edges; tables : from
    :func:`square_tables`; out : (n_edges,) float64; bounds : the chunks of cells.
    """
    start, nbr, xp, nxp, yp, nyp = edges
    for tt in prange(bounds.shape[0] - 1):
        cols = np.empty(max(phi.shape[2], 1))
        for i in range(bounds[tt], bounds[tt + 1]):
            sx, sy = shape[i, 0], shape[i, 1]
            for k in range(start[i], start[i + 1]):
                j = nbr[k]
                out[k] = 0.0
                if j <= i:
                    continue
                bound = 0.0
                for px in range(nxp[k]):
                    a0, a1, oa = _inner_piece(xp, k, px, h, sx)
                    for py in range(nyp[k]):
                        b0, b1, ob = _inner_piece(yp, k, py, h, sy)
                        for ta in range(a0, a1, 8):
                            ta1 = min(ta + 8, a1)
                            for tb in range(b0, b1, 8):
                                tb1 = min(tb + 8, b1)
                                si = _rect(tables, i, ta - h, ta1 - h, tb - h, tb1 - h)
                                sj = _rect(tables, j, ta + oa, ta1 + oa, tb + ob, tb1 + ob)
                                bound += math.sqrt(max(si, 0.0) * max(sj, 0.0))
                if bound < threshold * (1.0 - 1e-9):
                    out[k] = bound
                    continue
                out[k] = _overlap_sum(phi, i, j, k, xp, nxp, yp, nyp, h, sx, sy, cols)


@njit(cache=True, inline="always")
def _overlap_sum(phi, i, j, k, xp, nxp, yp, nyp, h, sx, sy, cols):
    """n_ij = sum_x phi_i phi_j over the intersection of boxes i and j (edge k), piece by piece: per
    column of the piece the rows in order (``cols``: a 1-D accumulator of at least sy values), then
    the columns in order. A fixed order, as a single chain over the sites had, whose adds within a
    row do not wait on one another (measured: 0.72x the time of the chain for the whole kernel)."""
    fi, fj = phi[i], phi[j]
    s = 0.0
    for px in range(nxp[k]):
        a0, a1, oa = _inner_piece(xp, k, px, h, sx)
        for py in range(nyp[k]):
            b0, b1, ob = _inner_piece(yp, k, py, h, sy)
            m = b1 - b0
            if a1 <= a0 or m <= 0:
                continue
            ac = cols[0:m]
            for t in range(m):
                ac[t] = 0.0
            for a in range(a0, a1):
                ri, rj = fi[a - h, b0 - h:b1 - h], fj[a + oa, b0 + ob:b1 + ob]
                for t in range(m):
                    ac[t] += ri[t] * rj[t]
            for t in range(m):
                s += ac[t]
    return s


# ---- time stepping -----------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def heun_predict(phi, shape, k1, w, dt, out, params, u, area, bounds):
    """out = phi + dt k1 + w on every window (w may be an empty array: no noise), and, in the same
    pass, u = b(out) and A_i = sum out_i^2 as :func:`prepare` makes them for the corrector's RHS."""
    n = phi.shape[0]
    noise = w.shape[0] == n
    form = params.form
    c = params.cap
    for tt in prange(bounds.shape[0] - 1):
        for i in range(bounds[tt], bounds[tt + 1]):
            f, k, o, ui = phi[i], k1[i], out[i], u[i]
            s = 0.0
            for a in range(shape[i, 0]):
                for b in range(shape[i, 1]):
                    v = f[a, b] + dt * k[a, b]
                    if noise:
                        v += w[i, a, b]
                    o[a, b] = v
                    s += v * v
                    ui[a, b] = adhesion_b(v, form, c)
            area[i] = s


@njit(cache=True, parallel=True)
def heun_correct(phi, shape, k1, k2, w, dt, diag, bounds):
    """phi <- phi + dt (k1 + k2)/2 + w, in place on every window; with ``diag`` of n_cells rows also
    the box statistics of the new phi (:func:`mpfield.engine.kernels.boxmoves._box_stats`, its sums
    in its order) in the same pass; ``diag`` of 0 rows: none."""
    n = phi.shape[0]
    noise = w.shape[0] == n
    stats = diag.shape[0] == n
    half = 0.5 * dt
    for tt in prange(bounds.shape[0] - 1):
        for i in range(bounds[tt], bounds[tt + 1]):
            f, ka, kb = phi[i], k1[i], k2[i]
            lo, hi, ar, m0, mx, my = np.inf, -np.inf, 0.0, 0.0, 0.0, 0.0     # as boxmoves._box_stats
            for a in range(shape[i, 0]):
                ra = 0.0
                for b in range(shape[i, 1]):
                    v = f[a, b] + half * (ka[a, b] + kb[a, b])
                    if noise:
                        v += w[i, a, b]
                    f[a, b] = v
                    if stats:
                        lo, hi, ar, ra, my = stats_site(v, b, lo, hi, ar, ra, my)
                m0 += ra
                mx += a * ra
            if stats:
                box_stats_tail(phi, shape, i, diag, lo, hi, ar, m0, mx, my)


@njit(cache=True, parallel=True)
def interface_noise(phi, shape, zeta, offset, amp, out):
    """out = amp g(phi) zeta with g = 4 u (1 - u), u = clip(phi, 0, 1) (MODEL §3).

    zeta : (sum of window sizes,) float64, cell i's window in x-major order at ``offset[i]``.
    """
    n = phi.shape[0]
    for ii in prange(n):
        i = np.int64(ii)
        sy = shape[i, 1]
        o = offset[i]
        for a in range(shape[i, 0]):
            for b in range(sy):
                c = min(max(phi[i, a, b], 0.0), 1.0)
                out[i, a, b] = amp * 4.0 * c * (1.0 - c) * zeta[o + a * sy + b]
