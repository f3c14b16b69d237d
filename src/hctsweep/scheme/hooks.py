"""The plug-in points of :meth:`hctsweep.scheme.solver.Simulation.step`, and the scenes' plug-ins.

The step itself is the scheme of a periodic plasma channel (paper Sec. 2.1).  What a scene
adds to it comes in through a :class:`StepHook`: each method is one point of the step, a
no-op in the base class.  :func:`scene_hooks` lists the plug-ins of a simulation from its
parts, in the order they run:

- :class:`MembraneHook` (``Simulation.membrane``, RBCs): the spring forces of Eq. 4 as the
  external force of Eq. 7 (explicit, or folded into a coupled implicit solve), the
  ``springs`` time-step limit, the minimum-pressure gradient and no shifting next to the
  membranes, the smoothed membrane correction, the equilibrium pressure at step 0 and the
  membrane guards;
- :class:`RBCFlowHook` (``Simulation.rbc_flow``, the RBC channel): RBCs in and out;
- :class:`RingTopologyHook` (whenever the state has or may get rings): rebuild the
  membrane coupling when the rings changed.

A periodic plasma run has no hook, so it never enters membrane code.  The hooks keep no
state of the run (the checkpoint restores ``rbc_flow`` and the membrane; the list is
rebuilt from them): each gets the simulation as its first argument.
"""

from __future__ import annotations

import time

import numpy as np

from ..mps.operators import has_neighbour
from ..state import MEMBRANE

__all__ = ["StepHook", "MembraneHook", "RBCFlowHook", "RingTopologyHook", "scene_hooks"]

class StepHook:
    """One scene's plug-in into the step; every method is a no-op (or "nothing to say") here."""

    def begin_step(self, sim) -> None:
        """Before the time step is chosen."""

    def dt_limits(self, sim) -> dict:
        """Extra time-step limits ``{name: dt}`` (:func:`hctsweep.scheme.timestep.select_dt`)."""
        return {}

    def accelerations(self, sim):
        """External acceleration ``(ax, ay)`` of the predictor (Eq. 7's F/m), or None."""
        return None

    def solve_viscous(self, sim, A, unk, ru, rv, dt, x0_u, x0_v):
        """The implicit predictor's solve ``(uu, vv, info)`` in place of the viscous one, or None."""
        return None

    def min_gradient_mask(self, sim, nl):
        """Particles that take the minimum-pressure gradient with ``gradient = corrected``, or None."""
        return None

    def filter_correction(self, sim, cu, cv) -> None:
        """The projection velocity -dt/rho grad phi, in place."""

    def shift_exclusion(self, sim, nl):
        """Particles that are not shifted, or None."""
        return None

    def after_step(self, sim, dt) -> None:
        """After the new state is in place, before the guards (topology changes)."""

    def check(self, sim, where: str) -> None:
        """The scene's guards (raise :class:`hctsweep.errors.SimulationError`)."""


class MembraneHook(StepHook):
    """RBC membranes (``sim.membrane``, :mod:`hctsweep.scheme.coupling`): Eq. 4 springs as Eq. 7's
    external force, and the membranes' share of the pressure step and of the guards.

    Only when the state has rings.  In the predictor (step 3 of :mod:`hctsweep.scheme.solver`) the
    membrane particles also get the spring force of Eq. 4 (plus the optional area term) as the
    external force of Eq. 7, either explicitly (``numerics.integrator = explicit``, the paper;
    adds the ``springs`` time-step limit) or by linearised backward Euler folded into the
    implicit viscous solve (``implicit``: one coupled SPD solve instead of the two viscous
    ones; in the correction, step 6, the membrane particles' share of the correction is then
    averaged along each ring).  At step 0 the pressure that balances the membrane forces at rest is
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
        """Implicit springs: the membrane particles' correction averaged along each ring and
        area-neutral (:meth:`~hctsweep.scheme.coupling.MembraneCoupling.smooth_correction`); the explicit
        (paper) integrator corrects them as fluid."""
        mem = sim.membrane
        if mem.implicit:
            mem.smooth_correction(sim.state, cu, cv)

    def shift_exclusion(self, sim, nl):
        return self.near(sim, nl)

    def check(self, sim, where: str) -> None:
        """Strain, bending angle, area drift (coupling.py), after the fade (positions moved)."""
        sim.fade_springs()
        sim.membrane.check(sim.state, where)


class RBCFlowHook(StepHook):
    """RBCs in and out of the channel (``sim.rbc_flow``, :mod:`hctsweep.scenes.rbc_channel`)."""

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
    if sim.membrane is not None:
        hooks.append(MembraneHook())
    if sim.rbc_flow is not None:
        hooks.append(RBCFlowHook())
    if sim.membrane is not None or sim.rbc_flow is not None or sim.state.rings is not None:
        hooks.append(RingTopologyHook())
    return tuple(hooks)
