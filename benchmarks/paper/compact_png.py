"""Rewrite report PNGs as palette images so docs/figures stays under its 10 MB budget
(tests/test_reproduction_doc.py). Matplotlib writes 24-bit RGBA; our figures hold a few dozen flat
colours and anti-aliased edges, which a 128-colour palette without dithering keeps visually identical
at about a third of the size (docs/figures/fluid_s15_6x6_extrude.png: 405 kB -> 118 kB).

    python -m benchmarks.paper.compact_png docs/figures/a.png [docs/figures/b.png ...] [--colors 128]

Each file is rewritten in place only when the palette version is smaller; prints old and new sizes.
Uses Pillow, which matplotlib already depends on."""

import argparse
import os
import sys


def compact_png(path, colors=128):
    """Rewrite ``path`` as a ``colors``-entry palette PNG if that is smaller; return (old, new) bytes."""
    from PIL import Image

    old = os.path.getsize(path)
    with Image.open(path) as im:
        if im.mode == "P":
            return old, old
        rgb = im.convert("RGB")
    pal = rgb.quantize(colors=colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    tmp = path + ".tmp.png"
    pal.save(tmp, optimize=True)
    new = os.path.getsize(tmp)
    if new < old:
        os.replace(tmp, path)
        return old, new
    os.remove(tmp)
    return old, old


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="+")
    p.add_argument("--colors", type=int, default=128)
    a = p.parse_args(argv)
    if not 2 <= a.colors <= 256:
        p.error(f"--colors must be in 2..256, got {a.colors}")
    for path in a.paths:
        if not path.endswith(".png") or not os.path.isfile(path):
            print(f"error: {path}: not a PNG file", file=sys.stderr)
            return 2
        old, new = compact_png(path, a.colors)
        print(f"{path}: {old} -> {new} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
