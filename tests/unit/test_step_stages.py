"""The stages of ``Simulation.step`` (hctsweep.scheme.timestep, predictor, projection, shifting,
guards), one function at a time (their order in the step and
the hooks: tests/integration/test_step_hooks.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hctsweep import state
from hctsweep.scheme import guards
from hctsweep.mps import neighbors
from hctsweep.linalg import pressure, viscosity
from hctsweep.config import load_config
from hctsweep.errors import SimulationError
from hctsweep.scheme.predictor import advect, flow_rate_correction, wrap_x
from hctsweep.scheme.projection import cap_displacement
from hctsweep.scheme.shifting import MAX_SHIFT, carry_to_shifted, shift_displacement
from hctsweep.state import PLASMA, WALL, State
from hctsweep.scheme.timestep import courant_speed, dt_candidates, select_dt

# ----------------------------------------------------------------------- kinds
def test_particle_kinds_are_defined_once_in_state():
    assert pressure.FLUID_KINDS is state.FLUID_KINDS and pressure.DUMMY is state.DUMMY
    assert pressure.WALL is state.WALL
    assert viscosity.WALL_KINDS is state.WALL_KINDS == (state.WALL, state.DUMMY)
    assert state.FLUID_KINDS == (state.PLASMA, state.INNER, state.MEMBRANE)


# ------------------------------------------------------------------ time step
def test_time_step_takes_the_smallest_limit_and_names_it():
    num = load_config().numerics
    d0, umax = 0.5e-6, 0.02
    cands = dt_candidates(umax, d0, num, 1e-6)
    assert cands["cfl"] == num.cfl * d0 / umax and cands["dt_max"] == num.dt_max
    assert ("viscous" in cands) == (num.viscosity == "explicit")
    dt, limit = select_dt(dict(cands, springs=1e-9), 1e-12, umax, "here")
    assert (dt, limit) == (1e-9, "springs")
    assert select_dt({"a": 2.0, "b": 2.0}, 0.0, 1.0, "here") == (2.0, "a")  # the first on a tie
    with pytest.raises(SimulationError, match="here: time step collapsed.*springs"):
        select_dt({"cfl": 1.0, "springs": 1e-13}, 1e-10, umax, "here")


def test_courant_speed_is_the_fluid_maximum_and_never_below_the_inlet_velocity():
    u, v = np.array([3.0, 0.0, 9.0]), np.array([4.0, 1.0, 0.0])
    fluid = np.array([True, True, False])
    assert courant_speed(u, v, fluid, 1.0) == 5.0
    assert courant_speed(u, v, fluid, 7.0) == 7.0
    assert courant_speed(u, v, np.zeros(3, bool), 0.5) == 0.5


def test_explicit_viscosity_adds_the_viscous_limit():
    num = load_config(overrides=["numerics.viscosity=explicit"]).numerics
    cands = dt_candidates(0.01, 0.5e-6, num, 1e-6)
    assert cands["viscous"] == viscosity.explicit_viscous_dt_limit(1e-6, 0.5e-6, num.visc_safety)


# ------------------------------------------------------------------ predictor
def test_flow_rate_correction_sets_the_mean_velocity():
    rng = np.random.default_rng(1)
    us = rng.normal(1.0, 0.1, 50)
    mobile = np.arange(50) % 3 != 0
    before = us.copy()
    dg = flow_rate_correction(us, mobile, 1.5, 1e-3)
    assert us[mobile].mean() == pytest.approx(1.5, rel=1e-13)
    assert np.array_equal(us[~mobile], before[~mobile])
    assert dg == pytest.approx((1.5 - before[mobile].mean()) / 1e-3)


def test_advect_moves_the_given_particles_and_wraps_the_period():
    class Geo:
        periodic, x_min, x_max = True, 0.0, 1.0

    x, y = np.array([0.95, 0.5, 0.2]), np.zeros(3)
    u, v = np.array([1.0, 1.0, 1.0]), np.array([0.0, 2.0, 0.0])
    move = np.array([True, True, False])
    xs, ys = advect(x, y, u, v, 0.1, move, Geo)
    assert xs == pytest.approx([0.05, 0.6, 0.2]) and ys == pytest.approx([0.0, 0.2, 0.0])
    assert x[0] == 0.95  # (new arrays)
    assert wrap_x(np.array([-0.25, 1.25]), Geo) == pytest.approx([0.75, 0.25])


# ------------------------------------------------------------------ projection
def test_cap_displacement_scales_the_whole_field():
    cu, cv = np.array([3.0, 0.3, 100.0]), np.array([4.0, 0.4, 0.0])
    mobile = np.array([True, True, False])  # (the third is not moved: not counted)
    assert cap_displacement(cu, cv, 0.1, 0.25, mobile)  # largest move 0.5 -> 0.25
    assert cu == pytest.approx([1.5, 0.15, 50.0]) and cv == pytest.approx([2.0, 0.2, 0.0])
    assert not cap_displacement(cu, cv, 0.1, 0.25, mobile)  # (now within the cap)
    assert not cap_displacement(cu, cv, 10.0, 0.0, mobile)  # cap 0: no limit
    assert cu[0] == 1.5


# ------------------------------------------------------------------- shifting
def _lattice(n=12, d0=1.0):
    gx, gy = np.meshgrid(np.arange(n) * d0, np.arange(n) * d0)
    return gx.ravel().astype(float), gy.ravel().astype(float)


def test_shift_leaves_a_perfect_lattice_and_separates_a_close_pair():
    x, y = _lattice()
    re = 2.1
    nl = neighbors.build(x, y, re)
    n0 = float(np.max(np.bincount(np.repeat(np.arange(x.size), np.diff(nl.ptr)), weights=re / nl.r - 1.0)))
    inner = (x > 3) & (x < 8) & (y > 3) & (y < 8)
    sx, sy = shift_displacement(nl, inner, 0.1, 1.0, 1.0, re, n0)
    assert np.abs(sx).max() < 1e-12 and np.abs(sy).max() < 1e-12
    assert not sx[~inner].any() and not sy[~inner].any()
    i = int(np.flatnonzero((x == 5) & (y == 5))[0])
    x2 = x.copy()
    x2[i] += 0.4  # towards its neighbour at x = 6
    nl2 = neighbors.build(x2, y, re)
    sx, sy = shift_displacement(nl2, inner, 0.1, 1.0, 1.0, re, n0)
    assert sx[i] < 0.0 and abs(sy[i]) < 1e-12  # pushed back
    sx, _ = shift_displacement(nl2, inner, 1e3, 1.0, 1.0, re, n0)
    assert np.abs(sx).max() == pytest.approx(MAX_SHIFT)  # capped


def test_shift_carries_linear_fields_exactly():
    # the renormalised gradient is exact for linear fields, so u(r + dr) = u + grad u . dr
    x, y = _lattice()
    nl = neighbors.build(x, y, 2.1)
    un, vn = 2.0 * x - y, 0.5 * y
    p = np.zeros(x.size)
    gpx, gpy = np.full(x.size, 3.0), np.zeros(x.size)
    rng = np.random.default_rng(0)
    sx, sy = rng.uniform(-0.1, 0.1, x.size), rng.uniform(-0.1, 0.1, x.size)
    inner = (x > 2) & (x < 9) & (y > 2) & (y < 9)
    u2, v2 = carry_to_shifted(nl, un, vn, p, gpx, gpy, sx, sy, 10.0, 2.1, 1.0, np.ones(x.size, bool))
    assert u2[inner] == pytest.approx((2.0 * (x + sx) - (y + sy))[inner], abs=1e-12)
    assert v2[inner] == pytest.approx((0.5 * (y + sy))[inner], abs=1e-12)
    assert p == pytest.approx(10.0 * 3.0 * sx)  # p += rho grad p / rho . dr


# --------------------------------------------------------------------- guards
def test_guards_name_the_step_the_check_and_the_particle():
    n = 4
    st = State.from_arrays(np.arange(n, dtype=float), np.full(n, 1.0), np.array([PLASMA] * 3 + [WALL], np.int8))
    st.step, st.t = 7, 1e-3
    guards.check_finite(st)
    guards.check_cfl(st, 1.0, 0.5, 1.0)
    guards.check_walls(st, 1.0, 2.0)
    st.u[3] = 10.0  # (a wall: not checked)
    guards.check_cfl(st, 1.0, 0.5, 1.0)
    st.u[1] = 1.0
    with pytest.raises(SimulationError, match=r"step 7, t = 0.001 s: CFL exceeded, particle 1 moved 1.00 d0"):
        guards.check_cfl(st, 1.0, 0.5, 1.0)
    st.y[2] = 5.0
    with pytest.raises(SimulationError, match="fluid particle 2 crossed a wall"):
        guards.check_walls(st, 1.0, 2.0)
    st.p[0] = np.nan
    with pytest.raises(SimulationError, match="non-finite p at particle 0"):
        guards.check_finite(st)
    us = np.zeros(n)
    us[1] = np.inf
    with pytest.raises(SimulationError, match="non-finite predicted velocity at particle 1"):
        guards.check_predicted(st, us, np.zeros(n), st.fluid)
