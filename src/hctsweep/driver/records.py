"""Output records of a run: the measurements taken at every output time, and the
particle snapshots (docs/method.md#middle-part: what is measured where).

:class:`RunResult` collects them; :func:`measure` appends one record (Δp, flow rate, drive,
time step, particle count, solver iterations; plasma runs the middle-part profile; RBC runs
per RBC the membrane positions, fluid forces (Eq. 8), centroid, h, ε, area, velocity, and
the hematocrit records of :func:`hctsweep.analysis.metrics.hematocrit_record`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..analysis import metrics
from ..scheme.solver import Simulation

__all__ = ["RunResult", "RBC_VARS", "measure", "snapshot", "hct_region", "whole_box"]


@dataclass
class RunResult:
    scene: str
    t: list = field(default_factory=list)
    dp: list = field(default_factory=list)
    dp_drive: list = field(default_factory=list)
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


def measure(sim: Simulation, res: RunResult, info) -> None:
    s, geo = sim.state, sim.geo
    nl = sim._build(s.x, s.y)  # (the friction and the RBC records' forces share it)
    res.t.append(s.t)
    res.dp.append(wall_dp(sim, nl))
    res.dp_drive.append(drive_dp(sim))
    res.flow.append(metrics.flow_rate(s, geo.length, geo.cell_area))
    res.g.append(sim.g)
    res.dt.append(info.dt if info else 0.0)
    res.n_fluid.append(int(s.fluid.sum()))
    res.ppe_it.append(info.ppe_iterations if info else 0)
    if sim.membrane is None:
        res.profile.append(metrics.velocity_profile(s, geo.length, geo.gap, geo.d0)[1])
    else:
        _measure_rbc(sim, res, nl)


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


def _measure_rbc(sim: Simulation, res: RunResult, nl) -> None:
    from ..scheme.coupling import unwrapped_rings
    from ..state import INNER, INTERIOR, PLASMA

    s, geo, cfg = sim.state, sim.geo, sim.cfg
    period = geo.x_max - geo.x_min
    rings = s.rings
    h_lo, h_hi = hct_region(sim)
    if rings is None or rings.n_rings == 0:  # (no RBC in the scene at this record)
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
    apx, apy, avx, avy = sim.fluid_accelerations(nl)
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
    area, flux, total = metrics.hematocrit_record(s, xm, ym, m["u"], h_lo, h_hi, geo.gap, clip=not whole_box(sim),
                                                  areas=m["area"])
    rec.update(rbc_area_middle=np.asarray(area), rbc_flux=np.asarray(flux), total_flux=np.asarray(total))
    if whole_box(sim):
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


def drive_dp(sim) -> float:
    """Δp over L/3 from the drive and the pressure field: rho g L/3 in the periodic box (its
    mean pressure gradient is -rho g), plus the slab pressures at L/3 and 2L/3 in the
    channel and the plasma scene.  It differs from :func:`wall_dp` by the net force of the
    discrete pressure gradient on the fluid, which the continuum does not have
    (docs/method.md#pressure-drop)."""
    s, geo, cfg = sim.state, sim.geo, sim.cfg
    dp = cfg.fluid.density * sim.g * cfg.geometry.length / 3.0
    if not (whole_box(sim) and sim.membrane is not None):
        dp += metrics.pressure_drop(s, geo.length, cfg.analysis.slab_width * geo.d0, geo.length)
    return dp


def wall_dp(sim, nl=None) -> float:
    """Δp over L/3 from the friction of the plates on the fluid of the measuring region
    (:func:`hct_region`: the whole periodic box, the channel's middle part): in developed
    flow the pressure drop over a length l balances the plates' friction there, Δp D = F,
    so Δp(L/3) = F (L/3) / (D l), F = -sum_i m_i a_wall,i
    (:meth:`~hctsweep.scheme.solver.Simulation.wall_friction`, m_i = rho dx d0, the mass of
    the fluid a particle of the lattice stands for, :attr:`ChannelGeometry.cell_area`; with
    rho d0² a box whose period is not a whole number of spacings would be off by d0/dx);
    ``nl``: a neighbour list at the current positions (default: built)."""
    s, geo, cfg = sim.state, sim.geo, sim.cfg
    lo, hi = hct_region(sim)
    sel = s.fluid & (s.x >= lo) & (s.x < hi)
    force = -cfg.fluid.density * geo.cell_area * float(sim.wall_friction(nl)[sel].sum())
    return force * (cfg.geometry.length / 3.0) / (geo.gap * (hi - lo))


def whole_box(sim) -> bool:
    """True for the periodic box, where every cross-section is alike and a run measures over
    the whole box; False for the channel (RBCs entering and leaving), which measures over its
    middle part."""
    return sim.rbc_flow is None


def hct_region(sim) -> tuple[float, float]:
    """x-range (m) over which a run measures its hematocrits: the middle part [L/3, 2L/3] of
    the channel, the whole box of the periodic scene (:func:`whole_box`)."""
    geo = sim.geo
    if whole_box(sim):
        return float(geo.x_min), float(geo.x_max)
    return geo.length / 3.0, 2.0 * geo.length / 3.0


def _empty_rbc_record(sim: Simulation) -> dict:
    nn = sim.cfg.membrane.n_particles
    rec = {"rbc_id": np.zeros(0, np.int64)}
    for name, (dims, _, _) in RBC_VARS.items():
        shape = tuple({"rbc": 0, "node": nn, "y": sim.geo.ny}[d] for d in dims)
        rec[name] = np.zeros(shape)
    return rec


def snapshot(sim: Simulation) -> dict:
    s = sim.state
    return dict(t=s.t, x=s.x.copy(), y=s.y.copy(), u=s.u.copy(), v=s.v.copy(), p=s.p.copy(), kind=s.kind.copy(),
                zone=s.zone.copy())
