"""Time-step control of the MPS step (paper Sec. 2.1; :meth:`hctsweep.scheme.solver.Simulation.choose_dt`).

``dt = min(cfl d0 / max|u|, dt_max [, visc_safety d0²/nu if the viscosity is explicit]
[, the scene's limits, e.g. the membrane springs])``, where ``max|u|`` is over the fluid
and never below the inlet velocity u0; the criterion that sets dt is reported by name.  A
dt below ``numerics.guard_dt_min`` is a guard failure.
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from ..linalg.viscosity import explicit_viscous_dt_limit

__all__ = ["courant_speed", "dt_candidates", "select_dt"]


def courant_speed(u, v, fluid, floor: float) -> float:
    """max |u| over the ``fluid`` particles, at least ``floor`` (the inlet velocity u0)."""
    umax = float(np.sqrt(u[fluid] ** 2 + v[fluid] ** 2).max()) if fluid.any() else 0.0
    return max(umax, floor)


def dt_candidates(umax: float, d0: float, num, nu_max: float) -> dict:
    """The fluid's limits: ``cfl`` (Courant number ``num.cfl``), ``dt_max`` and, with
    ``num.viscosity = explicit``, ``viscous`` (the forward-Euler bound of
    :func:`hctsweep.linalg.viscosity.explicit_viscous_dt_limit` at the largest viscosity)."""
    cands = {"cfl": num.cfl * d0 / umax, "dt_max": num.dt_max}
    if num.viscosity == "explicit":
        cands["viscous"] = explicit_viscous_dt_limit(nu_max, d0, num.visc_safety)
    return cands


def select_dt(cands: dict, dt_min: float, umax: float, where: str) -> tuple[float, str]:
    """The smallest candidate and its name (the first one on a tie); a SimulationError
    naming ``where`` when it is below ``dt_min``."""
    limit = min(cands, key=cands.get)
    if cands[limit] < dt_min:
        raise SimulationError(f"{where}: time step collapsed to {cands[limit]:.3g} s "
                              f"({limit}; max |u| = {umax:.3g} m/s) below numerics.guard_dt_min = "
                              f"{dt_min:g} s")
    return cands[limit], limit
