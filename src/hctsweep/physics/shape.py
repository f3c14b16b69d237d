"""RBC rest shape: relaxation of a swollen circle to the biconcave shape (paper Appendix).

A ring of N = 76 membrane particles on a circle of diameter 6 µm carries the stretch and
bending springs of Eqs. 1-2 and the area penalty of Eq. 11 with s0 = 0.70 × the circle's
area.  Two routes reach the energy minimum of Eq. 10:

``dynamics`` (the paper's route, default)
    Eq. 9, ``m r'' + gamma r' = F``, integrated by a finite-difference scheme (integrating-
    factor Euler; see :func:`hctsweep.kernels.membrane.relax_dynamics`).  With
    m/gamma = 2e-11 s the motion is overdamped and the explicit force term is stable for
    dt < 2 gamma / K_max, K_max ≈ 4 (k_l + k_b) / l0² the zig-zag stiffness of the stretch
    springs (6.25e-9 s at the paper's constants; measured: 6.0e-9 s stable, 6.5e-9 s not).
``minimize``
    L-BFGS on E + Gamma_s in scaled variables (positions / l0, energy / k_b), polished by
    BFGS: the same equilibrium in about a second instead of ~20 s.

Convergence (both routes): ``max_i |F_i| < force_tol * k_b / l0``, the bending force scale.

The result is translated to its area centroid and rotated so that its long axis lies
along y, as the flow scenes place RBCs with the long axis across the flow.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..config import Config
from ..errors import SimulationError
from ..kernels import membrane as _k
from . import membrane as mem

log = logging.getLogger(__name__)

__all__ = ["ShapeResult", "relax_shape", "auto_dt", "force_stop", "symmetry_error"]


@dataclass
class ShapeResult:
    x: np.ndarray  # relaxed shape, centroid at origin, long axis along y (m)
    y: np.ndarray
    x_initial: np.ndarray  # the initial (perturbed) circle, same frame as the input (m)
    y_initial: np.ndarray
    history_step: np.ndarray  # step (dynamics) or iteration (minimize) of each record
    history_time: np.ndarray  # simulated time of Eq. 9 (s); NaN for minimize
    energy: np.ndarray  # E + Gamma_s (N·m)
    force_residual: np.ndarray  # max_i |F_i| (N)
    method: str
    steps: int
    dt: float
    wall_time: float
    converged: bool
    measures: dict = field(default_factory=dict)


def auto_dt(cfg: Config) -> float:
    """0.8 × the explicit stability limit of the overdamped Eq. 9 (s)."""
    m = cfg.membrane
    k_max = 4.0 * (m.k_l + m.k_b) / m.rest_length**2
    return 0.8 * 2.0 * cfg.shape.damping / k_max


def force_stop(cfg: Config) -> float:
    """The convergence threshold on max_i |F_i| (N)."""
    return cfg.shape.force_tol * cfg.membrane.k_b / cfg.membrane.rest_length


def _initial(cfg: Config):
    m = cfg.membrane
    return mem.circle(m.n_particles, m.diameter, cfg.shape.seed_perturbation)


def _relax_dynamics(cfg: Config, x, y, rings, s0):
    m, sh = cfg.membrane, cfg.shape
    dt = sh.dt if sh.dt > 0 else auto_dt(cfg)
    if dt < 5.0 * sh.mass / sh.damping:
        log.info("dt = %.3g s is not much larger than m/gamma = %.3g s: inertia is resolved", dt,
                 sh.mass / sh.damping)
    check_every = 1000
    n_rec = sh.max_steps // check_every + 2
    energy = np.zeros(n_rec)
    fres = np.zeros(n_rec)
    fstop = force_stop(cfg)
    # run in chunks so that progress reaches the log
    total = 0
    rec = 0
    chunk = 2_000_000
    t_start = time.perf_counter()
    while total < sh.max_steps:
        todo = min(chunk, sh.max_steps - total)
        steps, r = _k.relax_dynamics(x, y, rings.idx, rings.ptr, m.rest_length, m.k_l, m.k_b, s0, sh.k_s,
                                     sh.mass, sh.damping, dt, fstop, todo, check_every,
                                     energy[rec:], fres[rec:])
        rec += r
        last_f = fres[rec - 1]
        if not np.isfinite(last_f) or not np.all(np.isfinite(x)):
            raise SimulationError(f"shape relaxation diverged at step {total + steps} (dt = {dt:.3g} s); "
                                  f"set shape.dt below {2 * sh.damping / (4 * m.k_l / m.rest_length**2):.3g} s")
        log.info("shape: step %d, t = %.4g s, E = %.6g N m, max|F| = %.3g N (stop at %.3g N), %.1f s",
                 total + steps, (total + steps) * dt, energy[rec - 1], last_f, fstop,
                 time.perf_counter() - t_start)
        # the kernel checks every check_every steps from its own step 0: a chunk ending early means converged
        if steps < todo:
            total += steps
            return dt, total, energy[:rec], fres[:rec], np.arange(rec) * check_every, True
        total += steps
    return dt, total, energy[:rec], fres[:rec], np.arange(rec) * check_every, False


def _relax_minimize(cfg: Config, x, y, rings, s0):
    from scipy.optimize import minimize

    m, sh = cfg.membrane, cfg.shape
    n = x.shape[0]
    p = mem.MembraneParams(m.rest_length, m.k_l, m.k_b)
    l0, kb = m.rest_length, m.k_b
    hist_e, hist_f = [], []

    def fun(z):
        e, fx, fy = mem.total_energy_forces(z[:n] * l0, z[n:] * l0, rings, p, s0, sh.k_s)
        return e / kb, -np.concatenate([fx, fy]) * (l0 / kb)

    def record(z):
        e, fx, fy = mem.total_energy_forces(z[:n] * l0, z[n:] * l0, rings, p, s0, sh.k_s)
        hist_e.append(e)
        hist_f.append(float(np.hypot(fx, fy).max()))

    z = np.concatenate([x, y]) / l0
    record(z)
    res = minimize(fun, z, jac=True, method="L-BFGS-B", callback=record,
                   options=dict(maxiter=100_000, gtol=1e-12, ftol=1e-15, maxcor=50))
    # BFGS to the force tolerance; it can stop early on a lost line search (precision loss
    # near the minimum, seen with N = 38 nodes), so restart it a few times from where it stopped
    for _ in range(5):
        res = minimize(fun, res.x, jac=True, method="BFGS", callback=record,
                       options=dict(maxiter=100_000, gtol=0.1 * sh.force_tol))
        if hist_f[-1] < force_stop(cfg):
            break
    x[:] = res.x[:n] * l0
    y[:] = res.x[n:] * l0
    record(res.x)
    f = np.array(hist_f)
    return float("nan"), len(hist_e) - 1, np.array(hist_e), f, np.arange(len(hist_e)), bool(f[-1] < force_stop(cfg))


def relax_shape(cfg: Config, method: str | None = None) -> ShapeResult:
    """Relax the swollen circle of ``cfg.membrane`` to its rest shape (Appendix)."""
    method = method or cfg.shape.method
    routes = {"dynamics": _relax_dynamics, "minimize": _relax_minimize}
    if method not in routes:
        raise ValueError(f"unknown shape method {method!r}; allowed: {', '.join(routes)}")
    m = cfg.membrane
    x0, y0 = _initial(cfg)
    x, y = x0.copy(), y0.copy()
    rings = mem.single_ring(m.n_particles)
    s0 = cfg.s0
    log.info("shape: %s route, N = %d, circle %.3g m, s0 = %.5g m^2, k_l = %.3g, k_b = %.3g, k_s = %.3g N m",
             method, m.n_particles, m.diameter, s0, m.k_l, m.k_b, cfg.shape.k_s)
    t0 = time.perf_counter()
    dt, steps, energy, fres, hstep, converged = routes[method](cfg, x, y, rings, s0)
    wall = time.perf_counter() - t0
    if not converged:
        raise SimulationError(f"shape relaxation ({method}) did not reach max|F| < {force_stop(cfg):.3g} N "
                              f"in {steps} steps (last {fres[-1]:.3g} N); raise shape.max_steps or shape.force_tol")
    qx, qy = mem.align_long_axis_y(x, y)
    # start the node numbering at the node closest to the +x axis, keeping CCW order
    k0 = int(np.argmin(np.abs(np.arctan2(qy, qx))))
    qx, qy = np.roll(qx, -k0), np.roll(qy, -k0)
    meas = mem.shape_measures(qx, qy)
    meas["symmetry_error"] = symmetry_error(qx, qy)
    meas["area_error"] = meas["area"] / s0 - 1.0
    log.info("shape: converged in %d %s (%.2f s): h0 = %.4f um, w0 = %.4f um, area = %.5g m^2 (%+.2e of s0), "
             "perimeter = %.4f um", steps, "steps" if method == "dynamics" else "iterations", wall,
             meas["h"] * 1e6, meas["w"] * 1e6, meas["area"], meas["area_error"], meas["perimeter"] * 1e6)
    htime = hstep * dt if method == "dynamics" else np.full(hstep.shape, np.nan)
    return ShapeResult(x=qx, y=qy, x_initial=x0, y_initial=y0, history_step=hstep, history_time=htime,
                       energy=energy, force_residual=fres, method=method, steps=int(steps), dt=dt,
                       wall_time=wall, converged=converged, measures=meas)


def symmetry_error(x, y) -> float:
    """Largest distance (m) from a node of a mirror image (about x = 0 or y = 0) to the polygon.

    Distances are to the polygon's segments, not its nodes, so that a symmetric shape whose
    nodes are not placed symmetrically still scores ~0.
    """
    ax, ay = np.asarray(x, float), np.asarray(y, float)
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    ex, ey = bx - ax, by - ay
    elen2 = ex * ex + ey * ey
    worst = 0.0
    for sx, sy in ((-1.0, 1.0), (1.0, -1.0)):
        px, py = (sx * ax)[:, None], (sy * ay)[:, None]
        t = np.clip(((px - ax) * ex + (py - ay) * ey) / elen2, 0.0, 1.0)
        d = np.hypot(px - (ax + t * ex), py - (ay + t * ey)).min(axis=1)
        worst = max(worst, float(d.max()))
    return worst
