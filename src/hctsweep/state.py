"""Particle state as a struct of arrays, and the particle kinds.

One array per quantity over all particles (fluid, membrane, walls, buffers); no object per
particle.  Particles are added (inflow) and removed (outflow) by rebuilding the arrays with
:meth:`State.append` and :meth:`State.keep`.

Units: positions in m, velocities in m/s, pressure in Pa, time in s.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

__all__ = ["PLASMA", "INNER", "MEMBRANE", "WALL", "DUMMY", "INTERIOR", "INFLOW", "OUTFLOW", "KIND_NAMES",
           "State"]

# kinds (the ``kind`` array, int8)
PLASMA, INNER, MEMBRANE, WALL, DUMMY = 0, 1, 2, 3, 4
KIND_NAMES = {PLASMA: "plasma", INNER: "inner fluid", MEMBRANE: "membrane", WALL: "wall", DUMMY: "dummy"}
# zones (the ``zone`` array, int8): where a fluid particle is with respect to the channel's
# open ends.  Inflow-buffer particles move with the prescribed inlet velocity and become
# interior fluid when they cross x = 0; outflow-buffer particles (x >= L) hold p = 0 and
# are deleted when they leave the buffer.
INTERIOR, INFLOW, OUTFLOW = 0, 1, 2


@dataclass
class State:
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    p: np.ndarray
    kind: np.ndarray  # int8, see PLASMA ... DUMMY
    zone: np.ndarray  # int8, see INTERIOR, INFLOW, OUTFLOW
    rbc: np.ndarray  # int32, RBC id of inner/membrane particles, -1 otherwise
    t: float = 0.0
    step: int = 0
    # bookkeeping of the open boundaries (mass balance)
    n_spawned: int = 0
    n_removed: int = 0

    ARRAYS = ("x", "y", "u", "v", "p", "kind", "zone", "rbc")

    @classmethod
    def from_arrays(cls, x, y, kind, u=None, v=None, zone=None, rbc=None) -> "State":
        n = len(x)
        z = np.zeros(n)
        return cls(
            x=np.ascontiguousarray(x, dtype=np.float64), y=np.ascontiguousarray(y, dtype=np.float64),
            u=z.copy() if u is None else np.asarray(u, np.float64).copy(),
            v=z.copy() if v is None else np.asarray(v, np.float64).copy(),
            p=z.copy(), kind=np.asarray(kind, np.int8).copy(),
            zone=np.zeros(n, np.int8) if zone is None else np.asarray(zone, np.int8).copy(),
            rbc=np.full(n, -1, np.int32) if rbc is None else np.asarray(rbc, np.int32).copy(),
        )

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def fluid(self) -> np.ndarray:
        """Mask of fluid particles (plasma, inner fluid, membrane)."""
        return self.kind <= MEMBRANE

    def keep(self, mask: np.ndarray) -> None:
        """Drop the particles where ``mask`` is False."""
        for name in self.ARRAYS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[mask]))

    def append(self, other: "State") -> None:
        for name in self.ARRAYS:
            setattr(self, name, np.concatenate([getattr(self, name), getattr(other, name)]))

    def permute(self, order: np.ndarray) -> None:
        for name in self.ARRAYS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order]))

    def copy(self) -> "State":
        kw = {f.name: (getattr(self, f.name).copy() if f.name in self.ARRAYS else getattr(self, f.name))
              for f in fields(self)}
        return State(**kw)
