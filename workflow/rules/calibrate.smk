# The calibration target: `snakemake --cores 2 calibrate` -> results/calibration/
#   evaluations.{nc,csv}, calibration.md, convergence.png, calibrated.yaml (a --configfile overlay)
# The parameters of config `calibration` are fitted to the Pries formula (docs/calibration.md):
# a search stage at calibration.coarse_spacing, then a finish stage at the config's
# resolution. Each round of a stage is a checkpoint (`hctsweep calibrate propose`) whose record
# names the next points; each point is its own runs (one per calibration Hct) and sweep
# summary, so a calibration resumes where it stopped and fans out like the sweep.
# Paths: results/calibration/<stage>/round<r>.json, .../<stage>/runs/<point>/hct0.10.nc,
# .../<stage>/evals/<point>/sweep.nc, with <point> like inner_viscosity_ratio=0.5.
from hctsweep.analysis import calibration as calib

CAL = config_from_dict(config).calibration
CDIR = f"{RESULTS}/calibration"
CAL_KEYS = [k for k, _ in CAL.parameters]
CAL_STAGES = calib.stage_names(CAL)
CAL_HCTS = {hct_tag(h): float(h) for h in CAL.hct}
CAL_TAGS = {hct_tag(h): float(h) for h in (*CAL.hct, *CAL.predict_hct)}  # every run name of the stages
CAL_JSON = json.dumps({s: config[s] for s in ("fluid", "membrane", "calibration")}, sort_keys=True)  # what propose/report read
# the command of this calibration as the overlay's header names it (the command line's config files)
CAL_COMMAND = "snakemake --cores 2 calibrate" + "".join(
    f" --configfile {os.path.relpath(p)}" for p in (workflow.overwrite_configfiles or ()))


rule cal_shape:
    output:
        nc=f"{CDIR}/{{stage}}/shape/{{slabel}}/rbc_shape.nc",
    wildcard_constraints:
        stage="search|finish|predict",
    params:
        cfg=lambda w: cal_json(w.stage, cal_sub_values(w.stage, w.slabel, SHAPE_SECTIONS), SHAPE_SECTIONS),
        version=VERSION,
    log:
        f"{LOGS}/calibration/{{stage}}/shape_{{slabel}}.log",
    benchmark:
        f"{RESULTS}/rule_usage/calibration/{{stage}}/shape_{{slabel}}.tsv"
    threads: 1
    resources:
        mem_mb=500,
        runtime=10,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep shape --config-json {params.cfg:q} --threads {threads} --out {output.nc} > {log} 2>&1"


rule cal_plasma:
    input:
        warm=rules.warmup.output,
    output:
        nc=f"{CDIR}/{{stage}}/plasma/{{plabel}}/plasma.nc",
    wildcard_constraints:
        stage="search|finish|predict",
    params:
        cfg=lambda w: cal_json(w.stage, cal_sub_values(w.stage, w.plabel, PLASMA_SECTIONS, IGNORED["plasma"]),
                               PLASMA_SECTIONS),
        version=VERSION,
    log:
        f"{LOGS}/calibration/{{stage}}/plasma_{{plabel}}.log",
    benchmark:
        f"{RESULTS}/rule_usage/calibration/{{stage}}/plasma_{{plabel}}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run plasma-periodic --config-json {params.cfg:q} --threads {threads} "
        "--out {output.nc} > {log} 2>&1"


rule cal_rbc:
    input:
        warm=rules.warmup.output,
        shape=lambda w: cal_shape_path(w.stage, cal_values(w.stage, w.point)),
        start=cal_search_start,
    output:
        nc=f"{CDIR}/{{stage}}/runs/{{point}}/{{tag}}.nc",
    wildcard_constraints:
        stage="search|finish|predict",
        tag=r"hct[0-9]\.[0-9]+",
    params:
        cfg=lambda w: cal_json(w.stage, cal_values(w.stage, w.point), RUN_SECTIONS),
        hct=lambda w: CAL_TAGS[w.tag],
        scene=RBC_SCENE,
        start=lambda w, input: f"--search-start {input.start}" if input.start else "",
        # (named with a hash of the run's config, as the sweep's: a changed config starts afresh)
        ckpt=lambda w: (f"{CDIR}/{w.stage}/checkpoints/{w.point}/{w.tag}-"
                        f"{short_hash(cal_json(w.stage, cal_values(w.stage, w.point), RUN_SECTIONS))}.ckpt"),
        version=VERSION,
    log:
        f"{LOGS}/calibration/{{stage}}/{{point}}/{{tag}}.log",
    benchmark:
        f"{RESULTS}/rule_usage/calibration/{{stage}}/{{point}}/{{tag}}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run {params.scene} --hct {params.hct} --shape {input.shape} {params.start} "
        "--config-json {params.cfg:q} --threads {threads} --checkpoint {params.ckpt} --resume "
        "--out {output.nc} > {log} 2>&1"


rule cal_summarize:
    input:
        runs=lambda w: [f"{CDIR}/{w.stage}/runs/{w.point}/{t}.nc" for t in cal_tags(w.stage, cal_values(w.stage, w.point))],
        plasma=lambda w: cal_plasma_path(w.stage, cal_values(w.stage, w.point)),
    output:
        nc=f"{CDIR}/{{stage}}/evals/{{point}}/sweep.nc",
    wildcard_constraints:
        stage="search|finish|predict",
    params:
        cfg=json.dumps({"analysis": config["analysis"]}, sort_keys=True),
        version=VERSION,
    log:
        f"{LOGS}/calibration/{{stage}}/{{point}}/summarize.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep summarize {input.runs} --plasma {input.plasma} --config-json {params.cfg:q} --out {output.nc} "
        "> {log} 2>&1"


checkpoint cal_propose:
    input:
        cal_round_inputs,
    output:
        json=f"{CDIR}/{{stage}}/round{{round}}.json",
    wildcard_constraints:
        stage="search|finish",
        round="[0-9]+",
    params:
        cfg=CAL_JSON,
        dir=lambda w, output: os.path.dirname(os.path.dirname(output.json)),
        version=VERSION,
    log:
        f"{LOGS}/calibration/{{stage}}/round{{round}}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep calibrate propose --dir {params.dir} --stage {wildcards.stage} --round {wildcards.round} "
        "--config-json {params.cfg:q} > {log} 2>&1"


rule cal_report:
    input:
        lambda w: [f for s in CAL_STAGES for f in cal_stage_files(s)],
    output:
        nc=f"{CDIR}/evaluations.nc",
        csv=f"{CDIR}/evaluations.csv",
        md=f"{CDIR}/calibration.md",
        figure=f"{CDIR}/convergence.png",
        overlay=f"{CDIR}/calibrated.yaml",
    params:
        cfg=CAL_JSON,
        dir=lambda w, output: os.path.dirname(output.nc),
        command=CAL_COMMAND,
        version=VERSION,
    log:
        f"{LOGS}/calibration/report.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep calibrate report --dir {params.dir} --config-json {params.cfg:q} --command {params.command:q} "
        "> {log} 2>&1"


rule calibrate:
    input:
        rules.cal_report.output,


# Predictions with the calibrated values (workflow.calibration_overlay), never fitted:
# `snakemake --cores 2 predict` -> results/calibration/predict/predictions.{nc,csv,md}
rule cal_predictions:
    input:
        lambda w: [cal_eval_path("predict", v) for v in pred_points()],
    output:
        nc=f"{CDIR}/predict/predictions.nc",
        csv=f"{CDIR}/predict/predictions.csv",
        md=f"{CDIR}/predict/predictions.md",
    params:
        stem=lambda w, output: os.path.splitext(output.nc)[0],
        version=VERSION,
    log:
        f"{LOGS}/calibration/predictions.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep calibrate predictions --sweeps {input} --out {params.stem} > {log} 2>&1"


rule predict:
    input:
        rules.cal_predictions.output,
