"""What each scene skips, and what that saves: measured wall times on this machine.

    OPENBLAS_NUM_THREADS=1 python benchmarks/skip_audit.py [--resolution coarse|paper] [--hct 0.49]

Printed, each from runs made here (one process, one thread, so the ratios compare like
with like):

1. the plasma run stops at steadiness: steps and wall time to the stop, against a run with
   the stop disabled to ``--plasma-window`` T0 (and the ms/step of that run times the steps
   a 3-T0 run would take at its mean dt);
2. the RBC run stops after the transit window (``analysis.window: transit``) against the
   same run to t/T0 = ``--t-end`` (``window: time``);
3. diagnostics only at output times: the measured cost of one output record (membrane
   forces, Eq. 8, profiles) times the steps, against the cost of the records made;
4. snapshots only at ``output.snapshot_interval``: the same for particle snapshots;
5. membrane work only over membrane particles: the membrane phase's share of a step;
6. the pressure step's neighbour list at its own radius max(re_n, re_p) instead of the
   step's list at the viscous radius re_l: the entries per row of both.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from hctsweep.config import load_config  # noqa: E402
from hctsweep.run import run_dataset, run_scene  # noqa: E402
from hctsweep.runtime import set_threads  # noqa: E402

COARSE = ["geometry.spacing=5e-7", "membrane.n_particles=38", "membrane.rest_length=5e-7", "membrane.k_l=1e-7",
          "membrane.k_b=2.5e-10", "shape.method=minimize"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", choices=("coarse", "paper"), default="coarse")
    ap.add_argument("--hct", type=float, default=0.49)
    ap.add_argument("--t-end", type=float, default=3.0, help="RBC run without the transit stop, in T0")
    ap.add_argument("--plasma-window", type=float, default=0.5, help="plasma run without the steady stop, in T0")
    args = ap.parse_args()
    set_threads(1)
    base = COARSE if args.resolution == "coarse" else []
    rows = []

    # 1. plasma: steady stop vs none
    cfg = load_config(overrides=base)
    a = run_dataset(run_scene(cfg, "plasma-periodic"), cfg).attrs
    cfg_n = load_config(overrides=base + ["analysis.steady_tol=1e-12", f"analysis.t_end={args.plasma_window}",
                                          "analysis.t_start=0"])
    res_n = run_scene(cfg_n, "plasma-periodic")
    b = run_dataset(res_n, cfg_n).attrs
    mean_dt = res_n.sim.state.t / b["steps"]
    steps_3 = 3.0 * cfg.T0 / mean_dt
    est_3 = b["wall_time"] / b["steps"] * steps_3
    rows.append(("plasma stops at steadiness", f"{a['steps']} steps, {a['wall_time']:.1f} s (steady at "
                 f"t/T0 = {a['steady_time'] / cfg.T0:.2f}, dp error {a['dp_error'] * 100:+.2f} %)",
                 f"no stop to {args.plasma_window:g} T0: {b['steps']} steps, {b['wall_time']:.1f} s "
                 f"(dp error {b['dp_error'] * 100:+.2f} %); to 3 T0 ~{steps_3:.0f} steps, ~{est_3:.0f} s",
                 f"{1 - a['wall_time'] / est_3:.1%} of a 3-T0 run"))

    # 2. RBC run: transit stop vs the full window
    cfg_t = load_config(overrides=base)
    res_t = run_scene(cfg_t, "periodic", hct=args.hct)
    t = run_dataset(res_t, cfg_t).attrs
    cfg_f = load_config(overrides=base + ["analysis.window=time", f"analysis.t_end={args.t_end}"])
    res_f = run_scene(cfg_f, "periodic", hct=args.hct)
    f = run_dataset(res_f, cfg_f).attrs
    rows.append(("RBC run stops after the transit window", f"{t['steps']} steps, {t['wall_time']:.1f} s",
                 f"to t/T0 = {args.t_end:g}: {f['steps']} steps, {f['wall_time']:.1f} s",
                 f"{1 - t['wall_time'] / f['wall_time']:.1%}"))

    # 3-4. diagnostics and snapshots only at output times (from the full run)
    per_rec = f["diagnostics_time"] / max(f["records"], 1)
    every = per_rec * f["steps"]
    rows.append(("diagnostics only at output times", f"{f['records']} records, {f['diagnostics_time']:.2f} s "
                 f"({per_rec * 1e3:.1f} ms each)", f"every step: ~{every:.1f} s",
                 f"{(every - f['diagnostics_time']) / (f['wall_time'] - f['diagnostics_time'] + every):.1%}"))
    n_snap = len(res_f.snapshots)
    per_snap = f["snapshot_wall_time"] / max(n_snap - 2, 1)  # the first and last are outside the loop
    every_s = per_snap * f["steps"]
    rows.append(("snapshots only at snapshot_interval", f"{n_snap} snapshots, {f['snapshot_wall_time']:.3f} s",
                 f"every step: ~{every_s:.1f} s plus their storage ({res_f.sim.state.n * 7 * 8 / 1e6:.2f} MB each)",
                 f"{every_s / (f['wall_time'] + every_s):.1%}"))

    # 5-6. per-phase shares of the full run
    import json

    ms = json.loads(f["ms_per_step"])
    total = sum(ms.values())
    rows.append(("membrane work over membrane particles only", f"membrane phase {ms['membrane']:.2f} ms of "
                 f"{total:.1f} ms/step", "(the kernels loop over the rings only)",
                 f"{ms['membrane'] / total:.1%} of a step is membrane work"))
    c = res_f.sim.counters
    per_n = c["pairs_n"] / max(c["pair_rows"], 1)
    per_star = c["pairs_star"] / max(c["pair_rows"], 1)
    rows.append(("pressure step's neighbour list at its own radius (re_n, re_p)", f"{per_star:.1f} entries a row",
                 f"{per_n:.1f} a row at the viscous radius re_l", f"{1 - per_star / per_n:.0%} of the entries "
                 "every pressure-step operator reads"))
    steps = max(c["steps"], 1)
    rows.append(("that list out of the r^n list's candidates (neighbors.subset)",
                 f"{1 - c['star_builds'] / steps:.0%} of {steps} steps", "a second cell-list build every step",
                 "the build (the subset is 2 passes over the r^n candidates)"))

    print(f"\nskip audit, {args.resolution} resolution, Hct {args.hct:g} (this machine, one thread)\n")
    print("| skip | with it | without it | saved |\n|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
