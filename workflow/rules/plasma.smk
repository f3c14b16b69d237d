# Plasma flow without RBCs: the verification case (plane Poiseuille) and (Δp)0 of Δp/Δp0.


rule warmup:
    output:
        f"{RESULTS}/.numba_warm",
    params:
        version=VERSION,
    log:
        f"{LOGS}/warmup.log",
    benchmark:
        f"{RESULTS}/benchmarks/warmup.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "hctsweep warmup --stamp {output} > {log} 2>&1"


rule plasma:
    input:
        warm=rules.warmup.output,
    output:
        nc=f"{RESULTS}/runs/plasma.nc",
    params:
        cfg=config_json("geometry", "fluid", "mps", "numerics", "analysis", "output"),
        scene=lambda w: PLASMA_SCENE,
        version=VERSION,
    log:
        f"{LOGS}/plasma.log",
    benchmark:
        f"{RESULTS}/benchmarks/plasma.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run {params.scene} --config-json {params.cfg:q} --threads {threads} "
        "--out {output.nc} > {log} 2>&1"


rule plot_plasma:
    input:
        nc=rules.plasma.output.nc,
    output:
        f"{RESULTS}/figures/plasma_verification.png",
    log:
        f"{LOGS}/plot_plasma.log",
    benchmark:
        f"{RESULTS}/benchmarks/plot_plasma.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "hctsweep plot plasma {input.nc} --out {output} > {log} 2>&1"
