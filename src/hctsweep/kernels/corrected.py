"""First-order consistent (renormalised) MPS gradient and divergence (numba kernels).

The plain MPS gradient (paper Eq. 5) and divergence on a neighbour list,

    G_i[phi] = d/n0 * sum_j (phi_j - phi_i) r_ij w_ij / r_ij^2,
    D_i[u]   = d/n0 * sum_j (u_j - u_i) . r_ij w_ij / r_ij^2,

return ``M_i grad phi`` and ``M_i : grad u`` for linear fields, with the moment matrix

    M_i = d/n0 * sum_j r_ij r_ij^T w_ij / r_ij^2,

which is the identity only on a complete perfect lattice.  On a sheared or disordered
arrangement M_i has off-diagonal parts (|M_xy| ~ 0.01 when lattice rows slide past each
other in shear flow), so the plain divergence of the divergence-free plane-Poiseuille field
is O(|M_xy| du/dy) != 0 and the plain gradient of a pressure falling along x has a
spurious y-component.  In a long channel these errors are coherent along the whole
channel (the rows slide in phase) and act as a global mass source (measured in the former
open channel: +-1e-3 u0/d0, i.e. a flow-rate error of +-20 % at the outlet).  The renormalised operators

    grad phi_i = M_i^-1 G_i[phi],        div u_i = tr(M_i^-1 B_i),
    B_i = d/n0 * sum_j (u_j - u_i) r_ij^T w_ij / r_ij^2   (2 x 2),

are exact for linear fields on any arrangement (Randles & Libersky 1996; for MPS the
"corrective matrix" of Khayyer & Gotoh 2011).  Rows whose moment matrix is near-singular
(an isolated particle; eigenvalue ratio below ``MIN_ELLIPTICITY``) fall back to M_i = I,
the plain operator.

``has_mask``/``mask``: only neighbours j with ``mask[j] != 0`` contribute (to M_i as well
as to the sums), as in :mod:`hctsweep.kernels.mps`.  Units as there.
"""

from __future__ import annotations

from numba import prange

from ._jit import njit_parallel

DIM = 2
#: smallest det(M) / (tr(M)/2)^2 (= 4 l1 l2 / (l1 + l2)^2) for which M is inverted
MIN_ELLIPTICITY = 0.05


@njit_parallel
def corrected_gradient(ptr, idx, dx, dy, r, phi, re, n0, has_mask, mask, out_x, out_y):
    """``M_i^-1 G_i[phi]``; fills ``out_x``, ``out_y``."""
    n = ptr.shape[0] - 1
    c = DIM / n0
    for i in prange(n):
        mxx = 0.0
        mxy = 0.0
        myy = 0.0
        gx = 0.0
        gy = 0.0
        phi_i = phi[i]
        for k in range(ptr[i], ptr[i + 1]):
            r_ij = r[k]
            if r_ij < re:
                j = idx[k]
                if has_mask and mask[j] == 0:
                    continue
                f = (re / r_ij - 1.0) / (r_ij * r_ij)
                ex = dx[k]
                ey = dy[k]
                mxx += f * ex * ex
                mxy += f * ex * ey
                myy += f * ey * ey
                dphi = (phi[j] - phi_i) * f
                gx += dphi * ex
                gy += dphi * ey
        mxx *= c
        mxy *= c
        myy *= c
        gx *= c
        gy *= c
        det = mxx * myy - mxy * mxy
        tr = mxx + myy
        if tr > 0.0 and det > MIN_ELLIPTICITY * 0.25 * tr * tr:
            out_x[i] = (myy * gx - mxy * gy) / det
            out_y[i] = (mxx * gy - mxy * gx) / det
        else:
            out_x[i] = gx
            out_y[i] = gy


@njit_parallel
def corrected_divergence(ptr, idx, dx, dy, r, u, v, re, n0, has_mask, mask, out):
    """``tr(M_i^-1 B_i)``; fills ``out``."""
    n = ptr.shape[0] - 1
    c = DIM / n0
    for i in prange(n):
        mxx = 0.0
        mxy = 0.0
        myy = 0.0
        bxx = 0.0
        bxy = 0.0
        byx = 0.0
        byy = 0.0
        u_i = u[i]
        v_i = v[i]
        for k in range(ptr[i], ptr[i + 1]):
            r_ij = r[k]
            if r_ij < re:
                j = idx[k]
                if has_mask and mask[j] == 0:
                    continue
                f = (re / r_ij - 1.0) / (r_ij * r_ij)
                ex = dx[k]
                ey = dy[k]
                mxx += f * ex * ex
                mxy += f * ex * ey
                myy += f * ey * ey
                du = (u[j] - u_i) * f
                dv = (v[j] - v_i) * f
                bxx += du * ex
                bxy += du * ey
                byx += dv * ex
                byy += dv * ey
        det = mxx * myy - mxy * mxy
        tr = mxx + myy
        if tr > 0.0 and det > MIN_ELLIPTICITY * 0.25 * tr * tr:
            # grad u = B M^-1 (the factor c cancels); div = its trace
            out[i] = (bxx * myy - bxy * mxy - byx * mxy + byy * mxx) / det
        else:
            out[i] = c * (bxx + byy)


@njit_parallel
def shift_displacement(ptr, idx, dx, dy, r, re, coef, limit, move, out_x, out_y):
    """Particle shifting ``dr_i = -coef * grad n_i`` for ``move[i] != 0`` (0 elsewhere).

    ``grad n_i = sum_j re r_ij / r_ij^3`` (the gradient of the number density at i,
    pointing towards close neighbours), over all neighbours within ``re``; ``|dr_i|`` is
    capped at ``limit``.
    """
    n = ptr.shape[0] - 1
    for i in prange(n):
        if move[i] == 0:
            out_x[i] = 0.0
            out_y[i] = 0.0
            continue
        gx = 0.0
        gy = 0.0
        for k in range(ptr[i], ptr[i + 1]):
            r_ij = r[k]
            if r_ij < re:
                f = re / (r_ij * r_ij * r_ij)
                gx += f * dx[k]
                gy += f * dy[k]
        sx = -coef * gx
        sy = -coef * gy
        mag = (sx * sx + sy * sy) ** 0.5
        if mag > limit:
            sx *= limit / mag
            sy *= limit / mag
        out_x[i] = sx
        out_y[i] = sy
