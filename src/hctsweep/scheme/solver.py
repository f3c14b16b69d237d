"""One time step of the semi-implicit MPS method, and the loop around it.

The order of a step (Koshizuka & Oka 1996; paper Sec. 2.1, Eq. 7 without the membrane term
here), readable as a recipe in :meth:`Simulation.step`; each stage is a function of its own
module (:mod:`~hctsweep.scheme.timestep`, :mod:`~hctsweep.scheme.predictor`, :mod:`~hctsweep.scheme.projection`,
:mod:`~hctsweep.scheme.shifting`, :mod:`~hctsweep.scheme.guards`), and what the RBC membranes and
the channel's RBC flow add comes in through the step hooks of :mod:`hctsweep.scheme.hooks`:

1. time step: dt = min(cfl d0 / max|u|, dt_max [, visc_safety d0²/nu if explicit]);
2. neighbour list at the positions r^n;
3. viscous (and body-force) predictor u* with the pressure gradient of step n: explicit
   ``u + dt (nu lap u + g - grad p^n / rho)`` (the paper's scheme) or implicit
   ``(I - dt nu lap) u* = u + dt (g - grad p^n / rho)`` (SPD solve);
4. predicted positions r* = r + dt u*, a neighbour list there, number density n*;
5. pressure Poisson equation at r* for the increment dp = p^{n+1} - p^n (source: density
   or mixed; the fluid mean pinned), solved by the named PPE solver with warm start and
   hierarchy reuse;
6. correction u^{n+1} = u* - dt/rho grad dp, r^{n+1} = r* + dt (u^{n+1} - u*) (with
   ``numerics.density_correction = position`` the density-error term of the mixed source
   is solved for separately, q, and only moves the particles, r^{n+1} += -dt²/rho grad q:
   p and u do not take it; :func:`hctsweep.scheme.projection.correct_density`); particle
   shifting of the plasma and inner fluid away from membranes (``numerics.shift``,
   :mod:`hctsweep.scheme.shifting`);
7. topology: RBCs in and out of the channel, ring changes (batched with hierarchy rebuilds).

Every scene runs the same scheme, the config's (``numerics.gradient``, ``numerics.divergence``,
``numerics.density_correction``, ``output.align_steps``; :attr:`Simulation.options`).
``numerics.pressure = full`` (the non-incremental form) and why it is there:
:mod:`hctsweep.scheme.projection`; the gradients of ``numerics.gradient`` and why ``min`` is
the default: :meth:`Simulation._grad`; what the RBC membranes add to steps 3 and 6
(springs of Eq. 4 as Eq. 7's external force, explicit or in a coupled implicit solve):
:class:`hctsweep.scheme.hooks.MembraneHook`.

The channel is periodic in x (what leaves at x = L enters at x = 0).  Drives: ``body_force``
(a constant acceleration g along x) and ``flow_rate`` (g chosen every step so that the mean
fluid velocity after the predictor equals u0).

Per-phase wall-clock timers and solver iteration counts are kept in :attr:`Simulation.timers`
and :attr:`Simulation.counters`.
"""

from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from . import guards, simstate
from ..mps import neighbors
from ..mps import operators as mps
from ..config import Config
from .coupling import MembraneCoupling
from .hooks import StepHook, scene_hooks
from ..kernels import walls as _walls
from ..mps.operators import corrected_divergence, corrected_gradient, has_neighbour
from ..mps.neighbors import uidx, uptr
from .predictor import advect, flow_rate_correction, predict_velocity, predictor_pressure_gradient, wrap_x
from ..linalg.pressure import PressureSolver, laplacian_coefficient
from .projection import correct_density, correct_velocity, equilibrium_pressure, gradient_mask, ppe_roles, solve_pressure
from .shifting import carry_to_shifted, shift_displacement
from ..state import DUMMY, INNER, WALL, WALL_KINDS, State
from .timestep import courant_speed, dt_candidates, select_dt
from ..linalg.viscosity import ViscousSolver, explicit_viscous_acceleration, laplacian_weights


__all__ = ["Simulation", "StepInfo", "PHASES"]

PHASES = ("neighbours", "membrane", "viscous", "ppe_assembly", "ppe_solve", "rest")

_has_neighbour = has_neighbour  # (the name the tests import)


@dataclass
class StepInfo:
    dt: float
    limit: str  # which criterion set dt
    ppe_iterations: int
    visc_iterations: int
    body_force: float  # acceleration along x (m/s²)


#: the r^n list reaches this far beyond the pressure step's radius r* (in d0): the r* list
#: is taken out of it while 2 x the largest move of a step stays below (CFL <= 0.25)
STAR_MARGIN = 0.5


class Simulation:
    """Advance a particle state with the MPS method (module docstring)."""

    def __init__(self, cfg: Config, state: State, geo, *, drive: str = "flow_rate", body_force: float = 0.0,
                 rbc_flow=None):
        if drive not in ("body_force", "flow_rate"):
            raise ValueError(f"unknown drive {drive!r}; allowed: body_force, flow_rate")
        self.cfg, self.state, self.geo, self.drive = cfg, state, geo, drive
        self.g = float(body_force)
        d0 = geo.d0
        self.d0 = d0
        self.re_n = cfg.mps.re_density * d0
        self.re_l = cfg.mps.re_laplacian * d0
        self.re_p = cfg.mps.re_pressure * d0
        #: radius of the list at the predicted positions r*: the pressure step (number
        #: density, divergence, PPE, correction, shifting) uses only re_n and re_p
        self.radius_star = max(self.re_n, self.re_p)
        #: radius of the r^n list: the viscous radius, and at least STAR_MARGIN beyond r*
        #: so that the r* list can be taken out of it (:meth:`_star_list`)
        self.radius = max(self.re_l, self.radius_star + STAR_MARGIN * d0)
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
        #: the scheme choices of the run, as the config has them (every scene runs the same
        #: scheme); the run logs them and writes them into its dataset (``resolved_options``)
        self.options = {"numerics.gradient": num.gradient, "numerics.divergence": num.divergence,
                        "numerics.density_correction": num.density_correction,
                        "output.align_steps": cfg.output.align_steps}
        self.timers = defaultdict(float)
        self._phase_stack: list[float] = []  # (nested phases, see _phase)
        self.counters = defaultdict(int)
        self._since_rebuild = 0
        self._force_rebuild = True
        self._role_cache = None
        self._viscous_cache = None  # (neighbour list, viscous_operator of it)
        self._hook_key, self._hooks = None, ()
        #: particle shifting coefficient (hctsweep.scheme.shifting); numerics.shift
        self.shift_coefficient = float(num.shift)
        #: numerics.pressure = full: the PPE solves for p^{n+1} instead of the increment
        self.full_pressure = num.pressure == "full"
        #: numerics.density_correction; position: the density term of the mixed source is
        #: solved on its own and moves particles only (not part of p or of u)
        self.density_correction = num.density_correction
        self.density_by_position = self.density_correction == "position"
        #: the gradient in use (numerics.gradient)
        self.gradient = num.gradient
        #: the divergence of the mixed PPE source in use (numerics.divergence)
        self.divergence = num.divergence
        # RBC membranes: spring forces (Eq. 4) as the external force of Eq. 7; None without RBCs
        self.membrane = MembraneCoupling.for_state(cfg, state, geo)
        #: RBC inflow/outflow of the channel scene (rbc_flow.RBCFlow) or None
        self.rbc_flow = rbc_flow
        if rbc_flow is not None and self.membrane is not None:
            self.membrane.area0 = rbc_flow.area_reference()

    @property
    def hooks(self) -> tuple[StepHook, ...]:
        """The scene's step hooks (:func:`hctsweep.scheme.hooks.scene_hooks`), rebuilt whenever the
        membrane coupling, the RBC flow or the state are replaced."""
        s = self.state
        key = (self.membrane, self.rbc_flow, s, s.rings is None)
        if self._hook_key is None or any(a is not b for a, b in zip(key, self._hook_key)):
            self._hook_key, self._hooks = key, scene_hooks(self)
        return self._hooks

    @contextmanager
    def _phase(self, name: str):
        """Time the block as the phase ``name`` of :data:`PHASES`, less the phases nested in it."""
        stack = self._phase_stack
        t0 = time.perf_counter()
        stack.append(0.0)
        try:
            yield
        finally:
            spent = time.perf_counter() - t0
            self.timers[name] += spent - stack.pop()
            if stack:
                stack[-1] += spent

    # ------------------------------------------------------------------ helpers
    def _build(self, x, y, radius: float | None = None) -> neighbors.NeighborList:
        """The cell list at ``radius`` (default the viscous one), without rows for the dummy
        layers: no operator of the step is evaluated on a dummy particle (they are only
        neighbours; in the H_D 0.49 box their rows held 11 % of the entries at 3.1 d0); the runs
        are the same bit for bit without them."""
        g = self.geo
        radius = self.radius if radius is None else radius
        return neighbors.build(x, y, radius, periodic_x=True, x_min=g.x_min, x_max=g.x_max,
                               rows=self.state.kind != DUMMY)

    def _subset(self, nl, x, y, radius: float, max_shift: float) -> neighbors.NeighborList:
        """The list at ``radius`` for ``x``, ``y`` out of the candidates of ``nl`` (built
        at other positions of the same particles, each moved by at most ``max_shift``), or
        a cell list when ``nl`` may lack a pair (:func:`neighbors.subset`)."""
        g = self.geo
        out = neighbors.subset(nl, x, y, radius, max_shift * (1.0 + 1e-9), periodic_x=True, x_min=g.x_min,
                               x_max=g.x_max)
        if out is None:
            self.counters["star_builds"] += 1
            return self._build(x, y, radius)
        return out

    def viscous_operator(self, nl):
        """``(weights, wall)`` of the viscous term at the positions of ``nl``: the direction
        weights of the Laplacian (:func:`hctsweep.linalg.viscosity.laplacian_weights`) and
        the per-particle extra wall coefficient of the no-slip plates (kernels/walls.py),
        computed once per list (the step's predictor, or the records' friction and forces)."""
        cached = self._viscous_cache
        if cached is not None and cached[0] is nl:
            return cached[1]
        s = self.state
        wts = laplacian_weights(nl, s.kind, self.re_l, self.n0_l, self.lam_l, wall_kinds=WALL_KINDS)
        wall = np.empty(s.n)
        _walls.wall_extra_diagonal(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, s.y, s.kind, WALL, DUMMY, 0.0,
                                   self.geo.gap, self.re_l, self.beta_max, *wts, wall)
        self._viscous_cache = (nl, (wts, wall))
        return wts, wall

    def viscous_acceleration(self, nl, u, v) -> tuple[np.ndarray, np.ndarray]:
        """``nu lap u`` (m/s²) of the fields ``u``, ``v`` with the viscous operator of the
        step (pair viscosity, direction weights, no-slip wall term) at the positions of
        ``nl``; zero off the fluid."""
        s = self.state
        nu = self.nu()
        wts, wall = self.viscous_operator(nl)
        au, av = np.zeros(s.n), np.zeros(s.n)
        explicit_viscous_acceleration(nl, s.kind, u, v, self.re_l, self.n0_l, self.lam_l, nu, au, av,
                                      wall_kinds=WALL_KINDS, weights=wts)
        extra = self.coef_l * nu * wall
        au -= extra * u
        av -= extra * v
        return au, av

    def _roles(self, nl, refresh: bool):
        """(kind for the PPE, gradient mask), recomputed only at rebuild steps
        (:func:`hctsweep.scheme.projection.ppe_roles`)."""
        s = self.state
        if refresh or self._role_cache is None or self._role_cache[0].shape[0] != s.n:
            kind_ppe = ppe_roles(self, nl)
            self._role_cache = (kind_ppe, gradient_mask(kind_ppe))
        return self._role_cache

    def _grad(self, nl, phi, mask) -> tuple[np.ndarray, np.ndarray]:
        """The pressure gradient of ``numerics.gradient`` (corrected, difference or min).

        ``difference`` and ``min`` are Eq. 5 as printed and its minimum-pressure variant;
        ``corrected`` renormalises Eq. 5 by the inverse moment matrix (exact for linear fields
        on any particle arrangement, :mod:`hctsweep.kernels.corrected`; with it goes
        ``numerics.divergence = corrected``).  ``min`` is the default: with RBCs
        ``corrected`` (even with the min variant next to the membranes, below) blows up
        (measured at Hct 0.10, t/T0 ~0.09-0.13 at d0 = 0.25 and 0.5 um: a fluid particle next
        to a membrane accelerates to 25 u0) while ``min`` runs to t/T0 = 1.5 and beyond.

        ``corrected`` with RBCs: particles within re of a membrane particle (and the
        membrane particles) take the minimum-pressure variant instead, whose repulsion keeps
        fluid out of the membranes (the renormalised gradient, like the plain difference,
        lets fluid particles be drawn into a membrane: measured blow-up at 0.39 ms in the
        coarse periodic RBC channel, stable with min).
        """
        kind = self.gradient
        if kind == "corrected":
            gx, gy = corrected_gradient(nl, phi, self.re_n, self.n0_n, mask)
            for h in self.hooks:  # (the membranes)
                near = h.min_gradient_mask(self, nl)
                if near is not None and near.any():
                    mx, my = mps.gradient(nl, phi, self.re_n, self.n0_n, min_variant=True, mask=mask)
                    gx[near], gy[near] = mx[near], my[near]
            return gx, gy
        return mps.gradient(nl, phi, self.re_n, self.n0_n, min_variant=kind == "min", mask=mask)

    def _scatter_ppe(self, x, unk, mask) -> np.ndarray:
        """A PPE solution on the unknowns as a per-particle array (zero fluid mean on ``mask``)."""
        out = np.zeros(self.state.n)
        out[unk] = x
        out[mask] -= out[self.state.fluid].mean()
        return out

    def _correction(self, nl, phi, mask, dt) -> tuple[np.ndarray, np.ndarray]:
        """Projection velocity -dt/rho grad phi; with implicit springs the membrane particles'
        share is smoothed along each ring and made area-neutral (the hooks)."""
        gx, gy = self._grad(nl, phi, mask)
        cu, cv = -dt / self.rho * gx, -dt / self.rho * gy
        for h in self.hooks:
            h.filter_correction(self, cu, cv)
        return cu, cv

    def _div(self, nl, u, v, mask) -> np.ndarray:
        """Divergence of the PPE source, renormalised together with the gradient."""
        if self.divergence == "corrected":
            return corrected_divergence(nl, u, v, self.re_n, self.n0_n, mask)
        return mps.divergence(nl, u, v, self.re_n, self.n0_n, mask=mask)

    def nu(self) -> np.ndarray:
        s = self.state
        return np.where(s.rbc >= 0, self.nu_inner, self.nu_plasma)

    def _shift(self, nl, xs, ys, un, vn, mobile, gpx, gpy, dt):
        """Particle shifting of the particles ``mobile`` (``shift_coefficient`` beta;
        :mod:`hctsweep.scheme.shifting`): dr_i = -beta C d0^2 grad n_i / n0 with C the step's Courant
        number, velocity and pressure carried along to first order."""
        s = self.state
        umax = courant_speed(un, vn, s.fluid, self.cfg.fluid.inlet_velocity)
        courant = min(umax * dt / self.d0, 1.0)
        sx, sy = shift_displacement(nl, mobile, self.shift_coefficient, courant, self.d0, self.re_n, self.n0_n)
        un, vn = carry_to_shifted(nl, un, vn, s.p, gpx, gpy, sx, sy, self.rho, self.re_n, self.n0_n,
                                  s.kind != DUMMY)
        return xs + sx, ys + sy, un, vn

    def _shifted(self, nl, mobile) -> np.ndarray:
        """Who is shifted: the plasma and inner fluid, less what the hooks exclude
        (the particles next to a membrane)."""
        shifted = mobile & (self.state.kind <= INNER)
        for h in self.hooks:
            ex = h.shift_exclusion(self, nl)
            if ex is not None:
                shifted &= ~ex
        return shifted

    def _star_list(self, nl, xs, ys, us, vs, move, dt) -> neighbors.NeighborList:
        """The neighbour list at the predicted positions r*.

        A list of its own at the pressure step's radius max(re_n, re_p), not the r^n list
        moved (that holds the viscous radius re_l: measured at the paper's resolution, Hct
        0.49 channel, 28 entries a row against 12 at r* = 2.1 d0, so every operator of the
        pressure step read 2.3x the entries and branched on r < re).  It is taken out of the
        r^n list's candidates whenever no particle moved far enough to bring in a pair that
        list lacks (2 x the largest move below its radius - r*, at least STAR_MARGIN; at CFL 0.2
        about 0.4 d0), else built (counter star_builds).  Measured on a late Hct 0.49
        channel state: the neighbour phase 20.7 / 18.2 -> 16.4 / 14.9 ms a step.
        """
        shift = dt * float(np.sqrt((us[move] ** 2 + vs[move] ** 2).max())) if move.any() else 0.0
        nl2 = self._subset(nl, xs, ys, self.radius_star, shift)
        self.counters["pair_rows"] += nl.n
        self.counters["pairs_n"] += nl.nnz
        self.counters["pairs_star"] += nl2.nnz
        return nl2

    def choose_dt(self) -> tuple[float, str]:
        """The time step and the criterion that set it (:mod:`hctsweep.scheme.timestep`; the hooks
        add theirs, e.g. the membrane springs)."""
        s, num = self.state, self.cfg.numerics
        umax = courant_speed(s.u, s.v, s.fluid, self.cfg.fluid.inlet_velocity)
        cands = dt_candidates(umax, self.d0, num, max(self.nu_plasma, self.nu_inner))
        for h in self.hooks:
            cands.update(h.dt_limits(self))
        return select_dt(cands, num.guard_dt_min, umax, guards.where(s))

    def equilibrium_pressure(self) -> None:
        """The pressure that balances the membrane forces at rest (:func:`hctsweep.scheme.projection.equilibrium_pressure`)."""
        equilibrium_pressure(self)

    # --------------------------------------------------------------------- step
    def _begin_step(self, dt, limit):
        """Before the neighbours: the finite check (first step, after topology changes), the
        hooks' start of step, the time step and whether the PPE hierarchy is rebuilt."""
        s = self.state
        if s.step == 0 or self._force_rebuild:
            self.check_finite()
        for h in self.hooks:
            h.begin_step(self)
        if dt is None:
            dt, limit = self.choose_dt()
        rebuild = self._force_rebuild or self._since_rebuild >= self.cfg.numerics.amg_reuse
        return dt, limit, rebuild

    def step(self, dt: float | None = None, limit: str = "given") -> StepInfo:
        """Advance the state by one step of the scheme (module docstring; paper Sec. 2.1).

        Neighbours at r^n -> predictor u* (viscous term, body force, grad p^n and the
        springs, Eq. 7) -> predicted positions r* and their neighbours -> projection (PPE
        for dp at r*, correction u^{n+1} = u* - dt/rho grad dp, Eqs. 5-6) -> density
        correction by position -> particle shifting -> the new state
        -> topology changes -> guards.  The scene's additions come in through
        :attr:`hooks`.  ``dt``: the time step (default :meth:`choose_dt`; ``limit``: the
        criterion that set it, for the record)."""
        s, geo = self.state, self.geo
        with self._phase("rest"):
            dt, limit, rebuild = self._begin_step(dt, limit)
            fluid = s.fluid
            with self._phase("neighbours"):  # 2. neighbours at r^n
                nl = self._build(s.x, s.y)
            with self._phase("viscous"):  # 3. predictor (Eq. 7)
                grad_mask = self._roles(nl, rebuild)[1]  # (also refreshes the role cache at rebuilds)
                gpx, gpy = predictor_pressure_gradient(self, nl, grad_mask)
                us, vs, visc_it = predict_velocity(self, nl, gpx, gpy, dt, fluid)
                if self.drive == "flow_rate":
                    self.g += flow_rate_correction(us, fluid, self.cfg.fluid.inlet_velocity, dt)
                guards.check_predicted(s, us, vs, fluid)
            xs, ys = advect(s.x, s.y, us, vs, dt, fluid, geo)  # 4. predicted positions r*
            with self._phase("neighbours"):
                nl2 = self._star_list(nl, xs, ys, us, vs, fluid, dt)
            pr = solve_pressure(self, nl2, us, vs, dt, rebuild)  # 5. PPE at r* (Eq. 6)
            un, vn = correct_velocity(self, nl2, pr, us, vs, xs, ys, dt, fluid)  # 6. correction (Eq. 5)
            correct_density(self, nl2, pr, xs, ys, dt, fluid)  # density error: positions only
            if self.shift_coefficient > 0:  # particle shifting
                xs, ys, un, vn = self._shift(nl2, xs, ys, un, vn, self._shifted(nl2, fluid), gpx, gpy, dt)
            xs[fluid] = wrap_x(xs[fluid], geo)
            s.x, s.y, s.u, s.v = xs, ys, un, vn
            s.t += dt
            s.step += 1
            for h in self.hooks:  # 7. topology: RBCs in and out, rings
                h.after_step(self, dt)
            self.check_guards(dt)
            self._count(pr.info, visc_it, fluid)
        return StepInfo(dt, limit, pr.info["iterations"], visc_it, self.g)

    def _count(self, info, visc_it, fluid) -> None:
        c = self.counters
        c["steps"] += 1
        c["ppe_iterations"] += info["iterations"]
        c["visc_iterations"] += visc_it
        c["ppe_rebuilds"] += int(info["rebuilt"])
        c["fluid_particle_steps"] += int(fluid.sum())

    def fade_springs(self) -> None:
        """Set the membrane's per-ring spring factor from the channel scene's removal fade
        (:meth:`hctsweep.scheme.rbc_flow.RBCFlow.stiffness_scale`; None elsewhere)."""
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

    def export_state(self) -> tuple[dict, dict]:
        """Checkpoint state as (scalars, arrays): :func:`hctsweep.scheme.simstate.export_state`."""
        return simstate.export_state(self)

    def import_state(self, scal: dict, arr: dict) -> None:
        """Restore a checkpoint's state: :func:`hctsweep.scheme.simstate.import_state`."""
        simstate.import_state(self, scal, arr)

    def sync_membrane(self) -> None:
        """Follow a change of the state's rings (RBCs inserted or removed by ``rbc_flow``):
        rebuild the membrane coupling when the
        number of rings changed, keeping every RBC's area reference."""
        s = self.state
        self._hook_key = None  # (a new list of hooks, fresh caches)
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

    # ------------------------------------------------------------------- guards
    def check_finite(self) -> None:
        guards.check_finite(self.state)

    def check_guards(self, dt: float) -> None:
        """Cheap per-step checks (:mod:`hctsweep.scheme.guards`, the hooks' membrane guards); each
        failure names the step, time, check and particle."""
        s = self.state
        where = guards.where(s)
        guards.check_finite(s)
        for h in self.hooks:
            h.check(self, where)
        guards.check_cfl(s, dt, self.cfg.numerics.guard_cfl, self.d0)
        guards.check_walls(s, self.d0, self.geo.gap)

    # ------------------------------------------------------------- diagnostics
    def fluid_accelerations(self, nl=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Pressure and viscous terms of the discrete NS equation at the current state (m/s²).

        ``(apx, apy, avx, avy)`` per particle: ``-grad p / rho`` with the solver's gradient
        (``numerics.gradient``, the roles of the pressure step) and
        ``nu lap u`` with the viscous operator of the step (pair viscosity, no-slip wall
        term), both on the positions and velocities now.  Times m_i = rho d0² they are the
        fluid force on a particle (Eq. 8's pressure and viscous parts).  ``nl``: a neighbour
        list at the current positions (default: built); called at output times only.
        """
        s = self.state
        if nl is None:
            nl = self._build(s.x, s.y)
        kind_ppe = ppe_roles(self, nl)  # not cached: a diagnostic must not change the run
        gx, gy = self._grad(nl, s.p, gradient_mask(kind_ppe))
        au, av = self.viscous_acceleration(nl, s.u, s.v)
        return -gx / self.rho, -gy / self.rho, au, av

    def wall_friction(self, nl=None) -> np.ndarray:
        """Per-particle axial acceleration (m/s²) of the plates on the fluid: the part of
        ``nu lap u`` that the wall and dummy neighbours and the no-slip wall term contribute,
        -c_i u_i (the plates carry u = 0; :meth:`viscous_operator`).  Summed times m_i = rho d0²
        it is the friction force the plates exert on the fluid (per unit depth), which in
        developed flow balances the pressure drop (docs/method.md#pressure-drop).

        c_i comes from the viscous operator applied to u = 1 on the fluid and 0 on the
        plates, where every fluid-fluid pair cancels; ``nl``: a neighbour list at the
        current positions with the viscous radius (default: built).
        """
        s = self.state
        if nl is None:
            nl = self._build(s.x, s.y)
        neg_c, _ = self.viscous_acceleration(nl, s.fluid.astype(np.float64), np.zeros(s.n))
        out = neg_c * s.u
        out[~s.fluid] = 0.0
        return out

    # ------------------------------------------------------------------ summary
    def timing_table(self) -> dict:
        n = max(self.counters["steps"], 1)
        return {k: 1e3 * self.timers[k] / n for k in PHASES}
