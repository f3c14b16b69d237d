"""Pressure Poisson equation (PPE) of the MPS projection step: assembly (solvers re-exported).

Owns the linear system of the pressure step of the semi-implicit MPS algorithm (paper
Sec. 2.1; Koshizuka & Oka 1996) and the solvers for it.  The pressure gradient that uses
the result lives with the other MPS operators, not here.

Equation (paper Eq. 6 for the Laplacian, d = 2)::

    lap(p)_i = 2d/(n0 lambda) * sum_j (p_j - p_i) w_ij,   w_ij = re/r_ij - 1  (r_ij < re)

with one of two sources:

- ``source="density"`` (Koshizuka-Oka):  lap(p)_i = -(rho/dt**2) (n*_i - n0)/n0;
- ``source="mixed"`` (Tanaka-Masunaga type):
  lap(p)_i = (rho/dt) div(u*)_i - alpha (rho/dt**2) (n*_i - n0)/n0,

n*_i the particle number density at the predicted positions and div(u*) the MPS divergence
of the predicted velocity (both computed by the caller for every particle).

Unknowns are the particles of kind 0-3 (plasma, RBC inner fluid, membrane, wall) that are
not Dirichlet; wall particles get the same equation as fluid, with their own n*, as usual
in MPS.  A Dirichlet neighbour (p prescribed, 0 by default) adds to the
diagonal only (its value to the right-hand side); dummy particles (kind 4) are excluded
entirely.  The system ``A p = b`` has ``A = -lap`` restricted to the unknowns, symmetric
positive definite when at least one Dirichlet particle is connected to every group of
unknowns.  Units: A in m^-2, b in Pa m^-2, p in Pa.

Periodic channels without a Dirichlet particle give a singular ``A`` (constant null space).
``pin_mean=True`` makes them solvable without distorting the solution: since the rows (and,
by symmetry, the columns) of the singular operator sum to zero, its range is orthogonal to
the constant vector, so ``b`` is first projected onto the range (its mean over the unknowns
is subtracted; this removes exactly the part no pressure field can produce), then the
unknown with the lowest particle index is fixed to p = 0 (it leaves ``unknowns`` and acts
as a Dirichlet particle).  With a compatible ``b`` the dropped equation is satisfied
automatically, so the result is the exact solution of the projected singular system, shifted
by a constant; pressure gradients, the only thing the momentum equation uses, are unchanged.
A caller who wants zero mean subtracts it afterwards.  (This assumes the unknowns form one
connected group, as in a channel.)

The solvers (``PressureSolver``, method by name through :data:`PPE_SOLVERS`) are in
:mod:`hctsweep.linalg.linsolve`; this module re-exports them.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import SimulationError
from ..kernels import assembly as _k
from .linsolve import (AMG_KINDS, DEFAULT_AMG_KIND, DEFAULT_METHOD, PPE_SOLVERS,  # noqa: F401 - re-exported
                       _NUMBA_CYCLE, PressureSolver, SolverError, _amg_builder, _csr_views, _Hierarchy,
                       jacobi_cg, jacobi_cg2)
from ..mps.neighbors import uidx, uptr
from ..state import DUMMY, FLUID_KINDS, WALL  # noqa: F401 - the particle kinds, defined once (re-exported)

__all__ = [
    "SolverError",
    "PressureSolver",
    "PPE_SOLVERS",
    "PPE_SOURCES",
    "DEFAULT_METHOD",
    "DEFAULT_AMG_KIND",
    "FLUID_KINDS",
    "WALL",
    "DUMMY",
    "assemble_ppe",
    "laplacian_coefficient",
    "csr_from_roles",
    "no_weights",
    "jacobi_cg",
    "jacobi_cg2",
]

PPE_SOURCES = ("density", "mixed")



class SingularPPEError(SimulationError, ValueError):
    """A pressure unknown without neighbours (number-density collapse): the PPE is singular."""


# ------------------------------------------------------------------------ assembly
def laplacian_coefficient(n0: float, lam: float, dim: int = 2) -> float:
    """The factor 2d/(n0 lambda) of the MPS Laplacian (paper Eq. 6), in m^-2."""
    return 2.0 * dim / (n0 * lam)


def no_weights():
    """Empty direction-weight arrays: the plain MPS Laplacian in the kernels."""
    e = np.empty(0)
    return e, e, e


def csr_from_roles(nl, role: np.ndarray, s: np.ndarray, re: float, scale: float, shift: float,
                   diag_add=None, sort: bool = True, weights=None):
    """``A = shift*I - scale*L_s + diag(diag_add)`` on the role-1 particles, as a CSR matrix
    (two-pass numba build).

    ``L_s`` is the MPS Laplacian sum with harmonic-mean pair coefficients of ``s`` (see
    :mod:`hctsweep.kernels.assembly`); ``diag_add`` (optional) is per particle.  Returns
    ``(A, rows, n_empty)`` with ``rows`` the particle index of each row and ``n_empty`` the
    rows with a zero off-shift diagonal.  ``sort=False`` leaves the columns of a row
    unsorted (the diagonal first; for solvers that do not need sorted rows).  ``weights``:
    the direction weights ``(bxx, bxy, byy)`` of :func:`hctsweep.kernels.assembly.laplacian_tensor`
    on every pair coefficient (default: none).
    """
    role = np.ascontiguousarray(role, dtype=np.int8)
    rows = np.flatnonzero(role == 1).astype(np.int64)
    m = rows.shape[0]
    row_of = np.full(role.shape[0], -1, dtype=np.int32)
    row_of[rows] = np.arange(m, dtype=np.int32)
    counts = np.empty(m, dtype=np.int32)
    _k.laplacian_row_counts(uptr(nl), uidx(nl), nl.r, role, rows, re, counts)
    indptr = np.zeros(m + 1, dtype=np.int32)
    np.cumsum(counts, out=indptr[1:])
    nnz = int(indptr[-1])
    indices = np.empty(nnz, dtype=np.int32)
    data = np.empty(nnz, dtype=np.float64)
    add = np.empty(0) if diag_add is None else np.ascontiguousarray(diag_add, dtype=np.float64)
    bxx, bxy, byy = no_weights() if weights is None else weights
    n_empty = _k.laplacian_fill(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, role, rows, row_of,
                                np.ascontiguousarray(s, dtype=np.float64), re, scale, shift, add, bxx, bxy, byy,
                                bool(sort), indptr, indices, data)
    A = sp.csr_matrix((data, indices, indptr), shape=(m, m))
    A.has_sorted_indices = bool(sort)
    A.has_canonical_format = bool(sort)
    return A, rows, int(n_empty)


def _solve_roles(kind, dirichlet) -> np.ndarray:
    """Role of each particle in the PPE: 0 out of the solve (dummy), 1 unknown, 2 Dirichlet."""
    kind = np.asarray(kind)
    dirichlet = np.asarray(dirichlet, dtype=bool)
    if dirichlet.shape != kind.shape:
        raise ValueError("kind and dirichlet must have one entry per particle")
    in_solve = kind != DUMMY
    role = np.zeros(kind.shape[0], dtype=np.int8)
    role[in_solve & ~dirichlet] = 1
    role[in_solve & dirichlet] = 2
    return role


def _on_unknowns(values: np.ndarray, role: np.ndarray, pin_mean: bool) -> np.ndarray:
    """``values`` on the PPE's unknowns (``role == 1``, before any pinning).  With
    ``pin_mean`` (no Dirichlet particle) projected onto the range of the singular operator
    (mean over the unknowns removed) and without the pinned first unknown (module docstring)."""
    cand = np.flatnonzero(role == 1)
    if not pin_mean:
        return values[cand]
    if np.any(role == 2):
        raise ValueError("pin_mean=True is for systems without Dirichlet particles; "
                         f"{int(np.count_nonzero(role == 2))} are marked")
    if cand.size == 0:
        raise ValueError("no pressure unknowns")
    out = values[cand]
    out -= out.mean()
    return out[1:].copy()


def assemble_ppe(nl, kind, dirichlet, re, n0, lam, rho, dt, n_star, div_u=None, alpha=0.0,
                 source="density", pin_mean=False, p_dirichlet=None, split=False):
    """Assemble the PPE ``A p = b`` (module docstring).  Returns ``(A, b, unknowns)``.

    ``split=True`` (``source="mixed"`` only) returns ``(A, b, unknowns, b_density)`` with
    ``b_density`` the part of ``b`` that comes from the density-error term (after the same
    projection), so that ``b - b_density`` is the divergence part: the caller can solve the
    two parts separately with one matrix (``numerics.density_correction = position``).

    Parameters
    ----------
    nl : neighbour list (``ptr``, ``idx``, ``r``; symmetric, possibly built at radius > re)
    kind : int8 (n,) particle kinds; ``dirichlet`` : bool (n,) prescribed-pressure particles
    re : m, Laplacian kernel radius; n0, lam : lattice number density (1) and lambda (m^2)
    rho : kg m^-3; dt : s; n_star : (n,) number density at the predicted positions (1)
    div_u : (n,) s^-1, MPS divergence of the predicted velocity (``source="mixed"``)
    alpha : weight of the density error in the mixed source (1)
    pin_mean : make a system without Dirichlet particles solvable (module docstring)
    p_dirichlet : (n,) Pa, prescribed pressures of the Dirichlet particles (default 0)

    ``A`` is a CSR matrix (m^-2) on the particles ``unknowns`` (int64, increasing), ``b`` in
    Pa m^-2.  Scatter the solution with ``p[unknowns] = x``; other particles keep their
    prescribed values (dummy pressure is not defined by the PPE).
    """
    if source not in PPE_SOURCES:
        raise ValueError(f"source {source!r} is not one of {', '.join(PPE_SOURCES)}")
    if split and source != "mixed":
        raise ValueError("split=True separates the density term of the mixed source; source is " + repr(source))
    kind = np.asarray(kind)
    n = kind.shape[0]
    if np.asarray(n_star).shape != (n,):
        raise ValueError("kind, dirichlet and n_star must all have one entry per particle")
    role = _solve_roles(kind, dirichlet)
    # right-hand side on every would-be unknown: b = -lap(p) target
    n_star = np.asarray(n_star, dtype=np.float64)
    dens = (rho / dt**2) * (n_star - n0) / n0
    if source == "density":
        rhs = -dens
    else:
        if div_u is None:
            raise ValueError("source='mixed' needs div_u (MPS divergence of the predicted velocity)")
        rhs = (rho / dt) * np.asarray(div_u, dtype=np.float64) - alpha * dens
    # b on the unknowns (pin_mean: projected, the pinned first unknown dropped)
    b = _on_unknowns(-rhs, role, pin_mean)
    b_density = _on_unknowns(alpha * dens, role, pin_mean) if split else None
    if pin_mean:
        role[np.flatnonzero(role == 1)[0]] = 2  # the pinned unknown acts as a Dirichlet one
    coef = laplacian_coefficient(n0, lam)
    ones = np.ones(n)
    A, unknowns, n_empty = csr_from_roles(nl, role, ones, re, coef, 0.0)
    if n_empty:
        raise SingularPPEError(f"number-density collapse: {n_empty} pressure unknown(s) have no neighbour within "
                               f"re = {re:g} m that takes part in the solve (a particle cut off from the fluid): "
                               "the PPE is singular")
    if p_dirichlet is not None and not pin_mean and np.any(role == 2):
        vals = np.where(role == 2, np.asarray(p_dirichlet, dtype=np.float64), 0.0)
        bd = np.empty(unknowns.shape[0])
        _k.fixed_neighbour_sum(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, role, unknowns, ones, re, coef,
                               *no_weights(), vals, bd)
        b += bd  # (a boundary term: it stays with the divergence part when split)
    if split:
        return A, b, unknowns, b_density
    return A, b, unknowns
