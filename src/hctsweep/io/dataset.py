"""The run dataset (netCDF via xarray): time series, profiles, particle snapshots, RBC
records and provenance, every variable with ``units`` and ``long_name``.
"""

from __future__ import annotations

import json

import numba
import numpy as np
import xarray as xr

from ..analysis import metrics
from ..config import Config
from .netcdf import provenance_attrs
from ..driver.records import RBC_VARS, RunResult, hct_region
from ..scenes.channel import poiseuille

__all__ = ["run_dataset"]


def run_dataset(res: RunResult, cfg: Config) -> xr.Dataset:
    """The run dataset: time series, middle-part profiles, particle snapshots, provenance."""
    sim = res.sim
    geo = sim.geo
    T0 = cfg.T0
    t = np.asarray(res.t)
    y_c = (np.arange(geo.ny) + 0.5) * geo.d0
    dp0 = metrics.poiseuille_dp(cfg.fluid.viscosity, cfg.fluid.inlet_velocity, cfg.geometry.length / 3, geo.gap)
    snaps = res.snapshots
    counts = np.array([sn["x"].size for sn in snaps], dtype=np.int64)
    cat = lambda k: np.concatenate([sn[k] for sn in snaps])  # noqa: E731
    ds = xr.Dataset(
        data_vars=dict(
            t_T0=("time", t / T0, dict(units="1", long_name="time / T0 (T0 = L/u0)")),
            dp=("time", np.asarray(res.dp),
                dict(units="Pa", long_name="pressure drop over L/3: the plates' friction on the fluid of the "
                                           "measuring region (middle part or whole box) per cross-section")),
            dp_drive=("time", np.asarray(res.dp_drive),
                      dict(units="Pa", long_name="pressure drop over L/3 from the drive and the slab pressures at "
                                                 "L/3 and 2L/3 (differs from dp by the discrete pressure gradient's "
                                                 "net force)")),
            flow_rate=("time", np.asarray(res.flow),
                       dict(units="m2 s-1", long_name="flow rate per unit depth through the middle part")),
            body_force=("time", np.asarray(res.g), dict(units="m s-2", long_name="driving acceleration along x")),
            dt=("time", np.asarray(res.dt), dict(units="s", long_name="time step of the last step before the record")),
            n_fluid=("time", np.asarray(res.n_fluid, dtype=np.int64), dict(units="1", long_name="fluid particles")),
            ppe_iterations=("time", np.asarray(res.ppe_it, dtype=np.int64),
                            dict(units="1", long_name="pressure-solver iterations of the last step")),
            u_poiseuille=("y", poiseuille(y_c, geo.gap, cfg.fluid.inlet_velocity),
                          dict(units="m s-1", long_name="plane-Poiseuille profile with mean velocity u0")),
            snapshot_time=("snapshot", np.array([sn["t"] for sn in snaps]),
                           dict(units="s", long_name="time of the particle snapshot")),
            snapshot_count=("snapshot", counts, dict(units="1", long_name="particles in the snapshot",
                                                     sample_dimension="obs")),
            px=("obs", cat("x"), dict(units="m", long_name="particle x")),
            py=("obs", cat("y"), dict(units="m", long_name="particle y")),
            pu=("obs", cat("u"), dict(units="m s-1", long_name="particle velocity x")),
            pv=("obs", cat("v"), dict(units="m s-1", long_name="particle velocity y")),
            pp=("obs", cat("p"), dict(units="Pa", long_name="particle pressure")),
            pkind=("obs", cat("kind"), dict(units="1", long_name="particle kind",
                                            flag_values=np.arange(5, dtype=np.int8),
                                            flag_meanings="plasma inner_fluid membrane wall dummy")),
        ),
        coords=dict(
            time=("time", t, dict(units="s", long_name="simulated time")),
            y=("y", y_c, dict(units="m", long_name="distance from the lower plate (row centre)")),
        ),
    )
    # final values: means over the second half of the run (at least one steady window)
    n_win = max(2, int(round(cfg.analysis.steady_window / cfg.output.output_interval)), len(res.t) // 2)
    dp_mean = float(np.mean(res.dp[-n_win:]))
    ua = ds.u_poiseuille.values
    extra = {}
    if res.rbc:
        _add_rbc_vars(ds, res, cfg)
        extra = _rbc_attrs(ds, res, cfg)
        prof_err = float("nan")
    else:
        ds["u_profile"] = (("time", "y"), np.asarray(res.profile),
                           dict(units="m s-1", long_name="mean axial velocity per row in the middle part"))
        prof = np.mean(np.asarray(res.profile)[-n_win:], axis=0)
        prof_err = float(np.linalg.norm(prof - ua) / np.linalg.norm(ua))
    c = sim.counters
    ds.attrs = dict(
        title=f"hctsweep run: scene {res.scene}",
        scene=res.scene,
        dp0_poiseuille=dp0,
        dp_final=dp_mean,
        dp_error=dp_mean / dp0 - 1.0,
        profile_l2_error=prof_err if np.isfinite(prof_err) else -1.0,
        steady=int(np.isfinite(res.steady_time)),
        steady_time=float(res.steady_time) if np.isfinite(res.steady_time) else -1.0,
        steps=int(c["steps"]),
        wall_time=res.wall_time,
        diagnostics_time=res.diag_time,
        snapshot_wall_time=res.snap_time,
        records=int(len(res.t)),
        fluid_particle_steps_per_s=c["fluid_particle_steps"] / max(res.wall_time, 1e-9),
        ms_per_step=json.dumps({k: round(v, 3) for k, v in sim.timing_table().items()}),
        numba_threads=int(numba.get_num_threads()),
        mean_ppe_iterations=c["ppe_iterations"] / max(c["steps"], 1),
        mean_visc_iterations=c["visc_iterations"] / max(c["steps"], 1),
        ppe_rebuilds=int(c["ppe_rebuilds"]),
        density_capped_steps=int(c["density_capped"]),
        viscosity=cfg.numerics.viscosity,
        ppe_solver=cfg.numerics.ppe_solver,
        integrator=cfg.numerics.integrator,
        gradient=sim.gradient,
        divergence=sim.divergence,
        density_correction=sim.density_correction,
        resolved_options=json.dumps(sim.options),
        **extra,
        attrs_units=json.dumps(dict(dp0_poiseuille="Pa", dp_final="Pa", steady_time="s (-1: not steady)",
                                    wall_time="s", diagnostics_time="s", snapshot_wall_time="s", ms_per_step="ms")),
        **provenance_attrs(cfg),
    )
    return ds


def _rbc_table(res: RunResult, name: str, dims) -> np.ndarray:
    """Records of an RBC variable as one (time, rbc id, ...) array.

    In the channel scene RBCs enter and leave: the rbc dimension runs over every RBC id the
    run had, and a record holds NaN (int flags: 0) for the RBCs not in the channel then."""
    recs = res.rbc[name]
    if "rbc" not in dims:
        return np.stack(recs)
    ids = res.rbc["rbc_id"]
    n_id = 1 + max((int(i.max()) for i in ids if i.size), default=-1)
    first = recs[0]
    flag = name == "rbc_in_middle"
    out = np.full((len(recs), n_id) + first.shape[1:], 0 if flag else np.nan, dtype=np.int8 if flag else float)
    for k, (i, v) in enumerate(zip(ids, recs)):
        out[k, i] = v
    return out


def _add_rbc_vars(ds: xr.Dataset, res: RunResult, cfg: Config) -> None:
    gaps = res.sim.rbc_flow is not None
    for name, (dims, units, long_name) in RBC_VARS.items():
        attrs = dict(units=units, long_name=long_name)
        if gaps and "rbc" in dims and name != "rbc_in_middle":
            attrs["nan_meaning"] = "the RBC is not in the channel at this record (rbc_present = 0)"
        ds[name] = (("time",) + dims, _rbc_table(res, name, dims), attrs)
    ds["rbc_present"] = (("time", "rbc"), np.isfinite(ds.rbc_xc.values).astype(np.int8),
                         dict(units="1", long_name="1 if the RBC is in the channel at the record (channel scene: "
                                                   "RBCs enter and leave; NaN where it is not)"))
    none = dict(nan_meaning="no RBC in the middle part at this record")
    ds["eps_M"] = ("time", metrics.middle_mean(ds.rbc_eps.values, ds.rbc_in_middle.values),
                   dict(units="1", long_name="mean deformation index of the RBCs in the middle part", **none))
    for part in ("pressure", "viscous", "total"):
        ds[f"F_{part}"] = ("time", metrics.middle_mean(ds[f"F_{part}_rbc"].values, ds.rbc_in_middle.values),
                           dict(units="1", long_name=f"Eq. 8 {part} fluid force F l0**2/k_l, mean over the RBCs "
                                                     "in the middle part", **none))
    h_lo, h_hi = hct_region(res.sim)
    ds["hct_tube"] = ("time", ds.rbc_area_middle.values / (res.sim.geo.gap * (h_hi - h_lo)),
                      dict(units="1", long_name="tube hematocrit H_T: RBC area fraction of the middle part (periodic: "
                                                "the whole box)"))
    ds["rbc"] = ("rbc", np.arange(ds.sizes["rbc"]), dict(units="1", long_name="RBC index"))
    ds["node"] = ("node", np.arange(ds.sizes["node"]), dict(units="1", long_name="membrane node (ring order, CCW)"))


def _rbc_attrs(ds: xr.Dataset, res: RunResult, cfg: Config) -> dict:
    info = res.info
    flow = res.sim.rbc_flow
    if flow is None:
        drift = ds.rbc_area.values / res.sim.membrane.area0[None, :] - 1.0
        extra = {}
    else:  # the area reference of each RBC is its area at insertion (first record it appears in)
        area = ds.rbc_area.values
        first = np.argmax(np.isfinite(area), axis=0)
        drift = area / area[first, np.arange(area.shape[1])][None, :] - 1.0
        extra = dict(rbc_inserted=int(flow.inserted), rbc_left=int(flow.removed), rbc_insertion_delays=int(flow.delayed),
                     rbc_interval=float(flow.interval))
    h_lo, h_hi = hct_region(res.sim)
    return dict(hct=info.hct, d_rbc=info.d_rbc, hct_region_start=h_lo, hct_region_end=h_hi, n_rbc=int(ds.sizes["rbc"]), h0=info.h0, rbc_area0=info.area0,
                max_area_drift=float(np.nanmax(np.abs(drift))) if np.isfinite(drift).any() else 0.0,
                k_l=cfg.membrane.k_l, l0=cfg.membrane.rest_length, **extra)
