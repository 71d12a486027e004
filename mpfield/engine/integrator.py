"""One time step of the model (MODEL §5): neighbours, OU, pins, Heun, re-centring, health checks."""

from __future__ import annotations

import logging
import math
import warnings

import numpy as np

from . import adhesion, energy, neighbours
from ..errors import SimulationError
from .kernels import fields
from .state import TissueState

logger = logging.getLogger(__name__)


class Stepper:
    """Advances a :class:`TissueState` in place; holds only the config and preallocated work arrays."""

    def __init__(self, cfg):
        self.cfg = cfg
        n, B = cfg.n_cells, cfg.box.size
        self.n_cells, self.B, self.halo = n, B, cfg.halo
        self.params = energy.kernel_params(cfg)
        self.work = energy.Workspace(n, B, cfg.halo, cfg.domain.Lx, cfg.domain.Ly)
        self.k1 = np.zeros((n, B, B))
        self.k2 = np.zeros((n, B, B))
        self.phi_star = np.zeros((n, B, B))
        self.w = np.zeros((n, B, B)) if cfg.model.D_phi > 0 else np.zeros((0, B, B))
        self.shift = np.zeros((n, 2), np.int64)
        self.diag = np.zeros((n, 8))
        self.pins = adhesion.PinSchedule.from_config(cfg.adhesion.pins, cfg.time.equilibrate,
                                                     cfg.time.substeps)
        self.area0 = math.pi * cfg.cells.R ** 2
        self._warned_squared = False
        self._edges_origin = None
        self._edges = None
        self.tables = np.zeros((n, B + 1, B + 1))

    # ---- pieces shared with Simulation's observers ------------------------------------------
    def time_of(self, step: int) -> float:
        """t = -t_equilibrate + step dt, from the integer step (never accumulated)."""
        return (step - self.cfg.time.n_equilibrate) / self.cfg.time.substeps

    def edges(self, origin) -> neighbours.Edges:
        """Interaction edges of these origins (cached: re-centring moves boxes only now and then)."""
        if self._edges_origin is None or not np.array_equal(origin, self._edges_origin):
            d = self.cfg.domain
            self._edges = neighbours.interaction_edges(origin, self.B, self.halo, d.Lx, d.Ly)
            self._edges_origin = origin.copy()
        return self._edges

    def partners(self, pairs, omega, step):
        """omega as used (pins applied) and the adhesion partner set P for ``step``."""
        pin_pairs, pin_value = self.pins.active(step)
        return adhesion.overlay(pairs, omega, pin_pairs, pin_value, self.n_cells)

    # ---- the step ---------------------------------------------------------------------------
    def step(self, st: TissueState) -> None:
        cfg, n = self.cfg, self.n_cells
        a = cfg.adhesion
        dt = cfg.dt
        # 1. neighbours from phi(t); lost pairs forget, new pairs start at omega0
        edges = self.edges(st.origin)
        pairs = neighbours.neighbour_pairs(st.phi, edges, self.halo, cfg.neighbours.overlap,
                                           self.tables)
        omega = adhesion.carry_over(st.pairs, st.omega, pairs, n, a.mean)
        # 2. OU increment for every current pair
        zeta = st.rng.standard_normal(len(pairs)) if a.sigma > 0 else None
        omega = adhesion.ou_step(omega, zeta, dt, a.mean, a.tau, a.sigma)
        st.pairs, st.omega = pairs, omega
        # 3. pins overlay; the partner set and omega are fixed for the whole step
        _, all_pairs, all_omega = self.partners(pairs, omega, st.step)
        if a.form == "squared" and not self._warned_squared and len(all_omega) \
                and np.abs(all_omega).max() > 0.6:
            self._warned_squared = True
            warnings.warn(f"adhesion.form = 'squared' with |omega| = {np.abs(all_omega).max():.3g} > 0.6: "
                          "the paper's literal adhesion is ill-posed above omega ~ 0.65 (docs/model.md); "
                          "use form = 'regularised'", RuntimeWarning, stacklevel=3)
        pedges = energy.partner_edges(edges, neighbours.edge_omega(edges, all_pairs, all_omega, n))
        # noise w = D_phi sqrt(dt) g(phi(t)) zeta, one draw per site per step
        if cfg.model.D_phi > 0:
            zeta_f = st.rng.standard_normal(st.phi.shape)
            fields.interface_noise(st.phi, zeta_f, cfg.model.D_phi * math.sqrt(dt), self.w)
        # 4. Heun predictor-corrector
        energy.rhs(st.phi, st.origin, pedges, self.params, self.work, self.k1)
        fields.heun_predict(st.phi, self.k1, self.w, dt, self.phi_star)
        energy.rhs(self.phi_star, st.origin, pedges, self.params, self.work, self.k2)
        fields.heun_correct(st.phi, self.k1, self.k2, self.w, dt)
        # 5. re-centring, then health checks
        fields.recentre(st.phi, self.shift, self.diag)
        st.origin += self.shift
        st.step += 1
        self.check_health(st.step, self.diag)

    def check_health(self, step: int, diag: np.ndarray) -> None:
        """Raise SimulationError on NaN/Inf, phi outside [-0.5, 1.5], area outside
        [0.05, 3] pi R^2, or phi above box.leak on a box border (MODEL §5, issue 2 item 7)."""
        t = self.time_of(step)
        where = f"step {step} (t = {t:.6g})"
        bad = np.flatnonzero(diag[:, 0] > 0)
        if len(bad):
            i = int(bad[0])
            raise SimulationError(
                f"{where}: cell {i} has NaN/Inf values in its field: the dynamics blew up "
                "(likely cause: an unstable adhesion form or a time step too large; try a larger "
                "time.substeps or adhesion.form = 'regularised')", step=step, t=t, cell=i, cause="nonfinite")
        out = np.flatnonzero((diag[:, 1] < -0.5) | (diag[:, 2] > 1.5))
        if len(out):
            i = int(out[0])
            raise SimulationError(
                f"{where}: cell {i} has phi in [{diag[i, 1]:.3g}, {diag[i, 2]:.3g}], outside [-0.5, 1.5] "
                "(likely cause: an adhesion instability; the literal 'squared' form is ill-posed above "
                "omega ~ 0.65, 'linear' above gamma; or a time step too large)",
                step=step, t=t, cell=i, cause="range")
        ratio = diag[:, 3] / self.area0
        out = np.flatnonzero((ratio < 0.05) | (ratio > 3.0))
        if len(out):
            i = int(out[0])
            why = "the cell vanished (squeezed out or dissolved)" if ratio[i] < 0.05 else \
                "the cell spread (adhesion beyond the negative-tension point, omega > ~4)"
            raise SimulationError(
                f"{where}: cell {i} has area A = {diag[i, 3]:.4g} = {ratio[i]:.3g} pi R^2, outside "
                f"[0.05, 3] pi R^2: {why}", step=step, t=t, cell=i, cause="area")
        out = np.flatnonzero(diag[:, 4] > self.cfg.box.leak)
        if len(out):
            i = int(out[0])
            B = self.B
            raise SimulationError(
                f"{where}: cell {i} has phi = {diag[i, 4]:.3g} > box.leak = {self.cfg.box.leak:g} on its "
                f"box border: the cell outgrew its {B} x {B} box; try box.size = {B + max(8, B // 4)}",
                step=step, t=t, cell=i, cause="leak")
