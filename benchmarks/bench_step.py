"""Benchmark of one time step on the paper system (issue 2).

100 cells, 150 x 130, ``--box`` (default auto; an integer: fixed boxes of that side), dt = 0.2,
OU sigma = 1.1, tau = 1e3, on a tissue relaxed for ``--relax`` time units. Reports steps/s and
cell-site updates/s (the sites of every box, 2 stages per step) for each thread count (medians over
repeats, all measured in one process run), plus JIT warm-up time.

    python benchmarks/bench_step.py [--box auto|40] [--threads 1 2] [--steps 200] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

from mpfield.machine import cpu_model


def warmup_time(cache_dir: str | None) -> float:
    """Wall time of import + one step in a fresh interpreter (cold if cache_dir is empty)."""
    env = dict(os.environ)
    if cache_dir:
        env["NUMBA_CACHE_DIR"] = cache_dir
    code = ("import time; t=time.perf_counter(); from mpfield import Config, Simulation; "
            "s=Simulation(Config.from_dict({'adhesion': {'sigma': 1.1}})); s.advance(1); "
            "print(time.perf_counter()-t)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--relax", type=float, default=200.0)
    ap.add_argument("--no-warmup", action="store_true")
    ap.add_argument("--box", default="auto", help="'auto' or the side of fixed boxes")
    args = ap.parse_args()

    import numba
    import numpy as np
    from mpfield import Config, Simulation

    box = args.box if args.box == "auto" else int(args.box)
    cfg = Config.from_dict({"adhesion": {"sigma": 1.1, "tau": 1000.0}, "box": {"size": box}})
    sim = Simulation(cfg)
    sim.advance(int(args.relax * cfg.time.substeps))   # relaxed tissue: cells in contact
    state = sim.state()
    res = {"box": box, "machine": cpu_model(), "cores": os.cpu_count(), "numba": numba.__version__,
           "numpy": np.__version__, "python": platform.python_version(),
           "n_pairs": int(len(sim.neighbour_pairs())), "results": {}}
    for th in args.threads:
        numba.set_num_threads(th)
        s = Simulation.from_state(cfg, state)
        s.advance(5)
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            s.advance(args.steps)
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        sps = args.steps / med
        sh = s.box_shapes()
        sites = int((sh[:, 0] * sh[:, 1]).sum())
        res["results"][f"{th} threads"] = {"steps_per_s": sps,
                                           "box_sites": sites,
                                           "cell_site_updates_per_s": sps * sites * 2,
                                           "ns_per_cell_site_stage": 1e9 / (sps * sites * 2),
                                           "all_steps_per_s": [args.steps / t for t in times]}
    if not args.no_warmup:
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            res["jit_cold_s"] = warmup_time(d)
            res["jit_warm_cache_s"] = warmup_time(d)
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
