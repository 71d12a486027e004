"""SI check of docs/reproduction.md: which adhesion forms survive constant omega (issue 6, item 5).

Relaxed 4 x 4 tissue (60 x 52, box 48, 300 time units at omega = 0 from the hexagonal start), then
every pair at a constant omega for ``--T`` time units (MODEL §2 measured at T = 300), for each form
(and the linear form once more with the leak check relaxed to box.leak = 0.5).
A run "fails" when a health check stops it (NaN, phi outside [-0.5, 1.5], area, leak); the time of
failure is reported. Prints and optionally writes JSON.

    python -m benchmarks.paper.adhesion_forms [--T 300] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from mpfield import Config, Simulation, SimulationError

POSITIVE = [0.5, 0.7, 1.0, 1.5, 2.0, 5.0, 10.0]
NEGATIVE = [-1.0, -2.0, -3.0, -5.0, -7.0, -10.0]


def base(**over):
    d = {"domain": {"Lx": 60, "Ly": 52}, "cells": {"nx": 4, "ny": 4}, "box": {"size": 48},
         "time": {"equilibrate": 0.0, "duration": 1e4, "output_every": 10.0}}
    for k, v in over.items():
        d.setdefault(k, {}).update(v)
    return Config.from_dict(d)


def trial(state, form, omega, T, substeps, leak=None):
    over = {"box": {"leak": leak}} if leak is not None else {}
    cfg = base(adhesion={"form": form, "mean": omega}, time={"substeps": substeps}, **over)
    st = dict(state)
    st["step"] = np.int64(0)
    sim = Simulation.from_state(cfg, st)
    sim.set_omega(sim.neighbour_pairs(), omega)
    t0 = time.perf_counter()
    try:
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim.advance(int(T * substeps))
        res = {"ok": True, "t_fail": None, "cause": None}
    except SimulationError as e:
        res = {"ok": False, "t_fail": e.t, "cause": e.cause}
    a = sim.areas() / (np.pi * 64)
    res.update(form=form, omega=omega, T=T, substeps=substeps, leak=cfg.box.leak, wall_s=time.perf_counter() - t0,
               area_min=float(a.min()), area_max=float(a.max()))
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--T", type=float, default=300.0)
    ap.add_argument("--json")
    args = ap.parse_args()
    relax = Simulation(base())
    relax.advance(1500)
    state = relax.state()
    rows = []
    # the linear form's mu does not vanish with phi_i, so at the default leak check it stops at once on a
    # cropped box; with leak = 0.5 the check tolerates that and the adhesion's own stability shows
    for form, leak in (("regularised", None), ("squared", None), ("linear", None), ("linear", 0.5)):
        for omegas in (POSITIVE, NEGATIVE):
            for om in omegas:
                sub = 20 if abs(om) >= 5 else 5
                r = trial(state, form, om, args.T, sub, leak)
                rows.append(r)
                print(f"{form:12s} leak={r['leak']:<6g} omega={om:6.2f} dt=1/{sub:<3d} "
                      + ("ok" if r["ok"] else f"FAILS at t={r['t_fail']:.1f} ({r['cause']})")
                      + f"  A/piR^2 in [{r['area_min']:.2f}, {r['area_max']:.2f}]", flush=True)
                if not r["ok"]:
                    break   # larger |omega| fails too
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
