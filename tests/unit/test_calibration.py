"""The calibration's proposer, bookkeeping and overlay (hctsweep.analysis.calibration),
on cheap synthetic objectives with known optima."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from conftest import run_cli
from hctsweep.analysis import calibration as cal
from hctsweep.config import config_from_dict, load_config, with_values

H = np.array([0.10, 0.20, 0.30, 0.40, 0.49])
A = np.array([0.08, 0.15, 0.19, 0.20, 0.20])  # error at the start (inner viscosity ratio 1)
B = np.array([0.10, 0.25, 0.32, 0.38, 0.40])  # its slope in log10 of the ratio
KB0 = 5e-10


def synthetic(stage, rnd, values, eps_slope=0.0, eps_ratio0=0.66, noise=0.0):
    """Errors quadratic in z = log10(ratio), Hct-dependent in log10(k_b/KB0); the search
    stage is offset by 0.01 (a coarser resolution's bias).  ``noise``: the ε̄_M ratio
    scatters by about that much from point to point (a fixed function of z), and each ε̄_M
    carries a SEM that gives the ratio that standard error."""
    z = np.log10(values["fluid.inner_viscosity_ratio"])
    zb = np.log10(values.get("membrane.k_b", KB0) / KB0)
    err = A + B * z + 0.05 * z**2 + 0.1 * zb * (H - 0.3) + (0.01 if stage == "search" else 0.0)
    pries = np.full(H.size, 1.2)
    ratio = eps_ratio0 + eps_slope * zb + noise * np.sin(997.0 * z)
    eps = np.array([0.20, 0.19, 0.18, 0.16, 0.20 * ratio])
    sem = np.full(H.size, 0.20 * noise / np.sqrt(2.0) / max(ratio, 1e-3)) if noise else None
    return cal.Evaluation(stage, rnd, dict(values), H, H, (1 + err) * pries, np.zeros(H.size), pries, eps, 1.0,
                          eps_sem=sem)


def calibrate(spec, evaluate, start):
    """The workflow's loop, in memory: every stage's rounds until it is done."""
    evals, records = [], []
    for stage in cal.stage_names(spec):
        r = 0
        while True:
            rec = cal.propose(spec, stage, r, [e for e in evals if e.stage == stage], start)
            records.append(rec)
            if rec["done"]:
                break
            evals += [evaluate(stage, r, v) for v in rec["points"]]
            r += 1
        start = cal.best_evaluation([e for e in evals if e.stage == stage], spec).values
    return evals, records


def test_proposer_finds_the_minimax_of_a_synthetic_objective():
    spec = config_from_dict({"calibration": {"finish_rounds": 4}}).calibration
    evals, records = calibrate(spec, synthetic, {"fluid.inner_viscosity_ratio": 1.0})
    z = np.linspace(np.log10(0.2), 1.0, 200_001)
    obj = np.max(np.abs(A[:, None] + B[:, None] * z + 0.05 * z**2), axis=0)
    best = cal.best_evaluation([e for e in evals if e.stage == "finish"], spec)
    assert abs(np.log10(best.values["fluid.inner_viscosity_ratio"]) - z[obj.argmin()]) < 2 * spec.tol
    assert best.objective < obj.min() * 1.02
    assert len(evals) <= 14, len(evals)
    assert all(r["done"] for r in records if not r["points"])
    # deterministic: the same evaluations give the same proposal
    again = cal.propose(spec, "finish", 1, [e for e in evals if e.stage == "finish" and e.round == 0],
                        records[-1]["start"])
    first = next(r for r in records if r["stage"] == "finish" and r["round"] == 1)
    assert again["points"] == first["points"]


def test_two_parameters_meet_the_constraint():
    spec = config_from_dict({"calibration": {"parameters": {"fluid.inner_viscosity_ratio": [0.2, 10.0],
                                                            "membrane.k_b": [5e-11, 5e-9]},
                                             "finish_rounds": 4}}).calibration

    def evaluate(stage, rnd, v):  # the ε̄_M ratio 0.76 at the start: k_b must fall to meet 0.68
        return synthetic(stage, rnd, v, eps_slope=0.2, eps_ratio0=0.76)

    evals, _ = calibrate(spec, evaluate, {"fluid.inner_viscosity_ratio": 1.0, "membrane.k_b": KB0})
    best = cal.best_evaluation([e for e in evals if e.stage == "finish"], spec)
    assert best.feasible(spec), best.eps_ratio
    # the constrained optimum on a fine grid
    z, zb = np.meshgrid(np.linspace(np.log10(0.2), 1, 801), np.linspace(-1, 1, 801), indexing="ij")
    err = A[:, None, None] + B[:, None, None] * z + 0.05 * z**2 + 0.1 * zb * (H[:, None, None] - 0.3)
    obj = np.max(np.abs(err), axis=0)
    ratio = 0.76 + 0.2 * zb
    obj[np.abs(ratio - 0.63) > 0.05] = np.inf
    assert best.objective < obj.min() + 0.005, (best.objective, obj.min())


def test_a_ratio_the_parameters_cannot_move_does_not_steer_the_fit():
    """The ε̄_M ratio 0.70 ± its noise everywhere (outside 0.63 ± 0.05, as measured at the
    paper's resolution for the inner viscosity): the fit goes to the objective's minimax,
    not to wherever the noise puts the ratio nearest the band, and says why."""
    spec = config_from_dict({"calibration": {"finish_rounds": 4}}).calibration

    def evaluate(stage, rnd, v):
        return synthetic(stage, rnd, v, eps_ratio0=0.70, noise=0.01)

    evals, records = calibrate(spec, evaluate, {"fluid.inner_viscosity_ratio": 1.0})
    final = [e for e in evals if e.stage == "finish"]
    assert not cal.ratio_trend(final, ["fluid.inner_viscosity_ratio"])
    best = cal.best_evaluation(final, spec)
    assert not cal.constraint_met(best, final, spec)
    z = np.linspace(np.log10(0.2), 1.0, 200_001)
    obj = np.max(np.abs(A[:, None] + B[:, None] * z + 0.05 * z**2), axis=0)
    assert abs(np.log10(best.values["fluid.inner_viscosity_ratio"]) - z[obj.argmin()]) < 2 * spec.tol
    assert best.objective == min(e.objective for e in final)
    lines = cal.summary_lines(best, evals, spec, records)
    assert "cannot meet the ratio constraint" in lines[-1] and "NOT met" in lines[2]
    # a point whose scatter alone brings it inside the band is not preferred for it
    lucky = synthetic("finish", 9, {"fluid.inner_viscosity_ratio": 0.9}, eps_ratio0=0.70, noise=0.01)
    lucky = cal.dataclasses.replace(lucky, eps=lucky.eps * np.array([1, 1, 1, 1, 0.675 / lucky.eps_ratio]))
    assert lucky.feasible(spec) and not cal.constraint_met(lucky, final + [lucky], spec)
    assert cal.best_evaluation(final + [lucky], spec) is best
    # the same scatter around a mean inside the band: met, judged on the mean
    inside = [cal.dataclasses.replace(e, eps=e.eps * np.array([1, 1, 1, 1, 0.66 / 0.70])) for e in final]
    b = cal.best_evaluation(inside, spec)
    assert cal.constraint_met(b, inside, spec) and b.objective == min(e.objective for e in inside)


def test_the_ratio_counts_when_it_moves_beyond_its_errors():
    keys = ["fluid.inner_viscosity_ratio", "membrane.k_b"]
    pts = [{"fluid.inner_viscosity_ratio": 1.0, "membrane.k_b": kb} for kb in (2e-10, 5e-10, 1e-9)]
    flat = [synthetic("finish", 0, v, eps_ratio0=0.7, noise=0.01) for v in pts]
    steep = [synthetic("finish", 0, v, eps_ratio0=0.7, eps_slope=0.2, noise=0.01) for v in pts]
    assert not cal.ratio_trend(flat, keys) and cal.ratio_trend(steep, keys)
    assert cal.ratio_trend(flat[:2], keys)  # too few points to tell: taken as it is fitted
    # the search stage's coarse particles do not resolve the ratio: only ε̄_M > 0 counts there
    spec = config_from_dict({}).calibration
    far = synthetic("search", 0, pts[0], eps_ratio0=0.9)
    assert far.violation(spec) == 0.0 and synthetic("finish", 0, pts[0], eps_ratio0=0.9).violation(spec) > 0


def test_a_ratio_that_moves_is_judged_on_the_stage_fit_not_on_a_run_scatter():
    """k_b moves the ε̄_M ratio (0.72 + 0.2 log10(k_b/5e-10)): a point whose run's scatter
    alone puts its ratio inside the band is judged on the fit there, outside it; a point
    where the fit lies inside the band meets the constraint."""
    spec = config_from_dict({"calibration": {"parameters": {"fluid.inner_viscosity_ratio": [0.2, 10.0],
                                                            "membrane.k_b": [5e-11, 5e-9]}}}).calibration
    pts = [{"fluid.inner_viscosity_ratio": ivr, "membrane.k_b": kb} for ivr in (1.0, 0.8) for kb in (2e-10, 5e-10, 1e-9)]
    evals = [synthetic("finish", 0, v, eps_ratio0=0.72, eps_slope=0.2, noise=0.01) for v in pts]
    lucky = synthetic("finish", 1, {"fluid.inner_viscosity_ratio": 0.9, "membrane.k_b": 5e-10}, eps_ratio0=0.72,
                      eps_slope=0.2, noise=0.01)
    lucky = cal.dataclasses.replace(lucky, eps=lucky.eps * np.array([1, 1, 1, 1, 0.675 / lucky.eps_ratio]))
    evals.append(lucky)
    assert cal.ratio_trend(evals, [k for k, _ in spec.parameters])
    assert lucky.feasible(spec) and cal.fitted_ratio(lucky, evals, spec) > 0.69
    assert not cal.constraint_met(lucky, evals, spec)
    low = evals[0]  # k_b 2e-10: the fit ~0.64
    assert abs(cal.fitted_ratio(low, evals, spec) - 0.64) < 0.02 and cal.constraint_met(low, evals, spec)
    assert cal.best_evaluation(evals, spec).values["membrane.k_b"] == 2e-10  # (either inner viscosity)
    lines = cal.summary_lines(low, evals, spec, [{"stage": "finish", "round": 1, "done": True, "reason": "test"}])
    assert "judged on the finish stage's fit" in lines[2] and ": met)" in lines[2]
    assert "weighted linear fit" in lines[-1]


def test_start_outside_the_bounds_is_refused():
    spec = config_from_dict({"calibration": {"parameters": {"fluid.inner_viscosity_ratio": [2.0, 10.0]}}}).calibration
    with pytest.raises(cal.UserError, match="outside the bounds"):
        cal.propose(spec, "search", 0, [], {"fluid.inner_viscosity_ratio": 1.0})


def test_point_labels_and_the_search_resolution():
    keys = ["fluid.inner_viscosity_ratio", "membrane.k_b"]
    v = {"fluid.inner_viscosity_ratio": 0.5012, "membrane.k_b": 2.506e-10}
    assert cal.point_label(v) == "inner_viscosity_ratio=0.5012,k_b=2.506e-10"
    assert cal.parse_point_label(cal.point_label(v), keys) == v
    with pytest.raises(cal.UserError):
        cal.parse_point_label("k_b=1e-10", keys)
    # the search stage: the quick config's continuum-equivalent membrane at 0.5 um, with the
    # point's k_b rescaled the same way
    spec = config_from_dict({"calibration": {"coarse_spacing": 5e-7}}).calibration
    cfg = cal.stage_config({}, "search", v, spec)
    assert cfg["geometry"]["spacing"] == 5e-7 and cfg["membrane"]["n_particles"] == 38
    assert cfg["membrane"]["k_l"] == pytest.approx(1e-7) and cfg["membrane"]["k_b"] == pytest.approx(2.506e-10 / 2)
    assert cfg["fluid"]["inner_viscosity_ratio"] == 0.5012
    assert cal.stage_config({}, "finish", v, spec)["membrane"]["k_b"] == 2.506e-10


def test_nearest_point_scales_each_parameter_by_its_bounds():
    spec = config_from_dict({"calibration": {"parameters": {"fluid.inner_viscosity_ratio": [0.2, 10.0],
                                                            "membrane.k_b": [5e-11, 5e-9]}}}).calibration
    a = {"fluid.inner_viscosity_ratio": 0.3, "membrane.k_b": 5e-10}
    b = {"fluid.inner_viscosity_ratio": 0.2, "membrane.k_b": 4e-10}
    assert cal.nearest_point({"fluid.inner_viscosity_ratio": 0.21, "membrane.k_b": 4.2e-10}, [a, b], spec) == b
    assert cal.nearest_point({"fluid.inner_viscosity_ratio": 0.3, "membrane.k_b": 4.9e-10}, [a, b], spec) == a
    assert cal.nearest_point(a, [], spec) is None
    # equal distances: the first
    assert cal.nearest_point(a, [dict(b), dict(b)], spec) == b


def test_a_point_starts_its_search_from_the_nearest_earlier_point():
    ivr = "fluid.inner_viscosity_ratio"
    pts = {r: [{ivr: v} for v in vals] for r, vals in enumerate([(1.0, 0.5), (0.3,), (0.25,)])}
    records = {("search", r): {"points": p, "done": r == 2} for r, p in pts.items()}
    records[("finish", 0)] = {"points": [{ivr: 0.25}, {ivr: 0.2}], "done": False}
    records[("finish", 1)] = {"points": [{ivr: 0.21}], "done": True}

    def record(stage, r):
        return records[(stage, r)]

    with_search = config_from_dict({"calibration": {"coarse_spacing": 3.5e-7}}).calibration
    finish_only = config_from_dict({"calibration": {"coarse_spacing": 0.0}}).calibration
    assert cal.search_start_point("search", "inner_viscosity_ratio=1", record, with_search) is None
    assert cal.search_start_point("search", "inner_viscosity_ratio=0.25", record, with_search) == ("search", {ivr: 0.3})
    # the finish's first round: from the search stage's points; later rounds: from its own
    assert cal.search_start_point("finish", "inner_viscosity_ratio=0.2", record, with_search) == ("search", {ivr: 0.25})
    assert cal.search_start_point("finish", "inner_viscosity_ratio=0.21", record, with_search) == ("finish", {ivr: 0.2})
    assert cal.search_start_point("finish", "inner_viscosity_ratio=0.2", record, finish_only) is None
    assert cal.search_start_point("finish", "inner_viscosity_ratio=0.7", record, with_search) is None


def test_a_round_proposed_again_ignores_the_later_stale_records(tmp_path):
    # (the workflow reruns a round's proposal when its config changed, e.g. more rounds
    # allowed: it removes that round's record, and the later ones are about to be rewritten)
    (tmp_path / "round1.json").write_text("{}")
    assert cal.round_files(tmp_path, upto=0) == [] and cal.round_files(tmp_path, upto=1) == []
    with pytest.raises(cal.UserError, match="not consecutive"):
        cal.round_files(tmp_path)


def test_overlay_round_trips_through_the_config_loader(tmp_path):
    values = {"fluid.inner_viscosity_ratio": 0.4321, "membrane.k_b": 3.3e-10}
    path = tmp_path / "calibrated.yaml"
    cal.write_overlay(path, values, ["made by: a test", "objective 0.01"])
    text = path.read_text()
    assert text.startswith("# made by: a test\n# objective 0.01\n")
    cfg = load_config(path)
    assert cfg.fluid.inner_viscosity_ratio == 0.4321 and cfg.membrane.k_b == 3.3e-10
    # as an overlay on another config (what --configfile does): only the fitted keys change
    base = {"geometry": {"spacing": 5e-7}, "fluid": {"viscosity": 1.2e-3}}
    import yaml

    merged = with_values(base, {f"{s}.{k}": v for s, sec in yaml.safe_load(text).items() for k, v in sec.items()})
    cfg = config_from_dict(merged)
    assert cfg.geometry.spacing == 5e-7 and cfg.fluid.viscosity == 1.2e-3 and cfg.fluid.inner_viscosity_ratio == 0.4321


def _write_sweep(path, e: cal.Evaluation):
    """A sweep dataset holding what the calibration reads (as `hctsweep summarize` writes it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    at = dict(units="1", long_name="x")
    xr.Dataset({"hct_discharge": ("hct", e.hd, at), "dp_ratio": ("hct", e.dp_ratio, at),
                "dp_ratio_sem": ("hct", e.dp_ratio_sem, at), "pries": ("hct", e.pries, at),
                "eps_M_mean": ("hct", e.eps, at), "wall_time": ("hct", np.full(e.hct.size, 2.0), at)},
               coords=dict(hct=("hct", e.hct, at))).to_netcdf(path)


def test_unreachable_constraint_ends_with_a_message_and_keeps_every_evaluation(tmp_path):
    """The CLI steps of the workflow on disk (propose, evaluations, report), with bounds
    that cannot reach the ε̄_M constraint: the report says so and lists every evaluation."""
    cfg = json.dumps({"calibration": {"parameters": {"fluid.inner_viscosity_ratio": [0.5, 2.0]},
                                      "coarse_spacing": 0.0, "finish_rounds": 3}})
    stage = tmp_path / "finish"
    made = 0
    for r in range(10):
        run_cli("calibrate", "propose", "--dir", tmp_path, "--stage", "finish", "--round", r, "--config-json", cfg,
                check=True)
        rec = json.loads((stage / f"round{r}.json").read_text())
        if rec["done"]:
            break
        for v in rec["points"]:  # ε̄_M ratio 0.9 everywhere
            _write_sweep(cal.eval_path(stage, v), synthetic("finish", r, v, eps_ratio0=0.9))
            made += 1
    assert rec["done"] and made >= 3
    proc = run_cli("calibrate", "report", "--dir", tmp_path, "--config-json", cfg, check=True)
    assert "cannot meet the ratio constraint" in proc.stdout and "NOT met" in proc.stdout
    ds = xr.open_dataset(tmp_path / "evaluations.nc")
    assert ds.sizes["evaluation"] == made
    assert np.all(ds.violation.values > 0) and np.allclose(ds.eps_ratio_judged.values, 0.9)
    assert len((tmp_path / "evaluations.csv").read_text().strip().splitlines()) == made + 1
    overlay = load_config(tmp_path / "calibrated.yaml")
    assert 0.5 <= overlay.fluid.inner_viscosity_ratio <= 2.0
    assert "NOT met" in (tmp_path / "calibrated.yaml").read_text()
    assert (tmp_path / "convergence.png").stat().st_size > 10_000
    # a round whose evaluations are missing is an error, not a silent skip
    (cal.eval_path(stage, rec["best"]["values"])).unlink()
    proc = run_cli("calibrate", "report", "--dir", tmp_path, "--config-json", cfg)
    assert proc.returncode == 2 and "missing" in proc.stderr


def test_read_overlay_takes_fluid_and_membrane_keys_only(tmp_path):
    good = tmp_path / "good.yaml"
    cal.write_overlay(good, {"fluid.inner_viscosity_ratio": 0.5, "membrane.k_b": 4e-10}, ["a header"])
    assert cal.read_overlay(good) == {"fluid.inner_viscosity_ratio": 0.5, "membrane.k_b": 4e-10}
    for text, match in (("geometry:\n  gap: 1.0e-5\n", "only fluid, membrane"),
                        ("fluid:\n  inner_viscosity_ratio: -1\n", "out of range"),
                        ("fluid:\n  inner_viscosity: 2\n", "unknown key")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(cal.ConfigError, match=match):
            cal.read_overlay(bad)
    with pytest.raises(cal.ConfigError, match="not found"):
        cal.read_overlay(tmp_path / "missing.yaml")


@pytest.mark.parametrize("parameters, match", [
    ({"geometry.gap": [1e-6, 2e-5]}, "with a section of fluid, membrane"),
    ({"membrane.n_particles": [10, 100]}, "not a real-valued key"),
    ({"membrane.k_q": [1.0, 2.0]}, "unknown key"),
    ({"fluid.viscosity": [2e-3, 1e-3]}, "0 < lower < upper"),
    ({"fluid.viscosity": [1e-3]}, r"expected \[lower, upper\]"),
    ({"fluid.viscosity": [1e-4, 1e-2], "fluid.density": [1e2, 1e4], "membrane.k_b": [1e-10, 1e-9]}, "at most two"),
    ({}, "one or two keys"),
])
def test_calibration_parameters_are_validated(parameters, match):
    with pytest.raises(cal.ConfigError, match=match):
        config_from_dict({"calibration": {"parameters": parameters}})
