"""RBC scenes: a periodic channel holding one RBC per pitch on the centre line (pure builder).

Geometry (paper Sec. 2.2, Fig. 3; docs/method.md#hematocrit): the pitch is d_RBC = s0 / (D Hct), with
s0 the relaxed RBC area, and the periodic channel is ``n_pitch * d_RBC`` long.  RBC k has
its area centroid at ((k + 1/2) d_RBC, D/2) and its long axis across the flow (along y,
as in the rest-shape file).  Particles:

- membrane (kind MEMBRANE): the nodes of the relaxed rest shape (Appendix; 76 nodes at
  l0 = d0 = 0.25 µm), in ring order (counter-clockwise), recorded in ``State.rings``;
- inner fluid (kind INNER) and plasma (kind PLASMA): the channel lattice
  (:func:`hctsweep.scenes.channel.periodic_channel`) inside or outside the membrane
  polygon, less the lattice particles the membranes displace: inside each RBC, the lattice particles nearest to its
  membrane *segments* until ``n_inner = s/(dx d0) - N/2`` (a membrane particle's cell is
  half inside), and outside the ones nearest to any membrane until the channel holds its
  lattice count again, so that neither the RBCs nor the plasma start compressed;
- then ``geometry.rbc_packing_iterations`` smoothing passes move the lattice particles near
  the membranes apart (a repulsion with the MPS kernel; none may cross a membrane);
- walls and dummies as in the plasma channel.

Measured (number density at re = 2.1 d0 of the fluid particles, n/n0 min / max, Hct 0.10,
0.245, 0.49, two pitches): at d0 = 0.25 µm the carving implies a clearance of 0.64-0.65 d0
inside and 0.38-0.39 d0 outside and gives 0.89-0.90 / 1.16 after smoothing (0.43-0.76 /
1.21-2.05 without); at d0 = 0.5 µm 0.91-0.96 / 1.07-1.19.  (A fixed clearance instead left
the RBCs 1.4-1.6 % too many inner particles: docs/decisions.md#carving.)

A pitch shorter than the RBC's width plus one spacing, or an RBC longer than the gap less
one spacing, cannot be built and is refused with a :class:`UserError` naming the largest
Hct that fits.

Units: SI (m, m/s).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..config import Config
from ..errors import UserError
from ..io.netcdf import read_shape
from ..physics.membrane import Rings, polygon_area
from ..state import INNER, MEMBRANE, PLASMA, State
from .channel import MIN_COLUMNS, ChannelGeometry, lattice_spacing, periodic_channel, poiseuille

log = logging.getLogger(__name__)

__all__ = ["RBCScene", "rbc_pitch", "max_hct", "scene_shape", "carve_rbcs", "pressure_jump", "rest_shape", "periodic_rbc_channel", "segment_distance", "inside_polygon"]


def max_hct(cfg: Config, shape=None, n_pitch: int | None = None) -> float:
    """The largest Hct whose pitch d_RBC holds the RBC's width plus one spacing (single file)
    and, with ``n_pitch`` (a periodic box of that many pitches), whose box holds
    :data:`~hctsweep.scenes.channel.MIN_COLUMNS` particle columns.

    ``shape``: (x, y) of the rest shape; default :func:`rest_shape` relaxed from ``cfg``.
    """
    xs = (rest_shape(cfg) if shape is None else shape)[0]
    d0 = lattice_spacing(cfg)
    pitch = float(np.max(xs) - np.min(xs)) + d0
    if n_pitch is not None:  # round(n d_RBC / d0) >= MIN_COLUMNS
        pitch = max(pitch, (MIN_COLUMNS - 0.5) * d0 / int(n_pitch))
    return cfg.s0 / (cfg.geometry.gap * pitch)


def rbc_pitch(cfg: Config, hct: float) -> float:
    """d_RBC = s0 / (D Hct) (m)."""
    if not 0.0 < hct < 1.0:
        raise UserError(f"hct: {hct!r} is out of range; allowed: 0 < hct < 1")
    return cfg.s0 / (cfg.geometry.gap * hct)


@lru_cache(maxsize=8)
def _relaxed(cfg_json: str):
    from ..config import config_from_dict
    from ..physics.shape import relax_shape

    res = relax_shape(config_from_dict(json.loads(cfg_json)), method="minimize")
    return res.x, res.y


def scene_shape(cfg: Config, hct: float, shape=None, shape_path=None):
    """(d_RBC, xs, ys, h0) of an RBC scene: the pitch, the rest shape (``shape`` or
    :func:`rest_shape`) and its long-axis length; refuses (:class:`UserError`) an RBC that
    leaves less than one spacing to the plates, or a Hct whose pitch cannot hold the RBC's
    width plus one spacing (naming the largest Hct that fits)."""
    D = cfg.geometry.gap
    d_rbc = rbc_pitch(cfg, hct)
    xs, ys = rest_shape(cfg, shape_path) if shape is None else (np.asarray(shape[0], float), np.asarray(shape[1], float))
    d0 = lattice_spacing(cfg)
    h0 = float(ys.max() - ys.min())
    width = float(xs.max() - xs.min())
    if h0 + 2.0 * d0 > D:
        raise UserError(f"RBC scene: the RBC's long axis h0 = {h0 * 1e6:.3g} um leaves less than one spacing "
                        f"d0 = {d0 * 1e6:.3g} um to each plate of the gap D = {D * 1e6:.3g} um")
    if width + d0 > d_rbc:
        raise UserError(f"RBC scene: Hct = {hct:g} needs a pitch d_RBC = {d_rbc * 1e6:.3g} um, shorter than the "
                        f"RBC's width {width * 1e6:.3g} um plus one spacing d0 = {d0 * 1e6:.3g} um; "
                        f"the largest Hct this geometry holds is {max_hct(cfg, (xs, ys)):.3f}")
    return d_rbc, xs, ys, h0


def rest_shape(cfg: Config, path=None) -> tuple[np.ndarray, np.ndarray]:
    """The relaxed RBC (x, y in m, centroid at the origin, long axis along y).

    From the rest-shape file at ``path`` when given (it must have
    ``membrane.n_particles`` nodes), else relaxed here (L-BFGS route of
    :mod:`hctsweep.physics.shape`, ~1 s, cached per membrane config).
    """
    m = cfg.membrane
    if path is not None:
        x, y, _ = read_shape(path)
        if x.size != m.n_particles:
            raise UserError(f"rest-shape file {path}: {x.size} nodes, but membrane.n_particles = {m.n_particles}")
    else:
        key = json.dumps({"membrane": cfg.to_dict()["membrane"], "shape": cfg.to_dict()["shape"]}, sort_keys=True)
        x, y = _relaxed(key)
    seg = np.hypot(np.roll(x, -1) - x, np.roll(y, -1) - y)
    if abs(seg.mean() / m.rest_length - 1.0) > 0.02:
        raise UserError(f"rest shape: mean segment {seg.mean():.4g} m differs from membrane.rest_length "
                        f"{m.rest_length:.4g} m by more than 2 %")
    return np.array(x, float), np.array(y, float)


def segment_distance(px, py, xm, ym):
    """Distance (m) of points (px, py) to the closed polyline (xm, ym)."""
    ax, ay = xm[None, :], ym[None, :]
    ex, ey = np.roll(xm, -1)[None, :] - ax, np.roll(ym, -1)[None, :] - ay
    qx, qy = px[:, None] - ax, py[:, None] - ay
    t = np.clip((qx * ex + qy * ey) / (ex * ex + ey * ey), 0.0, 1.0)
    return np.hypot(qx - t * ex, qy - t * ey).min(axis=1)


def inside_polygon(px, py, xm, ym):
    """Even-odd test: bool per point, inside the closed polygon (xm, ym)."""
    x1, y1 = xm[None, :], ym[None, :]
    x2, y2 = np.roll(xm, -1)[None, :], np.roll(ym, -1)[None, :]
    X, Y = px[:, None], py[:, None]
    cond = (y1 > Y) != (y2 > Y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x1 + (Y - y1) * (x2 - x1) / (y2 - y1)
    return (cond & (X < xc)).sum(axis=1) % 2 == 1


@dataclass(frozen=True)
class RBCScene:
    hct: float  # requested hematocrit s0 / (D d_RBC) (1)
    d_rbc: float  # pitch (m)
    n_pitch: int
    h0: float  # long-axis length of the rest shape (m)
    area0: float  # membrane polygon area of the rest shape (m²)
    clearance_inner: float  # distance to the membrane below which inner lattice particles were removed (m)
    clearance_outer: float  # the same for plasma particles (m)
    n_removed: int  # lattice particles removed
    n_inner: int  # inner-fluid particles per RBC (first RBC)
    n_reverted: int  # packing moves undone because a particle would have crossed a membrane


def _relax_packing(st: State, geo: ChannelGeometry, iterations: int, polygons, rings=None) -> int:
    """Smooth the carved lattice near the membranes (in place); returns the moves undone.

    The lattice particles within 3 d0 of a membrane particle (of the rings ``rings``, default
    all) move ``iterations`` times by ``0.02 d0 * sum_j -w(r_ij) e_ij`` (w the MPS kernel at
    re = 2.1 d0, e_ij the unit pair vector; every other particle, membrane and walls
    included, is a fixed neighbour): a repulsion that spreads particles out of crowded spots
    into the gaps the carving left.  On a perfect lattice it is zero by symmetry.  A particle
    that would end up on the other side of its membrane (inner <-> plasma; ``polygons``: the
    centre and shape of each RBC it may belong to) is put back where it started.
    """
    if iterations <= 0:
        return 0
    from ..mps import neighbors

    d0 = geo.d0
    re = 2.1 * d0
    period = geo.x_max - geo.x_min
    pkw = dict(periodic_x=True, x_min=geo.x_min, x_max=geo.x_max)
    nl = neighbors.build(st.x, st.y, 3.0 * d0, **pkw)
    rows = np.repeat(np.arange(st.n), np.diff(nl.ptr))
    mem = st.kind == MEMBRANE
    if rings is not None:
        mem = np.zeros(st.n, bool)
        for r in rings:
            mem[st.rings.idx[st.rings.ptr[r]:st.rings.ptr[r + 1]]] = True
    near_mem = np.bincount(rows, weights=mem[nl.idx], minlength=st.n) > 0
    mov = near_mem & ((st.kind == PLASMA) | (st.kind == INNER))
    # the working set: the movers and everything that can come within re of them
    reach = np.bincount(rows, weights=mov[nl.idx], minlength=st.n) > 0
    sub = np.flatnonzero(mov | reach)
    msub = mov[sub]
    x, y = st.x[sub].copy(), st.y[sub].copy()
    x_start, y_start = x.copy(), y.copy()
    for _ in range(iterations):
        nls = neighbors.build(x, y, re, **pkw)
        r_rows = np.repeat(np.arange(sub.size), np.diff(nls.ptr))
        w = re / nls.r - 1.0
        fx = -np.bincount(r_rows, weights=w * nls.dx / nls.r, minlength=sub.size)
        fy = -np.bincount(r_rows, weights=w * nls.dy / nls.r, minlength=sub.size)
        x[msub] += 0.02 * d0 * fx[msub]
        y[msub] += 0.02 * d0 * fy[msub]
        if period:
            x[msub] = geo.x_min + np.mod(x[msub] - geo.x_min, period)
    # membership check against every RBC's polygon (relative to its own centre, minimum image)
    k = np.flatnonzero(msub)
    was_inner = st.kind[sub[k]] == INNER
    now_inner = np.zeros(k.size, bool)
    for xc, yc, px_, py_ in polygons:  # centre and shape (relative to it) of each RBC
        dx = x[k] - xc
        if period:
            dx -= period * np.floor(dx / period + 0.5)
        now_inner |= inside_polygon(dx, y[k] - yc, px_, py_)
    bad = k[was_inner != now_inner]
    x[bad], y[bad] = x_start[bad], y_start[bad]
    st.x[sub[msub]] = x[msub]
    st.y[sub[msub]] = y[msub]
    return int(bad.size)


@dataclass(frozen=True)
class Carving:
    """What :func:`carve_rbcs` did: clearances (m), particles removed, inner particles of the
    first RBC, packing moves undone."""

    clearance_inner: float
    clearance_outer: float
    n_removed: int
    n_inner: int
    n_reverted: int


def pressure_jump(cfg: Config, xs, ys) -> float:
    """Pressure jump p_inside - p_outside (Pa) that balances the membrane forces of the rest
    shape (xs, ys): the least-squares multiplier of the area gradient, F_i = -dp dA/dr_i."""
    from ..physics.membrane import MembraneParams, single_ring, total_energy_forces

    _, fx, fy = total_energy_forces(xs, ys, single_ring(xs.size), MembraneParams.from_config(cfg))
    # dA/dr_i of the CCW polygon: 0.5 * (y_{i+1} - y_{i-1}, x_{i-1} - x_{i+1})
    gx = 0.5 * (np.roll(ys, -1) - np.roll(ys, 1))
    gy = 0.5 * (np.roll(xs, 1) - np.roll(xs, -1))
    return float(-(fx * gx + fy * gy).sum() / (gx * gx + gy * gy).sum())


def carve_rbcs(cfg: Config, st: State, geo: ChannelGeometry, polygons, *, jump: float = 0.0,
               packing: bool = True) -> Carving:
    """Carve RBCs into the fluid of ``st`` (in place; module docstring).

    ``polygons``: per new RBC (xc, yc, xk, yk), its centre (m) and membrane nodes relative
    to it (CCW).  Candidates are interior plasma particles.  New membrane particles get the
    kernel-weighted mean velocity and pressure of the fluid around them; with ``jump`` (Pa)
    the new inner fluid gets ``+jump`` and the membrane ``+jump/2`` on top (the rest shape's
    pressure jump, :func:`pressure_jump`).  Order afterwards: fluid (old, then the new
    membranes), walls and dummies last.  The new rings are appended after the existing ones
    and the new inner particles get their ring index in ``State.rbc``.
    """
    g = cfg.geometry
    d0 = geo.d0
    period = geo.x_max - geo.x_min
    cand_mask = st.kind == PLASMA
    n_old = st.n_rbc
    dist_all = np.full(st.n, np.inf)  # distance of a lattice particle to the nearest new membrane (m)
    drop = np.zeros(st.n, bool)
    mx, my, clear_in = [], [], []
    n_m = polygons[0][2].size if polygons else 0
    n_inner_first = 0
    for k, (xc, yc, xk, yk) in enumerate(polygons):
        xm, ym = xk + xc, yk + yc
        a0 = polygon_area(xk, yk)
        target_inner = int(round(a0 / (geo.dx * d0) - 0.5 * xk.size))
        # lattice particles near this RBC, in coordinates relative to its centre (minimum image)
        dx = st.x - xc
        if period:
            dx -= period * np.floor(dx / period + 0.5)
        near = cand_mask & ~drop & (dx > xk.min() - 2 * d0) & (dx < xk.max() + 2 * d0) & \
            (st.y - yc > yk.min() - 2 * d0) & (st.y - yc < yk.max() + 2 * d0)
        cand = np.flatnonzero(near)
        px, py = dx[cand] + xc, st.y[cand]
        dist = segment_distance(px, py, xm, ym)
        ins = inside_polygon(px, py, xm, ym)
        dist_all[cand] = np.minimum(dist_all[cand], dist)
        inner, d_in = cand[ins], dist[ins]
        # keep the target_inner particles farthest from the membrane
        order = np.argsort(-d_in, kind="stable")
        if target_inner > inner.size:
            raise UserError(f"RBC scene: {inner.size} lattice particles inside the membrane, fewer than the "
                            f"{target_inner} its area needs")
        drop[inner[order[target_inner:]]] = True
        clear_in.append(float(d_in[order[target_inner - 1]]) if target_inner else 0.0)
        inner = inner[order[:target_inner]]
        st.kind[inner] = INNER
        st.rbc[inner] = n_old + k
        st.p[inner] += jump
        if k == 0:
            n_inner_first = int(inner.size)
        mx.append(geo.x_min + np.mod(xm - geo.x_min, period) if period else xm)
        my.append(ym)
    outside = np.flatnonzero(cand_mask & (st.kind == PLASMA) & ~drop)
    # the plasma keeps the lattice's particle count minus what the RBCs took: remove the
    # outside particles nearest to a membrane until the total is the lattice count again
    n_remove = int(len(polygons) * n_m - np.count_nonzero(drop))
    order = np.argsort(dist_all[outside], kind="stable")
    drop[outside[order[:n_remove]]] = True
    clear_out = float(dist_all[outside[order[n_remove - 1]]]) if n_remove > 0 else 0.0
    mx, my = np.concatenate(mx), np.concatenate(my)
    # velocity and pressure of the new membrane particles: kernel mean of the fluid around them
    src = np.flatnonzero(st.fluid & ~drop & (st.kind <= INNER))
    re = 2.1 * d0
    um, vm, pm = np.zeros(mx.size), np.zeros(mx.size), np.zeros(mx.size)
    for i in range(mx.size):
        ddx = st.x[src] - mx[i]
        if period:
            ddx -= period * np.floor(ddx / period + 0.5)
        r = np.hypot(ddx, st.y[src] - my[i])
        w = np.where(r < re, re / np.maximum(r, 1e-3 * d0) - 1.0, 0.0)
        if w.sum() > 0:
            j = src[w > 0]
            w = w[w > 0]
            um[i], vm[i] = (w * st.u[j]).sum() / w.sum(), (w * st.v[j]).sum() / w.sum()
            pm[i] = (w * np.where(st.kind[j] == INNER, st.p[j] - jump, st.p[j])).sum() / w.sum()
    n_new = len(polygons)
    rings = Rings(np.arange(mx.size, dtype=np.int64), (np.arange(n_new + 1) * n_m).astype(np.int64))
    mem = State.from_arrays(mx, my, np.full(mx.size, MEMBRANE, np.int8), u=um, v=vm,
                            rbc=np.repeat(np.arange(n_old, n_old + n_new), n_m), rings=rings)
    mem.p[:] = pm + 0.5 * jump
    st.keep(~drop)
    st.append(mem)
    fl = st.fluid
    st.permute(np.concatenate([np.flatnonzero(fl), np.flatnonzero(~fl)]))
    n_reverted = _relax_packing(st, geo, g.rbc_packing_iterations, polygons,
                                rings=range(n_old, n_old + n_new)) if packing else 0
    return Carving(clearance_inner=min(clear_in) if clear_in else 0.0,
                   clearance_outer=clear_out, n_removed=int(drop.sum()), n_inner=n_inner_first,
                   n_reverted=n_reverted)


def _arrangement(rng, n_pitch, xs, ys, d_rbc, D, d0, tries: int = 500):
    """Random (non-single-file) placement: per RBC a rotation, a y offset and an x offset
    inside its own pitch, each drawn uniformly among the values that keep the RBC one
    spacing from the plates and from its neighbours' pitch cells.  Returns [(angle, dx, dy)]."""
    out = []
    for _ in range(n_pitch):
        for _ in range(tries):
            a = rng.uniform(-0.5 * np.pi, 0.5 * np.pi)
            c, s_ = np.cos(a), np.sin(a)
            xr, yr = c * xs - s_ * ys, s_ * xs + c * ys
            room_y = D - 2 * d0 - (yr.max() - yr.min())
            room_x = d_rbc - d0 - (xr.max() - xr.min())
            if room_y >= 0 and room_x >= 0:
                break
        else:  # nothing but (near) the single-file orientation fits
            a, xr, yr = 0.0, xs, ys
            room_y = D - 2 * d0 - (ys.max() - ys.min())
            room_x = d_rbc - d0 - (xs.max() - xs.min())
        ymid = 0.5 * (yr.max() + yr.min())
        xmid = 0.5 * (xr.max() + xr.min())
        dy = rng.uniform(-0.5, 0.5) * max(room_y, 0.0) - ymid
        dx = rng.uniform(-0.5, 0.5) * max(room_x, 0.0) - xmid
        out.append((float(a), float(dx), float(dy)))
    return out


def box_pitches(cfg: Config, hct: float) -> int:
    """Pitches of the periodic box at box hematocrit ``hct``: the fewest whole pitches
    d_RBC = s0/(D hct), at least ``geometry.rbc_pitches``, whose length reaches
    ``geometry.rbc_box_length`` D (docs/decisions.md#box-length)."""
    g = cfg.geometry
    d_rbc = rbc_pitch(cfg, hct)
    need = int(np.ceil(g.rbc_box_length * g.gap / d_rbc * (1.0 - 1e-9)))
    return max(int(g.rbc_pitches), need)


def periodic_rbc_channel(cfg: Config, hct: float, *, n_pitch: int = 1, shape=None, shape_path=None,
                         initial: str = "rest", arrangement: str | None = None, jitter: float | None = None,
                         seed: int | None = None) -> tuple[State, ChannelGeometry, RBCScene]:
    """Periodic channel of ``n_pitch`` pitches with one RBC each (module docstring).

    ``shape``: (x, y) of the rest shape; else :func:`rest_shape` (``shape_path`` or relaxed).
    ``initial``: ``rest`` (default) or ``poiseuille`` (every particle, membrane included,
    gets the plane-Poiseuille velocity of its y with mean u0).
    ``arrangement`` (default ``geometry.rbc_arrangement``): ``single-file`` (the paper: long
    axis across the flow, centroid on the centre line) or ``random`` (:func:`_arrangement`);
    ``jitter`` (default ``geometry.jitter``, in d0): uniform random displacement of the
    lattice fluid particles before the RBCs are carved in; ``seed``: ``geometry.seed``.
    """
    if int(n_pitch) < 1:
        raise UserError(f"n_pitch: {n_pitch!r} is out of range; allowed: >= 1")
    g = cfg.geometry
    D = g.gap
    d_rbc, xs, ys, h0 = scene_shape(cfg, hct, shape, shape_path)
    d0 = lattice_spacing(cfg)
    if round(n_pitch * d_rbc / d0) < MIN_COLUMNS:
        raise UserError(f"RBC scene: Hct = {hct:g} needs a periodic box of {n_pitch} x {d_rbc * 1e6:.3g} um, fewer "
                        f"than {MIN_COLUMNS} particle columns; the largest Hct this box holds is "
                        f"{max_hct(cfg, (xs, ys), n_pitch):.3f}")
    arrangement = g.rbc_arrangement if arrangement is None else arrangement
    jitter = g.jitter if jitter is None else float(jitter)
    rng = np.random.default_rng(g.seed if seed is None else seed)
    if arrangement == "random":
        placement = _arrangement(rng, n_pitch, xs, ys, d_rbc, D, d0)
    elif arrangement == "single-file":
        placement = [(0.0, 0.0, 0.0)] * n_pitch
    else:
        raise UserError(f"geometry.rbc_arrangement: {arrangement!r} is not one of single-file, random")
    st, geo = periodic_channel(cfg, n_pitch * d_rbc, initial="rest")
    d0 = geo.d0
    if jitter > 0:
        fl = np.flatnonzero(st.fluid)
        st.x[fl] += jitter * d0 * rng.uniform(-1, 1, fl.size)
        st.y[fl] += jitter * d0 * rng.uniform(-1, 1, fl.size)
        st.x[fl] = geo.x_min + np.mod(st.x[fl] - geo.x_min, geo.x_max - geo.x_min)
    a0 = polygon_area(xs, ys)
    polygons = []
    for k in range(n_pitch):
        ang, offx, offy = placement[k]
        c, s_ = np.cos(ang), np.sin(ang)
        xk, yk = c * xs - s_ * ys + offx, s_ * xs + c * ys + offy  # relative to the pitch centre
        polygons.append(((k + 0.5) * d_rbc + g.rbc_offset * d0, 0.5 * D, xk, yk))
    cut = carve_rbcs(cfg, st, geo, polygons)
    if initial == "poiseuille":
        fl = st.kind <= MEMBRANE
        st.u[fl] = poiseuille(st.y[fl], D, cfg.fluid.inlet_velocity)
    elif initial != "rest":
        raise ValueError(f"unknown initial state {initial!r}; allowed: rest, poiseuille")
    info = RBCScene(hct=float(hct), d_rbc=d_rbc, n_pitch=int(n_pitch), h0=h0, area0=a0,
                    clearance_inner=cut.clearance_inner, clearance_outer=cut.clearance_outer,
                    n_removed=cut.n_removed, n_inner=cut.n_inner, n_reverted=cut.n_reverted)
    log.info("periodic RBC channel: Hct %.3g, d_RBC %.4g um x %d, %d plasma + %d inner + %d membrane particles, "
             "%d lattice particles removed (carving: clearance %.2f d0 inside, %.2f d0 outside)", hct, d_rbc * 1e6,
             n_pitch, int((st.kind == PLASMA).sum()), int((st.kind == INNER).sum()),
             int((st.kind == MEMBRANE).sum()), info.n_removed, info.clearance_inner / d0,
             info.clearance_outer / d0)
    return st, geo, info
