# RBC runs (one per Hct of sweep.hct), the sweep reduction, the paper's figures and the table.
# Scene: workflow.rbc_scene (the periodic channel; see README for the open channel's status).


def hct_tag(h):
    """Readable run name of a hematocrit: 0.1 -> 'hct0.10'."""
    return f"hct{float(h):.2f}"


RBC_SECTIONS = ("geometry", "fluid", "membrane", "mps", "numerics", "analysis", "output")
HCTS = {hct_tag(h): float(h) for h in config["sweep"]["hct"]}
RBC_SCENE = config["workflow"]["rbc_scene"]
RUNS = [f"{RESULTS}/runs/{RBC_SCENE}/{tag}.nc" for tag in HCTS]
FIGURES = {
    "eps": "fig07_eps_vs_hct.png",
    "force": "fig09_force_vs_hct.png",
    "dp": "fig12_dp_vs_hct.png",
    "eps-time": "fig06_eps_time.png",
    "dp-time": "fig11_dp_time.png",
    "profiles": "fig10_profiles.png",
    "snapshots": "fig04_05_rbc_shapes.png",
}
FIGURE_OF = {v[:-4]: k for k, v in FIGURES.items()}  # file stem -> `hctsweep plot` name
FIGURE_FILES = [f"{RESULTS}/figures/{v}" for v in FIGURES.values()]


rule rbc:
    input:
        warm=rules.warmup.output,
        shape=rules.shape.output.nc,
    output:
        nc=f"{RESULTS}/runs/{{scene}}/{{tag}}.nc",
    wildcard_constraints:
        tag=r"hct[0-9]\.[0-9]+",
    params:
        cfg=config_json(*RBC_SECTIONS),
        hct=lambda w: HCTS[w.tag],
        # a killed or failed job resumes from its checkpoint when rerun; the name carries a
        # hash of the run's config, so a changed config starts afresh
        ckpt=lambda w: f"{RESULTS}/checkpoints/{w.scene}/{w.tag}-{config_hash(*RBC_SECTIONS)}.ckpt",
        version=VERSION,
    log:
        f"{LOGS}/rbc_{{scene}}_{{tag}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/rbc_{{scene}}_{{tag}}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run {wildcards.scene} --hct {params.hct} --shape {input.shape} "
        "--config-json {params.cfg:q} --threads {threads} --checkpoint {params.ckpt} --resume "
        "--out {output.nc} > {log} 2>&1"


rule summarize:
    input:
        runs=RUNS,
        plasma=rules.plasma.output.nc,
    output:
        nc=f"{RESULTS}/summary/sweep.nc",
        csv=f"{RESULTS}/summary/sweep.csv",
        table_csv=f"{RESULTS}/summary/comparison.csv",
        table_md=f"{RESULTS}/summary/comparison.md",
    params:
        cfg=config_json("analysis"),
        stem=f"{RESULTS}/summary/comparison",
        version=VERSION,
    log:
        f"{LOGS}/summarize.log",
    benchmark:
        f"{RESULTS}/benchmarks/summarize.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "hctsweep summarize {input.runs} --plasma {input.plasma} --config-json {params.cfg:q} --out {output.nc} "
        "--csv {output.csv} --table {params.stem} > {log} 2>&1"


rule figure:
    input:
        sweep=rules.summarize.output.nc,
        runs=RUNS,
    output:
        report(f"{RESULTS}/figures/{{name}}.png", caption="../report/figure.rst", category="Figures"),
    params:
        what=lambda w: FIGURE_OF[w.name],
        inputs=lambda w, input: (str(input.sweep) if FIGURE_OF[w.name] in ("eps", "force", "dp")
                                 else " ".join(input.runs) + f" --sweep {input.sweep}"),
        version=VERSION,
    wildcard_constraints:
        name="fig[0-9_]+[a-z_]+",
    log:
        f"{LOGS}/figure_{{name}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/figure_{{name}}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "hctsweep plot {params.what} {params.inputs} --out {output} > {log} 2>&1"
