"""Checkpoints: round trip, atomic replacement with .prev, fallback, and the test pause hook."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from mpfield import SchemaError
from mpfield.io import checkpoint as C


def state(rng, step=5):
    """A state of 3 cells with boxes of different sides in a zero-padded buffer with headroom."""
    shape = np.array([[8, 8], [12, 8], [8, 16]])
    phi = np.zeros((3, 20, 18))
    for i, (sx, sy) in enumerate(shape):
        phi[i, :sx, :sy] = rng.random((sx, sy))
    return {"phi": phi, "shape": shape, "origin": rng.integers(-9, 9, (3, 2)),
            "pairs": np.array([[0, 1], [1, 2]]), "omega": rng.normal(size=2), "step": np.int64(step),
            "t": np.float64(step * 0.2), "rng": np.arange(6, dtype=np.uint64)}


def test_round_trip_is_exact(tmp_path, rng):
    out = tmp_path / "run.h5"
    st = state(rng)
    p = C.write_checkpoint(out, st, counts={"frames": 3, "pairs": 7}, config_text="[run]\nseed = 1\n",
                           attrs={"cpu_model": "x"})
    assert p == tmp_path / "run.ckpt.h5" and not C.temp_path(out).exists()
    ck = C.read_checkpoint(p)
    assert sorted(ck.state) == sorted(st)
    assert ck.state["phi"].shape == (3, 20, 18)            # the buffer as it is, headroom included
    for k, v in st.items():
        assert np.asarray(ck.state[k]).tobytes() == np.asarray(v).tobytes(), k
        assert np.asarray(ck.state[k]).dtype == np.asarray(v).dtype, k
    assert ck.counts == {"frames": 3, "pairs": 7}
    assert ck.config_text == "[run]\nseed = 1\n" and ck.attrs["cpu_model"] == "x"


def test_previous_is_kept_and_used_as_fallback(tmp_path, rng):
    out = tmp_path / "run.h5"
    C.write_checkpoint(out, state(rng, 5), counts={"frames": 1}, config_text="", attrs={})
    C.write_checkpoint(out, state(rng, 9), counts={"frames": 2}, config_text="", attrs={})
    assert int(C.read_checkpoint(C.previous_path(out)).state["step"]) == 5
    assert int(C.latest_checkpoint(out).state["step"]) == 9
    # a crash between the two renames leaves only .prev; a half-written temp file is ignored
    os.remove(C.checkpoint_path(out))
    C.temp_path(out).write_bytes(b"garbage")
    assert int(C.latest_checkpoint(out).state["step"]) == 5
    # a corrupt newest checkpoint falls back too
    C.checkpoint_path(out).write_bytes(b"garbage")
    assert int(C.latest_checkpoint(out).state["step"]) == 5
    with pytest.raises(SchemaError):
        C.read_checkpoint(C.checkpoint_path(out))
    C.remove_checkpoints(out)
    assert C.latest_checkpoint(out) is None


def test_pause_hook_holds_the_write_in_the_temp_file(tmp_path, rng, monkeypatch):
    """MPFIELD_TEST_PAUSE_IN_CHECKPOINT sleeps with the data in the temp file, before the rename."""
    out = tmp_path / "run.h5"
    C.write_checkpoint(out, state(rng, 1), counts={}, config_text="", attrs={})
    monkeypatch.setenv(C.PAUSE_ENV, "0.5")
    th = threading.Thread(target=C.write_checkpoint, args=(out, state(rng, 2)),
                          kwargs=dict(counts={}, config_text="", attrs={}))
    th.start()
    deadline = time.monotonic() + 5
    while not C.temp_path(out).exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert C.temp_path(out).exists()
    assert int(C.latest_checkpoint(out).state["step"]) == 1     # the old one is still in place
    th.join()
    assert int(C.latest_checkpoint(out).state["step"]) == 2


def test_schema_1_checkpoint_loads_without_shape(tmp_path, rng):
    """A checkpoint of schema 1 (square boxes, no shape) loads; its state has no shape, which
    Simulation.from_state reads as every box the size of its slice."""
    import h5py
    from mpfield.io import schema as S
    out = tmp_path / "run.h5"
    st = state(rng)
    st["phi"] = rng.random((3, 8, 8))
    del st["shape"]
    with h5py.File(C.checkpoint_path(out), "w") as f:        # the layout schema 1 wrote
        f.attrs[S.A_FORMAT] = S.CHECKPOINT_FORMAT
        f.attrs[S.A_SCHEMA] = 1
        f.attrs[S.A_CONFIG] = ""
        for k, v in st.items():
            f.create_dataset(k, data=v)
    ck = C.latest_checkpoint(out)
    assert ck is not None and "shape" not in ck.state
    assert ck.state["phi"].tobytes() == st["phi"].tobytes()
    with h5py.File(C.checkpoint_path(out), "r+") as f:      # schema 2 needs its shape
        f.attrs[S.A_SCHEMA] = 2
    with pytest.raises(SchemaError, match="unreadable"):
        C.read_checkpoint(C.checkpoint_path(out))
