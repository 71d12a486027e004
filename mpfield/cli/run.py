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
    from .. import runner
    cfg = load_config(config_path, overrides)
    out = output_path(cfg, config_path, out)
    check_writable(out, "-o")
    runner.set_threads(threads)
    bar = not quiet and sys.stderr.isatty()
    setup_logging(bar)
    reporter = ProgressReporter(bar)
    try:
        result = runner.run(cfg, out, resume=resume, force=force, on_progress=reporter,
                              command=shlex.join(sys.argv), base_dir=config_path.parent)
    finally:
        reporter.close()
    click.echo(f"mpfield: {result.summary()}", err=True)


@click.command()
@click.argument("path", metavar="OUT.h5", type=click.Path(path_type=Path))
@click.option("--config", "config_only", is_flag=True, help="print only the resolved config (TOML)")
@cli_errors
def info(path, config_only):
    """Describe a trajectory: state of the run, frames, time range, versions and config."""
    from ..io.trajectory import open_trajectory
    with open_trajectory(path) as tr:
        click.echo(tr.config_text if config_only else tr.describe())
