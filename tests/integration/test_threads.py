"""Thread counts change the speed, not the answer; the perf table of whole runs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import xarray as xr

from conftest import run_cli

QUICK = "config/quick.yaml"


def test_rbc_run_is_bit_identical_with_1_and_2_threads_and_tabulated(tmp_path):
    """A short periodic RBC run (quick config: implicit springs, coupled CG, the two PPE
    solves side by side) gives the same dataset bit for bit with 1 and 2 numba threads, and
    ``hctsweep perf-table`` lays the two runs side by side."""
    runs = []
    for n in (1, 2):
        out = tmp_path / f"box_threads{n}.nc"
        run_cli("run", "periodic", "--config", QUICK, "--hct", "0.3", "--t-end", "0.05", "--threads", n,
                "--out", out, check=True)
        runs.append(out)
    with xr.open_dataset(runs[0]) as a, xr.open_dataset(runs[1]) as b:
        assert int(a.attrs["numba_threads"]) == 1 and int(b.attrs["numba_threads"]) >= 1
        assert set(a.data_vars) == set(b.data_vars) and len(a.data_vars) > 10
        for v in a.data_vars:
            np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)
        assert a.attrs["steps"] == b.attrs["steps"] > 0
    stem = tmp_path / "perf"
    run_cli("perf-table", *runs, "--out", stem, check=True)
    df = pd.read_csv(stem.with_suffix(".csv"))
    assert df["case"].tolist() == ["box_threads1", "box_threads2"]
    assert df["steps"].nunique() == 1
    assert (df["ms_total"] > 0).all() and (df["visc_iterations"] > 0).all() and (df["ppe_iterations"] > 0).all()
    phases = [c for c in df if c.startswith("ms_") and c != "ms_total"]
    assert (df[phases].sum(axis=1) <= df["ms_total"] * 1.05).all()
    assert stem.with_suffix(".png").stat().st_size > 0
    assert "box_threads2 | 2 |" in stem.with_suffix(".md").read_text()
