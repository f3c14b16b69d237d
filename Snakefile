# hctsweep workflow: the paper's figures from one config.
#   snakemake --cores 2                          # default target (see rule all)
#   snakemake --cores 2 --configfile config/quick.yaml
# Rules call the hctsweep CLI; no physics lives in the .smk files.

configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/shape.smk"
include: "workflow/rules/plasma.smk"
include: "workflow/rules/rbc.smk"


rule all:
    input:
        rules.shape.output,
        rules.plot_plasma.output,
        rules.summarize.output,
        FIGURE_FILES,
    default_target: True
