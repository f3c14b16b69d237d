"""Run a scene: the main loop, output records, snapshots, steadiness, progress, dataset.

Scenes handled here (fluid only; RBC scenes build on the same loop):

``plasma``
    The paper's channel without RBCs (inlet velocity u0, outlet p = 0).  It is steady:
    the run stops once the means of Δp and of the flow rate over the last
    ``analysis.steady_window`` differ from those over the window before by less than
    ``analysis.steady_tol`` (relative), or at ``analysis.t_end``.
``plasma-periodic``
    A periodic channel of length L driven at the flow rate u0·D (body force controlled
    every step); same stop rule.  Δp is then the equivalent drop ρ·g·L/3 plus the (small)
    pressure difference between the slabs.

Outputs are recorded at ``output.output_interval`` (the time step is shortened to land on
each output time); particle snapshots at ``output.snapshot_interval``.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from . import metrics
from .config import Config
from .errors import UserError
from .io import provenance_attrs, write_netcdf
from .scenes.channel import open_channel, periodic_channel, poiseuille
from .solver import PHASES, Simulation

log = logging.getLogger(__name__)

__all__ = ["SCENES", "RunResult", "run_scene", "run_dataset"]


def _build_plasma(cfg: Config):
    st, geo = open_channel(cfg)
    return Simulation(cfg, st, geo, drive="open")


def _build_plasma_periodic(cfg: Config):
    st, geo = periodic_channel(cfg, cfg.geometry.length, initial="poiseuille")
    rho, mu, u0, D = cfg.fluid.density, cfg.fluid.viscosity, cfg.fluid.inlet_velocity, cfg.geometry.gap
    return Simulation(cfg, st, geo, drive="flow_rate", body_force=12.0 * mu * u0 / (rho * D * D))


#: scene name -> (builder, earliest steady stop in T0 or None for "runs to t_end")
#: The open channel must first carry the fluid disturbed by the inlet through the middle
#: third (measured at d0 = 0.5 µm: the 0.05-T0 window test fires at t/T0 = 0.1 with Δp
#: -1.87 %, while the mean over t/T0 = 0.7-1.0 is -1.42 %); the periodic one is uniform.
SCENES = {
    "plasma": (_build_plasma, 0.5),
    "plasma-periodic": (_build_plasma_periodic, 0.0),
}


@dataclass
class RunResult:
    scene: str
    t: list = field(default_factory=list)
    dp: list = field(default_factory=list)
    flow: list = field(default_factory=list)
    g: list = field(default_factory=list)
    dt: list = field(default_factory=list)
    n_fluid: list = field(default_factory=list)
    ppe_it: list = field(default_factory=list)
    profile: list = field(default_factory=list)
    snapshots: list = field(default_factory=list)
    steady_time: float = float("nan")
    wall_time: float = 0.0
    sim: Simulation | None = None


def _measure(sim: Simulation, res: RunResult, info) -> None:
    s, geo, cfg = sim.state, sim.geo, sim.cfg
    width = cfg.analysis.slab_width * geo.d0
    period = geo.length if geo.periodic else None
    dp = metrics.pressure_drop(s, geo.length, width, period)
    if geo.periodic:
        dp += cfg.fluid.density * sim.g * geo.length / 3.0
    res.t.append(s.t)
    res.dp.append(dp)
    res.flow.append(metrics.flow_rate(s, geo.length, geo.gap, geo.d0))
    res.g.append(sim.g)
    res.dt.append(info.dt if info else 0.0)
    res.n_fluid.append(int(s.fluid.sum()))
    res.ppe_it.append(info.ppe_iterations if info else 0)
    res.profile.append(metrics.velocity_profile(s, geo.length, geo.gap, geo.d0)[1])


def _steady(res: RunResult, n_win: int, tol: float) -> bool:
    if len(res.t) < 2 * n_win + 1:
        return False
    for series in (res.dp, res.flow):
        a = np.mean(series[-n_win:])
        b = np.mean(series[-2 * n_win:-n_win])
        if abs(a - b) > tol * abs(a):
            return False
    return True


def run_scene(cfg: Config, scene: str, *, t_end: float | None = None) -> RunResult:
    """Run ``scene`` to steady state or to ``t_end`` (in T0; default analysis.t_end)."""
    if scene not in SCENES:
        raise UserError(f"unknown scene {scene!r}; allowed: {', '.join(SCENES)}")
    build, steady_after = SCENES[scene]
    stops_when_steady = steady_after is not None
    T0 = cfg.T0
    t_stop = (cfg.analysis.t_end if t_end is None else t_end) * T0
    out_dt = cfg.output.output_interval * T0
    snap_dt = cfg.output.snapshot_interval * T0
    n_win = max(2, int(round(cfg.analysis.steady_window / cfg.output.output_interval)))
    sim = build(cfg)
    res = RunResult(scene, sim=sim)
    s = sim.state
    _measure(sim, res, None)
    res.snapshots.append(_snapshot(sim))
    next_out, next_snap = out_dt, (snap_dt if snap_dt > 0 else np.inf)
    t_wall0 = time.perf_counter()
    last_log = t_wall0
    log.info("%s: t_end = %.3g T0 (%.4g s), output every %.3g T0, %d fluid particles", scene, t_stop / T0, t_stop,
             cfg.output.output_interval, int(s.fluid.sum()))
    while s.t < t_stop * (1 - 1e-12):
        dt, limit = sim.choose_dt()
        gap = min(next_out, t_stop) - s.t
        if dt >= gap * (1 - 1e-9):
            dt, limit = gap, f"{limit}+output"
        elif dt > 0.5 * gap:  # two even steps instead of a long and a sliver
            dt, limit = 0.5 * gap, f"{limit}+output"
        info = sim.step(dt, limit)
        if s.t >= next_out * (1 - 1e-9) or s.t >= t_stop * (1 - 1e-12):
            _measure(sim, res, info)
            next_out += out_dt
            if s.t >= next_snap * (1 - 1e-9):
                res.snapshots.append(_snapshot(sim))
                next_snap += snap_dt
            if stops_when_steady and s.t >= steady_after * T0 and _steady(res, n_win, cfg.analysis.steady_tol):
                res.steady_time = s.t
                log.info("%s: steady at t = %.4g T0 (Δp and flux changed < %.1e over %.3g T0)", scene, s.t / T0,
                         cfg.analysis.steady_tol, cfg.analysis.steady_window)
                break
        now = time.perf_counter()
        if now - last_log > cfg.output.log_interval:
            last_log = now
            n = max(sim.counters["steps"], 1)
            rate = sim.counters["fluid_particle_steps"] / max(now - t_wall0, 1e-9)
            log.info("%s: step %d, t = %.5g s, t/T0 = %.4f, dt = %.3g s (%s), ppe it %d, visc it %d, "
                     "Δp = %.4g Pa, %.3g fluid-particle-steps/s, %.1f ms/step", scene, s.step, s.t, s.t / T0, info.dt,
                     info.limit, info.ppe_iterations, info.visc_iterations, res.dp[-1], rate,
                     1e3 * (now - t_wall0) / n)
    res.wall_time = time.perf_counter() - t_wall0
    if not res.snapshots or res.snapshots[-1]["t"] < s.t:
        res.snapshots.append(_snapshot(sim))
    log.info("%s: %d steps in %.1f s; ms/step %s", scene, sim.counters["steps"], res.wall_time,
             json.dumps({k: round(v, 2) for k, v in sim.timing_table().items()}))
    return res


def _snapshot(sim: Simulation) -> dict:
    s = sim.state
    return dict(t=s.t, x=s.x.copy(), y=s.y.copy(), u=s.u.copy(), v=s.v.copy(), p=s.p.copy(), kind=s.kind.copy(),
                zone=s.zone.copy())


def run_dataset(res: RunResult, cfg: Config) -> xr.Dataset:
    """The run dataset: time series, middle-part profiles, particle snapshots, provenance."""
    sim = res.sim
    geo = sim.geo
    T0 = cfg.T0
    t = np.asarray(res.t)
    y_c = (np.arange(geo.ny) + 0.5) * geo.d0
    dp0 = metrics.poiseuille_dp(cfg.fluid.viscosity, cfg.fluid.inlet_velocity, geo.length / 3, geo.gap)
    snaps = res.snapshots
    counts = np.array([sn["x"].size for sn in snaps], dtype=np.int64)
    cat = lambda k: np.concatenate([sn[k] for sn in snaps])  # noqa: E731
    ds = xr.Dataset(
        data_vars=dict(
            t_T0=("time", t / T0, dict(units="1", long_name="time / T0 (T0 = L/u0)")),
            dp=("time", np.asarray(res.dp), dict(units="Pa", long_name="pressure drop between x = L/3 and 2L/3")),
            flow_rate=("time", np.asarray(res.flow),
                       dict(units="m2 s-1", long_name="flow rate per unit depth through the middle part")),
            body_force=("time", np.asarray(res.g), dict(units="m s-2", long_name="driving acceleration along x")),
            dt=("time", np.asarray(res.dt), dict(units="s", long_name="time step of the last step before the record")),
            n_fluid=("time", np.asarray(res.n_fluid, dtype=np.int64), dict(units="1", long_name="fluid particles")),
            ppe_iterations=("time", np.asarray(res.ppe_it, dtype=np.int64),
                            dict(units="1", long_name="pressure-solver iterations of the last step")),
            u_profile=(("time", "y"), np.asarray(res.profile),
                       dict(units="m s-1", long_name="mean axial velocity per row in the middle part")),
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
            pzone=("obs", cat("zone"), dict(units="1", long_name="particle zone",
                                            flag_values=np.arange(3, dtype=np.int8),
                                            flag_meanings="interior inflow_buffer outflow_buffer")),
        ),
        coords=dict(
            time=("time", t, dict(units="s", long_name="simulated time")),
            y=("y", y_c, dict(units="m", long_name="distance from the lower plate (row centre)")),
        ),
    )
    # final values: means over the second half of the run (at least one steady window), since
    # the open channel's instantaneous Δp scatters by ~1 % (measured at d0 = 0.5 µm)
    n_win = max(2, int(round(cfg.analysis.steady_window / cfg.output.output_interval)), len(res.t) // 2)
    dp_mean = float(np.mean(res.dp[-n_win:]))
    prof = np.mean(np.asarray(res.profile)[-n_win:], axis=0)
    ua = ds.u_poiseuille.values
    c = sim.counters
    ds.attrs = dict(
        title=f"hctsweep run: scene {res.scene}",
        scene=res.scene,
        dp0_poiseuille=dp0,
        dp_final=dp_mean,
        dp_error=dp_mean / dp0 - 1.0,
        profile_l2_error=float(np.linalg.norm(prof - ua) / np.linalg.norm(ua)),
        steady=int(np.isfinite(res.steady_time)),
        steady_time=float(res.steady_time) if np.isfinite(res.steady_time) else -1.0,
        steps=int(c["steps"]),
        wall_time=res.wall_time,
        fluid_particle_steps_per_s=c["fluid_particle_steps"] / max(res.wall_time, 1e-9),
        n_spawned=int(sim.state.n_spawned),
        n_removed=int(sim.state.n_removed),
        ms_per_step=json.dumps({k: round(v, 3) for k, v in sim.timing_table().items()}),
        mean_ppe_iterations=c["ppe_iterations"] / max(c["steps"], 1),
        mean_visc_iterations=c["visc_iterations"] / max(c["steps"], 1),
        ppe_rebuilds=int(c["ppe_rebuilds"]),
        viscosity=cfg.numerics.viscosity,
        ppe_solver=cfg.numerics.ppe_solver,
        attrs_units=json.dumps(dict(dp0_poiseuille="Pa", dp_final="Pa", steady_time="s (-1: not steady)",
                                    wall_time="s", ms_per_step="ms")),
        **provenance_attrs(cfg),
    )
    return ds


def run_and_write(cfg: Config, scene: str, out, *, t_end: float | None = None) -> xr.Dataset:
    res = run_scene(cfg, scene, t_end=t_end)
    ds = run_dataset(res, cfg)
    write_netcdf(ds, out)
    return ds


__all__ += ["run_and_write", "PHASES"]
