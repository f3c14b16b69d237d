"""The projection of the MPS step: pressure Poisson equation at r*, velocity and position
correction and the density correction by position (paper
Sec. 2.1, Eqs. 5-6; :meth:`hctsweep.scheme.solver.Simulation.step`, module docstring there).

- :func:`solve_pressure`: the PPE ``lap dp = rho/dt div u*`` plus the density error
  ``-alpha rho/dt² (n* - n0)/n0`` (the mixed source) for the
  increment dp = p^{n+1} - p^n (``numerics.pressure = full``: for p^{n+1}), assembled on the
  r* list, solved by the named PPE solver with warm start and hierarchy reuse.  With
  ``density_correction = position`` the density part is solved for separately (q).
- :func:`correct_velocity`: u^{n+1} = u* - dt/rho grad dp (Eq. 5), r^{n+1} = r* + dt
  (u^{n+1} - u*).
- :func:`correct_density`: the density part moves the particles only, r^{n+1} += -dt²/rho
  grad q, at most ``numerics.density_max_shift`` d0 (:func:`cap_displacement`).
- :func:`equilibrium_pressure`: the pressure that balances the membrane forces at rest.

``numerics.pressure = full`` (Koshizuka & Oka's own, non-incremental form) leaves the
pressure out of the predictor (step 3 of :mod:`hctsweep.scheme.solver`), solves the same PPE for
p^{n+1} itself (step 5, the
previous pressure as the warm start) and corrects with grad p^{n+1} (step 6).  Why it is
there (coarse, Hct 0.49, periodic, corrected divergence; README, Numerics): the incremental
form's pressure increments do not shrink with dt (rms dp 0.048 Pa per step at 2.5 and at
0.625 µs), so its pressure noise grows as dt falls (plasma std 3.5 -> 9 Pa) and dp drifts
(81 -> 65 Pa over dt 2.5 -> 0.31 µs; 82 -> 24 Pa with the plain divergence), while the full
form stays within 7 % (104.5, 97.2, 97.6, 101.0 Pa); and the explicit reference runs only
in the full form (incremental: CFL guard at step 5 854).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..mps import operators as mps
from ..errors import SimulationError
from ..linalg.pressure import SingularPPEError, assemble_ppe
from ..mps.operators import has_neighbour
from ..state import DUMMY, WALL

log = logging.getLogger(__name__)

__all__ = ["ppe_roles", "gradient_mask", "Projection", "solve_pressure", "correct_velocity", "correct_density", "cap_displacement",
           "equilibrium_pressure"]


def ppe_roles(sim, nl) -> np.ndarray:
    """Who takes part in the pressure step: the kinds with the excluded particles as DUMMY.

    Unknowns: the fluid and the wall particles with a fluid neighbour within re (walls far
    from any fluid would form blocks without a boundary condition).  Excluded (zero-flux,
    Neumann-like): dummies, walls without fluid; they carry p = 0 and are left out of
    gradients.  No particle has a prescribed pressure: the channel is periodic, and the
    solve pins the fluid mean (the projection of the constant null space).

    :meth:`Simulation._roles` recomputes them at rebuild steps only.  Between rebuilds the
    particle set is fixed, so the roles change only through walls gaining or losing fluid
    neighbours, which the next rebuild picks up; keeping them fixed keeps the AMG hierarchy
    valid.
    """
    s = sim.state
    near = has_neighbour(nl, s.fluid, sim.re_p)
    kind = s.kind.copy()
    kind[(s.kind == WALL) & ~near] = DUMMY
    return kind


def gradient_mask(kind_ppe) -> np.ndarray:
    """Neighbours of the pressure gradients (predictor and correction): the PPE's particles."""
    return kind_ppe != DUMMY


@dataclass
class Projection:
    """What the correction needs from the pressure solve of a step."""
    A: object  # the PPE matrix (reused by the extra passes)
    unk: np.ndarray  # particle index of each unknown
    kind_ppe: np.ndarray  # kinds with the excluded particles as DUMMY
    grad_mask: np.ndarray  # neighbours of the correction gradient
    dp: np.ndarray  # the pressure increment per particle
    dens: np.ndarray | None  # the density part q per particle (density_correction = position) or None
    info: dict  # solver info (iterations summed over the solves)


def solve_pressure(sim, nl2, us, vs, dt: float, rebuild: bool) -> Projection:
    """Assemble and solve the PPE at r* (module docstring) and update the pressure.

    The excluded particles carry p = 0; the fluid mean is pinned (the projection of the
    constant null space of the periodic channel)."""
    s, cfg = sim.state, sim.cfg
    with sim._phase("ppe_assembly"):
        solve_mask = s.kind != DUMMY
        n_star = mps.number_density(nl2, sim.re_n)
        div = sim._div(nl2, us, vs, solve_mask)
        kind_ppe, grad_mask = sim._roles(nl2, False)
        alpha = sim.relaxation_weight(dt)
        split = sim.density_by_position and alpha > 0.0
        try:
            sys_ = assemble_ppe(nl2, kind_ppe, np.zeros(s.n, bool), sim.re_p, sim.n0_p, sim.lam_p, sim.rho, dt,
                                n_star, div_u=div, alpha=alpha, source="mixed", pin_mean=True, split=split)
        except SingularPPEError as exc:
            raise SimulationError(f"step {s.step}, t = {s.t:.6g} s: {exc}") from None
    with sim._phase("ppe_solve"):
        if rebuild:
            sim.ppe.reset()
            sim._since_rebuild = 0
            sim._force_rebuild = False
        A, b, unk = sys_[:3]
        # (full pressure: the previous pressure is the warm start of the solve)
        x0 = s.p[unk] if sim.full_pressure else None
        dens_a = None
        if split:  # numerics.density_correction = position: the density part on its own
            b_dens = sys_[3]
            # the two solves side by side; q from zero (a warm start from the previous step's
            # q saved 1.6 iterations of 17 but is not in the checkpoint, so a resumed run
            # would differ at 1e-10)
            (dp, info), (q, info_q) = sim.ppe.solve_pair(A, b - b_dens, b_dens, x0=x0,
                                                          rtol2=cfg.numerics.density_rtol)
            info = dict(info, iterations=info["iterations"] + info_q["iterations"])
            dens_a = sim._scatter_ppe(q, unk, solve_mask)
        else:
            dp, info = sim.ppe.solve(A, b, x0=x0)
        sim._since_rebuild += 1
    p_old = s.p.copy()
    dpa = sim._scatter_ppe(dp, unk, solve_mask)
    if sim.full_pressure:
        s.p = dpa
    else:
        s.p += dpa
    s.p[kind_ppe == DUMMY] = 0.0
    return Projection(A, unk, kind_ppe, grad_mask, s.p - p_old, dens_a, info)


def correct_velocity(sim, nl2, pr: Projection, us, vs, xs, ys, dt: float, mobile):
    """u^{n+1} = u* - dt/rho grad dp (full pressure: grad p^{n+1}) on the ``mobile``
    particles, and r^{n+1} = r* + dt (u^{n+1} - u*) (``xs``, ``ys`` in place).  Returns ``(u^{n+1}, v^{n+1})``."""
    s = sim.state
    cu, cv = sim._correction(nl2, s.p if sim.full_pressure else pr.dp, pr.grad_mask, dt)
    un, vn = us.copy(), vs.copy()
    un[mobile] += cu[mobile]
    vn[mobile] += cv[mobile]
    xs[mobile] += dt * (un[mobile] - us[mobile])
    ys[mobile] += dt * (vn[mobile] - vs[mobile])
    return un, vn


def cap_displacement(cu, cv, dt: float, cap: float, mobile) -> bool:
    """Scale the velocity field (``cu``, ``cv``, in place) so that no ``mobile`` particle
    moves more than ``cap`` in ``dt`` (it stays a gradient field); True if it was scaled.
    ``cap = 0``: no limit."""
    big = dt * float(np.sqrt((cu[mobile] ** 2 + cv[mobile] ** 2).max())) if cap > 0.0 and mobile.any() else 0.0
    if big > cap > 0.0:
        cu *= cap / big
        cv *= cap / big
        return True
    return False


def correct_density(sim, nl2, pr: Projection, xs, ys, dt: float, mobile) -> None:
    """``density_correction = position``: r^{n+1} += -dt²/rho grad q (``xs``, ``ys`` in place);
    the density-error part stays out of the velocity and the pressure.  At most
    ``numerics.density_max_shift`` d0 per step: the whole field is scaled (in effect a
    smaller alpha for this step)."""
    if pr.dens is None:
        return
    pr.dens[pr.kind_ppe == DUMMY] = 0.0
    cu, cv = sim._correction(nl2, pr.dens, pr.grad_mask, dt)
    if cap_displacement(cu, cv, dt, sim.cfg.numerics.density_max_shift * sim.d0, mobile):
        sim.counters["density_capped"] += 1
    xs[mobile] += dt * cu[mobile]
    ys[mobile] += dt * cv[mobile]


def equilibrium_pressure(sim) -> None:
    """Set p to the pressure that balances the membrane forces at rest: lap p = rho div(F/m).

    The relaxed shape holds a pressure jump across the membrane (~4 Pa at the paper's
    constants, the Lagrange multiplier of its area); starting from p = 0 the first steps
    expand the RBCs until it has built up (measured: +1 % area in 25 µs at rest).  A few
    defect-correction passes with the PPE operator make the gradient of the step itself
    balance the forces.
    """
    s = sim.state
    nl = sim._build(s.x, s.y)
    ax, ay, _ = sim.membrane.accelerations(s)
    kind_ppe, grad_mask = sim._roles(nl, True)
    mask = s.kind != DUMMY
    fl = s.fluid
    s.p[:] = 0.0
    best, best_res = s.p.copy(), np.inf
    for k in range(sim.cfg.numerics.initial_pressure_iterations + 1):
        gx, gy = sim._grad(nl, s.p, grad_mask)
        rx, ry = ax - gx / sim.rho, ay - gy / sim.rho
        rx[~fl] = 0.0
        ry[~fl] = 0.0
        div = sim._div(nl, rx, ry, mask)
        res = float(np.linalg.norm(div[fl]))
        if not res < best_res:
            # the defect correction stopped converging (seen on strongly disordered
            # particles: it diverged to 4e8 Pa at a 0.3 d0 jitter): keep the best pressure
            log.info("initial pressure: defect correction stopped after %d passes (residual %.3g, best %.3g)",
                     k, res, best_res)
            break
        best, best_res = s.p.copy(), res
        if k == sim.cfg.numerics.initial_pressure_iterations:
            break
        A, b, unk = assemble_ppe(nl, kind_ppe, np.zeros(s.n, bool), sim.re_p, sim.n0_p, sim.lam_p, sim.rho, 1.0,
                                 np.full(s.n, sim.n0_p), div_u=div, alpha=0.0, source="mixed", pin_mean=True)
        dp, _ = sim.ppe.solve(A, b)
        s.p[unk] += dp
        s.p[fl] -= s.p[fl].mean()
    s.p[:] = best
    sim.ppe.reset()
