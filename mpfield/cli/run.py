"""``mpfield run`` and ``mpfield info``: a thin skin over :func:`mpfield.runner.run` and
:func:`mpfield.open_trajectory`."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click

from ..signals import raising_stop_signals
from ._common import ProgressReporter, check_writable, cli_errors, load_config, output_path, setup_logging


@click.command()
@click.argument("config_path", metavar="CONFIG", type=click.Path(path_type=Path))
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="override a config value, e.g. --set adhesion.sigma=1.1 (repeatable)")
@click.option("-o", "--out", type=click.Path(path_type=Path), help="output file (default: [output] path, "
              "else <config stem>.h5 beside the config)")
@click.option("--resume", is_flag=True, help="continue from the output's checkpoint")
@click.option("--force", is_flag=True, help="overwrite an existing output")
@click.option("--threads", type=int, help="numba threads (results do not depend on it)")
@click.option("--quiet", is_flag=True, help="no progress bar: a log line per ~10 %")
@cli_errors
@raising_stop_signals()                  # SIGINT / SIGTERM while starting: one line, 130 / 143
def run(config_path, overrides, out, resume, force, threads, quiet):
    """Run the simulation described by CONFIG (TOML) and write an HDF5 trajectory."""
    from .. import machine, runner
    from ..errors import ConfigError, Interrupted, WriteError
    cfg = load_config(config_path, overrides)
    given = out is not None
    out = output_path(cfg, config_path, out)
    label = (f"-o {out}" if given else f"output.path = '{out}'" if cfg.output.path    # what the user gave
             else f"{out} (the default output of {config_path.name})")
    if out.is_dir():
        raise ConfigError(f"{label} is a directory: give the trajectory's file path, e.g. -o {out / 'out.h5'}")
    if not (resume or force) and (out.exists() or out.is_symlink()):
        raise ConfigError(f"{label} exists; use --resume to continue it or --force to overwrite it")
    check_writable(out, "-o" if given else "output.path =")
    machine.set_threads(threads)          # checked before anything is written
    bar = not quiet and sys.stderr.isatty()
    setup_logging(bar)
    reporter = ProgressReporter(bar)
    try:
        result = runner.run(cfg, out, resume=resume, force=force, on_progress=reporter,
                            command=shlex.join(sys.argv), base_dir=config_path.parent, threads=threads)
    except runner.StartupInterrupted:        # nothing was written: its own one line, exit 130 / 143
        raise
    except runner.RunInterrupted as e:       # the hint with this run's real config, output and --set
        raise Interrupted(e.signum, "run", resume_command(config_path, overrides, out, quiet)) from None
    except WriteError as e:                  # (a full disk): the same, in the message's hint
        text = str(e)
        for o in (out, out.resolve()):       # the runner names a symlink's target
            text = text.replace(runner.RESUME_HINT.format(out=o), resume_command(config_path, overrides, out, quiet))
        raise WriteError(text) from None
    finally:
        reporter.close()
    click.echo(f"mpfield: {result.summary()}", err=True)


def resume_command(config_path, overrides, out, quiet=False) -> str:
    """The shell line that continues this run: the same config and --set options, --resume."""
    args = ["mpfield", "run", str(config_path)]
    for s in overrides:
        args += ["--set", s]
    args += ["-o", str(out), "--resume"] + (["--quiet"] if quiet else [])
    return shlex.join(args)


@click.command()
@click.argument("path", metavar="OUT.h5", type=click.Path(path_type=Path))
@click.option("--config", "config_only", is_flag=True, help="print only the resolved config (TOML)")
@cli_errors
def info(path, config_only):
    """Describe a trajectory: state of the run, frames, time range, versions and config; for a run
    still going (or interrupted): t of T, percent done, steps/s and ETA."""
    from ..io.schema import STATUS_COMPLETE, STATUS_FAILED
    from ..io.trajectory import open_trajectory
    with open_trajectory(path) as tr:
        if config_only:
            return click.echo(tr.config_text)
        text = tr.describe()
        if tr.run_state not in (STATUS_COMPLETE, STATUS_FAILED):
            lines = text.splitlines()
            k = next(i for i, line in enumerate(lines) if line.startswith("frames:")) + 1
            text = "\n".join(lines[:k] + [f"progress:    {progress_text(tr)}"] + lines[k:])
        click.echo(text)


def _duration(s: float) -> str:
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def _progress_from_checkpoint(tr, n_total: int, now: float | None) -> str:
    """Progress of a run with no frame yet (equilibrating, equilibration frames off): the step of its
    last checkpoint, the rate from the file's creation (or last resume) to that checkpoint, the ETA."""
    import datetime
    import os
    import time
    from ..io import schema as S
    from ..io.checkpoint import latest_checkpoint
    tm = tr.config.time
    head = f"no frame yet (T = {tm.duration:g}, {n_total} steps with {tm.equilibrate:g} of equilibration)"
    try:
        ck = latest_checkpoint(tr.path)
    except OSError:
        ck = None
    if ck is None:
        return head + "; no checkpoint yet"
    step = int(ck.state["step"])
    t = -tm.equilibrate + step / tm.substeps
    text = f"t = {t:.6g} of {tm.duration:g}, equilibrating ({100 * step / n_total:.0f} % of the {n_total} steps, " \
           f"at its last checkpoint)"
    now = time.time() if now is None else now
    written = os.path.getmtime(ck.path)
    a = tr.attrs
    resumed = str(a.get(S.A_RESUMED) or "").splitlines()
    from_steps = str(a.get(S.A_RESUMED_STEPS) or "").splitlines()
    if resumed and len(from_steps) == len(resumed) and from_steps[-1].isdigit():
        since, first = datetime.datetime.fromisoformat(resumed[-1]).timestamp(), int(from_steps[-1])
    elif not resumed:
        since, first = datetime.datetime.fromisoformat(str(a.get(S.A_CREATED))).timestamp(), 0
    else:
        since = None
    if since is not None and written > since and step > first:
        rate = (step - first) / (written - since)
        text += f", {rate:.1f} steps/s, ETA {_duration((n_total - step) / rate)}"
    return text + f" (checkpoint written {_duration(max(0.0, now - written))} ago)"


def progress_text(tr, now: float | None = None) -> str:
    """``t = 120 of 400 (30 % of the steps), 410 steps/s since the start, ETA 2 min (last frame 3 s
    ago)`` for a run that is not complete: the simulation time reached of the configured duration,
    the share of all steps (equilibration included) and the mean rate (JIT compile included) from
    the file's creation time, or the last resume's time and step, to its last write. For a run that is
    not running, the ETA is the stepping a resume would still take ("2 min left at that rate once
    resumed")."""
    import datetime
    import os
    import time
    from ..io import schema as S
    tm = tr.config.time
    n_total = tm.n_total
    eq = tr.equilibration
    src = tr if tr.n_frames else (eq if eq is not None and eq.n_frames else None)
    if src is None:
        return _progress_from_checkpoint(tr, n_total, now)
    step, t = int(src.step[-1]), float(src.time[-1])
    phase = "" if t >= 0 else ", equilibrating"
    text = f"t = {t:.6g} of {tm.duration:g}{phase} ({100 * step / n_total:.0f} % of the {n_total} steps)"
    now = time.time() if now is None else now
    written = os.path.getmtime(tr.path)
    running = tr.run_state == S.STATUS_RUNNING

    def left(seconds: float) -> str:    # nothing runs an interrupted file: what a resume would still take
        return f"ETA {_duration(seconds)}" if running else f"{_duration(seconds)} left at that rate once resumed"
    a = tr.attrs
    resumed = str(a.get(S.A_RESUMED) or "")
    if resumed:
        since = datetime.datetime.fromisoformat(resumed.splitlines()[-1]).timestamp()
        from_steps = str(a.get(S.A_RESUMED_STEPS) or "").splitlines()
        text += f", resumed {_duration(max(0.0, now - since))} ago"
        if len(from_steps) != len(resumed.splitlines()) or not from_steps[-1].isdigit():
            text += " (no rate: the step it resumed at is not recorded)"   # resumed by a version before 2026-12-20
        elif written > since and step > int(from_steps[-1]):
            rate = (step - int(from_steps[-1])) / (written - since)
            text += f", {rate:.1f} steps/s since, {left((n_total - step) / rate)}"
    else:
        start = datetime.datetime.fromisoformat(str(a.get(S.A_CREATED))).timestamp()
        if written > start and step > 0:
            rate = step / (written - start)
            text += f", {rate:.1f} steps/s since the start, {left((n_total - step) / rate)}"
    return text + f" (last frame written {_duration(max(0.0, now - written))} ago)"


@click.group("config")
def config_cli():
    """Config files: a commented template."""


@config_cli.command("template")
@click.option("-o", "--out", type=click.Path(path_type=Path), help="write it to this file (default: stdout)")
@click.option("--force", is_flag=True, help="overwrite an existing file")
@cli_errors
def template_cmd(out, force):
    """Print (or write) a config with every key at its default, its meaning and unit as comments."""
    from ..config import template_toml
    from ..errors import ConfigError
    text = template_toml()
    if out is None:
        return click.echo(text, nl=False)
    if out.exists() and not force:
        raise ConfigError(f"-o {out} exists; use --force to overwrite it")
    if not out.parent.is_dir():
        raise ConfigError(f"-o {out}: directory {out.parent} does not exist")
    out.write_text(text)
    click.echo(f"mpfield: wrote {out}; run it with: mpfield run {out}", err=True)
