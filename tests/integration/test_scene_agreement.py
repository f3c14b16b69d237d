"""The periodic box and the channel agree at the same discharge hematocrit (coarse).

Quick configuration (d0 0.5 um), H_D 0.49, where the RBCs are closest and the scenes differ
most: the channel fed at 0.49 (t/T0 0.5-1) against the periodic box whose hematocrit the
search sets to deliver 0.49 (transit window), both over the same (Δp)0, through the CLI as
the validation target runs them.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from conftest import run_cli

QUICK = "config/quick.yaml"


@pytest.mark.slow
def test_periodic_box_and_channel_agree_at_the_same_discharge_hematocrit(tmp_path):
    plasma, per, ch = tmp_path / "plasma.nc", tmp_path / "periodic.nc", tmp_path / "channel.nc"
    run_cli("run", "plasma-periodic", "--config", QUICK, "--out", plasma, check=True)
    run_cli("run", "periodic", "--config", QUICK, "--hct", "0.49", "--out", per, check=True)
    run_cli("run", "channel", "--config", QUICK, "--hct", "0.49", "--set", "analysis.window=time", "--out", ch,
            check=True)
    with xr.open_dataset(ch) as ds:
        # the channel keeps its fluid: no particle is lost (the open channel lost 9.5 % here)
        assert np.all(ds.n_fluid.values == ds.n_fluid.values[0])
        assert ds.attrs["rbc_inserted"] >= 10 and ds.attrs["rbc_left"] >= 10
    sums = {}
    for name, run, window in (("periodic", per, "transit"), ("channel", ch, "time")):
        sums[name] = tmp_path / f"{name}_sweep.nc"
        run_cli("summarize", run, "--plasma", plasma, "--config", QUICK, "--set", f"analysis.window={window}",
                "--out", sums[name], check=True)
    out = tmp_path / "validation"
    run_cli("compare-scenes", sums["periodic"], sums["channel"], "--out-dir", out, check=True)
    with xr.open_dataset(out / "scenes.nc") as s:
        s = s.isel(hct=0)
        # the same H_D, delivered by each scene (the box by its search, the channel by its feed)
        assert abs(float(s.hct_discharge_periodic) - 0.49) <= 0.005
        assert abs(float(s.hct_discharge_channel) - 0.49) <= 0.01
        # and so the same tube hematocrit (the RBCs' speed relative to the flow agrees)
        assert abs(float(s.hct_tube_rel_diff)) < 0.02
        # Δp/Δp0: the validation criterion is 3 % at the paper's resolution (held there:
        # docs/validation.md); at this one the box is 3.3 % below the channel (block SEM
        # 0.6 %) and a one-RBC box 7.1 % below, so 4 % still tells them apart.  eps_M within
        # 8 % at this resolution (measured: -0.9 %)
        assert abs(float(s.dp_ratio_rel_diff)) < 0.04, float(s.dp_ratio_rel_diff)
        assert abs(float(s.eps_M_mean_rel_diff)) < 0.08, float(s.eps_M_mean_rel_diff)
    assert "| 0.49 |" in (out / "scenes.md").read_text()
