# The RBC rest shape (paper Appendix, Eqs. 9-11) and its figure (Fig. 13).
# One per sweep.grid combination of the membrane/shape keys ({sub} is "" without a grid).

SHAPE_SECTIONS = ("membrane", "shape")


rule shape:
    output:
        nc=f"{RESULTS}/shape/{{sub}}rbc_shape.nc",
        figure=f"{RESULTS}/figures/{{sub}}shape_relaxation.png",
    wildcard_constraints:
        sub=SUB,
    params:
        cfg=lambda w: config_json(*SHAPE_SECTIONS, combo=combo_of(w.sub, SHAPE_SECTIONS)),
        version=VERSION,
    log:
        f"{LOGS}/{{sub}}shape.log",
    benchmark:
        f"{RESULTS}/rule_usage/{{sub}}shape.tsv"
    threads: 1
    resources:
        mem_mb=500,
        runtime=10,
    conda:
        "../envs/hctsweep.yaml"
    shell:
        "hctsweep shape --config-json {params.cfg:q} --threads {threads} "
        "--out {output.nc} --figure {output.figure} > {log} 2>&1"
