# Run time against error (issue: "benchmark run time against error"): target `benchmark`.
#   snakemake --cores 2 benchmark
# Variants and Hct values: config/benchmark.yaml. Each variant runs the RBC scene at every
# Hct and its own plasma run; results/benchmark/ gets benchmark.nc/.csv (value, SEM, error
# against the reference variant, wall time, steps, memory) and pareto_<metric>.png.
import yaml

BENCH_FILE = "config/benchmark.yaml"
with open(BENCH_FILE) as _fh:
    BENCH = yaml.safe_load(_fh)
BENCH_HCTS = {hct_tag(h): float(h) for h in BENCH["hct"]}
BENCH_VARIANTS = list(BENCH["variants"])
BDIR = f"{RESULTS}/benchmark"



for _v in BENCH_VARIANTS:  # fail at parse time (variant_config and the other helpers: common.smk)
    variant_config(_v)
if BENCH["reference"] not in BENCH["variants"]:
    raise WorkflowError(f"{BENCH_FILE}: reference {BENCH['reference']!r} is not a variant")

# one plasma run per distinct plasma config (most variants only change the RBC runs)
BENCH_PLASMA = {_plasma_key(v): variant_json(v, PLASMA_SECTIONS) for v in BENCH_VARIANTS}


rule bench_rbc:
    input:
        warm=rules.warmup.output,
    output:
        nc=f"{BDIR}/runs/{{variant}}/{{tag}}.nc",
    wildcard_constraints:
        tag=r"hct[0-9]\.[0-9]+",
        variant="[A-Za-z0-9_.-]+",
    params:
        cfg=lambda w: variant_json(w.variant, RUN_SECTIONS),
        hct=lambda w: BENCH_HCTS[w.tag],
        scene=lambda w: variant_scene(w.variant),
        version=VERSION,
    log:
        f"{LOGS}/benchmark/{{variant}}/{{tag}}.log",
    benchmark:
        f"{BDIR}/timings/{{variant}}/{{tag}}.tsv"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=60,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run {params.scene} --hct {params.hct} --config-json {params.cfg:q} "
        "--threads {threads} --out {output.nc} > {log} 2>&1"


rule bench_plasma:
    input:
        warm=rules.warmup.output,
    output:
        nc=f"{BDIR}/plasma/{{phash}}.nc",
    wildcard_constraints:
        phash="[0-9a-f]{12}",
    params:
        cfg=lambda w: BENCH_PLASMA[w.phash],
        version=VERSION,
    log:
        f"{LOGS}/benchmark/plasma_{{phash}}.log",
    benchmark:
        f"{BDIR}/timings/plasma_{{phash}}.tsv"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=30,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run plasma-periodic --config-json {params.cfg:q} --threads {threads} "
        "--out {output.nc} > {log} 2>&1"


rule bench_summarize:
    input:
        runs=lambda w: [f"{BDIR}/runs/{w.variant}/{t}.nc" for t in BENCH_HCTS],
        plasma=lambda w: bench_plasma_path(w.variant),
    output:
        nc=f"{BDIR}/summary/{{variant}}/sweep.nc",
    wildcard_constraints:
        variant="[A-Za-z0-9_.-]+",
    params:
        cfg=lambda w: variant_json(w.variant, ("analysis",)),
        version=VERSION,
    log:
        f"{LOGS}/benchmark/{{variant}}/summarize.log",
    benchmark:
        f"{BDIR}/timings/{{variant}}/summarize.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep summarize {input.runs} --plasma {input.plasma} --config-json {params.cfg:q} --out {output.nc} "
        "> {log} 2>&1"


rule benchmark_table:
    input:
        summaries=expand(f"{BDIR}/summary/{{variant}}/sweep.nc", variant=BENCH_VARIANTS),
        timings=expand(f"{BDIR}/timings/{{variant}}/{{tag}}.tsv", variant=BENCH_VARIANTS, tag=BENCH_HCTS),
    output:
        nc=f"{BDIR}/benchmark.nc",
        csv=f"{BDIR}/benchmark.csv",
        md=f"{BDIR}/benchmark.md",
        figures=[f"{BDIR}/pareto_{m}.png" for m in ("eps_M_mean", "F_pressure", "F_viscous", "F_total", "dp_ratio")],
    params:
        variants=" ".join(BENCH_VARIANTS),
        hct=" ".join(str(h) for h in BENCH_HCTS.values()),
        reference=BENCH["reference"],
        dir=lambda w, output: os.path.dirname(output.nc),
        version=VERSION,
    log:
        f"{LOGS}/benchmark/table.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep benchmark-table --dir {params.dir} --variants {params.variants} --hct {params.hct} "
        "--reference {params.reference} > {log} 2>&1"


# The integrator axis: the paper's explicit scheme (the reference, dt ~1e-8 s) against the
# production integrator on a shared window, coarse d0 = 0.5 um (where the reference is
# affordable: 6-11 min per Hct on one core); `hctsweep compare-integrators`'s table.
BENCH_INTEGRATOR_HCTS = [0.245, 0.49]


rule bench_integrators:
    input:
        warm=rules.warmup.output,
    output:
        txt=f"{BDIR}/integrators/hct{{hct}}.txt",
    wildcard_constraints:
        hct=r"[0-9]\.[0-9]+",
    params:
        hct=lambda w: w.hct,
        window=0.3,
        reference_set="numerics.pressure=full",
        version=VERSION,
    log:
        f"{LOGS}/benchmark/integrators_hct{{hct}}.log",
    benchmark:
        f"{BDIR}/timings/integrators_hct{{hct}}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep compare-integrators --hct {params.hct} --window {params.window} "
        "--reference-set {params.reference_set} --threads {threads} > {output.txt}.tmp 2> {log} "
        "&& mv {output.txt}.tmp {output.txt}"


rule benchmark:
    input:
        rules.benchmark_table.output,
        [f"{BDIR}/integrators/hct{h}.txt" for h in BENCH_INTEGRATOR_HCTS],


# Speed of whole runs (`snakemake --cores 2 perf`): the paper's channel at Hct 0.49 to
# analysis.t_end and the plasma run, each once with 1 and once with 2 numba threads;
# results/benchmark/perf.{csv,md,png}. Each run claims every core (its threads: workflow.cores)
# so that nothing runs beside it, and is given its thread count from the file name.
PERF_CASES = {"channel": ("channel", "--hct 0.49"), "plasma": ("plasma-periodic", "")}
PERF_THREADS = (1, 2)


rule perf_run:
    input:
        warm=rules.warmup.output,
        shape=shape_path({}),
    output:
        nc=f"{BDIR}/perf/{{case}}_threads{{n}}.nc",
    wildcard_constraints:
        case="|".join(PERF_CASES),
        n="[0-9]+",
    params:
        scene=lambda w: PERF_CASES[w.case][0],
        args=lambda w: PERF_CASES[w.case][1],
        cfg=config_json(*RUN_SECTIONS),
        version=VERSION,
    log:
        f"{LOGS}/perf/{{case}}_threads{{n}}.log",
    threads: lambda wildcards: workflow.cores  # (a callable: --report and --lint run without --cores)
    resources:
        mem_mb=3000,
        runtime=60,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run {params.scene} {params.args} --shape {input.shape} "
        "--config-json {params.cfg:q} --threads {wildcards.n} --out {output.nc} > {log} 2>&1"


rule perf:
    input:
        runs=[f"{BDIR}/perf/{c}_threads{n}.nc" for c in PERF_CASES for n in PERF_THREADS],
    output:
        csv=f"{BDIR}/perf.csv",
        md=f"{BDIR}/perf.md",
        png=f"{BDIR}/perf.png",
    params:
        stem=lambda w, output: output.csv[: -len(".csv")],
    log:
        f"{LOGS}/perf/table.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep perf-table {input.runs} --out {params.stem} > {log} 2>&1"


# Numerical-stability stress map (config/stress.yaml): `snakemake --cores 2 stress`
rule stress:
    input:
        warm=rules.warmup.output,
        spec="config/stress.yaml",
    output:
        nc=f"{RESULTS}/stress/stress.nc",
        csv=f"{RESULTS}/stress/stress.csv",
        figure=f"{RESULTS}/stress/stability_map.png",
    params:
        cfg=config_json(*RUN_SECTIONS),
        version=VERSION,
    log:
        f"{LOGS}/stress.log",
    benchmark:
        f"{RESULTS}/rule_usage/stress.tsv"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=120,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep stress --spec {input.spec} --config-json {params.cfg:q} --threads {threads} "
        "--out {output.nc} --csv {output.csv} --figure {output.figure} > {log} 2>&1"
