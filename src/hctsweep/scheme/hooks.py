"""The plug-in points of :meth:`hctsweep.scheme.solver.Simulation.step`, and the scenes' plug-ins.

The step itself is the scheme of a periodic plasma channel (paper Sec. 2.1).  What a scene
adds to it comes in through a :class:`StepHook`: each method is one point of the step, a
no-op in the base class.  :func:`scene_hooks` lists the plug-ins of a simulation from its
parts, in the order they run:

- :class:`OpenBoundaryHook` (``Simulation.bounds``, the open channel): prescribed buffer
  velocities, the roles of the buffers in the pressure step (Dirichlet outlet; inflow
  buffer as unknown or, with the Neumann inlet, left out), the pressure transport of
  :func:`hctsweep.scheme.boundaries.transport_pressure`, zone changes, spawning and deletion;
- :class:`MembraneHook` (``Simulation.membrane``, RBCs): the spring forces of Eq. 4 as the
  external force of Eq. 7 (explicit, or folded into a coupled implicit solve), the
  ``springs`` time-step limit, the minimum-pressure gradient and no shifting next to the
  membranes, the filtered membrane correction, the equilibrium pressure at step 0 and the
  membrane guards;
- :class:`RBCFlowHook` (``Simulation.rbc_flow``, the RBC channel): RBCs in and out;
- :class:`RingTopologyHook` (whenever the state has or may get rings): rebuild the
  membrane coupling when the rings changed.

A periodic plasma run has no hook, so it never enters membrane or open-boundary code.
The hooks keep no state of the run (the checkpoint restores ``bounds``, ``rbc_flow`` and the
membrane; the list is rebuilt from them): each gets the simulation as its first argument.
"""

from __future__ import annotations

import time

import numpy as np

from .boundaries import transport_pressure
from ..mps.operators import has_neighbour
from ..state import DUMMY, INFLOW, INTERIOR, MEMBRANE, OUTFLOW, WALL

__all__ = ["StepHook", "OpenBoundaryHook", "MembraneHook", "RBCFlowHook", "RingTopologyHook", "scene_hooks"]

class StepHook:
    """One scene's plug-in into the step; every method is a no-op (or "nothing to say") here."""

    def begin_step(self, sim) -> None:
        """Before the time step is chosen."""

    def dt_limits(self, sim) -> dict:
        """Extra time-step limits ``{name: dt}`` (:func:`hctsweep.scheme.timestep.select_dt`)."""
        return {}

    def impose_velocities(self, sim) -> None:
        """After dt is chosen, before the neighbours: velocities the scene prescribes."""

    def ppe_roles(self, sim, nl, kind, near):
        """``(kind, dirichlet)`` of the pressure step, or None for the periodic roles."""
        return None

    def gradient_masks(self, sim, kind_ppe):
        """``(grad, corr)`` masks of the pressure gradients, or None for ``kind_ppe != DUMMY``."""
        return None

    def accelerations(self, sim):
        """External acceleration ``(ax, ay)`` of the predictor (Eq. 7's F/m), or None."""
        return None

    def solve_viscous(self, sim, A, unk, ru, rv, dt, x0_u, x0_v):
        """The implicit predictor's solve ``(uu, vv, info)`` in place of the viscous one, or None."""
        return None

    def min_gradient_mask(self, sim, nl):
        """Particles that take the minimum-pressure gradient with ``gradient = corrected``, or None."""
        return None

    def density_source(self, sim, n_star, kind_ppe, dirichlet, split):
        """The number density n* of the PPE's density source (returned, possibly a copy)."""
        return n_star

    def after_projection(self, sim, p_old) -> None:
        """After the pressure took the PPE solution (``p_old``: the pressure before)."""

    def filter_correction(self, sim, cu, cv) -> None:
        """The projection velocity -dt/rho grad phi, in place."""

    def after_correction(self, sim, xs) -> None:
        """After the corrected positions ``xs`` are known, before shifting."""

    def shift_exclusion(self, sim, nl):
        """Particles that are not shifted, or None."""
        return None

    def after_step(self, sim, dt) -> None:
        """After the new state is in place, before the guards (topology changes)."""

    def check(self, sim, where: str) -> None:
        """The scene's guards (raise :class:`hctsweep.errors.SimulationError`)."""

    def cfl_hint(self, sim, j: int) -> str:
        """A hint appended to the CFL guard's message for particle ``j``."""
        return ""


class OpenBoundaryHook(StepHook):
    """Inflow and outflow buffers of the open channel (``sim.bounds``, :mod:`hctsweep.scheme.boundaries`)."""

    def impose_velocities(self, sim) -> None:
        sim.bounds.impose_inflow(sim.state)
        sim.bounds.impose_outflow(sim.state)

    def ppe_roles(self, sim, nl, kind, near):
        """Dirichlet p = 0: the outflow buffer and the walls past x = L next to interior fluid;
        the inflow buffer an unknown (walls next to it as well; :meth:`Simulation._ppe_roles`)
        or, with the Neumann inlet, excluded with the walls next to it alone.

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
        (:func:`hctsweep.scheme.boundaries.transport_pressure`); the increment's gradient leaves it out
        (:meth:`Simulation._roles`).
        """
        s = sim.state
        fluid = s.fluid
        wall = s.kind == WALL
        inflow = fluid & (s.zone == INFLOW)
        near_any = near | has_neighbour(nl, inflow, sim.re_p)
        out_wall = wall & (s.x >= sim.geo.length)
        dirichlet = (fluid & (s.zone == OUTFLOW)) | (out_wall & near)
        if sim.inlet_neumann:
            kind[inflow] = DUMMY
            kind[wall & ~near] = DUMMY
        else:
            kind[wall & ~near_any] = DUMMY
        return kind, dirichlet

    def gradient_masks(self, sim, kind_ppe):
        """The gradient sees the inflow buffer; the increment's (Neumann inlet) does not."""
        s = sim.state
        grad = (kind_ppe != DUMMY) | (s.fluid & (s.zone == INFLOW))
        corr = kind_ppe != DUMMY if sim.inlet_neumann else grad
        return grad, corr

    def density_source(self, sim, n_star, kind_ppe, dirichlet, split):
        """No density-error source in the inflow buffer: its upstream end lacks neighbours
        (n* < n0 there by construction), and its particles are not moved by the correction.

        Position form (``split``): the error about its mean over the fluid unknowns, as the
        periodic scenes have it (the projection of pin_mean).  The disordered fluid's mean
        number density is not the lattice's n0; about n0 itself the open channel would move
        that offset through the outlet at every step (measured, coarse, Hct 0.49, tau
        12.5 us: a density-part displacement growing from the inlet to -0.066 d0 per step at
        the outlet; -0.029 d0 about the mean)."""
        s = sim.state
        fluid = s.fluid
        n_star = n_star.copy()
        n_star[fluid & (s.zone == INFLOW)] = sim.n0_n
        if split:
            cand = fluid & (s.zone == INTERIOR) & (kind_ppe != DUMMY) & ~dirichlet
            if cand.any():
                n_star[cand] -= float(n_star[cand].mean()) - sim.n0_n
        return n_star

    def after_projection(self, sim, p_old) -> None:
        """Neumann inlet: the buffer is not in the solve and keeps its pressure (no increment)."""
        if sim.inlet_neumann:
            s = sim.state
            buf = s.fluid & (s.zone == INFLOW)
            s.p[buf] = p_old[buf]

    def after_correction(self, sim, xs) -> None:
        transport_pressure(sim.state, sim.geo, xs)

    def after_step(self, sim, dt) -> None:
        """Zone changes, spawning and deletion (topology changes only at hierarchy rebuilds)."""
        _, _, changed = sim.bounds.update(sim.state, dt,
                                          topology=sim._since_rebuild >= sim.cfg.numerics.amg_reuse)
        if changed:
            sim._force_rebuild = True

    def cfl_hint(self, sim, j: int) -> str:
        if sim.bounds.profile == "uniform" and sim.state.x[j] < sim.geo.gap:
            return ("; at the uniform inlet's corner: numerics.cfl = 0.1 runs at d0 = 0.25 um "
                    "(README, The numerical method (fluid))")
        return ""


class MembraneHook(StepHook):
    """RBC membranes (``sim.membrane``, :mod:`hctsweep.scheme.coupling`): Eq. 4 springs as Eq. 7's
    external force, and the membranes' share of the pressure step and of the guards.

    Only when the state has rings.  In the predictor (step 3 of :mod:`hctsweep.scheme.solver`) the
    membrane particles also get the spring force of Eq. 4 (plus the optional area term) as the
    external force of Eq. 7, either explicitly (``numerics.integrator = explicit``, the paper;
    adds the ``springs`` time-step limit) or by linearised backward Euler folded into the
    implicit viscous solve (``implicit``: one coupled SPD solve instead of the two viscous
    ones; in the correction, step 6, the membrane particles' share of the correction then goes through the same
    spring stiffness).  At step 0 the pressure that balances the membrane forces at rest is
    solved for once (``numerics.initial_pressure``).  The membrane guards run with the others.
    """

    def __init__(self):
        self._near = None  # (neighbour list, mask) of near()

    def near(self, sim, nl) -> np.ndarray:
        """Membrane particles and particles within re of one (computed once per list)."""
        if self._near is not None and self._near[0] is nl:
            return self._near[1]
        mem = sim.state.kind == MEMBRANE
        near = has_neighbour(nl, mem, sim.re_n) | mem
        self._near = (nl, near)
        return near

    def begin_step(self, sim) -> None:
        """The removal fade of the springs; at step 0 the pressure that balances the membrane
        forces at rest (``numerics.initial_pressure = equilibrium``)."""
        sim.fade_springs()
        s = sim.state
        if s.step == 0 and sim.cfg.numerics.initial_pressure == "equilibrium" and not s.p.any():
            sim.equilibrium_pressure()

    def dt_limits(self, sim) -> dict:
        return sim.membrane.dt_limits()

    def accelerations(self, sim):
        """Spring accelerations F_i/m_i at r^n (Eq. 4 in Eq. 7), zero off the membranes."""
        tm = time.perf_counter()
        fax, fay, _ = sim.membrane.accelerations(sim.state)
        sim.timers["membrane"] += time.perf_counter() - tm
        return fax, fay

    def solve_viscous(self, sim, A, unk, ru, rv, dt, x0_u, x0_v):
        """``integrator = implicit``: dt²/m K in the matrix, one coupled SPD solve."""
        if not sim.membrane.implicit:
            return None
        out = sim.membrane.solve_coupled(A, unk, ru, rv, dt, x0_u=x0_u, x0_v=x0_v)
        sim.counters["coupled_solves"] += 1
        return out

    def min_gradient_mask(self, sim, nl):
        return self.near(sim, nl)

    def filter_correction(self, sim, cu, cv) -> None:
        """Implicit springs, ``membrane_correction = filtered``: the springs resist the correction too."""
        mem = sim.membrane
        if mem.implicit and sim.cfg.numerics.membrane_correction == "filtered":
            mem.filter_correction(cu, cv)

    def shift_exclusion(self, sim, nl):
        return self.near(sim, nl)

    def check(self, sim, where: str) -> None:
        """Strain, bending angle, area drift (coupling.py), after the fade (positions moved)."""
        sim.fade_springs()
        sim.membrane.check(sim.state, where)


class RBCFlowHook(StepHook):
    """RBCs in and out of the open channel (``sim.rbc_flow``, :mod:`hctsweep.scenes.rbc_channel`)."""

    def after_step(self, sim, dt) -> None:
        if sim.rbc_flow.update(sim.cfg, sim.state, sim.geo):
            sim._force_rebuild = True


class RingTopologyHook(StepHook):
    """Follow a change of the state's rings (renumbered, inserted, removed): rebuild the coupling."""

    def after_step(self, sim, dt) -> None:
        s = sim.state
        if s.rings is not (None if sim.membrane is None else sim.membrane.rings):
            sim.sync_membrane()


def scene_hooks(sim) -> tuple[StepHook, ...]:
    """The plug-ins of ``sim`` from its parts (module docstring), in the order they run."""
    hooks: list[StepHook] = []
    if sim.bounds is not None:
        hooks.append(OpenBoundaryHook())
    if sim.membrane is not None:
        hooks.append(MembraneHook())
    if sim.rbc_flow is not None:
        hooks.append(RBCFlowHook())
    if sim.membrane is not None or sim.rbc_flow is not None or sim.state.rings is not None:
        hooks.append(RingTopologyHook())
    return tuple(hooks)
