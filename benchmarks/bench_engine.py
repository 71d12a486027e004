"""Engine speed (issue 22): this engine against a baseline commit and against celadro, in one run.

The paper system (10 x 10 cells, 150 x 130, dt = 0.2, tau = 1e3, default adaptive boxes) in three
states, each relaxed ``--relax`` (1000) time units from the hexagonal start: the fluid (sigma = 1.1),
sigma = 1.5 and the solid (sigma = 0.1). For each state and thread count, the engine of the working
tree and the baseline engine (``--baseline REF``: that commit's ``mpfield/`` package, imported as
``mpfield_base`` in this same process) advance copies of the same state, one block per (threads,
engine) in each repeat, the order reversed every other repeat, so that a machine whose speed drifts —
these do — hits all alike; and celadro's 100-cell runcard
(``../shared/peer/celadro-bench.sh``, one thread) runs once per repeat of the fluid state, after its
blocks. Every ratio (two threads over one, new over base, mpfield over celadro) is the median over
repeats of the ratio within a repeat (:func:`time_state`), with the per-repeat values beside it.

Reported per row: steps/s, cell-box site updates per second (sum over cells of box sites x steps/s:
the figure to compare with other codes), new / base, new / celadro (one thread) and two threads over
one. The states are cached in ``--cache`` (relaxing costs a minute per state).

    python benchmarks/bench_engine.py --baseline 4eff18e [--steps 200] [--repeats 5] [--json F]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pickle
import platform
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mpfield.machine import cpu_model  # noqa: E402

PAPER = {"adhesion": {"tau": 1000.0}, "time": {"equilibrate": 0.0, "duration": 1.0e4},
         "output": {"fields_every": 1}}
STATES = {"fluid": 1.1, "sigma 1.5": 1.5, "solid": 0.1}


def import_baseline(ref: str):
    """The package ``mpfield/`` of commit ``ref``, importable as ``mpfield_base`` (its imports are
    relative, so the copy runs its own code)."""
    tmp = Path(tempfile.mkdtemp(prefix="mpfield_base_"))
    data = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "mpfield"], check=True,
                          capture_output=True).stdout
    tar = tmp / "src.tar"
    tar.write_bytes(data)
    with tarfile.open(tar) as t:
        t.extractall(tmp, filter="data")
    (tmp / "mpfield").rename(tmp / "mpfield_base")
    sys.path.insert(0, str(tmp))
    return importlib.import_module("mpfield_base")


def config_of(pkg, sigma: float):
    return pkg.Config.from_dict({**PAPER, "adhesion": {"sigma": sigma, "tau": 1000.0}, "run": {"seed": 0}})


def relaxed(sigma: float, relax: float, cache: Path | None):
    """The state after ``relax`` time units from the hexagonal start (this engine), cached."""
    import mpfield
    key = cache / f"paper_sigma{sigma}_relax{relax:g}.pkl" if cache else None
    if key is not None and key.exists():
        return pickle.loads(key.read_bytes())
    sim = mpfield.Simulation(config_of(mpfield, sigma))
    sim.advance(int(round(relax * sim.config.time.substeps)))
    st = sim.state()
    if key is not None:
        key.parent.mkdir(parents=True, exist_ok=True)
        key.write_bytes(pickle.dumps(st))
    return st


def celadro(script: str):
    out = subprocess.run(["bash", script, "1"], capture_output=True, text=True)
    line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""
    if out.returncode or "dt_steps_per_s=" not in line:
        return {"error": (out.stderr or out.stdout).strip()[-300:]}
    kv = dict(p.split("=", 1) for p in line.split()[1:] if "=" in p)
    return {"dt_steps_per_s": float(kv["dt_steps_per_s"]), "line": line}


def time_state(engines: dict, state: dict, sigma: float, steps: int, repeats: int, threads: list,
               between=None) -> tuple[dict, list]:
    """Every engine at every thread count on copies of one state, interleaved: each repeat runs one
    block of ``steps`` per (threads, engine), the order reversed every other repeat (ABBA), then
    ``between()`` (celadro, for the fluid state) once. Ratios are then taken within a repeat, between
    blocks seconds apart, so that the machine's drift (2-3x within a day here) cancels."""
    import numba
    sims = {}
    for th in threads:
        numba.set_num_threads(th)
        for name, pkg in engines.items():
            s = pkg.Simulation.from_state(config_of(pkg, sigma), dict(state))
            s.advance(5)                               # compiled, buffers sized
            sims[(th, name)] = s
    keys = list(sims)
    times = {k: [] for k in keys}
    extra = []
    for r in range(repeats):
        for key in (keys if r % 2 == 0 else keys[::-1]):
            numba.set_num_threads(key[0])
            t0 = time.perf_counter()
            sims[key].advance(steps)
            times[key].append(time.perf_counter() - t0)
        if between is not None:
            extra.append(between())
    out = {}
    for (th, name), s in sims.items():
        sh = s.box_shapes()
        sps = steps / statistics.median(times[(th, name)])
        sites = int((sh[:, 0] * sh[:, 1]).sum())
        out.setdefault(f"{th} thread(s)", {})[name] = {
            "steps_per_s": round(sps, 2), "all_steps_per_s": [round(steps / t, 1) for t in times[(th, name)]],
            "box_sites": sites, "site_updates_per_s": round(sps * sites, -3)}
    return out, extra


def _median_ratio(a: list, b: list):
    """Median over repeats of a[r] / b[r], the repeats where either is missing (a failed celadro run)
    left out; None when none is left."""
    r = [x / y for x, y in zip(a, b) if x and y]
    return {"median": round(statistics.median(r), 3), "per_repeat": [round(x, 3) for x in r]} if r else None


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", help="git commit whose engine to compare with (omit: this engine only)")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--states", nargs="+", default=list(STATES), choices=list(STATES))
    ap.add_argument("--relax", type=float, default=1000.0)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "mpfield-bench")
    ap.add_argument("--celadro", default=str(ROOT.parent / "shared/peer/celadro-bench.sh"),
                    help="celadro-bench.sh to run (empty: skip)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    args.states = list(dict.fromkeys(args.states))     # a state named twice would pair celadro runs wrongly

    import numba
    import numpy as np
    import mpfield
    engines = {}
    if args.baseline:
        engines["base"] = import_baseline(args.baseline)
    engines["new"] = mpfield
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    res = {"machine": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(),
           "numpy": np.__version__, "numba": numba.__version__, "head": commit, "baseline": args.baseline,
           "dirty": bool(subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "mpfield"],
                                        capture_output=True, text=True).stdout.strip()),
           "steps": args.steps, "repeats": args.repeats, "date": time.strftime("%Y-%m-%d %H:%M"), "tables": {}}
    cel = []
    run_celadro = (lambda: celadro(args.celadro)) if args.celadro else None
    for name in args.states:
        sigma = STATES[name]
        state = relaxed(sigma, args.relax, args.cache)
        tables, extra = time_state(engines, state, sigma, args.steps, args.repeats, args.threads,
                                   run_celadro if name == "fluid" else None)
        cel.extend(extra)
        for th_key, row in tables.items():
            res["tables"][f"{name}, {th_key}"] = row
            print(f"{name}, {th_key}:", json.dumps(row), flush=True)
    if cel:
        ok = [c["dt_steps_per_s"] for c in cel if "dt_steps_per_s" in c]
        res["celadro"] = {"runs": cel, "dt_steps_per_s": statistics.median(ok) if ok else None}
    summary = {}
    for name in args.states:
        for eng in engines:
            one = res["tables"].get(f"{name}, 1 thread(s)", {}).get(eng)
            two = res["tables"].get(f"{name}, 2 thread(s)", {}).get(eng)
            row = {}
            if one and two:
                row["two_over_one"] = _median_ratio(two["all_steps_per_s"], one["all_steps_per_s"])
            if "base" in engines and eng == "new":
                for th_key, label in (("1 thread(s)", "new_over_base_1_thread"), ("2 thread(s)", "new_over_base_2_threads")):
                    t = res["tables"].get(f"{name}, {th_key}")
                    if t:
                        row[label] = _median_ratio(t["new"]["all_steps_per_s"], t["base"]["all_steps_per_s"])
            if one and name == "fluid" and cel:
                c = [x.get("dt_steps_per_s") for x in cel]
                row["over_celadro_1_thread"] = _median_ratio(one["all_steps_per_s"], c)
            summary[f"{name} / {eng}"] = row
    res["summary"] = summary
    text = json.dumps(res, indent=1)
    print(json.dumps(summary, indent=1))
    if args.json:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
