# hctsweep workflow: the paper's figures from one config.
#   snakemake --cores 2                          # default target (see rule all)
#   snakemake --cores 2 --configfile config/quick.yaml
#   snakemake --cores 2 benchmark                # run time against error (config/benchmark.yaml)
#   snakemake --cores 2 validate                 # scenes against each other, convergence (results/validation)
#   snakemake --cores 2 calibrate                # fit the unprinted RBC parameters (results/calibration)
# Rules call the hctsweep CLI; no physics lives in the .smk files.

configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/shape.smk"
include: "workflow/rules/plasma.smk"
include: "workflow/rules/rbc.smk"
include: "workflow/rules/benchmark.smk"
include: "workflow/rules/validate.smk"
include: "workflow/rules/calibrate.smk"


rule all:
    input:
        [shape_path(c) for c in COMBOS],
        EXTRA_FIGURES,
        SUMMARIES,
        COMBINED,
        FIGURE_FILES,
        SERIES_TABLE,
    default_target: True
