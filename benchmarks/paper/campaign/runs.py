"""status / run / record: the campaign's points, planned and run through ``mpfield sweep``, and their
records (see :mod:`benchmarks.paper.campaign`)."""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import Campaign, ROOT
from . import records as rec

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PointState:
    part: str
    tier: str
    id: str
    sigma: float
    tau: float
    seed: int
    status: str          # the sweep's run status in this checkout (pending when not planned here)
    recorded: bool
    progress: str = ""   # running / interrupted: the step reached (mpfield.sweep.spec.RunProgress)
    steps_left: int = 0  # steps still to run (0 when recorded or complete; the whole run when not started)

    @property
    def state(self) -> str:
        """done (recorded) / complete, not recorded / running / interrupted / failed / missing."""
        if self.recorded:
            return "done"
        if self.status == "complete":
            return "complete, not recorded"
        return {"pending": "missing"}.get(self.status, self.status)


def points(c: Campaign, tiers=None):
    """(part, Point) of every planned run of the campaign's parts in ``tiers`` (all: None), from the specs
    alone (nothing written)."""
    from mpfield.sweep.spec import expand, parse_spec
    out = []
    for part in c.parts:
        if tiers is None or part.tier in tiers:
            out += [(part, p) for p in expand(parse_spec(part.spec))]
    return out


def _values(point) -> tuple[float, float]:
    v = dict(point.values)
    return float(v["adhesion.sigma"]), float(v["adhesion.tau"])


def status(c: Campaign, tiers=None) -> list[PointState]:
    from mpfield.io.sweep_layout import run_dir
    from mpfield.sweep.spec import progress_text, run_progress, run_status
    out = []
    for part, p in points(c, tiers):
        sigma, tau = _values(p)
        rdir = run_dir(c.sweep_dir(part), p.id)
        st = run_status(rdir)
        recorded = (c.records / f"{p.id}.json").exists()
        left = 0
        if not recorded and st != "complete":
            prog = run_progress(rdir)
            left = p.config.time.n_total if prog is None else max(0, prog.n_total - prog.step)
        out.append(PointState(part.name, part.tier, p.id, sigma, tau, p.seed, st, recorded,
                              "" if recorded else progress_text(rdir, st), left))
    return out


def recorded_rates(c: Campaign) -> list[tuple[float, float]]:
    """(sigma, steps/s) of every committed record whose timing covers every step of its run."""
    out = []
    for path in sorted(c.records.glob("*.json")):
        try:
            r = json.loads(path.read_text())
            t = r["timing"]
            if t.get("complete_timing") and float(t["steps_per_second"]) > 0:
                out.append((float(r["sigma"]), float(t["steps_per_second"])))
        except (OSError, ValueError, KeyError, TypeError):
            continue                               # a damaged record is report's to complain about
    return out


def remaining_text(states: list[PointState], rates: list[tuple[float, float]], jobs: int = 2) -> str:
    """One line: the runs and steps still to run and about how long they take ``jobs`` side by side, each
    run at the median steps/s of the records with full timing (``rates``, from :func:`recorded_rates`) at
    its own σ, or at the nearest σ recorded (the slower of two equally near); the runs started go first,
    then the others in order, each on the first of the ``jobs`` slots to be free."""
    todo = [s for s in states if s.steps_left > 0]
    if not todo:
        return "nothing left to run"
    steps = sum(s.steps_left for s in todo)
    spaced = f"{steps:,}".replace(",", " ")
    out = f"left: {len(todo)} run{'s' * (len(todo) != 1)}, {spaced} steps"
    if not rates:
        return out + " (no record with full timing yet: no estimate)"
    by = {g: float(np.median([v for h, v in rates if h == g])) for g in sorted({g for g, _ in rates})}

    def nearest(sigma: float) -> float:               # distances rounded: 0.7 is as near 0.5 as 0.9
        return min(by, key=lambda g: (round(abs(g - sigma), 9), by[g]))
    # the runs in the order they go (those started first), each to the first of the jobs to be free
    free = [0.0] * max(1, jobs)
    for s in sorted(todo, key=lambda s: s.progress == ""):
        k = free.index(min(free))
        free[k] += s.steps_left / by[nearest(s.sigma)]
    used = sorted({nearest(s.sigma) for s in todo})
    per = ", ".join(f"σ = {g:g}: {by[g]:.0f} ({sum(1 for h, _ in rates if h == g)})" for g in used)
    return (out + f"; at the median steps/s per run of the records with full timing at each run's σ or the "
            f"nearest recorded ({per}), {jobs} side by side: about {max(free) / 3600:.1f} h of this machine")


def format_status(states: list[PointState]) -> str:
    lines = []
    for tier in dict.fromkeys(s.tier for s in states):
        ts = [s for s in states if s.tier == tier]
        counts = {}
        for s in ts:
            counts[s.state] = counts.get(s.state, 0) + 1
        lines.append(f"{tier} tier: {sum(s.recorded for s in ts)} of {len(ts)} runs recorded ("
                     + ", ".join(f"{n} {k}" for k, n in sorted(counts.items())) + ")")
        for s in ts:
            if not s.recorded:
                lines.append(f"  {s.part:<14} sigma = {s.sigma:<4g} tau = {s.tau:<7g} seed {s.seed}: {s.state}  ({s.id})")
                if s.progress:
                    lines.append(f"      {s.progress}")
    return "\n".join(lines)


def _log_start(c: Campaign, jobs: int, threads: int, tiers, part: str | None = None) -> None:
    """Append the UTC time and the checkout's git state to the campaign's log: once per ``run`` invocation,
    and again just before it starts its runs (``part``: the parts, comma-separated), because the worker
    processes import the package then, from the tree as it is at that moment."""
    c.runs.mkdir(parents=True, exist_ok=True)
    entry = {"started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
             **rec.git_state(ROOT), "jobs": jobs, "threads": threads, "tiers": sorted(tiers)}
    if part is not None:
        entry["part"] = part
    with open(c.log, "a") as fh:
        fh.write(json.dumps(entry) + "\n")


def selections(states: list[PointState]) -> list[dict | None]:
    """``only`` selections of ``mpfield sweep run`` for one part that start every run not complete and not
    recorded, but none that is recorded (its trajectory may be gone: it is not run again). None = the
    whole part; else one selection per seed, or per (seed, sigma), or per point, whichever excludes the
    recorded runs."""
    todo = [s for s in states if not s.recorded and s.status != "complete"]
    skip = [s for s in states if s.recorded and s.status != "complete"]
    if not todo:
        return []
    if not skip:
        return [None]
    out = []
    for seed in sorted({s.seed for s in todo}):
        if not any(s.seed == seed for s in skip):
            out.append({"seed": seed})
            continue
        for sigma in sorted({s.sigma for s in todo if s.seed == seed}):
            if not any(s.seed == seed and s.sigma == sigma for s in skip):
                out.append({"seed": seed, "adhesion.sigma": sigma})
                continue
            out += [{"seed": seed, "adhesion.sigma": sigma, "adhesion.tau": s.tau}
                    for s in todo if s.seed == seed and s.sigma == sigma]
    return out


@contextlib.contextmanager
def coordinator_lock(c: Campaign):
    """Hold ``runs/campaign/run.lock`` (an exclusive flock, released when the process ends however it
    ends) for one ``run`` invocation: a second one at the same time would interleave its entries with
    this one's in the log, so that records name the wrong commits. ConfigError when it is held."""
    from mpfield.errors import ConfigError
    c.runs.mkdir(parents=True, exist_ok=True)
    path = c.runs / "run.lock"
    fh = open(path, "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            who = fh.read().strip() or "a process"
            raise ConfigError(f"another campaign run is going on ({who}, {path}): one at a time; stop it "
                              f"with SIGTERM (its runs checkpoint) before starting another") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} since {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC\n")
        fh.flush()
        yield
    finally:
        fh.close()


def check_parts(c: Campaign, tiers, parts) -> None:
    """ConfigError unless every name of ``parts`` is a part of the campaign in one of ``tiers``."""
    from mpfield.errors import ConfigError
    names = {p.name: p.tier for p in c.parts}
    for name in parts or ():
        if name not in names:
            raise ConfigError(f"--part {name!r} is not a part of the campaign; its parts: {', '.join(names)}")
        if names[name] not in tiers:
            raise ConfigError(f"--part {name!r} is in the {names[name]} tier, not in --tier {', '.join(tiers)}")


def run(c: Campaign, tiers, *, jobs: int = 2, threads: int = 1, record_done: bool = True, dry_run: bool = False,
        parts=None):
    """Plan each part of ``tiers`` (in the campaign's order; only those named in ``parts``, if given) into
    its sweep directory (existing runs kept) and start or resume the missing runs of all of them through
    :func:`mpfield.sweep.run_together` (one pool of ``jobs`` runs of ``threads`` numba threads each, the
    parts in order); each run that completes is recorded at once (``record_done``).
    Returns the sweep reports. One invocation at a time (:func:`coordinator_lock`)."""
    from mpfield import analysis              # noqa: F401  (imported now: records name this commit for it)
    from mpfield.sweep.execute import local_threads
    local_threads(jobs, threads)              # a bad --jobs / --threads exits 2 before anything is written
    check_parts(c, tiers, parts)
    if dry_run:
        return _run(c, tiers, jobs, threads, record_done, dry_run, parts)
    with coordinator_lock(c):
        return _run(c, tiers, jobs, threads, record_done, dry_run, parts)


def _run(c: Campaign, tiers, jobs: int, threads: int, record_done: bool, dry_run: bool, parts=None):
    from mpfield import sweep
    analysed_with = rec.git_state(ROOT)
    if not dry_run:
        _log_start(c, jobs, threads, tiers)
    items, names = [], []
    for part in c.parts:
        if part.tier not in tiers or (parts and part.name not in parts):
            continue
        d = c.sweep_dir(part)
        states = [s for s in status(c, [part.tier]) if s.part == part.name]
        sels = selections(states)
        if dry_run:
            for sel in sels:
                logger.warning("would run %s%s", d, "" if sel is None else " --only " + " --only ".join(
                    f"{k}={v}" for k, v in sel.items()))
            continue
        if not sels:
            continue
        d.mkdir(parents=True, exist_ok=True)
        sweep.plan(part.spec, d)
        items += [(d, sel) for sel in sels]
        names.append(part.name)
    if not items:
        return []

    def finished(o):
        if o.status == "complete" and record_done:
            for outcome in record(c, only_ids={o.id}, analysed_with=analysed_with):
                logger.warning("%s: %s", outcome[0], outcome[1])
    # every part's runs in one pool, in the campaign's order: a worker freed by one part's last run
    # starts the next part's first at once (one sweep after another left it idle until the slowest ended)
    _log_start(c, jobs, threads, tiers, part=",".join(names))
    return sweep.run_together(items, jobs=jobs, threads=threads, on_finished=finished)


def record(c: Campaign, *, force: bool = False, only_ids=None, analysed_with: dict | None = None) -> list[tuple[str, str]]:
    """Write the record of every complete run of the campaign that has none (or, ``force``, replace one
    whose digest differs). Returns (id, outcome) for every complete run looked at: "written",
    "unchanged" (same last-frame digest and config as the record), "differs: ..." (kept, not
    overwritten without ``force``); runs not complete are left alone."""
    from mpfield.io.sweep_layout import COMPLETE, MANIFEST, read_manifest, run_dir
    from mpfield.sweep.spec import run_status
    log = rec.read_jsonl(c.log)
    out = []
    for part in c.parts:
        d = c.sweep_dir(part)
        if not (d / MANIFEST).exists():
            continue
        _, rows = read_manifest(d)
        for row in rows:
            if only_ids is not None and row.id not in only_ids:
                continue
            rdir = run_dir(d, row.id)
            if run_status(rdir) != COMPLETE:
                continue
            path = c.records / f"{row.id}.json"
            new = rec.build(part.name, part.tier, row, rdir, log, analysed_with)
            if path.exists():
                old = json.loads(path.read_text())
                same = (old["last_frame"]["sha256"] == new["last_frame"]["sha256"]
                        and old["config_sha256"] == new["config_sha256"])
                if same:
                    out.append((row.id, "unchanged"))
                    continue
                why = (f"differs: last-frame digest {new['last_frame']['sha256'][:12]} against the record's "
                       f"{old['last_frame']['sha256'][:12]} (stack {new['stack']} against {old['stack']})")
                if not force:
                    out.append((row.id, why + "; record kept (--force replaces it)"))
                    continue
                out.append((row.id, why + "; record replaced (--force)"))
            else:
                out.append((row.id, "written"))
            rec.write(path, new)
    return out


def relpath(p: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(ROOT))
    except ValueError:
        return str(p)
