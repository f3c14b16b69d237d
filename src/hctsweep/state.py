"""Particle state as a struct of arrays, and the particle kinds.

One array per quantity over all particles (fluid, membrane, walls); no object per
particle.  Particles are added and removed (carving RBCs into the lattice) by rebuilding the
arrays with :meth:`State.append` and :meth:`State.keep`.

Membrane topology (``rings``, a :class:`hctsweep.physics.membrane.Rings` or None): the particle
indices of each RBC's membrane in counter-clockwise order; :meth:`State.keep`,
:meth:`State.append` and :meth:`State.permute` keep it consistent (a ring must be kept or
dropped whole).

Units: positions in m, velocities in m/s, pressure in Pa, time in s.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .physics.membrane import Rings

__all__ = ["PLASMA", "INNER", "MEMBRANE", "WALL", "DUMMY", "FLUID_KINDS", "WALL_KINDS", "INTERIOR", "KIND_NAMES",
           "State"]

# kinds (the ``kind`` array, int8)
PLASMA, INNER, MEMBRANE, WALL, DUMMY = 0, 1, 2, 3, 4
#: kinds that move with the flow (the velocity and pressure unknowns)
FLUID_KINDS = (PLASMA, INNER, MEMBRANE)
#: kinds that are fixed-velocity neighbours in the viscous term: the wall and dummy layers
WALL_KINDS = (WALL, DUMMY)
KIND_NAMES = {PLASMA: "plasma", INNER: "inner fluid", MEMBRANE: "membrane", WALL: "wall", DUMMY: "dummy"}
#: the one zone (the ``zone`` array, int8): the channel is periodic, so every particle is
#: interior; the array stays for the run records, which select by it
INTERIOR = 0


@dataclass
class State:
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    p: np.ndarray
    kind: np.ndarray  # int8, see PLASMA ... DUMMY
    zone: np.ndarray  # int8, INTERIOR everywhere
    rbc: np.ndarray  # int32, RBC id of inner/membrane particles, -1 otherwise
    t: float = 0.0
    step: int = 0
    # membrane topology: ring r owns particles rings.idx[rings.ptr[r]:rings.ptr[r+1]] (CCW); None: no RBCs
    rings: Rings | None = None

    ARRAYS = ("x", "y", "u", "v", "p", "kind", "zone", "rbc")

    @classmethod
    def from_arrays(cls, x, y, kind, u=None, v=None, rbc=None, rings: Rings | None = None) -> "State":
        n = len(x)
        z = np.zeros(n)
        return cls(
            x=np.ascontiguousarray(x, dtype=np.float64), y=np.ascontiguousarray(y, dtype=np.float64),
            u=z.copy() if u is None else np.asarray(u, np.float64).copy(),
            v=z.copy() if v is None else np.asarray(v, np.float64).copy(),
            p=z.copy(), kind=np.asarray(kind, np.int8).copy(),
            zone=np.full(n, INTERIOR, np.int8),
            rbc=np.full(n, -1, np.int32) if rbc is None else np.asarray(rbc, np.int32).copy(),
            rings=rings,
        )

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def fluid(self) -> np.ndarray:
        """Mask of fluid particles (plasma, inner fluid, membrane)."""
        return self.kind <= MEMBRANE

    @property
    def n_rbc(self) -> int:
        return 0 if self.rings is None else self.rings.n_rings

    def _remap_rings(self, new_of_old: np.ndarray) -> None:
        """Renumber the rings' particles (``new_of_old[i]`` = new index or -1 if removed)."""
        if self.rings is None:
            return
        new = new_of_old[self.rings.idx]
        sizes = np.diff(self.rings.ptr)
        gone = np.add.reduceat((new < 0).astype(np.int64), self.rings.ptr[:-1]) if sizes.size else sizes
        partial = (gone > 0) & (gone < sizes)
        if partial.any():
            r = int(np.flatnonzero(partial)[0])
            raise ValueError(f"State.keep: ring {r} would lose only part of its membrane particles")
        keep_ring = gone == 0
        seg = np.repeat(keep_ring, sizes)
        ptr = np.concatenate([[0], np.cumsum(sizes[keep_ring])]).astype(np.int64)
        self.rings = Rings(np.ascontiguousarray(new[seg], dtype=np.int64), ptr)

    def keep(self, mask: np.ndarray) -> None:
        """Drop the particles where ``mask`` is False."""
        mask = np.asarray(mask, bool)
        if self.rings is not None:
            new_of_old = np.where(mask, np.cumsum(mask) - 1, -1)
            self._remap_rings(new_of_old)
        for name in self.ARRAYS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[mask]))

    def append(self, other: "State") -> None:
        if other.rings is not None:
            off = self.n
            if self.rings is None:
                self.rings = Rings(other.rings.idx + off, other.rings.ptr.copy())
            else:
                self.rings = Rings(np.concatenate([self.rings.idx, other.rings.idx + off]),
                                   np.concatenate([self.rings.ptr, self.rings.ptr[-1] + other.rings.ptr[1:]]))
        for name in self.ARRAYS:
            setattr(self, name, np.concatenate([getattr(self, name), getattr(other, name)]))

    def permute(self, order: np.ndarray) -> None:
        if self.rings is not None:
            new_of_old = np.empty(self.n, dtype=np.int64)
            new_of_old[order] = np.arange(self.n)
            self._remap_rings(new_of_old)
        for name in self.ARRAYS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order]))

    def copy(self) -> "State":
        kw = {f.name: (getattr(self, f.name).copy() if f.name in self.ARRAYS else getattr(self, f.name))
              for f in fields(self)}
        if self.rings is not None:
            kw["rings"] = Rings(self.rings.idx.copy(), self.rings.ptr.copy())
        return State(**kw)
