"""``mpfield export``: wiring, default outputs and exit codes (the exported content is tested in
tests/io/test_export.py). Every refusal is one line on stderr, exit 2, and writes nothing."""

from __future__ import annotations

import csv

import pytest

from trajhelpers import invoke, write_synthetic


@pytest.fixture(scope="module")
def traj(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("export") / "run.h5", n_frames=4)


def _one_line_error(res, *words):
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("mpfield: error: ")
    for w in words:
        assert w in lines[0]


def test_default_outputs_beside_the_input(traj, tmp_path):
    src = tmp_path / "run.h5"
    src.write_bytes(traj.read_bytes())
    res = invoke("export", src, "--xdmf", "--cells")
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.cells.csv", "run.h5", "run.xdmf", "run.xdmf.h5"]
    with open(tmp_path / "run.cells.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 * 16 and all(r["shape_index"] for r in rows)     # the CLI passes the shape index
    _one_line_error(invoke("export", src, "--cells"), "exists", "--force")
    assert invoke("export", src, "--cells", "--force", "--frames", "-1").exit_code == 0
    with open(tmp_path / "run.cells.csv") as fh:
        assert sum(1 for _ in fh) == 1 + 16


def test_refusals_are_one_line_and_write_nothing(traj, tmp_path):
    nofields = write_synthetic(tmp_path / "nofields.h5", with_fields=False)
    before = sorted(p.name for p in tmp_path.iterdir())
    _one_line_error(invoke("export", traj), "--xdmf", "--cells")
    _one_line_error(invoke("export", traj, "--xdmf", "--cells", "-o", tmp_path / "a.csv"), "-o")
    _one_line_error(invoke("export", traj, "--xdmf", "-o", tmp_path / "a.xdmf", "--frames", "2:x"), "--frames", "allowed")
    _one_line_error(invoke("export", traj, "--cells", "-o", tmp_path / "a.csv", "--frames", "7"), "out of range")
    _one_line_error(invoke("export", nofields, "--xdmf", "-o", tmp_path / "a.xdmf"), "stores no fields")
    _one_line_error(invoke("export", traj, "--cells", "-o", tmp_path / "missing" / "a.csv"), "directory")
    _one_line_error(invoke("export", tmp_path / "none.h5", "--cells"), "none.h5")
    assert sorted(p.name for p in tmp_path.iterdir()) == before
