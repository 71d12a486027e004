"""Trajectories of both box modes and of the previous schema through the reading commands:
``mpfield info``, ``analyse``, ``plot``, ``movie`` and :func:`mpfield.open_trajectory`.

A file of schema 1 (square boxes, no ``fields/shape``; made by :func:`runhelpers.to_schema1` from
a copy of the session's quickstart trajectory, whose boxes are fixed at 32) gives the same output
as the schema 2 file it came from; a run with adaptive boxes that resize shows its box sizes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mpfield import Config, open_trajectory, runner
from mpfield.io import schema as S

from runhelpers import auto, to_schema1
from trajhelpers import invoke, same_plot_and_movie, schema_pair


@pytest.fixture(scope="module")
def both(quick, tmp_path_factory):
    """(schema 2 file, schema 1 file) of the same run, with the same file name in two directories."""
    return schema_pair(quick, tmp_path_factory, to_schema1, "v2", "v1")


@pytest.fixture(scope="module")
def auto_file(tmp_path_factory):
    """A short run with adaptive boxes: 32 x 32 at t = 0, 36 x 32 from step 56 on."""
    out = tmp_path_factory.mktemp("auto") / "auto.h5"
    runner.run(Config.from_dict(auto()), out)
    return out


def _info_lines(path):
    r = invoke("info", path)
    assert r.exit_code == 0, r.output
    return r.stdout.splitlines()


def test_info_shows_the_box_mode(both, auto_file):
    new, old = both
    lines = _info_lines(auto_file)
    assert "boxes:       auto, 36 x 32 sites at frame 20 (the last with fields)" in lines
    with open_trajectory(auto_file) as tr:
        assert np.all(tr.box_shapes(0) == 32) and np.all(tr.box_shapes(20) == [36, 32])
    a, b = _info_lines(new), _info_lines(old)
    assert "boxes:       fixed 32 x 32" in a and "boxes:       fixed 32 x 32" in b
    assert f"schema:      {S.SCHEMA_VERSION}" in a and "schema:      1" in b
    # the rest is the same, line by line, but for the file's path
    same = [(x, y) for x, y in zip(a, b) if not x.startswith(("file:", "schema:", "extrusions:"))]
    assert "extrusions:  0" in a and "extrusions:  none recorded (schema 1 file)" in b
    assert len(a) == len(b) and all(x == y for x, y in same)


def test_schema_1_file_reads_like_schema_2(both):
    new, old = both
    with open_trajectory(new) as a, open_trajectory(old) as b:
        assert (a.schema_version, b.schema_version) == (S.SCHEMA_VERSION, 1)
        assert b.box_size == 32 and not b.box_auto
        np.testing.assert_array_equal(a.field_frames, b.field_frames)
        for k in b.field_frames:
            np.testing.assert_array_equal(b.box_shapes(k), np.full((b.n_cells, 2), 32))
            np.testing.assert_array_equal(a.fields(k), b.fields(k))
            for x, y in zip(a.box_fields(k), b.box_fields(k)):
                np.testing.assert_array_equal(x, y)


def test_analyse_of_a_schema_1_file(both, tmp_path):
    new, old = both
    out = []
    for p in (new, old):
        js = tmp_path / f"{p.parent.name}.json"
        r = invoke("analyse", p, "--json", js)
        assert r.exit_code == 0, r.output
        out.append(json.loads(js.read_text()))
    a, b = out
    assert (a.pop("schema_version"), b.pop("schema_version")) == (S.SCHEMA_VERSION, 1)
    assert a.pop("input") != b.pop("input")
    assert a == b


def test_plot_and_movie_of_a_schema_1_file(both, tmp_path):
    pytest.importorskip("matplotlib")
    movies = same_plot_and_movie(both, tmp_path)
    assert movies[0].shape[0] == 3                     # field frames 0, 5 and the last, 10


def test_plot_and_movie_of_resizing_boxes(auto_file, tmp_path):
    """Frames before and after the resize draw (one movie frame per chosen field frame, each
    different: the cells move and the time stamp changes) and the snapshot is not blank."""
    pytest.importorskip("matplotlib")
    import imageio.v3 as iio
    gif = tmp_path / "a.gif"
    r = invoke("movie", auto_file, "-o", gif, "--every", 10, "--track", 0)
    assert r.exit_code == 0, r.output
    frames = iio.imread(gif, index=None)
    assert frames.shape[0] == 3                         # field frames 0, 10, 20: 32 x 32, then 36 x 32
    assert all(np.any(frames[k] != frames[k + 1]) for k in range(2))
    r = invoke("plot", auto_file, "-o", tmp_path / "a.png")
    assert r.exit_code == 0, r.output
    assert iio.imread(tmp_path / "a.png").std() > 20
