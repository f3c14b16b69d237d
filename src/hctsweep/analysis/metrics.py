"""Measurements on a particle state: pressure drop, flow rate, velocity profiles.

Definitions (docs/method.md#middle-part): the middle part is x in [L/3, 2L/3]; the pressure drop is the
mean pressure of fluid particles in a slab of width ``slab_width * d0`` at x = L/3 minus
the same at x = 2L/3; the flow rate per unit depth is the volume average of u over the
middle part times D; the profile u(y) is the mean u of the fluid particles in the middle
part binned by y into rows of height d0.
"""

from __future__ import annotations

import numpy as np

from ..physics.membrane import polygon_area
from ..state import MEMBRANE, State

__all__ = ["slab_mean_pressure", "pressure_drop", "flow_rate", "velocity_profile", "poiseuille_dp", "rbc_measures"]


def _fluid(s: State) -> np.ndarray:
    return s.kind <= MEMBRANE


def slab_mean_pressure(s: State, x_c: float, width: float, period: float | None = None) -> float:
    m = _fluid(s)
    dx = s.x[m] - x_c
    if period:
        dx = (dx + 0.5 * period) % period - 0.5 * period
    sel = np.abs(dx) < 0.5 * width
    if not sel.any():
        raise ValueError(f"no fluid particle within {width:g} m of x = {x_c:g} m")
    return float(s.p[m][sel].mean())


def pressure_drop(s: State, length: float, width: float, period: float | None = None) -> float:
    """p(L/3) - p(2L/3) over slabs of the given width (Pa)."""
    return (slab_mean_pressure(s, length / 3, width, period)
            - slab_mean_pressure(s, 2 * length / 3, width, period))


def _middle(s: State, length: float) -> np.ndarray:
    m = _fluid(s)
    return m & (s.x >= length / 3) & (s.x < 2 * length / 3)


def flow_rate(s: State, length: float, cell_area: float) -> float:
    """Flow rate per unit depth through the middle part (m²/s): D * volume-mean of u, each
    particle standing for ``cell_area`` (m², :attr:`ChannelGeometry.cell_area`)."""
    sel = _middle(s, length)
    return float(s.u[sel].sum() * cell_area / (length / 3))


def velocity_profile(s: State, length: float, gap: float, d0: float, kinds=None):
    """(y_centres, mean u per row, counts) over the middle part; NaN-free (empty rows -> 0)."""
    sel = _middle(s, length)
    if kinds is not None:
        sel &= np.isin(s.kind, kinds)
    ny = int(round(gap / d0))
    k = np.clip((s.y[sel] / d0).astype(np.int64), 0, ny - 1)
    cnt = np.bincount(k, minlength=ny)
    tot = np.bincount(k, weights=s.u[sel], minlength=ny)
    mean = np.divide(tot, cnt, out=np.zeros(ny), where=cnt > 0)
    return (np.arange(ny) + 0.5) * d0, mean, cnt


def poiseuille_dp(mu: float, u0: float, length: float, gap: float) -> float:
    """Plane-Poiseuille pressure drop over a length: 12 mu u0 length / D² (Pa)."""
    return 12.0 * mu * u0 * length / gap**2


def rbc_measures(s: State, h0: float, period: float = 0.0, unwrapped=None) -> dict:
    """Per-RBC measures (arrays over rings, SI): ``xc``, ``yc`` (area centroid, m; x wrapped
    into the period when periodic), ``h`` (m), ``eps`` (1), ``area`` (m²), ``u``, ``v`` (m/s).

    ``unwrapped``: the ring coordinates of :func:`hctsweep.scheme.coupling.unwrapped_rings`, when
    the caller has them already."""
    from ..scheme.coupling import unwrapped_rings

    rings = s.rings
    if rings is None or rings.n_rings == 0:
        z = np.zeros(0)
        return dict(xc=z, yc=z, h=z, eps=z, area=z, u=z, v=z)
    xm, ym = unwrapped_rings(s.x, s.y, rings, period) if unwrapped is None else unwrapped
    nr = rings.n_rings
    out = {k: np.empty(nr) for k in ("xc", "yc", "h", "eps", "area", "u", "v")}
    for r in range(nr):
        a, b = rings.ptr[r], rings.ptr[r + 1]
        x, y = xm[a:b], ym[a:b]
        xs, ys = np.roll(x, -1), np.roll(y, -1)
        cross = x * ys - xs * y
        area = 0.5 * cross.sum()
        xc = ((x + xs) * cross).sum() / (6.0 * area)
        out["yc"][r] = ((y + ys) * cross).sum() / (6.0 * area)
        out["xc"][r] = xc % period if period else xc
        out["area"][r] = area
        out["h"][r] = y.max() - y.min()
        sel = s.rbc == r
        out["u"][r] = s.u[sel].mean()
        out["v"][r] = s.v[sel].mean()
    out["eps"] = np.abs(out["h"] - h0) / h0
    return out


# ----------------------------------------------------------------------------- RBC scenes
def membrane_lengths(xm: np.ndarray, ym: np.ndarray) -> np.ndarray:
    """Local membrane length per node (m): the mean of its two adjacent segment lengths.

    ``xm``, ``ym``: (..., node) unwrapped ring coordinates (closed rings along the last axis).
    """
    seg = np.hypot(np.roll(xm, -1, axis=-1) - xm, np.roll(ym, -1, axis=-1) - ym)
    return 0.5 * (seg + np.roll(seg, 1, axis=-1))


def force_rms(fx: np.ndarray, fy: np.ndarray, xm: np.ndarray, ym: np.ndarray) -> np.ndarray:
    """Eq. 8: length-weighted RMS over each ring of the force per unit length (N/m).

    ``fx``, ``fy``: force per membrane particle (N per unit depth), shape (..., node);
    ``f_i = F_i / l_i`` with ``l_i`` the local membrane length (:func:`membrane_lengths`);
    returns ``sqrt(sum_i l_i |f_i|² / sum_i l_i)`` over the last axis.
    """
    ln = membrane_lengths(xm, ym)
    f2 = (fx * fx + fy * fy) / (ln * ln)
    return np.sqrt((ln * f2).sum(axis=-1) / ln.sum(axis=-1))


def middle_mean(values: np.ndarray, in_middle: np.ndarray) -> np.ndarray:
    """Per time: the mean of ``values`` (time, rbc) over the RBCs flagged in the middle part
    (NaN at a time without one)."""
    w = np.asarray(in_middle, float)
    n = w.sum(axis=1)
    tot = np.where(w > 0, np.asarray(values, float), 0.0).sum(axis=1)
    return np.divide(tot, n, out=np.full(n.shape, np.nan), where=n > 0)


def block_sem(x: np.ndarray, min_blocks: int = 4) -> float:
    """Standard error of the mean of a correlated series by block averaging.

    Flyvbjerg & Petersen (1989): the series is halved into blocks of 1, 2, 4, ... samples;
    the standard error of the block means grows with the block length until the blocks are
    longer than the correlation time and then levels off.  Returned: the largest value over
    the block lengths that still leave ``min_blocks`` blocks (a conservative plateau
    estimate).  NaN for fewer than 2 samples.
    """
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return float("nan")
    best = 0.0
    b = x.copy()
    while b.size >= min_blocks:
        best = max(best, float(b.std(ddof=1) / np.sqrt(b.size)))
        m = b.size // 2
        b = 0.5 * (b[: 2 * m : 2] + b[1 : 2 * m : 2])
    return best


def window_mask(t_T0: np.ndarray, start: float, end: float) -> np.ndarray:
    """The records with ``start <= t/T0 <= end`` (1e-9 T0 slack at both ends)."""
    t_T0 = np.asarray(t_T0, float)
    return (t_T0 >= start - 1e-9) & (t_T0 <= end + 1e-9)


def window_values(t_T0: np.ndarray, x: np.ndarray, start: float, end: float) -> np.ndarray:
    """The finite records of ``x`` in the window (:func:`window_mask`)."""
    x = np.asarray(x, float)
    return x[window_mask(t_T0, start, end) & np.isfinite(x)]


def time_mean(t_T0: np.ndarray, x: np.ndarray, start: float, end: float) -> tuple[float, float, int]:
    """(mean, block-averaged SEM, samples) of ``x`` over ``start <= t/T0 <= end``."""
    w = window_values(t_T0, x, start, end)
    if not w.size:
        return float("nan"), float("nan"), 0
    return float(w.mean()), block_sem(w), int(w.size)


def transit_window(t: np.ndarray, u_rbc: np.ndarray, length: float, iterations: int = 20) -> tuple[float, float]:
    """RBC-age window (s) during which an RBC of the paper's channel is in its middle part.

    An RBC entering the paper's channel at x = 0 is inside the middle part [L/3, 2L/3]
    from age ``L/(3 u)`` to ``2L/(3 u)``, ``u`` its mean axial velocity over that span.  In
    the periodic scene (all RBCs start at rest at t = 0, so age = t) this is solved by
    fixed-point iteration with ``u`` the mean of ``u_rbc`` (per record, averaged over RBCs)
    over the current window; it starts from the mean over the whole record.
    """
    t = np.asarray(t, float)
    u_rbc = np.asarray(u_rbc, float)
    sel = t > 0
    if not sel.any() or not np.isfinite(u_rbc[sel]).all():
        raise ValueError("transit window: no records after t = 0")
    u = float(u_rbc[sel].mean())
    lo = hi = float("nan")
    for _ in range(iterations):
        if not u > 0:
            raise ValueError(f"transit window: mean RBC velocity {u:.3g} m/s is not positive")
        lo, hi = length / (3 * u), 2 * length / (3 * u)
        w = (t >= lo) & (t <= hi)
        if not w.any():
            break
        u_new = float(u_rbc[w].mean())
        if abs(u_new - u) <= 1e-9 * u:
            break
        u = u_new
    return lo, hi


__all__ += ["membrane_lengths", "force_rms", "middle_mean", "block_sem", "time_mean", "window_mask", "window_values",
            "transit_window"]


# ----------------------------------------------------------------------------- hematocrits
def clipped_area(x: np.ndarray, y: np.ndarray, lo: float, hi: float) -> float:
    """Area (m²) of the closed polygon (``x``, ``y``; either orientation) inside the strip
    ``lo <= x <= hi``: Sutherland–Hodgman clipping against the two lines, then the shoelace
    formula.  A polygon wholly inside or outside the strip costs no clipping."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.max() <= lo or x.min() >= hi:
        return 0.0
    if x.min() < lo:
        x, y = _clip_vertical(x, y, lo, keep_right=True)
    if x.size and x.max() > hi:
        x, y = _clip_vertical(x, y, hi, keep_right=False)
    return abs(polygon_area(x, y)) if x.size >= 3 else 0.0


def _clip_vertical(x, y, c, keep_right):
    """The part of a closed polygon on one side of the line x = c (Sutherland–Hodgman)."""
    inside = x >= c if keep_right else x <= c
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    inn = np.roll(inside, -1)
    ox, oy = [], []
    for k in range(x.size):
        if inside[k]:
            ox.append(x[k])
            oy.append(y[k])
        if inside[k] != inn[k]:  # the edge k -> k+1 crosses the line
            f = (c - x[k]) / (xn[k] - x[k])
            ox.append(c)
            oy.append(y[k] + f * (yn[k] - y[k]))
    return np.asarray(ox), np.asarray(oy)


def hematocrit_record(s: State, xm: np.ndarray, ym: np.ndarray, u_rbc: np.ndarray, x_lo: float, x_hi: float,
                      gap: float, clip: bool = True, areas=None) -> tuple[float, float, float]:
    """One record of the hematocrit measures over the region ``x_lo <= x <= x_hi``
    (docs/method.md#hematocrit), per unit depth:

    - ``area``: RBC area inside the region, sum over rings of the membrane polygon clipped
      to the region (m²); the tube hematocrit is ``area / (gap (x_hi - x_lo))``;
    - ``rbc_flux``: RBC area flux through the region's cross-sections, averaged over them:
      ``sum_r A_r u_r / (x_hi - x_lo)`` with ``A_r`` the clipped area and ``u_r`` the mean
      axial velocity of ring r's particles (m² s⁻¹);
    - ``total_flux``: total flux through the same cross-sections, ``gap`` times the mean
      axial velocity of the fluid particles (plasma, inner fluid, membrane) inside the
      region (m² s⁻¹); a mean over particles, so a particle deficit does not bias it.

    The discharge hematocrit is ``<rbc_flux> / <total_flux>`` over a window.  ``xm``,
    ``ym``: (ring, node) unwrapped membrane coordinates; ``u_rbc``: (ring,) velocities;
    ``clip = False`` takes each ring's whole area (the periodic box is one region);
    ``areas``: those whole areas (m², either sign) when the caller has them
    (:func:`rbc_measures`), else computed here.
    """
    length = x_hi - x_lo
    nr = xm.shape[0]
    whole = np.abs(np.asarray(areas, float)) if areas is not None else \
        np.array([abs(polygon_area(xm[r], ym[r])) for r in range(nr)])
    if clip:
        inside = (xm.min(axis=1) >= x_lo) & (xm.max(axis=1) <= x_hi) if nr else np.zeros(0, bool)
        areas = np.array([whole[r] if inside[r] else clipped_area(xm[r], ym[r], x_lo, x_hi) for r in range(nr)])
    else:
        areas = whole
    fl = _fluid(s) & (s.x >= x_lo) & (s.x <= x_hi)
    if not fl.any():
        raise ValueError(f"hematocrit: no fluid particle in x = {x_lo:g} ... {x_hi:g} m")
    total = gap * float(s.u[fl].mean())
    rbc_flux = float(np.dot(areas, np.asarray(u_rbc, float))) / length if areas.size else 0.0
    return float(areas.sum()), rbc_flux, total


def ratio_of_means(num: np.ndarray, den: np.ndarray) -> tuple[float, float]:
    """(mean(num) / mean(den), its standard error): the ratio estimator of two correlated
    series, its error by the delta method with block averaging (:func:`block_sem` of
    ``num - R den``, over ``mean(den)``)."""
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    ok = np.isfinite(num) & np.isfinite(den)
    num, den = num[ok], den[ok]
    if not num.size or not den.mean() != 0:
        return float("nan"), float("nan")
    r = float(num.mean() / den.mean())
    return r, block_sem(num - r * den) / abs(float(den.mean()))


__all__ += ["clipped_area", "hematocrit_record", "ratio_of_means"]
