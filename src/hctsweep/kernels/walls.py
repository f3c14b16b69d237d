"""No-slip wall treatment of the viscous term: velocity extrapolated into the wall.

Setting wall and dummy particles to zero velocity puts the no-slip condition at their
rows instead of at the plate (y = 0 or D) and lets the first fluid rows slip (measured:
near-wall velocity 2x the Poiseuille value at d0 = 0.5 µm).  Following Morris, Fox & Zhu
(1997), a wall particle j seen from fluid particle i carries the velocity extrapolated
linearly through zero at the plate, ``u_j = -(d_j/d_i) u_i`` (d the distance from the
plate), so the pair term of Eq. 6 becomes ``(u_j - u_i) w_ij = -beta_ij u_i w_ij`` with
``beta_ij = min(1 + d_j/d_i, beta_max)``.  This changes only the diagonal of the viscous
operator (walls are not unknowns): the implicit matrix stays symmetric and SPD.

:func:`wall_extra_diagonal` returns ``sum_j (beta_ij - 1) w_ij`` per particle, the part
to add on top of the plain zero-velocity wall term.
"""

from __future__ import annotations


from ._jit import njit
from .assembly import direction_factor


@njit
def wall_extra_diagonal(ptr, idx, dx, dy, r, y, kind, wall_lo, wall_hi, y_lo, y_hi, re, beta_max, bxx, bxy, byy,
                        out):
    """out[i] = sum over wall-like neighbours j (wall_lo <= kind[j] <= wall_hi) of
    (beta_ij - 1) w_ij f_i(e_ij), f the viscous operator's direction weight
    (:func:`hctsweep.kernels.assembly.laplacian_tensor`; 1 when ``bxx`` is empty).

    Only fluid particles (kind <= 2) get a value; others get 0.  ``y_lo``/``y_hi`` are the
    plate positions (m).
    """
    n = ptr.shape[0] - 1
    for i in range(n):
        acc = 0.0
        if kind[i] <= 2:
            for k in range(ptr[i], ptr[i + 1]):
                j = idx[k]
                if kind[j] < wall_lo or kind[j] > wall_hi:
                    continue
                rij = r[k]
                if rij >= re:
                    continue
                w = re / rij - 1.0
                if y[j] < y_lo:
                    dj = y_lo - y[j]
                    di = y[i] - y_lo
                else:
                    dj = y[j] - y_hi
                    di = y_hi - y[i]
                if di <= 0.0:
                    beta = beta_max
                else:
                    beta = 1.0 + dj / di
                    if beta > beta_max:
                        beta = beta_max
                acc += (beta - 1.0) * w * direction_factor(k, i, dx, dy, r, bxx, bxy, byy)
        out[i] = acc
