"""Sensitivity of the reduced runs to the choices the paper leaves open (docs/reproduction.md §6).

Compares, at equal measurement time T:
- velocity "local" vs "cell" on the reduced solid (6 x 6, sigma = 0.1, tau = 1e3, T = 1e4);
- repulsion over ordered pairs (kappa = 1.5) vs once per pair (kappa = 0.75) on the reduced fluid scan
  point (sigma = 1.1, tau = 1e3, seed 0, T = 1e4);
- the "cell" reading on that fluid point: when and why it fails.
Runs deterministic prefixes: the first T of a longer run is the same trajectory, so it is cut there.

    python -m benchmarks.paper.sensitivity
"""

from __future__ import annotations

import glob

import numpy as np

from mpfield import open_trajectory
from mpfield.analysis import d_diff, msd, neighbour_changes


def stats(path, T):
    with open_trajectory(path) as tr:
        t = tr.time
        k = int(np.searchsorted(t, T + 1e-9))
        com = tr.com[:k]
        off = tr.offsets[: k + 1]
        pairs = tr.pairs[: off[-1]]
        n = com.shape[1]
        m = msd(com)
        dn = neighbour_changes(off, pairs, n)
        return {"T": float(t[k - 1]), "D_diff": float(d_diff(t[:k], m)), "mean_dN": float(dn[-1].mean()),
                "state": tr.run_state, "status": tr.status}


def main():
    fluid = glob.glob("runs/scan_6x6/runs/sigma1.1_tau1000.0_s0-*/out.h5")[0]
    rows = [("solid, velocity = local", "runs/fig2_solid_6x6.h5", 1e4),
            ("solid, velocity = cell", "runs/sens_solid_cell.h5", 1e4),
            ("fluid, kappa = 1.5 (ordered pairs, paper)", fluid, 1e4),
            ("fluid, kappa = 0.75 (once per pair, celadro)", "runs/sens_fluid_kappa075.h5", 1e4)]
    print("| run | T | D_diff | final <dN_i> |\n|---|---|---|---|")
    for name, path, T in rows:
        s = stats(path, T)
        print(f"| {name} | {s['T']:.0f} | {s['D_diff']:.3g} | {s['mean_dN']:.3g} |")
    with open_trajectory("runs/sens_fluid_cell.h5") as tr:
        print(f"\nfluid, velocity = cell: {tr.status}")


if __name__ == "__main__":
    main()
