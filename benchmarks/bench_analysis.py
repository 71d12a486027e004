"""Benchmark of the analysis layer (issue 4): analysis of a 1000-frame, 100-cell trajectory.

Synthetic data shaped like the paper system: a 10 x 10 hexagonal tissue in 150 x 130 whose centres
diffuse (unwrapped), with a neighbour graph of ~300 pairs per frame (pairs closer than a cutoff,
minimum image) that changes from frame to frame. Times ``msd`` (both origins), ``d_diff`` +
``power_law_fit``, ``neighbour_changes`` and ``hexatic``; medians over repeats. Target: < 5 s total.

    python benchmarks/bench_analysis.py [--frames 1000] [--cells 100] [--repeats 5] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from mpfield.analysis import d_diff, hexatic, msd, neighbour_changes, power_law_fit  # noqa: E402


def synthetic(n_frames, nx=10, ny=10, Lx=150.0, Ly=130.0, jitter=0.07, seed=20240101):
    """Hex lattice (MODEL §6), each centre an Ornstein-Uhlenbeck jitter (std ``jitter`` lattice
    spacings, correlation time 20 frames) about its site plus a slow random walk of the site;
    pairs = minimum-image distance < 1.3 lattice spacings (~300 per frame, a few change per frame)."""
    rng = np.random.default_rng(seed)
    a = Lx / nx
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x0 = np.stack([((ix + 0.5 + 0.5 * (iy % 2)) * a).ravel(), ((iy + 0.5) * Ly / ny).ravel()], 1)
    n_cells, decay = nx * ny, np.exp(-1 / 20)
    kicks = rng.normal(scale=jitter * a * np.sqrt(1 - decay**2), size=(n_frames, n_cells, 2))
    ou = np.empty_like(kicks)
    ou[0] = rng.normal(scale=jitter * a, size=(n_cells, 2))
    for f in range(1, n_frames):
        ou[f] = decay * ou[f - 1] + kicks[f]
    drift = np.cumsum(rng.normal(scale=0.02 * a, size=(n_frames, 1, 2)), axis=0)   # whole tissue
    com = x0 + ou + drift                           # unwrapped, as /com is
    L = np.array([Lx, Ly])
    cutoff = 1.3 * a
    iu, ju = np.triu_indices(nx * ny, k=1)
    rows = []
    for f in range(n_frames):                     # data generation only, not timed
        d = com[f, ju] - com[f, iu]
        d -= L * np.round(d / L)
        keep = np.hypot(d[:, 0], d[:, 1]) < cutoff
        rows.append(np.stack([iu[keep], ju[keep]], 1))
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    pairs = np.concatenate(rows).astype(np.int32)   # the on-disk dtype of /neighbours/pairs
    t = 1000.0 * np.arange(n_frames)
    return t, com, offsets, pairs, Lx, Ly


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--cells", type=int, default=100, help="a square number (n x n hex lattice)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None, help="also write the timings as JSON")
    args = ap.parse_args(argv)
    n = int(round(args.cells ** 0.5))
    if n * n != args.cells:
        ap.error("--cells must be a square number")
    t, com, offsets, pairs, Lx, Ly = synthetic(args.frames, n, n, Lx=15.0 * n, Ly=13.0 * n)
    n_cells = com.shape[1]
    tasks = {
        "msd(first)": lambda: msd(com, origin="first"),
        "msd(window)": lambda: msd(com, origin="window"),
        "d_diff+power_law_fit": lambda: (d_diff(t, m := msd(com)), power_law_fit(t, m)),
        "neighbour_changes": lambda: neighbour_changes(offsets, pairs, n_cells),
        "hexatic": lambda: hexatic(com, offsets, pairs, Lx, Ly),
    }
    print(f"{args.frames} frames, {n_cells} cells, {len(pairs) / args.frames:.0f} pairs/frame "
          f"(mean <dN> at end {neighbour_changes(offsets, pairs, n_cells)[-1].mean():.1f}), "
          f"median of {args.repeats}")
    timings = {}
    for name, fn in tasks.items():
        fn()                                                   # warm caches
        runs = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            fn()
            runs.append(time.perf_counter() - t0)
        timings[name] = statistics.median(runs)
        print(f"  {name:<22s} {1e3 * timings[name]:9.1f} ms")
    total = sum(timings.values())
    print(f"  {'total':<22s} {1e3 * total:9.1f} ms   (target < 5000 ms)")
    if args.json:
        args.json.write_text(json.dumps({"frames": args.frames, "cells": n_cells,
                                         "pairs_per_frame": len(pairs) / args.frames,
                                         "seconds": timings, "total_seconds": total}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
