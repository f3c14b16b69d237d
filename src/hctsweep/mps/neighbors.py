"""Neighbour lists: who is within the search radius of whom.

This module owns the :class:`NeighborList` (a CSR list of all pairs i != j with
``|r_ij| < radius``, strictly, with the pair vector ``r_ij = r_j - r_i`` and its length)
and its construction by a cell list (:func:`build`, numba kernels in
:mod:`hctsweep.kernels.neighbors`) or by brute force (:func:`brute_force`, numpy O(n^2),
the reference for tests).  The MPS operators (:mod:`hctsweep.mps.operators`) read the list; one list
built at the largest effective radius serves every operator, each testing ``r_ij < re``.

Periodicity is in x only (the ``periodic`` channel scene): the period is
``x_max - x_min``, every particle must lie in ``[x_min, x_max)``, and ``dx`` is the
minimum image.  The period must be at least ``2 * radius`` so that a pair has at most one
image inside the radius.  Without periodicity the grid spans the data bounds and
``x_min``/``x_max`` are ignored.

Units (SI): coordinates, radius, ``dx``, ``dy``, ``r`` in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kernels import neighbors as _k

__all__ = ["NeighborList", "build", "brute_force", "subset", "uptr", "uidx", "unsigned_view"]

#: relative margin by which ``_REACH`` cell sides exceed the radius, so that rounding of a
#: cell index can never put a pair inside the radius more than ``_REACH`` cells apart
_CELL_MARGIN = 1e-9


#: cells per radius: cell side >= radius / _REACH, stencil (2*_REACH + 1)^2 cells.  Measured
#: on the 15 840-particle channel (1 thread, count + fill kernels): 2.7 -> 2.4 ms at radius
#: 2.1 d0 and 12.7 -> 7.7 ms at 4.0 d0 going from 1 to 3.
_REACH = 3


def _r2_cut(radius: float) -> float:
    """Smallest double ``t`` with ``sqrt(t) >= radius``.

    sqrt is correctly rounded and monotone, so ``sqrt(r2) < radius`` iff ``r2 < t``: the
    kernels decide membership without a square root and agree bit for bit with
    :func:`brute_force`.
    """
    t = radius * radius
    while math.sqrt(t) < radius:
        t = math.nextafter(t, math.inf)
    while math.sqrt(math.nextafter(t, 0.0)) >= radius:
        t = math.nextafter(t, 0.0)
    return t


@dataclass(frozen=True)
class NeighborList:
    """CSR neighbour list: the neighbours j of particle i are ``idx[ptr[i]:ptr[i+1]]``.

    ``ptr`` int64 (n+1); ``idx`` int32 (nnz), ``j != i``, every j with
    ``|r_ij| < radius``; ``dx``, ``dy`` float64 (nnz), ``x_j - x_i`` and ``y_j - y_i``
    in m (minimum image in x when periodic); ``r`` float64 (nnz), ``|r_ij|`` in m;
    ``radius`` in m.  Symmetric: j in N(i) iff i in N(j).
    """

    ptr: np.ndarray
    idx: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    r: np.ndarray
    radius: float

    @property
    def n(self) -> int:
        """Number of particles (rows)."""
        return self.ptr.shape[0] - 1

    @property
    def nnz(self) -> int:
        """Number of stored (i, j) entries (each pair counted twice)."""
        return self.idx.shape[0]


def uptr(nl) -> np.ndarray:
    """A list's ``ptr`` as uint64 (a free view): what the numba kernels take, so that their
    loop counters are unsigned and every ``idx[k]``, ``r[k]`` is read without numba's
    negative-index check (measured: the min-gradient on the paper-resolution list at
    3.1 d0, 463 000 entries, 6.0 -> 4.5 ms with both views).  Any object with the
    :class:`NeighborList` layout."""
    return unsigned_view(nl.ptr)


def uidx(nl) -> np.ndarray:
    """A list's ``idx`` as uint32 (a free view), for the same reason (the gathers ``phi[j]``)."""
    return unsigned_view(nl.idx)


def unsigned_view(a: np.ndarray) -> np.ndarray:
    """A 32- or 64-bit integer index array as uint32 / uint64 (a view; copied only if not
    contiguous): the index arrays every numba kernel takes."""
    a = np.ascontiguousarray(a)
    return a.view(np.uint32 if a.dtype.itemsize == 4 else np.uint64)


def _check_inputs(x, y, radius, periodic_x, x_min, x_max):
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    if x.ndim != 1 or y.ndim != 1 or x.shape != y.shape:
        raise ValueError(f"x and y must be 1-D arrays of equal length, got shapes {x.shape} and {y.shape}")
    radius = float(radius)
    if not (math.isfinite(radius) and radius > 0.0):
        raise ValueError(f"radius must be finite and > 0, got {radius}")
    if x.size and not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("particle coordinates must be finite")
    period = 0.0
    if periodic_x:
        if x_max is None:
            raise ValueError("periodic_x needs x_max (the period is x_max - x_min)")
        x_min = float(x_min)
        x_max = float(x_max)
        period = x_max - x_min
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"periodic_x needs x_min < x_max, got x_min={x_min}, x_max={x_max}")
        if period < 2.0 * radius:
            raise ValueError(
                f"period x_max - x_min = {period} is shorter than 2 * radius = {2.0 * radius}: "
                "a pair would interact through more than one image")
        if x.size:
            lo, hi = x.min(), x.max()
            if lo < x_min or hi >= x_max:
                raise ValueError(
                    f"with periodic_x all particles must lie in [x_min, x_max) = [{x_min}, {x_max}), "
                    f"got x in [{lo}, {hi}]; wrap positions before building")
    return x, y, radius, float(x_min), period


def _grid(x, y, radius, periodic_x, x_min, period):
    """Cell grid ``(x0, y0, hx, hy, ncx, ncy)`` with ``hx, hy > radius / _REACH``.

    Periodic: ``ncx = floor(period / h)`` columns of side ``period / ncx`` tile the period
    exactly.  The cell count is capped at ``max(64, 4 n)`` by coarsening (correct, only
    slower), so a stray far-away particle cannot blow up memory.
    """
    n = x.shape[0]
    h = radius * (1.0 + _CELL_MARGIN) / _REACH
    max_cells = max(64, 4 * n)
    y0 = float(y.min())
    y_span = float(y.max()) - y0
    x0 = x_min if periodic_x else float(x.min())
    x_span = float(x.max()) - x0
    while True:
        if periodic_x:
            ncx = max(1, math.floor(period / h))
            hx = period / ncx
        else:
            ncx = math.floor(x_span / h) + 1
            hx = h
        hy = h
        ncy = math.floor(y_span / hy) + 1
        if ncx * ncy <= max_cells:
            return x0, y0, hx, hy, int(ncx), int(ncy)
        h *= 2.0


def _allocate(counts):
    """The CSR arrays (ptr, idx, dx, dy, r) for rows of ``counts`` entries, at their exact size."""
    ptr = np.zeros(counts.shape[0] + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    nnz = int(ptr[-1])
    return ptr, np.empty(nnz, dtype=np.int32), np.empty(nnz), np.empty(nnz), np.empty(nnz)


def _empty(n, radius):
    return NeighborList(ptr=np.zeros(n + 1, dtype=np.int64), idx=np.zeros(0, dtype=np.int32),
                        dx=np.zeros(0), dy=np.zeros(0), r=np.zeros(0), radius=radius)


def build(x, y, radius, *, periodic_x=False, x_min=0.0, x_max=None, rows=None) -> NeighborList:
    """Cell-list neighbour search: all pairs with ``|r_ij| < radius`` (strict).

    Two passes (count, then fill), so the arrays are allocated at their exact size.  Row
    order is deterministic (cell traversal order), not sorted.  ``rows``: optional bool
    mask of the particles whose rows are built; the others get empty rows but stay in the
    rows of the rest (so the list is not symmetric: for particles nothing is computed on,
    such as the dummy layers).  Raises ``ValueError`` on bad input (see the module
    docstring for the periodic rules).
    """
    x, y, radius, x_min, period = _check_inputs(x, y, radius, periodic_x, x_min, x_max)
    n = x.shape[0]
    if rows is None:
        active = np.ones(n, dtype=np.uint8)
    else:
        active = np.ascontiguousarray(rows, dtype=np.uint8)
        if active.shape != (n,):
            raise ValueError(f"rows must have one entry per particle, got shape {active.shape}")
    if n < 2:
        return _empty(n, radius)
    x0, y0, hx, hy, ncx, ncy = _grid(x, y, radius, periodic_x, x_min, period)
    ncell = ncx * ncy
    cell_start = np.empty(ncell + 1, dtype=np.int64)
    order = np.empty(n, dtype=np.int32)
    rank = np.empty(n, dtype=np.int32)
    xs = np.empty(n)
    ys = np.empty(n)
    cell_sorted = np.empty(n, dtype=np.int64)
    cursor = np.empty(ncell, dtype=np.int64)
    _k.bin_particles(x, y, x0, y0, hx, hy, ncx, ncy, cell_start, order, rank, xs, ys, cell_sorted, cursor)

    periodic = bool(periodic_x)
    r2_cut = _r2_cut(radius)
    counts = np.empty(n, dtype=np.int64)
    # (unsigned views: the candidate loops run without numba's negative-index checks)
    cs_u, order_u = cell_start.view(np.uint64), order.view(np.uint32)
    _k.count_neighbors(xs, ys, order_u, rank, cell_sorted, cs_u, ncx, ncy, _REACH, periodic, period, r2_cut,
                       active, counts)
    ptr, idx, dx, dy, r = _allocate(counts)
    _k.fill_neighbors(xs, ys, order_u, rank, cell_sorted, cs_u, ncx, ncy, _REACH, periodic, period, r2_cut,
                      active, ptr, idx, dx, dy, r)
    return NeighborList(ptr=ptr, idx=idx, dx=dx, dy=dy, r=r, radius=radius)


def subset(nl: NeighborList, x, y, radius, max_shift, *, periodic_x=False, x_min=0.0, x_max=None):
    """The list at ``radius`` for positions ``x``, ``y`` taken from the candidates of ``nl``
    (a list of the same particles at other positions), or None when that is not safe.

    ``max_shift`` bounds every particle's displacement between ``nl``'s positions and
    these (m).  A pair within ``radius`` now was within ``radius + 2 * max_shift`` then,
    so ``nl`` holds all of them when that is below ``nl.radius``; otherwise (or with a
    different particle count) None, and the caller builds a cell list.  The same pairs,
    ``dx``, ``dy`` and ``r`` as :func:`build` gives, bit for bit; only the order within a
    row differs (``nl``'s order).  The pressure step of the solver takes its list at r*
    this way from the r^n list (radius 2.1 d0 out of 3.1 d0).
    """
    x, y, radius, x_min, period = _check_inputs(x, y, radius, periodic_x, x_min, x_max)
    n = x.shape[0]
    if n != nl.n or not radius + 2.0 * float(max_shift) < nl.radius * (1.0 - 1e-12):
        return None
    if n < 2:
        return _empty(n, radius)
    r2_cut = _r2_cut(radius)
    ptr_u, idx_u = uptr(nl), uidx(nl)
    counts = np.empty(n, dtype=np.int64)
    _k.count_within(ptr_u, idx_u, x, y, bool(periodic_x), period, r2_cut, counts)
    ptr, idx, dx, dy, r = _allocate(counts)
    _k.fill_within(ptr_u, idx_u, x, y, bool(periodic_x), period, r2_cut, ptr, idx, dx, dy, r)
    return NeighborList(ptr=ptr, idx=idx, dx=dx, dy=dy, r=r, radius=radius)


def brute_force(x, y, radius, periodic_x=False, x_min=0.0, x_max=None) -> NeighborList:
    """O(n^2) numpy reference for :func:`build` (tests only); rows sorted by j.

    Uses the same floating-point recipe as the kernel (``dx = x_j - x_i``, minimum image,
    ``r = sqrt(dx*dx + dy*dy)``, ``r < radius``), so the two agree exactly.
    """
    x, y, radius, x_min, period = _check_inputs(x, y, radius, periodic_x, x_min, x_max)
    n = x.shape[0]
    if n < 2:
        return _empty(n, radius)
    dx = x[None, :] - x[:, None]
    if periodic_x:
        half = 0.5 * period
        dx = np.where(dx > half, dx - period, np.where(dx < -half, dx + period, dx))
    dy = y[None, :] - y[:, None]
    r = np.sqrt(dx * dx + dy * dy)
    inside = r < radius
    np.fill_diagonal(inside, False)
    i, j = np.nonzero(inside)
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(i, minlength=n), out=ptr[1:])
    return NeighborList(ptr=ptr, idx=j.astype(np.int32), dx=dx[i, j].copy(), dy=dy[i, j].copy(),
                        r=r[i, j].copy(), radius=radius)
