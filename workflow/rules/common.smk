# Helpers shared by the rules: config validation and how a rule hands config to the CLI.
import json
import os

from snakemake.utils import validate

import hctsweep
from hctsweep.config import ConfigError, config_from_dict, value_of, with_values

# The package's strict loader first (one-line errors; it also reads YAML-1.1 numbers such as
# 1e-6, which PyYAML leaves as strings), then the JSON Schema on the resolved values.
try:
    _resolved = config_from_dict(config)
except ConfigError as exc:
    raise WorkflowError(f"invalid config: {exc}") from None
config.update(_resolved.to_dict())
validate(config, schema="../schemas/config.schema.yaml")

VERSION = hctsweep.__version__


if config["workflow"]["rbc_scene"] == "channel":
    # The paper's channel with RBCs entering and leaving (config/channel.yaml): every file
    # under results/channel/ (and logs/channel/), so that it sits beside the periodic sweep;
    # (Δp)0 from the periodic plasma channel, as in the periodic sweep.
    RESULTS, LOGS = "results/channel", "logs/channel"
else:
    RESULTS, LOGS = "results", "logs"


# ---------------------------------------------------------------- the sweep grid
# sweep.grid: 'section.key' -> values. Every combination is a "combo"; a rule's files live
# under the part of the combo that touches the sections the rule reads ("" when none), so
# that, e.g., sweeping membrane.k_b reruns the shape and RBC runs but not the plasma run.
import itertools

GRID = config["sweep"]["grid"] or {}
_NAMES = [k.split(".")[1] for k in GRID]


def _label(key):
    name = key.split(".")[1]
    return name if _NAMES.count(name) == 1 else key


def _fmt(v):
    return f"{v:g}" if isinstance(v, float) else str(v)


COMBOS = [dict(zip(GRID, values)) for values in itertools.product(*GRID.values())]  # [{} ] without a grid

# the calibration overlay (workflow.calibration_overlay): OVERLAY its values ({} if none);
# without a grid the default target runs the sweep once more with them, as one more
# combination, CALIBRATED ({} if none, or if they are the config's own values)
OVERLAY, CALIBRATED = {}, {}
if config["workflow"]["calibration_overlay"]:
    from hctsweep.analysis.calibration import read_overlay

    try:
        OVERLAY = read_overlay(config["workflow"]["calibration_overlay"])
    except ConfigError as exc:
        raise WorkflowError(f"invalid config: {exc}") from None
if OVERLAY and not GRID and any(value_of(config, k) != v for k, v in OVERLAY.items()):
    CALIBRATED = OVERLAY
    COMBOS.append(CALIBRATED)
    _NAMES = [k.split(".")[1] for k in CALIBRATED]
# keys a rule's path ignores although its sections hold them: a plasma run has no inner fluid
IGNORED = {"plasma": ("fluid.inner_viscosity_ratio",)}


def combo_sub(combo, sections, ignore=()):
    """Path prefix of a combo, for the rules that read ``sections`` ('k_b=5e-10/' or '')."""
    parts = [f"{_label(k)}={_fmt(v)}" for k, v in combo.items() if k.split(".")[0] in sections and k not in ignore]
    return f"{','.join(parts)}/" if parts else ""


def combo_of(sub, sections, ignore=()):
    """The combo (restricted to ``sections``, without ``ignore``) whose prefix is ``sub``."""
    for c in COMBOS:
        if combo_sub(c, sections, ignore) == sub:
            return {k: v for k, v in c.items() if k.split(".")[0] in sections and k not in ignore}
    raise WorkflowError(f"no sweep.grid combination has the path prefix {sub!r}")


def combo_config(combo):
    """The resolved config dict with a combo's values applied (validated)."""
    try:
        return config_from_dict(with_values(config, combo)).to_dict()
    except ConfigError as exc:
        raise WorkflowError(f"sweep.grid combination {combo}: {exc}") from None


for _c in COMBOS:  # fail at parse time, not in the middle of a sweep
    combo_config(_c)


def config_json(*sections, combo=None):
    """The named config sections (of a combo) as a JSON string for `hctsweep --config-json`.

    A rule gets only the sections it reads, so that changing, say, the Hct list does not
    rerun the rest-shape relaxation (Snakemake reruns a rule when its params change).
    """
    cfg = combo_config(combo) if combo else config
    return json.dumps({s: cfg[s] for s in sections}, sort_keys=True)


SUB = "(|[^/]+/)"  # wildcard constraint of a combo prefix (may be empty)


def short_hash(text):
    """12 hex digits of the SHA-1 of ``text`` (names files that depend on a config)."""
    import hashlib

    return hashlib.sha1(text.encode()).hexdigest()[:12]


def config_hash(*sections, combo=None):
    """Short hash of the named config sections (names files that depend on them)."""
    return short_hash(config_json(*sections, combo=combo))


# ---------------------------------------------------------------- helpers of the rule files
# (kept here so that the rule files hold rules only; they read constants that the rule
# files define, e.g. SHAPE_SECTIONS, when called)


def shape_path(combo):
    return f"{RESULTS}/shape/{combo_sub(combo, SHAPE_SECTIONS)}rbc_shape.nc"


def plasma_path(combo):
    return f"{RESULTS}/runs/{combo_sub(combo, PLASMA_SECTIONS, IGNORED['plasma'])}plasma.nc"


def hct_tag(h):
    """Readable run name of a hematocrit: 0.1 -> 'hct0.10'."""
    return f"hct{float(h):.2f}"


def runs_of(sub):
    return [f"{RESULTS}/runs/{RBC_SCENE}/{sub}{tag}.nc" for tag in HCTS]


def summary_dir(combo):
    return f"{RESULTS}/summary/{combo_sub(combo, RBC_SECTIONS)}"


def series_sweeps(w):
    """Input of the figure rule: the calibrated series' sweep for Figs. 7 and 12 of the
    printed constants (none otherwise)."""
    if CALIBRATED and w.sub == "" and FIGURE_OF[w.name] in SERIES_FIGURES:
        return [summary_dir(CALIBRATED) + "sweep.nc"]
    return []


# the benchmark target (benchmark.smk; config/benchmark.yaml in BENCH)


def variant_config(name):
    """The workflow config with a benchmark variant's overrides (validated)."""
    if name not in BENCH["variants"]:
        raise WorkflowError(f"{BENCH_FILE}: no variant {name!r}")
    return combo_config(BENCH["variants"][name] or {})


def variant_scene(name):
    """RBC scene of a variant: workflow.rbc_scene (periodic unless the variant sets channel)."""
    return variant_config(name)["workflow"]["rbc_scene"]


def variant_json(name, sections):
    cfg = variant_config(name)
    return json.dumps({s: cfg[s] for s in sections}, sort_keys=True)


def _plasma_key(name):
    return short_hash(variant_json(name, PLASMA_SECTIONS))


def bench_plasma_path(variant):
    return f"{BDIR}/plasma/{_plasma_key(variant)}.nc"


# the validation target (validate.smk)


def validation_inputs(files):
    """Input function of the validation rules (validate.smk): ``files``, or an error with a
    sweep.grid, since validation compares one configuration."""

    def inputs(wildcards):
        if GRID:
            raise WorkflowError("validate: runs without sweep.grid (it compares one configuration); "
                                "drop the grid, or validate each combination with its own --config")
        return files

    return inputs


def placement_box(wildcards):
    """The default target's run whose accepted box a convergence variant reruns."""
    if wildcards.tag not in HCTS:
        raise WorkflowError(f"{BENCH_FILE}: the convergence table's Hct {BENCH_HCTS.get(wildcards.tag, wildcards.tag)} "
                            "is not in sweep.hct (its boxes are the default target's)")
    return f"{RESULTS}/runs/periodic/{wildcards.tag}.nc"


def validation_analysis_json(window):
    """The analysis section as JSON for `hctsweep summarize`, with its averaging window set."""
    cfg = dict(config["analysis"], window=window)
    return json.dumps({"analysis": cfg}, sort_keys=True)


# the calibration target (calibrate.smk; CAL, CDIR and the key lists defined there)


def cal_keys(stage):
    """The keys of a stage's point names: the fitted ones, or for predict the gap and the
    overlay's."""
    return ["geometry.gap", *OVERLAY] if stage == "predict" else CAL_KEYS


def cal_values(stage, label):
    return calib.parse_point_label(label, cal_keys(stage))


def cal_sub_label(values, sections, ignore=()):
    """Directory name of the part of a point that a rule reading ``sections`` reads ('base'
    when none)."""
    sub = {k: v for k, v in values.items() if k.split(".")[0] in sections and k not in ignore}
    return calib.point_label(sub) or "base"


def cal_sub_values(stage, label, sections, ignore=()):
    keys = [k for k in cal_keys(stage) if k.split(".")[0] in sections and k not in ignore]
    return {} if label == "base" else calib.parse_point_label(label, keys)


def cal_json(stage, values, sections):
    cfg = calib.stage_config(config, stage, values, CAL)
    return json.dumps({s: cfg[s] for s in sections}, sort_keys=True)


def cal_shape_path(stage, values):
    return f"{CDIR}/{stage}/shape/{cal_sub_label(values, SHAPE_SECTIONS)}/rbc_shape.nc"


def cal_plasma_path(stage, values):
    return f"{CDIR}/{stage}/plasma/{cal_sub_label(values, PLASMA_SECTIONS, IGNORED['plasma'])}/plasma.nc"


def cal_eval_path(stage, values):
    return f"{CDIR}/{stage}/evals/{calib.point_label(values)}/sweep.nc"


def cal_tags(stage, values):
    """Run names (tag -> H_D) of a point: the calibration Hct; for predict at the config's
    gap the prediction Hct."""
    if stage == "predict" and values["geometry.gap"] == config["geometry"]["gap"]:
        return {hct_tag(h): float(h) for h in CAL.predict_hct}
    return CAL_HCTS


def pred_points():
    """The prediction points: the config's gap (at calibration.predict_hct) and each of
    calibration.predict_gaps (at calibration.hct), all with the overlay's values."""
    if not OVERLAY:
        raise WorkflowError("predict: needs the calibrated values; set workflow.calibration_overlay "
                            "(e.g. config/calibrated.yaml, made by `snakemake --cores 2 calibrate`)")
    gaps = [config["geometry"]["gap"], *CAL.predict_gaps]
    return [{"geometry.gap": g, **OVERLAY} for g in dict.fromkeys(gaps)]


def cal_record(stage, r):
    """Path and content of round r's record (a checkpoint: raises until it exists)."""
    path = checkpoints.cal_propose.get(stage=stage, round=r).output.json
    with open(path) as fh:
        return path, json.load(fh)


def cal_stage_files(stage, upto=None):
    """Round records and evaluations of a stage: rounds < upto, or all up to its final one."""
    files, r = [], 0
    while upto is None or r < upto:
        path, rec = cal_record(stage, r)
        files += [path] + [cal_eval_path(stage, v) for v in rec["points"]]
        if rec["done"]:
            break
        r += 1
    return files


def cal_search_start(w):
    """The run a calibration point's run starts its H_D search from: the same Hct at the
    nearest earlier point (calib.search_start_point); none in the predict stage and in the
    channel scene (no search)."""
    if w.stage == "predict" or config["workflow"]["rbc_scene"] != "periodic":
        return []
    start = calib.search_start_point(w.stage, w.point, lambda s, r: cal_record(s, r)[1], CAL)
    return [] if start is None else [f"{CDIR}/{start[0]}/runs/{calib.point_label(start[1])}/{w.tag}.nc"]


def cal_round_inputs(w):
    files = []
    if w.stage == "finish" and "search" in CAL_STAGES:
        files += cal_stage_files("search")  # the finish starts from the search's best point
    return files + cal_stage_files(w.stage, upto=int(w.round))
