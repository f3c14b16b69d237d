"""Periodic scene (the fast path) against the paper's open channel, at every Hct.

Runs, with one config (default: config/quick.yaml, i.e. d0 = 0.5 um), the plasma reference
and one RBC run per Hct in both scenes, summarizes each sweep as the workflow does
(periodic: analysis.window as configured, transit by default; channel: t/T0 in
[t_start, t_end]) and prints the relative differences per metric
(`hctsweep compare-scenes`).  The channel's (Δp)0 is the open-channel plasma run with the
same numerics (numerics.gradient pinned to min for both, as the workflow does).

    python benchmarks/scene_comparison.py [--config config/quick.yaml] [--hct 0.1 0.2 0.3 0.4 0.49]
        [--t-start 1 --t-end 3] [--jobs 2] [--out results/scene_comparison_coarse]

At the paper's resolution use the workflow's sweeps instead:
    snakemake --cores 2 && snakemake --cores 2 --configfile config/channel.yaml
    hctsweep compare-scenes results/summary/sweep.nc results/channel/summary/sweep.nc --out results/channel/scene_comparison
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(args, log):
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        p = subprocess.run([sys.executable, "-m", "hctsweep", *map(str, args)], stdout=fh, stderr=subprocess.STDOUT,
                           env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    if p.returncode:
        raise SystemExit(f"failed ({p.returncode}): hctsweep {' '.join(map(str, args))}; see {log}")
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "quick.yaml"))
    ap.add_argument("--hct", type=float, nargs="+", default=[0.10, 0.20, 0.30, 0.40, 0.49])
    ap.add_argument("--t-start", type=float, default=1.0)
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "results" / "scene_comparison_coarse"))
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    win = ["--set", f"analysis.t_start={a.t_start}", "--set", f"analysis.t_end={a.t_end}"]
    base = ["--config", a.config, *win]
    chan = [*base, "--set", "numerics.gradient=min"]
    jobs = {("periodic", "plasma"): ["run", "plasma-periodic", *base, "--out", out / "plasma-periodic.nc"],
            ("channel", "plasma"): ["run", "plasma", *chan, "--out", out / "plasma-open.nc"]}
    for h in a.hct:
        jobs[("periodic", h)] = ["run", "periodic", "--hct", h, *base, "--t-end", a.t_end,
                                 "--out", out / f"periodic_hct{h:.2f}.nc"]
        jobs[("channel", h)] = ["run", "channel", "--hct", h, *chan, "--t-end", a.t_end,
                                "--out", out / f"channel_hct{h:.2f}.nc"]
    # longest first (channel runs), two at a time
    order = sorted(jobs, key=lambda k: (k[0] != "channel", k[1] == "plasma"))
    with ThreadPoolExecutor(a.jobs) as pool:
        futs = {k: pool.submit(run, jobs[k], out / f"{k[0]}_{k[1]}.log") for k in order}
        walls = {k: f.result() for k, f in futs.items()}
    for scene, plasma in (("periodic", "plasma-periodic.nc"), ("channel", "plasma-open.nc")):
        runs = [out / f"{scene}_hct{h:.2f}.nc" for h in a.hct]
        extra = chan if scene == "channel" else base
        run(["summarize", *runs, "--plasma", out / plasma, *extra, "--out", out / f"{scene}_sweep.nc",
             "--table", out / f"{scene}_comparison"], out / f"{scene}_summarize.log")
    run(["compare-scenes", out / "periodic_sweep.nc", out / "channel_sweep.nc", "--out", out / "scene_comparison"],
        out / "compare.log")
    print((out / "scene_comparison.md").read_text(), end="")
    print("\nwall time per run (s, two runs side by side):")
    for k in order:
        print(f"  {k[0]:9s} {k[1]!s:7s} {walls[k]:7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
