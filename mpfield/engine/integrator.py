"""One time step of the model (MODEL §5): neighbours, OU, pins, Heun, re-centring, health checks,
and (``cells.on_collapse = "extrude"``) the removal of collapsed cells at the end of the step."""

from __future__ import annotations

import logging
import math
import warnings

import numba
import numpy as np

from . import adhesion, energy, neighbours
from ..errors import SimulationError
from . import kernels as K
from .kernels import boxmoves, chunks, fields, pairs as pair_kernels
from .state import Extrusion, TissueState

logger = logging.getLogger(__name__)


class Stepper:
    """Advances a :class:`TissueState` in place; holds only the config and preallocated work arrays
    (sized for the state's box buffer and grown with it).

    Work arrays, all float64 unless said otherwise, n = n_cells, (Mx, My) the box buffer's sides
    (``dims``): ``work`` (:class:`~mpfield.engine.energy.Workspace`, the RHS's arrays); ``k1``,
    ``k2`` (n, Mx, My) the two Heun stages' RHS; ``phi_star`` (n, Mx, My) the predictor; ``w``
    (n, Mx, My) the field noise of the step, (0, Mx, My) without noise (model.D_phi = 0);
    ``tables`` (n, Mx + 1, My + 1) the summed-area tables of phi^2 behind the overlaps;
    ``plan`` (n, 4) int64 the box moves (sites added on the -x, +x, -y, +y sides); ``diag``
    (n, N_DIAG) the per-box statistics the health checks read (columns ``kernels.D_*``). Their
    contents never carry over from one step to the next.
    """

    def __init__(self, cfg):
        self.cfg = cfg
        n = cfg.n_cells
        self.n_cells, self.halo = n, cfg.halo
        self.params = energy.kernel_params(cfg)
        self.work = energy.Workspace(n, 1, 1, cfg.halo, cfg.domain.Lx, cfg.domain.Ly)
        self.dims = (0, 0)                         # (Mx, My) the per-box work arrays are sized for
        self.plan = np.zeros((n, 4), np.int64)     # box moves: sites added on -x, +x, -y, +y
        self.diag = np.zeros((n, K.N_DIAG))        # per-box statistics, columns kernels.D_*
        self.pins = adhesion.PinSchedule.from_config(cfg.adhesion.pins, cfg.time.equilibrate,
                                                     cfg.time.substeps)
        self.area0 = math.pi * cfg.cells.R ** 2
        self.collapse_ratio = float(cfg.cells.extrude_area)
        self.extrude = cfg.cells.on_collapse == "extrude"
        self.extrusions: list[Extrusion] = []     # every removal this stepper made, in order
        b = cfg.box
        lx, ly = cfg.box_limits
        self.limits = K.BoxLimits(min_side=int(b.min), max_x=int(lx), max_y=int(ly), step=int(b.step))
        self.thresholds = K.BoxThresholds(grow=float(b.grow), shrink=float(b.shrink))
        self._warned_squared = False
        self._edges_key = None
        self._edges = None
        self.bounds = np.zeros((chunks.N_CHUNK_KINDS, 2), np.int64)   # the step's chunks of cells
        self.bounds[:, -1] = n                     # one chunk: every cell
        self._index_key = None                     # (edges, pair bytes) of the edge -> pair index
        self._index = None

    def fit(self, Mx: int, My: int) -> None:
        """Work arrays for a box buffer of (Mx, My) (grown only, never shrunk)."""
        if Mx <= self.dims[0] and My <= self.dims[1]:
            return
        Mx, My = max(Mx, self.dims[0]), max(My, self.dims[1])
        n = self.n_cells
        self.work.fit(Mx, My)
        self.k1 = np.zeros((n, Mx, My))            # RHS(phi), the predictor's stage
        self.k2 = np.zeros((n, Mx, My))            # RHS(phi*), the corrector's stage
        self.phi_star = np.zeros((n, Mx, My))      # phi* = phi + dt k1 + w
        # the step's noise w; (0, Mx, My) without it: the Heun kernels then add nothing
        self.w = np.zeros((n, Mx, My)) if self.cfg.model.D_phi > 0 else np.zeros((0, Mx, My))
        self.tables = np.zeros((n, Mx + 1, My + 1))  # summed-area tables of phi^2 (the overlaps)
        self.dims = (Mx, My)

    # ---- pieces shared with Simulation's observers ------------------------------------------
    def time_of(self, step: int) -> float:
        """t = -t_equilibrate + step dt, from the integer step (never accumulated)."""
        return (step - self.cfg.time.n_equilibrate) / self.cfg.time.substeps

    def edges(self, origin, shape) -> neighbours.Edges:
        """Interaction edges of these boxes (cached: boxes move only now and then)."""
        key = origin.tobytes() + shape.tobytes()      # both (n, 2) int64: equal bytes, equal boxes
        if key != self._edges_key:
            d = self.cfg.domain
            self._edges = neighbours.interaction_edges(origin, shape, self.halo, d.Lx, d.Ly)
            self._edges_key = key
        return self._edges

    def edge_omega(self, edges: neighbours.Edges, pairs: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """omega_ij of each interaction edge from the sorted pairs (as :func:`neighbours.edge_omega`),
        the edge -> pair index kept while the edges and the pairs stay the same (most steps: only
        omega changes)."""
        pairs = np.ascontiguousarray(pairs, dtype=np.int64).reshape(-1, 2)
        key = pairs.tobytes()
        if self._index_key is None or self._index_key[0] is not edges or self._index_key[1] != key:
            self._index = pair_kernels.edge_pair_index(edges.start, edges.nbr, pairs, self.n_cells)
            self._index_key = (edges, key)
        return pair_kernels.values_at(self._index, np.ascontiguousarray(omega, dtype=np.float64))

    def chunk_bounds(self, st: TissueState, edges: neighbours.Edges, threads: int | None = None) -> np.ndarray:
        """The step's chunks of cells, one per thread (``threads``, default ``numba.get_num_threads()``,
        which costs 18 us a call; at most the RHS's scratch arrays), of about equal work for each kind
        of pass (rows ``chunks.CHUNK_*``, from the boxes, the edges and the pairs at the step's start:
        :func:`chunks.step_bounds`). They change only how the work is shared, never a result."""
        if threads is None:
            threads = numba.get_num_threads()
        nt = max(1, min(threads, self.work.scratch[0].shape[0], self.n_cells))
        if self.bounds.shape[1] != nt + 1:
            self.bounds = np.zeros((chunks.N_CHUNK_KINDS, nt + 1), np.int64)
            self.bounds[:, -1] = self.n_cells
        if nt > 1:                                  # one chunk is every cell: nothing to weigh
            chunks.step_bounds(st.shape, edges.start, edges.nbr, st.pairs, self.bounds)
        return self.bounds

    def active_pins(self, step, alive=None):
        """Pins active during ``step`` (pairs, values), without those naming a removed cell."""
        pin_pairs, pin_value = self.pins.active(step)
        if alive is not None and len(pin_pairs) and not np.all(alive[pin_pairs]):
            ok = np.all(alive[pin_pairs], axis=1)
            pin_pairs, pin_value = pin_pairs[ok], pin_value[ok]
        return pin_pairs, pin_value

    def partners(self, pairs, omega, step, alive=None):
        """omega as used (pins applied) and the adhesion partner set P for ``step`` (pins that name a
        removed cell have ended)."""
        pin_pairs, pin_value = self.active_pins(step, alive)
        return adhesion.overlay(pairs, omega, pin_pairs, pin_value, self.n_cells)

    # ---- the step ---------------------------------------------------------------------------
    def step(self, st: TissueState, threads: int | None = None) -> None:
        """Advance ``st`` by one time step dt (MODEL §5), in place, on ``threads`` threads (default
        ``numba.get_num_threads()``; a loop of steps asks once), in this order:

        1. neighbours: the pairs with overlap n_ij >= neighbours.overlap in phi(t) (MODEL §4); pairs
           kept keep their OU value, lost pairs forget it, new pairs start at adhesion.mean;
        2. OU update of omega for every current pair (one normal draw per pair when adhesion.sigma > 0);
        3. pins overlaid on omega, giving the adhesion partners and omega_ij fixed for the whole step
           (a warning, once, for the literal "squared" form above |omega| = 0.6);
        4. Heun: with model.D_phi > 0 first the noise w = D_phi sqrt(dt) g(phi) zeta (one draw per
           box site, cell by cell, x-major); then k1 = RHS(phi), phi* = phi + dt k1 + w,
           k2 = RHS(phi*), phi <- phi + dt (k1 + k2)/2 + w;
        5. box moves (:meth:`move_boxes`): fixed boxes re-centred, adaptive boxes grown or shrunk
           per side (the buffer enlarged when a box outgrows it); then the step counter advances;
        6. health checks (:meth:`check_health`) on the moved boxes, which raise SimulationError or,
           with cells.on_collapse = "extrude", remove the collapsed cells.

        The random draws come from ``st.rng`` in this order (OU, then field noise).
        """
        cfg, n = self.cfg, self.n_cells
        a = cfg.adhesion
        dt = cfg.dt
        self.fit(st.phi.shape[1], st.phi.shape[2])
        # 1. neighbours from phi(t); lost pairs forget, new pairs start at omega0
        edges = self.edges(st.origin, st.shape)
        bounds = self.chunk_bounds(st, edges, threads)
        b_sites = bounds[chunks.CHUNK_SITES]
        # b(phi), A_i (the predictor's RHS) and the summed-area tables (the overlaps) in one pass
        fields.prepare(st.phi, st.shape, self.params, self.work.u, self.work.area, self.tables, b_sites)
        pairs = neighbours.neighbour_pairs(st.phi, st.shape, edges, self.halo, cfg.neighbours.overlap,
                                           self.tables, tables_filled=True, bounds=bounds[chunks.CHUNK_PAIRS])
        omega = adhesion.carry_over(st.pairs, st.omega, pairs, n, a.mean)
        # 2. OU increment for every current pair
        zeta = st.rng.standard_normal(len(pairs)) if a.sigma > 0 else None
        omega = adhesion.ou_step(omega, zeta, dt, a.mean, a.tau, a.sigma)
        st.pairs, st.omega = pairs, omega
        # 3. pins overlay; the partner set and omega are fixed for the whole step
        _, all_pairs, all_omega = self.partners(pairs, omega, st.step, st.alive)
        if a.form == "squared" and not self._warned_squared and len(all_omega) \
                and np.abs(all_omega).max() > 0.6:
            self._warned_squared = True
            warnings.warn(f"adhesion.form = 'squared' with |omega| = {np.abs(all_omega).max():.3g} > 0.6: "
                          "the paper's literal adhesion is ill-posed above omega ~ 0.65 (docs/model.md); "
                          "use form = 'regularised'", RuntimeWarning, stacklevel=3)
        pedges = energy.partner_edges(edges, self.edge_omega(edges, all_pairs, all_omega))
        # noise w = D_phi sqrt(dt) g(phi(t)) zeta, one draw per box site per step (cell by cell, x-major)
        if cfg.model.D_phi > 0:
            sizes = st.shape[:, 0] * st.shape[:, 1]
            offset = np.zeros(n + 1, np.int64)
            np.cumsum(sizes, out=offset[1:])
            zeta_f = st.rng.standard_normal(int(offset[-1]))
            fields.interface_noise(st.phi, st.shape, zeta_f, offset, cfg.model.D_phi * math.sqrt(dt), self.w)
        # 4. Heun predictor-corrector
        energy.rhs(st.phi, st.origin, st.shape, pedges, self.params, self.work, self.k1, prepared=True,
                   bounds=b_sites)
        fields.heun_predict(st.phi, st.shape, self.k1, self.w, dt, self.phi_star, self.params, self.work.u,
                            self.work.area, b_sites)
        energy.rhs(self.phi_star, st.origin, st.shape, pedges, self.params, self.work, self.k2, prepared=True,
                   bounds=b_sites)
        fields.heun_correct(st.phi, st.shape, self.k1, self.k2, self.w, dt, self.diag, b_sites)   # + box statistics
        # 5. re-centring (fixed boxes) or per-side resizing (auto), then health checks (which remove
        # the collapsed cells when cells.on_collapse = "extrude")
        self.move_boxes(st, stats_ready=True)
        st.step += 1
        self.check_health(st, self.diag)

    def remove(self, st: TissueState, cells) -> list[Extrusion]:
        """Remove ``cells`` from the tissue (an extrusion, MODEL §5): each one's field is dropped (its
        slice zeroed, its box 0 x 0; it keeps its index and origin), its neighbour pairs and their OU
        values are forgotten, and pins that name it end. Returns (and records) the events."""
        cells = sorted(int(i) for i in cells)
        n_steps = st.step
        pairs = st.pairs
        area = boxes_area(st.phi, st.shape, cells)
        p = self.pins
        pending = (p.stop > n_steps) & np.all(st.alive[p.pairs], axis=1)   # active now or still to come
        out = []
        for i in cells:
            nb = tuple(sorted(int(x) for x in np.concatenate([pairs[pairs[:, 0] == i, 1], pairs[pairs[:, 1] == i, 0]])))
            live = np.flatnonzero(np.any(p.pairs == i, axis=1) & pending)
            ended = tuple((int(p.pairs[k, 0]), int(p.pairs[k, 1])) for k in live)
            out.append(Extrusion(n_steps, self.time_of(n_steps), i, area[i], area[i] / self.area0, nb, ended))
        for i in cells:
            st.phi[i] = 0.0
            st.shape[i] = 0
        keep = ~np.isin(pairs, cells).any(axis=1)
        st.pairs, st.omega = pairs[keep], st.omega[keep]
        for e in out:
            for pair in e.pins_ended:
                logger.warning("step %d (t = %.6g): the pin on cells %s ends: cell %d was extruded",
                               e.step, e.t, list(pair), e.cell)
        self.extrusions.extend(out)
        return out

    def move_boxes(self, st: TissueState, stats_ready: bool = False) -> None:
        """MODEL §5 step 5: plan every box's move from the state alone, make room, apply it.
        ``stats_ready``: ``self.diag`` already holds the statistics of these boxes (the corrector made them)."""
        if self.cfg.box.auto:
            mx, my = boxmoves.adapt_plan(st.phi, st.shape, self.limits, self.thresholds, self.diag, self.plan,
                                         stats_ready)
            if mx > st.phi.shape[1] or my > st.phi.shape[2]:
                st.phi = grow_buffer(st.phi, mx, my, self.limits.max_x, self.limits.max_y)
                self.fit(st.phi.shape[1], st.phi.shape[2])
        else:
            boxmoves.recentre_plan(st.phi, st.shape, self.diag, self.plan, stats_ready)
        boxmoves.apply_plan(st.phi, st.origin, st.shape, self.plan, self.diag)

    def check_health(self, st: TissueState, diag: np.ndarray) -> None:
        """Raise SimulationError on NaN/Inf, phi outside [-0.5, 1.5], area outside
        [extrude_area, 3] pi R^2, or phi above box.leak on a box border (MODEL §5). With
        ``cells.on_collapse = "extrude"`` a cell below extrude_area is removed instead (once NaN and
        range have passed), and the remaining checks judge the cells left. Removed cells are skipped."""
        if pair_kernels.health_ok(diag, st.shape, self.collapse_ratio * self.area0, 3.0 * self.area0,
                                  float(self.cfg.box.leak)):
            return                    # the common case, in one kernel pass
        lo, hi = diag[:, K.D_MIN].min(), diag[:, K.D_MAX].max()
        area = diag[:, K.D_AREA]
        if st.shape[:, 0].min() == 0:                 # removed cells (0 x 0 boxes): nothing to judge
            area = np.where(st.alive, area, self.area0)
        ar_lo, ar_hi = area.min(), area.max()
        if (diag[:, K.D_BAD].max() == 0 and lo >= -0.5 and hi <= 1.5 and ar_lo >= self.collapse_ratio * self.area0
                and ar_hi <= 3.0 * self.area0 and diag[:, K.D_EDGE].max() <= self.cfg.box.leak):
            return                    # the common case: every check passes (NaN fails every comparison)
        step = st.step
        t = self.time_of(step)
        where = f"step {step} (t = {t:.6g})"
        form = self.cfg.adhesion.form
        bad = np.flatnonzero(diag[:, K.D_BAD] > 0)
        if len(bad):
            i = int(bad[0])
            cure = ("a larger time.substeps or adhesion.form = 'regularised'" if form != "regularised"
                    else "a larger time.substeps, or a smaller adhesion.sigma or adhesion.cap")
            raise SimulationError(
                f"{where}: cell {i} has NaN/Inf values in its field: the dynamics blew up "
                f"(likely cause: the adhesion (form = '{form}') or a time step too large; try {cure})",
                step=step, t=t, cell=i, cause="nonfinite")
        out = np.flatnonzero((diag[:, K.D_MIN] < -0.5) | (diag[:, K.D_MAX] > 1.5))
        if len(out):
            i = int(out[0])
            why = {"squared": "the literal 'squared' form is ill-posed above omega ~ 0.65: use form = 'regularised'",
                   "linear": "the 'linear' form is ill-posed above omega ~ gamma: use form = 'regularised'"}.get(
                form, f"omega far beyond gamma (adhesion.sigma = {self.cfg.adhesion.sigma:g}; the "
                      f"'{form}' form is well-posed, but strong adhesion still needs a smaller time step)")
            raise SimulationError(
                f"{where}: cell {i} has phi in [{diag[i, K.D_MIN]:.3g}, {diag[i, K.D_MAX]:.3g}], outside [-0.5, 1.5] "
                f"(likely cause: an adhesion instability, {why}; or a time step too large: a larger time.substeps)",
                step=step, t=t, cell=i, cause="range")
        thr = self.collapse_ratio
        ratio = area / self.area0
        low = np.flatnonzero(ratio < thr)
        if len(low) and self.extrude:
            self.remove(st, low)
            ratio = np.where(st.alive, ratio, 1.0)
        out = np.flatnonzero((ratio < thr) | (ratio > 3.0))
        if len(out):
            i = int(out[0])
            why = ("the cell vanished (squeezed out or dissolved; cells.on_collapse = 'extrude' removes such a "
                   "cell and goes on)") if ratio[i] < thr else \
                "the cell spread (adhesion beyond the negative-tension point, omega > ~4)"
            raise SimulationError(
                f"{where}: cell {i} has area A = {diag[i, K.D_AREA]:.4g} = {ratio[i]:.3g} pi R^2, outside "
                f"[{thr:g}, 3] pi R^2: {why}", step=step, t=t, cell=i, cause="area")
        out = np.flatnonzero((diag[:, K.D_EDGE] > self.cfg.box.leak) & st.alive)
        if len(out):
            i = int(out[0])
            side = SIDES[int(diag[i, K.D_EDGE_SIDE])]
            sx, sy = int(st.shape[i, 0]), int(st.shape[i, 1])
            if self.cfg.box.auto:
                ax = 0 if side in ("-x", "+x") else 1
                lim = self.cfg.box_limits[ax]
                size = (sx, sy)[ax]
                if size + self.cfg.box.step <= lim:
                    hint = (f"both sides of its {sx} x {sy} box along {side[1]} passed box.grow and only one "
                            f"step fits below the largest side {lim}")
                elif self.cfg.box.max is not None and lim < self.cfg.domain_box_limits[ax]:
                    hint = f"its {sx} x {sy} box cannot grow past box.max = {self.cfg.box.max} along {side[1]}; raise box.max"
                else:
                    hint = (f"its {sx} x {sy} box cannot grow past {lim} along {side[1]}, the most the "
                            "domain allows")
            else:
                B = sx
                hint = f"the cell outgrew its {B} x {B} box; use box.size = 'auto' or box.size = {B + max(8, B // 4)}"
            raise SimulationError(
                f"{where}: cell {i} has phi = {diag[i, K.D_EDGE]:.3g} > box.leak = {self.cfg.box.leak:g} on the "
                f"{side} side of its box: {hint}", step=step, t=t, cell=i, cause="leak")


SIDES = ("-x", "+x", "-y", "+y")        # names of the kernels' SIDE_* codes (D_EDGE_SIDE)


def boxes_area(phi: np.ndarray, shape: np.ndarray, cells) -> dict[int, float]:
    """A_i = sum over the window of phi_i^2 for the given cells, in the kernels' serial order."""
    m = np.empty((phi.shape[0], 4))
    boxmoves.box_moments(phi, shape, m)
    return {int(i): float(m[i, 3]) for i in cells}


def grow_buffer(phi: np.ndarray, Mx: int, My: int, cap_x: int, cap_y: int) -> np.ndarray:
    """A zero-padded copy of the box buffer with room for boxes up to (Mx, My), plus up to 8 sites
    of headroom per axis (never past the largest box, ``cap``), so that a growing tissue reallocates
    now and then, not every step. The buffer's size never changes a result: kernels visit only
    the windows."""
    n, ox, oy = phi.shape
    nx = max(ox, Mx, min(Mx + 8, cap_x))
    ny = max(oy, My, min(My + 8, cap_y))
    out = np.zeros((n, nx, ny))
    out[:, :ox, :oy] = phi
    return out
