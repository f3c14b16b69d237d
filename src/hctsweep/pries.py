"""Empirical in-vitro relative apparent viscosity of blood in tubes (Pries et al. 1992).

Pries, Neuhaus & Gaehtgens, "Blood viscosity in tube flow: dependence on diameter and
hematocrit", Am. J. Physiol. 263 (1992) H1770-H1778:

    eta_rel(D, H) = 1 + (eta45 - 1) * ((1 - H)**C - 1) / ((1 - 0.45)**C - 1)
    eta45 = 220 exp(-1.3 D) + 3.2 - 2.44 exp(-0.06 D**0.645)
    C     = (0.8 + exp(-0.075 D)) * (-1 + 1 / (1 + 1e-11 D**12)) + 1 / (1 + 1e-11 D**12)

with D the tube diameter in µm and H the discharge hematocrit.  The paper compares its
Δp/Δp0 with eta_rel at H = Hct and D = the plate distance (9 µm).  This is the 1992
*in vitro* fit, not the 1994 in vivo one.
"""

from __future__ import annotations

import numpy as np

__all__ = ["eta45", "exponent_c", "relative_viscosity"]


def eta45(d_um):
    """Relative apparent viscosity at H = 0.45 for a tube of diameter ``d_um`` (µm)."""
    d = np.asarray(d_um, dtype=float)
    return 220.0 * np.exp(-1.3 * d) + 3.2 - 2.44 * np.exp(-0.06 * d**0.645)


def exponent_c(d_um):
    """Shape exponent C(D) of the hematocrit dependence."""
    d = np.asarray(d_um, dtype=float)
    s = 1.0 / (1.0 + 1e-11 * d**12)
    return (0.8 + np.exp(-0.075 * d)) * (-1.0 + s) + s


def relative_viscosity(d_um, hct):
    """eta_rel(D, H) of Pries et al. (1992); ``d_um`` in µm, ``hct`` in (0, 1)."""
    h = np.asarray(hct, dtype=float)
    if np.any((h < 0) | (h >= 1)):
        raise ValueError("hematocrit must be in [0, 1)")
    c = exponent_c(d_um)
    return 1.0 + (eta45(d_um) - 1.0) * ((1.0 - h) ** c - 1.0) / ((1.0 - 0.45) ** c - 1.0)
