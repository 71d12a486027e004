"""The fused Heun stages (mpfield/engine/kernels/heun.py) against the separate kernels they replace."""

import numpy as np
import pytest

from mpfield import Config, Simulation
from mpfield.engine import energy, neighbours
from mpfield.engine.kernels import fields, heun

SMALL = {"cells": {"nx": 4, "ny": 4, "R": 6.0}, "domain": {"Lx": 64, "Ly": 56},
         "adhesion": {"sigma": 1.1, "tau": 100.0}, "time": {"equilibrate": 0.0, "duration": 100.0, "output_every": 10.0}}


@pytest.mark.parametrize("form", [0, 1, 2])
def test_select_forms_equal_the_branchy_ones_bitwise(form):
    """b and b' written with min/max/select give the same doubles as the branches, on a grid that
    crosses every piece (phi < 0, [0, 1], [1, 1 + c], beyond) and the joints themselves."""
    c = 0.1
    p = np.concatenate([np.linspace(-0.6, 1.6, 20001), [0.0, -0.0, 1.0, 1.0 + c, 1.1, np.nextafter(1.0, 2.0)]])
    for f, g in ((fields.adhesion_b, heun.adhesion_b_select), (fields.adhesion_db, heun.adhesion_db_select)):
        a = np.array([f.py_func(x, form, c) for x in p])
        b = np.array([g.py_func(x, form, c) for x in p])
        assert np.array_equal(a, b)


def _separate_step(sim):
    """One step by the separate kernels (RHS, Heun predict, RHS, Heun correct) on a copy."""
    st = sim._stepper
    s = sim._state
    edges = st.edges(s.origin, s.shape)
    _, ap, ao = st.partners(s.pairs, s.omega, s.step, s.alive)
    pe = energy.partner_edges(edges, neighbours.edge_omega(edges, ap, ao, sim.config.n_cells))
    phi = s.phi.copy()
    k1, k2, ps = np.zeros_like(phi), np.zeros_like(phi), np.zeros_like(phi)
    w = np.zeros((0,) + phi.shape[1:])
    energy.rhs(phi, s.origin, s.shape, pe, st.params, st.work, k1)
    fields.heun_predict(phi, s.shape, k1, w, sim.config.dt, ps)
    energy.rhs(ps, s.origin, s.shape, pe, st.params, st.work, k2)
    fields.heun_correct(phi, s.shape, k1, k2, w, sim.config.dt)
    return phi, pe


@pytest.mark.parametrize("velocity", ["local", "cell"])
def test_fused_stages_equal_the_separate_kernels_bitwise(velocity):
    """phi(t + dt) of the two fused stages is bitwise the one of RHS / predict / RHS / correct, and
    the b(phi), A_i and box statistics they leave are those of prepare and the box-stats pass."""
    sim = Simulation(Config.from_dict({**SMALL, "model": {"velocity": velocity}}))
    sim.advance(40)                                      # partners, resized boxes
    st, s = sim._stepper, sim._state
    ref, pe = _separate_step(sim)
    st.fit(s.phi.shape[1], s.phi.shape[2])
    st._carry = None
    phi0 = s.phi.copy()
    st._heun_fused(s, pe, sim.config.dt)
    assert np.array_equal(s.phi, ref)
    u, area = np.zeros_like(ref), np.zeros(len(ref))
    fields.prepare(ref, s.shape, st.params, u, area)
    n = len(ref)
    for i in range(n):
        sx, sy = s.shape[i]
        assert np.array_equal(st.u_cur[i, :sx, :sy], u[i, :sx, :sy])
    assert np.array_equal(st.area_cur, area)
    diag = np.zeros_like(st.diag)
    plan = np.zeros_like(st.plan)
    fields.recentre_plan(ref, s.shape, diag, plan, False)
    assert np.array_equal(st.diag, diag, equal_nan=True)
    assert not np.array_equal(phi0, ref)


def test_carried_b_and_area_follow_moves_and_resizes():
    """After steps in which boxes move and grow, the b(phi) and A_i carried into the next step equal a
    fresh computation (else the next step's adhesion and area terms would use stale values)."""
    sim = Simulation(Config.from_dict({**SMALL, "cells": {"nx": 4, "ny": 4, "R": 8.0},   # the quickstart's
                                       "domain": {"Lx": 60, "Ly": 52}}))               # boxes resize by step ~630
    st = sim._stepper
    moved = 0
    checked = 0
    for _ in range(900):
        if moved >= 3 and checked > 50:
            break
        before = sim.box_shapes(), sim.origins()
        sim.advance(1)
        moved += int(not (np.array_equal(before[0], sim.box_shapes()) and np.array_equal(before[1], sim.origins())))
        s = sim._state
        if st._carry_valid(s):
            checked += 1
            u, area = np.zeros_like(s.phi), np.zeros(len(s.phi))
            fields.prepare(s.phi, s.shape, st.params, u, area)
            assert np.array_equal(st.area_cur, area)
            for i in range(len(s.phi)):
                sx, sy = s.shape[i]
                assert np.array_equal(st.u_cur[i, :sx, :sy], u[i, :sx, :sy])
    assert moved >= 3 and checked > 50
