"""Command-line interface: ``hctsweep <command> [options]``.

Commands share the configuration options: ``--config FILE`` (YAML), ``--config-json STR``
(what the Snakemake rules pass) and repeatable ``--set section.key=value`` overrides.
User errors (bad config, missing input, a run that a guard stopped) print one line,
``hctsweep: error: ...``, and exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time

from . import __version__
from .errors import UserError

log = logging.getLogger("hctsweep")

#: the scenes of `hctsweep run` (hctsweep.driver.run.SCENES; listed here so that --help stays fast)
SCENE_NAMES = ("plasma-periodic", "periodic", "channel")
#: `hctsweep plot` figures -> what they show and from which datasets
PLOTS = {
    "shape": "Fig. 13, rest-shape relaxation (shape dataset)",
    "plasma": "plasma verification (plasma run)",
    "eps": "Fig. 7, eps_M vs Hct (sweep)",
    "force": "Fig. 9, fluid force vs Hct (sweep)",
    "dp": "Fig. 12, dp/dp0 vs the measured H_D with Pries (sweep)",
    "fahraeus": "H_T/H_D vs H_D with the Pries 1990 relation (sweep)",
    "eps-time": "Fig. 6, eps_M(t) (RBC runs, --sweep)",
    "dp-time": "Fig. 11, dp(t)/dp0 (RBC runs, --sweep)",
    "profiles": "Fig. 10, velocity profiles (RBC runs, --sweep)",
    "snapshots": "Figs. 4-5, RBC shapes at t/T0 = 1 (RBC runs)",
    "force-vectors": "Fig. 8, fluid force vectors on the membrane (RBC runs)",
}


def _add_config_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("configuration")
    g.add_argument("--config", metavar="FILE", help="YAML config file (default: the built-in paper values)")
    g.add_argument("--config-json", metavar="JSON", help="config as a JSON string (used by the workflow)")
    g.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override one value (repeatable), e.g. --set geometry.spacing=0.5e-6")


def _add_threads(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threads", type=int, default=1,
                   help="numba threads (default 1; 0: numba's default); the workflow passes Snakemake's {threads}")


def _load(args):
    from .config import ConfigError, load_config

    if args.config and args.config_json:
        raise ConfigError("give --config or --config-json, not both")
    data = None
    if args.config_json:
        try:
            data = json.loads(args.config_json)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--config-json is not valid JSON ({exc.msg} at position {exc.pos})") from None
    return load_config(args.config, overrides=args.overrides, data=data) if args.config else \
        load_config(None, overrides=args.overrides, data=data)


def _set_threads(args) -> None:
    from .driver.runtime import set_threads

    if args.threads < 0:
        raise UserError(f"--threads: {args.threads} is out of range; allowed: >= 0")
    log.debug("numba threads: %d", set_threads(args.threads))


# ---------------------------------------------------------------------------- commands
def cmd_shape(args) -> int:
    from .io.netcdf import shape_dataset, write_netcdf
    from .physics.shape import relax_shape

    cfg = _load(args)
    _set_threads(args)
    res = relax_shape(cfg, method=args.method)
    write_netcdf(shape_dataset(res, cfg), args.out)
    log.info("wrote %s", args.out)
    if args.figure:
        from .analysis.plots import plot_shape_relaxation

        plot_shape_relaxation(args.out, args.figure)
        log.info("wrote %s", args.figure)
    m = res.measures
    print(f"h0 = {m['h'] * 1e6:.4f} um, w0 = {m['w'] * 1e6:.4f} um, area = {m['area']:.6g} m^2 "
          f"({m['area_error'] * 100:+.4f} % of s0), perimeter = {m['perimeter'] * 1e6:.4f} um, "
          f"{res.steps} {'steps' if res.method == 'dynamics' else 'iterations'}, {res.wall_time:.2f} s")
    return 0


def _accepted_box_hct(path) -> tuple[float, float]:
    """(box hematocrit, requested H_D) of a periodic run dataset (attributes ``hct_box``,
    ``hct``)."""
    import xarray as xr

    try:
        with xr.open_dataset(path) as ds:
            attrs = dict(ds.attrs)
    except (OSError, ValueError) as exc:
        raise UserError(f"--box-hct-of {path}: not a readable run dataset ({exc})") from None
    if attrs.get("scene") != "periodic" or "hct_box" not in attrs or attrs.get("hct_meaning") != "discharge":
        raise UserError(f"--box-hct-of {path}: not a periodic run of the H_D search (it needs the attributes hct_box "
                        "and hct, the requested H_D)")
    return float(attrs["hct_box"]), float(attrs["hct"])


def _search_start(path) -> float:
    """The start ratio H_D/H_box of ``--search-start NC`` (the search that NC accepted)."""
    import xarray as xr

    from .driver.discharge import start_ratio_of

    try:
        with xr.open_dataset(path) as ds:
            return start_ratio_of(ds)
    except (OSError, ValueError) as exc:
        raise UserError(f"--search-start {path}: not a readable run dataset ({exc})") from None
    except UserError as exc:
        raise UserError(f"--search-start {path}: {exc}") from None


def cmd_run(args) -> int:
    from .driver.run import run_and_write

    cfg = _load(args)
    _set_threads(args)
    ckpt = args.checkpoint
    if args.resume and ckpt is None:
        ckpt = args.out + ".ckpt"
    box_hct, box_for = args.box_hct, None
    if args.box_hct_of is not None:
        if box_hct is not None:
            raise UserError("give --box-hct or --box-hct-of, not both")
        box_hct, box_for = _accepted_box_hct(args.box_hct_of)
    start = None if args.search_start is None else _search_start(args.search_start)
    ds = run_and_write(cfg, args.scene, args.out, t_end=args.t_end, hct=args.hct, shape_path=args.shape,
                       checkpoint=ckpt, resume=args.resume, box_hct=box_hct, box_for=box_for, start_ratio=start)
    a = ds.attrs
    if "hct" in a:
        from .analysis.summary import run_summary

        t_last = float(ds.t_T0.values[-1])
        window = cfg.analysis.window if a.get("scene") == "periodic" else "time"  # (summary.averaging_window)
        try:
            m = run_summary(ds, cfg.analysis.t_start, cfg.analysis.t_end, cfg.analysis.window)
        except (UserError, ValueError) as exc:
            print(f"{args.scene}: Hct {a['hct']:g}, {a['steps']} steps, {a['wall_time']:.1f} s, ends at t/T0 = "
                  f"{t_last:.3g}; no averages ({exc}); final eps_M = {float(ds.eps_M.values[-1]):.4f}")
        else:
            print(f"{args.scene}: Hct {a['hct']:g}, {a['n_rbc']} RBC(s), {a['steps']} steps, {a['wall_time']:.1f} s; "
                  f"over t/T0 in [{m['window_start']:.3g}, {m['window_end']:.3g}] ({window} window, "
                  f"{m['samples']} records): H_D = {m['hct_discharge']:.4f} +- {m['hct_discharge_sem']:.4f}, "
                  f"H_T = {m['hct_tube']:.4f}, u_RBC/u_mean = {m['u_rbc_ratio']:.4f}, "
                  f"eps_M = {m['eps_M_mean']:.4f} +- {m['eps_M_mean_sem']:.4f}, "
                  f"dp = {m['dp_mean']:.4g} Pa, F total/pressure/viscous = "
                  f"{m['F_total']:.4g}/{m['F_pressure']:.4g}/{m['F_viscous']:.4g}, "
                  + (f"flow rate Q/(u0 D) = {m['flow_rate_ratio']:.3f} (sd {m['flow_rate_ratio_std']:.3f}), "
                     if "flow_rate_ratio" in m else "")
                  + f"max area drift {a['max_area_drift']:.2e}")
        log.info("wrote %s", args.out)
        return 0
    print(f"{args.scene}: {a['steps']} steps, {a['wall_time']:.1f} s, steady={bool(a['steady'])}, "
          f"dp = {a['dp_final']:.4g} Pa ({a['dp_error'] * 100:+.2f} % of Poiseuille {a['dp0_poiseuille']:.4g} Pa), "
          f"profile L2 error {a['profile_l2_error'] * 100:.2f} %, "
          f"{a['fluid_particle_steps_per_s']:.3g} fluid-particle-steps/s")
    log.info("wrote %s", args.out)
    return 0


def cmd_summarize(args) -> int:
    from .io.netcdf import write_csv, write_netcdf
    from .analysis.summary import sweep_dataset, write_table

    cfg = _load(args)
    a = cfg.analysis
    ds = sweep_dataset(args.runs, args.plasma, a.t_start, a.t_end, a.window)
    write_netcdf(ds, args.out)
    if args.csv:
        write_csv(ds, args.csv)
    if args.table:
        text = write_table(ds, args.table + ".csv", args.table + ".md")
        print(text, end="")
    log.info("wrote %s", args.out)
    return 0


def cmd_compare_scenes(args) -> int:
    import xarray as xr

    from .analysis.validation import scenes_dataset, write_scenes

    with xr.open_dataset(args.periodic) as per, xr.open_dataset(args.channel) as ch:
        print(write_scenes(scenes_dataset(per.load(), ch.load()), args.out_dir), end="")
    log.info("wrote scenes.nc, scenes.md and scenes.png in %s", args.out_dir)
    return 0


def cmd_convergence(args) -> int:
    import xarray as xr

    from .analysis.validation import convergence_dataset, write_convergence

    sweeps = {}
    for spec in args.sweeps:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise UserError(f"convergence: {spec!r} is not NAME=SWEEP_NC")
        with xr.open_dataset(path) as ds:
            sweeps.setdefault(name, []).append(ds.load())
    print(write_convergence(convergence_dataset(sweeps, args.reference), args.out_dir), end="")
    log.info("wrote convergence.nc, convergence.md and convergence.png in %s", args.out_dir)
    return 0


def cmd_combine(args) -> int:
    from .io.netcdf import write_csv, write_netcdf
    from .analysis.summary import combine_sweeps

    try:
        grid = json.loads(args.grid)
    except json.JSONDecodeError as exc:
        raise UserError(f"--grid is not valid JSON ({exc.msg})") from None
    ds = combine_sweeps(args.sweeps, grid)
    write_netcdf(ds, args.out)
    if args.csv:
        write_csv(ds, args.csv)
    log.info("wrote %s (dimensions %s)", args.out, dict(ds.sizes))
    return 0


def cmd_benchmark_table(args) -> int:
    from pathlib import Path

    from .analysis.benchmarking import benchmark_dataset, write_benchmark

    d = Path(args.dir)
    summaries = {v: d / "summary" / v / "sweep.nc" for v in args.variants}
    timings = {(v, round(h, 6)): d / "timings" / v / f"hct{h:.2f}.tsv" for v in args.variants for h in args.hct}
    print(write_benchmark(benchmark_dataset(summaries, timings, args.reference), d), end="")
    return 0


def cmd_perf_table(args) -> int:
    from .analysis.perf import perf_table, write_perf

    print(write_perf(perf_table(args.runs), args.out), end="")
    return 0


def cmd_stress(args) -> int:
    import yaml

    from .io.netcdf import write_csv, write_netcdf
    from .analysis.stress import plot_stability_map, run_stress

    cfg = _load(args)
    _set_threads(args)
    try:
        with open(args.spec) as fh:
            spec = yaml.safe_load(fh) or {}
    except OSError as exc:
        raise UserError(f"--spec {args.spec}: {exc.strerror}") from None
    ds = run_stress(spec, cfg)
    write_netcdf(ds, args.out)
    if args.csv:
        write_csv(ds, args.csv)
    if args.figure:
        plot_stability_map(ds, args.figure)
    for i in range(ds.sizes["case"]):
        print(f"{ds.axis.values[i]:>12s} {ds.label.values[i]:>10s}  Hct {ds.hct.values[i]:.3f}  "
              f"{ds.status.values[i]:9s} {ds.guard.values[i]:16s} t/T0 {ds.t_fail.values[i]:.4f}  "
              f"{int(ds.steps.values[i])} steps {ds.wall.values[i]:.1f} s")
    return 0


def _labelled(items, what: str) -> dict:
    """{label: path} from LABEL=PATH arguments."""
    out = {}
    for item in items or []:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            raise UserError(f"{what} {item!r}: expected LABEL=PATH")
        if label in out:
            raise UserError(f"{what}: label {label!r} given twice")
        out[label] = path
    return out


def cmd_table(args) -> int:
    import xarray as xr

    from .analysis.summary import series_table

    sweeps = {}
    for label, path in _labelled(args.sweeps, "table").items():
        with xr.open_dataset(path) as ds:
            sweeps[label] = ds.load()
    print(series_table(sweeps, args.out + ".csv", args.out + ".md"), end="")
    return 0


def cmd_plot(args) -> int:
    from .analysis import plots

    one = {"shape": plots.plot_shape_relaxation, "plasma": plots.plot_plasma, "eps": plots.plot_eps_vs_hct,
           "force": plots.plot_force_vs_hct, "dp": plots.plot_dp_vs_hct, "fahraeus": plots.plot_fahraeus}
    also = _labelled(args.also, "--also")
    if also and args.what not in ("eps", "dp"):
        raise UserError(f"plot {args.what}: --also applies to eps and dp only")
    if args.what in one:
        if len(args.inputs) != 1:
            raise UserError(f"plot {args.what}: give exactly one dataset")
        one[args.what](args.inputs[0], args.out, **({"also": also} if also else {}))
    elif args.what in ("eps-time", "dp-time"):
        if not args.sweep:
            raise UserError(f"plot {args.what}: give --sweep (for (Δp)0 and the window)")
        plots.plot_time_series(args.inputs, args.sweep, args.out, args.what.split("-")[0])
    elif args.what == "profiles":
        if not args.sweep:
            raise UserError("plot profiles: give --sweep (for the averaging windows)")
        plots.plot_profiles(args.inputs, args.sweep, args.out)
    elif args.what == "snapshots":
        plots.plot_rbc_snapshots(args.inputs, args.out)
    elif args.what == "force-vectors":
        plots.plot_force_vectors(args.inputs, args.out)
    log.info("wrote %s", args.out)
    return 0


def cmd_schema(args) -> int:
    import yaml

    from .config import json_schema

    text = "# Generated by `hctsweep schema` from src/hctsweep/config.py; do not edit by hand.\n" + \
        yaml.safe_dump(json_schema(), sort_keys=False, width=100, allow_unicode=True)
    if args.out:
        from .io.netcdf import atomic_path

        with atomic_path(args.out) as tmp:
            tmp.write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0


def cmd_config(args) -> int:
    import yaml

    cfg = _load(args)
    sys.stdout.write(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    return 0


def cmd_warmup(args) -> int:
    """Compile (or load from cache) every numba kernel once."""
    from .driver.runtime import warm_up

    t0 = time.perf_counter()
    names = warm_up()
    log.info("numba kernels ready (%d) in %.2f s", len(names), time.perf_counter() - t0)
    if args.stamp:
        from .io.netcdf import atomic_path

        with atomic_path(args.stamp) as tmp:
            tmp.write_text(f"hctsweep {__version__}: {len(names)} kernels compiled or loaded from cache\n")
    return 0


def cmd_calibrate(args) -> int:
    """One step of a calibration (hctsweep.analysis.calibration): propose a round, or report."""
    from pathlib import Path

    from .analysis import calibration as cal

    if args.action == "predictions":
        if not args.sweeps or not args.out:
            raise UserError("calibrate predictions: give --sweeps and --out")
        print(cal.prediction_table(args.sweeps, args.out), end="")
        return 0
    if not args.dir:
        raise UserError(f"calibrate {args.action}: give --dir")
    cfg = _load(args)
    spec = cfg.calibration
    if args.action == "propose":
        if args.stage is None or args.round < 0:
            raise UserError("calibrate propose: give --stage and a --round >= 0")
        stage_dir = Path(args.dir) / args.stage
        if args.stage not in cal.stage_names(spec):
            raise UserError(f"--stage {args.stage}: this calibration's stages are {', '.join(cal.stage_names(spec))}")
        _, evals = cal.load_stage(stage_dir, upto=args.round)
        if args.stage == "finish" and "search" in cal.stage_names(spec):
            rec = cal.stage_result(Path(args.dir) / "search")
            start = rec["best"]["values"]
        else:
            from .config import value_of

            data = cfg.to_dict()
            start = {k: value_of(data, k) for k, _ in spec.parameters}
        rec = cal.propose(spec, args.stage, args.round, evals, start)
        from .io.netcdf import atomic_path

        out = stage_dir / f"round{args.round}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(out) as tmp:
            tmp.write_text(json.dumps(rec, indent=1) + "\n", encoding="utf-8")
        best = rec["best"]
        print(f"calibration {args.stage} round {args.round}: "
              + (f"best so far {cal.point_label(best['values'])} (objective {best['objective']:.4f}, "
                 f"ε̄_M ratio {best['eps_ratio']:.3f}); " if best else "")
              + (f"done ({rec['reason']})" if rec["done"] else
                 f"{len(rec['points'])} point(s): {'; '.join(cal.point_label(v) for v in rec['points'])} ({rec['reason']})"))
        return 0
    lines = cal.write_report(args.dir, spec, out_dir=args.out_dir, command=args.command)
    print("\n".join(lines))
    return 0


def cmd_compare_integrators(args) -> int:
    """Explicit (paper) vs implicit (production) integrators: hctsweep.analysis.integrator_comparison."""
    import os

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads (as the former script)
    _set_threads(args)
    from .analysis.integrator_comparison import compare_integrators

    compare_integrators(args)
    return 0


def _add_compare_integrators(sub) -> None:
    s = sub.add_parser("compare-integrators", help="explicit (paper) vs implicit (production) membrane integrators",
                       description="One RBC per pitch in a short periodic channel, from rest, run with the paper's "
                                   "explicit scheme (the reference) and the production integrator over the same "
                                   "window; prints eps, u_RBC, dp and the area drift at its end and over its last "
                                   "tenth, their relative differences, dt, steps and wall times (stdout). "
                                   "--stability, --solver-stats or --dt-series print another table instead.")
    _add_threads(s)
    s.add_argument("--resolution", choices=("coarse", "paper"), default="coarse",
                   help="coarse: d0 = l0 = 0.5 um, 38 nodes, continuum-equivalent k_l, k_b (default); "
                        "paper: d0 = 0.25 um, 76 nodes")
    s.add_argument("--window", type=float, default=0.05, help="window in T0 (default 0.05)")
    s.add_argument("--dt", type=float, default=2.5e-6, help="time step of the implicit integrator (s)")
    s.add_argument("--hct", type=float, nargs="+", default=[0.245, 0.49], help="hematocrit values")
    s.add_argument("--reference-dt", type=float, default=None,
                   help="time step of the explicit reference (default: its own limit, spring_safety x bound)")
    s.add_argument("--relaxation-time", type=float, default=12.5e-6,
                   help="tau = dt/alpha of the PPE's density term, the same for both runs (s)")
    s.add_argument("--drive", choices=("flow_rate", "body_force"), default="flow_rate",
                   help="flow_rate: g set every step to hold u0 (noisy at the reference's small dt); "
                        "body_force: g fixed at the plasma's Poiseuille value, compare the flux instead of dp")
    s.add_argument("--stability", action="store_true",
                   help="bisect the explicit dt limits instead (springs explicit; the paper's fully explicit scheme)")
    s.add_argument("--probe", type=float, default=2e-5, help="--stability: probe time (s)")
    s.add_argument("--bisect", type=int, default=4, help="--stability: bisection steps")
    s.add_argument("--solver-stats", action="store_true",
                   help="time the coupled viscous-spring solve at the paper's resolution instead")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="config override for both integrators, e.g. numerics.pressure=full (repeatable)")
    s.add_argument("--dt-series", type=float, nargs="+", default=None, metavar="DT",
                   help="run only the production integrator at each of these dt (its dt-convergence)")
    s.add_argument("--placements", type=float, nargs="+", default=None, metavar="O",
                   help="run every case at each of these RBC offsets along x (geometry.rbc_offset, in d0, "
                        "0 ... 1) and print the mean and s.d. over them; the comparison's differences then use "
                        "the means (default: the configured placement only)")
    s.add_argument("--pressure-stats", action="store_true",
                   help="with --dt-series: also the per-step pressure increments, the plasma pressure's spread and "
                        "the divergence left in the corrected velocity, over the last tenth of the window")
    s.add_argument("--reference-set", action="append", default=[], metavar="KEY=VALUE",
                   help="config override for the explicit reference only, e.g. numerics.pressure=full "
                        "(Koshizuka-Oka's non-incremental form, the paper's scheme; repeatable)")
    s.add_argument("--shape", default="results/shape/rbc_shape.nc", metavar="NC",
                   help="--resolution paper: rest shape to start from if the file exists (default: the workflow's "
                        "results/shape/rbc_shape.nc), else relaxed on the fly")
    s.set_defaults(func=cmd_compare_integrators)


# ------------------------------------------------------------------------------ parser
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hctsweep",
        description="Particle-method (MPS) simulation of RBCs in 2D channel flow (Tsubota et al. 2006).",
    )
    p.add_argument("--version", action="version", version=f"hctsweep {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    p.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    s = sub.add_parser("shape", help="relax the RBC rest shape (paper Appendix, Eqs. 9-11)",
                       description="Relax a swollen circle of membrane particles to the biconcave rest "
                                   "shape and write it as netCDF (x, y per node; h0, w0, area, perimeter).")
    _add_config_args(s)
    _add_threads(s)
    s.add_argument("--out", required=True, metavar="NC", help="output netCDF file")
    s.add_argument("--figure", metavar="PNG", help="also draw the relaxation figure (Fig. 13)")
    s.add_argument("--method", choices=("dynamics", "minimize"), default=None,
                   help="dynamics: Eq. 9 (paper); minimize: L-BFGS (faster); default: shape.method")
    s.set_defaults(func=cmd_shape)

    s = sub.add_parser("run", help="run a flow scene and write its dataset",
                       description="Run a scene (plasma-periodic: the channel without RBCs at fixed flow rate; "
                                   "periodic: RBCs in a periodic box at fixed flow rate, --hct; channel: the paper's "
                                   "channel (its fluid recirculating) with a new RBC every d_RBC/u0, --hct) and write "
                                   "the run dataset (netCDF).")
    s.add_argument("scene", choices=SCENE_NAMES, help="scene name")
    _add_config_args(s)
    _add_threads(s)
    s.add_argument("--out", required=True, metavar="NC", help="output netCDF file")
    s.add_argument("--t-end", type=float, default=None, metavar="T",
                   help="stop at this time in units of T0 (default: analysis.t_end; steady scenes stop earlier)")
    s.add_argument("--hct", type=float, default=None, metavar="H",
                   help="RBC scenes: discharge hematocrit H_D (RBC area flux / total flux; the workflow runs one per "
                        "sweep.hct value). channel: the inflow's; periodic: the box hematocrit that delivers it is "
                        "searched for, one run per iterate (analysis.hd_tolerance)")
    s.add_argument("--box-hct", type=float, default=None, metavar="H",
                   help="periodic scene, in place of --hct: one run of the box at tube hematocrit s0/(D d_RBC) = H, "
                        "without the search")
    s.add_argument("--box-hct-of", default=None, metavar="NC",
                   help="periodic scene, in place of --hct: one run of the box that the H_D search of this periodic "
                        "run dataset accepted (its attribute hct_box), e.g. with other numerics or another "
                        "geometry.rbc_offset; the dataset's hct is that search's H_D")
    s.add_argument("--search-start", default=None, metavar="NC",
                   help="periodic scene with --hct: start the H_D search from the ratio H_D/H_box that the search of "
                        "this periodic run dataset accepted (a related run, e.g. at nearby parameters; default: "
                        "the first box at H_T = H_D)")
    s.add_argument("--checkpoint", default=None, metavar="FILE",
                   help="write a checkpoint every output.checkpoint_interval T0 to FILE (removed when the run "
                        "completes; on a guard failure the failed state goes to FILE.failed)")
    s.add_argument("--resume", action="store_true",
                   help="continue from the checkpoint (default FILE: OUT.ckpt); starts at t = 0 if there is none")
    s.add_argument("--shape", default=None, metavar="NC",
                   help="RBC scenes: rest-shape file from `hctsweep shape` (default: relaxed on the fly, ~1 s)")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("summarize", help="reduce RBC run datasets to the sweep dataset and the comparison table",
                       description="Time means over each run's averaging window (analysis.window: transit or "
                                   "time) with block-averaged standard errors, Δp/Δp0 with (Δp)0 from the plasma run, the Pries formula; "
                                   "writes sweep.nc (coordinate hct), a CSV twin and the comparison table.")
    _add_config_args(s)
    s.add_argument("runs", nargs="+", metavar="RUN_NC", help="RBC run datasets (one per Hct)")
    s.add_argument("--plasma", required=True, metavar="NC", help="plasma run dataset ((Δp)0, same numerics)")
    s.add_argument("--out", required=True, metavar="NC", help="sweep dataset (netCDF)")
    s.add_argument("--csv", metavar="CSV", help="CSV twin of the sweep dataset")
    s.add_argument("--table", metavar="STEM", help="comparison table: writes STEM.csv and STEM.md and prints it")
    s.set_defaults(func=cmd_summarize)

    s = sub.add_parser("calibrate", help="calibration steps: propose a round of evaluations, or the report",
                       description="The calibration of the calibration section's parameters against the Pries formula "
                                   "(docs/calibration.md). The workflow's calibrate target drives it: `propose` writes "
                                   "DIR/STAGE/roundR.json from the evaluations of the earlier rounds (their sweep "
                                   "datasets under DIR/STAGE/evals/POINT/sweep.nc); `report` writes evaluations.nc/.csv, "
                                   "calibration.md, convergence.png and the overlay calibrated.yaml; `predictions` "
                                   "tabulates sweeps run with the calibrated values against Pries (the predict target).")
    s.add_argument("action", choices=("propose", "report", "predictions"))
    _add_config_args(s)
    s.add_argument("--dir", help="propose, report: calibration directory (one subdirectory per stage)")
    s.add_argument("--stage", choices=("search", "finish"), help="propose: the stage")
    s.add_argument("--round", type=int, default=0, help="propose: the round (0: the initial design)")
    s.add_argument("--out-dir", help="report: output directory (default: --dir)")
    s.add_argument("--command", default="snakemake --cores 2 calibrate",
                   help="report: the command that made the calibration (written into the overlay's header)")
    s.add_argument("--sweeps", nargs="+", metavar="NC", help="predictions: the sweep datasets of the predictions")
    s.add_argument("--out", metavar="STEM", help="predictions: writes STEM.nc, STEM.csv and STEM.md")
    s.set_defaults(func=cmd_calibrate)

    s = sub.add_parser("compare-scenes", help="the periodic box against the channel at the same H_D",
                       description="Per requested H_D: both scenes' measured H_D and H_T, Δp/Δp0, eps_M and the "
                                   "forces, periodic / channel - 1 with the combined SEM, and whether Δp/Δp0 (3 %%) "
                                   "and eps_M (5 %%) agree; writes DIR/scenes.nc, scenes.md, scenes.png and prints "
                                   "the table.")
    s.add_argument("periodic", metavar="PERIODIC_NC", help="sweep dataset of the periodic scene")
    s.add_argument("channel", metavar="CHANNEL_NC", help="sweep dataset of the channel scene")
    s.add_argument("--out-dir", required=True, metavar="DIR", help="output directory (results/validation)")
    s.set_defaults(func=cmd_compare_scenes)

    s = sub.add_parser("convergence", help="the production scheme against its numerical variants",
                       description="Per variant and H_D: the change of Δp/Δp0 (absolute) and of eps_M (relative) "
                                   "against the reference (production) sweep, and whether both are within 0.02 and "
                                   "5 %%; writes DIR/convergence.nc, convergence.md, convergence.png and prints the "
                                   "table.")
    s.add_argument("sweeps", nargs="+", metavar="NAME=NC",
                   help="variant name and its sweep dataset; a name given more than once is an ensemble (e.g. one "
                        "sweep per geometry.rbc_offset), averaged, with the standard error from its spread")
    s.add_argument("--reference", default="production", help="the reference variant (default: production)")
    s.add_argument("--out-dir", required=True, metavar="DIR", help="output directory (results/validation)")
    s.set_defaults(func=cmd_convergence)

    s = sub.add_parser("combine", help="combine per-combination sweep datasets of a sweep.grid",
                       description="Stack the sweep datasets of the sweep.grid combinations into one dataset "
                                   "with a dimension per grid key (read from each file's run config).")
    s.add_argument("sweeps", nargs="+", metavar="NC", help="per-combination sweep datasets")
    s.add_argument("--grid", required=True, metavar="JSON", help="sweep.grid as JSON ('section.key' -> values)")
    s.add_argument("--out", required=True, metavar="NC", help="combined sweep dataset")
    s.add_argument("--csv", metavar="CSV", help="CSV twin")
    s.set_defaults(func=cmd_combine)

    s = sub.add_parser("benchmark-table", help="run time against error: table and Pareto plots",
                       description="Collect the benchmark variants' sweep datasets (DIR/summary/<variant>/sweep.nc) "
                                   "and Snakemake timings (DIR/timings/<variant>/hct0.10.tsv) into DIR/benchmark.nc, "
                                   ".csv, .md and DIR/pareto_<metric>.png.")
    s.add_argument("--dir", required=True, help="benchmark directory (results/benchmark)")
    s.add_argument("--variants", nargs="+", required=True, help="variant names")
    s.add_argument("--hct", nargs="+", type=float, required=True, help="hematocrit values")
    s.add_argument("--reference", required=True, help="reference variant (errors are relative to it)")
    s.set_defaults(func=cmd_benchmark_table)

    s = sub.add_parser("perf-table", help="speed of whole runs: ms/step per phase, iterations, throughput",
                       description="Lay run datasets side by side (wall time, steps, ms/step per phase of the step, "
                                   "mean iterations per step, fluid-particle steps per second, numba threads): "
                                   "STEM.csv, STEM.md and a per-phase bar chart STEM.png.")
    s.add_argument("runs", nargs="+", metavar="RUN.nc", help="run datasets (hctsweep run ... --out)")
    s.add_argument("--out", required=True, metavar="STEM", help="output path without suffix")
    s.set_defaults(func=cmd_perf_table)

    s = sub.add_parser("stress", help="numerical-stability stress map of short RBC runs",
                       description="Run the cases of a stress spec (config/stress.yaml) and record, per case, "
                                   "stable / diverged (time and guard) / timeout.")
    _add_config_args(s)
    _add_threads(s)
    s.add_argument("--spec", default="config/stress.yaml", metavar="YAML", help="the stress spec")
    s.add_argument("--out", required=True, metavar="NC", help="stress dataset")
    s.add_argument("--csv", metavar="CSV", help="CSV twin")
    s.add_argument("--figure", metavar="PNG", help="stability map")
    s.set_defaults(func=cmd_stress)

    s = sub.add_parser("plot", help="draw a figure from datasets", description="Draw a figure from datasets only.")
    s.add_argument("what", choices=PLOTS, help="which figure: " + "; ".join(f"{k}: {v}" for k, v in PLOTS.items()))
    s.add_argument("inputs", nargs="+", metavar="NC", help="input dataset(s)")
    s.add_argument("--sweep", metavar="NC", help="eps-time, dp-time, profiles: the sweep dataset")
    s.add_argument("--also", metavar="LABEL=NC", action="append", default=[],
                   help="eps, dp: another labelled sweep dataset drawn beside the first (repeatable)")
    s.add_argument("--out", required=True, metavar="PNG", help="output image")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("table", help="one comparison table of several labelled sweeps",
                       description="Δp/Δp0 of several sweep datasets (e.g. printed and calibrated constants) against "
                                   "Pries at each one's measured H_D and the paper; writes STEM.csv and STEM.md.")
    s.add_argument("sweeps", nargs="+", metavar="LABEL=NC", help="labelled sweep datasets")
    s.add_argument("--out", required=True, metavar="STEM", help="writes STEM.csv and STEM.md")
    s.set_defaults(func=cmd_table)

    s = sub.add_parser("schema", help="print the config JSON Schema",
                       description="Print (or write) the JSON Schema generated from the config definitions.")
    s.add_argument("--out", metavar="YAML", help="write to this file instead of stdout")
    s.set_defaults(func=cmd_schema)

    s = sub.add_parser("config", help="validate a config and print it resolved",
                       description="Validate a config (file, JSON and overrides) and print the resolved values.")
    _add_config_args(s)
    s.set_defaults(func=cmd_config)

    s = sub.add_parser("warmup", help="compile the numba kernels into the cache",
                       description="Compile every numba kernel once (cache=True) so parallel jobs start fast.")
    s.add_argument("--stamp", metavar="FILE", help="write a stamp file when done")
    s.set_defaults(func=cmd_warmup)
    _add_compare_integrators(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s: %(message)s",
                        datefmt="%H:%M:%S", stream=sys.stderr)
    try:
        return args.func(args)
    except UserError as exc:
        print(f"hctsweep: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hctsweep: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
