# SLURM profile: snakemake --profile profiles/slurm
# Needs: pip install snakemake-executor-plugin-slurm. Set your account/partition below (or
# with --default-resources slurm_account=... slurm_partition=...). Every rule declares
# threads, mem_mb and runtime (minutes); the numbers below only raise them for the paper's
# resolution. One RBC run is single-threaded: ask for one CPU per job.
executor: slurm
jobs: 50
latency-wait: 60
retries: 1
rerun-incomplete: true
printshellcmds: true
default-resources:
  slurm_account: ""      # your SLURM account
  slurm_partition: ""    # your partition
  mem_mb: 2000
  runtime: 30
set-resources:
  rbc:
    mem_mb: 3000
    runtime: 120         # a killed job resumes from its checkpoint when rerun (--resume in the rule)
  plasma:
    runtime: 30
set-threads:
  rbc: 1
  plasma: 1
