"""The renormalised (corrected) MPS operators (``numerics.gradient = corrected``): exact for linear fields
on a sheared lattice, finite for an isolated pair."""

import numpy as np

from hctsweep.mps import operators as mps
from hctsweep.mps import neighbors
from hctsweep.mps.operators import corrected_divergence, corrected_gradient


def sheared_lattice(n=24, d0=1.0, shift=0.37, jitter=0.05, seed=0):
    """A square lattice whose rows are shifted by ``shift * row`` (a sheared crystal), jittered."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x = (i + shift * j) % n * d0 + jitter * d0 * rng.standard_normal(i.shape)
    y = j * d0 + jitter * d0 * rng.standard_normal(i.shape)
    return x.ravel(), y.ravel()


def test_corrected_operators_are_exact_for_linear_fields_on_a_sheared_lattice():
    x, y = sheared_lattice()
    re = 2.1
    n0, _ = mps.lattice_constants(2.1)
    nl = neighbors.build(x, y, 3.1)
    inner = (x > 4) & (x < 19) & (y > 4) & (y < 19)
    mask = np.ones(x.size, bool)
    gx, gy = corrected_gradient(nl, 2.0 * x - 3.0 * y + 1.0, re, n0, mask)
    np.testing.assert_allclose(gx[inner], 2.0, atol=1e-10)
    np.testing.assert_allclose(gy[inner], -3.0, atol=1e-10)
    # a shear flow is divergence free: the plain MPS divergence is not zero on this lattice
    u, v = 0.7 * y, np.zeros_like(y)
    div = corrected_divergence(nl, u, v, re, n0, mask)
    np.testing.assert_allclose(div[inner], 0.0, atol=1e-10)
    plain = mps.divergence(nl, u, v, re, n0)
    assert np.abs(plain[inner]).max() > 1e-3
    div = corrected_divergence(nl, 0.3 * x + 0.1 * y, -0.5 * y + 0.2 * x, re, n0, mask)
    np.testing.assert_allclose(div[inner], -0.2, atol=1e-10)


def test_corrected_gradient_falls_back_for_an_isolated_pair():
    x, y = np.array([0.0, 1.0]), np.array([0.0, 0.0])
    nl = neighbors.build(x, y, 3.1)
    n0, _ = mps.lattice_constants(2.1)
    gx, gy = corrected_gradient(nl, np.array([0.0, 1.0]), 2.1, n0, np.ones(2, bool))
    assert np.all(np.isfinite(gx)) and np.all(np.isfinite(gy))
