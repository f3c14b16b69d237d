# Plasma flow without RBCs: the verification case (plane Poiseuille) and (Δp)0 of Δp/Δp0.


rule warmup:
    output:
        f"{RESULTS}/.numba_warm",
    params:
        version=VERSION,
    log:
        f"{LOGS}/warmup.log",
    benchmark:
        f"{RESULTS}/rule_usage/warmup.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep warmup --stamp {output} > {log} 2>&1"


PLASMA_SECTIONS = ("geometry", "fluid", "mps", "numerics", "analysis", "output")


rule plasma:
    input:
        warm=rules.warmup.output,
    output:
        nc=f"{RESULTS}/runs/{{sub}}plasma.nc",
    wildcard_constraints:
        sub=SUB,
    params:
        cfg=lambda w: config_json(*PLASMA_SECTIONS, combo=combo_of(w.sub, PLASMA_SECTIONS, IGNORED["plasma"])),
        version=VERSION,
    log:
        f"{LOGS}/{{sub}}plasma.log",
    benchmark:
        f"{RESULTS}/rule_usage/{{sub}}plasma.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "OPENBLAS_NUM_THREADS=1 hctsweep run plasma-periodic --config-json {params.cfg:q} --threads {threads} "
        "--out {output.nc} > {log} 2>&1"


rule plot_plasma:
    input:
        nc=f"{RESULTS}/runs/{{sub}}plasma.nc",
    output:
        f"{RESULTS}/figures/{{sub}}plasma_verification.png",
    wildcard_constraints:
        sub=SUB,
    params:
        version=VERSION,
    log:
        f"{LOGS}/{{sub}}plot_plasma.log",
    benchmark:
        f"{RESULTS}/rule_usage/{{sub}}plot_plasma.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep plot plasma {input.nc} --out {output} > {log} 2>&1"
