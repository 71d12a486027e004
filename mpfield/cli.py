"""The ``mpfield`` command line: a thin skin over :func:`mpfield.simulate.run` and
:func:`mpfield.open_trajectory`.

Other command groups (``analyse``, ``plot``, ``movie``, ``sweep``) register at the bottom of this
file with ``cli.add_command(...)``; wrap their bodies with :func:`cli_errors` so that a ConfigError
becomes one line on stderr and exit status 2 (a SimulationError: exit 1).
"""

from __future__ import annotations

import functools
import logging
import shlex
import sys
from pathlib import Path

import click

from . import __version__
from .config import Config, parse_override
from .errors import ConfigError, SchemaError, SimulationError

logger = logging.getLogger("mpfield")


# ---- shared helpers for every subcommand -------------------------------------------------------
def fail(message: str, code: int):
    """One line ``mpfield: error: ...`` on stderr, then exit with ``code``."""
    click.echo("mpfield: error: " + " ".join(str(message).split()), err=True)
    raise SystemExit(code)


def cli_errors(fn):
    """ConfigError / SchemaError / missing file -> exit 2; SimulationError -> exit 1;
    RunInterrupted -> 128 + signal. Other exceptions keep their traceback."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from .simulate import RunInterrupted
        try:
            return fn(*args, **kwargs)
        except (ConfigError, SchemaError, FileNotFoundError) as e:
            fail(e, 2)
        except SimulationError as e:
            fail(e, 1)
        except RunInterrupted as e:
            fail(e, e.exit_code)
    return wrapper


def load_config(config_path: Path, overrides) -> Config:
    """Config.from_toml with ``--set KEY=VALUE`` overrides (validated the same way)."""
    return Config.from_toml(config_path, dict(parse_override(s) for s in overrides))


def output_path(cfg: Config, config_path: Path, out: Path | None) -> Path:
    """``-o`` wins; else ``[output] path`` (relative to the config's directory); else
    ``<config stem>.h5`` beside the config."""
    if out is not None:
        return out
    if cfg.output.path:
        p = Path(cfg.output.path).expanduser()
        return p if p.is_absolute() else config_path.parent / p
    return config_path.parent / (config_path.stem + ".h5")


class _StderrHandler(logging.Handler):
    """Writes to the current sys.stderr (through tqdm.write while a bar is shown)."""
    bar = False

    def emit(self, record):
        try:
            msg = self.format(record)
            if self.bar:
                from tqdm import tqdm
                tqdm.write(msg, file=sys.stderr)
            else:
                sys.stderr.write(msg + "\n")
                sys.stderr.flush()
        except Exception:   # pragma: no cover
            self.handleError(record)


def setup_logging(bar: bool) -> None:
    """Route the ``mpfield`` loggers to stderr at INFO (only the CLI adds handlers, STYLE H8)."""
    lg = logging.getLogger("mpfield")
    h = next((h for h in lg.handlers if isinstance(h, _StderrHandler)), None)
    if h is None:
        h = _StderrHandler()
        h.setFormatter(logging.Formatter("mpfield: %(message)s"))
        lg.addHandler(h)
    h.bar = bar
    lg.setLevel(logging.INFO)


class ProgressReporter:
    """``on_progress`` for simulate.run: a tqdm bar over simulation time, or (``bar=False``) one
    log line per ~10 % of the steps."""

    def __init__(self, bar: bool):
        self.bar_mode, self.bar = bar, None
        self.next_tenth, self.phase, self._last_post = 1, None, 0.0

    def __call__(self, p) -> None:
        if self.bar_mode:
            self._bar(p)
        else:
            self._log(p)

    def _bar(self, p) -> None:
        from tqdm import tqdm
        if self.bar is None:
            self.bar = tqdm(total=p.t_end - p.t_start, initial=p.t - p.t_start, unit="t", file=sys.stderr,
                            desc=p.phase, dynamic_ncols=True,
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| t={postfix} [{elapsed}<{remaining}]")
            self.phase = p.phase
        if p.phase != self.phase:
            self.phase = p.phase
            self.bar.set_description(p.phase, refresh=False)
        if p.wall - self._last_post > 0.5 or p.step == p.n_total:
            self._last_post = p.wall
            self.bar.set_postfix_str(f"{p.t:.6g}, {p.steps_per_second:.1f} steps/s", refresh=False)
        self.bar.update((p.t - p.t_start) - self.bar.n)

    def _log(self, p) -> None:
        todo = p.n_total - p.start_step
        if todo <= 0:
            return
        frac = (p.step - p.start_step) / todo
        if frac * 10 + 1e-12 >= self.next_tenth:
            while frac * 10 + 1e-12 >= self.next_tenth:
                self.next_tenth += 1
            rate = p.steps_per_second
            eta = (p.n_total - p.step) / rate if rate > 0 else float("nan")
            logger.info("%3.0f%%  t = %.6g (%s)  %.1f steps/s  ETA %.0f s", 100 * frac, p.t, p.phase, rate, eta)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


# ---- commands ----------------------------------------------------------------------------------
@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="mpfield")
def cli():
    """mpfield: multi-phase-field simulations of epithelial monolayers."""


@cli.command()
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
def run(config_path, overrides, out, resume, force, threads, quiet):
    """Run the simulation described by CONFIG (TOML) and write an HDF5 trajectory."""
    from . import simulate
    cfg = load_config(config_path, overrides)
    out = output_path(cfg, config_path, out)
    simulate.set_threads(threads)
    bar = not quiet and sys.stderr.isatty()
    setup_logging(bar)
    reporter = ProgressReporter(bar)
    try:
        result = simulate.run(cfg, out, resume=resume, force=force, on_progress=reporter,
                              command=shlex.join(sys.argv), base_dir=config_path.parent)
    finally:
        reporter.close()
    click.echo(f"mpfield: {result.summary()}", err=True)


@cli.command()
@click.argument("path", metavar="OUT.h5", type=click.Path(path_type=Path))
@click.option("--config", "config_only", is_flag=True, help="print only the resolved config (TOML)")
@cli_errors
def info(path, config_only):
    """Describe a trajectory: state of the run, frames, time range, versions and config."""
    from .io.trajectory import open_trajectory
    with open_trajectory(path) as tr:
        click.echo(tr.config_text if config_only else tr.describe())


def main(argv=None):
    """Entry point of the ``mpfield`` script."""
    cli.main(args=argv, prog_name="mpfield")


# ---- registration point: further command groups --------------------------------------------------
# from .analysis.cli import analyse; cli.add_command(analyse)     (and plot, movie, sweep)
from .sweep import sweep_cli; cli.add_command(sweep_cli)  # noqa: E402,E702
from .cli_analysis import analyse          # noqa: E402  (bodies in their own modules)
from .plotting.cli import movie, plot      # noqa: E402  (matplotlib imported only when they run)

for _cmd in (analyse, plot, movie):
    _cmd.callback = cli_errors(_cmd.callback)
    cli.add_command(_cmd)


if __name__ == "__main__":   # python -m mpfield.cli
    main()
