"""Cropped boxes (MODEL §1, §5 step 5, §7): placement, re-centring, centres, zero outside the box."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import box_mask, box_of, make_cfg, new_sim
from reference import circular_mean, disc, min_image


def box_com(sim, i, B):
    box = box_of(sim, i, B)
    a = np.arange(B)
    return np.array([box.sum(axis=1) @ a, box.sum(axis=0) @ a]) / box.sum()


def test_recentring_keeps_the_centre_within_half_a_site_of_the_box_middle():
    """A repelling pair moves by several sites: boxes shift by whole sites and stay centred."""
    Lx = Ly = 48
    B = 32
    cfg = make_cfg(domain={"Lx": Lx, "Ly": Ly}, cells={"nx": 1, "ny": 2}, box={"size": B})
    phi = np.stack([disc(Lx, Ly, (20.0, 24.0), 7.0, 2.0), disc(Lx, Ly, (28.0, 24.3), 7.0, 2.0)])
    sim = new_sim(cfg, phi)
    o0 = np.array(sim.origins()).copy()
    moved = False
    for _ in range(60):
        sim.advance(5)
        o = np.array(sim.origins())
        assert o.dtype == np.int64 and o.shape == (2, 2)
        moved |= not np.array_equal(o, o0)
        f = sim.fields()
        assert np.all(f[~box_mask(o, B, Lx, Ly)] == 0.0)      # phi_i = 0 outside its box
        for i in range(2):
            c = box_com(sim, i, B)
            # shift s = floor(c - B/2 + 1/2) leaves c - s in [B/2 - 1/2, B/2 + 1/2); the sites a
            # shift drops carry phi <= leak ~ 1e-4, which moves c by < 1e-5
            assert np.all(c >= B / 2 - 0.5 - 1e-5) and np.all(c < B / 2 + 0.5 + 1e-5), (i, c)
            # centres(): box com plus the unwrapped origin (MODEL §7), same arithmetic up to round-off
            assert np.allclose(np.array(sim.centres())[i], o[i] + c, atol=1e-9)
    assert moved, "no box shift happened; the test did not exercise re-centring"


@pytest.mark.parametrize("centre", [(30.2, 26.7), (0.6, 51.3), (59.5, 0.0)])
def test_set_fields_centres_box_on_circular_mean(centre):
    """set_fields puts each box on the cell's circular-mean centre, also across the periodic boundary."""
    B = 32
    cfg = make_cfg(cells={"nx": 2, "ny": 2}, box={"size": B})
    sim = new_sim(cfg)
    phi = sim.fields().copy()
    phi[0] = disc(60, 52, centre, 6.0, 2.0)
    x = min_image(np.arange(60)[:, None] - centre[0], 60)
    y = min_image(np.arange(52)[None, :] - centre[1], 52)
    phi[0][x * x + y * y > 14.0 ** 2] = 0.0   # keep the field inside any box centred on it
    sim.set_fields(phi)
    cm = circular_mean(phi)[0]
    o = np.array(sim.origins())[0]
    rel = np.array([(cm[0] - o[0]) % 60, (cm[1] - o[1]) % 52])
    # "centred": the centre lies within half a site of the middle of the box (+1e-9 round-off)
    assert np.all(np.abs(rel - B / 2) <= 0.5 + 1e-9), rel
    assert np.array_equal(sim.fields()[0], phi[0])         # nothing cut off
    c = np.array(sim.centres())[0]
    assert np.allclose(c, o + box_com(sim, 0, B), atol=1e-9)
    d = [min_image(c[0] - centre[0], 60), min_image(c[1] - centre[1], 52)]
    # arithmetic com of the disc cut at r = 14 (phi ~ 3e-4 there): its centre to within ~1e-3
    assert np.max(np.abs(d)) < 1e-3, d


def test_set_fields_roundtrip_and_areas(relaxed_4x4):
    sim = new_sim(make_cfg(), relaxed_4x4)
    assert np.array_equal(sim.fields(), relaxed_4x4)
    assert np.allclose(sim.areas(), np.sum(relaxed_4x4 ** 2, axis=(1, 2)), rtol=1e-12)
