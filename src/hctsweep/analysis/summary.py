"""From run datasets to the sweep: time means with standard errors, Δp/Δp0, Pries, the table.

Per RBC run (docs/method.md; paper Sec. 3), over t/T0 in [analysis.t_start, analysis.t_end]:

- ``eps_M_mean``: the time mean of ε_M(t) (mean deformation index of the RBCs in the middle
  part; Fig. 7);
- ``F_pressure``, ``F_viscous``, ``F_total``: time means of the Eq. 8 RMS fluid force per
  unit length, normalised F l0²/k_l, averaged over the RBCs in the middle part (Fig. 9);
- ``dp_mean``: the time mean of Δp(t) over the middle part (Pa), from the plates' friction
  (docs/method.md#pressure-drop); ``dp_ratio`` = dp_mean / (Δp)0 with (Δp)0 the final Δp of
  the plasma run with the same numerics (Figs. 11-12); ``dp_drive_mean``: the same from the
  drive and the slab pressures, kept to show the scheme's momentum defect.

Each with a ``_sem`` twin: the standard error of the time mean by block averaging
(:func:`hctsweep.analysis.metrics.block_sem`; the record interval is output.output_interval, so
the samples are correlated and the naive SEM would be too small).  ``dp_ratio_sem``
propagates the SEM of dp_mean only ((Δp)0 of a steady plasma run scatters far less).

The sweep dataset (``results/summary/sweep.nc``) has the coordinate ``hct`` and, for every
metric above, a variable with its ``_sem`` twin, plus ``pries`` (the 1992 in-vitro
relative apparent viscosity at the same Hct and D, :mod:`hctsweep.physics.pries`), ``dp0`` and
per-run provenance (wall time, steps).  :func:`comparison_table` prints and saves our
Δp/Δp0 against Pries and the paper's reported endpoints.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from . import metrics
from ..errors import UserError
from ..physics.pries import relative_viscosity, tube_discharge_ratio

__all__ = ["METRICS", "PAPER_DP_RATIO", "run_summary", "sweep_dataset", "combine_sweeps", "comparison_table",
           "write_table"]

#: summary metric -> (time-series variable of the run dataset, units, long_name)
METRICS = {
    "eps_M_mean": ("eps_M", "1", "time mean of the mean deformation index eps_M (RBCs in the middle part)"),
    "F_pressure": ("F_pressure", "1", "time mean of the Eq. 8 pressure fluid force F l0**2/k_l"),
    "F_viscous": ("F_viscous", "1", "time mean of the Eq. 8 viscous fluid force F l0**2/k_l"),
    "F_total": ("F_total", "1", "time mean of the Eq. 8 total fluid force F l0**2/k_l"),
    "dp_mean": ("dp", "Pa", "time mean of the pressure drop over L/3 from the plates' friction on the middle part"),
    "dp_drive_mean": ("dp_drive", "Pa", "time mean of the pressure drop over L/3 from the drive and the slab pressures "
                                        "(differs from dp_mean by the discrete pressure gradient's net force)"),
}

#: Δp/Δp0 the paper reports (Sec. 3, Fig. 12): Hct -> value
PAPER_DP_RATIO = {0.10: 1.02, 0.49: 1.36}


def averaging_window(ds: xr.Dataset, t_start: float, t_end: float, window: str = "time") -> tuple[float, float]:
    """The averaging window (t/T0) of a run: [t_start, t_end], or the transit window
    (:func:`hctsweep.analysis.metrics.transit_window`) for ``window = transit`` in a periodic scene."""
    if window == "time" or ds.attrs.get("scene") != "periodic":
        return t_start, t_end
    if window != "transit":
        raise UserError(f"analysis.window: {window!r} is not one of transit, time")
    cfg = json.loads(ds.attrs["config"])
    length = cfg["geometry"]["length"]
    T0 = length / cfg["fluid"]["inlet_velocity"]
    lo, hi = metrics.transit_window(ds.time.values, ds.rbc_u.mean("rbc").values, length)
    return lo / T0, hi / T0


def run_summary(ds: xr.Dataset, t_start: float, t_end: float, window: str = "time") -> dict:
    """Time means and block-averaged SEMs of one RBC run over its averaging window."""
    missing = [v for v, *_ in METRICS.values() if v not in ds]
    if missing:
        raise UserError(f"run dataset has no {', '.join(missing)} (is it an RBC run?)")
    t_start, t_end = averaging_window(ds, t_start, t_end, window)
    t = ds.t_T0.values
    if t.max() < t_end - 1e-6:
        raise UserError(f"run ends at t/T0 = {t.max():.3g}, before the end of the averaging window "
                        f"t/T0 = {t_end:.4g}")
    out: dict = dict(window_start=t_start, window_end=t_end)
    for name, (var, *_) in METRICS.items():
        mean, sem, n = metrics.time_mean(t, ds[var].values, t_start, t_end)
        out[name], out[name + "_sem"] = mean, sem
        out["samples"] = n
    out.update(hematocrit_summary(ds, t_start, t_end))
    if "flow_rate" in ds and "config" in ds.attrs:
        # the flow rate Q / (u0 D) over the window (metrics.flow_rate, the middle part),
        # mean and standard deviation of the records: every scene drives the mean particle
        # velocity to u0, so this checks the drive where Δp is measured
        cfg = json.loads(ds.attrs["config"])
        q0 = cfg["fluid"]["inlet_velocity"] * cfg["geometry"]["gap"]
        q = metrics.window_values(t, ds.flow_rate.values, t_start, t_end) / q0
        out["flow_rate_ratio"] = float(q.mean()) if q.size else float("nan")
        out["flow_rate_ratio_std"] = float(q.std()) if q.size else float("nan")
    return out


#: hematocrit measures of a run (run_summary): name -> (units, long_name); each with a _sem twin
HCT_METRICS = {
    "hct_tube": ("1", "tube hematocrit H_T: time-mean RBC area fraction of the middle part (periodic: the box)"),
    "hct_discharge": ("1", "discharge hematocrit H_D: time-mean RBC area flux over time-mean total flux through the "
                           "middle part's cross-sections"),
    "u_rbc_ratio": ("1", "u_RBC / u_mean = H_D / H_T: mean RBC velocity over the mean flow velocity"),
}


def hematocrit_summary(ds: xr.Dataset, t_start: float, t_end: float) -> dict:
    """H_T, H_D and u_RBC/ū of an RBC run over t/T0 in [t_start, t_end], with standard
    errors (docs/method.md#hematocrit): H_T the time mean of ``hct_tube``; H_D the ratio of
    the time means of ``rbc_flux`` and ``total_flux`` (:func:`metrics.ratio_of_means`);
    u_RBC/ū = H_D / H_T, its error from both (taken as independent)."""
    missing = [v for v in ("hct_tube", "rbc_flux", "total_flux") if v not in ds]
    if missing:
        raise UserError(f"run dataset has no {', '.join(missing)}: it was made by an older hctsweep (before the "
                        "hematocrit measures); rerun it")
    t = ds.t_T0.values
    ht, ht_sem, _ = metrics.time_mean(t, ds.hct_tube.values, t_start, t_end)
    w = metrics.window_mask(t, t_start, t_end)
    hd, hd_sem = metrics.ratio_of_means(ds.rbc_flux.values[w], ds.total_flux.values[w])
    ratio = hd / ht if ht > 0 else float("nan")
    ratio_sem = abs(ratio) * float(np.hypot(hd_sem / hd, ht_sem / ht)) if hd > 0 and ht > 0 else float("nan")
    return dict(hct_tube=ht, hct_tube_sem=ht_sem, hct_discharge=hd, hct_discharge_sem=hd_sem,
                u_rbc_ratio=ratio, u_rbc_ratio_sem=ratio_sem)


def _plasma_dp0(plasma: xr.Dataset) -> float:
    if "dp_final" not in plasma.attrs or "hct" in plasma.attrs:
        raise UserError("the (Δp)0 dataset must be a plasma run (attribute dp_final, no RBCs)")
    return float(plasma.attrs["dp_final"])


def sweep_dataset(run_paths, plasma_path, t_start: float, t_end: float, window: str = "time") -> xr.Dataset:
    """The sweep dataset from RBC run datasets and the plasma run ((Δp)0)."""
    with xr.open_dataset(plasma_path) as pl:
        dp0 = _plasma_dp0(pl)
        plasma_cfg = json.loads(pl.attrs["config"])
    rows = []
    run_config = None
    for p in run_paths:
        with xr.open_dataset(p) as ds:
            if "hct" not in ds.attrs:
                raise UserError(f"{p}: not an RBC run dataset (no attribute hct)")
            cfg = json.loads(ds.attrs["config"])
            if run_config is None:
                run_config = ds.attrs["config"]
            for sec in ("mps", "numerics"):
                if cfg[sec] != plasma_cfg[sec]:
                    diff = sorted(k for k in cfg[sec] if cfg[sec][k] != plasma_cfg[sec].get(k))
                    raise UserError(f"{p}: {sec} differs from the plasma run's ({', '.join(diff)}); (Δp)0 must "
                                    "come from the same numerics")
            s = run_summary(ds, t_start, t_end, window)
            s.update(hct=float(ds.attrs["hct"]), wall_time=float(ds.attrs["wall_time"]),
                     steps=int(ds.attrs["steps"]), max_area_drift=float(ds.attrs["max_area_drift"]),
                     n_rbc=int(ds.attrs["n_rbc"]), scene=ds.attrs["scene"], gap=cfg["geometry"]["gap"])
            rows.append(s)
    if not rows:
        raise UserError("no run datasets given")
    rows.sort(key=lambda r: r["hct"])
    hct = np.array([r["hct"] for r in rows])
    if np.unique(hct).size != hct.size:
        raise UserError(f"two runs with the same Hct: {hct.tolist()}")
    data = {}
    for name, (_, units, long_name) in METRICS.items():
        data[name] = ("hct", np.array([r[name] for r in rows]), dict(units=units, long_name=long_name))
        data[name + "_sem"] = ("hct", np.array([r[name + "_sem"] for r in rows]),
                               dict(units=units, long_name=f"standard error (block averaging) of {name}"))
    if all("flow_rate_ratio" in r for r in rows):
        data["flow_rate_ratio"] = ("hct", np.array([r["flow_rate_ratio"] for r in rows]),
                                   dict(units="1", long_name="time-mean flow rate through the middle part over u0 D "
                                                             "(every scene drives the mean particle velocity to u0)"))
        data["flow_rate_ratio_std"] = ("hct", np.array([r["flow_rate_ratio_std"] for r in rows]),
                                       dict(units="1", long_name="standard deviation of the flow rate over u0 D "
                                                                 "across the window's records"))
    for name, (units, long_name) in HCT_METRICS.items():
        data[name] = ("hct", np.array([r[name] for r in rows]), dict(units=units, long_name=long_name))
        data[name + "_sem"] = ("hct", np.array([r[name + "_sem"] for r in rows]),
                               dict(units=units, long_name=f"standard error of {name}"))
    data["dp_ratio"] = ("hct", data["dp_mean"][1] / dp0,
                        dict(units="1", long_name="time-mean pressure drop over the plasma run's (Δp)0"))
    data["dp_ratio_sem"] = ("hct", data["dp_mean_sem"][1] / dp0,
                            dict(units="1", long_name="standard error of dp_ratio (from dp_mean_sem)"))
    gap_um = rows[0]["gap"] * 1e6
    hd = data["hct_discharge"][1]
    data["pries"] = ("hct", np.array([relative_viscosity(gap_um, h) for h in hd]),
                     dict(units="1", long_name=f"Pries et al. (1992) in-vitro relative apparent viscosity at "
                                               f"D = {gap_um:g} um and H = the run's measured H_D"))
    data["fahraeus_pries1990"] = ("hct", np.asarray(tube_discharge_ratio(gap_um, hd), float),
                                  dict(units="1", long_name=f"Pries et al. (1990) in-vitro H_T/H_D at D = {gap_um:g} "
                                                            "um and the run's measured H_D"))
    data["wall_time"] = ("hct", np.array([r["wall_time"] for r in rows]), dict(units="s", long_name="run wall time"))
    data["steps"] = ("hct", np.array([r["steps"] for r in rows], np.int64), dict(units="1", long_name="time steps"))
    data["max_area_drift"] = ("hct", np.array([r["max_area_drift"] for r in rows]),
                              dict(units="1", long_name="largest |area/area0 - 1| of any RBC during the run"))
    for k, what in (("window_start", "start"), ("window_end", "end")):
        data[k] = ("hct", np.array([r[k] for r in rows]), dict(units="T0", long_name=f"{what} of the averaging "
                                                                                     "window, t/T0"))
    data["n_rbc"] = ("hct", np.array([r["n_rbc"] for r in rows], np.int64), dict(units="1", long_name="RBCs"))
    ds = xr.Dataset(data, coords=dict(hct=("hct", hct, dict(units="1", long_name="requested discharge hematocrit "
                                                                                "(the sweep coordinate)"))))
    ds.attrs = dict(title="hctsweep sweep summary", dp0=dp0, dp0_units="Pa", window=window,
                    t_start=t_start, t_end=t_end, window_units="T0", scene=",".join(sorted({r["scene"] for r in rows})),
                    samples_per_run=json.dumps([r["samples"] for r in rows]), run_config=run_config)
    return ds


def grid_label(key: str, keys) -> str:
    """Dimension name of a grid key: its short name ('k_b') unless two keys share it."""
    name = key.split(".")[1]
    return name if [k.split(".")[1] for k in keys].count(name) == 1 else key


def combine_sweeps(paths, grid: dict) -> xr.Dataset:
    """One sweep dataset from per-combination ones: a dimension per ``sweep.grid`` key.

    Each input's grid values are read from the run config it was made from (attribute
    ``run_config``), so a file cannot be filed under the wrong coordinates.
    """
    parts = []
    for p in paths:
        with xr.open_dataset(p) as ds:
            ds = ds.load()
        cfg = json.loads(ds.attrs["run_config"])
        coords = {}
        for key in grid:
            sec, name = key.split(".")
            coords[grid_label(key, grid)] = cfg[sec][name]
        parts.append(ds.expand_dims({k: [v] for k, v in coords.items()}))
    if not parts:
        raise UserError("combine: no sweep datasets given")
    keep = {k: v for k, v in parts[0].attrs.items() if all(q.attrs.get(k) == v for q in parts)}
    for q in parts:
        q.attrs = {}
    out = xr.combine_by_coords(parts, combine_attrs="override")
    for name, var in parts[0].variables.items():  # variable attributes (units, long_name) as in the inputs
        if name in out.variables:
            out[name].attrs = dict(var.attrs)
    from ..config import key_meta

    for key in grid:
        lab = grid_label(key, grid)
        meta = key_meta(key)
        out[lab].attrs = dict(units=meta["unit"] or "1", long_name=f"sweep.grid axis {key}: {meta['doc']}")
    out.attrs = dict(keep, title="hctsweep sweep summary (grid)", grid=json.dumps(grid))
    out.attrs.pop("run_config", None)
    return out


def comparison_table(sweep: xr.Dataset) -> pd.DataFrame:
    """Δp/Δp0 vs Pries vs the paper per Hct, with relative differences."""
    df = pd.DataFrame({
        "hct": sweep.hct.values,
        "hct_discharge": sweep.hct_discharge.values,
        "hct_tube": sweep.hct_tube.values,
        "dp_ratio": sweep.dp_ratio.values,
        "dp_ratio_sem": sweep.dp_ratio_sem.values,
        "pries": sweep.pries.values,
        "paper": [PAPER_DP_RATIO.get(round(float(h), 2), np.nan) for h in sweep.hct.values],
        "eps_M_mean": sweep.eps_M_mean.values,
        "F_total": sweep.F_total.values,
    })
    df["diff_vs_pries"] = df.dp_ratio / df.pries - 1.0
    df["diff_vs_paper"] = df.dp_ratio / df.paper - 1.0
    return df


def eps_ratio(sweep: xr.Dataset, lo: float = 0.10, hi: float = 0.49) -> float:
    """ε̄_M(hi) / ε̄_M(lo) (the paper: 0.63, "smaller by 37 %"); NaN if either is missing."""
    h = np.round(sweep.hct.values, 6)
    if lo not in h or hi not in h:
        return float("nan")
    e = sweep.eps_M_mean.values
    return float(e[h == hi][0] / e[h == lo][0])


def _window_text(sweep: xr.Dataset) -> str:
    if sweep.attrs.get("window") == "transit":
        spans = ", ".join(f"{h:.2f}: {a:.3f}-{b:.3f}" for h, a, b in
                          zip(sweep.hct.values, sweep.window_start.values, sweep.window_end.values))
        return ("averages over the transit window (RBC ages L/(3 u_RBC) to 2L/(3 u_RBC), t/T0 per Hct: "
                f"{spans}).")
    return f"averages over t/T0 in [{sweep.attrs['t_start']:g}, {sweep.attrs['t_end']:g}]."


def write_table(sweep: xr.Dataset, csv_path, md_path) -> str:
    """Write the comparison table as CSV and Markdown; returns the Markdown text."""
    df = comparison_table(sweep)
    Path(csv_path).parent.mkdir(parents=True, exist_ok=True)
    from ..io.netcdf import atomic_path

    with atomic_path(csv_path) as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    pct = lambda v: "" if not np.isfinite(v) else f"{v * 100:+.1f} %"  # noqa: E731
    num = lambda v, f="{:.3f}": "" if not np.isfinite(v) else f.format(v)  # noqa: E731
    lines = ["| Hct | H_D | H_T | Δp/Δp0 (ours) | ± SEM | Pries 1992 at H_D | paper | ours vs Pries | ours vs paper "
             "| ε̄_M | F_total |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in df.itertuples():
        lines.append(f"| {r.hct:.2f} | {num(r.hct_discharge)} | {num(r.hct_tube)} | {num(r.dp_ratio)} "
                     f"| {num(r.dp_ratio_sem)} | {num(r.pries)} | {num(r.paper, '{:.2f}')} "
                     f"| {pct(r.diff_vs_pries)} | {pct(r.diff_vs_paper)} | {num(r.eps_M_mean, '{:.4f}')} "
                     f"| {num(r.F_total, '{:.4g}')} |")
    er = eps_ratio(sweep)
    lines += ["", "Hct: the requested discharge hematocrit (the sweep coordinate); H_D, H_T: measured over the "
                  "window (docs/method.md#hematocrit); Pries at the measured H_D; the paper's points at its Hct.",
              "", f"ε̄_M(0.49) / ε̄_M(0.10) = {num(er)} (paper: 0.63, i.e. 37 % smaller); "
                  f"(Δp)0 = {sweep.attrs['dp0']:.4g} Pa; scene {sweep.attrs['scene']}; " + _window_text(sweep)]
    text = "\n".join(lines) + "\n"
    with atomic_path(md_path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return text


def series_table(sweeps: dict, csv_path, md_path) -> str:
    """One comparison table of several labelled sweeps (``{label: dataset}``, e.g. the
    printed constants and the calibrated ones) against Pries and the paper; returns the
    Markdown text."""
    frames = []
    for label, sw in sweeps.items():
        df = comparison_table(sw)
        df.insert(0, "series", label)
        frames.append(df)
    out = pd.concat(frames, ignore_index=True)
    from ..io.netcdf import atomic_path

    Path(csv_path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(csv_path) as tmp:
        out.to_csv(tmp, index=False, float_format="%.6g")
    labels = list(sweeps)
    lines = ["| Hct | " + " | ".join(f"H_D, Δp/Δp0 ({lab})" for lab in labels) + " | Pries at H_D | paper | "
             + " | ".join(f"vs Pries ({lab})" for lab in labels) + " | " + " | ".join(f"ε̄_M ({lab})" for lab in labels)
             + " |", "|" + "---:|" * (3 + 3 * len(labels))]
    first = frames[0]
    for i, h in enumerate(first.hct):
        rows = [f[f.hct == h] for f in frames]
        if any(r.empty for r in rows):
            continue
        r0 = rows[0].iloc[0]
        paper = "" if not np.isfinite(r0.paper) else f"{r0.paper:.2f}"
        pries = " / ".join(f"{r.iloc[0].pries:.3f}" for r in rows)
        lines.append(f"| {h:.2f} | " + " | ".join(f"{r.iloc[0].hct_discharge:.3f}, {r.iloc[0].dp_ratio:.3f}"
                                                 for r in rows)
                     + f" | {pries} | {paper} | "
                     + " | ".join(f"{r.iloc[0].diff_vs_pries * 100:+.1f} %" for r in rows) + " | "
                     + " | ".join(f"{r.iloc[0].eps_M_mean:.4f}" for r in rows) + " |")
    ratios = "; ".join(f"{lab}: {eps_ratio(sw):.3f}" for lab, sw in sweeps.items())
    lines += ["", "Hct: the requested discharge hematocrit; Pries at each series' measured H_D (in the order of the "
                  "series); the paper's points at its Hct.", "",
              f"ε̄_M(0.49) / ε̄_M(0.10) (paper 0.63): {ratios}. Run configs differ only in the calibrated values."]
    text = "\n".join(lines) + "\n"
    with atomic_path(md_path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return text
