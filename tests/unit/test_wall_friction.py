"""The pressure drop from the plates' friction (driver.records.wall_dp): the plates' share of
the viscous operator, which in developed flow balances the pressure drop."""

from __future__ import annotations

import numpy as np
import pytest

from hctsweep.config import load_config
from hctsweep.driver.records import wall_dp
from hctsweep.scenes.channel import periodic_channel
from hctsweep.scenes.rbc import periodic_rbc_channel
from hctsweep.scheme.solver import Simulation

COARSE = ["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6",
          "membrane.k_l=1.0e-7", "membrane.k_b=2.5e-10", "geometry.rbc_packing_iterations=2"]


def test_poiseuille_profile_gives_the_analytic_pressure_drop():
    cfg = load_config(overrides=COARSE)
    st, geo = periodic_channel(cfg, 10e-6, initial="poiseuille")
    sim = Simulation(cfg, st, geo, drive="flow_rate")
    exact = 12 * cfg.fluid.viscosity * cfg.fluid.inlet_velocity * (cfg.geometry.length / 3) / cfg.geometry.gap**2
    # the lattice parabola is not the discrete steady state next to the plates: 46.75 Pa
    # (-4.4 %) here, 48.3 Pa in the steady run (`hctsweep run plasma-periodic --set
    # geometry.spacing=5e-7`, whose slab pressures give 48.2 Pa)
    assert wall_dp(sim) == pytest.approx(exact, rel=0.05)
    # a plug flow at rest feels no friction
    st.u[:] = 0.0
    assert wall_dp(sim) == 0.0


def test_the_pressure_drop_does_not_depend_on_the_lattice_stretch():
    """A period that is not a whole number of spacings stretches the lattice in x (here by
    -1.2 % and +1.2 %); each particle then stands for dx d0 of fluid, and the same flow must
    give the same Δp (with a particle mass of rho d0² it was off by d0/dx)."""
    cfg = load_config(overrides=COARSE)
    dps = []
    for length in (19.76e-6, 20e-6, 20.24e-6):
        st, geo = periodic_channel(cfg, length, initial="poiseuille")
        dps.append(wall_dp(Simulation(cfg, st, geo, drive="flow_rate")))
        assert geo.cell_area == pytest.approx(length / round(length / geo.d0) * geo.d0, rel=1e-12)
    assert dps[0] == pytest.approx(dps[1], rel=1e-4) and dps[2] == pytest.approx(dps[1], rel=1e-4)


@pytest.mark.parametrize("ratio", [1.0, 5.0])
def test_fluid_pairs_cancel_so_the_plates_carry_the_net_viscous_force(ratio):
    """Any velocity field: the viscous force summed over the fluid (membrane and inner
    fluid included, unequal viscosities too) is the plates' friction alone."""
    cfg = load_config(overrides=[*COARSE, f"fluid.inner_viscosity_ratio={ratio}"])
    st, geo, _ = periodic_rbc_channel(cfg, 0.3, n_pitch=2)
    sim = Simulation(cfg, st, geo, drive="flow_rate")
    rng = np.random.default_rng(1)
    fl = st.fluid
    st.u[fl] = cfg.fluid.inlet_velocity * (1.0 + rng.normal(size=fl.sum()))
    st.v[fl] = cfg.fluid.inlet_velocity * rng.normal(size=fl.sum())
    _, _, avx, _ = sim.fluid_accelerations()
    friction = sim.wall_friction()
    assert np.abs(friction).sum() > 0.0
    assert friction[fl].sum() == pytest.approx(avx[fl].sum(), rel=1e-9)
    # only particles within the viscous radius of a plate feel it
    far = fl & (np.minimum(st.y, cfg.geometry.gap - st.y) > cfg.mps.re_laplacian * cfg.geometry.spacing + 1e-12)
    assert np.all(friction[far] == 0.0)
