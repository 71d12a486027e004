"""The field kernels' fused passes (mpfield/engine/kernels/fields.py): what a pass that writes phi also
makes (b(phi), A_i, the summed-area tables, the box statistics) is bitwise what the separate pass makes
of the same phi, and the right-hand side does not depend on how the cells are chunked over threads."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import make_cfg, new_sim
from mpfield.engine import energy, neighbours
from mpfield.engine import kernels as K
from mpfield.engine.kernels import boxmoves, fields
from mpfield.engine.kernels.chunks import even_bounds


@pytest.fixture(scope="module", params=["local", "cell"])
def stepped(request):
    """A 4 x 4 tissue with adhesion and adaptive boxes after 400 steps, its stepper and partner edges,
    the stepper's kernel parameters set to each velocity reading with an RHS kernel of its own
    (fields.rhs_local, fields.rhs_cell; the state is the local reading's, where cells have partners)."""
    sim = new_sim(make_cfg({"box.size": "auto", "adhesion.sigma": 1.1, "adhesion.tau": 100.0}))
    sim.advance(400)
    stp, st = sim._stepper, sim._state
    stp.params = stp.params._replace(velocity=K.VELOCITY_CODES[request.param])
    stp.fit(st.phi.shape[1], st.phi.shape[2])
    edges = stp.edges(st.origin, st.shape)
    _, ap, ao = stp.partners(st.pairs, st.omega, st.step, st.alive)
    pe = energy.partner_edges(edges, neighbours.edge_omega(edges, ap, ao, stp.n_cells))
    assert np.count_nonzero(pe.omega) > 0                 # adhesion partners: the gather and S L S run
    return stp, st, pe


def test_prepare_with_tables_equals_prepare_and_square_tables(stepped):
    stp, st, _ = stepped
    w = stp.work
    fields.prepare(st.phi, st.shape, stp.params, w.u, w.area, stp.tables, even_bounds(stp.n_cells))
    u, area, tab = w.u.copy(), w.area.copy(), stp.tables.copy()
    w.u[:] = 0.0
    fields.prepare(st.phi, st.shape, stp.params, w.u, w.area, energy.NO_TABLES, even_bounds(stp.n_cells))
    ref = np.full_like(tab, np.nan)
    fields.square_tables(st.phi, st.shape, ref)
    assert np.array_equal(u, w.u) and np.array_equal(area, w.area)
    for i, (sx, sy) in enumerate(st.shape):
        assert np.array_equal(tab[i, :sx + 1, :sy + 1], ref[i, :sx + 1, :sy + 1])


def test_predictor_makes_b_and_area_of_what_it_writes(stepped):
    stp, st, pe = stepped
    w = stp.work
    energy.rhs(st.phi, st.origin, st.shape, pe, stp.params, w, stp.k1)
    star = np.zeros_like(st.phi)
    fields.heun_predict(st.phi, st.shape, stp.k1, stp.w, 0.2, star, stp.params, w.u, w.area,
                        even_bounds(stp.n_cells))
    u, area = w.u.copy(), w.area.copy()
    fields.prepare(star, st.shape, stp.params, w.u, w.area, energy.NO_TABLES, even_bounds(stp.n_cells))
    assert np.array_equal(u, w.u) and np.array_equal(area, w.area)
    assert not np.array_equal(star, st.phi)


def test_corrector_statistics_equal_the_separate_pass(stepped):
    stp, st, pe = stepped
    w = stp.work
    energy.rhs(st.phi, st.origin, st.shape, pe, stp.params, w, stp.k1)
    phi = st.phi.copy()
    diag = np.full((stp.n_cells, K.N_DIAG), np.nan)
    fields.heun_correct(phi, st.shape, stp.k1, stp.k1, stp.w, 0.2, diag, even_bounds(stp.n_cells))
    plain = st.phi.copy()
    fields.heun_correct(plain, st.shape, stp.k1, stp.k1, stp.w, 0.2, np.zeros((0, K.N_DIAG)),
                        even_bounds(stp.n_cells))
    assert np.array_equal(phi, plain)
    ref = np.full_like(diag, np.nan)
    made, fresh = np.zeros_like(stp.plan), np.zeros_like(stp.plan)
    boxmoves.adapt_plan(phi, st.shape, stp.limits, stp.thresholds, ref, fresh, False)
    boxmoves.adapt_plan(phi, st.shape, stp.limits, stp.thresholds, diag, made, True)
    assert np.array_equal(diag, ref) and np.array_equal(made, fresh)


def test_rhs_does_not_depend_on_the_chunks(stepped):
    """fields.rhs takes the cells in the chunks of `bounds`, each with its own scratch: 1, 3 and 5
    chunks of equal counts and 3 of very unequal ones (run serially or not) give the same bits."""
    stp, st, pe = stepped
    w = stp.work
    energy._prepare(st.phi, st.origin, st.shape, stp.params, w)
    a = w.arrays
    m = 5
    wide = a._replace(tpad=np.zeros((m,) + a.tpad.shape[1:]), tP2=np.zeros((m,) + a.tP2.shape[1:]),
                      tY=np.zeros((m,) + a.tY.shape[1:]), tT=np.zeros((m,) + a.tT.shape[1:]),
                      tmu=np.zeros((m,) + a.tmu.shape[1:]))
    outs = []
    n = stp.n_cells
    for bounds in (even_bounds(n, 1), even_bounds(n, 3), even_bounds(n, 5), np.array([0, 1, n - 2, n])):
        out = np.zeros_like(st.phi)
        fields.rhs(st.phi, st.origin, st.shape, pe, stp.params, wide, out, np.asarray(bounds, np.int64))
        outs.append(out)
    assert np.any(outs[0] != 0.0)
    assert all(np.array_equal(outs[0], o) for o in outs[1:])


def test_rhs_reads_no_stale_scratch_on_mixed_boxes(stepped):
    """Boxes of different sizes in one chunk: a small box after a large one must not read what the
    large one left in the thread's scratch. Every other box is cropped by 4 and 6 sites, the scratch
    starts as NaN, and one chunk for all cells equals one fresh chunk per cell, NaN-free (stale values
    in the extended box's outer ring are allowed: they never reach the box, see _smooth_lap_smooth)."""
    stp, st, _ = stepped
    phi, shape = st.phi.copy(), st.shape.copy()
    for i in range(1, stp.n_cells, 2):
        shape[i] -= (4, 6)
        phi[i, shape[i, 0]:, :] = 0.0
        phi[i, :, shape[i, 1]:] = 0.0
    assert len({tuple(s) for s in shape}) > 1
    edges = neighbours.interaction_edges(st.origin, shape, stp.halo, stp.cfg.domain.Lx, stp.cfg.domain.Ly)
    omega = np.where(np.arange(len(edges.nbr)) % 3 == 0, 0.0, 0.8)   # partners and non-partners mixed
    omega = np.where(edges.nbr > edges.src, omega, 0.0)
    back = {(int(i), int(j)): w for i, j, w in zip(edges.src, edges.nbr, omega) if w}
    omega = np.array([back.get((min(i, j), max(i, j)), 0.0) for i, j in zip(edges.src, edges.nbr)])
    pe = energy.partner_edges(edges, omega)
    w = stp.work
    energy._prepare(phi, st.origin, shape, stp.params, w)
    a = w.arrays
    n = stp.n_cells

    def scratch(m):
        """m thread scratches of NaN, but row 0 and column 0 of the ringed copy: no pass writes them,
        they are the zero ring's near side from the allocation on (kernels.fields._copy_and_others)."""
        s = a._replace(**{k: np.full((m,) + getattr(a, k).shape[1:], np.nan)
                          for k in ("tpad", "tP2", "tY", "tT", "tmu")})
        s.tpad[:, 0, :] = 0.0
        s.tpad[:, :, 0] = 0.0
        return s

    one = np.zeros_like(phi)
    fields.rhs(phi, st.origin, shape, pe, stp.params, scratch(1), one, even_bounds(n, 1))
    each = np.zeros_like(phi)
    fields.rhs(phi, st.origin, shape, pe, stp.params, scratch(n), each, even_bounds(n, n))
    for i, (sx, sy) in enumerate(shape):
        assert np.all(np.isfinite(one[i, :sx, :sy])), i
        assert np.array_equal(one[i, :sx, :sy], each[i, :sx, :sy]), i


@pytest.mark.parametrize("form", ["regularised", "squared", "linear"])
def test_select_forms_equal_the_branches(form):
    """b written as a select (the vectorised loops) equals the branch form bit for bit, on both sides
    of every kink (0, 1, 1 + cap) and between them; so does c_adh b' as mu's loop computes it, but for
    the rounding of the cap piece."""
    code = K.FORM_CODES[form]
    c = 0.3
    kinks = np.array([0.0, 1.0, 1.0 + c])
    p = np.concatenate([np.linspace(-0.5, 1.8, 2301), kinks, np.nextafter(kinks, -1.0), np.nextafter(kinks, 2.0),
                        [-0.0, np.inf, -np.inf]])
    b = np.array([fields.adhesion_b(x, code, c) for x in p])
    bs = np.array([fields.adhesion_b_select(x, code, c) for x in p])
    assert b.tobytes() == bs.tobytes()
    # c_adh b'(phi) as mu's loop computes it (one select, no division) equals c_adh times the branch
    # form: exactly outside the cap piece [1, 1 + c] (and its ends), within rounding on it
    c_adh = 4.0
    k = fields.adhesion_db_constants(code, c_adh, c)
    db = np.array([c_adh * fields.adhesion_db(x, code, c) for x in p[np.isfinite(p)]])
    dbs = np.array([fields.adhesion_db_scaled(x, code, *k) for x in p[np.isfinite(p)]])
    x = p[np.isfinite(p)]
    cap = (x >= 1.0) & (x <= 1.0 + c + 1e-9) if form == "regularised" else np.zeros(len(x), bool)
    assert db[~cap].tobytes() == dbs[~cap].tobytes()
    assert np.all(np.abs(dbs[cap] - db[cap]) <= 8 * np.spacing(2.0 * c_adh))    # a few ulp of the largest value
    assert form != "regularised" or cap.sum() > 100
    # b's select also keeps NaN's branch (every comparison false: 1 + cap for the regularised form)
    nan_b, nan_bs = fields.adhesion_b(np.nan, code, c), fields.adhesion_b_select(np.nan, code, c)
    assert np.array([nan_b]).tobytes() == np.array([nan_bs]).tobytes()
    if form == "regularised":
        assert b.max() == 1.0 + c and b.min() == 0.0 and len(np.unique(b)) > 1000

