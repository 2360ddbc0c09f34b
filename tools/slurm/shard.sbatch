#!/usr/bin/env bash
#SBATCH --job-name=octoftc-shard
#SBATCH --cpus-per-task=1
# One shard of an `octoftc experiment` campaign per array task: task K of an array of N runs
# `--shard K/N` into OUT/shard-K. Submitted by tools/slurm-campaign (see docs/robustness.md,
# "Campaigns on a cluster"); by hand:
#   sbatch --array=1-N tools/slurm/shard.sbatch N OUT [experiment arguments...]
# The binary is $OCTOFTC_BIN (sbatch passes the submitting shell's environment on), else
# `octoftc` on the PATH. A shard is a pure function of its arguments, so a failed task can be
# resubmitted alone (`sbatch --array=K ...`) and merged with the others.
set -euo pipefail
n=${1:?usage: shard.sbatch N OUT [experiment args...]}
out=${2:?usage: shard.sbatch N OUT [experiment args...]}
shift 2
k=${SLURM_ARRAY_TASK_ID:?submit as a job array: sbatch --array=1-N}
exec "${OCTOFTC_BIN:-octoftc}" experiment "$@" --shard "$k/$n" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "$out/shard-$k"
