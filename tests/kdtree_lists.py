"""Test helpers shared by the solver tests: an independent (cKDTree) neighbour list and
the lattice constants by direct summation, so the solver tests do not rely on the code
they would otherwise share with hctsweep.mps.neighbors / hctsweep.mps.operators."""

from types import SimpleNamespace

import numpy as np
from scipy.spatial import cKDTree


def kdtree_neighbours(x, y, radius, box=None):
    """Symmetric CSR neighbour list (the hctsweep.mps.neighbors layout), brute-force-free via cKDTree.

    ``box``: optional (Lx, Ly) periods; ``None`` entries (or no box) are not periodic.
    """
    n = x.shape[0]
    if box is None:
        tree = cKDTree(np.c_[x, y])
    else:
        lx = box[0] if box[0] is not None else 1e3 * (np.ptp(x) + radius)
        ly = box[1] if box[1] is not None else 1e3 * (np.ptp(y) + radius)
        tree = cKDTree(np.c_[np.mod(x - x.min(), lx), np.mod(y - y.min(), ly)], boxsize=[lx, ly])
    pairs = tree.query_pairs(radius, output_type="ndarray")
    i = np.r_[pairs[:, 0], pairs[:, 1]]
    j = np.r_[pairs[:, 1], pairs[:, 0]]
    order = np.lexsort((j, i))
    i, j = i[order], j[order]
    dx = x[j] - x[i]
    dy = y[j] - y[i]
    if box is not None and box[0] is not None:
        dx -= box[0] * np.round(dx / box[0])
    if box is not None and box[1] is not None:
        dy -= box[1] * np.round(dy / box[1])
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(i, minlength=n), out=ptr[1:])
    return SimpleNamespace(ptr=ptr, idx=j.astype(np.int32), dx=dx, dy=dy, r=np.hypot(dx, dy),
                           radius=radius)


def lattice_sums(re_d0):
    """n0 = sum w and lambda/d0^2 = sum r^2 w / sum w on a perfect square lattice."""
    k = int(np.ceil(re_d0))
    a, b = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    r = np.hypot(a, b).ravel()
    r = r[(r > 0) & (r < re_d0)]
    w = re_d0 / r - 1.0
    return w.sum(), (r * r * w).sum() / w.sum()
