#!/usr/bin/env bash
# Local stand-in for a batch scheduler's submit command: submit.sh MEM_MB RUNTIME_MIN JOBSCRIPT
# Runs the job script detached (like a queued job), logs to .snakemake/local-cluster/, and
# prints a job id. Resource arguments are recorded so the test can check they were passed.
set -euo pipefail
mem_mb=$1; runtime=$2; script=$3
dir=.snakemake/local-cluster
mkdir -p "$dir"
id="local-$$-$RANDOM"
echo "$id mem_mb=$mem_mb runtime=$runtime $(basename "$script")" >> "$dir/submitted.txt"
nohup bash "$script" > "$dir/$id.out" 2> "$dir/$id.err" < /dev/null &
echo "$id"
