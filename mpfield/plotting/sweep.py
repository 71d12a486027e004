"""Figures of a τ–σ sweep directory (docs/sweeps.md): Fig. 3 heat maps, Fig. S1 curves, Fig. S2 MSDs.

Unlike the other plotting modules these take the sweep directory itself, because a sweep's results
are files: ``heatmaps`` and ``lines`` read ``DIR/summary_mean.csv`` (written by
``mpfield sweep analyse DIR``), ``msd_curves`` reads ``DIR/manifest.csv`` and the runs' trajectories.
The column layout is that of :mod:`mpfield.sweep` (which this module, on the same layer, does not
import): swept keys by their dotted names, ``adhesion.tau`` and ``adhesion.sigma`` on the axes.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..config import parse_value

TAU, SIGMA = "adhesion.tau", "adhesion.sigma"
SIG_DIGITS = 12                    # as mpfield.sweep.round_sig: --at values match the planned ones
HEATMAPS = (("D_diff", r"$D_\mathrm{diff}$ [sites$^2$/time]"),
            ("dN_final", r"final $\langle \Delta N_i \rangle$"),
            ("psi6_final", r"final $|\psi_6|$"),
            ("n_extruded", "cells extruded"),
            ("shape_index", r"mean shape index $q = P/\sqrt{A}$"))
METRIC_COLUMNS = ("D_diff", "beta", "dN_final", "psi6_final", "shape_index", "shape_frac_above", "n_extruded")


def _round(x):
    return float(f"{float(x):.{SIG_DIGITS}g}")


def _read_csv(path: Path) -> list[dict]:
    try:
        with open(path, newline="") as fh:
            return [{k: parse_value(v) for k, v in row.items()} for row in csv.DictReader(fh)]
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} not found; run 'mpfield sweep analyse {path.parent}' first") from None


def _means(sweep_dir) -> list[dict]:
    rows = _read_csv(Path(sweep_dir) / "summary_mean.csv")
    if not rows:
        raise ValueError(f"{sweep_dir}: no complete runs in summary_mean.csv; nothing to plot")
    for k in (TAU, SIGMA):
        if k not in rows[0]:
            raise ValueError(f"{sweep_dir} does not sweep {k}; the τ–σ figures need both adhesion.tau and "
                             "adhesion.sigma")
    others = [k for k in rows[0] if k not in (TAU, SIGMA, "n_seeds") and not k.startswith(METRIC_COLUMNS)]
    for k in others:
        if len({repr(r[k]) for r in rows}) > 1:
            raise ValueError(f"{sweep_dir} also sweeps {k}; the τ–σ figures need one value of every other key")
    return rows


def _grid(rows, q):
    taus = sorted({float(r[TAU]) for r in rows})
    sigmas = sorted({float(r[SIGMA]) for r in rows})
    Z = np.full((len(sigmas), len(taus)), np.nan)
    E = np.full_like(Z, np.nan)
    for r in rows:
        i, j = sigmas.index(float(r[SIGMA])), taus.index(float(r[TAU]))
        Z[i, j], E[i, j] = float(r[q]), float(r[q + "_sem"])
    return np.array(taus), np.array(sigmas), Z, E


def _edges(c: np.ndarray, log: bool) -> np.ndarray:
    x = np.log10(c) if log else c
    if len(x) == 1:
        e = np.array([x[0] - 0.5, x[0] + 0.5]) if log else np.array([x[0] - 0.1, x[0] + 0.1])
    else:
        mid = (x[1:] + x[:-1]) / 2
        e = np.concatenate(([x[0] - (mid[0] - x[0])], mid, [x[-1] + (x[-1] - mid[-1])]))
    return 10 ** e if log else e


def _has_values(rows, q) -> bool:
    """The column ``q`` exists and holds a finite value for some point."""
    return q in rows[0] and any(isinstance(r[q], (int, float)) and np.isfinite(float(r[q])) for r in rows)


def heatmaps(sweep_dir) -> Figure:
    """Fig. 3: D_diff, final ⟨ΔN_i⟩ and final |ψ6| (means over seeds) over τ (log axis) × σ, the mean
    number of cells extruded per run (not drawn for a summary written before it was recorded) and the
    mean shape index q when the summary has it (runs with stored fields; a sweep without fields, or a
    summary_mean.csv written before the shape index, leaves it out)."""
    rows = _means(sweep_dir)
    panels = [(q, label) for q, label in HEATMAPS if q in rows[0]
              and (q != "shape_index" or _has_values(rows, "shape_index"))]
    fig = Figure(figsize=(4.4 * len(panels), 4), layout="constrained")
    axes = fig.subplots(1, len(panels))
    for ax, (q, label) in zip(axes, panels):
        taus, sigmas, Z, _ = _grid(rows, q)
        Zm = np.ma.masked_invalid(Z)
        norm = None
        if q == "D_diff" and Zm.count() and Zm.min() > 0 and Zm.max() > 10 * Zm.min():
            from matplotlib.colors import LogNorm
            norm = LogNorm(vmin=Zm.min(), vmax=Zm.max())   # D_diff spans decades across the scan
        m = ax.pcolormesh(_edges(taus, True), _edges(sigmas, False), Zm, cmap="viridis", norm=norm,
                          shading="flat")
        ax.set_xscale("log")
        ax.set_xlabel(r"$\tau$ [time]")
        ax.set_ylabel(r"$\sigma$")
        ax.set_title(label)
        fig.colorbar(m, ax=ax)
    fig.suptitle(f"{Path(sweep_dir).name}: {len(rows)} points")
    return fig


def lines(sweep_dir) -> Figure:
    """Fig. S1: D_diff and final ⟨ΔN_i⟩ against τ (log axis), one line per σ; error bars are the
    standard errors over seeds (none with a single seed); τ* of each σ marked if DIR/peak.csv exists."""
    rows = _means(sweep_dir)
    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (q, label) in zip(axes, HEATMAPS[:2]):
        taus, sigmas, Z, E = _grid(rows, q)
        for i, s in enumerate(sigmas):
            ok = np.isfinite(Z[i])
            err = np.where(np.isfinite(E[i]), E[i], 0.0)[ok]
            ax.errorbar(taus[ok], Z[i][ok], yerr=err if np.any(err > 0) else None, marker="o", capsize=3,
                        label=rf"$\sigma$ = {s:g}")
        if q == "D_diff":
            _mark_peaks(ax, Path(sweep_dir))
        ax.set_xscale("log")
        ax.set_xlabel(r"$\tau$ [time]")
        ax.set_ylabel(label)
        ax.legend(fontsize="small")
    return fig


def _mark_peaks(ax, sweep_dir: Path) -> None:
    """τ* of D_diff per σ from DIR/peak.csv (``mpfield sweep analyse DIR --peak adhesion.tau``), if
    it exists: a dashed line at the estimate and a band over its bootstrap 16–84 % range, in the
    colour of that σ's curve (matched by label)."""
    path = sweep_dir / "peak.csv"
    if not path.exists():
        return
    colours = {h.get_label(): h.lines[0].get_color() for h in ax.containers if h.get_label()}
    for r in _read_csv(path):
        if r.get("along") != TAU or r.get("metric") != "D_diff" or r.get("interior") is not True:
            continue
        label = rf"$\sigma$ = {float(r[SIGMA]):g}" if SIGMA in r else None
        c = colours.get(label, "k")
        ax.axvline(float(r["estimate"]), color=c, ls="--", lw=1,
                   label=rf"$\tau^*$ = {float(r['estimate']):.2g}" + (f" ({label})" if label else ""))
        lo, hi = float(r["lo"]), float(r["hi"])
        if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
            ax.axvspan(lo, hi, color=c, alpha=0.12, lw=0)


def msd_curves(sweep_dir, at: dict) -> Figure:
    """Fig. S2: MSD(t) of every σ at the point ``at`` (e.g. ``{"adhesion.tau": 1e4}``; values are
    rounded to 12 significant digits before matching), averaged over seeds, on log–log axes, with
    the fitted exponent β of the seed-averaged curve in the legend."""
    from ..analysis import analyse, power_law_fit
    from ..io.trajectory import open_trajectory
    sweep_dir = Path(sweep_dir)
    rows = _read_csv(sweep_dir / "manifest.csv")
    if not rows:
        raise ValueError(f"{sweep_dir}: the manifest lists no runs")
    at = {k: parse_value(v) if isinstance(v, str) else v for k, v in (at or {}).items()}
    for k in at:
        if k not in rows[0] or k in ("index", "id", "status"):
            keys = [c for c in rows[0] if c not in ("index", "id", "seed", "status")]
            raise ValueError(f"--at {k}: not a swept key of {sweep_dir} (swept: {', '.join(keys)})")

    def same(a, b):
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            return _round(a) == _round(b)
        return str(a) == str(b)

    sel = [r for r in rows if all(same(r[k], v) for k, v in at.items())]
    if not sel:
        raise ValueError(f"--at {at}: no run of {sweep_dir} has these values")
    curves: dict = {}
    for r in sel:
        out = sweep_dir / "runs" / str(r["id"]) / "out.h5"
        if not out.exists():
            continue
        with open_trajectory(out) as tr:
            if tr.run_state != "complete":
                continue
            a = analyse(tr, n_boot=0, shape=False)
        curves.setdefault(float(r[SIGMA]) if SIGMA in r else 0.0, []).append((a.t - a.t[0], a.msd))
    if not curves:
        raise ValueError(f"--at {at}: none of the {len(sel)} matching runs of {sweep_dir} is complete")
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    for s in sorted(curves):
        n = min(len(t) for t, _ in curves[s])
        t = curves[s][0][0][:n]
        m = np.mean([c[:n] for _, c in curves[s]], axis=0)
        try:
            beta = f"{power_law_fit(t, m).beta:.2f}"
        except ValueError:
            beta = "n/a"
        k = len(curves[s])
        ax.loglog(t[1:], m[1:], label=rf"$\sigma$ = {s:g}, $\beta$ = {beta}" + (f" ({k} seeds)" if k > 1 else ""))
    ax.set_xlabel("t [time]")
    ax.set_ylabel(r"MSD [sites$^2$]")
    ax.set_title(", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in at.items())
                 or sweep_dir.name)
    ax.legend(fontsize="small")
    return fig


__all__ = ["heatmaps", "lines", "msd_curves", "HEATMAPS"]
