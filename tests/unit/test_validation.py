"""The validation tables: scene comparison and convergence, from synthetic sweep datasets."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from hctsweep.analysis.validation import (CONVERGENCE_CRITERIA, SCENE_CRITERIA, SCENE_METRICS, convergence_dataset,
                                          scenes_dataset, write_convergence, write_scenes)
from hctsweep.errors import UserError

CFG = json.dumps({"geometry": {"gap": 9.0e-6}})


def sweep(hct, values: dict, sem=0.001):
    """A sweep dataset with the given per-metric values (scalars or per-Hct lists)."""
    data = {}
    for m in set(SCENE_METRICS) | {"dp_ratio", "eps_M_mean", "hct_discharge"}:
        v = np.broadcast_to(np.asarray(values.get(m, 1.0), float), (len(hct),)).copy()
        data[m] = ("hct", v, dict(units="1"))
        data[m + "_sem"] = ("hct", np.full(len(hct), sem), dict(units="1"))
    return xr.Dataset(data, coords={"hct": hct}, attrs={"run_config": CFG})


def test_scene_comparison_differences_and_agreement_flags(tmp_path):
    hct = [0.1, 0.3, 0.49]
    per = sweep(hct, {"dp_ratio": [1.02, 1.50, 1.80], "eps_M_mean": [0.20, 0.15, 0.10], "hct_discharge": hct})
    ch = sweep(hct + [0.2], {"dp_ratio": [1.00, 1.50, 1.70, 1.3], "eps_M_mean": [0.20, 0.15, 0.11, 0.18],
                             "hct_discharge": hct + [0.2]})
    ch = ch.sortby("hct")
    ds = scenes_dataset(per, ch)
    assert ds.hct.values.tolist() == hct  # only the common Hct
    assert np.allclose(ds.dp_ratio_rel_diff, [0.02, 0.0, 1.80 / 1.70 - 1])
    assert np.allclose(ds.eps_M_mean_rel_diff, [0.0, 0.0, 0.10 / 0.11 - 1])
    # |+2 %| passes the 3 % criterion, +5.9 % does not; eps: -9 % fails 5 %
    assert SCENE_CRITERIA["dp_ratio"] == 0.03
    assert ds.dp_ratio_agrees.values.tolist() == [1, 1, 0]
    assert ds.eps_M_mean_agrees.values.tolist() == [1, 1, 0]
    assert np.allclose(ds.dp_ratio_rel_diff_sem[1], np.hypot(0.001 / 1.5, 1.5 * 0.001 / 1.5**2))
    # Pries at the channel's measured H_D: 1 at H_D -> 0, rising
    assert np.all(np.diff(ds.pries1992_channel.values) > 0)
    text = write_scenes(ds, tmp_path)
    assert "| 0.49 |" in text and "| no |" in text and text.count("| yes |") == 2
    for f in ("scenes.nc", "scenes.md", "scenes.png"):
        assert (tmp_path / f).stat().st_size > 0
    with xr.open_dataset(tmp_path / "scenes.nc") as back:
        assert np.allclose(back.dp_ratio_rel_diff, ds.dp_ratio_rel_diff)
    with pytest.raises(UserError, match="no common Hct"):
        scenes_dataset(per, sweep([0.2], {}))


def test_convergence_changes_against_production(tmp_path):
    hct = [0.1, 0.49]
    sweeps = {"production": sweep(hct, {"dp_ratio": [1.10, 1.70], "eps_M_mean": [0.20, 0.10]}),
              "cfl_half": sweep(hct, {"dp_ratio": [1.11, 1.65], "eps_M_mean": [0.209, 0.10]}),
              "re_x1.2": sweep(hct, {"dp_ratio": [1.10, 1.70], "eps_M_mean": [0.20, 0.106]})}
    ds = convergence_dataset(sweeps, "production")
    assert ds.variant.values.tolist() == ["cfl_half", "re_x1.2"]
    assert np.allclose(ds.dp_ratio_change.values, [[0.01, -0.05], [0.0, 0.0]])
    assert np.allclose(ds.eps_M_change.values, [[0.045, 0.0], [0.0, 0.06]])
    assert CONVERGENCE_CRITERIA == {"dp_ratio": 0.02, "eps_M_mean": 0.05}
    # 0.01 and +4.5 % pass, -0.05 fails; +6 % in eps fails
    assert ds.converged.values.tolist() == [[1, 0], [1, 0]]
    text = write_convergence(ds, tmp_path)
    assert "| cfl_half | +0.010 ± 0.001 | -0.050 ± 0.001 |" in text and "1/2" in text
    assert "block standard errors" in text and ds.members.values.tolist() == [1, 1]
    assert (tmp_path / "convergence.png").stat().st_size > 0
    with pytest.raises(UserError, match="reference variant"):
        convergence_dataset(sweeps, "fine")
    with pytest.raises(UserError, match="no variant besides"):
        convergence_dataset({"production": sweeps["production"]}, "production")


def test_convergence_of_ensembles_averages_the_members_and_takes_the_error_from_their_spread(tmp_path):
    """A variant given as several sweeps (one per placement of the RBCs on the lattice) is
    their mean, its standard error the members' s.d. / sqrt(K), not their block errors."""
    hct = [0.3]
    prod = [sweep(hct, {"dp_ratio": d, "eps_M_mean": 0.20, "hct_discharge": 0.30}) for d in (1.38, 1.39, 1.40, 1.41)]
    var = [sweep(hct, {"dp_ratio": d, "eps_M_mean": e, "hct_discharge": 0.302})
           for d, e in ((1.40, 0.19), (1.42, 0.21))]
    ds = convergence_dataset({"production": prod, "re_x0.8": var}, "production")
    assert ds.members.values.tolist() == [2] and ds.attrs["reference_members"] == 4
    assert np.isclose(ds.dp_ratio_production.values[0], 1.395)
    sem_prod = np.std([1.38, 1.39, 1.40, 1.41], ddof=1) / 2
    assert np.isclose(ds.dp_ratio_production_sem.values[0], sem_prod)
    assert np.isclose(ds.dp_ratio_change.values[0, 0], 1.41 - 1.395)
    assert np.isclose(ds.dp_ratio_change_sem.values[0, 0], np.hypot(np.std([1.40, 1.42], ddof=1) / np.sqrt(2), sem_prod))
    assert np.isclose(ds.eps_M_change.values[0, 0], 0.0)  # 0.19 and 0.21 average to production's 0.20
    assert np.isclose(ds.hct_discharge_change.values[0, 0], 0.002)
    text = write_convergence(ds, tmp_path)
    assert "mean of 2/4 runs" in text and "| re_x0.8 | +0.015 ± 0.012 |" in text
