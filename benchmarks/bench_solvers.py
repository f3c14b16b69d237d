"""Benchmark: PPE and implicit-viscosity solvers on the paper's 10:1 channel (docs/performance.md).

Geometry: fluid lattice 360 x 36 at d0 = 0.25 um (L = 90 um, D = 9 um), one wall layer and
three dummy layers on each plate, fluid positions jittered by +-0.05 d0, the last fluid
column Dirichlet (outlet, p = 0); re = 2.1 d0.  The neighbour list is built with cKDTree
(the layout of ``hctsweep.mps.neighbors``).

Right-hand sides of the PPE:

- ``channel``: ``A p_lin + alpha rho/dt^2 (n* - n0)/n0`` with ``p_lin`` the Poiseuille
  pressure drop for u0 (12 mu u0 L / D^2 = 147 Pa, linear in x, 0 at the outlet), alpha =
  0.01 (the mixed source's default), dt = 2.5 us: a smooth field that persists from step to
  step plus the density-error noise, which is what a flow-driven step solves;
- ``noise``: the Koshizuka-Oka density source alone (rough, changes every step; the worst
  case for a warm start).

"Steps": positions advance by a shear profile (0.1 d0 at the centre line per step, i.e.
dt ~ 1.5 us at 1.5 u0) plus a random walk of 0.01 d0; the neighbour list and the matrix are
rebuilt each step.  Times are wall-clock on one thread (OPENBLAS_NUM_THREADS=1), minimum of
``--repeat`` runs for single solves, mean over the steps for sequences.

Run: ``python benchmarks/bench_solvers.py [--repeat 3] [--steps 20]``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

try:
    import hctsweep  # noqa: F401
except ImportError:  # running from a source tree without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hctsweep.linalg.pressure import PressureSolver, assemble_ppe  # noqa: E402
from hctsweep.linalg.viscosity import (ViscousSolver, assemble_viscous,  # noqa: E402
                                explicit_viscous_acceleration)

D0 = 0.25e-6
NX, NY = 360, 36
L, D = NX * D0, NY * D0
RHO, MU, U0 = 1.0e3, 1.0e-3, 1.1e-2
NU = MU / RHO
DT = 2.5e-6
ALPHA = 0.01
RE_D0 = 2.1
RE = RE_D0 * D0


# ------------------------------------------------------------------ private helpers
def neighbours(x, y, radius, period_x=None):
    """Symmetric CSR neighbour list (ptr, idx, dx, dy, r, radius) via cKDTree."""
    n = x.shape[0]
    if period_x is None:
        tree = cKDTree(np.c_[x, y])
    else:
        ly = 1e3 * (np.ptp(y) + radius)
        tree = cKDTree(np.c_[np.mod(x, period_x), y - y.min()], boxsize=[period_x, ly])
    pairs = tree.query_pairs(radius, output_type="ndarray")
    i = np.r_[pairs[:, 0], pairs[:, 1]]
    j = np.r_[pairs[:, 1], pairs[:, 0]]
    order = np.lexsort((j, i))
    i, j = i[order], j[order]
    dx = x[j] - x[i]
    dy = y[j] - y[i]
    if period_x is not None:
        dx -= period_x * np.round(dx / period_x)
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(i, minlength=n), out=ptr[1:])
    return SimpleNamespace(ptr=ptr, idx=j.astype(np.int32), dx=dx, dy=dy, r=np.hypot(dx, dy),
                           radius=radius)


def lattice_constants(re_d0):
    k = int(np.ceil(re_d0))
    a, b = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    r = np.hypot(a, b).ravel()
    r = r[(r > 0) & (r < re_d0)]
    w = re_d0 / r - 1.0
    return w.sum(), (r * r * w).sum() / w.sum() * D0 * D0


N0, LAM = lattice_constants(RE_D0)


def channel(nx=NX, ny=NY, wall=1, dummy=3, jitter=0.05, seed=0, outlet_cols=1, walls_on_surface=False):
    """Fluid lattice between wall and dummy layers; the plates' surfaces are y = 0 and y = D.

    Default: fluid rows at y = (k + 1/2) d0, k = 0..ny-1, first wall row at y = -d0/2.
    ``walls_on_surface``: wall rows at y = 0 and y = D, fluid rows at y = k d0, k = 1..ny-1.
    """
    rng = np.random.default_rng(seed)
    lo, hi = (1, ny) if walls_on_surface else (0, ny)
    off = 0.0 if walls_on_surface else 0.5
    top = hi if not walls_on_surface else ny  # first wall row index above the fluid
    ix, iy = np.meshgrid(np.arange(nx), np.arange(lo - wall - dummy, top + wall + dummy), indexing="ij")
    ix, iy = ix.ravel(), iy.ravel()
    x = (ix + 0.5) * D0
    y = (iy + off) * D0
    kind = np.zeros(x.shape[0], dtype=np.int8)
    kind[(iy < lo) | (iy >= top)] = 3
    kind[(iy < lo - wall) | (iy >= top + wall)] = 4
    fluid = kind == 0
    x[fluid] += jitter * D0 * rng.uniform(-1, 1, fluid.sum())
    y[fluid] += jitter * D0 * rng.uniform(-1, 1, fluid.sum())
    dirichlet = fluid & (ix >= nx - outlet_cols)
    return x, y, kind, dirichlet


def number_density(nl, n):
    w = np.where(nl.r < RE, RE / nl.r - 1.0, 0.0)
    return np.bincount(np.repeat(np.arange(n), np.diff(nl.ptr)), weights=w, minlength=n)


def best(fn, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


class Step:
    """One particle configuration: neighbour list, PPE matrix and both right-hand sides."""

    def __init__(self, x, y, kind, dirichlet):
        self.x, self.y, self.kind, self.dirichlet = x, y, kind, dirichlet
        self.nl = neighbours(x, y, RE)
        n_star = number_density(self.nl, x.shape[0])
        self.A, b_dens, self.unk = assemble_ppe(self.nl, kind, dirichlet, RE, N0, LAM, RHO, DT, n_star)
        p_lin = 12.0 * MU * U0 / D**2 * (L - x)
        self.b = {"channel": self.A @ p_lin[self.unk] + ALPHA * b_dens, "noise": b_dens}


def make_steps(n_steps, seed=0):
    x, y, kind, dirichlet = channel(seed=seed)
    rng = np.random.default_rng(seed + 1)
    fluid = kind < 3
    steps = [Step(x, y, kind, dirichlet)]
    for _ in range(n_steps):
        x, y = x.copy(), y.copy()
        shear = 0.1 * D0 * 4.0 * y[fluid] * (D - y[fluid]) / D**2
        x[fluid] += shear + 0.01 * D0 * rng.uniform(-1, 1, fluid.sum())
        y[fluid] += 0.01 * D0 * rng.uniform(-1, 1, fluid.sum())
        steps.append(Step(x, y, kind, dirichlet))
    return steps


def fmt_row(cols, widths):
    return "  ".join(f"{c:>{w}}" if not isinstance(c, str) or i else f"{c:<{w}}"
                     for i, (c, w) in enumerate(zip(cols, widths)))


# ------------------------------------------------------------------------ sections
def section_setup(repeat):
    print("== geometry and assembly")
    x, y, kind, dirichlet = channel()
    t_nl, nl = best(lambda: neighbours(x, y, RE), repeat)
    n_star = number_density(nl, x.shape[0])
    t = time.perf_counter()
    assemble_ppe(nl, kind, dirichlet, RE, N0, LAM, RHO, DT, n_star)
    first = time.perf_counter() - t
    t_ppe, (A, _, unk) = best(lambda: assemble_ppe(nl, kind, dirichlet, RE, N0, LAM, RHO, DT, n_star), repeat)
    nu = np.full(x.shape[0], NU)
    assemble_viscous(nl, kind, RE, N0, LAM, nu, DT)
    t_vis, (Av, unkv) = best(lambda: assemble_viscous(nl, kind, RE, N0, LAM, nu, DT), repeat)
    nb = np.diff(nl.ptr)[kind < 3].mean()
    print(f"particles {x.size} (fluid {np.count_nonzero(kind < 3)}, wall {np.count_nonzero(kind == 3)}, "
          f"dummy {np.count_nonzero(kind == 4)}, Dirichlet {np.count_nonzero(dirichlet)}); "
          f"re = {RE_D0} d0, n0 = {N0:.3f}, lambda = {LAM / D0**2:.3f} d0^2, {nb:.1f} neighbours/fluid particle")
    print(f"PPE: {A.shape[0]} unknowns, nnz {A.nnz}; viscous: {Av.shape[0]} unknowns, nnz {Av.nnz}")
    print(f"neighbour list (cKDTree, reference only) {t_nl * 1e3:7.2f} ms")
    print(f"assemble_ppe                             {t_ppe * 1e3:7.2f} ms  (first call incl. JIT/cache load {first * 1e3:.0f} ms)")
    print(f"assemble_viscous                         {t_vis * 1e3:7.2f} ms")
    print()


SOLVER_ROWS = [("amg-sa (SA + scipy CG)", "amg", "sa"), ("amg-rs (RS + numba CG)", "amg", "rs"),
               ("cg (Jacobi, numba)", "cg", "sa"), ("direct (SuperLU)", "direct", "sa")]


def section_cold(step, repeat):
    print("== PPE, one solve from x0 = 0, fresh hierarchy / factor (ms; min of repeats)")
    widths = (24, 6, 8, 8, 8, 6, 9, 6)
    print(fmt_row(("solver", "rtol", "setup", "solve", "total", "iter", "residual", "iter*"), widths))
    for rtol in (1e-8, 1e-6):
        for label, method, kind in SOLVER_ROWS:
            def run(rhs="channel"):
                return PressureSolver(method, rtol, 1, amg_kind=kind).solve(step.A, step.b[rhs])[1]
            infos = [run() for _ in range(repeat)]
            setup = min(i["setup_s"] for i in infos)
            solve = min(i["solve_s"] for i in infos)
            total = min(i["setup_s"] + i["solve_s"] for i in infos)
            it_noise = run("noise")["iterations"]
            print(fmt_row((label, f"{rtol:.0e}", f"{setup * 1e3:.1f}", f"{solve * 1e3:.1f}",
                           f"{total * 1e3:.1f}", infos[0]["iterations"], f"{infos[0]['residual']:.1e}",
                           it_noise), widths))
    # pyamg's own Krylov loop, for comparison with scipy's CG around the same V-cycle
    import pyamg

    ml = pyamg.ruge_stuben_solver(step.A)
    res = []
    t_py, _ = best(lambda: ml.solve(step.b["channel"], tol=1e-8, accel="cg", maxiter=200, residuals=res), repeat)
    print(f"(pyamg's own accel='cg' around the RS V-cycle: {t_py * 1e3:.1f} ms, {len(res) - 1} iterations)")
    # the V-cycle of amg_kind rs: pyamg's preconditioner against the numba cycle that the solver runs
    from hctsweep.kernels import amg as _amg
    from hctsweep.linalg.pressure import _NUMBA_CYCLE, _amg_builder, _Hierarchy

    ml = _amg_builder("rs")(step.A)
    h = _Hierarchy(ml, *_NUMBA_CYCLE["rs"])
    r = step.b["channel"]
    z = np.empty_like(r)
    work = [np.empty(h.vo[-1]) for _ in range(3)]
    t_nb, _ = best(lambda: _amg.vcycle(h.nlev, h.vo, *h.a, *h.p, *h.r, h.cinv, h.pre, h.post, r, z, *work),
                   max(repeat, 20))
    pre = ml.aspreconditioner(cycle="V")
    t_pa, _ = best(lambda: pre.matvec(r), max(repeat, 20))
    print(f"(one RS V-cycle, {h.nlev} levels: pyamg's preconditioner {t_pa * 1e3:.2f} ms, "
          f"the numba cycle {t_nb * 1e3:.2f} ms)")
    print("iter* = iterations for the 'noise' right-hand side")
    print()


def section_age(steps):
    print("== AMG hierarchy built at step 0, used at step k (rtol 1e-8, x0 = 0; 'fresh' = rebuilt at step k)")
    ks = [k for k in (0, 1, 2, 5, 10, 20, 40) if k < len(steps)]
    print(fmt_row(("amg", "rhs", *[f"k={k}" for k in ks], "fresh@last"), (4, 8, *[5] * len(ks), 10)))
    for kind in ("sa", "rs"):
        for rhs in ("channel", "noise"):
            solver = PressureSolver("amg", 1e-8, 10**9, amg_kind=kind)
            solver.solve(steps[0].A, steps[0].b[rhs])
            its = [solver.solve(steps[k].A, steps[k].b[rhs])[1]["iterations"] for k in ks]
            fresh = PressureSolver("amg", 1e-8, 1, amg_kind=kind).solve(steps[ks[-1]].A, steps[ks[-1]].b[rhs])[1]
            print(fmt_row((kind, rhs, *its, fresh["iterations"]), (4, 8, *[5] * len(ks), 10)))
    print()


def run_sequence(steps, method, kind, reuse, warm, rhs, rtol=1e-8):
    solver = PressureSolver(method, rtol, reuse, amg_kind=kind)
    p = None
    its, setup, solve = [], [], []
    for st in steps[1:]:
        x, info = solver.solve(st.A, st.b[rhs], x0=p if warm else None)
        p = x
        its.append(info["iterations"])
        setup.append(info["setup_s"])
        solve.append(info["solve_s"])
    return np.mean(its), np.mean(setup) * 1e3, np.mean(solve) * 1e3


def section_sequence(steps):
    n = len(steps) - 1
    print(f"== PPE over {n} consecutive steps: mean per step (ms), rtol 1e-8; warm = x0 from the previous step")
    widths = (8, 6, 5, 8, 7, 7, 7, 7)
    print(fmt_row(("solver", "reuse", "warm", "rhs", "iter", "setup", "solve", "total"), widths))
    rows = [("amg", k, r) for k in ("sa", "rs") for r in (1, 5, 10, 20)] + [("cg", "sa", 1), ("direct", "sa", 1)]
    for method, kind, reuse in rows:
        for rhs in ("channel", "noise"):
            for warm in ((False, True) if method != "direct" else (False,)):
                if rhs == "noise" and method == "amg" and reuse in (5, 20):
                    continue
                it, su, so = run_sequence(steps, method, kind, reuse, warm, rhs)
                label = f"{method}-{kind}" if method == "amg" else method
                print(fmt_row((label, reuse if method == "amg" else "-", "yes" if warm else "no", rhs,
                               f"{it:.1f}", f"{su:.1f}", f"{so:.1f}", f"{su + so:.1f}"), widths))
    it, su, so = run_sequence(steps, "amg", "rs", 10, True, "channel", rtol=1e-6)
    print(f"(amg-rs, reuse 10, warm, channel at rtol 1e-6: {it:.1f} iterations, {su + so:.1f} ms/step)")
    print()


def section_viscous(repeat):
    print("== implicit viscosity (I - dt nu L) u = u*, both components, Jacobi-CG (numba); x0 = u* unless noted")
    x, y, kind, dirichlet = channel()
    nl = neighbours(x, y, RE)
    nu = np.full(x.shape[0], NU)
    rng = np.random.default_rng(3)
    u_star = 1.5 * U0 * 4 * y * (D - y) / D**2 * (1 + 1e-3 * rng.standard_normal(x.size))
    v_star = 1e-3 * U0 * rng.standard_normal(x.size)
    # measured explicit stability limit on the jittered channel: nu dt/d0^2 <= 2/(d0^2 lambda_max)
    A1, unk = assemble_viscous(nl, kind, RE, N0, LAM, nu, D0**2 / NU)
    lmax = spla.eigsh(A1 - sp.identity(A1.shape[0], format="csr"), k=1, which="LA",
                      return_eigenvectors=False)[0]
    lmax4 = spla.eigsh(assemble_viscous(nl, kind, RE, N0, LAM, nu, D0**2 / NU, wall_kinds=(3, 4))[0]
                       - sp.identity(A1.shape[0], format="csr"), k=1, which="LA", return_eigenvectors=False)[0]
    print(f"explicit limit (forward Euler) on this jittered channel: nu dt/d0^2 <= {2 / lmax:.3f} "
          f"(wall_kinds=(3,4): {2 / lmax4:.3f}); perfect infinite lattice 0.514")
    widths = (10, 9, 9, 6, 8, 6, 8, 7)
    print(fmt_row(("nu dt/d0^2", "assemble", "cond(A)", "rtol", "iter", "ms", "iter x0=0", "ms x0=0"), widths))
    for ratio in (1.0, 10.0, 40.0):
        dt = ratio * D0**2 / NU
        t_as, (A, unk) = best(lambda: assemble_viscous(nl, kind, RE, N0, LAM, nu, dt), repeat)
        cond = 1.0 + ratio * lmax  # lambda_min(A) = 1 + tiny (walls); lambda_max from the spectrum above
        for rtol in (1e-8, 1e-6):
            solver = ViscousSolver(rtol)
            t_s, (_, _, info) = best(lambda: solver.solve(A, u_star[unk], v_star[unk]), repeat)
            z = np.zeros(unk.size)
            t_z, (_, _, info_z) = best(lambda: solver.solve(A, u_star[unk], v_star[unk], z, z), repeat)
            print(fmt_row((f"{ratio:g}", f"{t_as * 1e3:.2f} ms", f"{cond:.0f}", f"{rtol:.0e}",
                           f"{info['iterations_u']}/{info['iterations_v']}", f"{t_s * 1e3:.1f}",
                           f"{info_z['iterations_u']}/{info_z['iterations_v']}", f"{t_z * 1e3:.1f}"), widths))
    out_u, out_v = np.empty(x.size), np.empty(x.size)
    t_ex, _ = best(lambda: explicit_viscous_acceleration(nl, kind, u_star, v_star, RE, N0, LAM, nu,
                                                         out_u, out_v), repeat)
    print(f"explicit_viscous_acceleration (both components): {t_ex * 1e3:.2f} ms")
    print()


def section_poiseuille():
    print("== steady plane Poiseuille, -nu L u = g on a periodic strip (8 columns, D = 9 um)")
    print("   analytic (plates' surfaces at y = 0, D): u = g y (D - y) / (2 nu); fit u = a (y - y0)(y1 - y)")
    widths = (8, 8, 10, 9, 9, 8, 9, 9)
    print(fmt_row(("walls", "jitter", "wall_kinds", "Q/Q_ex", "umax/ex", "y0/d0", "D_eff/D", "rms err"), widths))
    g = 1.0  # m s^-2; linear problem, results are ratios
    for surface in (False, True):
        for jitter in (0.0, 0.05):
            x, y, kind, _ = channel(nx=8, jitter=jitter, seed=5, outlet_cols=0, walls_on_surface=surface)
            nl = neighbours(x, y, RE, period_x=8 * D0)
            nu = np.full(x.size, NU)
            for wk in ((3,), (3, 4)):
                dt = 1.0
                A, unk = assemble_viscous(nl, kind, RE, N0, LAM, nu, dt, wall_kinds=wk)
                K = (A - sp.identity(A.shape[0], format="csr")).tocsc()  # dt nu (-L), SPD
                u = spla.spsolve(K, np.full(unk.size, dt * g))
                yy = y[unk]
                exact = g * yy * (D - yy) / (2 * NU)
                c2, c1, c0 = np.polyfit(yy, u, 2)
                roots = np.sort(np.roots([c2, c1, c0]).real)
                # flow rate Q = int u dy = d0 * sum over one column (midpoint / trapezoid rule)
                q_ratio = (D0 * u.sum() / 8) / (g * D**3 / (12 * NU))
                umax_ratio = u.max() / (g * D * D / (8 * NU))
                rms = np.sqrt(np.mean((u - exact) ** 2)) / exact.max()
                print(fmt_row(("surface" if surface else "-d0/2", f"{jitter:g}", str(wk), f"{q_ratio:.4f}",
                               f"{umax_ratio:.4f}", f"{roots[0] / D0:+.3f}",
                               f"{(roots[1] - roots[0]) / D:.4f}", f"{rms:.2e}"), widths))
    print("   walls '-d0/2': first wall row half a spacing outside the surface (fluid rows at (k+1/2) d0);")
    print("   'surface': wall rows on the surfaces (fluid rows at k d0, one row fewer)")
    print()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="repeats of single timings (min is reported)")
    ap.add_argument("--steps", type=int, default=20, help="steps of the sequence benchmarks")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    section_setup(args.repeat)
    steps = make_steps(args.steps)
    section_cold(steps[0], args.repeat)
    section_age(steps)
    section_sequence(steps)
    section_viscous(args.repeat)
    section_poiseuille()
    print(f"total benchmark wall time {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
