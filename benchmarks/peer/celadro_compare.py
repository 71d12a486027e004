"""mpfield's "pressure" velocity reading against the peer code celadro (issue 17, item 2).

Runs the same setups in both codes and compares, frame by frame and cell by cell, the centres (minimum
image), the areas A_i = sum phi_i^2, the pair overlaps n_ij = sum phi_i phi_j and the rigid velocities.
A script, not a test: it needs celadro's build (``../shared/peer/celadro-bench.sh`` builds it into
``~/.cache/celadro/build/celadro``, the default binary here).

    python benchmarks/peer/celadro_compare.py [CELADRO_BIN] [--json PATH] [--setups NAME ...] [--keep DIR]

(one thread: NUMBA_NUM_THREADS defaults to 1 here, celadro runs without -t; about 30 s on an AMD EPYC).

Setups (R = 8, lambda = 2, paper parameters gamma = 1.4, mu = 120, kappa = 1.5, xi = 3, J0 = 0.01, dt = 0.2):

* ``two_repulsion``: two cells in contact (celadro's "cluster" start, 72 x 64, patch 61 x 61), omega = 0;
* ``two_linear``: the same with celadro's adhesion (mpfield ``adhesion.form = "linear"``), omega = 0.3;
* ``two_linear_patch37``: as ``two_linear`` with celadro's patch 37 x 37 (margin 18): the linear form's
  fields reach the patch border, where celadro's patch-periodic stencils wrap;
* ``tissue_linear``: 8 cells (celadro's "random" start, seed 1), 48 x 40 periodic, patch 39 x 39,
  omega = 0.3; mpfield with a pin at omega on every pair (celadro's adhesion couples every two cells,
  mpfield's only adhesion partners, MODEL §2) and ``box.leak = 0.05`` (the linear form's fields reach
  the largest box; so also in ``two_linear_patch37``, for its fixed boxes);
* ``tissue_repulsion``: the same tissue with omega = 0 (its own celadro run).

Protocol. celadro runs ``relax-time = 200`` unit steps before its t = 0 (the discs it starts from,
radius R/2, reach contact; its very first update, which double-counts its pre-filled lattice sums, lies
in there), then writes a frame every 5 units to t = 60. mpfield starts from celadro's frame t = 5
(``Simulation.set_fields``) and is compared at t = 10 ... 60 (50 time units, 250 steps of dt = 0.2).

Units. celadro has no mobility: its runcard takes gamma_c = J0 gamma, mu_c = J0 mu, kappa_c = 2 J0 kappa
(its repulsion counts each pair once), omega_c = J0 omega, xi_c = J0 xi (MODEL §3); then its time, its
velocities (F_c / xi_c = F / xi) and its lattice are mpfield's. Its ``nsubsteps = 5`` is mpfield's
``time.substeps = 5`` (dt = 0.2), its ``npc = 1`` Heun's predictor-corrector, its frame ``t`` the state after
5 t steps. celadro writes the velocity of the last right-hand side it evaluated: the corrector stage of the
step that ended at the frame (from phi*), not the velocity of the frame's fields; mpfield's counterpart is
the velocity of its last right-hand side too (the stepper's work array, read after ``advance``). Both are
shown against each other; ``Simulation.cell_velocities()`` (the frame's own fields) gives the start-frame
ratios and the decomposition.

mpfield runs per setup, all from celadro's frame t = 5: "pressure" on its default adaptive boxes;
"pressure" on fixed boxes of celadro's patch side + 2 (as large as the domain allows); for the linear
tissue "pressure" with mpfield's own adhesion partners (geometric neighbours, no pins); and for contrast
the "cell" and "local" readings. Compared per frame and cell: the centre (minimum image) and the centre
of the core |phi| > 1e-3 (both computed alike from each code's lattice fields), A_i, n_ij of the pairs
with celadro's n_ij >= 0.1, and the rigid velocities; v0 is |v_i| over celadro's on the start frame, disp
the ratio of the summed centre displacements over the 50 time units.

Output precision. celadro writes 6 significant digits. Two floors are reported with each setup: the change
of each quantity when mpfield's fields are rounded to 6 digits (what celadro's frames can show), and the
largest divergence of mpfield runs started from celadro's frame perturbed within its rounding (every
site by +1/2 and by -1/2 of its last digit, and at random: what the unknown digits of the start do over
the 50 time units; the bulk phi ~ 1.00000x rounds coherently, so the shifts matter more than the noise).

Start-frame decomposition (the "pressure" reading, on celadro's frame t = 5): celadro's written velocity
minus mpfield's ``cell_velocities()`` split into (a) stage: celadro's written (corrector) velocity against
a NumPy re-evaluation of celadro's own formula on the frame (its patches and patch-periodic stencils);
(b) wrap: that against the same P and gradient on the full periodic lattice; (c) partners: all pairs
adhering (celadro) against mpfield's adhesion partners; (d) cut: celadro's fields against the fields on
mpfield's boxes; (e) engine: the full-lattice evaluation against mpfield. Where mpfield runs with the
pins on every pair (c) is 0, and the last column gives what mpfield's geometric partners alone would
change instead.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from mpfield.machine import cpu_model  # noqa: E402

DEFAULT_BIN = Path(os.environ.get("CELADRO_CACHE", Path.home() / ".cache/celadro")) / "build/celadro"
PEER_COMMIT = "4907f7d"                     # ../shared/peer/README.md

# mpfield's parameters (its defaults: the paper's); the celadro runcard is derived from them
MODEL = {"gamma": 1.4, "lam": 2.0, "mu": 120.0, "kappa": 1.5, "xi": 3.0, "J0": 0.01}
R = 8.0
SUBSTEPS = 5
RELAX, START, END, EVERY = 200, 5, 60, 5
CONTACT = 0.1                               # pairs with celadro's n_ij >= this are compared

SETUPS = [
    {"name": "two_repulsion", "what": "two cells in contact, repulsion only", "n": 2, "config": "cluster",
     "LX": 72, "LY": 64, "margin": 30, "omega": 0.0},
    {"name": "two_linear", "what": "two cells, linear adhesion", "n": 2, "config": "cluster",
     "LX": 72, "LY": 64, "margin": 30, "omega": 0.3},
    {"name": "two_linear_patch37", "what": "two cells, linear adhesion, celadro patch 37", "n": 2,
     "config": "cluster", "LX": 72, "LY": 64, "margin": 18, "omega": 0.3, "leak": 0.05},
    {"name": "tissue_linear", "what": "8-cell periodic tissue, linear adhesion", "n": 8, "config": "random",
     "LX": 48, "LY": 40, "margin": 19, "omega": 0.3, "pin_all": True, "leak": 0.05},
    {"name": "tissue_repulsion", "what": "8-cell periodic tissue, repulsion only", "n": 8, "config": "random",
     "LX": 48, "LY": 40, "margin": 19, "omega": 0.0},
]
ZERO_ACTIVITY = ("alpha", "zetaS", "zetaQ", "S-pol", "S-nem", "J-pol", "J-nem", "K-pol", "K-nem", "W-nem",
                 "D-pol", "D-nem")


# ---- celadro -----------------------------------------------------------------------------------
def celadro_params(s: dict) -> dict:
    """The runcard of a setup: mpfield's parameters mapped to celadro's units (MODEL §3)."""
    J0 = MODEL["J0"]
    p = {"config": s["config"], "seed": 1, "noise": 0, "bc": 0, "LX": s["LX"], "LY": s["LY"],
         "nsteps": END, "ninfo": EVERY, "nsubsteps": SUBSTEPS, "npc": 1, "margin": s["margin"],
         "relax-time": RELAX, "nphases": s["n"], "R": R, "lambda": MODEL["lam"],
         "gamma": J0 * MODEL["gamma"], "mu": J0 * MODEL["mu"], "kappa": 2 * J0 * MODEL["kappa"],
         "omega": J0 * s["omega"], "xi": J0 * MODEL["xi"]}
    p.update({k: 0 for k in ZERO_ACTIVITY})
    return p


def run_celadro(binary: Path, s: dict, workdir: Path) -> tuple[Path, float]:
    card = workdir / f"{s['name']}.dat"
    card.write_text("".join(f"{k} = {v!r}\n" if isinstance(v, float) else f"{k} = {v}\n"
                            for k, v in celadro_params(s).items()))
    out = workdir / s["name"]
    t0 = time.perf_counter()
    r = subprocess.run([str(binary), str(card), "-f", "-o", str(out)], capture_output=True, text=True,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    if r.returncode != 0:
        raise RuntimeError(f"celadro failed on {s['name']}:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    return out, time.perf_counter() - t0


def _values(path: Path) -> dict:
    return {k: v["value"] for k, v in json.loads(path.read_text())["data"].items()}


def read_frame(out: Path, t: int, LX: int, LY: int) -> dict:
    """celadro's frame t: its patch fields placed on the (N, LX, LY) x-major lattice (its domain index is
    k = y + LY x, its patch index q = qy + Py qx, site = ((q + offset) mod patch + patch_min) mod L)."""
    par = _values(out / "parameters.json")
    Px, Py = (int(v) for v in par["patch_size"])
    d = _values(out / f"frame{t}.json")
    phi_p = np.asarray(d["phi"], dtype=np.float64)
    off = np.asarray(d["offset"], dtype=np.int64)
    pmin = np.asarray(d["patch_min"], dtype=np.int64)
    n = phi_p.shape[0]
    q = np.arange(Px * Py)
    qx, qy = q // Py, q % Py
    full = np.zeros((n, LX, LY))
    sites = []
    for i in range(n):
        x = ((qx + off[i, 0]) % Px + pmin[i, 0]) % LX
        y = ((qy + off[i, 1]) % Py + pmin[i, 1]) % LY
        full[i, x, y] = phi_p[i]
        sites.append((x, y))
    return {"phi": full, "patch_phi": phi_p.reshape(n, Px, Py), "sites": sites, "offset": off,
            "velocity": np.asarray(d["velocity"], dtype=np.float64),
            "Fpressure": np.asarray(d["Fpressure"], dtype=np.float64), "com": np.asarray(d["com"], dtype=np.float64),
            "area": np.asarray(d["area"], dtype=np.float64)}


def _lap(f):
    return (np.roll(f, 1, -2) + np.roll(f, -1, -2) + np.roll(f, 1, -1) + np.roll(f, -1, -1) - 4.0 * f)


def _grad(f):
    return 0.5 * (np.roll(f, -1, -2) - np.roll(f, 1, -2)), 0.5 * (np.roll(f, -1, -1) - np.roll(f, 1, -1))


def celadro_velocity(fr: dict, s: dict) -> np.ndarray:
    """celadro's UpdatePotAtNode / UpdateForcesAtNode (run.cpp) in NumPy on a frame, in its units: on each
    cell's patch, interactions = 2 kappa_c/lam p (square - p^2) - 2 omega_c lam (lap(sum) - lap_patch(p)),
    pressure += p interactions; F_i = sum_patch pressure grad_patch(phi_i); v_i = F_i / xi_c. lap(sum) is
    the lattice Laplacian of the sum of all fields, lap_patch and grad_patch wrap around the patch."""
    c = celadro_params(s)
    lam, kap, om = c["lambda"], c["kappa"], c["omega"]
    full = fr["phi"]
    LX, LY = full.shape[1:]
    sq = np.sum(full ** 2, axis=0)
    ls = _lap(np.sum(full, axis=0))
    press = np.zeros((LX, LY))
    for i, (x, y) in enumerate(fr["sites"]):
        pp = fr["patch_phi"][i]
        p = pp.ravel()
        inter = 2 * kap / lam * p * (sq[x, y] - p * p) - 2 * om * lam * (ls[x, y] - _lap(pp).ravel())
        np.add.at(press, (x, y), p * inter)
    v = np.zeros((full.shape[0], 2))
    for i, (x, y) in enumerate(fr["sites"]):
        gx, gy = _grad(fr["patch_phi"][i])
        v[i] = np.sum(press[x, y] * gx.ravel()), np.sum(press[x, y] * gy.ravel())
    return v / c["xi"]


def lattice_velocity(phi: np.ndarray, W: np.ndarray) -> np.ndarray:
    """MODEL §3 "pressure" on the full periodic lattice, linear adhesion with weights W (mpfield units):
    mu_m^int = (4 kappa/lam) phi_m sum_{j != m} phi_j^2 - 2 lam sum_j W_mj L phi_j, P = sum_m phi_m mu_m^int,
    v_i = (1/xi) sum_x P grad phi_i."""
    lam, kap = MODEL["lam"], MODEL["kappa"]
    s2 = phi ** 2
    mi = (4 * kap / lam) * phi * (s2.sum(axis=0)[None] - s2) - 2 * lam * np.einsum("ij,jxy->ixy", W, _lap(phi))
    P = np.sum(phi * mi, axis=0)
    gx, gy = _grad(phi)
    return np.stack([np.sum(P * gx, axis=(1, 2)), np.sum(P * gy, axis=(1, 2))], axis=1) / MODEL["xi"]


# ---- observables, computed alike from both codes' lattice fields ----------------------------------
def centres(phi: np.ndarray) -> np.ndarray:
    """phi-weighted centre of each cell, taken in the minimum image about its circular-mean centre (the
    estimator celadro's com uses), mod L."""
    n, LX, LY = phi.shape
    out = np.zeros((n, 2))
    for ax, L in ((0, LX), (1, LY)):
        w = phi.sum(axis=2 - ax)                       # (n, L): marginal along the axis
        x = np.arange(L)
        th = 2 * np.pi * x / L
        ref = (np.angle((w * np.exp(1j * th)).sum(axis=1)) * L / (2 * np.pi)) % L
        dx = (x[None, :] - ref[:, None] + L / 2) % L - L / 2
        out[:, ax] = (ref + (w * dx).sum(axis=1) / w.sum(axis=1)) % L
    return out


CORE = 1e-3                                 # the "core" centre uses only the sites with |phi| > CORE


def observe(phi: np.ndarray) -> dict:
    return {"centre": centres(phi), "core": centres(np.where(np.abs(phi) > CORE, phi, 0.0)),
            "area": np.sum(phi ** 2, axis=(1, 2)), "overlap": np.einsum("ixy,jxy->ij", phi, phi)}


def min_image(d: np.ndarray, L) -> np.ndarray:
    L = np.asarray(L, dtype=float)
    return (d + L / 2) % L - L / 2


def round6(a: np.ndarray) -> np.ndarray:
    """a as celadro writes it (C++ stream default: 6 significant digits)."""
    out = np.array(a, dtype=np.float64)
    nz = out != 0
    s = 10.0 ** (np.floor(np.log10(np.abs(out[nz]))) - 5)
    out[nz] = np.round(out[nz] / s) * s
    return out


def half_ulp6(a: np.ndarray) -> np.ndarray:
    a = np.abs(np.asarray(a, dtype=np.float64))
    return np.where(a > 0, 0.5 * 10.0 ** (np.floor(np.log10(np.where(a > 0, a, 1.0))) - 5), 0.0)


# ---- mpfield -----------------------------------------------------------------------------------
def patch_side(s: dict) -> int:
    """celadro's patch side: 2 min(margin, L/2 - 1 + L mod 2) + 1 (init.cpp), the smaller axis."""
    return min(2 * min(s["margin"], L // 2 - 1 + L % 2) + 1 for L in (s["LX"], s["LY"]))


def mp_config(s: dict, velocity: str, pins: bool, box="auto"):
    from mpfield import Config
    n = s["n"]
    adh = {"form": "linear", "mean": s["omega"], "sigma": 0.0}
    if pins and s["omega"] != 0:
        adh["pins"] = [{"cells": [i, j], "omega": s["omega"], "start": 0.0, "end": 1.0e6}
                       for i in range(n) for j in range(i + 1, n)]
    return Config.from_dict({
        "domain": {"Lx": s["LX"], "Ly": s["LY"]}, "cells": {"nx": n // 2, "ny": 2, "R": R},
        "model": {**MODEL, "velocity": velocity}, "adhesion": adh,
        # box.leak raised where the linear form's fields reach the largest (or the fixed) box; the
        # adaptive boxes' grow / shrink thresholds stay at their defaults for box.leak = 1e-3
        "box": {"size": box, "leak": s.get("leak", 1e-3), "grow": 2e-4, "shrink": 2e-5},
        "time": {"substeps": SUBSTEPS, "equilibrate": 0.0, "duration": float(END - START),
                 "output_every": float(EVERY)},
        # every pair whose fields overlap at all is a neighbour (celadro has no neighbour criterion)
        "neighbours": {"overlap": 1e-9}})


def weights(sim, s: dict, pins: bool) -> np.ndarray:
    n = s["n"]
    if pins and s["omega"] != 0:
        return s["omega"] * (1.0 - np.eye(n))
    W = np.zeros((n, n))
    for (i, j), w in zip(np.asarray(sim.neighbour_pairs()).reshape(-1, 2), sim.omega()):
        W[i, j] = W[j, i] = w
    return W


def run_mpfield(s: dict, velocity: str, pins: bool, phi0: np.ndarray, times: list[int], box="auto") -> dict:
    """mpfield from phi0 (celadro's frame START) to each t in ``times``: observables and the velocity of
    the last right-hand side (the corrector stage, what celadro writes) at each frame."""
    from mpfield import Simulation, SimulationError
    sim = Simulation(mp_config(s, velocity, pins, box))
    rigid = velocity != "local"
    try:
        sim.set_fields(phi0)
    except ValueError as e:               # a fixed box that cannot hold celadro's fields
        return {"v_start": None, "frames": {}, "stopped": str(e), "boxes": None, "boxes_end": None, "seconds": 0.0}
    res = {"v_start": sim.cell_velocities() if rigid else None, "frames": {}, "stopped": None,
           "boxes": sim.box_shapes().tolist()}
    t0 = time.perf_counter()
    now = START
    for t in times:
        try:
            sim.advance((t - now) * SUBSTEPS)
        except SimulationError as e:
            res["stopped"] = str(e)
            break
        now = t
        ph = sim.fields()
        # the rigid velocity of the last right-hand side evaluated: the corrector stage of the last step
        v = sim._stepper.work.vel.copy() if rigid else None
        res["frames"][t] = {"phi": ph, "obs": observe(ph), "v": v}
    res["seconds"] = time.perf_counter() - t0
    res["boxes_end"] = sim.box_shapes().tolist()
    return res


# ---- comparison ----------------------------------------------------------------------------------
def compare(s: dict, cel: dict, mp: dict) -> dict:
    """Per frame and cell the numbers of both codes, and the max abs / rel differences."""
    L = (s["LX"], s["LY"])
    n = s["n"]
    iu = np.triu_indices(n, 1)
    frames, worst = [], {"centre": 0.0, "core": 0.0, "area": 0.0, "area_rel": 0.0, "overlap": 0.0, "overlap_rel": 0.0,
                         "velocity": None, "velocity_rel": None}
    for t, m in mp["frames"].items():
        c = cel[t]
        oc, om = c["obs"], m["obs"]
        dc = np.hypot(*min_image(om["centre"] - oc["centre"], L).T)
        dk = np.hypot(*min_image(om["core"] - oc["core"], L).T)
        dA = np.abs(om["area"] - oc["area"])
        pairs = [(int(i), int(j)) for i, j in zip(*iu) if oc["overlap"][i, j] >= CONTACT]
        dn = np.array([abs(om["overlap"][p] - oc["overlap"][p]) for p in pairs])
        nn = np.array([oc["overlap"][p] for p in pairs])
        row = {"t": t, "cells": [], "pairs": []}
        for i in range(n):
            cell = {"i": i, "centre_mp": om["centre"][i].tolist(), "centre_cel": oc["centre"][i].tolist(),
                    "d_centre": float(dc[i]), "d_core_centre": float(dk[i]), "area_mp": float(om["area"][i]), "area_cel": float(oc["area"][i])}
            if m["v"] is not None:
                cell["v_mp"] = m["v"][i].tolist()
            cell["v_cel"] = c["velocity"][i].tolist()
            row["cells"].append(cell)
        for k, p in enumerate(pairs):
            row["pairs"].append({"pair": list(p), "n_mp": float(om["overlap"][p]), "n_cel": float(nn[k])})
        frames.append(row)
        worst["centre"] = max(worst["centre"], float(dc.max()))
        worst["core"] = max(worst["core"], float(dk.max()))
        worst["area"] = max(worst["area"], float(dA.max()))
        worst["area_rel"] = max(worst["area_rel"], float((dA / oc["area"]).max()))
        if len(pairs):
            worst["overlap"] = max(worst["overlap"], float(dn.max()))
            worst["overlap_rel"] = max(worst["overlap_rel"], float((dn / nn).max()))
        if m["v"] is not None:
            dv = np.hypot(*(m["v"] - c["velocity"]).T)
            vmax = float(np.hypot(*c["velocity"].T).max())
            worst["velocity"] = max(worst["velocity"] or 0.0, float(dv.max()))
            worst["velocity_rel"] = max(worst["velocity_rel"] or 0.0, float(dv.max()) / vmax)
    out = {"max": worst, "frames": frames, "frames_compared": len(frames)}
    # contrast: speed ratio on the start frame (rigid readings) and displacement ratio over the window
    vc0 = np.hypot(*cel[START]["velocity"].T)
    if mp.get("v_start") is not None:
        r = np.hypot(*mp["v_start"].T) / vc0
        out["v_ratio_start"] = {"median": float(np.median(r)), "min": float(r.min()), "max": float(r.max())}
    if mp["frames"]:
        tl = max(mp["frames"])
        c0 = cel[START]["obs"]["centre"]
        dm = np.hypot(*min_image(mp["frames"][tl]["obs"]["centre"] - c0, L).T)
        dcl = np.hypot(*min_image(cel[tl]["obs"]["centre"] - c0, L).T)
        out["displacement_ratio"] = float(dm.sum() / dcl.sum())
        out["displacement_celadro"] = float(dcl.mean())
    return out


def floors(s: dict, cel: dict, mp: dict, perturbed: list[dict]) -> dict:
    """What celadro's 6-digit output can resolve: (1) rounding mpfield's fields to 6 digits; (2) the
    largest divergence of mpfield runs from the start frame perturbed within its rounding (every site
    by +1/2 and by -1/2 of its last digit: the rounding of the near-uniform bulk phi ~ 1 is coherent;
    and at random); (3) half a unit in the 6th digit of celadro's written velocities."""
    L = (s["LX"], s["LY"])
    n = s["n"]
    iu = np.triu_indices(n, 1)
    f = {"round": {"centre": 0.0, "core": 0.0, "area": 0.0, "overlap": 0.0},
         "start_digits": {"centre": 0.0, "core": 0.0, "area": 0.0, "overlap": 0.0, "velocity": 0.0}, "velocity_digits": 0.0}
    for t, m in mp["frames"].items():
        o, r = m["obs"], observe(round6(m["phi"]))
        f["round"]["centre"] = max(f["round"]["centre"], float(np.hypot(*min_image(r["centre"] - o["centre"], L).T).max()))
        f["round"]["core"] = max(f["round"]["core"], float(np.hypot(*min_image(r["core"] - o["core"], L).T).max()))
        f["round"]["area"] = max(f["round"]["area"], float(np.abs(r["area"] - o["area"]).max()))
        msk = cel[t]["obs"]["overlap"][iu] >= CONTACT
        if msk.any():
            f["round"]["overlap"] = max(f["round"]["overlap"], float(np.abs(r["overlap"][iu] - o["overlap"][iu])[msk].max()))
        for mp_pert in perturbed:
            if t not in mp_pert["frames"]:
                continue
            p = mp_pert["frames"][t]
            po = p["obs"]
            sd = f["start_digits"]
            sd["centre"] = max(sd["centre"], float(np.hypot(*min_image(po["centre"] - o["centre"], L).T).max()))
            sd["core"] = max(sd["core"], float(np.hypot(*min_image(po["core"] - o["core"], L).T).max()))
            sd["area"] = max(sd["area"], float(np.abs(po["area"] - o["area"]).max()))
            if msk.any():
                sd["overlap"] = max(sd["overlap"], float(np.abs(po["overlap"][iu] - o["overlap"][iu])[msk].max()))
            if m["v"] is not None:
                sd["velocity"] = max(sd["velocity"], float(np.hypot(*(p["v"] - m["v"]).T).max()))
        f["velocity_digits"] = max(f["velocity_digits"], float(np.hypot(*half_ulp6(cel[t]["velocity"]).T).max()))
    return f


def decomposition(s: dict, fr: dict) -> dict:
    """celadro's written velocity minus mpfield's on celadro's start frame, split term by term (module doc)."""
    from mpfield import Simulation
    pins = bool(s.get("pin_all"))
    sim = Simulation(mp_config(s, "pressure", pins))
    sim.set_fields(fr["phi"])
    v_mp = sim.cell_velocities()
    W_all = s["omega"] * (1.0 - np.eye(s["n"]))
    W_mp = weights(sim, s, pins)
    geo = Simulation(mp_config(s, "pressure", False))
    geo.set_fields(fr["phi"])
    W_geo = weights(geo, s, False)
    v_emul = celadro_velocity(fr, s)
    v_all = lattice_velocity(fr["phi"], W_all)
    v_part = lattice_velocity(fr["phi"], W_mp)
    phi_mp = sim.fields()
    v_cut = lattice_velocity(phi_mp, W_mp)
    nrm = lambda d: float(np.hypot(*np.asarray(d).T).max())  # noqa: E731
    return {"speed_max": nrm(fr["velocity"]),
            "stage": nrm(fr["velocity"] - v_emul), "wrap": nrm(v_emul - v_all), "partners": nrm(v_all - v_part),
            "cut": nrm(v_part - v_cut), "geometric_partners": nrm(v_all - lattice_velocity(fr["phi"], W_geo)),
            "pairs_geometric": int(np.count_nonzero(np.triu(W_geo, 1))), "engine": nrm(v_cut - v_mp), "total": nrm(fr["velocity"] - v_mp),
            "phi_cut_max": float(np.abs(fr["phi"] - phi_mp).max()),
            "phi_min": float(fr["phi"].min()), "pairs_partners": int(np.count_nonzero(np.triu(W_mp, 1))),
            "boxes": sim.box_shapes().tolist()}


def patch_border(fr: dict) -> float:
    """Largest |phi| on the border rows of celadro's patches (where its patch-periodic stencils wrap)."""
    m = 0.0
    for pp, off in zip(np.abs(fr["patch_phi"]), fr["offset"]):
        d = np.roll(pp, tuple(off), axis=(0, 1))          # d[a, b]: the patch in domain order
        m = max(m, float(d[[0, -1], :].max()), float(d[:, [0, -1]].max()))
    return m


def run_setup(binary: Path, s: dict, workdir: Path, seed: int = 7) -> dict:
    out, cel_s = run_celadro(binary, s, workdir)
    times = list(range(START + EVERY, END + 1, EVERY))
    cel = {}
    for t in [START] + times:
        fr = read_frame(out, t, s["LX"], s["LY"])
        fr["obs"] = observe(fr["phi"])
        cel[t] = fr
    phi0 = cel[START]["phi"]
    pins = bool(s.get("pin_all"))
    h = half_ulp6(phi0)
    starts = (phi0 + h, phi0 - h, phi0 + h * np.random.default_rng(seed).uniform(-1.0, 1.0, phi0.shape))
    runs = {"pressure": run_mpfield(s, "pressure", pins, phi0, times)}
    perturbed = [run_mpfield(s, "pressure", pins, p0, times) for p0 in starts]
    B = min(patch_side(s) + 2, min(s["LX"], s["LY"]) - 1)     # the patch and a site each side, if it fits
    runs[f"pressure, fixed box {B}"] = run_mpfield(s, "pressure", pins, phi0, times, box=B)
    if pins:
        runs["pressure, adhesion partners only"] = run_mpfield(s, "pressure", False, phi0, times)
    runs["cell"] = run_mpfield(s, "cell", pins, phi0, times)
    runs["local"] = run_mpfield(s, "local", pins, phi0, times)
    res = {"setup": s, "celadro_runcard": celadro_params(s), "celadro_seconds": cel_s,
           "start_frame": START, "frames": times,
           "celadro_start": {"area": cel[START]["obs"]["area"].tolist(),
                             "overlap_pairs": {f"{i}-{j}": float(cel[START]["obs"]["overlap"][i, j])
                                               for i in range(s["n"]) for j in range(i + 1, s["n"])
                                               if cel[START]["obs"]["overlap"][i, j] >= CONTACT},
                             "speed_max": float(np.hypot(*cel[START]["velocity"].T).max()),
                             "patch_border_max": max(patch_border(cel[t]) for t in cel),
                             # its written velocity is Fpressure / xi_c (no activity): checked to its digits
                             "velocity_minus_Fpressure_over_xi": max(float(np.abs(
                                 cel[t]["velocity"] - cel[t]["Fpressure"] / celadro_params(s)["xi"]).max())
                                 for t in cel),
                             "com_vs_centre_max": float(np.hypot(*min_image(cel[START]["com"] - cel[START]["obs"]["centre"],
                                                                            (s["LX"], s["LY"])).T).max())},
           "decomposition": decomposition(s, cel[START]),
           "floors": floors(s, cel, runs["pressure"], perturbed), "runs": {}}
    for name, mp in runs.items():
        c = compare(s, cel, mp)
        if not name.startswith("pressure") or "partners only" in name:
            del c["frames"]                   # the contrast runs: their maxima and ratios only
        c.update({"stopped": mp["stopped"], "seconds": mp["seconds"], "boxes_start": mp["boxes"],
                  "boxes_end": mp["boxes_end"]})
        res["runs"][name] = c
    return res


# ---- report ------------------------------------------------------------------------------------
def _g(x, p=2):
    return "-" if x is None else f"{x:.{p}g}"


def print_report(results: list[dict]) -> None:
    print("max over cells (pairs) and frames t = 10 ... 60 of |mpfield - celadro|; rel: / celadro's value "
          "(velocity: / its largest speed); v0: |v_mp| / |v_cel| on the start frame (median); "
          "disp: sum |dr_mp| / sum |dr_cel| over the 50 time units")
    hdr = f"{'setup':19s} {'mpfield run':33s} {'centre':>8s} {'core':>8s} {'area':>8s} {'rel':>8s} {'overlap':>8s} {'rel':>8s} " \
          f"{'velocity':>9s} {'rel':>8s} {'v0':>6s} {'disp':>6s}"
    print(hdr)
    print("-" * len(hdr))
    for r in results:
        s = r["setup"]["name"]
        for name, c in r["runs"].items():
            m = c["max"]
            v0 = c.get("v_ratio_start", {}).get("median")
            stop = "" if not c["stopped"] else f"  (stopped: {c['stopped'][:110]})"
            if not c["frames_compared"]:
                m = dict.fromkeys(m)
            print(f"{s:19s} {name:33s} {_g(m['centre']):>8s} {_g(m['core']):>8s} {_g(m['area']):>8s} {_g(m['area_rel']):>8s} "
                  f"{_g(m['overlap']):>8s} {_g(m['overlap_rel']):>8s} {_g(m['velocity']):>9s} "
                  f"{_g(m['velocity_rel']):>8s} {_g(v0, 3):>6s} {_g(c.get('displacement_ratio'), 3):>6s}{stop}")
            s = ""
        f = r["floors"]
        print(f"{'':19s} {'floor: mpfield rounded to 6 digits':33s} {_g(f['round']['centre']):>8s} "
              f"{_g(f['round']['core']):>8s} "
              f"{_g(f['round']['area']):>8s} {'':8s} {_g(f['round']['overlap']):>8s} {'':8s} "
              f"{_g(f['velocity_digits']):>9s}")
        sd = f["start_digits"]
        print(f"{'':19s} {'floor: start within its 6 digits':33s} {_g(sd['centre']):>8s} {_g(sd['core']):>8s} "
              f"{_g(sd['area']):>8s} "
              f"{'':8s} {_g(sd['overlap']):>8s} {'':8s} {_g(sd['velocity']):>9s}")
    print()
    print("start frame, 'pressure': celadro's written velocity - mpfield's cell_velocities(), split (max |dv|):")
    print(f"{'setup':19s} {'|v|max':>8s} {'total':>8s} {'stage':>8s} {'wrap':>8s} {'partners':>8s} {'cut':>8s} "
          f"{'engine':>8s} {'phi cut':>8s} {'phi min':>8s} {'geometric partners instead':>27s}")
    for r in results:
        d = r["decomposition"]
        print(f"{r['setup']['name']:19s} {d['speed_max']:8.3g} {d['total']:8.2g} {d['stage']:8.2g} {d['wrap']:8.2g} "
              f"{d['partners']:8.2g} {d['cut']:8.2g} {d['engine']:8.2g} {d['phi_cut_max']:8.2g} {d['phi_min']:8.2g} "
              + (f"{d['geometric_partners']:10.2g} ({d['pairs_geometric']} of {r['setup']['n'] * (r['setup']['n'] - 1) // 2} pairs)"
                 if r["setup"]["omega"] else f"{'-':>10s}"))


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(f"{o:.9g}") if math.isfinite(o) else None
    return o


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("celadro", nargs="?", default=str(DEFAULT_BIN),
                    help=f"celadro binary (default {DEFAULT_BIN}; build it with ../shared/peer/celadro-bench.sh)")
    ap.add_argument("--json", default=None, help="write the numbers here (default benchmarks/peer/celadro_compare-<date>.json)")
    ap.add_argument("--setups", nargs="*", default=None, help=f"subset of {[s['name'] for s in SETUPS]}")
    ap.add_argument("--keep", default=None, help="keep celadro's runcards and frames in this directory")
    args = ap.parse_args(argv)
    binary = Path(args.celadro).expanduser()
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        print(f"celadro_compare: no celadro binary at {binary}; build it with ../shared/peer/celadro-bench.sh "
              "(it builds into ~/.cache/celadro/build) or pass its path", file=sys.stderr)
        return 2
    setups = [s for s in SETUPS if args.setups is None or s["name"] in args.setups]
    import mpfield
    import numba
    workdir = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="celadro_compare-"))
    workdir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        results = [run_setup(binary, s, workdir) for s in setups]
    finally:
        if not args.keep:
            shutil.rmtree(workdir, ignore_errors=True)
    print_report(results)
    date = datetime.date.today().isoformat()
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip()
    except OSError:
        commit = ""
    doc = {"date": date, "cpu": cpu_model(), "python": platform.python_version(), "numpy": np.__version__,
           "numba": numba.__version__, "mpfield": getattr(mpfield, "__version__", ""), "mpfield_commit": commit,
           "celadro_binary": str(binary), "celadro_commit": PEER_COMMIT, "threads": 1,
           "model": MODEL, "R": R, "substeps": SUBSTEPS, "relax_time": RELAX, "start": START, "end": END,
           "every": EVERY, "seconds": time.perf_counter() - t0,
           "results": [{k: v for k, v in r.items()} for r in results]}
    path = Path(args.json) if args.json else ROOT / "benchmarks" / "peer" / f"celadro_compare-{date}.json"
    path.write_text(json.dumps(_jsonable(doc), indent=1) + "\n")
    print(f"\nwrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path} "
          f"({doc['seconds']:.0f} s, {doc['cpu']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
