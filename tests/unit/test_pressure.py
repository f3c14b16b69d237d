"""Pressure Poisson equation: assembly identities, manufactured solution, solvers.

Exact identities at tight tolerances: the assembled matrix equals a brute-force dense
build from the positions, is symmetric positive definite, reproduces x^2 + y^2 exactly on a
perfect lattice (the MPS Laplacian of Eq. 6 is exact for quadratics there), and the three
solver methods agree.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from kdtree_lists import kdtree_neighbours, lattice_sums
import scipy.sparse as sp

from hctsweep.linalg.pressure import PPE_SOLVERS, PressureSolver, SolverError, assemble_ppe, laplacian_coefficient

D0 = 0.25e-6
RHO = 1.0e3
DT = 2.5e-6


# ------------------------------------------------------------------ private helpers
def _channel(nx, ny, wall=1, dummy=3, jitter=0.05, seed=0, outlet_cols=1):
    """Fluid lattice nx x ny between a wall layer and dummy layers; last columns Dirichlet."""
    rng = np.random.default_rng(seed)
    ix, iy = np.meshgrid(np.arange(nx), np.arange(-(wall + dummy), ny + wall + dummy), indexing="ij")
    ix, iy = ix.ravel(), iy.ravel()
    x = (ix + 0.5) * D0
    y = (iy + 0.5) * D0
    kind = np.zeros(x.shape[0], dtype=np.int8)
    kind[(iy < 0) | (iy >= ny)] = 3
    kind[(iy < -wall) | (iy >= ny + wall)] = 4
    fluid = kind == 0
    kind[fluid & (iy % 3 == 1)] = 1  # some inner-fluid and membrane kinds: same equation
    kind[fluid & (iy % 5 == 2)] = 2
    x[fluid] += jitter * D0 * rng.uniform(-1, 1, fluid.sum())
    y[fluid] += jitter * D0 * rng.uniform(-1, 1, fluid.sum())
    dirichlet = fluid & (ix >= nx - outlet_cols)
    return x, y, kind, dirichlet


def _number_density(nl, re, n):
    w = np.where(nl.r < re, re / nl.r - 1.0, 0.0)
    i = np.repeat(np.arange(n), np.diff(nl.ptr))
    return np.bincount(i, weights=w, minlength=n)


def _setup(nx=40, ny=12, re_d0=2.1, list_radius_d0=None, seed=0, **kw):
    x, y, kind, dirichlet = _channel(nx, ny, seed=seed, **kw)
    re = re_d0 * D0
    n0, lam = lattice_sums(re_d0)
    nl = kdtree_neighbours(x, y, (list_radius_d0 or re_d0) * D0)
    n_star = _number_density(nl, re, x.shape[0])
    return SimpleNamespace(x=x, y=y, kind=kind, dirichlet=dirichlet, re=re, n0=n0,
                           lam=lam * D0 * D0, nl=nl, n_star=n_star)


def _dense_reference(x, y, kind, dirichlet, re, n0, lam):
    """Brute force: -(MPS Laplacian) on the unknowns, from all pairs of positions."""
    unk = np.flatnonzero((kind != 4) & ~dirichlet)
    fixed = (kind != 4) & dirichlet
    coef = 4.0 / (n0 * lam)
    A = np.zeros((unk.size, unk.size))
    col = {p: k for k, p in enumerate(unk)}
    for k, i in enumerate(unk):
        for j in range(x.shape[0]):
            if j == i or kind[j] == 4:
                continue
            r = np.hypot(x[j] - x[i], y[j] - y[i])
            if r >= re:
                continue
            w = re / r - 1.0
            A[k, k] += coef * w
            if not fixed[j]:
                A[k, col[j]] -= coef * w
    return A, unk


# ----------------------------------------------------------------------------- tests
def test_lattice_constants_match_the_perfect_lattice_table():
    n0, lam = lattice_sums(2.1)
    assert n0 == pytest.approx(6.540, abs=5e-4) and lam == pytest.approx(1.388, abs=5e-4)
    n0, lam = lattice_sums(4.0)
    assert n0 == pytest.approx(35.609, abs=5e-4) and lam == pytest.approx(3.707, abs=5e-4)


@pytest.mark.parametrize("list_radius_d0", [None, 3.2])
def test_matrix_equals_brute_force(list_radius_d0):
    # a list built at a larger radius must give the same matrix (kernel tests r < re)
    s = _setup(nx=14, ny=6, list_radius_d0=list_radius_d0)
    A, b, unknowns = assemble_ppe(s.nl, s.kind, s.dirichlet, s.re, s.n0, s.lam, RHO, DT, s.n_star)
    ref, unk_ref = _dense_reference(s.x, s.y, s.kind, s.dirichlet, s.re, s.n0, s.lam)
    np.testing.assert_array_equal(unknowns, unk_ref)
    assert isinstance(A, sp.csr_matrix) and A.has_sorted_indices
    np.testing.assert_allclose(A.toarray(), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    assert not np.any(s.kind[unknowns] == 4) and not np.any(s.dirichlet[unknowns])
    assert np.any(s.kind[unknowns] == 3)  # walls are unknowns


def test_symmetric_positive_definite():
    s = _setup(nx=16, ny=6)
    A, _, _ = assemble_ppe(s.nl, s.kind, s.dirichlet, s.re, s.n0, s.lam, RHO, DT, s.n_star)
    dense = A.toarray()
    assert np.abs(dense - dense.T).max() <= 1e-15 * np.abs(dense).max()
    eig = np.linalg.eigvalsh(dense)
    assert eig[0] > 1e-6 * eig[-1]


def test_source_terms():
    s = _setup(nx=12, ny=6)
    rng = np.random.default_rng(3)
    div_u = rng.standard_normal(s.x.shape[0]) * 1e3
    args = (s.nl, s.kind, s.dirichlet, s.re, s.n0, s.lam, RHO, DT, s.n_star)
    _, b, unk = assemble_ppe(*args)
    dens = RHO / DT**2 * (s.n_star - s.n0) / s.n0
    np.testing.assert_allclose(b, dens[unk], rtol=1e-14)
    _, b, unk = assemble_ppe(*args, div_u=div_u, alpha=0.3, source="mixed")
    np.testing.assert_allclose(b, -(RHO / DT) * div_u[unk] + 0.3 * dens[unk], rtol=1e-12,
                               atol=1e-14 * np.abs(b).max())
    with pytest.raises(ValueError, match="density, mixed"):
        assemble_ppe(*args, source="nope")
    with pytest.raises(ValueError, match="div_u"):
        assemble_ppe(*args, source="mixed")
    # split: the density part on its own, the rest is the divergence part (alpha = 0)
    _, b_all, unk, b_dens = assemble_ppe(*args, div_u=div_u, alpha=0.3, source="mixed", split=True)
    _, b_div, _ = assemble_ppe(*args, div_u=div_u, alpha=0.0, source="mixed")
    np.testing.assert_allclose(b_dens, 0.3 * dens[unk], rtol=1e-14)
    np.testing.assert_allclose(b_all - b_dens, b_div, rtol=0, atol=1e-12 * np.abs(b_all).max())
    with pytest.raises(ValueError, match="split"):
        assemble_ppe(*args, split=True)


def test_compression_gives_positive_pressure():
    s = _setup(nx=20, ny=10, jitter=0.0)
    n_star = np.full_like(s.n_star, s.n0)
    centre = np.argmin(np.hypot(s.x - 10 * D0, s.y - 5 * D0))
    n_star[centre] = 1.01 * s.n0  # a compressed particle
    A, b, unk = assemble_ppe(s.nl, s.kind, s.dirichlet, s.re, s.n0, s.lam, RHO, DT, n_star)
    p, _ = PressureSolver("direct", 1e-10).solve(A, b)
    assert p.min() > -1e-12 * p.max() and np.argmax(p) == np.searchsorted(unk, centre)


@pytest.mark.parametrize("method", sorted(PPE_SOLVERS))
def test_manufactured_quadratic_exact(method):
    """p = x^2 + y^2 on a perfect lattice: lap p = 2d = 4 exactly at full-support particles."""
    m = 22
    ix, iy = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    x = (ix.ravel() - 7.3) * D0
    y = (iy.ravel() - 4.1) * D0
    kind = np.zeros(x.shape[0], dtype=np.int8)
    # two outer layers (re = 2.1 d0 reaches 2 d0) are Dirichlet with the exact values
    edge = np.minimum.reduce([ix.ravel(), iy.ravel(), m - 1 - ix.ravel(), m - 1 - iy.ravel()])
    dirichlet = edge < 2
    re = 2.1 * D0
    n0, lam = lattice_sums(2.1)
    lam *= D0 * D0
    nl = kdtree_neighbours(x, y, re)
    exact = x * x + y * y
    div_u = np.full(x.shape[0], 4.0 * DT / RHO)  # (rho/dt) div_u = 4 = lap p
    A, b, unk = assemble_ppe(nl, kind, dirichlet, re, n0, lam, RHO, DT,
                             np.full(x.shape[0], n0), div_u=div_u, alpha=0.0, source="mixed",
                             p_dirichlet=exact)
    p, info = PressureSolver(method, 1e-13).solve(A, b)
    assert np.abs(p - exact[unk]).max() <= 1e-10 * np.abs(exact).max()
    assert info["residual"] <= 1e-12


def test_three_solvers_agree():
    s = _setup(nx=60, ny=12, seed=1)
    A, b, _ = assemble_ppe(s.nl, s.kind, s.dirichlet, s.re, s.n0, s.lam, RHO, DT, s.n_star)
    sols = {}
    for method in PPE_SOLVERS:
        for amg_kind in (("sa", "rs") if method == "amg" else ("sa",)):
            sols[method, amg_kind], info = PressureSolver(method, 1e-10, amg_kind=amg_kind).solve(A, b)
            assert info["residual"] <= 1e-10 and info["method"] == method
    ref = sols["direct", "sa"]
    for key, p in sols.items():
        assert np.linalg.norm(p - ref) <= 1e-6 * np.linalg.norm(ref), key


def _smooth_rhs(s, A, unk):
    """b of a linear pressure drop (the Poiseuille field) plus the density-noise source."""
    p_lin = 150.0 * (1.0 - s.x / s.x.max())
    return A @ p_lin[unk] + 0.01 * RHO / DT**2 * (s.n_star[unk] - s.n0) / s.n0


def _perturbed(s, amount, seed):
    rng = np.random.default_rng(seed)
    x, y = s.x.copy(), s.y.copy()
    fluid = s.kind < 3
    x[fluid] += amount * D0 * rng.uniform(-1, 1, fluid.sum())
    y[fluid] += amount * D0 * rng.uniform(-1, 1, fluid.sum())
    nl = kdtree_neighbours(x, y, s.re)
    return SimpleNamespace(**{**vars(s), "x": x, "y": y, "nl": nl,
                              "n_star": _number_density(nl, s.re, x.shape[0])})


@pytest.mark.parametrize("amg_kind", ["rs", "rs-symmetric"])
def test_numba_cycle_is_pyamgs_v_cycle_and_scipy_cg(amg_kind):
    """The numba V-cycle (kernels/amg.py) against pyamg's own preconditioner, and its CG
    against scipy's cg with that preconditioner: the same iterates to round-off."""
    import scipy.sparse.linalg as spla

    from hctsweep.kernels import amg as _amg
    from hctsweep.linalg.pressure import _NUMBA_CYCLE, _amg_builder, _Hierarchy

    s = _setup(nx=200, ny=20, seed=3)
    A, b, _ = assemble_ppe(s.nl, s.kind, s.dirichlet, s.re, s.n0, s.lam, RHO, DT, s.n_star)
    ml = _amg_builder(amg_kind)(A)
    assert len(ml.levels) >= 3  # a real multilevel cycle, not the coarse solve alone
    h = _Hierarchy(ml, *_NUMBA_CYCLE[amg_kind])
    r = np.random.default_rng(7).standard_normal(A.shape[0])
    z = np.empty_like(r)
    work = [np.empty(h.vo[-1]) for _ in range(3)]
    _amg.vcycle(h.nlev, h.vo, *h.a, *h.p, *h.r, h.cinv, h.pre, h.post, r, z, *work)
    z_ref = ml.aspreconditioner(cycle="V").matvec(r)
    np.testing.assert_allclose(z, z_ref, rtol=0, atol=1e-12 * np.abs(z_ref).max())
    # CG on a different matrix than the hierarchy's (a reused hierarchy)
    s1 = _perturbed(s, 0.01, seed=8)
    A1, b1, _ = assemble_ppe(s1.nl, s1.kind, s1.dirichlet, s1.re, s1.n0, s1.lam, RHO, DT, s1.n_star)
    count = [0]
    x_ref, info = spla.cg(A1, b1, rtol=1e-9, atol=0.0, M=ml.aspreconditioner(cycle="V"),
                          callback=lambda _x: count.__setitem__(0, count[0] + 1))
    assert info == 0
    x = np.zeros_like(b1)
    iters, res, ok = h.pcg(A1, b1, x, 1e-9, 1000)
    assert ok and iters == count[0] and res <= 1e-9
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-10 * np.abs(x_ref).max())
    # a small system (for rs below its 100-unknown coarsest level: the coarse solve alone)
    t = _setup(nx=8, ny=4, seed=5)
    At, bt, _ = assemble_ppe(t.nl, t.kind, t.dirichlet, t.re, t.n0, t.lam, RHO, DT, t.n_star)
    if amg_kind == "rs":
        assert len(_amg_builder(amg_kind)(At).levels) == 1
    pt, info = PressureSolver("amg", 1e-10, amg_kind=amg_kind).solve(At, bt)
    pd, _ = PressureSolver("direct", 1e-10).solve(At, bt)
    assert info["iterations"] <= (2 if amg_kind == "rs" else 20)  # (rs: the pinv solve is exact)
    np.testing.assert_allclose(pt, pd, rtol=0, atol=1e-8 * np.abs(pd).max())


@pytest.mark.parametrize("method,amg_kind", [("amg", "sa"), ("amg", "rs"), ("cg", "sa")])
def test_warm_start_reduces_iterations(method, amg_kind):
    s0 = _setup(nx=80, ny=16, seed=2)
    A0, _, unk = assemble_ppe(s0.nl, s0.kind, s0.dirichlet, s0.re, s0.n0, s0.lam, RHO, DT, s0.n_star)
    p0, _ = PressureSolver("direct", 1e-10).solve(A0, _smooth_rhs(s0, A0, unk))
    s1 = _perturbed(s0, 0.02, seed=5)
    A1, _, unk1 = assemble_ppe(s1.nl, s1.kind, s1.dirichlet, s1.re, s1.n0, s1.lam, RHO, DT, s1.n_star)
    np.testing.assert_array_equal(unk1, unk)
    b1 = _smooth_rhs(s1, A1, unk)
    cold = PressureSolver(method, 1e-8, amg_kind=amg_kind).solve(A1, b1)[1]["iterations"]
    warm = PressureSolver(method, 1e-8, amg_kind=amg_kind).solve(A1, b1, x0=p0)[1]["iterations"]
    assert warm < cold


@pytest.mark.parametrize("amg_kind", ["sa", "rs"])
def test_hierarchy_reuse_converges_and_rebuilds_on_schedule(amg_kind):
    s = _setup(nx=80, ny=16, seed=4)
    solver = PressureSolver("amg", 1e-8, amg_reuse=3, amg_kind=amg_kind)
    rebuilt, iters, fresh = [], [], []
    for step in range(5):
        st = _perturbed(s, 0.01 * step, seed=10 + step)
        A, b, _ = assemble_ppe(st.nl, st.kind, st.dirichlet, st.re, st.n0, st.lam, RHO, DT, st.n_star)
        p, info = solver.solve(A, b)
        assert info["residual"] <= 1e-8
        assert np.linalg.norm(A @ p - b) <= 1e-8 * np.linalg.norm(b) * 1.0001
        rebuilt.append(info["rebuilt"])
        iters.append(info["iterations"])
        fresh.append(PressureSolver("amg", 1e-8, amg_kind=amg_kind).solve(A, b)[1]["iterations"])
        assert info["setup_s"] > 0.0 if info["rebuilt"] else info["setup_s"] == 0.0
    assert rebuilt == [True, False, False, True, False]
    assert all(i <= f + 5 for i, f in zip(iters, fresh))
    # a size change forces a rebuild
    small = _setup(nx=40, ny=16, seed=4)
    A, b, _ = assemble_ppe(small.nl, small.kind, small.dirichlet, small.re, small.n0, small.lam,
                           RHO, DT, small.n_star)
    assert solver.solve(A, b)[1]["rebuilt"]


@pytest.mark.parametrize("amg_kind", ["rs", "sa"])
@pytest.mark.parametrize("reuse", [4, 3])
def test_solve_pair_is_two_solves_bit_for_bit(amg_kind, reuse):
    """solve_pair (the two solves of a step side by side on the threads) gives the iterates,
    iterations and rebuild schedule of two solve calls, with 1 and 2 numba threads; with an
    odd reuse a rebuild can fall between the two (then it solves them in turn)."""
    import numba

    s = _setup(nx=80, ny=16, seed=4)
    systems = []
    for step in range(4):
        st = _perturbed(s, 0.01 * step, seed=10 + step)
        A, b, _ = assemble_ppe(st.nl, st.kind, st.dirichlet, st.re, st.n0, st.lam, RHO, DT, st.n_star)
        b2 = np.random.default_rng(step).normal(size=b.shape[0]) * np.abs(b).max()
        systems.append((A, b, b2))
    seq = PressureSolver("amg", 1e-8, amg_reuse=reuse, amg_kind=amg_kind)
    ref = []
    x0 = None
    for A, b, b2 in systems:
        r1 = seq.solve(A, b, x0=x0)
        r2 = seq.solve(A, b2, rtol=1e-6)
        ref.append((r1, r2))
        x0 = r1[0]
    before = numba.get_num_threads()
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            pair = PressureSolver("amg", 1e-8, amg_reuse=reuse, amg_kind=amg_kind)
            x0 = None
            for (A, b, b2), (r1, r2) in zip(systems, ref):
                p1, p2 = pair.solve_pair(A, b, b2, x0=x0, rtol2=1e-6)
                for got, want in ((p1, r1), (p2, r2)):
                    np.testing.assert_array_equal(got[0], want[0])
                    for key in ("iterations", "residual", "rebuilt"):
                        assert got[1][key] == want[1][key]
                x0 = p1[0]
    finally:
        numba.set_num_threads(before)


@pytest.mark.parametrize("amg_kind", ["sa", "rs"])
def test_exported_state_restores_the_same_solves(amg_kind):
    """A solver restored from export_state (a checkpoint) solves the next systems
    bit-identically to the one that kept running, rebuilds included."""
    s = _setup(nx=80, ny=16, seed=4)
    systems = []
    for step in range(5):
        st = _perturbed(s, 0.01 * step, seed=10 + step)
        systems.append(assemble_ppe(st.nl, st.kind, st.dirichlet, st.re, st.n0, st.lam, RHO, DT, st.n_star)[:2])
    running = PressureSolver("amg", 1e-8, amg_reuse=3, amg_kind=amg_kind)
    for A, b in systems[:2]:
        running.solve(A, b)
    saved = {k: np.array(v) for k, v in running.export_state().items()}  # (copies, as from a file)
    restored = PressureSolver("amg", 1e-8, amg_reuse=3, amg_kind=amg_kind)
    restored.import_state(saved)
    for A, b in systems[2:]:
        (x1, i1), (x2, i2) = running.solve(A, b), restored.solve(A, b)
        np.testing.assert_array_equal(x1, x2)
        assert (i1["iterations"], i1["rebuilt"]) == (i2["iterations"], i2["rebuilt"])
    empty = PressureSolver("amg", 1e-8)
    assert set(empty.export_state()) == {"uses"}  # no hierarchy yet: nothing to restore
    assert PressureSolver("direct", 1e-8).export_state() == {}


@pytest.mark.parametrize("method", ["amg", "cg"])
def test_solver_error_on_impossible_tolerance(method):
    s = _setup(nx=30, ny=10)
    A, b, _ = assemble_ppe(s.nl, s.kind, s.dirichlet, s.re, s.n0, s.lam, RHO, DT, s.n_star)
    with pytest.raises(SolverError, match=r"residual .* after 2 iterations"):
        PressureSolver(method, 1e-15, maxiter=2).solve(A, b)


def test_unknown_method_lists_allowed():
    with pytest.raises(ValueError, match="amg, cg, direct"):
        PressureSolver("gmres", 1e-8, 10)


def test_zero_rhs_and_isolated_particle():
    s = _setup(nx=12, ny=6)
    A, b, _ = assemble_ppe(s.nl, s.kind, s.dirichlet, s.re, s.n0, s.lam, RHO, DT, s.n_star)
    for method in PPE_SOLVERS:
        p, info = PressureSolver(method, 1e-8).solve(A, np.zeros_like(b))
        assert not p.any() and info["residual"] == 0.0
    x, y = np.r_[s.x, 1.0], np.r_[s.y, 1.0]  # a lone particle far away: singular PPE
    kind, dirichlet = np.r_[s.kind, np.int8(0)], np.r_[s.dirichlet, False]
    nl = kdtree_neighbours(x, y, s.re)
    from hctsweep.errors import SimulationError

    with pytest.raises(SimulationError, match="number-density collapse: 1 pressure unknown"):
        assemble_ppe(nl, kind, dirichlet, s.re, s.n0, s.lam, RHO, DT, _number_density(nl, s.re, x.size))


def test_pin_mean_periodic_channel():
    """Periodic, no Dirichlet: the singular system is solved exactly for the projected b."""
    nx, ny = 24, 8
    x, y, kind, _ = _channel(nx, ny, seed=7, outlet_cols=0)
    dirichlet = np.zeros(x.shape[0], dtype=bool)
    re = 2.1 * D0
    n0, lam = lattice_sums(2.1)
    lam *= D0 * D0
    nl = kdtree_neighbours(x, y, re, box=(nx * D0, None))
    n_star = _number_density(nl, re, x.shape[0])
    args = (nl, kind, dirichlet, re, n0, lam, RHO, DT, n_star)
    A_sing, b_sing, unk_all = assemble_ppe(*args)
    np.testing.assert_allclose(A_sing @ np.ones(unk_all.size), 0.0, atol=1e-12 * abs(A_sing).max())
    A, b, unk = assemble_ppe(*args, pin_mean=True)
    assert unk.size == unk_all.size - 1 and unk_all[0] not in unk
    assert np.linalg.eigvalsh(A.toarray())[0] > 0.0
    for method in PPE_SOLVERS:
        p, _ = PressureSolver(method, 1e-12).solve(A, b)
        full = np.zeros(unk_all.size)
        full[1:] = p
        b_proj = b_sing - b_sing.mean()
        assert np.linalg.norm(A_sing @ full - b_proj) <= 1e-9 * np.linalg.norm(b_proj)
    with pytest.raises(ValueError, match="pin_mean"):
        assemble_ppe(nl, kind, kind == 0, re, n0, lam, RHO, DT, n_star, pin_mean=True)
    # split with pin_mean: both parts projected, their sum the projected mixed right-hand side
    div_u = np.random.default_rng(5).standard_normal(x.shape[0]) * 1e3
    _, b_mix, _ = assemble_ppe(*args, div_u=div_u, alpha=0.4, source="mixed", pin_mean=True)
    _, b_all, _, b_dens = assemble_ppe(*args, div_u=div_u, alpha=0.4, source="mixed", pin_mean=True, split=True)
    _, b_div, _ = assemble_ppe(*args, div_u=div_u, alpha=0.0, source="mixed", pin_mean=True)
    np.testing.assert_allclose(b_all, b_mix, rtol=0, atol=1e-14 * np.abs(b_mix).max())
    np.testing.assert_allclose(b_dens + b_div, b_mix, rtol=0, atol=1e-12 * np.abs(b_mix).max())
    assert np.abs(b_dens).max() > 1e-3 * np.abs(b_mix).max()


def test_laplacian_coefficient():
    assert laplacian_coefficient(6.54, 1.388e-12) == pytest.approx(4.0 / (6.54 * 1.388e-12), rel=1e-15)
