"""Run a scene: the main loop (output times, snapshots, checkpoints, steadiness, progress).

The records are :mod:`hctsweep.driver.records`, the dataset :mod:`hctsweep.io.dataset`, the
checkpoints :mod:`hctsweep.driver.checkpoint`.

Scenes handled here (every channel is periodic in x; the channel scene's fluid
recirculates too):

``plasma-periodic``
    The channel without RBCs: a periodic channel of length L driven at the flow rate u0·D
    (body force controlled every step).  It is steady: the run stops once the means of Δp
    and of the flow rate over the last ``analysis.steady_window`` differ from those over
    the window before by less than ``analysis.steady_tol`` (relative), or at
    ``analysis.t_end``.  Δp is the plates' friction per cross-section over L/3
    (:func:`hctsweep.driver.records.wall_dp`), as in every scene.

``periodic``
    RBCs in a periodic channel of whole pitches d_RBC = s0/(D Hct), at least
    ``geometry.rbc_box_length`` D long (:func:`hctsweep.scenes.rbc.box_pitches`), one
    relaxed RBC per pitch on the centre line (:mod:`hctsweep.scenes.rbc`), flow-rate driven
    at u0 from rest; runs to ``analysis.t_end`` (RBC flows are not steady in the sense above:
    the averages are over ``analysis.window``: ``transit``, the default, the RBC ages at which
    an RBC of the paper's channel is in its middle part, L/(3 u_RBC) to 2L/(3 u_RBC),
    and the run stops just after it; ``time``, t/T0 in [t_start, t_end], the long-time
    state; see docs/method.md#averaging-window).  The channel is homogeneous
    along x, so every RBC counts as "in the middle part" and Δp is the plates' friction on
    the whole box per cross-section, scaled to the paper's L/3.  Per output time the dataset holds, per RBC, the membrane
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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from ..analysis import metrics
from ..config import Config
from ..errors import SimulationError, UserError
from ..io.netcdf import write_netcdf
from ..scenes.channel import periodic_channel
from .checkpoint import read_checkpoint, restore_checkpoint, write_checkpoint
from ..io.dataset import run_dataset
from .records import RunResult, measure, snapshot
from ..scheme.solver import PHASES, Simulation

log = logging.getLogger(__name__)

__all__ = ["SCENES", "RunResult", "run_scene", "run_dataset"]


def _build_plasma_periodic(cfg: Config, hct=None, shape_path=None):
    st, geo = periodic_channel(cfg, cfg.geometry.length, initial="poiseuille")
    rho, mu, u0, D = cfg.fluid.density, cfg.fluid.viscosity, cfg.fluid.inlet_velocity, cfg.geometry.gap
    return Simulation(cfg, st, geo, drive="flow_rate", body_force=12.0 * mu * u0 / (rho * D * D)), None


def _build_rbc_periodic(cfg: Config, hct=None, shape_path=None):
    from ..scenes.rbc import box_pitches, periodic_rbc_channel

    if hct is None:
        raise UserError("scene periodic: give the hematocrit (--hct)")
    st, geo, info = periodic_rbc_channel(cfg, hct, n_pitch=box_pitches(cfg, hct), shape_path=shape_path)
    return Simulation(cfg, st, geo, drive="flow_rate"), info


def _build_rbc_channel(cfg: Config, hct=None, shape_path=None):
    from ..scenes.rbc_channel import rbc_channel

    if hct is None:
        raise UserError("scene channel: give the hematocrit (--hct)")
    st, geo, info, flow = rbc_channel(cfg, hct, shape_path=shape_path)
    return Simulation(cfg, st, geo, drive="flow_rate", rbc_flow=flow), info


@dataclass(frozen=True)
class Scene:
    build: object  # (cfg, hct, shape_path) -> (Simulation, RBCScene | None)
    steady_after: float | None  # earliest steady stop in T0; None: runs to t_end
    rbc: bool  # has RBCs (needs --hct)


#: scene name -> Scene
SCENES = {
    "plasma-periodic": Scene(_build_plasma_periodic, 0.0, False),
    "periodic": Scene(_build_rbc_periodic, None, True),
    "channel": Scene(_build_rbc_channel, None, True),
}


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
    # the transit window stands in for the channel's middle part; the channel has one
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
        measure(sim, res, None)
        res.snapshots.append(snapshot(sim))
        next_out, next_snap = out_dt, (snap_dt if snap_dt > 0 else np.inf)
        next_ckpt = ckpt_dt if ckpt_dt > 0 else np.inf
    s = sim.state
    t_wall0 = time.perf_counter()
    last_log = t_wall0
    steps0, fps0 = sim.counters["steps"], sim.counters["fluid_particle_steps"]
    log.info("%s: t_end = %.3g T0 (%.4g s), output every %.3g T0, %d fluid particles", scene, t_stop / T0, t_stop,
             cfg.output.output_interval, int(s.fluid.sum()))
    log.info("%s: scheme %s", scene, json.dumps(sim.options))
    align = sim.options["output.align_steps"] == "on"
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
            measure(sim, res, info)
            res.diag_time += time.perf_counter() - tm
            next_out += out_dt
            if s.t >= next_snap * (1 - 1e-9):
                tm = time.perf_counter()
                res.snapshots.append(snapshot(sim))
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
        res.snapshots.append(snapshot(sim))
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


def run_and_write(cfg: Config, scene: str, out, *, t_end: float | None = None, hct: float | None = None,
                  shape_path=None, checkpoint=None, resume: bool = False, box_hct: float | None = None,
                  box_for: float | None = None, start_ratio: float | None = None) -> xr.Dataset:
    """Run, write the dataset atomically, then remove the (now superseded) checkpoint.

    ``hct`` is the discharge hematocrit H_D in every RBC scene: the ``periodic`` scene finds
    the box that delivers it (:func:`hctsweep.driver.discharge.run_at_discharge`); ``box_hct``
    instead runs the periodic box at that tube hematocrit, without the search.  ``box_for``:
    the requested H_D whose search found ``box_hct`` (then the dataset's ``hct`` is that
    H_D, as in the search's own run, so that the two sort under the same sweep coordinate).
    ``start_ratio``: the search's start (:func:`hctsweep.driver.discharge.search`)."""
    if start_ratio is not None and (scene != "periodic" or hct is None or box_hct is not None):
        raise UserError("--search-start applies to the periodic scene's H_D search (--hct)")
    if box_hct is not None:
        if scene != "periodic" or hct is not None:
            raise UserError("--box-hct applies to the periodic scene, in place of --hct")
        res = run_scene(cfg, scene, t_end=t_end, hct=box_hct, shape_path=shape_path, checkpoint=checkpoint,
                        resume=resume)
        ds = run_dataset(res, cfg)
        ds.attrs.update(hct_box=float(box_hct), hct_meaning="box")
        if box_for is not None:
            ds.attrs.update(hct=float(box_for), hct_meaning="discharge")
    elif scene == "periodic" and hct is not None:
        from .discharge import run_at_discharge

        ds = run_at_discharge(cfg, hct, t_end=t_end, shape_path=shape_path, checkpoint=checkpoint, resume=resume,
                              start_ratio=start_ratio)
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
