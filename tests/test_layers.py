"""The downward rule (STYLE §1): a module imports only from lower layers of mpfield.

Walks every module's AST; an import of an mpfield module at the same or a higher layer fails.
The core (everything below ``io``) must also not import h5py, click, tqdm or matplotlib.
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "mpfield"

# lower number = lower layer; a module may import only strictly lower layers
LAYERS = {
    "errors": 0, "signals": 0, "config": 1, "kernels": 1, "boxes": 2, "state": 2, "neighbours": 3,
    "energy": 4, "adhesion": 4, "initial": 4, "observables": 4, "integrator": 5,
    "simulation": 6, "io": 7, "simulate": 8, "analysis": 8, "plotting": 9, "sweep": 9, "cli_analysis": 9, "cli": 10,
    "__init__": 11, "__main__": 11,
}
CORE_MAX = 6
HEAVY = {"h5py", "click", "tqdm", "matplotlib"}


def _top(modpath: Path) -> str:
    rel = modpath.relative_to(PKG)
    return rel.parts[0].removesuffix(".py")


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    pkg_parts = path.relative_to(PKG.parent).with_suffix("").parts[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name.split(".")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(pkg_parts[: len(pkg_parts) - node.level + 1])
                mod = base + (node.module.split(".") if node.module else [])
                if node.module is None:  # from . import x
                    for a in node.names:
                        yield mod + [a.name]
                else:
                    yield mod
            else:
                yield node.module.split(".")


MODULES = sorted(p for p in PKG.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_imports_point_down(path):
    me = _top(path)
    if me not in LAYERS:
        pytest.fail(f"{path.relative_to(PKG)}: module '{me}' has no layer in tests/test_layers.py")
    for parts in _imports(path):
        if parts[0] == "mpfield" and len(parts) > 1:
            other = parts[1]
            if other == me:
                continue  # inside one package/module
            if not ((PKG / other).is_dir() or (PKG / f"{other}.py").exists()):
                assert other == "__version__", f"{path.name} imports mpfield.{other}, not a module"
                continue  # the version string of the package
            assert other in LAYERS, f"{path.name} imports unknown mpfield module {other}"
            if me in ("__init__", "__main__"):
                continue
            assert LAYERS[other] < LAYERS[me], (
                f"{path.relative_to(PKG)} (layer {LAYERS[me]}) imports mpfield.{other} "
                f"(layer {LAYERS[other]}): imports must point to lower layers")
        if LAYERS[me] <= CORE_MAX:
            assert parts[0] not in HEAVY, f"core module {path.name} imports {parts[0]}"
