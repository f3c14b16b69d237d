"""The benchmark table from synthetic sweeps: errors against the reference variant, timings,
the Pareto front (the integrator comparison: tests/integration/test_compare_integrators.py)."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from hctsweep.analysis.benchmarking import ERROR_METRICS, benchmark_dataset, pareto_front, plot_pareto, write_benchmark
from hctsweep.errors import UserError


def _sweep(path, scale, steps):
    hct = np.array([0.1, 0.49])
    data = {}
    for m in ERROR_METRICS:
        data[m] = ("hct", scale * np.array([1.0, 2.0]), dict(units="1", long_name=m))
        data[m + "_sem"] = ("hct", np.array([0.01, 0.02]), dict(units="1", long_name="sem"))
    data["steps"] = ("hct", np.array(steps), dict(units="1", long_name="steps"))
    xr.Dataset(data, coords=dict(hct=("hct", hct))).to_netcdf(path)
    return path


def _tsv(path, seconds):
    path.write_text("s\th:m:s\tmax_rss\n" f"{seconds}\t0:00:01\t123.4\n")
    return path


def test_errors_and_timings(tmp_path):
    summaries = {"ref": _sweep(tmp_path / "ref.nc", 1.0, [100, 80]),
                 "fast": _sweep(tmp_path / "fast.nc", 1.1, [10, 8])}
    timings = {(v, h): _tsv(tmp_path / f"{v}{h}.tsv", t) for v, t in (("ref", 50.0), ("fast", 5.0))
               for h in (0.1, 0.49)}
    ds = benchmark_dataset(summaries, timings, "ref")
    assert list(ds.variant.values) == ["ref", "fast"]
    for m in ERROR_METRICS:
        assert ds[m + "_error"].sel(variant="ref").values == pytest.approx([0, 0])
        assert ds[m + "_error"].sel(variant="fast").values == pytest.approx([0.1, 0.1])
    assert ds.wall_time.sel(variant="fast").values.tolist() == [5.0, 5.0]
    assert ds.max_rss.values[0, 0] == pytest.approx(123.4)
    plot_pareto(ds, "dp_ratio", tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 5000
    text = write_benchmark(ds, tmp_path / "out")
    assert "| fast | 0.49 | 5.0 | 8 | 10.00 %" in text
    for name in ("benchmark.nc", "benchmark.csv", "benchmark.md", "pareto_eps_M_mean.png"):
        assert (tmp_path / "out" / name).exists()
    with pytest.raises(UserError, match="reference variant"):
        benchmark_dataset(summaries, timings, "nope")
    with pytest.raises(UserError, match="no timing"):
        benchmark_dataset(summaries, {k: v for k, v in timings.items() if k[0] == "ref"}, "ref")


def test_pareto_front():
    t = np.array([1.0, 2.0, 3.0, 4.0, 0.5])
    e = np.array([0.5, 0.1, 0.2, 0.01, 0.9])
    assert pareto_front(t, e).tolist() == [4, 0, 1, 3]  # 3.0 s with 0.2 is beaten by 2.0 s with 0.1
