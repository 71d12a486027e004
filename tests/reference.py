"""A plain full-lattice NumPy implementation of the mpfield model, written from MODEL.md alone.

No boxes: every cell's field lives on the whole periodic ``Lx x Ly`` lattice and every stencil is
built from ``np.roll``. It is slow and simple on purpose, so that the box engine (``mpfield``) can be
checked against it term by term (MODEL §2, §3) and step by step (MODEL §4, §5).

Conventions (MODEL §1): fields are ``(N, Lx, Ly)`` float64, x-major (axis 1 is x, axis 2 is y).
Adhesions are passed as a symmetric ``(N, N)`` matrix ``W`` with ``W[i, j] = omega_ij`` for every
``j in P_i`` (geometric neighbours plus active pins) and 0 otherwise; ``W`` is only used through
``P_i``, so a zero entry and "not a partner" are the same thing.

Only deterministic dynamics are implemented (``D_phi = 0``; the OU process only with ``sigma = 0``,
where it keeps every pair exactly at ``omega0``): that is all the engine comparison needs.
"""

from __future__ import annotations

import math

import numpy as np

X, Y = 1, 2  # lattice axes of an (N, Lx, Ly) stack


# ---- stencils (MODEL §2-3) -----------------------------------------------------------------------
def fwd(f, axis):
    """Forward difference D f(x) = f(x + e) - f(x), periodic."""
    return np.roll(f, -1, axis) - f


def central(f, axis):
    """Central difference (f(x + e) - f(x - e)) / 2, periodic."""
    return 0.5 * (np.roll(f, -1, axis) - np.roll(f, 1, axis))


def lap(f):
    """5-point Laplacian on the last two axes, periodic."""
    a, b = f.ndim - 2, f.ndim - 1
    return (np.roll(f, 1, a) + np.roll(f, -1, a) + np.roll(f, 1, b) + np.roll(f, -1, b) - 4.0 * f)


def smooth(f, n):
    """S^n with S the 3x3 binomial filter (1/16)[1 2 1; 2 4 2; 1 2 1] (separable), periodic."""
    a, b = f.ndim - 2, f.ndim - 1
    for _ in range(n):
        f = 0.25 * (np.roll(f, 1, a) + 2.0 * f + np.roll(f, -1, a))
        f = 0.25 * (np.roll(f, 1, b) + 2.0 * f + np.roll(f, -1, b))
    return f


# ---- adhesion profile b(phi) and b'(phi) (MODEL §2) -----------------------------------------------
def b_and_db(phi, form, cap):
    """u = b(phi) and b'(phi) for the three adhesion forms."""
    if form == "squared":
        return phi * phi, 2.0 * phi
    if form == "linear":
        return phi.copy(), np.ones_like(phi)
    if form != "regularised":
        raise ValueError(form)
    u = np.where(phi <= 0.0, 0.0, phi * phi)
    du = np.where(phi <= 0.0, 0.0, 2.0 * phi)
    e = phi - 1.0
    mid = (e > 0.0) & (e <= cap)
    top = e > cap
    u = np.where(mid, 1.0 + 2.0 * e - e * e / cap, u)
    du = np.where(mid, 2.0 - 2.0 * e / cap, du)
    u = np.where(top, 1.0 + cap, u)
    du = np.where(top, 0.0, du)
    return u, du


class RefModel:
    """Energy, chemical potential and one Heun step of MODEL §2-5 on the full lattice."""

    def __init__(self, cfg):
        m, a = cfg.model, cfg.adhesion
        self.cfg = cfg
        self.gamma, self.lam, self.mu_area, self.kappa = m.gamma, m.lam, m.mu, m.kappa
        self.xi, self.J0, self.velocity = m.xi, m.J0, m.velocity
        self.form, self.cap = a.form, a.cap
        self.n = int(a.smoothing) if a.form == "regularised" else 0
        self.A0 = math.pi * cfg.cells.R ** 2
        self.dt = 1.0 / cfg.time.substeps
        self.overlap = cfg.neighbours.overlap
        self.omega0 = a.mean
        self.pins = list(a.pins)
        self.t0 = -cfg.time.equilibrate
        if a.sigma != 0.0 or m.D_phi != 0.0:
            raise ValueError("the reference implements deterministic dynamics only (sigma = D_phi = 0)")

    # -- §2 ---------------------------------------------------------------------------------------
    def free_energy(self, phi, W):
        g, lam = self.gamma, self.lam
        ch = (g / lam) * float(np.sum(4.0 * phi ** 2 * (1.0 - phi) ** 2
                                      + lam ** 2 * (fwd(phi, X) ** 2 + fwd(phi, Y) ** 2)))
        A = np.sum(phi ** 2, axis=(1, 2))
        area = float(np.sum(self.mu_area * (1.0 - A / self.A0) ** 2))
        s2 = phi ** 2
        tot2 = s2.sum(axis=0)
        # sum_i sum_{j != i} phi_i^2 phi_j^2 = sum_i phi_i^2 (sum_j phi_j^2 - phi_i^2)
        rep = (self.kappa / lam) * float(np.sum(s2 * (tot2[None] - s2)))
        u, _ = b_and_db(phi, self.form, self.cap)
        Su = smooth(u, self.n)
        SY = np.einsum("ij,jxy->ixy", W, Su)  # S^n Y_i (S is linear)
        adh = lam * float(np.sum(fwd(Su, X) * fwd(SY, X) + fwd(Su, Y) * fwd(SY, Y)))
        return {"ch": ch, "area": area, "rep": rep, "adh": adh, "total": ch + area + rep + adh}

    # -- §3 ---------------------------------------------------------------------------------------
    def chemical_potential(self, phi, W):
        g, lam = self.gamma, self.lam
        mu = (g / lam) * 8.0 * phi * (1.0 - phi) * (1.0 - 2.0 * phi) - 2.0 * g * lam * lap(phi)
        A = np.sum(phi ** 2, axis=(1, 2))
        mu -= (4.0 * self.mu_area / self.A0) * (1.0 - A / self.A0)[:, None, None] * phi
        s2 = phi ** 2
        mu += (4.0 * self.kappa / lam) * phi * (s2.sum(axis=0)[None] - s2)
        u, du = b_and_db(phi, self.form, self.cap)
        Yf = np.einsum("ij,jxy->ixy", W, u)
        mu -= 2.0 * lam * du * smooth(lap(smooth(Yf, self.n)), self.n)
        return mu

    def interaction_mu(self, phi, W):
        """mu^int: the repulsion and adhesion parts of mu (MODEL §3, "pressure")."""
        lam = self.lam
        s2 = phi ** 2
        mi = (4.0 * self.kappa / lam) * phi * (s2.sum(axis=0)[None] - s2)
        u, du = b_and_db(phi, self.form, self.cap)
        Yf = np.einsum("ij,jxy->ixy", W, u)
        return mi - 2.0 * lam * du * smooth(lap(smooth(Yf, self.n)), self.n)

    def pressure(self, phi, W):
        """P(x) = sum_m phi_m mu_m^int on the lattice."""
        return np.sum(phi * self.interaction_mu(phi, W), axis=0)

    def cell_velocities(self, phi, W):
        """(N, 2) rigid velocities of the "cell" or "pressure" reading (MODEL §3)."""
        gx, gy = central(phi, X), central(phi, Y)
        if self.velocity == "pressure":
            f = self.pressure(phi, W)[None]
        elif self.velocity == "cell":
            f = self.chemical_potential(phi, W)
        else:
            raise ValueError("the local reading has no velocity per cell")
        return np.stack([np.sum(f * gx, axis=(1, 2)), np.sum(f * gy, axis=(1, 2))], axis=1) / self.xi

    def rhs(self, phi, W):
        mu = self.chemical_potential(phi, W)
        gx, gy = central(phi, X), central(phi, Y)
        if self.velocity == "local":
            adv = mu * (gx * gx + gy * gy) / self.xi
        else:
            v = self.cell_velocities(phi, W)
            adv = v[:, 0, None, None] * gx + v[:, 1, None, None] * gy
        return -self.J0 * mu - adv

    # -- §4 ---------------------------------------------------------------------------------------
    def overlaps(self, phi):
        N = phi.shape[0]
        flat = phi.reshape(N, -1)
        return flat @ flat.T

    def neighbour_pairs(self, phi):
        n = self.overlaps(phi)
        N = phi.shape[0]
        return [(i, j) for i in range(N) for j in range(i + 1, N) if n[i, j] >= self.overlap]

    def time(self, step):
        return self.t0 + step * self.dt

    def omega_matrix(self, pairs, t):
        """W for the neighbour pairs `pairs` at omega0 (sigma = 0), with the pins active at t."""
        N = self.cfg.n_cells
        W = np.zeros((N, N))
        for i, j in pairs:
            W[i, j] = W[j, i] = self.omega0
        for p in self.pins:
            if p.start <= t < p.end:
                i, j = p.pair
                W[i, j] = W[j, i] = p.omega
        return W

    # -- §5 ---------------------------------------------------------------------------------------
    def step(self, phi, step):
        """One step from phi at integer step `step`; returns (new phi, pairs used, W used)."""
        pairs = self.neighbour_pairs(phi)
        W = self.omega_matrix(pairs, self.time(step))
        k1 = self.rhs(phi, W)
        ps = phi + self.dt * k1
        k2 = self.rhs(ps, W)
        return phi + self.dt * 0.5 * (k1 + k2), pairs, W


# ---- initial condition (MODEL §6) ----------------------------------------------------------------
def hex_centres(cfg):
    nx, ny, Lx, Ly = cfg.cells.nx, cfg.cells.ny, cfg.domain.Lx, cfg.domain.Ly
    c = np.empty((nx * ny, 2))
    for iy in range(ny):
        for ix in range(nx):
            c[iy * nx + ix] = ((ix + 0.5 + 0.5 * (iy % 2)) * Lx / nx, (iy + 0.5) * Ly / ny)
    return c


def min_image(d, L):
    return d - L * np.round(d / L)


def disc(Lx, Ly, centre, r0, lam):
    """phi = (1 - tanh((r - r0)/lam))/2 with r the minimum-image distance to `centre`."""
    x = np.arange(Lx)[:, None]
    y = np.arange(Ly)[None, :]
    dx = min_image(x - centre[0], Lx)
    dy = min_image(y - centre[1], Ly)
    r = np.sqrt(dx * dx + dy * dy)
    return 0.5 * (1.0 - np.tanh((r - r0) / lam))


def circular_mean(phi):
    """Per-cell phi-weighted circular-mean centre on the periodic lattice, (N, 2) in [0, L)."""
    N, Lx, Ly = phi.shape
    out = np.empty((N, 2))
    for k, (L, ax) in enumerate(((Lx, (2,)), (Ly, (1,)))):
        w = phi.sum(axis=ax)  # (N, L)
        th = 2 * np.pi * np.arange(L) / L
        ang = np.arctan2(w @ np.sin(th), w @ np.cos(th))
        out[:, k] = (ang * L / (2 * np.pi)) % L
    return out


def psi6(centres, pairs, Lx, Ly):
    """|<psi6_j>| from centres (N, 2) and neighbour pairs, minimum-image separations (MODEL §7)."""
    N = len(centres)
    acc = np.zeros(N, complex)
    cnt = np.zeros(N)
    for i, j in pairs:
        d = centres[j] - centres[i]
        d = np.array([min_image(d[0], Lx), min_image(d[1], Ly)])
        th = math.atan2(d[1], d[0])
        acc[i] += np.exp(6j * th)
        acc[j] += np.exp(6j * (th + math.pi))
        cnt[i] += 1
        cnt[j] += 1
    return abs(np.mean(acc / np.maximum(cnt, 1)))
