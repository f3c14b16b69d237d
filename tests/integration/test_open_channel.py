"""Open plasma channel: developed start, pressure transport, open boundaries, the two inlets
(the corrected operators: tests/unit/test_corrected_operators.py)."""

import numpy as np
import pytest

from hctsweep.analysis import metrics
from hctsweep.mps import neighbors
from hctsweep.config import load_config
from hctsweep.errors import SimulationError
from hctsweep.scheme.projection import gradient_masks, ppe_roles
from hctsweep.scenes.channel import open_channel
from hctsweep.scheme.options import resolve_density_correction, resolve_inlet_pressure
from hctsweep.scheme.solver import Simulation
from hctsweep.state import DUMMY, INFLOW, INTERIOR, OUTFLOW, WALL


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


#: stations (x / L) where the open-channel tests measure the flow rate
STATIONS = (0.1, 0.33, 0.5, 0.67, 0.9)


def _run_open_channel(cfg, geo, sim, steps, start):
    """Step ``sim``; return the largest interior speed, the mean Δp over the middle third and
    the mean u-flux at :data:`STATIONS` (in u0 D, over 10 d0 wide slabs) from step ``start`` on."""
    u0, D, L, d0 = cfg.fluid.inlet_velocity, geo.gap, geo.length, geo.d0
    dps, qs, umax = [], [], 0.0
    for k in range(steps):
        sim.step()
        s = sim.state
        m = (s.kind <= 2) & (s.zone == INTERIOR)
        umax = max(umax, float(np.hypot(s.u[m], s.v[m]).max()))
        if k >= start:
            dps.append(metrics.pressure_drop(s, L, 2 * d0))
            qs.append([s.u[m & (np.abs(s.x - xc * L) < 5 * d0)].sum() * d0 / 10 / (u0 * D) for xc in STATIONS])
    return umax, float(np.mean(dps)), np.mean(qs, axis=0)


@pytest.mark.slow
def test_open_poiseuille_channel_is_stable_and_conserves_the_flow_rate():
    # d0 = 0.5 um, ~t/T0 = 0.2: before the fixes the flow rate swung by +-20 % along the
    # channel within 30 steps and particles detached at the outlet
    cfg = load_config(overrides=["geometry.spacing=0.5e-6", "fluid.inlet_profile=poiseuille"])
    st, geo = open_channel(cfg)
    n0 = int(st.fluid.sum())
    sim = Simulation(cfg, st, geo)
    umax, dp, qs = _run_open_channel(cfg, geo, sim, 280, 180)
    s = sim.state
    assert umax < 2.5 * cfg.fluid.inlet_velocity
    for xc, q in zip(STATIONS, qs):
        assert q == pytest.approx(1.0, abs=0.02), f"flow rate at x = {xc} L: {q:.3f} u0 D"
    assert dp == pytest.approx(metrics.poiseuille_dp(cfg.fluid.viscosity, cfg.fluid.inlet_velocity,
                                                     geo.length / 3, geo.gap), rel=0.03)
    assert n0 + s.n_spawned - s.n_removed == int(s.fluid.sum())


def test_uniform_inlet_resolves_to_the_neumann_inlet_and_the_position_form():
    assert resolve_inlet_pressure("auto", "uniform") == "neumann"
    assert resolve_inlet_pressure("auto", "poiseuille") == "continuation"
    assert resolve_inlet_pressure("continuation", "uniform") == "continuation"
    assert resolve_density_correction("auto", False, True, "uniform") == "position"
    assert resolve_density_correction("auto", False, True, "poiseuille") == "velocity"
    assert resolve_density_correction("auto", True, True, "uniform") == "velocity"  # RBC channel: unchanged


def test_neumann_inlet_leaves_the_buffer_out_of_the_pressure_solve():
    cfg = load_config(overrides=["geometry.spacing=0.5e-6", "fluid.inlet_profile=uniform"])
    st, geo = open_channel(cfg)
    sim = Simulation(cfg, st, geo)
    assert sim.inlet_pressure == "neumann" and sim.bounds.entry_changes_unknowns
    s = sim.state
    nl = neighbors.build(s.x, s.y, sim.radius)  # (the step's list at r^n; the open channel is not periodic)
    kind_ppe, dirichlet = ppe_roles(sim, nl)
    grad, corr = gradient_masks(sim, kind_ppe)
    buf = s.fluid & (s.zone == INFLOW)
    assert np.all(kind_ppe[buf] == DUMMY)  # not unknowns
    assert np.all(grad[buf]) and not np.any(corr[buf])  # in the gradient of p^n, not of the increment
    # walls next to the buffer only are out as well; walls next to the interior stay in
    wall = s.kind == WALL
    assert np.any(wall & (s.x < -2.5 * geo.d0) & (kind_ppe == DUMMY))
    assert np.all(kind_ppe[wall & (s.x > 2.5 * geo.d0) & (s.x < geo.length - 2.5 * geo.d0)
                           & (np.abs(s.y - geo.gap / 2) < geo.gap / 2 + geo.d0)] == WALL)
    # a buffer particle that enters the channel changes the unknowns: a topology change
    k = int(np.flatnonzero(buf)[np.argmax(s.x[buf])])
    s.x[k] = 0.01 * geo.d0
    _, _, changed = sim.bounds.update(s, 1e-9, topology=False)
    assert changed and s.zone[k] == INTERIOR
    # with the continuation (Poiseuille inlet) the same entry is not
    cfg_p = load_config(overrides=["geometry.spacing=0.5e-6", "fluid.inlet_profile=poiseuille"])
    st_p, geo_p = open_channel(cfg_p)
    sim_p = Simulation(cfg_p, st_p, geo_p)
    sp = sim_p.state
    bufp = sp.fluid & (sp.zone == INFLOW)
    kp = int(np.flatnonzero(bufp)[np.argmax(sp.x[bufp])])
    sp.x[kp] = 0.01 * geo_p.d0
    assert sim_p.bounds.update(sp, 1e-9, topology=False)[2] is False


def _uniform_channel(extra=()):
    cfg = load_config(overrides=["geometry.spacing=0.5e-6", "fluid.inlet_profile=uniform", *extra])
    st, geo = open_channel(cfg)
    return cfg, geo, int(st.fluid.sum()), Simulation(cfg, st, geo)


def test_uniform_inlet_with_the_continuation_runs_away():
    # the failure the Neumann inlet removes (d0 = 0.5 um: CFL guard at step 64, t/T0 0.036)
    cfg, geo, _, sim = _uniform_channel(["numerics.inlet_pressure=continuation"])
    with pytest.raises(SimulationError):
        for _ in range(150):
            sim.step()


@pytest.mark.slow
def test_uniform_inlet_is_stable_and_conserves_the_flow_rate():
    cfg, geo, n0, sim = _uniform_channel()
    umax, dp, qs = _run_open_channel(cfg, geo, sim, 450, 200)
    s = sim.state
    # measured (steps 200-450, t/T0 ~0.15-0.32): u-flux 0.963 / 0.989 / 1.007 / 1.008 / 1.008
    # u0 D at the stations, dp/dp0 0.994. Near the inlet the velocity carries 3-4 % less than
    # the inflow (the density part of the position form and the shifting move the rest; the
    # particle count balances exactly); with the continuation the run stops at step 64
    assert umax < 2.5 * cfg.fluid.inlet_velocity
    for xc, q in zip(STATIONS, qs):
        tol = 0.05 if xc < 0.2 else 0.02
        assert q == pytest.approx(1.0, abs=tol), f"flow rate at x = {xc} L: {q:.3f} u0 D"
    assert dp == pytest.approx(metrics.poiseuille_dp(cfg.fluid.viscosity, cfg.fluid.inlet_velocity,
                                                     geo.length / 3, geo.gap), rel=0.03)
    assert n0 + s.n_spawned - s.n_removed == int(s.fluid.sum())
