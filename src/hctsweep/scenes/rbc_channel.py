"""The paper's channel with RBCs (scene ``channel``): one RBC entering every d_RBC/u0 near
x = 0, RBCs leaving turned into plasma at 5L/6 (paper Sec. 2.2, Fig. 3); the fluid recirculates.

Builder (:func:`rbc_channel`): the periodic plasma channel of length L of
:func:`hctsweep.scenes.channel.periodic_channel` (developed Poiseuille flow), driven at the flow
rate u0 D like the periodic box, with RBCs carved in (:func:`hctsweep.scenes.rbc.carve_rbcs`)
on the centre line, long axis across the flow, at the pitch d_RBC = s0/(D H_D) from the
insertion point ``x_in`` (the RBC's upstream edge 2 d0 inside x = 0) on, as far as they fit
before the removal line.  Every inner particle gets the rest shape's pressure jump on top of
the channel pressure (:func:`hctsweep.scenes.rbc.pressure_jump`, ~4 Pa at the paper's
constants), so that the relaxed RBCs start in equilibrium.

The fluid that leaves at x = L enters at x = 0: the plasma between the removal line and the
next insertion carries no RBC, and the channel has no inflow or outflow boundary.  (The paper's
open inflow/outflow boundaries were built first; they lost 3-10 % of the fluid particles in
the start-up and left the RBC-laden fluid under-dense, which inflated Δp: docs/decisions.md#channel-fluid.)
The RBC flux is the paper's (RBC area s0 every d_RBC/u0, so H_D = s0/(D d_RBC)); the run
measures H_D, H_T and every metric over the middle part [L/3, 2L/3].

During the run the RBCs enter and leave through :class:`hctsweep.scheme.rbc_flow.RBCFlow`.

Units: SI.
"""

from __future__ import annotations

import logging


from ..config import Config, ConfigError
from ..errors import UserError
from ..physics.membrane import polygon_area
from ..state import INNER, MEMBRANE, PLASMA
from .channel import periodic_channel
from .rbc import RBCScene, carve_rbcs, pressure_jump, scene_shape
from ..scheme.rbc_flow import RBCFlow

log = logging.getLogger(__name__)

__all__ = ["RBCFlow", "rbc_channel", "REMOVAL_LINE"]  # (RBCFlow re-exported from hctsweep.scheme.rbc_flow)

#: an RBC is turned into plasma when its foremost membrane particle passes REMOVAL_LINE * L:
#: the middle of the last third, past the middle part, so that the converted fluid has L/6
#: (1.7 D) to even out before it comes round to the insertion point
REMOVAL_LINE = 5.0 / 6.0


def rbc_channel(cfg: Config, hct: float, *, shape_path=None, shape=None):
    """The channel with RBCs at pitch d_RBC, its fluid recirculating (module docstring).

    Returns (state, geometry, RBCScene, RBCFlow).
    """
    g = cfg.geometry
    D, L = g.gap, g.length
    d_rbc, xs, ys, h0 = scene_shape(cfg, hct, shape, shape_path)
    st, geo = periodic_channel(cfg, L, initial="poiseuille")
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
