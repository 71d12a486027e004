"""Observables of a tissue from which cells were removed (extruded): living cells only, neighbour
changes caused by a removal counted apart; files without removals (or without the datasets) unchanged."""

from __future__ import annotations

import json
import types

import numpy as np
import pytest

from mpfield import open_trajectory
from mpfield.analysis import analyse, d_diff, hexatic, msd, neighbour_changes, removal_changes, summarise

from trajhelpers import write_synthetic

# 4 cells, 2 frames: cell 2 is removed between them; 0 and 3 close the gap (a new contact)
OFFSETS = [0, 4, 6]
PAIRS = [(0, 1), (0, 2), (1, 2), (2, 3), (0, 1), (0, 3)]
ALIVE = [[1, 1, 1, 1], [1, 1, 0, 1]]


def test_a_removal_is_not_a_neighbour_change_but_is_counted_apart():
    plain = neighbour_changes(OFFSETS, PAIRS, 4)
    assert plain[1].tolist() == [2, 1, 3, 2]                 # as if 2 had merely lost its contacts
    dn = neighbour_changes(OFFSETS, PAIRS, 4, alive=ALIVE)
    assert dn[0].tolist() == [0, 0, 0, 0]
    assert dn[1].tolist() == [1, 0, 0, 1]                    # only the new contact (0, 3)
    lost = removal_changes(OFFSETS, PAIRS, 4, ALIVE)
    assert lost[1].tolist() == [1, 1, 3, 1]                  # each lost its neighbour 2 (and 2 its three)
    assert np.array_equal(dn + lost, plain)                  # nothing else changed
    # a contact broken between two living cells stays a neighbour change
    dn = neighbour_changes([0, 2, 3], [(0, 1), (1, 3), (0, 1)], 4, alive=ALIVE)
    assert dn[1].tolist() == [0, 1, 0, 1]
    with pytest.raises(ValueError, match="names a removed cell"):
        neighbour_changes([0, 1, 2], [(0, 1), (1, 2)], 4, alive=ALIVE)


def test_hexatic_over_living_cells():
    rng = np.random.default_rng(3)
    com = rng.uniform(0, 20, (2, 4, 2))
    com[1, 2] = np.nan                                       # the removed cell has no centre
    with pytest.raises(ValueError, match="NaN"):
        hexatic(com, OFFSETS, PAIRS, 20, 20)
    res = hexatic(com, OFFSETS, PAIRS, 20, 20, alive=ALIVE)
    full = hexatic(np.nan_to_num(com[:1]), OFFSETS[:2], PAIRS[:4], 20, 20)
    assert res.order[0] == pytest.approx(full.order[0], abs=1e-15)
    # frame 1 over cells 0, 1, 3 alone (re-indexed), the removed cell's psi6 = 0
    sub = hexatic(com[1:, [0, 1, 3]], [0, 2], [(0, 1), (0, 2)], 20, 20)
    assert res.order[1] == pytest.approx(sub.order[0], abs=1e-15)
    assert res.psi6[1, 2] == 0


@pytest.fixture(scope="module")
def removed_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("removed")
    return write_synthetic(d / "r.h5", n_frames=8, removed={5: 3, 11: 6})


def test_analyse_uses_the_cells_alive_at_the_end(removed_file):
    with open_trajectory(removed_file) as tr:
        a = analyse(tr, n_boot=0)
        t, com, alive = tr.time, tr.com, tr.alive
        g = tr.neighbour_graph
        keep = alive[-1]
        assert keep.sum() == 14
        np.testing.assert_array_equal(a.msd, msd(com[:, keep]))
        assert a.D_diff == d_diff(t - t[0], msd(com[:, keep]))
        dn = neighbour_changes(g.offsets, g.pairs, 16, alive)
        lost = removal_changes(g.offsets, g.pairs, 16, alive)
        np.testing.assert_allclose(a.mean_dn, [dn[k][alive[k]].mean() for k in range(8)], rtol=1e-15)
        np.testing.assert_allclose(a.mean_dn_removal, [lost[k][alive[k]].mean() for k in range(8)], rtol=1e-15)
        assert a.mean_dn_removal[-1] > 0 and a.n_alive.tolist() == [16] * 3 + [15] * 3 + [14] * 2
        np.testing.assert_allclose(a.psi6, hexatic(com, g.offsets, g.pairs, tr.Lx, tr.Ly, alive).order)
        s = a.summary()
    assert s["n_cells"] == 16 and s["n_cells_alive"] == 14 and s["n_cells_msd"] == 14
    assert s["n_extruded"] == 2 and [e["cell"] for e in s["extrusions"]] == [5, 11]
    assert [e["t"] for e in s["extrusions"]] == [30.0, 60.0] and s["extrusions"][0]["neighbours"]
    assert s["final_mean_dN_removal"] == a.mean_dn_removal[-1]
    assert all(np.isfinite(x) for x in (s["D_diff"], s["fit"]["beta"], s["final_mean_dN"], s["final_psi6"]))
    json.dumps(s, allow_nan=False)


def test_a_file_of_schema_2_is_analysed_as_before(tmp_path):
    """Without the alive and events datasets every cell is alive: the same numbers as the file they
    were dropped from, and as an object without those attributes at all."""
    import h5py
    p = write_synthetic(tmp_path / "a.h5", n_frames=6)
    with open_trajectory(p) as tr:
        s3 = summarise(tr)
        plain = types.SimpleNamespace(**{k: getattr(tr, k) for k in (
            "n_frames", "time", "com", "offsets", "pairs", "n_cells", "Lx", "Ly", "config_text", "attrs",
            "run_state", "config")})
        s_obj = analyse(plain).summary()
    with h5py.File(p, "r+") as f:
        del f["alive"], f["events"]
        f.attrs["schema_version"] = 2
    with open_trajectory(p) as tr:
        s2 = summarise(tr)
    assert s2["schema_version"] == 2 and s3["schema_version"] == 3
    for s in (s2, s_obj):
        for k in s3:
            # the plain object has no stored fields, so no shape index (the shape entries say why)
            if k not in ("schema_version", "input") and not (s is s_obj and k.startswith("shape_index")):
                assert s[k] == s3[k], k
    assert s3["n_extruded"] == 0 and s3["extrusions"] == [] and s3["final_mean_dN_removal"] == 0.0
    assert s3["n_cells_msd"] == s3["n_cells_alive"] == 16


def test_no_cell_left():
    """Every cell removed by the last frame: no MSD and no fit (said so), the rest still computed."""
    n = 3
    com = np.zeros((n, 2, 2))
    com[1:] = np.nan
    tr = types.SimpleNamespace(n_frames=n, time=np.arange(n) * 1.0, com=com, offsets=np.zeros(n + 1, int),
                               pairs=np.zeros((0, 2), int), n_cells=2, Lx=10, Ly=10, config_text="", attrs={},
                               run_state="complete", alive=np.array([[1, 1], [0, 0], [0, 0]], bool))
    a = analyse(tr, n_boot=0)
    s = a.summary()
    assert s["D_diff"] is None and s["fit"] is None and "no cell is alive" in s["fit_error"]
    assert s["n_cells_alive"] == 0 and s["final_psi6"] == 0.0
