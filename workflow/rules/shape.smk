# The RBC rest shape (paper Appendix, Eqs. 9-11) and its figure (Fig. 13).


rule shape:
    output:
        nc=f"{RESULTS}/shape/rbc_shape.nc",
        figure=f"{RESULTS}/figures/shape_relaxation.png",
    params:
        cfg=config_json("membrane", "shape"),
        version=VERSION,
    log:
        f"{LOGS}/shape.log",
    benchmark:
        f"{RESULTS}/benchmarks/shape.tsv"
    threads: 1
    resources:
        mem_mb=500,
        runtime=10,
    shell:
        "hctsweep shape --config-json {params.cfg:q} --threads {threads} "
        "--out {output.nc} --figure {output.figure} > {log} 2>&1"
