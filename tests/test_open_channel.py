"""Open plasma channel: consistent operators, pressure transport, open boundaries."""

import numpy as np
import pytest

from hctsweep import metrics, mps, neighbors
from hctsweep.config import load_config
from hctsweep.scenes.channel import open_channel
from hctsweep.solver import Simulation, corrected_divergence, corrected_gradient
from hctsweep.state import INTERIOR, OUTFLOW


def sheared_lattice(n=24, d0=1.0, shift=0.37, jitter=0.05, seed=0):
    """A square lattice whose rows are shifted by ``shift * row`` (a sheared crystal), jittered."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x = (i + shift * j) % n * d0 + jitter * d0 * rng.standard_normal(i.shape)
    y = j * d0 + jitter * d0 * rng.standard_normal(i.shape)
    return x.ravel(), y.ravel()


def test_corrected_operators_are_exact_for_linear_fields_on_a_sheared_lattice():
    x, y = sheared_lattice()
    re = 2.1
    n0, _ = mps.lattice_constants(2.1)
    nl = neighbors.build(x, y, 3.1)
    inner = (x > 4) & (x < 19) & (y > 4) & (y < 19)
    mask = np.ones(x.size, bool)
    gx, gy = corrected_gradient(nl, 2.0 * x - 3.0 * y + 1.0, re, n0, mask)
    np.testing.assert_allclose(gx[inner], 2.0, atol=1e-10)
    np.testing.assert_allclose(gy[inner], -3.0, atol=1e-10)
    # a shear flow is divergence free: the plain MPS divergence is not zero on this lattice
    u, v = 0.7 * y, np.zeros_like(y)
    div = corrected_divergence(nl, u, v, re, n0, mask)
    np.testing.assert_allclose(div[inner], 0.0, atol=1e-10)
    plain = mps.divergence(nl, u, v, re, n0)
    assert np.abs(plain[inner]).max() > 1e-3
    div = corrected_divergence(nl, 0.3 * x + 0.1 * y, -0.5 * y + 0.2 * x, re, n0, mask)
    np.testing.assert_allclose(div[inner], -0.2, atol=1e-10)


def test_corrected_gradient_falls_back_for_an_isolated_pair():
    x, y = np.array([0.0, 1.0]), np.array([0.0, 0.0])
    nl = neighbors.build(x, y, 3.1)
    n0, _ = mps.lattice_constants(2.1)
    gx, gy = corrected_gradient(nl, np.array([0.0, 1.0]), 2.1, n0, np.ones(2, bool))
    assert np.all(np.isfinite(gx)) and np.all(np.isfinite(gy))


def test_open_channel_starts_from_the_developed_pressure():
    cfg = load_config(overrides=["geometry.spacing=0.5e-6"])
    st, geo = open_channel(cfg)
    fl = (st.kind <= 2) & (st.zone == INTERIOR)
    grad = 12 * cfg.fluid.viscosity * cfg.fluid.inlet_velocity / geo.gap**2
    np.testing.assert_allclose(st.p[fl], grad * (geo.length - st.x[fl]))
    assert np.all(st.p[st.zone == OUTFLOW] == 0.0)


def test_outflow_buffer_takes_the_interior_profile():
    cfg = load_config(overrides=["geometry.spacing=0.5e-6", "fluid.inlet_profile=poiseuille"])
    st, geo = open_channel(cfg)
    sim = Simulation(cfg, st, geo)
    s = sim.state
    s.u[(s.kind <= 2) & (s.zone == INTERIOR)] *= 1.1
    s.v[s.zone == OUTFLOW] = 1e-3
    sim.bounds.impose_outflow(s)
    out = (s.kind <= 2) & (s.zone == OUTFLOW)
    u0 = cfg.fluid.inlet_velocity
    expect = 1.1 * 6 * u0 * s.y[out] * (geo.gap - s.y[out]) / geo.gap**2
    np.testing.assert_allclose(s.u[out], expect, rtol=1e-9)
    assert np.all(s.v[out] == 0.0)


@pytest.mark.slow
def test_open_poiseuille_channel_is_stable_and_conserves_the_flow_rate():
    # d0 = 0.5 um, ~t/T0 = 0.2: before the fixes the flow rate swung by +-20 % along the
    # channel within 30 steps and particles detached at the outlet
    cfg = load_config(overrides=["geometry.spacing=0.5e-6", "fluid.inlet_profile=poiseuille"])
    st, geo = open_channel(cfg)
    n0 = int(st.fluid.sum())
    sim = Simulation(cfg, st, geo)
    u0, D, L = cfg.fluid.inlet_velocity, geo.gap, geo.length
    dp0 = metrics.poiseuille_dp(cfg.fluid.viscosity, u0, L / 3, D)
    stations = (0.1, 0.33, 0.5, 0.67, 0.9)
    dps, qs, umax = [], [], 0.0
    for k in range(280):
        sim.step()
        s = sim.state
        m = (s.kind <= 2) & (s.zone == INTERIOR)
        umax = max(umax, float(np.hypot(s.u[m], s.v[m]).max()))
        if k >= 180:
            dps.append(metrics.pressure_drop(s, L, 2 * geo.d0))
            qs.append([s.u[m & (np.abs(s.x - xc * L) < 5 * geo.d0)].sum() * geo.d0 / 10 / (u0 * D)
                       for xc in stations])
    assert umax < 2.5 * u0
    for xc, q in zip(stations, np.mean(qs, axis=0)):
        assert q == pytest.approx(1.0, abs=0.02), f"flow rate at x = {xc} L: {q:.3f} u0 D"
    assert np.mean(dps) == pytest.approx(dp0, rel=0.03)
    assert n0 + s.n_spawned - s.n_removed == int(s.fluid.sum())
