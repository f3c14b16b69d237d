"""Viscous term of the MPS momentum equation: explicit (paper) and implicit (backward Euler).

Owns the viscous part ``nu lap(u)`` of paper Eq. 7 (the paper prints ``<lap u>_i``; the
kinematic viscosity factor is implied) with the MPS Laplacian of Eq. 6,

    nu lap(u)_i = 2d/(n0 lambda) * sum_j nu_ij (u_j - u_i) w_ij,     d = 2,

and a pair viscosity ``nu_ij = 2 nu_i nu_j / (nu_i + nu_j)`` (harmonic mean: symmetric,
and the usual choice for a viscosity jump such as plasma / RBC inner fluid).  The solver
passes direction weights (:func:`laplacian_weights`) that multiply every pair term by
``(f_i(e_ij) + f_j(e_ij))/2``, giving each particle's neighbourhood the perfect lattice's
second moments (docs/method.md#mps-operators); without them (``weights=None``) the
operator is Eq. 6 as printed.  Which particles take part:

- the velocity unknowns are the fluid particles (kinds 0, 1, 2: plasma, inner fluid,
  membrane), less any ``prescribed`` ones (fluid particles moving with a given velocity,
  fixed neighbours like the walls);
- particles whose kind is in ``wall_kinds`` (default :data:`WALL_KINDS`: the wall layer
  and the dummy layers, kinds 3 and 4) are neighbours with a fixed velocity (zero for the
  plates): they add ``nu_i w_ij`` to the diagonal (pair viscosity of a fluid-wall pair =
  the fluid's own ``nu_i``).  Dummies count by default because it completes the kernel
  support of near-wall fluid and halves the slip error: steady plane Poiseuille at
  D = 36 d0 (wall rows on the plate surfaces, benchmark) gives a flow rate 0.30 % high with
  ``(3, 4)`` and 0.67 % high with ``(3,)`` (perfect lattice; 0.56 % / 0.90 % jittered); the
  error falls towards first order in d0 (x1.8 per halving from D = 36 d0 to 72 d0), i.e.
  a slip length of ~0.02-0.05 d0.  The no-slip surface of this discretisation lies on the
  first wall row: wall particles must sit *on* the plate surfaces (y = 0, D), not half a
  spacing behind them (which widens the channel by ~d0 and raises the flow rate by ~9 %);
- everything else is invisible to the viscous term.

Explicit (reference) scheme: ``u <- u + dt * explicit_viscous_acceleration(u)``.  Forward
Euler is stable while ``dt nu lambda_max <= 2`` with ``lambda_max`` the largest eigenvalue of
``-lap``.  On a perfect infinite lattice at re = 2.1 d0 that is the maximum of the Fourier
symbol, ``8.824 * 2d/(n0 lambda)`` at k = (pi, 0.73 pi)/d0 (a little above the
checkerboard's 8.8), i.e. ``nu dt/d0**2 <= 0.514``; measured on the jittered (+-0.05 d0)
10:1 channel with walls: ``nu dt/d0**2 <= 0.494`` (largest eigenvalue by Lanczos,
benchmark), close to the usual 0.5.

Implicit scheme (backward Euler): ``(I - dt nu lap) u^{n+1} = u* (+ viscous_boundary_rhs
when fixed neighbours move)`` for both components,
a symmetric, diagonally dominant M-matrix (SPD; the maximum principle holds, so the step
never amplifies ``max |u|`` whatever ``dt``).  Solved by Jacobi-CG (numba) for both
components at once.  Units: nu in m^2 s^-1, dt in s, velocities in m s^-1, A dimensionless.
"""

from __future__ import annotations

import time

import numpy as np

from ..kernels import assembly as _k
from ..mps.neighbors import uidx, uptr
from .pressure import SolverError, csr_from_roles, jacobi_cg2, laplacian_coefficient, no_weights
from ..state import FLUID_KINDS, WALL_KINDS

__all__ = [
    "assemble_viscous",
    "laplacian_weights",
    "viscous_boundary_rhs",
    "ViscousSolver",
    "explicit_viscous_acceleration",
    "explicit_viscous_dt_limit",
    "MEASURED_EXPLICIT_LIMIT",
    "LATTICE_EXPLICIT_LIMIT",
    "WALL_KINDS",
]

#: largest stable nu*dt/d0**2 of the explicit (forward-Euler) viscous step at re = 2.1 d0 on
#: a perfect lattice (maximum of the Fourier symbol; a test checks it)
LATTICE_EXPLICIT_LIMIT = 0.514
#: the same, measured on the jittered (+-0.05 d0) 10:1 channel with walls
#: (benchmarks/bench_solvers.py, largest eigenvalue of -lap by Lanczos)
MEASURED_EXPLICIT_LIMIT = 0.494


def _roles(kind, wall_kinds, prescribed):
    """Per particle 1 (velocity unknown: fluid), 2 (fixed neighbour: ``wall_kinds`` and the
    ``prescribed`` fluid) or 0 (invisible), by a look-up table over the kind codes."""
    kind = np.asarray(kind)
    lut = np.zeros(max(int(kind.max(initial=0)), *FLUID_KINDS, *wall_kinds) + 1, dtype=np.int8)
    lut[list(wall_kinds)] = 2
    lut[list(FLUID_KINDS)] = 1
    role = lut[kind]
    if prescribed is not None:
        role[np.asarray(prescribed, dtype=bool) & (role == 1)] = 2
    return role


def _nu_array(nu, n):
    nu = np.broadcast_to(np.asarray(nu, dtype=np.float64), (n,))
    return np.ascontiguousarray(nu)


def laplacian_weights(nl, kind, re, n0, lam, wall_kinds=WALL_KINDS, prescribed=None):
    """Direction weights ``(bxx, bxy, byy)`` of the viscous Laplacian at the positions of
    ``nl`` (:func:`hctsweep.kernels.assembly.laplacian_tensor`): with them the operator's
    second moments on every particle's own neighbours are those of the perfect lattice,
    so it is exact for quadratic fields (up to the first moment) on any arrangement.
    Same neighbours as :func:`assemble_viscous` with the same ``wall_kinds`` and
    ``prescribed``.
    """
    role = _roles(kind, wall_kinds, prescribed)
    n = role.shape[0]
    bxx, bxy, byy = np.empty(n), np.empty(n), np.empty(n)
    _k.laplacian_tensor(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, role, re, 2.0 / laplacian_coefficient(n0, lam),
                        bxx, bxy, byy)
    return bxx, bxy, byy


def assemble_viscous(nl, kind, re, n0, lam, nu, dt, wall_kinds=WALL_KINDS, prescribed=None, diag_add=None,
                     weights=None):
    """Backward-Euler viscous matrix ``A = I - dt nu lap (+ diag(diag_add))`` on the fluid
    particles (``diag_add`` per particle, optional; e.g. the wall-distance term of the
    solver).  Row columns are not sorted (the diagonal comes first).

    Returns ``(A, unknowns)``: ``A`` CSR (dimensionless, SPD), ``unknowns`` the particle
    index of each row (int64, increasing).  ``nu`` (m^2 s^-1) is per particle (a scalar is
    broadcast).  ``prescribed``: optional bool mask of fluid particles whose velocity is
    imposed; like ``wall_kinds`` particles they become fixed neighbours.  Non-zero fixed
    velocities enter the right-hand side through :func:`viscous_boundary_rhs`.  ``weights``:
    the direction weights of :func:`laplacian_weights` (default: none, the plain Eq. 6).
    """
    role = _roles(kind, wall_kinds, prescribed)
    nu = _nu_array(nu, role.shape[0])
    coef = laplacian_coefficient(n0, lam)
    A, unknowns, _ = csr_from_roles(nl, role, nu, re, dt * coef, 1.0, diag_add=diag_add, sort=False,
                                    weights=weights)
    return A, unknowns


def viscous_boundary_rhs(nl, kind, u, v, re, n0, lam, nu, dt, wall_kinds=WALL_KINDS, prescribed=None,
                         weights=None):
    """Right-hand-side terms ``dt * 2d/(n0 lambda) * sum_{j fixed} nu_i w_ij u_j`` per unknown.

    Needed only when fixed neighbours move (a sliding wall, inflow particles); returns
    ``(bu, bv)`` in m s^-1 on the rows of :func:`assemble_viscous` with the same arguments.
    """
    role = _roles(kind, wall_kinds, prescribed)
    n = role.shape[0]
    rows = np.flatnonzero(role == 1).astype(np.int64)
    fixed = role == 2
    if not (np.any(np.asarray(u)[fixed]) or np.any(np.asarray(v)[fixed])):  # (resting plates: every term is 0)
        return np.zeros(rows.shape[0]), np.zeros(rows.shape[0])
    nu = _nu_array(nu, n)
    scale = dt * laplacian_coefficient(n0, lam)
    bu = np.empty(rows.shape[0])
    bv = np.empty(rows.shape[0])
    w = no_weights() if weights is None else weights
    _k.fixed_neighbour_sum(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, role, rows, nu, re, scale, *w,
                           np.ascontiguousarray(u, dtype=np.float64), bu)
    _k.fixed_neighbour_sum(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, role, rows, nu, re, scale, *w,
                           np.ascontiguousarray(v, dtype=np.float64), bv)
    return bu, bv


def explicit_viscous_acceleration(nl, kind, u, v, re, n0, lam, nu, out_u, out_v, wall_kinds=WALL_KINDS,
                                  prescribed=None, weights=None):
    """Fill ``out_u``, ``out_v`` (m s^-2) with ``nu lap(u)`` (Eq. 6, pair viscosity) on fluid particles.

    Same neighbour set and pair viscosity as :func:`assemble_viscous` with the same
    ``wall_kinds`` and ``prescribed``; fixed neighbours enter with their velocity in ``u``,
    ``v`` (zero for the plates).  Non-fluid and prescribed particles get 0.  Returns
    ``(out_u, out_v)``.
    """
    role = _roles(kind, wall_kinds, prescribed)
    nu = _nu_array(nu, role.shape[0])
    coef = laplacian_coefficient(n0, lam)
    w = no_weights() if weights is None else weights
    _k.pair_laplacian2(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, role, nu, re, coef, *w,
                       np.ascontiguousarray(u, dtype=np.float64),
                       np.ascontiguousarray(v, dtype=np.float64), out_u, out_v)
    return out_u, out_v


def explicit_viscous_dt_limit(nu_max: float, d0: float, safety: float) -> float:
    """Time step limit ``safety * d0**2 / nu_max`` (s) of the explicit viscous term.

    The stability bound itself is ``nu dt/d0**2 <= 2/(lambda_max d0**2)``: 0.514 on a
    perfect lattice at re = 2.1 d0 (:data:`LATTICE_EXPLICIT_LIMIT`), 0.494 measured on the
    jittered channel (:data:`MEASURED_EXPLICIT_LIMIT`), so ``safety`` (config
    ``numerics.visc_safety``, default 0.5) must stay below about 0.49 at re = 2.1 d0; at
    0.5 the jittered channel is marginally unstable.
    """
    if nu_max <= 0 or d0 <= 0 or safety <= 0:
        raise ValueError("nu_max, d0 and safety must be positive")
    return safety * d0 * d0 / nu_max


class ViscousSolver:
    """Jacobi-CG (numba) for ``A u = rhs_u``, ``A v = rhs_v`` (both components in one pass).

    ``solve(A, rhs_u, rhs_v, x0_u=None, x0_v=None) -> (u, v, info)``; without a guess the
    right-hand side itself (the velocity before the viscous step) is the start, which is
    close since ``A = I + O(nu dt/d0**2)``.  info = {"iterations" (the larger of the two),
    "iterations_u", "iterations_v", "residual" (largest true relative residual),
    "solve_s"}.  Raises :class:`SolverError` if either component misses ``rtol``.
    """

    def __init__(self, rtol: float = 1e-8, maxiter: int | None = None):
        if not 0.0 < rtol < 1.0:
            raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")
        self.rtol = float(rtol)
        self.maxiter = maxiter

    def solve(self, A, rhs_u, rhs_v, x0_u=None, x0_v=None):
        t = time.perf_counter()
        n = A.shape[0]
        bu = np.ascontiguousarray(rhs_u, dtype=np.float64)
        bv = np.ascontiguousarray(rhs_v, dtype=np.float64)
        if bu.shape != (n,) or bv.shape != (n,):
            raise ValueError(f"right-hand sides must have shape ({n},), got {bu.shape}, {bv.shape}")
        xu = np.array(bu if x0_u is None else x0_u, dtype=np.float64)
        xv = np.array(bv if x0_v is None else x0_v, dtype=np.float64)
        maxiter = self.maxiter if self.maxiter is not None else max(1000, 10 * n)
        iters, resid, n_fail = jacobi_cg2(A, bu, bv, xu, xv, self.rtol, maxiter)
        info = {"iterations": max(iters), "iterations_u": iters[0], "iterations_v": iters[1],
                "residual": max(resid), "solve_s": time.perf_counter() - t}
        if n_fail:
            raise SolverError(f"viscous solve did not converge: relative residuals "
                              f"{resid[0]:.3e} (u), {resid[1]:.3e} (v) after {iters[0]}, {iters[1]} "
                              f"iterations, tolerance {self.rtol:.1e}")
        return xu, xv, info
