"""The RBC run dataset and the sweep reduction on small coarse runs through the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from hctsweep.analysis import metrics
from hctsweep.errors import UserError
from hctsweep.analysis.summary import comparison_table, eps_ratio, run_summary, sweep_dataset

from conftest import run_cli

COARSE = ["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6",
          "membrane.k_l=1.0e-7", "membrane.k_b=2.5e-10"]


def _sets(*ov):
    out = []
    for o in ov:
        out += ["--set", o]
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two short coarse RBC runs and a coarse periodic plasma run through the CLI."""
    d = tmp_path_factory.mktemp("runs")
    common = COARSE + ["analysis.t_start=0.05", "analysis.t_end=0.1", "output.snapshot_interval=0.05"]
    out = {}
    for h in (0.3, 0.49):
        p = d / f"hct{h:.2f}.nc"
        run_cli("run", "periodic", "--hct", h, *_sets(*common), "--out", p, check=True)
        out[h] = p
    pl = d / "plasma.nc"
    run_cli("run", "plasma-periodic", *_sets(*common), "--out", pl, check=True)
    return out, pl


@pytest.mark.slow
def test_rbc_run_dataset_contents(runs):
    paths, _ = runs
    with xr.open_dataset(paths[0.49]) as ds:
        for v in ds.variables.values():
            assert "units" in v.attrs and "long_name" in v.attrs
            if v.dtype.kind == "f":
                assert np.isfinite(v.values).all()
        assert ds.attrs["hct"] == 0.49
        # the box: the fewest whole pitches that reach geometry.rbc_box_length = 1.5 D
        n, d_rbc, gap = ds.attrs["n_rbc"], ds.attrs["d_rbc"], json.loads(ds.attrs["config"])["geometry"]["gap"]
        assert n == ds.sizes["rbc"] >= 2 and (n - 1) * d_rbc < 1.5 * gap <= n * d_rbc
        assert ds.sizes["node"] == 38
        assert ds.t_T0.values[-1] == pytest.approx(0.1, abs=1e-9)
        # eps recomputed independently from the stored membrane positions
        h = ds.rbc_y.max("node") - ds.rbc_y.min("node")
        assert np.allclose(np.abs(h - ds.attrs["h0"]) / ds.attrs["h0"], ds.rbc_eps, atol=1e-12)
        assert float(ds.rbc_eps[-1, 0]) > 0.01  # the RBC deforms
        # Eq. 8 from the stored force terms
        scale = ds.attrs["l0"] ** 2 / ds.attrs["k_l"]
        ft = scale * metrics.force_rms(ds.fp_x + ds.fv_x, ds.fp_y + ds.fv_y, ds.rbc_x.values, ds.rbc_y.values)
        assert np.allclose(ft, ds.F_total_rbc, rtol=1e-10)
        assert ds.attrs["max_area_drift"] < 0.01
        # the pressure force dominates the viscous one on average (the RBC's pressure jump)
        assert float(ds.F_pressure.mean()) > 0 and float(ds.F_viscous.mean()) > 0
        # periodic: every RBC is in the middle part; the drive's Δp is rho g L/3 over the
        # paper's L, and the plates' friction balances most of it (the rest is the discrete
        # pressure gradient's net force: a few per cent)
        cfg = json.loads(ds.attrs["config"])
        assert (ds.rbc_in_middle == 1).all()
        assert np.allclose(ds.dp_drive, cfg["fluid"]["density"] * ds.body_force * cfg["geometry"]["length"] / 3)
        late = ds.t_T0.values > 0.05
        assert float(ds.dp[late].mean()) == pytest.approx(float(ds.dp_drive[late].mean()), rel=0.1)


@pytest.mark.slow
def test_sweep_dataset_and_table(runs, tmp_path):
    paths, pl = runs
    ds = sweep_dataset(list(paths.values()), pl, 0.05, 0.1)
    assert list(ds.hct.values) == [0.3, 0.49]
    for name in ("eps_M_mean", "F_pressure", "F_viscous", "F_total", "dp_ratio"):
        assert name in ds and name + "_sem" in ds
        assert np.isfinite(ds[name].values).all()
    with xr.open_dataset(pl) as p:
        dp0 = p.attrs["dp_final"]
    assert ds.dp_ratio.values == pytest.approx(ds.dp_mean.values / dp0)
    with xr.open_dataset(paths[0.49]) as r:
        assert ds.eps_M_mean.values[1] == pytest.approx(run_summary(r, 0.05, 0.1)["eps_M_mean"])
        cfg = json.loads(r.attrs["config"])
        sel = (r.t_T0.values >= 0.05 - 1e-9) & (r.t_T0.values <= 0.1 + 1e-9)
        q = r.flow_rate.values[sel] / (cfg["fluid"]["inlet_velocity"] * cfg["geometry"]["gap"])
    assert ds.flow_rate_ratio.values[1] == pytest.approx(q.mean()) and ds.flow_rate_ratio_std.values[1] == \
        pytest.approx(q.std())
    assert 0.95 < ds.flow_rate_ratio.values.min() and ds.flow_rate_ratio.values.max() < 1.05  # driven at u0
    # Pries at the measured H_D, which the search brought within its tolerance of the
    # requested 0.3 and 0.49 (where Pries is 1.162, 1.344)
    from hctsweep.config import Config
    from hctsweep.physics.pries import relative_viscosity

    tol = Config().analysis.hd_tolerance
    assert ds.hct_discharge.values == pytest.approx([0.3, 0.49], abs=tol)
    assert ds.pries.values == pytest.approx(relative_viscosity(9.0, ds.hct_discharge.values), rel=1e-9)
    assert relative_viscosity(9.0, np.array([0.3, 0.49])) == pytest.approx([1.162, 1.344], abs=5e-4)
    df = comparison_table(ds)
    assert df.diff_vs_pries.values == pytest.approx(ds.dp_ratio.values / ds.pries.values - 1)
    assert np.isnan(eps_ratio(ds))  # needs 0.10 and 0.49
    # CLI: sweep.nc, CSV twin, table
    out = tmp_path / "sweep.nc"
    proc = run_cli("summarize", *map(str, paths.values()), "--plasma", pl, *_sets("analysis.t_start=0.05",
                   "analysis.t_end=0.1", "analysis.window=time"), "--out", out, "--csv", tmp_path / "sweep.csv", "--table",
                   tmp_path / "cmp", check=True)
    assert "| 0.49 |" in proc.stdout and (tmp_path / "cmp.csv").exists() and (tmp_path / "sweep.csv").exists()


@pytest.mark.slow
def test_sweep_refuses_bad_inputs(runs, tmp_path):
    paths, pl = runs
    with pytest.raises(UserError, match="before the end of the averaging window"):
        sweep_dataset([paths[0.49]], pl, 0.05, 0.5)
    with pytest.raises(UserError, match="plasma run"):
        sweep_dataset([paths[0.49]], paths[0.3], 0.05, 0.1)
    with pytest.raises(UserError, match="same Hct"):
        sweep_dataset([paths[0.49], paths[0.49]], pl, 0.05, 0.1)
    # a plasma run with other numerics cannot give (Δp)0
    other = tmp_path / "plasma_cg.nc"
    run_cli("run", "plasma-periodic", *_sets(*COARSE, "numerics.ppe_solver=cg", "analysis.t_start=0.05",
                                             "analysis.t_end=0.1"), "--out", other, check=True)
    with pytest.raises(UserError, match="numerics differs"):
        sweep_dataset([paths[0.49]], other, 0.05, 0.1)


@pytest.mark.slow
def test_run_refuses_hct_for_plasma_and_missing_hct(tmp_path):
    p = run_cli("run", "plasma-periodic", "--hct", "0.3", "--out", tmp_path / "x.nc")
    assert p.returncode == 2 and "has no RBCs" in p.stderr
    p = run_cli("run", "periodic", "--out", tmp_path / "x.nc")
    assert p.returncode == 2 and "--hct" in p.stderr
    # a box hematocrit that does not fit: refused by the builder, naming the largest
    p = run_cli("run", "periodic", "--box-hct", "0.7", *_sets(*COARSE), "--out", tmp_path / "x.nc")
    assert p.returncode == 2 and "largest Hct" in p.stderr
    # a discharge hematocrit no box delivers: refused by the search, naming the largest (the
    # largest coarse box, five RBCs 0.7 um apart, starts up at CFL 0.1: test_hematocrit_search.py)
    p = run_cli("run", "periodic", "--hct", "0.9", *_sets(*COARSE, "numerics.cfl=0.1"), "--out", tmp_path / "x.nc")
    assert p.returncode == 2 and "request at most that" in p.stderr
    assert not (tmp_path / "x.nc").exists()
