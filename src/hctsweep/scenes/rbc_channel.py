"""The paper's channel with RBCs: open channel, one RBC entering every d_RBC/u0, RBCs leaving
turned into plasma (paper Sec. 2.2, Fig. 3).

Builder (:func:`open_rbc_channel`): the plasma channel of :func:`hctsweep.scenes.channel.open_channel`
(developed Poiseuille flow and its pressure), with RBCs carved in (:func:`hctsweep.scenes.rbc.carve_rbcs`)
on the centre line, long axis across the flow, at the pitch d_RBC = s0/(D Hct) from the
insertion point ``x_in`` (the RBC's upstream edge 2 d0 inside x = 0) on, as far as they fit before the
removal line.  Every inner particle gets the rest shape's pressure jump on top of the
channel pressure (:func:`hctsweep.scenes.rbc.pressure_jump`, ~4 Pa at the paper's constants),
so that the relaxed RBCs start in equilibrium.

During the run (:class:`RBCFlow`, called by the solver after each step):

- **inflow**: at t = k d_RBC/u0 (k = 1, 2, ...) a new relaxed RBC is carved into the plasma
  at (x_in, D/2) — the fluid there has just left the inflow buffer.  If a membrane particle
  is still within ``w + 3 d0`` of x = 0 (the previous RBC has not moved on: RBCs slower than
  u0), the insertion waits and is logged; delays are counted.  So the RBC flux is the
  paper's (the discharge hematocrit), while the RBCs' own speed sets how many are in the
  channel (the tube hematocrit; Fahraeus effect).
- **outflow**: an RBC whose foremost membrane particle passes 5L/6 (:data:`REMOVAL_LINE`,
  past the middle part) is turned into plasma: membrane and inner particles change kind and
  take the surrounding plasma's pressure; no particle is deleted, so no hole is left (the
  carving kept the lattice's particle count); the outlet then removes them as plasma.
  Before that, over the last ``geometry.rbc_removal_fade`` (default D/2) upstream of the
  line, the RBC's stretch and bending springs fade out linearly in the position of its
  foremost particle (:meth:`RBCFlow.stiffness_scale`), so that the spring force does not
  vanish in one step: the pressure gradient it balanced stays in the incremental
  predictor and kicks the fluid at the line (measured:
  docs/decisions.md#rbc-removal-fade).

RBCs keep a persistent id (``RBCFlow.ids``, one per ring, in ring order) for the run
dataset; a ring's area reference (area guard, area term) is its area at insertion.

Units: SI.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from ..config import Config, ConfigError
from ..errors import UserError
from ..membrane import Rings, polygon_area
from ..state import INNER, MEMBRANE, PLASMA, State
from .channel import ChannelGeometry, open_channel
from .rbc import RBCScene, carve_rbcs, pressure_jump, scene_shape

log = logging.getLogger(__name__)

__all__ = ["RBCFlow", "open_rbc_channel", "REMOVAL_LINE"]

#: an RBC is turned into plasma when its foremost membrane particle passes REMOVAL_LINE * L
#: (the middle of the last third; measured at d0 = 0.5 um, Hct 0.49: with the line at L - D/2
#: the converted particles reached the Dirichlet outlet still unevenly packed, the fluid
#: there flowed back and the CFL guard fired at t/T0 = 0.32; with it at 5L/6 the run is
#: stable to t/T0 = 3, 60 RBCs entering and 63 leaving)
REMOVAL_LINE = 5.0 / 6.0


def _fronts(st: State) -> np.ndarray:
    """x of each ring's foremost membrane particle (m), in ring order."""
    ring_of = np.repeat(np.arange(st.n_rbc), np.diff(st.rings.ptr))
    xmax = np.full(st.n_rbc, -np.inf)
    np.maximum.at(xmax, ring_of, st.x[st.rings.idx])
    return xmax


@dataclass
class RBCFlow:
    """RBC inflow and outflow of the open channel (module docstring); checkpoints store its bookkeeping
    (:meth:`export_state`)."""

    xs: np.ndarray  # rest shape, relative to its centroid, long axis along y (m)
    ys: np.ndarray
    d_rbc: float  # pitch (m)
    interval: float  # d_RBC / u0 (s)
    x_in: float  # centre of an inserted RBC (m)
    x_clear: float  # no membrane particle may be upstream of this for an insertion (m)
    x_out: float  # an RBC whose foremost particle passes this is turned into plasma (m)
    gap: float
    jump: float  # rest-shape pressure jump (Pa)
    next_time: float  # time of the next insertion (s)
    ids: list = field(default_factory=list)  # persistent RBC id per ring
    area0: dict = field(default_factory=dict)  # id -> area reference (m²)
    next_id: int = 0
    inserted: int = 0
    removed: int = 0
    delayed: int = 0  # steps at which an insertion was due but the inlet was not clear
    _waiting: bool = False
    fade: float = 0.0  # the springs fade out over this distance before x_out (m); 0: off

    def update(self, cfg: Config, st: State, geo: ChannelGeometry) -> bool:
        """Remove RBCs past the outlet line and insert the one due; True if the rings changed."""
        changed = False
        if st.rings is not None and st.n_rbc:
            gone = np.flatnonzero(_fronts(st) >= self.x_out)
            if gone.size:
                self._remove(st, gone, geo.d0)
                changed = True
        if st.t >= self.next_time * (1 - 1e-12):
            mem = st.kind == MEMBRANE
            if mem.any() and float(st.x[mem].min()) < self.x_clear:
                if not self._waiting:
                    log.warning("channel: RBC insertion at t = %.4g s delayed: the previous RBC is still within "
                                "%.3g um of the inlet", st.t, self.x_clear * 1e6)
                self._waiting = True
                self.delayed += 1
            else:
                self._insert(cfg, st, geo)
                self.next_time += self.interval
                self._waiting = False
                changed = True
        return changed

    def export_state(self) -> tuple[dict, dict]:
        """The bookkeeping that changes during a run, as (JSON-able scalars, arrays), for
        checkpoints; the rest comes from the config (the scene builder)."""
        scal = dict(next_time=self.next_time, ids=[int(i) for i in self.ids], next_id=int(self.next_id),
                    inserted=int(self.inserted), removed=int(self.removed), delayed=int(self.delayed),
                    waiting=bool(self._waiting))
        arr = dict(area0_ids=np.array(list(self.area0), np.int64), area0=np.array(list(self.area0.values()), float))
        return scal, arr

    def import_state(self, scal: dict, arr: dict) -> None:
        """Restore what :meth:`export_state` gave."""
        self.next_time = float(scal["next_time"])
        self.ids = [int(i) for i in scal["ids"]]
        self.next_id, self.inserted, self.removed, self.delayed = (int(scal[k]) for k in
                                                                   ("next_id", "inserted", "removed", "delayed"))
        self._waiting = bool(scal["waiting"])
        self.area0 = {int(i): float(a) for i, a in zip(arr["area0_ids"], arr["area0"])}

    def stiffness_scale(self, st: State) -> np.ndarray | None:
        """Per ring, in ring order, the factor of its stretch and bending springs:
        ``clip((x_out - x_front) / fade, 0, 1)`` with ``x_front`` its foremost membrane
        particle; None when the fade is off or no ring is inside it."""
        if self.fade <= 0.0 or st.rings is None or not st.n_rbc:
            return None
        scale = np.clip((self.x_out - _fronts(st)) / self.fade, 0.0, 1.0)
        return scale if (scale < 1.0).any() else None

    def _remove(self, st: State, rings, d0: float) -> None:
        old = st.rings
        sizes = np.diff(old.ptr)
        keep = np.ones(st.n_rbc, bool)
        keep[rings] = False
        for r in rings:
            part = (st.rbc == r)
            self._relax_pressure(st, part, 3.0 * d0)
            st.kind[part & (st.kind != PLASMA)] = PLASMA
            rid = self.ids[r]
            log.info("channel: RBC %d left at t = %.4g s (turned into %d plasma particles)", rid, st.t,
                     int(part.sum()))
            self.area0.pop(rid, None)
        new_index = np.full(st.n_rbc, -1, np.int32)
        new_index[keep] = np.arange(int(keep.sum()), dtype=np.int32)
        has = st.rbc >= 0
        st.rbc[has] = new_index[st.rbc[has]]
        seg = np.repeat(keep, sizes)
        st.rings = Rings(np.ascontiguousarray(old.idx[seg]),
                         np.concatenate([[0], np.cumsum(sizes[keep])]).astype(np.int64))
        self.ids = [i for i, k in zip(self.ids, keep) if k]
        self.removed += len(rings)

    @staticmethod
    def _relax_pressure(st: State, part: np.ndarray, pad: float) -> None:
        """Give the particles of a leaving RBC the surrounding plasma's pressure (a linear fit
        in x over the plasma within 3 spacings of its bounding box): without its membrane the
        inner fluid's pressure jump (the rest shape's and the deformation's) would be released
        at once as a pressure step inside the plasma.  (The outlet blow-up seen with the
        removal line at L - d0 persisted with this at L - D/2; the line at 5L/6 cured it.)"""
        xs, ys = st.x[part], st.y[part]
        near = st.fluid & (st.kind == PLASMA) & (st.rbc < 0) & (st.x > xs.min() - pad) & (st.x < xs.max() + pad) & \
            (st.y > ys.min() - pad) & (st.y < ys.max() + pad)
        if near.sum() >= 3:
            b, a = np.polyfit(st.x[near], st.p[near], 1)
            st.p[part] = a + b * st.x[part]
        elif near.any():
            st.p[part] = float(st.p[near].mean())

    def _polygon(self, xc):
        return (xc, 0.5 * self.gap, self.xs.copy(), self.ys.copy())

    def add_rings(self, st: State, n_new: int) -> None:
        """Register the last ``n_new`` rings of ``st`` as new RBCs (ids and area references)."""
        for r in range(st.n_rbc - n_new, st.n_rbc):
            a, b = st.rings.ptr[r], st.rings.ptr[r + 1]
            self.area0[self.next_id] = polygon_area(st.x[st.rings.idx[a:b]], st.y[st.rings.idx[a:b]])
            self.ids.append(self.next_id)
            self.next_id += 1
        self.inserted += n_new

    def _insert(self, cfg: Config, st: State, geo: ChannelGeometry) -> None:
        carve_rbcs(cfg, st, geo, [self._polygon(self.x_in)], jump=self.jump)
        self.add_rings(st, 1)
        log.info("channel: RBC %d entered at t = %.4g s (t/T0 = %.4f)", self.ids[-1], st.t, st.t / cfg.T0)

    def area_reference(self) -> np.ndarray:
        return np.array([self.area0[i] for i in self.ids])


def open_rbc_channel(cfg: Config, hct: float, *, shape_path=None, shape=None):
    """The open channel with RBCs at pitch d_RBC (module docstring).

    Returns (state, geometry, RBCScene, RBCFlow).
    """
    g = cfg.geometry
    D, L = g.gap, g.length
    d_rbc, xs, ys, h0 = scene_shape(cfg, hct, shape, shape_path)
    st, geo = open_channel(cfg, initial="poiseuille")
    d0 = geo.d0
    x_in = 2.0 * d0 - float(xs.min())  # the RBC's upstream edge 2 d0 inside x = 0
    x_out = REMOVAL_LINE * L
    if g.rbc_removal_fade >= x_out - 2.0 * L / 3.0:
        raise ConfigError(f"geometry.rbc_removal_fade: {g.rbc_removal_fade:g} m reaches into the middle part "
                          f"(the removal line is at 5L/6, the middle part ends at 2L/3); allowed: < L/6 = "
                          f"{x_out - 2.0 * L / 3.0:g} m")
    centres = []
    xc = x_in
    while xc + float(xs.max()) < x_out - d0:
        centres.append(xc)
        xc += d_rbc
    if not centres:
        raise UserError(f"channel scene: the channel (L = {L * 1e6:.3g} um) holds no RBC")
    jump = pressure_jump(cfg, xs, ys)
    flow = RBCFlow(xs=xs, ys=ys, d_rbc=d_rbc, interval=d_rbc / cfg.fluid.inlet_velocity, x_in=x_in,
                   x_clear=x_in + float(xs.max()) + 3.0 * d0, x_out=x_out, gap=D, jump=jump,
                   next_time=d_rbc / cfg.fluid.inlet_velocity, fade=g.rbc_removal_fade)
    cut = carve_rbcs(cfg, st, geo, [flow._polygon(c) for c in centres], jump=jump)
    flow.add_rings(st, len(centres))
    flow.inserted = 0
    a0 = polygon_area(xs, ys)
    info = RBCScene(hct=float(hct), d_rbc=d_rbc, n_pitch=len(centres), h0=h0, area0=a0,
                    clearance_inner=cut.clearance_inner, clearance_outer=cut.clearance_outer,
                    n_removed=cut.n_removed, n_inner=cut.n_inner, n_reverted=cut.n_reverted)
    log.info("channel with RBCs: Hct %.3g, d_RBC %.4g um, %d RBCs at start, a new one every %.4g s (%.4g T0); "
             "%d plasma + %d inner + %d membrane particles; rest-shape pressure jump %.3g Pa", hct, d_rbc * 1e6,
             len(centres), flow.interval, flow.interval / cfg.T0, int((st.kind == PLASMA).sum()),
             int((st.kind == INNER).sum()), int((st.kind == MEMBRANE).sum()), jump)
    return st, geo, info, flow
