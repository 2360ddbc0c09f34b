#!/usr/bin/env bash
#SBATCH --job-name=octoftc-merge
#SBATCH --cpus-per-task=1
# Merges the N shards of a campaign (OUT/shard-1 .. OUT/shard-N) into OUT/merged with
# `octoftc experiment merge`. Submitted by tools/slurm-campaign after the array
# (--dependency=afterok), so it runs only when every shard succeeded. By hand:
#   sbatch --dependency=afterok:ARRAY_JOB tools/slurm/merge.sbatch N OUT
set -euo pipefail
n=${1:?usage: merge.sbatch N OUT}
out=${2:?usage: merge.sbatch N OUT}
dirs=()
for ((k = 1; k <= n; k++)); do
    dirs+=("$out/shard-$k")
done
exec "${OCTOFTC_BIN:-octoftc}" experiment merge "${dirs[@]}" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "$out/merged"
