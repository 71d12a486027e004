"""The downward rule (STYLE §1), checked on every module's AST, at two levels.

Top level: a module or package of mpfield imports only from strictly lower layers
(errors, signals, geometry < config, machine < engine < io < initial_state, analysis < runner, plotting
< sweep < cli < __init__, _entry (the script's entry point) < __main__).
Inside a sub-package the same rule holds between its own modules (``SUBLAYERS``): the engine's
kernels import nothing from mpfield but their own constants, and so on. The engine (everything
``Simulation`` needs) must not import h5py, click, tqdm or matplotlib.
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "mpfield"

# lower number = lower layer; a module may import only strictly lower layers
LAYERS = {
    "errors": 0, "signals": 0, "geometry": 0, "config": 1, "machine": 1, "engine": 2, "io": 3,
    "initial_state": 4, "analysis": 4, "runner": 5, "plotting": 5, "sweep": 6, "cli": 7, "__init__": 8,
    "_entry": 8, "__main__": 9,
}
# the same rule between the modules of one sub-package (missing packages: any order inside)
SUBLAYERS = {
    ("engine",): {"kernels": 0, "boxes": 1, "state": 1, "neighbours": 2, "energy": 3, "adhesion": 3,
                  "initial": 3, "integrator": 4, "simulation": 5, "warmup": 6, "__init__": 7},
    ("engine", "kernels"): {"__init__": 0, "boxmaps": 1, "boxmoves": 1, "chunks": 1, "fields": 2, "pairs": 1},
    ("cli",): {"_common": 0, "run": 1, "analyse": 1, "export": 1, "plot": 1, "sweep": 1, "__init__": 2, "__main__": 3},
    ("io",): {"schema": 0, "lock": 0, "compose": 0, "h5safe": 1, "sweep_layout": 1, "trajectory": 2, "writer": 2, "checkpoint": 2,
              "export": 3, "sweep_tables": 3, "__init__": 4},
    ("sweep",): {"spec": 0, "execute": 1, "summary": 1, "peak": 1, "__init__": 2},
    ("analysis",): {"_util": 0, "_shape_kernel": 0, "cells": 0, "fit": 1, "msd": 1, "neighbours": 1, "shape": 1,
                    "hexatic": 2, "report": 3, "seed_mean": 4, "__init__": 5},
    ("plotting",): {"_layout": 0, "_files": 0, "snapshot": 1, "series": 1, "sweep": 1, "movie": 2, "trajectory": 3, "__init__": 4},
}
ENGINE_ONLY_FROM = {"errors", "geometry", "config", "engine"}   # the engine reads no files and parses no arguments
HEAVY = {"h5py", "click", "tqdm", "matplotlib"}


def _parts(path: Path) -> tuple[str, ...]:
    return path.relative_to(PKG).with_suffix("").parts


def _imports(path: Path):
    """Absolute dotted parts of every import in ``path`` (relative imports resolved)."""
    tree = ast.parse(path.read_text())
    pkg_parts = ["mpfield", *_parts(path)[:-1]]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name.split(".")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg_parts[: len(pkg_parts) - node.level + 1]
                mod = base + (node.module.split(".") if node.module else [])
                if node.module is None:  # from . import x
                    for a in node.names:
                        yield mod + [a.name]
                else:
                    yield mod
            else:
                yield node.module.split(".")


MODULES = sorted(PKG.rglob("*.py"))


def test_every_module_and_package_has_a_layer():
    for path in MODULES:
        parts = _parts(path)
        assert parts[0] in LAYERS, f"{path.relative_to(PKG)}: '{parts[0]}' has no layer in tests/test_layers.py"
        for depth in range(1, len(parts)):
            table = SUBLAYERS.get(parts[:depth])
            if table is not None:
                assert parts[depth] in table, (f"{path.relative_to(PKG)}: '{parts[depth]}' has no layer in "
                                               f"SUBLAYERS[{parts[:depth]}] of tests/test_layers.py")


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_imports_point_down(path):
    me = _parts(path)
    for parts in _imports(path):
        if parts[0] != "mpfield" or len(parts) == 1:
            if me[0] == "engine":
                assert parts[0] not in HEAVY, f"engine module {path.name} imports {parts[0]}"
            continue
        other = tuple(parts[1:])
        if other[0] == "__version__":
            continue
        assert other[0] in LAYERS, f"{path.relative_to(PKG)} imports unknown mpfield.{other[0]}"
        if me[0] == "engine":
            assert other[0] in ENGINE_ONLY_FROM, (
                f"{path.relative_to(PKG)} imports mpfield.{'.'.join(other)}: the engine imports only "
                f"from {sorted(ENGINE_ONLY_FROM)}")
        if me[:3] == ("engine", "kernels") or me[:2] == ("engine", "kernels"):
            assert other[:2] == ("engine", "kernels"), (
                f"{path.relative_to(PKG)} imports mpfield.{'.'.join(other)}: kernels import nothing from mpfield")
        if me[0] in ("__init__", "__main__"):
            continue
        if other[0] != me[0]:
            assert LAYERS[other[0]] < LAYERS[me[0]], (
                f"{path.relative_to(PKG)} (layer {LAYERS[me[0]]}) imports mpfield.{other[0]} "
                f"(layer {LAYERS[other[0]]}): imports must point to lower layers")
            continue
        # inside one package: the table of the deepest sub-package holding both decides
        common = 0
        while common < min(len(me), len(other)) - 1 and me[common] == other[common]:
            common += 1
        table = SUBLAYERS.get(me[:common])
        if table is None or common >= len(other):
            continue
        a, b = me[common], other[common]
        if a == b or a not in table or b not in table or a == "__init__":
            continue   # a package's __init__ re-exports its modules
        assert table[b] < table[a], (
            f"{path.relative_to(PKG)} imports mpfield.{'.'.join(other)}: inside mpfield.{'.'.join(me[:common])}, "
            f"'{a}' (layer {table[a]}) may import only lower layers, not '{b}' (layer {table[b]})")


def test_the_rule_catches_an_upward_import(tmp_path, monkeypatch):
    """The checker itself: an engine module importing the output layer, a kernel importing the engine."""
    fake = tmp_path / "mpfield"
    (fake / "engine" / "kernels").mkdir(parents=True)
    (fake / "engine" / "energy.py").write_text("from ..io import trajectory\n")
    (fake / "engine" / "kernels" / "fields.py").write_text("from .. import boxes\n")
    (fake / "engine" / "boxes.py").write_text("from .integrator import Stepper\n")
    (fake / "engine" / "integrator.py").write_text("from .boxes import origin_for_centre\n")
    monkeypatch.setitem(globals(), "PKG", fake)
    for name in ("engine/energy.py", "engine/kernels/fields.py", "engine/boxes.py"):
        with pytest.raises(AssertionError):
            test_imports_point_down(fake / name)
    test_imports_point_down(fake / "engine" / "integrator.py")   # a downward import passes
