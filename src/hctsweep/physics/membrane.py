"""RBC membrane model: spring energies and forces (Eqs. 1-4, 11) and shape measures.

This module owns the membrane mechanics that both the rest-shape relaxation
(:mod:`hctsweep.physics.shape`, paper Appendix) and the flow solver (spring forces as the external
force of Eq. 7) use.  The numerical work is done by the kernels in
:mod:`hctsweep.kernels.membrane`; this module unpacks topology and parameters.

Conventions: a ring's nodes are ordered counter-clockwise; 2D with unit depth, so
k_l, k_b, k_s are in N·m, forces in N, positions in m, areas in m².
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels import membrane as _k

__all__ = [
    "Rings",
    "single_ring",
    "MembraneParams",
    "stretch_energy_forces",
    "bending_energy_forces",
    "area_penalty_energy_forces",
    "total_energy_forces",
    "ring_areas",
    "polygon_area",
    "perimeters",
    "circle",
    "shape_measures",
    "align_long_axis_y",
]


@dataclass(frozen=True)
class Rings:
    """Membrane topology: ``idx[ptr[r]:ptr[r+1]]`` are ring r's particle indices (CCW)."""

    idx: np.ndarray  # int64 particle indices
    ptr: np.ndarray  # int64, n_rings + 1

    @property
    def n_rings(self) -> int:
        return self.ptr.shape[0] - 1


def single_ring(n: int) -> Rings:
    return Rings(np.arange(n, dtype=np.int64), np.array([0, n], dtype=np.int64))


@dataclass(frozen=True)
class MembraneParams:
    l0: float  # rest length of a stretch spring (m)
    k_l: float  # Eq. 1 (N·m)
    k_b: float  # Eq. 2 (N·m)

    @classmethod
    def from_config(cls, cfg) -> "MembraneParams":
        m = cfg.membrane
        return cls(l0=m.rest_length, k_l=m.k_l, k_b=m.k_b)


def _buffers(x):
    return np.zeros_like(x), np.zeros_like(x)


def stretch_energy_forces(x, y, rings: Rings, l0: float, k_l: float):
    """Eq. 1 energy (N·m) and forces (N) as (E, fx, fy)."""
    fx, fy = _buffers(x)
    e = _k.stretch_forces(x, y, rings.idx, rings.ptr, l0, k_l, fx, fy)
    return e, fx, fy


def bending_energy_forces(x, y, rings: Rings, k_b: float):
    """Eq. 2 energy (N·m) and forces (N) as (E, fx, fy)."""
    fx, fy = _buffers(x)
    e = _k.bending_forces(x, y, rings.idx, rings.ptr, k_b, fx, fy)
    return e, fx, fy


def area_penalty_energy_forces(x, y, rings: Rings, s0: float, k_s: float):
    """Eq. 11 penalty (N·m) and forces (N) as (Gamma_s, fx, fy)."""
    fx, fy = _buffers(x)
    e = _k.area_penalty_forces(x, y, rings.idx, rings.ptr, s0, k_s, fx, fy)
    return e, fx, fy


def total_energy_forces(x, y, rings: Rings, p: MembraneParams, s0: float | None = None,
                        k_s: float = 0.0):
    """E = E_l + E_b (Eq. 3), plus Gamma_s when ``k_s > 0`` (Eq. 10); forces by Eq. 4."""
    fx, fy = _buffers(x)
    e = _k.stretch_forces(x, y, rings.idx, rings.ptr, p.l0, p.k_l, fx, fy)
    e += _k.bending_forces(x, y, rings.idx, rings.ptr, p.k_b, fx, fy)
    if k_s > 0.0:
        e += _k.area_penalty_forces(x, y, rings.idx, rings.ptr, s0, k_s, fx, fy)
    return e, fx, fy


def ring_areas(x, y, rings: Rings) -> np.ndarray:
    out = np.empty(rings.n_rings)
    _k.ring_areas(x, y, rings.idx, rings.ptr, out)
    return out


def perimeters(x, y, rings: Rings) -> np.ndarray:
    seg = np.empty(rings.idx.shape[0])
    _k.segment_lengths(x, y, rings.idx, rings.ptr, seg)
    return np.add.reduceat(seg, rings.ptr[:-1])


def circle(n: int, diameter: float, mode2: float = 0.0):
    """n nodes CCW on a circle, optionally with an n=2 mode elongating it along y.

    ``r(phi) = R * (1 - mode2 * cos(2 phi))``: with ``mode2 > 0`` the circle is slightly
    longer along y, which breaks the symmetry the same way on every run.
    """
    phi = 2.0 * np.pi * np.arange(n) / n
    r = 0.5 * diameter * (1.0 - mode2 * np.cos(2.0 * phi))
    return r * np.cos(phi), r * np.sin(phi)


def align_long_axis_y(x, y):
    """Translate the centroid (of the enclosed area) to the origin and rotate the long axis onto y.

    The long axis is the direction of the largest extent among the principal axes of the
    node cloud; the result is also mirrored so that it keeps counter-clockwise order.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    xs, ys = np.roll(x, -1), np.roll(y, -1)
    cross = x * ys - xs * y
    area = 0.5 * cross.sum()
    cx = ((x + xs) * cross).sum() / (6.0 * area)
    cy = ((y + ys) * cross).sum() / (6.0 * area)
    px, py = x - cx, y - cy
    cov = np.cov(np.vstack([px, py]))
    w, v = np.linalg.eigh(cov)
    long_dir = v[:, np.argmax(w)]
    ang = np.arctan2(long_dir[1], long_dir[0])
    rot = np.pi / 2 - ang
    c, s = np.cos(rot), np.sin(rot)
    qx = c * px - s * py
    qy = s * px + c * py
    return qx, qy


def _crossings_at(axis_vals, other_vals, level=0.0):
    """Values of ``other`` where the closed polygon crosses ``axis == level`` (linear interp.)."""
    a = axis_vals - level
    b = np.roll(a, -1)
    o1, o2 = other_vals, np.roll(other_vals, -1)
    hit = (a == 0) | (a * b < 0)
    t = np.where(a[hit] == b[hit], 0.0, a[hit] / (a[hit] - b[hit]))
    return o1[hit] + t * (o2[hit] - o1[hit])


def polygon_area(x, y) -> float:
    """Signed area of the closed polygon (x, y) by the shoelace formula (positive when CCW)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def shape_measures(x, y) -> dict:
    """Measures of one ring with its long axis along y and centroid at the origin.

    h = max y - min y (long-axis length; the projection on the channel cross-section),
    w = thickness along x at the centre (y = 0: the dimple of a biconcave shape),
    area (shoelace) and perimeter.  SI units.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    xs = _crossings_at(y, x, 0.0)
    w = float(xs.max() - xs.min()) if xs.size >= 2 else float("nan")
    area = polygon_area(x, y)
    per = float(np.sum(np.hypot(np.roll(x, -1) - x, np.roll(y, -1) - y)))
    # max thickness along x (at the rims) for the biconcavity test
    return dict(h=float(y.max() - y.min()), w=w, width=float(x.max() - x.min()),
                area=area, perimeter=per)
