# RBC runs (one per Hct of sweep.hct and sweep.grid combination), the sweep reduction, the
# paper's figures and the comparison table.  Scene: workflow.rbc_scene (periodic channel).
# Paths: results/runs/<scene>/<combo>/hct0.10.nc, results/summary/<combo>/sweep.nc,
# results/figures/<combo>/fig07_eps_vs_hct.png, with <combo>/ empty without a grid; with a
# grid, results/summary/sweep.nc combines all combinations (one dimension per grid key).


RBC_SECTIONS = ("geometry", "fluid", "membrane", "shape", "mps", "numerics", "analysis", "output")
RUN_SECTIONS = ("geometry", "fluid", "membrane", "mps", "numerics", "analysis", "output")  # what `run` reads
HCTS = {hct_tag(h): float(h) for h in config["sweep"]["hct"]}
RBC_SCENE = config["workflow"]["rbc_scene"]
FIGURES = {
    "eps": "fig07_eps_vs_hct.png",
    "force": "fig09_force_vs_hct.png",
    "dp": "fig12_dp_vs_hct.png",
    "fahraeus": "fig_fahraeus.png",
    "eps-time": "fig06_eps_time.png",
    "dp-time": "fig11_dp_time.png",
    "profiles": "fig10_profiles.png",
    "snapshots": "fig04_05_rbc_shapes.png",
    "force-vectors": "fig08_force_vectors.png",
}
FIGURE_OF = {v[:-4]: k for k, v in FIGURES.items()}  # file stem -> `hctsweep plot` name


SUMMARIES = [summary_dir(c) + "sweep.nc" for c in COMBOS]
FIGURE_FILES = [f"{RESULTS}/figures/{combo_sub(c, RBC_SECTIONS)}{v}" for c in COMBOS for v in FIGURES.values()]
EXTRA_FIGURES = [f"{RESULTS}/figures/{combo_sub(c, SHAPE_SECTIONS)}shape_relaxation.png" for c in COMBOS] + \
    [f"{RESULTS}/figures/{combo_sub(c, PLASMA_SECTIONS, IGNORED['plasma'])}plasma_verification.png" for c in COMBOS]
COMBINED = [f"{RESULTS}/summary/sweep.nc", f"{RESULTS}/summary/sweep.csv"] if GRID else []
# with a calibrated series: Figs. 7 and 12 of the printed constants show it too, and one
# table holds both series
SERIES_FIGURES = ("eps", "dp")
SERIES_TABLE = [f"{RESULTS}/summary/comparison_series.md", f"{RESULTS}/summary/comparison_series.csv"] \
    if CALIBRATED else []


rule rbc:
    input:
        warm=rules.warmup.output,
        shape=lambda w: shape_path(combo_of(w.sub, RBC_SECTIONS)),
    output:
        nc=f"{RESULTS}/runs/{{scene}}/{{sub}}{{tag}}.nc",
    wildcard_constraints:
        tag=r"hct[0-9]\.[0-9]+",
        scene="[a-z-]+",
        sub=SUB,
    params:
        cfg=lambda w: config_json(*RUN_SECTIONS, combo=combo_of(w.sub, RBC_SECTIONS)),
        hct=lambda w: HCTS[w.tag],
        # a killed or failed job resumes from its checkpoint when rerun; the name carries a
        # hash of the run's config, so a changed config starts afresh
        ckpt=lambda w: (f"{RESULTS}/checkpoints/{w.scene}/{w.sub}{w.tag}-"
                        f"{config_hash(*RUN_SECTIONS, combo=combo_of(w.sub, RBC_SECTIONS))}.ckpt"),
        version=VERSION,
    log:
        f"{LOGS}/rbc_{{scene}}/{{sub}}{{tag}}.log",
    benchmark:
        f"{RESULTS}/rule_usage/rbc_{{scene}}/{{sub}}{{tag}}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run {wildcards.scene} --hct {params.hct} --shape {input.shape} "
        "--config-json {params.cfg:q} --threads {threads} --checkpoint {params.ckpt} --resume "
        "--out {output.nc} > {log} 2>&1"


rule summarize:
    input:
        runs=lambda w: runs_of(w.sub),
        plasma=lambda w: plasma_path(combo_of(w.sub, RBC_SECTIONS)),
    output:
        nc=f"{RESULTS}/summary/{{sub}}sweep.nc",
        csv=f"{RESULTS}/summary/{{sub}}sweep.csv",
        table_csv=f"{RESULTS}/summary/{{sub}}comparison.csv",
        table_md=report(f"{RESULTS}/summary/{{sub}}comparison.md", caption="../report/table.rst", category="Tables"),
    wildcard_constraints:
        sub="[^/]+/" if GRID else SUB,  # with a grid, results/summary/sweep.nc is the combined one
    params:
        cfg=lambda w: config_json("analysis", combo=combo_of(w.sub, RBC_SECTIONS)),
        stem=lambda w: f"{RESULTS}/summary/{w.sub}comparison",
        version=VERSION,
    log:
        f"{LOGS}/{{sub}}summarize.log",
    benchmark:
        f"{RESULTS}/rule_usage/{{sub}}summarize.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep summarize {input.runs} --plasma {input.plasma} --config-json {params.cfg:q} --out {output.nc} "
        "--csv {output.csv} --table {params.stem} > {log} 2>&1"


if GRID:  # without a grid, summarize writes results/summary/sweep.nc itself

    rule combine:
        input:
            SUMMARIES,
        output:
            nc=f"{RESULTS}/summary/sweep.nc",
            csv=f"{RESULTS}/summary/sweep.csv",
        params:
            grid=json.dumps({k: list(v) for k, v in GRID.items()}),
            version=VERSION,
        log:
            f"{LOGS}/combine.log",
        benchmark:
            f"{RESULTS}/rule_usage/combine.tsv"
        threads: 1
        resources:
            mem_mb=1000,
            runtime=5,
        conda:
            "../envs/hctsweep.yaml"
        shell:
            "hctsweep combine {input} --grid {params.grid:q} --out {output.nc} --csv {output.csv} > {log} 2>&1"


rule figure:
    input:
        sweep=f"{RESULTS}/summary/{{sub}}sweep.nc",
        runs=lambda w: runs_of(w.sub),
        series=lambda w: series_sweeps(w),
    output:
        report(f"{RESULTS}/figures/{{sub}}{{name}}.png", caption="../report/figure.rst", category="Figures"),
    params:
        what=lambda w: FIGURE_OF[w.name],
        inputs=lambda w, input: (str(input.sweep) if FIGURE_OF[w.name] in ("eps", "force", "dp", "fahraeus")
                                 else " ".join(input.runs) + f" --sweep {input.sweep}")
                                + "".join(f" --also calibrated={p}" for p in input.series),
        version=VERSION,
    wildcard_constraints:
        name="fig[0-9_]+[a-z_]+",
        sub="[^/]+/" if GRID else SUB,
    log:
        f"{LOGS}/{{sub}}figure_{{name}}.log",
    benchmark:
        f"{RESULTS}/rule_usage/{{sub}}figure_{{name}}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep plot {params.what} {params.inputs} --out {output} > {log} 2>&1"


if CALIBRATED:

    rule series_table:
        input:
            printed=f"{RESULTS}/summary/sweep.nc",
            calibrated=summary_dir(CALIBRATED) + "sweep.nc",
        output:
            md=report(f"{RESULTS}/summary/comparison_series.md", caption="../report/table.rst", category="Tables"),
            csv=f"{RESULTS}/summary/comparison_series.csv",
        params:
            stem=lambda w, output: os.path.splitext(output.csv)[0],
            version=VERSION,
        log:
            f"{LOGS}/series_table.log",
        threads: 1
        resources:
            mem_mb=1000,
            runtime=5,
        conda:
            "../envs/hctsweep.yaml"
        shell:
            "hctsweep table printed={input.printed} calibrated={input.calibrated} --out {params.stem} > {log} 2>&1"
