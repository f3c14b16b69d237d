"""The ``auto`` values of the config, resolved per scene (:func:`resolve_options`, the one
place that does it).

Each function returns the value the solver uses for a scene: open channel or periodic, with
or without RBCs, and the inlet profile (the reasons, with the measurements behind them, are
in the docstrings; :mod:`hctsweep.scheme.solver` re-exports them).

The gradients of the step (predictor and correction) and the divergence of the mixed PPE
source follow ``numerics.gradient``: ``corrected`` renormalises Eq. 5 and the divergence by the inverse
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
"""

from __future__ import annotations

__all__ = ["resolve_gradient", "resolve_divergence", "resolve_density_correction", "resolve_inlet_pressure",
           "resolve_align_steps", "resolve_options", "RESOLVED_KEYS", "pin_channel_gradient"]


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


def resolve_align_steps(name: str, open_channel_with_rbc: bool) -> str:
    """``output.align_steps`` as used: ``auto`` is ``off`` in the open channel with RBCs
    (there the shortened steps bias the recorded state: docs/decisions.md#align-steps) and
    ``on`` elsewhere."""
    if name != "auto":
        return name
    return "off" if open_channel_with_rbc else "on"


#: the config keys whose ``auto`` :func:`resolve_options` resolves (section.key)
RESOLVED_KEYS = ("numerics.gradient", "numerics.divergence", "numerics.density_correction",
                 "numerics.inlet_pressure", "output.align_steps")


def resolve_options(cfg, open_channel: bool, has_rbc: bool) -> dict:
    """Every ``auto`` of the config, resolved for a scene, in one place: ``{section.key:
    value}`` for :data:`RESOLVED_KEYS` (``numerics.inlet_pressure``: ``none`` in a periodic
    scene).  The solver takes its choices from here; each run logs them and writes them
    into its dataset (attribute ``resolved_options``)."""
    num = cfg.numerics
    gradient = resolve_gradient(num.gradient, open_channel, has_rbc)
    return {
        "numerics.gradient": gradient,
        "numerics.divergence": resolve_divergence(num.divergence, open_channel, gradient),
        "numerics.density_correction": resolve_density_correction(num.density_correction, has_rbc, open_channel,
                                                                  cfg.fluid.inlet_profile),
        "numerics.inlet_pressure": (resolve_inlet_pressure(num.inlet_pressure, cfg.fluid.inlet_profile)
                                    if open_channel else "none"),
        "output.align_steps": resolve_align_steps(cfg.output.align_steps, open_channel and has_rbc),
    }


def pin_channel_gradient(cfg: dict) -> dict:
    """A config dict (``Config.to_dict()`` form) for the open-channel sweep, in place: its
    (Δp)0 comes from the open plasma channel with the RBC runs' numerics, but
    ``numerics.gradient = auto`` resolves to ``min`` with RBCs and to ``corrected`` without
    (:func:`resolve_gradient`), so ``auto`` is pinned to what the RBC runs use for both."""
    if cfg["workflow"]["rbc_scene"] == "channel" and cfg["numerics"]["gradient"] == "auto":
        cfg["numerics"]["gradient"] = resolve_gradient("auto", open_channel=True, has_rbc=True)
    return cfg
