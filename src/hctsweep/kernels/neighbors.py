"""Cell-list neighbour search: binning and the two CSR passes (count, then fill).

This module owns the numba side of :func:`hctsweep.mps.neighbors.build`:

- :func:`bin_particles` sorts the particles into a uniform grid of cells whose sides are
  no smaller than ``radius / reach`` (a stable counting sort), and writes cell-sorted
  copies of the coordinates so the distance loops read memory in order;
- :func:`count_neighbors` (pass 1) and :func:`fill_neighbors` (pass 2) visit, for every
  particle i, the ``(2*reach + 1)^2`` block of cells around it and count, then write,
  every j != i with ``|r_ij| < radius`` (strictly) into the CSR row ``ptr[i]:ptr[i+1]``
  of the original particle order.

Cells smaller than the radius (``reach`` > 1) cut the number of candidates per neighbour
from ~2.9 (3 x 3 cells of side radius) towards 4/pi; fewer rejected candidates also means
fewer mispredicted accept branches in the fill pass.

The radius test is ``dx*dx + dy*dy < r2_cut`` with ``r2_cut`` the exact threshold for
which ``sqrt(r2) < radius  <=>  r2 < r2_cut`` (see :func:`hctsweep.mps.neighbors._r2_cut`), so
the stored ``r = sqrt(dx*dx + dy*dy)`` is strictly below the radius and the test needs
no square root.

Cell ``c = cx * ncy + cy`` (y fastest), so the cells ``cy-reach .. cy+reach`` of one
column are contiguous in sorted order and one column is one index range.  With
``periodic`` (x only) the column index wraps modulo ``ncx``; when ``ncx < 2*reach + 1``
the wrapped columns would repeat, and every column is visited once instead.  The pair vector is ``r_ij = r_j - r_i`` with the minimum
image in x: ``dx`` is shifted by ``-/+ period`` when ``dx > period/2`` or
``dx < -period/2``; the caller guarantees ``period >= 2 * radius`` so that image is unique
for every pair inside the radius.  Because ``x_j - x_i == -(x_i - x_j)`` exactly in
floating point, the lists are symmetric with exactly antisymmetric ``dx``, ``dy``.

Row order is the cell traversal order (columns by offset, in each the sorted order), which is deterministic and independent of the thread count.

Units: whatever the coordinates are in (SI: m).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from ._jit import njit, njit_parallel


@njit
def bin_particles(x, y, x0, y0, hx, hy, ncx, ncy, cell_start, order, rank, xs, ys, cell_sorted, cursor):
    """Stable counting sort of the particles into cells.

    Fills ``cell_start`` (int64, ncx*ncy + 1; particles of cell c are sorted positions
    ``cell_start[c]:cell_start[c+1]``), ``order`` (int32, n; original index of sorted
    position s), ``rank`` (int32, n; its inverse, the sorted position of particle i),
    ``xs``, ``ys`` (float64, n; sorted copies), ``cell_sorted`` (int64, n; cell of sorted
    position s).  ``cursor`` (int64, ncx*ncy) is scratch.
    Cell indices are clamped to the grid, so a coordinate that rounds onto the far edge
    lands in the last cell.
    """
    n = x.shape[0]
    ncell = ncx * ncy
    for c in range(ncell + 1):
        cell_start[c] = 0
    # cell_sorted first holds the cell of original particle i, then is overwritten below
    for i in range(n):
        cx = int(np.floor((x[i] - x0) / hx))
        cy = int(np.floor((y[i] - y0) / hy))
        if cx < 0:
            cx = 0
        elif cx >= ncx:
            cx = ncx - 1
        if cy < 0:
            cy = 0
        elif cy >= ncy:
            cy = ncy - 1
        c = cx * ncy + cy
        cell_sorted[i] = c
        cell_start[c + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
        cursor[c] = cell_start[c]
    for i in range(n):
        c = cell_sorted[i]
        s = cursor[c]
        cursor[c] = s + 1
        order[s] = i
        rank[i] = s
    for s in range(n):
        i = order[s]
        xs[s] = x[i]
        ys[s] = y[i]
    for c in range(ncell):
        for s in range(cell_start[c], cell_start[c + 1]):
            cell_sorted[s] = c


@njit
def _column_range(cx, ncx, reach, periodic):
    """Column offsets ``lo..hi`` to visit from column cx.

    Open: ``-reach..reach`` clipped to the grid.  Periodic: the same offsets wrapped
    modulo ``ncx``; when ``ncx < 2*reach + 1`` they would repeat columns, so every column
    is visited exactly once instead (offsets ``0..ncx-1``).
    """
    if periodic:
        if ncx >= 2 * reach + 1:
            return -reach, reach
        return 0, ncx - 1
    return max(-reach, -cx), min(reach, ncx - 1 - cx)


@njit_parallel
def count_neighbors(xs, ys, order, rank, cell_sorted, cell_start, ncx, ncy, reach, periodic, period, r2_cut,
                    active, counts):
    """Pass 1: ``counts[i]`` = number of j != i with ``dx*dx + dy*dy < r2_cut`` for the rows
    with ``active[i] != 0`` (0 for the others: their rows stay empty, while they remain
    neighbours of every active row).

    The inner loop has no data-dependent branch and vectorises.  Iterations write
    disjoint entries.
    """
    n = xs.shape[0]
    half = 0.5 * period
    for i in prange(n):
        if active[i] == 0:
            counts[i] = 0
            continue
        s = rank[i]
        xi = xs[s]
        yi = ys[s]
        c = cell_sorted[s]
        cx = c // ncy
        cy = c - cx * ncy
        cy_lo = max(cy - reach, 0)
        cy_hi = min(cy + reach, ncy - 1)
        off_lo, off_hi = _column_range(cx, ncx, reach, periodic)
        cnt = 0
        for off in range(off_lo, off_hi + 1):
            cc = (cx + off) % ncx
            t0 = cell_start[cc * ncy + cy_lo]
            t1 = cell_start[cc * ncy + cy_hi + 1]
            for t in range(t0, t1):
                dx = xs[t] - xi
                if periodic:
                    if dx > half:
                        dx -= period
                    elif dx < -half:
                        dx += period
                dy = ys[t] - yi
                cnt += (dx * dx + dy * dy < r2_cut) & (t != s)
        counts[i] = cnt


@njit_parallel
def fill_neighbors(xs, ys, order, rank, cell_sorted, cell_start, ncx, ncy, reach, periodic, period, r2_cut,
                   active, ptr, idx, dx_out, dy_out, r_out):
    """Pass 2: write row i (original order) of the CSR list, starting at ``ptr[i]``.

    ``idx`` (int32, j), ``dx_out``, ``dy_out`` (``x_j - x_i``, ``y_j - y_i``, minimum image
    in x when periodic), ``r_out`` (``sqrt(dx*dx + dy*dy)``).  Same traversal and test as
    :func:`count_neighbors`, so row i receives exactly ``counts[i]`` entries; every row is
    written by one iteration only.

    Rows are visited in their own (original) order, so the output arrays are written from
    front to back; visiting them in cell order, as the traversal itself runs, scatters the
    rows over the arrays (measured at the paper's resolution, 16 616 particles, one
    thread, median of 30 fills: 3.0 ms against 4.3 ms at radius 2.1 d0, 7.4 ms (best
    4.9) against 7.6 ms (best 7.3) at 3.1 d0; the same lists, bit for bit).
    """
    n = xs.shape[0]
    half = 0.5 * period
    for i in prange(n):
        if active[i] == 0:
            continue
        s = rank[i]
        xi = xs[s]
        yi = ys[s]
        c = cell_sorted[s]
        cx = c // ncy
        cy = c - cx * ncy
        cy_lo = max(cy - reach, 0)
        cy_hi = min(cy + reach, ncy - 1)
        off_lo, off_hi = _column_range(cx, ncx, reach, periodic)
        k = ptr[i]
        for off in range(off_lo, off_hi + 1):
            cc = (cx + off) % ncx
            t0 = cell_start[cc * ncy + cy_lo]
            t1 = cell_start[cc * ncy + cy_hi + 1]
            for t in range(t0, t1):
                dx = xs[t] - xi
                if periodic:
                    if dx > half:
                        dx -= period
                    elif dx < -half:
                        dx += period
                dy = ys[t] - yi
                r2 = dx * dx + dy * dy
                if r2 < r2_cut and t != s:
                    idx[k] = order[t]
                    dx_out[k] = dx
                    dy_out[k] = dy
                    r_out[k] = np.sqrt(r2)
                    k += 1


@njit(inline="always")
def _pair(x, y, i, j, periodic, period):
    """(dx, dy, dx*dx + dy*dy) of the pair vector r_j - r_i, minimum image in x when periodic."""
    dx = x[j] - x[i]
    if periodic:
        if dx > 0.5 * period:
            dx -= period
        elif dx < -0.5 * period:
            dx += period
    dy = y[j] - y[i]
    return dx, dy, dx * dx + dy * dy


@njit_parallel
def count_within(ptr, idx, x, y, periodic, period, r2_cut, counts):
    """Pass 1 of :func:`hctsweep.mps.neighbors.subset`: per row of a candidate list (``ptr``
    uint64, ``idx`` uint32), the candidates j with ``|r_ij| < radius`` at the positions
    ``x``, ``y`` (minimum image in x when periodic; the same test as the cell list)."""
    for i in prange(x.shape[0]):
        cnt = 0
        for k in range(ptr[i], ptr[i + 1]):
            cnt += _pair(x, y, i, idx[k], periodic, period)[2] < r2_cut
        counts[i] = cnt


@njit_parallel
def fill_within(ptr, idx, x, y, periodic, period, r2_cut, out_ptr, out_idx, dx_out, dy_out, r_out):
    """Pass 2 of :func:`hctsweep.mps.neighbors.subset`: write the kept candidates of row i, in
    the candidate list's order, from ``out_ptr[i]`` on (``idx``, ``dx``, ``dy``, ``r`` as
    :func:`fill_neighbors` writes them)."""
    for i in prange(x.shape[0]):
        o = out_ptr[i]
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            dx, dy, r2 = _pair(x, y, i, j, periodic, period)
            if r2 < r2_cut:
                out_idx[o] = j
                dx_out[o] = dx
                dy_out[o] = dy
                r_out[o] = np.sqrt(r2)
                o += 1
