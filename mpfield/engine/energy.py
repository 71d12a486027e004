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

import numba
import numpy as np

from . import kernels as K
from .kernels import fields
from .kernels.chunks import even_bounds
from .neighbours import Edges


def kernel_params(cfg) -> K.Params:
    """The kernels' parameter structure (:data:`mpfield.engine.kernels.Params`) of a config."""
    m, a = cfg.model, cfg.adhesion
    return K.Params(gamma=float(m.gamma), lam=float(m.lam), mu=float(m.mu), kappa=float(m.kappa),
                    xi=float(m.xi), J0=float(m.J0), area0=float(math.pi * cfg.cells.R ** 2),
                    cap=float(a.cap), form=int(K.FORM_CODES[a.form]), n_smooth=int(a.n_smooth),
                    velocity=int(K.VELOCITY_CODES[m.velocity]), halo=int(cfg.halo))


class Workspace:
    """Preallocated work arrays for one tissue (float64), sized for a buffer of (Mx, My) boxes:
    (n_cells, Mx, My) per-box arrays, (n_cells, Mx + 2h, My + 2h) on the extended box, the
    zero-ringed (n_cells, Mx + 2, My + 2) copy of phi and the (Lx, Ly) lattice sum of phi^2.
    :meth:`fit` reallocates them when the buffer grows (their contents never carry over a step)."""

    def __init__(self, n_cells: int, Mx: int, My: int, halo: int, Lx: int, Ly: int):
        self.n_cells, self.halo = n_cells, halo
        self.area = np.zeros(n_cells)
        self.sum2 = np.zeros((Lx, Ly))
        self.press = np.zeros((Lx, Ly))
        self.vel = np.zeros((n_cells, 2))
        self.terms = np.zeros((n_cells, 4))
        self.dims = (0, 0)
        self.fit(Mx, My)

    def fit(self, Mx: int, My: int) -> None:
        """Make room for boxes up to (Mx, My) (no-op when they fit)."""
        if Mx <= self.dims[0] and My <= self.dims[1]:
            return
        Mx, My = max(Mx, self.dims[0]), max(My, self.dims[1])
        n, h = self.n_cells, self.halo
        self.u = np.zeros((n, Mx, My))
        self.P2 = np.zeros((n, Mx, My))
        self.Y = np.zeros((n, Mx + 2 * h, My + 2 * h))
        self.T = np.zeros((n, Mx + 2 * h, My + 2 * h))
        self.pad = np.zeros((n, Mx + 2, My + 2))
        self.mu = np.zeros((n, Mx, My))
        self.pm = np.zeros((n, Mx, My))
        m = min(numba.config.NUMBA_NUM_THREADS, n)    # one scratch per thread numba may run
        self.scratch = (np.zeros((m, Mx + 2, My + 2)), np.zeros((m, Mx, My)),
                        np.zeros((m, Mx + 2 * h, My + 2 * h)), np.zeros((m, Mx + 2 * h, My + 2 * h)),
                        np.zeros((m, Mx, My)))
        self.dims = (Mx, My)
        self.arrays = K.Work(self.u, self.area, self.P2, self.Y, self.T, self.pad, self.sum2, self.mu,
                             self.pm, self.press, self.vel, *self.scratch)


def partner_edges(edges: Edges, eomega: np.ndarray) -> K.Partners:
    """The interaction edges with their omega_ij as the kernels' Partners; the adhesion partners P_i
    are the edges with omega_ij != 0 (the kernels skip the others, so nothing is copied per step)."""
    return K.Partners(edges.start, edges.nbr, np.ascontiguousarray(eomega, dtype=np.float64), edges.xp,
                      edges.nxp, edges.yp, edges.nyp)


NO_TABLES = np.zeros((0, 1, 1))     # fields.prepare without the summed-area tables


def _prepare(phi, origin, shape, params, work, prepared=False):
    work.fit(phi.shape[1], phi.shape[2])
    if not prepared:
        fields.prepare(phi, shape, params, work.u, work.area, NO_TABLES, even_bounds(phi.shape[0]))
    fields.scatter_sum(phi, origin, shape, True, work.sum2)


def chemical_potential(phi, origin, shape, pedges, params, work: Workspace) -> np.ndarray:
    """mu_i on every box: (n_cells, Mx, My) float64 [energy per site], a view of ``work.mu``
    (valid on each cell's window).

    pedges : partner edges from :func:`partner_edges`.
    """
    _prepare(phi, origin, shape, params, work)
    fields.chemical_potential(phi, origin, shape, pedges, params, work.arrays)
    return work.mu


def free_energy(phi, origin, shape, pedges, params, work: Workspace) -> dict[str, float]:
    """The four terms of F and their total; per-cell terms summed in cell order (deterministic)."""
    _prepare(phi, origin, shape, params, work)
    fields.energy_terms(phi, origin, shape, pedges, params, work.arrays, work.terms)
    out = {}
    for k, name in enumerate(("ch", "area", "rep", "adh")):
        s = 0.0
        for v in work.terms[:, k]:
            s += float(v)
        out[name] = s
    out["total"] = out["ch"] + out["area"] + out["rep"] + out["adh"]
    return out


def rhs(phi, origin, shape, pedges, params, work: Workspace, out: np.ndarray,
        prepared: bool = False, bounds: np.ndarray | None = None) -> np.ndarray:
    """RHS = -J0 mu - v . grad phi into ``out`` (n_cells, Mx, My) (MODEL §3), on each window.

    The rigid velocities of the "cell" and "pressure" readings are left in ``work.vel``.
    ``prepared``: ``work.u`` and ``work.area`` already hold b(phi) and A_i of this ``phi`` (made in
    the pass that wrote it: :func:`fields.heun_predict`, or :func:`fields.prepare` with the tables).
    ``bounds``: the chunks of cells the kernels share among threads (the step's, weighted by their
    work: :func:`mpfield.engine.kernels.chunks.step_bounds`); default equal counts, one per thread.
    """
    _prepare(phi, origin, shape, params, work, prepared)
    if params.velocity == K.VELOCITY_PRESSURE:
        fields.interaction_terms(phi, origin, shape, pedges, params, work.arrays)
        fields.scatter_sum(work.pm, origin, shape, False, work.press)
        fields.pressure_rhs(phi, origin, shape, params, work.arrays, out)
    else:
        if bounds is None:
            bounds = even_bounds(phi.shape[0], min(numba.get_num_threads(), work.scratch[0].shape[0]))
        fields.rhs(phi, origin, shape, pedges, params, work.arrays, out, bounds)
    return out
