"""The files of a sweep directory: their names, the run directories, id rounding and the CSV tables.

The one place that spells the layout of a sweep directory (described in :mod:`mpfield.sweep`):
the planner and runner (:mod:`mpfield.sweep`) write it, the figures
(:mod:`mpfield.io.sweep_tables`, :mod:`mpfield.plotting.sweep`) read it. It lives in the
output layer, beside the trajectory layout (:mod:`mpfield.io.schema`), so that every layer above
can read a sweep without importing the sweep machinery.

- file names: :data:`MANIFEST`, :data:`SUMMARY`, :data:`SUMMARY_MEAN`, :data:`PEAK`, ...; a run's
  files are :func:`run_dir` ``/`` :data:`OUT`, :data:`CONFIG`, ...;
- values: :func:`round_sig` (floats to :data:`SIG_DIGITS` significant digits, as ids and ``--at``
  / ``--only`` selections compare them), :func:`same_value`, :func:`canonical`, :func:`format_value`;
- tables: :func:`read_manifest` (swept keys and :class:`Row` s), :func:`read_table` (a summary or
  peak table as dicts), :func:`csv_text` and :func:`atomic_write` to write them.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import parse_override, parse_value
from ..errors import ConfigError
from .schema import RUN_INTERRUPTED, STATUS_COMPLETE, STATUS_FAILED, STATUS_RUNNING

SIG_DIGITS = 12                    # swept values are rounded to this many significant digits

# ---- file names ---------------------------------------------------------------------------------
MANIFEST, SUMMARY, SUMMARY_MEAN = "manifest.csv", "summary.csv", "summary_mean.csv"
PEAK = "peak.csv"                  # mpfield.sweep.peak.peaks
SPEC_COPY, SBATCH, LOGS = "spec.toml", "sweep.sbatch", "logs"
RUNS = "runs"                      # DIR/runs/<id>/: one directory per run
OUT, CONFIG, ERROR = "out.h5", "config.toml", "error.txt"
OVERRIDES = "overrides.toml"       # a run's own config changes (sweep run --set), kept on re-plan
TIMING = "timing.jsonl"            # one JSON line per attempt at a run (run_one): steps, wall time, threads, CPU
TIMING_OPEN = "timing.open.json"   # the attempt in progress, its line as if it ended now (rewritten after each
                                   # checkpoint); an attempt killed outright leaves it, the next one appends it

# ---- columns ------------------------------------------------------------------------------------
MANIFEST_COLUMNS = ("index", "id", "seed", "status")     # around the swept keys: index, id, <keys>, seed, status
METRICS = ("D_diff", "beta", "dN_final", "psi6_final", "shape_index", "shape_frac_above", "n_extruded")
N_SEEDS = "n_seeds"                # summary_mean.csv: seeds averaged; each metric has a <metric>_sem column
SEM_SUFFIX = "_sem"

# ---- run status (the manifest's status column): a trajectory's run state, or pending -----------
PENDING = "pending"
RUNNING, INTERRUPTED, FAILED, COMPLETE = STATUS_RUNNING, RUN_INTERRUPTED, STATUS_FAILED, STATUS_COMPLETE
EXTENDED = "extended"              # complete, but a re-plan extended its time.duration: to be continued
STATUSES = (PENDING, RUNNING, INTERRUPTED, EXTENDED, FAILED, COMPLETE)


# ---- paths --------------------------------------------------------------------------------------
def run_dir(directory, run_id: str) -> Path:
    """``DIR/runs/<id>``: the directory of one run."""
    return Path(directory) / RUNS / run_id


def run_output(directory, run_id: str) -> Path:
    """``DIR/runs/<id>/out.h5``: the trajectory of one run."""
    return run_dir(directory, run_id) / OUT


# ---- values -------------------------------------------------------------------------------------
def round_sig(x, digits: int = SIG_DIGITS):
    """Floats rounded to ``digits`` significant digits (``linspace(0.1, 1.5, 8)[5]`` -> 1.1);
    other values unchanged. Used for ids, configs and ``--at`` selections alike."""
    if isinstance(x, (float, np.floating)) and math.isfinite(float(x)):
        return float(f"{float(x):.{digits}g}")
    if isinstance(x, np.integer):
        return int(x)
    return x


def same_value(a, b) -> bool:
    """Grid values equal after rounding to :data:`SIG_DIGITS` significant digits (numbers compared
    as floats, anything else as text): how a ``--at`` value is matched to the grid."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return round_sig(float(a)) == round_sig(float(b))
    return str(a) == str(b)


def canonical(v) -> str:
    """A value as text that tells apart what TOML tells apart (``1`` and ``1.0``): the key of a
    grid point in ids and groupings."""
    return json.dumps(v if not isinstance(v, float) else repr(v))


def format_value(v) -> str:
    """A value as written in the sweep's CSV files and messages (TOML spelling of booleans, repr of floats)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def parse_cell(raw: str):
    """A manifest cell back as the value it was written from ('' stays '')."""
    return parse_override("v=" + raw)[1] if raw != "" else raw


# ---- tables -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Row:
    """A manifest row: index, id, swept values (key -> value), seed, status as last written."""
    index: int
    id: str
    values: dict
    seed: int
    status: str


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed over it (readers see old or new)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def csv_text(header: list[str], rows: list[list]) -> str:
    """A CSV table with ``header``; non-string cells written with :func:`format_value`."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows([[format_value(v) if not isinstance(v, str) else v for v in r] for r in rows])
    return buf.getvalue()


def manifest_header(keys) -> list[str]:
    """The columns of manifest.csv for the swept ``keys``."""
    return ["index", "id", *keys, "seed", "status"]


def check_sweep_directory(directory, planning: bool = False) -> None:
    """ConfigError when ``directory`` exists but is not a directory (a spec or a trajectory given where
    a sweep directory is wanted: ``mpfield sweep run spec.toml``; ``planning``: ``plan -d FILE``)."""
    d = Path(directory)
    if d.exists() and not d.is_dir():
        if planning:
            raise ConfigError(f"-d {d} is a file: -d names the sweep's directory (a new one, or a planned sweep)")
        hint = (f"; plan it first: mpfield sweep plan {d} -d DIR, then give DIR" if d.suffix == ".toml" else "")
        raise ConfigError(f"{d} is a file, not a sweep directory{hint}")


def read_manifest(directory) -> tuple[list[str], list[Row]]:
    """(swept keys, rows) of DIR/manifest.csv."""
    check_sweep_directory(directory)
    p = Path(directory) / MANIFEST
    try:
        with open(p, newline="") as fh:
            rd = csv.reader(fh)
            header = next(rd)
            body = list(rd)
    except FileNotFoundError:
        raise ConfigError(f"{directory} is not a planned sweep (no {MANIFEST}); run 'mpfield sweep plan' first") from None
    keys = header[2:-2]
    rows = [Row(int(r[0]), r[1], {k: parse_cell(v) for k, v in zip(keys, r[2:-2])}, int(r[-2]), r[-1])
            for r in body]
    return keys, rows


def read_table(path) -> list[dict]:
    """The rows of a sweep's CSV table (summary.csv, summary_mean.csv, peak.csv, manifest.csv) as
    dicts of parsed values; FileNotFoundError naming ``mpfield sweep analyse`` when it is missing."""
    path = Path(path)
    try:
        with open(path, newline="") as fh:
            return [{k: parse_value(v) for k, v in row.items()} for row in csv.DictReader(fh)]
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} not found; run 'mpfield sweep analyse {path.parent}' first") from None


def swept_keys(columns, *, table: str = MANIFEST) -> list[str]:
    """The swept keys among the ``columns`` of a manifest or summary_mean.csv (``table``)."""
    if table == MANIFEST:
        return [c for c in columns if c not in MANIFEST_COLUMNS]
    if table == SUMMARY_MEAN:
        return [c for c in columns if c != N_SEEDS and not c.startswith(METRICS)]
    raise ValueError(f"swept_keys reads {MANIFEST} or {SUMMARY_MEAN}, not {table}")
