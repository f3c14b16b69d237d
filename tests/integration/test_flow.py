"""Flow verification of the MPS core: periodic start-up against the analytic series,
implicit vs explicit viscosity, steady Poiseuille in the periodic channel, guards."""

import numpy as np
import pytest

from hctsweep.config import load_config
from hctsweep.errors import SimulationError
from hctsweep.scenes.channel import periodic_channel, poiseuille
from hctsweep.scheme.solver import Simulation

D, MU, RHO, U0 = 9.0e-6, 1.0e-3, 1.0e3, 1.1e-2


def startup_profile(y, t, g, nu, gap, terms=200):
    """Plane Poiseuille start-up from rest under a constant acceleration g (analytic series)."""
    steady = g / (2 * nu) * y * (gap - y)
    n = 2 * np.arange(terms) + 1
    coef = 4 * g * gap**2 / (nu * np.pi**3 * n**3)
    decay = np.exp(-(n * np.pi / gap) ** 2 * nu * t)
    return steady - (coef[:, None] * np.sin(np.outer(n, y) * np.pi / gap) * decay[:, None]).sum(0)


def row_means(s, geo):
    fl = s.fluid
    k = np.clip((s.y[fl] / geo.d0).astype(int), 0, geo.ny - 1)
    return np.bincount(k, s.u[fl], geo.ny) / np.bincount(k, None, geo.ny)


def run_startup(viscosity, d0=0.5e-6, dt=4e-8, t_checks=(2e-6, 5e-6, 1e-5, 2.5e-5)):
    cfg = load_config(overrides=[f"geometry.spacing={d0}", f"numerics.viscosity={viscosity}",
                                 f"numerics.dt_max={dt}"])
    st, geo = periodic_channel(cfg, 5e-6, initial="rest")
    g = 12 * MU * U0 / (RHO * D * D)
    sim = Simulation(cfg, st, geo, drive="body_force", body_force=g)
    y = geo.rows_y
    out = []
    for tc in t_checks:
        while sim.state.t < tc * (1 - 1e-9):
            sim.step(min(dt, tc - sim.state.t))
        out.append((tc, row_means(sim.state, geo), startup_profile(y, sim.state.t, g, MU / RHO, D)))
    return out, sim


@pytest.fixture(scope="module")
def startup_implicit():
    return run_startup("implicit")


@pytest.mark.slow
def test_periodic_startup_matches_analytic_series(startup_implicit):
    # tolerance 2 % (issue); measured at d0 = 0.5 um, dt = 4e-8 s: 1.39, 0.82, 0.64, 0.82 % (wall slip O(d0^2)
    # of the extrapolated no-slip condition and the first-order time error)
    out, _ = startup_implicit
    for tc, u, ua in out:
        err = np.linalg.norm(u - ua) / np.linalg.norm(ua)
        assert err < 0.02, f"t = {tc:.2g} s: relative L2 error {err:.3%}"


def test_startup_series_is_right():
    y = np.linspace(0, D, 51)
    g = 12 * MU * U0 / (RHO * D * D)
    assert np.allclose(startup_profile(y, 0.0, g, 1e-6, D), 0.0, atol=1e-6 * U0)
    np.testing.assert_allclose(startup_profile(y, 1.0, g, 1e-6, D), poiseuille(y, D, U0), rtol=1e-9, atol=1e-15)


@pytest.mark.slow
def test_implicit_and_explicit_viscosity_agree(startup_implicit):
    # dt = 4e-8 s: nu dt / d0^2 = 0.16, affordable for the explicit (paper) scheme
    out_e, _ = run_startup("explicit")
    for (tc, ui, _), (_, ue, ua) in zip(startup_implicit[0], out_e):
        diff = np.linalg.norm(ui - ue) / np.linalg.norm(ua)
        assert diff < 0.01, f"t = {tc:.2g} s: implicit vs explicit differ by {diff:.3%}"


def test_periodic_flow_rate_drive_gives_poiseuille():
    cfg = load_config(overrides=["geometry.spacing=0.5e-6"])
    st, geo = periodic_channel(cfg, 10e-6, initial="rest")
    sim = Simulation(cfg, st, geo, drive="flow_rate")
    for _ in range(150):
        sim.step()
    u = row_means(sim.state, geo)
    ua = poiseuille(geo.rows_y, D, U0)
    assert np.mean(sim.state.u[sim.state.fluid]) == pytest.approx(U0, rel=1e-4)
    assert np.linalg.norm(u - ua) / np.linalg.norm(ua) < 0.01
    # the driving acceleration is the Poiseuille pressure gradient within 2 % at d0 = 0.5 um (measured -1.4 %)
    assert sim.g == pytest.approx(12 * MU * U0 / (RHO * D * D), rel=0.02)


def test_guard_catches_blow_up():
    cfg = load_config(overrides=["geometry.spacing=0.5e-6"])
    st, geo = periodic_channel(cfg, 5e-6, initial="rest")
    sim = Simulation(cfg, st, geo, drive="body_force", body_force=0.0)
    sim.state.u[0] = 50.0  # one particle far too fast for the step
    with pytest.raises(SimulationError, match="CFL exceeded"):
        sim.step(1e-7)
    st, geo = periodic_channel(cfg, 5e-6, initial="rest")
    sim = Simulation(cfg, st, geo, drive="body_force", body_force=0.0)
    sim.state.u[3] = np.nan
    with pytest.raises(SimulationError, match="non-finite u at particle 3"):
        sim.step(1e-7)


@pytest.mark.slow
def test_cli_plasma_periodic_dataset(tmp_path):
    """The plasma-periodic scene end to end at d0 = 0.5 um: steady stop, dataset contract, accuracy.

    Convergence (plasma-periodic, steady Δp vs 12 mu u0 (L/3)/D^2, profile L2 vs the parabola;
    `hctsweep run plasma-periodic --set geometry.spacing=...`): d0 = 0.5 um: -1.45 %, 0.51 %;
    d0 = 0.25 um: -0.57 %, 0.13 %.  Tolerances here: 2 % and 1 %.
    """
    import xarray as xr

    from conftest import run_cli

    out = tmp_path / "pp.nc"
    proc = run_cli("run", "plasma-periodic", "--set", "geometry.spacing=0.5e-6", "--out", out, check=True)
    assert "steady=True" in proc.stdout
    with xr.open_dataset(out) as ds:
        assert abs(ds.attrs["dp_error"]) < 0.02
        assert ds.attrs["profile_l2_error"] < 0.01
        assert ds.attrs["steady"] == 1 and 0 < ds.attrs["steady_time"] < 0.5 * 8.18e-3
        for name, var in ds.variables.items():
            if name not in ds.dims:
                assert "units" in var.attrs and "long_name" in var.attrs, name
        assert int(ds.snapshot_count.sum()) == ds.sizes["obs"]
        assert ds.sizes["snapshot"] >= 2
        assert ds.dp.dims == ("time",) and ds.u_profile.dims == ("time", "y")
