"""The analysis of a sweep's runs: one row of metrics per complete run (``summarise_run``), written
to DIR/summary.csv with the seed means in DIR/summary_mean.csv (``analyse``; see :mod:`mpfield.sweep`)."""

from __future__ import annotations

import csv
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError, SchemaError
from ..io.sweep_layout import (COMPLETE, METRICS, N_SEEDS, OUT, PEAK, SEM_SUFFIX, SUMMARY, SUMMARY_MEAN,
                               atomic_write, canonical, csv_text, parse_cell, read_manifest, run_dir)
from .spec import LEGACY_METRICS, format_overrides, run_overrides, run_status

logger = logging.getLogger(__name__)


def summarise_run(out, warnings: list | None = None) -> dict:
    """D_diff, beta (power-law exponent of the MSD from the first frame), final <dN_i>, final
    |psi6|, the mean shape index q over every cell of every field frame (``shape_index``), the
    fraction of those with q > 4.5 (``shape_frac_above``; both NaN for a run without stored fields)
    and the number of cells extruded of one trajectory, from :func:`mpfield.analysis.summarise` (what
    ``mpfield analyse`` prints; with extrusions the others are over the cells left). ``warnings``, a
    list, is extended with that summary's warnings (what the numbers should be read with)."""
    from ..analysis import summarise
    from ..io.trajectory import open_trajectory
    with open_trajectory(out) as tr:
        s = summarise(tr)
    if warnings is not None:
        warnings.extend(s.get("warnings") or ())
    nan = lambda x: math.nan if x is None else float(x)  # noqa: E731
    q = s["shape_index"] or {}
    return {"D_diff": nan(s["D_diff"]), "beta": nan((s["fit"] or {}).get("beta")),
            "dN_final": nan(s["final_mean_dN"]), "psi6_final": nan(s["final_psi6"]),
            "shape_index": nan(q.get("mean")), "shape_frac_above": nan(q.get("fraction_above")),
            "n_extruded": float(s["n_extruded"])}


@dataclass(frozen=True)
class Summary:
    keys: list
    rows: list            # dicts: id, keys..., seed, metrics
    means: list           # dicts: keys..., n_seeds, metric, metric_sem
    missing: list         # ids of runs not complete
    carried: list = ()    # ids of runs whose rows came from analyse(keep=...)


def _sem(x: np.ndarray) -> float:
    return float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.nan


def read_kept_rows(directory, path) -> dict:
    """The rows of an earlier ``summary.csv`` of this sweep (``analyse(..., keep=path)``), by run id,
    checked against DIR's manifest: same columns, every id a planned run with the same swept values
    and seed. The id names the grid point and seed, not the base config: the file must come from the
    same spec (a copy of this sweep's own summary, e.g. kept when its trajectories were deleted).
    A summary written before the shape index or extrusions were added (columns without
    ``shape_index`` and ``shape_frac_above``, or without ``n_extruded``) is read too: its rows carry
    NaN, or 0 extrusions, there (a warning says so), and those metrics are left out when a row is
    compared with its rerun."""
    keys, rows = read_manifest(directory)
    by_id = {r.id: r for r in rows}
    path = Path(path)
    need = ["id", *keys, "seed", *METRICS, "overrides"]
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            table = [(reader.line_num, t) for t in reader]
    except FileNotFoundError:
        raise ConfigError(f"--keep {path}: no such file") from None
    columns = [h for h in header if h != "source"]
    missing = [q for q in METRICS if q not in columns]
    if set(missing) - set(LEGACY_METRICS) or columns != [h for h in need if h not in missing]:
        raise ConfigError(f"--keep {path}: not a summary.csv of this sweep (columns {', '.join(header) or 'none'}; "
                          f"expected {', '.join(need)})")
    present = tuple(q for q in METRICS if q not in missing)
    if missing:
        what = [w for w, qs in (("the shape index", ("shape_index", "shape_frac_above")), ("extrusions", ("n_extruded",)))
                if any(q in missing for q in qs)]
        logger.warning("--keep %s was written before %s: its rows carry %s there", path, " and ".join(what),
                       ", ".join(f"{q} = {LEGACY_METRICS[q]}" for q in missing))
    kept = {}
    for n, t in table:
        if None in t or any(v is None for v in t.values()):
            raise ConfigError(f"--keep {path}, line {n}: {len(header)} cells expected (a truncated or extended row)")
        r = by_id.get(t["id"])
        if r is None:
            raise ConfigError(f"--keep {path}, line {n}: run {t['id']!r} is not planned in {directory} "
                              "(a summary of another sweep?)")
        got = {k: parse_cell(t[k]) for k in keys}
        if any(canonical(got[k]) != canonical(r.values[k]) for k in keys) or t["seed"] != str(r.seed):
            raise ConfigError(f"--keep {path}, line {n}: run {t['id']} has swept values or seed that differ "
                              f"from the manifest's")
        if t["id"] in kept:
            raise ConfigError(f"--keep {path}, line {n}: run {t['id']} appears twice")
        try:
            metrics = {q: float(t[q]) if q in present else LEGACY_METRICS[q] for q in METRICS}
        except ValueError:
            raise ConfigError(f"--keep {path}, line {n}: a metric of run {t['id']} is not a number") from None
        earlier = t.get("source") or ""
        kept[t["id"]] = {"id": r.id, **r.values, "seed": r.seed, **metrics, "overrides": t["overrides"],
                         "source": earlier if earlier.startswith("kept:") else f"kept:{path}", "_metrics": present}
    return kept


def _start_state(out: Path):
    """(source path, sha256 of the state read) of a run that started from ``[init] from``, else None
    (also for files written before the digest was recorded)."""
    from ..io import schema as S
    from ..io.trajectory import open_trajectory
    try:
        with open_trajectory(out) as tr:
            a = tr.attrs
            src, sha = a.get(S.A_INIT_FROM), a.get(S.A_INIT_STATE_SHA)
    except (SchemaError, OSError, KeyError):
        return None
    return (str(src), str(sha)) if src and sha else None


def analyse(directory, *, keep=None) -> Summary:
    """Analyse every complete run; write DIR/summary.csv (one row per run, with the config changes
    of a run that changed its numerical settings (``run --set``) in its ``overrides`` column) and DIR/summary_mean.csv
    (mean over seeds and its standard error std/sqrt(n), NaN for a single seed). A DIR/peak.csv
    (:func:`mpfield.sweep.peaks`) is removed: it was located on the previous summary.

    ``keep``: an earlier summary.csv of this sweep (:func:`read_kept_rows`); its row of a run whose
    trajectory is not in DIR (deleted or lost) is carried over, marked ``kept:<file>`` in the ``source``
    column (``run`` for a row analysed here; a row the file itself had carried keeps its label). A run
    with a trajectory is never replaced by its kept row: complete, it is analysed again and a warning
    names it if its kept row differs (the same run gives the same bits); not complete (running,
    interrupted, failed, or extended by a re-plan), it is left out like any incomplete run and named."""
    directory = Path(directory)
    keys, rows = read_manifest(directory)
    kept = read_kept_rows(directory, keep) if keep is not None else {}
    out, missing, carried, differ, not_carried = [], [], [], [], []
    starts: dict = {}                  # [init] from source -> {state sha256: [run ids]}
    for r in rows:
        rdir = run_dir(directory, r.id)
        if run_status(rdir) != COMPLETE:
            if r.id in kept and not (rdir / OUT).exists():
                out.append(kept[r.id])
                carried.append(r.id)
            else:
                missing.append(r.id)
                if r.id in kept:
                    not_carried.append(r.id)
            continue
        said: list = []
        d = {"id": r.id, **r.values, "seed": r.seed, **summarise_run(rdir / OUT, said),
             "overrides": format_overrides(run_overrides(rdir)), "source": "run"}
        src = _start_state(rdir / OUT)
        if src is not None:
            starts.setdefault(src[0], {}).setdefault(src[1], []).append(r.id)
        if r.id in kept and any(repr(kept[r.id][q]) != repr(d[q]) for q in (*kept[r.id]["_metrics"], "overrides")):
            differ.append(r.id)
        for w in said:                       # what mpfield analyse would print under that run's table
            logger.warning("run %s: %s", r.id, w)
        out.append(d)
    means = []
    groups: dict = {}
    for d in out:
        groups.setdefault(tuple(canonical(d[k]) for k in keys), []).append(d)
    for g in groups.values():
        m = {k: g[0][k] for k in keys}
        m[N_SEEDS] = len(g)
        for q in METRICS:
            x = np.array([d[q] for d in g], dtype=np.float64)
            m[q], m[q + SEM_SUFFIX] = float(np.mean(x)), _sem(x)
        means.append(m)
    h1 = ["id", *keys, "seed", *METRICS, "overrides", "source"]
    text = csv_text(h1, [[d[k] for k in h1] for d in out])
    try:
        same = (directory / SUMMARY).read_text() == text
    except OSError:
        same = False
    if not same and (directory / PEAK).exists():     # located on the old summary: stale now
        (directory / PEAK).unlink()
        logger.warning("removed %s: it was located on the previous %s; run 'mpfield sweep analyse %s --peak KEY' "
                       "again", directory / PEAK, SUMMARY, directory)
    atomic_write(directory / SUMMARY, text)
    h2 = [*keys, N_SEEDS, *[x for q in METRICS for x in (q, q + SEM_SUFFIX)]]
    atomic_write(directory / SUMMARY_MEAN, csv_text(h2, [[d[k] for k in h2] for d in means]))
    for src, by in starts.items():
        if len(by) > 1:
            logger.warning("the runs started from %s began from %d different states of it (init_state_sha256): %s; "
                           "the file changed between them, so their means mix starting states", src, len(by),
                           "; ".join(f"{h[:12]}...: {', '.join(ids)}" for h, ids in by.items()))
    if missing:
        logger.warning("%d runs are not complete and were left out of %s", len(missing), SUMMARY)
    if carried:
        logger.warning("%d runs not complete here were carried over from %s: %s", len(carried), keep,
                       ", ".join(carried))
    if not_carried:
        logger.warning("%d runs of %s were not carried over: their trajectories are in DIR but not complete: %s",
                       len(not_carried), keep, ", ".join(not_carried))
    if differ:
        logger.warning("%d complete runs differ from their rows in %s (analysed here; not the same bits): %s",
                       len(differ), keep, ", ".join(differ))
    changed = [d["id"] for d in out if d["overrides"]]
    if changed:
        logger.warning("%d runs ran with their own numerical settings (summary.csv, column overrides): %s",
                       len(changed), ", ".join(changed))
    return Summary(keys, out, means, missing, carried)


