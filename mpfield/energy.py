"""Free energy F and its exact discrete derivative mu = dF/dphi (MODEL §2–3).

F = F_CH + F_area + F_rep + F_adh with

    F_CH   = sum_i (gamma/lam) sum_x [4 phi_i^2 (1 - phi_i)^2 + lam^2 |D phi_i|^2]
    F_area = sum_i mu (1 - A_i/(pi R^2))^2,     A_i = sum_x phi_i^2
    F_rep  = sum_i sum_{j != i} (kappa/lam) sum_x phi_i^2 phi_j^2            (ordered pairs)
    F_adh  = sum_i sum_{j in P_i} omega_ij lam sum_x D(S^n b(phi_i)) . D(S^n b(phi_j))

and mu_i = (gamma/lam) 8 phi(1-phi)(1-2phi) - 2 gamma lam L phi - (4 mu/(pi R^2))(1 - A/(pi R^2)) phi
+ (4 kappa/lam) phi sum_j phi_j^2 - 2 lam b'(phi) S^n L S^n Y_i,  Y_i = sum_{j in P_i} omega_ij b(phi_j).
The kernels live in :mod:`mpfield.kernels.fields`; this module packs parameters and work arrays.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels as K
from .kernels import fields
from .neighbours import Edges


def kernel_params(cfg) -> np.ndarray:
    """The float64 parameter vector of the kernels, indexed by the constants of mpfield.kernels."""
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
    """Preallocated work arrays for one tissue: (n_cells, B, B) and (n_cells, Be, Be) float64."""

    def __init__(self, n_cells: int, B: int, halo: int):
        Be = B + 2 * halo
        self.u = np.zeros((n_cells, B, B))
        self.area = np.zeros(n_cells)
        self.P2 = np.zeros((n_cells, B, B))
        self.Y = np.zeros((n_cells, Be, Be))
        self.T = np.zeros((n_cells, Be, Be))
        self.mu = np.zeros((n_cells, B, B))
        self.terms = np.zeros((n_cells, 4))


def _edge_args(edges: Edges, eomega: np.ndarray):
    return (edges.start, edges.nbr, eomega, edges.xp, edges.nxp, edges.yp, edges.nyp)


def chemical_potential(phi, edges: Edges, eomega, params, work: Workspace) -> np.ndarray:
    """mu_i on every box: (n_cells, B, B) float64 [energy per site], a view of ``work.mu``.

    eomega : (n_edges,) float64, omega_ij of each directed edge (0 if j not in P_i).
    """
    fields.prepare(phi, params, work.u, work.area)
    fields.chemical_potential(phi, work.u, work.area, *_edge_args(edges, eomega), params,
                              work.P2, work.Y, work.T, work.mu)
    return work.mu


def free_energy(phi, edges: Edges, eomega, params, work: Workspace) -> dict[str, float]:
    """The four terms of F and their total; per-cell terms summed in cell order (deterministic)."""
    fields.prepare(phi, params, work.u, work.area)
    fields.energy_terms(phi, work.u, work.area, *_edge_args(edges, eomega), params,
                        work.P2, work.Y, work.T, work.terms)
    out = {}
    for k, name in enumerate(("ch", "area", "rep", "adh")):
        s = 0.0
        for v in work.terms[:, k]:
            s += float(v)
        out[name] = s
    out["total"] = out["ch"] + out["area"] + out["rep"] + out["adh"]
    return out


def rhs(phi, edges: Edges, eomega, params, work: Workspace, out: np.ndarray) -> np.ndarray:
    """RHS = -J0 mu - v . grad phi into ``out`` (n_cells, B, B) (MODEL §3)."""
    fields.prepare(phi, params, work.u, work.area)
    fields.rhs(phi, work.u, work.area, *_edge_args(edges, eomega), params,
               work.P2, work.Y, work.T, work.mu, out)
    return out
