"""check_array, and the analysis layer's import contract (plain NumPy, no engine, h5py, matplotlib)."""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mpfield.analysis import check_array

ANALYSIS = Path(__file__).resolve().parents[2] / "mpfield" / "analysis"


def test_check_array_passes_and_converts():
    a = check_array([[1, 2]], shape=(None, 2), dtype=np.float64, name="x")
    assert a.dtype == np.float64 and a.shape == (1, 2)
    b = np.zeros((3, 2))
    assert check_array(b, ndim=2, dtype=np.float64) is b                  # no copy when not needed


def test_check_array_messages():
    with pytest.raises(ValueError, match=r"com must have shape \(\*, \*, 2\), got shape \(4, 3, 3\)"):
        check_array(np.zeros((4, 3, 3)), shape=(None, None, 2), name="com")
    with pytest.raises(ValueError, match=r"t must have 1 dimension\(s\), got shape \(2, 2\)"):
        check_array(np.zeros((2, 2)), ndim=1, name="t")
    with pytest.raises(ValueError, match=r"must have shape \(5,\)"):
        check_array(np.zeros(4), shape=(5,), name="m")
    with pytest.raises(TypeError, match="integer"):
        check_array([0.5], dtype=np.int64, name="pairs")
    with pytest.raises(TypeError, match="real"):
        check_array([1j], dtype=np.float64, name="t")
    with pytest.raises(ValueError, match="NaN"):
        check_array([np.inf], dtype=np.float64, finite=True)


def test_analysis_imports_only_numpy_and_itself():
    allowed = {"numpy", "math", "dataclasses", "typing", "__future__",
               "hashlib"}   # report.py: sha256 of the config text in the summary (stdlib)
    for path in sorted(ANALYSIS.glob("*.py")):
        # the shape index's marching-squares kernel is numba; shape.py imports it on first use only
        allowed_here = allowed | {"numba"} if path.name == "_shape_kernel.py" else allowed
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level > 0:                                      # from . / from .x: ours
                    assert node.level == 1, f"{path.name}: import above mpfield.analysis"
                    continue
                names = [node.module]
            else:
                continue
            for name in names:
                assert name.split(".")[0] in allowed_here, f"{path.name} imports {name}"


def test_importing_analysis_loads_no_engine_h5py_or_matplotlib():
    code = ("import sys, mpfield.analysis; "
            "print(' '.join(m for m in sys.modules if m.split('.')[0] in "
            "('h5py', 'matplotlib', 'numba', 'scipy') or m.startswith(('mpfield.engine', 'mpfield.io'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=ANALYSIS.parents[1])
    assert out.stdout.strip() == ""
