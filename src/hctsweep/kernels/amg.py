"""AMG-preconditioned CG with the V-cycle in numba, on a hierarchy built by pyamg.

This module owns the solve phase of ``ppe_solver = amg`` for the Gauss-Seidel hierarchies
(``amg_kind`` ``rs`` and ``rs-symmetric``); the setup (coarsening, interpolation, the
coarsest level's pseudo-inverse) stays with pyamg (:mod:`hctsweep.linalg.pressure`).  The cycle
is pyamg's V-cycle used as a preconditioner (``MultilevelSolver.aspreconditioner``), step
for step:

- on level l (from the finest): the pre-smoother on ``x_l = 0`` with right-hand side
  ``b_l``, the residual ``r_l = b_l - A_l x_l``, ``b_{l+1} = R_l r_l``;
- on the coarsest level: ``x_L = pinv(A_L) b_L`` (a dense matrix-vector product);
- back up: ``x_l += P_l x_{l+1}``, then the post-smoother.

Smoothers are Gauss-Seidel sweeps in row order (pyamg's ``gauss_seidel``: ``x_i = (b_i -
sum_{j != i} a_ij x_j) / a_ii``, rows with a zero diagonal skipped), coded per level by
``mode``: 0 one forward sweep, 1 one backward sweep, 2 symmetric (forward, then backward).

What the numba cycle saves against pyamg's: pyamg's preconditioner computes two residual
norms per call that a preconditioner does not need (two extra fine-level products) and
makes a Python call per operation and level.  Measured on one thread on a PPE system of
the paper-resolution Hct 0.49 channel (14 000 unknowns, 5 levels): 1.5 ms per V-cycle
against 2.5-2.8 ms, one solve to rtol 1e-6 (12 iterations) 21-22 ms against 33-37 ms;
on ``benchmarks/bench_solvers.py``'s jittered lattice 1.11 ms against 1.46 ms.

All levels live in concatenated arrays with per-level offsets: level l's matrix A has row
pointers ``a_ptr[a_po[l] : a_po[l] + n_l + 1]`` (local to its own ``a_ind``/``a_dat``
range starting at ``a_eo[l]``); the same for P (n_l rows) and R (n_{l+1} rows); vectors
of level l start at ``vo[l]`` (``vo[l+1] - vo[l] = n_l``).  Row pointers are uint64 and
column indices uint32: numba then gathers without its negative-index check (a forward
Gauss-Seidel sweep of the finest level, 14 000 rows: 0.24 ms against 0.43 ms with signed
indices and 0.29 ms for pyamg's C++ sweep).  ``cinv`` is the coarsest
level's dense pseudo-inverse (row-major, n_L x n_L).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from ._jit import njit, njit_parallel
from .assembly import csr_residual_norm


@njit
def _gs_sweep(ptr, ind, dat, x, b, backward):
    """One Gauss-Seidel sweep of ``A x = b`` (one level's CSR arrays and vectors)."""
    n = x.shape[0]
    for k in range(n):
        i = n - 1 - k if backward else k
        rsum = 0.0
        diag = 0.0
        for t in range(ptr[i], ptr[i + 1]):
            j = ind[t]
            a = dat[t]
            if j == i:
                diag = a
            else:
                rsum += a * x[j]
        if diag != 0.0:
            x[i] = (b[i] - rsum) / diag


@njit
def _smooth(mode, ptr, ind, dat, x, b):
    if mode == 0:
        _gs_sweep(ptr, ind, dat, x, b, False)
    elif mode == 1:
        _gs_sweep(ptr, ind, dat, x, b, True)
    else:
        _gs_sweep(ptr, ind, dat, x, b, False)
        _gs_sweep(ptr, ind, dat, x, b, True)


@njit
def _spmv(ptr, ind, dat, x, y):
    """y = M x (CSR)."""
    for i in range(y.shape[0]):
        acc = 0.0
        for t in range(ptr[i], ptr[i + 1]):
            acc += dat[t] * x[ind[t]]
        y[i] = acc


@njit
def _dot(a, b):
    """a . b by a sequential loop (not BLAS: the result does not depend on its threads)."""
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@njit
def _level(ptr, ind, dat, po, eo, lev, nrows):
    """Level ``lev``'s CSR arrays as views (unsigned indices: gathers without wraparound checks)."""
    p = ptr[po[lev]:po[lev] + nrows + 1]
    return p, ind[eo[lev]:eo[lev] + p[nrows]], dat[eo[lev]:eo[lev] + p[nrows]]


@njit
def vcycle(nlev, vo, a_ptr, a_ind, a_dat, a_po, a_eo, p_ptr, p_ind, p_dat, p_po, p_eo,
           r_ptr, r_ind, r_dat, r_po, r_eo, cinv, pre, post, rhs, z, xs, bs, res):
    """z = M^-1 rhs: one V-cycle from zero (pyamg's ``aspreconditioner(cycle="V")``).

    ``xs``, ``bs``, ``res``: scratch of length ``vo[nlev]`` (all levels' vectors).
    """
    n0 = vo[1] - vo[0]
    xs[:] = 0.0
    bs[:n0] = rhs
    for lev in range(nlev - 1):
        x = xs[vo[lev]:vo[lev + 1]]
        b = bs[vo[lev]:vo[lev + 1]]
        rl = res[vo[lev]:vo[lev + 1]]
        n = x.shape[0]
        ap, ai, ad = _level(a_ptr, a_ind, a_dat, a_po, a_eo, lev, n)
        _smooth(pre, ap, ai, ad, x, b)
        _spmv(ap, ai, ad, x, rl)
        for i in range(n):
            rl[i] = b[i] - rl[i]
        bc = bs[vo[lev + 1]:vo[lev + 2]]
        rp, ri, rd = _level(r_ptr, r_ind, r_dat, r_po, r_eo, lev, bc.shape[0])
        _spmv(rp, ri, rd, rl, bc)
    xc = xs[vo[nlev - 1]:vo[nlev]]
    bc = bs[vo[nlev - 1]:vo[nlev]]
    nc = xc.shape[0]
    for i in range(nc):
        acc = 0.0
        for j in range(nc):
            acc += cinv[i * nc + j] * bc[j]
        xc[i] = acc
    for lev in range(nlev - 2, -1, -1):
        x = xs[vo[lev]:vo[lev + 1]]
        b = bs[vo[lev]:vo[lev + 1]]
        corr = res[vo[lev]:vo[lev + 1]]
        xc = xs[vo[lev + 1]:vo[lev + 2]]
        n = x.shape[0]
        pp, pi, pd = _level(p_ptr, p_ind, p_dat, p_po, p_eo, lev, n)
        _spmv(pp, pi, pd, xc, corr)
        for i in range(n):
            x[i] += corr[i]
        ap, ai, ad = _level(a_ptr, a_ind, a_dat, a_po, a_eo, lev, n)
        _smooth(post, ap, ai, ad, x, b)
    z[:] = xs[:n0]


@njit
def amg_pcg(indptr, indices, data, b, x, rtol, maxiter, nlev, vo, a_ptr, a_ind, a_dat, a_po, a_eo,
            p_ptr, p_ind, p_dat, p_po, p_eo, r_ptr, r_ind, r_dat, r_po, r_eo, cinv, pre, post, out):
    """CG on ``A x = b`` (``A`` CSR, may differ from the hierarchy's finest matrix) with the
    V-cycle of :func:`vcycle` as the preconditioner; the iteration of scipy's ``cg``: stops
    when the recursively updated residual has ``||r|| <= rtol ||b||`` (checked before each
    preconditioner call), ``x`` holds the guess and is overwritten.  ``out`` =
    (iterations, true relative residual).  Returns 0 if converged, 1 otherwise.
    """
    n = b.shape[0]
    ntot = vo[nlev]
    xs = np.empty(ntot)
    bs = np.empty(ntot)
    res = np.empty(ntot)
    r = np.empty(n)
    z = np.empty(n)
    p = np.empty(n)
    q = np.empty(n)
    bb = _dot(b, b)
    if bb == 0.0:
        x[:] = 0.0
        out[0] = 0
        out[1] = 0.0
        return 0
    tol2 = rtol * rtol * bb
    _spmv(indptr, indices, data, x, q)
    r[:] = b - q
    it = 0
    rz_old = 0.0
    converged = False
    while it < maxiter:
        if _dot(r, r) < tol2:
            converged = True
            break
        vcycle(nlev, vo, a_ptr, a_ind, a_dat, a_po, a_eo, p_ptr, p_ind, p_dat, p_po, p_eo,
               r_ptr, r_ind, r_dat, r_po, r_eo, cinv, pre, post, r, z, xs, bs, res)
        rz = _dot(r, z)
        if it == 0:
            p[:] = z
        else:
            beta = rz / rz_old
            for i in range(n):
                p[i] = z[i] + beta * p[i]
        _spmv(indptr, indices, data, p, q)
        pq = _dot(p, q)
        if not pq > 0.0:
            break
        alpha = rz / pq
        for i in range(n):
            x[i] += alpha * p[i]
            r[i] -= alpha * q[i]
        rz_old = rz
        it += 1
    if not converged:
        converged = _dot(r, r) < tol2
    out[0] = it
    out[1] = csr_residual_norm(indptr, indices, data, b, x)
    return 0 if converged else 1


@njit_parallel
def amg_pcg_pair(par, indptr, indices, data, b2, x2, rtol2, maxiter, nlev, vo, a_ptr, a_ind, a_dat, a_po, a_eo,
                 p_ptr, p_ind, p_dat, p_po, p_eo, r_ptr, r_ind, r_dat, r_po, r_eo, cinv, pre, post, out2, fail2):
    """Two independent :func:`amg_pcg` solves with one matrix and hierarchy, side by side
    on numba's threads: row k of ``b2``, ``x2``, ``out2`` and entry k of ``rtol2``,
    ``fail2`` belong to solve k.  Each solve is the serial one, so the result is the same
    bit for bit at any thread count (``par`` false, for one thread: the two in turn, without
    a parallel region)."""
    if par:
        for k in prange(2):
            fail2[k] = amg_pcg(indptr, indices, data, b2[k], x2[k], rtol2[k], maxiter, nlev, vo, a_ptr, a_ind, a_dat,
                               a_po, a_eo, p_ptr, p_ind, p_dat, p_po, p_eo, r_ptr, r_ind, r_dat, r_po, r_eo, cinv, pre,
                               post, out2[k])
    else:
        for k in range(2):
            fail2[k] = amg_pcg(indptr, indices, data, b2[k], x2[k], rtol2[k], maxiter, nlev, vo, a_ptr, a_ind, a_dat,
                               a_po, a_eo, p_ptr, p_ind, p_dat, p_po, p_eo, r_ptr, r_ind, r_dat, r_po, r_eo, cinv, pre,
                               post, out2[k])
