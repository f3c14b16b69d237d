"""Builders of the channel's initial particle state (pure: config in, :class:`State` out).

Geometry (paper Fig. 3): plates at y = 0 and y = D; fluid particles on a square lattice
at y = (k + 1/2) d0, k = 0 .. D/d0 - 1; behind each plate ``wall_layers`` rows of wall
particles (pressure unknowns, zero velocity) at y = -(k + 1/2) d0 and D + (k + 1/2) d0,
then ``dummy_layers`` rows of dummy particles (number density only).  The no-slip plane is
half-way between the last fluid row and the first wall row, i.e. at y = 0 and y = D.

Open channel (``plasma``, ``channel`` scenes): fluid over x in [0, L); an inflow buffer of
``n_buffer`` columns upstream of x = 0 moving with the inlet profile (``fluid.inlet_profile``:
the developed Poiseuille profile of mean u0 by default, or the paper's uniform u0); an
outflow buffer downstream of x = L held at p = 0.  Walls run over both buffers and beyond.

Periodic channel: fluid and walls over x in [0, Lp), wrapped in x.

If D/d0 is not an integer, the lattice spacing becomes D / round(D/d0) (logged).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..config import Config, ConfigError
from ..state import DUMMY, INFLOW, INTERIOR, OUTFLOW, PLASMA, WALL, State

log = logging.getLogger(__name__)

__all__ = ["ChannelGeometry", "geometry", "lattice_spacing", "open_channel", "periodic_channel", "poiseuille", "wall_particles"]


@dataclass(frozen=True)
class ChannelGeometry:
    length: float  # L of the open channel, or the period Lp (m)
    gap: float  # D (m)
    d0: float  # lattice spacing actually used (m)
    dx: float  # x spacing of the lattice (= d0 unless a period forced it) (m)
    ny: int  # fluid rows
    n_buffer: int  # columns of each open-boundary buffer (0 for periodic)
    periodic: bool
    x_min: float  # left end of the particle domain (m)
    x_max: float  # right end of the particle domain (m); the period when periodic

    @property
    def rows_y(self) -> np.ndarray:
        return (np.arange(self.ny) + 0.5) * self.d0


def lattice_spacing(cfg: Config) -> float:
    """The lattice spacing the channel builders use: D / round(D / geometry.spacing) (m)."""
    g = cfg.geometry
    return g.gap / int(round(g.gap / g.spacing))


def _spacing(cfg: Config) -> tuple[float, int]:
    g = cfg.geometry
    d0 = lattice_spacing(cfg)
    ny = int(round(g.gap / d0))
    if abs(d0 / g.spacing - 1) > 1e-9:
        log.info("geometry: D/d0 = %.4f is not an integer; lattice spacing %.6g m instead of %.6g m",
                 g.gap / g.spacing, d0, g.spacing)
    return d0, ny


def buffer_columns(cfg: Config) -> int:
    """Columns in an open-boundary buffer: enough to cover the largest kernel radius, plus one."""
    re = max(cfg.mps.re_density, cfg.mps.re_laplacian)
    return int(math.ceil(re)) + 1


#: a periodic channel needs at least this many particle columns
MIN_COLUMNS = 8


def geometry(cfg: Config, *, periodic: bool, length: float | None = None) -> ChannelGeometry:
    d0, ny = _spacing(cfg)
    L = cfg.geometry.length if length is None else float(length)
    if periodic:
        nx = int(round(L / d0))
        if nx < MIN_COLUMNS:
            raise ConfigError(f"periodic channel of length {L:g} m holds fewer than {MIN_COLUMNS} particle columns")
        dx = L / nx
        if abs(dx / d0 - 1) > 0.01:
            log.warning("periodic channel: x spacing %.4g m differs from d0 = %.4g m by %.1f %%", dx, d0,
                        100 * (dx / d0 - 1))
        return ChannelGeometry(L, cfg.geometry.gap, d0, dx, ny, 0, True, 0.0, L)
    nb = buffer_columns(cfg)
    return ChannelGeometry(L, cfg.geometry.gap, d0, d0, ny, nb, False, -(nb + 8) * d0, L + (nb + 16) * d0)


def poiseuille(y, gap: float, mean_velocity: float) -> np.ndarray:
    """Plane Poiseuille profile with the given mean velocity: u = 6 U y (D - y) / D²."""
    return 6.0 * mean_velocity * y * (gap - y) / gap**2


def wall_particles(cfg: Config, geo: ChannelGeometry, x_columns: np.ndarray):
    """Wall and dummy rows below y = 0 and above y = D at the given column positions."""
    nw, nd = cfg.geometry.wall_layers, cfg.geometry.dummy_layers
    xs, ys, kinds = [], [], []
    for k in range(nw + nd):
        kind = WALL if k < nw else DUMMY
        for yy in (-(k + 0.5) * geo.d0, geo.gap + (k + 0.5) * geo.d0):
            xs.append(x_columns)
            ys.append(np.full(x_columns.shape, yy))
            kinds.append(np.full(x_columns.shape, kind, np.int8))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(kinds)


def _lattice(xc, yr):
    X, Y = np.meshgrid(xc, yr, indexing="ij")
    return X.ravel(), Y.ravel()


def open_channel(cfg: Config, *, initial: str = "poiseuille") -> tuple[State, ChannelGeometry]:
    """The paper's channel without RBCs: interior fluid, inflow and outflow buffers, walls.

    ``initial``: ``poiseuille`` (the developed flow with mean u0: the parabolic profile and
    its pressure p = 12 mu u0 (L - x)/D^2, continued linearly into the inflow buffer and
    the walls, 0 from x = L on; default) or ``rest`` (u = 0, p = 0).  The solver's pressure
    step is incremental, so from p = 0 the pressure field has to build up through the PPE
    first (with the scheme before the open-boundary fixes the flow rate then swung by tens
    of per cent along the channel); the consistent pair skips that start-up.  Inflow-buffer
    particles move with the inlet velocity from the first step on.
    """
    geo = geometry(cfg, periodic=False)
    d0, L, u0 = geo.d0, geo.length, cfg.fluid.inlet_velocity
    nx = int(round(L / d0))
    if abs(nx * d0 - L) > 1e-9 * L:
        raise ConfigError(f"geometry.length: {L:g} m is not a whole number of lattice spacings {d0:g} m")
    yr = geo.rows_y
    xi, yi = _lattice((np.arange(nx) + 0.5) * d0, yr)
    xb, yb = _lattice(-(np.arange(geo.n_buffer + 4) + 0.5) * d0, yr)  # 4 spare columns, see scheme/boundaries.py
    xo, yo = _lattice(L + (np.arange(geo.n_buffer) + 0.5) * d0, yr)
    wall_cols = geo.x_min + (np.arange(int(round((geo.x_max - geo.x_min) / d0))) + 0.5) * d0
    xw, yw, kw = wall_particles(cfg, geo, wall_cols)
    if initial == "poiseuille":
        ui, uo = poiseuille(yi, geo.gap, u0), poiseuille(yo, geo.gap, u0)
    elif initial == "rest":
        ui, uo = np.zeros_like(yi), np.zeros_like(yo)
    else:
        raise ValueError(f"unknown initial state {initial!r}; allowed: poiseuille, rest")
    x = np.concatenate([xi, xb, xo, xw])
    y = np.concatenate([yi, yb, yo, yw])
    kind = np.concatenate([np.full(xi.size + xb.size + xo.size, PLASMA, np.int8), kw])
    zone = np.concatenate([np.full(xi.size, INTERIOR, np.int8), np.full(xb.size, INFLOW, np.int8),
                           np.full(xo.size, OUTFLOW, np.int8), np.zeros(xw.size, np.int8)])
    u = np.concatenate([ui, np.full(xb.size, u0), uo, np.zeros(xw.size)])
    st = State.from_arrays(x, y, kind, u=u, zone=zone)
    if initial == "poiseuille":
        grad = 12.0 * cfg.fluid.viscosity * u0 / geo.gap**2
        has_p = st.kind <= WALL
        st.p[has_p] = grad * np.maximum(L - st.x[has_p], 0.0)
    log.info("open channel: %d interior + %d inflow + %d outflow buffer fluid, %d wall, %d dummy particles "
             "(d0 = %.4g m, %d x %d lattice)", xi.size, xb.size, xo.size, int((kw == WALL).sum()),
             int((kw == DUMMY).sum()), d0, nx, geo.ny)
    return st, geo


def periodic_channel(cfg: Config, length: float, *, initial: str = "rest") -> tuple[State, ChannelGeometry]:
    """A periodic channel of the given length (plasma only), walls wrapped in x."""
    geo = geometry(cfg, periodic=True, length=length)
    nx = int(round(geo.length / geo.dx))
    xc = (np.arange(nx) + 0.5) * geo.dx
    xi, yi = _lattice(xc, geo.rows_y)
    xw, yw, kw = wall_particles(cfg, geo, xc)
    if initial == "poiseuille":
        ui = poiseuille(yi, geo.gap, cfg.fluid.inlet_velocity)
    elif initial == "rest":
        ui = np.zeros_like(yi)
    else:
        raise ValueError(f"unknown initial state {initial!r}; allowed: poiseuille, rest")
    x = np.concatenate([xi, xw])
    y = np.concatenate([yi, yw])
    kind = np.concatenate([np.full(xi.size, PLASMA, np.int8), kw])
    st = State.from_arrays(x, y, kind, u=np.concatenate([ui, np.zeros(xw.size)]))
    log.info("periodic channel: length %.4g m, %d fluid, %d wall, %d dummy particles", geo.length, xi.size,
             int((kw == WALL).sum()), int((kw == DUMMY).sum()))
    return st, geo
