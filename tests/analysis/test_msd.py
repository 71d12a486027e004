"""MSD (both origins), drift subtraction and D_diff on trajectories with known answers."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpfield.analysis import MSD, d_diff, msd


def msd_window_reference(com):
    """O(F²) loop over lags: the window MSD straight from its definition (freud's mode='window')."""
    n_frames = com.shape[0]
    out = np.zeros(n_frames)
    for m in range(1, n_frames):
        out[m] = np.mean(np.sum((com[m:] - com[:-m]) ** 2, axis=-1))
    return out


def ballistic(n_frames=50, n_cells=7, v=0.3, dt=2.0, seed=1):
    rng = np.random.default_rng(seed)
    t = dt * np.arange(n_frames)
    angle = rng.uniform(0, 2 * np.pi, n_cells)
    vel = v * np.stack([np.cos(angle), np.sin(angle)], axis=1)       # same speed, any direction
    com = rng.uniform(0, 100, (1, n_cells, 2)) + t[:, None, None] * vel
    return t, com, v


@pytest.mark.parametrize("origin", ["first", "window"])
def test_ballistic_msd_is_v2t2(origin):
    t, com, v = ballistic()
    # float64 round-off only: positions ~100, displacements ~30 -> relative error ~1e-14
    np.testing.assert_allclose(msd(com, origin=origin), v**2 * t**2, rtol=1e-11, atol=1e-11)


def test_ballistic_d_diff():
    t, com, v = ballistic()
    T = t[-1]
    assert d_diff(t, msd(com)) == pytest.approx(v**2 * T / 4, rel=1e-12)


def test_diffusive_random_walk_has_msd_4Dt():
    rng = np.random.default_rng(20240101)
    D, dt, n_frames, n_cells = 0.25, 0.5, 41, 2500
    steps = rng.normal(scale=np.sqrt(2 * D * dt), size=(n_frames - 1, n_cells, 2))
    com = np.concatenate([np.zeros((1, n_cells, 2)), np.cumsum(steps, axis=0)]) + 7.0
    t = dt * np.arange(n_frames)
    # |r(t) - r(0)|² / (2Dt) is chi-square with 2 dof, so MSD(t) over N independent walkers has
    # relative standard deviation 1/sqrt(N) = 0.02 at every t; 5 sigma -> rtol 0.1.
    tol = 5 / np.sqrt(n_cells)
    np.testing.assert_allclose(msd(com)[1:], 4 * D * t[1:], rtol=tol)
    assert d_diff(t, msd(com)) == pytest.approx(D, rel=tol)
    # the window average only reduces the scatter, so the same tolerance holds
    np.testing.assert_allclose(msd(com, origin="window")[1:], 4 * D * t[1:], rtol=tol)


@settings(max_examples=25, deadline=None)
@given(n_frames=st.integers(1, 40), n_cells=st.integers(1, 6), offset=st.sampled_from([0.0, 1e4]),
       seed=st.integers(0, 2**31))
def test_window_matches_definition(n_frames, n_cells, offset, seed):
    rng = np.random.default_rng(seed)
    com = offset + np.cumsum(rng.normal(size=(n_frames, n_cells, 2)), axis=0)
    ref = msd_window_reference(com)
    # FFT round-off relative to the per-cell spread of positions (we subtract each cell's mean
    # first, so the 1e4 offset does not enter): ~1e-16 * F * var(r) ~ 1e-12 absolute here.
    np.testing.assert_allclose(msd(com, origin="window"), ref, rtol=1e-10, atol=1e-10)


def test_first_origin_matches_definition():
    rng = np.random.default_rng(3)
    com = np.cumsum(rng.normal(size=(30, 5, 2)), axis=0)
    ref = np.mean(np.sum((com - com[0]) ** 2, axis=-1), axis=1)
    np.testing.assert_allclose(msd(com), ref, rtol=1e-14, atol=0)     # same arithmetic


def _freud_float64(monkeypatch):
    """Make freud keep float64 positions.

    freud.msd.MSD converts positions with freud.util._convert_array(..., dtype=float32), so its
    results carry ~1e-7 relative float32 error. Its window algorithm is pure Python/NumPy; letting
    the converter keep float64 runs freud's own code path in double precision, which is what a
    1e-10 comparison of the algorithm needs.
    """
    import freud.util

    orig = freud.util._convert_array

    def convert(array, shape=None, dtype=np.float32, **kw):
        return orig(array, shape=shape, dtype=np.float64 if dtype is np.float32 else dtype, **kw)

    monkeypatch.setattr(freud.util, "_convert_array", convert)


def _freud_trajectory():
    rng = np.random.default_rng(11)
    com = np.cumsum(rng.normal(scale=0.7, size=(120, 9, 2)), axis=0) + rng.uniform(0, 30, (1, 9, 2))
    com3 = np.concatenate([com, np.zeros(com.shape[:2] + (1,))], axis=2)   # freud wants (x, y, 0)
    return com, com3


def test_window_equals_freud_in_float64(monkeypatch):
    freud = pytest.importorskip("freud")
    _freud_float64(monkeypatch)
    com, com3 = _freud_trajectory()
    # box=None: freud treats the positions as already unwrapped, as ours are
    ref = freud.msd.MSD(box=None, mode="window").compute(com3).msd
    assert ref.dtype == np.float64
    # both are float64 FFT evaluations of the same formula; freud does not centre positions, so its
    # round-off is ~1e-16 * |r|² * F ~ 1e-12 absolute here (|r| ~ 30, F = 120)
    np.testing.assert_allclose(msd(com, origin="window"), ref, rtol=1e-10, atol=1e-10)


def test_window_equals_freud_as_shipped():
    freud = pytest.importorskip("freud")
    com, com3 = _freud_trajectory()
    ref = freud.msd.MSD(mode="window").compute(com3).msd
    # unpatched freud works in float32: absolute error ~ eps32 * |r|² * few = 1e-7 * 2000 * few
    scale = np.max(np.sum(com**2, axis=-1))
    np.testing.assert_allclose(msd(com, origin="window"), ref, rtol=0, atol=1e-5 * scale)


def test_direct_equals_freud_direct():
    freud = pytest.importorskip("freud")
    com, com3 = _freud_trajectory()
    ref = freud.msd.MSD(mode="direct").compute(com3).msd
    np.testing.assert_allclose(msd(com, origin="first"), ref, rtol=1e-5, atol=1e-5)  # float32 freud


@pytest.mark.parametrize("origin", ["first", "window"])
def test_drift_removes_uniform_translation_exactly(origin):
    # dyadic positions and shifts, 8 cells: every sum and the division by 8 are exact in float64,
    # so subtracting the tissue's centre of mass must give bitwise the same MSD
    rng = np.random.default_rng(5)
    n_frames, n_cells = 33, 8
    base = rng.integers(-400, 400, size=(n_frames, n_cells, 2)) / 8.0
    shift = np.cumsum(rng.integers(-40, 40, size=(n_frames, 1, 2)), axis=0) / 4.0
    moved = base + shift
    np.testing.assert_array_equal(msd(moved, origin, drift=True), msd(base, origin, drift=True))
    # a rigid translation alone is pure drift: exactly zero MSD
    rigid = base[:1] + shift
    np.testing.assert_array_equal(msd(rigid, origin, drift=True), np.zeros(n_frames))
    # and it is off by default: the translation then shows up
    assert msd(rigid, origin)[-1] > 0


@pytest.mark.parametrize("origin", ["first", "window"])
def test_drift_subtraction_general_data(origin):
    rng = np.random.default_rng(6)
    base = np.cumsum(rng.normal(size=(40, 13, 2)), axis=0)
    shift = np.cumsum(rng.normal(scale=5.0, size=(40, 1, 2)), axis=0)
    # shifts ~30 added and removed again: round-off ~1e-14 relative
    np.testing.assert_allclose(msd(base + shift, origin, drift=True), msd(base, origin, drift=True),
                               rtol=1e-10, atol=1e-10)


def test_msd_first_value_is_zero_and_single_frame():
    com = np.random.default_rng(0).normal(size=(1, 4, 2))
    for origin in ("first", "window"):
        np.testing.assert_array_equal(msd(com, origin), [0.0])


def test_bad_input_raises():
    with pytest.raises(ValueError, match=r"com must have shape \(\*, \*, 2\), got shape \(3, 4\)"):
        msd(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="origin"):
        msd(np.zeros((3, 4, 2)), origin="last")
    with pytest.raises(ValueError, match="NaN"):
        msd(np.full((3, 4, 2), np.nan))
    with pytest.raises(TypeError):
        msd(np.zeros((3, 4, 2), dtype=complex))
    with pytest.raises(ValueError):
        d_diff([0.0], [0.0])
    with pytest.raises(ValueError):
        d_diff([0.0, 0.0], [0.0, 1.0])
    with pytest.raises(ValueError, match="msd must have shape"):
        d_diff([0.0, 1.0, 2.0], [0.0, 1.0])


def test_compute_object():
    _, com, _ = ballistic()
    obj = MSD("window", drift=True)
    with pytest.raises(RuntimeError, match="before compute"):
        obj.msd
    assert obj.compute(com) is obj
    np.testing.assert_array_equal(obj.msd, msd(com, "window", drift=True))
    again = eval(repr(obj))
    assert (again.origin, again.drift) == ("window", True)
    with pytest.raises(ValueError):
        MSD("bogus")
