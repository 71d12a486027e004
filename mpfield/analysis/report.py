"""One trajectory's observables in one call: what ``mpfield analyse`` prints and writes.

:func:`analyse` reads the datasets of a trajectory (any object with the attributes of
:class:`mpfield.io.Trajectory`: ``time, com, offsets, pairs, n_cells, Lx, Ly, n_frames,
config_text, attrs, run_state``, and for the shape index ``field_frames`` and ``box_fields``;
this module never opens files itself) and returns an :class:`Analysis`: the time series (MSD from
t = 0, window MSD, ⟨ΔN_i⟩, |ψ6|, mean shape index q) and the scalars (N, T, D_diff, α, β with its
errors, final ⟨ΔN_i⟩, final |ψ6|, the distribution of q). :func:`summarise` is the same as a
JSON-ready dict, the form the sweep layer stores per run::

    from mpfield import open_trajectory
    from mpfield.analysis import summarise
    with open_trajectory("out.h5") as tr:
        s = summarise(tr, fit_range=(10.0, 500.0))
    s["D_diff"], s["fit"]["beta"], s["fit"]["beta_stderr_lsq"]

Choices (all recorded in the summary):

- MSD is the paper's, from the first frame (MODEL §7); ``window=True`` fits the time-averaged
  (all time origins) MSD instead. ``D_diff = MSD(T)/(4T)`` is the same for both (at the last lag
  the window MSD has the single origin t = 0).
- ``drift=True`` removes the tissue's centre-of-mass motion before the MSD (``--subtract-drift``);
  off by default, as in the paper. ΔN and ψ6 do not depend on it.
- The fit is :func:`~mpfield.analysis.power_law_fit` on ``t − t[0]`` over ``fit_range``
  (default: every frame but the first). Its error ``beta_stderr_lsq`` is the least-squares standard
  error (assumes independent points, usually too small for one MSD curve); a moving-block bootstrap
  error ``beta_stderr_boot`` (``N_BOOT`` resamples, seed 0) is reported beside it. When the MSD is
  no power law over the fit's range (:func:`~mpfield.analysis.fit.power_law_doubt`: it falls by more
  than 20 % below an earlier value there, or the fitted β ≤ 0), ``warnings`` says so; the numbers
  are still reported, as ``mpfield plot`` draws the line dashed.
- The shape index ``q = P / √A`` of every cell's φ = ½ contour
  (:mod:`~mpfield.analysis.shape`) is computed on the frames that store fields; its statistics
  (``shape_index``: mean, median, fraction with ``q > q_threshold``, histogram on the fixed bins
  :data:`~mpfield.analysis.shape.Q_BIN_EDGES`) pool every cell of every such frame. A file
  without stored fields (``output.fields_every = 0``) is analysed as before, with
  ``shape_index`` None and ``shape_index_error`` saying why.
- A run that is not complete (interrupted, failed, still running) is analysed over the frames
  present; ``complete`` is False and ``note`` says so.
- Removed (extruded) cells (``traj.alive``, ``traj.extrusions``; a file without them has every cell
  alive): the MSD, D_diff and the fits are over the cells alive at the last frame
  (``n_cells_msd``); ⟨ΔN_i⟩ and |ψ6| average over the cells alive in each frame; a neighbour lost to a
  removal is not a neighbour change but is counted apart (``final_mean_dN_removal``).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np

from .fit import PowerLawFit, power_law_doubt, power_law_fit
from .hexatic import hexatic
from .msd import d_diff, msd
from .neighbours import _changes, check_alive
from .shape import LEVEL, Q_BIN_EDGES, Q_THRESHOLD, ShapeIndexResult, shape_index_frames, shape_statistics

__all__ = ["Analysis", "analyse", "summarise", "format_table", "CSV_COLUMNS", "N_BOOT", "Q_THRESHOLD"]

N_BOOT = 1000          # bootstrap resamples for beta_stderr_boot (seeded: reproducible)
CSV_COLUMNS = ("t", "msd", "msd_window", "mean_dN", "psi6", "shape_index", "n_alive", "mean_dN_removal")
NO_FIELDS = "the file stores no fields (output.fields_every = 0): no shape index"
COMPLETE = "complete"


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _num(x):
    """float for JSON: NaN / inf -> None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True, eq=False)
class Analysis:
    """The observables of one trajectory (see :func:`analyse`).

    Attributes
    ----------
    t : (n_frames,) float64
        Frame times [time].
    msd : (n_frames,) float64
        MSD from the first frame [sites²] (drift removed if ``drift``).
    msd_window : (n_frames,) float64
        Time-averaged MSD at lag ``t − t[0]`` [sites²] (drift removed if ``drift``).
    mean_dn : (n_frames,) float64
        ``⟨ΔN_i⟩(t)`` over the cells alive in each frame [events], removals' losses excluded.
    psi6 : (n_frames,) float64
        ``|ψ6|(t)`` over the cells alive in each frame [dimensionless].
    fit : PowerLawFit or None
        Fit of the MSD named by ``msd_origin``; None when it cannot be made (``fit_error`` says why).
    D_diff : float or None
        ``MSD(T) / (4 T)`` [sites² / time]; None with fewer than two frames.
    meta : dict
        n_cells, n_frames, T, run_state, complete, note, schema_version, config_sha256, Lx, Ly,
        msd_origin, drift_subtracted, fit_range_requested, fit_error, warnings, input,
        q_threshold, shape_index_error, n_cells_msd, n_cells_alive, n_extruded, extrusions.
    shape_index : (n_frames,) float64
        Mean over cells of the shape index ``q = P / √A`` [dimensionless] at the frames that store
        fields, NaN at the others (and everywhere in a file without fields).
    shape : ShapeIndexResult or None
        Per-cell perimeter, area and q of every field frame; None without stored fields.
    n_alive : (n_frames,) int64
        Cells alive in each frame.
    mean_dn_removal : (n_frames,) float64
        Neighbours lost to removals, cumulative, averaged like ``mean_dn`` [events].
    """

    t: np.ndarray
    msd: np.ndarray
    msd_window: np.ndarray
    mean_dn: np.ndarray
    psi6: np.ndarray
    fit: PowerLawFit | None
    D_diff: float | None
    meta: dict = field(default_factory=dict)
    shape_index: np.ndarray | None = None
    shape: ShapeIndexResult | None = None
    n_alive: np.ndarray | None = None
    mean_dn_removal: np.ndarray | None = None

    @property
    def msd_fitted(self) -> np.ndarray:
        """(n_frames,) float64: the MSD curve the power law was fitted to."""
        return self.msd_window if self.meta["msd_origin"] == "window" else self.msd

    def summary(self) -> dict:
        """JSON-ready dict of the scalars (NaN -> None); see the module docstring."""
        m = self.meta
        f = self.fit
        fit = None
        if f is not None:
            fit = {"alpha": _num(f.alpha), "beta": _num(f.beta),
                   "beta_stderr_lsq": _num(f.beta_stderr_lsq),
                   "beta_stderr_boot": _num(f.beta_stderr_boot), "boot_block": f.block,
                   "n_boot": f.n_boot, "log_alpha_stderr_lsq": _num(f.log_alpha_stderr_lsq),
                   "t_min": _num(f.t_min), "t_max": _num(f.t_max), "n_points": f.n_points,
                   "error_note": "beta_stderr_lsq: least-squares standard error, assumes independent "
                                 "points (an underestimate for one MSD curve); beta_stderr_boot: "
                                 "moving-block bootstrap over the fitted points"}
        return {
            "input": m.get("input"),
            "schema_version": m.get("schema_version"),
            "config_sha256": m.get("config_sha256"),
            "run_state": m["run_state"],
            "complete": m["complete"],
            "note": m["note"],
            "n_cells": m["n_cells"],
            "n_cells_alive": m.get("n_cells_alive", m["n_cells"]),
            "n_cells_msd": m.get("n_cells_msd", m["n_cells"]),
            "n_extruded": m.get("n_extruded", 0),
            "extrusions": list(m.get("extrusions", ())),
            "n_frames": m["n_frames"],
            "T": _num(m["T"]),
            "Lx": m["Lx"], "Ly": m["Ly"],
            "msd_origin": m["msd_origin"],
            "drift_subtracted": m["drift_subtracted"],
            "fit_range": [_num(f.t_min), _num(f.t_max)] if f is not None else None,
            "fit_range_requested": m["fit_range_requested"],
            "fit_error": m["fit_error"],
            "warnings": list(m["warnings"]),
            "D_diff": _num(self.D_diff),
            "final_msd": _num(self.msd[-1]),
            "fit": fit,
            "final_mean_dN": _num(self.mean_dn[-1]),
            "final_mean_dN_removal": _num(self.mean_dn_removal[-1]) if self.mean_dn_removal is not None else 0.0,
            "final_psi6": _num(self.psi6[-1]),
            "shape_index": self._shape_summary(),
            "shape_index_error": m.get("shape_index_error"),
        }

    def _shape_summary(self) -> dict | None:
        """The ``shape_index`` entry of :meth:`summary` (None without fields)."""
        s = self.shape
        if s is None or not len(s.frames):
            return None
        stats = shape_statistics(s.q, threshold=self.meta.get("q_threshold", Q_THRESHOLD), bin_edges=Q_BIN_EDGES)
        means = s.mean
        return {"level": LEVEL, "n_field_frames": int(len(s.frames)),
                "t_first": _num(s.t[0]), "t_last": _num(s.t[-1]),
                "final_mean": _num(means[-1]), **stats,
                "note": "q = P / sqrt(A) of every cell's phi = 1/2 contour (marching squares); statistics "
                        "pooled over every cell of every frame with stored fields"}


def analyse(traj, fit_range=None, window=False, drift=False, *, n_boot=N_BOOT,
            q_threshold=Q_THRESHOLD, shape=True) -> Analysis:
    """Compute every observable of ``traj`` over the frames it holds.

    Parameters
    ----------
    traj : mpfield.io.Trajectory (or an object with the same attributes)
        The measurement frames (t >= 0) of a run; may be incomplete.
    fit_range : (float, float), optional
        ``(t_min, t_max)`` of the power-law fit [time, measured from the first frame]; default
        every frame but the first (see :func:`~mpfield.analysis.power_law_fit`).
    window : bool
        Fit the time-averaged (window) MSD instead of the MSD from the first frame.
    drift : bool
        Remove the tissue's centre-of-mass motion before computing MSDs (off in the paper).
    n_boot : int
        Bootstrap resamples for ``beta_stderr_boot`` (0: skip).
    q_threshold : float
        The summary's ``shape_index.fraction_above`` counts the cells with ``q > q_threshold``
        (default :data:`~mpfield.analysis.shape.Q_THRESHOLD` = 4.5: strip-shaped cells).
    shape : bool
        Compute the shape index (reads every stored field frame); False skips it (``shape_index``
        None, ``shape_index_error`` says so), for callers that need only the MSD or ΔN.

    Returns
    -------
    Analysis

    Raises
    ------
    ValueError
        The trajectory holds no frames, ``fit_range`` is not two increasing numbers, or
        ``q_threshold`` is not a finite number.
    """
    n = int(traj.n_frames)
    if n == 0:
        raise ValueError(f"{getattr(traj, 'path', 'trajectory')}: no frames written yet, nothing to analyse")
    if fit_range is not None:
        fit_range = tuple(float(x) for x in fit_range)
        if len(fit_range) != 2 or not fit_range[1] > fit_range[0]:
            raise ValueError(f"fit range must be two times T0 < T1, got {fit_range!r}")
    q_threshold = float(q_threshold)
    if not math.isfinite(q_threshold):
        raise ValueError(f"q threshold must be a finite number, got {q_threshold!r}")
    t = np.asarray(traj.time, dtype=np.float64)[:n]
    com = np.asarray(traj.com, dtype=np.float64)[:n]
    graph = getattr(traj, "neighbour_graph", None)
    if graph is not None:       # one consistent read of offsets and pairs
        offsets, pairs = graph.offsets, graph.pairs
    else:
        offsets, pairs = traj.offsets, traj.pairs
    n_cells = int(traj.n_cells)
    lag = t - t[0]
    warnings = []       # returned in the summary, not logged: this package imports no logging
    if n > 2 and np.ptp(np.diff(t)) > 1e-6 * max(1.0, float(np.abs(t).max())):
        warnings.append("frames are not equally spaced in time; the window MSD assumes they are")
    alive = getattr(traj, "alive", None)                       # None: an object without removals
    alive = check_alive(None if alive is None else np.asarray(alive)[:n], n, n_cells)
    extrusions = _extrusions(getattr(traj, "extrusions", None))
    first = np.asarray(pairs[int(offsets[0]):int(offsets[1])], dtype=np.int64).reshape(-1, 2)
    lonely = int((alive[0] & (np.bincount(first.ravel(), minlength=n_cells)[:n_cells] == 0)).sum())
    if lonely and int(alive[0].sum()) > 1:
        warnings.append(f"at t = {t[0]:g}, the first frame, {lonely} of {int(alive[0].sum())} cells have no neighbour: "
                        "the tissue was not confluent when the measurement began (time.equilibrate too short?); "
                        "the MSD, β and ⟨ΔN_i⟩ include its spreading")

    # MSD, D_diff and the fits over the cells alive at the last frame (alive in every frame before it)
    keep = alive[-1]
    n_msd = int(keep.sum())
    fit, fit_error, D = None, None, None
    if n_msd:
        com_m = com if n_msd == n_cells else com[:, keep]
        m_first = msd(com_m, origin="first", drift=drift)
        m_window = msd(com_m, origin="window", drift=drift)
        D = d_diff(lag, m_first) if n >= 2 and lag[-1] > 0 else None
        fitted = m_window if window else m_first
        try:
            lo, hi = fit_range if fit_range is not None else (None, None)
            fit = power_law_fit(lag, fitted, lo, hi, n_boot=n_boot if n > 3 else 0, rng=0)
            doubt = power_law_doubt(lag, fitted, fit)
            if doubt:
                warnings.append(f"MSD fit β = {fit.beta:.3g} on t = {fit.t_min:g}..{fit.t_max:g}: {doubt}")
        except ValueError as e:
            fit_error = str(e)
            warnings.append(f"no power-law fit: {e}")
    else:
        m_first = m_window = np.full(n, np.nan)
        fit_error = "no cell is alive at the last frame"
        warnings.append(f"no MSD and no power-law fit: {fit_error}")
    n_alive = alive.sum(axis=1)
    dn, dn_removal = _changes(offsets, pairs, n_cells, alive)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_dn = (dn * alive).sum(axis=1) / n_alive
        mean_dn_removal = (dn_removal * alive).sum(axis=1) / n_alive
    order = hexatic(com, offsets, pairs, traj.Lx, traj.Ly, alive=alive).order

    shape_res, shape_error = None, None
    q_mean = np.full(n, np.nan)
    if not shape:
        shape_error = "not computed (analyse(..., shape=False))"
    else:
        ff = np.asarray(getattr(traj, "field_frames", ()), dtype=np.int64)
        ff = ff[ff < n]                 # a run still writing may have added frames since n was read
        if len(ff):
            shape_res = shape_index_frames(traj, frames=ff)
            q_mean[shape_res.frames] = shape_res.mean
        else:
            shape_error = NO_FIELDS

    state = str(traj.run_state)
    complete = state == COMPLETE
    note = None
    if not complete:
        planned = _planned_duration(traj)
        of = f" of {planned:g}" if planned is not None else ""
        said = {"failed": "run failed", "interrupted": "run interrupted", "running": "run still running"}.get(state, f"run {state}")
        note = f"{said}: analysed the {n} frame(s) present (t = {t[0]:g} .. {t[-1]:g}{of})"
    attrs = traj.attrs
    meta = {
        "input": str(getattr(traj, "path", "")) or None,
        "schema_version": int(attrs["schema_version"]) if "schema_version" in attrs else None,
        "config_sha256": _sha256(traj.config_text),
        "run_state": state, "complete": complete, "note": note,
        "n_cells": n_cells, "n_frames": n, "T": float(lag[-1]),
        "Lx": int(traj.Lx), "Ly": int(traj.Ly),
        "msd_origin": "window" if window else "first", "drift_subtracted": bool(drift),
        "fit_range_requested": list(fit_range) if fit_range is not None else None,
        "fit_error": fit_error, "warnings": warnings,
        "q_threshold": q_threshold, "shape_index_error": shape_error,
        "n_cells_msd": n_msd, "n_cells_alive": int(n_alive[-1]), "n_extruded": len(extrusions),
        "extrusions": extrusions,
    }
    return Analysis(t=t, msd=m_first, msd_window=m_window, mean_dn=mean_dn, psi6=order, fit=fit,
                    D_diff=D, meta=meta, shape_index=q_mean, shape=shape_res, n_alive=n_alive,
                    mean_dn_removal=mean_dn_removal)


def _extrusions(ex) -> list[dict]:
    """The removals as JSON-ready dicts (step, t, cell, neighbours); [] for none or an old file."""
    if ex is None:
        return []
    return [{"step": int(ex.step[e]), "t": float(ex.time[e]), "cell": int(ex.cell[e]),
             "neighbours": [int(x) for x in ex.neighbours_of(e)]} for e in range(len(ex))]


def _planned_duration(traj):
    try:
        return float(traj.config.time.duration)
    except Exception:   # an unreadable config must not stop the analysis of the data
        return None


def summarise(traj, fit_range=None, window=False, drift=False, *, q_threshold=Q_THRESHOLD) -> dict:
    """``analyse(traj, ...).summary()``: the JSON summary of ``mpfield analyse`` as a dict."""
    return analyse(traj, fit_range=fit_range, window=window, drift=drift, q_threshold=q_threshold).summary()


def _fmt(x, spec=".4g"):
    return "n/a" if x is None else format(x, spec)


def format_table(summary: dict) -> str:
    """The short table printed by ``mpfield analyse`` (one quantity per line)."""
    s, f = summary, summary["fit"]
    origin = "time-averaged (window) MSD" if s["msd_origin"] == "window" else "MSD from t = 0"
    n_ext = s.get("n_extruded", 0)
    cells = str(s["n_cells"])
    if n_ext or s.get("n_cells_msd", s["n_cells"]) != s["n_cells"]:
        times = ", ".join(f"{e['t']:g}" for e in s.get("extrusions", ())[:6])
        cells += (f"  ({n_ext} extruded{' at t = ' + times if times else ''}; {s['n_cells_alive']} alive at "
                  f"the end, MSD and fit over {s['n_cells_msd']})")
    rows = [("N (cells)", cells),
            ("T", f"{_fmt(s['T'])}  ({s['n_frames']} frames, {s['run_state']})"),
            ("D_diff = MSD(T)/4T", _fmt(s["D_diff"])),
            ]
    if f is None:
        rows += [("alpha, beta", f"n/a ({s['fit_error']})")]
    else:
        boot = f", bootstrap s.e. {_fmt(f['beta_stderr_boot'], '.2g')}" if f["beta_stderr_boot"] is not None else ""
        rows += [("alpha", _fmt(f["alpha"])),
                 ("beta", f"{_fmt(f['beta'])} ± {_fmt(f['beta_stderr_lsq'], '.2g')} "
                          f"(least-squares s.e.{boot})"),
                 ("fit", f"{origin}, t = {_fmt(f['t_min'])} .. {_fmt(f['t_max'])} ({f['n_points']} points)")]
    rows += [("final <dN_i>", _fmt(s["final_mean_dN"]) + (
                 f"  (living cells; neighbours lost to removals apart: {_fmt(s.get('final_mean_dN_removal'))})"
                 if n_ext else "")),
             ("final |psi6|", _fmt(s["final_psi6"], ".4f"))]
    q = s.get("shape_index")
    if q is None:
        rows.append(("shape index q", "n/a (no stored fields)" if s.get("shape_index_error") == NO_FIELDS
                     else f"n/a ({s.get('shape_index_error')})"))
    else:
        above = "n/a" if q["fraction_above"] is None else f"{100 * q['fraction_above']:.1f} %"
        rows.append(("shape index q", f"mean {_fmt(q['mean'], '.4f')}, median {_fmt(q['median'], '.4f')}, "
                                      f"{above} above {q['threshold']:g} ({q['n_field_frames']} field frames)"))
    if s["drift_subtracted"]:
        rows.append(("drift", "tissue centre-of-mass motion subtracted"))
    w = max(len(k) for k, _ in rows)
    lines = [f"{k:<{w}}  {v}" for k, v in rows]
    if s["note"]:
        lines.append(f"note: {s['note']}")
    lines += [f"warning: {w}" for w in s.get("warnings", ()) if not w.startswith("no power-law fit")]
    return "\n".join(lines)
