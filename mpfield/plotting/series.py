"""Time series of a run for judging equilibration: the free-energy terms, the spread of the cell
areas and the number of living cells against t (``mpfield plot OUT.h5 --kind energy``).

Takes arrays (what :class:`mpfield.io.trajectory.Trajectory` reads: ``time``, ``energy``, ``area``,
``alive``), never a file.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ._layout import clear_legend

__all__ = ["energy_figure", "ENERGY_LABELS"]

ENERGY_LABELS = {"total": r"$F$ (total)", "ch": r"$F_\mathrm{CH}$", "area": r"$F_\mathrm{area}$",
                 "rep": r"$F_\mathrm{rep}$", "adh": r"$F_\mathrm{adh}$"}
_STYLE = {"total": dict(color="k", lw=1.8), "ch": dict(color="#1f77b4"), "area": dict(color="#2ca02c"),
          "rep": dict(color="#d62728"), "adh": dict(color="#9467bd")}


def energy_figure(t, energy, area, alive, *, target_area=None, title=None) -> Figure:
    """Three panels sharing the t axis: free-energy terms, cell areas, living cells.

    Parameters
    ----------
    t : (n_frames,) array_like of float
        Frame times [time]; negative times are equilibration frames (shaded).
    energy : dict str -> (n_frames,) array_like of float
        Free-energy terms [energy] by name (``ch``, ``area``, ``rep``, ``adh``, ``total``).
    area : (n_frames, n_cells) array_like of float
        Cell areas A_i [sites²]; NaN for removed cells (left out).
    alive : (n_frames, n_cells) array_like of bool
        Which cells are in the tissue.
    target_area : float, optional
        πR² [sites²]: areas are then drawn as A_i / πR² and the target marked.
    title : str, optional

    Returns
    -------
    fig : matplotlib.figure.Figure
        ``fig.axes`` = [energy, area, alive count].
    """
    t = np.asarray(t, dtype=float)
    area = np.asarray(area, dtype=float)
    alive = np.asarray(alive, dtype=bool)
    n = len(t)
    if area.shape[0] != n or alive.shape != area.shape or any(len(v) != n for v in energy.values()):
        raise ValueError(f"energy_figure: every series needs {n} frames (area {area.shape}, alive {alive.shape})")
    fig = Figure(figsize=(7.0, 7.5), layout="constrained")
    ax_e, ax_a, ax_n = fig.subplots(3, 1, sharex=True)
    for k in ("total", "ch", "area", "rep", "adh"):
        if k in energy:
            ax_e.plot(t, np.asarray(energy[k], float), label=ENERGY_LABELS.get(k, k), **_STYLE.get(k, {}))
    ax_e.set_ylabel("free energy [energy]")

    scale = float(target_area) if target_area else 1.0
    a = np.where(alive, area, np.nan) / scale
    with np.errstate(invalid="ignore"), _quiet():
        mean, sd = np.nanmean(a, axis=1), np.nanstd(a, axis=1)
        lo, hi = np.nanmin(a, axis=1), np.nanmax(a, axis=1)
    ax_a.fill_between(t, mean - sd, mean + sd, color="#9ecae1", alpha=0.6, lw=0, label="mean ± s.d.")
    ax_a.plot(t, mean, color="#08519c", lw=1.5, label="mean")
    ax_a.plot(t, lo, color="#6baed6", lw=0.8, ls="--", label="min, max")
    ax_a.plot(t, hi, color="#6baed6", lw=0.8, ls="--")
    if target_area:
        ax_a.axhline(1.0, color="0.5", lw=0.8, ls=":", label=r"target $\pi R^2$")
        ax_a.set_ylabel(r"area $A_i / \pi R^2$")
    else:
        ax_a.set_ylabel(r"area $A_i$ [sites$^2$]")

    ax_n.step(t, alive.sum(axis=1), where="post", color="k", lw=1.2)
    ax_n.set_ylabel("living cells")
    ax_n.set_ylim(0, alive.shape[1] + 0.5)
    ax_n.set_xlabel("t [time]")
    from matplotlib.ticker import MaxNLocator
    ax_n.yaxis.set_major_locator(MaxNLocator(integer=True))
    if n and t[0] < 0:
        for ax in (ax_e, ax_a, ax_n):
            ax.axvspan(t[0], min(0.0, t[-1]), color="0.92", lw=0, zorder=0)
        ax_e.text(0.01, 0.02, "equilibration (t < 0)", transform=ax_e.transAxes, fontsize=8, color="0.4")
    if title:
        fig.suptitle(title, fontsize=10)
    for ax in (ax_e, ax_a):
        clear_legend(ax, fontsize=8)
    return fig


class _quiet:
    """Silence numpy's 'Mean of empty slice' for frames where every cell is gone."""

    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)
