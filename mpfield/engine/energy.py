"""Free energy F and its exact discrete derivative mu = dF/dphi (MODEL §2–3).

F = F_CH + F_area + F_rep + F_adh with

    F_CH   = sum_i (gamma/lam) sum_x [4 phi_i^2 (1 - phi_i)^2 + lam^2 |D phi_i|^2]
    F_area = sum_i mu (1 - A_i/(pi R^2))^2,     A_i = sum_x phi_i^2
    F_rep  = sum_i sum_{j != i} (kappa/lam) sum_x phi_i^2 phi_j^2            (ordered pairs)
    F_adh  = sum_i sum_{j in P_i} omega_ij lam sum_x D(S^n b(phi_i)) . D(S^n b(phi_j))

and mu_i = (gamma/lam) 8 phi(1-phi)(1-2phi) - 2 gamma lam L phi - (4 mu/(pi R^2))(1 - A/(pi R^2)) phi
+ (4 kappa/lam) phi sum_j phi_j^2 - 2 lam b'(phi) S^n L S^n Y_i,  Y_i = sum_{j in P_i} omega_ij b(phi_j).
The kernels live in :mod:`mpfield.engine.kernels.fields`; this module packs parameters and work arrays.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels as K
from .kernels import fields
from .neighbours import Edges


def kernel_params(cfg) -> np.ndarray:
    """The float64 parameter vector of the kernels, indexed by the constants of mpfield.engine.kernels."""
    m, a = cfg.model, cfg.adhesion
    p = np.zeros(K.N_PARAMS)
    p[K.GAMMA], p[K.LAM], p[K.MU], p[K.KAPPA] = m.gamma, m.lam, m.mu, m.kappa
    p[K.XI], p[K.J0] = m.xi, m.J0
    p[K.AREA0] = math.pi * cfg.cells.R ** 2
    p[K.CAP] = a.cap
    p[K.FORM] = K.FORM_CODES[a.form]
    p[K.NSMOOTH] = a.n_smooth
    p[K.VELOCITY] = K.VELOCITY_CODES[m.velocity]
    p[K.HALO] = cfg.halo
    return p


class Workspace:
    """Preallocated work arrays for one tissue (float64): (n_cells, B, B), (n_cells, Be, Be),
    the zero-ringed (n_cells, B + 2, B + 2) copy of phi, and the (Lx, Ly) lattice sum of phi^2."""

    def __init__(self, n_cells: int, B: int, halo: int, Lx: int, Ly: int):
        Be = B + 2 * halo
        self.u = np.zeros((n_cells, B, B))
        self.area = np.zeros(n_cells)
        self.P2 = np.zeros((n_cells, B, B))
        self.Y = np.zeros((n_cells, Be, Be))
        self.T = np.zeros((n_cells, Be, Be))
        self.pad = np.zeros((n_cells, B + 2, B + 2))
        self.sum2 = np.zeros((Lx, Ly))
        self.mu = np.zeros((n_cells, B, B))
        self.terms = np.zeros((n_cells, 4))

    @property
    def arrays(self):
        return (self.P2, self.Y, self.T, self.pad)


def partner_edges(edges: Edges, eomega: np.ndarray):
    """The directed edges with omega_ij != 0 (the adhesion partners P_i), as the kernels' tuple."""
    keep = eomega != 0.0
    n_cells = len(edges.start) - 1
    counts = np.bincount(edges.src[keep], minlength=n_cells)
    start = np.zeros(n_cells + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    return (start, edges.nbr[keep], eomega[keep], edges.xp[keep], edges.nxp[keep],
            edges.yp[keep], edges.nyp[keep])


def _prepare(phi, origin, params, work):
    fields.prepare(phi, params, work.u, work.area)
    Lx, Ly = work.sum2.shape
    fields.scatter_squares(phi, origin, Lx, Ly, work.sum2)


def chemical_potential(phi, origin, pedges, params, work: Workspace) -> np.ndarray:
    """mu_i on every box: (n_cells, B, B) float64 [energy per site], a view of ``work.mu``.

    pedges : partner edges from :func:`partner_edges`.
    """
    _prepare(phi, origin, params, work)
    fields.chemical_potential(phi, work.u, work.area, origin, work.sum2, pedges, params,
                              work.arrays, work.mu)
    return work.mu


def free_energy(phi, origin, pedges, params, work: Workspace) -> dict[str, float]:
    """The four terms of F and their total; per-cell terms summed in cell order (deterministic)."""
    _prepare(phi, origin, params, work)
    fields.energy_terms(phi, work.u, work.area, origin, work.sum2, pedges, params, work.arrays,
                        work.terms)
    out = {}
    for k, name in enumerate(("ch", "area", "rep", "adh")):
        s = 0.0
        for v in work.terms[:, k]:
            s += float(v)
        out[name] = s
    out["total"] = out["ch"] + out["area"] + out["rep"] + out["adh"]
    return out


def rhs(phi, origin, pedges, params, work: Workspace, out: np.ndarray) -> np.ndarray:
    """RHS = -J0 mu - v . grad phi into ``out`` (n_cells, B, B) (MODEL §3)."""
    _prepare(phi, origin, params, work)
    fields.rhs(phi, work.u, work.area, origin, work.sum2, pedges, params, work.arrays, work.mu, out)
    return out
