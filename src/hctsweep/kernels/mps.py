"""MPS particle-interaction operators on a CSR neighbour list (numba kernels).

This module owns the discrete MPS operators (Koshizuka & Oka), evaluated row by row over
a neighbour list ``ptr``, ``idx``, ``dx``, ``dy``, ``r`` (see
:class:`hctsweep.mps.neighbors.NeighborList`; ``dx[k] = x_j - x_i`` etc. for ``j = idx[k]``):

- weight ``w_ij = w(|r_ij|) = re/|r_ij| - 1`` for ``|r_ij| < re``, 0 otherwise;
- number density ``n_i = sum_j w_ij``;
- gradient, paper Eq. 5:
  ``grad phi_i = d/n0 * sum_j (phi_j - phi_i) / |r_ij|^2 * r_ij * w_ij``, optionally with
  ``phi_i`` replaced by ``phi_i_min = min(phi_i, min_j phi_j)`` (the usual stability
  variant, which keeps the pressure-gradient force repulsive);
- Laplacian, paper Eq. 6: ``lap phi_i = 2d/(n0*lam) * sum_j (phi_j - phi_i) * w_ij``;
- divergence (for a velocity-divergence PPE source):
  ``div u_i = d/n0 * sum_j ((u_j - u_i) dx_ij + (v_j - v_i) dy_ij) / |r_ij|^2 * w_ij``;

with ``d = 2`` the dimension.  Every sum runs over list entries with ``r_ij < re``
(strictly), so one list built at the largest radius serves all operators.  With
``has_mask`` only neighbours j with ``mask[j] != 0`` contribute (rows are computed for
every i).  A coincident pair (``r_ij = 0``) gives an infinite weight: the caller must not
create one.

Each ``prange`` iteration computes one row with a sequential sum and writes only row i,
so the thread count does not change the results.

Units (SI): r, re in m; n0 dimensionless; lam in m^2; the gradient and divergence are in
[phi]/m, the Laplacian in [phi]/m^2.
"""

from __future__ import annotations

from numba import prange

from ._jit import njit_parallel

#: spatial dimension d of Eqs. 5 and 6
DIM = 2


@njit_parallel
def number_density(ptr, r, re, out):
    """``out[i] = sum_j w_ij`` over entries with ``r_ij < re``."""
    n = ptr.shape[0] - 1
    for i in prange(n):
        acc = 0.0
        for k in range(ptr[i], ptr[i + 1]):
            r_ij = r[k]
            if r_ij < re:
                acc += re / r_ij - 1.0
        out[i] = acc


@njit_parallel
def gradient(ptr, idx, dx, dy, r, phi, re, n0, min_variant, has_mask, mask, out_x, out_y):
    """Eq. 5 (with ``min_variant``: ``phi_j - phi_i_min``); fills ``out_x``, ``out_y``."""
    n = ptr.shape[0] - 1
    c = DIM / n0
    for i in prange(n):
        k0 = ptr[i]
        k1 = ptr[i + 1]
        phi_ref = phi[i]
        if min_variant:
            for k in range(k0, k1):
                if r[k] < re:
                    j = idx[k]
                    if has_mask and mask[j] == 0:
                        continue
                    if phi[j] < phi_ref:
                        phi_ref = phi[j]
        gx = 0.0
        gy = 0.0
        for k in range(k0, k1):
            r_ij = r[k]
            if r_ij < re:
                j = idx[k]
                if has_mask and mask[j] == 0:
                    continue
                w_ij = re / r_ij - 1.0
                f = (phi[j] - phi_ref) * w_ij / (r_ij * r_ij)
                gx += f * dx[k]
                gy += f * dy[k]
        out_x[i] = c * gx
        out_y[i] = c * gy


@njit_parallel
def laplacian(ptr, idx, r, phi, re, n0, lam, has_mask, mask, out):
    """Eq. 6; fills ``out``."""
    n = ptr.shape[0] - 1
    c = 2.0 * DIM / (n0 * lam)
    for i in prange(n):
        phi_i = phi[i]
        acc = 0.0
        for k in range(ptr[i], ptr[i + 1]):
            r_ij = r[k]
            if r_ij < re:
                j = idx[k]
                if has_mask and mask[j] == 0:
                    continue
                acc += (phi[j] - phi_i) * (re / r_ij - 1.0)
        out[i] = c * acc


@njit_parallel
def divergence(ptr, idx, dx, dy, r, u, v, re, n0, has_mask, mask, out):
    """MPS divergence of (u, v) with the Eq. 5 weights; fills ``out``."""
    n = ptr.shape[0] - 1
    c = DIM / n0
    for i in prange(n):
        u_i = u[i]
        v_i = v[i]
        acc = 0.0
        for k in range(ptr[i], ptr[i + 1]):
            r_ij = r[k]
            if r_ij < re:
                j = idx[k]
                if has_mask and mask[j] == 0:
                    continue
                w_ij = re / r_ij - 1.0
                acc += ((u[j] - u_i) * dx[k] + (v[j] - v_i) * dy[k]) * w_ij / (r_ij * r_ij)
        out[i] = c * acc


@njit_parallel
def has_neighbour(ptr, idx, r, flags, re, out):
    """``out[i] = 1`` if particle i has a list neighbour j with ``flags[j] != 0`` and
    ``r_ij < re``, else 0 (``flags``, ``out``: uint8)."""
    n = ptr.shape[0] - 1
    for i in prange(n):
        hit = 0
        for k in range(ptr[i], ptr[i + 1]):
            if r[k] < re and flags[idx[k]] != 0:
                hit = 1
                break
        out[i] = hit
