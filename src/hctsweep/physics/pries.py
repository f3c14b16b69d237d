"""Empirical in-vitro relative apparent viscosity of blood in tubes (Pries et al. 1992).

Pries, Neuhaus & Gaehtgens, "Blood viscosity in tube flow: dependence on diameter and
hematocrit", Am. J. Physiol. 263 (1992) H1770-H1778:

    eta_rel(D, H) = 1 + (eta45 - 1) * ((1 - H)**C - 1) / ((1 - 0.45)**C - 1)
    eta45 = 220 exp(-1.3 D) + 3.2 - 2.44 exp(-0.06 D**0.645)
    C     = (0.8 + exp(-0.075 D)) * (-1 + 1 / (1 + 1e-11 D**12)) + 1 / (1 + 1e-11 D**12)

with D the tube diameter in µm and H the discharge hematocrit.  The paper compares its
Δp/Δp0 with eta_rel at H = Hct and D = the plate distance (9 µm).  This is the 1992
*in vitro* fit, not the 1994 in vivo one.

The Fåhræus effect (tube hematocrit H_T below the discharge hematocrit H_D, because RBCs
move faster than the mean flow) in the in-vitro fit of Pries, Secomb, Gaehtgens & Gross,
"Blood flow in microvascular networks: experiments and simulation", Circ. Res. 67 (1990)
826-834:

    H_T / H_D = H_D + (1 - H_D) (1 + 1.7 exp(-0.415 D) - 0.6 exp(-0.011 D))

(D in µm; about 0.55 at H_D = 0.10 to 0.74 at 0.49 for D = 9 µm).  A comparison for the
measured ratio of a run, not a target: a tube's cross-section is not a slit's.
"""

from __future__ import annotations

import numpy as np

__all__ = ["eta45", "exponent_c", "relative_viscosity", "tube_discharge_ratio"]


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


def tube_discharge_ratio(d_um, hd):
    """H_T / H_D of Pries et al. (1990) for a tube of diameter ``d_um`` (µm) at discharge
    hematocrit ``hd`` in [0, 1)."""
    h = np.asarray(hd, dtype=float)
    if np.any((h < 0) | (h >= 1)):
        raise ValueError("hematocrit must be in [0, 1)")
    d = np.asarray(d_um, dtype=float)
    return h + (1.0 - h) * (1.0 + 1.7 * np.exp(-0.415 * d) - 0.6 * np.exp(-0.011 * d))
