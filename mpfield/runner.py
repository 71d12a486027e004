"""The run loop: ``run(cfg, out)`` = initial tissue (the engine's, or :mod:`mpfield.initial_state` for
``[init] from``) + :class:`~mpfield.engine.simulation.Simulation` +
:class:`~mpfield.io.TrajectoryWriter` + checkpoints. Used by ``mpfield run`` and the sweep layer.
The machine's cores, threads and memory: :mod:`mpfield.machine`.

Schedule (all integer step indices, MODEL §5): with ``n_eq = time.n_equilibrate`` and
``n_out = steps(output_every)``, measurement frame k is written at step ``n_eq + k n_out`` for
``k = 0 .. steps(duration) // n_out`` (t = 0, output_every, ... up to duration); with
``[output] equilibration_frames`` also at ``n_eq - k n_out >= 0`` (k >= 1) into ``equilibration/``.
Fields are stored for every ``fields_every``-th frame of each group (0 = never), frame 0 included.

Extrusions (``cells.on_collapse = "extrude"``): the engine removes a collapsed cell at the end of a step;
after every chunk of steps the loop writes each removal to ``events/extrusions`` and logs it, before any
checkpoint, so a checkpoint's counts always cover the removals of the state it holds.

Checkpoints (:mod:`mpfield.io.checkpoint`) hold ``Simulation.state()`` and the output's row counts,
taken between steps after the frames of that step are written: every ``output.checkpoint_seconds``
of wall time, on SIGTERM / SIGINT (then :class:`RunInterrupted`) and at the end. ``resume=True``
truncates the output to the checkpoint's counts and continues, so the result is bitwise equal to an
uninterrupted run's (same machine and software stack).
"""

from __future__ import annotations

import contextlib
import datetime
import logging
import platform
import re
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__, machine
from .engine.adhesion import PinSchedule
from .config import Config
from .errors import ConfigError, Interrupted, MpfieldError, SchemaError, SimulationError, WriteError
from .initial_state import initial_state
from .io import schema as S
from .io.checkpoint import latest_checkpoint, remove_checkpoints, write_checkpoint
from .io.h5safe import is_write_failure
from .io.lock import acquire, release
from .io.schema import sha256
from .io.trajectory import open_trajectory
from .io.writer import Frame, TrajectoryWriter
from .signals import StopRequested, StopSignals
from .engine.simulation import Simulation

logger = logging.getLogger(__name__)

# keys that may differ on --resume: run control that does not change any dataset
RESUME_FREE_KEYS = ("output.checkpoint_seconds",)
SOURCE_PIN_KEYS = ("init.frame", "init.sha256")    # written by a run (or sweep plan) that starts from [init] from


# how a stopped run continues, for an API caller; the command line and a sweep put their own command in
RESUME_HINT = "mpfield run CONFIG -o {out} --resume"

# steps per call of Simulation.advance in the run loop (between signal checks and progress updates)
CHUNK = 25


class RunInterrupted(Interrupted):
    """The run stopped on a signal after writing its checkpoint; ``exit_code`` is 128 + signum."""

    def __init__(self, signum: int, out: Path):
        self.out = out
        super().__init__(signum, "run", RESUME_HINT.format(out=out))


@dataclass(frozen=True)
class Event:
    """A frame to write: at ``step``, into frame group ``group`` as its frame ``index``."""
    step: int
    group: str
    index: int
    fields: bool


def schedule(cfg: Config) -> list[Event]:
    """Every frame of a run, in step order (see the module docstring)."""
    tm, fe = cfg.time, cfg.output.fields_every
    n_eq, n_out, n_meas = tm.n_equilibrate, tm.steps(tm.output_every), tm.steps(tm.duration)
    events = []
    if cfg.output.equilibration_frames:
        ks = range(n_eq // n_out, 0, -1)
        events += [Event(n_eq - k * n_out, S.EQUILIBRATION, j, fe > 0 and j % fe == 0) for j, k in enumerate(ks)]
    events += [Event(n_eq + k * n_out, S.MAIN, k, fe > 0 and k % fe == 0) for k in range(n_meas // n_out + 1)]
    return events


@dataclass(frozen=True)
class Progress:
    """Passed to ``on_progress`` once after JIT warm-up, after every chunk of steps and right after
    each periodic checkpoint."""
    step: int
    start_step: int
    n_total: int
    n_equilibrate: int
    t: float
    t_start: float
    t_end: float
    wall: float          # seconds since the loop started (after warm-up)
    checkpoint_step: int = -1     # the step of the last checkpoint this loop wrote (-1: none yet)

    @property
    def phase(self) -> str:
        return "equilibration" if self.step < self.n_equilibrate else "measurement"

    @property
    def steps_per_second(self) -> float:
        return (self.step - self.start_step) / self.wall if self.wall > 0 else float("nan")


@dataclass(frozen=True)
class RunResult:
    """What a finished run did."""
    path: Path
    status: str
    n_frames: int
    n_field_frames: int
    start_step: int
    end_step: int
    wall_seconds: float

    @property
    def steps_per_second(self) -> float:
        n = self.end_step - self.start_step
        return n / self.wall_seconds if self.wall_seconds > 0 else float("nan")

    def summary(self) -> str:
        if self.status == S.STATUS_COMPLETE and self.end_step == self.start_step:
            return (f"{self.path} is already complete ({self.n_frames} frames, {self.n_field_frames} with "
                    f"fields, {self.end_step} steps): nothing to do")
        return (f"{self.status}: {self.n_frames} frames ({self.n_field_frames} with fields), "
                f"{self.end_step - self.start_step} steps in {self.wall_seconds:.1f} s "
                f"({self.steps_per_second:.1f} steps/s) -> {self.path}")


# ---- provenance --------------------------------------------------------------------------------
def stack_attrs() -> dict[str, str]:
    """mpfield version, CPU model and library versions (a resume on a different stack warns)."""
    import h5py
    import numba
    return {S.A_VERSION: __version__, S.A_CPU: machine.cpu_model(), "python_version": platform.python_version(),
            "numpy_version": np.__version__, "numba_version": numba.__version__,
            "h5py_version": h5py.__version__, "hdf5_version": h5py.version.hdf5_version}


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _root_attrs(cfg: Config, text: str, command: str | None, init_attrs: dict) -> dict:
    a = {S.A_FORMAT: S.TRAJECTORY_FORMAT, S.A_SCHEMA: S.SCHEMA_VERSION, S.A_CONFIG: text,
         S.A_CONFIG_SHA: sha256(text), S.A_SEED: cfg.run.seed,
         S.A_COMMAND: command if command is not None else "python: mpfield.runner.run",
         S.A_CREATED: _now(), S.A_N_CELLS: cfg.n_cells, S.A_BOX: cfg.box.size, S.A_LX: cfg.domain.Lx,
         S.A_LY: cfg.domain.Ly, S.A_DT: cfg.dt, S.A_EQ_FRAMES: cfg.output.equilibration_frames,
         S.A_RESUMED: "", S.A_RESUMED_STEPS: "", S.A_INIT_FROM: "", S.A_INIT_KIND: "", S.A_INIT_FRAME: -1, S.A_INIT_SHA: "",
         S.A_INIT_STATE_SHA: ""}
    a.update(stack_attrs())
    a.update(init_attrs)
    return a


# ---- config comparison -------------------------------------------------------------------------
def _flat(cfg: Config) -> dict:
    return {f"{t}.{k}": v for t, d in cfg.to_dict(include_output_path=False).items() for k, v in d.items()}


def config_differences(old: Config, new: Config) -> list[str]:
    """Dotted keys whose values differ between two configs (output.path ignored)."""
    a, b = _flat(old), _flat(new)
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def _same_file(a: str, b: str, base_dir: Path) -> bool:
    def where(x):
        q = Path(x).expanduser()
        return (q if q.is_absolute() else base_dir / q).resolve()
    return where(a) == where(b)


def _with_source_pins_of(cfg: Config, old: Config, base_dir: Path | None = None, read_from: str | None = None) -> Config:
    """``cfg`` made to continue the run's stored config ``old`` where they name the same source: its
    ``[init] from`` spelled as ``old`` spells it (a relative path given before 2026-12-21 is stored
    relative, the same ``--set`` now gives it absolute), and the ``[init] frame`` and ``sha256`` that
    ``old`` pinned where ``cfg`` leaves them open (frame None or counted from the end): a run started
    from ``[init] from`` writes them, so resuming with the config it was started with is no change."""
    if cfg.init.from_ is None or old.init.from_ is None:
        return cfg
    pins = {}
    if cfg.init.from_ != old.init.from_:           # the same file: the one the run read, if the file says
        if base_dir is None or not _same_file(cfg.init.from_, read_from or old.init.from_, base_dir):
            return cfg
        pins["init.from"] = old.init.from_
    if (cfg.init.frame is None or cfg.init.frame < 0) and old.init.frame is not None and old.init.frame >= 0 \
            and old.init.sha256 is not None:
        pins["init.frame"] = old.init.frame
    if cfg.init.sha256 is None and old.init.sha256 is not None:
        pins["init.sha256"] = old.init.sha256
    return cfg.replace(pins) if pins else cfg


def _pin_matches_file(key: str, value, out) -> bool:
    """A pin added to a run whose stored config had none is taken only if it is what the run read:
    the file's ``init_frame`` / ``init_state_sha256`` attribute."""
    attr = S.A_INIT_FRAME if key == "init.frame" else S.A_INIT_STATE_SHA
    got = _file_attr(Path(out), attr)          # None: no file, not readable, or no such attribute
    if got is None or got == "" or (key == "init.frame" and int(got) < 0):
        return False
    return (int(got) == value) if key == "init.frame" else (str(got) == value)


def check_resumable(old: Config, new: Config, out) -> None:
    """ConfigError unless ``new`` continues ``old``: only time.duration extended (and run-control
    keys such as output.checkpoint_seconds) may differ; a source pin (``[init] frame`` / ``sha256``)
    that ``old`` lacks only if it is what the run read (:func:`_pin_matches_file`)."""
    fo, fn = _flat(old), _flat(new)
    diff = [k for k in config_differences(old, new) if k not in RESUME_FREE_KEYS
            and not (k in SOURCE_PIN_KEYS and fo.get(k) is None and _pin_matches_file(k, fn.get(k), out))]
    bad = [k for k in diff if k != "time.duration"]
    if "time.duration" in diff and new.time.duration < old.time.duration:
        bad.append("time.duration")
    if bad:
        fa, fb = _flat(old), _flat(new)
        detail = "; ".join(f"{k}: {fa.get(k)!r} -> {fb.get(k)!r}" for k in sorted(bad))
        raise ConfigError(f"--resume of '{out}' refused: the config differs from the run's in "
                          f"{', '.join(sorted(bad))} ({detail}); only time.duration may be extended")


# ---- frames ------------------------------------------------------------------------------------
def capture(sim: Simulation, pins: PinSchedule | None, with_fields: bool) -> Frame:
    """The output frame of the current state (neighbours, omega and pins of the last step; a pin that
    names a removed cell has ended). ``pins`` is unused (the engine's schedule is the config's)."""
    pin_pairs, pin_omega = sim.active_pins()
    return Frame(time=sim.t, step=sim.step_index, com=sim.centres(), area=sim.areas(),
                 energy=sim.free_energy(), pairs=sim.neighbour_pairs(), omega=sim.omega(),
                 pin_pairs=pin_pairs, pin_omega=pin_omega,
                 phi=sim.boxes() if with_fields else None, origin=sim.origins() if with_fields else None,
                 shape=sim.box_shapes() if with_fields else None, alive=sim.alive())


def write_extrusions(writer: TrajectoryWriter, events, n_cells_alive: int) -> None:
    """Write removals to the file and the log (one line each). ``n_cells_alive`` counts the cells left
    after all of ``events`` (in the order they happened); each line gives the count right after its own."""
    events = list(events)
    for k, e in enumerate(events):
        writer.write_extrusion(e.step, e.t, e.cell, e.area, e.neighbours)
        logger.info("step %d (t = %.6g): cell %d extruded (area %.3g pi R^2; neighbours %s); %d cells left",
                    e.step, e.t, e.cell, e.area_ratio, list(e.neighbours), n_cells_alive + len(events) - 1 - k)


@contextlib.contextmanager
def _engine_quiet():
    """The engine's log (an extrusion's ended pins) off while a copy replays steps the run logs itself."""
    from .engine import integrator
    lg = integrator.logger
    before, lg.disabled = lg.disabled, True
    try:
        yield
    finally:
        lg.disabled = before


def _warm_up(cfg: Config, sim: Simulation) -> None:
    """Compile (or load) every kernel on a throw-away copy, so progress starts after JIT."""
    try:
        with _engine_quiet():
            w = Simulation.from_state(cfg, sim.state())
            w.advance(1)
            w.free_energy()
            w.centres()
    except SimulationError:
        pass


def _stack_warning(ck_attrs: dict) -> None:
    now = stack_attrs()
    diff = [f"{k}: {ck_attrs.get(k)!r} -> {now[k]!r}" for k in S.STACK_ATTRS if str(ck_attrs.get(k)) != now[k]]
    if diff:
        logger.warning("resuming on a different machine or software stack (%s): the result need not be "
                       "bitwise equal to an uninterrupted run", "; ".join(diff))


# ---- the run -----------------------------------------------------------------------------------
def _warn_idle_pins(cfg: Config) -> None:
    """Warn about pins whose window [start, end) lies wholly outside the run [-equilibrate, duration)."""
    t0, t1 = -cfg.time.equilibrate, cfg.time.duration
    for p in cfg.adhesion.pins:
        if p.end <= t0 or p.start >= t1:
            logger.warning("pin on cells %s (omega = %g, [%g, %g)) is never active: the run covers "
                           "[%g, %g)", list(p.cells), p.omega, p.start, p.end, t0, t1)


def _warn_unframed_end(cfg: Config) -> None:
    """Warn when time.duration is not a multiple of time.output_every: the run's end is in no frame."""
    tm = cfg.time
    n_out, n_meas = tm.steps(tm.output_every), tm.steps(tm.duration)
    if n_out > 0 and n_meas % n_out:
        last = (n_meas // n_out) * n_out / tm.substeps
        logger.warning("time.duration = %g is not a multiple of time.output_every = %g: the last frame is at "
                       "t = %g, and the state at t = %g is kept only in the checkpoint (analyse sees T = %g)",
                       tm.duration, tm.output_every, last, tm.duration, last)


def run(cfg: Config, out, *, resume: bool = False, force: bool = False, on_progress=None,
        command: str | None = None, base_dir=None, handle_signals: bool = True,
        threads: int | None = None) -> RunResult:
    """Run ``cfg`` and write its trajectory to ``out`` (HDF5, docs/output.md).

    Parameters
    ----------
    cfg : Config
    out : path of the trajectory; its checkpoint is ``<stem>.ckpt.h5`` and its lock ``<out>.lock``
        (a symlink is followed: the lock, checkpoint and file are the target's).
    resume : continue from the checkpoint (refused if the config differs other than time.duration
        extended); without a checkpoint the run starts afresh. A complete run is left untouched.
    force : overwrite an existing output.
    on_progress : callable(Progress), called after JIT warm-up, after every chunk of steps and right
        after each periodic checkpoint.
    command : recorded in the file's ``command`` attribute.
    base_dir : directory that a relative ``[init] from`` is relative to (default: cwd).
    handle_signals : turn SIGTERM/SIGINT into a checkpoint and :class:`RunInterrupted`
        (only in the main thread); during start-up, before the output is touched, into
        :class:`StartupInterrupted` (nothing written).
    threads : numba threads for this run (results are bitwise the same for any count); the count the
        process had is restored afterwards. None: :func:`~mpfield.machine.default_threads` (the free
        cores, by affinity and load), and never more than the count set before with
        :func:`~mpfield.machine.set_threads` (as ``mpfield sweep`` does per run) or NUMBA_NUM_THREADS.

    Raises ConfigError before anything is written (also when ``--resume`` / ``--force`` would
    overwrite a file that is not an mpfield trajectory); SimulationError after writing status
    ``failed: ...`` and a checkpoint of the state before the failing step; WriteError when the
    output cannot be written (disk full, ...: nothing more is written, the checkpoint is kept);
    RunInterrupted.
    """
    out = Path(out)
    base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    if resume and force:
        raise ConfigError("--resume and --force exclude each other")
    if out.is_symlink():
        out = out.resolve()                       # one file, one lock, however it is spelled
    if not out.parent.is_dir():
        raise ConfigError(f"output.path = '{out}' is invalid: directory {out.parent} does not exist")
    if out.is_dir():
        raise ConfigError(f"output.path = '{out}' is a directory: give the trajectory's file path")
    if out.exists() and not (resume or force):
        raise ConfigError(f"output.path = '{out}' exists; use --resume to continue it or --force to overwrite it")
    if cfg.init.frame is not None and cfg.init.from_ is None:
        raise ConfigError(f"[init] frame = {cfg.init.frame!r} is invalid without [init] from")
    if cfg.init.sha256 is not None and cfg.init.from_ is None:
        raise ConfigError(f"[init] sha256 = {cfg.init.sha256!r} is invalid without [init] from")
    _check_overwrite(out, resume)
    check_resources(cfg)
    if not (resume and out.exists()) and cfg.init.from_ is None:
        check_fixed_box(cfg)    # a run that has gone on with such a box may go on; [init] from checks its source's cells
    import numba
    threads_before = numba.get_num_threads()
    machine.set_threads(threads)           # checked here, before anything is written
    numba.set_num_threads(threads or min(threads_before, machine.default_threads()))
    try:
        with StopSignals(handle_signals, immediate=True) as sig:
            try:
                acquire(out)
                try:
                    return _run(cfg, out, resume, on_progress, command, base_dir, sig)
                finally:
                    release(out)
            except StopRequested as e:        # raised only before the output was touched
                raise StartupInterrupted(e.signum, out) from None
    finally:
        numba.set_num_threads(threads_before)     # for this run only: the next starts from the same count


class StartupInterrupted(RunInterrupted):
    """SIGTERM / SIGINT while the run was starting (before its output was written): nothing written.
    A RunInterrupted, so that a sweep counts the run as interrupted, not failed."""

    def __init__(self, signum: int, out: Path):
        self.signum, self.exit_code, self.out = signum, 128 + signum, out
        MpfieldError.__init__(self, f"run interrupted by {signal.Signals(signum).name} while starting, "
                                    f"before anything was written to {out}")


# bytes per site of the lattice-sized arrays (energy workspace, neighbour maps) and per site of every
# cell's box (phi, mu, velocities, RHS, stencil buffers), and per scheduled frame (an Event): lower
# bounds, so that a run refused here could not have started
LATTICE_BYTES, BOX_BYTES, EVENT_BYTES = 3 * 8, 30 * 8, 200


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def check_fixed_box(cfg: Config) -> None:
    """ConfigError (before anything is written) when a fixed ``box.size`` cannot hold a relaxed cell:
    the disc of radius R has phi above ``box.leak`` on the box border, so the leak check stops the run
    within its first steps. (Config validation asks only 2R + 4 lam, which stored configs of older
    runs were checked against; this is asked of new runs.)"""
    from .geometry import disc_profile
    bx, R, lam = cfg.box, cfg.cells.R, cfg.model.lam
    if bx.auto:
        return
    edge = disc_profile(bx.size / 2 - 1, R, lam)
    if edge <= bx.leak:
        return
    need = bx.size
    while disc_profile(need / 2 - 1, R, lam) > bx.leak:
        need += 1
    raise ConfigError(f"box.size = {bx.size} is too small for cells of radius R = {R:g} (lam = {lam:g}): a relaxed "
                      f"disc has phi = {edge:.2g} > box.leak = {bx.leak:g} on the box border, and the run would stop "
                      f"within its first steps; use box.size >= {need}, or box.size = 'auto'")


def check_resources(cfg: Config, available: int | None = None) -> None:
    """ConfigError (before anything is written) when the run cannot fit in this machine's memory: the
    lattice-sized arrays, every cell's box and the frame schedule, against ``available`` bytes
    (default: MemAvailable of /proc/meminfo; no check where that is unknown)."""
    tm, d, n = cfg.time, cfg.domain, cfg.n_cells
    n_out = tm.steps(tm.output_every)
    n_frames = tm.steps(tm.duration) // n_out + 1
    if cfg.output.equilibration_frames:
        n_frames += tm.n_equilibrate // n_out
    side = cfg.initial_box_side
    parts = {f"the {d.Lx} x {d.Ly} lattice": LATTICE_BYTES * d.Lx * d.Ly,
             f"{n} boxes of {side} x {side} sites": BOX_BYTES * n * side * side,
             f"a schedule of {n_frames} frames (time.duration / time.output_every)": EVENT_BYTES * n_frames}
    need = sum(parts.values())
    avail = machine.available_memory() if available is None else available
    if avail is not None and need > avail:
        big = max(parts, key=parts.get)
        raise ConfigError(f"the run needs at least {_gb(need)} of memory, this machine has {_gb(avail)} available; "
                          f"most of it for {big} ({_gb(parts[big])}): make it smaller")


def _check_overwrite(out: Path, resume: bool) -> None:
    """ConfigError unless ``out`` is absent or an mpfield trajectory: --resume and --force never touch
    another file; a damaged (truncated) trajectory may be overwritten (--force) when its checkpoint
    or lock shows it is a run's own, and is never resumed."""
    from .io.h5safe import classify
    from .io.checkpoint import checkpoint_path, previous_path
    from .io.lock import lock_path
    kind, why = classify(out)
    flag = "--resume" if resume else "--force"
    if kind in ("absent", "trajectory"):
        return
    if kind == "damaged":
        ours = any(p.exists() for p in (checkpoint_path(out), previous_path(out), lock_path(out)))
        if resume:
            raise ConfigError(f"--resume of '{out}' refused: {why}; its checkpoint holds the state but not the "
                              "frames before it: restore the file, or start again with --force")
        if ours:
            return
    raise ConfigError(f"{flag} refused: '{out}' is not an mpfield trajectory ({why}) and is left untouched; "
                      "choose another output path or remove the file yourself")


def _run(cfg: Config, out: Path, resume: bool, on_progress, command, base_dir: Path, sig) -> RunResult:
    """run() under the lock: checkpoint, initial state, warm-up (signals raise at once), then the
    writer and the loop (signals honoured at the next step)."""
    text = cfg.to_toml(include_output_path=False)
    ck = None
    if resume and out.exists():
        ck = latest_checkpoint(out)
        old_text = ck.config_text if ck is not None else _file_config(out)
        if old_text is not None:
            old = Config.from_toml_text(old_text, source=f"{out}:config")
            cfg = _with_source_pins_of(cfg, old, base_dir, _file_attr(out, S.A_INIT_FROM) or None)
            text = cfg.to_toml(include_output_path=False)
            check_resumable(old, cfg, out)
        if ck is not None and int(ck.state["step"]) >= cfg.time.n_total and _file_status(out) == S.STATUS_COMPLETE \
                and old_text == text:
            logger.debug("%s is already complete; nothing to do", out)     # the caller reports the result
            return RunResult(out, S.STATUS_COMPLETE, ck.counts["frames"], ck.counts["fields"],
                             int(ck.state["step"]), int(ck.state["step"]), 0.0)
        if ck is None:
            logger.warning("%s has no checkpoint: starting it again from the beginning", out)
    _warn_idle_pins(cfg)
    _warn_unframed_end(cfg)
    init_state, init_attrs = (None, {})
    if ck is None and cfg.init.from_ is not None:
        init_state, init_attrs = initial_state(cfg, base_dir)
        pins = {"init.sha256": init_attrs[S.A_INIT_STATE_SHA]}
        if init_attrs[S.A_INIT_KIND] == "trajectory":
            pins["init.frame"] = int(init_attrs[S.A_INIT_FRAME])
        cfg = cfg.replace(pins)            # the stored config names the very state it started from
        text = cfg.to_toml(include_output_path=False)
    from .engine import warmup    # a cold cache: said, and compiled once every input has been checked
    warmup.compile_kernels(cfg, log=logger.info)      # (the source, the resume), before anything is written
    if ck is not None:
        sim = Simulation.from_state(cfg, ck.state)
    else:
        sim = Simulation(cfg) if init_state is None else Simulation.from_state(cfg, init_state)
    _warm_up(cfg, sim)                  # JIT: a signal here stops the run with nothing written
    sig.immediate = False               # from here on a signal is honoured at the next step
    try:
        if ck is not None:
            _stack_warning(ck.attrs)
            resumed = str(_file_attr(out, S.A_RESUMED) or "").splitlines()
            steps = str(_file_attr(out, S.A_RESUMED_STEPS) or "").splitlines()
            # resumes by versions before 2026-12-20 recorded no step: "?" keeps one line per resume
            steps = ["?"] * max(0, len(resumed) - len(steps)) + steps
            upd = {S.A_CONFIG: text, S.A_CONFIG_SHA: sha256(text),
                   S.A_RESUMED: "\n".join(resumed + [_now()]),
                   S.A_RESUMED_STEPS: "\n".join(steps + [str(sim.step_index)])}
            writer = TrajectoryWriter.resume(out, ck.counts, attrs_update=upd)
            logger.info("resuming %s at step %d (t = %g), %d frames kept", out, sim.step_index, sim.t,
                        ck.counts["frames"])
        else:
            remove_checkpoints(out)
            writer = TrajectoryWriter.create(out, n_cells=cfg.n_cells, box=cfg.initial_box_side,
                                             equilibration=cfg.output.equilibration_frames,
                                             attrs=_root_attrs(cfg, text, command, init_attrs))
    except (OSError, RuntimeError) as e:
        if not is_write_failure(e):
            raise
        raise _write_error(out, e, ck) from None
    return _loop(cfg, text, sim, writer, out, on_progress, sig)


def _write_error(out: Path, e: BaseException, ck=None, step: int | None = None) -> WriteError:
    """The one-line WriteError of a failed write (h5py's OSError carries errno in its text)."""
    msg = " ".join(str(e).split())
    m = re.search(r"error message = '([^']*)'", msg)
    reason = m.group(1) if m else (e.strerror if getattr(e, "strerror", None) else msg[:160])
    from .io.checkpoint import latest_checkpoint as _latest
    ck = _latest(out) if ck is None else ck
    kept = (f"its checkpoint at step {int(ck.state['step'])} ({ck.counts.get('frames', 0)} frames) is intact; "
            f"free space and continue with: {RESUME_HINT.format(out=out)}") if ck is not None else \
        "no checkpoint was written yet: free space and start again with --force"
    at = f" at step {step}" if step is not None else ""
    return WriteError(f"run stopped{at}: cannot write {out}: {reason}; nothing more was written, {kept}")


def _file_config(out: Path) -> str | None:
    return _file_attr(out, S.A_CONFIG)


def _file_attr(out: Path, name: str):
    try:
        with open_trajectory(out) as tr:
            return tr.attrs.get(name)
    except (SchemaError, OSError, KeyError):
        return None


def _file_status(out: Path) -> str | None:
    try:
        with open_trajectory(out) as tr:
            return tr.status
    except (SchemaError, OSError, KeyError):
        return None


def _loop(cfg: Config, text: str, sim: Simulation, writer: TrajectoryWriter, out: Path,
          on_progress, sig: StopSignals) -> RunResult:
    events = schedule(cfg)
    pins = PinSchedule.from_config(cfg.adhesion.pins, cfg.time.equilibrate, cfg.time.substeps)
    n_total, n_eq = cfg.time.n_total, cfg.time.n_equilibrate
    counts = writer.counts()
    ev = counts["frames"] + counts.get(S.count_key(S.EQUILIBRATION, "frames"), 0)
    stack = stack_attrs()
    ckpt_step = -1

    def checkpoint(state):
        nonlocal ckpt_step
        write_checkpoint(out, state, counts=writer.counts(), config_text=text, attrs=stack)
        ckpt_step = int(state["step"])

    start_step = sim.step_index
    t_start, t_end = -cfg.time.equilibrate, cfg.time.duration
    wall0 = time.monotonic()
    last_ckpt = wall0
    every = cfg.output.checkpoint_seconds

    def progress():
        if on_progress is not None:
            on_progress(Progress(sim.step_index, start_step, n_total, n_eq, sim.t, t_start, t_end,
                                 time.monotonic() - wall0, ckpt_step))

    progress()
    before = None
    try:
        with contextlib.nullcontext(sig):     # signals: installed by run()
            while True:
                while ev < len(events) and events[ev].step == sim.step_index:
                    e = events[ev]
                    writer.write_frame(capture(sim, pins, e.fields), e.group)
                    ev += 1
                if ev < len(events) and events[ev].step < sim.step_index:
                    raise RuntimeError(f"frame schedule out of step: frame {events[ev]} is due before "
                                       f"step {sim.step_index} (checkpoint counts do not match)")
                if sig.signum is not None:
                    if ckpt_step != sim.step_index:
                        checkpoint(sim.state())
                    raise RunInterrupted(sig.signum, out)
                if sim.step_index >= n_total:
                    break
                if time.monotonic() - last_ckpt >= every:
                    checkpoint(sim.state())
                    last_ckpt = time.monotonic()
                    progress()        # at once with the new checkpoint_step (a killed run's timing reaches it)
                # advance in chunks that end at the next frame (so no frame is written between the
                # snapshot and a failure inside the chunk) and at most CHUNK steps (signals, progress)
                stop = min(n_total, sim.step_index + CHUNK)
                if ev < len(events):
                    stop = min(stop, events[ev].step)
                before = sim.state()
                sim.advance(stop - sim.step_index)
                write_extrusions(writer, sim.take_extrusions(), int(sim.alive().sum()))
                progress()
        if ckpt_step != sim.step_index:
            checkpoint(sim.state())
        writer.set_status(S.STATUS_COMPLETE)
        c = writer.counts()
        writer.close()
    except SimulationError as e:
        try:
            if before is not None:
                # the state of the last good step: replay (deterministic) from the chunk's snapshot
                good = Simulation.from_state(cfg, before)
                with _engine_quiet():
                    good.advance(max(0, e.step - 1 - good.step_index))
                write_extrusions(writer, good.take_extrusions(), int(good.alive().sum()))
                checkpoint(good.state())
            writer.set_status(f"{S.STATUS_FAILED}: {e}")
            writer.close()
        except (OSError, RuntimeError) as w:
            if not is_write_failure(w):
                raise
            # the disk filled while the failure was written: the failure is still what the user
            # must read; the file keeps what it had (status "running": readers see it interrupted)
            writer.abandon()
            logger.warning("%s: could not record the failure in the file (%s): its status stays 'running'",
                           out, " ".join(str(w).split()))
        logger.debug("run failed: %s", e)      # the exception carries the message (the CLI prints it once)
        raise
    except (RunInterrupted, KeyboardInterrupt):
        writer.close()
        raise
    except (OSError, RuntimeError) as e:
        if not is_write_failure(e):
            writer.set_status(f"{S.STATUS_FAILED}: {type(e).__name__}: {e}")
            writer.close()
            raise
        # disk full, file-size limit, I/O error: write nothing more (the status stays "running", so
        # readers see an interrupted run), close without a crash; the last checkpoint is untouched
        writer.abandon()
        logger.debug("write failure at step %d: %s", sim.step_index, e)
        raise _write_error(out, e, step=sim.step_index) from None
    except BaseException as e:
        try:
            writer.set_status(f"{S.STATUS_FAILED}: {type(e).__name__}: {e}")
        finally:
            writer.close()
        raise
    res = RunResult(out, S.STATUS_COMPLETE, c["frames"], c["fields"], start_step, sim.step_index,
                    time.monotonic() - wall0)
    logger.debug("%s", res.summary())
    return res
