"""Exact identities of the membrane model: F = -dE/dr (Eq. 4) per term, zero net force/torque."""

import numpy as np
import pytest

from hctsweep.physics import membrane as mem

L0, KL, KB, KS = 0.25e-6, 5.0e-8, 5.0e-10, 1.0e-5


def two_rings(seed=0):
    """Two jittered rings (76 and 40 nodes) interleaved in one particle array (with other particles)."""
    rng = np.random.default_rng(seed)
    xa, ya = mem.circle(76, 6.0e-6, 0.05)
    xb, yb = mem.circle(40, 3.0e-6, 0.0)
    xb += 8e-6
    xa += rng.normal(0, 0.05 * L0, xa.size)
    ya += rng.normal(0, 0.05 * L0, ya.size)
    xb += rng.normal(0, 0.05 * L0, xb.size)
    yb += rng.normal(0, 0.05 * L0, yb.size)
    # particle array: 10 unrelated particles, ring b, 5 unrelated, ring a
    x = np.concatenate([rng.normal(0, 1e-6, 10), xb, rng.normal(0, 1e-6, 5), xa])
    y = np.concatenate([rng.normal(0, 1e-6, 10), yb, rng.normal(0, 1e-6, 5), ya])
    idx = np.concatenate([np.arange(10, 50), np.arange(55, 131)]).astype(np.int64)
    ptr = np.array([0, 40, 116], dtype=np.int64)
    return x, y, mem.Rings(idx, ptr)


TERMS = {
    "stretch": lambda x, y, r: mem.stretch_energy_forces(x, y, r, L0, KL),
    "bending": lambda x, y, r: mem.bending_energy_forces(x, y, r, KB),
    "area": lambda x, y, r: mem.area_penalty_energy_forces(x, y, r, 0.7 * np.pi * 9e-12, KS),
}


@pytest.mark.parametrize("term", TERMS)
def test_force_is_minus_energy_gradient(term):
    x, y, rings = two_rings()
    fn = TERMS[term]
    _, fx, fy = fn(x, y, rings)
    h = 1e-5 * L0
    fd = np.zeros((2, x.size))
    for i in rings.idx:
        for c, arr in enumerate((x, y)):
            old = arr[i]
            arr[i] = old + h
            ep = fn(x, y, rings)[0]
            arr[i] = old - h
            em = fn(x, y, rings)[0]
            arr[i] = old
            fd[c, i] = -(ep - em) / (2 * h)
    f = np.vstack([fx, fy])
    scale = np.abs(f).max()
    assert scale > 0
    rel = np.abs(fd - f).max() / scale
    assert rel < 1e-6, f"{term}: max |F - F_fd| / max |F| = {rel:.2e}"
    # particles outside the rings get no force
    others = np.setdiff1d(np.arange(x.size), rings.idx)
    assert np.all(f[:, others] == 0.0)


@pytest.mark.parametrize("term", TERMS)
def test_net_force_and_torque_vanish(term):
    x, y, rings = two_rings(1)
    _, fx, fy = TERMS[term](x, y, rings)
    for r in range(rings.n_rings):
        sel = rings.idx[rings.ptr[r]:rings.ptr[r + 1]]
        fscale = np.abs(np.concatenate([fx[sel], fy[sel]])).sum()
        assert abs(fx[sel].sum()) < 1e-12 * fscale
        assert abs(fy[sel].sum()) < 1e-12 * fscale
        cx, cy = x[sel].mean(), y[sel].mean()
        torque = ((x[sel] - cx) * fy[sel] - (y[sel] - cy) * fx[sel]).sum()
        assert abs(torque) < 1e-12 * fscale * 6e-6


def test_energies_of_known_configurations():
    n = 76
    x, y = mem.circle(n, 6.0e-6)
    rings = mem.single_ring(n)
    seg = 2 * 3.0e-6 * np.sin(np.pi / n)
    e_l, _, _ = mem.stretch_energy_forces(x, y, rings, L0, KL)
    assert e_l == pytest.approx(n * 0.5 * KL * ((seg - L0) / L0) ** 2, rel=1e-12)
    e_b, _, _ = mem.bending_energy_forces(x, y, rings, KB)
    assert e_b == pytest.approx(n * 0.5 * KB * np.tan(np.pi / n) ** 2, rel=1e-10)  # theta = 2 pi / n
    area = mem.ring_areas(x, y, rings)[0]
    assert area == pytest.approx(0.5 * n * 9e-12 * np.sin(2 * np.pi / n), rel=1e-12)
    assert mem.perimeters(x, y, rings)[0] == pytest.approx(n * seg, rel=1e-12)
    g, _, _ = mem.area_penalty_energy_forces(x, y, rings, 0.5 * area, KS)
    assert g == pytest.approx(0.5 * KS, rel=1e-12)


def test_total_is_sum_of_terms():
    x, y, rings = two_rings(2)
    p = mem.MembraneParams(L0, KL, KB)
    s0 = 0.7 * np.pi * 9e-12
    e, fx, fy = mem.total_energy_forces(x, y, rings, p, s0, KS)
    parts = [fn(x, y, rings) for fn in TERMS.values()]
    assert e == pytest.approx(sum(p_[0] for p_ in parts), rel=1e-13)
    np.testing.assert_allclose(fx, sum(p_[1] for p_ in parts), rtol=0, atol=1e-12 * np.abs(fx).max())
