"""Where the time of one step goes (issue 22): each kernel, the Python bookkeeping, the lattice passes.

Relaxes the paper system (10 x 10 cells, 150 x 130, dt = 0.2, tau = 1e3) for ``--relax`` time units
from the hexagonal start (default boxes), then times ``--steps`` steps with every engine call wrapped
by a timer (numba kernels and the NumPy bookkeeping alike), one and two threads in this one process.
The wrapped names are looked up where the integrator and energy module call them, so the profile is of
the real step, not of a copy of it; the timers add ~1 us per call.

    python benchmarks/profile_step.py [--sigma 1.1] [--relax 1000] [--steps 300] [--threads 1 2] [--json F]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mpfield.machine import cpu_model  # noqa: E402


def _targets(pkg: str = "mpfield"):
    """(module, attribute, label) of every call worth timing in a step of package ``pkg``'s engine."""
    import importlib
    mods = {}
    for name, mod in (("fields", "engine.kernels.fields"), ("boxmoves", "engine.kernels.boxmoves"),
                      ("heun", "engine.kernels.heun"), ("pairs", "engine.kernels.pairs"),
                      ("chunks", "engine.kernels.chunks"),
                      ("energy", "engine.energy"), ("neighbours", "engine.neighbours"),
                      ("adhesion", "engine.adhesion"), ("integrator", "engine.integrator")):
        try:
            mods[name] = importlib.import_module(f"{pkg}.{mod}")
        except ImportError:                  # engines before the fused stages
            pass
    integrator = mods["integrator"]
    out = []
    for mname, mod in mods.items():
        for name in dir(mod):
            obj = getattr(mod, name)
            if name.startswith("_") or not callable(obj) or isinstance(obj, type):
                continue
            if getattr(obj, "__module__", "") != mod.__name__ and not hasattr(obj, "py_func"):
                continue
            out.append((mod, name, f"{mname}.{name}"))
    for name in ("edges", "partners", "chunk_bounds", "move_boxes", "check_health", "_heun_fused"):
        if not hasattr(integrator.Stepper, name):
            continue
        out.append((integrator.Stepper, name, f"Stepper.{name}"))
    return out


class Timers:
    def __init__(self, pkg: str = "mpfield"):
        self.pkg = pkg
        self.total = defaultdict(float)
        self.calls = defaultdict(int)
        self.stack = []
        self.saved = []

    def install(self):
        for mod, name, label in _targets(self.pkg):
            fn = getattr(mod, name)

            def wrapped(*a, __fn=fn, __label=label, **k):
                t0 = time.perf_counter()
                self.stack.append(0.0)
                try:
                    return __fn(*a, **k)
                finally:
                    dt = time.perf_counter() - t0
                    inner = self.stack.pop()
                    self.total[__label] += dt - inner          # self time
                    self.calls[__label] += 1
                    if self.stack:
                        self.stack[-1] += dt
            self.saved.append((mod, name, fn))
            setattr(mod, name, wrapped)

    def uninstall(self):
        for mod, name, fn in self.saved:
            setattr(mod, name, fn)
        self.saved = []


def profile(sim, steps: int, threads: int, pkg=None) -> dict:
    """Profile ``steps`` steps of a copy of ``sim`` (a Simulation of package ``pkg``, default mpfield)."""
    import numba
    import mpfield
    pkg = pkg or mpfield
    numba.set_num_threads(threads)
    s = pkg.Simulation.from_state(pkg.Config.from_toml_text(sim.config.to_toml()), sim.state())
    s.advance(5)
    t0 = time.perf_counter()
    s.advance(steps)
    bare = time.perf_counter() - t0
    tm = Timers(pkg.__name__)
    tm.install()
    try:
        t0 = time.perf_counter()
        s.advance(steps)
        wall = time.perf_counter() - t0
    finally:
        tm.uninstall()
    rows = sorted(((tm.total[k] / steps * 1e3, tm.calls[k] / steps, k) for k in tm.total), reverse=True)
    accounted = sum(r[0] for r in rows)
    return {"threads": threads, "steps": steps, "bare_steps_per_s": steps / bare,
            "ms_per_step_profiled": wall / steps * 1e3,
            "rows": [{"part": k, "ms_per_step": round(ms, 4), "calls_per_step": c} for ms, c, k in rows],
            "rest_ms_per_step": round(wall / steps * 1e3 - accounted, 4)}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--sigma", type=float, default=1.1)
    ap.add_argument("--relax", type=float, default=1000.0)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--baseline", help="also profile this commit's engine, alternating with this one")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "mpfield-bench")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    import mpfield
    from benchmarks.bench_engine import config_of, import_baseline, relaxed
    pkgs = [mpfield] + ([import_baseline(args.baseline)] if args.baseline else [])
    sim = mpfield.Simulation.from_state(config_of(mpfield, args.sigma), relaxed(args.sigma, args.relax, args.cache))
    sh = sim.box_shapes()
    res = {"machine": cpu_model(), "sigma": args.sigma, "relax": args.relax, "baseline": args.baseline,
           "mean_box_sites": float((sh[:, 0] * sh[:, 1]).mean()), "profiles": []}
    for th in args.threads:
        for pkg in reversed(pkgs):
            p = profile(sim, args.steps, th, pkg)
            p["engine"] = "base" if pkg is not mpfield else "new"
            res["profiles"].append(p)
    text = json.dumps(res, indent=1)
    if args.json:
        args.json.write_text(text + "\n")
    for p in res["profiles"]:
        print(f"\n{p['engine']}, {p['threads']} thread(s): {p['bare_steps_per_s']:.1f} steps/s unprofiled, "
              f"{p['ms_per_step_profiled']:.3f} ms/step profiled")
        for r in p["rows"]:
            if r["ms_per_step"] >= 0.002:
                print(f"  {r['part']:<34} {r['ms_per_step']:8.3f} ms  x{r['calls_per_step']:g}")
        print(f"  {'(rest: Python in Stepper.step)':<34} {p['rest_ms_per_step']:8.3f} ms")


if __name__ == "__main__":
    main()
