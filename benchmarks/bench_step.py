"""Per-step cost of the MPS fluid solver at the paper's resolution, by solver choice.

Prints ms/step split into neighbour search, viscous solve, pressure assembly, pressure
solve and the rest, mean iteration counts and fluid-particle-steps per second, measured on
a real run of the scene (after a warm-up), and the numba compile time cold and from cache.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_step.py [--scene plasma-periodic] [--steps 60]
        [--hct 0.49 --advance 3000] [--only TEXT ...]

``--scene channel --hct 0.49 --advance 3000 --only defaults`` times the paper-resolution RBC
channel after 3000 steps (t/T0 ~ 1, the inflow developed), the state the 3-T0 benchmark
spends most of its time in; run it from two checkouts one after the other to compare code.

Compare rows as ratios within one run: the machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from hctsweep.config import load_config  # noqa: E402
from hctsweep.driver.run import SCENES  # noqa: E402
from hctsweep.driver.runtime import set_threads  # noqa: E402
from hctsweep.scheme.solver import PHASES  # noqa: E402


def compile_times() -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = []
        for _ in range(2):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hctsweep", "-q", "warmup"], env=env, check=True)
            out.append(time.perf_counter() - t)
    return out[0], out[1]


def bench(scene: str, overrides: list[str], steps: int, warm: int, hct=None, advance: int = 0) -> dict:
    cfg = load_config(overrides=overrides)
    sim, _ = SCENES[scene].build(cfg, hct, None)
    for _ in range(advance + warm):
        sim.step()
    sim.timers.clear()
    sim.counters.clear()
    t = time.perf_counter()
    for _ in range(steps):
        sim.step()
    wall = time.perf_counter() - t
    c = sim.counters
    row = {k: v for k, v in sim.timing_table().items()}
    row.update(total=1e3 * wall / steps, ppe_it=c["ppe_iterations"] / steps, visc_it=c["visc_iterations"] / steps,
               fps=c["fluid_particle_steps"] / wall, n_fluid=int(sim.state.fluid.sum()))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="plasma-periodic", choices=sorted(SCENES))
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--warm", type=int, default=15)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--hct", type=float, default=None, help="hematocrit of an RBC scene (periodic, channel)")
    ap.add_argument("--advance", type=int, default=0, help="steps to run before the warm-up (a developed state)")
    ap.add_argument("--no-compile", action="store_true", help="skip the numba compile-time measurement")
    ap.add_argument("--only", nargs="+", default=None, metavar="TEXT",
                    help="run only the variants whose name contains one of these strings")
    args = ap.parse_args()
    set_threads(args.threads)
    if not args.no_compile:
        cold, cached = compile_times()
        print(f"numba kernels (hctsweep warmup, incl. interpreter start): cold {cold:.1f} s, from cache {cached:.1f} s")
    variants = [
        ("amg (RS) + CG, rtol 1e-8", ["numerics.ppe_solver=amg", "numerics.ppe_rtol=1e-8"]),
        ("amg (RS) + CG, rtol 1e-6 (the defaults)", ["numerics.ppe_solver=amg", "numerics.ppe_rtol=1e-6"]),
        ("amg rs-symmetric, rtol 1e-6", ["numerics.ppe_solver=amg", "numerics.amg_kind=rs-symmetric"]),
        ("amg, no hierarchy reuse", ["numerics.ppe_solver=amg", "numerics.amg_reuse=1"]),
        ("cg (Jacobi)", ["numerics.ppe_solver=cg"]),
        ("direct (SuperLU)", ["numerics.ppe_solver=direct"]),
        ("amg, visc_rtol 1e-6", ["numerics.ppe_solver=amg", "numerics.visc_rtol=1e-6"]),
        # numerics.density_correction: position (the default) costs a second solve a step
        ("amg, density by velocity", ["numerics.ppe_solver=amg", "numerics.density_correction=velocity"]),
        ("amg, density by position, rtol 1e-3", ["numerics.ppe_solver=amg", "numerics.density_rtol=1e-3"]),
    ]
    if args.only:
        variants = [v for v in variants if any(t in v[0] for t in args.only)]
        if not variants:
            ap.error("--only matches no variant")
    head = f"{'variant':40s} " + " ".join(f"{p:>11s}" for p in PHASES) + \
        f" {'total':>8s} {'ppe it':>7s} {'visc it':>7s} {'fluid-particle-steps/s':>23s}"
    print(f"scene {args.scene}, d0 = 0.25 um, {args.steps} steps after {args.advance} + {args.warm} warm-up steps, "
          f"{args.threads} numba thread(s); ms per step:")
    print(head)
    for name, ov in variants:
        r = bench(args.scene, ov, args.steps, args.warm, args.hct, args.advance)
        print(f"{name:40s} " + " ".join(f"{r[p]:11.2f}" for p in PHASES) +
              f" {r['total']:8.1f} {r['ppe_it']:7.1f} {r['visc_it']:7.1f} {r['fps']:23.3g}", flush=True)
    print(f"({r['n_fluid']} fluid particles)")


if __name__ == "__main__":
    main()
