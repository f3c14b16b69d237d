"""Sparse-matrix kernels: MPS Laplacian systems in CSR form, and the Jacobi-CG that solves them.

Everything here works on a particle neighbour list in CSR layout (``ptr``, ``idx``, ``r``:
the neighbours j of particle i are ``idx[ptr[i]:ptr[i+1]]`` at distances ``r``), with the
MPS kernel of Koshizuka & Oka, ``w_ij = re/r_ij - 1`` for ``r_ij < re`` and 0 otherwise.
The list may have been built at a radius larger than ``re``: every kernel tests
``r_ij < re`` itself.

The operator is the MPS Laplacian (paper Eq. 6), with a per-pair coefficient,

    lap(phi)_i = 2d/(n0 lambda) * sum_j s_ij (phi_j - phi_i) w_ij,   d = 2,

where ``s_ij`` is the harmonic mean ``2 s_i s_j / (s_i + s_j)`` of a per-particle field
``s`` (the kinematic viscosity in the viscous term; 1 in the pressure equation), which keeps
the matrix symmetric.  The viscous term multiplies each pair coefficient by a direction
weight ``(f_i(e_ij) + f_j(e_ij))/2`` (:func:`laplacian_tensor`; fixed neighbours: ``f_i``),
the pressure equation does not (empty weight arrays).

Each particle has a *role* (int8):

- ``1`` unknown: a row and a column of the matrix;
- ``2`` fixed: its value is prescribed (Dirichlet pressure, wall velocity); as a neighbour of
  an unknown it adds ``s_i w_ij`` to the diagonal and its value to the right-hand side
  (:func:`fixed_neighbour_sum`), never a column.  The pair coefficient of an
  unknown-fixed pair is ``s_i`` (the fixed particle's own ``s`` is not used);
- ``0`` excluded: invisible (dummy particles in both solves).

The matrix built is ``A = shift * I - scale * L`` on the unknowns (``L`` the sum above
without its 2d/(n0 lambda), i.e. ``scale`` carries that factor and any ``dt``), which is
symmetric and, since ``w_ij >= 0``, a diagonally dominant M-matrix.  It is assembled in two
passes (row counts, then fill) straight into CSR arrays with sorted column indices; the
caller turns the counts into a row pointer with one ``cumsum``.

The Jacobi-preconditioned conjugate-gradient kernels :func:`pcg_jacobi` (one right-hand
side, the PPE) and :func:`pcg_jacobi2` (the two velocity components at once, each matrix
row read once per iteration) live here because they consume those CSR arrays directly.  Pass column
indices as ``uint32`` and the row pointer as an unsigned type (``.view`` of scipy's int32
arrays is free): numba then needs no negative-index wraparound in the gathers.
"""

from __future__ import annotations

import numpy as np

from numba import prange

from ._jit import njit, njit_parallel


@njit
def direction_factor(a, i, dx, dy, r, bxx, bxy, byy):
    """``f_i(e) = e^T B_i e`` for the unit vector e of neighbour entry ``a`` of particle i
    (the direction weight of :func:`laplacian_tensor`); 1 when ``bxx`` is empty."""
    if bxx.shape[0] == 0:
        return 1.0
    ex = dx[a] / r[a]
    ey = dy[a] / r[a]
    return bxx[i] * ex * ex + 2.0 * bxy[i] * ex * ey + byy[i] * ey * ey


@njit
def pair_factor(a, i, j, dx, dy, r, bxx, bxy, byy):
    """The symmetric direction weight ``(f_i(e) + f_j(e)) / 2`` of pair (i, j) at entry ``a``
    (f is even in e, so both rows of the pair get the same value); 1 when ``bxx`` is empty."""
    if bxx.shape[0] == 0:
        return 1.0
    ex = dx[a] / r[a]
    ey = dy[a] / r[a]
    return 0.5 * ((bxx[i] + bxx[j]) * ex * ex + 2.0 * (bxy[i] + bxy[j]) * ex * ey + (byy[i] + byy[j]) * ey * ey)


@njit_parallel
def laplacian_tensor(ptr, idx, dx, dy, r, role, re, target, bxx, bxy, byy):
    """Direction weights ``f_i(e) = e^T B_i e`` that make ``sum_j w_ij f_i(e_ij) r_ij r_ij^T
    = target * I`` on each role-1 particle's own neighbours (roles 1 and 2): with
    ``target = 2 / (2d/(n0 lambda))`` the weighted MPS Laplacian is exact for every
    quadratic field whose gradient term cancels (the second moments; d = 2).

    Three equations for (B_xx, B_xy, B_yy) in the fourth moments
    ``Q_pq = sum_j w_ij r_ij**2 e_x**p e_y**q``.  On a perfect lattice B = I.  Where the
    system is singular or B is not positive definite (a particle with few or one-sided
    neighbours), the isotropic weight ``B = (target d / sum_j w_ij r_ij**2) I`` is taken
    (the local second moment); without neighbours B = I.  Others (roles 0, 2) get B = I.
    """
    n = role.shape[0]
    for i in prange(n):
        bxx[i] = 1.0
        bxy[i] = 0.0
        byy[i] = 1.0
        if role[i] != 1:
            continue
        q40 = 0.0
        q31 = 0.0
        q22 = 0.0
        q13 = 0.0
        q04 = 0.0
        for a in range(ptr[i], ptr[i + 1]):
            r_ij = r[a]
            if r_ij >= re or role[idx[a]] == 0:
                continue
            w = (re / r_ij - 1.0) * r_ij * r_ij
            ex = dx[a] / r_ij
            ey = dy[a] / r_ij
            xx = ex * ex
            yy = ey * ey
            xy = ex * ey
            q40 += w * xx * xx
            q31 += w * xx * xy
            q22 += w * xx * yy
            q13 += w * xy * yy
            q04 += w * yy * yy
        s2 = q40 + 2.0 * q22 + q04  # sum_j w_ij r_ij^2
        if s2 <= 0.0:
            continue
        # [q40 2q31 q22; q22 2q13 q04; q31 2q22 q13] (b11, b12, b22) = (target, target, 0)
        a11, a12, a13 = q40, 2.0 * q31, q22
        a21, a22, a23 = q22, 2.0 * q13, q04
        a31, a32, a33 = q31, 2.0 * q22, q13
        det = a11 * (a22 * a33 - a23 * a32) - a12 * (a21 * a33 - a23 * a31) + a13 * (a21 * a32 - a22 * a31)
        ok = abs(det) > 1e-12 * s2 * s2 * s2
        if ok:  # Cramer's rule
            b11 = (target * (a22 * a33 - a23 * a32) - a12 * (target * a33) + a13 * (target * a32)) / det
            b12 = (a11 * (target * a33) - target * (a21 * a33 - a23 * a31) + a13 * (-target * a31)) / det
            b22 = (a11 * (-a32 * target) - a12 * (-a31 * target) + target * (a21 * a32 - a22 * a31)) / det
            ok = b11 > 0.0 and b22 > 0.0 and b11 * b22 - b12 * b12 > 0.0
        if ok:
            bxx[i] = b11
            bxy[i] = b12
            byy[i] = b22
        else:
            iso = 2.0 * target / s2
            bxx[i] = iso
            byy[i] = iso


@njit_parallel
def laplacian_row_counts(ptr, idx, r, role, rows, re, counts):
    """Pass 1: ``counts[k]`` = entries of row k (1 diagonal + unknown neighbours in range).

    ``rows[k]`` is the particle index of unknown k (role 1).
    """
    for k in prange(rows.shape[0]):
        i = rows[k]
        c = 1
        for a in range(ptr[i], ptr[i + 1]):
            if r[a] < re and role[idx[a]] == 1:
                c += 1
        counts[k] = c


@njit_parallel
def laplacian_fill(ptr, idx, dx, dy, r, role, rows, row_of, s, re, scale, shift, diag_add, bxx, bxy, byy, sort,
                   indptr, indices, data):
    """Pass 2: fill the CSR arrays of ``A = shift*I - scale*L + diag(diag_add)`` (see the
    module docstring).  ``bxx``, ``bxy``, ``byy``: direction weights of
    :func:`laplacian_tensor` on every pair coefficient (length 0: none).

    ``row_of[j]`` is the row of particle j (-1 unless role 1); ``indptr`` comes from the
    counts of :func:`laplacian_row_counts`; ``diag_add`` is per particle (length 0: none).
    With ``sort`` the rows come out with sorted column indices, otherwise the diagonal is
    the first entry of each row and the rest in neighbour-list order.
    Returns the number of rows whose diagonal is zero (no neighbour in range, or only
    excluded ones): such a matrix is singular.
    """
    n_empty = 0
    for k in prange(rows.shape[0]):  # rows are independent (each writes its own CSR slice)
        i = rows[k]
        si = s[i]
        start = indptr[k]
        pos = start + 1
        diag = 0.0
        for a in range(ptr[i], ptr[i + 1]):
            r_ij = r[a]
            if r_ij >= re:
                continue
            j = idx[a]
            rj = role[j]
            if rj == 0:
                continue
            w_ij = re / r_ij - 1.0
            if rj == 1:
                sj = s[j]
                c = scale * w_ij * (2.0 * si * sj / (si + sj)) * pair_factor(a, i, j, dx, dy, r, bxx, bxy, byy)
                indices[pos] = row_of[j]
                data[pos] = -c
                pos += 1
            else:
                c = scale * w_ij * si * direction_factor(a, i, dx, dy, r, bxx, bxy, byy)
            diag += c
        if diag == 0.0:
            n_empty += 1
        indices[start] = k
        data[start] = shift + diag
        if diag_add.shape[0] > 0:
            data[start] += diag_add[i]
        if sort:
            # insertion sort of the row by column (rows are short: ~12-45 entries)
            for p in range(start + 1, pos):
                col = indices[p]
                val = data[p]
                q = p - 1
                while q >= start and indices[q] > col:
                    indices[q + 1] = indices[q]
                    data[q + 1] = data[q]
                    q -= 1
                indices[q + 1] = col
                data[q + 1] = val
    return n_empty


@njit
def fixed_neighbour_sum(ptr, idx, dx, dy, r, role, rows, s, re, scale, bxx, bxy, byy, values, out):
    """``out[k] = scale * sum_{j fixed} s_i w_ij f_i(e_ij) values[j]`` for unknown k = particle
    rows[k] (f the direction weight, 1 when ``bxx`` is empty).

    The right-hand-side term that prescribed neighbour values (Dirichlet pressure, moving
    walls, inflow particles) contribute to ``A x = b``.
    """
    for k in range(rows.shape[0]):
        i = rows[k]
        acc = 0.0
        for a in range(ptr[i], ptr[i + 1]):
            r_ij = r[a]
            if r_ij < re:
                j = idx[a]
                if role[j] == 2:
                    acc += (re / r_ij - 1.0) * direction_factor(a, i, dx, dy, r, bxx, bxy, byy) * values[j]
        out[k] = scale * s[i] * acc


@njit
def pair_laplacian2(ptr, idx, dx, dy, r, role, s, re, scale, bxx, bxy, byy, u, v, out_u, out_v):
    """Explicit ``scale * sum_j s_ij (phi_j - phi_i) w_ij`` for two fields on role-1 particles
    (times the direction weights, as in :func:`laplacian_fill`).

    Neighbours of role 1 and 2 take part with their values in ``u``, ``v`` (pair coefficient
    as in :func:`laplacian_fill`); other particles get 0.
    """
    n = role.shape[0]
    for i in range(n):
        if role[i] != 1:
            out_u[i] = 0.0
            out_v[i] = 0.0
            continue
        si = s[i]
        ui = u[i]
        vi = v[i]
        au = 0.0
        av = 0.0
        for a in range(ptr[i], ptr[i + 1]):
            r_ij = r[a]
            if r_ij >= re:
                continue
            j = idx[a]
            rj = role[j]
            if rj == 0:
                continue
            w_ij = re / r_ij - 1.0
            if rj == 1:
                sj = s[j]
                c = w_ij * (2.0 * si * sj / (si + sj)) * pair_factor(a, i, j, dx, dy, r, bxx, bxy, byy)
            else:
                c = w_ij * si * direction_factor(a, i, dx, dy, r, bxx, bxy, byy)
            au += c * (u[j] - ui)
            av += c * (v[j] - vi)
        out_u[i] = scale * au
        out_v[i] = scale * av


@njit
def csr_residual_norm(indptr, indices, data, b, x):
    """``||b - A x||_2 / ||b||_2`` (0 if ``b`` is 0)."""
    num = 0.0
    den = 0.0
    for i in range(b.shape[0]):
        acc = 0.0
        for a in range(indptr[i], indptr[i + 1]):
            acc += data[a] * x[indices[a]]
        d = b[i] - acc
        num += d * d
        den += b[i] * b[i]
    return np.sqrt(num / den) if den > 0.0 else 0.0


@njit
def _inverse_diagonal(indptr, indices, data, dinv):
    for i in range(dinv.shape[0]):
        d = 0.0
        for a in range(indptr[i], indptr[i + 1]):
            if indices[a] == i:
                d = data[a]
        dinv[i] = 1.0 / d


@njit
def _restart(indptr, indices, data, b, x, dinv, r, z, p):
    """r = b - A x, z = D^-1 r, p = z; returns (r.r, r.z)."""
    rr = 0.0
    rz = 0.0
    for i in range(b.shape[0]):
        acc = 0.0
        for a in range(indptr[i], indptr[i + 1]):
            acc += data[a] * x[indices[a]]
        ri = b[i] - acc
        r[i] = ri
        zi = dinv[i] * ri
        z[i] = zi
        p[i] = zi
        rr += ri * ri
        rz += ri * zi
    return rr, rz


MAX_RESTARTS = 5


@njit
def pcg_jacobi(indptr, indices, data, b, x, rtol, maxiter, out):
    """Jacobi-preconditioned CG for ``A x = b`` (``A`` CSR, symmetric positive definite).

    ``x`` holds the initial guess and is overwritten.  Stops when ``||b - A x|| <= rtol ||b||``:
    whenever the recursive residual meets the tolerance the true one is recomputed, and CG
    restarts from it if it does not (at most ``MAX_RESTARTS`` times; a start far from the
    solution makes the two drift apart).  ``out[0]`` gets the iterations, ``out[1]`` the true
    relative residual.  Returns 1 if the tolerance was missed (``maxiter`` reached or
    breakdown), else 0.
    """
    n = b.shape[0]
    dinv = np.empty(n)
    _inverse_diagonal(indptr, indices, data, dinv)
    r = np.empty(n)
    z = np.empty(n)
    p = np.empty(n)
    q = np.empty(n)
    bb = 0.0
    for i in range(n):
        bb += b[i] * b[i]
    if bb == 0.0:
        x[:] = 0.0
        out[0] = 0.0
        out[1] = 0.0
        return 0
    rr, rz = _restart(indptr, indices, data, b, x, dinv, r, z, p)
    tol2 = rtol * rtol * bb
    conv = rr <= tol2
    it = 0
    restarts = 0
    while not conv and it < maxiter:
        it += 1
        pq = 0.0
        for i in range(n):
            acc = 0.0
            for a in range(indptr[i], indptr[i + 1]):
                acc += data[a] * p[indices[a]]
            q[i] = acc
            pq += p[i] * acc
        if not pq > 0.0:
            break  # breakdown: A not positive definite
        alpha = rz / pq
        rr = 0.0
        rz_new = 0.0
        for i in range(n):
            x[i] += alpha * p[i]
            ri = r[i] - alpha * q[i]
            r[i] = ri
            zi = dinv[i] * ri
            z[i] = zi
            rr += ri * ri
            rz_new += ri * zi
        if rr <= tol2:
            # the recursive residual drifts from the true one when the start was far off
            # (||r0|| >> ||b||): check, and restart from the true residual if needed
            rr, rz = _restart(indptr, indices, data, b, x, dinv, r, z, p)
            if rr <= tol2 or restarts >= MAX_RESTARTS:
                conv = rr <= tol2
                break
            restarts += 1
            continue
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            p[i] = z[i] + beta * p[i]
    res = csr_residual_norm(indptr, indices, data, b, x)
    out[0] = it
    out[1] = res
    return 0 if (conv and res <= rtol * (1.0 + 1e-9)) else 1


@njit_parallel
def pcg_jacobi2(indptr, indices, data, bu, bv, xu, xv, rtol, maxiter, out):
    """:func:`pcg_jacobi` for two right-hand sides (velocity components) in one pass.

    Each matrix row is read once per iteration for both components; a component that has
    converged is frozen while the other goes on.  The row loops run on numba's threads
    (``prange``; measured on a viscous system of the plasma channel at d0 = 0.25 um, 12 960
    rows, 16 iterations: 6.4 ms serial, 4.3 ms on 2 threads, 6.6 ms on 1; the reductions'
    summation order depends on the thread count).  ``out`` = (iterations u, iterations v,
    true residual u, true residual v).  Returns the number of components that missed the
    tolerance.
    """
    n = bu.shape[0]
    dinv = np.empty(n)
    _inverse_diagonal(indptr, indices, data, dinv)
    ru = np.empty(n)
    rv = np.empty(n)
    zu = np.empty(n)
    zv = np.empty(n)
    pu = np.empty(n)
    pv = np.empty(n)
    qu = np.empty(n)
    qv = np.empty(n)
    bbu = 0.0
    bbv = 0.0
    for i in range(n):
        bbu += bu[i] * bu[i]
        bbv += bv[i] * bv[i]
    if bbu == 0.0:
        xu[:] = 0.0
    if bbv == 0.0:
        xv[:] = 0.0
    tolu = rtol * rtol * bbu
    tolv = rtol * rtol * bbv
    rru, rzu = _restart(indptr, indices, data, bu, xu, dinv, ru, zu, pu)
    rrv, rzv = _restart(indptr, indices, data, bv, xv, dinv, rv, zv, pv)
    conv_u = rru <= tolu
    conv_v = rrv <= tolv
    act_u = not conv_u
    act_v = not conv_v
    it = 0
    it_u = 0
    it_v = 0
    restarts_u = 0
    restarts_v = 0
    while (act_u or act_v) and it < maxiter:
        it += 1
        pqu = 0.0
        pqv = 0.0
        for i in prange(n):
            au = 0.0
            av = 0.0
            for a in range(indptr[i], indptr[i + 1]):
                j = indices[a]
                a_ij = data[a]
                au += a_ij * pu[j]
                av += a_ij * pv[j]
            qu[i] = au
            qv[i] = av
            pqu += pu[i] * au
            pqv += pv[i] * av
        if act_u:
            it_u = it
            if not pqu > 0.0:
                act_u = False  # breakdown
            else:
                alpha = rzu / pqu
                rru = 0.0
                rz_new = 0.0
                for i in prange(n):
                    xu[i] += alpha * pu[i]
                    r1 = ru[i] - alpha * qu[i]
                    ru[i] = r1
                    z1 = dinv[i] * r1
                    zu[i] = z1
                    rru += r1 * r1
                    rz_new += r1 * z1
                if rru <= tolu:
                    rru, rzu = _restart(indptr, indices, data, bu, xu, dinv, ru, zu, pu)
                    if rru <= tolu or restarts_u >= MAX_RESTARTS:
                        conv_u = rru <= tolu
                        act_u = False
                    restarts_u += 1
                else:
                    beta = rz_new / rzu
                    rzu = rz_new
                    for i in range(n):
                        pu[i] = zu[i] + beta * pu[i]
        if act_v:
            it_v = it
            if not pqv > 0.0:
                act_v = False
            else:
                alpha = rzv / pqv
                rrv = 0.0
                rz_new = 0.0
                for i in prange(n):
                    xv[i] += alpha * pv[i]
                    r2 = rv[i] - alpha * qv[i]
                    rv[i] = r2
                    z2 = dinv[i] * r2
                    zv[i] = z2
                    rrv += r2 * r2
                    rz_new += r2 * z2
                if rrv <= tolv:
                    rrv, rzv = _restart(indptr, indices, data, bv, xv, dinv, rv, zv, pv)
                    if rrv <= tolv or restarts_v >= MAX_RESTARTS:
                        conv_v = rrv <= tolv
                        act_v = False
                    restarts_v += 1
                else:
                    beta = rz_new / rzv
                    rzv = rz_new
                    for i in range(n):
                        pv[i] = zv[i] + beta * pv[i]
    res_u = csr_residual_norm(indptr, indices, data, bu, xu)
    res_v = csr_residual_norm(indptr, indices, data, bv, xv)
    out[0] = it_u
    out[1] = it_v
    out[2] = res_u
    out[3] = res_v
    n_fail = 0
    if not (conv_u and res_u <= rtol * (1.0 + 1e-9)):
        n_fail += 1
    if not (conv_v and res_v <= rtol * (1.0 + 1e-9)):
        n_fail += 1
    return n_fail
