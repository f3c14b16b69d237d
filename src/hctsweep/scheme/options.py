"""The ``auto`` values of the config, resolved per scene (:func:`resolve_options`, the one
place that does it).

Each function returns the value the solver uses for a scene, with or without RBCs (the
reasons, with the measurements behind them, are in the docstrings).

The gradients of the step (predictor and correction) and the divergence of the mixed PPE
source follow ``numerics.gradient``: ``corrected`` renormalises Eq. 5 and the divergence by the inverse
moment matrix (exact for linear fields on any particle arrangement,
:mod:`hctsweep.kernels.corrected`); ``difference`` and ``min`` are Eq. 5 as printed and its
minimum-pressure variant, with the plain divergence.  With RBCs ``corrected`` (even with
the min variant next to the membranes) blows up (measured at Hct 0.10, t/T0 ~0.09-0.13 at
d0 = 0.25 and 0.5 um: a fluid particle next to a membrane accelerates to 25 u0) while
``min`` runs to t/T0 = 1.5 and beyond; so ``auto`` (the default) takes ``min``.
"""

from __future__ import annotations

__all__ = ["resolve_gradient", "resolve_divergence", "resolve_density_correction", "resolve_align_steps",
           "resolve_options", "RESOLVED_KEYS"]


def resolve_gradient(name: str) -> str:
    """``numerics.gradient`` as used: ``auto`` is ``min`` (module docstring)."""
    return "min" if name == "auto" else name


def resolve_divergence(name: str, gradient: str) -> str:
    """``numerics.divergence`` as used: ``auto`` is ``corrected`` with the corrected
    gradient, ``plain`` otherwise."""
    if name != "auto":
        return name
    return "corrected" if gradient == "corrected" else "plain"


def resolve_density_correction(name: str, has_rbc: bool) -> str:
    """``numerics.density_correction`` as used: ``auto`` is ``position`` in the scenes with
    RBCs, ``velocity`` in the plasma channel."""
    if name != "auto":
        return name
    return "position" if has_rbc else "velocity"


def resolve_align_steps(name: str) -> str:
    """``output.align_steps`` as used: ``auto`` is ``on``."""
    return "on" if name == "auto" else name


#: the config keys whose ``auto`` :func:`resolve_options` resolves (section.key)
RESOLVED_KEYS = ("numerics.gradient", "numerics.divergence", "numerics.density_correction", "output.align_steps")


def resolve_options(cfg, has_rbc: bool) -> dict:
    """Every ``auto`` of the config, resolved for a scene, in one place: ``{section.key:
    value}`` for :data:`RESOLVED_KEYS`.  The solver takes its choices from here; each run
    logs them and writes them into its dataset (attribute ``resolved_options``)."""
    num = cfg.numerics
    gradient = resolve_gradient(num.gradient)
    return {
        "numerics.gradient": gradient,
        "numerics.divergence": resolve_divergence(num.divergence, gradient),
        "numerics.density_correction": resolve_density_correction(num.density_correction, has_rbc),
        "output.align_steps": resolve_align_steps(cfg.output.align_steps),
    }
