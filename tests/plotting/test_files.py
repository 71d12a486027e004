"""plotting/_files.py: a figure or movie replaces its target only once it is written whole."""

import os

import pytest

from mpfield.plotting._files import replaced_when_done


def test_the_target_is_replaced_only_when_the_writer_finishes(tmp_path):
    out = tmp_path / "fig.png"
    out.write_bytes(b"old figure")
    with replaced_when_done(out) as tmp:
        assert tmp.parent == out.parent and tmp.suffix == ".png" and tmp != out
        tmp.write_bytes(b"new figure")
        assert out.read_bytes() == b"old figure"          # readers see the old file until the end
    assert out.read_bytes() == b"new figure"
    assert os.listdir(tmp_path) == ["fig.png"]


@pytest.mark.parametrize("exc", [RuntimeError("the drawing failed"), KeyboardInterrupt()])
def test_an_error_or_ctrl_c_leaves_the_old_file_and_no_temporary(tmp_path, exc):
    out = tmp_path / "movie.mp4"
    out.write_bytes(b"old movie")
    with pytest.raises(type(exc)):
        with replaced_when_done(out) as tmp:
            tmp.write_bytes(b"half a mov")
            raise exc
    assert out.read_bytes() == b"old movie"
    assert os.listdir(tmp_path) == ["movie.mp4"]


def test_a_movie_without_frames_leaves_no_file(tmp_path):
    from mpfield.plotting.movie import write_movie
    for name in ("m.mp4", "m.gif"):
        with pytest.raises(ValueError, match="no frames"):
            write_movie(tmp_path / name, iter([]), fps=5)
    assert os.listdir(tmp_path) == []
