"""RBCs in the periodic channel: scene, spring coupling (Eq. 7), the two integrators, guards.

Coarse cases (d0 = l0 = 0.5 µm, 38-node membrane relaxed with the continuum-equivalent
constants k_l = 1e-7, k_b = 2.5e-10 N m, see benchmarks/compare_integrators.py) keep the
file fast; the number-density statistics are checked at the paper's resolution too.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hctsweep.physics import membrane as mem
from hctsweep.analysis import metrics
from hctsweep.mps import operators as mps
from hctsweep.mps import neighbors
from hctsweep.config import ConfigError, load_config
from hctsweep.scheme.coupling import unwrapped_rings
from hctsweep.errors import SimulationError, UserError
from hctsweep.kernels import coupling as kc
from hctsweep.scenes.rbc import periodic_rbc_channel, rbc_pitch, segment_distance
from hctsweep.scheme.solver import Simulation
from hctsweep.state import INNER, MEMBRANE, PLASMA

from conftest import ROOT

SHAPE = ROOT / "results" / "shape" / "rbc_shape.nc"
COARSE = ["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6",
          "membrane.k_l=1.0e-7", "membrane.k_b=2.5e-10"]


def coarse(*extra):
    return load_config(overrides=COARSE + list(extra))


def number_density_ratio(st, geo):
    nl = neighbors.build(st.x, st.y, 2.1 * geo.d0, periodic_x=True, x_min=geo.x_min, x_max=geo.x_max)
    n0, _ = mps.lattice_constants(2.1)
    return mps.number_density(nl, 2.1 * geo.d0)[st.fluid] / n0


# --------------------------------------------------------------------------- scene
@pytest.mark.parametrize("hct", [0.1, 0.245, 0.49])
def test_initial_number_density_has_no_holes_or_overlaps(hct):
    # measured (area carving, 100 smoothing passes): min 0.889-0.902, max 1.161-1.164 at the
    # paper's resolution; the raw carved lattice reaches 0.43-2.0
    # the workflow's rest-shape file when present, else the same shape relaxed here (L-BFGS)
    cfg = load_config()
    st, geo, info = periodic_rbc_channel(cfg, hct, n_pitch=2, shape_path=SHAPE if SHAPE.exists() else None)
    r = number_density_ratio(st, geo)
    assert 0.85 < r.min() and r.max() < 1.2, (r.min(), r.max())
    # the particle count is the lattice's, and each RBC holds the particles its area needs
    assert st.fluid.sum() == round(geo.length / geo.dx) * geo.ny
    n_inner = np.bincount(st.rbc[st.kind == INNER])
    target = info.area0 / (geo.dx * geo.d0) - 0.5 * cfg.membrane.n_particles
    assert np.all(np.abs(n_inner - target) <= 1.0)
    assert st.rings.n_rings == 2 and np.all(st.kind[st.rings.idx] == MEMBRANE)
    # nothing sits on a membrane: every fluid particle keeps > 0.3 d0 from the polyline
    xm, ym = unwrapped_rings(st.x, st.y, st.rings, geo.length)
    other = (st.kind == PLASMA) | (st.kind == INNER)
    for r_ in range(2):
        a, b = st.rings.ptr[r_], st.rings.ptr[r_ + 1]
        dx = st.x[other] - xm[a]
        dx -= geo.length * np.floor(dx / geo.length + 0.5)
        d = segment_distance(dx + xm[a], st.y[other], xm[a:b], ym[a:b])
        assert d.min() > 0.3 * geo.d0


def test_coarse_initial_number_density():
    # measured: 0.909-0.962 / 1.07-1.19 at d0 = 0.5 µm
    for hct in (0.245, 0.49):
        st, geo, _ = periodic_rbc_channel(coarse(), hct)
        r = number_density_ratio(st, geo)
        assert 0.85 < r.min() and r.max() < 1.25


def test_pitch_and_refused_hematocrit():
    cfg = load_config()
    assert rbc_pitch(cfg, 0.10) == pytest.approx(22.0e-6, rel=0.01)
    assert rbc_pitch(cfg, 0.49) == pytest.approx(4.49e-6, rel=0.01)
    with pytest.raises(UserError, match=r"largest Hct this geometry holds is 0\.\d+"):
        periodic_rbc_channel(coarse(), 0.7)
    with pytest.raises(UserError, match="hct"):
        rbc_pitch(cfg, 1.2)


def test_box_holds_the_fewest_whole_pitches_that_reach_the_box_length():
    from hctsweep.scenes.rbc import box_pitches

    cfg = load_config()  # geometry.rbc_box_length 1.5 D, rbc_pitches 1
    D = cfg.geometry.gap
    # the default sweep's box hematocrits: 1, 2, 2, 3, 3 pitches
    assert [box_pitches(cfg, h) for h in (0.083, 0.167, 0.254, 0.344, 0.425)] == [1, 2, 2, 3, 3]
    for h in (0.083, 0.167, 0.254, 0.344, 0.425):
        n, d = box_pitches(cfg, h), rbc_pitch(cfg, h)
        assert (n - 1) * d < 1.5 * D <= n * d * (1 + 1e-9)
    # a pitch that divides the length exactly needs no extra one
    h2 = cfg.s0 / (D * 0.75 * D)  # d_RBC = 0.75 D: two pitches are 1.5 D
    assert box_pitches(cfg, h2) == 2
    # rbc_pitches is the floor; a zero length leaves it alone
    assert box_pitches(load_config(overrides=["geometry.rbc_pitches=4"]), 0.083) == 4
    assert box_pitches(load_config(overrides=["geometry.rbc_box_length=0"]), 0.425) == 1


def test_rbc_offset_moves_the_rbcs_and_not_the_lattice():
    st0, geo0, _ = periodic_rbc_channel(coarse(), 0.3, n_pitch=2)
    st1, geo1, _ = periodic_rbc_channel(coarse("geometry.rbc_offset=0.5"), 0.3, n_pitch=2)
    m0, m1 = st0.kind == MEMBRANE, st1.kind == MEMBRANE
    assert geo1 == geo0 and m0.sum() == m1.sum()
    dx = np.mod(st1.x[m1] - st0.x[m0] + 0.5 * geo0.length, geo0.length) - 0.5 * geo0.length
    assert np.allclose(dx, 0.5 * geo0.d0, rtol=0, atol=1e-15) and np.array_equal(st1.y[m1], st0.y[m0])
    # the same lattice and particle count (geo1 == geo0 above): only the carving differs
    assert st1.fluid.sum() == st0.fluid.sum()


def test_state_keeps_ring_topology_consistent():
    st, _, _ = periodic_rbc_channel(coarse(), 0.3, n_pitch=2)
    xy = np.column_stack([st.x[st.rings.idx], st.y[st.rings.idx]])
    order = np.random.default_rng(1).permutation(st.n)
    st.permute(order)
    np.testing.assert_array_equal(np.column_stack([st.x[st.rings.idx], st.y[st.rings.idx]]), xy)
    keep = np.ones(st.n, bool)
    keep[np.flatnonzero(st.kind == PLASMA)[:10]] = False
    st.keep(keep)
    np.testing.assert_array_equal(np.column_stack([st.x[st.rings.idx], st.y[st.rings.idx]]), xy)
    drop_part = np.ones(st.n, bool)
    drop_part[st.rings.idx[3]] = False
    with pytest.raises(ValueError, match="ring 0"):
        st.copy().keep(drop_part)


# ------------------------------------------------------------------ stiffness / solve
def _ring(n=24, seed=0, stretch=1.04):
    rng = np.random.default_rng(seed)
    x, y = mem.circle(n, 3e-6, 0.0)
    x = x * stretch + rng.normal(0, 0.003e-6, n)
    y = y * stretch + rng.normal(0, 0.003e-6, n)
    l0 = float(np.mean(np.hypot(np.roll(x, -1) - x, np.roll(y, -1) - y))) / stretch
    return x, y, l0


def _band_matrix(band, n):
    K = np.zeros((2 * n, 2 * n))
    for a in range(n):
        for o in range(kc.BAND_OFFSETS):
            b = (a + o - 2) % n
            K[2 * a:2 * a + 2, 2 * b:2 * b + 2] += band[a, o]
    return K


def test_gauss_newton_stiffness_is_the_hessian_where_it_should_be():
    # stretch springs all under tension: the Gauss-Newton stiffness is the exact Hessian of E_l
    x, y, l0 = _ring()
    n = x.size
    ptr = np.array([0, n], np.int64)
    band = np.empty((n, kc.BAND_OFFSETS, 2, 2))
    kc.gauss_newton_band(x, y, ptr, l0, 5e-8, 0.0, 1.0, band)
    K = _band_matrix(band, n)
    rings = mem.single_ring(n)
    h = 1e-4 * l0
    H = np.zeros_like(K)
    for c in range(2 * n):
        xp, yp, xm_, ym_ = x.copy(), y.copy(), x.copy(), y.copy()
        (xp if c % 2 == 0 else yp)[c // 2] += h
        (xm_ if c % 2 == 0 else ym_)[c // 2] -= h
        _, fxp, fyp = mem.stretch_energy_forces(xp, yp, rings, l0, 5e-8)
        _, fxm, fym = mem.stretch_energy_forces(xm_, ym_, rings, l0, 5e-8)
        H[:, c] = -np.column_stack([fxp - fxm, fyp - fym]).ravel() / (2 * h)
    np.testing.assert_allclose(K, H, atol=1e-6 * np.abs(H).max())
    # with bending: symmetric positive semi-definite, rigid translations in its null space
    kc.gauss_newton_band(x, y, ptr, l0, 5e-8, 5e-10, 1.0, band)
    K = _band_matrix(band, n)
    np.testing.assert_allclose(K, K.T, atol=1e-9 * np.abs(K).max())
    assert np.linalg.eigvalsh(K).min() > -1e-9 * np.abs(K).max()
    np.testing.assert_allclose(K @ np.tile([1.0, 0.0], n), 0.0, atol=1e-9 * np.abs(K).max())


def _coupled_stiffness(memc):
    """dt²/m K of the last coupled solve, dense, in local (node, component) order, with the
    area term's rank-1 block of each ring."""
    n = memc._mrow.size
    K = np.zeros((2 * n, 2 * n))
    for r in range(memc.rings.n_rings):
        a, b = memc._local_ptr[r], memc._local_ptr[r + 1]
        g = memc._gvec[a:b].ravel()
        K[2 * a:2 * b, 2 * a:2 * b] = _band_matrix(memc._band[a:b], b - a) + memc._crank[r] * np.outer(g, g)
    return K


def test_coupled_pcg_matches_a_direct_solve():
    st, geo, _ = periodic_rbc_channel(coarse(), 0.3, n_pitch=2)
    sim = Simulation(coarse(), st, geo, drive="body_force")
    sim.step(2.5e-6)  # builds the stiffness at the current positions
    memc = sim.membrane
    m = int(st.fluid.sum())
    rng = np.random.default_rng(3)
    A = sp.random(m, m, density=4.0 / m, random_state=4)
    A = (A + A.T) * 0.5
    A = sp.csr_matrix(A + sp.diags(np.asarray(abs(A).sum(axis=1)).ravel() + 1.0))
    A.sort_indices()
    unk = np.flatnonzero(st.fluid)
    ru, rv = rng.normal(size=m), rng.normal(size=m)
    dt = 2.5e-6
    memc.accelerations(st)
    uu, vv, info = memc.solve_coupled(A, unk, ru, rv, dt, np.zeros(m), np.zeros(m))
    # assemble the same operator densely-by-blocks and solve directly
    mrow = memc._mrow
    n = mrow.size
    K = _coupled_stiffness(memc)
    rows = np.column_stack([mrow, m + mrow]).ravel()  # local dof 2a + c -> global row c m + mrow[a]
    P = sp.csr_matrix((np.ones(2 * n), (rows, np.arange(2 * n))), shape=(2 * m, 2 * n))
    M = sp.block_diag([A, A]) + P @ sp.csr_matrix(K) @ P.T
    ref = spla.spsolve(M.tocsc(), np.concatenate([ru, rv]))
    np.testing.assert_allclose(np.concatenate([uu, vv]), ref, rtol=0, atol=1e-6 * np.abs(ref).max())
    assert info["iterations"] < 200
    # the threaded CG sums in fixed chunks: the same iterates bit for bit with 1 and 2 threads
    import numba

    before = numba.get_num_threads()
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            u2, v2, info2 = memc.solve_coupled(A, unk, ru, rv, dt, np.zeros(m), np.zeros(m))
            np.testing.assert_array_equal(u2, uu)
            np.testing.assert_array_equal(v2, vv)
            assert info2["iterations"] == info["iterations"]
    finally:
        numba.set_num_threads(before)


def test_ring_smoothing_removes_the_alternating_mode_and_keeps_the_sum():
    from hctsweep.kernels.membrane import ring_smooth

    rng = np.random.default_rng(5)
    ptr = np.array([0, 38, 114], np.int64)
    idx = rng.permutation(200)[:114].astype(np.int64)  # ring nodes among other particles
    u, v = rng.normal(size=200), rng.normal(size=200)
    fu, fv = u.copy(), v.copy()
    ring_smooth(fu, fv, idx, ptr)
    for a, b in zip(ptr[:-1], ptr[1:]):
        ii = idx[a:b]
        for c, f in ((u, fu), (v, fv)):
            np.testing.assert_allclose(f[ii], 0.25 * (np.roll(c[ii], 1) + 2 * c[ii] + np.roll(c[ii], -1)),
                                       rtol=0, atol=1e-14)
            assert f[ii].sum() == pytest.approx(c[ii].sum(), rel=1e-12)
    off = np.setdiff1d(np.arange(200), idx)
    np.testing.assert_array_equal(fu[off], u[off])
    # on a ring of n nodes the alternating mode goes, m = 2 waves keeps (1 + cos(4 pi/n))/2
    ii, n = idx[38:114], 76
    phase = 2 * np.pi * np.arange(n) / n
    for mode, factor in ((n // 2, 0.0), (2, 0.5 * (1 + np.cos(4 * np.pi / n)))):
        gu, gv = np.zeros(200), np.zeros(200)
        gu[ii] = np.cos(mode * phase)
        ring_smooth(gu, gv, idx, ptr)
        np.testing.assert_allclose(gu[ii], factor * np.cos(mode * phase), atol=1e-12)


def test_membrane_correction_is_smoothed_and_area_neutral():
    """Implicit springs: the membrane particles' pressure correction, 1-2-1 along each ring
    and without a first-order change of any ring's area; each ring's momentum and a rigid
    motion kept, every other particle's correction untouched; the explicit (paper)
    integrator corrects membrane particles as fluid."""
    cfg = coarse()
    st, geo, _ = periodic_rbc_channel(cfg, 0.3, n_pitch=2)
    sim = Simulation(cfg, st, geo, drive="body_force")
    memc = sim.membrane
    r = memc.rings
    xm, ym = memc.unwrapped(st)
    rng = np.random.default_rng(5)
    cu, cv = rng.normal(size=st.n), rng.normal(size=st.n)
    fu, fv = cu.copy(), cv.copy()
    memc.smooth_correction(st, fu, fv)
    for k in range(r.n_rings):
        sl = slice(r.ptr[k], r.ptr[k + 1])
        ii, x, y = r.idx[sl], xm[sl], ym[sl]
        gx, gy = 0.5 * (np.roll(y, -1) - np.roll(y, 1)), 0.5 * (np.roll(x, 1) - np.roll(x, -1))
        before = gx @ cu[ii] + gy @ cv[ii]
        assert abs(before) > 1e-9 * np.hypot(gx, gy).sum()
        assert abs(gx @ fu[ii] + gy @ fv[ii]) < 1e-12 * abs(before) + 1e-18
        assert fu[ii].sum() == pytest.approx(cu[ii].sum(), rel=1e-10)
        assert fv[ii].sum() == pytest.approx(cv[ii].sum(), rel=1e-10)
    off = np.ones(st.n, bool)
    off[r.idx] = False
    np.testing.assert_array_equal(fu[off], cu[off])
    np.testing.assert_array_equal(fv[off], cv[off])
    # a rigid translation passes unchanged
    tu, tv = np.full(st.n, 0.3), np.full(st.n, -0.2)
    memc.smooth_correction(st, tu, tv)
    np.testing.assert_allclose(tu, 0.3, atol=1e-14)
    np.testing.assert_allclose(tv, -0.2, atol=1e-14)
    # the step's hook applies it; the explicit integrator's does not
    gu, gv = cu.copy(), cv.copy()
    for h in sim.hooks:
        h.filter_correction(sim, gu, gv)
    np.testing.assert_array_equal(gu, fu)
    ecfg = coarse("numerics.integrator=explicit")
    st2, geo2, _ = periodic_rbc_channel(ecfg, 0.3, n_pitch=2)
    explicit = Simulation(ecfg, st2, geo2, drive="body_force")
    gu, gv = cu.copy(), cv.copy()
    for h in explicit.hooks:
        h.filter_correction(explicit, gu, gv)
    np.testing.assert_array_equal(gu, cu)


# ------------------------------------------------------------------ momentum balance
def test_spring_forces_are_internal_and_a_stretched_rbc_relaxes():
    # the equilibrium pressure of numerics.initial_pressure is for relaxed shapes (see scheme/solver.py)
    cfg = coarse("numerics.initial_pressure=zero")
    st, geo, info = periodic_rbc_channel(cfg, 0.245)
    # stretch the membrane by 3 % about its centroid (inner fluid untouched)
    xm, ym = unwrapped_rings(st.x, st.y, st.rings, geo.length)
    m0 = metrics.rbc_measures(st, info.h0, geo.length)
    cx, cy = m0["xc"][0], m0["yc"][0]
    st.x[st.rings.idx] = np.mod(cx + 1.03 * (xm - cx), geo.length)
    st.y[st.rings.idx] = cy + 1.03 * (ym - cy)
    sim = Simulation(cfg, st, geo, drive="body_force", body_force=0.0)
    sim.membrane.area0 = sim.membrane.area0 / 1.03**2  # the area term's reference: the inner fluid's
    ax, ay, _ = sim.membrane.accelerations(st)
    f = sim.membrane.mass * np.array([ax.sum(), ay.sum()])
    scale = sim.membrane.mass * np.abs(ax).max()
    assert np.all(np.abs(f) < 1e-9 * scale), "spring forces must sum to zero (internal forces)"
    torque = sim.membrane.mass * ((st.x - cx) * ay - (st.y - cy) * ax).sum()
    assert abs(torque) < 1e-9 * scale * 1e-5
    strain0 = np.abs(sim.membrane.measures(st)[0]).mean()
    assert strain0 == pytest.approx(0.03, abs=0.003)
    for _ in range(20):
        sim.step(2.5e-6)
    strain, _, area, _ = sim.membrane.measures(st)
    strain1 = np.abs(strain).mean()
    assert strain1 < 0.05 * strain0, (strain0, strain1)  # measured 0.03 -> 3.3e-4
    # the area is the inner fluid's again (measured within 1.2e-5 after 10 steps)
    assert abs(area[0] / sim.membrane.area0[0] - 1.0) < 1e-3
    # internal forces do not move the RBC: its centroid stays where it was (measured 0.004 d0)
    m = metrics.rbc_measures(st, info.h0, geo.length)
    dx = (m["xc"][0] - cx + 0.5 * geo.length) % geo.length - 0.5 * geo.length
    assert np.hypot(dx, m["yc"][0] - cy) < 0.05 * geo.d0


# ---------------------------------------------------------------- integrators/guards
def test_implicit_is_stable_at_2p5us_where_explicit_springs_blow_up():
    dt = 2.5e-6
    st, geo, _ = periodic_rbc_channel(coarse(), 0.245)
    sim = Simulation(coarse(), st, geo, drive="flow_rate")
    for _ in range(40):
        sim.step(dt)
    strain, _, _, drift = sim.membrane.measures(st)
    assert np.abs(strain).max() < 0.01 and abs(drift[0]) < 0.01
    # explicit springs (with the implicit viscosity, so that only the springs are explicit)
    cfg = coarse("numerics.integrator=explicit")
    st, geo, _ = periodic_rbc_channel(cfg, 0.245)
    sim = Simulation(cfg, st, geo, drive="flow_rate")
    assert sim.choose_dt()[1] == "springs" and sim.choose_dt()[0] < 2e-8
    # the membrane flies apart within a step or two: a membrane guard, or the PPE finds a
    # particle cut off from the fluid (step 1 with the number-density radius 2.75 d0)
    blow_up = r"step \d+, t = .* s: (membrane (strain|bending angle) .* of RBC 0 at|number-density collapse)"
    with pytest.raises(SimulationError, match=blow_up):
        for _ in range(40):
            sim.step(dt)


def test_area_guard_names_the_rbc():
    cfg = coarse("numerics.guard_area_drift=1e-6", "membrane.k_area=0")
    st, geo, _ = periodic_rbc_channel(cfg, 0.245)
    sim = Simulation(cfg, st, geo, drive="flow_rate")
    with pytest.raises(SimulationError, match=r"step 1, t = .* s: area of RBC 0 drifted by .*numerics.guard_area_drift"):
        for _ in range(20):
            sim.step(2.5e-6)


def test_implicit_integrator_needs_implicit_viscosity():
    cfg = coarse("numerics.viscosity=explicit")
    st, geo, _ = periodic_rbc_channel(cfg, 0.245)
    with pytest.raises(ConfigError, match="numerics.integrator"):
        Simulation(cfg, st, geo, drive="flow_rate")


def test_area_is_conserved_over_a_short_run():
    # 0.02 T0 of flow from rest at dt = 2.5 µs; measured drift < 1e-5 with the area term,
    # -1.8 % (0.016 T0) without it (numerics in scheme/coupling.py's docstring)
    cfg = coarse()
    st, geo, info = periodic_rbc_channel(cfg, 0.245)
    sim = Simulation(cfg, st, geo, drive="flow_rate")
    for _ in range(65):
        sim.step(2.5e-6)
    m = metrics.rbc_measures(st, info.h0, geo.length)
    assert abs(m["area"][0] / info.area0 - 1.0) < 0.01
    assert m["eps"][0] > 0.01  # the RBC did deform
    assert m["u"][0] == pytest.approx(cfg.fluid.inlet_velocity, rel=0.3)


def test_density_correction_is_position_by_default():
    cfg = coarse()
    assert cfg.numerics.density_correction == "position"
    st, geo, _ = periodic_rbc_channel(cfg, 0.245)
    assert Simulation(cfg, st, geo, drive="flow_rate").density_by_position


@pytest.mark.parametrize("form", ["incremental", "full"])
@pytest.mark.parametrize("mode", ["velocity", "position"])
def test_density_correction_by_position_stays_out_of_pressure_and_velocity(mode, form):
    # one step from the same state with the density term of the mixed source on and off:
    # density_correction = position must give the same velocities and pressure (the term
    # only moves particles, and it must move them); velocity mode changes the velocities
    states = []
    for alpha in (0.2, 0.0):
        cfg = coarse(f"numerics.density_correction={mode}", f"numerics.pressure={form}",
                     f"mps.relaxation={alpha}", "mps.relaxation_time=0")
        st, geo, _ = periodic_rbc_channel(cfg, 0.245)
        sim = Simulation(cfg, st, geo, drive="flow_rate")
        sim.step(2.5e-6)
        states.append(sim.state)
    a, b = states
    fl = a.fluid
    du = np.abs(a.u - b.u)[fl].max()
    dx = np.abs(a.x - b.x)[fl].max()
    if mode == "position":
        assert du < 1e-9 * np.abs(a.u[fl]).max()
        np.testing.assert_allclose(a.p[fl], b.p[fl], rtol=0, atol=1e-9 * np.abs(b.p[fl]).max())
        assert dx > 1e-3 * geo.d0  # the term moved the particles (measured 0.016 d0)
    else:
        assert du > 1e-2 * np.abs(a.u[fl]).max()  # (measured: 23 % of max |u| at alpha 0.2)


def test_relaxation_time_sets_the_weight_of_the_position_correction():
    # mps.relaxation_time tau: alpha = min(1, dt / tau) at every step with the position
    # form (a step with tau = dt / 0.2 is the step with the fixed weight 0.2, and a different
    # dt changes alpha), the fixed mps.relaxation with the velocity form
    dt = 2.5e-6
    runs = {}
    for key, sets in {"tau": ("mps.relaxation_time=1.25e-5", "mps.relaxation=0.01"),
                      "alpha": ("mps.relaxation_time=0", "mps.relaxation=0.2"),
                      "tau_x2": ("mps.relaxation_time=2.5e-5", "mps.relaxation=0.2")}.items():
        cfg = coarse("numerics.density_correction=position", *sets)
        st, geo, _ = periodic_rbc_channel(cfg, 0.245)
        sim = Simulation(cfg, st, geo, drive="flow_rate")
        sim.step(dt)
        runs[key] = sim
    assert runs["tau"].relaxation_weight(dt) == pytest.approx(0.2)
    assert runs["tau"].relaxation_weight(1e-4) == 1.0
    assert runs["alpha"].relaxation_weight(1e-7) == 0.2
    a, b, c = (runs[k].state for k in ("tau", "alpha", "tau_x2"))
    np.testing.assert_array_equal(a.x, b.x)
    assert np.abs(a.x - c.x)[a.fluid].max() > 1e-4 * geo.d0
    cfg = coarse("numerics.density_correction=velocity", "mps.relaxation_time=1.25e-5", "mps.relaxation=0.01")
    st, geo, _ = periodic_rbc_channel(cfg, 0.245)
    assert Simulation(cfg, st, geo, drive="flow_rate").relaxation_weight(dt) == 0.01


@pytest.mark.parametrize("form", ["incremental", "full"])
def test_full_pressure_form_solves_for_the_pressure_itself(form):
    # numerics.pressure = full: the step does not depend on the pressure it starts from
    # (only as the solver's warm start), the incremental form carries it in the predictor
    cfg = coarse(f"numerics.pressure={form}")
    sims = []
    for _ in range(2):
        st, geo, _ = periodic_rbc_channel(cfg, 0.245)
        sim = Simulation(cfg, st, geo, drive="flow_rate")
        for _ in range(5):
            sim.step(2.5e-6)
        sims.append(sim)
    a, b = (s.state for s in sims)
    np.testing.assert_array_equal(a.u, b.u)
    u5 = a.u.copy()
    b.p = b.p + np.random.default_rng(0).normal(0.0, 10.0, b.n)  # 10 Pa of noise
    for s in sims:
        s.step(2.5e-6)
    change = np.abs(a.u - u5)[a.fluid].max()
    diff = np.abs(a.u - b.u)[a.fluid].max()
    if form == "full":
        assert diff < 1e-3 * change
        assert a.p[a.fluid].std() == pytest.approx(b.p[b.fluid].std(), rel=1e-3)
    else:
        assert diff > 0.1 * change
