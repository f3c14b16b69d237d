"""Explicit (paper) vs implicit (production) membrane integrators on a shared window.

``hctsweep compare-integrators`` (formerly ``benchmarks/compare_integrators.py``); the
``benchmark`` target of the workflow runs it at two Hct values.

One RBC per pitch in a short periodic channel, flow-rate driven at the mean velocity u0
from rest, run with both integrators over the same window (default 0.05 T0, T0 = L/u0 =
8.18 ms); printed at the end of the window: the deformation index eps = |h - h0|/h0, the
RBC centroid velocity (mean velocity of its membrane and inner particles), the pressure
drop over L/3 (L = 90 µm) from the plates' friction and the RBC area drift, their relative differences,
dt, step counts and wall times.

Resolution: ``--resolution coarse`` (default) is d0 = l0 = 0.5 µm with a 38-node membrane
relaxed with the continuum-equivalent constants k_l = 2 x 5e-8 = 1e-7 N m and
k_b = 5e-10 / 2 = 2.5e-10 N m (same stretch modulus k_l/l0 and bending modulus k_b l0/4 as
the paper's model at l0 = 0.25 µm), where the explicit reference costs ~3 ms a step;
``paper`` is d0 = 0.25 µm, 76 nodes, the paper's constants (the reference then needs
~1e5 steps: use a shorter ``--window``).

The same continuous model for both runs: the density-error relaxation of the mixed PPE
source acts on the time scale tau = dt/alpha, so both runs use alpha = dt/tau with one
``--relaxation-time`` tau (default 12.5 µs: alpha = 0.2 at dt = 2.5 µs, 0.001 at the
reference's 1.25e-8 s; ``mps.relaxation_time`` does the same in every run).  A fixed alpha
(the same weight at every dt) would stretch tau as dt falls, and the small-dt runs of both
integrators then develop a membrane kink within ~40 µs.

eps, u_RBC and dp are printed at the end of the window and as means over its last tenth;
the relative differences use the means.  dp is the pressure drop of the run datasets, from
the plates' friction (:func:`hctsweep.driver.records.wall_dp`): the flow-rate drive's g is
set from each step's velocity deficit, which is noise at the reference's small steps.
The explicit reference is itself only as converged as its dt; ``--reference-dt`` reruns it
at another dt to show that spread.

One window of one RBC is one trajectory: the placement of the RBC on the particle lattice
alone moves the production's dp by ~0.7 % (s.d.) at Hct 0.49, paper resolution, which is
most of the 1 % target.  ``--placements O ...`` runs every case at each RBC offset
(``geometry.rbc_offset``, in d0) and adds the mean and standard deviation over them; the
comparison's differences then use the means (the reference's cost multiplies by the
number of placements).

    hctsweep compare-integrators [--threads 1]
        [--resolution coarse|paper] [--window 0.05] [--dt 2.5e-6] [--hct 0.245 0.49]
        [--relaxation-time 12.5e-6] [--reference-dt DT] [--drive flow_rate|body_force]
        [--stability] [--solver-stats] [--dt-series DT ...] [--placements O ...]
        [--set KEY=VALUE ...] [--reference-set KEY=VALUE ...] [--shape results/shape/rbc_shape.nc]

The printed table goes to stdout; the paper resolution uses the rest shape ``--shape`` if
that file exists (relative to the working directory), else relaxes one.

The current comparison and its commands: docs/validation.md#reference-comparison.

``--stability`` measures the explicit limits instead (bisection on dt: stable = no guard
tripped in the first ``--probe`` seconds of the same flow): springs explicit with
implicit viscosity, and the paper's fully explicit scheme; ``--solver-stats`` times the
coupled viscous-spring solve at the paper's resolution.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass

import numpy as np

from . import metrics
from ..config import ConfigError, load_config
from .calibration import continuum_equivalent
from ..scheme.coupling import explicit_spring_dt_limit
from ..errors import SimulationError
from ..scenes.rbc import periodic_rbc_channel
from ..driver.records import wall_dp
from ..scheme.solver import Simulation
from ..state import DUMMY, INNER, MEMBRANE, PLASMA

__all__ = ["RESOLUTIONS", "DRIVES", "Setup", "compare_integrators"]

#: spacing of each resolution (None: the config's own); the membrane is rescaled
#: continuum-equivalently (analysis.calibration.continuum_equivalent)
RESOLUTIONS = {"coarse": 0.5e-6, "paper": None}
DRIVES = ("flow_rate", "body_force")
#: rest shape of the paper resolution, if the workflow made it (relative to the working directory)
DEFAULT_SHAPE = os.path.join("results", "shape", "rbc_shape.nc")


@dataclass(frozen=True)
class Setup:
    """What every run of a comparison shares.

    ``extra``: config overrides (``--set``) of every run of both integrators;
    ``extra_reference``: those (``--reference-set``) of the explicit reference only;
    ``drive``: flow_rate or body_force; ``shape``: rest-shape file of the paper resolution
    (used if it exists).
    """

    extra: tuple[str, ...] = ()
    extra_reference: tuple[str, ...] = ()
    drive: str = "flow_rate"
    shape: str | None = DEFAULT_SHAPE


def placed(setup, offset):
    """``setup`` with every RBC shifted by ``offset`` d0 along x (``geometry.rbc_offset``;
    None: as configured)."""
    if offset is None:
        return setup
    return dataclasses.replace(setup, extra=setup.extra + (f"geometry.rbc_offset={offset:g}",))


def placement_mean(rows, keys):
    """Mean and standard deviation (ddof 1; 0 for one row) of each of ``keys`` over ``rows``."""
    out = {}
    for key in keys:
        a = np.array([r[key] for r in rows], float)
        out[key] = float(a.mean())
        out[key + "_sd"] = float(a.std(ddof=1)) if a.size > 1 else 0.0
    return out


def config(setup, resolution, integrator, extra=(), dt=None, tau=None):
    visc = "implicit" if integrator == "implicit" else "explicit"
    ov = [f"numerics.integrator={integrator}", f"numerics.viscosity={visc}",
          "numerics.ppe_solver=cg"] + list(extra) + list(setup.extra)
    if integrator == "explicit":
        ov += list(setup.extra_reference)
    if dt is not None and tau is not None:
        ov += [f"mps.relaxation={min(dt / tau, 1.0):.6g}", f"mps.relaxation_time={tau:.6g}"]
    spacing = RESOLUTIONS[resolution]
    return load_config(overrides=ov, data=continuum_equivalent({}, spacing) if spacing else None)


def build(setup, cfg, resolution, hct):
    use_shape = resolution == "paper" and setup.shape and os.path.exists(setup.shape)
    st, geo, info = periodic_rbc_channel(cfg, hct, shape_path=setup.shape if use_shape else None)
    if setup.drive == "body_force":  # the plasma's Poiseuille driving acceleration, held fixed
        f = cfg.fluid
        g0 = 12.0 * f.viscosity * f.inlet_velocity / (f.density * cfg.geometry.gap**2)
        return Simulation(cfg, st, geo, drive="body_force", body_force=g0), info
    return Simulation(cfg, st, geo, drive="flow_rate"), info


def run(setup, cfg, resolution, hct, dt, t_end, pressure_stats=False):
    sim, info = build(setup, cfg, resolution, hct)
    n = int(round(t_end / dt))
    t0 = time.perf_counter()
    tail, stats = [], []
    for k in range(n):
        in_tail = k >= n - max(n // 10, 1)
        p_old = sim.state.p.copy() if pressure_stats and in_tail else None
        sim.step(dt)
        if in_tail:
            tail.append(summary(sim, info, cfg, full=False))
            if p_old is not None:
                stats.append(pressure_noise(sim, p_old))
    wall = time.perf_counter() - t0
    out = summary(sim, info, cfg)
    for key in ("eps", "u_rbc", "dp", "flux"):
        out[key + "_mean"] = float(np.mean([r[key] for r in tail]))
    if stats:
        out.update({key: float(np.mean([r[key] for r in stats])) for key in stats[0]})
    out.update(steps=n, dt=dt, wall=wall, coupled_it=sim.counters["visc_iterations"] / max(n, 1))
    return out


def pressure_noise(sim, p_old):
    """Per-step pressure increment and left-over divergence (``--pressure-stats``).

    rms of p^{n+1} - p^n over the plasma, membrane and inner particles (Pa), the standard
    deviation of the plasma pressure (Pa; periodic: no mean gradient, so this is its
    fluctuation), and the rms of the discrete divergence of the corrected velocity u^{n+1}
    at r^{n+1} (the divergence the next PPE source starts from), in units of u0/d0.
    """
    s, cfg = sim.state, sim.cfg
    dp = s.p - p_old
    plasma = s.fluid & (s.kind == PLASMA)
    nl = sim._build(s.x, s.y)
    div = sim._div(nl, s.u, s.v, s.kind != DUMMY)
    scale = cfg.fluid.inlet_velocity / cfg.geometry.spacing

    def rms(a, m):
        return float(np.sqrt((a[m] ** 2).mean())) if m.any() else float("nan")

    return {"dp_plasma": rms(dp, plasma), "dp_membrane": rms(dp, s.kind == MEMBRANE), "dp_inner": rms(dp, s.kind == INNER),
            "p_std": float(s.p[plasma].std()), "div_fluid": rms(div, s.fluid) / scale}


def summary(sim, info, cfg, full=True):
    s = sim.state
    flux = float(s.u[s.fluid].mean())  # mean velocity (fixed at u0 by the flow-rate drive)
    if not full:
        ym = s.y[s.rings.idx[: s.rings.ptr[1]]]
        return dict(eps=abs(ym.max() - ym.min() - info.h0) / info.h0, u_rbc=float(s.u[s.rbc == 0].mean()),
                    dp=wall_dp(sim), flux=flux)
    m = metrics.rbc_measures(s, info.h0, sim.geo.length)
    return dict(t=s.t, eps=float(m["eps"].mean()), u_rbc=float(m["u"].mean()), flux=flux,
                dp=wall_dp(sim),
                area_drift=float(np.abs(m["area"] / info.area0 - 1.0).max()))


def _offsets(args):
    """The RBC offsets of ``--placements`` (d0), or [None]: the configured placement."""
    return list(args.placements) if args.placements else [None]


def _relative(i, e, drive):
    """Relative differences implicit vs explicit of the tail means, printed on one line."""
    d = {k: i[k + "_mean"] / e[k + "_mean"] - 1 for k in ("eps", "u_rbc", "dp", "flux")}
    third = (f"dp {d['dp']:+.2%}" if drive == "flow_rate" else
             f"mean velocity (flux; at fixed g the stand-in for dp) {d['flux']:+.2%}")
    return f"eps {d['eps']:+.2%} (target 5 %), u_RBC {d['u_rbc']:+.2%} (target 1 %), {third} (target 1 %)"


def compare(args, setup):
    T0 = load_config().T0
    t_end = args.window * T0
    offsets = _offsets(args)
    tail_keys = ("eps_mean", "u_rbc_mean", "dp_mean", "flux_mean")
    for hct in args.hct:
        tau = args.relaxation_time
        cfg_i = config(setup, args.resolution, "implicit", dt=args.dt, tau=tau)
        probe = config(setup, args.resolution, "explicit")
        sim, _ = build(setup, probe, args.resolution, hct)
        dt_ref = args.reference_dt or min(sim.choose_dt()[0], args.dt)
        cfg_e = config(setup, args.resolution, "explicit", dt=dt_ref, tau=tau)
        print(f"\n== Hct {hct}, {args.resolution} resolution, window {args.window} T0 = {t_end * 1e3:.4g} ms, from rest, "
              f"flow rate u0 = {cfg_i.fluid.inlet_velocity} m/s, density relaxation time {tau:.3g} s "
              f"(alpha {cfg_i.mps.relaxation:.3g} / {cfg_e.mps.relaxation:.3g})")
        runs = {"explicit": [], "implicit": []}
        for off in offsets:
            here = placed(setup, off)
            res = {}
            for name, dt in (("implicit", args.dt), ("explicit", dt_ref)):
                cfg = config(here, args.resolution, name, dt=dt, tau=tau)
                try:
                    res[name] = run(here, cfg, args.resolution, hct, dt, t_end)
                except SimulationError as exc:
                    print(f"{name}: stopped: {exc}")
                    res[name] = None
            if off is not None:
                print(f"-- RBC offset {off:g} d0")
            print(f"{'integrator':10s} {'dt (s)':>9s} {'steps':>6s} {'wall (s)':>8s} {'eps':>8s} {'eps_mean':>8s} "
                  f"{'u_RBC':>9s} {'u_RBC_mean':>10s} {'dp (Pa)':>8s} {'dp_mean':>8s} {'area drift':>10s} {'CG it':>6s}")
            for name in ("explicit", "implicit"):
                r = res[name]
                if r is None:
                    continue
                runs[name].append(r)
                print(f"{name:10s} {r['dt']:9.3g} {r['steps']:6d} {r['wall']:8.1f} {r['eps']:8.5f} {r['eps_mean']:8.5f} "
                      f"{r['u_rbc']:9.6f} {r['u_rbc_mean']:10.6f} {r['dp']:8.2f} {r['dp_mean']:8.2f} "
                      f"{r['area_drift']:10.2e} {r['coupled_it']:6.1f}")
            if res["explicit"] and res["implicit"]:
                e, i = res["explicit"], res["implicit"]
                print("relative difference implicit vs explicit (means over the last tenth): "
                      f"{_relative(i, e, setup.drive)}; {e['steps'] / i['steps']:.0f}x fewer steps, "
                      f"{e['wall'] / max(i['wall'], 1e-9):.0f}x less wall time")
        if len(offsets) > 1 and len(runs["explicit"]) == len(runs["implicit"]) == len(offsets):
            m = {name: placement_mean(rows, tail_keys) for name, rows in runs.items()}
            for name in ("explicit", "implicit"):
                r = m[name]
                print(f"{name:10s} mean over {len(offsets)} placements: eps {r['eps_mean']:.5f} ± {r['eps_mean_sd']:.5f}, "
                      f"u_RBC {r['u_rbc_mean']:.6f} ± {r['u_rbc_mean_sd']:.6f}, dp {r['dp_mean']:.2f} ± "
                      f"{r['dp_mean_sd']:.2f} Pa (s.d.)")
            print(f"relative difference of the placement means: {_relative(m['implicit'], m['explicit'], setup.drive)}")


def dt_series(args, setup):
    """The production (implicit) integrator alone at each dt of ``--dt-series`` (same tau),
    at each placement of ``--placements`` with their mean and s.d."""
    T0 = load_config().T0
    offsets = _offsets(args)
    print(f"production integrator, {args.resolution}, window {args.window} T0 from rest, tau "
          f"{args.relaxation_time:.3g} s; means over the last tenth")
    head = f"{'Hct':>5s} {'dt (s)':>9s} {'offset':>6s} {'steps':>6s} {'wall (s)':>8s} {'eps_mean':>9s} {'u_RBC_mean':>10s} {'dp_mean':>8s}"
    if args.pressure_stats:
        print("pressure stats: rms per-step increment p^{n+1} - p^n (Pa) on plasma / membrane / inner particles, "
              "std of the plasma pressure (Pa), rms divergence of u^{n+1} at r^{n+1} (u0/d0)")
        head += f" {'dp_plasma':>9s} {'dp_membr':>9s} {'dp_inner':>9s} {'p_std':>6s} {'div_u':>7s}"
    print(head)
    for hct in args.hct:
        for dt in args.dt_series:
            rows = []
            for off in offsets:
                here = placed(setup, off)
                cfg = config(here, args.resolution, "implicit", dt=dt, tau=args.relaxation_time)
                r = run(here, cfg, args.resolution, hct, dt, args.window * T0, pressure_stats=args.pressure_stats)
                rows.append(r)
                where = "-" if off is None else f"{off:g}"
                line = (f"{hct:5.3g} {dt:9.3g} {where:>6s} {r['steps']:6d} {r['wall']:8.1f} {r['eps_mean']:9.5f} "
                        f"{r['u_rbc_mean']:10.6f} {r['dp_mean']:8.2f}")
                if args.pressure_stats:
                    line += (f" {r['dp_plasma']:9.4f} {r['dp_membrane']:9.4f} {r['dp_inner']:9.4f} {r['p_std']:6.2f} "
                             f"{r['div_fluid']:7.4f}")
                print(line, flush=True)
            if len(rows) > 1:
                m = placement_mean(rows, ("eps_mean", "u_rbc_mean", "dp_mean"))
                print(f"{hct:5.3g} {dt:9.3g} {'mean':>6s} {'':6s} {'':8s} {m['eps_mean']:9.5f} {m['u_rbc_mean']:10.6f} "
                      f"{m['dp_mean']:8.2f}   (s.d. {m['eps_mean_sd']:.5f}, {m['u_rbc_mean_sd']:.6f}, "
                      f"{m['dp_mean_sd']:.2f})", flush=True)


def is_stable(setup, resolution, integrator_mode, dt, probe_time, hct):
    if integrator_mode == "springs":  # explicit springs, implicit viscosity
        cfg = config(setup, resolution, "explicit", ["numerics.viscosity=implicit"])
    elif integrator_mode == "paper":  # explicit springs and viscosity
        cfg = config(setup, resolution, "explicit")
    else:  # implicit springs and viscosity
        cfg = config(setup, resolution, "implicit")
    alpha = cfg.mps.relaxation * dt / 2.5e-6
    cfg = load_config(data=cfg.to_dict(), overrides=[f"mps.relaxation={alpha:.6g}"])
    sim, _ = build(setup, cfg, resolution, hct)
    try:
        for _ in range(int(np.ceil(probe_time / dt))):
            sim.step(dt)
    except SimulationError as exc:
        return False, str(exc).split(":", 2)[-1].strip()[:70]
    return True, ""


def stability(args, setup):
    cfg = config(setup, args.resolution, "explicit")
    d0 = cfg.geometry.spacing
    m = cfg.fluid.density * d0**2
    bound = explicit_spring_dt_limit(cfg.membrane.k_l, cfg.membrane.k_b, cfg.membrane.rest_length, m)
    visc = d0**2 / (cfg.fluid.viscosity / cfg.fluid.density)
    print(f"{args.resolution}: symplectic-Euler spring bound l0 sqrt(m/(k_l+k_b)) = {bound:.3g} s; d0²/nu = {visc:.3g} s")
    for mode in ("springs", "paper"):
        lo, hi = 0.25 * bound, 8.0 * bound
        while not is_stable(setup, args.resolution, mode, lo, args.probe, args.hct[0])[0]:
            lo, hi = 0.5 * lo, lo
        while is_stable(setup, args.resolution, mode, hi, args.probe, args.hct[0])[0]:
            lo, hi = hi, 2 * hi
        for _ in range(args.bisect):
            mid = np.sqrt(lo * hi)
            ok, why = is_stable(setup, args.resolution, mode, mid, args.probe, args.hct[0])
            lo, hi = (mid, hi) if ok else (lo, mid)
        _, why = is_stable(setup, args.resolution, mode, hi, args.probe, args.hct[0])
        print(f"  {mode:8s}: stable at {lo:.3g} s ({lo / bound:.2f} x bound), unstable at {hi:.3g} s "
              f"({hi / bound:.2f} x bound; {why})")
    ok, why = is_stable(setup, args.resolution, "implicit", 2.5e-6, args.probe * 10, args.hct[0])
    print(f"  implicit at dt = 2.5e-6 s over {args.probe * 10:.3g} s: {'stable' if ok else 'unstable: ' + why}")


def solver_stats(args, setup):
    for hct in args.hct:
        cfg = config(setup, "paper", "implicit", ["numerics.ppe_solver=amg"])
        sim, _ = build(setup, cfg, "paper", hct)
        for _ in range(10):
            sim.step(args.dt)
        its, ms, setup_ms = [], [], []
        for _ in range(30):
            sim.step(args.dt)
            info = sim.membrane.last_info
            its.append(info["iterations"])
            ms.append(1e3 * info["solve_s"])
            setup_ms.append(1e3 * info["setup_s"])
        plain = sim.visc
        print(f"paper resolution, Hct {hct}: {int(sim.state.fluid.sum())} fluid particles "
              f"({len(sim.state.rings.idx)} membrane), dt = {args.dt:g} s: coupled solve "
              f"{np.mean(its):.0f} iterations (rtol {plain.rtol:g}), {np.mean(ms):.1f} ms + {np.mean(setup_ms):.2f} ms "
              f"setup (stiffness, ring factors); whole step {1e3 * sum(sim.timers.values()) / sim.counters['steps']:.1f} ms")


def compare_integrators(args) -> None:
    """``hctsweep compare-integrators``: the comparison, or ``--stability``, ``--solver-stats``
    or ``--dt-series`` instead (``args``: the parsed command line; tables to stdout)."""
    if args.placements and any(o.split("=", 1)[0].strip() == "geometry.rbc_offset"
                               for o in list(args.overrides) + list(args.reference_set)):
        raise ConfigError("compare-integrators: --placements sets geometry.rbc_offset itself; "
                          "drop --set geometry.rbc_offset=...")
    setup = Setup(extra=tuple(args.overrides), extra_reference=tuple(args.reference_set), drive=args.drive,
                  shape=args.shape)
    if args.stability:
        stability(args, setup)
    elif args.solver_stats:
        solver_stats(args, setup)
    elif args.dt_series:
        dt_series(args, setup)
    else:
        compare(args, setup)
