# A "cluster" on this machine, for testing the cluster path (tests/workflow/test_cluster.py):
#   snakemake --profile profiles/local-cluster
# Needs: pip install snakemake-executor-plugin-cluster-generic (in the test extras).
# submit.sh starts each job script in the background and prints a job id, as sbatch would.
executor: cluster-generic
cluster-generic-submit-cmd: "bash profiles/local-cluster/submit.sh {resources.mem_mb} {resources.runtime}"
jobs: 2
latency-wait: 10
printshellcmds: false
