"""Time-step convergence of the production (implicit) integrator on the transit window.

    OPENBLAS_NUM_THREADS=1 python benchmarks/dt_convergence.py [--hct 0.49] [--resolution coarse|paper]
        [--dt 2.5e-6 1.25e-6 6.25e-7 3.125e-7] [--relaxation-time TAU] [--set KEY=VALUE ...]

Each run caps the time step with ``numerics.dt_max`` (below the CFL step) and holds the
density-relaxation time tau = dt/alpha of the mixed PPE source fixed (``mps.relaxation_time
= tau``, default the config's 12.5 µs; also ``mps.relaxation = dt / tau`` for the velocity
form), so that the runs discretise the same continuous model; printed per dt: steps,
wall time, eps_M, dp (Pa) and the Eq. 8 forces averaged over the transit window, and the
changes between successive dt.  (Measured 2026-12-16, coarse, Hct 0.49: dp fell from 82 to
24 Pa between 2.5 and 0.3125 µs while F_pressure doubled per halving: not converged;
with ``--set numerics.divergence=corrected`` 80.7 -> 64.5 Pa; adding ``--set
numerics.pressure=full`` 104.5 / 97.2 / 97.6 / 101.0 Pa and eps_M 0.123 / 0.124 / 0.122 /
0.118, but F_pressure 1.3e-6 instead of 1.9e-5: see docs/decisions.md#pressure.  These are with
``numerics.density_correction = velocity``; with ``position``, the default since
2026-12-16: dp 82.9 / 80.0 / 80.3 / 71.5 Pa, eps_M 0.116 / 0.106 / 0.109 / 0.118; all at
``--relaxation-time 2.5e-4``, the tau of the fixed alpha = 0.01 at 2.5 µs.)
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from hctsweep.config import load_config  # noqa: E402
from hctsweep.run import run_dataset, run_scene  # noqa: E402
from hctsweep.runtime import set_threads  # noqa: E402
from hctsweep.summary import run_summary  # noqa: E402

COARSE = ["geometry.spacing=5e-7", "membrane.n_particles=38", "membrane.rest_length=5e-7", "membrane.k_l=1e-7",
          "membrane.k_b=2.5e-10"]


def fixed_dt_overrides(dt: float, tau: float) -> list[str]:
    """Config overrides that fix the step at ``dt`` and hold the density-relaxation time
    ``tau`` (``mps.relaxation_time``; ``mps.relaxation = dt / tau`` for the velocity form)."""
    return [f"numerics.dt_max={dt}", f"mps.relaxation={min(dt / tau, 1.0):.6g}", f"mps.relaxation_time={tau:.6g}"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", choices=("coarse", "paper"), default="coarse")
    ap.add_argument("--hct", type=float, default=0.49)
    ap.add_argument("--dt", type=float, nargs="+", default=[2.5e-6, 1.25e-6, 6.25e-7, 3.125e-7])
    ap.add_argument("--relaxation-time", type=float, default=None,
                    help="tau = dt / alpha (s; default: the config's mps.relaxation_time)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override for every run, e.g. numerics.pressure=full (repeatable)")
    args = ap.parse_args()
    set_threads(1)
    base = COARSE if args.resolution == "coarse" else []
    print(f"{'dt (s)':>10s} {'alpha':>9s} {'steps':>6s} {'wall (s)':>8s} {'eps_M':>8s} {'dp (Pa)':>8s} "
          f"{'F_p':>9s} {'F_v':>9s} {'F_tot':>9s}")
    prev = None
    tau = args.relaxation_time if args.relaxation_time is not None else load_config(overrides=base + args.set).mps.relaxation_time
    if tau <= 0.0:
        raise SystemExit("dt_convergence: a relaxation time tau > 0 is needed (--relaxation-time)")
    for dt in args.dt:
        alpha = min(dt / tau, 1.0)
        cfg = load_config(overrides=base + args.set + fixed_dt_overrides(dt, tau))
        ds = run_dataset(run_scene(cfg, "periodic", hct=args.hct), cfg)
        m = run_summary(ds, cfg.analysis.t_start, cfg.analysis.t_end, cfg.analysis.window)
        a = ds.attrs
        line = (f"{dt:10.4g} {alpha:9.4g} {a['steps']:6d} {a['wall_time']:8.1f} {m['eps_M_mean']:8.4f} "
                f"{m['dp_mean']:8.2f} {m['F_pressure']:9.3e} {m['F_viscous']:9.3e} {m['F_total']:9.3e}")
        if prev is not None:
            line += (f"   change: eps {m['eps_M_mean'] / prev['eps_M_mean'] - 1:+.1%}, "
                     f"dp {m['dp_mean'] / prev['dp_mean'] - 1:+.1%}")
        print(line, flush=True)
        prev = m


if __name__ == "__main__":
    main()
