"""Every ``auto`` of the config is resolved in one function, for every kind of scene."""

from __future__ import annotations

import pytest

from hctsweep.config import load_config
from hctsweep.scheme.options import RESOLVED_KEYS, resolve_options


@pytest.mark.parametrize("has_rbc", [True, False])
def test_every_auto_is_resolved(has_rbc):
    cfg = load_config()
    opts = resolve_options(cfg, has_rbc)
    assert set(opts) == set(RESOLVED_KEYS)
    assert "auto" not in opts.values()
    for key in RESOLVED_KEYS:  # every auto-able key is in the list
        sec, name = key.split(".")
        assert getattr(getattr(cfg, sec), name) == "auto"
    assert opts["numerics.density_correction"] == ("position" if has_rbc else "velocity")


def test_explicit_values_are_kept():
    cfg = load_config(overrides=["numerics.gradient=difference", "output.align_steps=off"])
    opts = resolve_options(cfg, True)
    assert opts["numerics.gradient"] == "difference" and opts["output.align_steps"] == "off"
