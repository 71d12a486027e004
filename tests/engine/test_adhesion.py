"""Adhesions omega_ij: the exact OU process, new and lost pairs, protocol pins (MODEL §4, §5).

"Frozen geometry": J0 = 1e-9 and xi = 1e9 make the field dynamics negligible (|d phi| ~ 1e-9 per
unit time), so the neighbour set stays constant while the OU process runs at full speed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import make_cfg, new_sim, pairs_set
from reference import disc

FROZEN = {"J0": 1e-9, "xi": 1e9}


def frozen_tissue_cfg(**adhesion):
    # init_radius = R: the hexagonal discs touch from the start (48 pairs, 6 per cell)
    return make_cfg(model=FROZEN, cells={"init_radius": 8.0}, box={"size": 36}, adhesion=adhesion)


def omega_dict(sim):
    pairs = np.asarray(sim.neighbour_pairs()).reshape(-1, 2)
    om = np.asarray(sim.omega())
    assert om.shape == (len(pairs),)
    return {tuple(map(int, p)): float(w) for p, w in zip(pairs, om)}


def test_ou_stationary_statistics():
    mean, sigma, tau, dt = 0.4, 1.3, 1.0, 0.2
    sim = new_sim(frozen_tissue_cfg(mean=mean, sigma=sigma, tau=tau))
    pairs0 = sim.neighbour_pairs().copy()
    assert len(pairs0) == 48
    n = 1600
    series = np.empty((n, 48))
    for k in range(n):
        sim.advance(1)
        assert np.array_equal(sim.neighbour_pairs(), pairs0), "geometry not frozen: neighbour set changed"
        series[k] = sim.omega()
    x = series[50:]               # drop 10 tau of start-up (omega starts at the mean)
    lag = int(round(tau / dt))    # lag tau = 5 steps; 1550 steps = 310 tau per pair
    d = x - mean
    per_pair = {
        "mean": x.mean(axis=0),
        "var": (d ** 2).mean(axis=0),
        "acf": (d[:-lag] * d[lag:]).mean(axis=0) / (d ** 2).mean(axis=0),
    }
    target = {"mean": mean, "var": sigma ** 2, "acf": math.exp(-1.0)}
    # Pairs draw independent increments, so the 48 per-pair estimates are independent samples of each
    # statistic: the standard error of their average is their spread / sqrt(48). Pass within 3 SE.
    for k, s in per_pair.items():
        se = s.std(ddof=1) / math.sqrt(len(s))
        assert abs(s.mean() - target[k]) <= 3 * se, (k, s.mean(), target[k], se)
    # independent check of the SE scale against the AR(1) theory (rho = exp(-dt/tau)): a factor 2 either way
    rho = math.exp(-dt / tau)
    se_mean_theory = sigma * math.sqrt((1 + rho) / (1 - rho) / (len(x) * 48))
    se_mean = per_pair["mean"].std(ddof=1) / math.sqrt(48)
    assert 0.5 < se_mean / se_mean_theory < 2.0


def test_first_value_of_new_pairs():
    # sigma = 0: exactly the mean, before and after the first step
    sim = new_sim(frozen_tissue_cfg(mean=0.7, sigma=0.0))
    assert len(sim.neighbour_pairs()) == 48
    assert np.all(np.asarray(sim.omega()) == 0.7)
    sim.advance(1)
    assert np.all(np.asarray(sim.omega()) == 0.7)
    sim.advance(5)
    assert np.all(np.asarray(sim.omega()) == 0.7)
    # sigma > 0: one OU increment from the mean, std sigma sqrt(1 - exp(-2 dt / tau))
    mean, sigma, tau, dt = -0.3, 1.1, 0.5, 0.2
    s_inc = sigma * math.sqrt(1 - math.exp(-2 * dt / tau))
    z = []
    for seed in range(8):
        sim = new_sim(frozen_tissue_cfg(mean=mean, sigma=sigma, tau=tau).replace({"run.seed": seed}))
        assert np.all(np.asarray(sim.omega()) == mean)   # before the first step: omega0 (MODEL §5)
        sim.advance(1)
        z.extend((np.asarray(sim.omega()) - mean) / s_inc)
    z = np.array(z)
    # 384 standard-normal samples: mean within 3/sqrt(n), variance within 3 sqrt(2/n) of 1
    assert abs(z.mean()) <= 3 / math.sqrt(len(z))
    assert abs(z.var() - 1.0) <= 3 * math.sqrt(2 / len(z))


def test_lost_pair_forgets_and_new_pair_restarts_from_mean():
    """Two touching cells: let omega wander, separate them (pair lost), bring them back (new pair)."""
    Lx, Ly = 40, 64
    mean, sigma, tau, dt = 0.2, 1.0, 1000.0, 0.2
    cfg = make_cfg(domain={"Lx": Lx, "Ly": Ly}, cells={"nx": 1, "ny": 2}, box={"size": 32},
                   model=FROZEN, adhesion={"mean": mean, "sigma": sigma, "tau": tau})
    touching = np.stack([disc(Lx, Ly, (20.0, 18.0), 7.5, 2.0), disc(Lx, Ly, (20.0, 33.0), 7.5, 2.0)])
    apart = np.stack([disc(Lx, Ly, (20.0, 14.0), 7.5, 2.0), disc(Lx, Ly, (20.0, 46.0), 7.5, 2.0)])
    s_inc = sigma * math.sqrt(1 - math.exp(-2 * dt / tau))     # 0.02
    sim = new_sim(cfg, touching)
    sim.advance(400)
    w = omega_dict(sim)[(0, 1)]
    # after 400 steps the OU value has wandered ~ sigma sqrt(1 - e^{-160/1000}) ~ 0.38 from the mean
    assert abs(w - mean) > 6 * s_inc, "seed gives too small an excursion for this test; change seed"
    sim.set_fields(apart)
    sim.advance(1)
    assert pairs_set(sim) == set()
    assert len(np.asarray(sim.omega())) == 0
    sim.set_fields(touching)
    sim.advance(1)
    w_new = omega_dict(sim)[(0, 1)]
    # the returning pair starts again at omega0 plus one increment: within 5 increments of the mean
    assert abs(w_new - mean) < 5 * s_inc, (w, w_new)


def test_pins_hold_exactly_and_release_to_ou_value():
    mean, sigma, tau = 0.3, 0.8, 10.0
    pins = [{"cells": [1, 0], "omega": 3.7, "start": 1.0, "end": 3.0},     # neighbours
            {"cells": [0, 10], "omega": -2.0, "start": 0.0, "end": 100.0}]  # far apart: not touching
    a = new_sim(frozen_tissue_cfg(mean=mean, sigma=sigma, tau=tau, pins=pins))
    b = new_sim(frozen_tissue_cfg(mean=mean, sigma=sigma, tau=tau))
    assert (0, 1) in pairs_set(a)
    held = released = 0
    for k in range(1, 26):
        a.advance(1)
        b.advance(1)
        t_start = (k - 1) * 0.2                 # clock at the start of the step just taken
        # a pinned pair that is not touching is not a neighbour (the graph is geometric)
        assert (0, 10) not in pairs_set(a)
        assert pairs_set(a) == pairs_set(b)
        wa, wb = omega_dict(a), omega_dict(b)
        for p in wb:
            if p == (0, 1) and 1.0 <= t_start < 3.0 - 1e-9:
                assert wa[p] == 3.7            # held exactly inside its window
                held += 1
            else:
                # outside the window: the OU value, which kept evolving underneath the pin (the
                # unpinned twin run draws the same numbers for the same pairs): bitwise equal
                assert wa[p] == wb[p], (k, p, wa[p], wb[p])
                if p == (0, 1) and t_start >= 3.0 - 1e-9:
                    released += 1
    assert held == 10 and released > 0
    assert omega_dict(a)[(0, 1)] != 3.7


def test_pin_release_with_sigma_zero_returns_to_mean():
    pins = [{"cells": [0, 1], "omega": -1.5, "start": 0.0, "end": 1.0}]
    sim = new_sim(frozen_tissue_cfg(mean=0.6, sigma=0.0, pins=pins))
    # before the first step: the initial set, omega0 and the pins active at t = -equilibrate (MODEL §5)
    assert omega_dict(sim)[(0, 1)] == -1.5
    sim.advance(5)      # steps starting at t = 0 ... 0.8: pinned
    assert omega_dict(sim)[(0, 1)] == -1.5
    sim.advance(1)      # step starting at t = 1.0: released
    assert omega_dict(sim)[(0, 1)] == 0.6
    assert all(w == 0.6 for w in omega_dict(sim).values())
