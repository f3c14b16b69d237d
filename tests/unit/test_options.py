"""Every ``auto`` of the config is resolved in one function, for every kind of scene."""

from __future__ import annotations

import pytest

from hctsweep.config import load_config
from hctsweep.scheme.options import RESOLVED_KEYS, pin_channel_gradient, resolve_options


@pytest.mark.parametrize("open_channel", [True, False])
@pytest.mark.parametrize("has_rbc", [True, False])
@pytest.mark.parametrize("profile", ["poiseuille", "uniform"])
def test_every_auto_is_resolved(open_channel, has_rbc, profile):
    cfg = load_config(overrides=[f"fluid.inlet_profile={profile}"])
    opts = resolve_options(cfg, open_channel, has_rbc)
    assert set(opts) == set(RESOLVED_KEYS)
    assert "auto" not in opts.values()
    for key in RESOLVED_KEYS:  # every auto-able key is in the list
        sec, name = key.split(".")
        assert getattr(getattr(cfg, sec), name) == "auto"
    assert (opts["numerics.inlet_pressure"] == "none") == (not open_channel)
    assert opts["output.align_steps"] == ("off" if open_channel and has_rbc else "on")


def test_explicit_values_are_kept():
    cfg = load_config(overrides=["numerics.gradient=difference", "output.align_steps=off"])
    opts = resolve_options(cfg, False, True)
    assert opts["numerics.gradient"] == "difference" and opts["output.align_steps"] == "off"


def test_open_channel_sweep_pins_the_gradient_its_rbc_runs_use():
    cfg = load_config(overrides=["workflow.rbc_scene=channel"])
    pinned = pin_channel_gradient(cfg.to_dict())["numerics"]["gradient"]
    assert pinned == resolve_options(cfg, open_channel=True, has_rbc=True)["numerics.gradient"]
    assert resolve_options(load_config(overrides=[f"numerics.gradient={pinned}"]), True, False)[
        "numerics.gradient"] == pinned
