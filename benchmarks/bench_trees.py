"""Two source trees' engines in alternating fresh processes (issue 22): before/after ratios that a
drifting machine does not fake.

``bench_engine.py --baseline`` runs both engines in one process; on the AMD EPYC machines of this
project it reported the *identical* engine at 0.70-0.77x itself (RESULTS.md), a bias of the shared
process (memory layout, cache) that could not be removed. Here every measurement is its own process
(``PYTHONPATH=<tree>``, warm numba cache), the trees alternate (A B, then B A), and the ratio is taken
between the two processes of each repeat, which ran seconds apart: slow drift of the machine cancels.

Each process loads the paper system's state relaxed for ``--relax`` time units (the cache of
``bench_engine.py``, made by this tree's engine when missing), or with ``--checkpoint F`` the state
of a run's checkpoint with the run's own config (a late state of a production run: larger boxes, a
buffer grown with them), advances 10 steps (kernels loaded, buffers sized), then times ``--steps``
steps in three blocks and reports the median block's steps/s.

    python benchmarks/bench_trees.py TREE_A TREE_B [--states fluid solid] [--checkpoint F] [--repeats 4]
        [--steps 240] [--threads 1 2] [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STATES = {"fluid": 1.1, "sigma 1.5": 1.5, "solid": 0.1}    # as benchmarks/bench_engine.py


def child(threads: int, steps: int, sigma: float, relax: float, cache: Path, checkpoint: str = "") -> None:
    """One measurement, in this process (the tree under test first on sys.path): prints steps/s of
    the median block."""
    sys.path.insert(0, os.environ["PYTHONPATH"])
    import numba
    numba.set_num_threads(threads)
    from benchmarks.bench_engine import config_of, relaxed
    import mpfield
    if checkpoint:
        from mpfield.io.checkpoint import read_checkpoint
        ck = read_checkpoint(checkpoint)
        cfg, state = mpfield.Config.from_toml_text(ck.config_text), ck.state
    else:
        cfg, state = config_of(mpfield, sigma), relaxed(sigma, relax, cache)
    sim = mpfield.Simulation.from_state(cfg, dict(state))
    sim.advance(10)
    rates = []
    for _ in range(3):
        t0 = time.perf_counter()
        sim.advance(steps // 3)
        rates.append((steps // 3) / (time.perf_counter() - t0))
    print(json.dumps({"steps_per_s": statistics.median(rates), "mpfield": mpfield.__file__}))


def measure(tree: str, threads: int, steps: int, sigma: float, relax: float, cache: Path,
            checkpoint: str = "") -> float:
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(threads), str(steps), str(sigma),
           str(relax), str(cache), checkpoint]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"{tree}: {out.stderr.strip()[-500:]}")
    got = json.loads(out.stdout.strip().splitlines()[-1])
    if not got["mpfield"].startswith(str(Path(tree).resolve())):
        raise SystemExit(f"{tree}: the child imported {got['mpfield']}, not this tree's mpfield")
    return got["steps_per_s"]


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        t, s, sig, relax, cache, ckpt = argv[1:7]
        child(int(t), int(s), float(sig), float(relax), Path(cache), ckpt)
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("tree_a")
    ap.add_argument("tree_b")
    ap.add_argument("--states", nargs="*", default=["fluid"], choices=list(STATES))
    ap.add_argument("--checkpoint", help="also time the state of this run checkpoint (its own config)")
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--steps", type=int, default=240)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--relax", type=float, default=1000.0)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "mpfield-bench")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from mpfield.machine import cpu_model
    report = {"cpu": cpu_model(), "tree_a": a.tree_a, "tree_b": a.tree_b, "steps": a.steps,
              "repeats": a.repeats, "rows": []}
    runs = [(state, STATES[state], "") for state in a.states]
    if a.checkpoint:
        runs.append((f"checkpoint {a.checkpoint}", 0.0, str(Path(a.checkpoint).resolve())))
    for state, sigma, ckpt in runs:
        for th in a.threads:
            rates = {"A": [], "B": []}
            ratios = []
            for r in range(a.repeats):
                got = {}
                for k in ("AB" if r % 2 == 0 else "BA"):
                    got[k] = measure(a.tree_a if k == "A" else a.tree_b, th, a.steps, sigma, a.relax, a.cache,
                                     ckpt)
                    rates[k].append(round(got[k], 1))
                ratios.append(got["B"] / got["A"])
            row = {"state": state, "threads": th, "a_steps_per_s": rates["A"], "b_steps_per_s": rates["B"],
                   "b_over_a_pairwise": [round(x, 3) for x in ratios],
                   "b_over_a_median": round(statistics.median(ratios), 3)}
            report["rows"].append(row)
            print(f"{state}, {th} thread(s): A {statistics.median(rates['A']):.1f} steps/s, "
                  f"B {statistics.median(rates['B']):.1f}; B/A per repeat {row['b_over_a_pairwise']}, "
                  f"median {row['b_over_a_median']}", flush=True)
    if a.json:
        a.json.write_text(json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    main()
