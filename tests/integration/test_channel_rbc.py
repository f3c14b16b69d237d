"""The paper's channel with RBCs (scene ``channel``, its fluid recirculating): builder, RBC inflow/outflow, a short run."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from hctsweep.mps import operators as mps
from hctsweep.mps import neighbors
from hctsweep.config import load_config
from hctsweep.errors import SimulationError, UserError
from hctsweep.scenes.channel import periodic_channel
from hctsweep.scenes.rbc import pressure_jump, rest_shape
from hctsweep.scenes.rbc_channel import rbc_channel
from hctsweep.state import INNER, MEMBRANE, PLASMA

from conftest import run_cli

COARSE = ["geometry.spacing=0.5e-6", "membrane.n_particles=38", "membrane.rest_length=0.5e-6",
          "membrane.k_l=1.0e-7", "membrane.k_b=2.5e-10"]


def coarse(*extra):
    return load_config(overrides=COARSE + list(extra))


@pytest.mark.parametrize("hct", [0.1, 0.49])
def test_channel_builder_places_rbcs_at_the_pitch_without_holes(hct):
    cfg = coarse()
    st, geo, info, flow = rbc_channel(cfg, hct)
    plain, _ = periodic_channel(cfg, cfg.geometry.length)
    # area carving keeps the lattice's particle count
    assert st.fluid.sum() == plain.fluid.sum()
    # RBC centroids d_RBC apart on the centre line, all inside the channel before the removal line
    xc = np.array([st.x[st.rings.idx[st.rings.ptr[r]:st.rings.ptr[r + 1]]].mean() for r in range(st.n_rbc)])
    assert np.allclose(np.diff(xc), info.d_rbc, rtol=1e-6)
    assert st.x[st.kind == MEMBRANE].min() > 0 and st.x[st.kind == MEMBRANE].max() < flow.x_out
    # as many as fit: one more pitch would put the last one past the removal line
    assert st.n_rbc == len(flow.ids) >= 1
    assert st.x[st.kind == MEMBRANE].max() + info.d_rbc >= flow.x_out - geo.d0
    # number density of the fluid away from the seam x = 0 = L (the neighbour search here is
    # not periodic).  Measured at d0 = 0.5 um: 0.91-1.20 at Hct 0.10,
    # 0.79-1.20 at Hct 0.49 (the pitch is not a whole number of spacings, so each RBC meets
    # the lattice at another phase; the low values are plasma pairs on the centre line at
    # the dimples of closely spaced RBCs); the periodic builder, one lattice phase: 0.91-1.19
    nl = neighbors.build(st.x, st.y, 2.1 * geo.d0)
    n0, _ = mps.lattice_constants(2.1)
    n = mps.number_density(nl, 2.1 * geo.d0) / n0
    inside = st.fluid & (st.x > 3 * geo.d0) & (st.x < geo.length - 3 * geo.d0)
    assert 0.75 < n[inside].min() and n[inside].max() < 1.25, (n[inside].min(), n[inside].max())
    # inner fluid starts with the rest shape's pressure jump over the plasma around it
    # (negative: the biconcave rest shape's springs pull outward, towards the circle, so the
    # inner fluid is at a lower pressure; -4.3 Pa at d0 = 0.5 um)
    jump = pressure_jump(cfg, *rest_shape(cfg))
    assert -10.0 < jump < -1.0
    r0 = st.rbc == 0
    inner = r0 & (st.kind == INNER)
    xs = st.x[inner].mean()
    plasma = (st.kind == PLASMA) & (np.abs(st.x - xs) < 3e-6)
    assert st.p[inner].mean() - st.p[plasma].mean() == pytest.approx(jump, rel=0.3, abs=0.5)


def test_channel_refuses_a_hematocrit_it_cannot_hold():
    with pytest.raises(UserError, match="largest Hct"):
        rbc_channel(coarse(), 0.8)


def _shift_ring(st, r, dx):
    part = st.rbc == r
    st.x[part] += dx


def test_rbc_flow_inserts_on_time_waits_when_blocked_and_removes_at_the_outlet():
    cfg = coarse()
    st, geo, info, flow = rbc_channel(cfg, 0.3)
    n0, ids0 = st.n_rbc, list(flow.ids)
    n_fluid = int(st.fluid.sum())
    # not yet due: nothing happens
    st.t = 0.5 * flow.interval
    assert not flow.update(cfg, st, geo)
    # due, but the first RBC still sits at the inlet: the insertion waits
    st.t = flow.interval
    assert not flow.update(cfg, st, geo) and flow.delayed == 1 and st.n_rbc == n0
    # clear the inlet (the first RBC turned into plasma, as at the outlet) and push the last
    # RBC past the removal line: it becomes plasma, and the due RBC enters with a new id
    flow._remove(st, [0], geo.d0)
    assert flow.removed == 1 and flow.ids == ids0[1:]
    last = st.n_rbc - 1
    front = st.x[st.rings.idx[st.rings.ptr[last]:]].max()
    _shift_ring(st, last, flow.x_out - front + 0.1 * geo.d0)
    assert flow.update(cfg, st, geo)
    assert flow.removed == 2 and flow.inserted == 1
    assert flow.ids[-1] == max(ids0) + 1 and ids0[-1] not in flow.ids and ids0[0] not in flow.ids
    assert st.n_rbc == n0 - 2 + 1 == len(flow.ids)
    assert set(flow.area0) == set(flow.ids)
    # rings, kinds and RBC indices agree; the fluid count changes only by the carving balance
    assert np.all(st.kind[st.rings.idx] == MEMBRANE)
    assert np.array_equal(np.unique(st.rbc[st.rbc >= 0]), np.arange(st.n_rbc))
    assert (st.kind == MEMBRANE).sum() == st.n_rbc * cfg.membrane.n_particles
    assert int(st.fluid.sum()) == n_fluid
    new = st.rings.idx[st.rings.ptr[-2]:]
    assert st.x[new].min() == pytest.approx(2 * geo.d0, abs=0.3 * geo.d0)
    assert flow.next_time == pytest.approx(2 * flow.interval)


def test_membrane_coupling_follows_an_rbc_leaving_and_one_entering_at_the_same_step():
    from hctsweep.scheme.solver import Simulation

    cfg = coarse()
    st, geo, info, flow = rbc_channel(cfg, 0.3)
    sim = Simulation(cfg, st, geo, drive="flow_rate", rbc_flow=flow)
    n0 = st.n_rbc
    flow._remove(st, [0], geo.d0)  # clear the inlet, then: one out, one in, in one update
    sim.sync_membrane()
    last = st.n_rbc - 1
    front = st.x[st.rings.idx[st.rings.ptr[last]:]].max()
    _shift_ring(st, last, flow.x_out - front + 0.1 * geo.d0)
    flow.area0[flow.ids[last]] *= 1.01  # mark the leaving RBC's reference
    st.t = flow.next_time
    assert flow.update(cfg, st, geo) and st.n_rbc == n0 - 1
    sim.sync_membrane()
    assert sim.membrane.rings is st.rings
    _, _, area, drift = sim.membrane.measures(st)
    assert np.allclose(sim.membrane.area0, flow.area_reference())
    assert np.abs(drift).max() < 1e-12  # every ring against its own reference


def test_springs_fade_out_before_the_removal_line():
    from hctsweep.config import ConfigError
    from hctsweep.scheme.solver import Simulation

    cfg = coarse("membrane.k_area=0")
    st, geo, info, flow = rbc_channel(cfg, 0.3)
    assert flow.fade == cfg.geometry.rbc_removal_fade == pytest.approx(0.5 * cfg.geometry.gap)
    sim = Simulation(cfg, st, geo, drive="flow_rate", rbc_flow=flow)
    # the first RBC's front half-way into the fade zone, the last one's just past it
    for r, depth in ((0, 0.5), (st.n_rbc - 1, 1.25)):
        front = st.x[st.rings.idx[st.rings.ptr[r]:st.rings.ptr[r + 1]]].max()
        _shift_ring(st, r, flow.x_out - depth * flow.fade - front)
    scale = flow.stiffness_scale(st)
    assert scale[0] == pytest.approx(0.5) and scale[-1] == 1.0 and np.all(scale[1:] == 1.0)
    sim.membrane.scale = None
    ax1, ay1, _ = sim.membrane.accelerations(st)
    sim.fade_springs()
    assert sim.membrane.scale is not None and sim.membrane.scale[0] == pytest.approx(0.5)
    ax, ay, _ = sim.membrane.accelerations(st)
    first = st.rbc == 0
    assert np.abs(ax1[first]).max() > 0
    assert np.allclose(ax[first], 0.5 * ax1[first]) and np.allclose(ay[first], 0.5 * ay1[first])
    assert np.array_equal(ax[~first], ax1[~first]) and np.array_equal(ay[~first], ay1[~first])
    # ... and the stiffness of the coupled solve (A = I here)
    import scipy.sparse as sparse
    unk = np.arange(st.n)
    r0 = np.zeros(st.n)
    bands = []
    for sc in (None, sim.membrane.scale.copy()):
        sim.membrane.scale = sc
        sim.membrane.accelerations(st)
        sim.membrane.solve_coupled(sparse.identity(st.n, format="csr"), unk, r0, r0, 2e-6, r0, r0)
        bands.append(sim.membrane._band.copy())
    rows = np.zeros(bands[0].shape[0], bool)
    rows[:st.rings.ptr[1]] = True
    assert np.abs(bands[0][rows]).max() > 0
    assert np.allclose(bands[1][rows], 0.5 * bands[0][rows]) and np.array_equal(bands[1][~rows], bands[0][~rows])
    # a strain beyond the guard: ignored on the fading RBC, caught on a full one
    for r, trips in ((0, False), (1, True)):
        ring = st.rings.idx[st.rings.ptr[r]:st.rings.ptr[r + 1]]
        x0 = st.x[ring].copy()
        cx = x0.mean()
        st.x[ring] = cx + (x0 - cx) * (1.0 + 2.0 * cfg.numerics.guard_strain)
        sim.membrane.area0[r] = sim.membrane.measures(st)[2][r]  # (not the area guard)
        if trips:
            with pytest.raises(SimulationError, match="membrane strain"):
                sim.check_guards(1e-9)
        else:
            sim.check_guards(1e-9)
        st.x[ring] = x0
    # off, and out of the middle part only
    assert rbc_channel(coarse("geometry.rbc_removal_fade=0"), 0.3)[3].stiffness_scale(st) is None
    with pytest.raises(ConfigError, match="rbc_removal_fade"):
        rbc_channel(coarse("geometry.rbc_removal_fade=16e-6"), 0.3)


@pytest.mark.slow
def test_channel_run_short_window(tmp_path):
    """0.15 T0 at Hct 0.30 (coarse): RBCs enter and leave, no guard trips, and the dataset
    marks absent RBCs (NaN only there) and carries the middle-part means."""
    out = tmp_path / "ch.nc"
    run_cli("run", "channel", "--hct", "0.3", *sum((["--set", s] for s in COARSE), []),
            "--set", "analysis.window=time", "--t-end", "0.15", "--out", out, check=True)
    with xr.open_dataset(out) as ds:
        assert ds.attrs["scene"] == "channel" and ds.attrs["gradient"] == "min"
        assert ds.attrs["divergence"] == "plain"
        assert json.loads(ds.attrs["resolved_options"]) == {  # (the config's scheme, as in every scene)
            "numerics.gradient": "min", "numerics.divergence": "plain", "numerics.density_correction": "position",
            "output.align_steps": "on"}
        assert ds.attrs["rbc_inserted"] >= 1 and ds.attrs["rbc_left"] >= 1
        present = ds.rbc_present.values > 0
        assert not present.all() and present.any(axis=0).all()
        assert np.isfinite(ds.rbc_eps.values[present]).all()
        assert np.isnan(ds.rbc_eps.values[~present]).all()
        assert ds.rbc_in_middle.values[~present].sum() == 0
        assert np.isfinite(ds.eps_M.values).all() and (ds.eps_M.values[1:] > 0).all()
        assert ds.attrs["max_area_drift"] < 1e-3
        assert np.isfinite(ds.dp.values).all()
        # records on the 0.01-T0 output grid (output.align_steps = on)
        assert np.allclose(np.diff(ds.t_T0.values), 0.01, atol=1e-9)
    # the figures that read RBC records take the channel's absent RBCs
    for what in ("snapshots", "force-vectors"):
        fig = tmp_path / f"{what}.png"
        run_cli("plot", what, out, "--out", fig, check=True)
        assert fig.stat().st_size > 1000
