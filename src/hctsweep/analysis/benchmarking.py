"""Run time against error: the table and Pareto plots of the benchmark target.

Inputs: one sweep dataset per numerical variant (``hctsweep summarize`` of that variant's
RBC runs, one per Hct) and Snakemake's benchmark files of those runs (wall time ``s`` and
peak memory ``max_rss`` per run).  For every variant, Hct and summary metric
(:data:`hctsweep.analysis.summary.METRICS` plus ``dp_ratio``) the table holds the value, its SEM,
the relative error against the reference variant, the wall time and the steps.  The
Eq. 8 forces are compared as forces per length (N/m, F l0²/k_l times k_l/l0²): the
normalised value itself scales with l0 when a variant changes the spacing at constant
continuum moduli (k_l ∝ l0), which is not an error.

The output dataset ``benchmark.nc`` has dimensions (variant, hct); ``benchmark.csv`` is
the same as a flat table; ``pareto_<metric>.png`` plots, per Hct, wall time against error
with the Pareto front (the variants no other variant beats on both) joined.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from ..errors import UserError

__all__ = ["ERROR_METRICS", "benchmark_dataset", "pareto_front", "plot_pareto", "read_benchmark_tsv",
           "write_benchmark"]

ERROR_METRICS = ("eps_M_mean", "F_pressure", "F_viscous", "F_total", "dp_ratio")


def read_benchmark_tsv(path) -> dict:
    """Snakemake benchmark file -> {"s": wall seconds, "max_rss": MB} (first repetition)."""
    df = pd.read_csv(path, sep="\t")
    if df.empty or "s" not in df:
        raise UserError(f"{path}: not a Snakemake benchmark file (no column 's')")
    row = df.iloc[0]
    return {"s": float(row["s"]), "max_rss": float(row.get("max_rss", np.nan))}


def benchmark_dataset(summaries: dict, timings: dict, reference: str) -> xr.Dataset:
    """``summaries``: variant -> sweep.nc path; ``timings``: (variant, hct) -> benchmark tsv."""
    if reference not in summaries:
        raise UserError(f"benchmark: reference variant {reference!r} is not among {', '.join(summaries)}")
    sweeps = {}
    for name, p in summaries.items():
        with xr.open_dataset(p) as ds:
            sweeps[name] = ds.load()
    hct = sweeps[reference].hct.values
    for name, ds in sweeps.items():
        if not np.array_equal(ds.hct.values, hct):
            raise UserError(f"benchmark: variant {name} has Hct {ds.hct.values.tolist()}, the reference "
                            f"{hct.tolist()}")
    variants = list(summaries)
    # the forces are compared as physical forces per length (N/m): F l0²/k_l itself scales
    # with l0 when the spacing changes at constant continuum moduli (k_l ∝ l0)
    scale = {}
    for v in variants:
        cfg = json.loads(sweeps[v].attrs["run_config"]) if "run_config" in sweeps[v].attrs else None
        scale[v] = cfg["membrane"]["k_l"] / cfg["membrane"]["rest_length"] ** 2 if cfg else 1.0
    data = {}
    for m in ERROR_METRICS:
        vals = np.array([sweeps[v][m].values for v in variants])
        sems = np.array([sweeps[v][m + "_sem"].values for v in variants])
        phys = np.array([scale[v] if m.startswith("F_") else 1.0 for v in variants])[:, None]
        ref_phys = vals[variants.index(reference)] * phys[variants.index(reference)]
        err = np.abs(vals * phys / ref_phys[None, :] - 1.0)
        attrs = dict(sweeps[reference][m].attrs)
        data[m] = (("variant", "hct"), vals, attrs)
        data[m + "_sem"] = (("variant", "hct"), sems, dict(units=attrs.get("units", "1"),
                                                           long_name=f"standard error of {m}"))
        what = " (as force per length, N/m)" if m.startswith("F_") else ""
        data[m + "_error"] = (("variant", "hct"), err,
                              dict(units="1", long_name=f"|{m} / {m}(reference) - 1|{what}"))
    wall = np.full((len(variants), hct.size), np.nan)
    rss = np.full_like(wall, np.nan)
    for i, v in enumerate(variants):
        for j, h in enumerate(hct):
            key = (v, round(float(h), 6))
            if key not in timings:
                raise UserError(f"benchmark: no timing for variant {v}, Hct {h:g}")
            t = read_benchmark_tsv(timings[key])
            wall[i, j], rss[i, j] = t["s"], t["max_rss"]
    data["wall_time"] = (("variant", "hct"), wall, dict(units="s", long_name="wall time of the RBC run "
                                                                             "(Snakemake benchmark file)"))
    data["max_rss"] = (("variant", "hct"), rss, dict(units="MB", long_name="peak resident memory of the RBC run"))
    data["steps"] = (("variant", "hct"), np.array([sweeps[v].steps.values for v in variants]),
                     dict(units="1", long_name="time steps of the RBC run"))
    data["force_scale"] = ("variant", np.array([scale[v] for v in variants]),
                           dict(units="N m-1", long_name="k_l / l0**2: F l0**2/k_l times this is N/m"))
    ds = xr.Dataset(data, coords=dict(
        variant=("variant", np.array(variants, dtype=object), dict(units="1", long_name="numerical variant")),
        hct=("hct", hct, dict(units="1", long_name="hematocrit s0 / (D d_RBC)"))))
    ds.attrs = dict(title="hctsweep benchmark: run time against error", reference=reference,
                    error_definition="relative to the reference variant, per Hct")
    return ds


def pareto_front(time: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats on both time and error, by time."""
    order = np.argsort(time, kind="stable")
    front, best = [], np.inf
    for i in order:
        if error[i] < best:
            front.append(int(i))
            best = error[i]
    return np.array(front, dtype=np.int64)


def plot_pareto(ds: xr.Dataset, metric: str, out) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io.netcdf import atomic_path

    fig, axes = plt.subplots(1, ds.sizes["hct"], figsize=(5 * ds.sizes["hct"], 4), squeeze=False)
    for ax, h in zip(axes[0], ds.hct.values):
        t = ds.wall_time.sel(hct=h).values
        e = ds[metric + "_error"].sel(hct=h).values
        names = [str(v) for v in ds.variant.values]
        ref = names.index(ds.attrs["reference"])
        idx = np.flatnonzero(np.arange(len(names)) != ref)  # the reference (error 0) is named in the title
        ee = np.maximum(e, 1e-6)
        ax.scatter(t[idx], ee[idx], color="C0", zorder=3)
        for k in idx:
            ax.annotate(names[k], (t[k], ee[k]), fontsize=6, xytext=(3, 3), textcoords="offset points")
        fr = idx[pareto_front(t[idx], e[idx])]
        ax.plot(t[fr], ee[fr], "-", color="C3", lw=1, label="Pareto front")
        ax.set_title(f"Hct {h:.2f}: run time vs error of {metric}\n(reference {names[ref]}: {t[ref]:.0f} s)",
                     fontsize=8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time of the run [s]")
        ax.set_ylabel(f"relative error of {metric} [-]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=130, bbox_inches="tight", format="png")
    plt.close(fig)


def write_benchmark(ds: xr.Dataset, directory) -> str:
    """benchmark.nc, benchmark.csv, benchmark.md and pareto_<metric>.png in ``directory``;
    returns the Markdown table."""
    from ..io.netcdf import atomic_path, write_netcdf

    d = Path(directory)
    write_netcdf(ds, d / "benchmark.nc")
    df = ds.to_dataframe().reset_index()
    with atomic_path(d / "benchmark.csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    lines = ["| variant | Hct | wall time (s) | steps | " + " | ".join(f"{m} err" for m in ERROR_METRICS) + " |",
             "|---|---:|---:|---:|" + "---:|" * len(ERROR_METRICS)]
    for r in df.itertuples():
        errs = " | ".join(f"{getattr(r, m + '_error') * 100:.2f} %" for m in ERROR_METRICS)
        lines.append(f"| {r.variant} | {r.hct:.2f} | {r.wall_time:.1f} | {int(r.steps)} | {errs} |")
    text = "\n".join(lines) + f"\n\nerrors relative to the reference variant {ds.attrs['reference']!r}\n"
    with atomic_path(d / "benchmark.md") as tmp:
        tmp.write_text(text, encoding="utf-8")
    for m in ERROR_METRICS:
        plot_pareto(ds, m, d / f"pareto_{m}.png")
    return text
