"""Sweep specs, planning, the manifest and run status from files (see :mod:`mpfield.sweep`)."""

from __future__ import annotations

import datetime
import hashlib
import itertools
import json
import logging
import math
import os
import re
import shlex
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config, apply_overrides, dump_toml, parse_toml, read_text, read_toml
from ..errors import ConfigError, SchemaError
from ..io.sweep_layout import (check_sweep_directory, COMPLETE, CONFIG, ERROR, EXTENDED, FAILED, INTERRUPTED, MANIFEST, OUT, OVERRIDES, PENDING, RUNNING, RUNS,
                               SBATCH, SIG_DIGITS, SPEC_COPY, TIMING, TIMING_OPEN, Row, atomic_write, canonical, csv_text,
                               format_value, manifest_header, read_manifest, round_sig, run_dir)

logger = logging.getLogger(__name__)

SEED_KEY = "seeds"
EXECUTORS = ("local", "dask", "slurm")
# metrics that summaries written before them lack, with the value a kept row of such a file takes: the
# shape index was not computed (nan), and a run that completed before extrusions existed removed no cell
LEGACY_METRICS = {"shape_index": math.nan, "shape_frac_above": math.nan, "n_extruded": 0.0}


# ---- the spec ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Point:
    """One run of a sweep: its swept values (key order of the spec), seed, config and id."""
    index: int
    id: str
    values: tuple[tuple[str, Any], ...]
    seed: int
    config: Config

    def describe(self) -> str:
        return ", ".join(f"{k}={format_value(v)}" for k, v in self.values) + f", seed={self.seed}"


@dataclass(frozen=True)
class Spec:
    """A parsed sweep spec: the base tables (nested dict), the swept keys and their value lists."""
    base: dict
    axes: tuple[tuple[str, tuple], ...]
    seeds: tuple[int, ...]
    base_dir: Path
    text: str

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.axes)

    @property
    def n_points(self) -> int:
        return math.prod(len(v) for _, v in self.axes) * len(self.seeds)


def _grid(key: str, g: dict) -> list:
    kinds = [k for k in ("log", "lin") if k in g]
    extra = set(g) - {"log", "lin", "num"}
    if len(kinds) != 1 or "num" not in g or extra:
        raise ConfigError(f"[sweep] {key!r} = {g!r} is invalid: a grid is {{log = [a, b], num = n}} or "
                          f"{{lin = [a, b], num = n}}")
    kind, ends, num = kinds[0], g[kinds[0]], g["num"]
    if not (isinstance(ends, list) and len(ends) == 2 and all(isinstance(e, (int, float)) and not isinstance(e, bool)
                                                              for e in ends)):
        raise ConfigError(f"[sweep] {key!r}: {kind} = {ends!r} must be two numbers [a, b]")
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ConfigError(f"[sweep] {key!r}: num = {num!r} must be a positive integer")
    a, b = float(ends[0]), float(ends[1])
    if num == 1 and a != b:
        raise ConfigError(f"[sweep] {key!r}: num = 1 cannot hold both ends of {kind} = {ends!r} (the grid includes "
                          f"its ends): give num >= 2, or the one value as a list, {key} = [{ends[0]!r}]")
    if kind == "log":
        if not (a > 0 and b > 0):
            raise ConfigError(f"[sweep] {key!r}: log = {ends!r} needs positive ends")
        vals = np.logspace(math.log10(a), math.log10(b), num) if num > 1 else np.array([a])
        vals[0], vals[-1] = a, b if num > 1 else a   # the ends exactly as given
    else:
        vals = np.linspace(a, b, num)
    return [round_sig(float(v)) for v in vals]


def _values(key: str, v) -> tuple:
    if isinstance(v, dict):
        vals = _grid(key, v)
    elif isinstance(v, list):
        if not v:
            raise ConfigError(f"[sweep] {key!r} is an empty list")
        vals = [round_sig(x) for x in v]
    else:
        vals = [round_sig(v)]
    if len(set(map(canonical, vals))) != len(vals):
        raise ConfigError(f"[sweep] {key!r} = {v!r}: values repeat after rounding to {SIG_DIGITS} digits")
    return tuple(vals)


def _flatten(table: dict, prefix: str = "") -> list[tuple[str, Any]]:
    """[sweep] entries as (dotted key, value spec); unquoted ``adhesion.tau = ...`` nests tables."""
    out = []
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not ({"log", "lin", "num"} & set(v)):
            out += _flatten(v, key + ".")
        else:
            out.append((key, v))
    return out


def parse_spec(path, overrides: dict | None = None) -> Spec:
    """Read a sweep TOML: ``base`` (a config path, relative to the spec, or inline tables) and a
    ``[sweep]`` table of dotted keys to lists, ``{log|lin = [a, b], num = n}`` grids, and ``seeds``
    (a list, or an int n for 0..n-1). ``overrides`` (dotted keys) are applied to the base.

    A relative ``init.from`` is made absolute here: in a base file against that file's directory,
    in an inline base or a swept value against the spec's, in ``overrides`` against the cwd."""
    path = Path(path)
    text = read_text(path, "sweep spec")
    data = parse_toml(text, f"sweep spec {path}")
    unknown = set(data) - {"base", "sweep"}
    if unknown:
        raise ConfigError(f"{path}: unknown top-level key(s) {sorted(unknown)}; a sweep spec has 'base' and [sweep]")
    base, base_dir = data.get("base", {}), path.parent.resolve()
    if isinstance(base, str):
        bpath = (path.parent / base).expanduser()
        base = read_toml(bpath, f"base file {base!r}")
        base_dir = bpath.parent.resolve()
    elif not isinstance(base, dict):
        raise ConfigError(f"base = {base!r} is invalid: a config path or inline tables [base.<table>]")
    overrides = dict(overrides or {})
    if isinstance(overrides.get("init.from"), str):     # --set init.from=...: relative to the cwd
        overrides["init.from"] = str(Path(overrides["init.from"]).expanduser().resolve())
    base = apply_overrides(base, overrides)
    sweep = data.get("sweep")
    if not isinstance(sweep, dict) or not sweep:
        raise ConfigError(f"{path}: [sweep] table missing or empty")
    seeds, axes = (0,), []
    for key, v in _flatten(sweep):
        if key == SEED_KEY:
            seeds = tuple(range(v)) if isinstance(v, int) and not isinstance(v, bool) else _values(key, v)
            if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
                raise ConfigError(f"[sweep] seeds = {v!r} is invalid: a list of integers >= 0, or a count")
        elif key == "run.seed":
            raise ConfigError("[sweep] 'run.seed' is invalid: sweep seeds with 'seeds = [...]'")
        elif key.count(".") != 1:
            raise ConfigError(f"[sweep] {key!r} is invalid: keys have the form table.key (e.g. \"adhesion.tau\")")
        else:
            vals = _values(key, v)
            if key == "init.from":                          # swept sources: relative to the spec
                vals = tuple(str((path.parent / Path(x).expanduser()).resolve()) if isinstance(x, str) else x
                             for x in vals)
            axes.append((key, vals))
    if not axes:
        raise ConfigError(f"{path}: [sweep] sweeps no key (only seeds)")
    return Spec(base=base, axes=tuple(axes), seeds=tuple(seeds), base_dir=base_dir, text=text)


def point_id(values, seed: int) -> str:
    """Readable, stable id of a point: ``sigma0.5_tau10.0_s0-0033dc3a`` (keys sorted; hash of all values)."""
    canon = json.dumps([[k, canonical(v)] for k, v in sorted(values)] + [["seed", seed]])
    h = hashlib.sha256(canon.encode()).hexdigest()[:8]
    parts = [f"{k.split('.')[-1]}{v if isinstance(v, (int, float)) else ''}" for k, v in sorted(values)]
    readable = re.sub(r"[^A-Za-z0-9.+_-]", "", "_".join(parts + [f"s{seed}"]))[:64]
    return f"{readable}-{h}"


def _resolve_init(d: dict, base_dir: Path) -> dict:
    src = d.get("init", {}).get("from")
    if isinstance(src, str) and not Path(src).expanduser().is_absolute():
        d = apply_overrides(d, {"init.from": str((base_dir / Path(src).expanduser()).resolve())})
    return d


def expand(spec: Spec) -> list[Point]:
    """Every point of the grid (first key slowest, seeds fastest), each config validated.

    A ConfigError names the point (its swept values) and the offending key."""
    points = []
    for i, (combo, seed) in enumerate(itertools.product(itertools.product(*[v for _, v in spec.axes]), spec.seeds)):
        over = dict(zip(spec.keys, combo))
        over.update({"run.seed": seed, "output.path": OUT})
        desc = ", ".join(f"{k}={format_value(v)}" for k, v in zip(spec.keys, combo)) + f", seed={seed}"
        try:
            cfg = Config.from_dict(_resolve_init(apply_overrides(spec.base, over), spec.base_dir))
        except ConfigError as e:
            raise ConfigError(f"sweep point {i} ({desc}) is invalid: {e}") from None
        resolved = cfg.to_dict()
        values = tuple((k, resolved[k.split(".")[0]].get(k.split(".")[1])) for k in spec.keys)
        points.append(Point(i, point_id(values, seed), values, seed, cfg))
    return points


# ---- run status from files ---------------------------------------------------------------------
def _config_duration(text: str) -> float | None:
    try:
        return float(tomllib.loads(text)["time"]["duration"])
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError):
        return None


def _extended(rdir: Path, stored_config: str) -> bool:
    """True if the run's config.toml asks for a longer time.duration than the one its complete trajectory
    was run with (a re-plan extended it: ``mpfield run --resume`` continues it)."""
    try:
        planned = _config_duration((rdir / CONFIG).read_text())
    except (OSError, UnicodeDecodeError):
        return False
    ran = _config_duration(stored_config)
    return planned is not None and ran is not None and planned > ran


def run_status(rdir) -> str:
    """Status of one run, from its own files only (trajectory status, lock, error.txt, config.toml): a
    complete trajectory whose config.toml has since been extended (a re-plan) is ``extended``."""
    from ..io.lock import holder
    from ..io.trajectory import open_trajectory
    rdir = Path(rdir)
    out = rdir / OUT

    def locked() -> bool:                # by another process: this one's own lock is not a writer
        h = holder(out)
        return h is not None and h != os.getpid()
    if out.exists():
        try:
            with open_trajectory(out) as tr:
                st = tr.run_state
                if st == COMPLETE and _extended(rdir, tr.config_text):
                    return EXTENDED
                return st
        except (SchemaError, OSError, KeyError):
            return RUNNING if locked() else INTERRUPTED
    if locked():
        return RUNNING
    return FAILED if (rdir / ERROR).exists() else PENDING


@dataclass(frozen=True)
class RunProgress:
    """How far a started run has got, from its timing files alone: ``step`` of ``n_total`` as of ``at``
    (UTC; None if the line has no readable time). While an attempt runs (or after one was killed
    outright) that is its last checkpoint, what a kill keeps, and ``rate`` is the attempt's steps/s up to
    there (None before its first checkpoint); after a stop, the end of the last attempt.
    ``checkpoint_seconds`` is the run's own, to tell a run whose checkpoints stopped coming."""
    step: int
    n_total: int
    at: datetime.datetime | None
    rate: float | None
    checkpoint_seconds: float

    def text(self, running: bool, now: datetime.datetime | None = None) -> str:
        """One line. With ``running``: the rate and when the run should end at that rate, or, when no
        checkpoint came for more than two intervals (and a minute), how long ago the last one was."""
        now = now or datetime.datetime.now(datetime.timezone.utc)
        pct = 100 if self.step >= self.n_total else int(100 * self.step / self.n_total)
        where = f"step {_spaced(self.step)} of {_spaced(self.n_total)} ({pct} %)"
        clock = _clock(self.at, now)
        if not running:
            return f"{where}" + (f" at {clock}" if clock else "")
        out = f"{where} at its last checkpoint" + (f", {clock}" if clock else "")
        late = None if self.at is None else (now - self.at).total_seconds()
        if late is not None and late > 2 * self.checkpoint_seconds + 60:
            return out + f"; no checkpoint since, {_duration(late)} ago: is the run still alive?"
        if self.rate and self.rate > 1e-6 and self.at is not None and self.step < self.n_total:
            end = self.at + datetime.timedelta(seconds=(self.n_total - self.step) / self.rate)
            out += f"; {self.rate:.3g} steps/s, done about {_clock(end, now)}"
        return out


def progress_text(rdir, status: str) -> str:
    """The progress line of a run in ``status`` (running or interrupted; '' for any other status, or
    when its timing cannot be read): :meth:`RunProgress.text` of :func:`run_progress`."""
    if status not in (RUNNING, INTERRUPTED):
        return ""
    p = run_progress(rdir)
    return p.text(status == RUNNING) if p is not None else ""


def _spaced(n: int) -> str:
    return f"{n:,}".replace(",", " ")          # 1 050 000


def _clock(t: datetime.datetime | None, now: datetime.datetime) -> str:
    if t is None:
        return ""
    return t.strftime("%H:%M UTC" if t.date() == now.date() else "%Y-%m-%d %H:%M UTC")


def _duration(seconds: float) -> str:
    m = seconds / 60
    return f"{m:.0f} min" if m < 90 else f"{m / 60:.1f} h" if m < 2880 else f"{m / 1440:.1f} days"


def _utc(text) -> datetime.datetime | None:
    """An ISO 8601 time as UTC (one without an offset taken as UTC); None if it is not one."""
    try:
        t = datetime.datetime.fromisoformat(str(text))
    except ValueError:
        return None
    return t.replace(tzinfo=datetime.timezone.utc) if t.tzinfo is None else t.astimezone(datetime.timezone.utc)


def _timing_line(text: str) -> dict | None:
    """The last line of a timing file that is a segment (a JSON object with an integer end step)."""
    for raw in reversed(text.splitlines()):
        try:
            line = json.loads(raw)
            if isinstance(line, dict) and int(line["end_step"]) >= 0:
                return line
        except (ValueError, TypeError, KeyError):
            continue
    return None


def run_progress(rdir) -> RunProgress | None:
    """The :class:`RunProgress` of one run (``timing.open.json`` while an attempt runs, else the last
    readable line of ``timing.jsonl``); None when it never started, or its timing or config cannot be
    read. Never raises on damaged files: ``sweep status`` must work on any sweep."""
    rdir = Path(rdir)
    line = None
    for name in (TIMING_OPEN, TIMING):  # a damaged open line is not replaced by an older attempt's
        try:
            line = _timing_line((rdir / name).read_text())
        except FileNotFoundError:
            continue
        except (OSError, UnicodeDecodeError):
            return None
        break
    if line is None:
        return None
    try:
        cfg = Config.from_toml(rdir / CONFIG)
        step, start = int(line["end_step"]), int(line.get("start_step") or 0)
        wall = float(line.get("wall_seconds") or 0.0)
    except (ConfigError, OSError, TypeError, ValueError):
        return None
    rate = (step - start) / wall if step > start and wall > 0 else None
    return RunProgress(step, int(cfg.time.n_total), _utc(line.get("ended")), rate,
                       float(cfg.output.checkpoint_seconds))


def failure_reason(rdir) -> str:
    """The stored reason of a failed run ('' when none)."""
    from ..io.trajectory import open_trajectory
    rdir = Path(rdir)
    if (rdir / OUT).exists():
        try:
            with open_trajectory(rdir / OUT) as tr:
                return tr.status
        except (SchemaError, OSError, KeyError):
            pass
    try:
        return (rdir / ERROR).read_text().strip()
    except OSError:
        return ""


def run_overrides(rdir) -> dict:
    """The dotted-key config changes recorded for one run (``{"box.size": 75}``), {} when none."""
    p = Path(rdir) / OVERRIDES
    if not p.exists():
        return {}
    data = read_toml(p, "run overrides file")
    return {f"{t}.{k}": v for t, tab in data.items() for k, v in tab.items()}


def format_overrides(ov: dict) -> str:
    """``box.size=75 box.leak=0.01`` (sorted), '' when none: the summary's ``overrides`` column."""
    return " ".join(f"{k}={format_value(v)}" for k, v in sorted(ov.items()))


def write_overrides(rdir, ov: dict) -> None:
    tables: dict = {}
    for k, v in sorted(ov.items()):
        t, key = k.split(".", 1)
        tables.setdefault(t, {})[key] = v
    atomic_write(Path(rdir) / OVERRIDES, "# written by mpfield sweep run --set; kept on re-plan\n"
                  + dump_toml(tables))


# ---- manifest ----------------------------------------------------------------------------------
def write_manifest(directory, keys, rows: list[Row]) -> Path:
    """Atomically (re)write DIR/manifest.csv; statuses are derived from the runs' files now."""
    directory = Path(directory)
    out = [[r.index, r.id, *[r.values[k] for k in keys], r.seed, run_status(run_dir(directory, r.id))]
           for r in rows]
    p = directory / MANIFEST
    atomic_write(p, csv_text(manifest_header(keys), out))
    return p


def refresh_manifest(directory) -> list[Row]:
    """Rewrite the manifest with statuses from files; the rows with their current status."""
    keys, rows = read_manifest(directory)
    write_manifest(directory, keys, rows)
    return read_manifest(directory)[1]


# ---- plan --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlanResult:
    directory: Path
    points: list[Point]
    new: list[str]          # ids whose config.toml was written now
    kept: list[str]         # ids already planned with the same config
    updated: list[str]      # ids whose config changed in a resumable way (or had no output yet)
    unlisted: list[str]     # run directories in DIR/runs that this plan does not contain

    def summary(self) -> str:
        s = (f"planned {len(self.points)} runs in {self.directory}: {len(self.new)} new, {len(self.kept)} kept"
             + (f", {len(self.updated)} updated" if self.updated else ""))
        if self.unlisted:
            s += f"; {len(self.unlisted)} existing runs are not in this plan (kept on disk, not listed)"
        return s


def _same_request(cfg: Config, old: Config, rid: str, directory: Path) -> bool:
    """Whether ``cfg`` asks for the frame the planned ``old`` config was pinned to (so its pins stay):
    no frame asked (the last), the same frame, or a frame counted from the end that names it now. A frame
    from the end that names another one now is a new request, except for a run with output, which keeps
    the frame it was planned with (said in a warning)."""
    want = cfg.init.frame
    if want is None or old.init.frame is None or want == old.init.frame:
        return True
    if want >= 0:
        return False
    try:
        from ..io.trajectory import open_trajectory
        with open_trajectory(cfg.init.from_) as tr:
            now = want + tr.n_frames
    except (SchemaError, OSError, KeyError):
        return True                     # cannot tell: the planned pins stand (the run checks them)
    if now == old.init.frame:
        return True
    if (run_dir(directory, rid) / OUT).exists():
        logger.warning("run %s: [init] frame = %d now names frame %d of %s; the run keeps frame %d, the one it was "
                       "planned with (it has output)", rid, want, now, cfg.init.from_, old.init.frame)
        return True
    return False


def _pin_sources(configs: dict, directory: Path) -> dict:
    """Every config with ``[init] from`` pinned to one state of its source (``init.sha256`` and, for a
    trajectory, the frame read), so that the runs of a sweep branched from one state start from it or
    fail, never from a source that was rerun or overwritten between them:

    - a run planned before keeps the pins of its ``config.toml`` (none, if it was planned unpinned): a
      re-plan never re-reads the source for it;
    - a new run gets the state the source holds now (:func:`mpfield.initial_state.source_pins`, read
      once per source), if the source run is complete; a source that is missing, unreadable, running or
      interrupted leaves it unpinned, with a warning (each run then pins what it reads when it starts).
    A warning says when new runs get another state than the runs planned before from the same source."""
    from ..initial_state import source_pins
    cache, out, earlier = {}, {}, {}
    for rid, cfg in configs.items():
        if cfg.init.from_ is None or cfg.init.sha256 is not None:
            out[rid] = cfg
            continue
        cpath = run_dir(directory, rid) / CONFIG
        if cpath.exists():
            try:
                old = Config.from_toml(cpath)
            except ConfigError:
                old = None
            if old is not None and old.init.from_ == cfg.init.from_ and _same_request(cfg, old, rid, directory):
                pins = {k: v for k, v in (("init.sha256", old.init.sha256), ("init.frame", old.init.frame))
                        if v is not None}
                out[rid] = cfg.replace(pins) if pins else cfg
                if old.init.sha256 is not None:
                    earlier.setdefault(cfg.init.from_, set()).add(old.init.sha256)
                continue
        key = (cfg.init.from_, cfg.init.frame)
        if key not in cache:
            try:
                cache[key] = source_pins(cfg, Path.cwd())        # init.from is absolute here (_resolve_init)
                if cache[key] is None:
                    logger.warning("%s: its run is not complete: the new runs are not pinned to a state of it; "
                                   "each records the state it starts from", key[0])
            except ConfigError as e:     # not there yet (an equilibration still to run): each run pins its own
                logger.warning("%s: not pinned now (%s); each run records the state it starts from", key[0], e)
                cache[key] = None
        out[rid] = cfg if cache[key] is None else cfg.replace(cache[key])
    for (src, _), pins in cache.items():
        if pins is not None and src in earlier and earlier[src] != {pins["init.sha256"]}:
            logger.warning("%s holds another state than the runs planned before were pinned to: the new runs "
                           "start from the new state, the earlier ones from theirs; their means would mix them", src)
    return out


def _check_box(check_fixed_box, cfg: Config, where: str) -> None:
    """The fixed-box check of a run about to be (re)written, named by ``where``; [init] from is exempt."""
    if cfg.init.from_ is None:
        try:
            check_fixed_box(cfg)
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}") from None


PLANNED_WITH = "# planned with --set "


def planned_overrides(text: str) -> str | None:
    """The ``--set`` a spec copy's header says its sweep was planned with (``box.size=60 ...``), or None."""
    for line in text.splitlines()[:3]:
        if line.startswith(PLANNED_WITH):
            return line.removeprefix(PLANNED_WITH).split(" (", 1)[0]
    return None


def _spec_copy_text(spec_path: Path, text: str, overrides: dict | None = None) -> str:
    """The text of DIR/spec.toml: the spec as given, with a relative ``base = "file.toml"`` made
    absolute (the copy lives elsewhere; planning from it must find the same base), a header line,
    and a second one naming the plan's ``--set`` overrides (they are in the runs' configs, not in the
    spec's text: planning from the copy without them would change the runs)."""
    head = f"# copied by mpfield sweep plan from {spec_path.resolve()}\n"
    head_set = (f"{PLANNED_WITH}{format_overrides(overrides)} (in every run's config; plan from this copy with the "
                "same --set to keep them)\n") if overrides else ""
    if text.startswith("# copied by mpfield sweep plan from "):
        first, text = (text.split("\n", 1) + [""])[:2]
        while text.startswith((PLANNED_WITH, "# its base = ")):     # the previous plan's lines: this plan's
            text = (text.split("\n", 1) + [""])[1]                    # are written below
        if spec_path.name == SPEC_COPY and (spec_path.parent / MANIFEST).exists():
            head = first + "\n"         # a sweep re-planned from its own copy: it still names the original
        else:                            # a copy edited or moved: this file, and where it came from
            origin = first.removeprefix("# copied by mpfield sweep plan from ")
            head = f"# copied by mpfield sweep plan from {spec_path.resolve()} (itself copied from {origin})\n"
    head += head_set
    data = parse_toml(text, f"sweep spec {spec_path}")
    base = data.get("base")
    if isinstance(base, str) and not Path(base).expanduser().is_absolute():
        absolute = str((spec_path.parent / base).expanduser().resolve())
        m = re.search(r"""(?m)^(\s*base\s*=\s*)("[^"\n]*"|'[^'\n]*')""", text)
        if m is not None:
            new = text[:m.start(2)] + json.dumps(absolute) + text[m.end(2):]
            try:
                ok = {**parse_toml(new, "copy"), "base": base} == data
            except ConfigError:
                ok = False
            if ok:
                return head + new
        head += f"# its base = {base!r} is {absolute}\n"
    return head + text


def plan(spec_path, directory, overrides: dict | None = None) -> PlanResult:
    """Expand the spec, validate every point, then write DIR/runs/<id>/config.toml and DIR/manifest.csv.

    Nothing is written if any point is invalid, or if an existing run would change in a way its
    output cannot continue (anything but time.duration extended, for a run that has output)."""
    from ..runner import check_fixed_box, check_resumable, config_differences
    directory = Path(directory)
    check_sweep_directory(directory, planning=True)
    spec = parse_spec(spec_path, overrides)
    was, now = planned_overrides(spec.text), format_overrides(overrides or {})
    if was is not None and was != now:         # a re-plan from a copy whose plan had other --set
        logger.warning("%s says its sweep was planned with --set %s; this plan has %s", spec_path, was,
                       f"--set {now}" if now else "none (give them again to keep the runs as planned)")
    points = expand(spec)
    new, kept, updated = [], [], []
    changes: dict[str, set] = {}     # key -> {(old, new)} over the updated runs
    extended = 0                     # updated runs with output whose time.duration grows
    configs = {}                      # id -> the config to write: the point's, plus the run's own overrides
    own = {p.id: run_overrides(run_dir(directory, p.id)) for p in points}
    for p in points:
        ov = own[p.id]
        try:
            configs[p.id] = p.config.replace(ov) if ov else p.config
        except ConfigError as e:
            raise ConfigError(f"sweep point {p.index} ({p.describe()}), run {p.id}: its recorded overrides "
                              f"({format_overrides(ov)}, in {OVERRIDES}) no longer apply: {e}") from None
    configs = _pin_sources(configs, directory)
    for p in points:
        cpath = run_dir(directory, p.id) / CONFIG
        text = configs[p.id].to_toml(include_output_path=True)
        if not cpath.exists():
            _check_box(check_fixed_box, configs[p.id], f"sweep point {p.index} ({p.describe()})")
            new.append(p.id)
            continue
        old = cpath.read_text()
        if old == text:
            kept.append(p.id)
            continue
        if not (cpath.parent / OUT).exists():    # a not-started run rewritten: checked as a new one
            _check_box(check_fixed_box, configs[p.id], f"sweep point {p.index} ({p.describe()}), run {p.id}")
        try:
            old_cfg = Config.from_toml_text(old, source=str(cpath))
        except ConfigError:
            old_cfg = None
        if (cpath.parent / OUT).exists() and run_status(cpath.parent) != FAILED:
            try:
                if old_cfg is None:
                    Config.from_toml_text(old, source=str(cpath))       # raises: the stored config is invalid
                check_resumable(old_cfg, configs[p.id], cpath.parent / OUT)
            except ConfigError as e:
                raise ConfigError(f"re-plan refused for sweep point {p.index} ({p.describe()}), run {p.id}, "
                                  f"which has output: {e}; plan into a new directory instead") from None
        if old_cfg is not None:
            extended += ((cpath.parent / OUT).exists() and run_status(cpath.parent) != FAILED
                         and configs[p.id].time.duration > old_cfg.time.duration)
            fo, fn = old_cfg.to_dict(include_output_path=False), configs[p.id].to_dict(include_output_path=False)
            for k in config_differences(old_cfg, configs[p.id]):
                t, key = k.split(".", 1)
                changes.setdefault(k, set()).add((repr(fo.get(t, {}).get(key)), repr(fn.get(t, {}).get(key))))
        updated.append(p.id)
    if updated:
        said = "; ".join(f"{k}: " + ", ".join(f"{a} -> {b}" for a, b in sorted(v)) for k, v in sorted(changes.items()))
        logger.warning("%d planned runs change (%s)%s", len(updated), said or "their stored text only",
                       f"; {extended} with output are extended and continue from their last state" if extended else "")
    for rid, ov in own.items():
        if ov:
            logger.warning("run %s keeps its own %s (%s) over the planned values", rid, format_overrides(ov), OVERRIDES)
    ids = {p.id for p in points}
    rd = directory / RUNS
    unlisted = sorted(d.name for d in rd.iterdir() if d.is_dir() and d.name not in ids) if rd.is_dir() else []
    for p in points:
        if p.id in new or p.id in updated:
            try:
                run_dir(directory, p.id).mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise ConfigError(f"-d {directory}: cannot create the sweep's directories there "
                                  f"({e.strerror or e})") from None
            atomic_write(run_dir(directory, p.id) / CONFIG, configs[p.id].to_toml(include_output_path=True))
    atomic_write(directory / SPEC_COPY, _spec_copy_text(Path(spec_path), spec.text, overrides))
    try:
        before = [r.id for r in read_manifest(directory)[1]] if (directory / MANIFEST).exists() else None
    except (ConfigError, OSError, ValueError, StopIteration):     # a damaged manifest is rewritten below
        before = None
    write_manifest(directory, spec.keys, [Row(p.index, p.id, dict(p.values), p.seed, PENDING) for p in points])
    if (directory / SBATCH).exists() and before is not None and before != [p.id for p in points]:
        logger.warning("%s was written for the previous plan: its task indices now name other runs (or miss the "
                       "new ones); write it again with: mpfield sweep run %s --executor slurm", directory / SBATCH,
                       shlex.quote(str(directory)))
    res = PlanResult(directory, points, new, kept, updated, unlisted)
    logger.debug("%s", res.summary())
    return res


