"""One scheme for every scene: the solver takes its scheme choices from the config, the same
with and without RBCs, and reports them as they are."""

from __future__ import annotations

import pytest

from hctsweep.config import load_config
from hctsweep.scenes.channel import periodic_channel
from hctsweep.scenes.rbc import periodic_rbc_channel
from hctsweep.scheme.solver import Simulation

COARSE = ["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6",
          "membrane.k_l=1.0e-7", "membrane.k_b=2.5e-10", "geometry.rbc_packing_iterations=2"]
DEFAULTS = {"numerics.gradient": "min", "numerics.divergence": "plain", "numerics.density_correction": "position",
            "output.align_steps": "on"}


def _sims(*extra):
    cfg = load_config(overrides=[*COARSE, *extra])
    st, geo = periodic_channel(cfg, 10e-6, initial="poiseuille")
    plasma = Simulation(cfg, st, geo, drive="flow_rate")
    st, geo, _ = periodic_rbc_channel(cfg, 0.3, n_pitch=1)
    return plasma, Simulation(cfg, st, geo, drive="flow_rate")


def test_plasma_and_rbc_scenes_run_the_default_scheme():
    for sim in _sims():
        assert sim.options == DEFAULTS
        assert (sim.gradient, sim.divergence, sim.density_by_position) == ("min", "plain", True)


@pytest.mark.parametrize("key,value", [("numerics.gradient", "corrected"), ("numerics.divergence", "corrected"),
                                       ("numerics.density_correction", "velocity"), ("output.align_steps", "off")])
def test_a_set_value_is_what_every_scene_uses_and_reports(key, value):
    for sim in _sims(f"{key}={value}"):
        assert sim.options == dict(DEFAULTS, **{key: value})


@pytest.mark.parametrize("key", ["numerics.gradient", "numerics.divergence", "numerics.density_correction",
                                 "output.align_steps"])
def test_auto_is_no_longer_a_value(key):
    from hctsweep.config import ConfigError

    with pytest.raises(ConfigError, match=f"{key}: 'auto' is not one of"):
        load_config(overrides=[f"{key}=auto"])
