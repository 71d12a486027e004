"""``mpfield sweep ...``: click commands over :mod:`mpfield.sweep` (registered in :mod:`mpfield.cli`)."""

from __future__ import annotations

import shlex

import signal
import sys
from pathlib import Path

import click

from ..config import parse_override
from ..errors import ConfigError
from ..io.sweep_layout import COMPLETE, FAILED, INTERRUPTED, METRICS, PEAK, SUMMARY, SUMMARY_MEAN, run_dir
from ..sweep.execute import run, run_one, select, status
from ..sweep.peak import PEAK_COLUMNS, peaks
from ..sweep.spec import EXECUTORS, plan, progress_text, run_status
from ..sweep.summary import analyse
from ._common import ProgressReporter, cli_errors, setup_logging


@click.group("sweep")
def sweep_cli():
    """Parameter sweeps: plan, run (local / dask / slurm), analyse (docs/sweeps.md)."""


@sweep_cli.command("plan")
@click.argument("spec", type=click.Path(path_type=Path))
@click.option("-d", "--dir", "directory", type=click.Path(path_type=Path), required=True, help="sweep directory")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="override a base config value")
@cli_errors
def plan_cmd(spec, directory, overrides):
    """Expand SPEC into DIR/runs/<id>/config.toml and DIR/manifest.csv (nothing written on error)."""
    setup_logging(bar=False)
    overrides = dict(parse_override(s) for s in overrides)
    _refuse_swept_overrides(spec, overrides)
    res = plan(spec, directory, overrides)
    click.echo(f"mpfield: {res.summary()}", err=True)


@sweep_cli.command("run")
@click.argument("directory", metavar="DIR", type=click.Path(path_type=Path))
@click.option("--executor", type=click.Choice(EXECUTORS), default="local", show_default=True)
@click.option("--jobs", type=int, help="local: concurrent runs; slurm: array throttle %K")
@click.option("--threads", type=int, help="numba threads per run (local default: cores // jobs)")
@click.option("--scheduler", metavar="ADDRESS", help="dask: scheduler address, e.g. tcp://host:8786")
@click.option("--retry-failed", is_flag=True, help="run failed runs again from the start")
@click.option("--time", "time_", help="slurm: --time per task, e.g. 24:00:00")
@click.option("--mem", help="slurm: --mem per task, e.g. 2G")
@click.option("--partition", help="slurm: --partition")
@click.option("--account", help="slurm: --account")
@click.option("--setup", multiple=True, help="slurm: shell line before the run (e.g. 'module load python')")
@click.option("--sbatch-option", "extra", multiple=True, help="slurm: extra #SBATCH option, e.g. --qos=long")
@click.option("--only", "only", multiple=True, metavar="KEY=VALUE",
              help="run only the points with this swept value (or seed=N); repeatable: all must match")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="change a numerical setting (box.size, box.max, box.leak, time.substeps, "
                   "output.fields_every, output.checkpoint_seconds) of the selected runs that have not "
                   "started and, with --retry-failed, of the failed ones, first, e.g. box.size=auto after a "
                   "fixed box leaked; recorded in the run's overrides.toml and summary.csv (repeatable)")
@click.option("--quiet", is_flag=True, help="no progress bar")
@cli_errors
def run_cmd(directory, executor, jobs, threads, scheduler, retry_failed, time_, mem, partition, account,
            setup, extra, only, overrides, quiet):
    """Run every run of DIR that is not complete, or (slurm) write DIR/sweep.sbatch."""
    setup_logging(bar=False)
    only = _only(only)
    overrides = dict(parse_override(s) for s in overrides)
    sb = dict(time=time_, mem=mem, partition=partition, account=account, setup=setup, extra=extra,
              retry_failed=retry_failed)
    if executor == "slurm":
        p = run(directory, executor="slurm", jobs=jobs, threads=threads, sbatch_options=sb, only=only,
                retry_failed=retry_failed, overrides=overrides)
        return click.echo(f"mpfield: wrote {p}; submit with: sbatch {shlex.quote(str(p))}", err=True)
    from tqdm import tqdm
    rows = select(directory, only)
    n_done = sum(run_status(run_dir(directory, r.id)) == COMPLETE for r in rows)
    # disable=None: no bar when stderr is not a terminal (a log file gets no \r-lines: a line per run instead)
    log_lines = not quiet and not sys.stderr.isatty()
    done = [n_done]
    with tqdm(total=len(rows), initial=n_done, unit="run", disable=True if quiet else None, file=sys.stderr) as bar:
        def finished(o):
            ended = o.status in (COMPLETE, FAILED)
            bar.update(ended)
            done[0] += ended
            if log_lines and o.status == COMPLETE:      # the other outcomes have their own warning line
                click.echo(f"mpfield: {done[0]} of {len(rows)} runs done; {o.id}: complete", err=True)
        rep = run(directory, executor=executor, jobs=jobs, threads=threads, scheduler=scheduler,
                  retry_failed=retry_failed, on_finished=finished, only=only, overrides=overrides)
    click.echo(f"mpfield: {rep.summary()}", err=True)
    if rep.not_done:
        click.echo(f"mpfield: {len(rep.not_done)} runs not done: worker processes died (killed, or out of memory?) "
                   f"through every restart of the pool; run the same command again to continue them", err=True)
    if rep.count(FAILED) or rep.not_done:
        raise SystemExit(1)


def _refuse_swept_overrides(spec_path, overrides: dict) -> None:
    """--set of a key the spec sweeps (or of run.seed, set by ``seeds``, or output.path) would be
    silently replaced by every point's own value: refused, naming the key's grid."""
    if not overrides:
        return
    from ..sweep.spec import parse_spec
    spec = parse_spec(spec_path)
    for key, v in overrides.items():
        if key == "output.path":
            raise ConfigError(f"--set output.path={v}: every run of a sweep writes DIR/runs/<id>/out.h5, so --set "
                              "would be ignored")
        if key == "run.seed":
            raise ConfigError(f"--set run.seed={v}: the seeds of a sweep are its [sweep] seeds = "
                              f"{list(spec.seeds)}; change them in {spec_path}")
        for k, vals in spec.axes:
            if k == key:
                grid = ", ".join(f"{x:g}" if isinstance(x, float) else str(x) for x in vals)
                raise ConfigError(f"--set {key}={v}: {key} is swept by {spec_path} ({grid}), so --set would be "
                                  "ignored; change its [sweep] values instead")


def _only(items) -> dict:
    """--only KEY=VALUE items as a dict; a key given twice is an error (not a silent last-one-wins)."""
    out = {}
    for item in items:
        k, v = parse_override(item, "--only")
        if k in out:
            raise ConfigError(f"--only {k} is given twice ({out[k]!r} and {v!r}): each key selects one value; "
                              "run the sweep once per value")
        out[k] = v
    return out


@sweep_cli.command("run-one")
@click.argument("directory", metavar="DIR", type=click.Path(path_type=Path))
@click.argument("index", metavar="INDEX")
@click.option("--threads", type=int, help="numba threads")
@click.option("--retry-failed", is_flag=True, help="run a failed run again from the start")
@cli_errors
def run_one_cmd(directory, index, threads, retry_failed):
    """Run (or resume) run INDEX (manifest row, or id) of DIR; what each SLURM array task calls."""
    setup_logging(bar=False)
    reporter = ProgressReporter(False)      # a SLURM task's log: one line per ~10 % of the run, as mpfield run --quiet
    o = run_one(directory, index, threads=threads, retry_failed=retry_failed, on_progress=reporter)
    click.echo(f"mpfield: {o.id}: {o.status}" + (f" ({o.message})" if o.message else ""), err=True)
    if o.status == FAILED:
        raise SystemExit(1)
    if o.status == INTERRUPTED:
        raise SystemExit(128 + signal.SIGTERM)


@sweep_cli.command("status")
@click.argument("directory", metavar="DIR", type=click.Path(path_type=Path))
@cli_errors
def status_cmd(directory):
    """Count the runs of DIR by status (from their files) and rewrite the manifest; then one line per
    started, unfinished run: the step it has reached and, while it runs, its steps/s and when it should end."""
    rep = status(directory)
    click.echo(rep.summary())
    for rid, st in rep.statuses.items():
        line = progress_text(run_dir(directory, rid), st)
        if line:
            click.echo(f"  {rid}: {st}, {line}")


@sweep_cli.command("analyse")
@click.argument("directory", metavar="DIR", type=click.Path(path_type=Path))
@click.option("--peak", "along", metavar="KEY",
              help="also locate the maximum of --metric along this swept key (e.g. adhesion.tau: tau*) "
                   "for every value of the others, with a seed bootstrap; writes DIR/peak.csv")
@click.option("--metric", type=click.Choice(METRICS), default="D_diff", show_default=True,
              help="the metric --peak maximises")
@click.option("--linear", is_flag=True, help="--peak: fit the parabola on linear axes (default log-log)")
@click.option("--keep", type=click.Path(path_type=Path), metavar="CSV",
              help="an earlier summary.csv of this sweep: carry over its rows of runs whose trajectories are "
                   "not in DIR (marked kept:<file> in the source column); runs with a trajectory are analysed "
                   "(or left out if not complete) as without it")
@cli_errors
def analyse_cmd(directory, along, metric, linear, keep):
    """Write DIR/summary.csv (one row per complete run) and DIR/summary_mean.csv (seed averages)."""
    if along is None and (metric != "D_diff" or linear):
        raise ConfigError("--metric and --linear only apply with --peak KEY")
    setup_logging(bar=False)
    s = analyse(directory, keep=keep)
    kept = f" and {len(s.carried)} carried over from {keep}" if s.carried else ""
    click.echo(f"mpfield: {len(s.rows) - len(s.carried)} runs analysed{kept} -> {Path(directory) / SUMMARY}, "
               f"{Path(directory) / SUMMARY_MEAN}", err=True)
    if along is None:
        return
    rows = peaks(directory, along, metric, log=not linear)
    others = [k for k in rows[0] if k not in PEAK_COLUMNS and k not in ("along", "metric", "axes")]
    name = along.split(".")[-1]
    for r in rows:
        where = ", ".join(f"{k} = {r[k]}" for k in others) or "all runs"
        if r["interior"]:
            click.echo(f"{where}: {metric} peaks at {name}* = {r['estimate']:.3g} (grid maximum {r['x_max']:g}, "
                       f"bracket {r['bracket_lo']:g} .. {r['bracket_hi']:g}; {_boot_text(r)}; {r['n_runs']} runs)")
        else:
            side = "largest" if r["bracket_hi"] != r["bracket_hi"] else "smallest"
            click.echo(f"{where}: {metric} is largest at the {side} {name} of the grid ({r['x_max']:g}): "
                       f"no interior maximum ({_boot_text(r)}; {r['n_runs']} runs)")
    click.echo(f"mpfield: peaks -> {Path(directory) / PEAK}", err=True)


def _boot_text(r: dict) -> str:
    p = r["p_interior"]
    if p != p:
        return "no bootstrap: a single seed at some grid value"
    band = ""
    if r["interior"] and r["lo"] == r["lo"]:
        band = f"16-84 % [{r['lo']:.3g}, {r['hi']:.3g}] of the resamples with an interior maximum, "
        if not r["lo"] <= r["estimate"] <= r["hi"]:
            band += "which leaves out the estimate (poorly determined), "
    return f"bootstrap {band}interior maximum in {100 * p:.0f} % of resamples"
