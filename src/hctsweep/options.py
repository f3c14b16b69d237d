"""The ``auto`` values of the ``numerics`` options, resolved per scene.

Each function returns the value the solver uses for a scene: open channel or periodic, with
or without RBCs, and the inlet profile (the reasons, with the measurements behind them, are
in the docstrings; :mod:`hctsweep.solver` re-exports them).
"""

from __future__ import annotations

__all__ = ["resolve_gradient", "resolve_divergence", "resolve_density_correction", "resolve_inlet_pressure"]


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
    README, "The numerical method (RBCs)").  The uniform inlet needs ``position``: with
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
