"""Metrics of RBC runs (Eq. 8 force RMS, middle-part means, block-averaged SEM) and the
RBC run dataset / sweep reduction on a small coarse run through the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from hctsweep import metrics
from hctsweep.errors import UserError
from hctsweep.summary import comparison_table, eps_ratio, run_summary, sweep_dataset

from conftest import run_cli

COARSE = ["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6",
          "membrane.k_l=1.0e-7", "membrane.k_b=2.5e-10"]


def _sets(*ov):
    out = []
    for o in ov:
        out += ["--set", o]
    return out


# ----------------------------------------------------------------------------- metrics
def test_force_rms_of_uniform_normal_load_on_a_circle():
    # a pressure jump dp on a circle: the force per particle is dp * l_i along the normal,
    # so f = dp everywhere and the RMS is dp (any node count, any radius)
    n, r, dp = 40, 3e-6, 7.0
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x, y = r * np.cos(a), r * np.sin(a)
    ln = metrics.membrane_lengths(x, y)
    assert ln == pytest.approx(np.full(n, 2 * r * np.sin(np.pi / n)), rel=1e-12)
    f = metrics.force_rms(dp * ln * np.cos(a), dp * ln * np.sin(a), x, y)
    assert f == pytest.approx(dp, rel=1e-12)
    # length weighting: doubling the load on half the ring gives sqrt((1 + 4) / 2) dp
    w = np.where(np.arange(n) < n // 2, 1.0, 2.0)
    assert metrics.force_rms(w * dp * ln, 0 * x, x, y) == pytest.approx(dp * np.sqrt(2.5), rel=1e-12)


def test_middle_mean_ignores_rbcs_outside_and_gives_nan_without_any():
    v = np.array([[1.0, 3.0, 100.0], [2.0, 2.0, 2.0]])
    m = np.array([[1, 1, 0], [0, 0, 0]])
    out = metrics.middle_mean(v, m)
    assert out[0] == 2.0 and np.isnan(out[1])


def test_block_sem_white_noise_and_correlated_series():
    rng = np.random.default_rng(1)
    x = rng.normal(size=4096)
    naive = x.std(ddof=1) / np.sqrt(x.size)
    assert metrics.block_sem(x) == pytest.approx(naive, rel=0.35)
    # AR(1) with phi = 0.9: the true SEM is sqrt((1+phi)/(1-phi)) = 4.4 x the naive one
    phi = 0.9
    y = np.empty_like(x)
    y[0] = x[0]
    for i in range(1, x.size):
        y[i] = phi * y[i - 1] + x[i]
    ratio = metrics.block_sem(y) / (y.std(ddof=1) / np.sqrt(y.size))
    assert 2.5 < ratio < 6.0
    assert np.isnan(metrics.block_sem([1.0]))


def test_time_mean_window():
    t = np.linspace(0, 3, 301)
    x = np.where(t < 1, 100.0, 2.0)
    mean, sem, n = metrics.time_mean(t, x, 1.0, 3.0)
    assert mean == 2.0 and sem == 0.0 and n == 201


# ------------------------------------------------------------------ run and sweep datasets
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


def test_rbc_run_dataset_contents(runs):
    paths, _ = runs
    with xr.open_dataset(paths[0.49]) as ds:
        for v in ds.variables.values():
            assert "units" in v.attrs and "long_name" in v.attrs
            if v.dtype.kind == "f":
                assert np.isfinite(v.values).all()
        assert ds.attrs["hct"] == 0.49 and ds.attrs["n_rbc"] == 1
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
        # periodic: every RBC is in the middle part; Δp is rho g L/3 over the paper's L
        cfg = json.loads(ds.attrs["config"])
        assert (ds.rbc_in_middle == 1).all()
        assert np.allclose(ds.dp, cfg["fluid"]["density"] * ds.body_force * cfg["geometry"]["length"] / 3)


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
    assert ds.pries.values == pytest.approx([1.162, 1.344], abs=1e-3)
    df = comparison_table(ds)
    assert df.diff_vs_pries.values == pytest.approx(ds.dp_ratio.values / ds.pries.values - 1)
    assert np.isnan(eps_ratio(ds))  # needs 0.10 and 0.49
    # CLI: sweep.nc, CSV twin, table
    out = tmp_path / "sweep.nc"
    proc = run_cli("summarize", *map(str, paths.values()), "--plasma", pl, *_sets("analysis.t_start=0.05",
                   "analysis.t_end=0.1", "analysis.window=time"), "--out", out, "--csv", tmp_path / "sweep.csv", "--table",
                   tmp_path / "cmp", check=True)
    assert "| 0.49 |" in proc.stdout and (tmp_path / "cmp.csv").exists() and (tmp_path / "sweep.csv").exists()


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


def test_run_refuses_hct_for_plasma_and_missing_hct(tmp_path):
    p = run_cli("run", "plasma-periodic", "--hct", "0.3", "--out", tmp_path / "x.nc")
    assert p.returncode == 2 and "has no RBCs" in p.stderr
    p = run_cli("run", "periodic", "--out", tmp_path / "x.nc")
    assert p.returncode == 2 and "--hct" in p.stderr
    p = run_cli("run", "periodic", "--hct", "0.7", *_sets(*COARSE), "--out", tmp_path / "x.nc")
    assert p.returncode == 2 and "largest Hct" in p.stderr
    assert not (tmp_path / "x.nc").exists()


def test_sweep_refuses_a_plasma_run_with_another_resolved_gradient(runs, tmp_path):
    paths, _ = runs
    # the open channel resolves numerics.gradient = auto to "corrected"; the RBC runs to "min"
    op = tmp_path / "open.nc"
    run_cli("run", "plasma", *_sets(*COARSE, "analysis.t_start=0.05", "analysis.t_end=0.1"), "--t-end", "0.02",
            "--out", op, check=True)
    with pytest.raises(UserError, match="gradient 'min' differs"):
        sweep_dataset([paths[0.49]], op, 0.05, 0.1)


def test_scene_comparison_relative_differences_on_shared_hct():
    from hctsweep.summary import SCENE_METRICS, scene_comparison

    def sweep(hct, scale, scene):
        data = {}
        for m in SCENE_METRICS:
            data[m] = ("hct", scale * np.ones(len(hct)))
            data[m + "_sem"] = ("hct", 0.01 * np.ones(len(hct)))
        return xr.Dataset(data, coords={"hct": hct}, attrs={"scene": scene})

    fast = sweep([0.1, 0.3, 0.49], 1.1, "periodic")
    ref = sweep([0.1, 0.49], 1.0, "channel")
    df = scene_comparison(fast, ref)
    assert sorted(set(df.hct)) == [0.1, 0.49] and len(df) == 2 * len(SCENE_METRICS)
    assert np.allclose(df.rel_diff, 0.1)
    assert np.allclose(df.rel_sem, np.hypot(0.01, 1.1 * 0.01))
    with pytest.raises(UserError, match="share no Hct"):
        scene_comparison(sweep([0.2], 1.0, "a"), ref)
