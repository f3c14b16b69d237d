"""A coarse two-evaluation calibration through Snakemake (the `calibrate` target), then
predictions with its overlay (the `predict` target)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from conftest import snakemake
from hctsweep.analysis.calibration import point_label
from hctsweep.config import load_config

pytestmark = pytest.mark.slow

OVERLAY = """calibration:
  hct: [0.10, 0.30]
  coarse_spacing: 0.0
  finish_rounds: 1
"""
# (a second round of one point: its runs start their H_D search from the nearest earlier point's)
ROUND1 = "  finish_rounds: 2\n  points_per_round: 1\n"


def test_two_evaluation_calibration_runs_through_snakemake(root, tmp_path):
    for item in ("Snakefile", "workflow", "config"):
        src = root / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, tmp_path / item)
    (tmp_path / "cal.yaml").write_text(OVERLAY)
    args = ("calibrate", "--configfile", "config/quick.yaml", "cal.yaml")
    proc = snakemake("--cores", "2", *args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = tmp_path / "results" / "calibration"
    table = pd.read_csv(out / "evaluations.csv")
    assert len(table) == 2 and set(table.stage) == {"finish"}
    # round 0: the start (the config's value) and one step below it
    assert sorted(table.inner_viscosity_ratio) == pytest.approx([10 ** -0.1, 1.0], rel=1e-3)
    assert (table.wall_time > 0).all() and table.objective.between(0, 1).all()
    cfg = load_config(out / "calibrated.yaml")
    assert cfg.fluid.inner_viscosity_ratio in set(table.inner_viscosity_ratio)
    text = (out / "calibrated.yaml").read_text()
    assert "commit" in text and "2 evaluations" in text
    # each evaluation is its own job: one run per point and Hct, a shared shape and plasma run
    assert len(list((out / "finish" / "runs").glob("*/hct*.nc"))) == 4
    assert len(list((out / "finish" / "shape").glob("*/rbc_shape.nc"))) == 1
    assert len(list((out / "finish" / "plasma").glob("*/plasma.nc"))) == 1
    # a rerun with nothing changed does nothing
    proc = snakemake("-n", "--cores", "2", *args, cwd=tmp_path)
    assert "Nothing to be done" in proc.stdout + proc.stderr, proc.stdout[-2000:]
    import xarray as xr

    from hctsweep.driver.discharge import start_ratio_of

    for run in (out / "finish" / "runs").glob("*/hct*.nc"):  # round 0: searches from H_T = H_D
        with xr.open_dataset(run) as ds:
            assert ds.attrs["hct_search_start"] == 0.0
            assert json.loads(ds.attrs["hct_search"])[0]["box_hct"] == pytest.approx(ds.attrs["hct"], rel=1e-12)

    # a second round: its point's runs start from the nearest round-0 point's accepted ratio
    (tmp_path / "cal.yaml").write_text(OVERLAY + ROUND1)
    proc = snakemake("--cores", "2", *args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    rec = json.loads((out / "finish" / "round1.json").read_text())
    assert len(rec["points"]) == 1
    (point,) = rec["points"]
    near = min(table.inner_viscosity_ratio, key=lambda v: abs(np.log10(v / point["fluid.inner_viscosity_ratio"])))
    label = point_label(point)
    for tag in ("hct0.10", "hct0.30"):
        with xr.open_dataset(out / "finish" / "runs" / point_label({"fluid.inner_viscosity_ratio": near})
                             / f"{tag}.nc") as ds:
            prior = start_ratio_of(ds)
        with xr.open_dataset(out / "finish" / "runs" / label / f"{tag}.nc") as ds:
            assert ds.attrs["hct_search_start"] == pytest.approx(prior, rel=1e-12)
            first = json.loads(ds.attrs["hct_search"])[0]
            assert first["box_hct"] == pytest.approx(ds.attrs["hct"] / prior, rel=1e-12)
    assert len(pd.read_csv(out / "evaluations.csv")) == 3
    cfg = load_config(out / "calibrated.yaml")  # (the overlay the predictions below use)

    # predictions with the overlay just made: a Hct not fitted at the config's gap, and the
    # calibration Hct at another gap
    (tmp_path / "pred.yaml").write_text(OVERLAY + "  predict_hct: [0.2]\n  predict_gaps: [1.0e-5]\n"
                                        "workflow:\n  calibration_overlay: results/calibration/calibrated.yaml\n")
    pred = ("predict", "--configfile", "config/quick.yaml", "pred.yaml")
    proc = snakemake("--cores", "2", *pred, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]

    table = xr.open_dataset(out / "predict" / "predictions.nc").to_dataframe()
    assert len(pd.read_csv(out / "predict" / "predictions.csv")) == 3
    assert sorted(zip(table.gap, table.hct)) == [(9e-6, 0.2), (1e-5, 0.1), (1e-5, 0.3)]
    assert (table.inner_viscosity_ratio == cfg.fluid.inner_viscosity_ratio).all()
    assert ((table.error - (table.dp_ratio / table.pries - 1)).abs() < 1e-12).all()
    # Pries at each run's own gap: the wider gap's curve lies lower at the same H_D
    from hctsweep.physics.pries import relative_viscosity

    for r in table.itertuples():
        assert r.pries == pytest.approx(relative_viscosity(r.gap * 1e6, r.hct_discharge), rel=1e-9)
    assert "Largest |error|" in (out / "predict" / "predictions.md").read_text()
