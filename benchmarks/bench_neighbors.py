"""Benchmark: neighbour build and MPS operators on the paper's channel lattice.

Lattice: L x D = 90 um x 9 um at d0 = 0.25 um (360 x 36 fluid particles) plus 4 wall/dummy
layers below and above (360 x 8), 15 840 particles, a small jitter on the fluid.  Prints
the median wall time (ms) of a neighbour build at 1 and 2 numba threads for list radii
2.1 d0 and 4.0 d0 (non-periodic and periodic in x), and of number density / gradient
(re = 2.1 d0) and Laplacian (re = 2.1 d0 and 4.0 d0), all on the 4.0 d0 list.

Usage: ``PYTHONPATH=src python benchmarks/bench_neighbors.py [--repeat N] [--mallopt]``

``--mallopt`` raises glibc's mmap and trim thresholds first, so the freshly allocated
output arrays of each build come from the heap instead of new (page-faulting) mmap
pages: the difference is the page-fault cost of a build, not kernel time.
"""

from __future__ import annotations

import argparse
import ctypes
import time

import numba
import numpy as np

from hctsweep.mps import operators as mps
from hctsweep.mps import neighbors as nb

L, D, D0, LAYERS = 90e-6, 9e-6, 0.25e-6, 4


def channel_lattice(jitter=0.05, seed=0):
    nx, ny = round(L / D0), round(D / D0)
    i, j = np.meshgrid(np.arange(nx), np.arange(-LAYERS, ny + LAYERS), indexing="ij")
    x = (i.ravel() + 0.5) * D0
    y = (j.ravel() + 0.5) * D0
    fluid = (y > 0) & (y < D)
    rng = np.random.default_rng(seed)
    x[fluid] += jitter * D0 * rng.uniform(-1, 1, fluid.sum())
    y[fluid] += jitter * D0 * rng.uniform(-1, 1, fluid.sum())
    x %= L
    return x, y


def timing_ms(fn, repeat):
    """(median, min) wall time in ms; the first call (compile, caches) is not timed."""
    fn()
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(t)), 1e3 * float(np.min(t))


def keep_freed_memory():
    """glibc only: M_MMAP_THRESHOLD = 32 MiB (its maximum), M_TRIM_THRESHOLD = 1 GiB."""
    libc = ctypes.CDLL("libc.so.6")
    return libc.mallopt(-3, 32 << 20) == 1 and libc.mallopt(-1, 1 << 30) == 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--mallopt", action="store_true", help="keep freed memory in the heap (glibc)")
    args = ap.parse_args()
    if args.mallopt:
        print(f"mallopt applied: {keep_freed_memory()}")
    x, y = channel_lattice()
    phi = np.sin(2 * np.pi * x / L) + y / D
    threads = sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)})
    n0_21, lam_21 = mps.lattice_constants(2.1, D0)
    n0_40, lam_40 = mps.lattice_constants(4.0, D0)
    re21, re40 = 2.1 * D0, 4.0 * D0
    print(f"particles: {x.size}   numba {numba.__version__}, threading layer {numba.config.THREADING_LAYER}")
    nl40 = nb.build(x, y, re40)
    nl21 = nb.build(x, y, re21)
    print(f"mean neighbours: {nl21.nnz / x.size:.1f} (2.1 d0), {nl40.nnz / x.size:.1f} (4.0 d0)")
    before = numba.get_num_threads()
    try:
        for t in threads:
            numba.set_num_threads(t)
            rows = [
                ("build r=2.1 d0", lambda: nb.build(x, y, re21)),
                ("build r=4.0 d0", lambda: nb.build(x, y, re40)),
                ("build r=2.1 d0 periodic", lambda: nb.build(x, y, re21, periodic_x=True, x_max=L)),
                ("build r=4.0 d0 periodic", lambda: nb.build(x, y, re40, periodic_x=True, x_max=L)),
                ("number density re=2.1 (2.1 list)", lambda: mps.number_density(nl21, re21)),
                ("number density re=2.1 (4.0 list)", lambda: mps.number_density(nl40, re21)),
                ("gradient min re=2.1 (2.1 list)", lambda: mps.gradient(nl21, phi, re21, n0_21)),
                ("gradient min re=2.1 (4.0 list)", lambda: mps.gradient(nl40, phi, re21, n0_21)),
                ("laplacian re=2.1 (2.1 list)", lambda: mps.laplacian(nl21, phi, re21, n0_21, lam_21)),
                ("laplacian re=4.0 (4.0 list)", lambda: mps.laplacian(nl40, phi, re40, n0_40, lam_40)),
                ("divergence re=2.1 (2.1 list)", lambda: mps.divergence(nl21, phi, phi, re21, n0_21)),
            ]
            print(f"-- {t} thread(s): median (min) of {args.repeat} calls, ms")
            for name, fn in rows:
                med, best = timing_ms(fn, args.repeat)
                print(f"  {name:34s} {med:7.3f} ({best:6.3f})")
    finally:
        numba.set_num_threads(before)


if __name__ == "__main__":
    main()
