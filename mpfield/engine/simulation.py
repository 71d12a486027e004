"""The Python API of the engine: ``Simulation(Config)``.

    sim = Simulation(Config.from_dict({...}))   # hexagonal tissue at t = -equilibrate
    sim.advance(nsteps)
    sim.fields(), sim.centres(), sim.areas(), sim.neighbour_pairs(), sim.omega(), sim.box_shapes()
    sim.free_energy(), sim.chemical_potential()
    sim.alive(), sim.extrusions, sim.take_extrusions(), sim.extrude(cells)
    state = sim.state(); Simulation.from_state(cfg, state)

A removed (extruded) cell keeps its index: its box is 0 x 0 and its field 0, it has no neighbours, no
pin names it any more, it adds nothing to F, and its centre and area are NaN (``alive()`` is False).

``free_energy()``, ``chemical_potential()`` and ``omega()`` use the neighbour set, omega and pins of
the most recent step (before the first step: the set from the initial fields, omega0 and the pins
active at the current step) (MODEL §5).
"""

from __future__ import annotations

import numba
import numpy as np

from . import adhesion, boxes, energy, initial, neighbours
from ..errors import ConfigError
from .integrator import Stepper
from .state import TissueState, rng_from_array, rng_to_array

STATE_KEYS = ("phi", "origin", "pairs", "omega", "step", "rng")


def _describe(shape) -> str:
    u = np.unique(shape, axis=0)
    return ", ".join(f"{a} x {b}" for a, b in u[:4]) + (" ..." if len(u) > 4 else "")


class Simulation:
    """A tissue and its time stepper.

    Parameters
    ----------
    config : mpfield.Config
        Validated configuration.
    state : TissueState, optional
        Start from this state instead of the hexagonal lattice (see :meth:`from_state`).
    """

    def __init__(self, config, state: TissueState | None = None):
        self.config = config
        self._stepper = Stepper(config)
        self._taken = 0                  # extrusions handed out by take_extrusions
        if state is None:
            phi, origin = initial.hexagonal_tissue(config)
            shape = boxes.uniform_shape(config.n_cells, phi.shape[1])
            state = TissueState(phi, origin, shape, np.zeros((0, 2), np.int64), np.zeros(0), 0,
                                np.random.default_rng(config.run.seed))
            self._state = state
            self._reset_pairs()
        else:
            self._state = state

    # ---- construction from saved state -------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """Everything needed to continue bitwise, as a dict of numpy arrays (copies).

        phi (n_cells, Mx, My) float64 (the zero-padded box buffer), shape (n_cells, 2) int64 (each
        box's sides), origin (n_cells, 2) int64, pairs (n_pairs, 2) int64, omega (n_pairs,) float64
        (OU values, pins not applied), step () int64, t () float64, rng (6,) uint64 (PCG64 state).
        """
        s = self._state
        return {"phi": s.phi.copy(), "shape": s.shape.copy(), "origin": s.origin.copy(), "pairs": s.pairs.copy(),
                "omega": s.omega.copy(), "step": np.int64(s.step), "t": np.float64(self.t),
                "rng": rng_to_array(s.rng)}

    @classmethod
    def from_state(cls, config, state) -> "Simulation":
        """Rebuild a Simulation from :meth:`state` output (and the same config).

        A state without ``shape`` (written before adaptive boxes) has every box the size of its slice.
        A box of 0 x 0 is a removed cell (its slice must be all 0 and it must be in no pair).
        """
        missing = [k for k in STATE_KEYS if k not in state]
        if missing:
            raise ConfigError(f"state is missing {', '.join(missing)}")
        n = config.n_cells
        phi = np.array(state["phi"], dtype=np.float64, order="C")
        if phi.ndim != 3 or phi.shape[0] != n:
            raise ConfigError(f"state phi has shape {phi.shape}, config needs ({n}, Mx, My)")
        if "shape" in state:
            shape = np.array(state["shape"], dtype=np.int64).reshape(n, 2)
        else:
            shape = np.tile(np.array(phi.shape[1:], np.int64), (n, 1))
        removed = np.all(shape == 0, axis=1)
        if (np.any((shape < 1) & ~removed[:, None]) or np.any(shape[:, 0] > phi.shape[1])
                or np.any(shape[:, 1] > phi.shape[2])):
            raise ConfigError(f"state box shapes do not fit its phi buffer {phi.shape[1:]}")
        if config.box.auto and np.any(shape > np.array(config.box_limits)):
            raise ConfigError(f"state boxes ({_describe(shape)}) are larger than the config allows "
                              f"({config.box_limits[0]} x {config.box_limits[1]}, box.max and the domain)")
        for i, (sx, sy) in enumerate(shape):
            if np.any(phi[i, sx:, :]) or np.any(phi[i, :, sy:]):
                raise ConfigError(f"state phi of cell {i} is not 0 outside its {sx} x {sy} box")
        if not config.box.auto and np.any(shape[~removed] != config.box.size):
            raise ConfigError(f"state boxes are {_describe(shape)}, box.size = {config.box.size} needs every "
                              f"box {config.box.size} x {config.box.size} (use [init] from to change box mode)")
        pairs = np.array(state["pairs"], dtype=np.int64).reshape(-1, 2)
        omega = np.array(state["omega"], dtype=np.float64).reshape(-1)
        keys = pairs[:, 0] * n + pairs[:, 1]
        if (len(omega) != len(pairs) or np.any(pairs[:, 0] >= pairs[:, 1]) or np.any(pairs < 0)
                or np.any(pairs >= n) or np.any(np.diff(keys) <= 0)):
            raise ConfigError("state pairs/omega are inconsistent: pairs must be sorted, unique, i < j < "
                              f"n_cells = {n}, with one omega per pair")
        if len(pairs) and np.any(removed[pairs]):
            raise ConfigError("state pairs name a removed cell (a 0 x 0 box)")
        st = TissueState(phi, np.array(state["origin"], dtype=np.int64).reshape(n, 2), shape,
                         pairs, omega, int(state["step"]), rng_from_array(state["rng"]))
        return cls(config, st)

    # ---- time ---------------------------------------------------------------------------------
    @property
    def step_index(self) -> int:
        """Number of time steps taken since t = -equilibrate."""
        return self._state.step

    @property
    def t(self) -> float:
        """Time on the run clock: t = -equilibrate + step dt (t = 0: start of measurement)."""
        return self._stepper.time_of(self._state.step)

    def advance(self, nsteps: int, on_step=None) -> None:
        """Take ``nsteps`` time steps of dt; ``on_step(k)`` is called after each step if given.

        Raises SimulationError when a health check fails (the state is then the failed one).
        """
        nsteps = int(nsteps)
        if nsteps < 0:
            raise ValueError(f"nsteps must be >= 0, got {nsteps}")
        step = self._stepper.step
        threads = numba.get_num_threads()           # asked once: 18 us a call
        for _ in range(nsteps):
            step(self._state, threads)
            if on_step is not None:
                on_step(1)

    # ---- observers ----------------------------------------------------------------------------
    def _last_step(self) -> int:
        return max(self._state.step - 1, 0)

    def _interaction(self):
        s = self._state
        used, all_pairs, all_omega = self._stepper.partners(s.pairs, s.omega, self._last_step(), s.alive)
        edges = self._stepper.edges(s.origin, s.shape)
        eomega = neighbours.edge_omega(edges, all_pairs, all_omega, self.config.n_cells)
        return used, energy.partner_edges(edges, eomega)

    # ---- extrusion ----------------------------------------------------------------------------
    def alive(self) -> np.ndarray:
        """(n_cells,) bool: True for a cell in the tissue, False for one removed (extruded)."""
        return self._state.alive.copy()

    @property
    def extrusions(self) -> list:
        """Every :class:`~mpfield.engine.state.Extrusion` of this Simulation's steps (and
        :meth:`extrude` calls), in order; not part of :meth:`state` (the output file keeps them)."""
        return list(self._stepper.extrusions)

    def take_extrusions(self) -> list:
        """The extrusions not taken before (each once, in order): what a run loop writes out."""
        ev = self._stepper.extrusions
        out, self._taken = ev[self._taken:], len(ev)
        return out

    def extrude(self, cells) -> list:
        """Remove ``cells`` now, exactly as a collapsed cell is removed at the end of a step with
        ``cells.on_collapse = "extrude"`` (MODEL §5): field dropped, pairs and their omega forgotten,
        pins naming it ended. Returns the Extrusion events."""
        cells = sorted({int(i) for i in np.atleast_1d(cells)})
        alive = self._state.alive
        bad = [i for i in cells if not 0 <= i < self.config.n_cells or not alive[i]]
        if bad:
            raise ValueError(f"extrude: cells {bad} are not cells of the tissue (removed already, or out of range)")
        return self._stepper.remove(self._state, cells)

    def active_pins(self) -> tuple[np.ndarray, np.ndarray]:
        """Pins of the last step: pairs (n_pins, 2) int64 sorted, values (n_pins,) (a pin naming a removed
        cell has ended)."""
        return self._stepper.active_pins(self._last_step(), self._state.alive)

    def origins(self) -> np.ndarray:
        """(n_cells, 2) int64 unwrapped box origins."""
        return self._state.origin.copy()

    def boxes(self) -> np.ndarray:
        """(n_cells, Mx, My) float64 copy of the zero-padded box buffer (cell i's box is
        ``[i, :sx, :sy]`` with ``(sx, sy) = box_shapes()[i]``)."""
        return self._state.phi.copy()

    def box_shapes(self) -> np.ndarray:
        """(n_cells, 2) int64: the sides (sx, sy) of every cell's box."""
        return self._state.shape.copy()

    def fields(self) -> np.ndarray:
        """(n_cells, Lx, Ly) float64, x-major: every cell's field on the full lattice."""
        d = self.config.domain
        return boxes.to_lattice(self._state.phi, self._state.origin, d.Lx, d.Ly, self._state.shape)

    def set_fields(self, phi) -> None:
        """Replace the fields: (n_cells, Lx, Ly) -> a box per cell.

        Fixed boxes are centred on each cell's circular-mean centre; adaptive boxes ("auto") are
        the smallest on the size grid that hold every site with |phi| > box.shrink plus one
        (:func:`mpfield.engine.boxes.rebox`, the rule ``[init] from`` uses too). Each new origin is
        the periodic image nearest the old one, so centres stay continuous. The neighbour set is
        recomputed from the new fields (pairs kept keep their omega, new pairs start at the mean).
        Removed cells stay removed (their fields must be 0). Raises ValueError if a box would cut off
        phi above ``box.leak``.
        """
        cfg = self.config
        d, bx, n = cfg.domain, cfg.box, cfg.n_cells
        phi = np.asarray(phi, dtype=np.float64)
        if phi.shape != (n, d.Lx, d.Ly):
            raise ValueError(f"set_fields: phi must have shape {(n, d.Lx, d.Ly)}, got {phi.shape}")
        if not np.all(np.isfinite(phi)):
            raise ValueError("set_fields: phi has NaN or Inf values")
        gone = ~self._state.alive
        if np.any(phi[gone]):
            raise ValueError(f"set_fields: cells {np.flatnonzero(gone).tolist()} were removed; their fields must be 0")
        phi_b, origin, shape = boxes.rebox(phi, boxes.circular_centres(phi), self._state.origin, gone, bx,
                                           cfg.box_limits, nearest_image=True)
        self._state.phi = np.ascontiguousarray(phi_b)
        self._state.origin = origin
        self._state.shape = shape
        self._reset_pairs()

    def _reset_pairs(self) -> None:
        s, cfg = self._state, self.config
        edges = self._stepper.edges(s.origin, s.shape)
        pairs = neighbours.neighbour_pairs(s.phi, s.shape, edges, cfg.halo, cfg.neighbours.overlap)
        s.omega = adhesion.carry_over(s.pairs, s.omega, pairs, cfg.n_cells, cfg.adhesion.mean)
        s.pairs = pairs

    def set_omega(self, pairs, omega) -> None:
        """Set the OU value of current neighbour pairs ((M, 2) i < j, (M,)); others keep theirs."""
        s, n = self._state, self.config.n_cells
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        omega = np.broadcast_to(np.asarray(omega, dtype=float), (len(pairs),))
        keys = neighbours.pair_keys(s.pairs, n)
        new = neighbours.pair_keys(np.sort(pairs, axis=1), n)
        pos = np.searchsorted(keys, new)
        ok = (pos < len(keys)) & (keys[np.minimum(pos, len(keys) - 1)] == new) if len(keys) else np.zeros(len(new), bool)
        if not np.all(ok):
            raise ValueError(f"set_omega: pairs {pairs[~ok].tolist()} are not current neighbour pairs")
        s.omega = s.omega.copy()
        s.omega[pos] = omega

    def centres(self) -> np.ndarray:
        """(n_cells, 2) float64 unwrapped centres of mass [sites]; NaN for a removed cell."""
        return boxes.box_centres(self._state.phi, self._state.origin, self._state.shape)

    def areas(self) -> np.ndarray:
        """(n_cells,) float64, A_i = sum_x phi_i^2 [sites^2]; NaN for a removed cell."""
        a = boxes.box_areas(self._state.phi, self._state.shape)
        a[~self._state.alive] = np.nan
        return a

    def neighbour_pairs(self) -> np.ndarray:
        """(n_pairs, 2) int64, i < j, sorted: the geometric neighbours of the last step."""
        return self._state.pairs.copy()

    def omega(self) -> np.ndarray:
        """(n_pairs,) float64: omega of :meth:`neighbour_pairs` as used by the last step (pins applied)."""
        s = self._state
        used, _, _ = self._stepper.partners(s.pairs, s.omega, self._last_step(), s.alive)
        return used.copy()

    def free_energy(self) -> dict[str, float]:
        """F terms ``ch``, ``area``, ``rep``, ``adh`` and ``total`` of the current state (MODEL §2)."""
        _, pedges = self._interaction()
        st = self._stepper
        st.fit(self._state.phi.shape[1], self._state.phi.shape[2])
        s = self._state
        return energy.free_energy(s.phi, s.origin, s.shape, pedges, st.params, st.work)

    def chemical_potential(self) -> np.ndarray:
        """(n_cells, Lx, Ly) float64: mu_i = dF/dphi_i on cell i's box, 0 elsewhere (MODEL §3)."""
        _, pedges = self._interaction()
        st = self._stepper
        s = self._state
        st.fit(s.phi.shape[1], s.phi.shape[2])
        mu = energy.chemical_potential(s.phi, s.origin, s.shape, pedges, st.params, st.work)
        d = self.config.domain
        return boxes.to_lattice(mu, s.origin, d.Lx, d.Ly, s.shape)

    def cell_velocities(self) -> np.ndarray:
        """(n_cells, 2) float64 [sites / time]: the rigid velocity v_i of the "cell" or "pressure"
        reading on the current state (MODEL §3); the "local" reading has a velocity field, not one
        per cell, and raises ValueError."""
        if self.config.model.velocity == "local":
            raise ValueError("cell_velocities: model.velocity = 'local' has a velocity field "
                             "v_i(x) = mu_i grad phi_i / xi, not one velocity per cell")
        self._rhs()
        return self._stepper.work.vel.copy()

    def interaction_pressure(self) -> np.ndarray:
        """(Lx, Ly) float64: P(x) = sum_m phi_m mu_m^int of the current state (MODEL §3, "pressure")."""
        if self.config.model.velocity != "pressure":
            raise ValueError("interaction_pressure: only for model.velocity = 'pressure'")
        self._rhs()
        return self._stepper.work.press.copy()

    def _rhs(self) -> np.ndarray:
        _, pedges = self._interaction()
        st, s = self._stepper, self._state
        st.fit(s.phi.shape[1], s.phi.shape[2])
        out = np.zeros_like(s.phi)
        return energy.rhs(s.phi, s.origin, s.shape, pedges, st.params, st.work, out)
