"""Calibration of the RBC parameters the paper does not print (``hctsweep calibrate``).

The paper determined its membrane constants and inner-fluid viscosity so that the RBCs
take parachute shapes and Δp/Δp0 follows the in-vitro formula; it prints no inner
viscosity.  This module does that fit openly (docs/calibration.md):

* **Objective**: the largest relative error max_i |Δp/Δp0(H_i) / Pries(D, H_D,i) - 1| over
  the calibration hematocrits (Pries at each run's measured discharge hematocrit).
* **Constraints**: ε̄_M(largest Hct) / ε̄_M(smallest Hct) within ``eps_ratio`` ±
  ``eps_ratio_tol`` (the paper: 0.63, "37 % smaller"), and ε̄_M > 0 at every Hct (parachutes,
  not bullets).  Their violation ``v`` is 0 when both hold.  The ratio acts at the config's
  resolution only: the search stage's coarse particles do not resolve it (measured at the
  printed constants: 0.636 at 0.35 µm against 0.703 at 0.25 µm), so there ``v`` is the
  parachute part alone.
* **Stages**: a *search* stage at ``coarse_spacing`` (the membrane rescaled
  continuum-equivalently, as the quick config does), then a *finish* stage at the config's
  own resolution started from the search's best point.
* **Proposer**: rounds of evaluations.  Round 0 of a stage evaluates the start and one step
  below it along each fitted parameter; every later round fits a response surface (per
  Hct error and each ε̄_M: linear in log10 of the parameters, quadratic once there are
  enough points; the ε̄_M ratio: below) to the stage's evaluations, minimises the surrogate
  merit ``objective + 10 v`` on a grid inside a trust region around the best evaluation, and
  proposes that point plus ``points_per_round - 1`` points between it and the best.  The
  ε̄_M ratio enters the surrogate as the stage's model of it (:func:`ratio_model`): linear
  in log10 of the parameters if the evaluations show a dependence beyond their standard
  errors (:func:`ratio_trend`), otherwise their weighted mean, so that its noise does not
  steer the search.  A stage ends when the surrogate's minimum is within ``tol`` (log10 units)
  of an evaluated point, or after its round limit.  Everything is a pure function of the
  evaluations so far, so a calibration is deterministic and resumable: each evaluation is
  its own workflow job.
* **Choice**: the best evaluation is the one that meets the constraints with the smallest
  objective, or, if none does, the one with the smallest violation.  Each point is judged
  on the stage's model of the ε̄_M ratio (:func:`fitted_ratio`), not on its own run's
  scatter: the weighted linear fit where the ratio moves with the parameters, else the
  weighted mean (then every point has the same ratio, and the parachute-shaped point with
  the smallest objective is chosen).  The surrogate takes the ratio from the same model.
  The overlay ``calibrated.yaml`` holds its values with the provenance in its header.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
import xarray as xr

from ..config import Calibration, ConfigError, config_from_dict, key_meta, value_of, with_values
from ..errors import UserError

__all__ = [
    "Evaluation", "ratio_trend", "ratio_mean", "ratio_model", "fitted_ratio", "constraint_met", "stage_names",
    "stage_config",
    "continuum_equivalent", "point_label",
    "parse_point_label", "propose", "best_evaluation", "evaluation_from_sweep", "nearest_point",
    "search_start_point",
    "load_stage", "calibration_dataset", "write_overlay", "read_overlay", "write_report",
]

PENALTY = 10.0  # weight of the constraint violation in the surrogate merit
BAND_MARGIN = 1e-3  # proposals aim this far inside the ε̄_M band, so that rounding a point to 4 digits keeps it there
SIGNIFICANCE = 4.0  # chi² drop per fitted slope for the ε̄_M ratio to count as moving with the parameters (2 σ)
FIRST_STEP = {"search": 0.3, "finish": 0.1}  # round 0's step below the start, and the smallest trust radius (log10)


# ----------------------------------------------------------------------------- stages, points
def stage_names(spec: Calibration) -> list[str]:
    """The stages of a calibration: search (coarse) then finish, or finish alone."""
    return ["search", "finish"] if spec.coarse_spacing > 0 else ["finish"]


def continuum_equivalent(data: Mapping, spacing: float) -> dict:
    """The nested config ``data`` at particle spacing ``spacing`` with the same continuum
    membrane: l0 = d0, N scaled to keep the perimeter, k_l ∝ l0 (stretch modulus k_l/l0)
    and k_b ∝ 1/l0 (bending modulus k_b l0), as config/quick.yaml does at 0.5 µm."""
    resolved = config_from_dict(data).to_dict()
    m = resolved["membrane"]
    f = spacing / m["rest_length"]
    out = json.loads(json.dumps(dict(data)))
    out.setdefault("geometry", {})["spacing"] = spacing
    mem = out.setdefault("membrane", {})
    mem.update(rest_length=m["rest_length"] * f, n_particles=max(8, int(round(m["n_particles"] / f))),
               k_l=m["k_l"] * f, k_b=m["k_b"] / f)
    return out


def stage_config(data: Mapping, stage: str, values: Mapping[str, float], spec: Calibration) -> dict:
    """The resolved config dict of one evaluation: ``values`` set, then the stage's
    resolution (search: ``coarse_spacing``; finish and predict: the config's own)."""
    out = with_values(data, values)
    if stage == "search":
        out = continuum_equivalent(out, spec.coarse_spacing)
    elif stage not in ("finish", "predict"):
        raise ValueError(f"unknown calibration stage {stage!r}")
    try:
        return config_from_dict(out).to_dict()
    except ConfigError as exc:
        raise ConfigError(f"calibration stage {stage}, point {point_label(values)}: {exc}") from None


def _short(key: str) -> str:
    return key.split(".", 1)[1]


def rounded(value: float) -> float:
    """A proposed value as it is run and named (4 significant digits)."""
    return float(f"{value:.4g}")


def point_label(values: Mapping[str, float]) -> str:
    """Readable, exact name of a point: 'inner_viscosity_ratio=0.5,k_b=5e-10'."""
    return ",".join(f"{_short(k)}={v:g}" for k, v in values.items())


def parse_point_label(label: str, keys: Sequence[str]) -> dict[str, float]:
    """The values of a point from its label (the inverse of :func:`point_label`)."""
    by_short = {_short(k): k for k in keys}
    out = {}
    for part in label.split(","):
        name, _, raw = part.partition("=")
        if name not in by_short:
            raise UserError(f"calibration point {label!r}: {name!r} is not a fitted parameter ({', '.join(keys)})")
        out[by_short[name]] = float(raw)
    if list(out) != list(keys):
        raise UserError(f"calibration point {label!r}: expected the parameters {', '.join(keys)} in this order")
    return out


# --------------------------------------------------------------------------------- evaluations
@dataclasses.dataclass(frozen=True)
class Evaluation:
    """One evaluation: the point's values and its sweep's metrics at the calibration Hct."""

    stage: str
    round: int
    values: dict  # 'section.key' -> value (as run; the search stage rescales the membrane)
    hct: np.ndarray  # requested discharge hematocrits
    hd: np.ndarray  # measured discharge hematocrits
    dp_ratio: np.ndarray
    dp_ratio_sem: np.ndarray
    pries: np.ndarray  # Pries et al. (1992) at the measured H_D
    eps: np.ndarray  # ε̄_M
    wall_time: float  # summed wall time of the accepted runs (s; the H_D search's earlier iterates not counted)
    eps_sem: np.ndarray | None = None  # block SEM of ε̄_M (None: not known, taken as exact)

    @property
    def errors(self) -> np.ndarray:
        return self.dp_ratio / self.pries - 1.0

    @property
    def objective(self) -> float:
        return float(np.max(np.abs(self.errors)))

    @property
    def eps_ratio(self) -> float:
        return float(self.eps[np.argmax(self.hct)] / self.eps[np.argmin(self.hct)])

    @property
    def eps_ratio_sem(self) -> float:
        """Standard error of :attr:`eps_ratio` from the two ε̄_M's SEMs (0 if not known)."""
        if self.eps_sem is None:
            return 0.0
        hi, lo = np.argmax(self.hct), np.argmin(self.hct)
        return float(self.eps_ratio * np.hypot(self.eps_sem[hi] / self.eps[hi], self.eps_sem[lo] / self.eps[lo]))

    def violation(self, spec: Calibration, eps_ratio: float | None = None) -> float:
        """The violation of the constraints that act in this evaluation's stage, with its own
        ε̄_M ratio or the one given (e.g. its stage's model of it)."""
        r = self.eps_ratio if eps_ratio is None else eps_ratio
        return float(violation(r, self.eps, spec, ratio=self.stage != "search"))

    def shape_violation(self) -> float:
        """The parachute part of the violation alone (sum of the negative ε̄_M)."""
        return float(np.sum(np.maximum(-self.eps, 0.0)))

    def feasible(self, spec: Calibration) -> bool:
        return self.violation(spec) == 0.0


def violation(eps_ratio, eps, spec: Calibration, ratio: bool = True):
    """How far the ε̄_M constraints are from holding (0 when they hold); ``ratio=False``:
    the parachute part alone (the search stage)."""
    ratio_part = np.maximum(np.abs(np.asarray(eps_ratio) - spec.eps_ratio) - spec.eps_ratio_tol, 0.0)
    shape_part = np.sum(np.maximum(-np.asarray(eps), 0.0), axis=-1)
    return ratio_part * float(ratio) + shape_part


def _ratio_weights(evals: Sequence[Evaluation]) -> np.ndarray:
    """1 / SE of each evaluation's ε̄_M ratio (SE floored at 1e-9: an unknown SE counts as exact)."""
    return 1.0 / np.maximum([e.eps_ratio_sem for e in evals], 1e-9)


def ratio_mean(evals: Sequence[Evaluation]) -> float:
    """The SEM-weighted mean ε̄_M ratio of ``evals``."""
    r = np.array([e.eps_ratio for e in evals])
    w2 = _ratio_weights(evals) ** 2
    return float(np.sum(w2 * r) / np.sum(w2))


def _ratio_fit(evals: Sequence[Evaluation], keys: Sequence[str]) -> tuple[np.ndarray, bool]:
    """The weighted linear fit of the ε̄_M ratio in log10 of the parameters (coefficients of
    ``[1, log10 p_1, …]``), and whether it lowers chi² against the weighted mean by at least
    ``SIGNIFICANCE`` per slope (2 σ)."""
    X = _features(np.array([_z(keys, e.values) for e in evals]), False)
    r = np.array([e.eps_ratio for e in evals])
    w = _ratio_weights(evals)
    coef, *_ = np.linalg.lstsq(X * w[:, None], r * w, rcond=None)
    chi_lin = float(np.sum((w * (r - X @ coef)) ** 2))
    chi_const = float(np.sum((w * (r - ratio_mean(evals))) ** 2))
    return coef, chi_const - chi_lin >= SIGNIFICANCE * len(keys)


def ratio_trend(evals: Sequence[Evaluation], keys: Sequence[str]) -> bool:
    """Whether the ε̄_M ratio of ``evals`` moves with the fitted parameters beyond its
    standard errors: a weighted linear fit in log10 of the parameters lowers chi² against
    the weighted mean by at least ``SIGNIFICANCE`` per slope (2 σ).  Fewer evaluations than
    slopes + 1 cannot tell: True (the ratio is taken as it is fitted)."""
    if len(evals) < len(keys) + 1:
        return True
    return _ratio_fit(evals, keys)[1]


def evaluation_from_sweep(path, stage: str, round_index: int, values: Mapping[str, float]) -> Evaluation:
    """An evaluation from its sweep dataset (``hctsweep summarize``)."""
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    if not (np.all(np.isfinite(ds.eps_M_mean.values)) and np.all(np.isfinite(ds.dp_ratio.values))):
        raise UserError(f"{path}: the sweep has missing metrics")
    eps_sem = ds.eps_M_mean_sem.values.astype(float) if "eps_M_mean_sem" in ds else None
    return Evaluation(stage=stage, round=round_index, values=dict(values), hct=ds.hct.values.astype(float),
                      hd=ds.hct_discharge.values.astype(float), dp_ratio=ds.dp_ratio.values.astype(float),
                      dp_ratio_sem=ds.dp_ratio_sem.values.astype(float), pries=ds.pries.values.astype(float),
                      eps=ds.eps_M_mean.values.astype(float), wall_time=float(ds.wall_time.values.sum()),
                      eps_sem=eps_sem)


def _stage_model(evals: Sequence[Evaluation], keys: Sequence[str]) -> tuple[np.ndarray | None, bool]:
    """:func:`ratio_model` and whether it moves with the parameters (False without a model)."""
    if len(evals) < len(keys) + 1:
        return None, False
    coef, moves = _ratio_fit(evals, keys)
    return (coef if moves else np.concatenate([[ratio_mean(evals)], np.zeros(len(keys))])), moves


def ratio_model(evals: Sequence[Evaluation], keys: Sequence[str]) -> np.ndarray | None:
    """The stage's model of the ε̄_M ratio, the coefficients of ``[1, log10 p_1, …]``: the
    weighted linear fit where the ratio moves with the parameters beyond its standard
    errors (:func:`ratio_trend`), else the weighted mean (slopes 0).  None with fewer
    evaluations than coefficients (each point then counts with its own ratio)."""
    return _stage_model(evals, keys)[0]


def _model_at(points: Sequence[Evaluation], keys: Sequence[str], coef: np.ndarray | None) -> np.ndarray:
    """The ratio model ``coef`` at ``points``; their own ratios without a model."""
    if coef is None:
        return np.array([e.eps_ratio for e in points], dtype=float)
    return _features(np.array([_z(keys, e.values) for e in points]), False) @ coef


def _judge(points: Sequence[Evaluation], evals: Sequence[Evaluation], spec: Calibration):
    """One fit of the stage's ratio model (``evals``) and what it says of ``points``: their
    judged ratios, their violations, the model's coefficients (or None) and whether it moves."""
    keys = [k for k, _ in spec.parameters]
    coef, moves = _stage_model(evals, keys)
    ratios = _model_at(points, keys, coef)
    return ratios, np.array([e.violation(spec, r) for e, r in zip(points, ratios)]), coef, moves


def judged_ratios(evals: Sequence[Evaluation], spec: Calibration) -> np.ndarray:
    """The ε̄_M ratio that the constraint judges each of one stage's ``evals`` on: the
    stage's model (:func:`ratio_model`) at its parameters, so that no point is chosen for
    where its run's scatter put the ratio; their own ratios with too few evaluations."""
    return _judge(evals, evals, spec)[0]


def judged_violations(evals: Sequence[Evaluation], spec: Calibration) -> np.ndarray:
    """The violation of each of one stage's ``evals`` with the ratio of :func:`judged_ratios`."""
    return _judge(evals, evals, spec)[1]


def fitted_ratio(e: Evaluation, evals: Sequence[Evaluation], spec: Calibration) -> float:
    """:func:`judged_ratios` for one evaluation ``e`` of the stage whose evaluations are ``evals``."""
    return float(_judge([e], evals, spec)[0][0])


def judged_violation(e: Evaluation, evals: Sequence[Evaluation], spec: Calibration) -> float:
    """:func:`judged_violations` for one evaluation ``e`` of the stage whose evaluations are ``evals``."""
    return float(_judge([e], evals, spec)[1][0])


def constraint_met(e: Evaluation, evals: Sequence[Evaluation], spec: Calibration) -> bool:
    """Whether the constraints hold at ``e``, one of the stage's ``evals``: ε̄_M > 0 in its
    runs and, outside the search stage, the stage's model of the ratio inside the band."""
    return judged_violation(e, evals, spec) == 0.0


def _best_index(evals: Sequence[Evaluation], violations: np.ndarray) -> int:
    """:func:`best_evaluation`'s choice among ``evals`` with their judged ``violations``."""
    return min(range(len(evals)), key=lambda i: (violations[i] > 0, violations[i], evals[i].objective))


def best_evaluation(evals: Sequence[Evaluation], spec: Calibration) -> Evaluation | None:
    """The evaluation that meets the constraints (:func:`constraint_met`) with the smallest
    objective, else the least-violating one (ties: the smaller objective, then the earlier
    evaluation).  ``evals``: one stage's.  Where the ratio does not move with the
    parameters, every point has the stage's mean ratio, so the ratio ranks no point above
    another: the smallest objective among the parachute-shaped points (ε̄_M > 0) wins."""
    if not evals:
        return None
    return evals[_best_index(evals, judged_violations(evals, spec))]


# ------------------------------------------------------------------------------------ proposer
def _features(z: np.ndarray, quadratic: bool) -> np.ndarray:
    z = np.atleast_2d(z)
    cols = [np.ones(len(z))] + [z[:, k] for k in range(z.shape[1])]
    if quadratic:
        for a in range(z.shape[1]):
            for b in range(a, z.shape[1]):
                cols.append(z[:, a] * z[:, b])
    return np.column_stack(cols)


def _n_terms(n: int, quadratic: bool) -> int:
    return 1 + n + (n * (n + 1) // 2 if quadratic else 0)


def _fit(z: np.ndarray, y: np.ndarray, quadratic: bool):
    """Least-squares coefficients of the surrogate (columns of ``y``: one response each)."""
    coef, *_ = np.linalg.lstsq(_features(z, quadratic), y, rcond=None)
    return coef


def _grid(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    n = len(lo)
    m = 2001 if n == 1 else 161
    axes = [np.linspace(a, b, m) for a, b in zip(lo, hi)]
    return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)


def _to_values(keys, z) -> dict[str, float]:
    return {k: rounded(10.0 ** float(v)) for k, v in zip(keys, z)}


def _z(keys, values) -> np.ndarray:
    return np.log10([values[k] for k in keys])


def nearest_point(values: Mapping[str, float], candidates: Sequence[Mapping[str, float]],
                  spec: Calibration) -> dict[str, float] | None:
    """The candidate closest to ``values`` in the fitted parameters (log10, each scaled by
    its bounds' span; the first of equals), or None without candidates.  A point's runs
    start their H_D search from this earlier point's (docs/calibration.md#running-it)."""
    if not candidates:
        return None
    keys = [k for k, _ in spec.parameters]
    span = np.log10([b[1] / b[0] for _, b in spec.parameters])
    z = _z(keys, values) / span
    dist = [float(np.sum((_z(keys, c) / span - z) ** 2)) for c in candidates]
    return dict(candidates[int(np.argmin(dist))])


def search_start_point(stage: str, label: str, record: Callable[[str, int], Mapping],
                       spec: Calibration) -> tuple[str, dict[str, float]] | None:
    """Where the runs of point ``label`` of ``stage`` start their H_D search: ``(stage,
    point)`` of the nearest point (:func:`nearest_point`) of the stage's earlier rounds; in
    the finish stage's first round, of the search stage's points (the same cells at a
    coarser spacing: its accepted u_RBC/ū lie 0.6–2.1 % above the finish's); None where
    there is none (the first round without a search stage, a point of no round).
    ``record(stage, r)`` is round r's record."""
    def rounds(name):  # the stage's round records in order, up to the one that ended it
        r = 0
        while True:
            rec = record(name, r)
            yield rec
            if rec["done"]:
                return
            r += 1

    earlier = []
    for rec in rounds(stage):
        if any(point_label(v) == label for v in rec["points"]):
            break
        earlier += rec["points"]
    else:
        return None  # (not a point of the stage's rounds, e.g. a run asked for by its path)
    source = stage
    if not earlier and stage == "finish" and "search" in stage_names(spec):
        source = "search"
        earlier = [v for rec in rounds(source) for v in rec["points"]]
    near = nearest_point(parse_point_label(label, [k for k, _ in spec.parameters]), earlier, spec)
    return None if near is None else (source, near)


def _distinct(z, others, tol) -> bool:
    return all(np.max(np.abs(z - o)) >= 0.5 * tol for o in others)


def propose(spec: Calibration, stage: str, round_index: int, evals: Sequence[Evaluation],
            start: Mapping[str, float]) -> dict:
    """The record of round ``round_index`` of ``stage``: the points to evaluate next, or
    ``done`` with the reason.  ``evals``: the stage's evaluations of the earlier rounds;
    ``start``: where the stage starts (the config's values or the search's best)."""
    keys = [k for k, _ in spec.parameters]
    zlo = np.log10([b[0] for _, b in spec.parameters])
    zhi = np.log10([b[1] for _, b in spec.parameters])
    for k, (lo, hi) in spec.parameters:
        if not lo <= start[k] <= hi:
            raise UserError(f"calibration.parameters.{k}: the start value {start[k]:g} lies outside the bounds "
                            f"[{lo:g}, {hi:g}]; set {k} inside them (it is where the search starts)")
    evals = [e for e in evals if e.stage == stage]
    record = dict(stage=stage, round=round_index, keys=keys, start=dict(start), points=[], done=False,
                  reason="", best=None, surrogate=None)
    limit = spec.search_rounds if stage == "search" else spec.finish_rounds
    n = len(keys)
    if round_index == 0:
        z0 = _z(keys, start)
        pts = [z0]
        for k in range(n):
            z = z0.copy()
            z[k] = z0[k] - FIRST_STEP[stage] if z0[k] - FIRST_STEP[stage] >= zlo[k] else z0[k] + FIRST_STEP[stage]
            pts.append(np.clip(z, zlo, zhi))
        record.update(points=[_to_values(keys, z) for z in pts], reason="initial design: the start and one step "
                      f"of {FIRST_STEP[stage]:g} decades along each parameter")
        return record
    if not evals:
        raise UserError(f"calibration stage {stage}, round {round_index}: no evaluations of the earlier rounds")
    judged, viols, model, moves = _judge(evals, evals, spec)
    ib = _best_index(evals, viols)
    best = evals[ib]
    record["best"] = dict(values=best.values, objective=best.objective, violation=float(viols[ib]),
                          eps_ratio=best.eps_ratio, eps_ratio_judged=float(judged[ib]))
    if round_index >= limit:
        record.update(done=True, reason=f"round limit ({limit}) reached")
        return record
    z_eval = np.array([_z(keys, e.values) for e in evals])
    z_best = _z(keys, best.values)
    quadratic = len(evals) >= _n_terms(n, True) + 1
    order = np.argsort(np.max(np.abs(z_eval - z_best), axis=1), kind="stable")
    use = order[: max(_n_terms(n, quadratic) + 1, min(len(evals), 2 * _n_terms(n, quadratic)))]
    y = np.array([np.concatenate([e.errors, [e.eps_ratio], e.eps]) for e in evals])
    coef = _fit(z_eval[use], y[use], quadratic)
    trend = model is None or moves
    if model is not None:  # the ratio from the stage's model (linear at most): not steered by its noise
        coef[:, len(best.hct)] = 0.0
        coef[: n + 1, len(best.hct)] = model
    spread = float(np.max(np.abs(z_eval[use] - z_best))) if len(use) > 1 else 0.0
    radius = max(2.0 * spread, FIRST_STEP[stage])
    grid = _grid(np.maximum(z_best - radius, zlo), np.minimum(z_best + radius, zhi))
    pred = _features(grid, quadratic) @ coef
    m = len(best.hct)
    obj = np.max(np.abs(pred[:, :m]), axis=1)
    aim = dataclasses.replace(spec, eps_ratio_tol=max(spec.eps_ratio_tol - BAND_MARGIN, 0.0))
    viol = violation(pred[:, m], pred[:, m + 1:], aim, ratio=stage != "search")
    i = int(np.argmin(obj + PENALTY * viol))
    z_star = grid[i]
    record["surrogate"] = dict(values=_to_values(keys, z_star), objective=float(obj[i]), violation=float(viol[i]),
                               model="quadratic" if quadratic else "linear", points_used=int(len(use)),
                               ratio_trend=bool(trend))
    z_star = _z(keys, _to_values(keys, z_star))
    if not _distinct(z_star, z_eval, 2.0 * spec.tol):
        record.update(done=True, reason=f"converged: the surrogate's minimum is within tol = {spec.tol:g} decades "
                                        "of an evaluated point")
        return record
    pts = [z_star]
    step = z_best - z_star
    dist = float(np.max(np.abs(step)))
    u = step / dist if dist > 0 else np.eye(n)[0]
    delta = max(2.0 * spec.tol, 0.5 * dist)
    extra = [z_star + delta * u, z_star - delta * u] + [z_star + s * delta * np.eye(n)[k]
                                                        for k in range(n) for s in (1, -1)]
    for z in extra:
        if len(pts) >= spec.points_per_round:
            break
        z = _z(keys, _to_values(keys, np.clip(z, zlo, zhi)))
        if _distinct(z, list(z_eval) + pts, 2.0 * spec.tol):
            pts.append(z)
    record.update(points=[_to_values(keys, z) for z in pts],
                  reason=f"surrogate ({record['surrogate']['model']}) minimum and {len(pts) - 1} point(s) beside it, "
                         "the first towards the best evaluation")
    return record


# ---------------------------------------------------------------------------- reading a stage
ROUND_FILE = re.compile(r"round(\d+)\.json$")


def round_files(stage_dir, upto: int | None = None) -> list[Path]:
    """The round records of a stage directory, in order (those before round ``upto``: a
    round being proposed again, e.g. after its config changed, makes the later ones stale)."""
    files = [(int(m.group(1)), p) for p in Path(stage_dir).glob("round*.json") if (m := ROUND_FILE.search(p.name))]
    files = sorted(f for f in files if upto is None or f[0] < upto)
    if [i for i, _ in files] != list(range(len(files))):
        raise UserError(f"{stage_dir}: round records are not consecutive: {[p.name for _, p in files]}")
    return [p for _, p in files]


def eval_path(stage_dir, values: Mapping[str, float]) -> Path:
    """Where the sweep dataset of a point lives (the workflow's layout)."""
    return Path(stage_dir) / "evals" / point_label(values) / "sweep.nc"


def load_stage(stage_dir, upto: int | None = None) -> tuple[list[dict], list[Evaluation]]:
    """The round records of a stage (rounds < ``upto``, or all) and their evaluations."""
    records, evals, seen = [], [], set()
    for p in round_files(stage_dir, upto):
        rec = json.loads(p.read_text(encoding="utf-8"))
        if upto is not None and rec["round"] >= upto:
            break
        records.append(rec)
        for values in rec["points"]:
            label = point_label(values)
            if label in seen:
                continue
            seen.add(label)
            path = eval_path(stage_dir, values)
            if not path.is_file():
                raise UserError(f"{path}: evaluation of round {rec['round']} missing (run the workflow's calibrate "
                                "target, which makes it)")
            evals.append(evaluation_from_sweep(path, rec["stage"], rec["round"], values))
    return records, evals


def stage_result(stage_dir) -> dict:
    """The final (done) record of a stage; error if the stage has not ended."""
    files = round_files(stage_dir)
    if not files:
        raise UserError(f"{stage_dir}: no round records")
    rec = json.loads(files[-1].read_text(encoding="utf-8"))
    if not rec["done"]:
        raise UserError(f"{files[-1]}: the stage has not ended (round {rec['round']} proposes points)")
    return rec


# ---------------------------------------------------------------------------------- reporting
def calibration_dataset(evals: Sequence[Evaluation], spec: Calibration) -> xr.Dataset:
    """Every evaluation: parameters, metrics per Hct, objective, constraint, wall time."""
    keys = [k for k, _ in spec.parameters]
    hct = evals[0].hct
    for e in evals:
        if not np.allclose(e.hct, hct):
            raise UserError(f"evaluation {point_label(e.values)}: Hct {e.hct.tolist()} differs from {hct.tolist()}")
    dims = ("evaluation", "hct")
    judged_r, judged_v = np.empty(len(evals)), np.empty(len(evals))
    for stage in dict.fromkeys(e.stage for e in evals):
        idx = [i for i, e in enumerate(evals) if e.stage == stage]
        same = [evals[i] for i in idx]
        judged_r[idx], judged_v[idx] = _judge(same, same, spec)[:2]
    ds = xr.Dataset(
        {
            **{_short(k): ("evaluation", [e.values[k] for e in evals],
                           dict(units=key_meta(k)["unit"] or "1", long_name=f"fitted parameter {k} (its value at the config's resolution)"))
               for k in keys},
            "stage": ("evaluation", [e.stage for e in evals], dict(units="", long_name="search (coarse) or finish")),
            "round": ("evaluation", [e.round for e in evals], dict(units="1", long_name="proposal round of its stage")),
            "objective": ("evaluation", [e.objective for e in evals],
                          dict(units="1", long_name="max over Hct of |Δp/Δp0 / Pries(D, H_D) - 1|")),
            "eps_ratio": ("evaluation", [e.eps_ratio for e in evals],
                          dict(units="1", long_name="ε̄_M at the largest / at the smallest calibration Hct")),
            "eps_ratio_judged": ("evaluation", judged_r,
                                 dict(units="1", long_name="the ε̄_M ratio the constraint judges it on: its stage's "
                                                           "model of the ratio at its parameters")),
            "violation": ("evaluation", judged_v,
                          dict(units="1", long_name="constraint violation (0: the judged ε̄_M ratio within its band "
                                                    "and ε̄_M > 0; the search stage: ε̄_M > 0 alone)")),
            "wall_time": ("evaluation", [e.wall_time for e in evals],
                          dict(units="s", long_name="summed wall time of the accepted runs (without the H_D search's "
                                                    "earlier iterates)")),
            "hct_discharge": (dims, [e.hd for e in evals], dict(units="1", long_name="measured discharge hematocrit")),
            "dp_ratio": (dims, [e.dp_ratio for e in evals], dict(units="1", long_name="Δp/Δp0")),
            "dp_ratio_sem": (dims, [e.dp_ratio_sem for e in evals], dict(units="1", long_name="SEM of Δp/Δp0")),
            "pries": (dims, [e.pries for e in evals], dict(units="1", long_name="Pries et al. (1992) at H_D")),
            "error": (dims, [e.errors for e in evals], dict(units="1", long_name="Δp/Δp0 / Pries - 1")),
            "eps_M_mean": (dims, [e.eps for e in evals], dict(units="1", long_name="ε̄_M")),
        },
        coords=dict(evaluation=("evaluation", np.arange(len(evals)), dict(units="1", long_name="evaluation index")),
                    hct=("hct", hct, dict(units="1", long_name="requested H_D"))),
    )
    ds.attrs = dict(title="hctsweep calibration evaluations", parameters=json.dumps(dict(spec.parameters)),
                    eps_ratio_target=spec.eps_ratio, eps_ratio_tol=spec.eps_ratio_tol)
    return ds


def write_overlay(path, values: Mapping[str, float], header: Sequence[str]) -> None:
    """A config overlay (usable with ``--configfile``): ``values`` under their sections,
    ``header`` as comment lines."""
    import yaml

    from ..io.netcdf import atomic_path

    text = "".join(f"# {line}\n" for line in header) + yaml.safe_dump(with_values({}, values), sort_keys=False)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def read_overlay(path) -> dict[str, float]:
    """The values of a calibration overlay as ``{'section.key': value}`` (validated: fluid
    and membrane keys only, as ``hctsweep calibrate`` writes them)."""
    import yaml

    from ..config import CALIBRATED_SECTIONS

    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"workflow.calibration_overlay: {path!r} not found (make it with `snakemake --cores 2 "
                          "calibrate`, or set workflow.calibration_overlay to '')") from None
    if not isinstance(data, Mapping) or not data:
        raise ConfigError(f"{path}: expected a mapping of sections to keys")
    values = {}
    for sec, keys in data.items():
        if sec not in CALIBRATED_SECTIONS or not isinstance(keys, Mapping):
            raise ConfigError(f"{path}: section {sec!r}: a calibration overlay holds only "
                              f"{', '.join(CALIBRATED_SECTIONS)} keys")
        values.update({f"{sec}.{k}": v for k, v in keys.items()})
    cfg = config_from_dict(data).to_dict()  # (unknown keys and bad values are refused here)
    return {k: value_of(cfg, k) for k in values}


def prediction_table(sweep_paths, stem) -> str:
    """The predictions (sweeps with the calibrated values at Hct or gaps not fitted) against
    Pries(D, H_D): STEM.nc, STEM.csv and STEM.md; returns the Markdown text."""
    import pandas as pd

    from ..io.netcdf import atomic_path, write_netcdf
    from .summary import comparison_table

    frames = []
    for path in sweep_paths:
        with xr.open_dataset(path) as ds:
            ds = ds.load()
        cfg = json.loads(ds.attrs["run_config"])
        df = comparison_table(ds)[["hct", "hct_discharge", "dp_ratio", "dp_ratio_sem", "pries", "eps_M_mean"]]
        frames.append(df.assign(gap=cfg["geometry"]["gap"], dp0=float(ds.attrs["dp0"]),
                                inner_viscosity_ratio=cfg["fluid"]["inner_viscosity_ratio"], k_b=cfg["membrane"]["k_b"]))
    if not frames:
        raise UserError("calibrate predictions: no sweep datasets given")
    df = pd.concat(frames, ignore_index=True)[["gap", "hct", "hct_discharge", "dp_ratio", "dp_ratio_sem", "pries",
                                               "eps_M_mean", "dp0", "inner_viscosity_ratio", "k_b"]]
    df = df.sort_values(["gap", "hct"], kind="stable").reset_index(drop=True)
    df["error"] = df.dp_ratio / df.pries - 1.0
    units = dict(gap="m", hct="1", hct_discharge="1", dp_ratio="1", dp_ratio_sem="1", pries="1", eps_M_mean="1",
                 dp0="Pa", inner_viscosity_ratio="1", k_b="N m", error="1")
    names = dict(gap="plate gap D", hct="requested discharge hematocrit", hct_discharge="measured discharge hematocrit",
                 dp_ratio="Δp/Δp0", dp_ratio_sem="SEM of Δp/Δp0", pries="Pries et al. (1992) at D and the measured H_D",
                 eps_M_mean="ε̄_M", dp0="(Δp)0 of the gap's plasma run", inner_viscosity_ratio="inner viscosity ratio",
                 k_b="bending constant k_b", error="Δp/Δp0 / Pries - 1 (out of sample)")
    ds = xr.Dataset({c: ("run", df[c].values, dict(units=units[c], long_name=names[c])) for c in df.columns},
                    coords=dict(run=("run", np.arange(len(df)), dict(units="1", long_name="prediction"))))
    ds.attrs = dict(title="hctsweep predictions with calibrated values (not fitted)")
    write_netcdf(ds, f"{stem}.nc")
    with atomic_path(f"{stem}.csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    lines = ["| D (µm) | Hct | H_D | Δp/Δp0 | ± SEM | Pries(D, H_D) | error | ε̄_M |", "|" + "---:|" * 8]
    for r in df.itertuples():
        lines.append(f"| {r.gap * 1e6:g} | {r.hct:.2f} | {r.hct_discharge:.3f} | {r.dp_ratio:.3f} | {r.dp_ratio_sem:.3f} "
                     f"| {r.pries:.3f} | {r.error * 100:+.1f} % | {r.eps_M_mean:.4f} |")
    worst = df.loc[df.error.abs().idxmax()]
    lines += ["", f"Largest |error| {abs(worst.error) * 100:.1f} % (D {worst.gap * 1e6:g} µm, Hct {worst.hct:.2f}); "
                  f"values: inner_viscosity_ratio {df.inner_viscosity_ratio.iloc[0]:g}, k_b {df.k_b.iloc[0]:g} N m."]
    text = "\n".join(lines) + "\n"
    with atomic_path(f"{stem}.md") as tmp:
        tmp.write_text(text, encoding="utf-8")
    return text


def _commit() -> str:
    import subprocess

    try:
        out = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True, timeout=10,
                             cwd=Path(__file__).parent)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def summary_lines(best: Evaluation, evals: Sequence[Evaluation], spec: Calibration, records: Sequence[dict]) -> list[str]:
    """What the calibration found, in words (the overlay's header, the report, the log)."""
    final = [e for e in evals if e.stage == best.stage]
    fits, viols, model, moves = _judge(final, final, spec)
    judged_on = float(_model_at([best], [k for k, _ in spec.parameters], model)[0])
    feasible = best.violation(spec, judged_on) == 0.0
    hct_lo, hct_hi = float(np.min(best.hct)), float(np.max(best.hct))
    errs = ", ".join(f"{h:.2f}: {e * 100:+.1f} %" for h, e in zip(best.hct, best.errors))
    stages = ", ".join(f"{s}: {sum(e.stage == s for e in evals)}" for s in dict.fromkeys(e.stage for e in evals))
    judged = ("" if model is None else
              f", judged on the {best.stage} stage's {'fit' if moves else 'mean'} {judged_on:.3f}")
    lines = [f"fitted: {point_label(best.values)} (stage {best.stage}, round {best.round})",
             f"objective max |Δp/Δp0 / Pries(D, H_D) - 1| = {best.objective:.4f}; per Hct {errs}",
             f"ε̄_M({hct_hi:g}) / ε̄_M({hct_lo:g}) = {best.eps_ratio:.3f} (constraint {spec.eps_ratio:g} ± "
             f"{spec.eps_ratio_tol:g}{judged}: {'met' if feasible else 'NOT met'}); min ε̄_M = {float(np.min(best.eps)):.4f}",
             f"{len(evals)} evaluations ({stages}); wall time of their accepted runs {sum(e.wall_time for e in evals) / 60:.1f} "
             "min (without the H_D search's earlier iterates)",
             "stages: " + "; ".join(f"{r['stage']} ended at round {r['round']}: {r['reason']}" for r in records
                                     if r["done"])]
    ratios = [e.eps_ratio for e in final]
    if model is not None and not moves:
        lines.append(f"the ε̄_M ratio does not move with the fitted parameters beyond its standard errors "
                     f"({min(ratios):.3f} … {max(ratios):.3f} over the {best.stage} stage's {len(final)} evaluations, "
                     f"weighted mean {judged_on:.3f}), so no point is nearer the band than another: the overlay holds the "
                     "parachute-shaped point with the smallest objective"
                     + ("" if feasible else "; these parameters cannot meet the ratio constraint"))
    elif not feasible:
        j = int(np.argmin(viols))
        what = "fitted ratio" if moves else "ratio"
        lines.append(f"no evaluation of the {best.stage} stage (bounds {dict(spec.parameters)}) meets the ε̄_M "
                     f"constraints; the closest {what} is {fits[j]:.3f} at "
                     f"{point_label(final[j].values)}; the overlay holds the least-violating point")
    if moves:
        lines.append(f"the ε̄_M ratio moves with the fitted parameters: each point is judged on the {best.stage} stage's "
                     f"weighted linear fit of it over {len(final)} evaluations in log10 of the parameters "
                     f"(their own runs: {min(ratios):.3f} … {max(ratios):.3f})")
    return lines


def write_report(cal_dir, spec: Calibration, out_dir=None, command: str = "snakemake --cores 2 calibrate") -> list[str]:
    """evaluations.nc/.csv, convergence.png, calibration.md and calibrated.yaml of a
    calibration directory (one subdirectory per stage); returns the summary lines."""
    from ..io.netcdf import atomic_path, write_netcdf

    cal_dir = Path(cal_dir)
    out_dir = Path(out_dir or cal_dir)
    records, evals = [], []
    for stage in stage_names(spec):
        r, e = load_stage(cal_dir / stage)
        if not r or not r[-1]["done"]:
            raise UserError(f"{cal_dir / stage}: the stage has not ended")
        records += r
        evals += e
    if not evals:
        raise UserError(f"{cal_dir}: no evaluations")
    final = [e for e in evals if e.stage == stage_names(spec)[-1]]
    best = best_evaluation(final, spec)
    ds = calibration_dataset(evals, spec)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_netcdf(ds, out_dir / "evaluations.nc")
    df = ds[[_short(k) for k, _ in spec.parameters] + ["stage", "round", "objective", "eps_ratio", "eps_ratio_judged",
                                                         "violation", "wall_time"]].to_dataframe()
    for j, h in enumerate(ds.hct.values):
        df[f"error_hct{h:.2f}"] = ds.error.values[:, j]
        df[f"eps_hct{h:.2f}"] = ds.eps_M_mean.values[:, j]
    with atomic_path(out_dir / "evaluations.csv") as tmp:
        df.to_csv(tmp, float_format="%.6g")
    lines = summary_lines(best, evals, spec, records)
    import datetime

    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    header = ["hctsweep calibration overlay: use with --configfile (e.g. snakemake --cores 2 --configfile "
              "config/calibrated.yaml)", f"made by: {command}", f"commit {_commit()}, {date}",
              f"objective: max |Δp/Δp0 / Pries - 1| at Hct {', '.join(f'{h:g}' for h in spec.hct)}, with "
              f"ε̄_M ratio {spec.eps_ratio:g} ± {spec.eps_ratio_tol:g} and ε̄_M > 0", *lines]
    write_overlay(out_dir / "calibrated.yaml", best.values, header)
    md = ["# Calibration", "", *[f"- {x}" for x in lines], "",
          "| # | stage | round | " + " | ".join(_short(k) for k, _ in spec.parameters)
          + " | objective | ε̄_M ratio | judged on | violation | " + " | ".join(f"err {h:.2f}" for h in ds.hct.values)
          + " | wall (s) |",
          "|" + "---:|" * (8 + len(spec.parameters) + ds.hct.size)]
    for i, e in enumerate(evals):
        md.append(f"| {i} | {e.stage} | {e.round} | " + " | ".join(f"{e.values[k]:.4g}" for k, _ in spec.parameters)
                  + f" | {e.objective:.4f} | {e.eps_ratio:.3f} | {float(ds.eps_ratio_judged[i]):.3f} | "
                    f"{float(ds.violation[i]):.3f} | "
                  + " | ".join(f"{x * 100:+.1f} %" for x in e.errors) + f" | {e.wall_time:.0f} |")
    with atomic_path(out_dir / "calibration.md") as tmp:
        tmp.write_text("\n".join(md) + "\n", encoding="utf-8")
    from .plots import plot_calibration

    plot_calibration(ds, out_dir / "convergence.png")
    return lines

