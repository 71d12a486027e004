"""``mpfield analyse``: the click command over :func:`mpfield.analysis.report.analyse` (STYLE H10).

Registered on the ``mpfield`` group in :mod:`mpfield.cli`; wrapped with
``cli_errors`` (SchemaError / missing file -> one line, exit 2). It lives outside
``mpfield/analysis/`` because that package is plain NumPy (no click, no I/O).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import click

from ._common import check_writable, cli_errors, fail

from ..analysis.report import CSV_COLUMNS, Q_THRESHOLD, analyse as _analyse, format_table




def write_csv(analysis, path) -> None:
    """The time series ``t, msd, msd_window, mean_dN, psi6, shape_index, n_alive, mean_dN_removal`` of
    an Analysis, one row per frame (``shape_index``: the mean q over cells, ``nan`` at frames without
    stored fields; ``n_alive`` an integer)."""
    a = analysis
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for *row, alive, removal in zip(a.t, a.msd, a.msd_window, a.mean_dn, a.psi6, a.shape_index, a.n_alive,
                                        a.mean_dn_removal):
            w.writerow([repr(float(x)) for x in row] + [str(int(alive)), repr(float(removal))])


def default_json_path(out: Path) -> Path:
    """``out.h5`` -> ``out.analysis.json`` beside it."""
    return out.with_suffix(".analysis.json")


@click.command()
@click.argument("path", metavar="OUT.h5", type=click.Path(path_type=Path))
@click.option("--json", "json_path", type=click.Path(path_type=Path),
              help="JSON summary (default: <OUT>.analysis.json beside the input)")
@click.option("--csv", "csv_path", type=click.Path(path_type=Path),
              help="also write the time series t, msd, msd_window, mean_dN, psi6, shape_index, n_alive, "
                   "mean_dN_removal as CSV")
@click.option("--fit-range", nargs=2, type=float, metavar="T0 T1",
              help="times of the power-law fit (default: every frame but the first)")
@click.option("--window", is_flag=True,
              help="fit the time-averaged MSD over all time origins instead of the MSD from t = 0")
@click.option("--subtract-drift", "--no-drift", "drift", is_flag=True,
              help="remove the tissue's centre-of-mass motion before the MSD (the paper does not)")
@click.option("--q-threshold", type=float, default=Q_THRESHOLD, show_default=True, metavar="Q",
              help="shape index: report the fraction of cells with q = P/sqrt(A) above Q")
@cli_errors
def analyse(path, json_path, csv_path, fit_range, window, drift, q_threshold):
    """MSD, D_diff, power-law fit, neighbour changes, hexatic order and cell shape index of a trajectory."""
    from ..io.trajectory import open_trajectory
    if fit_range and not fit_range[1] > fit_range[0]:
        fail(f"--fit-range {fit_range[0]:g} {fit_range[1]:g}: need T0 < T1", 2)
    if not math.isfinite(q_threshold):
        fail(f"--q-threshold {q_threshold}: need a finite number", 2)
    for p, opt in ((json_path or default_json_path(path), "--json"), (csv_path, "--csv")):
        if p is not None:
            check_writable(p, opt)
    with open_trajectory(path) as tr:
        try:
            a = _analyse(tr, fit_range=fit_range or None, window=window, drift=drift, q_threshold=q_threshold)
        except ValueError as e:
            fail(e, 1)
    summary = a.summary()
    json_path = json_path or default_json_path(path)
    json_path.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    if csv_path is not None:
        write_csv(a, csv_path)
    click.echo(format_table(summary))
    click.echo(f"wrote {json_path}" + (f" and {csv_path}" if csv_path else ""), err=True)
