"""Adaptive boxes against fixed boxes on the paper system, and mpfield against celadro (issue 15).

Three tables, each measured in this one process run (ratios mean something only within one run):

* solid: 10 x 10 cells, 150 x 130, sigma = 0.1, tau = 1e3, relaxed ``--relax-solid`` (1000) time
  units from the hexagonal start with adaptive boxes; then the same state on fixed 40 x 40 boxes
  and on adaptive boxes;
* fluid: sigma = 1.1, tau = 1e3, after ``--relax-fluid`` (1000) time units of fluid dynamics with
  adaptive boxes; then fixed 60 x 60 against adaptive;
* celadro: its 100-cell runcard timed by ``../shared/peer/celadro-bench.sh 1`` (or a figure given with
  ``--celadro-sps``), against mpfield's adaptive boxes on the fluid state, one thread each.

Repeats alternate the two variants (fixed, auto, fixed, auto, ...) so that a load that drifts during
the run hits both alike; medians are reported, one and two numba threads.

    python benchmarks/bench_boxes.py [--steps 200] [--repeats 5] [--celadro ../shared/peer/celadro-bench.sh]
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
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mpfield.machine import cpu_model  # noqa: E402

PAPER = {"adhesion": {"tau": 1000.0}, "time": {"equilibrate": 0.0, "duration": 1.0e4},
         "output": {"fields_every": 1}}


def relaxed_state(sigma: float, relax: float, seed: int = 0):
    """Fields after ``relax`` time units from the hexagonal start (adaptive boxes), as lattice fields
    with the OU pairs: the common starting point of both variants."""
    from mpfield import Config, Simulation
    cfg = Config.from_dict({**PAPER, "adhesion": {"sigma": sigma, "tau": 1000.0}, "run": {"seed": seed}})
    sim = Simulation(cfg)
    t0 = time.perf_counter()
    sim.advance(int(round(relax * cfg.time.substeps)))
    return sim, time.perf_counter() - t0


def on_boxes(sim, size):
    """A Simulation of the same tissue (fields, OU values, clock, RNG) with box.size = ``size``."""
    from mpfield import Simulation
    cfg = sim.config.replace({"box.size": size})
    new = Simulation(cfg)
    new.set_fields(sim.fields())
    st = new.state()
    old = sim.state()
    st.update({"pairs": old["pairs"], "omega": old["omega"], "step": old["step"], "rng": old["rng"]})
    return Simulation.from_state(cfg, st)


def time_variants(variants: dict, steps: int, repeats: int, threads: int) -> dict:
    import numba
    numba.set_num_threads(threads)
    sims = {}
    for name, sim in variants.items():
        s = type(sim).from_state(sim.config, sim.state())
        s.advance(5)                                    # compiled, buffers sized
        sims[name] = s
    times = {name: [] for name in sims}
    for _ in range(repeats):
        for name, s in sims.items():
            t0 = time.perf_counter()
            s.advance(steps)
            times[name].append(time.perf_counter() - t0)
    out = {}
    for name, s in sims.items():
        sh = s.box_shapes()
        out[name] = {"steps_per_s": steps / statistics.median(times[name]),
                     "all_steps_per_s": [round(steps / t, 2) for t in times[name]],
                     "mean_box_sites": float((sh[:, 0] * sh[:, 1]).mean()),
                     "box_sides": [int(sh.min()), int(sh.max())]}
    return out


def celadro_sps(script: str | None, given: float | None):
    if given is not None:
        return {"dt_steps_per_s": given, "source": "given"}
    if not script:
        return None
    out = subprocess.run(["bash", script, "1"], capture_output=True, text=True)
    line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""
    if out.returncode or "dt_steps_per_s=" not in line:
        return {"error": (out.stderr or out.stdout).strip()[-300:]}
    kv = dict(p.split("=", 1) for p in line.split()[1:4])
    return {"dt_steps_per_s": float(kv["dt_steps_per_s"]), "source": line}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--relax-solid", type=float, default=1000.0)
    ap.add_argument("--relax-fluid", type=float, default=1000.0)
    ap.add_argument("--celadro", default=str(ROOT.parent / "shared/peer/celadro-bench.sh"),
                    help="celadro-bench.sh to run (empty: skip)")
    ap.add_argument("--celadro-sps", type=float, help="celadro's dt-steps/s measured on this machine")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import numba
    import numpy as np
    res = {"machine": cpu_model(), "cores": os.cpu_count(), "numba": numba.__version__,
           "numpy": np.__version__, "python": platform.python_version(), "steps": args.steps,
           "repeats": args.repeats, "tables": {}}
    solid, ts = relaxed_state(0.1, args.relax_solid)
    fluid, tf = relaxed_state(1.1, args.relax_fluid)
    res["relax_wall_s"] = {"solid": ts, "fluid": tf}
    for th in args.threads:
        res["tables"][f"solid, {th} thread(s)"] = time_variants(
            {"fixed 40": on_boxes(solid, 40), "auto": solid}, args.steps, args.repeats, th)
        res["tables"][f"fluid, {th} thread(s)"] = time_variants(
            {"fixed 60": on_boxes(fluid, 60), "auto": fluid}, args.steps, args.repeats, th)
    for key, tab in res["tables"].items():
        names = list(tab)
        tab["auto / fixed"] = tab["auto"]["steps_per_s"] / tab[names[0]]["steps_per_s"]
    cel = celadro_sps(args.celadro, args.celadro_sps)
    if cel is not None:
        res["celadro"] = cel
        if "dt_steps_per_s" in cel:
            res["celadro"]["mpfield_auto_fluid_1_thread_over_celadro"] = (
                res["tables"]["fluid, 1 thread(s)"]["auto"]["steps_per_s"] / cel["dt_steps_per_s"]
                if "fluid, 1 thread(s)" in res["tables"] else None)
    text = json.dumps(res, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
