"""The two Heun stages of a step, each one parallel region (MODEL §5 step 4), for the "local" and
"cell" velocity readings ("pressure" needs the lattice pressure of every cell between mu and the
update, so it keeps the separate kernels of :mod:`.fields`).

One stage per cell i, in a single pass over the cells:

    predictor:  k1 = RHS(phi);   phi* = phi + dt k1 + w;          b(phi*), A*_i = sum phi*^2
    corrector:  k2 = RHS(phi*);  phi <- phi + dt (k1 + k2)/2 + w;  b(phi), A_i, box statistics

so that what the next stage (or the next step) needs of cell i — b(phi) for its partners' adhesion
gather, A_i for the area term, the statistics that plan the box moves and the health checks — is
made while the cell's new field is still in cache, not by separate passes over every box. Each
stage reads only its source field (phi, then phi*), the partners' b of that source and the lattice
sum of its squares (``work.sum2``), and writes only cell i's slices, so the result depends neither
on the thread count nor on the order of the cells. Every sum runs over the window in x-major order:
A_i and the statistics are bitwise those of :func:`.fields.prepare` and ``fields._box_stats``.

The hot loops index one row at a time with 0-based inner indices (row views): with that LLVM drops
the negative-index checks and vectorises them (measured: the adhesion part of mu 2.1x faster than
with 2-D offset indexing); the adhesion form and whether cell i has partners are dispatched outside
the loops (:func:`_mu_box`), so no loop carries a branch that does not depend on the site.
"""

import numpy as np
from numba import njit, prange

from . import D_AREA
from .fields import _box_stats, _interactions_u


@njit(cache=True, inline="always")
def adhesion_b_select(p, form, c):
    """b(phi) of MODEL §2 written with min/max/select (vectorisable); bitwise equal to
    :func:`.fields.adhesion_b` (tests/engine/test_heun.py checks it on a grid through every branch)."""
    if form == 0:
        q = max(p, 0.0)
        e = min(p - 1.0, c)
        return q * q if p <= 1.0 else (1.0 + 2.0 * e - e * e / c if p - 1.0 <= c else 1.0 + c)
    if form == 1:
        return p * p
    return p


@njit(cache=True, inline="always")
def adhesion_db_select(p, form, c):
    """b'(phi), as :func:`.fields.adhesion_db`, with min/max instead of branches (bitwise equal)."""
    if form == 0:
        return max(0.0, min(2.0 * p, 2.0 - 2.0 * (p - 1.0) / c))
    if form == 1:
        return 2.0 * p
    return 1.0


@njit(cache=True, inline="always")
def _mu_rows(pad, P2, T, mu, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, need_y, form):
    """mu on a box from its zero-ringed field ``pad``, P2 and T = S^n L S^n Y (MODEL §3); ``need_y``
    and ``form`` are compile-time constants at every call site (see :func:`_mu_box`)."""
    for a in range(sx):
        up = pad[a, 1:sy + 1]
        dn = pad[a + 2, 1:sy + 1]
        cm = pad[a + 1, 0:sy]
        c0 = pad[a + 1, 1:sy + 1]
        cp = pad[a + 1, 2:sy + 2]
        p2 = P2[a, 0:sy]
        mr = mu[a, 0:sy]
        if need_y:
            tr = T[a + h, h:h + sy]
            for b in range(sy):
                p = c0[b]
                lap = up[b] + dn[b] + cm[b] + cp[b] - 4.0 * p
                m = c_bulk * p * (1.0 - p) * (1.0 - 2.0 * p) - c_lap * lap - c_area * p + c_rep * p * p2[b]
                mr[b] = m - c_adh * adhesion_db_select(p, form, c) * tr[b]
        else:
            for b in range(sy):
                p = c0[b]
                lap = up[b] + dn[b] + cm[b] + cp[b] - 4.0 * p
                mr[b] = c_bulk * p * (1.0 - p) * (1.0 - 2.0 * p) - c_lap * lap - c_area * p + c_rep * p * p2[b]


@njit(cache=True)
def _mu_box(i, shape, params, work, need_y, area_i):
    """mu_i into ``work.mu[i]`` (the expression of ``fields._mu_cell``, A_i = ``area_i``)."""
    sx, sy = shape[i, 0], shape[i, 1]
    pad, P2, T, mu = work.pad[i], work.P2[i], work.T[i], work.mu[i]
    lam = params.lam
    a0 = params.area0
    c = params.cap
    h = params.halo
    c_bulk = params.gamma / lam * 8.0
    c_lap = 2.0 * params.gamma * lam
    c_area = 4.0 * params.mu / a0 * (1.0 - area_i / a0)
    c_rep = 4.0 * params.kappa / lam
    c_adh = 2.0 * lam
    if not need_y:
        _mu_rows(pad, P2, T, mu, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, False, 0)
    elif params.form == 0:
        _mu_rows(pad, P2, T, mu, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, True, 0)
    elif params.form == 1:
        _mu_rows(pad, P2, T, mu, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, True, 1)
    else:
        _mu_rows(pad, P2, T, mu, sx, sy, h, c_bulk, c_lap, c_area, c_rep, c_adh, c, True, 2)


@njit(cache=True, inline="always")
def _update_rows(pad, mu, k1, base, dst, w, sx, sy, J0v, inv_xi, vx, vy, coef, corrector, cell_mode, noise):
    """The stage's update on one box: k = -J0 mu - v . grad phi (local: v = mu grad phi / xi), then
    predictor dst = base + coef k (k1 <- k), corrector dst = base + coef (k1 + k); + w with noise."""
    for a in range(sx):
        up = pad[a, 1:sy + 1]
        dn = pad[a + 2, 1:sy + 1]
        cm = pad[a + 1, 0:sy]
        cp = pad[a + 1, 2:sy + 2]
        mr = mu[a, 0:sy]
        kr = k1[a, 0:sy]
        dr = dst[a, 0:sy]
        fr = dr if corrector else base[a, 0:sy]    # in place: one view, so LLVM sees no aliasing
        wr = w[a, 0:sy]
        for b in range(sy):
            gx = 0.5 * (dn[b] - up[b])
            gy = 0.5 * (cp[b] - cm[b])
            m = mr[b]
            if cell_mode:
                k = -J0v * m - (vx * gx + vy * gy)
            else:
                k = -J0v * m - m * (gx * gx + gy * gy) * inv_xi
            if corrector:
                v = fr[b] + coef * (kr[b] + k)
            else:
                kr[b] = k
                v = fr[b] + coef * k
            if noise:
                v += wr[b]
            dr[b] = v


@njit(cache=True, inline="always")
def _b_rows(f, u, sx, sy, form, c):
    """u = b(f) on a box (vectorised)."""
    for a in range(sx):
        fr = f[a, 0:sy]
        ur = u[a, 0:sy]
        for b in range(sy):
            ur[b] = adhesion_b_select(fr[b], form, c)


@njit(cache=True)
def _b_box(f, u, sx, sy, form, c):
    if form == 0:
        _b_rows(f, u, sx, sy, 0, c)
    elif form == 1:
        _b_rows(f, u, sx, sy, 1, c)
    else:
        _b_rows(f, u, sx, sy, 2, c)


@njit(cache=True)
def _update_box(pd, m_i, ki, base, di, wi, sx, sy, J0v, inv_xi, vx, vy, coef, corrector, cell_mode, noise):
    """:func:`_update_rows` with ``corrector`` made a compile-time constant (the two loops the
    default run needs); ``cell_mode`` and ``noise`` are loop-invariant (LLVM unswitches them)."""
    if corrector:
        _update_rows(pd, m_i, ki, base, di, wi, sx, sy, J0v, inv_xi, vx, vy, coef, True, cell_mode, noise)
    else:
        _update_rows(pd, m_i, ki, base, di, wi, sx, sy, J0v, inv_xi, vx, vy, coef, False, cell_mode, noise)


@njit(cache=True)
def _cell_velocity(pd, m_i, sx, sy, inv_xi):
    """The "cell" reading's v_i = (1/xi) sum_x mu_i grad phi_i, summed in x-major order."""
    vx = 0.0
    vy = 0.0
    for a in range(sx):
        for b in range(sy):
            m = m_i[a, b]
            vx += m * (0.5 * (pd[a + 2, b + 1] - pd[a, b + 1]))
            vy += m * (0.5 * (pd[a + 1, b + 2] - pd[a + 1, b]))
    return vx * inv_xi, vy * inv_xi


@njit(cache=True)
def _square_sum(f, sx, sy):
    """sum f^2 over the window, x-major (the order of fields.prepare)."""
    s = 0.0
    for a in range(sx):
        for b in range(sy):
            p = f[a, b]
            s += p * p
    return s


@njit(cache=True)
def _stage_cell(i, phi, src, u_src, area_src, origin, shape, pe, params, work, k1, w, dt, dst, u_dst, area_dst,
                diag, corrector, cell_mode, noise):
    """Cell i's part of :func:`heun_stage` (a plain function, so the parallel loop stays small: numba's
    parfor passes cost compile time in proportion to the loop body)."""
    sx, sy = shape[i, 0], shape[i, 1]
    if sx == 0 or sy == 0:                 # a removed cell: nothing to advance
        area_dst[i] = 0.0
        if corrector:
            _box_stats(dst, shape, i, diag)
        return
    J0v = params.J0
    inv_xi = 1.0 / params.xi
    coef = 0.5 * dt if corrector else dt
    need_y = _interactions_u(i, src, origin, shape, pe, params, work, u_src)
    _mu_box(i, shape, params, work, need_y, area_src[i])
    pd, m_i = work.pad[i], work.mu[i]
    vx = 0.0
    vy = 0.0
    if cell_mode:
        vx, vy = _cell_velocity(pd, m_i, sx, sy, inv_xi)
        work.vel[i, 0] = vx
        work.vel[i, 1] = vy
    wi = w[i] if noise else m_i            # m_i: a stand-in, never read without noise
    _update_box(pd, m_i, k1[i], phi[i], dst[i], wi, sx, sy, J0v, inv_xi, vx, vy, coef, corrector,
                cell_mode, noise)
    if corrector:
        _box_stats(dst, shape, i, diag)
        area_dst[i] = diag[i, D_AREA]
    else:
        area_dst[i] = _square_sum(dst[i], sx, sy)
    _b_box(dst[i], u_dst[i], sx, sy, params.form, params.cap)


@njit(cache=True, parallel=True)
def heun_stage(phi, src, u_src, area_src, origin, shape, pe, params, work, k1, w, dt, dst, u_dst, area_dst,
               diag, corrector, cell_mode, noise):
    """One Heun stage for every cell ("local" and "cell" readings; see the module docstring).

    Parameters
    ----------
    phi : (n_cells, Mx, My) float64, the fields at the start of the step (the corrector updates it).
    src : the stage's source field: ``phi`` (predictor) or phi* (corrector); same shape.
    u_src, area_src : b(src) (n_cells, Mx, My) and A_i of src (n_cells,).
    origin, shape : (n_cells, 2) int64.  pe : Partners.  params : Params.
    work : Work, with ``work.sum2`` the lattice sum of src^2 (``fields.scatter_sum``); ``pad``, ``P2``,
        ``Y``, ``T``, ``mu`` are scratch (``mu`` is left holding mu_i(src)), ``vel`` gets the "cell" velocities.
    k1 : (n_cells, Mx, My), written by the predictor, read by the corrector.
    w : (n_cells, Mx, My) noise increment, or an empty (0, ., .) array (no noise).
    dt : time step.
    dst : phi* (predictor) or ``phi`` itself (corrector), written on each window.
    u_dst, area_dst : b(dst) and A_i of dst, for the next stage.
    diag : (n_cells, N_DIAG); the corrector leaves the box statistics of the new phi there.
    corrector : False for the predictor, True for the corrector; cell_mode : the "cell" reading
        (``params.velocity == 1``); noise : w is the noise increment (``w.shape[0] == n_cells``).
    """
    for i in prange(phi.shape[0]):
        _stage_cell(i, phi, src, u_src, area_src, origin, shape, pe, params, work, k1, w, dt, dst,
                    u_dst, area_dst, diag, corrector, cell_mode, noise)


@njit(cache=True, parallel=True)
def refresh_moved(phi, shape, plan, params, u, area):
    """b(phi) and A_i again for the boxes that ``plan`` moved or resized (the others keep theirs)."""
    n = phi.shape[0]
    for i in prange(n):
        if plan[i, 0] == 0 and plan[i, 1] == 0 and plan[i, 2] == 0 and plan[i, 3] == 0:
            continue
        sx, sy = shape[i, 0], shape[i, 1]
        f = phi[i]
        s = 0.0
        for a in range(sx):
            for b in range(sy):
                p = f[a, b]
                s += p * p
        area[i] = s
        _b_box(f, u[i], sx, sy, params.form, params.cap)
