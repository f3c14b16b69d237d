"""Stability stress map on small cases: each divergence is caught by a named guard, nothing
hangs, refused geometries are refused; random arrangements and jitter build valid scenes."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from hctsweep.config import load_config
from hctsweep.errors import SimulationError
from hctsweep.scenes.rbc import inside_polygon, periodic_rbc_channel
from hctsweep.state import INNER, MEMBRANE, PLASMA
from hctsweep.analysis.stress import run_stress

from conftest import run_cli

COARSE = {"geometry.spacing": 5.0e-7, "membrane.n_particles": 38, "membrane.rest_length": 5.0e-7,
          "membrane.k_l": 1.0e-7, "membrane.k_b": 2.5e-10}
SPEC = dict(window=0.03, hct=0.49, base=COARSE, wall_limit=60, axes={
    "cfl": {"key": "numerics.cfl", "values": [0.2, 1.0], "extra": {"numerics.dt_max": 1.0e-4}},
    "guard_strain": {"key": "numerics.guard_strain", "values": [1.0e-4]},
    "k_l": {"key": "membrane.k_l", "factors": [0.01, 1]},
    "hct": {"values": [0.49, "max", 0.9], "extra": {"geometry.rbc_pitches": 2}},
    "jitter": {"key": "geometry.jitter", "values": [0.3]},
    "arrangement": {"key": "geometry.seed", "values": [1], "hct": 0.15,
                    "extra": {"geometry.rbc_arrangement": "random", "geometry.rbc_pitches": 2}},
})


@pytest.fixture(scope="module")
def stress():
    return run_stress(SPEC, load_config())


def _case(ds, axis, label):
    i = [k for k in range(ds.sizes["case"]) if ds.axis.values[k] == axis and ds.label.values[k] == label]
    assert len(i) == 1
    return {v: ds[v].values[i[0]] for v in ("status", "guard", "t_fail", "message", "steps", "hct")}


@pytest.mark.slow
def test_stress_cases_end_stable_diverged_or_refused(stress):
    ds = stress
    assert _case(ds, "cfl", "0.2")["status"] == "stable"
    c = _case(ds, "cfl", "1")  # the displacement guard (0.5 d0 per step) below the CFL number: refused
    assert c["status"] == "refused" and c["guard"] == "config" and "numerics.guard_cfl" in c["message"]
    c = _case(ds, "guard_strain", "0.0001")  # a guard far inside the flow's strains stops the first steps
    assert c["status"] == "diverged" and c["guard"] == "strain" and "membrane strain" in c["message"]
    assert 0 < c["t_fail"] < 0.03
    assert _case(ds, "k_l", "x0.01")["status"] in ("stable", "diverged")
    assert _case(ds, "k_l", "x1")["status"] == "stable"
    m = _case(ds, "hct", "max")
    assert m["status"] == "stable" and 0.6 < m["hct"] < 0.7  # the densest single-file packing runs
    r = _case(ds, "hct", "0.9")
    assert r["status"] == "refused" and "largest Hct" in r["message"]
    assert _case(ds, "arrangement", "1")["status"] == "stable"
    # a 0.3 d0 jitter once made the initial-pressure defect correction diverge (4e8 Pa, then a
    # NaN velocity reported as a number-density collapse); it now keeps its best pass
    assert _case(ds, "jitter", "0.3")["status"] == "stable"
    assert not (ds.status == "unguarded").any()  # every failure was caught by a guard


@pytest.mark.slow
def test_stress_cli_writes_dataset_and_map(tmp_path):
    import yaml

    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump(dict(SPEC, axes={"cfl": SPEC["axes"]["cfl"]})))
    out = tmp_path / "s.nc"
    proc = run_cli("stress", "--spec", spec, "--out", out, "--figure", tmp_path / "m.png", "--csv",
                   tmp_path / "s.csv", check=True)
    assert "refused" in proc.stdout and "stable" in proc.stdout
    with xr.open_dataset(out) as ds:
        assert ds.sizes["case"] == 2
    assert (tmp_path / "m.png").stat().st_size > 5000


def test_time_step_collapse_guard():
    from hctsweep.driver.run import SCENES

    cfg = load_config(overrides=[f"{k}={v}" for k, v in COARSE.items()] + ["numerics.guard_dt_min=1e-4"])
    sim, _ = SCENES["periodic"].build(cfg, 0.49, None)
    with pytest.raises(SimulationError, match="time step collapsed"):
        sim.choose_dt()


@pytest.mark.parametrize("seed", [1, 2])
def test_random_arrangement_and_jitter_build_valid_scenes(seed):
    cfg = load_config(overrides=[f"{k}={v}" for k, v in COARSE.items()] +
                      ["geometry.rbc_arrangement=random", "geometry.jitter=0.2", f"geometry.seed={seed}"])
    st, geo, info = periodic_rbc_channel(cfg, 0.15, n_pitch=3)
    ref, _, _ = periodic_rbc_channel(load_config(overrides=[f"{k}={v}" for k, v in COARSE.items()]), 0.15, n_pitch=3)
    assert st.rings.n_rings == 3
    period = geo.x_max - geo.x_min
    mem = st.kind == MEMBRANE
    # inside the plates by one spacing, and not single-file (rotated or off-centre)
    assert st.y[mem].min() >= 0.99 * geo.d0 and st.y[mem].max() <= geo.gap - 0.99 * geo.d0
    assert not np.allclose(st.y[mem], ref.y[mem])
    # every inner particle is inside its own membrane, no plasma particle inside any
    for r in range(3):
        idx = st.rings.idx[st.rings.ptr[r]:st.rings.ptr[r + 1]]
        xc = st.x[idx][0]
        xm = xc + ((st.x[idx] - xc + 0.5 * period) % period - 0.5 * period)
        for kind, want in ((INNER, True), (PLASMA, False)):
            sel = (st.kind == kind) & ((st.rbc == r) if kind == INNER else True)
            px = xc + ((st.x[sel] - xc + 0.5 * period) % period - 0.5 * period)
            ins = inside_polygon(px, st.y[sel], xm, st.y[idx])
            assert ins.all() if want else not ins.any()
