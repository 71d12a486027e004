"""The ``mpfield`` command line: one click group, a module per command group.

    run.py      mpfield run, mpfield info, mpfield config template
    analyse.py  mpfield analyse
    export.py   mpfield export (XDMF for ParaView, the cell table)
    plot.py     mpfield plot, mpfield movie (matplotlib imported only when they run)
    sweep.py    mpfield sweep plan | run | run-one | status | analyse
    _common.py  the one-line error format and exit codes (``cli_errors``), --set, logging, progress

Every command calls the Python API (``mpfield.runner``, ``mpfield.analysis``, ``mpfield.plotting``,
``mpfield.sweep``) and only turns its exceptions into exit codes: ConfigError / SchemaError / a missing
file -> 2, SimulationError -> 1, Interrupted -> 128 + signal.
"""

from __future__ import annotations

import click

from .. import __version__
from ._common import cli_errors, fail, load_config, output_path  # noqa: F401  (the shared helpers)
from .analyse import analyse
from .export import export
from .plot import movie, plot
from .run import config_cli, info, run
from .sweep import sweep_cli


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="mpfield")
def cli():
    """mpfield: multi-phase-field simulations of epithelial monolayers."""


for _cmd in (run, info, config_cli, analyse, export, plot, movie, sweep_cli):
    cli.add_command(_cmd)


def main(argv=None):
    """Entry point of the ``mpfield`` script."""
    cli.main(args=argv, prog_name="mpfield")
