"""One kernel against a variant of it, in one process: the A/B method of benchmarks/RESULTS.md.

This machine's speed drifts 2-3x within an hour, so two separate runs cannot tell a 5% change from
noise. Here the variant file (a copy of ``mpfield/engine/kernels/fields.py`` with one change) is loaded
as a second module beside the package's own, both run on the same inputs — the relaxed fluid paper
state (sigma = 1.1, tau = 1e3, 1000 time units from the hexagonal start, :func:`bench_engine.relaxed`)
with its real adhesion partners (about 6 per cell), not random ones, whose branch patterns mislead —
in alternating blocks of 20 calls, and the figure is the median of the per-block ratios with its
quartiles. Before timing, the outputs are compared: "bitwise equal", or the largest difference.

    python benchmarks/ab_kernels.py VARIANT.py [--kernel rhs|gather] [--threads 1] [--blocks 40]
    python benchmarks/ab_kernels.py mpfield/engine/kernels/fields.py     # A/A: the control (about 1.00)

``rhs`` times ``fields.rhs`` (the stage's RHS); ``gather`` times ``_gather_y`` (the adhesion field
Y_i = sum_j omega_ij b(phi_j)) over every cell, serially; ``prepare`` times ``fields.prepare`` with the
summed-area tables (as a step's first stage calls it), ``predict`` ``fields.heun_predict`` without
noise, ``correct`` ``fields.heun_correct`` with the box statistics, without noise (phi copied back
before each call, the copy timed on both sides). Give the variant a fresh ``NUMBA_CACHE_DIR`` when
its file name was used for another variant before (numba's cache is keyed by the file's path).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def load_variant(path: Path):
    """The variant file as the module ``mpfield.engine.kernels.fields_variant`` (its relative imports
    resolve inside the package)."""
    name = "mpfield.engine.kernels.fields_variant"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def bench_inputs(cache: Path | None):
    """(stepper, state, partner edges) of the relaxed fluid state, b(phi), A_i and the lattice sums of
    squares filled as the first stage of a step has them."""
    import mpfield
    from mpfield.engine import energy, neighbours
    from benchmarks.bench_engine import config_of, relaxed
    sim = mpfield.Simulation.from_state(config_of(mpfield, 1.1), relaxed(1.1, 1000.0, cache))
    sim.advance(2)
    stp, st = sim._stepper, sim._state
    edges = stp.edges(st.origin, st.shape)
    _, pairs, omega = stp.partners(st.pairs, st.omega, st.step, st.alive)
    pe = energy.partner_edges(edges, neighbours.edge_omega(edges, pairs, omega, stp.n_cells))
    energy.rhs(st.phi, st.origin, st.shape, pe, stp.params, stp.work, stp.k1)     # prepares u, A_i, sum2
    return stp, st, pe


def callers(kernel: str, stp, st, pe, threads: int):
    """make(module) -> (run once, outputs): ``run`` is what is timed, ``outputs()`` what is compared
    (for the gather, each cell's Y on its own extended window, zeros for a cell without partners;
    made once, outside the timing)."""
    from numba import njit
    from mpfield.engine.kernels.chunks import even_bounds
    w = stp.work.arrays
    bounds = even_bounds(st.phi.shape[0], threads)     # the equal counts of a step's even split

    def make(mod):
        if kernel == "rhs":
            out = np.zeros_like(stp.k1)

            def run():
                mod.rhs(st.phi, st.origin, st.shape, pe, stp.params, w, out, bounds)
            return run, lambda: out
        if kernel == "prepare":
            u, area = np.zeros_like(w.u), np.zeros_like(w.area)
            tables = np.zeros((st.phi.shape[0], st.phi.shape[1] + 1, st.phi.shape[2] + 1))

            def run():
                mod.prepare(st.phi, st.shape, stp.params, u, area, tables, bounds)
            return run, lambda: np.concatenate([u.ravel(), area, tables.ravel()])
        if kernel == "predict":
            u, area, out = np.zeros_like(w.u), np.zeros_like(w.area), np.zeros_like(st.phi)
            no_noise = np.zeros((0, *st.phi.shape[1:]))

            def run():
                mod.heun_predict(st.phi, st.shape, stp.k1, no_noise, stp.cfg.dt, out, stp.params, u, area, bounds)
            return run, lambda: np.concatenate([u.ravel(), area, out.ravel()])
        if kernel == "correct":
            phi, diag = st.phi.copy(), np.zeros((st.phi.shape[0], stp.diag.shape[1]))
            k2 = stp.k1[:, ::-1, ::-1].copy()          # a second stage unlike the first
            no_noise = np.zeros((0, *st.phi.shape[1:]))

            def run():                                 # in place: from the same phi every call
                phi[...] = st.phi
                mod.heun_correct(phi, st.shape, stp.k1, k2, no_noise, stp.cfg.dt, diag, bounds)
            return run, lambda: np.concatenate([phi.ravel(), diag.ravel()])
        g = mod._gather_y
        h = stp.params.halo

        @njit
        def every_cell(u, pe, shape, Y):
            for i in range(shape.shape[0]):
                g(i, u, pe, shape[i, 0] + 2 * h, shape[i, 1] + 2 * h, Y)

        @njit
        def every_cell_kept(u, pe, shape, Y, outs):
            for i in range(shape.shape[0]):
                ex, ey = shape[i, 0] + 2 * h, shape[i, 1] + 2 * h
                if g(i, u, pe, ex, ey, Y):
                    outs[i, :ex, :ey] = Y[:ex, :ey]
        Y = np.zeros_like(w.tY[0])

        def outputs():
            outs = np.zeros((st.phi.shape[0], *Y.shape))
            every_cell_kept(w.u, pe, st.shape, Y, outs)
            return outs
        return (lambda: every_cell(w.u, pe, st.shape, Y)), outputs
    return make


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("variant", type=Path)
    ap.add_argument("--kernel", choices=("rhs", "gather", "prepare", "predict", "correct"), default="rhs")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--blocks", type=int, default=40)
    ap.add_argument("--calls", type=int, default=20, help="calls per block")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "mpfield-bench")
    args = ap.parse_args(argv)
    import numba
    from mpfield.engine.kernels import fields as A
    from mpfield.machine import cpu_model
    B = load_variant(args.variant)
    numba.set_num_threads(args.threads)
    stp, st, pe = bench_inputs(args.cache)
    make = callers(args.kernel, stp, st, pe, args.threads)
    (fa, outa), (fb, outb) = make(A), make(B)
    fa(), fb()
    oa, ob = outa(), outb()
    same = np.array_equal(oa, ob)
    print("bitwise equal" if same else f"not bitwise equal: largest difference {np.abs(oa - ob).max():.3g} "
          f"(largest value {np.abs(oa).max():.3g})")

    def block(f):
        t0 = time.perf_counter()
        for _ in range(args.calls):
            f()
        return (time.perf_counter() - t0) / args.calls * 1e6
    ta, tb, r = [], [], []
    for k in range(args.blocks):
        if k % 2:
            b, a = block(fb), block(fa)
        else:
            a, b = block(fa), block(fb)
        ta.append(a), tb.append(b), r.append(a / b)
    print(f"{cpu_model()}, {args.kernel}, {args.threads} thread(s), {args.blocks} blocks of {args.calls}: "
          f"package {np.median(ta):.1f} us, variant {np.median(tb):.1f} us; package / variant "
          f"{np.median(r):.3f} (quartiles {np.percentile(r, 25):.3f}-{np.percentile(r, 75):.3f})")


if __name__ == "__main__":
    main()
