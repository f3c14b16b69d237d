"""Particle shifting (``numerics.shift``; :meth:`hctsweep.scheme.solver.Simulation._shift`).

dr_i = -beta C d0^2 grad n_i / n0, |dr_i| <= 0.2 d0, with C = max|u| dt / d0 the Courant
number of the step (so the shift per unit time does not depend on dt; Lind et al. 2012
scale it the same way) and grad n_i the gradient of the number density (walls and dummies
complete the stencil at the plates, so a perfect lattice is not moved); velocity and
pressure are carried to the shifted position to first order (renormalised velocity
gradient, the pressure gradient of the predictor).  Without it the scheme has no
resistance to particle pairing: the renormalised (and the plain difference) gradient of two
particles at the same pressure is zero whatever their distance, and the mixed source's
density term (alpha = 0.01) is far too weak; a periodic channel started from a lattice
jittered by 0.03 d0 clusters to 0.1 d0 pair distances and blows up within ~400 steps at
d0 = 0.5 um.  beta C = 0.02 per step (beta = 0.1 at the default Courant number 0.2)
keeps the jittered channel ordered (nearest neighbour >= 0.97 d0) at no cost in accuracy.
"""

from __future__ import annotations

import numpy as np

from ..kernels import corrected as _corr
from ..mps.operators import _bool_mask, corrected_gradient
from ..mps.neighbors import uidx, uptr

__all__ = ["MAX_SHIFT", "shift_displacement", "carry_to_shifted"]

#: largest shift of a particle in one step, in d0
MAX_SHIFT = 0.2


def shift_displacement(nl, mobile, beta: float, courant: float, d0: float, re: float, n0: float):
    """``(sx, sy)``: dr_i = -beta C d0^2 grad n_i / n0 for ``mobile`` particles (0 elsewhere),
    at most :data:`MAX_SHIFT` d0 (``courant``: C, already capped at 1)."""
    n = nl.ptr.shape[0] - 1
    sx, sy = np.empty(n), np.empty(n)
    _corr.shift_displacement(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, re, beta * courant * d0**2 / n0,
                             MAX_SHIFT * d0, _bool_mask(mobile), sx, sy)
    return sx, sy


def carry_to_shifted(nl, un, vn, p, gpx, gpy, sx, sy, rho: float, re: float, n0: float, mask):
    """Velocity and pressure carried by the shift to first order: u += grad u . dr (the
    renormalised gradient over ``mask``), p += rho (gpx, gpy) . dr (``gpx``: grad p / rho of
    the predictor; ``p`` in place).  Returns the new ``(un, vn)``."""
    gux, guy = corrected_gradient(nl, un, re, n0, mask)
    gvx, gvy = corrected_gradient(nl, vn, re, n0, mask)
    un = un + gux * sx + guy * sy
    vn = vn + gvx * sx + gvy * sy
    p += rho * (gpx * sx + gpy * sy)
    return un, vn
