"""Run a scene: the main loop, output records, snapshots, steadiness, progress, dataset.

Scenes handled here:

``plasma``
    The paper's channel without RBCs (inlet velocity u0, outlet p = 0).  It is steady:
    the run stops once the means of Δp and of the flow rate over the last
    ``analysis.steady_window`` differ from those over the window before by less than
    ``analysis.steady_tol`` (relative), or at ``analysis.t_end``.
``plasma-periodic``
    A periodic channel of length L driven at the flow rate u0·D (body force controlled
    every step); same stop rule.  Δp is then the equivalent drop ρ·g·L/3 plus the (small)
    pressure difference between the slabs.

``periodic``
    RBCs in a periodic channel of ``geometry.rbc_pitches`` pitches d_RBC = s0/(D Hct), one
    relaxed RBC per pitch on the centre line (:mod:`hctsweep.scenes.rbc`), flow-rate driven
    at u0 from rest; runs to ``analysis.t_end`` (RBC flows are not steady in the sense above:
    the averages are over ``analysis.window``: ``transit``, the default, the RBC ages at which
    an RBC of the paper's open channel is in its middle part, L/(3 u_RBC) to 2L/(3 u_RBC),
    and the run stops just after it; ``time``, t/T0 in [t_start, t_end], the long-time
    state; see docs/method.md#averaging-window).  The channel is homogeneous
    along x, so every RBC counts as "in the middle part" and Δp is the equivalent drop
    ρ g L/3 over the paper's L/3.  Per output time the dataset holds, per RBC, the membrane
    particle positions (unwrapped along the ring), the pressure and viscous force of the
    discrete NS equation on each membrane particle (m_i times the terms,
    :meth:`Simulation.fluid_accelerations`), centroid, h, ε, area and velocity; and the
    axial velocity profiles of plasma and inner fluid.

Outputs are recorded at ``output.output_interval`` (the time step is shortened to land on
each output time); particle snapshots at ``output.snapshot_interval``.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from . import __version__, metrics
from .config import Config
from .errors import SimulationError, UserError
from .io import provenance_attrs, write_netcdf
from .scenes.channel import open_channel, periodic_channel, poiseuille
from .solver import PHASES, Simulation

log = logging.getLogger(__name__)

__all__ = ["SCENES", "RunResult", "run_scene", "run_dataset"]


def _build_plasma(cfg: Config, hct=None, shape_path=None):
    st, geo = open_channel(cfg)
    return Simulation(cfg, st, geo, drive="open"), None


def _build_plasma_periodic(cfg: Config, hct=None, shape_path=None):
    st, geo = periodic_channel(cfg, cfg.geometry.length, initial="poiseuille")
    rho, mu, u0, D = cfg.fluid.density, cfg.fluid.viscosity, cfg.fluid.inlet_velocity, cfg.geometry.gap
    return Simulation(cfg, st, geo, drive="flow_rate", body_force=12.0 * mu * u0 / (rho * D * D)), None


def _build_rbc_periodic(cfg: Config, hct=None, shape_path=None):
    from .scenes.rbc import periodic_rbc_channel

    if hct is None:
        raise UserError("scene periodic: give the hematocrit (--hct)")
    st, geo, info = periodic_rbc_channel(cfg, hct, n_pitch=cfg.geometry.rbc_pitches, shape_path=shape_path)
    return Simulation(cfg, st, geo, drive="flow_rate"), info


def _build_rbc_channel(cfg: Config, hct=None, shape_path=None):
    from .scenes.rbc_channel import open_rbc_channel

    if hct is None:
        raise UserError("scene channel: give the hematocrit (--hct)")
    st, geo, info, flow = open_rbc_channel(cfg, hct, shape_path=shape_path)
    return Simulation(cfg, st, geo, drive="open", rbc_flow=flow), info


@dataclass(frozen=True)
class Scene:
    build: object  # (cfg, hct, shape_path) -> (Simulation, RBCScene | None)
    steady_after: float | None  # earliest steady stop in T0; None: runs to t_end
    rbc: bool  # has RBCs (needs --hct)


#: scene name -> Scene.  The open channel must first carry the fluid disturbed by the inlet
#: through the middle third (measured at d0 = 0.5 µm: the 0.05-T0 window test fires at
#: t/T0 = 0.1 with Δp -1.87 %, while the mean over t/T0 = 0.7-1.0 is -1.42 %); the periodic
#: one is uniform.
SCENES = {
    "plasma": Scene(_build_plasma, 0.5, False),
    "plasma-periodic": Scene(_build_plasma_periodic, 0.0, False),
    "periodic": Scene(_build_rbc_periodic, None, True),
    "channel": Scene(_build_rbc_channel, None, True),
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
    rbc: dict = field(default_factory=dict)  # RBC scenes: name -> list of per-record arrays
    info: object = None  # RBC scenes: the RBCScene of the builder
    steady_time: float = float("nan")
    wall_time: float = 0.0
    diag_time: float = 0.0  # wall time in the output records (s)
    snap_time: float = 0.0  # wall time in the particle snapshots (s)
    sim: Simulation | None = None


def _measure(sim: Simulation, res: RunResult, info) -> None:
    s, geo, cfg = sim.state, sim.geo, sim.cfg
    width = cfg.analysis.slab_width * geo.d0
    period = geo.length if geo.periodic else None
    if geo.periodic and sim.membrane is not None:
        # the mean pressure gradient of a periodic channel is -rho g exactly; over the paper's
        # L/3 (the short RBC channel's own thirds would be a fraction of a pitch)
        dp = cfg.fluid.density * sim.g * cfg.geometry.length / 3.0
    else:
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
    if sim.membrane is None:
        res.profile.append(metrics.velocity_profile(s, geo.length, geo.gap, geo.d0)[1])
    else:
        _measure_rbc(sim, res)


#: per-record RBC variables: name -> (dims after time, units, long_name)
RBC_VARS = {
    "rbc_x": (("rbc", "node"), "m", "membrane particle x, unwrapped along the ring (periodic: add multiples of the period)"),
    "rbc_y": (("rbc", "node"), "m", "membrane particle y"),
    "fp_x": (("rbc", "node"), "N", "pressure force on the membrane particle, x (m_i times -grad p / rho; per unit depth)"),
    "fp_y": (("rbc", "node"), "N", "pressure force on the membrane particle, y (per unit depth)"),
    "fv_x": (("rbc", "node"), "N", "viscous force on the membrane particle, x (m_i times nu lap u; per unit depth)"),
    "fv_y": (("rbc", "node"), "N", "viscous force on the membrane particle, y (per unit depth)"),
    "rbc_xc": (("rbc",), "m", "RBC area centroid x (wrapped into the period)"),
    "rbc_yc": (("rbc",), "m", "RBC area centroid y"),
    "rbc_h": (("rbc",), "m", "projection length h of the RBC on the cross-section (max y - min y of its membrane)"),
    "rbc_eps": (("rbc",), "1", "deformation index eps = |h - h0| / h0"),
    "rbc_area": (("rbc",), "m2", "RBC membrane polygon area"),
    "rbc_u": (("rbc",), "m s-1", "mean axial velocity of the RBC's membrane and inner particles"),
    "rbc_in_middle": (("rbc",), "1", "1 if the RBC's centroid is in the middle part (periodic: always)"),
    "F_pressure_rbc": (("rbc",), "1", "Eq. 8 RMS over the membrane of the pressure force per unit length, times l0**2 / k_l"),
    "F_viscous_rbc": (("rbc",), "1", "Eq. 8 RMS over the membrane of the viscous force per unit length, times l0**2 / k_l"),
    "F_total_rbc": (("rbc",), "1", "Eq. 8 RMS over the membrane of the total fluid force per unit length, times l0**2 / k_l"),
    "rbc_area_middle": ((), "m2", "RBC area inside the middle part (membrane polygons clipped to it; periodic: the "
                                  "whole box), per unit depth"),
    "rbc_flux": ((), "m2 s-1", "RBC area flux through the middle part's cross-sections, mean over them (per unit "
                               "depth; periodic: the whole box)"),
    "total_flux": ((), "m2 s-1", "total flux through the middle part's cross-sections: D times the mean axial velocity "
                                 "of its fluid particles (periodic: the whole box)"),
    "u_profile_plasma": (("y",), "m s-1", "mean axial velocity of plasma per row (periodic: whole channel; else the D x D square at the centre)"),
    "u_profile_inner": (("y",), "m s-1", "mean axial velocity of RBC inner fluid per row (same region; 0 where a row has none)"),
}


def _measure_rbc(sim: Simulation, res: RunResult) -> None:
    from .coupling import unwrapped_rings
    from .state import INNER, INTERIOR, PLASMA

    s, geo, cfg = sim.state, sim.geo, sim.cfg
    period = (geo.x_max - geo.x_min) if geo.periodic else 0.0
    rings = s.rings
    h_lo, h_hi = hct_region(geo)
    if rings is None or rings.n_rings == 0:  # an open channel between two RBCs
        rec = _empty_rbc_record(sim)
        rec["total_flux"] = np.asarray(metrics.hematocrit_record(s, np.zeros((0, 1)), np.zeros((0, 1)), np.zeros(0),
                                                                 h_lo, h_hi, geo.gap)[2])
        for k, v in rec.items():
            res.rbc.setdefault(k, []).append(v)
        return
    nr, nn = rings.n_rings, int(rings.ptr[1] - rings.ptr[0])
    xm, ym = unwrapped_rings(s.x, s.y, rings, period)
    xm, ym = xm.reshape(nr, nn), ym.reshape(nr, nn)
    m = metrics.rbc_measures(s, res.info.h0, period, unwrapped=(xm.ravel(), ym.ravel()))
    apx, apy, avx, avy = sim.fluid_accelerations()
    mass = cfg.fluid.density * geo.d0**2
    ii = rings.idx.reshape(nr, nn)
    ids = np.arange(nr) if sim.rbc_flow is None else np.asarray(sim.rbc_flow.ids)
    rec = dict(rbc_id=ids, rbc_x=xm, rbc_y=ym, fp_x=mass * apx[ii], fp_y=mass * apy[ii], fv_x=mass * avx[ii],
               fv_y=mass * avy[ii], rbc_xc=m["xc"], rbc_yc=m["yc"], rbc_h=m["h"], rbc_eps=m["eps"],
               rbc_area=m["area"], rbc_u=m["u"])
    scale = cfg.membrane.rest_length**2 / cfg.membrane.k_l
    rec["F_pressure_rbc"] = scale * metrics.force_rms(rec["fp_x"], rec["fp_y"], xm, ym)
    rec["F_viscous_rbc"] = scale * metrics.force_rms(rec["fv_x"], rec["fv_y"], xm, ym)
    rec["F_total_rbc"] = scale * metrics.force_rms(rec["fp_x"] + rec["fv_x"], rec["fp_y"] + rec["fv_y"], xm, ym)
    area, flux, total = metrics.hematocrit_record(s, xm, ym, m["u"], h_lo, h_hi, geo.gap, clip=not geo.periodic)
    rec.update(rbc_area_middle=np.asarray(area), rbc_flux=np.asarray(flux), total_flux=np.asarray(total))
    if geo.periodic:
        rec["rbc_in_middle"] = np.ones(nr, np.int8)
        x_lo, x_hi = -np.inf, np.inf
    else:
        rec["rbc_in_middle"] = ((m["xc"] >= geo.length / 3) & (m["xc"] < 2 * geo.length / 3)).astype(np.int8)
        x_lo, x_hi = 0.5 * (geo.length - geo.gap), 0.5 * (geo.length + geo.gap)
    ny = geo.ny
    for name, kind in (("u_profile_plasma", PLASMA), ("u_profile_inner", INNER)):
        sel = (s.kind == kind) & (s.zone == INTERIOR) & (s.x >= x_lo) & (s.x < x_hi)
        k = np.clip((s.y[sel] / geo.d0).astype(np.int64), 0, ny - 1)
        cnt = np.bincount(k, minlength=ny)
        tot = np.bincount(k, weights=s.u[sel], minlength=ny)
        rec[name] = np.divide(tot, cnt, out=np.zeros(ny), where=cnt > 0)
    for k, v in rec.items():
        res.rbc.setdefault(k, []).append(np.asarray(v))


def hct_region(geo) -> tuple[float, float]:
    """x-range (m) over which a run measures its hematocrits: the middle part [L/3, 2L/3] of
    the open channel, the whole box of a periodic one (every cross-section alike)."""
    if geo.periodic:
        return float(geo.x_min), float(geo.x_max)
    return geo.length / 3.0, 2.0 * geo.length / 3.0


def _empty_rbc_record(sim: Simulation) -> dict:
    nn = sim.cfg.membrane.n_particles
    rec = {"rbc_id": np.zeros(0, np.int64)}
    for name, (dims, _, _) in RBC_VARS.items():
        shape = tuple({"rbc": 0, "node": nn, "y": sim.geo.ny}[d] for d in dims)
        rec[name] = np.zeros(shape)
    return rec


def _steady(res: RunResult, n_win: int, tol: float) -> bool:
    if len(res.t) < 2 * n_win + 1:
        return False
    for series in (res.dp, res.flow):
        a = np.mean(series[-n_win:])
        b = np.mean(series[-2 * n_win:-n_win])
        if abs(a - b) > tol * abs(a):
            return False
    return True


def run_scene(cfg: Config, scene: str, *, t_end: float | None = None, hct: float | None = None,
              shape_path=None, checkpoint=None, resume: bool = False) -> RunResult:
    """Run ``scene`` to steady state or to ``t_end`` (in T0; default analysis.t_end).

    ``hct``: hematocrit of an RBC scene; ``shape_path``: rest-shape file (rule ``shape``;
    default: relaxed on the fly).  ``checkpoint``: path of the checkpoint file, written
    every ``output.checkpoint_interval`` T0 (:func:`write_checkpoint`); with ``resume`` the
    run continues from it (same config, scene and Hct, else an error).
    """
    if scene not in SCENES:
        raise UserError(f"unknown scene {scene!r}; allowed: {', '.join(SCENES)}")
    spec = SCENES[scene]
    if not spec.rbc and hct is not None:
        raise UserError(f"scene {scene} has no RBCs; --hct applies to: "
                        f"{', '.join(k for k, v in SCENES.items() if v.rbc)}")
    if resume and checkpoint is None:
        raise UserError("--resume needs a checkpoint file (--checkpoint)")
    steady_after = spec.steady_after
    stops_when_steady = steady_after is not None
    T0 = cfg.T0
    t_stop = (cfg.analysis.t_end if t_end is None else t_end) * T0
    out_dt = cfg.output.output_interval * T0
    snap_dt = cfg.output.snapshot_interval * T0
    ckpt_dt = cfg.output.checkpoint_interval * T0 if checkpoint is not None else 0.0
    n_win = max(2, int(round(cfg.analysis.steady_window / cfg.output.output_interval)))
    # the transit window stands in for the open channel's middle part; the channel has one
    transit = spec.rbc and cfg.analysis.window == "transit" and scene != "channel"
    # (a foreign or broken checkpoint is refused before the scene is built)
    saved = read_checkpoint(checkpoint, cfg, scene, hct) if resume and Path(checkpoint).exists() else None
    sim, scene_info = spec.build(cfg, hct, shape_path)
    wall_before = 0.0
    if saved is not None:
        res, next_out, next_snap, next_ckpt, wall_before = restore_checkpoint(saved, sim, scene_info)
        log.info("%s: resumed from %s at step %d, t/T0 = %.4f", scene, checkpoint, sim.state.step,
                 sim.state.t / T0)
    else:
        if resume:
            log.warning("%s: no checkpoint %s yet; starting from t = 0", scene, checkpoint)
        res = RunResult(scene, sim=sim, info=scene_info)
        _measure(sim, res, None)
        res.snapshots.append(_snapshot(sim))
        next_out, next_snap = out_dt, (snap_dt if snap_dt > 0 else np.inf)
        next_ckpt = ckpt_dt if ckpt_dt > 0 else np.inf
    s = sim.state
    t_wall0 = time.perf_counter()
    last_log = t_wall0
    steps0, fps0 = sim.counters["steps"], sim.counters["fluid_particle_steps"]
    log.info("%s: t_end = %.3g T0 (%.4g s), output every %.3g T0, %d fluid particles", scene, t_stop / T0, t_stop,
             cfg.output.output_interval, int(s.fluid.sum()))
    align = cfg.output.align_steps == "on" or (cfg.output.align_steps == "auto" and scene != "channel")
    while s.t < t_stop * (1 - 1e-12):
        dt, limit = sim.choose_dt()
        gap = min(next_out, t_stop) - s.t
        if not align:  # record at the first step past the output time (its time is stored)
            pass
        elif dt >= gap * (1 - 1e-9):
            dt, limit = gap, f"{limit}+output"
        elif dt > 0.5 * gap:  # two even steps instead of a long and a sliver
            dt, limit = 0.5 * gap, f"{limit}+output"
        try:
            info = sim.step(dt, limit)
        except SimulationError:
            if checkpoint is not None:  # the failed state, for diagnosis (not for --resume)
                failed = Path(str(checkpoint) + ".failed")
                write_checkpoint(failed, sim, res, cfg, scene, hct, next_out, next_snap, next_ckpt,
                                 wall_before + time.perf_counter() - t_wall0)
                log.error("%s: wrote the failed state to %s", scene, failed)
            raise
        if s.t >= next_out * (1 - 1e-9) or s.t >= t_stop * (1 - 1e-12):
            tm = time.perf_counter()
            _measure(sim, res, info)
            res.diag_time += time.perf_counter() - tm
            next_out += out_dt
            if s.t >= next_snap * (1 - 1e-9):
                tm = time.perf_counter()
                res.snapshots.append(_snapshot(sim))
                res.snap_time += time.perf_counter() - tm
                next_snap += snap_dt
            if stops_when_steady and s.t >= steady_after * T0 and _steady(res, n_win, cfg.analysis.steady_tol):
                res.steady_time = s.t
                log.info("%s: steady at t = %.4g T0 (Δp and flux changed < %.1e over %.3g T0)", scene, s.t / T0,
                         cfg.analysis.steady_tol, cfg.analysis.steady_window)
                break
            if transit and _past_transit(res, cfg, out_dt):
                log.info("%s: past the transit window (RBC ages %.4g-%.4g T0): stopping at t/T0 = %.4f", scene,
                         *(np.array(_transit(res, cfg)) / T0), s.t / T0)
                break
            if s.t >= next_ckpt * (1 - 1e-9) and s.t < t_stop * (1 - 1e-12):
                next_ckpt += ckpt_dt
                # (reads the run only: with or without checkpoints the run is the same)
                write_checkpoint(checkpoint, sim, res, cfg, scene, hct, next_out, next_snap, next_ckpt,
                                 wall_before + time.perf_counter() - t_wall0)
                log.info("%s: checkpoint at t/T0 = %.4f -> %s", scene, s.t / T0, checkpoint)
        now = time.perf_counter()
        if now - last_log > cfg.output.log_interval:
            last_log = now
            n = max(sim.counters["steps"] - steps0, 1)
            rate = (sim.counters["fluid_particle_steps"] - fps0) / max(now - t_wall0, 1e-9)
            extra = ""
            if res.rbc and sim.membrane is not None:
                mid = res.rbc["rbc_in_middle"][-1] > 0
                eps = res.rbc["rbc_eps"][-1][mid]
                extra = (f", eps_M = {eps.mean() if eps.size else float('nan'):.4f}, {s.n_rbc} RBCs, area drift "
                         f"{np.max(np.abs(sim.membrane.measures(s)[3])):.1e}")
            log.info("%s: step %d, t = %.5g s, t/T0 = %.4f, dt = %.3g s (%s), ppe it %d, visc it %d, "
                     "Δp = %.4g Pa%s, %.3g fluid-particle-steps/s, %.1f ms/step", scene, s.step, s.t, s.t / T0,
                     info.dt, info.limit, info.ppe_iterations, info.visc_iterations, res.dp[-1], extra, rate,
                     1e3 * (now - t_wall0) / n)
    res.wall_time = wall_before + time.perf_counter() - t_wall0
    if not res.snapshots or res.snapshots[-1]["t"] < s.t:
        res.snapshots.append(_snapshot(sim))
    log.info("%s: %d steps in %.1f s; ms/step %s", scene, sim.counters["steps"], res.wall_time,
             json.dumps({k: round(v, 2) for k, v in sim.timing_table().items()}))
    return res


def _transit(res: RunResult, cfg: Config) -> tuple[float, float]:
    u = np.array([r.mean() for r in res.rbc["rbc_u"]])
    return metrics.transit_window(np.asarray(res.t), u, cfg.geometry.length)


def _past_transit(res: RunResult, cfg: Config, out_dt: float) -> bool:
    """True once the run has covered the transit window (analysis.window = transit) by two records."""
    t = res.t[-1]
    if t < 0.1 * cfg.T0:
        return False
    return t >= _transit(res, cfg)[1] + 2 * out_dt


#: version of the checkpoint layout (write_checkpoint); a checkpoint of another is refused
CHECKPOINT_FORMAT = 2

#: RunResult time series stored as one array each (name -> dtype)
_SERIES = {"t": np.float64, "dp": np.float64, "flow": np.float64, "g": np.float64, "dt": np.float64,
           "n_fluid": np.int64, "ppe_it": np.int64}
_SNAP_ARRAYS = ("x", "y", "u", "v", "p", "kind", "zone")


def _pack_records(prefix: str, recs: list, arr: dict) -> None:
    """A list of arrays (shapes may differ) as ``prefix.data`` (all raveled, concatenated) and
    ``prefix.shapes`` (one row per record); :func:`_unpack_records` inverts it exactly."""
    ndim = max((np.ndim(r) for r in recs), default=0)
    arr[f"{prefix}.shapes"] = np.array([np.shape(r) for r in recs], np.int64).reshape(len(recs), ndim)
    arr[f"{prefix}.data"] = np.concatenate([np.ravel(r) for r in recs]) if recs else np.zeros(0)


def _unpack_records(prefix: str, arr) -> list:
    data, shapes = arr[f"{prefix}.data"], arr[f"{prefix}.shapes"]
    ends = np.cumsum([int(np.prod(sh)) for sh in shapes]).astype(np.int64)
    return [data[a:b].reshape(tuple(sh)) for a, b, sh in zip(np.concatenate([[0], ends[:-1]]), ends, shapes)]


def write_checkpoint(path, sim: Simulation, res: RunResult, cfg: Config, scene: str, hct, next_out, next_snap,
                     next_ckpt, wall: float) -> None:
    """Everything the loop needs to continue, as explicit arrays in an ``.npz`` file (no
    pickles), written atomically (temp file + rename).

    ``meta`` (a JSON string) holds the format version :data:`CHECKPOINT_FORMAT`, the
    hctsweep version, scene, Hct, the resolved config, the loop's next output, snapshot and
    checkpoint times and the run's scalars; the arrays are the simulation's state
    (:meth:`Simulation.export_state`: particles, solver state such as the pressure
    hierarchy's age and source matrix) and the records so far.  It only reads the run:
    a run writing checkpoints is the run without them, step for step.
    """
    from .io import atomic_path

    sim_scal, arr = sim.export_state()
    arr = {f"sim.{k}": v for k, v in arr.items()}
    for k, dtype in _SERIES.items():
        arr[f"res.{k}"] = np.asarray(getattr(res, k), dtype=dtype)
    _pack_records("res.profile", res.profile, arr)
    arr["res.snap_t"] = np.array([sn["t"] for sn in res.snapshots], np.float64)
    for k in _SNAP_ARRAYS:
        _pack_records(f"res.snap_{k}", [sn[k] for sn in res.snapshots], arr)
    for k, recs in res.rbc.items():
        _pack_records(f"res.rbc.{k}", recs, arr)
    meta = dict(format=CHECKPOINT_FORMAT, version=__version__, scene=scene, hct=hct, config=cfg.to_json(),
                loop=dict(next_out=next_out, next_snap=next_snap, next_ckpt=next_ckpt, wall=wall),
                result=dict(steady_time=res.steady_time, diag_time=res.diag_time, snap_time=res.snap_time,
                            rbc=list(res.rbc)),
                sim=sim_scal)
    arr["meta"] = np.array(json.dumps(meta))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arr)


def read_checkpoint(path, cfg: Config, scene: str, hct) -> tuple[dict, dict]:
    """Read and check a checkpoint: ``(meta, arrays)`` for :func:`restore_checkpoint`.

    Refuses (:class:`UserError`) a file that is not a readable checkpoint, one of another
    format version or hctsweep version, and one written for another scene, Hct or config.
    """
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
        if magic != b"PK\x03\x04":
            raise ValueError(f"not an .npz archive (checkpoints of format {CHECKPOINT_FORMAT} are; older ones "
                             "were pickles)")
        with np.load(path, allow_pickle=False) as z:
            arr = {k: z[k] for k in z.files}
        meta = json.loads(str(arr.pop("meta")))
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the user's to remove
        raise UserError(f"checkpoint {path}: unreadable ({type(exc).__name__}: {exc}); delete it to start over") \
            from None
    fmt = meta.get("format") if isinstance(meta, dict) else None
    if fmt != CHECKPOINT_FORMAT:
        raise UserError(f"checkpoint {path}: format version {fmt}, this hctsweep reads version {CHECKPOINT_FORMAT}; "
                        "delete it to start over")
    if meta.get("version") != __version__:
        raise UserError(f"checkpoint {path}: written by hctsweep {meta.get('version')}, this is {__version__}; "
                        "delete it to start over")
    for key, want in (("scene", scene), ("hct", hct), ("config", cfg.to_json())):
        if meta.get(key) != want:
            raise UserError(f"checkpoint {path}: written for another {key} than this run's; delete it to start over")
    return meta, arr


def restore_checkpoint(saved: tuple[dict, dict], sim: Simulation, info=None):
    """Restore ``sim`` (built from the checkpoint's config and scene) from what
    :func:`read_checkpoint` gave; returns (result, next_out, next_snap, next_ckpt, wall)."""
    try:
        return _restore(saved, sim, info)
    except KeyError as exc:  # (a checkpoint that passed read_checkpoint but lacks an array)
        raise UserError(f"checkpoint: incomplete (no {exc}); delete it to start over") from None


def _restore(saved, sim, info):
    meta, arr = saved
    scene = meta["scene"]
    pre = "sim."
    sim.import_state(meta["sim"], {k[len(pre):]: v for k, v in arr.items() if k.startswith(pre)})
    res = RunResult(scene, sim=sim, info=info)
    for k in _SERIES:
        setattr(res, k, arr[f"res.{k}"].tolist())
    res.profile = _unpack_records("res.profile", arr)
    snaps = {k: _unpack_records(f"res.snap_{k}", arr) for k in _SNAP_ARRAYS}
    res.snapshots = [dict(t=float(t), **{k: snaps[k][i] for k in _SNAP_ARRAYS})
                     for i, t in enumerate(arr["res.snap_t"])]
    res.rbc = {k: _unpack_records(f"res.rbc.{k}", arr) for k in meta["result"]["rbc"]}
    res.steady_time = float(meta["result"]["steady_time"])
    res.diag_time = float(meta["result"]["diag_time"])
    res.snap_time = float(meta["result"]["snap_time"])
    lp = meta["loop"]
    return res, float(lp["next_out"]), float(lp["next_snap"]), float(lp["next_ckpt"]), float(lp["wall"])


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
    dp0 = metrics.poiseuille_dp(cfg.fluid.viscosity, cfg.fluid.inlet_velocity, cfg.geometry.length / 3, geo.gap)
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
        n_spawned=int(sim.state.n_spawned),
        n_removed=int(sim.state.n_removed),
        ms_per_step=json.dumps({k: round(v, 3) for k, v in sim.timing_table().items()}),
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
        pressure_passes=int(sim.pressure_passes),
        inlet_pressure=sim.inlet_pressure or "none",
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
    h_lo, h_hi = hct_region(res.sim.geo)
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
    h_lo, h_hi = hct_region(res.sim.geo)
    return dict(hct=info.hct, d_rbc=info.d_rbc, hct_region_start=h_lo, hct_region_end=h_hi, n_rbc=int(ds.sizes["rbc"]), h0=info.h0, rbc_area0=info.area0,
                max_area_drift=float(np.nanmax(np.abs(drift))) if np.isfinite(drift).any() else 0.0,
                k_l=cfg.membrane.k_l, l0=cfg.membrane.rest_length, **extra)


def run_and_write(cfg: Config, scene: str, out, *, t_end: float | None = None, hct: float | None = None,
                  shape_path=None, checkpoint=None, resume: bool = False, box_hct: float | None = None) -> xr.Dataset:
    """Run, write the dataset atomically, then remove the (now superseded) checkpoint.

    ``hct`` is the discharge hematocrit H_D in every RBC scene: the ``periodic`` scene finds
    the box that delivers it (:func:`hctsweep.discharge.run_at_discharge`); ``box_hct``
    instead runs the periodic box at that tube hematocrit, without the search."""
    if box_hct is not None:
        if scene != "periodic" or hct is not None:
            raise UserError("--box-hct applies to the periodic scene, in place of --hct")
        res = run_scene(cfg, scene, t_end=t_end, hct=box_hct, shape_path=shape_path, checkpoint=checkpoint,
                        resume=resume)
        ds = run_dataset(res, cfg)
        ds.attrs.update(hct_box=float(box_hct), hct_meaning="box")
    elif scene == "periodic" and hct is not None:
        from .discharge import run_at_discharge

        ds = run_at_discharge(cfg, hct, t_end=t_end, shape_path=shape_path, checkpoint=checkpoint, resume=resume)
    else:
        res = run_scene(cfg, scene, t_end=t_end, hct=hct, shape_path=shape_path, checkpoint=checkpoint, resume=resume)
        ds = run_dataset(res, cfg)
        if "hct" in ds.attrs:
            ds.attrs.update(hct_meaning="discharge")
    write_netcdf(ds, out)
    if checkpoint is not None:
        Path(checkpoint).unlink(missing_ok=True)
    return ds


__all__ += ["run_and_write", "PHASES"]
