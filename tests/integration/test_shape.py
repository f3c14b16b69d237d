"""The RBC rest shape (Appendix): paper targets, both routes to the same equilibrium, file contract."""

import numpy as np
import pytest
import xarray as xr

from hctsweep.physics import membrane as mem
from hctsweep.config import Config
from hctsweep.physics.shape import auto_dt, force_stop, relax_shape, symmetry_error

from conftest import run_cli

UM = 1e-6


@pytest.fixture(scope="module")
def minimized():
    return relax_shape(Config(), method="minimize")


def check_paper_shape(res, cfg):
    m = res.measures
    assert m["h"] == pytest.approx(8.0 * UM, abs=0.1 * UM)  # paper: h0 = 8.0 um
    assert m["w"] == pytest.approx(2.6 * UM, abs=0.1 * UM)  # paper: w0 = 2.6 um
    assert abs(m["area"] / cfg.s0 - 1) < 5e-3
    # biconcave: thinner at the centre than at the rims, i.e. concave where y = 0
    assert m["width"] - m["w"] > 0.1 * UM
    # symmetric about both axes, to well below a particle spacing
    assert m["symmetry_error"] < 0.01 * UM
    # contract: centroid at the origin, long axis along y
    assert abs(res.x.mean()) < 1e-3 * UM and abs(res.y.mean()) < 1e-3 * UM
    assert np.ptp(res.y) > 2 * np.ptp(res.x)


def test_minimize_route_reaches_paper_shape(minimized):
    check_paper_shape(minimized, Config())
    assert minimized.force_residual[-1] < force_stop(Config())


def test_symmetry_error_detects_asymmetry(minimized):
    x, y = minimized.x.copy(), minimized.y.copy()
    assert symmetry_error(x, y) < 0.01 * UM
    y[y > 3 * UM] += 0.3 * UM  # stretch one end only
    assert symmetry_error(x, y) > 0.1 * UM


@pytest.mark.slow
def test_dynamics_route_eq9_reaches_the_same_shape(minimized):
    cfg = Config()
    res = relax_shape(cfg, method="dynamics")
    check_paper_shape(res, cfg)
    # the same equilibrium: every node of one shape within 0.02 um of the other's polygon
    # (measured: ~0.005 um; the residual criterion leaves the slowest bending mode that far)
    d = mem.shape_measures(res.x, res.y)["h"] - minimized.measures["h"]
    assert abs(d) < 0.02 * UM
    pts = np.column_stack([res.x, res.y])
    ref = np.column_stack([minimized.x, minimized.y])
    dist = np.sqrt(((pts[:, None] - ref[None]) ** 2).sum(-1)).min(axis=1)
    assert dist.max() < 0.15 * UM  # nodes may slide along the contour by < l0/2
    assert abs(res.measures["w"] - minimized.measures["w"]) < 0.02 * UM
    assert res.energy[-1] == pytest.approx(minimized.energy[-1], rel=2e-3)
    assert res.energy[0] > res.energy[-1]


def test_dynamics_with_too_large_dt_fails_clearly():
    cfg = Config()
    from dataclasses import replace

    from hctsweep.errors import SimulationError

    bad = cfg.replace(shape=replace(cfg.shape, dt=3 * auto_dt(cfg), max_steps=200_000))
    with pytest.raises(SimulationError, match="diverged"):
        relax_shape(bad, method="dynamics")


@pytest.mark.slow
def test_cli_writes_contract_file(tmp_path):
    out = tmp_path / "shape" / "rbc_shape.nc"
    fig = tmp_path / "fig.png"
    proc = run_cli("shape", "--method", "minimize", "--out", out, "--figure", fig, check=True)
    assert "h0 = " in proc.stdout
    assert fig.stat().st_size > 10_000
    with xr.open_dataset(out) as ds:
        assert ds.sizes["node"] == 76
        for v in ("x", "y"):
            assert ds[v].attrs["units"] == "m" and ds[v].attrs["long_name"]
        for a in ("h0", "w0", "area", "perimeter", "config"):
            assert a in ds.attrs
        assert ds.attrs["h0"] == pytest.approx(np.ptp(ds.y.values))
        assert ds.attrs["perimeter"] == pytest.approx(18.9992e-6, rel=1e-3)
        import json

        assert json.loads(ds.attrs["config"])["membrane"]["n_particles"] == 76
    # no temporary files left behind
    assert sorted(p.name for p in out.parent.iterdir()) == ["rbc_shape.nc"]
