"""Open boundaries of the channel: inflow buffer, outflow buffer, and their mass balance.

Common particle-method practice (docs/method.md#open-channel; cf. the in/outflow buffers of SPHinXsys):

- Inflow buffer, x < 0: particles move with the prescribed inlet velocity (u(y), 0); they
  are pressure unknowns (solved for like the walls) but their velocity is not corrected.
  Its pressure is the linear continuation of the interior one (set by the solver).  With
  the solver's Neumann inlet (``numerics.inlet_pressure``, auto for the uniform profile)
  the buffer is left out of the pressure solve instead.  A
  buffer particle that crosses x = 0 becomes interior fluid.  New columns are spawned
  upstream so that the buffer always holds at least ``n_buffer`` columns.
- Outflow buffer, x >= L: an interior particle that crosses x = L joins it; its pressure is
  held at 0 (Dirichlet outlet) and its velocity is extrapolated from the interior with zero
  x-gradient (:meth:`OpenBoundaries.impose_outflow`: the row profile of the last
  ``OUTFLOW_SAMPLE`` interior columns, v = 0), so the buffer follows the interior instead
  of keeping the velocity a particle had when it crossed x = L; it is deleted once it is
  ``n_buffer`` spacings past L.

Particles are spawned and deleted when :func:`update` is called with ``topology=True``
(the solver does so at steps where the pressure hierarchy is rebuilt anyway), so that the
set of unknowns stays fixed in between; the inflow buffer holds 4 spare columns for that,
and a change is forced only if a buffer would run short.  Transitions of zone
(inflow -> interior -> outflow) happen every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..state import INFLOW, INTERIOR, OUTFLOW, PLASMA, State

__all__ = ["OpenBoundaries", "OUTFLOW_SAMPLE", "transport_pressure"]

#: interior columns (in d0, upstream of x = L) whose row profile the outflow buffer takes
OUTFLOW_SAMPLE = 3.0


@dataclass
class OpenBoundaries:
    length: float  # L (m)
    d0: float  # lattice spacing (m)
    rows_y: np.ndarray  # y of the fluid rows (m)
    u_in: float  # inlet velocity (m/s)
    n_buffer: int  # minimum columns in each buffer
    x_front: np.ndarray  # x of the most upstream inflow particle of each row (m)

    @classmethod
    def for_geometry(cls, geo, u_in: float, state: State, profile: str = "uniform",
                     entry_changes_unknowns: bool = False) -> "OpenBoundaries":
        inflow = (state.zone == INFLOW) & state.fluid
        x_front = np.full(geo.ny, -0.5 * geo.d0)
        if inflow.any():
            row = np.clip((state.y[inflow] / geo.d0).astype(np.int64), 0, geo.ny - 1)
            np.minimum.at(x_front, row, state.x[inflow])
        return cls(geo.length, geo.d0, geo.rows_y, u_in, geo.n_buffer, x_front, profile, geo.gap,
                   entry_changes_unknowns)

    profile: str = "uniform"  # inlet velocity profile: uniform (paper) or poiseuille (same flux)
    gap: float = 0.0
    #: a buffer particle entering the channel changes the pressure unknowns (the solver's
    #: Neumann inlet, where the buffer is not in the solve): then it is a topology change
    entry_changes_unknowns: bool = False

    def inlet_u(self, y: np.ndarray) -> np.ndarray:
        if self.profile == "poiseuille":
            return 6.0 * self.u_in * y * (self.gap - y) / self.gap**2
        return np.full(y.shape, self.u_in)

    def impose_inflow(self, s: State) -> None:
        """Inflow-buffer particles move with the inlet profile (u(y), 0)."""
        m = (s.zone == INFLOW) & s.fluid
        s.u[m] = self.inlet_u(s.y[m])
        s.v[m] = 0.0

    def impose_outflow(self, s: State) -> None:
        """Outflow-buffer particles take the velocity of the last interior columns (zero x-gradient).

        Interior fluid within ``OUTFLOW_SAMPLE`` spacings upstream of x = L is binned by y
        into the lattice rows; each buffer particle gets the row means, linearly
        interpolated at its y (u = 0 on the plates), and v = 0.
        """
        fl = s.fluid
        buf = fl & (s.zone == OUTFLOW)
        if not buf.any():
            return
        src = fl & (s.zone == INTERIOR) & (s.x >= self.length - OUTFLOW_SAMPLE * self.d0) & (s.x < self.length)
        ny = self.rows_y.shape[0]
        k = np.clip((s.y[src] / self.d0).astype(np.int64), 0, ny - 1)
        cnt = np.bincount(k, minlength=ny)
        ok = cnt > 0
        if not ok.any():
            return
        um = np.bincount(k, s.u[src], ny)[ok] / cnt[ok]
        yc = np.concatenate([[0.0], self.rows_y[ok], [self.gap]])
        um = np.concatenate([[0.0], um, [0.0]])
        s.u[buf] = np.interp(s.y[buf], yc, um)
        s.v[buf] = 0.0

    def update(self, s: State, dt: float, topology: bool) -> tuple[int, int, bool]:
        """Zone transitions after a step of length dt.

        Every step: inflow-buffer particles past x = 0 become interior fluid (this does not
        change the pressure unknowns, unless ``entry_changes_unknowns``: then it counts as a
        topology change).  When ``topology`` (or when a buffer would run short): interior
        particles past x = L join the outflow buffer (Dirichlet), particles past the outflow
        buffer are deleted, and inflow columns are spawned.

        Returns (spawned, deleted, changed): ``changed`` tells whether the set of pressure
        unknowns or Dirichlet particles changed.
        """
        self.x_front += self.inlet_u(self.rows_y) * dt
        fluid = s.fluid
        enter = fluid & (s.zone == INFLOW) & (s.x >= 0.0)
        s.zone[enter] = INTERIOR
        entered = self.entry_changes_unknowns and bool(enter.any())
        topology = topology or entered
        thin = bool(np.any(self.x_front > -(self.n_buffer - 0.5) * self.d0))
        far = fluid & (s.zone == OUTFLOW) & (s.x >= self.length + (self.n_buffer + 10) * self.d0)
        if not (topology or thin or far.any()):
            return 0, 0, False
        leave = fluid & (s.zone == INTERIOR) & (s.x >= self.length)
        s.zone[leave] = OUTFLOW
        s.v[leave] = 0.0
        gone = fluid & (s.zone == OUTFLOW) & (s.x >= self.length + self.n_buffer * self.d0)
        n_del = int(gone.sum())
        if n_del:
            s.keep(~gone)
        n_new = self._spawn(s)
        s.n_removed += n_del
        s.n_spawned += n_new
        return n_new, n_del, bool(n_new or n_del or leave.any() or entered)

    def _spawn(self, s: State) -> int:
        """Add particles upstream until each row reaches ``n_buffer + 4`` spacings behind x = 0."""
        target = -(self.n_buffer + 3.5) * self.d0
        xs, ys = [], []
        for r in range(self.rows_y.shape[0]):
            while self.x_front[r] - self.d0 >= target - 1e-9 * self.d0:
                self.x_front[r] -= self.d0
                xs.append(self.x_front[r])
                ys.append(self.rows_y[r])
        n = len(xs)
        if not n:
            return 0
        y = np.array(ys)
        new = State.from_arrays(np.array(xs), y, np.full(n, PLASMA, np.int8), u=self.inlet_u(y),
                                zone=np.full(n, INFLOW, np.int8))
        # the incremental pressure step needs a pressure on new particles: the buffer's mean
        # (the solver resets the buffer's pressure every step anyway)
        buf = (s.zone == INFLOW) & s.fluid
        if buf.any():
            new.p[:] = s.p[buf].mean()
        s.append(new)
        return n


def transport_pressure(s: State, g, xs) -> None:
    """Move the channel-scale pressure gradient with the particles (open channel only):
    ``s.p`` from the positions ``s.x`` to ``xs`` (``g``: the channel geometry).

    The pressure is carried by the particles: p_i^n is the pressure at r_i^n, and the
    next predictor needs it at r_i^{n+1}.  For the part of the pressure field that is
    fixed in space (the channel's pressure drop) the incremental PPE would have to
    produce dp = u.grad p dt every step of a steady flow, a standing source that piles
    up against the Dirichlet outlet (p jumps there, the last columns accelerate and
    detach).  Here that part is transported explicitly: p_i += G(x_i) (x_i^{n+1} - x_i^n)
    with G the x-gradient of the interior pressure averaged over slabs of width D.
    The gradient is taken at the channel scale on purpose: a particle-scale
    (central-difference) gradient makes this a forward-Euler/central advection of every
    pressure ripple, which is unconditionally unstable at wavelength 4 d0 (measured at
    d0 = 0.25 um: a row-buckling packet seeded at the inlet grows ~x10 per 300 steps
    while it travels with the centreline flow); ripples that move with the fluid should
    not be transported anyway.
    """
    inner = s.fluid & (s.zone == INTERIOR) & (s.x >= 0.0) & (s.x < g.length)
    width = g.gap
    nb = max(2, int(round(g.length / width)))
    width = g.length / nb
    b = np.clip((s.x[inner] / width).astype(np.int64), 0, nb - 1)
    cnt = np.bincount(b, minlength=nb)
    ok = cnt > 0
    if ok.sum() < 2:
        return
    pm = np.bincount(b, s.p[inner], nb)[ok] / cnt[ok]
    xc = ((np.arange(nb) + 0.5) * width)[ok]
    gx = np.gradient(pm, xc)
    move = s.fluid & (s.zone == INTERIOR)
    s.p[move] += np.interp(s.x[move], xc, gx) * (xs - s.x)[move]
    # the inflow buffer takes the linear continuation of the first slab's pressure: its
    # particles are not corrected, so a pressure they carried (transported with the
    # local gradient, or not at all) would drift away from the interior's (measured at
    # d0 = 0.5 um: the slow near-wall buffer rows, ~400 steps in the buffer, drift by
    # -9 ... +13 Pa until the entering fluid breaks up at the walls at t/T0 = 1.3;
    # untransported, the whole channel's flow rate drifts by 2 %).  Its PPE increment is
    # still used in the correction step, where it keeps the Laplacian and the gradient of
    # the first interior columns consistent.
    buf = s.fluid & (s.zone == INFLOW)
    s.p[buf] = pm[0] + gx[0] * (xs[buf] - xc[0])
