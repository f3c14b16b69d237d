"""One time step of the semi-implicit MPS method, and the loop around it.

The order of a step (Koshizuka & Oka 1996; paper Sec. 2.1, Eq. 7 without the membrane term
here), readable as a recipe in :meth:`Simulation.step`:

1. time step: dt = min(cfl d0 / max|u|, dt_max [, visc_safety d0²/nu if explicit]);
2. neighbour list at the positions r^n;
3. viscous (and body-force) predictor u* with the pressure gradient of step n: explicit
   ``u + dt (nu lap u - grad p^n / rho)`` (the paper's scheme) or implicit
   ``(I - dt nu lap) u* = u + dt (g - grad p^n / rho)`` (SPD solve); inflow/outflow-buffer
   particles keep their prescribed velocity (inflow profile; outflow: the row profile of
   the last interior columns);
4. predicted positions r* = r + dt u*, a neighbour list there, number density n*;
5. pressure Poisson equation at r* for the increment dp = p^{n+1} - p^n (source: density
   or mixed; the inflow buffer is an unknown, without density source, or, with the Neumann
   inlet of ``numerics.inlet_pressure``, left out), Dirichlet p = 0
   in the outflow buffer; solved by the named PPE solver with warm start and hierarchy
   reuse;
6. correction u^{n+1} = u* - dt/rho grad dp, r^{n+1} = r* + dt (u^{n+1} - u*) (with
   ``numerics.density_correction = position`` the density-error term of the mixed source
   is solved for separately, q, and only moves the particles, r^{n+1} += -dt²/rho grad q:
   p and u do not take it; see ``Simulation.step``); the pressure
   carried to r^{n+1} (channel-scale gradient, open channel only; the inflow buffer takes
   the linear continuation of the interior pressure; see ``Simulation._transport_pressure``);
   particle shifting of the interior plasma and inner fluid away from membranes
   (``numerics.shift``, ``Simulation._shift``); with ``numerics.pressure_passes`` = 2
   (experimental) the divergence left after the correction is solved for once more with
   the same matrix and corrected before the particles move;
7. open boundaries: zone changes, spawning and deletion (batched with hierarchy rebuilds).

``numerics.pressure = full`` (Koshizuka & Oka's own, non-incremental form) leaves the
pressure out of the predictor (step 3), solves the same PPE for p^{n+1} itself (step 5, the
previous pressure as the warm start) and corrects with grad p^{n+1} (step 6).  Why it is
there (coarse, Hct 0.49, periodic, corrected divergence; docs/decisions.md#pressure): the incremental
form's pressure increments do not shrink with dt (rms dp 0.048 Pa per step at 2.5 and at
0.625 µs), so its pressure noise grows as dt falls (plasma std 3.5 -> 9 Pa) and dp drifts
(81 -> 65 Pa over dt 2.5 -> 0.31 µs; 82 -> 24 Pa with the plain divergence), while the full
form stays within 7 % (104.5, 97.2, 97.6, 101.0 Pa); and the explicit reference runs only
in the full form (incremental: CFL guard at step 5 854).

Gradients (steps 3, 6) and the divergence of the mixed source (step 5) follow
``numerics.gradient``: ``corrected`` renormalises Eq. 5 and the divergence by the inverse
moment matrix (exact for linear fields on any particle arrangement,
:mod:`hctsweep.kernels.corrected`); ``difference`` and ``min`` are Eq. 5 as printed and its
minimum-pressure variant, with the plain divergence.  The open channel needs
``corrected``: with the plain operators, lattice rows sliding in shear give a coherent
error (the divergence of plane Poiseuille flow is +-1e-3 u0/d0 everywhere in the channel,
in phase), which the Dirichlet outlet turns into flow-rate swings of +-10-20 % along the
channel (measured at d0 = 0.5 um, t/T0 = 0.4-0.6: flow-rate std 9 % and Δp std 4.6 Pa with
``difference`` or ``min``, 0.7 % and 0.34 Pa with ``corrected``).  With RBCs in the
periodic channel ``corrected`` (even with the min variant next to the membranes) blows up
(measured at Hct 0.10, t/T0 ~0.09-0.13 at d0 = 0.25 and 0.5 um: a fluid particle next to a
membrane accelerates to 25 u0) while ``min`` runs to t/T0 = 1.5 and beyond; so ``auto``
(the default) takes ``corrected`` in the open channel and ``min`` in periodic scenes.

RBC membranes (:mod:`hctsweep.coupling`, only when the state has rings): in step 3 the
membrane particles also get the spring force of Eq. 4 (plus the optional area term) as the
external force of Eq. 7, either explicitly (``numerics.integrator = explicit``, the paper;
adds the ``springs`` time-step limit) or by linearised backward Euler folded into the
implicit viscous solve (``implicit``: one coupled SPD solve instead of the two viscous
ones; in step 6 the membrane particles' share of the correction then goes through the same
spring stiffness).  At step 0 the pressure that balances the membrane forces at rest is
solved for once (``numerics.initial_pressure``).  The membrane guards run with the others.

Drives: ``open`` (inlet velocity u0, outlet p = 0), ``body_force`` (periodic, a constant
acceleration g along x) and ``flow_rate`` (periodic, g chosen every step so that the mean
fluid velocity after the predictor equals u0).

Per-phase wall-clock timers and solver iteration counts are kept in :attr:`Simulation.timers`
and :attr:`Simulation.counters`.
"""

from __future__ import annotations

import logging
import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from . import mps, neighbors
from .neighbors import uidx, uptr
from .boundaries import OpenBoundaries
from .config import Config
from .coupling import MembraneCoupling
from .errors import SimulationError
from .kernels import mps as _mps
from .kernels import corrected as _corr
from .kernels import walls as _walls
from .pressure import PressureSolver, SingularPPEError, assemble_ppe, divergence_rhs, laplacian_coefficient
from .state import DUMMY, INNER, INTERIOR, INFLOW, MEMBRANE, OUTFLOW, WALL, State
from .viscosity import (WALL_KINDS, ViscousSolver, assemble_viscous, explicit_viscous_acceleration, explicit_viscous_dt_limit,
                        viscous_boundary_rhs)

log = logging.getLogger(__name__)

__all__ = ["Simulation", "StepInfo", "resolve_gradient", "resolve_divergence", "resolve_density_correction",
           "resolve_inlet_pressure"]

PHASES = ("neighbours", "membrane", "viscous", "ppe_assembly", "ppe_solve", "rest")


@dataclass
class StepInfo:
    dt: float
    limit: str  # which criterion set dt
    ppe_iterations: int
    visc_iterations: int
    body_force: float  # acceleration along x (m/s²)


def _bool_mask(mask) -> np.ndarray:
    return np.ascontiguousarray(mask, dtype=bool).view(np.uint8)


def corrected_gradient(nl, phi, re, n0, mask) -> tuple[np.ndarray, np.ndarray]:
    """Renormalised Eq. 5 gradient (exact for linear fields; :mod:`hctsweep.kernels.corrected`)."""
    n = nl.ptr.shape[0] - 1
    gx, gy = np.empty(n), np.empty(n)
    _corr.corrected_gradient(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, np.ascontiguousarray(phi, dtype=np.float64),
                             float(re), float(n0), True, _bool_mask(mask), gx, gy)
    return gx, gy


def corrected_divergence(nl, u, v, re, n0, mask) -> np.ndarray:
    """Renormalised MPS divergence (exact for linear fields; :mod:`hctsweep.kernels.corrected`)."""
    n = nl.ptr.shape[0] - 1
    out = np.empty(n)
    _corr.corrected_divergence(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, np.ascontiguousarray(u, dtype=np.float64),
                               np.ascontiguousarray(v, dtype=np.float64), float(re), float(n0), True,
                               _bool_mask(mask), out)
    return out


def _has_neighbour(nl, flags: np.ndarray, re: float) -> np.ndarray:
    """Per particle: does it have a neighbour j with ``flags[j]`` closer than ``re``?
    (numba; the numpy form, a repeat and a bincount over the whole list, cost ~6 ms a step
    in the paper-resolution RBC channel)."""
    out = np.empty(nl.ptr.shape[0] - 1, dtype=np.uint8)
    _mps.has_neighbour(uptr(nl), uidx(nl), nl.r, _bool_mask(flags), float(re), out)
    return out.view(bool)


def resolve_gradient(name: str, open_channel: bool, has_rbc: bool) -> str:
    """``numerics.gradient`` as used: ``auto`` is ``corrected`` in the open channel without
    RBCs and ``min`` otherwise (module docstring)."""
    if name != "auto":
        return name
    return "corrected" if open_channel and not has_rbc else "min"


def resolve_divergence(name: str, open_channel: bool, gradient: str) -> str:
    """``numerics.divergence`` as used: ``auto`` is ``corrected`` in the open channel or with
    the corrected gradient, ``plain`` otherwise."""
    if name != "auto":
        return name
    return "corrected" if open_channel or gradient == "corrected" else "plain"


def resolve_density_correction(name: str, has_rbc: bool, open_channel: bool = False,
                               inlet_profile: str = "poiseuille") -> str:
    """``numerics.density_correction`` as used: ``auto`` is ``position`` in the periodic
    scenes with RBCs and in the open plasma channel with the uniform inlet, ``velocity``
    otherwise — in the other plasma runs and in the open channel with RBCs, where
    ``position`` trips the guards (coarse, Hct 0.49: the area guard at t/T0 = 0.22 with the
    fixed alpha, the CFL guard at 0.68 with tau = 12.5 us, after an RBC left at the outlet;
    docs/decisions.md#density-correction).  The uniform inlet needs ``position``: with
    ``velocity`` (and the Neumann inlet) the flow rate runs away from t/T0 ~ 0.2 (coarse
    plasma channel: Q/Q0 1.02 -> 1.53 between t/T0 0.14 and 0.25, then the CFL guard)."""
    if name != "auto":
        return name
    if open_channel and not has_rbc and inlet_profile == "uniform":
        return "position"
    return "position" if has_rbc and not open_channel else "velocity"


def resolve_inlet_pressure(name: str, inlet_profile: str) -> str:
    """``numerics.inlet_pressure`` as used: ``auto`` is ``neumann`` with the uniform inlet
    profile and ``continuation`` with the Poiseuille one (:meth:`Simulation._ppe_roles`)."""
    if name != "auto":
        return name
    return "neumann" if inlet_profile == "uniform" else "continuation"


#: open channel: the extra projection passes leave out the particles within this many d0
#: of the outlet (x >= L - margin).  There the increments of a second pass pile up on the
#: wall particles next to the Dirichlet outlet (paper resolution, Hct 0.49, step 116:
#: 6 -> 10 Pa over the last 0.5 um of wall, +16 Pa on the fluid in the corner, where one
#: pass has 0.8 -> 0 Pa), and when the particles past x = L join the Dirichlet buffer
#: the corner particles take the jump (the displacement guard, 0.60 d0, at step 119).
#: Without the last 12 d0 the same start runs 500 steps (t/T0 0.17) with the default
#: guard; 40 d0 gives the same flow rates to within 5 % and the same particle loss.
PASS_OUTLET_MARGIN = 12.0


class Simulation:
    """Advance a particle state with the MPS method (module docstring)."""

    def __init__(self, cfg: Config, state: State, geo, *, drive: str = "open", body_force: float = 0.0,
                 rbc_flow=None):
        if drive not in ("open", "body_force", "flow_rate"):
            raise ValueError(f"unknown drive {drive!r}; allowed: open, body_force, flow_rate")
        if (drive == "open") == geo.periodic:
            raise ValueError("drive 'open' needs an open channel, body_force/flow_rate a periodic one")
        self.cfg, self.state, self.geo, self.drive = cfg, state, geo, drive
        self.g = float(body_force)
        d0 = geo.d0
        self.d0 = d0
        self.re_n = cfg.mps.re_density * d0
        self.re_l = cfg.mps.re_laplacian * d0
        self.re_p = cfg.mps.re_pressure * d0
        self.radius = max(self.re_n, self.re_l, self.re_p)
        #: radius of the list at the predicted positions r*: the pressure step (number
        #: density, divergence, PPE, correction, shifting) uses only re_n and re_p
        self.radius_star = max(self.re_n, self.re_p)
        self.n0_n, _ = mps.lattice_constants(cfg.mps.re_density, d0)
        self.n0_l, self.lam_l = mps.lattice_constants(cfg.mps.re_laplacian, d0)
        self.coef_l = laplacian_coefficient(self.n0_l, self.lam_l)
        self.n0_p, self.lam_p = mps.lattice_constants(cfg.mps.re_pressure, d0)
        self.beta_max = 1.0 + 2.0 * cfg.mps.re_laplacian
        self.rho = cfg.fluid.density
        nu_p = cfg.fluid.viscosity / cfg.fluid.density
        self.nu_plasma = nu_p
        self.nu_inner = nu_p * cfg.fluid.inner_viscosity_ratio
        num = cfg.numerics
        # the solver rebuilds its hierarchy when we say so (at topology steps)
        self.ppe = PressureSolver(num.ppe_solver, num.ppe_rtol, amg_reuse=10**9, amg_kind=num.amg_kind)
        self.visc = ViscousSolver(num.visc_rtol)
        #: numerics.inlet_pressure resolved (open channel only; None when periodic)
        self.inlet_pressure = resolve_inlet_pressure(num.inlet_pressure, cfg.fluid.inlet_profile) \
            if drive == "open" else None
        self.inlet_neumann = self.inlet_pressure == "neumann"
        # (Neumann inlet: buffer particles that enter the channel become pressure unknowns)
        self.bounds = (OpenBoundaries.for_geometry(geo, cfg.fluid.inlet_velocity, state, cfg.fluid.inlet_profile,
                                                   entry_changes_unknowns=self.inlet_neumann)
                       if drive == "open" else None)
        self.timers = defaultdict(float)
        self.counters = defaultdict(int)
        self._since_rebuild = 0
        self._force_rebuild = True
        self._role_cache = None
        self._near_cache = None  # (neighbour list, mask) of _near_membrane
        #: particle shifting coefficient (see _shift); numerics.shift
        self.shift_coefficient = float(num.shift)
        #: numerics.pressure = full: the PPE solves for p^{n+1} instead of the increment
        self.full_pressure = num.pressure == "full"
        has_rbc = state.rings is not None and state.rings.n_rings > 0
        #: numerics.density_correction resolved; position: the density term of the mixed
        #: source is solved on its own and moves particles only (not part of p or of u)
        self.density_correction = resolve_density_correction(num.density_correction, has_rbc, drive == "open",
                                                             cfg.fluid.inlet_profile)
        self.density_by_position = self.density_correction == "position"
        #: numerics.pressure_passes: projections per step
        self.pressure_passes = int(num.pressure_passes)
        #: the gradient in use (numerics.gradient; auto: corrected in the open channel, min when periodic)
        self.gradient = resolve_gradient(num.gradient, drive == "open", has_rbc)
        #: the divergence of the mixed PPE source in use (numerics.divergence, resolved)
        self.divergence = resolve_divergence(num.divergence, drive == "open", self.gradient)
        # RBC membranes: spring forces (Eq. 4) as the external force of Eq. 7; None without RBCs
        self.membrane = MembraneCoupling.for_state(cfg, state, geo)
        #: RBC inflow/outflow of the open channel (scenes.rbc_channel.RBCFlow) or None
        self.rbc_flow = rbc_flow
        if rbc_flow is not None and self.membrane is not None:
            self.membrane.area0 = rbc_flow.area_reference()

    # ------------------------------------------------------------------ helpers
    def _build(self, x, y, radius: float | None = None) -> neighbors.NeighborList:
        g = self.geo
        radius = self.radius if radius is None else radius
        if g.periodic:
            return neighbors.build(x, y, radius, periodic_x=True, x_min=g.x_min, x_max=g.x_max)
        return neighbors.build(x, y, radius)

    def _subset(self, nl, x, y, radius: float, max_shift: float) -> neighbors.NeighborList:
        """The list at ``radius`` for ``x``, ``y`` out of the candidates of ``nl`` (built
        at other positions of the same particles, each moved by at most ``max_shift``), or
        a cell list when ``nl`` may lack a pair (:func:`neighbors.subset`)."""
        g = self.geo
        kw = dict(periodic_x=True, x_min=g.x_min, x_max=g.x_max) if g.periodic else {}
        out = neighbors.subset(nl, x, y, radius, max_shift * (1.0 + 1e-9), **kw)
        if out is None:
            self.counters["star_builds"] += 1
            return self._build(x, y, radius)
        return out

    def _wall_extra(self, nl) -> np.ndarray:
        """Per-particle extra viscous wall coefficient (kernels/walls.py: no-slip at the plates)."""
        out = np.empty(self.state.n)
        _walls.wall_extra_diagonal(uptr(nl), uidx(nl), nl.r, self.state.y, self.state.kind, WALL, DUMMY, 0.0,
                                   self.geo.gap, self.re_l, self.beta_max, out)
        return out

    def _ppe_roles(self, nl) -> tuple[np.ndarray, np.ndarray]:
        """Who takes part in the pressure step: (kind with excluded particles as DUMMY, dirichlet mask).

        Unknowns: interior fluid, the inflow buffer, and wall particles with an interior or
        inflow-buffer neighbour within re (walls far from any fluid would form blocks
        without a boundary condition).  The inflow buffer is solved for like the walls
        (its velocity is prescribed and not corrected), so that the first interior columns
        see a consistent Laplacian and gradient stencil, and a particle pushed back across
        x = 0 (the corner of a uniform inlet) still has pressure neighbours; between
        steps its pressure is the continuation of the interior one
        (:meth:`_transport_pressure`).  Dirichlet p = 0: the
        outflow buffer and the walls past x = L next to interior fluid.  Excluded
        (zero-flux, Neumann-like): dummies, walls without fluid; they carry p = 0 and
        are left out of gradients.

        ``numerics.inlet_pressure = neumann`` (auto with the uniform inlet): the inflow
        buffer and the walls next to it alone are excluded as well, so the increment has a
        zero-flux condition at x = 0 — the buffer's velocity is prescribed and never
        corrected, so an increment that continued into it would ask for a flux through
        x = 0 that nothing delivers.  With the uniform inlet, where the buffer's profile
        does not match the interior's, that mismatch is a divergence source on the buffer
        every step, which the continuation carries into a rising inlet pressure and a flow
        rate that runs away (measured, d0 = 0.5 um: Q/Q0 1.10 after 10 steps, 6.0 after 63,
        CFL guard at t/T0 = 0.036; smaller dt fails after as many steps).  The buffer keeps
        its continuation pressure for the predictor's gradient of p^n
        (:meth:`_transport_pressure`); the increment's gradient leaves it out
        (:meth:`_roles`).
        """
        s = self.state
        fluid = s.fluid
        interior = fluid & (s.zone == INTERIOR)
        near = _has_neighbour(nl, interior, self.re_p)
        kind = s.kind.copy()
        wall = s.kind == WALL
        if self.geo.periodic:
            dirichlet = np.zeros(s.n, bool)
            kind[wall & ~near] = DUMMY
            return kind, dirichlet
        inflow = fluid & (s.zone == INFLOW)
        near_any = near | _has_neighbour(nl, inflow, self.re_p)
        out_wall = wall & (s.x >= self.geo.length)
        dirichlet = (fluid & (s.zone == OUTFLOW)) | (out_wall & near)
        if self.inlet_neumann:
            kind[inflow] = DUMMY
            kind[wall & ~near] = DUMMY
        else:
            kind[wall & ~near_any] = DUMMY
        return kind, dirichlet

    def _roles(self, nl, refresh: bool):
        """(kind for the PPE, Dirichlet mask, gradient mask, correction-gradient mask),
        recomputed only at rebuild steps.

        Between rebuilds the particle set and zones are fixed (see boundaries.py), so the
        roles change only through walls gaining or losing fluid neighbours, which the next
        rebuild picks up; keeping them fixed keeps the AMG hierarchy valid (with the Neumann
        inlet a buffer particle entering the channel forces a rebuild).  The gradient
        sees PPE unknowns (the inflow buffer among them) and Dirichlet particles; the
        gradient of the correction the same, except for the inflow buffer with the Neumann
        inlet (the increment's zero flux at x = 0).
        """
        s = self.state
        if refresh or self._role_cache is None or self._role_cache[0].shape[0] != s.n:
            kind_ppe, dirichlet = self._ppe_roles(nl)
            grad = (kind_ppe != DUMMY) | (s.fluid & (s.zone == INFLOW))
            corr = kind_ppe != DUMMY if self.inlet_neumann else grad
            self._role_cache = (kind_ppe, dirichlet, grad, corr)
        return self._role_cache

    def _grad(self, nl, phi, mask) -> tuple[np.ndarray, np.ndarray]:
        """The pressure gradient of ``numerics.gradient`` (corrected, difference or min).

        ``corrected`` with RBCs: particles within re of a membrane particle (and the
        membrane particles) take the minimum-pressure variant instead, whose repulsion keeps
        fluid out of the membranes (the renormalised gradient, like the plain difference,
        lets fluid particles be drawn into a membrane: measured blow-up at 0.39 ms in the
        coarse periodic RBC channel, stable with min).
        """
        kind = self.gradient
        if kind == "corrected":
            gx, gy = corrected_gradient(nl, phi, self.re_n, self.n0_n, mask)
            if self.membrane is not None:
                near = self._near_membrane(nl)
                if near.any():
                    mx, my = mps.gradient(nl, phi, self.re_n, self.n0_n, min_variant=True, mask=mask)
                    gx[near], gy[near] = mx[near], my[near]
            return gx, gy
        return mps.gradient(nl, phi, self.re_n, self.n0_n, min_variant=kind == "min", mask=mask)

    def _scatter_ppe(self, x, unk, mask) -> np.ndarray:
        """A PPE solution on the unknowns as a per-particle array (periodic: zero fluid mean on ``mask``)."""
        out = np.zeros(self.state.n)
        out[unk] = x
        if self.geo.periodic:
            out[mask] -= out[self.state.fluid].mean()
        return out

    def _correction(self, nl, phi, mask, dt) -> tuple[np.ndarray, np.ndarray]:
        """Projection velocity -dt/rho grad phi; implicit springs with the filtered membrane
        correction: the membrane particles' share goes through the spring stiffness."""
        gx, gy = self._grad(nl, phi, mask)
        cu, cv = -dt / self.rho * gx, -dt / self.rho * gy
        mem = self.membrane
        if mem is not None and mem.implicit and self.cfg.numerics.membrane_correction == "filtered":
            mem.filter_correction(cu, cv)  # --- membrane: the springs resist the correction too
        return cu, cv

    def _near_membrane(self, nl) -> np.ndarray:
        """Membrane particles and particles within re of one (computed once per list)."""
        if self._near_cache is not None and self._near_cache[0] is nl:
            return self._near_cache[1]
        mem = self.state.kind == MEMBRANE
        near = _has_neighbour(nl, mem, self.re_n) | mem
        self._near_cache = (nl, near)
        return near

    def _div(self, nl, u, v, mask) -> np.ndarray:
        """Divergence of the PPE source, renormalised together with the gradient."""
        if self.divergence == "corrected":
            return corrected_divergence(nl, u, v, self.re_n, self.n0_n, mask)
        return mps.divergence(nl, u, v, self.re_n, self.n0_n, mask=mask)

    def _shift(self, nl, xs, ys, un, vn, mobile, gpx, gpy, dt):
        """Particle shifting of the particles ``mobile`` (``shift_coefficient`` beta).

        dr_i = -beta C d0^2 grad n_i / n0, |dr_i| <= 0.2 d0, with C = max|u| dt / d0 the
        Courant number of the step (so the shift per unit time does not depend on dt; Lind et
        al. 2012 scale it the same way) and grad n_i the gradient of the
        number density (walls and dummies complete the stencil at the plates, so a perfect
        lattice is not moved); velocity and pressure are carried to the shifted position
        to first order (renormalised velocity gradient, the pressure gradient of the
        predictor).  Without it the scheme has no resistance to particle pairing: the
        renormalised (and the plain difference) gradient of two particles at the same
        pressure is zero whatever their distance, and the mixed source's density term
        (alpha = 0.01) is far too weak; a periodic channel started from a lattice jittered
        by 0.03 d0 clusters to 0.1 d0 pair distances and blows up within ~400 steps at
        d0 = 0.5 um, and in the open channel the particles entering near the walls do the
        same after t/T0 ~ 0.5.  beta C = 0.02 per step (beta = 0.1 at the default Courant
        number 0.2) keeps the jittered channel ordered (nearest neighbour >= 0.97 d0) at no
        cost in accuracy.
        """
        s = self.state
        fl = s.fluid
        umax = max(float(np.sqrt(un[fl] ** 2 + vn[fl] ** 2).max()) if fl.any() else 0.0,
                   self.cfg.fluid.inlet_velocity)
        courant = min(umax * dt / self.d0, 1.0)
        sx, sy = np.empty(s.n), np.empty(s.n)
        _corr.shift_displacement(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, self.re_n,
                                 self.shift_coefficient * courant * self.d0**2 / self.n0_n, 0.2 * self.d0,
                                 _bool_mask(mobile), sx, sy)
        vm = s.kind != DUMMY
        gux, guy = corrected_gradient(nl, un, self.re_n, self.n0_n, vm)
        gvx, gvy = corrected_gradient(nl, vn, self.re_n, self.n0_n, vm)
        un = un + gux * sx + guy * sy
        vn = vn + gvx * sx + gvy * sy
        s.p += self.rho * (gpx * sx + gpy * sy)
        return xs + sx, ys + sy, un, vn

    def _transport_pressure(self, xs) -> None:
        """Move the channel-scale pressure gradient with the particles (open channel only).

        The pressure is carried by the particles: p_i^n is the pressure at r_i^n, and the
        next predictor needs it at r_i^{n+1}.  For the part of the pressure field that is
        fixed in space (the channel's pressure drop) the incremental PPE would have to
        produce dp = u.grad p dt every step of a steady flow, a standing source that piles
        up against the Dirichlet outlet (p jumps there, the last columns accelerate and
        detach).  Here that part is transported explicitly: p_i += G(x_i) (x_i^{n+1} - x_i^n)
        with G the x-gradient of the interior pressure averaged over slabs of width D.
        The gradient is taken at the channel scale on purpose: a particle-scale
        (central-difference) gradient makes this a forward-Euler/central advection of every
        pressure ripple, which is unconditionally unstable at wavelength 4 d0 (measured at
        d0 = 0.25 um: a row-buckling packet seeded at the inlet grows ~x10 per 300 steps
        while it travels with the centreline flow); ripples that move with the fluid should
        not be transported anyway.
        """
        if self.bounds is None:
            return
        s, g = self.state, self.geo
        inner = s.fluid & (s.zone == INTERIOR) & (s.x >= 0.0) & (s.x < g.length)
        width = g.gap
        nb = max(2, int(round(g.length / width)))
        width = g.length / nb
        b = np.clip((s.x[inner] / width).astype(np.int64), 0, nb - 1)
        cnt = np.bincount(b, minlength=nb)
        ok = cnt > 0
        if ok.sum() < 2:
            return
        pm = np.bincount(b, s.p[inner], nb)[ok] / cnt[ok]
        xc = ((np.arange(nb) + 0.5) * width)[ok]
        gx = np.gradient(pm, xc)
        move = s.fluid & (s.zone == INTERIOR)
        s.p[move] += np.interp(s.x[move], xc, gx) * (xs - s.x)[move]
        # the inflow buffer takes the linear continuation of the first slab's pressure: its
        # particles are not corrected, so a pressure they carried (transported with the
        # local gradient, or not at all) would drift away from the interior's (measured at
        # d0 = 0.5 um: the slow near-wall buffer rows, ~400 steps in the buffer, drift by
        # -9 ... +13 Pa until the entering fluid breaks up at the walls at t/T0 = 1.3;
        # untransported, the whole channel's flow rate drifts by 2 %).  Its PPE increment is
        # still used in the correction step, where it keeps the Laplacian and the gradient of
        # the first interior columns consistent.
        buf = s.fluid & (s.zone == INFLOW)
        s.p[buf] = pm[0] + gx[0] * (xs[buf] - xc[0])

    def nu(self) -> np.ndarray:
        s = self.state
        return np.where(s.rbc >= 0, self.nu_inner, self.nu_plasma)

    def choose_dt(self) -> tuple[float, str]:
        s = self.state
        fl = s.fluid
        umax = float(np.sqrt(s.u[fl] ** 2 + s.v[fl] ** 2).max()) if fl.any() else 0.0
        umax = max(umax, self.cfg.fluid.inlet_velocity)
        num = self.cfg.numerics
        cands = {"cfl": num.cfl * self.d0 / umax, "dt_max": num.dt_max}
        if num.viscosity == "explicit":
            cands["viscous"] = explicit_viscous_dt_limit(max(self.nu_plasma, self.nu_inner), self.d0,
                                                         num.visc_safety)
        if self.membrane is not None:
            cands.update(self.membrane.dt_limits())
        limit = min(cands, key=cands.get)
        if cands[limit] < num.guard_dt_min:
            s = self.state
            raise SimulationError(f"step {s.step}, t = {s.t:.6g} s: time step collapsed to {cands[limit]:.3g} s "
                                  f"({limit}; max |u| = {umax:.3g} m/s) below numerics.guard_dt_min = "
                                  f"{num.guard_dt_min:g} s")
        return cands[limit], limit

    def equilibrium_pressure(self) -> None:
        """Set p to the pressure that balances the membrane forces at rest: lap p = rho div(F/m).

        The relaxed shape holds a pressure jump across the membrane (~4 Pa at the paper's
        constants, the Lagrange multiplier of its area); starting from p = 0 the first steps
        expand the RBCs until it has built up (measured: +1 % area in 25 µs at rest).  A few
        defect-correction passes with the PPE operator make the gradient of the step itself
        balance the forces.
        """
        s = self.state
        nl = self._build(s.x, s.y)
        ax, ay, _ = self.membrane.accelerations(s)
        kind_ppe, dirichlet, grad_mask = self._roles(nl, True)[:3]
        mask = s.kind != DUMMY
        fl = s.fluid
        s.p[:] = 0.0
        best, best_res = s.p.copy(), np.inf
        for k in range(self.cfg.numerics.initial_pressure_iterations + 1):
            gx, gy = self._grad(nl, s.p, grad_mask)
            rx, ry = ax - gx / self.rho, ay - gy / self.rho
            rx[~fl] = 0.0
            ry[~fl] = 0.0
            div = self._div(nl, rx, ry, mask)
            res = float(np.linalg.norm(div[fl]))
            if not res < best_res:
                # the defect correction stopped converging (seen on strongly disordered
                # particles: it diverged to 4e8 Pa at a 0.3 d0 jitter): keep the best pressure
                log.info("initial pressure: defect correction stopped after %d passes (residual %.3g, best %.3g)",
                         k, res, best_res)
                break
            best, best_res = s.p.copy(), res
            if k == self.cfg.numerics.initial_pressure_iterations:
                break
            A, b, unk = assemble_ppe(nl, kind_ppe, dirichlet, self.re_p, self.n0_p, self.lam_p, self.rho, 1.0,
                                     np.full(s.n, self.n0_p), div_u=div, alpha=0.0, source="mixed",
                                     pin_mean=self.geo.periodic)
            dp, _ = self.ppe.solve(A, b)
            s.p[unk] += dp
            s.p[fl] -= s.p[fl].mean()
        s.p[:] = best
        self.ppe.reset()

    # --------------------------------------------------------------------- step
    def step(self, dt: float | None = None, limit: str = "given") -> StepInfo:
        s, cfg, T = self.state, self.cfg, self.timers
        t0 = time.perf_counter()
        if s.step == 0 or self._force_rebuild:
            self.check_finite()
        self.fade_springs()
        if s.step == 0 and self.membrane is not None and cfg.numerics.initial_pressure == "equilibrium" \
                and not s.p.any():
            self.equilibrium_pressure()
        if dt is None:
            dt, limit = self.choose_dt()
        rebuild = self._force_rebuild or self._since_rebuild >= cfg.numerics.amg_reuse
        if self.bounds is not None:
            self.bounds.impose_inflow(s)
            self.bounds.impose_outflow(s)
        fluid = s.fluid
        mobile = fluid & (s.zone == INTERIOR)
        prescribed = fluid & (s.zone != INTERIOR)
        t1 = time.perf_counter()
        T["rest"] += t1 - t0

        # 2. neighbours at r^n
        nl = self._build(s.x, s.y)
        t2 = time.perf_counter()
        T["neighbours"] += t2 - t1

        # 3. predictor: viscous term, body force and the pressure gradient of step n
        #    (incremental pressure correction: the PPE then solves for dp = p^{n+1} - p^n,
        #    so that a steady state satisfies nu L u = grad p / rho - g exactly)
        solve_mask = s.kind != DUMMY
        grad_mask = self._roles(nl, rebuild)[2]  # (also refreshes the role cache at rebuilds)
        if self.full_pressure:  # non-incremental: no pressure in the predictor
            gpx, gpy = np.zeros(s.n), np.zeros(s.n)
        else:
            gpx, gpy = self._grad(nl, s.p, grad_mask)
            gpx /= self.rho
            gpy /= self.rho
        nu = self.nu()
        us, vs = s.u.copy(), s.v.copy()
        visc_it = 0
        g = self.g if self.drive != "open" else 0.0
        # --- membrane: spring accelerations F_i/m_i at r^n (Eq. 7), zero off the membranes
        mem = self.membrane
        if mem is not None:
            tm = time.perf_counter()
            fax, fay, _ = mem.accelerations(s)
            T["membrane"] += time.perf_counter() - tm
        # ---
        if cfg.numerics.viscosity == "implicit":
            # backward Euler with the body force on the right-hand side:
            # (I - dt nu L) u* = u + dt g, whose steady state is -nu L u = g exactly
            # the wall-distance term goes straight onto the diagonal (no second sparse matrix)
            A, unk = assemble_viscous(nl, s.kind, self.re_l, self.n0_l, self.lam_l, nu, dt, wall_kinds=WALL_KINDS,
                                      prescribed=prescribed, diag_add=dt * self.coef_l * nu * self._wall_extra(nl))
            bu, bv = viscous_boundary_rhs(nl, s.kind, s.u, s.v, self.re_l, self.n0_l, self.lam_l, nu, dt,
                                          wall_kinds=WALL_KINDS, prescribed=prescribed)
            ru = s.u[unk] + bu + dt * (g - gpx[unk])
            rv = s.v[unk] + bv - dt * gpy[unk]
            if mem is not None:  # --- membrane: F(r^n)/m on the right-hand side ...
                ru += dt * fax[unk]
                rv += dt * fay[unk]
            if mem is not None and mem.implicit:  # ... and dt²/m K in the matrix (coupled solve)
                uu, vv, info = mem.solve_coupled(A, unk, ru, rv, dt, x0_u=s.u[unk], x0_v=s.v[unk])
                self.counters["coupled_solves"] += 1
            else:
                uu, vv, info = self.visc.solve(A, ru, rv, x0_u=s.u[unk], x0_v=s.v[unk])
            us[unk], vs[unk] = uu, vv
            visc_it = info["iterations"]
        else:
            au, av = np.zeros(s.n), np.zeros(s.n)
            explicit_viscous_acceleration(nl, s.kind, s.u, s.v, self.re_l, self.n0_l, self.lam_l, nu, au, av,
                                          wall_kinds=WALL_KINDS)
            extra = self.coef_l * nu * self._wall_extra(nl)
            au -= extra * s.u
            av -= extra * s.v
            if mem is not None:  # --- membrane: explicit spring force (the paper's scheme)
                au += fax
                av += fay
            us[mobile] += dt * (au[mobile] + g - gpx[mobile])
            vs[mobile] += dt * (av[mobile] - gpy[mobile])
        if self.drive == "flow_rate":
            # fixed flow rate: correct g by the deficit of the mean velocity; the correction
            # is applied uniformly, which is exact once g has converged (dg -> 0)
            dg = (cfg.fluid.inlet_velocity - float(us[mobile].mean())) / dt
            us[mobile] += dt * dg
            self.g += dg
        if not (np.isfinite(us[fluid]).all() and np.isfinite(vs[fluid]).all()):
            i = int(np.flatnonzero(fluid & ~(np.isfinite(us) & np.isfinite(vs)))[0])
            raise SimulationError(f"step {s.step}, t = {s.t:.6g} s: non-finite predicted velocity at particle {i} "
                                  f"(kind {s.kind[i]}) after the viscous/spring solve (max |p| = "
                                  f"{np.abs(s.p).max():.3g} Pa)")
        t3 = time.perf_counter()
        T["viscous"] += t3 - t2

        # 4. predicted positions and number density
        move = fluid
        xs, ys = s.x.copy(), s.y.copy()
        xs[move] += dt * us[move]
        ys[move] += dt * vs[move]
        if self.geo.periodic:
            xs[move] = self.geo.x_min + np.mod(xs[move] - self.geo.x_min, self.geo.x_max - self.geo.x_min)
        t4 = time.perf_counter()
        T["rest"] += t4 - t3
        # the pairs at r*: a list of its own at the pressure step's radius max(re_n, re_p),
        # not the r^n list moved (that holds the viscous radius re_l: measured at the
        # paper's resolution, Hct 0.49 channel, 28 entries a row against 12, so every
        # operator of the pressure step read 2.3x the entries and branched on r < re)
        # It is taken out of the r^n list's candidates whenever no particle moved far enough
        # to bring in a pair that list lacks (2 x the largest move below re_l - r* = 1.0 d0;
        # at CFL 0.2 about 0.4 d0), else built (counter star_builds). Measured on a late
        # Hct 0.49 channel state: the neighbour phase 20.7 / 18.2 -> 16.4 / 14.9 ms a step.
        shift = dt * float(np.sqrt((us[move] ** 2 + vs[move] ** 2).max())) if move.any() else 0.0
        nl2 = self._subset(nl, xs, ys, self.radius_star, shift)
        self.counters["pair_rows"] += nl.n
        self.counters["pairs_n"] += nl.nnz
        self.counters["pairs_star"] += nl2.nnz
        t5 = time.perf_counter()
        T["neighbours"] += t5 - t4

        # 5. pressure Poisson equation for the increment dp
        n_star = mps.number_density(nl2, self.re_n)
        div = None
        if cfg.numerics.ppe_source == "mixed":
            div = self._div(nl2, us, vs, solve_mask)
        kind_ppe, dirichlet, _ = self._roles(nl2, False)[:3]
        periodic = self.geo.periodic
        alpha = self.relaxation_weight(dt)
        split = self.density_by_position and div is not None and alpha > 0.0
        if self.bounds is not None:
            # no density-error source in the inflow buffer: its upstream end lacks neighbours
            # (n* < n0 there by construction), and its particles are not moved by the correction
            n_star = n_star.copy()
            n_star[fluid & (s.zone == INFLOW)] = self.n0_n
            if split:
                # position form: the error about its mean over the fluid unknowns, as the
                # periodic scenes have it (the projection of pin_mean). The disordered
                # fluid's mean number density is not the lattice's n0; about n0 itself the
                # open channel would move that offset through the outlet at every step
                # (measured, coarse, Hct 0.49, tau 12.5 us: a density-part displacement
                # growing from the inlet to -0.066 d0 per step at the outlet; -0.029 d0
                # about the mean)
                cand = fluid & (s.zone == INTERIOR) & (kind_ppe != DUMMY) & ~dirichlet
                if cand.any():
                    n_star[cand] -= float(n_star[cand].mean()) - self.n0_n
        try:
            sys_ = assemble_ppe(nl2, kind_ppe, dirichlet, self.re_p, self.n0_p, self.lam_p, self.rho, dt,
                                n_star, div_u=div, alpha=alpha, source=cfg.numerics.ppe_source,
                                pin_mean=periodic, split=split)
        except SingularPPEError as exc:
            raise SimulationError(f"step {s.step}, t = {s.t:.6g} s: {exc}") from None
        t6 = time.perf_counter()
        T["ppe_assembly"] += t6 - t5
        if rebuild:
            self.ppe.reset()
            self._since_rebuild = 0
            self._force_rebuild = False
        A, b, unk = sys_[:3]
        if split:  # numerics.density_correction = position: the density part on its own
            b_dens = sys_[3]
            b = b - b_dens
        # (full pressure: the previous pressure is the warm start of the solve)
        dp, info = self.ppe.solve(A, b, x0=s.p[unk] if self.full_pressure else None)
        dens_a = None
        if split:
            # (from zero: a warm start from the previous step's q saved 1.6 iterations of
            # 17 but is not in the checkpoint, so a resumed run would differ at 1e-10)
            q, info_q = self.ppe.solve(A, b_dens, x0=None, rtol=cfg.numerics.density_rtol)
            info = dict(info, iterations=info["iterations"] + info_q["iterations"])
            dens_a = self._scatter_ppe(q, unk, solve_mask)
        self._since_rebuild += 1
        t7 = time.perf_counter()
        T["ppe_solve"] += t7 - t6
        p_old = s.p.copy()
        dpa = self._scatter_ppe(dp, unk, solve_mask)
        if self.full_pressure:
            s.p = dpa
        else:
            s.p += dpa
        inactive = kind_ppe == DUMMY
        s.p[dirichlet | inactive] = 0.0
        if self.inlet_neumann:  # not in the solve: the buffer keeps its pressure (no increment)
            buf = fluid & (s.zone == INFLOW)
            s.p[buf] = p_old[buf]
        dpa = s.p - p_old
        solve_mask = self._roles(nl2, False)[3]

        # 6. correction with the increment (full pressure: with the new pressure)
        cu, cv = self._correction(nl2, s.p if self.full_pressure else dpa, solve_mask, dt)
        un, vn = us.copy(), vs.copy()
        un[mobile] += cu[mobile]
        vn[mobile] += cv[mobile]
        tp = time.perf_counter()
        in_ppe = s.kind != DUMMY  # (the first pass's divergence mask)
        for _ in range(self.pressure_passes - 1):
            # numerics.pressure_passes: the divergence the correction left (the approximate
            # projection), solved for with the same matrix and corrected once more; the
            # increment joins the pressure (at r*, as the first pass)
            div2 = self._div(nl2, un, vn, in_ppe)
            if self.bounds is not None:  # not next to the outlet (see PASS_OUTLET_MARGIN)
                div2[s.x >= self.geo.length - PASS_OUTLET_MARGIN * self.d0] = 0.0
            b2 = divergence_rhs(kind_ppe, dirichlet, self.rho, dt, div2, pin_mean=periodic)
            dp2, info2 = self.ppe.solve(A, b2, x0=None, rtol=max(cfg.numerics.pass_rtol, cfg.numerics.ppe_rtol))
            d2a = self._scatter_ppe(dp2, unk, in_ppe)
            d2a[dirichlet | inactive] = 0.0
            if self.inlet_neumann:
                d2a[fluid & (s.zone == INFLOW)] = 0.0
            s.p += d2a
            cu, cv = self._correction(nl2, d2a, solve_mask, dt)
            un[mobile] += cu[mobile]
            vn[mobile] += cv[mobile]
            info = dict(info, iterations=info["iterations"] + info2["iterations"])
            self.counters["extra_passes"] += 1
        if self.pressure_passes > 1:  # (timed as the pressure solve)
            tp = time.perf_counter() - tp
            T["ppe_solve"] += tp
            t7 += tp
        xs[mobile] += dt * (un[mobile] - us[mobile])
        ys[mobile] += dt * (vn[mobile] - vs[mobile])
        if dens_a is not None:
            # the density-error part moves the particles (r += -dt²/rho grad q) and stays out
            # of the velocity and the pressure
            dens_a[dirichlet | inactive] = 0.0
            cu, cv = self._correction(nl2, dens_a, solve_mask, dt)
            # at most numerics.density_max_shift d0 per step: the whole field is scaled (it
            # stays a gradient field; in effect a smaller alpha for this step). In the open
            # channel a density error spread along the channel is moved through the outlet,
            # a displacement of order alpha * error * L (coarse, Hct 0.49, first step: 1.6 d0)
            cap = cfg.numerics.density_max_shift * self.d0
            big = dt * float(np.sqrt((cu[mobile] ** 2 + cv[mobile] ** 2).max())) if cap > 0.0 and mobile.any() else 0.0
            if big > cap > 0.0:
                cu *= cap / big
                cv *= cap / big
                self.counters["density_capped"] += 1
            xs[mobile] += dt * cu[mobile]
            ys[mobile] += dt * cv[mobile]
        self._transport_pressure(xs)
        if self.shift_coefficient > 0:
            shifted = mobile & (s.kind <= INNER)
            if self.membrane is not None:
                shifted &= ~self._near_membrane(nl2)
            xs, ys, un, vn = self._shift(nl2, xs, ys, un, vn, shifted, gpx, gpy, dt)
        if periodic:
            xs[mobile] = self.geo.x_min + np.mod(xs[mobile] - self.geo.x_min, self.geo.x_max - self.geo.x_min)
        s.x, s.y, s.u, s.v = xs, ys, un, vn
        s.t += dt
        s.step += 1

        # 7. open boundaries (topology changes only together with a hierarchy rebuild)
        if self.bounds is not None:
            _, _, changed = self.bounds.update(s, dt, topology=self._since_rebuild >= cfg.numerics.amg_reuse)
            if changed:
                self._force_rebuild = True
        if self.rbc_flow is not None and self.rbc_flow.update(cfg, s, self.geo):
            self._force_rebuild = True
        if s.rings is not (None if self.membrane is None else self.membrane.rings):
            self.sync_membrane()
        self.check_guards(dt)
        self.counters["steps"] += 1
        self.counters["ppe_iterations"] += info["iterations"]
        self.counters["visc_iterations"] += visc_it
        self.counters["ppe_rebuilds"] += int(info["rebuilt"])
        self.counters["fluid_particle_steps"] += int(fluid.sum())
        T["rest"] += time.perf_counter() - t7
        return StepInfo(dt, limit, info["iterations"], visc_it, self.g)

    def fade_springs(self) -> None:
        """Set the membrane's per-ring spring factor from the channel scene's removal fade
        (:meth:`hctsweep.scenes.rbc_channel.RBCFlow.stiffness_scale`; None elsewhere)."""
        if self.rbc_flow is not None and self.membrane is not None:
            self.membrane.scale = self.rbc_flow.stiffness_scale(self.state)

    def relaxation_weight(self, dt: float) -> float:
        """Weight alpha of the density error in the mixed PPE source at this step:
        ``min(1, dt / mps.relaxation_time)`` when the density part moves the particles and a
        relaxation time is set (one physical time scale tau at every dt), else the fixed
        ``mps.relaxation`` (tau = dt / alpha)."""
        mps_ = self.cfg.mps
        if self.density_by_position and mps_.relaxation_time > 0.0:
            return min(1.0, dt / mps_.relaxation_time)
        return mps_.relaxation

    def sync_membrane(self) -> None:
        """Follow a change of the state's rings (particles renumbered by the open boundaries,
        RBCs inserted or removed by ``rbc_flow``): rebuild the membrane coupling when the
        number of rings changed, keeping every RBC's area reference."""
        s = self.state
        self._near_cache = None
        self._role_cache = None
        self._force_rebuild = True
        if s.rings is None or s.n_rbc == 0:
            self.membrane = None
            return
        if self.membrane is None or self.membrane.rings.n_rings != s.n_rbc:
            self.membrane = MembraneCoupling(self.cfg, s, self.geo)
        else:
            self.membrane.rings = s.rings
        if self.rbc_flow is not None:
            # per ring, in ring order (an RBC leaving and one entering at the same step keep
            # the count but shift the rings)
            self.membrane.area0 = self.rbc_flow.area_reference()

    # -------------------------------------------------------------- checkpoints
    #: the per-role arrays of the PPE role cache (:meth:`_roles`), in order
    _ROLE_NAMES = ("kind_ppe", "dirichlet", "grad", "corr")

    def export_state(self) -> tuple[dict, dict]:
        """Everything the next steps depend on, as ``(scalars, arrays)``: JSON-able scalars
        and name -> ndarray, for checkpoints (:meth:`import_state` restores them).

        Besides the particle state: the driving acceleration, counters and timers, the
        hierarchy's age and the matrix it was built from (the pressure solver's state), the
        pending rebuild flag, the PPE roles of the last rebuild, the membranes' area
        references and area gradient (the explicit springs' time-step limit reads it before
        the step recomputes it), the open boundaries' inflow fronts and the RBC flow's
        bookkeeping.  The warm starts of the solves are the state's u, v and p.
        """
        s = self.state
        scal = dict(t=s.t, step=int(s.step), n_spawned=int(s.n_spawned), n_removed=int(s.n_removed), g=self.g,
                    counters=dict(self.counters), timers=dict(self.timers), since_rebuild=int(self._since_rebuild),
                    force_rebuild=bool(self._force_rebuild), rings=s.rings is not None,
                    roles=self._role_cache is not None, membrane=self.membrane is not None)
        arr = {f"state.{k}": getattr(s, k) for k in State.ARRAYS}
        if s.rings is not None:
            arr["state.rings_idx"], arr["state.rings_ptr"] = s.rings.idx, s.rings.ptr
        if self._role_cache is not None:
            arr.update({f"roles.{k}": v for k, v in zip(self._ROLE_NAMES, self._role_cache)})
        arr.update({f"ppe.{k}": v for k, v in self.ppe.export_state().items()})
        if self.membrane is not None:
            arr["membrane.area0"] = self.membrane.area0
            arr["membrane.gvec"] = self.membrane._gvec
        if self.bounds is not None:
            arr["bounds.x_front"] = self.bounds.x_front
        if self.rbc_flow is not None:
            fs, fa = self.rbc_flow.export_state()
            scal["rbc_flow"] = fs
            arr.update({f"rbc_flow.{k}": v for k, v in fa.items()})
        return scal, {k: np.asarray(v) for k, v in arr.items()}

    def import_state(self, scal: dict, arr: dict) -> None:
        """Restore what :meth:`export_state` gave, on a simulation built from the same
        config and scene: the next step is the one the exporting run took."""
        from .membrane import Rings

        s = self.state
        for k in State.ARRAYS:
            setattr(s, k, np.array(arr[f"state.{k}"]))
        s.t, s.step, s.n_spawned, s.n_removed = float(scal["t"]), int(scal["step"]), int(scal["n_spawned"]), \
            int(scal["n_removed"])
        s.rings = Rings(np.array(arr["state.rings_idx"]), np.array(arr["state.rings_ptr"])) if scal["rings"] else None
        self.g = float(scal["g"])
        self.counters.clear()
        self.counters.update(scal["counters"])
        self.timers.clear()
        self.timers.update(scal["timers"])
        if self.bounds is not None:
            self.bounds.x_front = np.array(arr["bounds.x_front"])
        if self.rbc_flow is not None:
            pre = "rbc_flow."
            self.rbc_flow.import_state(scal["rbc_flow"], {k[len(pre):]: v for k, v in arr.items()
                                                         if k.startswith(pre)})
        self.sync_membrane()  # (new rings; resets the caches and flags restored below)
        if self.membrane is not None:
            self.membrane.area0 = np.array(arr["membrane.area0"])
            gvec = arr.get("membrane.gvec")
            if gvec is not None and gvec.shape == self.membrane._gvec.shape:
                self.membrane._gvec = np.array(gvec)
        self._role_cache = tuple(np.array(arr[f"roles.{k}"]) for k in self._ROLE_NAMES) if scal["roles"] else None
        pre = "ppe."
        self.ppe.import_state({k[len(pre):]: v for k, v in arr.items() if k.startswith(pre)})
        self._since_rebuild = int(scal["since_rebuild"])
        self._force_rebuild = bool(scal["force_rebuild"])

    # ------------------------------------------------------------------- guards
    def check_finite(self) -> None:
        s = self.state
        where = f"step {s.step}, t = {s.t:.6g} s"
        for name in ("x", "y", "u", "v", "p"):
            a = getattr(s, name)
            bad = ~np.isfinite(a)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise SimulationError(f"{where}: non-finite {name} at particle {i} (kind {s.kind[i]}); "
                                      "try a smaller numerics.cfl or dt_max")

    def check_guards(self, dt: float) -> None:
        """Cheap per-step checks; each failure names the step, time, check and particle."""
        s = self.state
        fl = s.fluid
        where = f"step {s.step}, t = {s.t:.6g} s"
        self.check_finite()
        if self.membrane is not None:  # strain, bending angle, area drift (coupling.py)
            self.fade_springs()  # (positions moved, rings may have changed)
            self.membrane.check(s, where)
        speed = np.sqrt(s.u[fl] ** 2 + s.v[fl] ** 2)
        i = int(np.argmax(speed)) if speed.size else 0
        if speed.size and speed[i] * dt > self.cfg.numerics.guard_cfl * self.d0:
            j = int(np.flatnonzero(fl)[i])
            hint = ""
            if self.bounds is not None and self.bounds.profile == "uniform" and s.x[j] < self.geo.gap:
                hint = ("; at the uniform inlet's corner: numerics.cfl = 0.1 runs at d0 = 0.25 um "
                        "(docs/decisions.md#inlet-profile)")
            raise SimulationError(f"{where}: CFL exceeded, particle {j} moved {speed[i] * dt / self.d0:.2f} d0 "
                                  f"in one step (|u| = {speed[i]:.3g} m/s at x = {s.x[j]:.4g}, y = {s.y[j]:.4g} m)"
                                  + hint)
        out = fl & ((s.y < -0.5 * self.d0) | (s.y > self.geo.gap + 0.5 * self.d0))
        if out.any():
            j = int(np.flatnonzero(out)[0])
            raise SimulationError(f"{where}: fluid particle {j} crossed a wall (x = {s.x[j]:.4g}, y = {s.y[j]:.4g} m)")

    # ------------------------------------------------------------- diagnostics
    def fluid_accelerations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Pressure and viscous terms of the discrete NS equation at the current state (m/s²).

        ``(apx, apy, avx, avy)`` per particle: ``-grad p / rho`` with the solver's gradient
        (``numerics.gradient`` as resolved, the roles of the pressure step) and
        ``nu lap u`` with the viscous operator of the step (pair viscosity, no-slip wall
        term), both on the positions and velocities now.  Times m_i = rho d0² they are the
        fluid force on a particle (Eq. 8's pressure and viscous parts).  Costs one neighbour
        build; called at output times only.
        """
        s = self.state
        nl = self._build(s.x, s.y)
        kind_ppe, _ = self._ppe_roles(nl)  # not cached: a diagnostic must not change the run
        gx, gy = self._grad(nl, s.p, (kind_ppe != DUMMY) | (s.fluid & (s.zone == INFLOW)))
        au, av = np.zeros(s.n), np.zeros(s.n)
        explicit_viscous_acceleration(nl, s.kind, s.u, s.v, self.re_l, self.n0_l, self.lam_l, self.nu(), au, av,
                                      wall_kinds=WALL_KINDS)
        extra = self.coef_l * self.nu() * self._wall_extra(nl)
        au -= extra * s.u
        av -= extra * s.v
        return -gx / self.rho, -gy / self.rho, au, av

    # ------------------------------------------------------------------ summary
    def timing_table(self) -> dict:
        n = max(self.counters["steps"], 1)
        return {k: 1e3 * self.timers[k] / n for k in PHASES}
