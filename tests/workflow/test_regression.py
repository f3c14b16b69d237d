"""CI regression: the quick workflow end to end, summary metrics against a stored reference.

Runs ``snakemake --cores 2 --configfile config/quick.yaml series.yaml`` (with a calibrated
series, ``workflow.calibration_overlay``) in a scratch copy of the
workflow (every rule: warmup, shape, plasma, one RBC run per Hct, summarize, all figures),
builds the HTML report, and compares every summary variable of ``sweep.csv`` with
``tests/data/quick_sweep_reference.csv``: a value passes when

    |new - ref| <= max(RTOL * |ref|, 2 * sem_ref)

(RTOL = 1 %; sem_ref the block-averaged standard error stored with it); the standard
errors themselves within a factor SEM_FACTOR = 3 of the reference's, the averaging windows
within 1 %, the step counts within 2 %, the area drift within 1e-4 absolute; only the wall
time (machine-dependent) is not compared.  Measured spread of the quick summary under
perturbations that should not matter (2026-12-16, Hct 0.30, `hctsweep run periodic
--config config/quick.yaml --hct 0.3`): numba threads 1 vs 2 identical; ppe_rtol 1e-6 vs
1e-7 moves dp_mean by 0.7-1.4 % and eps_M_mean by 0.2-0.5 %, and their standard errors by
up to x2.2 (a standard error from a few blocks of a short window is itself uncertain by
tens of per cent), hence the factor 3 for the errors and 2 sem_ref for the values.
Rounding moves it more than that: OpenBLAS's AVX-512 kernels instead of its Haswell ones
move eps_M_mean by -4.6 % / -3.2 % and F_pressure by +4.7 % / +5.7 % at Hct 0.10 / 0.49
(2026-12-21; the Haswell kernels reproduce the reference exactly, and the workflow runs of
the tests are pinned to them on x86-64 with AVX2: ``test_workflow.OPENBLAS_CORE``). So this test
detects changes of the code, not the quick summary's uncertainty, which is the larger.

Regenerate the reference after an intended change (and say why in the commit):

    HCTSWEEP_UPDATE_REFERENCE=1 python -m pytest tests/workflow/test_regression.py
"""

from __future__ import annotations

import os
import shutil

import numpy as np
import pandas as pd
import pytest

from conftest import snakemake

#: every test here runs the CLI or the workflow for more than a few seconds
pytestmark = pytest.mark.slow

REFERENCE = "quick_sweep_reference.csv"
RTOL = 0.01
COMPARED = ("eps_M_mean", "F_pressure", "F_viscous", "F_total", "dp_mean", "dp_drive_mean", "dp_ratio",
            "hct_discharge", "hct_tube", "u_rbc_ratio", "pries", "fahraeus_pries1990")
SEM_FACTOR = 3.0
QUICK = ("--configfile", "config/quick.yaml", "series.yaml")
SEMS = tuple(v + "_sem" for v in COMPARED if v not in ("pries", "fahraeus_pries1990"))
#: the other summary variables: name -> (relative tolerance, absolute tolerance)
OTHERS = {"window_start": (0.01, 0.0), "window_end": (0.01, 0.0), "steps": (0.02, 0.0), "max_area_drift": (0.0, 1e-4),
          "n_rbc": (0.0, 0.0), "flow_rate_ratio": (0.01, 0.0), "flow_rate_ratio_std": (0.0, 0.01)}
FIGURES = ("fig07_eps_vs_hct", "fig09_force_vs_hct", "fig12_dp_vs_hct", "fig_fahraeus", "fig06_eps_time", "fig11_dp_time",
           "fig10_profiles", "fig04_05_rbc_shapes", "fig08_force_vectors", "shape_relaxation", "plasma_verification")


@pytest.fixture(scope="module")
def quick(root, tmp_path_factory):
    work = tmp_path_factory.mktemp("quick")
    for item in ("Snakefile", "workflow", "config"):
        src = root / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, work / item)
    # a calibrated series beside the printed constants (workflow.calibration_overlay)
    (work / "series.yaml").write_text("workflow:\n  calibration_overlay: overlay.yaml\n")
    (work / "overlay.yaml").write_text("fluid:\n  inner_viscosity_ratio: 0.5\n")
    proc = snakemake("--cores", "2", *QUICK, cwd=work)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return work


def test_quick_workflow_makes_every_output(quick):
    res = quick / "results"
    for name in FIGURES:
        assert (res / "figures" / f"{name}.png").stat().st_size > 10_000, name
    for name in ("sweep.nc", "sweep.csv", "comparison.csv", "comparison.md"):
        assert (res / "summary" / name).stat().st_size > 0
    # the calibrated series (workflow.calibration_overlay): its own sweep and figures, and
    # one table of both series
    from hctsweep.analysis.calibration import point_label, read_overlay

    label = point_label(read_overlay(quick / "overlay.yaml"))
    assert (res / "summary" / label / "sweep.nc").stat().st_size > 0
    assert (res / "figures" / label / "fig12_dp_vs_hct.png").stat().st_size > 10_000
    table = (res / "summary" / "comparison_series.md").read_text()
    assert "printed" in table and "calibrated" in table
    # every rule left a benchmark record
    bench = {p.relative_to(res / "rule_usage").parts[0].split("_")[0].removesuffix(".tsv")
             for p in (res / "rule_usage").rglob("*.tsv")}
    assert {"warmup", "shape", "plasma", "rbc", "summarize", "figure"} <= bench
    # checkpoints are removed once a run's dataset is written (wherever they were written)
    assert not list(res.rglob("*.ckpt"))
    # a second run has nothing to do
    proc = snakemake("-n", "--cores", "2", *QUICK, cwd=quick)
    assert "Nothing to be done" in proc.stdout + proc.stderr


def test_report_builds(quick):
    proc = snakemake(*QUICK, "--report", "report.html", cwd=quick)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (quick / "report.html").stat().st_size > 100_000


def test_summary_matches_the_reference(quick, root):
    new = pd.read_csv(quick / "results" / "summary" / "sweep.csv")
    ref_path = root / "tests" / "data" / REFERENCE
    if os.environ.get("HCTSWEEP_UPDATE_REFERENCE") == "1":
        new.to_csv(ref_path, index=False, float_format="%.8g")
        pytest.skip(f"reference written to {ref_path}")
    ref = pd.read_csv(ref_path)
    assert list(new.hct) == list(ref.hct)
    bad = []
    for var in COMPARED:
        sem = ref[var + "_sem"].values if var + "_sem" in ref else 0.0
        tol = np.maximum(RTOL * np.abs(ref[var].values), 2 * sem)
        diff = np.abs(new[var].values - ref[var].values)
        for h, d, t, a, b in zip(ref.hct, diff, tol * np.ones_like(diff), new[var].values, ref[var].values):
            if not d <= t:
                bad.append(f"{var} at Hct {h}: {a:.6g} vs reference {b:.6g} (|diff| {d:.3g} > tolerance {t:.3g})")
    for var, (rtol, atol) in OTHERS.items():
        a, b = new[var].values.astype(float), ref[var].values.astype(float)
        for h, x, y in zip(ref.hct, a, b):
            if not abs(x - y) <= max(rtol * abs(y), atol):
                bad.append(f"{var} at Hct {h}: {x:.6g} vs reference {y:.6g}")
    for var in SEMS:
        for h, x, y in zip(ref.hct, new[var].values.astype(float), ref[var].values.astype(float)):
            if not y / SEM_FACTOR <= x <= y * SEM_FACTOR:
                bad.append(f"{var} at Hct {h}: {x:.6g} vs reference {y:.6g} (beyond a factor {SEM_FACTOR:g})")
    assert set(new.columns) - set(COMPARED) - set(SEMS) - set(OTHERS) == {"hct", "wall_time"}
    assert not bad, "summary moved:\n" + "\n".join(bad)


def test_grid_sweep_end_to_end(root, tmp_path):
    """A two-value k_b grid at one Hct: per-combination runs and a combined sweep.nc."""
    import xarray as xr

    for item in ("Snakefile", "workflow", "config"):
        src = root / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, tmp_path / item)
    # (hd_tolerance 0.015: at k_b = 1e-9 the quick box's H_D jumps between 0.477 and 0.503
    # across box Hct 0.430-0.442, so the search cannot reach the default 0.005 there; this
    # test is about the grid, the jump is a known limit of the box-hematocrit search)
    proc = snakemake("--cores", "2", "--configfile", "config/quick.yaml", "--config",
                     "sweep={'hct': [0.49], 'grid': {'membrane.k_b': [2.5e-10, 1e-9]}}",
                     "analysis={'hd_tolerance': 0.015}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    with xr.open_dataset(tmp_path / "results" / "summary" / "sweep.nc") as ds:
        assert dict(ds.sizes) == {"k_b": 2, "hct": 1}
        assert list(ds.k_b.values) == [2.5e-10, 1e-9] and ds.k_b.attrs["units"] == "N m"
        e = ds.eps_M_mean.values[:, 0]
        assert e[1] < e[0]  # a stiffer membrane deforms less
        for v in ds.data_vars.values():
            assert "units" in v.attrs and "long_name" in v.attrs
    assert (tmp_path / "results" / "figures" / "k_b=1e-09" / "fig12_dp_vs_hct.png").exists()
