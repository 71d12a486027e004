"""One finished run of the campaign -> one small JSON record (docs/campaign/README.md, "Records").

A record holds everything the report needs and everything a rerun of that one point needs to be compared
with it: the run's resolved config and seed, the software stack and CPU that wrote the trajectory, the git
commit each segment was started from (from the campaign's ``log.jsonl``), wall time and steps/s per segment
(the sweep's ``timing.jsonl``), the ``mpfield analyse`` summary, compact MSD / ⟨ΔN_i⟩ / |ψ6| curves, and
a SHA-256 digest of the last frame's centres and ω (:func:`last_frame_digest`), equal bit for bit
between two runs of the same config on the same stack.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

FORMAT = "mpfield-campaign-record"
VERSION = 1
N_CURVE = 48            # at most this many points of each curve (log-spaced frames, the last included)
DIGEST_WHAT = ("sha256 over the last frame's centres com (n_cells, 2) as little-endian float64, then its neighbour "
               "pairs (n_pairs, 2) as little-endian int32 and their omega (n_pairs,) as little-endian float64, "
               "each C-ordered")


def last_frame_digest(com, pairs, omega) -> str:
    """SHA-256 of one frame's centres and adhesions (:data:`DIGEST_WHAT`)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(com, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(pairs, dtype="<i4").tobytes())
    h.update(np.ascontiguousarray(omega, dtype="<f8").tobytes())
    return h.hexdigest()


def curve_indices(n: int, k: int = N_CURVE) -> list[int]:
    """Frame indices of a compact curve: 0, then up to ``k`` - 1 log-spaced ones ending at n - 1."""
    if n <= k:
        return list(range(n))
    idx = np.unique(np.round(np.logspace(0, math.log10(n - 1), k - 1)).astype(int))
    return [0, *[int(i) for i in idx]]


def _g(x, digits: int = 6):
    """A float rounded to ``digits`` significant digits for the curves (None for NaN / None)."""
    if x is None or not math.isfinite(float(x)):
        return None
    return float(f"{float(x):.{digits}g}")


def _num(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def git_state(root) -> dict:
    """{"commit": the checkout's HEAD, "dirty": uncommitted changes to tracked files} (commit None outside git)."""
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                check=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, check=True).stdout.strip())
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": dirty}


def read_jsonl(path) -> list[dict]:
    path = Path(path)
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def covered_steps(segments: list[dict]) -> int:
    """How many distinct steps the segments' [start_step, end_step) cover (a killed attempt's last steps
    after its checkpoint are run again by the next one: counted once here)."""
    n, end = 0, None
    for a, b in sorted((x["start_step"], x["end_step"]) for x in segments):
        if end is None or a >= end:
            n, end = n + b - a, b
        elif b > end:
            n, end = n + b - end, b
    return n


def commit_of(segment: dict, log: list[dict]):
    """The git state of the latest entry of the campaign's log before ``segment`` started: the sweep that
    ran it (its workers import the package as it is when it starts), or, in a log written before those
    entries were added (2026-12-21), the ``run`` invocation (None: before the campaign's first entry). A
    segment run by hand (``mpfield sweep run`` on a campaign directory) is named after the last entry before
    it all the same, and two ``run`` invocations at once would name each other's segments: run one."""
    before = [(e["started"], k, e) for k, e in enumerate(log) if e["started"] <= segment["started"]]
    return max(before, key=lambda x: x[:2])[2] if before else None      # of entries in one second, the last


def build(part_name: str, tier: str, row, rdir: Path, log: list[dict], analysed_with: dict | None = None) -> dict:
    """The record of one complete run (``row``: its manifest row; ``rdir``: its run directory).
    ``analysed_with``: the git state of the code that computes the summary (the campaign invocation's, whose
    process imported the analysis at its start; None: the checkout's now)."""
    if analysed_with is None:
        analysed_with = git_state(Path(__file__).resolve().parents[3])
    from mpfield.analysis import analyse
    from mpfield.io import schema as S
    from mpfield.io.trajectory import open_trajectory
    from mpfield.io.sweep_layout import OUT, TIMING, TIMING_OPEN

    with open_trajectory(rdir / OUT) as tr:
        if tr.run_state != "complete":
            raise ValueError(f"{rdir / OUT} is {tr.run_state}, not complete: no record")
        a = analyse(tr)
        s = a.summary()
        attrs = dict(tr.attrs)
        config_text = tr.config_text
        pairs, omega = tr.neighbours(-1)
        digest = last_frame_digest(np.asarray(tr.com[-1]), pairs, omega)
        t_last, step_last = float(tr.time[-1]), int(tr.step[-1])
        dt_frames = float(np.median(np.diff(tr.time))) if tr.n_frames > 1 else math.nan
        n_total = int(tr.config.time.n_total)
    segments = read_jsonl(rdir / TIMING)
    if (rdir / TIMING_OPEN).exists():            # the last attempt was killed after its run completed
        segments += read_jsonl(rdir / TIMING_OPEN)
    for seg in segments:
        g = commit_of(seg, log)
        seg["git_commit"] = g["commit"] if g else None
        seg["git_dirty"] = g["dirty"] if g else None
    wall = sum(x["wall_seconds"] for x in segments)
    steps = sum(x["end_step"] - x["start_step"] for x in segments)    # steps run, those run twice included
    fit = s["fit"] or {}
    q = s["shape_index"] or {}
    T = s["T"]
    idx = curve_indices(len(a.t))
    stack = {k: (attrs.get(k).decode() if isinstance(attrs.get(k), bytes) else attrs.get(k))
             for k in (S.A_VERSION, S.A_CPU, *S.VERSION_ATTRS)}
    return {
        "format": FORMAT, "version": VERSION,
        "id": row.id, "part": part_name, "tier": tier,
        "sigma": float(row.values["adhesion.sigma"]), "tau": float(row.values["adhesion.tau"]), "seed": int(row.seed),
        "config": config_text, "config_sha256": hashlib.sha256(config_text.encode()).hexdigest(),
        "stack": stack,
        "created": str(attrs.get(S.A_CREATED, "")),
        "resumed": [x for x in str(attrs.get(S.A_RESUMED, "")).splitlines() if x],
        "timing": {
            "segments": segments,
            "wall_seconds": round(wall, 1), "steps": int(steps),
            "steps_per_second": round(steps / wall, 1) if wall > 0 else None,
            "n_steps": n_total,
            "complete_timing": covered_steps(segments) == n_total,
            "note": "wall time of each segment's step loop after the JIT warm-up (the sweep's timing.jsonl; an "
                    "attempt killed outright leaves its segment marked killed, up to its last checkpoint, without the "
                    "wall time since); steps counts "
                    "the steps run, those after a killed attempt's last checkpoint run twice included; "
                    "complete_timing is false when the segments do not cover every step (an attempt killed "
                    "outright before 2026-12-21, when killed segments were first kept, or a run not started by "
                    "mpfield sweep)",
            "git_commits": sorted({x["git_commit"] for x in segments if x.get("git_commit")}),
            "git_dirty": any(bool(x.get("git_dirty")) for x in segments),
        },
        "analysed_with": analysed_with,
        "summary": {
            "T": T, "n_frames": s["n_frames"], "frame_spacing": dt_frames,
            "n_cells": s["n_cells"], "n_cells_alive": s["n_cells_alive"], "n_cells_msd": s["n_cells_msd"],
            "D_diff": _num(s["D_diff"]), "final_msd": _num(s["final_msd"]),
            "beta": _num(fit.get("beta")), "beta_stderr_lsq": _num(fit.get("beta_stderr_lsq")),
            "beta_stderr_boot": _num(fit.get("beta_stderr_boot")), "fit_range": s["fit_range"],
            "dN_final": _num(s["final_mean_dN"]), "dN_removal": _num(s["final_mean_dN_removal"]),
            "dN_rate": _num(s["final_mean_dN"] / T) if s["final_mean_dN"] is not None and T else None,
            "psi6_final": _num(s["final_psi6"]),
            "shape_index": {k: q.get(k) for k in ("mean", "median", "fraction_above", "threshold", "n")} if q else None,
            "n_extruded": int(s["n_extruded"]),
            "extrusions": [{"t": e["t"], "cell": e["cell"]} for e in s["extrusions"]],
            "warnings": s["warnings"],
        },
        "curves": {"t": [_g(a.t[i] - a.t[0]) for i in idx], "msd": [_g(a.msd[i]) for i in idx],
                   "mean_dN": [_g(a.mean_dn[i]) for i in idx], "psi6": [_g(a.psi6[i]) for i in idx]},
        "last_frame": {"t": t_last, "step": step_last, "sha256": digest, "what": DIGEST_WHAT},
    }


def dumps(record: dict) -> str:
    return json.dumps(record, indent=1, sort_keys=False, ensure_ascii=False) + "\n"


def write(path: Path, record: dict) -> None:
    """Write a record atomically (temp file + rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(dumps(record))
    os.replace(tmp, path)


def load_all(directory) -> list[dict]:
    """Every record under ``directory``, sorted by (sigma, tau, seed); a file of another format is an error."""
    out = []
    for p in sorted(Path(directory).glob("*.json")):
        r = json.loads(p.read_text())
        if r.get("format") != FORMAT:
            raise ValueError(f"{p}: not a campaign record (format {r.get('format')!r})")
        out.append(r)
    return sorted(out, key=lambda r: (r["sigma"], r["tau"], r["seed"]))
