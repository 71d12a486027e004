"""Executing a planned sweep: one run (``run_one``), the local / dask executors and the SLURM array
script (see :mod:`mpfield.sweep`; the analysis of the runs is :mod:`mpfield.sweep.summary`)."""

from __future__ import annotations

import contextlib
import ctypes
import datetime
import json
import logging
import os
import re
import shlex
import signal
import sys
from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

from ..config import Config
from ..errors import ConfigError, Interrupted, MpfieldError, SimulationError
from ..machine import cores, max_threads
from ..io.checkpoint import checkpoint_path
from ..io.sweep_layout import (COMPLETE, CONFIG, ERROR, EXTENDED, FAILED, INTERRUPTED, LOGS, MANIFEST, OUT, PENDING, RUNNING,
                               SBATCH, STATUSES, TIMING, TIMING_OPEN, Row, atomic_write, read_manifest, round_sig,
                               run_dir)
from ..signals import StopSignals
from .spec import (EXECUTORS, failure_reason, format_overrides, refresh_manifest, run_overrides, run_status,
                   write_manifest, write_overrides)

logger = logging.getLogger(__name__)


# ---- one run -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Outcome:
    """What one attempt at a run did: status afterwards and a message; ``directory``, the sweep's,
    is set on the outcome given to an ``on_finished`` callback (several sweeps may share a pool)."""
    id: str
    status: str
    message: str = ""
    directory: Path | None = None


def _row(directory, index_or_id) -> Row:
    _, rows = read_manifest(directory)
    s = str(index_or_id)
    if s.isdigit():
        i = int(s)
        if not 0 <= i < len(rows):
            raise ConfigError(f"INDEX = {i} is invalid: {directory} has {len(rows)} runs (0..{len(rows) - 1})")
        return rows[i]
    for r in rows:
        if r.id == s:
            return r
    raise ConfigError(f"no run with id {s!r} in {directory}/{MANIFEST}")


def run_one(directory, index_or_id, *, threads: int | None = None, retry_failed: bool = False,
            handle_signals: bool = True, on_progress=None) -> Outcome:
    """Run (or resume) one point of a planned sweep, under the run's lock. Never writes the manifest.

    Complete runs are skipped, interrupted and extended ones resumed from their checkpoint, failed ones left
    alone unless ``retry_failed`` (then started afresh). A run held by a live process is skipped.
    """
    from .. import machine, runner
    from ..io.lock import acquire, holder, release
    directory = Path(directory)
    row = _row(directory, index_or_id)
    rdir = run_dir(directory, row.id)
    out = rdir / OUT
    if run_status(rdir) == RUNNING:
        return Outcome(row.id, RUNNING, f"being written by process {holder(out)}")
    machine.set_threads(threads)
    try:
        acquire(out)                 # before reading the config: sweep run --set rewrites it under this lock
    except ConfigError as e:
        return Outcome(row.id, RUNNING, str(e))
    try:
        st = run_status(rdir)        # under the lock (ours does not count)
        if st == COMPLETE:
            return Outcome(row.id, COMPLETE, "already complete")
        if st == FAILED and not retry_failed:
            return Outcome(row.id, FAILED, failure_reason(rdir) + " (use --retry-failed to run it again; "
                           "mpfield sweep run DIR --retry-failed --set KEY=VALUE changes a numerical setting first)")
        cfg = Config.from_toml(rdir / CONFIG)
        fresh = st == FAILED and out.exists()
        (rdir / ERROR).unlink(missing_ok=True)
        command = f"mpfield sweep run-one {directory} {row.index}"
        recover_killed_segment(rdir)
        segment = _Segment(on_progress, rdir / TIMING_OPEN)
        try:
            runner.run(cfg, out, resume=not fresh, force=fresh, base_dir=rdir, command=command,
                       handle_signals=handle_signals, on_progress=segment, threads=threads)
        finally:
            try:
                segment.append_to(rdir / TIMING)
            except OSError as e:          # (a full disk): the run's own outcome matters more
                logger.warning("%s: could not append to %s: %s", row.id, TIMING, e)
    except runner.StartupInterrupted as e:
        return Outcome(row.id, INTERRUPTED, str(e))
    except runner.RunInterrupted as e:        # the sweep's own command continues it (its lock, its timing)
        return Outcome(row.id, INTERRUPTED, str(Interrupted(
            e.signum, "run", f"mpfield sweep run-one {shlex.quote(str(directory))} {row.id}")))
    except SimulationError as e:
        return Outcome(row.id, FAILED, str(e))
    except ConfigError as e:
        atomic_write(rdir / ERROR, f"{e}\n")
        return Outcome(row.id, FAILED, str(e))
    finally:
        release(out)
    return Outcome(row.id, COMPLETE, "")


class _Segment:
    """on_progress wrapper of one attempt at a run: remembers the steps done and the wall time of
    the loop (after the JIT warm-up), which :meth:`append_to` adds as one JSON line to the run's
    timing.jsonl (steps/s of each segment, also of one stopped by a signal or a failure).

    While the loop runs, the line as it would read if the attempt ended now is rewritten into
    ``open_path`` (``timing.open.json``) at its first progress and at the progress the run loop reports
    right after each checkpoint, so that an attempt killed outright (SIGKILL, the machine lost) still
    leaves its segment, marked ``"killed": true``: it ends at the checkpoint the next attempt resumes
    from, and misses the wall time since. (A kill in the milliseconds between a checkpoint and that
    rewrite leaves the segment one checkpoint short of the resume point, a gap in its coverage.)
    :func:`recover_killed_segment` appends it at the next attempt; :meth:`append_to` removes it.
    """

    def __init__(self, on_progress=None, open_path: Path | None = None):
        self.on_progress, self.first, self.last = on_progress, None, None
        self.started = _utc_now()
        self.threads = None              # numba threads of the loop, read while it runs
        self.open_path, self.open_at = open_path, None     # the checkpoint step of the last write

    def __call__(self, p) -> None:
        if self.first is None:
            import numba
            self.first = p
            self.threads = numba.get_num_threads()
        self.last = p
        ck = p.checkpoint_step
        if self.open_path is not None and (self.open_at is None or ck != self.open_at):
            try:
                atomic_write(self.open_path, json.dumps({**self.line(), "killed": True}) + "\n")
            except OSError as e:          # (a full disk): the run matters more than its timing
                logger.warning("could not write %s: %s", self.open_path, e)
            self.open_at = ck
        if self.on_progress is not None:
            self.on_progress(p)

    def line(self) -> dict:
        import numba

        from ..machine import cpu_model
        p = self.last
        return {"started": self.started, "ended": _utc_now(), "start_step": int(p.start_step),
                "end_step": int(p.step), "wall_seconds": round(float(p.wall), 3),
                "threads": self.threads if self.threads is not None else numba.get_num_threads(),
                "cpu_model": cpu_model(), "host": os.uname().nodename}

    def append_to(self, path: Path) -> None:
        if self.last is None:           # the run loop never started (complete already, or a config error)
            return
        with open(path, "a") as fh:
            fh.write(json.dumps(self.line()) + "\n")
        if self.open_path is not None:
            self.open_path.unlink(missing_ok=True)


def recover_killed_segment(rdir: Path) -> bool:
    """Append the segment a killed attempt left in ``timing.open.json`` to ``timing.jsonl`` and remove
    the file (call under the run's lock, before the next attempt). True if there was one."""
    src = rdir / TIMING_OPEN
    try:
        text = src.read_text()
    except FileNotFoundError:
        return False
    try:
        line = json.loads(text)
    except ValueError:                   # atomic_write leaves none; a damaged disk might: keep no garbage
        logger.warning("%s: unreadable, dropped", src)
        src.unlink(missing_ok=True)
        return False
    with open(rdir / TIMING, "a") as fh:
        fh.write(json.dumps(line) + "\n")
    src.unlink(missing_ok=True)
    return True


def _utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


# ---- executors ---------------------------------------------------------------------------------
class SweepInterrupted(Interrupted):
    """The coordinator stopped on a signal after its runs checkpointed; exit status 128 + signum."""

    def __init__(self, signum: int, directory):
        super().__init__(signum, "sweep", f"mpfield sweep run {directory}")
        # the runs stopped at a checkpoint, or (still starting) before writing anything: not "at a checkpoint"
        self.args = (f"sweep interrupted by {signal.Signals(signum).name}: its runs stopped at a checkpoint or "
                     f"before writing anything; continue with: mpfield sweep run {directory}",)


@dataclass(frozen=True)
class SweepReport:
    """Statuses of every run after ``run`` (from files) and the outcomes of this invocation."""
    directory: Path
    statuses: dict          # id -> status
    outcomes: list          # Outcome of each run attempted now

    def count(self, status: str) -> int:
        return sum(1 for s in self.statuses.values() if s == status)

    @property
    def failed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == FAILED]

    @property
    def not_done(self) -> list[Outcome]:
        """Runs left undone because worker processes kept dying (:data:`WORKER_DIED`)."""
        return [o for o in self.outcomes if o.message == WORKER_DIED]

    def summary(self) -> str:
        parts = [f"{self.count(s)} {s}" for s in STATUSES if self.count(s)]
        return f"{len(self.statuses)} runs: " + ", ".join(parts)


def local_threads(jobs: int, threads: int | None) -> int:
    """numba threads per run so that jobs * threads <= cores and threads <= ``NUMBA_NUM_THREADS``
    (ConfigError if impossible). Without ``threads``: the cores shared out, at most numba's limit."""
    n = cores()
    top = max_threads()
    if jobs < 1:
        raise ConfigError(f"--jobs = {jobs} is invalid: must be >= 1")
    if threads is None:
        if jobs > n:
            raise ConfigError(f"--jobs = {jobs} is invalid: this machine has {n} cores (jobs * threads <= cores)")
        return max(1, min(n // jobs, top))
    if threads < 1 or jobs * threads > n:
        raise ConfigError(f"--threads = {threads} is invalid with --jobs {jobs}: jobs * threads must be <= "
                          f"{n} cores")
    if threads > top:
        raise ConfigError(f"--threads = {threads} is invalid: numba allows at most {top} here (NUMBA_NUM_THREADS)")
    return threads


def select(directory, only: dict | None) -> list[Row]:
    """The manifest rows whose swept values (and ``seed``) equal every ``only`` item (floats compared
    after rounding to 12 significant digits, as ids are); all rows if ``only`` is empty. An unknown
    key, or a selection that matches no run, is a ConfigError."""
    keys, rows = read_manifest(directory)
    if not only:
        return rows
    for k in only:
        if k not in keys and k != "seed":
            raise ConfigError(f"--only {k}: {directory} does not sweep {k}; its swept keys are "
                              f"{', '.join(keys)} (and seed)")
    value = lambda r, k: r.seed if k == "seed" else r.values[k]  # noqa: E731
    for k, v in only.items():
        numeric = all(isinstance(value(r, k), (int, float)) and not isinstance(value(r, k), bool) for r in rows)
        if isinstance(v, bool) or (numeric and not isinstance(v, (int, float))):
            raise ConfigError(f"--only {k}={v!r}: {k} takes numbers in {directory}; {v!r} is not read as one")
    want = {k: round_sig(v) for k, v in only.items()}
    picked = [r for r in rows if all(round_sig(value(r, k)) == v for k, v in want.items())]
    if not picked:
        sel = ", ".join(f"{k}={v}" for k, v in only.items())
        values = "; ".join(f"{k}: {', '.join(str(x) for x in sorted({value(r, k) for r in rows}))}" for k in only)
        raise ConfigError(f"--only {sel} matches no run of {directory} (values: {values})")
    return picked


def _index_ranges(indices: list[int]) -> str:
    """``[0, 1, 2, 5, 7, 8]`` -> ``"0-2,5,7-8"`` (a SLURM --array list)."""
    parts, i = [], 0
    while i < len(indices):
        j = i
        while j + 1 < len(indices) and indices[j + 1] == indices[j] + 1:
            j += 1
        parts.append(str(indices[i]) if i == j else f"{indices[i]}-{indices[j]}")
        i = j + 1
    return ",".join(parts)


NUMERICAL_KEYS = ("box.size", "box.max", "box.leak", "time.substeps", "output.fields_every",
                  "output.checkpoint_seconds")


def override_runs(directory, rows: list[Row], overrides: dict, *, retry_failed: bool = False) -> list[str]:
    """Change a numerical setting of the runs among ``rows`` that have not started (``{"box.max": 80}``
    for a point whose boxes reached their largest size, or ``{"box.size": "auto"}`` for a fixed-box
    point that leaked) and, with ``retry_failed``, of the failed ones, before they run. Only :data:`NUMERICAL_KEYS`, on which no other default depends, so the
    result equals planning the run with that change; each run's config.toml is rewritten and the change
    recorded in its overrides.toml (merged with earlier ones; a re-plan keeps it, summary.csv lists
    it). Runs in progress or complete keep their config: a changed box or step mid-run would not be
    the run that a resume continues. Physical parameters cannot be changed this way: seed means would
    mix runs of different models. Every run is validated (and the overrides checked on the first
    selected run, whatever its state, so a typo is caught) before any is written. Returns the ids changed."""
    for k in overrides:
        if k not in NUMERICAL_KEYS:
            raise ConfigError(f"--set {k}: only numerical settings of a sweep's runs can be changed "
                              f"({', '.join(NUMERICAL_KEYS)}); a physical parameter changed on some runs would be "
                              "averaged with the others: plan a new sweep instead")
    if rows:
        try:
            Config.from_toml(run_dir(directory, rows[0].id) / CONFIG).replace(overrides)
        except ConfigError as e:
            raise ConfigError(f"--set: {e}") from None
    from ..io.lock import acquire, release
    changeable = (PENDING, FAILED) if retry_failed else (PENDING,)
    new, held, skipped = {}, [], {}
    try:
        for r in rows:
            rdir = run_dir(directory, r.id)
            st = run_status(rdir)
            if st in changeable:
                try:
                    acquire(rdir / OUT)                # no run_one can start it while it is rewritten
                    held.append(rdir / OUT)
                except ConfigError:
                    st = RUNNING
                else:
                    st = run_status(rdir)              # again, under the lock (ours does not count)
            if st not in changeable or (st == PENDING and checkpoint_path(rdir / OUT).exists()):
                skipped[st] = skipped.get(st, 0) + 1
                continue
            try:
                cfg = Config.from_toml(rdir / CONFIG).replace(overrides)
                keys = {**run_overrides(rdir), **overrides}
                if cfg.init.from_ is None:
                    from ..runner import check_fixed_box
                    check_fixed_box(cfg)         # what the run would refuse when it starts
            except ConfigError as e:
                raise ConfigError(f"--set on {st} run {r.id}: {e}") from None
            d = cfg.to_dict()
            new[r.id] = (cfg, {k: d[k.split(".")[0]][k.split(".")[1]] for k in keys})   # as validated (75.0 -> 75)
        for rid, (cfg, merged) in new.items():
            rdir = run_dir(directory, rid)
            atomic_write(rdir / CONFIG, cfg.to_toml(include_output_path=True))
            write_overrides(rdir, merged)
    finally:
        for out in held:
            release(out)
    which = "not-started or failed" if retry_failed else "not-started"
    kept = ", ".join(f"{n} {st}" for st, n in sorted(skipped.items()))
    if not new:
        hint = " (failed runs change only with --retry-failed)" if FAILED in skipped and not retry_failed else ""
        logger.warning("--set %s: no %s run in the selection (%s: they keep their config); nothing changed%s",
                       format_overrides(overrides), which, kept or "none selected", hint)
    else:
        logger.info("--set %s: %d %s runs changed: %s%s", format_overrides(overrides), len(new), which,
                    ", ".join(sorted(new)), f" ({kept} kept their config)" if kept else "")
    return sorted(new)


def _todo(directory, rows: list[Row], retry_failed: bool) -> tuple[list[Row], list[Outcome]]:
    todo, skipped = [], []
    for r in rows:
        st = run_status(run_dir(directory, r.id))
        if st in (PENDING, INTERRUPTED, EXTENDED) or (st == FAILED and retry_failed):
            todo.append(r)
        elif st == FAILED:
            skipped.append(Outcome(r.id, FAILED, failure_reason(run_dir(directory, r.id))
                                   + " (use --retry-failed to run it again, with --set KEY=VALUE to change a "
                                     "numerical setting first, e.g. --set box.size=auto after a fixed box leaked)"))
        elif st == RUNNING:
            skipped.append(Outcome(r.id, RUNNING, "being written by another process; skipped"))
    return todo, skipped


def _set_pdeathsig() -> None:
    """Linux: SIGTERM this process when its parent dies (a SIGKILLed coordinator leaves no orphans)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)      # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):   # pragma: no cover
        pass


_STOPPED = None     # in a pool worker: the coordinator's stop flag (set on its first SIGTERM/SIGINT)
NOT_STARTED = "not started: the sweep was stopped"


def _pool_init(coordinator: int, stopped=None) -> None:
    global _STOPPED
    _set_pdeathsig()
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # Ctrl-C reaches the coordinator, which forwards SIGTERM
    signal.signal(signal.SIGTERM, lambda signum, frame: _idle_sigterm(coordinator))
    _STOPPED = stopped
    if os.getppid() != coordinator:
        os._exit(0)


def _idle_sigterm(coordinator: int) -> None:
    """SIGTERM to a pool worker between two runs (a run installs its own handler, which checkpoints):
    exit if the coordinator is gone (its parent-death signal); otherwise there is nothing to stop, and
    dying would break the pool under the other workers' runs, which are checkpointing."""
    if os.getppid() != coordinator:
        os._exit(0)


def _pool_task(directory: str, run_id: str, threads: int, retry_failed: bool, coordinator: int) -> Outcome:
    """One run in a pool worker; exits the worker at once if the coordinator is gone, and starts no
    run once the coordinator was told to stop (the pool hands a worker the next queued run as soon as
    the interrupted one returns, and cancelling cannot take back a run already handed out)."""
    if os.getppid() != coordinator:
        os._exit(0)
    if _STOPPED is not None and _STOPPED.value:
        return Outcome(run_id, run_status(run_dir(directory, run_id)), NOT_STARTED)
    try:
        return run_one(directory, run_id, threads=threads, retry_failed=retry_failed)
    except MpfieldError as e:
        return Outcome(run_id, FAILED, str(e))
    finally:
        if os.getppid() != coordinator:
            os._exit(0)


def _stop_forwarder(stopped=None) -> Callable[[int], None]:
    """Coordinator side: log the first SIGTERM/SIGINT, tell the workers to start no more runs
    (``stopped``, a flag they share), pass every signal on to the worker processes."""
    seen: list[int] = []

    def forward(signum: int) -> None:
        if stopped is not None:
            stopped.value = 1
        if not seen:
            seen.append(signum)
            logger.warning("%s: stopping the runs at their next checkpoint (each is sent SIGTERM)",
                           signal.Signals(signum).name)
        _terminate_children()
    return forward


def _terminate_children() -> None:
    import multiprocessing
    for p in multiprocessing.active_children():
        try:
            os.kill(p.pid, signal.SIGTERM)
        except (ProcessLookupError, TypeError):
            pass


@contextlib.contextmanager
def _main_hidden_from_new_workers():
    """While the pool starts its worker processes: the caller's ``__main__`` without ``__file__`` and
    ``__spec__``, so that a spawned worker does not import it again (what multiprocessing does for a
    script, or ``python -m``). A script that calls :func:`run` at its top level, without an
    ``if __name__ == "__main__":`` guard, had every worker run it again (its plan, its rmtree, its
    run, refused: "bootstrapping phase"), and no run started. The workers need nothing of ``__main__``:
    their task and initializer are this module's functions."""
    main = sys.modules.get("__main__")
    saved = {a: getattr(main, a) for a in ("__file__", "__spec__") if main is not None and hasattr(main, a)}
    try:
        if main is not None:
            if "__file__" in saved:
                del main.__file__
            main.__spec__ = None
        yield
    finally:
        for a, v in saved.items():
            setattr(main, a, v)
        if main is not None and "__spec__" not in saved:
            del main.__spec__


def _run_local(directory: Path, todo: list[Row], jobs: int, threads: int, retry_failed: bool, done) -> int | None:
    return _run_pool([(directory, r) for r in todo], jobs, threads, retry_failed, lambda d, o: done(o))


POOL_RESTARTS = 2      # new pools after a worker process died outright (killed, out of memory)
WORKER_DIED = "worker stopped: a worker process died (killed, or out of memory?)"


def _run_pool(tasks: list[tuple[Path, Row]], jobs: int, threads: int, retry_failed: bool, done) -> int | None:
    """Run ``tasks`` ((sweep directory, row), queued in this order) in a pool of ``jobs`` worker
    processes; ``done(directory, outcome)`` after each. A worker that dies outright breaks the pool:
    every run not done then stops (the other workers are sent SIGTERM, so theirs checkpoint), and a
    new pool takes them up, at most :data:`POOL_RESTARTS` times; after that they are reported
    :data:`WORKER_DIED`. Returns the signal that stopped it, or None."""
    left = list(tasks)
    for attempt in range(POOL_RESTARTS + 1):
        signum, broken = _one_pool(left, jobs, threads, retry_failed, done, last=attempt == POOL_RESTARTS)
        if signum is not None or not broken:
            return signum
        logger.warning("a worker process died (killed, or out of memory?): %d run%s not done; a new pool takes "
                       "them up (restart %d of %d)", len(broken), "s" * (len(broken) != 1), attempt + 1,
                       POOL_RESTARTS)
        left = broken
    return None


def _one_pool(tasks, jobs: int, threads: int, retry_failed: bool, done, last: bool):
    """One pool over ``tasks``: (the stopping signal or None, the tasks a broken pool left undone: not
    passed to ``done`` unless ``last``)."""
    import multiprocessing
    if not tasks:
        return None, []
    ctx = multiprocessing.get_context("spawn")     # numba's OpenMP layer is not fork-safe
    me = os.getpid()
    stopped = ctx.RawValue("b", 0)    # a lock-free flag: a worker killed while reading it holds no lock
    ex = ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=ctx, initializer=_pool_init,
                             initargs=(me, stopped))
    broken = []
    with StopSignals(on_signal=_stop_forwarder(stopped)) as stop:
        try:
            with _main_hidden_from_new_workers():        # the pool starts its workers as the tasks are queued
                futs = {ex.submit(_pool_task, str(d), r.id, threads, retry_failed, me): (d, r) for d, r in tasks}
            for f in as_completed(futs):
                d, r = futs[f]
                try:
                    o = f.result()
                except BrokenProcessPool:
                    if stop.signum is None and not last:
                        broken.append((d, r))           # a new pool takes it up (after this one is gone)
                        continue
                    o = Outcome(r.id, run_status(run_dir(d, r.id)),
                                "worker stopped" if stop.signum is not None else WORKER_DIED)
                except CancelledError:              # still queued when the stop came
                    o = Outcome(r.id, run_status(run_dir(d, r.id)), NOT_STARTED)
                done(d, o)
                if stop.signum is not None:
                    for g in futs:
                        g.cancel()
        finally:
            if stop.signum is not None:
                _terminate_children()
            ex.shutdown(wait=True, cancel_futures=True)     # the broken pool's workers have exited (checkpointed)
    if stop.signum is not None:                 # stopped: those a broken pool left are reported, not retried
        for d, r in broken:
            done(d, Outcome(r.id, run_status(run_dir(d, r.id)), "worker stopped"))
        return stop.signum, []
    return None, broken


def _dask_task(directory: str, run_id: str, threads: int | None, retry_failed: bool) -> Outcome:
    return run_one(directory, run_id, threads=threads or 1, retry_failed=retry_failed, handle_signals=False)


def _check_dask(scheduler) -> None:
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ConfigError("--executor dask needs dask.distributed: pip install 'mpfield[dask]'") from None
    if scheduler is None:
        raise ConfigError("--executor dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")


def _run_dask(directory: Path, todo: list[Row], scheduler, threads: int | None, retry_failed: bool, done) -> None:
    if not todo:
        return
    _check_dask(scheduler)
    from distributed import Client, as_completed as dask_completed
    own = not hasattr(scheduler, "submit")
    try:
        client = Client(scheduler) if own else scheduler
    except (OSError, TimeoutError, ValueError) as e:        # unreachable, refused or malformed address
        raise ConfigError(f"--scheduler {scheduler}: cannot connect to a dask scheduler there "
                          f"({' '.join(str(e).split())[:160]}); start one with: dask scheduler") from None
    token = os.urandom(4).hex()
    try:
        futs = {client.submit(_dask_task, str(directory.resolve()), r.id, threads, retry_failed, pure=False,
                              key=f"mpfield-sweep-{r.id}-{token}"): r for r in todo}
        try:
            for f in dask_completed(futs):
                r = futs[f]
                try:
                    o = f.result()
                except Exception as e:      # KilledWorker after too many worker deaths, or a bug
                    o = Outcome(r.id, run_status(run_dir(directory, r.id)), f"{type(e).__name__}: {e}")
                done(o)
        except KeyboardInterrupt:
            client.cancel(list(futs))
            raise
    finally:
        if own:
            client.close()


def run(directory, *, executor: str = "local", jobs: int | None = None, threads: int | None = None,
        scheduler=None, retry_failed: bool = False, on_finished: Callable[[Outcome], None] | None = None,
        sbatch_options: dict | None = None, only: dict | None = None,
        overrides: dict | None = None) -> SweepReport | Path:
    """Run every run of a planned sweep that is not complete (local / dask), or write the SLURM
    array script (slurm, returns its path; nothing is submitted). ``only`` (e.g.
    ``{"adhesion.sigma": 1.1}``) restricts both to the matching runs (:func:`select`), in manifest order;
    the report (statuses, failures) then covers the selection only. ``overrides`` change
    a numerical setting of the selected runs that have not started and, with ``retry_failed``, of
    the failed ones, first (:func:`override_runs`).

    ``on_finished(outcome)`` is called in the coordinator after each attempted run; the manifest is
    rewritten (atomically) after each. Raises SweepInterrupted after a SIGTERM/SIGINT (local).
    """
    directory = Path(directory)
    if executor not in EXECUTORS:
        raise ConfigError(f"--executor {executor!r} is invalid; choose from {', '.join(EXECUTORS)}")
    keys, rows = read_manifest(directory)
    picked = select(directory, only)
    # every option is checked before --set writes anything
    if jobs is not None and jobs < 1:
        raise ConfigError(f"--jobs = {jobs} is invalid: must be >= 1")
    lthreads = local_threads(jobs or 1, threads) if executor == "local" else None
    if executor == "dask":
        _check_dask(scheduler)
        if threads is not None and threads < 1:
            raise ConfigError(f"--threads = {threads} is invalid: must be >= 1")
    if executor == "slurm":
        _check_sbatch_options(threads, sbatch_options or {}, directory)
    if overrides:
        override_runs(directory, picked, overrides, retry_failed=retry_failed)
    if executor == "slurm":
        return write_sbatch(directory, jobs=jobs, threads=threads, only=only,
                            **{"retry_failed": retry_failed, **(sbatch_options or {})})
    todo, outcomes = _todo(directory, picked, retry_failed)
    for o in outcomes:
        logger.warning("%s: %s: %s", o.id, o.status, o.message)

    def done(o: Outcome) -> None:
        outcomes.append(o)
        write_manifest(directory, keys, rows)
        if o.status not in (COMPLETE,):
            logger.warning("%s: %s%s", o.id, o.status, f": {o.message}" if o.message else "")
        if on_finished is not None:
            on_finished(replace(o, directory=directory))

    signum = None
    if executor == "local":
        jobs = jobs or 1
        signum = _run_local(directory, todo, jobs, lthreads, retry_failed, done)
    else:
        _run_dask(directory, todo, scheduler, threads, retry_failed, done)
    write_manifest(directory, keys, rows)
    if signum is not None:
        raise SweepInterrupted(signum, directory)
    statuses = {r.id: run_status(run_dir(directory, r.id)) for r in picked}     # the selection's
    return SweepReport(directory, statuses, outcomes)


def run_together(items, *, jobs: int | None = None, threads: int | None = None, retry_failed: bool = False,
                 on_finished: Callable[[Outcome], None] | None = None) -> list[SweepReport]:
    """The local executor of :func:`run` for several planned sweeps at once: ``items`` is a list of
    (directory, ``only``) pairs, and the runs they select, not complete, go through one pool of ``jobs``
    workers in that order (each sweep's in manifest order). A worker that finishes the last run of one
    sweep starts the next sweep's first at once, where one :func:`run` after another would leave it
    idle until the slowest run of the first ended. A directory may appear twice (two selections).
    Each sweep's manifest is rewritten after each of its runs; ``on_finished`` as in :func:`run`.
    Returns one report per item, in order; raises SweepInterrupted after a SIGTERM/SIGINT, naming the
    first directory with a run left."""
    jobs = 1 if jobs is None else jobs
    lthreads = local_threads(jobs, threads)     # a bad jobs / threads: ConfigError before anything is read
    manifests, picks, outcomes, tasks, queued = {}, [], {}, [], set()
    for d, only in items:
        d = Path(d).resolve()                       # one directory however it is spelt
        if d not in manifests:
            manifests[d] = read_manifest(d)
            outcomes[d] = []
        picked = select(d, only)
        todo, skipped = _todo(d, picked, retry_failed)
        for o in skipped:
            if (d, o.id) not in queued:             # a run selected twice is skipped (and said) once
                logger.warning("%s: %s: %s", o.id, o.status, o.message)
                outcomes[d].append(o)
        picks.append((d, picked))
        tasks += [(d, r) for r in todo if (d, r.id) not in queued]
        queued |= {(d, r.id) for r in todo} | {(d, o.id) for o in skipped}

    def done(d: Path, o: Outcome) -> None:
        outcomes[d].append(o)
        write_manifest(d, *manifests[d])
        if o.status not in (COMPLETE,):
            logger.warning("%s: %s%s", o.id, o.status, f": {o.message}" if o.message else "")
        if on_finished is not None:
            on_finished(replace(o, directory=d))

    signum = _run_pool(tasks, jobs, lthreads, retry_failed, done)
    for d, (keys, rows) in manifests.items():
        write_manifest(d, keys, rows)
    reports = []
    for d, picked in picks:
        statuses = {r.id: run_status(run_dir(d, r.id)) for r in picked}
        ids = set(statuses)
        reports.append(SweepReport(d, statuses, [o for o in outcomes[d] if o.id in ids]))
    if signum is not None:
        left = next((r.directory for r in reports if any(v != COMPLETE for v in r.statuses.values())),
                    reports[0].directory if reports else "")
        raise SweepInterrupted(signum, left)
    return reports


def status(directory) -> SweepReport:
    """Statuses of every run (from files); rewrites the manifest."""
    rows = refresh_manifest(directory)
    return SweepReport(Path(directory), {r.id: r.status for r in rows}, [])


# ---- slurm -------------------------------------------------------------------------------------
# sbatch's own parsers (SchedMD/slurm: src/common/parse_time.c time_str2secs, proc_args.c str_to_mbytes)
_SLURM_TIME = re.compile(r"(\d+-)?\d+(:\d+){0,2}|-1|UNLIMITED|INFINITE", re.IGNORECASE)
_SLURM_MEM = re.compile(r"\d+([KMGT]B?)?", re.IGNORECASE)


SBATCH_OPTION_KEYS = ("time", "mem", "partition", "account", "setup", "extra", "retry_failed", "job_name", "command")


def _check_sbatch_options(threads, options: dict, directory=None) -> None:
    """ConfigError for --threads, the sweep directory and #SBATCH values sbatch would reject only after
    the script is submitted; called before ``--set`` changes any run."""
    unknown = sorted(set(options) - set(SBATCH_OPTION_KEYS))
    if unknown:
        raise ConfigError(f"sbatch_options {unknown} unknown; allowed: {', '.join(SBATCH_OPTION_KEYS)} "
                          "(extra #SBATCH lines go in extra, e.g. ('--qos=long',))")
    if directory is not None:
        d = Path(directory).resolve()
        if any(c.isspace() for c in str(d)):
            raise ConfigError(f"--executor slurm: the sweep directory {str(d)!r} has white space in its path, "
                              "which #SBATCH --output/--error lines cannot hold: plan the sweep in a directory "
                              "without it")
    if threads is not None and threads < 1:
        raise ConfigError(f"--threads = {threads} is invalid: must be >= 1 (it is each task's --cpus-per-task)")
    _check_sbatch_values(options.get("time"), options.get("mem"), options.get("partition"), options.get("account"),
                         options.get("extra") or ())


def _check_sbatch_values(time, mem, partition, account, extra) -> None:
    """ConfigError for #SBATCH values sbatch would reject only after the script is submitted."""
    if time is not None and not _SLURM_TIME.fullmatch(str(time)):
        raise ConfigError(f"--time {time!r} is not a SLURM time: minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS, "
                          "or -1 / UNLIMITED / INFINITE (e.g. 24:00:00)")
    if mem is not None and not _SLURM_MEM.fullmatch(str(mem)):
        raise ConfigError(f"--mem {mem!r} is not a SLURM memory size: a number with an optional unit K, M, G or T, "
                          "optionally followed by B (e.g. 2G, 512MB)")
    for name, v in (("--partition", partition), ("--account", account)):
        if v is not None and (not str(v) or any(c.isspace() for c in str(v))):
            raise ConfigError(f"{name} {v!r}: a SLURM name has no white space")
    for o in extra:
        if not str(o).startswith("-"):
            raise ConfigError(f"--sbatch-option {o!r}: an #SBATCH option starts with '-' (e.g. --qos=long)")


def write_sbatch(directory, *, jobs: int | None = None, threads: int | None = None, time: str | None = None,
                 mem: str | None = None, partition: str | None = None, account: str | None = None,
                 job_name: str = "mpfield-sweep", setup: tuple = (), extra: tuple = (),
                 command: str | None = None, retry_failed: bool = False, only: dict | None = None) -> Path:
    """Write DIR/sweep.sbatch: a job array ``--array=0-(n-1)%K`` (with ``only``: the matching
    manifest indices, ``--array=2,6,10%K``) whose task i runs ``mpfield sweep run-one DIR i``; logs in
    DIR/logs/%A_%a.{out,err}. Nothing is submitted.

    SLURM sends SIGTERM 120 s before the time limit (``--signal=B:TERM@120``); the run then writes
    its checkpoint, and resubmitting the same script resumes it (complete runs exit at once)."""
    directory = Path(directory).resolve()
    _check_sbatch_options(threads, dict(time=time, mem=mem, partition=partition, account=account, extra=extra),
                          directory)
    _, rows = read_manifest(directory)
    picked = select(directory, only)
    n = len(picked)
    array = _index_ranges([r.index for r in picked])
    jobs = n if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"--jobs = {jobs} is invalid: must be >= 1")
    threads = threads or 1
    if command is None:
        command = f"{shlex.quote(sys.executable)} -m mpfield.cli"
    logs = directory / LOGS
    opt = [f"--job-name={job_name}", f"--array={array}%{jobs}", f"--output={logs}/%A_%a.out",
           f"--error={logs}/%A_%a.err", "--ntasks=1", f"--cpus-per-task={threads}", "--signal=B:TERM@120"]
    opt += [f"--{k}={v}" for k, v in (("time", time), ("mem", mem), ("partition", partition),
                                      ("account", account)) if v]
    opt += list(extra)
    lines = ["#!/bin/bash", f"# mpfield sweep: {n} runs of {directory}; submit with: sbatch {directory / SBATCH}",
             "# Re-planning the sweep changes the indices: write this script again after 'mpfield sweep plan'."]
    lines += [f"#SBATCH {o}" for o in opt]
    # NUMBA_NUM_THREADS as well: a value exported where the script was written (sbatch passes the
    # environment on) would cap --threads below the task's CPUs and fail every task
    lines += ["set -euo pipefail", *setup, 'export OMP_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"',
              'export NUMBA_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"',
              f"exec {command} sweep run-one {shlex.quote(str(directory))} \"$SLURM_ARRAY_TASK_ID\" "
              f"--threads \"${{SLURM_CPUS_PER_TASK:-1}}\"{' --retry-failed' if retry_failed else ''}", ""]
    logs.mkdir(exist_ok=True)
    p = directory / SBATCH
    atomic_write(p, "\n".join(lines))
    p.chmod(0o755)
    return p
