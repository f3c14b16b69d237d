"""MPS operators: weight, lattice constants, number density, gradient (Eq. 5), Laplacian
(Eq. 6) and divergence on a :class:`hctsweep.mps.neighbors.NeighborList`.

This module owns the MPS constants and the Python side of the operators; the loops are
the kernels in :mod:`hctsweep.kernels.mps`.  With ``d = 2``:

- ``w(r) = re/r - 1`` for ``r < re``, else 0;
- ``n0 = sum_j w(|r_ij|)`` and ``lam = sum_j |r_ij|^2 w / sum_j w`` over a perfect square
  lattice of spacing d0 (excluding i) -- :func:`lattice_constants`;
- Eq. 5: ``grad phi_i = d/n0 * sum_j (phi_j - phi_i)/|r_ij|^2 * r_ij * w_ij``
  (``min_variant``: ``phi_i`` replaced by ``min(phi_i, min_j phi_j)``);
- Eq. 6: ``lap phi_i = 2d/(n0*lam) * sum_j (phi_j - phi_i) * w_ij``;
- ``div u_i = d/n0 * sum_j ((u_j - u_i) dx_ij + (v_j - v_i) dy_ij)/|r_ij|^2 * w_ij``.

On a perfect lattice (interior particle) Eq. 5 is exact for linear fields and Eq. 6 with
this lam is exact for quadratics (``lap(x^2 + y^2) = 4``), because the lattice sums of
odd moments vanish and ``sum_j dx^2 w = sum_j dy^2 w = n0*lam/2``.

Each operator sums over the list entries with ``r_ij < re``, so ``re`` may be smaller than
the list radius (one list at the largest radius serves all operators) but not larger.
``mask`` (optional, over particles): only neighbours j with ``mask[j]`` true contribute
(e.g. to exclude dummy particles that carry no pressure); rows are computed for every i.

Units (SI): r, re in m; n0 dimensionless; lam in m^2.
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels import corrected as _corr
from ..kernels import mps as _k
from .neighbors import NeighborList, uidx, uptr

__all__ = ["weight", "lattice_constants", "number_density", "gradient", "laplacian", "divergence",
           "corrected_gradient", "corrected_divergence", "has_neighbour"]

_NO_MASK = np.zeros(0, dtype=np.uint8)


def weight(r, re):
    """Kernel ``w(r) = re/r - 1`` for ``r < re``, else 0 (vectorised; ``r = 0`` gives inf)."""
    r = np.asarray(r, dtype=np.float64)
    inside = r < re
    with np.errstate(divide="ignore"):
        return np.where(inside, re / np.where(inside, r, 1.0) - 1.0, 0.0)


def lattice_constants(re_over_d0: float, d0: float = 1.0) -> tuple[float, float]:
    """``(n0, lam)`` on a perfect square lattice of spacing ``d0`` (m), ``re = re_over_d0*d0``.

    n0 is dimensionless; lam is in m^2 (``lam/d0^2`` times ``d0^2``).
    """
    re = float(re_over_d0)
    if not (math.isfinite(re) and re > 0.0):
        raise ValueError(f"re_over_d0 must be finite and > 0, got {re_over_d0}")
    m = int(math.ceil(re)) + 1
    k = np.arange(-m, m + 1, dtype=np.float64)
    kx, ky = np.meshgrid(k, k)
    r = np.sqrt(kx * kx + ky * ky).ravel()
    r = r[r > 0.0]
    w = weight(r, re)
    n0 = float(w.sum())
    lam = float((r * r * w).sum() / n0) * float(d0) ** 2
    return n0, lam


def _n(nl: NeighborList) -> int:
    return nl.ptr.shape[0] - 1


def _check_re(nl: NeighborList, re) -> float:
    re = float(re)
    if not (re > 0.0):
        raise ValueError(f"re must be > 0, got {re}")
    if re > nl.radius:
        raise ValueError(f"re = {re} exceeds the neighbour-list radius {nl.radius}: neighbours would be missed")
    return re


def _field(a, n, name):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    return a


def _out(out, n, name):
    if out is None:
        return np.empty(n)
    if not (isinstance(out, np.ndarray) and out.shape == (n,) and out.dtype == np.float64
            and out.flags.c_contiguous):
        raise ValueError(f"{name} must be a contiguous float64 array of shape ({n},)")
    return out


def _mask(mask, n):
    if mask is None:
        return False, _NO_MASK
    m = np.asarray(mask)
    if m.shape != (n,):
        raise ValueError(f"mask must have shape ({n},), got {m.shape}")
    if m.dtype == np.bool_:
        m = np.ascontiguousarray(m).view(np.uint8)
    elif m.dtype != np.uint8:
        m = (m != 0).astype(np.uint8)
    return True, np.ascontiguousarray(m)


def number_density(nl: NeighborList, re, out=None) -> np.ndarray:
    """``n_i = sum_j w(r_ij)`` over neighbours with ``r_ij < re`` (dimensionless)."""
    n = _n(nl)
    re = _check_re(nl, re)
    out = _out(out, n, "out")
    _k.number_density(uptr(nl), nl.r, re, out)
    return out


def gradient(nl: NeighborList, phi, re, n0, *, min_variant=True, mask=None, out_x=None, out_y=None):
    """Eq. 5 gradient of ``phi``; returns ``(gx, gy)`` in [phi]/m."""
    n = _n(nl)
    re = _check_re(nl, re)
    phi = _field(phi, n, "phi")
    has_mask, m = _mask(mask, n)
    out_x = _out(out_x, n, "out_x")
    out_y = _out(out_y, n, "out_y")
    _k.gradient(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, phi, re, float(n0), bool(min_variant),
                has_mask, m, out_x, out_y)
    return out_x, out_y


def laplacian(nl: NeighborList, phi, re, n0, lam, *, mask=None, out=None) -> np.ndarray:
    """Eq. 6 Laplacian of ``phi`` (``lam`` in m^2); returns [phi]/m^2."""
    n = _n(nl)
    re = _check_re(nl, re)
    phi = _field(phi, n, "phi")
    has_mask, m = _mask(mask, n)
    out = _out(out, n, "out")
    _k.laplacian(uptr(nl), uidx(nl), nl.r, phi, re, float(n0), float(lam), has_mask, m, out)
    return out


def divergence(nl: NeighborList, u, v, re, n0, *, mask=None, out=None) -> np.ndarray:
    """MPS divergence of ``(u, v)`` with the Eq. 5 weights; returns [u]/m."""
    n = _n(nl)
    re = _check_re(nl, re)
    u = _field(u, n, "u")
    v = _field(v, n, "v")
    has_mask, m = _mask(mask, n)
    out = _out(out, n, "out")
    _k.divergence(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, u, v, re, float(n0), has_mask, m, out)
    return out


def _bool_mask(mask) -> np.ndarray:
    return np.ascontiguousarray(mask, dtype=bool).view(np.uint8)


def corrected_gradient(nl, phi, re, n0, mask) -> tuple[np.ndarray, np.ndarray]:
    """Renormalised Eq. 5 gradient (exact for linear fields; :mod:`hctsweep.kernels.corrected`)."""
    n = nl.ptr.shape[0] - 1
    gx, gy = np.empty(n), np.empty(n)
    _corr.corrected_gradient(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, np.ascontiguousarray(phi, dtype=np.float64),
                             float(re), float(n0), True, _bool_mask(mask), gx, gy)
    return gx, gy


def corrected_divergence(nl, u, v, re, n0, mask) -> np.ndarray:
    """Renormalised MPS divergence (exact for linear fields; :mod:`hctsweep.kernels.corrected`)."""
    n = nl.ptr.shape[0] - 1
    out = np.empty(n)
    _corr.corrected_divergence(uptr(nl), uidx(nl), nl.dx, nl.dy, nl.r, np.ascontiguousarray(u, dtype=np.float64),
                               np.ascontiguousarray(v, dtype=np.float64), float(re), float(n0), True,
                               _bool_mask(mask), out)
    return out


def has_neighbour(nl, flags: np.ndarray, re: float) -> np.ndarray:
    """Per particle: does it have a neighbour j with ``flags[j]`` closer than ``re``?
    (numba; the numpy form, a repeat and a bincount over the whole list, cost ~6 ms a step
    in the paper-resolution RBC channel)."""
    out = np.empty(nl.ptr.shape[0] - 1, dtype=np.uint8)
    _k.has_neighbour(uptr(nl), uidx(nl), nl.r, _bool_mask(flags), float(re), out)
    return out.view(bool)
