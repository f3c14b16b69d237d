"""Kernels of the membrane-fluid coupling: ring unwrapping, Gauss-Newton spring stiffness,
ring-banded Cholesky, and the coupled CG of the implicit integrator.

Local membrane numbering: the membrane particles of all rings in ring order (node ``a`` of
the concatenated rings is particle ``idx[a]``); ring ``r`` owns ``ring_ptr[r]:ring_ptr[r+1]``.

Stiffness storage (``band``, shape (M, 5, 2, 2)): ``band[a, o]`` is the 2x2 block coupling
node ``a`` (row) with the node ``o - 2`` places further along its ring (cyclic), both
velocity components; stretch springs (Eq. 1) couple nearest neighbours, bending elements
(Eq. 2) the two ends of a node triple, so offsets -2..2 cover the whole pattern.  The
blocks are the Gauss-Newton (SPD) stiffness of the spring energy at the current positions:

- stretch spring (i, j), unit vector n, length l:
  ``k_l/l0**2 * (n n^T + max(0, 1 - l0/l) (I - n n^T))`` -- the exact Hessian with the
  geometric term kept only under tension, where it is positive;
- bending element at node i (neighbours p, q): ``k_b * grad(g) grad(g)^T`` with
  ``g = tan(theta/2)``, theta the signed turning angle (E_b = k_b/2 g**2).

Units: positions m; stiffness N/m (per unit depth) times the caller's ``scale``
(dt**2/m_i for the implicit velocity system, dimensionless then).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from ._jit import njit, njit_parallel

#: offsets along a ring covered by ``band`` (node a couples with a-2 .. a+2)
BAND_OFFSETS = 5
#: half-bandwidth (in dofs) of a ring's matrix in the folded node order (see ``fold_position``)
HALF_BAND = 11


@njit
def unwrap_rings(x, y, idx, ring_ptr, period, xm, ym):
    """Ring coordinates without periodic jumps: node k of a ring is placed at the minimum
    image of its particle relative to node k - 1 (x only; ``period`` 0 = not periodic)."""
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        a1 = ring_ptr[r + 1]
        xm[a0] = x[idx[a0]]
        ym[a0] = y[idx[a0]]
        for a in range(a0 + 1, a1):
            dx = x[idx[a]] - x[idx[a - 1]]
            if period > 0.0:
                dx -= period * np.floor(dx / period + 0.5)
            xm[a] = xm[a - 1] + dx
            ym[a] = y[idx[a]]


@njit
def _add_block(band, a, o, s, h00, h01, h10, h11):
    band[a, o, 0, 0] += s * h00
    band[a, o, 0, 1] += s * h01
    band[a, o, 1, 0] += s * h10
    band[a, o, 1, 1] += s * h11


@njit
def gauss_newton_band(xm, ym, ring_ptr, l0, k_l, k_b, scale, band):
    """Fill ``band`` (zeroed here) with ``scale`` x the Gauss-Newton spring stiffness (module doc)."""
    band[:] = 0.0
    c = k_l / (l0 * l0)
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        n = ring_ptr[r + 1] - a0
        for k in range(n):
            i = a0 + k
            j = a0 + (k + 1) % n
            dx = xm[j] - xm[i]
            dy = ym[j] - ym[i]
            ell = np.sqrt(dx * dx + dy * dy)
            nx = dx / ell
            ny = dy / ell
            t = 1.0 - l0 / ell
            if t < 0.0:
                t = 0.0
            h00 = c * (nx * nx + t * (1.0 - nx * nx))
            h01 = c * (nx * ny - t * nx * ny)
            h11 = c * (ny * ny + t * (1.0 - ny * ny))
            _add_block(band, i, 2, scale, h00, h01, h01, h11)
            _add_block(band, j, 2, scale, h00, h01, h01, h11)
            _add_block(band, i, 3, -scale, h00, h01, h01, h11)
            _add_block(band, j, 1, -scale, h00, h01, h01, h11)
        g = np.empty(6)
        for k in range(n):
            p = a0 + (k - 1) % n
            i = a0 + k
            q = a0 + (k + 1) % n
            ax = xm[i] - xm[p]
            ay = ym[i] - ym[p]
            bx = xm[q] - xm[i]
            by = ym[q] - ym[i]
            la2 = ax * ax + ay * ay
            lb2 = bx * bx + by * by
            theta = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
            tg = np.tan(0.5 * theta)
            dg = 0.5 * (1.0 + tg * tg)  # d tan(theta/2) / d theta
            # d theta / d a = (a_y, -a_x)/|a|^2 ; d theta / d b = (-b_y, b_x)/|b|^2
            tax = ay / la2
            tay = -ax / la2
            tbx = -by / lb2
            tby = bx / lb2
            g[0] = -dg * tax  # node p
            g[1] = -dg * tay
            g[2] = dg * (tax - tbx)  # node i
            g[3] = dg * (tay - tby)
            g[4] = dg * tbx  # node q
            g[5] = dg * tby
            for u in range(3):
                nu_ = p if u == 0 else (i if u == 1 else q)
                for v in range(3):
                    o = v - u + 2
                    _add_block(band, nu_, o, scale * k_b, g[2 * u] * g[2 * v], g[2 * u] * g[2 * v + 1],
                               g[2 * u + 1] * g[2 * v], g[2 * u + 1] * g[2 * v + 1])


@njit
def fold_position(k, n):
    """Position of ring node k in the folded order 0, n-1, 1, n-2, 2, ...: ring neighbours
    up to 2 apart (also across the seam) end up at most 4 positions apart, so the ring's
    matrix is banded without the cyclic corner blocks."""
    if 2 * k < n:
        return 2 * k
    return 2 * (n - 1 - k) + 1


@njit
def ring_cholesky(indptr, indices, data, mrow, ring_ptr, band, row_pos, chol):
    """Banded Cholesky factors (lower, half-bandwidth HALF_BAND) of each ring's block
    ``A_rr + K_rr`` in the folded dof order (dof 2*pos + c, c = component).

    ``A_rr``: the entries of the CSR viscous matrix between membrane rows of the same ring
    that fall inside the band; ``row_pos[row]`` is the folded dof/2 position of a membrane
    row within its ring, -1 for other rows (caller-filled scratch: set here, reset after).
    ``chol``: (2 M, HALF_BAND + 1), ``chol[d, w + e - d]`` = L[d, e] for e in [d - w, d].
    Returns 0, or 1 + the ring index whose block was not positive definite.
    """
    w = HALF_BAND
    chol[:] = 0.0
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        n = ring_ptr[r + 1] - a0
        base = 2 * a0
        for k in range(n):
            row_pos[mrow[a0 + k]] = fold_position(k, n)
        # assemble the lower band of this ring's block into chol (then factor in place)
        for k in range(n):
            a = a0 + k
            pa = fold_position(k, n)
            ra = mrow[a]
            # viscous entries (same value for both components)
            for t in range(indptr[ra], indptr[ra + 1]):
                rb = indices[t]
                pb = row_pos[rb]
                if pb < 0 or pb > pa or 2 * (pa - pb) > w:
                    continue
                for c in range(2):
                    d = 2 * pa + c
                    e = 2 * pb + c
                    if e <= d and d - e <= w:
                        chol[base + d, w + e - d] += data[t]
            for o in range(BAND_OFFSETS):
                kb = (k + o - 2) % n
                pb = fold_position(kb, n)
                for c1 in range(2):
                    for c2 in range(2):
                        d = 2 * pa + c1
                        e = 2 * pb + c2
                        if e <= d:
                            chol[base + d, w + e - d] += band[a, o, c1, c2]
        for k in range(n):
            row_pos[mrow[a0 + k]] = -1
        # in-place banded Cholesky on dofs base .. base + 2n
        m = 2 * n
        for d in range(m):
            lo = d - w if d - w > 0 else 0
            for e in range(lo, d + 1):
                s = chol[base + d, w + e - d]
                lo2 = lo if lo > e - w else e - w
                for f in range(lo2, e):
                    s -= chol[base + d, w + f - d] * chol[base + e, w + f - e]
                if e == d:
                    if not s > 0.0:
                        return 1 + r
                    chol[base + d, w] = np.sqrt(s)
                else:
                    chol[base + d, w + e - d] = s / chol[base + e, w]
    return 0


@njit
def _ring_solve_one(r, mrow, ring_ptr, cf, ru, rv, zu, zv, tmp):
    """Ring ``r``'s part of :func:`ring_solve` (scratch: its own rows of ``tmp``)."""
    w = HALF_BAND
    ww = w + 1
    a0 = ring_ptr[r]
    nr = ring_ptr[r + 1] - a0
    base = 2 * a0
    m = 2 * nr
    for k in range(nr):
        pos = fold_position(k, nr)
        tmp[base + 2 * pos] = ru[mrow[a0 + k]]
        tmp[base + 2 * pos + 1] = rv[mrow[a0 + k]]
    for d in range(m):  # forward: L y = r
        row = (base + d) * ww + w - d  # L[d, e] = cf[row + e] (e local to the ring)
        s = tmp[base + d]
        lo = d - w if d - w > 0 else 0
        for e in range(lo, d):
            s -= cf[row + e] * tmp[base + e]
        tmp[base + d] = s / cf[row + d]
    for d in range(m - 1, -1, -1):  # backward: L^T z = y
        s = tmp[base + d]
        hi = d + w if d + w < m - 1 else m - 1
        for e in range(d + 1, hi + 1):
            s -= cf[(base + e) * ww + w + d - e] * tmp[base + e]
        tmp[base + d] = s / cf[(base + d) * ww + w]
    for k in range(nr):
        pos = fold_position(k, nr)
        zu[mrow[a0 + k]] = tmp[base + 2 * pos]
        zv[mrow[a0 + k]] = tmp[base + 2 * pos + 1]


@njit
def ring_solve(mrow, ring_ptr, chol, ru, rv, zu, zv, tmp):
    """zu, zv on the membrane rows = the rings' banded-Cholesky solves of ru, rv there
    (``tmp``: scratch of ``chol.shape[0]`` entries; ring r uses the rows of its dofs).

    (``chol`` is read through a flat view with the row offset hoisted out of the inner
    loops: measured 0.21 -> 0.14 ms for 16 rings of 76 nodes, the same result bit for bit.)
    """
    cf = chol.ravel()
    for r in range(ring_ptr.shape[0] - 1):
        _ring_solve_one(r, mrow, ring_ptr, cf, ru, rv, zu, zv, tmp)


@njit
def _rank1_one(r, mrow, ring_ptr, gvec, hvec, crank, den, zu, zv):
    """Sherman-Morrison on ring ``r``: turn z = B^-1 r (on its rows, from
    :func:`_ring_solve_one`) into (B + c g g^T)^-1 r, with h = B^-1 g and den = 1 + c g.h
    precomputed."""
    c = crank[r]
    if c == 0.0:
        return
    a0 = ring_ptr[r]
    a1 = ring_ptr[r + 1]
    gz = 0.0
    for a in range(a0, a1):
        gz += gvec[a, 0] * zu[mrow[a]] + gvec[a, 1] * zv[mrow[a]]
    f = c * gz / den[r]
    for a in range(a0, a1):
        zu[mrow[a]] -= f * hvec[a, 0]
        zv[mrow[a]] -= f * hvec[a, 1]


@njit
def _ring_matvec_one(r, mrow, ring_ptr, band, gvec, crank, pu, pv, qu, qv):
    """Add ring ``r``'s stiffness (band and rank-1 area term) times p to q on its rows."""
    a0 = ring_ptr[r]
    nr = ring_ptr[r + 1] - a0
    for k in range(nr):
        a = a0 + k
        ra = mrow[a]
        su = 0.0
        sv = 0.0
        for o in range(BAND_OFFSETS):
            rb = mrow[a0 + (k + o - 2) % nr]
            su += band[a, o, 0, 0] * pu[rb] + band[a, o, 0, 1] * pv[rb]
            sv += band[a, o, 1, 0] * pu[rb] + band[a, o, 1, 1] * pv[rb]
        qu[ra] += su
        qv[ra] += sv
    c = crank[r]
    if c != 0.0:
        gp = 0.0
        for a in range(a0, a0 + nr):
            gp += gvec[a, 0] * pu[mrow[a]] + gvec[a, 1] * pv[mrow[a]]
        for a in range(a0, a0 + nr):
            qu[mrow[a]] += c * gp * gvec[a, 0]
            qv[mrow[a]] += c * gp * gvec[a, 1]


#: fixed number of row chunks of the coupled CG's loops: every reduction sums each chunk in
#: row order, then the chunks (and the rings) in order, so the result does not depend on how
#: many threads share the chunks (bit-identical with 1 and 2 threads)
N_CHUNKS = 64


@njit
def _chunk_bounds(c, n):
    return c * n // N_CHUNKS, (c + 1) * n // N_CHUNKS


@njit
def _csr_chunk(c, indptr, indices, data, is_mem, pu, pv, qu, qv):
    """q = A p on chunk c's rows (both components); returns p.q over its non-membrane rows
    (their q is complete here)."""
    lo, hi = _chunk_bounds(c, pu.shape[0])
    acc = 0.0
    for i in range(lo, hi):
        au = 0.0
        av = 0.0
        for t in range(indptr[i], indptr[i + 1]):
            j = indices[t]
            au += data[t] * pu[j]
            av += data[t] * pv[j]
        qu[i] = au
        qv[i] = av
        if not is_mem[i]:
            acc += pu[i] * au + pv[i] * av
    return acc


@njit
def _ring_dot(r, mrow, ring_ptr, au, av, bu, bv):
    """a.b over ring r's rows (both components)."""
    acc = 0.0
    for a in range(ring_ptr[r], ring_ptr[r + 1]):
        ra = mrow[a]
        acc += au[ra] * bu[ra] + av[ra] * bv[ra]
    return acc


@njit
def _ring_chunk(r, mrow, ring_ptr, band, gvec, crank, pu, pv, qu, qv):
    """Ring r's stiffness added to q on its rows; returns p.q over them."""
    _ring_matvec_one(r, mrow, ring_ptr, band, gvec, crank, pu, pv, qu, qv)
    return _ring_dot(r, mrow, ring_ptr, pu, pv, qu, qv)


@njit
def _update_chunk(c, alpha, dinv, is_mem, pu, pv, qu, qv, xu, xv, ru, rv, zu, zv, rr_part, rz_part):
    """x += alpha p, r -= alpha q and the Jacobi part of the preconditioner z = D^-1 r on
    chunk c's rows; r.r into ``rr_part[c]``, r.z over the non-membrane rows into
    ``rz_part[c]`` (the rings' rows are preconditioned by :func:`_ring_solve_chunk`)."""
    lo, hi = _chunk_bounds(c, pu.shape[0])
    rr = 0.0
    rz = 0.0
    for i in range(lo, hi):
        xu[i] += alpha * pu[i]
        xv[i] += alpha * pv[i]
        r1 = ru[i] - alpha * qu[i]
        r2 = rv[i] - alpha * qv[i]
        ru[i] = r1
        rv[i] = r2
        rr += r1 * r1 + r2 * r2
        z1 = dinv[i] * r1
        z2 = dinv[i] * r2
        zu[i] = z1
        zv[i] = z2
        if not is_mem[i]:
            rz += r1 * z1 + r2 * z2
    rr_part[c] = rr
    rz_part[c] = rz


@njit
def _ring_solve_chunk(r, mrow, ring_ptr, cf, gvec, hvec, crank, den, ru, rv, zu, zv, tmp):
    """Ring r's exact block inverse on its rows (z there); returns r.z over them."""
    _ring_solve_one(r, mrow, ring_ptr, cf, ru, rv, zu, zv, tmp)
    _rank1_one(r, mrow, ring_ptr, gvec, hvec, crank, den, zu, zv)
    return _ring_dot(r, mrow, ring_ptr, ru, rv, zu, zv)


@njit
def _p_chunk(c, beta, zu, zv, pu, pv):
    lo, hi = _chunk_bounds(c, pu.shape[0])
    for i in range(lo, hi):
        pu[i] = zu[i] + beta * pu[i]
        pv[i] = zv[i] + beta * pv[i]


@njit
def _sum_parts(part, rpart):
    s = 0.0
    for c in range(part.shape[0]):
        s += part[c]
    for r in range(rpart.shape[0]):
        s += rpart[r]
    return s


# Each pass below runs its chunks (or rings) on numba's threads when ``par`` is true and in
# a plain loop otherwise: the arithmetic is the same, and one thread is spared the cost of
# starting a parallel region (about five per CG iteration).
@njit_parallel
def _matvec_dot(par, indptr, indices, data, is_mem, mrow, ring_ptr, band, gvec, crank, pu, pv, qu, qv, part,
                rpart):
    """q = (A + K) p; returns p.q (chunk-ordered sum)."""
    if par:
        for c in prange(N_CHUNKS):
            part[c] = _csr_chunk(c, indptr, indices, data, is_mem, pu, pv, qu, qv)
        for r in prange(ring_ptr.shape[0] - 1):
            rpart[r] = _ring_chunk(r, mrow, ring_ptr, band, gvec, crank, pu, pv, qu, qv)
    else:
        for c in range(N_CHUNKS):
            part[c] = _csr_chunk(c, indptr, indices, data, is_mem, pu, pv, qu, qv)
        for r in range(ring_ptr.shape[0] - 1):
            rpart[r] = _ring_chunk(r, mrow, ring_ptr, band, gvec, crank, pu, pv, qu, qv)
    return _sum_parts(part, rpart)


@njit_parallel
def _update_and_jacobi(par, alpha, dinv, is_mem, pu, pv, qu, qv, xu, xv, ru, rv, zu, zv, rr_part, rz_part):
    """:func:`_update_chunk` on every chunk; returns r.r (chunk-ordered sum)."""
    if par:
        for c in prange(N_CHUNKS):
            _update_chunk(c, alpha, dinv, is_mem, pu, pv, qu, qv, xu, xv, ru, rv, zu, zv, rr_part, rz_part)
    else:
        for c in range(N_CHUNKS):
            _update_chunk(c, alpha, dinv, is_mem, pu, pv, qu, qv, xu, xv, ru, rv, zu, zv, rr_part, rz_part)
    s = 0.0
    for c in range(N_CHUNKS):
        s += rr_part[c]
    return s


@njit_parallel
def _ring_precondition(par, mrow, ring_ptr, cf, gvec, hvec, crank, den, ru, rv, zu, zv, tmp, rz_part, rpart):
    """The rings' block inverses on their rows; returns r.z (the fluid rows' partial sums
    ``rz_part`` from the Jacobi pass, then the rings')."""
    if par:
        for r in prange(ring_ptr.shape[0] - 1):
            rpart[r] = _ring_solve_chunk(r, mrow, ring_ptr, cf, gvec, hvec, crank, den, ru, rv, zu, zv, tmp)
    else:
        for r in range(ring_ptr.shape[0] - 1):
            rpart[r] = _ring_solve_chunk(r, mrow, ring_ptr, cf, gvec, hvec, crank, den, ru, rv, zu, zv, tmp)
    return _sum_parts(rz_part, rpart)


@njit_parallel
def _update_p(par, beta, zu, zv, pu, pv):
    if par:
        for c in prange(N_CHUNKS):
            _p_chunk(c, beta, zu, zv, pu, pv)
    else:
        for c in range(N_CHUNKS):
            _p_chunk(c, beta, zu, zv, pu, pv)


@njit
def coupled_residual_norm2(par, indptr, indices, data, mrow, ring_ptr, band, gvec, crank, bu, bv, xu, xv):
    """||b - (A + K) x||² (chunk-ordered sums, as in :func:`coupled_pcg`; ``par``: on the threads)."""
    n = bu.shape[0]
    qu = np.empty(n)
    qv = np.empty(n)
    part = np.empty(N_CHUNKS)
    _matvec_dot(par, indptr, indices, data, np.zeros(n, np.bool_), mrow, ring_ptr, band, gvec, crank, xu, xv, qu, qv,
                part, np.empty(ring_ptr.shape[0] - 1))
    for c in range(N_CHUNKS):
        lo, hi = _chunk_bounds(c, n)
        acc = 0.0
        for i in range(lo, hi):
            acc += (bu[i] - qu[i]) ** 2 + (bv[i] - qv[i]) ** 2
        part[c] = acc
    s = 0.0
    for c in range(N_CHUNKS):
        s += part[c]
    return s


@njit
def coupled_pcg(par, indptr, indices, data, mrow, ring_ptr, band, chol, gvec, hvec, crank, den, bu, bv, xu, xv, rtol,
                maxiter, out):
    """PCG for ``[A + K_uu, K_uv; K_vu, A + K_vv] [xu; xv] = [bu; bv]`` (``A`` the CSR
    viscous matrix shared by both components, ``K`` the ring-banded stiffness on the
    membrane rows ``mrow`` plus the rank-1 area terms ``crank[r] g_r g_r^T``),
    preconditioned by Jacobi on fluid rows and the exact inverse of each ring's block on
    membrane rows.

    With ``par`` (the caller's: more than one numba thread) the row loops run on the threads in :data:`N_CHUNKS`
    fixed chunks (the ring loops one ring per task); every dot product adds the chunks' and
    rings' partial sums in a fixed order, so the iterates are the same bit for bit at any
    thread count.  Stops when ``||r|| <= rtol ||b||`` (both components together); ``xu``,
    ``xv`` hold the guess and are overwritten.  ``out`` = (iterations, true relative
    residual).  Returns 0 if converged, 1 otherwise.
    """
    n = bu.shape[0]
    nring = ring_ptr.shape[0] - 1
    dinv = np.empty(n)
    for i in range(n):
        dd = 0.0
        for t in range(indptr[i], indptr[i + 1]):
            if indices[t] == i:
                dd = data[t]
        dinv[i] = 1.0 / dd
    is_mem = np.zeros(n, np.bool_)
    for a in range(mrow.shape[0]):
        is_mem[mrow[a]] = True
    cf = chol.ravel()
    ru = np.empty(n)
    rv = np.empty(n)
    zu = np.empty(n)
    zv = np.empty(n)
    pu = np.empty(n)
    pv = np.empty(n)
    qu = np.empty(n)
    qv = np.empty(n)
    tmp = np.empty(chol.shape[0])
    part = np.empty(N_CHUNKS)
    rz_part = np.empty(N_CHUNKS)
    rpart = np.empty(nring)
    bb = 0.0
    for i in range(n):
        bb += bu[i] * bu[i] + bv[i] * bv[i]
    if bb == 0.0:
        xu[:] = 0.0
        xv[:] = 0.0
        out[0] = 0
        out[1] = 0.0
        return 0
    tol2 = rtol * rtol * bb
    # r = b - (A + K) x, and its Jacobi part z = D^-1 r, through the update pass: from r = b
    # with q = (A + K) x, alpha = 1 and p = 0 (so x stays)
    _matvec_dot(par, indptr, indices, data, is_mem, mrow, ring_ptr, band, gvec, crank, xu, xv, qu, qv, part, rpart)
    ru[:] = bu
    rv[:] = bv
    pu[:] = 0.0
    pv[:] = 0.0
    rr = _update_and_jacobi(par, 1.0, dinv, is_mem, pu, pv, qu, qv, xu, xv, ru, rv, zu, zv, part, rz_part)
    it = 0
    if rr > tol2:
        rz = _ring_precondition(par, mrow, ring_ptr, cf, gvec, hvec, crank, den, ru, rv, zu, zv, tmp, rz_part, rpart)
        pu[:] = zu
        pv[:] = zv
        while it < maxiter:
            it += 1
            pq = _matvec_dot(par, indptr, indices, data, is_mem, mrow, ring_ptr, band, gvec, crank, pu, pv, qu, qv,
                             part, rpart)
            if not pq > 0.0:
                break
            alpha = rz / pq
            rr = _update_and_jacobi(par, alpha, dinv, is_mem, pu, pv, qu, qv, xu, xv, ru, rv, zu, zv, part, rz_part)
            if rr <= tol2:
                break
            rz_new = _ring_precondition(par, mrow, ring_ptr, cf, gvec, hvec, crank, den, ru, rv, zu, zv, tmp, rz_part,
                                        rpart)
            beta = rz_new / rz
            rz = rz_new
            _update_p(par, beta, zu, zv, pu, pv)
    res = np.sqrt(coupled_residual_norm2(par, indptr, indices, data, mrow, ring_ptr, band, gvec, crank, bu, bv, xu,
                                         xv) / bb)
    out[0] = it
    out[1] = res
    return 0 if res <= rtol * 1.01 else 1


@njit
def area_penalty_rank1(xm, ym, ring_ptr, s_ref, k_a, fx, fy, gvec):
    """Area penalty ``k_a/2 ((s - s_ref)/s_ref)**2`` per ring (Eq. 11 form, per-ring s_ref):
    add its forces to fx, fy; gvec[a] = ds/dr_a (the rank-1 stiffness direction).  Returns
    the energy (N m)."""
    energy = 0.0
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        n = ring_ptr[r + 1] - a0
        s = 0.0
        for k in range(n):
            i = a0 + k
            j = a0 + (k + 1) % n
            s += xm[i] * ym[j] - xm[j] * ym[i]
        s *= 0.5
        rel = (s - s_ref[r]) / s_ref[r]
        energy += 0.5 * k_a * rel * rel
        dgds = k_a * rel / s_ref[r]
        for k in range(n):
            p = a0 + (k - 1) % n
            i = a0 + k
            q = a0 + (k + 1) % n
            gx = 0.5 * (ym[q] - ym[p])
            gy = 0.5 * (xm[p] - xm[q])
            gvec[i, 0] = gx
            gvec[i, 1] = gy
            fx[i] -= dgds * gx
            fy[i] -= dgds * gy
    return energy


@njit
def ring_strain_angle(xm, ym, ring_ptr, l0, out_strain, out_angle):
    """Per node a: strain of segment (a, a+1) and signed turning angle at a (rad)."""
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        n = ring_ptr[r + 1] - a0
        for k in range(n):
            p = a0 + (k - 1) % n
            i = a0 + k
            q = a0 + (k + 1) % n
            bx = xm[q] - xm[i]
            by = ym[q] - ym[i]
            ax = xm[i] - xm[p]
            ay = ym[i] - ym[p]
            out_strain[i] = np.sqrt(bx * bx + by * by) / l0 - 1.0
            out_angle[i] = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
