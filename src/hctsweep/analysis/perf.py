"""Speed of whole runs: the table and bar chart of the ``perf`` target.

Inputs: run datasets (``hctsweep run ... --out RUN.nc``) of the same case at different
numba thread counts.  Each run records its wall time, steps, milliseconds a step per phase
of the step (:data:`hctsweep.scheme.solver.PHASES`), the mean solver iterations per step
and the fluid-particle steps per second; this module lays them side by side.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import UserError

__all__ = ["perf_table", "plot_perf", "write_perf"]

_ATTRS = ("scene", "steps", "wall_time", "mean_visc_iterations", "mean_ppe_iterations", "fluid_particle_steps_per_s",
          "numba_threads")


def perf_table(paths) -> pd.DataFrame:
    """One row per run dataset: case (file stem), scene, threads, steps, wall time (s),
    ms/step per phase and total, mean coupled/viscous and PPE iterations per step (the PPE
    column sums the step's solves), fluid-particle steps per second."""
    import xarray as xr

    from ..scheme.solver import PHASES

    rows = []
    for p in paths:
        p = Path(p)
        with xr.open_dataset(p) as ds:
            attrs = dict(ds.attrs)
        missing = [a for a in (*_ATTRS, "ms_per_step") if a not in attrs]
        if missing:
            raise UserError(f"{p}: not a run dataset of this version (missing attributes {', '.join(missing)})")
        ms = json.loads(attrs["ms_per_step"])
        row = {"case": p.stem, "scene": attrs["scene"], "threads": int(attrs["numba_threads"]),
               "steps": int(attrs["steps"]), "wall_s": float(attrs["wall_time"])}
        for ph in PHASES:
            row[f"ms_{ph}"] = float(ms.get(ph, np.nan))
        row["ms_total"] = 1e3 * row["wall_s"] / max(row["steps"], 1)
        row["visc_iterations"] = float(attrs["mean_visc_iterations"])
        row["ppe_iterations"] = float(attrs["mean_ppe_iterations"])
        row["fluid_particle_steps_per_s"] = float(attrs["fluid_particle_steps_per_s"])
        rows.append(row)
    if not rows:
        raise UserError("perf table: no run datasets given")
    return pd.DataFrame(rows)


def plot_perf(df: pd.DataFrame, out) -> None:
    """Stacked bars of ms/step per phase, one bar per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io.netcdf import atomic_path
    from ..scheme.solver import PHASES

    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(df), 3.6))
    bottom = np.zeros(len(df))
    labels = [f"{r.case}\n{r.threads} thread{'s' if r.threads > 1 else ''}" for r in df.itertuples()]
    for ph in PHASES:
        v = df[f"ms_{ph}"].to_numpy()
        ax.bar(labels, v, bottom=bottom, label=ph.replace("_", " "))
        bottom += v
    ax.set_ylabel("ms per step")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    with atomic_path(Path(out)) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def write_perf(df: pd.DataFrame, stem) -> str:
    """STEM.csv, STEM.md and STEM.png; returns the Markdown table."""
    from ..io.netcdf import atomic_path
    from ..scheme.solver import PHASES

    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(stem.with_suffix(".csv")) as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    lines = ["| case | threads | steps | wall | ms/step: " + ", ".join(PHASES) + " | total | "
             "iterations (viscous / PPE) | fluid-particle steps/s |",
             "|---|---:|---:|---:|---|---:|---|---:|"]
    for r in df.itertuples():
        phases = ", ".join(f"{getattr(r, 'ms_' + ph):.1f}" for ph in PHASES)
        lines.append(f"| {r.case} | {r.threads} | {r.steps} | {r.wall_s:.0f} s ({r.wall_s / 60:.1f} min) | {phases} | "
                     f"{r.ms_total:.1f} | {r.visc_iterations:.1f} / {r.ppe_iterations:.1f} | "
                     f"{r.fluid_particle_steps_per_s:.3g} |")
    text = "\n".join(lines) + "\n"
    with atomic_path(stem.with_suffix(".md")) as tmp:
        tmp.write_text(text, encoding="utf-8")
    plot_perf(df, stem.with_suffix(".png"))
    return text
