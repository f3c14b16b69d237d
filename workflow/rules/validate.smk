# The validation target: `snakemake --cores 2 validate` -> results/validation/
#   scenes.{nc,md,png}       the periodic box against the channel at every sweep.hct (same requested H_D)
#   convergence.{nc,md,png}  the production scheme against the numerical variants listed under
#                            `convergence` in config/benchmark.yaml, at the benchmark's Hct: every
#                            variant runs the box that the default target's H_D search accepted, once
#                            per RBC placement on the lattice (`placements`, geometry.rbc_offset), and
#                            each value is the mean over the placements
# The channel runs to analysis.t_end and averages over t/T0 in [t_start, t_end]; the periodic
# sweep is the default target's.
VDIR = f"{RESULTS}/validation"
VAL_VARIANTS = ["production"] + list(BENCH.get("convergence", []))
for _v in VAL_VARIANTS:
    if _v not in BENCH["variants"]:
        raise WorkflowError(f"{BENCH_FILE}: convergence variant {_v!r} is not a variant")
VAL_PLACEMENTS = [f"{float(o):g}" for o in BENCH.get("placements", [0.0])]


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


rule val_placement_run:
    input:
        warm=rules.warmup.output,
        box=placement_box,
    output:
        nc=f"{VDIR}/placement/{{variant}}/o{{off}}/runs/{{tag}}.nc",
    wildcard_constraints:
        tag=r"hct[0-9]\.[0-9]+",
        variant="[A-Za-z0-9_.-]+",
        off=r"[0-9.]+",
    params:
        cfg=lambda w: variant_json(w.variant, RUN_SECTIONS),
        version=VERSION,
    log:
        f"{LOGS}/validation/placement/{{variant}}/o{{off}}/{{tag}}.log",
    benchmark:
        f"{RESULTS}/rule_usage/validation/placement/{{variant}}/o{{off}}/{{tag}}.tsv"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=60,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run periodic --box-hct-of {input.box} --config-json {params.cfg:q} "
        "--set geometry.rbc_offset={wildcards.off} --threads {threads} --out {output.nc} > {log} 2>&1"


use rule bench_summarize as val_placement_summarize with:
    input:
        runs=lambda w: [f"{VDIR}/placement/{w.variant}/o{w.off}/runs/{t}.nc" for t in BENCH_HCTS],
        plasma=lambda w: bench_plasma_path(w.variant),
    output:
        nc=f"{VDIR}/placement/{{variant}}/o{{off}}/sweep.nc",
    wildcard_constraints:
        variant="[A-Za-z0-9_.-]+",
        off=r"[0-9.]+",
    log:
        f"{LOGS}/validation/placement/{{variant}}/o{{off}}/summarize.log",
    benchmark:
        f"{RESULTS}/rule_usage/validation/placement/{{variant}}/o{{off}}/summarize.tsv"


rule validate_convergence:
    input:
        unpack(validation_inputs({f"{v}_o{o}": f"{VDIR}/placement/{v}/o{o}/sweep.nc"
                                  for v in VAL_VARIANTS for o in VAL_PLACEMENTS})),
    output:
        nc=f"{VDIR}/convergence.nc",
        md=report(f"{VDIR}/convergence.md", caption="../report/validation.rst", category="Validation"),
        png=report(f"{VDIR}/convergence.png", caption="../report/validation.rst", category="Validation"),
    params:
        sweeps=" ".join(f"{v}={VDIR}/placement/{v}/o{o}/sweep.nc" for v in VAL_VARIANTS for o in VAL_PLACEMENTS),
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
