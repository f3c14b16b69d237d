"""MPS operators: lattice constants, exact identities on a perfect lattice, a numpy
reference on a jittered lattice, masks, periodicity and thread independence.

On a perfect square lattice (interior particle, all neighbours within re present) the odd
lattice moments vanish and ``sum_j dx^2 w = sum_j dy^2 w = n0*lam/2``, so
Eq. 5 gives ``grad(a x + b y) = (a, b)`` exactly (also with the min variant: the constant
shift ``phi_i - phi_i_min`` multiplies ``sum_j r_ij w / r^2 = 0``), and Eq. 6 gives
``lap(x^2 + y^2) = 2d/(n0 lam) * n0 lam = 2d = 4``, ``lap(x^2) = 2``, ``lap(xy) = 0``.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from hctsweep.mps import operators as mps
from hctsweep.mps import neighbors as nb

D0 = 0.25e-6  # m
LATTICE_TABLE = {2.1: (6.540, 1.388), 2.75: (14.117, 2.107), 3.1: (18.976, 2.449), 4.0: (35.609, 3.707)}


def lattice(nx, ny, d0=D0, jitter=0.0, seed=0):
    """Square lattice centred on the origin, nx * ny particles."""
    i, j = np.meshgrid(np.arange(nx) - (nx - 1) / 2, np.arange(ny) - (ny - 1) / 2, indexing="ij")
    x = i.ravel() * d0
    y = j.ravel() * d0
    if jitter:
        rng = np.random.default_rng(seed)
        x = x + jitter * d0 * rng.uniform(-1, 1, x.size)
        y = y + jitter * d0 * rng.uniform(-1, 1, y.size)
    return x, y


@pytest.fixture(scope="module")
def perfect():
    x, y = lattice(21, 21)
    nl = nb.build(x, y, 4.0 * D0)
    return x, y, nl


def interior(x, y, re, nx=21, d0=D0):
    half = (nx - 1) / 2 * d0
    return (np.abs(x) + re <= half + 1e-3 * d0) & (np.abs(y) + re <= half + 1e-3 * d0)


def test_weight():
    re = 2.1
    w = mps.weight(np.array([0.5, 1.0, 2.0, 2.1, 3.0]), re)
    assert np.allclose(w, [3.2, 1.1, 0.05, 0.0, 0.0], rtol=0, atol=1e-15)
    assert mps.weight(1.0, 2.0) == 1.0
    assert mps.weight(np.array([[1.0, 4.0]]), 2.0).shape == (1, 2)


@pytest.mark.parametrize("re", sorted(LATTICE_TABLE))
def test_lattice_constants_match_the_perfect_lattice_table(re):
    n0, lam = mps.lattice_constants(re)
    assert n0 == pytest.approx(LATTICE_TABLE[re][0], abs=1e-3)
    assert lam == pytest.approx(LATTICE_TABLE[re][1], abs=1e-3)
    n0_si, lam_si = mps.lattice_constants(re, D0)
    assert n0_si == n0
    assert lam_si == pytest.approx(lam * D0**2, rel=1e-14)


def test_lattice_constants_by_hand():
    # re = 2.1: shells r = 1 (4), sqrt2 (4), 2 (4)
    w1, w2, w4 = 1.1, 2.1 / np.sqrt(2) - 1, 0.05
    n0 = 4 * (w1 + w2 + w4)
    lam = 4 * (w1 + 2 * w2 + 4 * w4) / n0
    assert mps.lattice_constants(2.1) == pytest.approx((n0, lam), rel=1e-14)


@pytest.mark.parametrize("re_d0", [2.1, 3.1, 4.0])
def test_number_density_interior_equals_n0(perfect, re_d0):
    x, y, nl = perfect
    re = re_d0 * D0
    n0, _ = mps.lattice_constants(re_d0)
    n = mps.number_density(nl, re)
    m = interior(x, y, re)
    assert m.sum() > 20
    np.testing.assert_allclose(n[m], n0, rtol=1e-12)
    edge = (np.abs(x) > 9.5 * D0) | (np.abs(y) > 9.5 * D0)
    assert np.all(n[edge] < n0 - 1.0)


@pytest.mark.parametrize("re_d0", [2.1, 4.0])
@pytest.mark.parametrize("min_variant", [False, True])
def test_gradient_of_linear_field_exact(perfect, re_d0, min_variant):
    x, y, nl = perfect
    re = re_d0 * D0
    n0, _ = mps.lattice_constants(re_d0)
    a, b, c = 3.0e5, -1.25e5, 7.0  # Pa/m, Pa/m, Pa
    gx, gy = mps.gradient(nl, a * x + b * y + c, re, n0, min_variant=min_variant)
    m = interior(x, y, re)
    np.testing.assert_allclose(gx[m], a, rtol=1e-11)
    np.testing.assert_allclose(gy[m], b, rtol=1e-11)
    # near the edge the stencil is one-sided and Eq. 5 is not exact
    assert np.max(np.abs(gx[~m] - a)) > 1e-3 * a


@pytest.mark.parametrize("re_d0", [2.1, 3.1, 4.0])
def test_laplacian_of_quadratics_exact(perfect, re_d0):
    x, y, nl = perfect
    re = re_d0 * D0
    n0, lam = mps.lattice_constants(re_d0, D0)
    m = interior(x, y, re)
    lap = mps.laplacian(nl, x * x + y * y, re, n0, lam)
    np.testing.assert_allclose(lap[m], 4.0, rtol=1e-10)
    np.testing.assert_allclose(mps.laplacian(nl, x * x, re, n0, lam)[m], 2.0, rtol=1e-10)
    np.testing.assert_allclose(mps.laplacian(nl, x * y, re, n0, lam)[m], 0.0, atol=1e-10)
    # a linear field has zero Laplacian up to rounding: each term carries an error of at
    # most ~2 eps max|phi|, summed with weights sum_j w = n0 and scaled by 2d/(n0 lam)
    lin = 5e5 * x - 2e5 * y + 1.0
    atol = 10 * 4.0 / lam * 2 * np.finfo(float).eps * np.max(np.abs(lin))
    np.testing.assert_allclose(mps.laplacian(nl, lin, re, n0, lam)[m], 0.0, atol=atol)
    assert np.max(np.abs(lap[~m] - 4.0)) > 0.1


def test_divergence_of_linear_field_exact(perfect):
    x, y, nl = perfect
    re = 2.1 * D0
    n0, _ = mps.lattice_constants(2.1)
    u = 2.0e4 * x - 3.0e4 * y + 1e-3
    v = 5.0e4 * x + 0.5e4 * y
    div = mps.divergence(nl, u, v, re, n0)
    m = interior(x, y, re)
    np.testing.assert_allclose(div[m], 2.5e4, rtol=1e-11)


def reference_ops(x, y, ref_nl, phi, u, v, re, n0, lam, mask):
    """Plain numpy reference from the brute-force list."""
    n = len(x)
    ng = np.zeros(n)
    gx = np.zeros(n)
    gy = np.zeros(n)
    gmx = np.zeros(n)
    gmy = np.zeros(n)
    lap = np.zeros(n)
    div = np.zeros(n)
    for i in range(n):
        s = slice(ref_nl.ptr[i], ref_nl.ptr[i + 1])
        j, dx, dy, r = ref_nl.idx[s], ref_nl.dx[s], ref_nl.dy[s], ref_nl.r[s]
        keep = r < re
        ng[i] = np.sum(re / r[keep] - 1)
        keep &= mask[j]
        j, dx, dy, r = j[keep], dx[keep], dy[keep], r[keep]
        w = re / r - 1
        f = (phi[j] - phi[i]) * w / r**2
        gx[i], gy[i] = 2 / n0 * np.sum(f * dx), 2 / n0 * np.sum(f * dy)
        pmin = min(phi[i], phi[j].min()) if j.size else phi[i]
        f = (phi[j] - pmin) * w / r**2
        gmx[i], gmy[i] = 2 / n0 * np.sum(f * dx), 2 / n0 * np.sum(f * dy)
        lap[i] = 4 / (n0 * lam) * np.sum((phi[j] - phi[i]) * w)
        div[i] = 2 / n0 * np.sum(((u[j] - u[i]) * dx + (v[j] - v[i]) * dy) * w / r**2)
    return ng, gx, gy, gmx, gmy, lap, div


@pytest.mark.parametrize("use_mask", [False, True])
def test_operators_match_numpy_reference(use_mask):
    x, y = lattice(18, 14, jitter=0.25, seed=11)
    rng = np.random.default_rng(12)
    phi = np.sin(x / 1e-6) * np.cos(y / 0.7e-6) + 1e6 * x
    u = rng.normal(size=x.size)
    v = rng.normal(size=x.size)
    mask = rng.random(x.size) > 0.3 if use_mask else np.ones(x.size, bool)
    kw = dict(mask=mask) if use_mask else {}
    re = 2.1 * D0
    n0, lam = mps.lattice_constants(2.1, D0)
    nl = nb.build(x, y, 3.1 * D0)  # list radius above re: kernels must test r < re
    ref = reference_ops(x, y, nb.brute_force(x, y, 3.1 * D0), phi, u, v, re, n0, lam, mask)
    got = (mps.number_density(nl, re),
           *mps.gradient(nl, phi, re, n0, min_variant=False, **kw),
           *mps.gradient(nl, phi, re, n0, min_variant=True, **kw),
           mps.laplacian(nl, phi, re, n0, lam, **kw),
           mps.divergence(nl, u, v, re, n0, **kw))
    names = ("n", "gx", "gy", "gmin_x", "gmin_y", "lap", "div")
    for name, g, r in zip(names, got, ref):
        scale = np.max(np.abs(r))
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-12 * scale, err_msg=name)
    # min variant differs from plain for a non-linear field
    assert np.max(np.abs(got[3] - got[1])) > 1e-3 * np.max(np.abs(got[1]))


def test_mask_equals_removing_the_particles():
    x, y = lattice(16, 12, jitter=0.2, seed=3)
    rng = np.random.default_rng(4)
    keep = rng.random(x.size) > 0.25
    phi = (x / 1e-6) ** 2 - np.cos(y / 1e-6)
    u, v = np.sin(x / 1e-6), y / 1e-6
    re = 3.1 * D0
    n0, lam = mps.lattice_constants(3.1, D0)
    full = nb.build(x, y, re)
    sub = nb.build(x[keep], y[keep], re)
    pairs = [
        (mps.laplacian(full, phi, re, n0, lam, mask=keep.astype(np.uint8))[keep],
         mps.laplacian(sub, phi[keep], re, n0, lam)),
        (mps.gradient(full, phi, re, n0, mask=keep)[0][keep], mps.gradient(sub, phi[keep], re, n0)[0]),
        (mps.gradient(full, phi, re, n0, mask=keep)[1][keep], mps.gradient(sub, phi[keep], re, n0)[1]),
        (mps.divergence(full, u, v, re, n0, mask=keep.astype(int))[keep],
         mps.divergence(sub, u[keep], v[keep], re, n0)),
    ]
    for got, want in pairs:
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.max(np.abs(want)))


def test_list_radius_larger_than_re_gives_same_results():
    x, y = lattice(14, 10, jitter=0.3, seed=5)
    phi = np.exp(x / 1e-6) * y / 1e-6
    re = 2.1 * D0
    n0, lam = mps.lattice_constants(2.1, D0)
    small, big = nb.build(x, y, re), nb.build(x, y, 4.0 * D0)
    for f in (lambda nl: mps.number_density(nl, re),
              lambda nl: mps.gradient(nl, phi, re, n0)[0],
              lambda nl: mps.laplacian(nl, phi, re, n0, lam)):
        a, b = f(small), f(big)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.max(np.abs(a)))
    with pytest.raises(ValueError, match="exceeds"):
        mps.number_density(small, 4.0 * D0)


def test_periodic_equals_nonperiodic_interior():
    # one period of 12 columns vs the same lattice tiled three times without periodicity
    nx, ny, re_d0 = 12, 15, 4.0
    period = nx * D0
    i, j = np.meshgrid(np.arange(3 * nx), np.arange(ny), indexing="ij")
    x3, y3 = (i.ravel() + 0.5) * D0 - period, j.ravel() * D0
    mid = (x3 >= 0.0) & (x3 < period)
    xp, yp = x3[mid], y3[mid]
    re = re_d0 * D0
    n0, lam = mps.lattice_constants(re_d0, D0)
    per = nb.build(xp, yp, re, periodic_x=True, x_min=0.0, x_max=period)
    flat = nb.build(x3, y3, re)
    k = 2 * np.pi / period
    phi3 = np.cos(k * x3) + (y3 / 1e-6) ** 2
    u3, v3 = np.sin(k * x3) * y3 / 1e-6, np.cos(2 * k * x3)
    phip, up, vp = phi3[mid], u3[mid], v3[mid]
    cases = [
        (mps.number_density(per, re), mps.number_density(flat, re)[mid]),
        (mps.gradient(per, phip, re, n0)[0], mps.gradient(flat, phi3, re, n0)[0][mid]),
        (mps.gradient(per, phip, re, n0)[1], mps.gradient(flat, phi3, re, n0)[1][mid]),
        (mps.laplacian(per, phip, re, n0, lam), mps.laplacian(flat, phi3, re, n0, lam)[mid]),
        (mps.divergence(per, up, vp, re, n0), mps.divergence(flat, u3, v3, re, n0)[mid]),
    ]
    for got, want in cases:
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * np.max(np.abs(want)))
    # number density is x-independent in the periodic run, n0 away from the y edges
    n = mps.number_density(per, re).reshape(nx, ny)
    np.testing.assert_allclose(n[:, 4:-4], mps.lattice_constants(re_d0)[0], rtol=1e-12)


def test_results_independent_of_threads():
    x, y = lattice(30, 20, jitter=0.2, seed=8)
    phi = np.sin(x / 1e-6) + y / 1e-6
    re = 3.1 * D0
    n0, lam = mps.lattice_constants(3.1, D0)
    nl = nb.build(x, y, re)
    before = numba.get_num_threads()
    out = []
    try:
        for t in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(t)
            out.append((mps.number_density(nl, re), *mps.gradient(nl, phi, re, n0),
                        mps.laplacian(nl, phi, re, n0, lam), mps.divergence(nl, phi, -phi, re, n0)))
    finally:
        numba.set_num_threads(before)
    for a, b in zip(*out):
        assert np.array_equal(a, b)


def test_preallocated_outputs_and_errors(perfect):
    x, y, nl = perfect
    re = 2.1 * D0
    n0, lam = mps.lattice_constants(2.1, D0)
    out = np.full(x.size, np.nan)
    assert mps.number_density(nl, re, out=out) is out
    assert not np.isnan(out).any()
    ox, oy = np.empty(x.size), np.empty(x.size)
    gx, gy = mps.gradient(nl, x, re, n0, out_x=ox, out_y=oy)
    assert gx is ox and gy is oy
    with pytest.raises(ValueError, match="shape"):
        mps.laplacian(nl, x[:-1], re, n0, lam)
    with pytest.raises(ValueError, match="out"):
        mps.laplacian(nl, x, re, n0, lam, out=np.empty(3))
    with pytest.raises(ValueError, match="mask"):
        mps.divergence(nl, x, y, re, n0, mask=np.ones(3, bool))


def test_has_neighbour_matches_brute_force():
    rng = np.random.default_rng(7)
    x, y = rng.uniform(0.0, 12.0, 600), rng.uniform(0.0, 12.0, 600)
    nl = nb.build(x, y, 3.1)
    flags = rng.uniform(size=600) < 0.03
    d = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
    np.fill_diagonal(d, np.inf)
    expect = ((d < 2.1) & flags[None, :]).any(axis=1)
    got = mps.has_neighbour(nl, flags, 2.1)
    assert got.dtype == bool and 0 < expect.sum() < 600
    np.testing.assert_array_equal(got, expect)
