"""Independent spec tests for mpfield: MODEL §4 (neighbours, adhesion/OU, pins), the OU/pin/draw
parts of MODEL §5, MODEL §6 (initial condition, schedule) and the Extrusion rules for pairs/pins.

Every expected value is derived from docs/model.md (and the README's config reference), not from
the implementation (written from the documents alone, 2026-12-21: every rule matched; the spec's
silences it found, on draws at σ = 0, pin times and how t is computed, are now said in docs/model.md).
Statistical tolerances are 6 standard errors (two-sided p ~ 2e-9 per check).
"""

import copy
import math
import warnings

import numpy as np
import pytest

from mpfield import Config, ConfigError, Simulation
from mpfield.engine import adhesion, initial, neighbours

# --------------------------------------------------------------------------------------------
# helpers (all written from the spec)
# --------------------------------------------------------------------------------------------

EQ, SUB = 1.0, 5          # equilibrate 1.0, dt = 0.2
DT = 1.0 / SUB


def base_cfg(**over):
    """A 2 x 2 tissue on 40 x 40, R = 10, r0 = 9, fixed box 36 (cheap; pairs (0,1),(2,3) touch)."""
    d = {
        "domain": {"Lx": 40, "Ly": 40},
        "cells": {"nx": 2, "ny": 2, "R": 10.0, "init_radius": 9.0},
        "box": {"size": 36},
        "time": {"substeps": SUB, "equilibrate": EQ, "duration": 2.0, "output_every": 1.0},
        "adhesion": {"sigma": 1.0, "tau": 10.0, "mean": 0.3},
        "run": {"seed": 7},
    }
    for path, v in over.items():
        sec, key = path.split("__")
        d.setdefault(sec, {})[key] = v
    return d


def brute_pairs(fields, thr):
    """Geometric neighbours from full-lattice fields: i < j, sum_x phi_i phi_j >= thr, sorted."""
    n = len(fields)
    out = []
    for i in range(n):
        for j in range(i + 1, n):
            if float(np.sum(fields[i] * fields[j])) >= thr:
                out.append((i, j))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def pcg_state_array(gen):
    """PCG64 state in the documented (6,) layout: state hi/lo, inc hi/lo, has_uint32, uinteger."""
    s = gen.bit_generator.state
    m = (1 << 64) - 1
    return np.array([s["state"]["state"] >> 64, s["state"]["state"] & m,
                     s["state"]["inc"] >> 64, s["state"]["inc"] & m,
                     s["has_uint32"], s["uinteger"]], dtype=np.uint64)


def gen_from_array(a):
    a = [int(x) for x in a]
    g = np.random.Generator(np.random.PCG64())
    g.bit_generator.state = {"bit_generator": "PCG64",
                             "state": {"state": (a[0] << 64) | a[1], "inc": (a[2] << 64) | a[3]},
                             "has_uint32": a[4], "uinteger": a[5]}
    return g


def b_reg(phi, c=0.1):
    """Regularised b(phi) of MODEL §2."""
    e = phi - 1.0
    return np.where(phi <= 0, 0.0,
                    np.where(phi <= 1, phi ** 2,
                             np.where(e <= c, 1 + 2 * e - e ** 2 / c, 1 + c)))


def smooth(f, n):
    for _ in range(n):
        f = 0.25 * (np.roll(f, 1, 0) + 2 * f + np.roll(f, -1, 0))
        f = 0.25 * (np.roll(f, 1, 1) + 2 * f + np.roll(f, -1, 1))
    return f


def f_adh(fields, pairs, omega, lam=2.0, n=1, c=0.1):
    """F_adh of MODEL §2 on the full periodic lattice (ordered pairs => 2 x unordered)."""
    u = {}
    tot = 0.0
    for (i, j), w in zip(pairs, omega):
        for k in (i, j):
            if k not in u:
                s = smooth(b_reg(fields[k], c), n)
                u[k] = (np.roll(s, -1, 0) - s, np.roll(s, -1, 1) - s)
        gi, gj = u[i], u[j]
        tot += 2.0 * w * lam * float(np.sum(gi[0] * gj[0] + gi[1] * gj[1]))
    return tot


def expected_pins(pins, s, alive=None):
    """Pins active in step s: start <= t_s < end with t_s = -EQ + s dt (dict pair -> value)."""
    t = -EQ + s * DT
    out = {}
    for p in pins:
        i, j = sorted(p["cells"])
        if alive is not None and not (alive[i] and alive[j]):
            continue
        if p["start"] - 1e-12 <= t < p["end"] - 1e-12:
            out[(i, j)] = p["omega"]
    return out


def union_partners(pairs, used, pins):
    d = {tuple(map(int, p)): float(w) for p, w in zip(pairs, used)}
    d.update(pins)
    keys = sorted(d)
    return keys, [d[k] for k in keys]


# --------------------------------------------------------------------------------------------
# 1. the OU update as a pure function (MODEL §4)
# --------------------------------------------------------------------------------------------

def test_ou_step_exact_formula():
    rng = np.random.default_rng(1)
    om = rng.normal(size=1000) * 3
    z = rng.normal(size=1000)
    dt, m, tau, sig = 0.2, 0.4, 7.0, 1.3
    a = math.exp(-dt / tau)
    want = m + (om - m) * a + sig * math.sqrt(1 - math.exp(-2 * dt / tau)) * z
    got = adhesion.ou_step(om.copy(), z.copy(), dt, m, tau, sig)
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-14)


def test_ou_step_sigma_zero_is_deterministic_relaxation():
    om = np.array([-3.0, 0.4, 2.0, 10.0])
    dt, m, tau = 0.2, 0.4, 5.0
    a = math.exp(-dt / tau)
    got = adhesion.ou_step(om.copy(), None, dt, m, tau, 0.0)
    np.testing.assert_allclose(got, m + (om - m) * a, rtol=1e-15, atol=1e-15)
    assert got[1] == 0.4                      # at the mean: stays exactly there
    # a zeta handed in with sigma = 0 changes nothing
    got2 = adhesion.ou_step(om.copy(), np.full(4, 5.0), dt, m, tau, 0.0)
    np.testing.assert_allclose(got2, got, rtol=1e-15, atol=1e-15)


def test_ou_one_step_conditional_mean_and_variance():
    n = 1_000_000
    rng = np.random.Generator(np.random.PCG64(12345))
    dt, m, tau, sig, x = 0.2, -0.5, 3.0, 1.1, 2.0
    got = adhesion.ou_step(np.full(n, x), rng.standard_normal(n), dt, m, tau, sig)
    mean = m + (x - m) * math.exp(-dt / tau)
    var = sig ** 2 * (1 - math.exp(-2 * dt / tau))
    assert abs(got.mean() - mean) < 6 * math.sqrt(var / n)
    assert abs(got.var() - var) < 6 * var * math.sqrt(2 / n)


def test_ou_many_steps_composition_mean_variance():
    """k exact steps = one exact step of k dt: mean m + (x-m) a^k, var sigma^2 (1 - a^{2k})."""
    n, k = 200_000, 40
    rng = np.random.Generator(np.random.PCG64(99))
    dt, m, tau, sig, x = 0.2, 0.3, 4.0, 1.5, -2.0
    om = np.full(n, x)
    for _ in range(k):
        om = adhesion.ou_step(om, rng.standard_normal(n), dt, m, tau, sig)
    a = math.exp(-dt / tau)
    mean = m + (x - m) * a ** k
    var = sig ** 2 * (1 - a ** (2 * k))
    assert abs(om.mean() - mean) < 6 * math.sqrt(var / n)
    assert abs(om.var() - var) < 6 * var * math.sqrt(2 / n)


def test_ou_stationary_statistics_and_autocorrelation():
    """From the stationary law N(m, sigma^2): law preserved, corr(lag k) = exp(-k dt/tau)."""
    n, steps = 400_000, 250
    rng = np.random.Generator(np.random.PCG64(2024))
    dt, m, tau, sig = 0.2, 0.7, 10.0, 1.1
    om0 = m + sig * rng.standard_normal(n)
    om = om0.copy()
    lags = {10: None, 50: None, 100: None, 250: None}
    x0 = (om0 - m) / sig
    for s in range(1, steps + 1):
        om = adhesion.ou_step(om, rng.standard_normal(n), dt, m, tau, sig)
        if s in lags:
            lags[s] = float(np.mean(x0 * (om - m) / sig))
    # stationary mean and variance after 250 steps
    assert abs(om.mean() - m) < 6 * sig / math.sqrt(n)
    assert abs(om.var() - sig ** 2) < 6 * sig ** 2 * math.sqrt(2 / n)
    for k, c in lags.items():
        rho = math.exp(-k * dt / tau)
        # E[XY] = rho for standard bivariate normal, Var[XY] = 1 + rho^2
        assert abs(c - rho) < 6 * math.sqrt((1 + rho ** 2) / n), (k, c, rho)


# --------------------------------------------------------------------------------------------
# 2. carry-over and pin overlay as pure functions
# --------------------------------------------------------------------------------------------

def test_carry_over_keeps_forgets_and_starts_new_at_mean():
    old = np.array([[0, 1], [0, 2], [1, 3], [2, 3]], dtype=np.int64)
    old_w = np.array([1.5, -2.0, 3.25, 0.75])
    new = np.array([[0, 2], [1, 2], [1, 3], [3, 4]], dtype=np.int64)
    got = adhesion.carry_over(old, old_w, new, 5, 0.4)
    np.testing.assert_array_equal(got, [-2.0, 0.4, 3.25, 0.4])
    # a pair lost and found again later starts at the mean (nothing remembered)
    mid = np.array([[1, 3]], dtype=np.int64)
    w_mid = adhesion.carry_over(old, old_w, mid, 5, 0.4)
    again = adhesion.carry_over(mid, w_mid, old, 5, 0.4)
    np.testing.assert_array_equal(again, [0.4, 0.4, 3.25, 0.4])


def test_overlay_pins_on_neighbours_and_non_neighbours():
    pairs = np.array([[0, 1], [1, 2], [2, 3]], dtype=np.int64)
    om = np.array([0.1, 0.2, 0.3])
    pin_pairs = np.array([[0, 3], [1, 2]], dtype=np.int64)
    pin_val = np.array([-4.0, 5.0])
    used, allp, allw = adhesion.overlay(pairs, om, pin_pairs, pin_val, 4)
    np.testing.assert_array_equal(used, [0.1, 5.0, 0.3])
    np.testing.assert_array_equal(allp, [[0, 1], [0, 3], [1, 2], [2, 3]])
    np.testing.assert_array_equal(allw, [0.1, -4.0, 5.0, 0.3])
    np.testing.assert_array_equal(om, [0.1, 0.2, 0.3])      # the OU values are not overwritten


def test_pin_schedule_step_windows():
    ps = adhesion.PinSchedule(np.array([[0, 1], [2, 3], [0, 1]], dtype=np.int64),
                              np.array([1.0, 2.0, 3.0]),
                              np.array([2, 0, 5], dtype=np.int64), np.array([4, 3, 6], dtype=np.int64))
    exp = {0: {(2, 3): 2.0}, 1: {(2, 3): 2.0}, 2: {(0, 1): 1.0, (2, 3): 2.0}, 3: {(0, 1): 1.0},
           4: {}, 5: {(0, 1): 3.0}, 6: {}}
    for s, e in exp.items():
        p, v = ps.active(s)
        assert {tuple(map(int, q)): float(w) for q, w in zip(p, v)} == e, s
        assert [tuple(q) for q in p] == sorted(tuple(q) for q in p)


# --------------------------------------------------------------------------------------------
# 3. the neighbour rule as pure functions (MODEL §4)
# --------------------------------------------------------------------------------------------

def _embed(phi, origin, shape, Lx, Ly):
    n = len(phi)
    full = np.zeros((n, Lx, Ly))
    for i in range(n):
        sx, sy = shape[i]
        xs = (origin[i, 0] + np.arange(sx)) % Lx
        ys = (origin[i, 1] + np.arange(sy)) % Ly
        full[i][np.ix_(xs, ys)] = phi[i, :sx, :sy]
    return full


def _random_boxes(seed, n=7, Lx=40, Ly=36):
    rng = np.random.default_rng(seed)
    Mx = My = 20
    shape = rng.integers(8, 21, size=(n, 2)).astype(np.int64)
    # unwrapped origins, including negative ones and ones beyond the period
    origin = rng.integers(-45, 80, size=(n, 2)).astype(np.int64)
    phi = np.zeros((n, Mx, My))
    for i in range(n):
        sx, sy = shape[i]
        # dyadic values -> every overlap sum is exact in float64
        vals = rng.integers(0, 5, size=(sx, sy)) / 4.0
        vals[rng.random((sx, sy)) < 0.4] = 0.0
        phi[i, :sx, :sy] = vals
    return phi, origin, shape, Lx, Ly


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_pair_overlaps_and_neighbour_threshold_on_random_periodic_boxes(seed):
    phi, origin, shape, Lx, Ly = _random_boxes(seed)
    halo = 3
    full = _embed(phi, origin, shape, Lx, Ly)
    n = len(phi)
    ov = {(i, j): float(np.sum(full[i] * full[j])) for i in range(n) for j in range(i + 1, n)}
    edges = neighbours.interaction_edges(origin, shape, halo, Lx, Ly)
    pairs, o = neighbours.pair_overlaps(phi, shape, edges, halo)
    got = {tuple(map(int, p)): float(x) for p, x in zip(pairs, o)}
    assert all(i < j for i, j in got)
    assert [tuple(p) for p in pairs] == sorted(got)
    for k, v in ov.items():
        if v > 0:
            assert k in got, k                         # every overlapping pair is examined
            assert got[k] == v, (k, got[k], v)          # exact (dyadic values)
    positive = sorted(v for v in ov.values() if v > 0)
    assert positive, "test set-up: no overlapping pair"
    for thr in [positive[0], positive[len(positive) // 2], positive[-1], positive[-1] + 1 / 16,
                positive[len(positive) // 2] + 1 / 16, 1.0]:
        want = sorted(k for k, v in ov.items() if v >= thr)
        np.random.seed(0)
        gotp = neighbours.neighbour_pairs(phi, shape, edges, halo, thr)
        assert [tuple(map(int, p)) for p in gotp] == want, thr


@pytest.mark.parametrize("seed", [10, 11, 12])
def test_neighbours_continuous_blobs_thresholds_between_overlaps(seed):
    """Smooth blobs in 20 x 20 boxes (the 8 x 8 tile bound matters): thresholds half-way between
    consecutive exact overlaps give exactly the pairs above them."""
    rng = np.random.default_rng(seed)
    n, Lx, Ly, M = 8, 44, 40, 22
    shape = rng.integers(12, M + 1, size=(n, 2)).astype(np.int64)
    origin = rng.integers(-50, 90, size=(n, 2)).astype(np.int64)
    phi = np.zeros((n, M, M))
    for i in range(n):
        sx, sy = shape[i]
        cx, cy = rng.uniform(0, sx), rng.uniform(0, sy)
        r = rng.uniform(2, 8)
        X, Y = np.meshgrid(np.arange(sx), np.arange(sy), indexing="ij")
        phi[i, :sx, :sy] = 0.5 * (1 - np.tanh((np.hypot(X - cx, Y - cy) - r) / 2.0))
    full = _embed(phi, origin, shape, Lx, Ly)
    ov = {(i, j): float(np.sum(full[i] * full[j])) for i in range(n) for j in range(i + 1, n)}
    vals = sorted(set(v for v in ov.values() if v > 1e-9))
    assert len(vals) >= 3
    edges = neighbours.interaction_edges(origin, shape, 3, Lx, Ly)
    for lo, hi in zip(vals[:-1], vals[1:]):
        if hi - lo < 1e-9 * max(1.0, hi):
            continue
        thr = 0.5 * (lo + hi)
        want = sorted(k for k, v in ov.items() if v >= thr)
        got = [tuple(map(int, p)) for p in neighbours.neighbour_pairs(phi, shape, edges, 3, thr)]
        assert got == want, thr


def test_neighbour_threshold_equality_counts_handmade():
    """Two 4 x 4 boxes overlapping on 4 sites of 0.5 x 0.5: n_ij = 1.0 exactly (>= 1 -> neighbours);
    the pair is found across the periodic boundary (cell 2 at unwrapped origin x = 38 = -2 mod 40)."""
    Lx = Ly = 40
    phi = np.zeros((3, 4, 4))
    phi[0] = 0.5
    phi[1] = 0.5
    phi[2] = 0.5
    origin = np.array([[0, 0], [2, 2], [-2 + 40, 20]], dtype=np.int64)   # 0-1 overlap 2 x 2 sites
    shape = np.full((3, 2), 4, dtype=np.int64)
    # cell 2: x sites 38,39,0,1 ; y 20..23  -> no overlap with 0 (y 0..3)
    edges = neighbours.interaction_edges(origin, shape, 3, Lx, Ly)
    assert [tuple(p) for p in neighbours.neighbour_pairs(phi, shape, edges, 3, 1.0)] == [(0, 1)]
    assert len(neighbours.neighbour_pairs(phi, shape, edges, 3, 1.0 + 1e-12)) == 0
    # now move cell 2 to overlap cell 0 across x = 0 on 2 x 4 sites: 8 * 0.25 = 2.0
    origin[2] = [38, 0]
    edges = neighbours.interaction_edges(origin, shape, 3, Lx, Ly)
    got = [tuple(p) for p in neighbours.neighbour_pairs(phi, shape, edges, 3, 2.0)]
    assert got == [(0, 2)]
    pairs, o = neighbours.pair_overlaps(phi, shape, edges, 3)
    d = {tuple(map(int, p)): float(x) for p, x in zip(pairs, o)}
    assert d[(0, 1)] == 1.0 and d[(0, 2)] == 2.0


# --------------------------------------------------------------------------------------------
# 4. the step: neighbours -> OU -> pins, draws, carry-over (MODEL §4, §5) on a 2 x 2 tissue
# --------------------------------------------------------------------------------------------

PINS = [
    {"cells": [0, 1], "omega": 2.5, "start": -0.6, "end": -0.2},   # neighbour pair, steps 2, 3
    {"cells": [0, 2], "omega": -1.5, "start": -1.0, "end": 0.4},   # NOT a neighbour, steps 0..6
    {"cells": [1, 0], "omega": 0.7, "start": 0.0, "end": 0.4},     # reversed order, steps 5, 6
]


def test_rng_is_pcg64_seeded_by_run_seed():
    sim = Simulation(Config.from_dict(base_cfg()))
    want = pcg_state_array(np.random.Generator(np.random.PCG64(7)))
    np.testing.assert_array_equal(sim.state()["rng"], want)


def test_step_replicated_by_hand_ou_pins_draws_and_energy():
    cfg_d = base_cfg(adhesion__pins=PINS)
    cfg = Config.from_dict(cfg_d)
    sim = Simulation(cfg)
    thr = cfg.neighbours.overlap
    sig, tau, m = 1.0, 10.0, 0.3
    a = math.exp(-DT / tau)
    # before the first step: the set from the initial fields, omega = omega0, the pins of step 0
    f0 = sim.fields()
    p0 = brute_pairs(f0, thr)
    np.testing.assert_array_equal(sim.neighbour_pairs(), p0)
    assert [tuple(p) for p in p0] == [(0, 1), (2, 3)]
    pins0 = expected_pins(PINS, 0)
    used0 = [pins0.get(tuple(p), m) for p in p0]
    np.testing.assert_array_equal(sim.omega(), used0)
    keys, w = union_partners(p0, used0, pins0)
    assert sim.free_energy()["adh"] == pytest.approx(f_adh(f0, keys, w), rel=1e-9, abs=1e-12)
    assert (0, 2) in keys and (0, 2) not in [tuple(p) for p in p0]
    seen_pin_states = set()
    for s in range(9):
        st = sim.state()
        fields = sim.fields()
        pairs = brute_pairs(fields, thr)
        prev = {tuple(map(int, p)): float(x) for p, x in zip(st["pairs"], st["omega"])}
        g = gen_from_array(st["rng"])
        z = g.standard_normal(len(pairs))                 # one normal per pair, sorted-pair order
        want = np.array([m + (prev.get(tuple(p), m) - m) * a + sig * math.sqrt(1 - a * a) * zz
                         for p, zz in zip(pairs, z)])
        sim.advance(1)
        assert sim.step_index == s + 1
        assert sim.t == pytest.approx(-EQ + (s + 1) * DT, abs=1e-13)
        st2 = sim.state()
        np.testing.assert_array_equal(st2["pairs"], pairs)
        np.testing.assert_allclose(st2["omega"], want, rtol=1e-13, atol=1e-13)
        # exactly len(pairs) draws consumed (D_phi = 0): the generator is where ours is
        np.testing.assert_array_equal(st2["rng"], pcg_state_array(g))
        # pins of step s
        pe = expected_pins(PINS, s)
        pp, pv = sim.active_pins()
        assert {tuple(map(int, q)): float(v) for q, v in zip(pp, pv)} == pe, s
        seen_pin_states.add(tuple(sorted(pe)))
        used = np.array([pe.get(tuple(p), x) for p, x in zip(pairs, st2["omega"])])
        np.testing.assert_array_equal(sim.omega(), used)
        np.testing.assert_array_equal(sim.neighbour_pairs(), pairs)   # pins not in the graph
        keys, w = union_partners(pairs, used, pe)
        assert sim.free_energy()["adh"] == pytest.approx(f_adh(sim.fields(), keys, w),
                                                         rel=1e-9, abs=1e-12), s
    assert len(seen_pin_states) >= 3


def test_draw_order_ou_then_field_noise():
    """With D_phi > 0: first one normal per pair (the OU), then one per box site."""
    cfg = Config.from_dict(base_cfg(model__D_phi=0.01))
    sim = Simulation(cfg)
    for _ in range(2):
        st = sim.state()
        pairs = brute_pairs(sim.fields(), 1.0)
        prev = {tuple(map(int, p)): float(x) for p, x in zip(st["pairs"], st["omega"])}
        n_sites = int(np.prod(sim.box_shapes(), axis=1).sum())
        g = gen_from_array(st["rng"])
        z = g.standard_normal(len(pairs))
        a = math.exp(-DT / 10.0)
        want = [0.3 + (prev.get(tuple(p), 0.3) - 0.3) * a + math.sqrt(1 - a * a) * zz
                for p, zz in zip(pairs, z)]
        g.standard_normal(n_sites)
        sim.advance(1)
        st2 = sim.state()
        np.testing.assert_allclose(st2["omega"], want, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(st2["rng"], pcg_state_array(g))


def test_sigma_zero_exact_relaxation_and_new_pairs_at_mean():
    cfg = Config.from_dict(base_cfg(adhesion__sigma=0.0, adhesion__mean=0.4, adhesion__tau=5.0))
    sim = Simulation(cfg)
    sim.advance(1)
    np.testing.assert_array_equal(sim.omega(), [0.4, 0.4])       # new pairs: exactly the mean
    rng_before = sim.state()["rng"]
    sim.set_omega(np.array([[0, 1]]), np.array([3.0]))
    sim.advance(3)
    a = math.exp(-DT / 5.0)
    om = sim.omega()
    assert om[0] == pytest.approx(0.4 + 2.6 * a ** 3, rel=1e-14)
    assert om[1] == 0.4
    # (docstring of Stepper.step: draws only when sigma > 0; model.md is silent, see report)
    np.testing.assert_array_equal(sim.state()["rng"], rng_before)


def test_lost_pairs_forget_and_kept_pairs_carry_over():
    cfg = Config.from_dict(base_cfg(adhesion__sigma=0.0, adhesion__mean=0.4, adhesion__tau=5.0))
    sim = Simulation(cfg)
    a = math.exp(-DT / 5.0)
    sim.advance(1)
    sim.set_omega(np.array([[0, 1], [2, 3]]), np.array([3.0, -2.0]))
    full = sim.fields()
    # shrink cell 1 to a small disc at its centre: it no longer touches anyone
    c1 = initial.hexagonal_centres(2, 2, 40.0, 40.0)[1]
    x = np.arange(40)
    dx = (x[:, None] - c1[0] + 20) % 40 - 20
    dy = (x[None, :] - c1[1] + 20) % 40 - 20
    small = full.copy()
    small[1] = 0.5 * (1 - np.tanh((np.hypot(dx, dy) - 4.0) / 2.0))
    small[1][small[1] < 1e-6] = 0.0
    sim.set_fields(small)
    sim.advance(1)
    pairs = [tuple(p) for p in sim.neighbour_pairs()]
    assert (0, 1) not in pairs and (2, 3) in pairs
    w23 = dict(zip(pairs, sim.omega()))[(2, 3)]
    assert w23 == pytest.approx(0.4 + (-2.4) * a, rel=1e-12)   # kept through set_fields + 1 step
    # restore cell 1: (0,1) is a new pair again -> starts at the mean, not at its old 3.0
    sim.set_fields(full)
    sim.advance(1)
    d = dict(zip([tuple(p) for p in sim.neighbour_pairs()], sim.omega()))
    assert d[(0, 1)] == 0.4


def test_kept_pair_carry_over_exact_through_set_fields_and_step():
    """(2,3) keeps its value across steps: after set_omega(-2) and k steps: m + (-2-m) a^k."""
    cfg = Config.from_dict(base_cfg(adhesion__sigma=0.0, adhesion__mean=0.4, adhesion__tau=5.0))
    sim = Simulation(cfg)
    a = math.exp(-DT / 5.0)
    sim.advance(1)
    sim.set_omega(np.array([[2, 3]]), np.array([-2.0]))
    sim.advance(4)
    d = dict(zip([tuple(p) for p in sim.neighbour_pairs()], sim.omega()))
    assert d[(2, 3)] == pytest.approx(0.4 - 2.4 * a ** 4, rel=1e-13)


def test_pin_released_returns_to_ou_value_sigma_zero_mean():
    pins = [{"cells": [0, 1], "omega": 5.0, "start": -1.0, "end": -0.4}]   # steps 0..2
    cfg = Config.from_dict(base_cfg(adhesion__sigma=0.0, adhesion__mean=0.4, adhesion__pins=pins))
    sim = Simulation(cfg)
    got = []
    for s in range(5):
        sim.advance(1)
        got.append(float(dict(zip([tuple(p) for p in sim.neighbour_pairs()], sim.omega()))[(0, 1)]))
    assert got == [5.0, 5.0, 5.0, 0.4, 0.4]


# --------------------------------------------------------------------------------------------
# 5. extrusion: pairs and pins (Extrusion rule 2)
# --------------------------------------------------------------------------------------------

def test_extrusion_drops_pairs_ends_pins_keeps_others_and_stream():
    pins = [{"cells": [0, 1], "omega": 1.5, "start": -1.0, "end": 1.0},    # active now
            {"cells": [2, 0], "omega": -1.0, "start": -0.2, "end": 0.6},   # still to come
            {"cells": [2, 3], "omega": 2.0, "start": -1.0, "end": 1.0}]    # unrelated
    cfg = Config.from_dict(base_cfg(neighbours__overlap=0.5, adhesion__pins=pins))
    sim = Simulation(cfg)
    sim.advance(2)
    st = sim.state()
    assert len(st["pairs"]) == 6
    before = {tuple(map(int, p)): float(x) for p, x in zip(st["pairs"], st["omega"])}
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        sim.extrude([0])
    st2 = sim.state()
    assert not sim.alive()[0] and sim.alive()[1:].all()
    after = {tuple(map(int, p)): float(x) for p, x in zip(st2["pairs"], st2["omega"])}
    assert sorted(after) == [(1, 2), (1, 3), (2, 3)]
    for k, v in after.items():
        assert v == before[k]
    np.testing.assert_array_equal(st2["rng"], st["rng"])
    pp, pv = sim.active_pins()
    assert [tuple(p) for p in pp] == [(2, 3)]
    assert np.isnan(sim.centres()[0]).all() and np.isnan(sim.areas()[0])
    assert np.all(sim.fields()[0] == 0)
    # F after the removal: tissue without the cell (partners: remaining pairs + remaining pins)
    used = [2.0 if k == (2, 3) else after[k] for k in sorted(after)]
    assert sim.free_energy()["adh"] == pytest.approx(
        f_adh(sim.fields(), sorted(after), used), rel=1e-9, abs=1e-12)
    print("extrude warnings:", [str(w.message) for w in rec])
    # later steps: the future pin (0,2) never starts; one draw per remaining pair
    for s in range(2, 8):
        st = sim.state()
        pairs = brute_pairs(sim.fields(), 0.5)
        assert all(0 not in p for p in pairs)
        g = gen_from_array(st["rng"])
        g.standard_normal(len(pairs))
        sim.advance(1)
        np.testing.assert_array_equal(sim.state()["rng"], pcg_state_array(g))
        pp, pv = sim.active_pins()
        assert all(0 not in p for p in pp)
        assert {tuple(map(int, q)) for q in pp} == set(expected_pins(pins, s, sim.alive()))


def test_extrusion_warns_about_ended_pins(caplog):
    """"pins that name it ... end (a warning says which)": a log record at WARNING level."""
    pins = [{"cells": [0, 1], "omega": 1.5, "start": -1.0, "end": 1.0},
            {"cells": [2, 3], "omega": 1.5, "start": -1.0, "end": 1.0}]
    sim = Simulation(Config.from_dict(base_cfg(adhesion__pins=pins)))
    sim.advance(1)
    with caplog.at_level("WARNING"):
        ev = sim.extrude([0])
    assert tuple(map(tuple, ev[0].pins_ended)) == ((0, 1),)
    msgs = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("0, 1" in m or "(0, 1)" in m for m in msgs), msgs


def test_collapse_extrusion_inside_a_step_pairs_pins_and_draws():
    """on_collapse = "extrude": the step runs with the cell (its pairs draw OU numbers), the cell is
    removed at the end of the step, its pairs and pins dropped, the other pairs keep their values."""
    pins = [{"cells": [0, 1], "omega": 1.5, "start": -1.0, "end": 1.0},
            {"cells": [0, 3], "omega": 1.0, "start": 0.0, "end": 1.0}]
    cfg = Config.from_dict(base_cfg(neighbours__overlap=0.5, adhesion__pins=pins,
                                    cells__on_collapse="extrude"))
    sim = Simulation(cfg)
    sim.advance(1)
    f = sim.fields()
    cen = initial.hexagonal_centres(2, 2, 40.0, 40.0)[0]
    x = np.arange(40)
    dx = (x[:, None] - cen[0] + 20) % 40 - 20
    dy = (x[None, :] - cen[1] + 20) % 40 - 20
    weak = np.where(np.hypot(dx, dy) <= 14.0, 0.08, 0.0)     # area ~ 0.08^2 * 615 ~ 4 << 0.05 pi R^2
    f[0] = weak
    sim.set_fields(f)
    st = sim.state()
    pairs = brute_pairs(sim.fields(), 0.5)
    assert any(0 in p for p in pairs), "set-up: the weak cell must still be a neighbour"
    prev = {tuple(map(int, p)): float(x) for p, x in zip(st["pairs"], st["omega"])}
    g = gen_from_array(st["rng"])
    z = g.standard_normal(len(pairs))
    a = math.exp(-DT / 10.0)
    want = {tuple(map(int, p)): 0.3 + (prev.get(tuple(p), 0.3) - 0.3) * a + math.sqrt(1 - a * a) * zz
            for p, zz in zip(pairs, z)}
    sim.advance(1)
    assert not sim.alive()[0]
    ev = sim.extrusions[-1]
    assert ev.cell == 0
    assert sorted(ev.neighbours) == sorted(j for p in pairs for j in p if 0 in p and j != 0)
    assert sorted(map(tuple, ev.pins_ended)) == [(0, 1), (0, 3)]
    st2 = sim.state()
    np.testing.assert_array_equal(st2["rng"], pcg_state_array(g))      # the step drew for all pairs
    got = {tuple(map(int, p)): float(x) for p, x in zip(st2["pairs"], st2["omega"])}
    assert sorted(got) == sorted(k for k in want if 0 not in k)
    for k, v in got.items():
        assert v == pytest.approx(want[k], rel=1e-13, abs=1e-13)
    assert len(sim.active_pins()[0]) == 0
    for _ in range(6):                                                   # (0,3) window never opens
        sim.advance(1)
        assert len(sim.active_pins()[0]) == 0


# --------------------------------------------------------------------------------------------
# 6. initial condition and schedule (MODEL §6)
# --------------------------------------------------------------------------------------------

def test_hexagonal_centres_formula():
    nx, ny, Lx, Ly = 3, 4, 60.0, 52.0
    c = initial.hexagonal_centres(nx, ny, Lx, Ly)
    assert c.shape == (12, 2)
    for iy in range(ny):
        for ix in range(nx):
            i = iy * nx + ix
            want = ((ix + 0.5 + 0.5 * (iy % 2)) * Lx / nx, (iy + 0.5) * Ly / ny)
            assert c[i, 0] == pytest.approx(want[0], abs=1e-12)
            assert c[i, 1] == pytest.approx(want[1], abs=1e-12)


def _disc_full(centre, r0, lam, Lx, Ly):
    x = np.arange(Lx)[:, None].astype(float)
    y = np.arange(Ly)[None, :].astype(float)
    dx = (x - centre[0] + Lx / 2) % Lx - Lx / 2
    dy = (y - centre[1] + Ly / 2) % Ly - Ly / 2
    return 0.5 * (1 - np.tanh((np.hypot(dx, dy) - r0) / lam))


@pytest.mark.parametrize("nx,ny,Lx,Ly,R,r0", [(3, 2, 60, 40, 8.0, None), (2, 2, 48, 44, 10.0, None),
                                               (2, 2, 48, 44, 10.0, 4.0)])
def test_initial_fields_are_hexagonal_discs_on_auto_boxes(nx, ny, Lx, Ly, R, r0):
    cells = {"nx": nx, "ny": ny, "R": R}
    if r0 is not None:
        cells["init_radius"] = r0
    cfg = Config.from_dict({"domain": {"Lx": Lx, "Ly": Ly}, "cells": cells,
                            "time": {"substeps": 5, "equilibrate": 1.0, "duration": 1.0,
                                     "output_every": 1.0}})
    r0v = R / 2 if r0 is None else r0
    sim = Simulation(cfg)
    assert sim.t == -1.0 and sim.step_index == 0
    f = sim.fields()
    shapes = sim.box_shapes()
    if R == 8.0 and r0v == 4.0:
        assert (shapes == 32).all()                       # "32 for R = 8, r0 = 4"
    assert len(set(map(tuple, shapes))) == 1
    B = shapes[0]
    assert ((B - 16) % 4 == 0).all()                      # on the grid min + k step
    cen = initial.hexagonal_centres(nx, ny, float(Lx), float(Ly))
    shrink = 2e-5
    for i in range(nx * ny):
        disc = _disc_full(cen[i], r0v, 2.0, Lx, Ly)
        inside = f[i] != 0
        np.testing.assert_allclose(f[i][inside], disc[inside], rtol=0, atol=1e-13)
        # what the box leaves out is at most box.shrink
        assert disc[~inside].max() <= shrink
        # border of the box <= shrink
        o = sim.origins()[i]
        bx = sim.boxes()[i, :B[0], :B[1]]
        border = np.concatenate([bx[0], bx[-1], bx[:, 0], bx[:, -1]])
        assert border.max() <= shrink
        # the box one grid step smaller (same centre) would not hold the disc at <= shrink:
        # the disc exceeds shrink at distance B/2 - 3 from the centre
        assert 0.5 * (1 - math.tanh((B[0] / 2 - 3 - r0v) / 2.0)) > shrink
        # centre of mass = the lattice position (unwrapped: compare modulo the period)
        c = sim.centres()[i]
        d = (c - cen[i] + np.array([Lx, Ly]) / 2) % np.array([Lx, Ly]) - np.array([Lx, Ly]) / 2
        assert np.abs(d).max() < 1e-3, (i, c, cen[i], o)


def test_time_of_each_step_and_schedule_counts():
    cfg = Config.from_dict(base_cfg(time__equilibrate=1.4, time__duration=2.0))
    assert cfg.dt == 0.2
    assert cfg.time.n_equilibrate == 7
    assert cfg.time.n_total == 7 + 10
    sim = Simulation(cfg)
    assert sim.t == -1.4
    for k in range(1, 13):
        sim.advance(1)
        assert sim.step_index == k
        assert sim.t == pytest.approx(-1.4 + k * 0.2, abs=1e-13)
    assert abs(sim.t - 1.0) < 1e-13


def test_paper_defaults():
    c = Config.from_dict({})
    assert (c.domain.Lx, c.domain.Ly, c.cells.nx, c.cells.ny) == (150, 130, 10, 10)
    assert c.time.equilibrate == 3e4 and c.time.duration == 1.8e5 and c.time.output_every == 1000
    assert c.neighbours.overlap == 1.0 and c.adhesion.mean == 0.0
    assert c.cells.R == 8.0


def test_runner_frames_at_t0_and_every_output_every(tmp_path):
    from mpfield import open_trajectory
    from mpfield.runner import run
    pins = [{"cells": [2, 0], "omega": -1.5, "start": -0.8, "end": 0.8}]
    d = base_cfg(time__equilibrate=0.8, time__duration=1.2, time__output_every=0.4,
                 output__equilibration_frames=True, output__fields_every=0, adhesion__pins=pins)
    cfg = Config.from_dict(d)
    run(cfg, tmp_path / "r.h5", threads=1, handle_signals=False)
    tr = open_trajectory(tmp_path / "r.h5")
    np.testing.assert_allclose(tr.time, [0.0, 0.4, 0.8, 1.2], atol=1e-12)
    np.testing.assert_array_equal(tr.step, [4, 6, 8, 10])
    eq = tr.equilibration
    assert eq is not None
    te = np.asarray(eq.time)
    assert (te < 0).all() and (te >= -0.8 - 1e-12).all()
    np.testing.assert_allclose(np.round(te / 0.4) * 0.4, te, atol=1e-12)
    np.testing.assert_array_equal(eq.step, np.round((te + 0.8) / 0.2).astype(int))
    print("equilibration frame times:", te)
    # pins of a frame: those of the last step before it (step k-1 at t = -0.8 + (k-1) 0.2); before
    # the first step those of step 0. The pinned pair (0,2) does not touch: never in the graph.
    for view, steps in ((tr, tr.step), (eq, eq.step)):
        for f, k in enumerate(np.asarray(steps)):
            last = max(int(k) - 1, 0)
            t_last = -0.8 + last * 0.2
            pp, pv = view.pins_at(f)
            active = -0.8 - 1e-12 <= t_last < 0.8 - 1e-12
            assert ([tuple(map(int, q)) for q in pp] == [(0, 2)]) == active, (f, k)
            if active:
                assert float(pv[0]) == -1.5
            pairs, om = view.neighbours(f)
            assert (0, 2) not in [tuple(map(int, q)) for q in pairs]
    tr.close()


# --------------------------------------------------------------------------------------------
# 7. config validation of these parameters
# --------------------------------------------------------------------------------------------

BAD = [
    ("adhesion__tau", 0.0), ("adhesion__tau", -1.0), ("adhesion__tau", float("nan")),
    ("adhesion__tau", float("inf")), ("adhesion__sigma", -0.1), ("adhesion__sigma", float("nan")),
    ("adhesion__mean", float("nan")), ("adhesion__mean", float("inf")),
    ("neighbours__overlap", -1.0), ("neighbours__overlap", float("nan")),
    ("cells__ny", 3), ("cells__ny", 0), ("cells__nx", 0), ("cells__init_radius", 0.0),
    ("cells__init_radius", -2.0), ("cells__R", 0.0),
    ("time__substeps", 0), ("time__equilibrate", -1.0), ("time__equilibrate", 0.3),
    ("time__duration", 0.3), ("time__output_every", 0.3), ("time__output_every", 0.0),
]


@pytest.mark.parametrize("key,val", BAD)
def test_bad_values_rejected_with_clear_message(key, val):
    with pytest.raises(ConfigError) as e:
        Config.from_dict(base_cfg(**{key: val}))
    msg = str(e.value)
    assert "\n" not in msg
    assert key.split("__")[1] in msg


BAD_PINS = [
    [{"cells": [0, 0], "omega": 1.0, "start": 0.0, "end": 0.4}],
    [{"cells": [0, 4], "omega": 1.0, "start": 0.0, "end": 0.4}],
    [{"cells": [-1, 1], "omega": 1.0, "start": 0.0, "end": 0.4}],
    [{"cells": [0, 1], "omega": 1.0, "start": 0.4, "end": 0.0}],
    [{"cells": [0, 1], "omega": float("nan"), "start": 0.0, "end": 0.4}],
    [{"cells": [0, 1], "omega": 1.0, "start": 0.1, "end": 0.4}],          # not whole steps
    [{"cells": [0, 1], "omega": 1.0, "start": 0.0, "end": 0.4},
     {"cells": [0, 1], "omega": 2.0, "start": 0.2, "end": 0.6}],          # overlapping windows
    [{"cells": [0, 1], "omega": 1.0, "start": 0.0, "end": 0.4},
     {"cells": [1, 0], "omega": 2.0, "start": 0.2, "end": 0.6}],          # same pair, reversed
]


@pytest.mark.parametrize("pins", BAD_PINS)
def test_bad_pins_rejected(pins):
    with pytest.raises(ConfigError) as e:
        Config.from_dict(base_cfg(adhesion__pins=pins))
    assert "\n" not in str(e.value) and "pins" in str(e.value)


def test_adjacent_pin_windows_are_fine():
    pins = [{"cells": [0, 1], "omega": 1.0, "start": 0.0, "end": 0.4},
            {"cells": [0, 1], "omega": 2.0, "start": 0.4, "end": 0.6}]
    Config.from_dict(base_cfg(adhesion__pins=pins))


def test_neighbours_are_taken_from_the_fields_at_the_start_of_the_step():
    """With omega = 0 the dynamics do not depend on the neighbour set; a threshold that the cross-row
    overlap crosses during step 1: the pairs of step 1 are those of the initial fields, the pairs of
    step 2 those of the fields after step 1."""
    kw = dict(adhesion__sigma=0.0, adhesion__mean=0.0)
    probe = Simulation(Config.from_dict(base_cfg(**kw)))
    f0 = probe.fields()
    o0 = float(np.sum(f0[0] * f0[2]))
    probe.advance(1)
    fp = probe.fields()
    o1 = float(np.sum(fp[0] * fp[2]))
    assert abs(o1 - o0) > 1e-6, "set-up: the overlap must change in one step"
    thr = 0.5 * (o0 + o1)
    sim = Simulation(Config.from_dict(base_cfg(neighbours__overlap=thr, **kw)))
    s0 = brute_pairs(f0, thr)
    sim.advance(1)
    f1 = sim.fields()
    np.testing.assert_array_equal(f1, fp)
    s1 = brute_pairs(f1, thr)
    assert [tuple(p) for p in s0] != [tuple(p) for p in s1], "set-up: the set must change"
    np.testing.assert_array_equal(sim.neighbour_pairs(), s0)
    sim.advance(1)
    np.testing.assert_array_equal(sim.neighbour_pairs(), s1)


def test_initial_fields_fixed_box_and_paper_tissue():
    # fixed box: inside the box the disc, outside at most box.leak, box centred on the disc
    sim = Simulation(Config.from_dict(base_cfg()))
    cen = initial.hexagonal_centres(2, 2, 40.0, 40.0)
    f = sim.fields()
    assert (sim.box_shapes() == 36).all()
    for i in range(4):
        disc = _disc_full(cen[i], 9.0, 2.0, 40, 40)
        inside = f[i] != 0
        np.testing.assert_allclose(f[i][inside], disc[inside], rtol=0, atol=1e-13)
        assert disc[~inside].max() <= 1e-3
    # the paper's 10 x 10 tissue in 150 x 130 with the defaults: hexagonal centres, r0 = R/2 = 4
    cfg = Config.from_dict({})
    sim = Simulation(cfg)
    c = sim.centres()
    want = initial.hexagonal_centres(10, 10, 150.0, 130.0)
    L = np.array([150.0, 130.0])
    d = (c - want + L / 2) % L - L / 2
    assert np.abs(d).max() < 1e-3
    assert (sim.box_shapes() == 32).all()
    assert sim.t == -3e4
    for i in (0, 10, 55):      # A_i = sum phi^2 of the (box-cut) disc of radius 4 at the centre
        disc = _disc_full(want[i], 4.0, 2.0, 150, 130)
        assert sim.areas()[i] == pytest.approx(np.sum(disc ** 2), abs=1e-3)


@pytest.mark.parametrize("val", [0.0, 1.0, 1.5, -0.1, float("nan")])
def test_extrude_area_must_be_in_0_1(val):
    with pytest.raises(ConfigError) as e:
        Config.from_dict(base_cfg(cells__extrude_area=val))
    assert "extrude_area" in str(e.value)


def test_extrude_area_must_be_below_the_initial_disc_area():
    # r0 = 2, lam = 2 on R = 10: sum phi^2 of the disc / (pi R^2), computed here on the lattice
    disc = _disc_full((20.0, 20.0), 2.0, 2.0, 40, 40)
    ratio = float(np.sum(disc ** 2)) / (math.pi * 100.0)
    assert ratio < 0.05
    with pytest.raises(ConfigError):
        Config.from_dict(base_cfg(cells__init_radius=2.0))
    # a threshold below the disc's ratio is accepted
    Config.from_dict(base_cfg(cells__init_radius=2.0, cells__extrude_area=ratio * 0.5))


def test_on_collapse_choices():
    for ok in ("stop", "extrude"):
        Config.from_dict(base_cfg(cells__on_collapse=ok))
    with pytest.raises(ConfigError) as e:
        Config.from_dict(base_cfg(cells__on_collapse="remove"))
    assert "on_collapse" in str(e.value)


def test_two_collapses_in_one_step_removed_in_index_order_and_pairs_dropped():
    cfg = Config.from_dict(base_cfg(neighbours__overlap=0.5, cells__on_collapse="extrude"))
    sim = Simulation(cfg)
    sim.advance(1)
    f = sim.fields()
    cen = initial.hexagonal_centres(2, 2, 40.0, 40.0)
    x = np.arange(40)
    for c in (2, 0):
        dx = (x[:, None] - cen[c][0] + 20) % 40 - 20
        dy = (x[None, :] - cen[c][1] + 20) % 40 - 20
        f[c] = np.where(np.hypot(dx, dy) <= 14.0, 0.08, 0.0)
    sim.set_fields(f)
    st = sim.state()
    pairs = brute_pairs(sim.fields(), 0.5)
    g = gen_from_array(st["rng"])
    g.standard_normal(len(pairs))
    sim.advance(1)
    assert [e.cell for e in sim.extrusions] == [0, 2]
    assert all(e.step == 2 for e in sim.extrusions)
    assert sim.extrusions[0].t == pytest.approx(-EQ + 2 * DT, abs=1e-12)
    assert [tuple(p) for p in sim.neighbour_pairs()] == [(1, 3)]
    np.testing.assert_array_equal(sim.state()["rng"], pcg_state_array(g))
    assert list(sim.alive()) == [False, True, False, True]


def test_no_equilibration_starts_at_t0():
    sim = Simulation(Config.from_dict(base_cfg(time__equilibrate=0.0)))
    assert sim.t == 0.0
    sim.advance(3)
    assert sim.t == pytest.approx(0.6, abs=1e-13)
