"""The predictor of the MPS step: viscous term, body force, the pressure gradient of step n
and the scene's external force (paper Sec. 2.1, Eq. 7; :meth:`hctsweep.scheme.solver.Simulation.step`).

Explicit (the paper's scheme): ``u* = u + dt (nu lap u + g - grad p^n / rho + F/m)`` with
the Laplacian of Eq. 6 (pair viscosity, direction weights, no-slip wall term).  Implicit (backward Euler):
``(I - dt nu lap) u* = u + dt (g - grad p^n / rho + F/m)``, one SPD solve per component,
whose steady state is ``-nu lap u = g - grad p / rho`` exactly; the wall-distance term goes
straight onto the diagonal.  With the incremental pressure the PPE then solves for
dp = p^{n+1} - p^n; ``numerics.pressure = full`` leaves grad p^n out.
"""

from __future__ import annotations

import numpy as np

from ..state import WALL_KINDS
from ..linalg.viscosity import assemble_viscous, viscous_boundary_rhs

__all__ = ["predictor_pressure_gradient", "predict_velocity", "flow_rate_correction", "advect", "wrap_x"]


def predictor_pressure_gradient(sim, nl, grad_mask):
    """grad p^n / rho with the step's gradient (Eq. 5 or its variants), zero with the full
    (non-incremental) pressure."""
    s = sim.state
    if sim.full_pressure:
        return np.zeros(s.n), np.zeros(s.n)
    gpx, gpy = sim._grad(nl, s.p, grad_mask)
    gpx /= sim.rho
    gpy /= sim.rho
    return gpx, gpy


def predict_velocity(sim, nl, gpx, gpy, dt: float, mobile):
    """``(u*, v*, viscous iterations)`` of Eq. 7 (module docstring) at the positions of ``nl``;
    the hooks add the external force (the membrane springs, Eq. 4) and may take over the
    implicit solve (springs folded into one coupled solve)."""
    s, num = sim.state, sim.cfg.numerics
    nu = sim.nu()
    us, vs = s.u.copy(), s.v.copy()
    visc_it = 0
    g = sim.g
    forces = [f for f in (h.accelerations(sim) for h in sim.hooks) if f is not None]
    if num.viscosity == "implicit":
        wts, wall = sim.viscous_operator(nl)
        A, unk = assemble_viscous(nl, s.kind, sim.re_l, sim.n0_l, sim.lam_l, nu, dt, wall_kinds=WALL_KINDS,
                                  diag_add=dt * sim.coef_l * nu * wall, weights=wts)
        bu, bv = viscous_boundary_rhs(nl, s.kind, s.u, s.v, sim.re_l, sim.n0_l, sim.lam_l, nu, dt,
                                      wall_kinds=WALL_KINDS, weights=wts)
        ru = s.u[unk] + bu + dt * (g - gpx[unk])
        rv = s.v[unk] + bv - dt * gpy[unk]
        for fax, fay in forces:
            ru += dt * fax[unk]
            rv += dt * fay[unk]
        out = None
        for h in sim.hooks:
            if out is None:
                out = h.solve_viscous(sim, A, unk, ru, rv, dt, s.u[unk], s.v[unk])
        if out is None:
            out = sim.visc.solve(A, ru, rv, x0_u=s.u[unk], x0_v=s.v[unk])
        uu, vv, info = out
        us[unk], vs[unk] = uu, vv
        visc_it = info["iterations"]
    else:
        au, av = sim.viscous_acceleration(nl, s.u, s.v)
        for fax, fay in forces:
            au += fax
            av += fay
        us[mobile] += dt * (au[mobile] + g - gpx[mobile])
        vs[mobile] += dt * (av[mobile] - gpy[mobile])
    return us, vs, visc_it


def flow_rate_correction(us, mobile, u0: float, dt: float) -> float:
    """``drive = flow_rate``: the change dg of the body force that makes the mean of ``us``
    over ``mobile`` equal ``u0``; ``us`` takes it in place (applied uniformly, which is
    exact once g has converged, dg -> 0)."""
    dg = (u0 - float(us[mobile].mean())) / dt
    us[mobile] += dt * dg
    return dg


def advect(x, y, u, v, dt: float, move, geo):
    """Predicted positions r* = r + dt u* of the ``move`` particles (new arrays; wrapped
    into the period)."""
    xs, ys = x.copy(), y.copy()
    xs[move] += dt * u[move]
    ys[move] += dt * v[move]
    xs[move] = wrap_x(xs[move], geo)
    return xs, ys


def wrap_x(x, geo):
    """x wrapped into [x_min, x_max) of the periodic channel."""
    return geo.x_min + np.mod(x - geo.x_min, geo.x_max - geo.x_min)
