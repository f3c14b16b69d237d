"""The discharge-hematocrit search end to end through the CLI (quick configuration) and
the CLI's refusal of --box-hct outside the periodic scene."""

from __future__ import annotations

import json

import pytest
import xarray as xr

from hctsweep.config import load_config

from conftest import run_cli

QUICK = "config/quick.yaml"


@pytest.mark.slow
def test_periodic_run_delivers_the_requested_discharge_hematocrit(tmp_path):
    out = tmp_path / "hd.nc"
    proc = run_cli("run", "periodic", "--config", QUICK, "--hct", "0.3", "--threads", "1", "--out", out,
                   "--checkpoint", tmp_path / "hd.ckpt", "--resume", check=True)
    assert "H_D search: iterate 1" in proc.stderr
    with xr.open_dataset(out) as ds:
        hist = json.loads(ds.attrs["hct_search"])
        assert ds.attrs["hct"] == 0.3 and ds.attrs["hct_meaning"] == "discharge"
        assert abs(hist[-1]["hct_discharge"] - 0.3) <= load_config(QUICK).analysis.hd_tolerance
        assert ds.attrs["hct_box"] == hist[-1]["box_hct"] < 0.3  # RBCs outrun the mean flow
        assert hist[-1]["n_rbc"] == ds.sizes["rbc"] >= 1
        for v in ("hct_tube", "rbc_flux", "total_flux"):
            assert ds[v].attrs["units"] and ds[v].attrs["long_name"]
    assert not (tmp_path / "hd.ckpt").exists() and not (tmp_path / "hd.ckpt.search.json").exists()
    # the accepted box again, shifted against the lattice: filed under the search's H_D
    again = tmp_path / "again.nc"
    run_cli("run", "periodic", "--config", QUICK, "--box-hct-of", out, "--set", "geometry.rbc_offset=0.5",
            "--t-end", "0.02", "--threads", "1", "--out", again, check=True)
    with xr.open_dataset(out) as a, xr.open_dataset(again) as b:
        assert b.attrs["hct_box"] == a.attrs["hct_box"] and b.attrs["hct"] == 0.3
        assert b.attrs["hct_meaning"] == "discharge" and b.sizes["rbc"] == a.sizes["rbc"]
    # a search start must be the accepted run of a search (the box run above is none)
    proc = run_cli("run", "periodic", "--config", QUICK, "--hct", "0.3", "--search-start", again,
                   "--out", tmp_path / "y.nc")
    assert proc.returncode == 2 and "not a periodic run of the H_D search" in proc.stderr
    # a path that is not a run dataset is refused
    proc = run_cli("run", "periodic", "--config", QUICK, "--box-hct-of", tmp_path / "x.nc", "--out", tmp_path / "y.nc")
    assert proc.returncode == 2 and "not a readable run dataset" in proc.stderr


def test_box_hct_is_only_for_the_periodic_scene(tmp_path):
    proc = run_cli("run", "channel", "--config", QUICK, "--box-hct", "0.3", "--out", tmp_path / "x.nc")
    assert proc.returncode == 2 and "--box-hct applies to the periodic scene" in proc.stderr


def test_search_start_is_only_for_the_periodic_search(tmp_path):
    from hctsweep.driver.run import run_and_write
    from hctsweep.errors import UserError

    cfg = load_config(QUICK)
    for scene, kw in (("channel", dict(hct=0.3)), ("periodic", dict(box_hct=0.3)), ("periodic", {})):
        with pytest.raises(UserError, match="--search-start applies to the periodic scene's H_D search"):
            run_and_write(cfg, scene, tmp_path / "x.nc", start_ratio=1.2, **kw)
    proc = run_cli("run", "periodic", "--config", QUICK, "--hct", "0.3", "--search-start", tmp_path / "x.nc",
                   "--out", tmp_path / "y.nc")
    assert proc.returncode == 2 and "--search-start" in proc.stderr and "not a readable run dataset" in proc.stderr


def test_an_undeliverable_discharge_hematocrit_is_refused_with_the_largest(tmp_path):
    # quick config, one pitch: the largest box (8 columns) delivers H_D ~0.65.  Its start-up
    # (five RBCs 0.7 um apart at d0 0.5 um) needs CFL 0.1: at 0.2 a membrane strain of 0.43
    # trips the guard at step 51 (0.05 at most with 0.1)
    proc = run_cli("run", "periodic", "--config", QUICK, "--hct", "0.8", "--threads", "1", "--out", tmp_path / "x.nc",
                   "--set", "numerics.cfl=0.1")
    assert proc.returncode == 2, proc.stderr[-2000:]
    msg = proc.stderr.strip().splitlines()[-1]
    assert "cannot deliver H_D = 0.8" in msg and "request at most that" in msg
    assert not (tmp_path / "x.nc").exists()
