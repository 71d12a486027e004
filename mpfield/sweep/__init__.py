"""Parameter sweeps: expand a sweep TOML into run configs, run them on local cores, a dask cluster
or a SLURM job array, resumably, and collect the analysis of every run (docs/sweeps.md).

A sweep directory ``DIR`` holds::

    DIR/spec.toml              the sweep spec as planned (copy)
    DIR/manifest.csv           index, id, every swept value, seed, status (rewritten atomically,
                               only by the coordinator: ``plan``, ``run``, ``status``)
    DIR/runs/<id>/config.toml  the resolved, validated config of one point (output.path = out.h5)
    DIR/runs/<id>/out.h5       its trajectory; out.ckpt.h5 its checkpoint; out.h5.lock its lock
    DIR/runs/<id>/error.txt    why the run could not start (a config error at run time), if so
    DIR/runs/<id>/overrides.toml  numerical settings changed on this run before it started or before
                               a retry (``run --set``, ``run --retry-failed --set``), kept on re-plan
    DIR/runs/<id>/timing.jsonl one JSON line per attempt at the run (start and end step, wall time of
                               the step loop, numba threads, CPU, host, UTC start and end); an attempt
                               killed outright is appended, ``"killed": true``, by the next one from
    DIR/runs/<id>/timing.open.json  the running attempt's line, rewritten after each checkpoint
    DIR/summary.csv            one row per complete run (``analyse``)
    DIR/summary_mean.csv       averages over seeds with standard errors (``analyse``)
    DIR/sweep.sbatch           the SLURM job array (``run --executor slurm``)

A run's status is derived from its own files only: ``complete`` / ``failed`` / ``running`` /
``interrupted`` from its trajectory and lock (:attr:`mpfield.io.trajectory.Trajectory.run_state`),
``failed`` from ``error.txt``, otherwise ``pending``.

Ids are derived from the swept values (rounded to 12 significant digits) and the seed, never from
the position in the grid, so re-planning an extended grid keeps every existing run.

Modules: :mod:`~mpfield.io.sweep_layout` (the file names and tables above, id rounding: what the
figures read too), :mod:`~mpfield.sweep.spec` (spec, plan, manifest, status),
:mod:`~mpfield.sweep.execute` (run_one, executors, SLURM script), :mod:`~mpfield.sweep.summary`
(the analysis of every run), :mod:`~mpfield.sweep.peak` (τ* of a curve), :mod:`~mpfield.cli.sweep`
(``mpfield sweep``).
"""

from ..errors import ConfigError
from ..io.sweep_layout import (COMPLETE, FAILED, INTERRUPTED, PENDING, RUNNING, SIG_DIGITS, STATUSES, Row,
                               read_manifest, round_sig, run_dir)
from .execute import (NUMERICAL_KEYS, Outcome, SweepInterrupted, SweepReport, local_threads, override_runs, run,
                      run_one, run_together, select, status, write_sbatch)
from .spec import (EXECUTORS, PlanResult, Point, Spec, expand, failure_reason, parse_spec, plan, point_id,
                   refresh_manifest, run_status, write_manifest)
from .summary import Summary, analyse, summarise_run
from .peak import PEAK, Peak, locate_peak, peaks

__all__ = ["parse_spec", "expand", "plan", "point_id", "round_sig", "run", "run_one", "run_together", "select", "analyse", "status",
           "override_runs", "NUMERICAL_KEYS",
           "write_sbatch", "peaks", "locate_peak", "Peak", "PEAK", "read_manifest", "write_manifest", "refresh_manifest", "run_status", "run_dir",
           "failure_reason", "summarise_run", "local_threads", "Spec", "Point", "Row",
           "PlanResult", "Outcome", "SweepReport", "SweepInterrupted", "Summary", "ConfigError",
           "SIG_DIGITS", "STATUSES", "EXECUTORS", "PENDING", "RUNNING", "INTERRUPTED", "FAILED", "COMPLETE"]
