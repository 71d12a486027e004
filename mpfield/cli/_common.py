"""What every ``mpfield`` command shares: the one-line error format and exit codes, config
loading with ``--set``, the output path rule, logging to stderr and the progress reporter."""

from __future__ import annotations

import functools
import logging
import sys
from pathlib import Path

import click

from ..config import Config, parse_override
from ..errors import ConfigError, Interrupted, SchemaError, SimulationError, WriteError

logger = logging.getLogger("mpfield")


# ---- shared helpers for every subcommand -------------------------------------------------------
def fail(message: str, code: int):
    """One line ``mpfield: error: ...`` on stderr, then exit with ``code``."""
    click.echo("mpfield: error: " + " ".join(str(message).split()), err=True)
    raise SystemExit(code)


def cli_errors(fn):
    """ConfigError / SchemaError / missing file -> exit 2; SimulationError, WriteError -> exit 1;
    Interrupted (a run or a sweep stopped by a signal) and a signal during start-up -> 128 + signal.
    Other exceptions keep their traceback."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (ConfigError, SchemaError, FileNotFoundError) as e:
            fail(e, 2)
        except SimulationError as e:
            fail(e, 1)
        except Interrupted as e:
            fail(e, e.exit_code)
        except WriteError as e:
            fail(e, 1)
        except KeyboardInterrupt as e:        # SIGINT / SIGTERM before a run could checkpoint, or in another command
            import signal
            from ..signals import StopRequested
            signum = getattr(e, "signum", signal.SIGINT)
            if isinstance(e, StopRequested):  # raised by raising_stop_signals while a run starts
                fail(f"interrupted by {signal.Signals(signum).name} while starting; nothing was written", 128 + signum)
            fail(f"interrupted by {signal.Signals(signum).name}", 128 + signum)
    return wrapper


def check_writable(path: Path, option: str) -> None:
    """One line and exit 2 (before any work) unless ``path`` can be written: its directory exists and
    takes a new file (a probe created and removed at once; root passes permission checks that
    /sys or a read-only mount still refuse), an existing ``path`` opens for appending."""
    import os
    import tempfile
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        fail(f"{option} {path}: directory {parent} does not exist", 2)
    try:
        if path.exists():
            if path.is_dir():
                fail(f"{option} {path}: is a directory, a file path is needed", 2)
            with open(path, "ab"):
                pass
        else:
            fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=parent)
            os.close(fd)
            os.unlink(probe)
    except OSError as e:
        fail(f"{option} {path}: cannot write there ({e.strerror})", 2)


PATH_KEYS = ("init.from", "output.path")   # keys whose value is a file path


def load_config(config_path: Path, overrides) -> Config:
    """Config.from_toml with ``--set KEY=VALUE`` overrides (validated the same way). A relative path
    given with ``--set`` (``init.from``, ``output.path``) is typed in the shell, so it is made absolute
    against the current directory (as ``mpfield sweep plan --set`` does); paths written in the config
    file stay relative to the file."""
    items = dict(parse_override(s) for s in overrides)
    for key in PATH_KEYS:
        v = items.get(key)
        if isinstance(v, str) and v and not Path(v).expanduser().is_absolute():
            items[key] = str(Path.cwd() / v)
    return Config.from_toml(config_path, items)


SHIPPED_CONFIGS = Path(__file__).resolve().parents[2] / "configs"     # configs/ of a clone


def output_path(cfg: Config, config_path: Path, out: Path | None) -> Path:
    """``-o`` wins; else ``[output] path`` (relative to the config's directory); else
    ``<config stem>.h5`` beside the config, except for a config shipped in the clone's
    ``configs/`` folder: then in the current directory (runs never write into the repository)."""
    if out is not None:
        return out
    if cfg.output.path:
        p = Path(cfg.output.path).expanduser()
        return p if p.is_absolute() else config_path.parent / p
    if _in_a_clone_configs(config_path):
        return Path(config_path.stem + ".h5")
    return config_path.parent / (config_path.stem + ".h5")


def _in_a_clone_configs(config_path: Path) -> bool:
    """A config in the ``configs/`` folder of an mpfield source tree: this package's own clone, or
    any folder ``configs`` beside a ``pyproject.toml`` and an ``mpfield/`` package (the README's
    ``pip install .`` runs the installed copy, whose own path says nothing about the clone)."""
    p = Path(config_path).resolve()
    if p.is_relative_to(SHIPPED_CONFIGS):
        return True
    return any(d.name == "configs" and (d.parent / "pyproject.toml").is_file()
               and (d.parent / "mpfield" / "__init__.py").is_file() for d in p.parents)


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
    """``on_progress`` for :func:`mpfield.runner.run`: a tqdm bar over simulation time, or (``bar=False``) one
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
