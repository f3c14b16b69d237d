"""Hematocrits as measured quantities: the clipped RBC area, the tube and discharge
hematocrits of a known flux field, the box-hematocrit search against model ratios (the
search end to end: tests/integration/test_hematocrit_search.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hctsweep.analysis import metrics
from hctsweep.config import load_config
from hctsweep.driver.discharge import Iterate, search
from hctsweep.errors import UserError
from hctsweep.physics.pries import tube_discharge_ratio
from hctsweep.scenes.rbc import periodic_rbc_channel
from hctsweep.state import INNER, MEMBRANE, PLASMA

QUICK = "config/quick.yaml"


# ----------------------------------------------------------------------------- areas
def test_clipped_area_of_a_square_and_a_circle():
    x = np.array([0.0, 2.0, 2.0, 0.0])
    y = np.array([0.0, 0.0, 1.0, 1.0])
    assert metrics.clipped_area(x, y, -5, 5) == pytest.approx(2.0)
    assert metrics.clipped_area(x, y, 0.5, 1.25) == pytest.approx(0.75)
    assert metrics.clipped_area(x, y, 3, 4) == 0.0
    assert metrics.clipped_area(x[::-1], y[::-1], 1.5, 9) == pytest.approx(0.5)  # either orientation
    # a regular 400-gon of radius 1 clipped at its centre line: half its area
    a = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    full = 0.5 * 400 * np.sin(2 * np.pi / 400)
    assert metrics.clipped_area(np.cos(a), np.sin(a), 0.0, 2.0) == pytest.approx(0.5 * full, rel=1e-12)
    # a segment x in [0.5, 1]: (acos(h) - h sqrt(1 - h^2)) with h = 0.5, to the polygon's accuracy
    seg = np.arccos(0.5) - 0.5 * np.sqrt(0.75)
    assert metrics.clipped_area(np.cos(a), np.sin(a), 0.5, 3.0) == pytest.approx(seg, rel=1e-3)


# ----------------------------------------------------------------------------- a known flux
@pytest.fixture(scope="module")
def box():
    cfg = load_config(QUICK)
    st, geo, info = periodic_rbc_channel(cfg, 0.3, n_pitch=2)
    return cfg, st, geo, info


def _rings(st):
    r = st.rings
    nn = int(r.ptr[1] - r.ptr[0])
    return st.x[r.idx].reshape(r.n_rings, nn), st.y[r.idx].reshape(r.n_rings, nn)


def test_hematocrits_of_a_rigidly_translating_row(box):
    # plasma at u_p, both RBCs (membrane and inner particles) at u_r: the RBC area flux is
    # H_T u_r D, the total flux D times the particle-mean velocity, so H_D = H_T u_r / u_mean
    cfg, st, geo, info = box
    st = st.copy()
    u_p, u_r = 0.8e-2, 1.3e-2
    fl = st.kind <= MEMBRANE
    st.u[:] = 0.0
    st.u[st.kind == PLASMA] = u_p
    st.u[(st.kind == INNER) | (st.kind == MEMBRANE)] = u_r
    xm, ym = _rings(st)
    u_ring = np.full(xm.shape[0], u_r)
    area, flux, total = metrics.hematocrit_record(st, xm, ym, u_ring, geo.x_min, geo.x_max, geo.gap, clip=False)
    lbox = geo.x_max - geo.x_min
    h_t = area / (geo.gap * lbox)
    assert h_t == pytest.approx(2 * info.area0 / (geo.gap * lbox), rel=1e-12)
    u_mean = st.u[fl].mean()
    assert total == pytest.approx(geo.gap * u_mean, rel=1e-12)
    assert flux / total == pytest.approx(h_t * u_r / u_mean, rel=1e-12)
    # the same with clipping over the whole box, and over the left half: one RBC's area
    assert metrics.hematocrit_record(st, xm, ym, u_ring, geo.x_min, geo.x_max, geo.gap)[0] == pytest.approx(area)
    half = metrics.hematocrit_record(st, xm, ym, u_ring, geo.x_min, geo.x_min + 0.5 * lbox, geo.gap)
    assert half[0] == pytest.approx(info.area0, rel=1e-9)


def test_ratio_of_means_and_its_error():
    rng = np.random.default_rng(3)
    den = 2.0 + 0.1 * rng.normal(size=2000)
    num = 0.3 * den + 0.01 * rng.normal(size=2000)
    r, se = metrics.ratio_of_means(num, den)
    assert r == pytest.approx(0.3, abs=4 * se)
    assert 0.3 * 0.01 / 2.0 / np.sqrt(2000) < se < 0.01 / 2.0 / np.sqrt(2000) * 3


def test_pries_1990_fahraeus_relation_at_9um():
    # H_T/H_D = H_D + (1 - H_D)(1 + 1.7 e^(-0.415 D) - 0.6 e^(-0.011 D)) at D = 9 um
    b = 1 + 1.7 * np.exp(-0.415 * 9) - 0.6 * np.exp(-0.011 * 9)
    assert tube_discharge_ratio(9.0, [0.1, 0.49]) == pytest.approx([0.1 + 0.9 * b, 0.49 + 0.51 * b], rel=1e-12)
    assert tube_discharge_ratio(9.0, 0.1) == pytest.approx(0.547, abs=1e-3)
    with pytest.raises(ValueError):
        tube_discharge_ratio(9.0, 1.0)


# ----------------------------------------------------------------------------- the search
def _model(ratio_of, calls):
    def run(box_hct):
        calls.append(box_hct)
        r = ratio_of(box_hct)
        return Iterate(box_hct=box_hct, hct_tube=box_hct, hct_discharge=box_hct * r, hct_discharge_sem=1e-4)
    return run


def test_search_meets_the_tolerance_for_a_slowly_varying_ratio():
    calls = []
    hist = search(0.49, _model(lambda h: 1.20 - 0.15 * h, calls), h_max=0.8, tol=1e-3)
    assert abs(hist[-1].hct_discharge - 0.49) <= 1e-3
    assert len(calls) == len(hist) <= 4
    assert calls[0] == 0.49  # starts from H_T = H_D


def test_search_started_from_a_related_search_needs_one_run_when_the_ratio_is_unchanged():
    ratio = lambda h: 1.20 - 0.15 * h  # noqa: E731
    first = search(0.49, _model(ratio, []), h_max=0.8, tol=1e-3)
    prior = first[-1].hct_discharge / first[-1].box_hct
    calls = []
    hist = search(0.49, _model(ratio, calls), h_max=0.8, tol=1e-3, start_ratio=prior)
    assert calls == [pytest.approx(0.49 / prior, rel=1e-12)] and len(hist) == 1
    # a start ratio from somewhat different parameters still converges, from its own first box
    calls = []
    hist = search(0.49, _model(lambda h: 1.25 - 0.15 * h, calls), h_max=0.8, tol=1e-3, start_ratio=prior)
    assert calls[0] == pytest.approx(0.49 / prior, rel=1e-12) and abs(hist[-1].hct_discharge - 0.49) <= 1e-3
    with pytest.raises(UserError, match="start ratio"):
        search(0.49, _model(ratio, []), h_max=0.8, tol=1e-3, start_ratio=2.5)


def test_start_ratio_of_reads_the_accepted_iterate_and_refuses_other_datasets():
    import json

    import xarray as xr

    from hctsweep.driver.discharge import start_ratio_of

    its = [{"box_hct": 0.49, "hct_discharge": 0.58}, {"box_hct": 0.41, "hct_discharge": 0.4903}]
    ds = xr.Dataset(attrs={"scene": "periodic", "hct_search": json.dumps(its)})
    assert start_ratio_of(ds) == pytest.approx(0.4903 / 0.41, rel=1e-12)
    with pytest.raises(UserError, match="hct_search"):
        start_ratio_of(xr.Dataset(attrs={"scene": "channel"}))


def test_search_resumes_from_finished_iterates_without_rerunning_them():
    calls = []
    ratio = lambda h: 1.20 - 0.15 * h  # noqa: E731
    first = search(0.3, _model(ratio, calls), h_max=0.8, tol=1e-4)
    again = []
    hist = search(0.3, _model(ratio, again), h_max=0.8, tol=1e-4, done=first[:-1])
    assert again == [first[-1].box_hct]
    assert [h.box_hct for h in hist] == [h.box_hct for h in first]


def test_search_refuses_an_unreachable_discharge_hematocrit_naming_the_largest():
    calls = []
    with pytest.raises(UserError, match=r"largest box hematocrit that fits, 0\.4000, it delivers H_D = 0\.4600"):
        search(0.60, _model(lambda h: 1.15, calls), h_max=0.40, tol=1e-3)
    assert calls[-1] == 0.40


def test_search_that_cannot_meet_its_tolerance_ends_with_a_clear_error():
    rng = np.random.default_rng(0)
    noisy = lambda h: 1.15 + 0.05 * rng.normal()  # noqa: E731
    with pytest.raises(UserError, match="did not come within"):
        search(0.3, _model(noisy, []), h_max=0.8, tol=1e-6, max_iterations=3)
