"""Viscous term: matrix identities, implicit vs explicit step, boundedness, stability limit.

The implicit matrix equals a brute-force dense build (harmonic pair viscosity, wall
neighbours on the diagonal), is consistent with the explicit operator to round-off
(A u - u = -dt nu lap u), one backward-Euler step differs from the forward-Euler one by
exactly (dt nu L)^2 u to leading order, and it obeys the maximum principle at any dt.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from kdtree_lists import kdtree_neighbours, lattice_sums
import scipy.sparse as sp

from hctsweep.linalg.pressure import SolverError
from hctsweep.linalg.viscosity import (LATTICE_EXPLICIT_LIMIT, WALL_KINDS, ViscousSolver,
                                assemble_viscous, explicit_viscous_acceleration,
                                explicit_viscous_dt_limit, laplacian_weights, viscous_boundary_rhs)

D0 = 0.25e-6
NU = 1.0e-6  # plasma: mu / rho, m^2/s


# ------------------------------------------------------------------ private helpers
def _channel(nx=24, ny=10, wall=1, dummy=3, jitter=0.05, seed=0, re_d0=2.1, periodic=True,
             list_radius_d0=None):
    rng = np.random.default_rng(seed)
    ix, iy = np.meshgrid(np.arange(nx), np.arange(-(wall + dummy), ny + wall + dummy), indexing="ij")
    ix, iy = ix.ravel(), iy.ravel()
    x = (ix + 0.5) * D0
    y = (iy + 0.5) * D0
    kind = np.zeros(x.shape[0], dtype=np.int8)
    kind[(iy < 0) | (iy >= ny)] = 3
    kind[(iy < -wall) | (iy >= ny + wall)] = 4
    fluid = kind == 0
    x[fluid] += jitter * D0 * rng.uniform(-1, 1, fluid.sum())
    y[fluid] += jitter * D0 * rng.uniform(-1, 1, fluid.sum())
    re = re_d0 * D0
    n0, lam = lattice_sums(re_d0)
    nl = kdtree_neighbours(x, y, (list_radius_d0 or re_d0) * D0, box=(nx * D0, None) if periodic else None)
    return SimpleNamespace(x=x, y=y, kind=kind, re=re, n0=n0, lam=lam * D0 * D0, nl=nl, ix=ix, iy=iy)


def _velocity(s, seed=1):
    """A smooth profile plus a rough part; zero on walls and dummies."""
    rng = np.random.default_rng(seed)
    u = 1e-2 * np.sin(np.pi * s.y / s.y[s.kind == 0].max()) + 1e-3 * rng.standard_normal(s.x.size)
    v = 1e-3 * rng.standard_normal(s.x.size)
    u[s.kind >= 3] = 0.0
    v[s.kind >= 3] = 0.0
    return u, v


def _explicit(s, u, v, nu, wall_kinds=WALL_KINDS, weights=None):
    au, av = np.empty_like(u), np.empty_like(v)
    return explicit_viscous_acceleration(s.nl, s.kind, u, v, s.re, s.n0, s.lam, nu, au, av,
                                         wall_kinds=wall_kinds, weights=weights)


# ----------------------------------------------------------------------------- tests
@pytest.mark.parametrize("wall_kinds", [(3,), (3, 4)])
def test_matrix_equals_brute_force(wall_kinds):
    s = _channel(nx=10, ny=5, periodic=False, list_radius_d0=3.0)
    rng = np.random.default_rng(2)
    nu = np.where(rng.random(s.x.size) < 0.3, 5 * NU, NU)  # inner fluid 5x more viscous
    dt = 3.0 * D0**2 / NU
    A, unk = assemble_viscous(s.nl, s.kind, s.re, s.n0, s.lam, nu, dt, wall_kinds=wall_kinds)
    np.testing.assert_array_equal(unk, np.flatnonzero(s.kind < 3))
    coef = 4.0 / (s.n0 * s.lam)
    ref = np.eye(unk.size)
    col = {p: k for k, p in enumerate(unk)}
    for k, i in enumerate(unk):
        for j in range(s.x.size):
            r = np.hypot(s.x[j] - s.x[i], s.y[j] - s.y[i])
            if j == i or r >= s.re:
                continue
            w = s.re / r - 1.0
            if s.kind[j] < 3:
                c = dt * coef * w * 2 * nu[i] * nu[j] / (nu[i] + nu[j])
                ref[k, k] += c
                ref[k, col[j]] -= c
            elif s.kind[j] in wall_kinds:
                ref[k, k] += dt * coef * w * nu[i]
    np.testing.assert_allclose(A.toarray(), ref, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("weighted", [False, True])
def test_spd_m_matrix(weighted):
    s = _channel(nx=12, ny=6, jitter=0.15)
    nu = np.full(s.x.size, NU)
    w = laplacian_weights(s.nl, s.kind, s.re, s.n0, s.lam) if weighted else None
    A, _ = assemble_viscous(s.nl, s.kind, s.re, s.n0, s.lam, nu, 40 * D0**2 / NU, weights=w)
    dense = A.toarray()
    assert np.abs(dense - dense.T).max() <= 1e-15 * np.abs(dense).max()
    assert np.linalg.eigvalsh(dense)[0] >= 1.0 - 1e-12  # I plus a positive semidefinite part
    off = dense - np.diag(np.diag(dense))
    assert off.max() <= 0.0 and np.all(dense.sum(axis=1) >= 1.0 - 1e-12)


@pytest.mark.parametrize("weighted", [False, True])
@pytest.mark.parametrize("wall_kinds", [(3,), (3, 4)])
def test_implicit_operator_is_the_explicit_one(wall_kinds, weighted):
    """(A u - u) = -dt * nu lap(u) on the fluid, walls at rest: the same operator to round-off."""
    s = _channel()
    nu = np.where(s.iy % 4 == 1, 3 * NU, NU)
    u, v = _velocity(s)
    dt = 2.0 * D0**2 / NU
    w = laplacian_weights(s.nl, s.kind, s.re, s.n0, s.lam, wall_kinds=wall_kinds) if weighted else None
    A, unk = assemble_viscous(s.nl, s.kind, s.re, s.n0, s.lam, nu, dt, wall_kinds=wall_kinds, weights=w)
    au, av = _explicit(s, u, v, nu, wall_kinds, weights=w)
    np.testing.assert_allclose(A @ u[unk] - u[unk], -dt * au[unk], rtol=0, atol=1e-12 * np.abs(u).max())
    np.testing.assert_allclose(A @ v[unk] - v[unk], -dt * av[unk], rtol=0, atol=1e-12 * np.abs(v).max())
    assert not au[s.kind >= 3].any()


def _sheared_lattice(offset, re_d0, n=12):
    """A square lattice whose rows are shifted by ``offset`` d0 per row (the arrangement of
    lattice rows sliding past each other in shear), with its viscous operator's inputs."""
    ix, iy = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    x = (ix + offset * iy).ravel() * D0
    y = iy.ravel() * D0
    kind = np.zeros(x.size, dtype=np.int8)
    n0, lam = lattice_sums(re_d0)
    nl = kdtree_neighbours(x, y, re_d0 * D0)
    inner = np.hypot(x, y) < 2 * D0  # full support, far from the edge of the patch
    return SimpleNamespace(x=x, y=y, kind=kind, re=re_d0 * D0, n0=n0, lam=lam * D0 * D0, nl=nl, inner=inner)


@pytest.mark.parametrize("re_d0", [2.1, 3.1, 3.72])
def test_direction_weights_make_the_laplacian_exact_on_sheared_lattices(re_d0):
    """On a perfect lattice the weights are 1 and the operator is Eq. 6; with the rows
    shifted (as in shear flow) Eq. 6 misses the Laplacian of quadratic fields by up to
    ~10 % (its lattice normalisation no longer holds), the weighted operator is exact."""
    s = _sheared_lattice(0.0, re_d0)
    bxx, bxy, byy = laplacian_weights(s.nl, s.kind, s.re, s.n0, s.lam)
    np.testing.assert_allclose(bxx[s.inner], 1.0, atol=1e-12)
    np.testing.assert_allclose(byy[s.inner], 1.0, atol=1e-12)
    np.testing.assert_allclose(bxy[s.inner], 0.0, atol=1e-12)
    worst_plain = 0.0
    for offset in (0.25, 0.5):
        s = _sheared_lattice(offset, re_d0)
        w = laplacian_weights(s.nl, s.kind, s.re, s.n0, s.lam)
        for field, exact in ((s.x**2, 2.0), (s.y**2, 2.0), (s.x * s.y, 0.0)):
            field = field / D0**2
            zero = np.zeros_like(field)
            plain, _ = _explicit(s, field, zero, 1.0)
            weighted, _ = _explicit(s, field, zero, 1.0, weights=w)
            np.testing.assert_allclose(weighted[s.inner] * D0**2, exact, rtol=0, atol=1e-9)
            worst_plain = max(worst_plain, np.abs(plain[s.inner] * D0**2 - exact).max())
    assert worst_plain > 0.03


@pytest.mark.parametrize("weighted", [False, True])
def test_moving_wall_rhs_matches_explicit(weighted):
    s = _channel()
    nu = np.full(s.x.size, NU)
    u, v = _velocity(s)
    u[s.kind == 3] = np.where(s.y[s.kind == 3] > 0, 1e-2, 0.0)  # sliding top plate (Couette)
    dt = D0**2 / NU
    w = laplacian_weights(s.nl, s.kind, s.re, s.n0, s.lam) if weighted else None
    A, unk = assemble_viscous(s.nl, s.kind, s.re, s.n0, s.lam, nu, dt, weights=w)
    bu, bv = viscous_boundary_rhs(s.nl, s.kind, u, v, s.re, s.n0, s.lam, nu, dt, weights=w)
    au, _ = _explicit(s, u, v, nu, weights=w)
    np.testing.assert_allclose(A @ u[unk] - bu - u[unk], -dt * au[unk], rtol=0, atol=1e-12 * 1e-2)
    assert not bv.any()
    # prescribed fluid particles (the first columns) act like walls
    nu = np.where(s.iy % 3 == 0, 4 * NU, NU)
    pres = (s.kind < 3) & (s.ix < 3)
    A, unk = assemble_viscous(s.nl, s.kind, s.re, s.n0, s.lam, nu, dt, prescribed=pres)
    assert not pres[unk].any() and unk.size == np.count_nonzero(s.kind < 3) - pres.sum()
    bu, bv = viscous_boundary_rhs(s.nl, s.kind, u, v, s.re, s.n0, s.lam, nu, dt, prescribed=pres)
    au, av = np.empty_like(u), np.empty_like(v)
    explicit_viscous_acceleration(s.nl, s.kind, u, v, s.re, s.n0, s.lam, nu, au, av, prescribed=pres)
    np.testing.assert_allclose(A @ u[unk] - bu - u[unk], -dt * au[unk], rtol=0, atol=1e-12 * 1e-2)
    np.testing.assert_allclose(A @ v[unk] - bv - v[unk], -dt * av[unk], rtol=0, atol=1e-12 * 1e-2)
    assert not au[pres].any()


def _steps(s, u, v, nu, ratio):
    dt = ratio * D0**2 / NU
    A, unk = assemble_viscous(s.nl, s.kind, s.re, s.n0, s.lam, nu, dt)
    ui, vi, info = ViscousSolver(1e-13).solve(A, u[unk], v[unk])
    au, av = _explicit(s, u, v, nu)
    return unk, ui, vi, u[unk] + dt * au[unk], v[unk] + dt * av[unk], dt


def test_small_step_matches_explicit_to_second_order():
    s = _channel()
    nu = np.full(s.x.size, NU)
    u, v = _velocity(s)
    diffs = []
    for ratio in (2e-3, 1e-3):
        unk, ui, vi, ue, ve, dt = _steps(s, u, v, nu, ratio)
        # leading term of backward minus forward Euler: (dt nu L)^2 u
        l1u, l1v = _explicit(s, u, v, nu)
        l2u, l2v = _explicit(s, dt * l1u, dt * l1v, nu)
        pred = np.r_[dt * l2u[unk], dt * l2v[unk]]
        diff = np.r_[ui - ue, vi - ve]
        assert np.linalg.norm(diff - pred) <= 2e-2 * np.linalg.norm(pred)
        diffs.append(np.linalg.norm(diff))
        assert np.linalg.norm(diff) <= 1e-2 * np.linalg.norm(np.r_[ue - u[unk], ve - v[unk]])
    assert diffs[0] / diffs[1] == pytest.approx(4.0, rel=2e-2)


def test_large_step_stays_bounded():
    s = _channel(nx=16, ny=10)
    nu = np.full(s.x.size, NU)
    u, v = _velocity(s)
    u += np.where(s.kind < 3, 1e-3 * (-1.0) ** (s.ix + s.iy), 0.0)  # checkerboard: stiffest mode
    ratio = 40.0
    dt = ratio * D0**2 / NU
    A, unk = assemble_viscous(s.nl, s.kind, s.re, s.n0, s.lam, nu, dt)
    solver = ViscousSolver(1e-10)
    ui, vi = u[unk], v[unk]
    for _ in range(5):
        peak = max(np.abs(ui).max(), np.abs(vi).max())
        ui, vi, info = solver.solve(A, ui, vi)
        assert max(np.abs(ui).max(), np.abs(vi).max()) <= peak * (1 + 1e-8)  # maximum principle
    # the explicit step at the same dt blows up (the case is stiff)
    ue, ve = u.copy(), v.copy()
    for _ in range(3):
        au, av = _explicit(s, ue, ve, nu)
        ue, ve = ue + dt * au, ve + dt * av
    assert np.abs(ue).max() > 1e3 * np.abs(u).max()


def _symbol(kx, ky, re_d0=2.1):
    """Fourier symbol of -lap*d0^2/(2d/(n0 lambda)) on a perfect lattice: sum_j w_j (1 - cos k.r_j)."""
    k = int(np.ceil(re_d0))
    a, b = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    a, b = a.ravel(), b.ravel()
    r = np.hypot(a, b)
    keep = (r > 0) & (r < re_d0)
    return sum((re_d0 / rj - 1.0) * (1.0 - np.cos(kx * aj + ky * bj))
               for aj, bj, rj in zip(a[keep], b[keep], r[keep]))


def test_explicit_limit_on_perfect_lattice():
    """Spectrum of -lap on a periodic perfect lattice = its Fourier symbol; the stability limit."""
    n = 16
    ix, iy = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x, y = ix.ravel() * D0, iy.ravel() * D0
    kind = np.zeros(x.size, dtype=np.int8)
    n0, lam = lattice_sums(2.1)
    nl = kdtree_neighbours(x, y, 2.1 * D0, box=(n * D0, n * D0))
    dt = D0**2 / NU
    A, _ = assemble_viscous(nl, kind, 2.1 * D0, n0, lam * D0**2, NU, dt)
    eig = np.linalg.eigvalsh(A.toarray() - np.eye(x.size))  # dt nu eig(-lap), dt nu = d0^2
    kk = 2 * np.pi * np.arange(n) / n
    kx, ky = np.meshgrid(kk, kk)
    expected = np.sort((4.0 / (n0 * lam) * _symbol(kx, ky)).ravel())
    np.testing.assert_allclose(eig, expected, rtol=1e-10, atol=1e-12)
    # forward Euler is stable while nu dt lambda_max <= 2; the continuum maximum of the symbol
    # sits near k = (pi, 0.73 pi), slightly above the checkerboard's 8.8
    t = np.linspace(0.0, np.pi, 801)
    s_max = _symbol(*np.meshgrid(t, t)).max()
    assert 8.8 < s_max < 8.83
    limit = 2.0 / (4.0 / (n0 * lam) * s_max)
    assert limit == pytest.approx(LATTICE_EXPLICIT_LIMIT, abs=5e-4)
    assert explicit_viscous_dt_limit(NU, D0, 0.5) == pytest.approx(0.5 * D0**2 / NU, rel=1e-15)
    with pytest.raises(ValueError):
        explicit_viscous_dt_limit(0.0, D0, 0.5)


def test_viscous_solver_error_and_warm_start():
    s = _channel()
    nu = np.full(s.x.size, NU)
    u, v = _velocity(s)
    A, unk = assemble_viscous(s.nl, s.kind, s.re, s.n0, s.lam, nu, 10 * D0**2 / NU)
    with pytest.raises(SolverError, match="residuals"):
        ViscousSolver(1e-15, maxiter=1).solve(A, u[unk], v[unk])
    uu, vv, info = ViscousSolver(1e-8).solve(A, u[unk], v[unk])
    assert info["residual"] <= 1e-8 and info["iterations"] == max(info["iterations_u"], info["iterations_v"])
    _, _, warm = ViscousSolver(1e-8).solve(A, u[unk], v[unk], x0_u=uu, x0_v=vv)
    assert warm["iterations"] < info["iterations"]
    zero = ViscousSolver(1e-8).solve(A, np.zeros(unk.size), v[unk])
    assert not zero[0].any() and zero[2]["iterations_u"] == 0


def _poiseuille_flow_rate_error(ny, wall_kinds):
    """Steady -nu L u = g, periodic strip, wall rows on the plate surfaces y = 0, D = ny d0."""
    nx = 8
    ix, iy = np.meshgrid(np.arange(nx), np.arange(-3, ny + 4), indexing="ij")
    ix, iy = ix.ravel(), iy.ravel()
    x, y = (ix + 0.5) * D0, iy * D0
    kind = np.zeros(x.size, dtype=np.int8)
    kind[(iy <= 0) | (iy >= ny)] = 3
    kind[(iy < 0) | (iy > ny)] = 4
    n0, lam = lattice_sums(2.1)
    nl = kdtree_neighbours(x, y, 2.1 * D0, box=(nx * D0, None))
    dt = 1.0
    A, unk = assemble_viscous(nl, kind, 2.1 * D0, n0, lam * D0**2, NU, dt, wall_kinds=wall_kinds)
    g = 1.0
    # the steady state of repeated backward-Euler steps: (A - I) u = dt g, solved to 1e-12
    K = (A - sp.identity(A.shape[0], format="csr")).tocsr()
    u, _, _ = ViscousSolver(1e-12).solve(K, np.full(unk.size, dt * g), np.zeros(unk.size))
    depth = ny * D0
    q = D0 * u.sum() / nx  # trapezoid rule across the gap (u = 0 on the surfaces)
    return q / (g * depth**3 / (12 * NU)) - 1.0


def test_poiseuille_flow_rate_converges_with_d0():
    """Measured: +0.30 % at D = 36 d0 with dummies counted (+0.67 % without); the error falls
    by 1.48 from D/d0 = 18 to 36 and by 1.77 from 36 to 72 (towards first order)."""
    e18, e36, e72 = (_poiseuille_flow_rate_error(ny, (3, 4)) for ny in (18, 36, 72))
    assert 0.0 < e36 < 0.005
    assert e18 > e36 > e72 > 0.0
    assert 1.6 < e36 / e72 < 2.1
    assert _poiseuille_flow_rate_error(36, (3,)) > 1.8 * e36  # dummies halve the slip error
