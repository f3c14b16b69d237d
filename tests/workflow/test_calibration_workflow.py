"""A coarse two-evaluation calibration through Snakemake (the `calibrate` target)."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

from conftest import snakemake
from hctsweep.config import load_config

pytestmark = pytest.mark.slow

OVERLAY = """calibration:
  hct: [0.10, 0.30]
  coarse_spacing: 0.0
  finish_rounds: 1
"""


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
