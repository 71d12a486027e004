"""``mpfield movie`` and :mod:`mpfield.plotting.movie` (issue 4, items 4 and 5)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")
import imageio.v3 as iio  # noqa: E402

from mpfield.io.trajectory import open_trajectory  # noqa: E402
from mpfield.plotting.movie import frame_size, tissue_frame, write_movie  # noqa: E402
from trajhelpers import invoke, write_synthetic  # noqa: E402




def test_movie_gif_has_one_frame_per_field_frame(quick, tmp_path):
    out = tmp_path / "m.gif"
    r = invoke("movie", quick, "-o", out, "--fps", 5)
    assert r.exit_code == 0, r.output
    with open_trajectory(quick) as tr:
        n = len(tr.field_frames)
    frames = iio.imread(out, index=None)
    assert n == 11 and frames.shape[0] == n
    assert frames.shape[1] % 16 == 0 and frames.shape[2] % 16 == 0
    # the time stamp changes every frame, so no two frames are identical
    assert all(np.any(frames[k] != frames[k + 1]) for k in range(n - 1))


def test_movie_of_sparse_field_frames(tmp_path):
    p = write_synthetic(tmp_path / "run.h5", n_frames=7, fields_every=3)   # fields at frames 0, 3, 6
    out = tmp_path / "m.gif"
    r = invoke("movie", p, "-o", out, "--track", 0)
    assert r.exit_code == 0, r.output
    assert iio.imread(out, index=None).shape[0] == 3


def test_movie_every_keeps_the_last_frame_and_width_sets_size(tmp_path):
    p = write_synthetic(tmp_path / "run.h5", n_frames=7)               # fields at frames 0..6
    out = tmp_path / "m.gif"
    r = invoke("movie", p, "-o", out, "--every", 4, "--width", 320)
    assert r.exit_code == 0, r.output
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 3                                        # frames 0, 4 and the last, 6
    assert frames.shape[2] == 320
    r = invoke("movie", p, "-o", out, "--every", 0)
    assert r.exit_code == 2 and "--every" in r.stderr


def test_movie_mp4(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    p = write_synthetic(tmp_path / "run.h5", n_frames=3)
    r = invoke("movie", p)                                   # default: run.mp4 beside the input
    assert r.exit_code == 0, r.output
    out = tmp_path / "run.mp4"
    assert out.stat().st_size > 1000
    import imageio.v2 as iio2
    with iio2.get_reader(out) as rd:
        assert rd.count_frames() == 3


@pytest.mark.parametrize("fps", ["0", "-1", "nan", "inf", "1e9"])
def test_movie_bad_fps_exit_2_before_any_work(tmp_path, fps):
    """--fps outside (0, 1000] or not finite: click's usage error, exit 2, no traceback, nothing written."""
    p = write_synthetic(tmp_path / "run.h5", n_frames=2)
    r = invoke("movie", p, "-o", tmp_path / "m.gif", "--fps", fps)
    assert r.exit_code == 2 and "--fps" in r.stderr and "Traceback" not in r.output + r.stderr, r.output
    assert not (tmp_path / "m.gif").exists()


def test_movie_into_a_missing_directory_exit_2_one_line(tmp_path):
    p = write_synthetic(tmp_path / "run.h5", n_frames=2)
    r = invoke("movie", p, "-o", tmp_path / "nodir" / "m.gif")
    assert r.exit_code == 2 and r.stderr.strip() == f"mpfield: error: -o {tmp_path / 'nodir' / 'm.gif'}: directory " \
        f"{tmp_path / 'nodir'} does not exist", r.stderr


def test_movie_bad_suffix_exit_2(tmp_path):
    p = write_synthetic(tmp_path / "run.h5", n_frames=2)
    r = invoke("movie", p, "-o", tmp_path / "m.avi")
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1 and ".gif" in r.stderr


def test_tissue_frame_and_write_movie_api(tmp_path):
    p = write_synthetic(tmp_path / "run.h5", n_frames=2)
    with open_trajectory(p) as tr:
        im = tissue_frame(tr.fields(0), 60, 52, time=0.0)
    assert im.dtype == np.uint8 and im.shape == (*frame_size(60, 52)[::-1], 3)
    assert im.std() > 10
    seen = []
    assert write_movie(tmp_path / "a.gif", [im, 255 - im], fps=2, on_frame=seen.append) == 2
    assert seen == [1, 1]
    with pytest.raises(ValueError, match="not supported"):
        write_movie(tmp_path / "a.webm", [im])
    with pytest.raises(ValueError, match="no frames"):
        write_movie(tmp_path / "b.gif", [])


def test_movie_of_a_run_with_a_removal(tmp_path):
    """Every frame renders, the removed cell gone from the frame of its removal on; the caption with
    the count differs from before to after."""
    from mpfield.plotting.trajectory import highlights, movie_frames
    p = write_synthetic(tmp_path / "r.h5", n_frames=5, removed={5: 2})
    out = tmp_path / "m.gif"
    r = invoke("movie", p, "-o", out)
    assert r.exit_code == 0, r.output
    assert iio.imread(out, index=None).shape[0] == 5
    with open_trajectory(p) as tr:
        colours, track, caption = highlights(tr, 0)
        frames = list(movie_frames(tr, [1, 2], colours, track, caption, width=320))
    assert frames[0].shape == frames[1].shape and np.any(frames[0] != frames[1])
