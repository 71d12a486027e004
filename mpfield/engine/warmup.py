"""Compiling the kernels before a run: is the cache cold, and the compile split over two processes.

numba compiles each kernel the first time it is called and keeps the machine code in its cache
(``cache=True``), so only the first run on a machine (or after an upgrade) pays for it. That first
compile is serial in one process; :func:`compile_kernels` splits it in two: a child process compiles
the right-hand side, the energy terms and the Heun updates — the largest kernels — from arrays of
the right types (:func:`compile_stage_kernels`), while this process compiles the neighbour search,
the box moves and the rest on a small tissue of the same kind; each then loads what the other wrote
from the cache. The kernels' types depend only on the config's switches (velocity reading, field noise, box
mode), never on sizes or values, so a tiny tissue compiles exactly what the real one will run.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: What compiling a cold cache takes for the quickstart on a 2-core AMD EPYC (a fresh virtual environment,
#: to the end of the run: 26.5-31.3 s on 2026-12-20, 26.5-27.6 s on 2026-12-21, against 62 s compiling in
#: one process before); slower CPUs take proportionally longer.
COLD_SECONDS = 30


def run_kernels(cfg=None) -> list:
    """The kernels whose cache files tell whether cfg's run would compile: one of each warm-up
    process's share (a share that was interrupted leaves its files out) and those only some configs
    call: the right-hand side of cfg's velocity reading, the box plan of its box mode, the interface
    noise when D_phi > 0. Without cfg: those of every run."""
    from .kernels import VELOCITY_CODES, boxmaps, boxmoves, fields
    kernels = [fields.heun_correct, fields.energy_terms, boxmaps.interaction_edges, boxmoves.apply_plan]
    if cfg is None:
        return kernels
    if cfg.model.velocity == "pressure":
        kernels += [fields.interaction_terms, fields.pressure_rhs]
    else:
        kernels.append(fields.rhs_kernel(VELOCITY_CODES[cfg.model.velocity]))
    kernels.append(boxmoves.adapt_plan if cfg.box.auto else boxmoves.recentre_plan)
    if cfg.model.D_phi > 0:
        kernels.append(fields.interface_noise)
    return kernels


def missing_kernels(cfg=None) -> tuple[list[str], int]:
    """The names of the kernels cfg's run calls (:func:`run_kernels`) that numba's cache does not hold
    (their index files are missing), and how many it calls in all. If numba's internals moved, every
    kernel counts as cached (nothing is said)."""
    kernels = run_kernels(cfg)
    missing = []
    for disp in kernels:
        try:
            index = disp._cache._cache_file._index_path
        except AttributeError:
            return [], len(kernels)
        if not os.path.exists(index):
            missing.append(disp.py_func.__name__)
    return missing, len(kernels)


def compile_message(missing: list[str], n: int) -> str:
    """The line said before compiling: the whole set (a fresh cache), or which kernels of ``n`` (a cache
    filled by runs of another velocity reading, noise setting or box mode)."""
    if len(missing) >= n:
        return f"compiling kernels for this machine (first run only: about {COLD_SECONDS} s on a 2-core AMD EPYC)"
    return (f"compiling {len(missing)} of the {n} kernels this config needs ({', '.join(missing)}; the others are "
            f"cached): seconds, at most about {COLD_SECONDS} s")


def kernels_cached(cfg=None) -> bool:
    """True when numba's cache holds the kernels cfg's run calls (:func:`run_kernels`; their index
    files exist): a run then loads its kernels in about a second instead of compiling them. A cache
    filled by runs of another velocity reading, box mode or noise setting is cold for this one."""
    return not missing_kernels(cfg)[0]


def tiny_config(cfg):
    """A 2 x 2 hexagonal tissue with cfg's switches and no pins (the same kernels as cfg's run)."""
    d = cfg.to_dict(include_output_path=False)
    d.pop("init", None)
    d["cells"] = {**d.get("cells", {}), "nx": 2, "ny": 2}
    d["adhesion"] = {**d.get("adhesion", {}), "pins": []}
    return type(cfg).from_dict(d)


def _stage_args(cfg):
    """Arrays of the types the step passes to the Heun stages, for a 2-cell, 16 x 16 box."""
    from . import energy
    from . import kernels as K
    n, m = 2, 16
    params = energy.kernel_params(cfg)
    work = energy.Workspace(n, m, m, cfg.halo, cfg.domain.Lx, cfg.domain.Ly)
    phi = np.zeros((n, m, m))
    phi[:, 4:12, 4:12] = 1.0
    origin = np.array([[0, 0], [8, 0]], np.int64)
    shape = np.full((n, 2), m, np.int64)
    pieces = np.zeros((2, K.MAX_PIECES, 3), np.int64)
    pe = K.Partners(np.array([0, 1, 2], np.int64), np.array([1, 0], np.int64), np.zeros(2), pieces,
                    np.zeros(2, np.int64), pieces.copy(), np.zeros(2, np.int64))
    w = np.zeros((n, m, m)) if cfg.model.D_phi > 0 else np.zeros((0, m, m))
    return params, work, phi, origin, shape, pe, w


def compile_stage_kernels(cfg) -> None:
    """Compile (or load) the right-hand side of cfg's velocity reading, the energy terms (they share
    its helpers) and the Heun updates: about half a run's compile time."""
    from . import energy, kernels
    from .kernels import fields
    from .kernels.chunks import even_bounds
    params, work, phi, origin, shape, pe, w = _stage_args(cfg)
    n = phi.shape[0]
    out = energy.rhs(phi, origin, shape, pe, params, work, np.zeros_like(phi))
    energy.free_energy(phi, origin, shape, pe, params, work)   # shares rhs's helpers
    b = even_bounds(n)
    fields.heun_predict(phi, shape, out, w, 0.1, np.zeros_like(phi), params, work.u, work.area, b)
    fields.heun_correct(phi.copy(), shape, out, out, w, 0.1, np.zeros((n, kernels.N_DIAG)), b)


def _compile_parent_share(cfg) -> None:
    """The other half: the neighbour search, the box moves, the health checks and the step's chunks
    and edge -> pair index, on a 2 x 2 tissue, without taking a step (a step needs the child's
    kernels) and without the energy terms (the child's too: the run loads them from the cache, or
    compiles them if the child failed)."""
    from ..errors import SimulationError
    from .simulation import Simulation
    sim = Simulation(tiny_config(cfg))
    sim.centres()
    st, state = sim._stepper, sim._state
    st.fit(state.phi.shape[1], state.phi.shape[2])
    edges = st.edges(state.origin, state.shape)
    st.chunk_bounds(state, edges)                 # the step's bookkeeping kernels, off the first step
    st.edge_omega(edges, state.pairs, state.omega)
    st.move_boxes(state)
    try:
        st.check_health(state, st.diag)
    except SimulationError:
        pass


def compile_kernels(cfg, log=None) -> float:
    """Compile cfg's kernels in two processes; returns the seconds it took. What is left (the step's
    own small kernels) the run's warm-up step compiles, loading these from the cache.

    ``log(message)`` is called first when the cache is cold (nothing is compiled, and nothing said,
    when it is warm). The child is ``python -m mpfield.engine.warmup`` on cfg's TOML text; if it
    cannot start or fails, this process compiles everything itself."""
    t0 = time.perf_counter()
    missing, n = missing_kernels(cfg)
    if not missing:
        return 0.0
    if log is not None:
        log(compile_message(missing, n))
    child = None
    try:
        child = subprocess.Popen([sys.executable, "-m", "mpfield.engine.warmup"], stdin=subprocess.PIPE,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                 cwd=str(Path(__file__).resolve().parents[2]))
        child.stdin.write(tiny_config(cfg).to_toml().encode())
        child.stdin.close()
    except OSError:                               # no child, or one that died at once
        if child is not None:
            child.kill()
            child.wait()
        child = None
    try:
        _compile_parent_share(cfg)               # while the child compiles the right-hand side
        if child is not None:
            child.wait(timeout=900)
    except subprocess.TimeoutExpired:
        child.kill()
    except BaseException:
        if child is not None:
            child.kill()
        raise
    return time.perf_counter() - t0


def _main() -> None:
    import tomllib
    from ..config import Config
    compile_stage_kernels(Config.from_dict(tomllib.loads(sys.stdin.read())))


if __name__ == "__main__":
    _main()
