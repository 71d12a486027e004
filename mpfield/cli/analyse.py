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
    _write_text(Path(path), lambda fh: _csv_rows(analysis, fh))


def _csv_rows(a, fh) -> None:
    w = csv.writer(fh)
    w.writerow(CSV_COLUMNS)
    for *row, alive, removal in zip(a.t, a.msd, a.msd_window, a.mean_dn, a.psi6, a.shape_index, a.n_alive,
                                    a.mean_dn_removal):
        w.writerow([repr(float(x)) for x in row] + [str(int(alive)), repr(float(removal))])


def default_json_path(out: Path) -> Path:
    """``out.h5`` -> ``out.analysis.json`` beside it."""
    return out.with_suffix(".analysis.json")


HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def is_hdf5(path: Path) -> bool:
    """True if ``path`` holds the HDF5 signature where HDF5 puts it (offset 0, 512, 1024, 2048, ...)."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            offset = 0
            while offset + 8 <= size and offset <= 1 << 20:
                fh.seek(offset)
                if fh.read(8) == HDF5_SIGNATURE:
                    return True
                offset = 512 if offset == 0 else 2 * offset
    except OSError:
        return False
    return False


def is_analyse_output(path: Path, option: str) -> bool:
    """True if ``path`` is what ``mpfield analyse`` writes for ``option``: its JSON summary, or its CSV
    time series (the header line of :data:`CSV_COLUMNS`)."""
    try:
        with open(path, encoding="utf-8") as fh:
            if option == "--csv":          # also the shorter header of versions before the shape columns
                return fh.readline().strip() in (",".join(CSV_COLUMNS), ",".join(CSV_COLUMNS[:5]))
            d = json.loads(fh.read(1 << 22))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(d, dict) and {"run_state", "n_frames", "T", "n_cells"} <= d.keys()


def check_outputs(path: Path, outputs, force: bool) -> None:
    """One line and exit 2 before any work unless every (path, option) of ``outputs`` may be written: never
    the input, an HDF5 file (a trajectory, a checkpoint) or both options on one file; an existing file
    only if it is an earlier output of analyse, or with ``force``."""
    seen = set()
    for p, opt in outputs:
        rp = p.resolve()
        if p.exists() and rp == path.resolve():
            fail(f"{opt} {p} is the input trajectory: analyse writes text, give the output another name", 2)
        if rp in seen:
            fail(f"--json and --csv name the same file {p}: give them two names", 2)
        seen.add(rp)
        if p.is_file():
            if is_hdf5(p):
                fail(f"{opt} {p} is an HDF5 file (a trajectory or a checkpoint?): analyse would replace it with "
                     f"text; give the output another name", 2)
            if not force and not is_analyse_output(p, opt):
                fail(f"{opt} {p} exists and is not an earlier output of mpfield analyse; use --force to "
                     f"overwrite it", 2)
        check_writable(p, opt)


def _write_text(path: Path, write) -> None:
    """``write(file)`` into a temporary file beside ``path``, then rename it over ``path``: a crash or
    Ctrl-C leaves the old file or the new one, never half of one."""
    import os
    import tempfile
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent if str(path.parent) else ".")
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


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
@click.option("--force", is_flag=True,
              help="overwrite a --json / --csv file that is not an earlier output of analyse (never the input "
                   "or any HDF5 file)")
@cli_errors
def analyse(path, json_path, csv_path, fit_range, window, drift, q_threshold, force):
    """MSD, D_diff, power-law fit, neighbour changes, hexatic order and cell shape index of a trajectory."""
    from ..io.trajectory import open_trajectory
    if fit_range and not fit_range[1] > fit_range[0]:
        fail(f"--fit-range {fit_range[0]:g} {fit_range[1]:g}: need T0 < T1", 2)
    if not math.isfinite(q_threshold):
        fail(f"--q-threshold {q_threshold}: need a finite number", 2)
    check_outputs(path, [(p, opt) for p, opt in ((json_path or default_json_path(path), "--json"),
                                                 (csv_path, "--csv")) if p is not None], force)
    with open_trajectory(path) as tr:
        if tr.n_frames == 0:                # input with nothing in it, like export and plot: exit 2
            fail(f"{path}: no frames written yet (run {tr.status if tr.run_state == 'failed' else tr.run_state}), "
                 f"nothing to analyse", 2)
        try:
            a = _analyse(tr, fit_range=fit_range or None, window=window, drift=drift, q_threshold=q_threshold)
        except ValueError as e:
            fail(e, 1)
    summary = a.summary()
    json_path = json_path or default_json_path(path)
    text = json.dumps(summary, indent=2, allow_nan=False) + "\n"
    _write_text(json_path, lambda fh: fh.write(text))
    if csv_path is not None:
        write_csv(a, csv_path)
    click.echo(format_table(summary))
    click.echo(f"wrote {json_path}" + (f" and {csv_path}" if csv_path else ""), err=True)
