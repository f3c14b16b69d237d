"""Builders of the channel's initial particle state (pure: config in, :class:`State` out).

Geometry (paper Fig. 3): plates at y = 0 and y = D; fluid particles on a square lattice
at y = (k + 1/2) d0, k = 0 .. D/d0 - 1; behind each plate ``wall_layers`` rows of wall
particles (pressure unknowns, zero velocity) at y = -(k + 1/2) d0 and D + (k + 1/2) d0,
then ``dummy_layers`` rows of dummy particles (number density only).  The no-slip plane is
half-way between the last fluid row and the first wall row, i.e. at y = 0 and y = D.

Every scene's channel is periodic: fluid and walls over x in [0, Lp), wrapped in x (what
leaves at x = Lp enters at x = 0).

If D/d0 is not an integer, the lattice spacing becomes D / round(D/d0) (logged).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..config import Config, ConfigError
from ..state import DUMMY, PLASMA, WALL, State

log = logging.getLogger(__name__)

__all__ = ["ChannelGeometry", "geometry", "lattice_spacing", "periodic_channel", "poiseuille", "wall_particles"]


@dataclass(frozen=True)
class ChannelGeometry:
    length: float  # the period Lp (m)
    gap: float  # D (m)
    d0: float  # lattice spacing actually used (m)
    dx: float  # x spacing of the lattice (= d0 unless the period forced it) (m)
    ny: int  # fluid rows
    periodic: bool  # wrapped in x (every channel is)
    x_min: float  # left end of the period (m)
    x_max: float  # right end of the period (m)

    @property
    def rows_y(self) -> np.ndarray:
        return (np.arange(self.ny) + 0.5) * self.d0

    @property
    def cell_area(self) -> float:
        """Area a fluid particle of the lattice stands for, dx d0 (m²): a particle's mass
        is rho dx d0 per unit depth.  dx differs from d0 where the period is not a whole
        number of spacings (a periodic RBC box: by up to half a column)."""
        return self.dx * self.d0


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


#: a periodic channel needs at least this many particle columns
MIN_COLUMNS = 8


def geometry(cfg: Config, length: float | None = None) -> ChannelGeometry:
    """The periodic channel of the given length (default ``geometry.length``)."""
    d0, ny = _spacing(cfg)
    L = cfg.geometry.length if length is None else float(length)
    nx = int(round(L / d0))
    if nx < MIN_COLUMNS:
        raise ConfigError(f"periodic channel of length {L:g} m holds fewer than {MIN_COLUMNS} particle columns")
    dx = L / nx
    if abs(dx / d0 - 1) > 0.01:
        log.warning("periodic channel: x spacing %.4g m differs from d0 = %.4g m by %.1f %%", dx, d0,
                    100 * (dx / d0 - 1))
    return ChannelGeometry(L, cfg.geometry.gap, d0, dx, ny, True, 0.0, L)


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


def periodic_channel(cfg: Config, length: float, *, initial: str = "rest") -> tuple[State, ChannelGeometry]:
    """A periodic channel of the given length (plasma only), walls wrapped in x."""
    geo = geometry(cfg, length)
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
