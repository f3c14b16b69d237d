# The validation target: `snakemake --cores 2 validate` -> results/validation/
#   scenes.{nc,md,png}       the periodic box against the channel at every sweep.hct (same requested H_D)
#   convergence.{nc,md,png}  the production scheme against the numerical variants listed under
#                            `convergence` in config/benchmark.yaml, at the benchmark's Hct
# The channel runs to analysis.t_end and averages over t/T0 in [t_start, t_end]; the periodic
# sweep and the benchmark runs are those of the default and `benchmark` targets.
VDIR = f"{RESULTS}/validation"
VAL_VARIANTS = ["production"] + list(BENCH.get("convergence", []))
for _v in VAL_VARIANTS:
    if _v not in BENCH["variants"]:
        raise WorkflowError(f"{BENCH_FILE}: convergence variant {_v!r} is not a variant")


rule validate_summary:
    input:
        runs=lambda w: [f"{RESULTS}/runs/{w.scene}/{tag}.nc" for tag in HCTS],
        plasma=plasma_path({}),
    output:
        nc=f"{VDIR}/{{scene}}_sweep.nc",
    wildcard_constraints:
        scene="periodic|channel",
    params:
        # the channel has no transit window: it averages over t/T0 in [t_start, t_end]
        cfg=lambda w: validation_analysis_json("time" if w.scene == "channel" else config["analysis"]["window"]),
        version=VERSION,
    log:
        f"{LOGS}/validation/{{scene}}_summarize.log",
    benchmark:
        f"{RESULTS}/rule_usage/validation/{{scene}}_summarize.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep summarize {input.runs} --plasma {input.plasma} --config-json {params.cfg:q} --out {output.nc} "
        "> {log} 2>&1"


rule validate_scenes:
    input:
        unpack(validation_inputs({"periodic": f"{VDIR}/periodic_sweep.nc", "channel": f"{VDIR}/channel_sweep.nc"})),
    output:
        nc=f"{VDIR}/scenes.nc",
        md=report(f"{VDIR}/scenes.md", caption="../report/validation.rst", category="Validation"),
        png=report(f"{VDIR}/scenes.png", caption="../report/validation.rst", category="Validation"),
    params:
        dir=lambda w, output: os.path.dirname(output.nc),
        version=VERSION,
    log:
        f"{LOGS}/validation/scenes.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep compare-scenes {input.periodic} {input.channel} --out-dir {params.dir} > {log} 2>&1"


rule validate_convergence:
    input:
        unpack(validation_inputs({v: f"{BDIR}/summary/{v}/sweep.nc" for v in VAL_VARIANTS})),
    output:
        nc=f"{VDIR}/convergence.nc",
        md=report(f"{VDIR}/convergence.md", caption="../report/validation.rst", category="Validation"),
        png=report(f"{VDIR}/convergence.png", caption="../report/validation.rst", category="Validation"),
    params:
        sweeps=" ".join(f"{v}={BDIR}/summary/{v}/sweep.nc" for v in VAL_VARIANTS),
        dir=lambda w, output: os.path.dirname(output.nc),
        version=VERSION,
    log:
        f"{LOGS}/validation/convergence.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep convergence {params.sweeps} --reference production --out-dir {params.dir} > {log} 2>&1"


rule validate:
    input:
        rules.validate_scenes.output,
        rules.validate_convergence.output,
