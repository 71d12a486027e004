"""Where a sweep metric peaks along one swept key: the paper's τ* = argmax_τ D_diff(τ) (Fig. 3, S1).

``locate_peak(x, values)`` works on one curve: ``x`` the grid values of the key (e.g. τ) and, for
each, the metric of every seed. The seed means give the grid point of the maximum; if it is
interior, the peak is refined as the vertex of the parabola through it and its two neighbours, in
(log10 x, log10 metric) when ``log`` (D_diff spans decades over a log grid of τ). A concave
parabola through three points whose middle one is highest has its vertex between the outer two,
so the estimate always lies in the bracket (x[k-1], x[k+1]). If the maximum is at an end of the
grid the curve is monotonic there and only a bound is known (``interior`` false).

The error is a seed bootstrap: each resample draws, at every x, as many seed values as there are
(with replacement) and locates the peak of their means; ``p_interior`` is the fraction of resamples
whose maximum is interior (how sure the non-monotonicity is) and ``lo``/``hi`` the 16th and 84th
percentiles of the interior estimates (a ±1σ band). With two seeds this is coarse; the bracket is
the robust statement.

``peaks(directory, along, metric)`` applies it to every curve of a sweep (one per combination of
the other swept keys), from ``DIR/summary.csv`` (written by :func:`mpfield.sweep.analyse`), and
writes ``DIR/peak.csv``; a curve with fewer than three grid values with complete runs is skipped
with a warning. ``mpfield.sweep.analyse`` removes a ``peak.csv`` it has made stale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
import logging
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..io.sweep_layout import METRICS, PEAK, SUMMARY, atomic_write, canonical, csv_text, read_manifest, read_table

PEAK_COLUMNS = ("n_values", "n_runs", "x_max", "interior", "estimate", "bracket_lo", "bracket_hi", "lo", "hi",
                "p_interior")
logger = logging.getLogger("mpfield")


@dataclass(frozen=True)
class Peak:
    """The maximum of one curve: ``x_max`` the grid value with the largest seed mean, ``interior``
    whether it is not at an end of the grid, ``estimate`` the parabola vertex (NaN if not interior),
    ``bracket`` (x[k-1], x[k+1]) (one side NaN at an end), ``lo``/``hi`` the bootstrap 16/84 %
    band of the estimate, ``p_interior`` the bootstrap fraction of interior maxima (both NaN with a
    single seed)."""
    x_max: float
    interior: bool
    estimate: float
    bracket: tuple
    lo: float
    hi: float
    p_interior: float
    n_values: int = 0        # grid values with a finite metric
    n_runs: int = 0          # finite samples over them
    dropped: tuple = ()      # grid values left out (no finite metric)


def _vertex(x: np.ndarray, y: np.ndarray, k: np.ndarray, log: bool) -> np.ndarray:
    """Vertex of the parabola through points k-1, k, k+1 of each row of ``y`` (shape (m, n); ``k``
    shape (m,), interior, ``y[k]`` the first maximum of its row), in log10 coordinates if ``log``.

    With v1 > v0 and v1 >= v2 the parabola is concave and the denominator
    (u1 - u0)(v1 - v2) + (u2 - u1)(v1 - v0) is positive, so the closed form is safe."""
    u = np.log10(x) if log else x
    v = np.log10(y) if log else y
    r = np.arange(len(k))
    u0, u1, u2 = u[k - 1], u[k], u[k + 1]
    v0, v1, v2 = v[r, k - 1], v[r, k], v[r, k + 1]
    num = (u1 - u0) ** 2 * (v1 - v2) - (u2 - u1) ** 2 * (v1 - v0)
    den = (u1 - u0) * (v1 - v2) + (u2 - u1) * (v1 - v0)
    w = np.clip(u1 - 0.5 * num / den, u0, u2)
    return 10.0 ** w if log else w


def _grid_max(means: np.ndarray) -> np.ndarray:
    """Index of the maximum of each row of ``means`` (shape (m, n)); a maximum shared with an end of
    the grid is that end (a flat top at the edge claims no interior peak), otherwise the first."""
    k = np.argmax(means, axis=1)
    top = means[np.arange(len(k)), k]
    k = np.where(means[:, 0] == top, 0, k)
    return np.where(means[:, -1] == top, means.shape[1] - 1, k)


def locate_peak(x, values, *, log: bool = True, n_boot: int = 2000, seed: int = 0) -> Peak:
    """Locate the maximum over ``x`` of the seed means ``values[i]`` (a sequence of the seeds' metric
    at ``x[i]``); see the module docstring. Grid values without a finite sample are left out (listed
    in ``dropped``; the bracket then spans the gap); with a single seed at any grid value the
    bootstrap is meaningless and ``lo``, ``hi``, ``p_interior`` are NaN."""
    x = np.asarray(x, dtype=np.float64)
    vals = [np.asarray(v, dtype=np.float64) for v in values]
    if len(x) != len(vals):
        raise ValueError(f"{len(x)} grid values but {len(vals)} sets of samples")
    if len(set(x.tolist())) != len(x):
        raise ValueError("grid values must be distinct")
    vals = [v[np.isfinite(v)] for v in vals]
    keep = np.array([len(v) > 0 for v in vals], dtype=bool)
    dropped = tuple(sorted(float(v) for v in x[~keep]))
    x, vals = x[keep], [v for v, k in zip(vals, keep) if k]
    if len(x) < 3:
        raise ConfigError(f"a peak needs at least 3 grid values with a finite metric, got {len(x)}")
    order = np.argsort(x)
    x = x[order]
    vals = [vals[i] for i in order]
    if log and (np.any(x <= 0) or any(np.any(v <= 0) for v in vals)):
        raise ConfigError("a peak on log axes needs positive grid values and metric values "
                          "(use linear axes: --linear, log=False)")
    means = np.array([v.mean() for v in vals])
    n = len(x)
    k = int(_grid_max(means[None, :])[0])
    interior = 0 < k < n - 1
    est = float(_vertex(x, means[None, :], np.array([k]), log)[0]) if interior else math.nan
    bracket = (float(x[k - 1]) if k > 0 else math.nan, float(x[k + 1]) if k < n - 1 else math.nan)
    lo = hi = p_interior = math.nan
    if min(len(v) for v in vals) > 1:
        rng = np.random.default_rng(seed)
        # resampled seed means, shape (n_boot, n): at each x, len(v) draws with replacement per resample
        boot = np.stack([v[rng.integers(0, len(v), size=(n_boot, len(v)))].mean(axis=1) for v in vals], axis=1)
        kb = _grid_max(boot)
        inner = (kb > 0) & (kb < n - 1)
        p_interior = float(inner.mean())
        if inner.any():
            b = _vertex(x, boot[inner], kb[inner], log)
            lo, hi = np.percentile(np.log10(b) if log else b, [16, 84])
            lo, hi = (10.0 ** lo, 10.0 ** hi) if log else (float(lo), float(hi))
    return Peak(float(x[k]), bool(interior), float(est), bracket, float(lo), float(hi), p_interior,
                n, sum(len(v) for v in vals), dropped)


def peaks(directory, along: str = "adhesion.tau", metric: str = "D_diff", *, log: bool = True,
          n_boot: int = 2000, seed: int = 0) -> list[dict]:
    """Locate the peak of ``metric`` along the swept key ``along`` for every combination of the
    other swept keys (complete runs of ``DIR/summary.csv``); write ``DIR/peak.csv`` and return
    its rows (dicts: along, metric, axes ("log" / "linear"), the other keys, n_values, n_runs, x_max, interior, estimate, bracket_lo,
    bracket_hi, lo, hi, p_interior)."""
    directory = Path(directory)
    keys, _ = read_manifest(directory)
    if along not in keys:
        raise ConfigError(f"{directory} does not sweep {along!r}; its swept keys are {', '.join(keys)}")
    if metric not in METRICS:
        raise ConfigError(f"metric {metric!r} is not one of {', '.join(METRICS)}")
    rows = read_table(directory / SUMMARY)
    others = [k for k in keys if k != along]
    groups: dict = {}               # canonical other values -> (their values, {x: [metric of each seed]})
    for r in rows:
        if not isinstance(r[along], (int, float)) or isinstance(r[along], bool):
            raise ConfigError(f"{along} = {r[along]!r} is not a number: a peak needs a numeric swept key")
        _, curve = groups.setdefault(tuple(canonical(r[k]) for k in others), ({k: r[k] for k in others}, {}))
        curve.setdefault(float(r[along]), []).append(float(r[metric]))
    if not groups:
        raise ConfigError(f"{directory}/{SUMMARY} lists no complete runs")
    out, skipped = [], {}
    for _, (values, curve) in sorted(groups.items()):
        where = ", ".join(f"{k}={v}" for k, v in values.items()) or "the only curve"
        xs = sorted(curve)
        try:
            p = locate_peak(xs, [curve[x] for x in xs], log=log, n_boot=n_boot, seed=seed)
        except ConfigError as e:
            skipped.setdefault(str(e), []).append(where)
            continue
        if p.dropped:
            logger.warning("peak along %s at %s: no finite %s at %s = %s (left out; the bracket spans the gap)",
                           along, where, metric, along, ", ".join(f"{v:g}" for v in p.dropped))
        out.append({"along": along, "metric": metric, "axes": "log" if log else "linear", **values,
                    "n_values": p.n_values, "n_runs": p.n_runs, "x_max": p.x_max, "interior": p.interior,
                    "estimate": p.estimate, "bracket_lo": p.bracket[0], "bracket_hi": p.bracket[1], "lo": p.lo,
                    "hi": p.hi, "p_interior": p.p_interior})
    reasons = "; ".join(f"{', '.join(w)}: {e}" for e, w in skipped.items())
    if skipped and out:
        logger.warning("peak along %s skipped at %s", along, reasons)
    if not out:
        raise ConfigError(f"{directory}: no curve along {along} can be located: {reasons}")
    header = ["along", "metric", "axes", *others, *PEAK_COLUMNS]
    atomic_write(directory / PEAK, csv_text(header, [[d[h] for h in header] for d in out]))
    return out
