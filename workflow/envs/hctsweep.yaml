# Software of every rule (`snakemake --use-conda`): Python and the hctsweep package of this
# repository, installed by pip with the dependencies of pyproject.toml.
#
# The relative path: conda runs pip in the directory of the environment file it is given,
# and Snakemake gives it a copy in .snakemake/conda/ (the default --conda-prefix) of the
# working directory, so "../.." is the repository root from there, as it is from this file
# (workflow/envs/). Run the workflow from the repository root, with the default
# --conda-prefix. Editable, so the environment follows the checked-out sources.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - pip:
      - -e ../..
