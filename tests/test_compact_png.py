"""benchmarks/paper/compact_png.py: report PNGs rewritten as palette images keep their pixels (within the
palette's rounding) and shrink; palette files and bad paths are left alone."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from PIL import Image  # noqa: E402

from benchmarks.paper import compact_png as cp  # noqa: E402


def _figure(path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 3), dpi=100)
    t = np.linspace(0, 6, 200)
    for k, c in enumerate(["C0", "C1", "C3"]):
        ax.plot(t, np.sin(t + k), color=c)
        ax.fill_between(t, np.sin(t + k) - 0.1, np.sin(t + k) + 0.1, color=c, alpha=0.3)
    ax.set_title("sin")
    fig.savefig(path)
    plt.close(fig)


def test_palette_png_is_smaller_and_looks_the_same(tmp_path):
    p = tmp_path / "a.png"
    _figure(p)
    before = np.asarray(Image.open(p).convert("RGB"), dtype=int)
    old, new = cp.compact_png(str(p))
    assert new < old and p.stat().st_size == new
    with Image.open(p) as im:
        assert im.mode == "P"
        after = np.asarray(im.convert("RGB"), dtype=int)
    assert after.shape == before.shape
    diff = np.abs(after - before).max(axis=2)
    assert np.mean(diff) < 2.0                     # the flat colours (most pixels) are exact or nearly
    assert np.mean(diff > 24) < 0.01               # at most 1 % of pixels (edges) visibly shifted


def test_a_palette_png_is_left_alone(tmp_path):
    p = tmp_path / "a.png"
    _figure(p)
    cp.compact_png(str(p))
    data = p.read_bytes()
    assert cp.compact_png(str(p)) == (len(data), len(data))
    assert p.read_bytes() == data


def test_bad_input_is_answered(tmp_path, capsys):
    assert cp.main([str(tmp_path / "missing.png")]) == 2
    assert "not a PNG file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cp.main([str(tmp_path / "x.png"), "--colors", "1"])
    assert e.value.code == 2
