"""Cheap per-step checks of the state (:meth:`hctsweep.scheme.solver.Simulation.check_guards`).

Each failure raises :class:`hctsweep.errors.SimulationError` naming the step, the time, the
check and the particle.  The membrane guards (strain, bending angle, area drift) are in
:mod:`hctsweep.scheme.coupling` and run through the membrane's step hook.
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError

__all__ = ["where", "check_finite", "check_predicted", "check_cfl", "check_walls"]


def where(s) -> str:
    """``step n, t = ... s`` of a state, for the messages."""
    return f"step {s.step}, t = {s.t:.6g} s"


def check_finite(s) -> None:
    """Positions, velocities and pressure finite."""
    for name in ("x", "y", "u", "v", "p"):
        a = getattr(s, name)
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise SimulationError(f"{where(s)}: non-finite {name} at particle {i} (kind {s.kind[i]}); "
                                  "try a smaller numerics.cfl or dt_max")


def check_predicted(s, us, vs, fluid) -> None:
    """The predicted velocity u* finite on the fluid (after the viscous/spring solve)."""
    if not (np.isfinite(us[fluid]).all() and np.isfinite(vs[fluid]).all()):
        i = int(np.flatnonzero(fluid & ~(np.isfinite(us) & np.isfinite(vs)))[0])
        raise SimulationError(f"{where(s)}: non-finite predicted velocity at particle {i} "
                              f"(kind {s.kind[i]}) after the viscous/spring solve (max |p| = "
                              f"{np.abs(s.p).max():.3g} Pa)")


def check_cfl(s, dt: float, guard_cfl: float, d0: float) -> None:
    """No fluid particle moved more than ``guard_cfl`` d0 in the step."""
    fl = s.fluid
    speed = np.sqrt(s.u[fl] ** 2 + s.v[fl] ** 2)
    i = int(np.argmax(speed)) if speed.size else 0
    if speed.size and speed[i] * dt > guard_cfl * d0:
        j = int(np.flatnonzero(fl)[i])
        raise SimulationError(f"{where(s)}: CFL exceeded, particle {j} moved {speed[i] * dt / d0:.2f} d0 "
                              f"in one step (|u| = {speed[i]:.3g} m/s at x = {s.x[j]:.4g}, y = {s.y[j]:.4g} m)")


def check_walls(s, d0: float, gap: float) -> None:
    """No fluid particle more than d0/2 beyond a plate (y < -d0/2 or y > D + d0/2)."""
    fl = s.fluid
    out = fl & ((s.y < -0.5 * d0) | (s.y > gap + 0.5 * d0))
    if out.any():
        j = int(np.flatnonzero(out)[0])
        raise SimulationError(f"{where(s)}: fluid particle {j} crossed a wall (x = {s.x[j]:.4g}, y = {s.y[j]:.4g} m)")
