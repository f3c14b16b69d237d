"""Neighbour lists: cell list (numba) against brute force, exactly.

Both use the same floating-point recipe (dx = x_j - x_i, minimum image, r = sqrt(dx*dx +
dy*dy), r < radius), so the sets of pairs and the stored dx, dy, r must agree bit for bit.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from hctsweep.mps import neighbors as nb


def _sorted_rows(nl):
    """(row, idx, dx, dy, r) with every row sorted by j."""
    n = nl.ptr.shape[0] - 1
    row = np.repeat(np.arange(n), np.diff(nl.ptr))
    o = np.lexsort((nl.idx, row))
    return row[o], nl.idx[o], nl.dx[o], nl.dy[o], nl.r[o]


def check_structure(nl, x, y, radius):
    n = len(x)
    assert nl.ptr.dtype == np.int64 and nl.ptr.shape == (n + 1,)
    assert nl.idx.dtype == np.int32
    for a in (nl.dx, nl.dy, nl.r):
        assert a.dtype == np.float64 and a.shape == nl.idx.shape
    assert nl.ptr[0] == 0 and nl.ptr[-1] == nl.idx.size
    assert np.all(np.diff(nl.ptr) >= 0)
    assert nl.radius == radius
    row = np.repeat(np.arange(n), np.diff(nl.ptr))
    assert np.all(nl.idx != row), "self in list"
    assert np.all(nl.r < radius), "r must be strictly below the radius"
    assert np.array_equal(nl.r, np.sqrt(nl.dx * nl.dx + nl.dy * nl.dy))
    assert np.array_equal(nl.dy, y[nl.idx] - y[row])
    # no duplicates within a row
    row_s, j_s, *_ = _sorted_rows(nl)
    assert not np.any((np.diff(row_s) == 0) & (np.diff(j_s) == 0))
    # symmetry with exactly antisymmetric pair vectors
    fwd = _sorted_rows(nl)
    o = np.lexsort((row, nl.idx))
    assert np.array_equal(fwd[0], nl.idx[o])
    assert np.array_equal(fwd[1], row[o])
    assert np.array_equal(fwd[2], -nl.dx[o])
    assert np.array_equal(fwd[3], -nl.dy[o])
    assert np.array_equal(fwd[4], nl.r[o])


def check_against_brute_force(x, y, radius, **kw):
    nl = nb.build(x, y, radius, **kw)
    ref = nb.brute_force(x, y, radius, **kw)
    check_structure(nl, x, y, radius)
    check_structure(ref, x, y, radius)
    assert np.array_equal(nl.ptr, ref.ptr)
    got = _sorted_rows(nl)
    assert np.array_equal(got[1], ref.idx)
    assert np.array_equal(got[2], ref.dx)
    assert np.array_equal(got[3], ref.dy)
    assert np.array_equal(got[4], ref.r)
    return nl


def jittered_lattice(nx, ny, d0, jitter, rng, x0=0.0, y0=0.0):
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x = x0 + (i.ravel() + 0.5) * d0 + jitter * d0 * rng.uniform(-1, 1, nx * ny)
    y = y0 + (j.ravel() + 0.5) * d0 + jitter * d0 * rng.uniform(-1, 1, nx * ny)
    return x, y


@pytest.mark.parametrize("radius", [0.05, 0.13, 0.4, 1.7])
def test_random_points(radius):
    rng = np.random.default_rng(1)
    x = rng.uniform(-2.0, 3.0, 700)
    y = rng.uniform(0.5, 1.5, 700)
    nl = check_against_brute_force(x, y, radius)
    if radius >= 0.13:
        assert nl.nnz > 700


def test_jittered_lattice_si():
    rng = np.random.default_rng(2)
    d0 = 0.25e-6
    x, y = jittered_lattice(40, 20, d0, 0.2, rng, x0=-3e-6, y0=-1e-6)
    nl = check_against_brute_force(x, y, 3.1 * d0)
    interior = (np.abs(x - x.mean()) < 2e-6) & (np.abs(y - y.mean()) < 1e-6)
    counts = np.diff(nl.ptr)[interior]
    assert 24 <= counts.min() and counts.max() <= 36


def test_points_exactly_on_cell_edges():
    radius = 0.3
    corners_x, corners_y = np.linspace(0.0, 2.0, 100), np.linspace(0.0, 0.9, 100)
    grid = nb._grid(corners_x, corners_y, radius, False, 0.0, 0.0)
    x0, y0, hx, hy, ncx, ncy = grid
    assert (ncx, ncy) == (20, 9)  # cell side 0.1 * (1 + 1e-9), not coarsened
    # every cell corner x0 + i*hx, y0 + j*hy, and copies one ulp to either side of it
    gx, gy = np.meshgrid(x0 + np.arange(ncx) * hx, y0 + np.arange(ncy) * hy, indexing="ij")
    gx, gy = gx.ravel(), gy.ravel()
    xe = np.concatenate([corners_x, gx, np.nextafter(gx, -np.inf), gx, np.nextafter(gx, np.inf)])
    ye = np.concatenate([corners_y, gy, gy, np.nextafter(gy, np.inf), np.nextafter(gy, -np.inf)])
    keep = (xe >= 0.0) & (xe <= 2.0) & (ye >= 0.0) & (ye <= 0.9)
    xe, ye = xe[keep], ye[keep]
    assert nb._grid(xe, ye, radius, False, 0.0, 0.0) == grid  # the edges build() uses
    nl = check_against_brute_force(xe, ye, radius)
    assert nl.nnz > 10 * len(xe)
    # periodic: column edges i * period / ncx, including x_min itself and the ulp below
    # x_max (which rounds into the last column or onto x_max's edge and must be clamped)
    period = 2.0
    *_, hxp, _, ncxp, _ = nb._grid(xe, ye, radius, True, 0.0, period)
    ex = np.arange(ncxp) * hxp
    xp = np.concatenate([ex, np.nextafter(ex, -np.inf)[1:], [np.nextafter(period, 0.0)]])
    xp, yp = np.meshgrid(xp, y0 + np.arange(ncy) * hy, indexing="ij")
    xp, yp = xp.ravel(), yp.ravel()
    assert xp.min() == 0.0 and xp.max() < period
    check_against_brute_force(xp, yp, radius, periodic_x=True, x_min=0.0, x_max=period)


def test_pairs_at_exactly_the_radius_are_excluded():
    # coordinates exact multiples of the radius (and of radius/2, all exact binary values)
    radius = 0.5
    i, j = np.meshgrid(np.arange(12), np.arange(6), indexing="ij")
    x = i.ravel() * 0.25
    y = j.ravel() * 0.25
    nl = check_against_brute_force(x, y, radius)
    # interior lattice point at spacing radius/2: neighbours at 1, sqrt2, sqrt(5)/... (in
    # units of 0.25): r^2 in {1, 2, 4 (excluded: r == radius)} -> 4 + 4 = 8
    k = np.flatnonzero((x == 1.0) & (y == 0.5))[0]
    assert nl.ptr[k + 1] - nl.ptr[k] == 8
    assert nl.r.max() < radius


def test_periodic_wraparound_min_image():
    x_min, x_max = -3.7, 2.3
    period = x_max - x_min
    rng = np.random.default_rng(3)
    x = rng.uniform(x_min, x_max, 600)
    y = rng.uniform(0.0, 1.0, 600)
    x[:4] = [x_min, np.nextafter(x_max, -np.inf), x_min + 0.1, x_max - 0.1]
    y[:4] = [0.5, 0.5, 0.2, 0.2]
    nl = check_against_brute_force(x, y, 0.35, periodic_x=True, x_min=x_min, x_max=x_max)
    assert np.all(np.abs(nl.dx) <= 0.5 * period)
    # particle 2 (near x_min) sees particle 3 (near x_max) across the boundary, dx ~ -0.2
    row = nl.idx[nl.ptr[2]:nl.ptr[3]]
    k = nl.ptr[2] + np.flatnonzero(row == 3)[0]
    assert nl.dx[k] == pytest.approx(-0.2, abs=1e-12)
    assert nl.dy[k] == 0.0
    # particles 0 and 1 are a period apart minus one ulp: (nearly) coincident images
    row = nl.idx[nl.ptr[0]:nl.ptr[1]]
    k = nl.ptr[0] + np.flatnonzero(row == 1)[0]
    assert abs(nl.dx[k]) < 1e-14
    # the same points without periodicity miss those pairs
    nl_np = nb.build(x, y, 0.35)
    assert 3 not in nl_np.idx[nl_np.ptr[2]:nl_np.ptr[3]]
    assert nl_np.nnz < nl.nnz


def test_rows_mask_leaves_the_masked_rows_empty_and_the_others_whole():
    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 4.0, 800)
    y = rng.uniform(0.0, 1.0, 800)
    rows = y > 0.2  # (e.g. the dummy layers below a plate: no row, still a neighbour)
    full = nb.build(x, y, 0.3, periodic_x=True, x_min=0.0, x_max=4.0)
    part = nb.build(x, y, 0.3, periodic_x=True, x_min=0.0, x_max=4.0, rows=rows)
    counts = np.diff(part.ptr)
    assert (counts[~rows] == 0).all() and (counts[rows] == np.diff(full.ptr)[rows]).all()
    for i in np.flatnonzero(rows)[:50]:
        a, b = slice(full.ptr[i], full.ptr[i + 1]), slice(part.ptr[i], part.ptr[i + 1])
        for f in ("idx", "dx", "dy", "r"):  # the same entries in the same order, bit for bit
            assert np.array_equal(getattr(full, f)[a], getattr(part, f)[b])
    assert np.isin(np.flatnonzero(~rows), part.idx).any()  # masked particles remain neighbours
    with pytest.raises(ValueError, match="rows"):
        nb.build(x, y, 0.3, rows=rows[:-1])


@pytest.mark.parametrize("period_over_radius", [2.0, 2.5, 3.0, 3.5, 4.2])
def test_periodic_short_periods(period_over_radius):
    # few cell columns (fewer than the stencil width for the shortest periods): wrapped
    # columns that coincide must be visited once
    radius = 0.4
    x_max = period_over_radius * radius
    rng = np.random.default_rng(4)
    x = rng.uniform(0.0, x_max, 300)
    y = rng.uniform(0.0, 2.0, 300)
    check_against_brute_force(x, y, radius, periodic_x=True, x_min=0.0, x_max=x_max)


def test_periodic_lattice_uniform_counts():
    d0 = 0.25e-6
    nx, ny = 24, 12
    x, y = jittered_lattice(nx, ny, d0, 0.0, np.random.default_rng(0))
    nl = check_against_brute_force(x, y, 2.1 * d0, periodic_x=True, x_min=0.0, x_max=nx * d0)
    counts = np.diff(nl.ptr).reshape(nx, ny)
    # every column is equivalent under periodicity; interior rows have 12 neighbours
    assert np.all(counts == counts[0])
    assert np.all(counts[:, 2:-2] == 12)


@pytest.mark.parametrize("radius", [0.1, 0.3, 1.0, 2.1 * 0.25e-6, 4.0 * 0.25e-6, 1e-300, 7.3e150])
def test_r2_cut_is_the_exact_sqrt_threshold(radius):
    t = nb._r2_cut(radius)
    assert np.sqrt(t) >= radius
    assert np.sqrt(np.nextafter(t, 0.0)) < radius


def test_short_periods_use_all_columns_once():
    *_, ncx, _ = nb._grid(np.array([0.0, 0.5]), np.zeros(2), 0.4, True, 0.0, 0.8)
    assert ncx < 2 * nb._REACH + 1


def test_small_and_degenerate_inputs():
    for n in (0, 1):
        x = np.arange(n, dtype=float)
        for nl in (nb.build(x, x, 1.0), nb.brute_force(x, x, 1.0),
                   nb.build(x, x, 1.0, periodic_x=True, x_max=3.0)):
            assert nl.ptr.tolist() == [0] * (n + 1)
            assert nl.idx.size == nl.dx.size == nl.dy.size == nl.r.size == 0
            assert nl.idx.dtype == np.int32 and nl.ptr.dtype == np.int64
    # two particles, in and out of range; all particles in one cell row or column
    nl = check_against_brute_force(np.array([0.0, 0.5]), np.array([0.0, 0.0]), 0.6)
    assert nl.ptr.tolist() == [0, 1, 2]
    nl = check_against_brute_force(np.array([0.0, 0.7]), np.array([0.0, 0.0]), 0.6)
    assert nl.nnz == 0
    check_against_brute_force(np.zeros(50), np.linspace(0, 5, 50), 0.3)
    check_against_brute_force(np.linspace(0, 5, 50), np.zeros(50), 0.3)


def test_far_outlier_does_not_blow_up_the_grid():
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 1, 200)
    y = rng.uniform(0, 1, 200)
    x[0] = 1e9
    *_, ncx, ncy = nb._grid(x, y, 0.1, False, 0.0, 0.0)
    assert ncx * ncy <= 4 * 200
    check_against_brute_force(x, y, 0.1)


def test_deterministic_across_threads():
    rng = np.random.default_rng(6)
    x, y = jittered_lattice(60, 20, 1.0, 0.3, rng)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = nb.build(x, y, 3.1, periodic_x=True, x_min=-1.0, x_max=61.0)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        b = nb.build(x, y, 3.1, periodic_x=True, x_min=-1.0, x_max=61.0)
    finally:
        numba.set_num_threads(before)
    for name in ("ptr", "idx", "dx", "dy", "r"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(periodic_x=True), "x_max"),
        (dict(periodic_x=True, x_min=0.0, x_max=0.0), "x_min < x_max"),
        (dict(periodic_x=True, x_min=0.0, x_max=1.9), "shorter than 2"),
        (dict(periodic_x=True, x_min=0.5, x_max=5.0), r"\[x_min, x_max\)"),
        (dict(periodic_x=True, x_min=0.0, x_max=4.0), r"\[x_min, x_max\)"),
    ],
)
def test_periodic_input_errors(kwargs, match):
    x = np.array([0.0, 1.0, 4.0])
    y = np.zeros(3)
    with pytest.raises(ValueError, match=match):
        nb.build(x, y, 1.0, **kwargs)


def test_other_input_errors():
    with pytest.raises(ValueError, match="radius"):
        nb.build(np.zeros(3), np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="equal length"):
        nb.build(np.zeros(3), np.zeros(4), 1.0)
    with pytest.raises(ValueError, match="finite"):
        nb.build(np.array([0.0, np.nan]), np.zeros(2), 1.0)


def test_neighborlist_is_frozen():
    nl = nb.build(np.array([0.0, 0.5]), np.zeros(2), 1.0)
    with pytest.raises(AttributeError):
        nl.radius = 2.0
    assert nl.n == 2 and nl.nnz == 2


@pytest.mark.parametrize("periodic", [False, True])
def test_subset_of_a_larger_list_is_the_cell_list_of_the_moved_points(periodic):
    """The pressure step's list at r* out of the r^n list: the same pairs as a fresh cell
    list at the moved positions, bit for bit, as long as every move is within the bound;
    None (the caller builds) once the bound leaves no room."""
    rng = np.random.default_rng(7)
    d0, nx, ny = 0.25e-6, 40, 16
    x, y = jittered_lattice(nx, ny, d0, 0.2, rng)
    kw = dict(periodic_x=True, x_min=0.0, x_max=nx * d0) if periodic else {}
    big = nb.build(x, y, 3.1 * d0, **kw)
    shift = 0.45 * d0  # 2.1 + 2 * 0.45 = 3.0 < 3.1
    ang = rng.uniform(0.0, 2.0 * np.pi, x.size)
    mag = shift * np.sqrt(rng.uniform(0.0, 1.0, x.size))
    mag[:5] = shift  # some at the bound itself
    x2, y2 = x + mag * np.cos(ang), y + mag * np.sin(ang)
    if periodic:
        x2 = np.mod(x2, nx * d0)
    sub = nb.subset(big, x2, y2, 2.1 * d0, shift, **kw)
    check_structure(sub, x2, y2, 2.1 * d0)
    ref = nb.build(x2, y2, 2.1 * d0, **kw)
    assert np.array_equal(sub.ptr, ref.ptr)
    for a, b in zip(_sorted_rows(sub), _sorted_rows(ref)):
        assert np.array_equal(a, b)
    assert nb.subset(big, x2, y2, 2.1 * d0, 0.51 * d0, **kw) is None  # 2.1 + 1.02 > 3.1
    assert nb.subset(big, x2[:-1], y2[:-1], 2.1 * d0, 0.0, **kw) is None  # other particles
