"""RBC inflow and outflow of the paper's channel, while it runs (paper Sec. 2.2).

The solver calls :meth:`RBCFlow.update` after each step (the scene's hook):

- **inflow**: at t = k d_RBC/u0 (k = 1, 2, ...) a new relaxed RBC is carved into the plasma
  at (x_in, D/2) into the plasma that has come round from x = L.  If a membrane particle
  is still within ``w + 3 d0`` of x = 0 (the previous RBC has not moved on: RBCs slower than
  u0), the insertion waits and is logged; delays are counted.  So the RBC flux is the
  paper's (the discharge hematocrit), while the RBCs' own speed sets how many are in the
  channel (the tube hematocrit; Fahraeus effect).
- **outflow**: an RBC whose foremost membrane particle passes 5L/6 (:data:`REMOVAL_LINE`,
  past the middle part) is turned into plasma: membrane and inner particles change kind and
  take the surrounding plasma's pressure; no particle is deleted, so no hole is left (the
  carving kept the lattice's particle count); they flow on as plasma through x = L and
  round to the inlet.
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

from ..config import Config
from ..physics.membrane import Rings, polygon_area
from ..scenes.channel import ChannelGeometry
from ..scenes.rbc import carve_rbcs
from ..state import MEMBRANE, PLASMA, State

log = logging.getLogger(__name__)

__all__ = ["RBCFlow"]


def _fronts(st: State) -> np.ndarray:
    """x of each ring's foremost membrane particle (m), in ring order."""
    ring_of = np.repeat(np.arange(st.n_rbc), np.diff(st.rings.ptr))
    xmax = np.full(st.n_rbc, -np.inf)
    np.maximum.at(xmax, ring_of, st.x[st.rings.idx])
    return xmax


@dataclass
class RBCFlow:
    """RBC inflow and outflow of the channel (module docstring); checkpoints store its bookkeeping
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
        """Remove RBCs past the removal line and insert the one due; True if the rings changed."""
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
        at once as a pressure step inside the plasma."""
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
